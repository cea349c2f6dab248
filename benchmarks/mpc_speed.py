"""OSQP solve time per tick of the payload MPC over a Case 2 closed-loop run.

Runs Case 2 with the registry's ``"mpc"`` payload controller
(``run_scenario(scenario, True, payload_controller="mpc")``: the stepped engine, the
scenario's :class:`~slungload.control.payload_mpc.MPCSpec`), recording OSQP's own
``solve_time`` (the ADMM iterations, without the Python around them) of every tick, and
reports its median, p99 and max in ms. This machine's scheduler adds occasional
multi-millisecond pauses to any single measurement, so the QP sequence of the run (the
same states, the same warm starts) is then replayed ``--repeats`` times and the per-tick
minimum over the live run and the replays is reported too (``solve_ms``; the live run
alone is ``solve_ms_live``). Also: iterations, fallbacks, the whole
:meth:`~slungload.control.payload_mpc.PayloadMPC.step` (both agents: observer, QP update
and solve; ``call_ms_live``) and the run's indicators. Targets: median below 1 ms, max
below 5 ms. ``--json`` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
from contextlib import contextmanager

import numpy as np

from slungload.control.payload_mpc import PayloadMPC, make_mpc
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario


def _stats(ms: np.ndarray) -> dict:
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max())}  # fmt: skip


@contextmanager
def recording_solves(record: list):
    """Record ``(mpc, x0, fixed_u2)`` of every :meth:`PayloadMPC.solve` meanwhile (the run's
    object is made inside ``run_scenario``, so the method is wrapped on the class)."""
    solve = PayloadMPC.solve

    def recording(self, x0, fixed_u2=None):
        record.append((self, np.array(x0, float), [np.array(f) for f in (fixed_u2 or [])]))
        return solve(self, x0, fixed_u2)

    PayloadMPC.solve = recording
    try:
        yield record
    finally:
        PayloadMPC.solve = solve


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default all)")
    ap.add_argument("--repeats", type=int, default=2, help="replays of the QP sequence")
    args = ap.parse_args()
    scenario = load_scenario("case2")
    with recording_solves([]) as record:
        result = run_scenario(scenario, True, payload_controller="mpc",
                              duration_s=args.duration)  # fmt: skip
    mpc = result.plugins["payload_controller"]
    live = np.asarray(mpc.stats.solve_s) * 1e3
    # the run's ticks: its last solves (the pre-flight ones of reset come first)
    record = [(x0, fixed) for obj, x0, fixed in record if obj is mpc][-live.size:]
    if len(record) != live.size:
        raise RuntimeError(f"{len(record)} solves recorded for {live.size} ticks")
    best = live.copy()
    for _ in range(args.repeats):
        replay = make_mpc(scenario, gains=mpc.gains)
        replay.reset()  # primed like the run's object (made, then reset by the engine)
        times = np.empty(len(record))
        for i, (x0, fixed) in enumerate(record):
            _, _, res = replay.solve(x0, fixed)
            times[i] = res.info.solve_time * 1e3
        best = np.minimum(best, times)
    summary = mpc.stats.summary()
    ind = result.indicators
    out = {"solve_ms": _stats(best), "solve_ms_live": _stats(live),
           "call_ms_live": summary["call_ms"], "ticks": int(live.size),
           "iterations_median": summary["iterations_median"],
           "iterations_max": int(max(mpc.stats.iterations)),
           "fallbacks": summary["fallbacks"], "repeats": args.repeats,
           "horizon_steps": mpc.spec.horizon_steps, "n_states": mpc.model.n_states,
           "t_m_s": ind.t_m_s, "I_zeta_deg_s": ind.I_zeta_deg_s,
           "targets_ms": {"median": 1.0, "max": 5.0}}  # fmt: skip
    if args.json:
        print(json.dumps(out))
        return
    s, lv = out["solve_ms"], out["solve_ms_live"]
    print(f"payload MPC, Case 2, {out['ticks']} ticks, N = {out['horizon_steps']}, "
          f"{out['n_states']} states: OSQP solve per tick (min of live + {args.repeats} "
          f"replays) median {s['median']:.3f} ms, p99 {s['p99']:.3f} ms, max {s['max']:.3f} ms "
          f"(live run: {lv['median']:.3f} / {lv['p99']:.3f} / {lv['max']:.3f} ms); "
          f"iterations median {out['iterations_median']:.0f}, max {out['iterations_max']}; "
          f"fallbacks {out['fallbacks']}; targets median < 1 ms, max < 5 ms")


if __name__ == "__main__":
    main()
