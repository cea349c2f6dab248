"""Solve time and closed-loop speed of the nonlinear MPC (``nmpc``) over a Case 2 run.

A first short run builds what a process builds once (the flight software's stage
functions, the RTI's CasADi functions: ``setup_s``). The timed run records every solve
of :class:`~slungload.optimal.nmpc.NmpcController`: the whole SQP step (``solve_ms``:
linearisation plus QP, the first solve, iterated from rest, left out and reported as
``first_solve_ms``), its two parts, OSQP's iterations and failed solves, and gives
``closed_loop_real_time_factor`` = simulated / wall time of ``run_scenario`` (the registry's
``nmpc``: its ticks between solves compiled, in the compiled engine, as a run takes it).
For scale, alternated with it ``--loops`` times (medians reported): the same in the
stepped engine (``stepped_real_time_factor``), the controller stepped in Python every tick
(``PYTHON_NMPC_PLUGIN``, stepped engine: ``python_real_time_factor``), and the ``ocp``
controller (plain Python, its plan solved by the warm-up: the stepped engine and the
set-point placement alone, ``ocp_real_time_factor``).

This machine's scheduler adds pauses to any single measurement, so the run's SQP steps
(the same iterates, estimates and targets) are replayed ``--repeats`` times on a fresh
solver and the per-step minimum over the live run and the replays is reported as
``solve_ms`` (the live run's own figures are ``solve_ms_live``).
The linearisation is compiled to C (the default); ``--interpreted`` runs it on CasADi's
interpreter. Targets: solve median < 5 ms, closed loop >= 20x real time. ``--json`` prints one JSON
object.
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager

import numpy as np

from slungload.jsonout import json_text
from slungload.limits import Limit, OneLineParser
from slungload.optimal.nmpc import FIRST_SOLVE_ITERATIONS, PYTHON_NMPC_PLUGIN
from slungload.optimal.rti import RtiSolver
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

DURATION = Limit(1.0, 3600.0, "s")
"""--duration's range (at least a solve after the first, which is left out)."""
COUNT = Limit(1, 100, integer=True)
"""--repeats' and --loops' range (at none the medians have nothing to take)."""


def _stats(ms: np.ndarray) -> dict:
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max())}  # fmt: skip


@contextmanager
def recording(record: list):
    """Record ``(solver, args)`` of every :meth:`RtiSolver.solve` meanwhile."""
    solve = RtiSolver.solve

    def wrapped(self, *args):
        record.append((self, [np.array(a, float) for a in args]))
        return solve(self, *args)

    RtiSolver.solve = wrapped
    try:
        yield record
    finally:
        RtiSolver.solve = solve


def _replayed_ms(record: list, repeats: int) -> np.ndarray:
    """Per SQP step, the least wall time over ``repeats`` replays on fresh solvers, ms."""
    best = np.full(len(record), np.inf)
    for _ in range(repeats):
        solver = RtiSolver(record[0][0].nlp)
        for i, (_, args) in enumerate(record):
            t0 = time.perf_counter()
            solver.solve(*args)
            best[i] = min(best[i], (time.perf_counter() - t0) * 1e3)
    return best


def _timed(scenario, controller, duration_s, engine=None):
    t0 = time.perf_counter()
    result = run_scenario(scenario, True, payload_controller=controller, duration_s=duration_s,
                          engine=engine)  # fmt: skip
    wall = time.perf_counter() - t0
    return result, wall, result.series["t_s"].size * scenario.sensors.dt_s / wall


