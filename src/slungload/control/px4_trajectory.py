"""PX4's jerk-limited set-point generator (its auto-mode trajectory), as a CasADi component.

Written from the documented behaviour of PX4's motion-planning library
(``VelocitySmoothing``, ``PositionSmoothing``) and the auto-mode parameters:

1. **Velocity target** (per tick, from where the trajectory is, not the vehicle): towards
   the target point, horizontally ``min(MPC_XY_CRUISE, MPC_XY_TRAJ_P d_xy, v_brake(d_xy))``
   along the direction to the target, where ``v_brake`` is the highest speed from which a
   jerk- and acceleration-limited stop ends within the distance d_xy
   (v^2 + (4 a^2 / j) v - 2 a d = 0); vertically likewise with MPC_Z_V_AUTO_UP /
   MPC_Z_V_AUTO_DN, the vertical accelerations and the same gain (PX4 has no vertical
   counterpart of MPC_XY_TRAJ_P). The P gain towards the target is how PX4 1.10-1.11's
   line-following task (``FlightTaskAutoLineSmoothVel``) used MPC_XY_TRAJ_P; later
   versions approach a lone waypoint on the braking speed alone and use the gain for
   turns. The target's own velocity (the reference's v_r) is added as a feed-forward;
   each axis is then clamped to MPC_XY_VEL_MAX (horizontal) or the vertical speed limits.
2. **Time-optimal jerk-limited velocity profile per axis** from the trajectory's current
   acceleration and velocity to that velocity target: jerk +-MPC_JERK_AUTO for T1, constant
   acceleration (|a| <= MPC_ACC_HOR, vertically MPC_ACC_UP_MAX or MPC_ACC_DOWN_MAX) for T2,
   jerk of the other sign for T3, chosen to minimise T1 + T2 + T3 (re-planned every tick).
3. **Synchronised axes**: every axis whose profile is shorter than the longest is re-planned
   to last exactly as long (its T1 from the total time), so the set point moves along a
   straight line.
4. **Position-error feedback**: when the vehicle lags the trajectory horizontally (the
   trajectory ahead of it along its velocity), the trajectory's clock runs slower by
   ``1 - min(|e_xy| / MPC_XY_ERR_MAX, 1)``: it waits for the vehicle; vertically likewise
   with MPC_Z_ERR_MAX while the trajectory leads the vehicle and moves away from it.

The trajectory's state per agent is position, velocity, acceleration (NED m, m/s,
m/s^2); its outputs are the cascade's r_sp, v_ff and acceleration feed-forward. An extra
acceleration (``a_extra``, the ``feedforward`` payload-control law) is added after the
profile, as in :mod:`slungload.control.setpoint`. Differences from PX4: double precision;
no waypoint list (one target point that may move, as the reference point does), hence no
turn logic; no vertical time stretch. :func:`profile_1d` is the profile of one axis in
NumPy for tests and plots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout

__all__ = ["Px4Trajectory", "px4_trajectory_component", "px4_trajectory_parameters",
           "braking_speed_m_s", "velocity_step_time_s", "with_extra_acceleration", "simulate"]

_EPS = 1e-9


@dataclass(frozen=True)
class Px4Trajectory:
    """The generator's settings under their PX4 names (units in brackets), ``dt_s`` the
    flight computer's tick (s). Defaults are PX4's."""

    dt_s: float = 0.01
    MPC_ACC_HOR: float = 3.0  # horizontal acceleration [m/s^2]
    MPC_ACC_UP_MAX: float = 4.0  # upward acceleration [m/s^2]
    MPC_ACC_DOWN_MAX: float = 3.0  # downward acceleration [m/s^2]
    MPC_JERK_AUTO: float = 4.0  # jerk, every axis [m/s^3]
    MPC_XY_CRUISE: float = 5.0  # horizontal cruise speed [m/s]
    MPC_XY_VEL_MAX: float = 12.0  # horizontal speed limit [m/s]
    MPC_Z_V_AUTO_UP: float = 3.0  # climb speed [m/s]
    MPC_Z_V_AUTO_DN: float = 1.5  # descent speed [m/s]
    MPC_XY_TRAJ_P: float = 0.5  # position gain towards the target [1/s]
    MPC_XY_ERR_MAX: float = 2.0  # horizontal lag at which the trajectory stops [m]
    MPC_Z_ERR_MAX: float = 1.0  # vertical lead at which the trajectory stops [m]


_PARAMS = Layout.of(("acc_xy", 1), ("acc_up", 1), ("acc_dn", 1), ("jerk", 1), ("cruise", 1),
                    ("vel_xy_max", 1), ("vz_up", 1), ("vz_dn", 1), ("traj_p", 1),
                    ("err_max", 1), ("err_max_z", 1), ("dt", 1))  # fmt: skip


def px4_trajectory_parameters(settings: Px4Trajectory) -> dict[str, float]:
    """The component's parameters for ``settings``."""
    s = settings
    return {"acc_xy": s.MPC_ACC_HOR, "acc_up": s.MPC_ACC_UP_MAX, "acc_dn": s.MPC_ACC_DOWN_MAX,
            "jerk": s.MPC_JERK_AUTO, "cruise": s.MPC_XY_CRUISE, "vel_xy_max": s.MPC_XY_VEL_MAX,
            "vz_up": s.MPC_Z_V_AUTO_UP, "vz_dn": s.MPC_Z_V_AUTO_DN,
            "traj_p": s.MPC_XY_TRAJ_P, "err_max": s.MPC_XY_ERR_MAX,
            "err_max_z": s.MPC_Z_ERR_MAX, "dt": s.dt_s}  # fmt: skip


