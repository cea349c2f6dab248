"""The payload MPC's QPs of a run, replayed on OSQP's Python interface and on its embedded C.

A run of the ``mpc`` payload controller (compiled engine) is recorded: every solve's q,
l, u and primal warm start (None where the MPC gives none) as its C solve tick built them
and its solver received them. The
sequence is then solved again from a fresh start on both solvers, each keeping its own
iterates from one QP to the next as in a run (duals, rho): OSQP's Python interface with
the MPC's settings, and the QP's embedded code (:mod:`slungload.control.mpc_codegen`).
:func:`replay_check` reports the largest difference of their solutions, whether every
iteration count and status agree, and ``ok`` when the difference is within ``tol``
(default 1e-6) and the counts agree. From the shell::

    python -m slungload.sim.mpc_replay case2 --json
"""

from __future__ import annotations

import logging
import sys
from contextlib import contextmanager

import numpy as np

from slungload.control.mpc_codegen import compile_embedded
from slungload.control.swing_mpc import SwingMPC
from slungload.inputs import InputFileError
from slungload.jsonout import json_text
from slungload.limits import LIMITS, Limit, OneLineParser
from slungload.params import ParameterError

__all__ = ["recording_qps", "replay", "replay_check"]


@contextmanager
def recording_qps(record: list):
    """Append ``(mpc, q, l, u, warm)`` of every QP solved by a :class:`SwingMPC` meanwhile:
    the Python MPC's (:meth:`SwingMPC.solve_qp`) and the compiled solve tick's, as its C
    built them (the run's MPC is made inside the run, so the methods are wrapped on the
    class)."""
    solve_qp, solve_at = SwingMPC.solve_qp, SwingMPC.solve_at

    def python_qp(self, q, lo, hi, warm):
        record.append((self, np.array(q), np.array(lo), np.array(hi),
                       None if warm is None else np.array(warm)))  # fmt: skip
        return solve_qp(self, q, lo, hi, warm)

    def compiled_tick(self, k, inputs, state):
        out = solve_at(self, k, inputs, state)
        record.append((self, *self._embedded.last_qp()))
        return out

    SwingMPC.solve_qp, SwingMPC.solve_at = python_qp, compiled_tick
    try:
        yield record
    finally:
        SwingMPC.solve_qp, SwingMPC.solve_at = solve_qp, solve_at


def replay(mpc: SwingMPC, qps, tol: float = 1e-6) -> dict:
    """Solve ``qps`` (``(q, l, u, warm)`` in order) on a fresh Python OSQP set up as
    ``mpc``'s and on its fresh embedded solver; the comparison (module docstring)."""
    mpc._setup_solver()
    python = mpc.solver
    embedded = compile_embedded(python)  # before any solve: the same starting state
    worst, iters_equal, status_equal, statuses = 0.0, True, True, {}
    for q, lo, hi, warm in qps:
        python.update(q=q, l=lo, u=hi)
        if warm is not None:
            python.warm_start(x=warm)
        res = python.solve(raise_error=False)
        x, iterations, status = embedded.solve(q, lo, hi, warm)
        both_nan = np.isnan(res.x) & np.isnan(x)
        diff = np.abs(np.where(both_nan, 0.0, np.asarray(res.x) - x))
        worst = max(worst, float(np.max(diff)) if diff.size else 0.0)
        iters_equal &= int(res.info.iter) == iterations
        status_equal &= str(res.info.status) == status
        statuses[status] = statuses.get(status, 0) + 1
    return {"solves": len(qps), "max_abs_difference": worst, "tolerance": tol,
            "iterations_equal": bool(iters_equal), "statuses_equal": bool(status_equal),
            "statuses": statuses,
            "ok": bool(worst <= tol and iters_equal and status_equal)}  # fmt: skip


def replay_check(case: str = "case2", duration_s: float | None = None, *,
                 tol: float = 1e-6) -> dict:  # fmt: skip
    """Run ``case`` (a packaged name or a Scenario) with the ``mpc`` payload controller
    (compiled engine), record its QPs and :func:`replay` them."""
    from slungload.sim.runner import run_scenario
    from slungload.sim.scenario import Scenario, load_scenario

    scenario = case if isinstance(case, Scenario) else load_scenario(case)
    with recording_qps([]) as record:
        result = run_scenario(scenario, True, payload_controller="mpc", duration_s=duration_s)
    mpc = result.plugins["payload_controller"]
    qps = [r[1:] for r in record if r[0] is mpc]
    out = replay(mpc, qps, tol)
    return {"case": scenario.name, "simulated_s": float(result.series["t_s"].size * mpc.dt_s),
            "engine": result.summary["engine"]} | out


TOL_LIMIT = Limit(0.0, 1.0, lo_open=True)
"""The range of ``--tol``: a positive difference (at or below 0 nothing could pass)."""


def main(argv=None) -> int:
    """The shell's entry: exit 0 when the replay agrees, 1 when it does not, 2 for bad
    input (one line on stderr naming it), 130 on Ctrl-C (one line)."""
    ap = OneLineParser(prog="python -m slungload.sim.mpc_replay",
                       description=__doc__.splitlines()[0])  # fmt: skip
    ap.add_argument("case", nargs="?", default="case2",
                    help="case1, case2, case3, lab-quad or a scenario TOML file")
    ap.add_argument("--duration", type=LIMITS["--duration"], default=None,
                    help="simulated s (default all)")
    ap.add_argument("--tol", type=TOL_LIMIT, default=1e-6,
                    help="largest difference of the solutions that passes (default 1e-6)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    logging.getLogger("slungload.control").setLevel(logging.ERROR)
    try:
        out = replay_check(args.case, args.duration, tol=args.tol)
    except (ParameterError, InputFileError) as exc:
        print(f"{ap.prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{ap.prog}: interrupted", file=sys.stderr)
        return 130
    if args.json:
        print(json_text(out))
    else:
        print(f"{out['case']}: {out['solves']} QPs over {out['simulated_s']:.2f} s replayed; "
              f"largest difference {out['max_abs_difference']:.3g} (tolerance {args.tol:g}), "
              f"iterations {'equal' if out['iterations_equal'] else 'DIFFER'}, statuses "
              f"{'equal' if out['statuses_equal'] else 'DIFFER'} {out['statuses']}: "
              f"{'OK' if out['ok'] else 'FAILED'}")
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
