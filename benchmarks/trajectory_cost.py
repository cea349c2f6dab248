"""Cost of PX4's jerk-limited set-point generator against the compiled loop's tick.

Two measures, Case 2 with payload control, compile cache warm:

* ``isolated``: the generator's component (:mod:`slungload.control.px4_trajectory`)
  compiled on its own and called through a FunctionBuffer, microseconds per call, times
  the calls a tick makes (two agents, each in the exchange and the command stage: 4; the
  compiled tick shares their common subexpressions, so this is an upper bound);
* ``in_loop``: the whole compiled tick (plant, sensors, both flight computers) with PX4's
  generator against the same tick with the smoother (``slungload`` profile with the
  generator switched), microseconds per tick; their difference is what the generator
  adds in place.

Target: the generator costs less than 10 % of the tick. ``--json`` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from slungload.control.px4_trajectory import (
    Px4Trajectory,
    px4_trajectory_component,
    px4_trajectory_parameters,
)
from slungload.core.codegen import BufferedCall, compile_function
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

CALLS_PER_TICK = 4


def isolated_us(calls: int, rounds: int) -> float:
    comp = px4_trajectory_component()
    call = BufferedCall(compile_function(comp.function).function)
    s, u, p = call.inputs
    p[:] = comp.params.pack(px4_trajectory_parameters(Px4Trajectory()))
    u[:] = comp.inputs.pack({"r_target": [20, 0, -20], "v_target": [0, 0, 0],
                             "a_extra": [0, 0, 0], "r_vehicle": [0, 0, -20]})  # fmt: skip
    s0 = comp.state.pack({"r": [0, 0, -20], "v": [0, 0, 0], "a": [0, 0, 0]})
    ev = call.evaluate
    out = call.outputs[0]
    times = []
    for _ in range(rounds):
        s[:] = s0
        t = time.perf_counter()
        for _ in range(calls):
            ev()
            s[:] = out
        times.append((time.perf_counter() - t) / calls)
    return 1e6 * statistics.median(times)


def tick_us(scenario, duration: float, repeats: int, generator: str) -> float:
    sc = scenario.updated({"setpoint_generator": generator})
    run_scenario(sc, True, duration_s=0.1, profile="slungload")  # warm the compile cache
    walls = []
    for _ in range(repeats):
        t = time.perf_counter()
        run_scenario(sc, True, duration_s=duration, profile="slungload")
        walls.append(time.perf_counter() - t)
    return 1e6 * statistics.median(walls) / round(duration / 0.01)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds a run")
    ap.add_argument("--repeats", type=int, default=5, help="runs per generator (median)")
    args = ap.parse_args()
    scenario = load_scenario("case2")
    gen_us = isolated_us(20000, 7)
    # interleave the two loops so that the machine's load hits both alike
    px4, smooth = [], []
    for _ in range(args.repeats):
        px4.append(tick_us(scenario, args.duration, 1, "px4"))
        smooth.append(tick_us(scenario, args.duration, 1, "smoother"))
    t_px4, t_smooth = float(np.median(px4)), float(np.median(smooth))
    result = {
        "generator_call_us": gen_us, "calls_per_tick": CALLS_PER_TICK,
        "tick_px4_us": t_px4, "tick_smoother_us": t_smooth,
        "isolated_fraction_of_tick": CALLS_PER_TICK * gen_us / t_px4,
        "in_loop_fraction_of_tick": (t_px4 - t_smooth) / t_px4,
        "target_fraction": 0.10, "simulated_s": args.duration, "repeats": args.repeats,
    }  # fmt: skip
    if args.json:
        print(json.dumps(result))
        return
    print(f"generator alone: {gen_us:.2f} us a call, {CALLS_PER_TICK} calls a tick")
    print(f"compiled tick, Case 2 with PC: {t_px4:.1f} us with PX4's generator, "
          f"{t_smooth:.1f} us with the smoother")
    print(f"generator's share of the tick: {100 * result['isolated_fraction_of_tick']:.1f} % "
          f"(isolated, upper bound), {100 * result['in_loop_fraction_of_tick']:.1f} % "
          "(in the loop, difference of the two ticks); target < 10 %")


if __name__ == "__main__":
    main()