# --------------------------------------------------------------------------- closed forms
def braking_speed_m_s(jerk_m_s3: float, acc_m_s2: float, distance_m: float) -> float:
    """Highest speed (m/s) from which a stop with these jerk and acceleration limits ends
    within ``distance_m``: the positive root of v^2 + (4 a^2 / j) v - 2 a d = 0."""
    b = 4.0 * acc_m_s2**2 / jerk_m_s3
    return 0.5 * (-b + math.sqrt(b * b + 8.0 * acc_m_s2 * distance_m))


def velocity_step_time_s(dv_m_s: float, acc_m_s2: float, jerk_m_s3: float) -> float:
    """Time (s) of the time-optimal jerk-limited change of velocity by ``dv_m_s`` from and
    to zero acceleration: dv/a + a/j when the acceleration limit is reached
    (|dv| >= a^2/j), else 2 sqrt(|dv|/j)."""
    dv = abs(dv_m_s)
    if dv >= acc_m_s2**2 / jerk_m_s3:
        return dv / acc_m_s2 + acc_m_s2 / jerk_m_s3
    return 2.0 * math.sqrt(dv / jerk_m_s3)


# --------------------------------------------------------------------------- one axis (SX)
def _sign(x):
    return ca.if_else(x > 0, 1.0, ca.if_else(x < 0, -1.0, 0.0))


def _saturate_t1(a0, jd, t1, a_max):
    """T1 shortened so that a0 + jd T1 stays within +-a_max."""
    acc = a0 + jd * t1
    return ca.if_else(acc > a_max, (a_max - a0) / jd,
                      ca.if_else(acc < -a_max, (-a_max - a0) / jd, t1))  # fmt: skip


def _durations_min_time(a0, dv, jd, a_max):
    """(T1, T2, T3) of the shortest profile changing the velocity by dv from acceleration
    a0 with jerk jd (signed, non-zero) in the first phase."""
    delta = 2 * a0**2 + 4 * jd * dv
    sq = ca.sqrt(ca.fmax(delta, 0.0))
    t1p, t1m = (-a0 + 0.5 * sq) / jd, (-a0 - 0.5 * sq) / jd
    t3p, t3m = a0 / jd + t1p, a0 / jd + t1m
    t1 = ca.if_else(ca.logic_and(t1p >= 0, t3p >= 0), t1p,
                    ca.if_else(ca.logic_and(t1m >= 0, t3m >= 0), t1m, 0.0))  # fmt: skip
    t1 = ca.if_else(delta < 0, 0.0, t1)
    t1 = ca.fmax(_saturate_t1(a0, jd, t1, a_max), 0.0)
    t3 = ca.fmax(a0 / jd + t1, 0.0)
    den = a0 + jd * t1
    t2 = (-0.5 * t1**2 * jd - t1 * t3 * jd - t1 * a0 + 0.5 * t3**2 * jd - t3 * a0 + dv)
    t2 = ca.if_else(ca.fabs(den) > _EPS, t2 / ca.if_else(ca.fabs(den) > _EPS, den, 1.0), 0.0)
    return t1, ca.fmax(t2, 0.0), t3


def _durations_given_total(total, a0, dv, jd, a_max):
    """(T1, T2, T3) of the profile lasting ``total`` (time synchronisation)."""
    a = -jd
    b = jd * total - a0
    delta = total**2 * jd**2 + 2 * total * a0 * jd - a0**2 - 4 * jd * dv
    sq = ca.sqrt(ca.fmax(delta, 0.0))
    t1p = ca.fmax((-b + sq) / (2 * a), 0.0)
    t1m = ca.fmax((-b - sq) / (2 * a), 0.0)
    t3p, t3m = a0 / jd + t1p, a0 / jd + t1m
    ok_p = ca.logic_and(ca.logic_and(t1p >= 0, t3p >= 0), t1p + t3p <= total)
    ok_m = ca.logic_and(ca.logic_and(t1m >= 0, t3m >= 0), t1m + t3m <= total)
    t1 = ca.if_else(ok_p, t1p, ca.if_else(ok_m, t1m, 0.0))
    t1 = ca.if_else(delta < 0, 0.0, t1)
    t1 = _saturate_t1(a0, jd, t1, a_max)
    t3 = ca.fmax(a0 / jd + t1, 0.0)
    return t1, ca.fmax(total - t1 - t3, 0.0), t3


