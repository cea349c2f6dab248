"""Direct multiple shooting of a transfer problem on IPOPT, with a free final time.

Time is scaled: t = T tau with tau in [0, 1] on N equal intervals, so the final time T is
one decision variable and the interval length h = T / N. Variables: T, the states at the
N + 1 nodes, one horizontal jerk of the formation per interval (held, so the jerk
limits hold exactly; both vehicles fly it, level: :func:`formation_jerk`). Each interval
is integrated by ``substeps`` RK4 steps of the acceleration-driven model
(:mod:`slungload.optimal.model`); continuity joins the intervals. The path constraints
(:func:`slungload.optimal.problem.path_constraints`) are imposed at the nodes and at each
interval's middle; the start is fixed, the arrival's residuals are zero, T >= the last
reference segment's start. Cost: T plus ``effort_weight`` times the mean squared jerk
normalised by its limit.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from slungload.optimal.guess import Guess, s_curve_guess
from slungload.optimal.model import N_INPUTS, N_STATES, acceleration_model
from slungload.optimal.nlp import solve_nlp
from slungload.optimal.problem import TransferProblem, path_constraints
from slungload.optimal.solution import Transcribed

__all__ = ["solve_shooting", "path_function", "jerk_box", "formation_jerk"]


def formation_jerk(jh):
    """The vehicles' jerks (6, per column) from the formation's horizontal jerk (2, per
    column): both vehicles fly the same jerk and hold their altitude (no vertical jerk).
    The formation thus moves as one rigid body at gamma_bar, level (as in every case; a
    vertical acceleration would raise the cables' pull and the payload's horizontal
    acceleration with it; the cascades' formation control holds the separation)."""
    zero = ca.MX.zeros(1, jh.shape[1])
    return ca.vertcat(jh, zero, jh, zero)


def jerk_box(jerk_m_s3: float, count: int) -> np.ndarray:
    """Bounds |j| per component for ``count`` formation jerks (2 each)."""
    return np.full(2 * count, jerk_m_s3)


def path_function(problem: TransferProblem) -> tuple[ca.Function, np.ndarray]:
    """(Function (x, j) -> the path constraints' values, their limits): value <= limit."""
    x = ca.SX.sym("x", N_STATES)
    j = ca.SX.sym("j", N_INPUTS)
    u = acceleration_model().forces(x, ca.DM(problem.params))
    cons = path_constraints(problem)
    vals = ca.vertcat(*[c.value(x, j, u) for c in cons])
    return ca.Function("path", [x, j], [vals]), np.array([c.limit for c in cons])


def _step_function(params: np.ndarray, substeps: int) -> ca.Function:
    """(x, j, h) -> (x after h, x after h / 2): ``substeps`` RK4 steps of h / substeps."""
    mdl = acceleration_model()
    x = ca.SX.sym("x", N_STATES)
    j = ca.SX.sym("j", N_INPUTS)
    h = ca.SX.sym("h")
    p = ca.DM(params)
    xk, half = x, None
    for s in range(substeps):
        xk = mdl.rk4(xk, j, p, h / substeps)
        if 2 * (s + 1) == substeps:
            half = xk
    if half is None:  # odd substeps: one RK4 step of h / 2 for the middle
        half = mdl.rk4(x, j, p, h / 2)
    return ca.Function("interval", [x, j, h], [xk, half])


def solve_shooting(problem: TransferProblem, n_intervals: int = 80, substeps: int = 2,
                   guess: Guess | None = None) -> Transcribed:  # fmt: skip
    """Solve ``problem`` by multiple shooting (module docstring) on ``n_intervals``."""
    n = int(n_intervals)
    guess = guess or s_curve_guess(problem, n)
    lim = problem.limits
    t_f = ca.MX.sym("T")
    xs = ca.MX.sym("X", N_STATES, n + 1)
    jh = ca.MX.sym("J", 2, n)
    js = formation_jerk(jh)
    h = t_f / n
    step = _step_function(problem.params, substeps).map(n)
    x_end, x_half = step(xs[:, :n], js, ca.repmat(h, 1, n))
    path, limits = path_function(problem)
    path_n = path.map(n + 1)
    path_h = path.map(n)
    j_nodes = ca.horzcat(js, js[:, n - 1])
    g_path = ca.vertcat(ca.vec(path_n(xs, j_nodes)), ca.vec(path_h(x_half, js)))
    nc = limits.size
    g = ca.vertcat(ca.vec(x_end - xs[:, 1:]), problem.terminal(xs[:, n], t_f), g_path)
    n_eq = N_STATES * n + N_STATES
    lbg = np.concatenate([np.zeros(n_eq), np.full(nc * (2 * n + 1), -np.inf)])
    ubg = np.concatenate([np.zeros(n_eq), np.tile(limits, n + 1), np.tile(limits, n)])
    f = t_f + problem.effort_weight * ca.sumsqr(jh / lim.jerk_m_s3) / n
    w = ca.vertcat(t_f, ca.vec(xs), ca.vec(jh))
    t_lo = max(problem.target_t0_s, 1e-2)
    j_box = jerk_box(lim.jerk_m_s3, n)
    lbw = np.concatenate([[t_lo], problem.x0, np.full(N_STATES * n, -np.inf), -j_box])
    ubw = np.concatenate([[np.inf], problem.x0, np.full(N_STATES * n, np.inf), j_box])
    w0 = np.concatenate([[max(guess.t_f_s, t_lo)], guess.x.ravel(), guess.j[:, 0:2].ravel()])
    w_opt, obj, ok, status, iters, wall = solve_nlp(w, f, g, w0, lbw, ubw, lbg, ubg,
                                                    "transfer_shooting")  # fmt: skip
    t_star = float(w_opt[0])
    x_opt = w_opt[1:1 + N_STATES * (n + 1)].reshape(n + 1, N_STATES)
    j_h = w_opt[1 + N_STATES * (n + 1):].reshape(n, 2)
    j_opt = np.hstack([j_h, np.zeros((n, 1)), j_h, np.zeros((n, 1))])
    return Transcribed("multiple-shooting", t_star, np.linspace(0.0, t_star, n + 1), x_opt,
                       j_opt, ok, status, iters, wall, obj)  # fmt: skip
