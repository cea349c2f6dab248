"""Trapezoidal direct collocation of a transfer problem: the second, independent
transcription (:mod:`slungload.optimal.shooting` is the first).

Time scaled as in the shooting (t = T tau, N equal intervals); variables: T, the states
and the formation's horizontal jerks at the N + 1 nodes (piecewise linear; both
vehicles fly it, level, as in the shooting). Defects: the trapezoidal
rule x_{k+1} = x_k + h/2 (f(x_k, j_k) + f(x_{k+1}, j_{k+1})) on the acceleration-driven
model. The path constraints hold at the nodes; start,
arrival and cost as in the shooting. Its own initial guess is the same S-curve on its own
grid.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from slungload.optimal.guess import s_curve_guess
from slungload.optimal.model import N_STATES, acceleration_model
from slungload.optimal.nlp import solve_nlp
from slungload.optimal.problem import TransferProblem
from slungload.optimal.shooting import formation_jerk, jerk_box, path_function
from slungload.optimal.solution import Transcribed

__all__ = ["solve_collocation"]


def solve_collocation(problem: TransferProblem, n_intervals: int = 100) -> Transcribed:
    """Solve ``problem`` by trapezoidal collocation on ``n_intervals`` (module docstring)."""
    n = int(n_intervals)
    guess = s_curve_guess(problem, n)
    lim = problem.limits
    mdl = acceleration_model()
    t_f = ca.MX.sym("T")
    xs = ca.MX.sym("X", N_STATES, n + 1)
    jh = ca.MX.sym("J", 2, n + 1)
    js = formation_jerk(jh)
    h = t_f / n
    f_map = mdl.dynamics.map(n + 1)
    fx = f_map(xs, js, ca.repmat(ca.DM(problem.params), 1, n + 1))
    defects = xs[:, 1:] - xs[:, :n] - h / 2 * (fx[:, :n] + fx[:, 1:])
    path, limits = path_function(problem)
    g_path = ca.vec(path.map(n + 1)(xs, js))
    nc = limits.size
    g = ca.vertcat(ca.vec(defects), problem.terminal(xs[:, n], t_f), g_path)
    n_eq = N_STATES * n + N_STATES
    lbg = np.concatenate([np.zeros(n_eq), np.full(nc * (n + 1), -np.inf)])
    ubg = np.concatenate([np.zeros(n_eq), np.tile(limits, n + 1)])
    f = t_f + problem.effort_weight * ca.sumsqr(jh[:, :n] / lim.jerk_m_s3) / n
    w = ca.vertcat(t_f, ca.vec(xs), ca.vec(jh))
    t_lo = max(problem.target_t0_s, 1e-2)
    j0 = np.vstack([guess.j, guess.j[-1:]])[:, 0:2]
    j_box = jerk_box(lim.jerk_m_s3, n + 1)
    lbw = np.concatenate([[t_lo], problem.x0, np.full(N_STATES * n, -np.inf), -j_box])
    ubw = np.concatenate([[np.inf], problem.x0, np.full(N_STATES * n, np.inf), j_box])
    w0 = np.concatenate([[max(guess.t_f_s, t_lo)], guess.x.ravel(), j0.ravel()])
    w_opt, obj, ok, status, iters, wall = solve_nlp(w, f, g, w0, lbw, ubw, lbg, ubg,
                                                    "transfer_collocation",
                                                    exact_hessian=True)  # fmt: skip
    t_star = float(w_opt[0])
    x_opt = w_opt[1:1 + N_STATES * (n + 1)].reshape(n + 1, N_STATES)
    j_h = w_opt[1 + N_STATES * (n + 1):].reshape(n + 1, 2)
    j_opt = np.hstack([j_h, np.zeros((n + 1, 1)), j_h, np.zeros((n + 1, 1))])
    return Transcribed("trapezoidal-collocation", t_star, np.linspace(0.0, t_star, n + 1),
                       x_opt, j_opt, ok, status, iters, wall, obj)  # fmt: skip
