"""Closed-loop speed of the payload MPC in the compiled engine, beside PD's, and its solve time.

Runs Case 2 with the registry's ``"mpc"`` payload controller in ``--mode`` (default
``transport``: the ``feedforward`` PC law; ``regulate``: the paper law) in the compiled
engine: the ticks between solves in the compiled tick, each solve tick (observer, target,
QP vectors, OSQP's embedded solver, the plan) one C call at 5 Hz. A first run of each
controller builds and caches what a process builds once (``setup_s``); then ``--repeats``
pairs of full runs, MPC then PD (Eq. 47 compiled into the tick), are timed side by side
in this one call, so both see the same load on the machine:
``closed_loop_real_time_factor`` and ``pd_real_time_factor`` are simulated / median wall
time of ``run_scenario`` (construction of the run's controller included),
``ratio_to_pd`` their ratio (target >= 0.8; default 9 pairs, as the machine's load moves
single runs by 10-20 %) and ``ratio_to_pd_cpu`` the same from the process's CPU time
(less sensitive to other processes on the machine); ``ratio_to_pd_pairs`` the ratio of
each pair's two runs (median, min, max), which a load that changes within the call moves
less than it moves the two medians.

``solve_ms``: the wall time of each solve tick's C call (everything of the solve, not
only OSQP's iterations), the per-solve minimum over the repeats (the runs are
deterministic, so the i-th solve is the same QP in each; the minimum removes the
scheduler's pauses); ``solve_ms_live`` is the first timed run's own. Where the MPC's extra
time goes: ``gap_ms`` is the median MPC run's wall time less the median PD run's,
``solve_total_ms`` the median over the MPC runs of the sum of their solve ticks' C calls
(so ``gap_ms - solve_total_ms`` is what the rest of the MPC build costs beyond PD's:
the Python around each solve, the ticks), and ``ratio_without_solves`` PD's wall time
over the MPC run's less its solves. ``iterations_total`` is the run's ADMM iterations;
``budget_solves`` the solves that ended at the ``mpc.swing_max_iter`` budget, with their
share of the iterations (``budget_iteration_share``) and their C calls' time
(``budget_solve_ms``, from ``solve_ms``'s per-solve minima). ``embedded_flags``: the
compiler flags of the embedded solver (with ``-march=native -ffp-contract=off`` where the
compiler takes them). ``--json`` prints one JSON object.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from slungload.control.mpc_codegen import default_flags
from slungload.jsonout import json_text
from slungload.limits import Limit, OneLineParser
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

DURATION = Limit(1.0, 3600.0, "s")
"""--duration's range (at least a few of the MPC's solves)."""
REPEATS = Limit(1, 100, integer=True)


def _stats(ms: np.ndarray) -> dict:
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max())}  # fmt: skip


def _timed(scenario, controller: str, duration_s):
    w0, c0 = time.perf_counter(), time.process_time()
    result = run_scenario(scenario, True, payload_controller=controller, duration_s=duration_s)
    return result, time.perf_counter() - w0, time.process_time() - c0


def main() -> None:
    ap = OneLineParser(prog="mpc_speed.py", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--mode", choices=("transport", "regulate"), default="transport")
    ap.add_argument("--duration", type=DURATION, default=None,
                    help="simulated s (default all)")
    ap.add_argument("--repeats", type=REPEATS, default=9,
                    help="timed pairs of runs (MPC, PD)")
    args = ap.parse_args()
    logging.getLogger("slungload.control").setLevel(logging.ERROR)
    scenario = load_scenario("case2").updated({"mpc.mode": args.mode})
    t0 = time.perf_counter()
    for controller in ("mpc", "pd"):
        run_scenario(scenario, True, payload_controller=controller, duration_s=1.0)
    setup = time.perf_counter() - t0
    walls = {"mpc": [], "pd": []}
    cpus = {"mpc": [], "pd": []}
    solves, solve_totals, first = [], [], None
    for _ in range(args.repeats):
        for controller in ("mpc", "pd"):
            result, wall, cpu = _timed(scenario, controller, args.duration)
            walls[controller].append(wall)
            cpus[controller].append(cpu)
            if controller == "mpc":
                first = first or result
                solves.append(np.asarray(result.plugins["payload_controller"].stats.solve_s))
                solve_totals.append(float(solves[-1].sum()))
    simulated = first.series["t_s"].size * scenario.sensors.dt_s
    mpc = first.plugins["payload_controller"]
    rtf = {c: simulated / float(np.median(w)) for c, w in walls.items()}
    pairs = np.asarray(walls["pd"]) / np.asarray(walls["mpc"])
    cpu_rtf = {c: simulated / float(np.median(w)) for c, w in cpus.items()}
    best = np.min(np.vstack(solves), axis=0) * 1e3
    ind = first.indicators
    iterations = np.asarray(mpc.stats.iterations)
    at_budget = iterations >= scenario.mpc.swing_max_iter
    zeta = np.degrees(np.abs(first.series["zeta_rad"]))
    out = {"mode": args.mode, "engine": first.summary["engine"], "solves": int(best.size),
           "ticks": int(first.series["t_s"].size), "repeats": args.repeats,
           "embedded_flags": " ".join(default_flags()),
           "solve_ms": _stats(best), "solve_ms_live": _stats(solves[0] * 1e3),
           "iterations_median": float(np.median(iterations)),
           "iterations_max": int(iterations.max()),
           "iterations_total": int(iterations.sum()), "budget_solves": int(at_budget.sum()),
           "budget_iteration_share": float(iterations[at_budget].sum() / iterations.sum()),
           "budget_solve_ms": float(best[at_budget].sum()),
           "inexact_solves": len(mpc.inexact_ticks), "fallbacks": mpc.fallback_count,
           "setup_s": setup, "closed_loop_wall_s": float(np.median(walls["mpc"])),
           "pd_wall_s": float(np.median(walls["pd"])),
           "closed_loop_real_time_factor": rtf["mpc"], "pd_real_time_factor": rtf["pd"],
           "ratio_to_pd": rtf["mpc"] / rtf["pd"],
           "ratio_to_pd_cpu": cpu_rtf["mpc"] / cpu_rtf["pd"],
           "ratio_to_pd_pairs": {"median": float(np.median(pairs)), "min": float(pairs.min()),
                                 "max": float(pairs.max())},
           "gap_ms": 1e3 * (float(np.median(walls["mpc"])) - float(np.median(walls["pd"]))),
           "solve_total_ms": 1e3 * float(np.median(solve_totals)),
           "ratio_without_solves": float(np.median(walls["pd"])) / (
               float(np.median(walls["mpc"])) - float(np.median(solve_totals))),
           "t_m_s": ind.t_m_s, "I_zeta_deg_s": ind.I_zeta_deg_s,
           "max_zeta_deg": float(zeta.max()),
           "targets": {"ratio_to_pd": 0.8, "solve_max_ms": 2.0}}  # fmt: skip
    if args.json:
        print(json_text(out))
        return
    s = out["solve_ms"]
    print(f"payload MPC ({args.mode}, {out['engine']} engine), Case 2, {out['solves']} solves "
          f"over {out['ticks']} ticks: solve tick (min of {args.repeats} runs) median "
          f"{s['median']:.3f} ms, p99 {s['p99']:.3f} ms, max {s['max']:.3f} ms; iterations "
          f"median {out['iterations_median']:.0f}, max {out['iterations_max']}; inexact "
          f"{out['inexact_solves']}, fallbacks {out['fallbacks']}; {out['budget_solves']} "
          f"solves at the iteration budget: {100 * out['budget_iteration_share']:.0f} % of "
          f"the iterations, {out['budget_solve_ms']:.1f} ms; closed loop "
          f"{rtf['mpc']:.0f}x real time, PD {rtf['pd']:.0f}x in the same call: "
          f"{100 * out['ratio_to_pd']:.0f} % of PD's (CPU time: "
          f"{100 * out['ratio_to_pd_cpu']:.0f} %; target 80 %); MPC run {out['gap_ms']:.0f} "
          f"ms longer than PD's, of which the solve ticks' C calls {out['solve_total_ms']:.0f} "
          f"ms; t_m {ind.t_m_s} s, max "
          f"|zeta| {out['max_zeta_deg']:.2f} deg")


if __name__ == "__main__":
    main()
