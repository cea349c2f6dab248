"""PX4-style cascade of one multirotor (paper Fig. 4), in CasADi.

One 100 Hz tick, from what the flight computer measures to the n motor commands (n the
rotor count of the system's layout):

1. position P:  v_sp = v_ff + K_r (r_sp - r), horizontal and vertical speed limits;
2. velocity PID: a_VC = K_v e_v + K_i int(e_v) + K_d d(e_v)/dt, e_v = v_sp - v, the
   derivative on the measured velocity only (no set-point kick), the integral clamped
   (anti-windup: it stops growing while the horizontal acceleration, the tilt or the
   thrust is limited, and is bounded by ``integral_limit_m_s2``);
3. a_sp = a_VC + a_extra (Eq. 43: collision avoidance, payload control and any injected
   disturbance, summed by the caller), horizontal acceleration limit;
4. thrust vector: f_sp = m a_sp + u_ff (NED N). ``u_ff`` is the equilibrium force fed
   forward (u_bar_i of Eq. 22 with the payload-mass estimate; with it
   the velocity integral holds only what the model does not: the disturbance f_d). Tilt
   limit on f_sp, thrust limits; T = |f_sp| is the paper's T~ = m |a_sp| read as the whole
   specific-thrust set point;
5. attitude set point from the thrust direction and the yaw set point (PX4's
   bodyzToAttitude); attitude P on the quaternion error gives body-rate set points;
6. rate PID, torques tau = J (K_w e_w + K_wi int e_w - K_wd d(w)/dt) + w x J w; or, with
   ``px4_rate``, PX4's normalised rate loop (:func:`px4_torque_scale`): the torque set
   point tau_n = K (P e_w + I int e_w - D d(w)/dt) + FF w_sp (dimensionless, PX4's
   RateControl with MC_*RATE_K/P/I/D/FF, the integral limited to MC_*_INT_LIM and its
   gain reduced by 1 - (e_w / 400 deg/s)^2 as PX4 does), scaled to torque by the
   allocation's maximum torque as PX4's pseudo-inverse allocation normalises it;
7. allocation: Omega^2 = E^+ [T; tau] (hover effectiveness matrix at the measured
   altitude's air density), clipped to [Omega_min^2, Omega_max^2]: saturation is explicit,
   reported in the outputs.

Everything is a CasADi SX Function of (controller state, measurements, set points), so the
standard flight software compiles into the tick with the plant (:func:`cascade_component`);
:class:`CascadeController` wraps it with ``reset``/``step`` for plain-Python use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import casadi as ca
import numpy as np
from pydantic import Field

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.model.environment import geopotential_altitude_m, isa_density_kg_m3
from slungload.model.multirotor import effectiveness_matrix, multirotor_geometry
from slungload.model.rotor import hover_solution
from slungload.params import NonNegative, Positive, Record, SystemParams

__all__ = [
    "CascadeGains",
    "px4_torque_scale",
    "CASCADE_STATE_NAMES",
    "CASCADE_OUTPUT_NAMES",
    "cascade_function",
    "cascade_component",
    "CascadeController",
    "TUNABLE_GAINS",
]

TUNABLE_GAINS = ("pos_xy_p", "vel_xy_p", "vel_xy_i", "vel_xy_d")
"""Gains a cascade may take as run parameters instead of build constants
(:func:`cascade_component`'s ``tunable``): the horizontal position and velocity loops."""


class CascadeGains(Record):
    """Gains and limits of the cascade. Position and velocity gains follow PX4's names and
    defaults (MPC_XY_P, MPC_XY_VEL_P/I/D_ACC, MPC_Z_P, MPC_Z_VEL_P/I/D_ACC) except the
    horizontal velocity integral: 0.1 1/s^2 instead of PX4's 0.4. With 0.4 the integral
    acts near the swing frequency (about 1 rad/s), fights Eq. 47's acceleration offset and
    winds up with the payload's pull, so f_d~ = -m a_VC|_I stops being the disturbance
    (see slungload.analysis.closed_loop and the README). Attitude and rate gains are
    normalised by the inertia (1/s, 1/s^2): the torque is J times them.

    Units: position gains 1/s; velocity P 1/s, I 1/s^2, D (-); attitude P 1/s; rate P 1/s,
    I 1/s^2, D (-); speeds m/s; accelerations m/s^2; angles deg; rates deg/s.

    ``px4_rate`` switches the rate loop to PX4's normalised form with the ``px4_*rate_*``
    gains (PX4's names MC_ROLLRATE_P ..., their PX4 defaults; P s/rad, I 1/rad, D s^2/rad,
    FF s/rad of normalised torque) and ``px4_rate_int_lim`` (MC_RR/PR/YR_INT_LIM); a PX4
    parameter naming any of them turns it on (slungload.control.px4_params). Off, the
    ``rate_*`` gains above act in physical units, as before.
    """

    pos_xy_p: NonNegative = 0.95
    pos_z_p: NonNegative = 1.0
    vel_xy_p: NonNegative = 1.8
    vel_xy_i: NonNegative = 0.1
    vel_xy_d: NonNegative = 0.2
    vel_z_p: NonNegative = 4.0
    vel_z_i: NonNegative = 2.0
    vel_z_d: NonNegative = 0.0
    speed_xy_max_m_s: Positive = 12.0
    speed_z_max_m_s: Positive = 3.0
    acc_xy_max_m_s2: Positive = 5.0
    integral_limit_m_s2: Positive = 4.0
    tilt_max_deg: Annotated[float, Field(gt=0.0, lt=90.0)] = 35.0
    thrust_min_fraction: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.1
    thrust_max_fraction: Annotated[float, Field(gt=0.0, le=1.0)] = 0.9
    att_roll_p: NonNegative = 4.0
    att_pitch_p: NonNegative = 4.0
    att_yaw_p: NonNegative = 2.0
    rate_max_deg_s: Positive = 60.0
    rate_p: NonNegative = 10.0
    rate_i: NonNegative = 2.0
    rate_d: NonNegative = 0.2
    rate_yaw_p: NonNegative = 4.0
    rate_yaw_i: NonNegative = 0.5
    rate_integral_limit: Positive = 2.0
    omega_min_rad_s: Positive = 60.0
    px4_rate: bool = False
    px4_rollrate_p: NonNegative = 0.15
    px4_rollrate_i: NonNegative = 0.2
    px4_rollrate_d: NonNegative = 0.003
    px4_rollrate_ff: NonNegative = 0.0
    px4_rollrate_k: Positive = 1.0
    px4_pitchrate_p: NonNegative = 0.15
    px4_pitchrate_i: NonNegative = 0.2
    px4_pitchrate_d: NonNegative = 0.003
    px4_pitchrate_ff: NonNegative = 0.0
    px4_pitchrate_k: Positive = 1.0
    px4_yawrate_p: NonNegative = 0.2
    px4_yawrate_i: NonNegative = 0.1
    px4_yawrate_d: NonNegative = 0.0
    px4_yawrate_ff: NonNegative = 0.0
    px4_yawrate_k: Positive = 1.0
    px4_rate_int_lim: tuple[NonNegative, NonNegative, NonNegative] = (0.3, 0.3, 0.3)

    def px4_rate_gains(self) -> dict[str, np.ndarray]:
        """PX4's rate gains per axis (roll, pitch, yaw): P, I, D already multiplied by K as
        PX4's mc_rate_control does, FF not."""
        axes = ("roll", "pitch", "yaw")
        k = np.array([getattr(self, f"px4_{a}rate_k") for a in axes])
        out = {n: np.array([getattr(self, f"px4_{a}rate_{n}") for a in axes])
               for n in ("p", "i", "d", "ff")}  # fmt: skip
        return {"p": k * out["p"], "i": k * out["i"], "d": k * out["d"], "ff": out["ff"]}


CASCADE_STATE_NAMES = (
    "vel_int_x", "vel_int_y", "vel_int_z", "v_prev_x", "v_prev_y", "v_prev_z",
    "rate_int_p", "rate_int_q", "rate_int_r", "w_prev_p", "w_prev_q", "w_prev_r",
)  # fmt: skip
CASCADE_OUTPUT_NAMES = ("omega_cmd", "state_next", "a_sp", "a_vc_i", "thrust_n", "q_sp",
                        "omega_sp", "saturated")  # fmt: skip


def _axis_clip(vec, limit):
    """Scale ``vec`` (SX) down to norm ``limit`` if longer."""
    norm = ca.sqrt(ca.dot(vec, vec) + 1e-12)
    return vec * ca.fmin(1.0, limit / norm)


def _dcm_to_quat(rot):
    """Quaternion (scalar first) of a rotation matrix (Shepperd's method, trace branch with
    fallbacks written with if_else so it compiles)."""
    tr = rot[0, 0] + rot[1, 1] + rot[2, 2]
    cands = []
    s0 = ca.sqrt(ca.fmax(1 + tr, 1e-12)) * 2
    cands.append(ca.vertcat(s0 / 4, (rot[2, 1] - rot[1, 2]) / s0,
                            (rot[0, 2] - rot[2, 0]) / s0, (rot[1, 0] - rot[0, 1]) / s0))
    s1 = ca.sqrt(ca.fmax(1 + rot[0, 0] - rot[1, 1] - rot[2, 2], 1e-12)) * 2
    cands.append(ca.vertcat((rot[2, 1] - rot[1, 2]) / s1, s1 / 4,
                            (rot[0, 1] + rot[1, 0]) / s1, (rot[0, 2] + rot[2, 0]) / s1))
    s2 = ca.sqrt(ca.fmax(1 + rot[1, 1] - rot[0, 0] - rot[2, 2], 1e-12)) * 2
    cands.append(ca.vertcat((rot[0, 2] - rot[2, 0]) / s2, (rot[0, 1] + rot[1, 0]) / s2,
                            s2 / 4, (rot[1, 2] + rot[2, 1]) / s2))
    s3 = ca.sqrt(ca.fmax(1 + rot[2, 2] - rot[0, 0] - rot[1, 1], 1e-12)) * 2
    cands.append(ca.vertcat((rot[1, 0] - rot[0, 1]) / s3, (rot[0, 2] + rot[2, 0]) / s3,
                            (rot[1, 2] + rot[2, 1]) / s3, s3 / 4))  # fmt: skip
    q = ca.if_else(tr > 0, cands[0], ca.if_else(
        ca.logic_and(rot[0, 0] > rot[1, 1], rot[0, 0] > rot[2, 2]), cands[1],
        ca.if_else(rot[1, 1] > rot[2, 2], cands[2], cands[3])))  # fmt: skip
    return q * ca.sign(q[0] + 1e-300)


def _quat_mul(a, b):
    return ca.vertcat(
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )


def _gain_vector(*values):
    """A column of gains: a constant when every entry is a number, else SX."""
    if all(isinstance(v, (int, float)) for v in values):
        return ca.DM(list(values))
    return ca.vertcat(*values)


def px4_torque_scale(e_matrix: np.ndarray, omega_max_rad_s: float) -> np.ndarray:
    """The torque (N m) of a unit normalised torque set point per axis (roll, pitch, yaw),
    as PX4's pseudo-inverse allocation defines it for rotors whose normalised command
    u = Omega^2 / Omega_max^2 in [0, 1] gives thrust in proportion: with B = E Omega_max^2
    (E: [T; tau] per Omega^2, 4 x n) and M = pinv(B), PX4 divides M's roll and pitch
    columns by s_rp = sqrt(max(|M_roll|^2, |M_pitch|^2) / (n / 2)) and its yaw column by
    s_y = max(M_yaw); a unit set point then asks for 1 / s of torque."""
    n = e_matrix.shape[1]
    mix = np.linalg.pinv(e_matrix * omega_max_rad_s**2)
    s_rp = math.sqrt(max(mix[:, 1] @ mix[:, 1], mix[:, 2] @ mix[:, 2]) / (n / 2))
    s_y = float(mix[:, 3].max())
    return np.array([1.0 / s_rp, 1.0 / s_rp, 1.0 / s_y])


def cascade_function(system: SystemParams, gains: CascadeGains, dt_s: float,
                     tunable: tuple[str, ...] = ()) -> ca.Function:  # fmt: skip
    """The cascade's tick as a CasADi Function.

    ``tunable``: names of :data:`TUNABLE_GAINS` taken from a last input ``gains`` (in that
    order) instead of ``gains``' values; without any, every gain is a constant.

    Inputs: ``state`` (12, :data:`CASCADE_STATE_NAMES`), ``r`` (NED m), ``v`` (NED m/s),
    ``q`` (measured attitude, body-to-NED quaternion), ``omega`` (body rad/s), ``r_sp``
    (NED m), ``v_ff`` (NED m/s, fed forward), ``a_extra`` (NED m/s^2, added to a_VC),
    ``u_ff`` (NED N, equilibrium force fed forward), ``yaw_sp`` (rad).
    Outputs (:data:`CASCADE_OUTPUT_NAMES`): ``omega_cmd`` (n, rad/s), ``state_next`` (12),
    ``a_sp`` (NED m/s^2, Eq. 43 after limits), ``a_vc_i`` (the velocity integral's
    contribution, NED m/s^2), ``thrust_n`` (T~, N), ``q_sp``, ``omega_sp`` (body rad/s),
    ``saturated`` (1 where a rotor command or the tilt limit was clipped, else 0: n + 1
    flags, the last the tilt).
    """
    veh = system.vehicle
    m = veh.mass_kg
    inertia = ca.DM(veh.inertia_body_kg_m2())
    geometry = multirotor_geometry(veh, system.rotor, system.propeller, system.cable)
    omega_max = system.rotor.max_speed_rad_s
    ref = hover_solution(200.0, 1.0, system.propeller, system.rotor)  # per unit density
    e_unit = effectiveness_matrix(geometry, ref.thrust / 200.0**2, ref.torque / 200.0**2)
    e_pinv_unit = ca.DM(np.linalg.pinv(e_unit))
    # collective thrust of every rotor at full speed, N per unit density
    t_max_unit = float(np.sum(-geometry.rotor_axes_b[:, 2])) * ref.thrust / 200.0**2 * omega_max**2

    st = ca.SX.sym("state", len(CASCADE_STATE_NAMES))
    r, v, q, w = (ca.SX.sym(n, k) for n, k in (("r", 3), ("v", 3), ("q", 4), ("omega", 3)))
    r_sp, v_ff, a_extra, u_ff = (ca.SX.sym(n, 3) for n in ("r_sp", "v_ff", "a_extra", "u_ff"))
    yaw_sp = ca.SX.sym("yaw_sp")
    vel_int, v_prev, rate_int, w_prev = st[0:3], st[3:6], st[6:9], st[9:12]
    unknown = sorted(set(tunable) - set(TUNABLE_GAINS))
    if unknown:
        raise ValueError(f"tunable gains {unknown}: must be among {TUNABLE_GAINS}")
    g_sym = ca.SX.sym("gains", len(tunable))
    g = {n: getattr(gains, n) for n in TUNABLE_GAINS} | {n: g_sym[k] for k, n in
                                                         enumerate(tunable)}  # fmt: skip

    # 1. position P with speed limits
    kp_pos = _gain_vector(g["pos_xy_p"], g["pos_xy_p"], gains.pos_z_p)
    v_sp = v_ff + kp_pos * (r_sp - r)
    v_xy = _axis_clip(v_sp[0:2], gains.speed_xy_max_m_s)
    v_sp = ca.vertcat(v_xy, ca.fmin(ca.fmax(v_sp[2], -gains.speed_z_max_m_s),
                                    gains.speed_z_max_m_s))  # fmt: skip
    # 2. velocity PID (derivative on the measurement)
    e_v = v_sp - v
    kv = _gain_vector(g["vel_xy_p"], g["vel_xy_p"], gains.vel_z_p)
    ki = _gain_vector(g["vel_xy_i"], g["vel_xy_i"], gains.vel_z_i)
    kd = _gain_vector(g["vel_xy_d"], g["vel_xy_d"], gains.vel_z_d)
    a_i = ki * vel_int
    a_vc = kv * e_v + a_i - kd * (v - v_prev) / dt_s
    # 3. Eq. 43 and the horizontal acceleration limit
    a_sp = a_vc + a_extra
    a_xy_norm = ca.sqrt(ca.dot(a_sp[0:2], a_sp[0:2]) + 1e-12)
    acc_sat = a_xy_norm > gains.acc_xy_max_m_s2
    a_sp = ca.vertcat(_axis_clip(a_sp[0:2], gains.acc_xy_max_m_s2), a_sp[2])
    # 4. thrust vector with tilt and thrust limits
    altitude = system.environment.ground_altitude_m - r[2]
    rho = isa_density_kg_m3(geopotential_altitude_m(altitude))
    t_max = gains.thrust_max_fraction * t_max_unit * rho
    f_sp = m * a_sp + u_ff
    f_up = ca.fmax(-f_sp[2], gains.thrust_min_fraction * t_max)  # upward component
    tan_max = np.tan(np.radians(gains.tilt_max_deg))
    f_h = f_sp[0:2]
    h_norm = ca.sqrt(ca.dot(f_h, f_h) + 1e-12)
    tilt_sat = h_norm > tan_max * f_up
    f_h = f_h * ca.fmin(1.0, tan_max * f_up / h_norm)
    f_lim = ca.vertcat(f_h, -f_up)
    thrust = ca.fmin(ca.sqrt(ca.dot(f_lim, f_lim)), t_max)
    # anti-windup: integrate only while the thrust vector is not limited, or when the
    # error unwinds the integral
    e_int = e_v * dt_s
    grow = e_int * vel_int >= 0  # per axis: the error would not unwind the integral
    limited = ca.logic_or(ca.logic_or(tilt_sat, acc_sat), thrust >= t_max)
    new_int = ca.if_else(ca.logic_and(limited, grow), vel_int, vel_int + e_int)
    if "vel_xy_i" in tunable:
        lim_xy = gains.integral_limit_m_s2 / ca.fmax(g["vel_xy_i"], 1e-9)
        lim_int = ca.vertcat(lim_xy, lim_xy,
                             gains.integral_limit_m_s2 / max(gains.vel_z_i, 1e-9))  # fmt: skip
    else:
        lim_int = ca.DM([gains.integral_limit_m_s2 / max(gains.vel_xy_i, 1e-9)] * 2
                        + [gains.integral_limit_m_s2 / max(gains.vel_z_i, 1e-9)])  # fmt: skip
    new_int = ca.fmin(ca.fmax(new_int, -lim_int), lim_int)
    # 5. attitude set point (bodyzToAttitude) and attitude P
    z_b = -f_lim / ca.sqrt(ca.dot(f_lim, f_lim))
    y_c = ca.vertcat(-ca.sin(yaw_sp), ca.cos(yaw_sp), 0)
    x_b = ca.cross(y_c, z_b)
    x_b = x_b / ca.sqrt(ca.dot(x_b, x_b))
    y_b = ca.cross(z_b, x_b)
    q_sp = _dcm_to_quat(ca.horzcat(x_b, y_b, z_b))
    q_conj = ca.vertcat(q[0], -q[1], -q[2], -q[3])
    q_err = _quat_mul(q_conj, q_sp)
    q_err = q_err * ca.sign(q_err[0] + 1e-300)
    k_att = ca.DM([gains.att_roll_p, gains.att_pitch_p, gains.att_yaw_p])
    w_sp = 2 * k_att * q_err[1:4]
    w_max = np.radians(gains.rate_max_deg_s)
    w_sp = ca.fmin(ca.fmax(w_sp, -w_max), w_max)
    # 6. rate PID
    e_w = w_sp - w
    if gains.px4_rate:
        k = gains.px4_rate_gains()
        torque_n = (ca.DM(k["p"]) * e_w + rate_int - ca.DM(k["d"]) * (w - w_prev) / dt_s
                    + ca.DM(k["ff"]) * w_sp)  # fmt: skip
        tau = ca.DM(px4_torque_scale(e_unit, omega_max)) * rho * torque_n
        i_factor = ca.fmax(0.0, 1.0 - (e_w / math.radians(400.0)) ** 2)
        lim = ca.DM(list(gains.px4_rate_int_lim))
        new_rate_int = ca.fmin(ca.fmax(rate_int + i_factor * ca.DM(k["i"]) * e_w * dt_s, -lim),
                               lim)  # fmt: skip
    else:
        kw = ca.DM([gains.rate_p, gains.rate_p, gains.rate_yaw_p])
        kwi = ca.DM([gains.rate_i, gains.rate_i, gains.rate_yaw_i])
        kwd = ca.DM([gains.rate_d, gains.rate_d, 0.0])
        alpha = kw * e_w + kwi * rate_int - kwd * (w - w_prev) / dt_s
        tau = inertia @ alpha + ca.cross(w, inertia @ w)
        new_rate_int = ca.fmin(ca.fmax(rate_int + e_w * dt_s, -gains.rate_integral_limit),
                               gains.rate_integral_limit)  # fmt: skip
    # 7. allocation with explicit saturation
    omega2 = (e_pinv_unit / rho) @ ca.vertcat(thrust, tau)
    lo, hi = gains.omega_min_rad_s**2, omega_max**2
    rotor_sat = ca.logic_or(omega2 < lo, omega2 > hi)
    omega_cmd = ca.sqrt(ca.fmin(ca.fmax(omega2, lo), hi))

    state_next = ca.vertcat(new_int, v, new_rate_int, w)
    ins = [st, r, v, q, w, r_sp, v_ff, a_extra, u_ff, yaw_sp]
    names = ["state", "r", "v", "q", "omega", "r_sp", "v_ff", "a_extra", "u_ff", "yaw_sp"]
    if tunable:
        ins, names = ins + [g_sym], names + ["gains"]
    outs = [omega_cmd, state_next, a_sp, a_i, thrust, q_sp, w_sp,
            ca.vertcat(rotor_sat, tilt_sat)]  # fmt: skip
    return ca.Function("cascade", ins, outs, names, list(CASCADE_OUTPUT_NAMES))


_CASCADE_INPUTS = Layout.of(("r", 3), ("v", 3), ("q", 4), ("omega", 3), ("r_sp", 3), ("v_ff", 3),
                            ("a_extra", 3), ("u_ff", 3), ("yaw_sp", 1))


def _cascade_outputs(n_rotors: int) -> Layout:
    return Layout.of(("omega_cmd", n_rotors), ("a_sp", 3), ("a_vc_i", 3), ("thrust_n", 1),
                     ("q_sp", 4), ("omega_sp", 3), ("saturated", n_rotors + 1))


def cascade_component(system: SystemParams, gains: CascadeGains, dt_s: float,
                      tunable: tuple[str, ...] = ()) -> Component:  # fmt: skip
    """:func:`cascade_function` as a flight-software component: state
    :data:`CASCADE_STATE_NAMES` (one field ``state``), the same inputs and outputs by name
    (``state_next`` is the component's next state). Its gains are constants of the build,
    except the ``tunable`` ones: the component's parameters, by name."""
    fn = cascade_function(system, gains, dt_s, tunable)

    def body(s, u, p):
        extra = [ca.vertcat(*(p[n] for n in tunable))] if tunable else []
        res = fn(s["state"], *(u[n] for n in _CASCADE_INPUTS.names), *extra)
        out = dict(zip(CASCADE_OUTPUT_NAMES, res, strict=True))
        return {"state": out.pop("state_next")}, out

    return Component.define("cascade", state=Layout.of(("state", len(CASCADE_STATE_NAMES))),
                            inputs=_CASCADE_INPUTS,
                            outputs=_cascade_outputs(fn.numel_out(0)),
                            params=Layout.of(*((n, 1) for n in tunable)), body=body)  # fmt: skip


@dataclass
class CascadeController:
    """Plain-Python use of :func:`cascade_function`: ``reset()``, then ``step(...)`` once per
    tick returns the n motor commands (rad/s); the last outputs stay in ``last``."""

    system: SystemParams
    gains: CascadeGains
    dt_s: float = 0.01

    def __post_init__(self) -> None:
        self.function = cascade_function(self.system, self.gains, self.dt_s)
        self.reset()

    def reset(self, v0_ned_m_s=(0.0, 0.0, 0.0), omega0_b_rad_s=(0.0, 0.0, 0.0),
              vel_integral=(0.0, 0.0, 0.0)) -> None:  # fmt: skip
        self.state = np.concatenate([vel_integral, v0_ned_m_s, np.zeros(3), omega0_b_rad_s])
        self.last: dict[str, np.ndarray] = {}

    def step(self, r, v, q, omega, r_sp, v_ff=(0, 0, 0), a_extra=(0, 0, 0),
             u_ff=(0, 0, 0), yaw_sp=0.0) -> np.ndarray:  # fmt: skip
        res = self.function(self.state, r, v, q, omega, r_sp, v_ff, a_extra, u_ff, yaw_sp)
        self.last = {n: np.array(x).ravel() for n, x in zip(CASCADE_OUTPUT_NAMES, res,
                                                               strict=True)}  # fmt: skip
        self.state = self.last["state_next"]
        return self.last["omega_cmd"]