def _plan(a0, v0, v_sp, jerk, a_max):
    """Direction (+-1, 0) and the shortest durations for one axis."""
    vel_zero_acc = v0 + 0.5 * a0 * ca.fabs(a0) / jerk  # where braking the acceleration ends
    direction = _sign(v_sp - vel_zero_acc)
    direction = ca.if_else(direction == 0, _sign(a0), direction)
    jd = ca.if_else(direction == 0, 1.0, direction) * jerk
    t1, t2, t3 = _durations_min_time(a0, v_sp - v0, jd, a_max)
    moving = direction != 0
    return direction, jd, [ca.if_else(moving, t, 0.0) for t in (t1, t2, t3)]


def _poly(j, a0, v0, x0, t):
    return (a0 + j * t, v0 + a0 * t + 0.5 * j * t**2,
            x0 + v0 * t + 0.5 * a0 * t**2 + j * t**3 / 6.0)  # fmt: skip


def _integrate(x0, v0, a0, jd, durations, tau):
    """State (x, v, a) after ``tau`` s along the three-phase profile, then constant v."""
    t1, t2, t3 = durations
    rem = tau
    s1 = ca.fmin(rem, t1)
    a, v, x = _poly(jd, a0, v0, x0, s1)
    rem = rem - s1
    s2 = ca.fmin(ca.fmax(rem, 0.0), t2)
    a, v, x = _poly(0.0, a, v, x, s2)
    rem = rem - s2
    s3 = ca.fmin(ca.fmax(rem, 0.0), t3)
    a, v, x = _poly(-jd, a, v, x, s3)
    rem = rem - s3
    coast = rem > 0
    s4 = ca.fmax(rem, 0.0)
    a = ca.if_else(coast, 0.0, a)
    x = x + v * s4
    return x, v, a


def with_extra_acceleration(r, v, a, extra, dt):
    """The trajectory's (r, v, a) after one tick of ``dt`` s with ``extra`` (NED m/s^2)
    added after the profile: what the component does with its ``a_extra`` input. The
    flight software steps the component once per agent and tick with no extra (the set
    points without payload control) and applies the ``feedforward`` law's a_PC with this,
    so the profile is computed once a tick."""
    return r + 0.5 * extra * dt**2, v + extra * dt, a + extra


