"""Real-time factor of the compiled plant, open loop, commands changing every tick.

Simulates 60 s of the two-octarotor plant (48 states, 16 rotor commands, RK4 at 500 Hz,
five steps per 100 Hz tick in one compiled call through numpy buffers) from the Case 2
final hover, with every motor command changed each tick (precomputed, seeded), on one
core; without control the vehicles drift off hover, so the run restarts from the trim
every 10 s (the restarts are timed too). Then runs the same plant's tick uncompiled
(CasADi's virtual machine, same buffers) for a few seconds and prints the ratio. The
compile time is measured with an empty cache (a temporary directory). Medians of
``--repeats`` runs; ``--json`` prints one JSON object.
Target: compiled plant >= 500 times real time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time

import numpy as np

from slungload.core.codegen import DEFAULT_FLAGS, compile_function
from slungload.model.plant import build_plant
from slungload.model.simulator import PlantSimulator
from slungload.model.trim import trim

SEGMENT_TICKS = 1000  # open loop the vehicles drift off: restart from trim every 10 s


def _run(sim: PlantSimulator, x0: np.ndarray, u_seq: np.ndarray) -> float:
    t = time.perf_counter()
    for k, u in enumerate(u_seq):
        if k % SEGMENT_TICKS == 0:
            sim.reset(x0)
        sim.step(u)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    ap.add_argument("--uncompiled-duration", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    t0 = time.perf_counter()
    plant = build_plant()
    build_s = time.perf_counter() - t0
    trimmed = trim(plant, [20.0, 5.0, -20.0], [20.0, -5.0, -20.0])
    with tempfile.TemporaryDirectory() as empty:
        compile_s = compile_function(plant.tick, cache_dir=empty).compile_time_s
    sim = PlantSimulator(plant)

    n = round(args.duration / plant.dt_s)
    # every command changes every tick: a collective +-2 rad/s oscillation (it keeps the
    # open-loop, unstable vehicles near hover for the minute) plus seeded noise
    rng = np.random.default_rng(0)
    t = np.arange(n) * plant.dt_s
    collective = 2.0 * np.sin(2 * np.pi * 0.5 * t)[:, None]
    u_seq = trimmed.u + collective + rng.normal(0.0, 0.01, (n, trimmed.u.size))
    walls = [_run(sim, trimmed.x, u_seq) for _ in range(args.repeats)]
    wall = statistics.median(walls)
    steps = n * plant.options.substeps

    n_slow = round(args.uncompiled_duration / plant.dt_s)
    slow = PlantSimulator(plant, compiled=False)
    walls_slow = [_run(slow, trimmed.x, u_seq[:n_slow]) for _ in range(args.repeats)]
    wall_slow = statistics.median(walls_slow)

    rtf = args.duration / wall
    rtf_slow = args.uncompiled_duration / wall_slow
    result = {
        "real_time_factor": rtf,
        "us_per_tick": 1e6 * wall / n,
        "us_per_rk4_step": 1e6 * wall / steps,
        "compile_time_s": compile_s,
        "build_time_s": build_s,
        "uncompiled_real_time_factor": rtf_slow,
        "compiled_over_uncompiled": rtf / rtf_slow,
        "simulated_s": args.duration,
        "repeats": args.repeats,
        "target_real_time_factor": 500.0,
    }
    if args.json:
        print(json.dumps(result))
        return
    flags = " ".join(DEFAULT_FLAGS)
    print(f"symbolic build {build_s:.2f} s, gcc {flags} compile {compile_s:.2f} s (empty cache)")
    print(f"compiled:   {rtf:.0f} x real time, {result['us_per_tick']:.1f} us per 10 ms tick, "
          f"{result['us_per_rk4_step']:.2f} us per RK4 step (target >= 500 x)")
    print(f"uncompiled: {rtf_slow:.1f} x real time; compiled / uncompiled = "
          f"{result['compiled_over_uncompiled']:.1f}")


if __name__ == "__main__":
    main()
