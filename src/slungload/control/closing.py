"""The fastest closing of a gap under acceleration and speed limits.

The transport MPCs' target path: a formation away from its reference path flies back to
it along this profile (accelerate, cruise, brake, at rest on the path) rather than
being pulled at once; the linear MPC (:mod:`slungload.control.swing_mpc`, and its C
solve tick) and the nonlinear MPC (:mod:`slungload.optimal.nmpc`) share it.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["fastest_closing"]


def fastest_closing(d0: float, rate0: float, acc: float, v_max: float, tau
                    ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Distance d(tau) >= 0 (m) and its rate (m/s) at the times ``tau`` (s, from now) of
    the fastest closing of a gap d0 (m) starting at rate0 <= 0 (m/s) with |d''| <= acc
    (m/s^2) and |d'| <= v_max (m/s), ending at rest at 0."""
    v0 = min(-rate0, v_max)  # closing speed, >= 0
    # peak speed: accelerate from v0 to vp, decelerate to 0 within d0
    vp = min(v_max, math.sqrt(max(acc * d0 + 0.5 * v0 * v0, 0.0)))
    if v0 * v0 / (2 * acc) >= d0:  # already braking: decelerate at once
        vp, t1 = v0, 0.0
    else:
        t1 = (vp - v0) / acc
    d1 = (v0 + vp) / 2 * t1
    t3 = vp / acc
    d3 = vp * t3 / 2
    t2 = max(d0 - d1 - d3, 0.0) / vp if vp > 0 else 0.0
    t_b, t_c = t1 + t2, t1 + t2 + t3
    dist, speed = [], []
    for t in tau:  # a few dozen points: plain floats beat small-array numpy here
        if t < t1:
            sp_, dd = v0 + acc * t, v0 * t + 0.5 * acc * t * t
        elif t < t_b:
            sp_, dd = vp, d1 + vp * (t - t1)
        elif t < t_c:
            tc = t - t_b
            sp_, dd = vp - acc * tc, d1 + vp * t2 + vp * tc - 0.5 * acc * tc * tc
        else:
            sp_, dd = 0.0, d0
        dist.append(max(d0 - dd, 0.0))
        speed.append(-sp_)
    return np.array(dist), np.array(speed)
