"""Solve time and closed-loop speed of the payload MPC over a Case 2 run.

Runs Case 2 with the registry's ``"mpc"`` payload controller in ``--mode`` (default
``transport``: :class:`~slungload.control.swing_mpc.SwingMPC` on the ``feedforward`` PC
law; ``regulate`` on the paper law: the plug-in's own), recording OSQP's own
``solve_time`` (the ADMM iterations, without the Python around them) of every solve. This machine's
scheduler adds occasional multi-millisecond pauses to any single measurement, so the QP
sequence of the run (the same states, targets and warm starts) is replayed ``--repeats``
times on a fresh controller and the per-QP minimum over the live run and the replays is
reported (``solve_ms``; the live run alone is ``solve_ms_live``).

Closed loop: a first run builds and caches what a process builds once (the flight
software's stage functions, the linearised tick, the QP's matrices: ``setup_s``); the
timed run then gives ``closed_loop_real_time_factor`` = simulated / wall time of
``run_scenario`` (construction of the run's controller included). A run of the same
scenario with Eq. 47 compiled into the tick gives ``pd_real_time_factor`` for scale.
Targets (transport): solve median < 0.2 ms, max < 2 ms, closed loop >= 100x real time.
``--json`` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from contextlib import contextmanager

import numpy as np

from slungload.control.swing_mpc import SwingMPC
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario


def _stats(ms: np.ndarray) -> dict:
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max())}  # fmt: skip


@contextmanager
def recording(cls, record: list):
    """Record ``(object, args)`` of every ``cls.solve`` meanwhile (the run's object is made
    inside ``run_scenario``, so the method is wrapped on the class)."""
    solve = cls.solve

    def wrapped(self, *args):
        record.append((self, [np.array(a, float) if not isinstance(a, list) else
                              [np.array(v) for v in a] for a in args]))  # fmt: skip
        return solve(self, *args)

    cls.solve = wrapped
    try:
        yield record
    finally:
        cls.solve = solve


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--mode", choices=("transport", "regulate"), default="transport")
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default all)")
    ap.add_argument("--repeats", type=int, default=3, help="replays of the QP sequence")
    args = ap.parse_args()
    logging.getLogger("slungload.control").setLevel(logging.ERROR)
    scenario = load_scenario("case2").updated({"mpc.mode": args.mode})
    t0 = time.perf_counter()
    run_scenario(scenario, True, payload_controller="mpc", duration_s=1.0)
    setup = time.perf_counter() - t0
    with recording(SwingMPC, []) as record:
        t0 = time.perf_counter()
        result = run_scenario(scenario, True, payload_controller="mpc",
                              duration_s=args.duration)  # fmt: skip
        wall = time.perf_counter() - t0
    simulated = result.series["t_s"].size * scenario.sensors.dt_s
    mpc = result.plugins["payload_controller"]
    live = np.asarray(mpc.stats.solve_s) * 1e3
    record = [a for obj, a in record if obj is mpc][-live.size:]
    if len(record) != live.size:
        raise RuntimeError(f"{len(record)} solves recorded for {live.size} solves run")
    best = live.copy()
    for _ in range(args.repeats):
        replay = type(mpc).__new__(type(mpc))
        replay.__dict__.update(mpc.__dict__)
        replay.reset()  # a fresh solver, as the run's
        times = np.empty(len(record))
        for i, a in enumerate(record):
            times[i] = replay.solve(*a)[2].info.solve_time * 1e3
        best = np.minimum(best, times)
    t0 = time.perf_counter()
    pd = run_scenario(scenario, True, payload_controller="pd", duration_s=args.duration)
    pd_wall = time.perf_counter() - t0
    summary = mpc.stats.summary()
    ind = result.indicators
    zeta = np.degrees(np.abs(result.series["zeta_rad"]))
    out = {"mode": args.mode, "solve_ms": _stats(best), "solve_ms_live": _stats(live),
           "call_ms_live": summary["call_ms"], "solves": int(live.size),
           "ticks": int(result.series["t_s"].size),
           "iterations_median": summary["iterations_median"],
           "iterations_max": int(max(mpc.stats.iterations)),
           "inexact_solves": len(getattr(mpc, "inexact_ticks", [])),
           "fallbacks": summary["fallbacks"], "repeats": args.repeats,
           "setup_s": setup, "closed_loop_wall_s": wall,
           "closed_loop_real_time_factor": simulated / wall,
           "pd_real_time_factor": pd.series["t_s"].size * scenario.sensors.dt_s / pd_wall,
           "t_m_s": ind.t_m_s, "I_zeta_deg_s": ind.I_zeta_deg_s,
           "max_zeta_deg": float(zeta.max()),
           "targets": {"solve_median_ms": 0.2, "solve_max_ms": 2.0,
                       "closed_loop_real_time_factor": 100.0}}  # fmt: skip
    if args.json:
        print(json.dumps(out))
        return
    s, lv = out["solve_ms"], out["solve_ms_live"]
    print(f"payload MPC ({args.mode}), Case 2, {out['solves']} solves over {out['ticks']} "
          f"ticks: OSQP solve (min of live + {args.repeats} replays) median "
          f"{s['median']:.3f} ms, p99 {s['p99']:.3f} ms, max {s['max']:.3f} ms (live "
          f"{lv['median']:.3f} / {lv['p99']:.3f} / {lv['max']:.3f} ms); iterations median "
          f"{out['iterations_median']:.0f}, max {out['iterations_max']}; inexact "
          f"{out['inexact_solves']}, fallbacks {out['fallbacks']}; closed loop "
          f"{out['closed_loop_real_time_factor']:.0f}x real time (PD compiled "
          f"{out['pd_real_time_factor']:.0f}x); t_m {ind.t_m_s} s, max |zeta| "
          f"{out['max_zeta_deg']:.2f} deg; targets median < 0.2 ms, max < 2 ms, >= 100x")


if __name__ == "__main__":
    main()