def main() -> None:
    ap = OneLineParser(prog="nmpc_speed.py", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=DURATION, default=None,
                    help="simulated s (default all)")
    ap.add_argument("--repeats", type=COUNT, default=3, help="replays of the SQP steps")
    ap.add_argument("--loops", type=COUNT, default=3,
                    help="alternated closed-loop timings of each variant (medians)")
    ap.add_argument("--interpreted", action="store_true",
                    help="the linearisation on CasADi's interpreter (nmpc.compiled = false)")
    args = ap.parse_args()
    logging.getLogger("slungload").setLevel(logging.ERROR)
    scenario = load_scenario("case2").updated({"nmpc.compiled": not args.interpreted})
    t0 = time.perf_counter()
    variants = {"stepped": ("nmpc", "stepped"), "python": (PYTHON_NMPC_PLUGIN, None),
                "ocp": ("ocp", None)}
    run_scenario(scenario, True, payload_controller="nmpc", duration_s=1.0)
    for controller, engine in variants.values():
        run_scenario(scenario, True, payload_controller=controller, duration_s=1.0,
                     engine=engine)  # fmt: skip
    setup = time.perf_counter() - t0
    with recording([]) as record:
        result, wall, factor = _timed(scenario, "nmpc", args.duration)
    factors = {name: [] for name in ("nmpc", *variants)}
    factors["nmpc"].append(factor)
    for loop in range(args.loops):
        if loop:
            factors["nmpc"].append(_timed(scenario, "nmpc", args.duration)[2])
        for name, (controller, engine) in variants.items():
            factors[name].append(_timed(scenario, controller, args.duration, engine)[2])
    factor = float(np.median(factors["nmpc"]))
    step_factor, py_factor, ocp_factor = (float(np.median(factors[n])) for n in variants)
    nmpc = result.plugins["payload_controller"]
    record = [r for r in record if r[0] is nmpc.solver][FIRST_SOLVE_ITERATIONS:]
    st = nmpc.stats
    live = np.asarray(st.solve_s[1:]) * 1e3
    ms = np.minimum(live, _replayed_ms(record, args.repeats))
    parts = np.asarray(nmpc.parts_s[1:]) * 1e3
    ind = result.indicators
    zeta = np.degrees(np.abs(result.series["zeta_rad"]))
    out = {"solve_ms": _stats(ms), "solve_ms_live": _stats(live), "repeats": args.repeats,
           "first_solve_ms": float(st.solve_s[0] * 1e3),
           "linearise_ms": _stats(parts[:, 0]), "qp_ms": _stats(parts[:, 1]),
           "call_ms": st.summary()["call_ms"], "solves": int(ms.size + 1),
           "iterations_median": float(np.median(st.iterations[1:])),
           "iterations_max": int(max(st.iterations[1:])),
           "qp_at_iteration_limit": int(sum(s == "maximum iterations reached"
                                            for s in st.status[1:])),
           "fallbacks": len(st.fallback_ticks), "compiled": not args.interpreted,
           "setup_s": setup, "closed_loop_wall_s": wall,
           "closed_loop_real_time_factor": factor, "stepped_real_time_factor": step_factor,
           "python_real_time_factor": py_factor, "ocp_real_time_factor": ocp_factor,
           "real_time_factors": factors, "loops": args.loops,
           "t_m_s": ind.t_m_s, "max_zeta_deg": float(zeta.max()),
           "targets": {"solve_median_ms": 5.0, "closed_loop_real_time_factor": 20.0}}
    if args.json:
        print(json_text(out))
        return
    s, lin, qp = out["solve_ms"], out["linearise_ms"], out["qp_ms"]
    lv = out["solve_ms_live"]
    print(f"nonlinear MPC, Case 2, {out['solves']} solves: SQP step (min of live + "
          f"{args.repeats} replays) median {s['median']:.3f} ms, p99 {s['p99']:.3f} ms, max "
          f"{s['max']:.3f} ms (live {lv['median']:.3f} / {lv['p99']:.3f} / {lv['max']:.3f} "
          f"ms; live linearisation median "
          f"{lin['median']:.3f} ms, QP {qp['median']:.3f} ms; first solve from rest "
          f"{out['first_solve_ms']:.0f} ms); OSQP iterations median "
          f"{out['iterations_median']:.0f}, max {out['iterations_max']}, at the limit "
          f"{out['qp_at_iteration_limit']}; fallbacks {out['fallbacks']}; closed loop "
          f"{factor:.1f}x real time (stepped engine {step_factor:.1f}x, every tick in Python "
          f"{py_factor:.1f}x, the same loop under ocp {ocp_factor:.1f}x); t_m "
          f"{ind.t_m_s} s, max |zeta| {out['max_zeta_deg']:.2f} deg; targets median < 5 ms, "
          ">= 20x")


if __name__ == "__main__":
    main()
