"""A smooth set-point generator for the formation's reference point.

The paper's cases step the reference (Case 2: 20 m at t = 0; Case 3: a speed and a 2 m
sideways step at 20 s). Fed raw to the position loop, a step saturates it and winds up
the velocity integral, which then no longer holds the disturbance force the paper reads
from it (Sec. 4.3). PX4 smooths its set points with a jerk-limited generator; this one is
a critically damped second-order follower with acceleration and speed limits:

    a = clip(w^2 (r_target - r) + 2 w (v_target - v), a_max),  v clipped to v_max,

integrated exactly per tick (semi-implicit Euler at the flight computer's dt). Its
position, velocity and acceleration are the cascade's r_sp, v_ff and an acceleration
feed-forward. ``bandwidth_rad_s = inf`` (or ``None`` limits) passes the target through.

The flight software's form: :func:`smoother_component` (the same step as a CasADi
component, its settings parameters) and :func:`reference_component` (the reference point
r_r(t), v_r(t) of piecewise-constant velocity segments, the last started one winning).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout

__all__ = ["SetpointSmoother", "MAX_SEGMENTS", "smoother_component", "smoother_parameters",
           "reference_component", "reference_parameters"]

MAX_SEGMENTS = 4
"""Reference segments the compiled reference takes (more: a larger build)."""


@dataclass(frozen=True)
class SetpointSmoother:
    """The set-point generator's settings: tick ``dt_s`` (s), ``bandwidth_rad_s`` (w; inf
    passes the target through), horizontal and vertical acceleration (m/s^2) and speed
    (m/s) limits. :func:`smoother_component` steps it."""

    dt_s: float = 0.01
    bandwidth_rad_s: float = 1.0
    acc_xy_max_m_s2: float = 0.5
    speed_xy_max_m_s: float = 2.0
    acc_z_max_m_s2: float = 0.5
    speed_z_max_m_s: float = 1.0


_SMOOTHER_PARAMS = Layout.of(("enabled", 1), ("w2", 1), ("two_w", 1), ("acc_xy", 1),
                             ("speed_xy", 1), ("acc_z", 1), ("speed_z", 1), ("dt", 1))


def _clip(x, lo, hi):
    return ca.fmin(ca.fmax(x, lo), hi)


def _smoother_body(s, u, p):
    r, v = s["r"], s["v"]
    a = p["w2"] * (u["r_target"] - r) + p["two_w"] * (u["v_target"] - v)
    a_xy = ca.hypot(a[0], a[1])
    acc_xy, acc_z = p["acc_xy"], p["acc_z"]
    a = ca.vertcat(ca.if_else(a_xy > acc_xy, a[0:2] * (acc_xy / a_xy), a[0:2]),
                   _clip(a[2], -acc_z, acc_z))  # fmt: skip
    a = a + u["a_extra"]
    dt = p["dt"]
    v_new = v + a * dt
    v_xy = ca.hypot(v_new[0], v_new[1])
    speed_xy, speed_z = p["speed_xy"], p["speed_z"]
    v_new = ca.vertcat(ca.if_else(v_xy > speed_xy, v_new[0:2] * (speed_xy / v_xy), v_new[0:2]),
                       _clip(v_new[2], -speed_z, speed_z))  # fmt: skip
    a_out = (v_new - v) / dt
    r_new = r + v_new * dt
    on = p["enabled"]
    return ({"r": ca.if_else(on, r_new, r), "v": ca.if_else(on, v_new, v)},
            {"r_sp": ca.if_else(on, r_new, u["r_target"]),
             "v_sp": ca.if_else(on, v_new, u["v_target"]),
             "a_ff": ca.if_else(on, a_out, ca.SX.zeros(3))})  # fmt: skip


def smoother_component() -> Component:
    """One tick of the set-point generator. State ``r``, ``v`` (NED m, m/s);
    inputs ``r_target``, ``v_target``, ``a_extra`` (NED m/s^2, added after the limits);
    outputs ``r_sp``, ``v_sp``, ``a_ff``; parameters from :func:`smoother_parameters`
    (``enabled`` 0 passes the target through, with no feed-forward)."""
    return Component.define(
        "setpoint_smoother", state=Layout.of(("r", 3), ("v", 3)),
        inputs=Layout.of(("r_target", 3), ("v_target", 3), ("a_extra", 3)),
        outputs=Layout.of(("r_sp", 3), ("v_sp", 3), ("a_ff", 3)), params=_SMOOTHER_PARAMS,
        body=_smoother_body)  # fmt: skip


def smoother_parameters(smoother: SetpointSmoother) -> dict[str, float]:
    """The component's parameters for ``smoother``'s settings."""
    on = math.isfinite(smoother.bandwidth_rad_s)
    w = smoother.bandwidth_rad_s if on else 1.0
    limits = {"acc_xy": smoother.acc_xy_max_m_s2, "speed_xy": smoother.speed_xy_max_m_s,
              "acc_z": smoother.acc_z_max_m_s2, "speed_z": smoother.speed_z_max_m_s}
    if not on:
        limits = dict.fromkeys(limits, 1.0)
    return {"enabled": float(on), "w2": w**2, "two_w": 2 * w, **limits, "dt": smoother.dt_s}


def _reference_body(_s, u, p):
    t = u["t_s"]
    starts, r0s, vs = p["start_s"], p["r0_ned_m"], p["v_ned_m_s"]
    r_r = r0s[0:3] + vs[0:3] * (t - starts[0])
    v_r = vs[0:3]
    for k in range(1, MAX_SEGMENTS):
        on = t >= starts[k]
        r_r = ca.if_else(on, r0s[3 * k : 3 * k + 3] + vs[3 * k : 3 * k + 3] * (t - starts[k]), r_r)
        v_r = ca.if_else(on, vs[3 * k : 3 * k + 3], v_r)
    return {}, {"r_ned_m": r_r, "v_ned_m_s": v_r}


def reference_component() -> Component:
    """The reference point r_r(t) = r0_k + v_k (t - t_k) of the last segment started
    (NED m, m/s): input ``t_s``, outputs ``r_ned_m``, ``v_ned_m_s``; parameters from
    :func:`reference_parameters` (up to :data:`MAX_SEGMENTS` segments)."""
    return Component.define(
        "reference", state=Layout(), inputs=Layout.of(("t_s", 1)),
        outputs=Layout.of(("r_ned_m", 3), ("v_ned_m_s", 3)),
        params=Layout.of(("start_s", MAX_SEGMENTS), ("r0_ned_m", 3 * MAX_SEGMENTS),
                         ("v_ned_m_s", 3 * MAX_SEGMENTS)), body=_reference_body)  # fmt: skip


def reference_parameters(segments) -> dict[str, np.ndarray]:
    """The component's parameters for a scenario's reference ``segments`` (objects with
    ``t_start_s``, ``r0_ned_m``, ``v_ned_m_s``); unused slots start at +inf."""
    if len(segments) > MAX_SEGMENTS:
        raise ValueError(f"{len(segments)} reference segments: the compiled reference takes "
                         f"at most {MAX_SEGMENTS}")  # fmt: skip
    starts = np.full(MAX_SEGMENTS, np.inf)
    r0s = np.zeros((MAX_SEGMENTS, 3))
    vs = np.zeros((MAX_SEGMENTS, 3))
    for j, seg in enumerate(segments):
        starts[j], r0s[j], vs[j] = seg.t_start_s, seg.r0_ned_m, seg.v_ned_m_s
    return {"start_s": starts, "r0_ned_m": r0s.ravel(), "v_ned_m_s": vs.ravel()}
