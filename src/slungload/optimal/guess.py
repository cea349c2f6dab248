"""A smooth initial guess for a transfer: a quintic S-curve of the formation's midpoint.

The midpoint moves from rest at the start to the arrival point r0 + v (T - t0) with the
arrival velocity v and no acceleration at both ends (the quintic with these six boundary
values per axis); the jerk of that curve, sampled at each interval's middle and held, is
fed to the acceleration-driven model (:mod:`slungload.optimal.model`) to give states
consistent with the dynamics (the payload's swing included). The guessed duration
(:func:`guess_duration_s`) leaves margin over the swing floor and the speed limit.
"""

from __future__ import annotations

import numpy as np

from slungload.optimal.model import N_STATES, acceleration_model
from slungload.optimal.problem import TransferProblem, swing_floor_s

__all__ = ["Guess", "guess_duration_s", "s_curve_guess"]


class Guess:
    """Initial values: ``t_f_s`` (s), ``x`` (N+1, 20) states, ``j`` (N, 6) jerks."""

    def __init__(self, t_f_s: float, x: np.ndarray, j: np.ndarray) -> None:
        self.t_f_s, self.x, self.j = float(t_f_s), x, j


def guess_duration_s(problem: TransferProblem) -> float:
    """A duration the S-curve can fly within the limits, s: 1.25 times the swing floor,
    long enough for the quintic's peak speed (1.875 D / T) to stay under the speed limit,
    and not before the last reference segment starts."""
    g = float(problem.params[3])
    d = max(problem.distance_m, 1e-3)
    floor = swing_floor_s(d, problem.zeta_max_rad, g)
    speed = 1.875 * d / (0.95 * problem.limits.speed_xy_m_s)
    return max(1.25 * floor, speed, problem.target_t0_s + 1.0, 2.0)


def _quintic(p0, v0, p1, v1, t_f, t):
    """Coefficients-free evaluation of the quintic with p, v given and zero acceleration at
    0 and t_f: returns (position, velocity, acceleration, jerk) at times t (per axis)."""
    s = np.asarray(t, float)[:, None] / t_f
    dp = p1 - p0 - v0 * t_f
    dv = (v1 - v0) * t_f
    # p(s) = p0 + v0 t_f s + c3 s^3 + c4 s^4 + c5 s^5 with p(1), p'(1) = dv, p''(1) = 0
    c3 = 10 * dp - 4 * dv
    c4 = -15 * dp + 7 * dv
    c5 = 6 * dp - 3 * dv
    pos = p0 + v0 * t_f * s + c3 * s**3 + c4 * s**4 + c5 * s**5
    vel = v0 + (3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4) / t_f
    acc = (6 * c3 * s + 12 * c4 * s**2 + 20 * c5 * s**3) / t_f**2
    jerk = (6 * c3 + 24 * c4 * s + 60 * c5 * s**2) / t_f**3
    return pos, vel, acc, jerk


def s_curve_guess(problem: TransferProblem, n_intervals: int, t_f_s: float | None = None,
                  substeps: int = 4) -> Guess:  # fmt: skip
    """The S-curve guess on ``n_intervals`` equal intervals of ``t_f_s`` (default
    :func:`guess_duration_s`), states from the model under the held jerks."""
    t_f = guess_duration_s(problem) if t_f_s is None else float(t_f_s)
    mid0 = 0.5 * (problem.x0[0:3] + problem.x0[3:6])
    mid1 = problem.target_midpoint(t_f)
    h = t_f / n_intervals
    t_mid = (np.arange(n_intervals) + 0.5) * h
    jerk = _quintic(mid0, np.zeros(3), mid1, problem.target_v_ned_m_s, t_f, t_mid)[3]
    jerk[:, 2] = 0.0  # level flight
    j = np.hstack([jerk, jerk])
    mdl = acceleration_model()
    step = mdl.rk4.mapaccum(substeps)
    x = np.empty((n_intervals + 1, N_STATES))
    x[0] = problem.x0
    p = problem.params
    for k in range(n_intervals):
        out = step(x[k], np.tile(j[k][:, None], (1, substeps)), np.tile(p[:, None],
                   (1, substeps)), h / substeps)  # fmt: skip
        x[k + 1] = np.array(out[:, -1]).ravel()
    return Guess(t_f, x, j)
