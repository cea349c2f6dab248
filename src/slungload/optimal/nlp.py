"""IPOPT, quiet, on a CasADi NLP: the one place the solver's options are set."""

from __future__ import annotations

import time

import casadi as ca

__all__ = ["solve_nlp", "IPOPT_OPTIONS"]

IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.max_iter": 3000, "ipopt.tol": 1e-8,
                 "ipopt.acceptable_tol": 1e-6, "expand": True,
                 "ipopt.hessian_approximation": "limited-memory"}  # fmt: skip
"""Options of every solve: IPOPT prints nothing; the NLP is expanded to scalar
expressions and the Lagrangian's Hessian approximated by L-BFGS (the exact one costs about
ten times a Jacobian through the shooting's RK4 steps; collocation asks for it)."""


def solve_nlp(w, f, g, w0, lbw, ubw, lbg, ubg, name: str = "transfer", *,
              exact_hessian: bool = False):
    """Solve min f(w) s.t. lbg <= g(w) <= ubg, lbw <= w <= ubw from w0 (CasADi MX or SX).
    ``exact_hessian``: IPOPT's exact Hessian of the Lagrangian instead of L-BFGS.
    Returns (w*, f*, success, status, iterations, wall time s)."""
    opts = dict(IPOPT_OPTIONS)
    if exact_hessian:
        opts["ipopt.hessian_approximation"] = "exact"
    solver = ca.nlpsol(name, "ipopt", {"x": w, "f": f, "g": g}, opts)
    t0 = time.perf_counter()
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t0
    stats = solver.stats()
    return (sol["x"].full().ravel(), float(sol["f"]), bool(stats["success"]),
            str(stats["return_status"]), int(stats.get("iter_count", -1)), wall)