def _body(s, u, p):
    x, v, a = s["r"], s["v"], s["a"]
    target, v_ref = u["r_target"], u["v_target"]
    jerk = p["jerk"]
    # 1. velocity target from where the trajectory is
    d = target - x
    d_xy = ca.sqrt(d[0] ** 2 + d[1] ** 2 + 1e-18)
    acc_xy = p["acc_xy"]
    b = 4 * acc_xy**2 / jerk
    v_brake = 0.5 * (-b + ca.sqrt(b**2 + 8 * acc_xy * d_xy))
    speed = ca.fmin(ca.fmin(p["cruise"], p["traj_p"] * d_xy), v_brake)
    v_xy = d[0:2] * (speed / d_xy)
    acc_z = ca.if_else(d[2] < 0, p["acc_up"], p["acc_dn"])
    bz = 4 * acc_z**2 / jerk
    vz_brake = 0.5 * (-bz + ca.sqrt(bz**2 + 8 * acc_z * ca.fabs(d[2])))
    vz_auto = ca.if_else(d[2] < 0, p["vz_up"], p["vz_dn"])
    v_z = ca.sign(d[2]) * ca.fmin(ca.fmin(vz_auto, p["traj_p"] * ca.fabs(d[2])), vz_brake)
    v_sp = v_ref + ca.vertcat(v_xy, v_z)
    vmax = ca.vertcat(p["vel_xy_max"], p["vel_xy_max"])
    v_sp = ca.vertcat(ca.fmin(ca.fmax(v_sp[0:2], -vmax), vmax),
                      ca.fmin(ca.fmax(v_sp[2], -p["vz_up"]), p["vz_dn"]))  # fmt: skip
    # 2. shortest profile per axis
    plans = []
    for k in range(3):
        a_max = acc_xy if k < 2 else ca.if_else(v_sp[2] < v[2], p["acc_up"], p["acc_dn"])
        direction, jd, dur = _plan(a[k], v[k], v_sp[k], jerk, a_max)
        plans.append((direction, jd, dur, a_max))
    # 3. synchronise the shorter axes to the longest
    totals = [sum(pl[2]) for pl in plans]
    longest = ca.fmax(ca.fmax(totals[0], totals[1]), totals[2])
    synced = []
    for k, (direction, jd, dur, a_max) in enumerate(plans):
        given = _durations_given_total(longest, a[k], v_sp[k] - v[k], jd, a_max)
        use = ca.logic_and(ca.logic_and(longest > _EPS, totals[k] < longest), direction != 0)
        synced.append([ca.if_else(use, g, m) for g, m in zip(given, dur, strict=True)])
    # 4. the trajectory's clock slows while the vehicle lags behind it
    lag = x - u["r_vehicle"]
    lag_xy = ca.sqrt(lag[0] ** 2 + lag[1] ** 2)
    behind = lag[0] * v[0] + lag[1] * v[1] >= 0
    stretch_xy = ca.if_else(ca.logic_and(behind, p["err_max"] > _EPS),
                            1 - ca.fmin(ca.fmax(lag_xy / ca.fmax(p["err_max"], _EPS), 0), 1),
                            1.0)  # fmt: skip
    ahead_z = lag[2] * v[2] >= 0
    stretch_z = ca.if_else(ca.logic_and(ahead_z, p["err_max_z"] > _EPS),
                           1 - ca.fmin(ca.fabs(lag[2]) / ca.fmax(p["err_max_z"], _EPS), 1),
                           1.0)  # fmt: skip
    dt = p["dt"]
    out_x, out_v, out_a = [], [], []
    for k in range(3):
        tau = dt * (stretch_xy if k < 2 else stretch_z)
        xk, vk, ak = _integrate(x[k], v[k], a[k], plans[k][1], synced[k], tau)
        out_x.append(xk)
        out_v.append(vk)
        out_a.append(ak)
    x_new, v_new, a_new = with_extra_acceleration(
        ca.vertcat(*out_x), ca.vertcat(*out_v), ca.vertcat(*out_a), u["a_extra"], dt)
    return ({"r": x_new, "v": v_new, "a": a_new},
            {"r_sp": x_new, "v_sp": v_new, "a_ff": a_new})  # fmt: skip


def px4_trajectory_component() -> Component:
    """One tick of PX4's generator (module docstring). State ``r``, ``v``, ``a`` (NED m,
    m/s, m/s^2); inputs ``r_target``, ``v_target`` (the reference point and its velocity),
    ``a_extra`` (NED m/s^2, added after the profile), ``r_vehicle`` (the vehicle's measured
    position less its formation offset, NED m: the lag feedback); outputs ``r_sp``,
    ``v_sp``, ``a_ff``; parameters from :func:`px4_trajectory_parameters`."""
    return Component.define(
        "px4_trajectory", state=Layout.of(("r", 3), ("v", 3), ("a", 3)),
        inputs=Layout.of(("r_target", 3), ("v_target", 3), ("a_extra", 3), ("r_vehicle", 3)),
        outputs=Layout.of(("r_sp", 3), ("v_sp", 3), ("a_ff", 3)), params=_PARAMS,
        body=_body)  # fmt: skip


def simulate(settings: Px4Trajectory, target_ned_m, n_ticks: int, *, r0_ned_m=(0, 0, 0),
             v_target_ned_m_s=(0, 0, 0), vehicle_follows: bool = True) -> dict[str, np.ndarray]:
    """Run the generator alone for ``n_ticks`` towards a fixed ``target_ned_m`` (the
    vehicle on the trajectory when ``vehicle_follows``, else held at ``r0_ned_m``).
    Returns ``t_s`` (n+1,), ``r``, ``v``, ``a`` (n+1, 3) including the start."""
    fn = px4_trajectory_component().function
    par = _PARAMS.pack(px4_trajectory_parameters(settings))
    state = np.concatenate([np.asarray(r0_ned_m, float), np.zeros(6)])
    held = np.asarray(r0_ned_m, float)
    rows = [state.copy()]
    for _ in range(n_ticks):
        veh = state[0:3] if vehicle_follows else held
        inputs = np.concatenate([np.asarray(target_ned_m, float),
                                 np.asarray(v_target_ned_m_s, float), np.zeros(3), veh])
        res = fn(state, inputs, par)
        state = np.array(res[0]).ravel()
        rows.append(state.copy())
    arr = np.array(rows)
    return {"t_s": np.arange(n_ticks + 1) * settings.dt_s, "r": arr[:, 0:3], "v": arr[:, 3:6],
            "a": arr[:, 6:9]}
