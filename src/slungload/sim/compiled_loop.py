"""The closed loop of :mod:`slungload.sim.runner`, compiled: one C call per 100 Hz tick.

:func:`run_compiled` runs the same closed loop as :func:`~slungload.sim.runner.run_scenario`
(same arguments, same :class:`~slungload.sim.runner.RunResult`, same ``series`` and
indicators) with the whole tick - plant outputs, sensors, the t_d delay lines, Eq. 38 and
the FGDF, Theorem 1 and its low-pass filter, collision avoidance, payload control (both
laws), both set-point generators, both cascades, force reconstruction, the reference and
the injected disturbances, then the plant's five RK4 steps - in ONE CasADi Function
(DESIGN section 6)::

    closed_loop_tick(X, noise_k, wind_k, t_k, p) -> (X_next, log_k, monitor)

``X`` (:attr:`ClosedLoop.state_slices`) holds the plant state, the rotors' warm-started
inflow, the held motor command, agent 1's shaft energy so far, the cables' last taut
flags, the delay lines (shift registers, with a "first push" flag: a delay line returns
its first value until it has been pushed ``n`` times), both cascades' states, both
set-point generators', the FGDF prior (x-, E- row-major), the reconstructed inputs
u^_1, u^_2 and the low-pass filtered mass. ``noise_k`` (30) is the tick's pre-drawn sensor
noise (attitude, rate, accelerometer, position, velocity; agent; axis), ``wind_k`` (3) the
tick's wind, ``t_k`` = k dt. ``p`` (:attr:`ClosedLoop.param_slices`) starts with the
plant's [m_l, L, K, C] and holds every scenario number of the flight software (formation,
gains of Eqs. 44-47, FGDF matrices, Eq. 38's alpha_1, beta_1, Theorem 1's constants,
set-point generator limits, the reference segments and the disturbance windows, padded
to :data:`MAX_SEGMENTS` and :data:`MAX_DISTURBANCES`) and switches (filter present, PC on,
PC law, smoothing on), so one compiled library serves every scenario of a given system,
cascade gains and delay. ``log_k`` is the row of :data:`LOG_FIELDS`; ``monitor`` the
plant's :data:`~slungload.model.plant.MONITOR_NAMES` after the tick, plus an alarm flag
(1 when any of :class:`~slungload.model.simulator.PlantSimulator`'s checks might fire:
the Python loop then runs them exactly, with the same messages).

The function is compiled once through :func:`~slungload.core.codegen.compile_function`
(content-hashed disk cache) and kept in memory per build key; the run loop only copies
the tick's noise, wind and time into the bound input buffers, calls, and copies X_next
and the log row (no numpy <-> DM conversion).

Agreement with :func:`run_scenario`: the same arithmetic in the same order, so the two
differ only where NumPy's BLAS or SIMD functions round differently from the C library
(an ulp here and there). Without payload control the plant states agree bit for bit; with
it those ulps reach the plant through the FGDF and stay at round-off level (5 s of Case 2:
1e-15 rad in zeta, 3e-14 m in positions; see tests/test_compiled_loop.py). Speed (one
core, cache warm): about 15 us a tick, over 500 times real time for the whole run.
"""

from __future__ import annotations

import json
import math
import time
from collections import deque
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from slungload.control.cascade import CASCADE_STATE_NAMES, CascadeGains, cascade_function
from slungload.control.setpoint import SetpointSmoother
from slungload.estimation.payload_mass import mass_quadratic
from slungload.core.codegen import BufferedCall, CompiledFunction, compile_function
from slungload.model.multirotor import N_ROTORS
from slungload.model.plant import (
    MONITOR_NAMES,
    PAYLOAD_R,
    STATE_SIZE,
    Plant,
    build_plant,
    plant_parameters,
    vehicle_slices,
)
from slungload.model.rotation import euler_to_dcm, euler_to_quat, quat_to_dcm
from slungload.model.simulator import (
    MAX_SLACK_SWITCHES_PER_S,
    MAX_STRETCH_FRACTION,
    MAX_SWING_DEG,
    MAX_TILT_DEG,
    SimulationDiverged,
    chatter,
    divergence,
    nonfinite_inputs,
)
from slungload.model.trim import trim
from slungload.sim.runner import RunResult, finish_run, prepare_run, smoother_settings
from slungload.sim.scenario import Scenario

__all__ = [
    "LOG_FIELDS",
    "MAX_SEGMENTS",
    "MAX_DISTURBANCES",
    "ClosedLoop",
    "build_closed_loop",
    "clear_build_cache",
    "run_compiled",
]

MAX_SEGMENTS = 4
"""Reference segments the compiled tick takes (more: a larger build)."""
MAX_DISTURBANCES = 4
"""Acceleration disturbances the compiled tick takes (more: a larger build)."""
DEFAULT_FLAGS = ("-O3",)


LOG_FIELDS: tuple[tuple[str, int], ...] = (
    ("t_s", 1), ("zeta_rad", 1), ("zeta_dot_rad_s", 1), ("zeta_m_rad", 1),
    ("zeta_hat_rad", 1), ("zeta_dot_hat_rad_s", 1), ("trace_E", 1), ("e_r", 1),
    ("e_rs", 1), ("gamma_error_m", 1), ("mass_estimate_kg", 1), ("power_1_w", 1),
    ("energy_1_j", 1), ("r1_ned_m", 3), ("r2_ned_m", 3), ("tension_n", 2),
    ("u_hat_1_n", 3), ("u_true_1_n", 3), ("eta_1_rad", 3), ("f_c_hat_1_n", 3),
    ("f_c_true_1_n", 3), ("f_d_hat_1_n", 3), ("f_d_true_1_n", 3),
)  # fmt: skip
"""The log row: (series name, width), in the order of ``run_scenario``'s series."""

_NOISE_KINDS = ("attitude_rad", "rate_rad_s", "acc_m_s2", "position_m", "velocity_m_s")
NOISE_SIZE = len(_NOISE_KINDS) * 2 * 3


class _Layout:
    """Named slices of a flat vector."""

    def __init__(self, fields) -> None:
        self.slices: dict[str, slice] = {}
        start = 0
        for name, size in fields:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]


def _state_layout(delay: int) -> _Layout:
    nc = len(CASCADE_STATE_NAMES)
    return _Layout([
        ("x", STATE_SIZE), ("lam", 2 * N_ROTORS), ("u_prev", 2 * N_ROTORS), ("energy", 1),
        ("taut_prev", 2),
        # from here on: the flight software's state (the tick's first output block)
        ("first", 1), ("cascade_1", nc), ("cascade_2", nc), ("smoother_1", 6),
        ("smoother_2", 6), ("x_prior", 2), ("E_prior", 4), ("u_hat_1", 3), ("u_hat_2", 3),
        ("mass_lp", 1), ("delay_to_agent1", 6 * delay), ("delay_own1", 9 * delay),
        ("delay_to_agent2", 5 * delay),
    ])  # fmt: skip


_FSW_FIRST = "first"


def _param_layout() -> _Layout:
    return _Layout([
        ("plant", 4), ("g_fc", 1), ("u_ff", 6), ("yaw", 2), ("has_fgdf", 1), ("pc_on", 1),
        ("pc_feedforward", 1), ("smooth", 1), ("phi", 4), ("psi", 12), ("r_star", 1),
        ("beta", 1), ("alpha1", 18), ("beta1", 18), ("x_h_bar", 3), ("zeta_gain", 1),
        ("gamma_bar", 3), ("offset_1", 3), ("offset_2", 3), ("r_sph2", 1), ("k_cac", 1),
        ("k_p", 1), ("k_d", 1), ("sm_w2", 1), ("sm_2w", 1), ("sm_acc_xy", 1),
        ("sm_speed_xy", 1), ("sm_acc_z", 1), ("sm_speed_z", 1), ("sm_dt", 1),
        ("mass_m", 1), ("mass_neg_m", 1), ("mass_mg", 1), ("mass_neg_g", 1),
        ("mass_g2_4", 1), ("mass_span_ratio", 1), ("mass_gx", 1), ("mass_gy", 1),
        ("mass_root", 1), ("mass_lp_gain", 1),
        ("seg_start", MAX_SEGMENTS), ("seg_r0", 3 * MAX_SEGMENTS), ("seg_v", 3 * MAX_SEGMENTS),
        ("dist_agent1", MAX_DISTURBANCES), ("dist_agent2", MAX_DISTURBANCES),
        ("dist_start", MAX_DISTURBANCES), ("dist_end", MAX_DISTURBANCES),
        ("dist_a", 3 * MAX_DISTURBANCES),
        ("lim_swing", 1), ("lim_tilt_cos", 1), ("lim_stretch", 1),
    ])  # fmt: skip


_LOG = _Layout(LOG_FIELDS)
_NEEDED_OUTPUTS = ("eta_1", "eta_2", "r_1", "r_2", "v_1", "v_2", "omega_b_1", "omega_b_2",
                   "specific_force_computer_b_1", "specific_force_computer_b_2", "zeta",
                   "zeta_dot", "tension_1", "tension_2", "agent_power_1", "accel_ned_1",
                   "gravity_1", "thrust_1")  # fmt: skip


# --------------------------------------------------------------------------- CasADi pieces
def _finite(x):
    return ca.fabs(x) < ca.inf


def _clip(x, lo, hi):
    """np.clip (min(max(x, lo), hi))."""
    return ca.fmin(ca.fmax(x, lo), hi)


def _x_h(r1, r2):
    """payload_pd.x_h with NumPy's hypot."""
    d = r1 - r2
    return ca.vertcat(d[1], -d[0], 0) / ca.hypot(d[0], d[1])


def _sum8(v):
    """NumPy's pairwise sum of 8 entries: ((v0+v1)+(v2+v3))+((v4+v5)+(v6+v7))."""
    return ((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]))


def _smoother_step(r, v, r_t, v_t, extra, pp):
    """SetpointSmoother.step (the same clipping order); returns (r, v, a)."""
    a = pp("sm_w2") * (r_t - r) + pp("sm_2w") * (v_t - v)
    a_xy = ca.hypot(a[0], a[1])
    acc_xy, acc_z = pp("sm_acc_xy"), pp("sm_acc_z")
    scale = acc_xy / a_xy
    a = ca.vertcat(ca.if_else(a_xy > acc_xy, a[0:2] * scale, a[0:2]),
                   _clip(a[2], -acc_z, acc_z))  # fmt: skip
    a = a + extra
    dt = pp("sm_dt")
    v_new = v + a * dt
    v_xy = ca.hypot(v_new[0], v_new[1])
    speed_xy, speed_z = pp("sm_speed_xy"), pp("sm_speed_z")
    scale = speed_xy / v_xy
    v_new = ca.vertcat(ca.if_else(v_xy > speed_xy, v_new[0:2] * scale, v_new[0:2]),
                       _clip(v_new[2], -speed_z, speed_z))  # fmt: skip
    a_out = (v_new - v) / dt
    r_new = r + v_new * dt
    return r_new, v_new, a_out


def _cac_gradient(gamma, gamma_bar, r_sph2):
    """potential_gradient (Eq. 46)."""
    e = gamma_bar - gamma
    n = ca.dot(e, e)
    d = ca.dot(gamma, gamma) - r_sph2
    return -e * n / d**2 - gamma * n**2 / d**3


def _delay_push(buf, value, first, n: int):
    """DelayLine.push on a shift register ``buf`` (n values, oldest first): (out, buf_next)."""
    if n == 0:
        return value, buf
    w = value.numel()
    out = ca.if_else(first, value, buf[0:w])
    nxt = ca.if_else(first, ca.repmat(value, n, 1), ca.vertcat(buf[w:], value))
    return out, nxt


def _flight_software(plant: Plant, casc: ca.Function, sl: _Layout, pl: _Layout,
                     delay: int) -> ca.Function:  # fmt: skip
    """SX Function (X, noise, wind, t, p) -> (u_cmd, flight-software state next, log row):
    everything of a tick before the plant's step."""
    X = ca.SX.sym("X", sl.size)
    noise = ca.SX.sym("noise", NOISE_SIZE)
    wind = ca.SX.sym("wind", 3)
    t = ca.SX.sym("t")
    P = ca.SX.sym("p", pl.size)

    def xs(name):
        return X[sl[name]]

    def pp(name):
        return P[pl[name]]

    def mat(name, rows):
        return ca.reshape(pp(name), -1, rows).T  # stored row-major

    x = xs("x")
    y_all = plant.outputs(x, xs("u_prev"), wind, pp("plant"))

    def y(name):
        return y_all[plant.output_slices[name]]

    def nz(kind, agent):
        o = (_NOISE_KINDS.index(kind) * 2 + agent - 1) * 3
        return noise[o : o + 3]

    meas = []
    for i in (1, 2):
        eta = y(f"eta_{i}") + nz("attitude_rad", i)
        meas.append({
            "r": y(f"r_{i}") + nz("position_m", i),
            "v": y(f"v_{i}") + nz("velocity_m_s", i),
            "eta": eta,
            "q": euler_to_quat(eta),
            "omega": y(f"omega_b_{i}") + nz("rate_rad_s", i),
            "f": y(f"specific_force_computer_b_{i}") + nz("acc_m_s2", i),
        })  # fmt: skip
    m1, m2 = meas
    # the reference r_r(t), v_r(t): piecewise linear, the last segment started wins
    starts, r0s, vs = pp("seg_start"), pp("seg_r0"), pp("seg_v")
    r_r = r0s[0:3] + vs[0:3] * (t - starts[0])
    v_r = vs[0:3]
    for s in range(1, MAX_SEGMENTS):
        on = t >= starts[s]
        r_r = ca.if_else(on, r0s[3 * s : 3 * s + 3] + vs[3 * s : 3 * s + 3] * (t - starts[s]),
                         r_r)  # fmt: skip
        v_r = ca.if_else(on, vs[3 * s : 3 * s + 3], v_r)
    first = xs("first")
    u_hat_prev = [xs("u_hat_1"), xs("u_hat_2")]
    # exchange (Fig. 3), t_d late
    rx1, dl_a1 = _delay_push(xs("delay_to_agent1"), ca.vertcat(m2["r"], u_hat_prev[1]),
                             first, delay)  # fmt: skip
    r2_rx, u2_rx = rx1[0:3], rx1[3:6]
    a1_ned = euler_to_dcm(m1["eta"]) @ m1["f"] + ca.vertcat(0, 0, pp("g_fc"))
    own, dl_own = _delay_push(xs("delay_own1"), ca.vertcat(a1_ned, m1["r"], u_hat_prev[0]),
                              first, delay)  # fmt: skip
    a1_d, r1_d, u1_d = own[0:3], own[3:6], own[6:9]
    # Eq. 38 and the FGDF (update with zeta_m, then predict with [u1; u2])
    has_fgdf = pp("has_fgdf")
    u_both = ca.vertcat(u1_d, u2_rx)
    residual = a1_d - mat("alpha1", 3) @ ca.vertcat(r1_d, r2_rx) - mat("beta1", 3) @ u_both
    prod = pp("x_h_bar") * residual
    zeta_m_f = pp("zeta_gain") * (prod[0] + prod[1] + prod[2])
    xp, e_prior = xs("x_prior"), ca.reshape(xs("E_prior"), 2, 2).T
    c = e_prior[:, 0]
    s_inn = c[0] + pp("r_star")
    gain = c / s_inn
    x_upd = xp + gain * (zeta_m_f - xp[0])
    e_upd = e_prior - ca.mtimes(c, c.T) / s_inn
    z_ok = _finite(zeta_m_f)
    x_hat_f = ca.if_else(z_ok, x_upd, xp)
    e_post = ca.if_else(z_ok, e_upd, e_prior)
    phi = mat("phi", 2)
    xp_next_f = phi @ x_hat_f + mat("psi", 2) @ u_both
    e_pred = ca.mtimes(ca.mtimes(phi, e_post), phi.T)
    e_pred = 0.5 * (e_pred + e_pred.T) / pp("beta")
    nan = ca.SX(math.nan)
    zeta_m = ca.if_else(has_fgdf, zeta_m_f, nan)
    x_hat = ca.if_else(has_fgdf, x_hat_f, ca.SX.zeros(2))
    trace_e = ca.if_else(has_fgdf, e_post[0, 0] + e_post[1, 1], nan)
    xp_next = ca.if_else(has_fgdf, xp_next_f, xp)
    ep_next = ca.if_else(has_fgdf, ca.reshape(e_pred.T, 4, 1), xs("E_prior"))
    rx2, dl_a2 = _delay_push(xs("delay_to_agent2"), ca.vertcat(x_hat, m1["r"]), first, delay)
    x_hat_rx, r1_rx = rx2[0:2], rx2[2:5]
    # collision avoidance (law "descent"), agent 1's and agent 2's views
    gamma_bar, r_sph2, k_cac = pp("gamma_bar"), pp("r_sph2"), pp("k_cac")
    cac1 = k_cac * _cac_gradient(m1["r"] - r2_rx, gamma_bar, r_sph2)
    cac2 = -(k_cac * _cac_gradient(r1_rx - m2["r"], gamma_bar, r_sph2))
    # payload control (Eq. 47)
    pc_on, ff_law = pp("pc_on"), pp("pc_feedforward")
    kp, kd = pp("k_p"), pp("k_d")
    zero3 = ca.SX.zeros(3)
    pc1 = ca.if_else(pc_on, (kp * x_hat[0] + kd * x_hat[1]) * _x_h(m1["r"], r2_rx), zero3)
    pc2 = ca.if_else(pc_on, (kp * x_hat_rx[0] + kd * x_hat_rx[1]) * _x_h(r1_rx, m2["r"]),
                     zero3)  # fmt: skip
    # disturbances (closed windows)
    dists = []
    for agent in (1, 2):
        total = None
        for j in range(MAX_DISTURBANCES):
            on = ca.logic_and(ca.logic_and(pp(f"dist_agent{agent}")[j] != 0,
                                           t >= pp("dist_start")[j]), t <= pp("dist_end")[j])
            term = ca.if_else(on, pp("dist_a")[3 * j : 3 * j + 3], zero3)
            total = term if total is None else total + term
        dists.append(total)
    # set points and both cascades
    smooth = pp("smooth")
    cmds, u_hats, casc_next, sm_next, a_vc_i = [], [], [], [], []
    for j, (ms, cac, pc) in enumerate(zip(meas, (cac1, cac2), (pc1, pc2), strict=True)):
        agent = j + 1
        sm = xs(f"smoother_{agent}")
        through = ca.if_else(ff_law, pc, zero3)
        r_sm, v_sm, a_sm = _smoother_step(sm[0:3], sm[3:6], r_r, v_r, through, pp)
        r_s = ca.if_else(smooth, r_sm, r_r)
        v_s = ca.if_else(smooth, v_sm, v_r)
        a_ff = ca.if_else(smooth, a_sm, zero3)
        pc_direct = ca.if_else(ff_law, zero3, pc)
        a_extra = a_ff + cac + pc_direct + dists[j]
        r_sp = r_s + pp(f"offset_{agent}")
        res = casc(xs(f"cascade_{agent}"), ms["r"], ms["v"], ms["q"], ms["omega"], r_sp, v_s,
                   a_extra, pp("u_ff")[3 * j : 3 * j + 3], pp("yaw")[j])  # fmt: skip
        omega_cmd, state_next, _, a_i, thrust = res[0], res[1], res[2], res[3], res[4]
        cmds.append(omega_cmd)
        casc_next.append(state_next)
        sm_next.append(ca.if_else(smooth, ca.vertcat(r_sm, v_sm), sm))
        a_vc_i.append(a_i)
        u_hats.append(euler_to_dcm(ms["eta"]) @ ca.vertcat(0, 0, -thrust)
                      + pp("mass_neg_m") * a_i)  # fmt: skip
    # Theorem 1 on agent 1 (the "+" root), low-pass filtered
    f_d1 = pp("mass_neg_m") * a_vc_i[0]
    alpha = ca.acos(_clip(ca.cos(m1["eta"][0]) * ca.cos(m1["eta"][1]), -1.0, 1.0))
    t2 = ca.tan(alpha) ** 2
    fx, fy, fz = f_d1[0], f_d1[1], f_d1[2]
    fzmg = fz + pp("mass_mg")
    qa = pp("mass_g2_4") * (pp("mass_span_ratio") - t2)
    qb = pp("mass_neg_g") * ((fx * pp("mass_gx") + fy * pp("mass_gy")) / pp("mass_root")
                             + fzmg * t2)  # fmt: skip
    qc = fx**2 + fy**2 - fzmg**2 * t2
    disc = qb**2 - 4 * qa * qc
    root = (-qb + ca.sqrt(disc)) / (2 * qa)
    lp = xs("mass_lp")
    lp_next = ca.if_else(_finite(root), ca.if_else(_finite(lp), lp + pp("mass_lp_gain") * (
        root - lp), root), lp)  # fmt: skip
    u_cmd = ca.vertcat(*cmds)
    # the log row: the state this tick's decisions were made on
    d1, d2 = pp("offset_1"), pp("offset_2")
    delta1, delta2 = d1 - (y("r_1") - r_r), d2 - (y("r_2") - r_r)
    eps1, eps2 = v_r - y("v_1"), v_r - y("v_2")
    e_r = ca.norm_2(ca.vertcat(delta1, eps1, delta2, eps2))
    e_rs = ca.norm_2(ca.vertcat(eps1, eps2))
    gamma_error = ca.norm_2(gamma_bar - (y("r_1") - y("r_2")))
    m = pp("mass_m")
    sl1 = vehicle_slices(1)
    hook = x[sl1["r"]] + quat_to_dcm(x[sl1["q"]]) @ ca.DM(plant.geometry.hook_b)
    cvec = x[PAYLOAD_R] - hook
    f_cable = y("tension_1") * cvec / ca.norm_2(cvec)
    u_true = m * y("accel_ned_1") - m * ca.vertcat(0, 0, y("gravity_1")) - f_cable
    f_c_true = euler_to_dcm(y("eta_1")) @ ca.vertcat(0, 0, -_sum8(y("thrust_1")))
    row = {
        "t_s": t, "zeta_rad": y("zeta"), "zeta_dot_rad_s": y("zeta_dot"), "zeta_m_rad": zeta_m,
        "zeta_hat_rad": x_hat[0], "zeta_dot_hat_rad_s": x_hat[1], "trace_E": trace_e,
        "e_r": e_r, "e_rs": e_rs, "gamma_error_m": gamma_error, "mass_estimate_kg": lp_next,
        "power_1_w": y("agent_power_1"), "energy_1_j": xs("energy"), "r1_ned_m": y("r_1"),
        "r2_ned_m": y("r_2"), "tension_n": ca.vertcat(y("tension_1"), y("tension_2")),
        "u_hat_1_n": u_hats[0], "u_true_1_n": u_true, "eta_1_rad": y("eta_1"),
        "f_c_hat_1_n": u_hats[0] - f_d1, "f_c_true_1_n": f_c_true, "f_d_hat_1_n": f_d1,
        "f_d_true_1_n": u_true - f_c_true,
    }  # fmt: skip
    log_row = ca.vertcat(*[row[name] for name, _ in LOG_FIELDS])
    fsw_next = {
        "first": ca.SX(0.0), "cascade_1": casc_next[0], "cascade_2": casc_next[1],
        "smoother_1": sm_next[0], "smoother_2": sm_next[1], "x_prior": xp_next,
        "E_prior": ep_next, "u_hat_1": u_hats[0], "u_hat_2": u_hats[1], "mass_lp": lp_next,
        "delay_to_agent1": dl_a1, "delay_own1": dl_own, "delay_to_agent2": dl_a2,
    }  # fmt: skip
    names = list(sl.slices)
    fsw_names = names[names.index(_FSW_FIRST):]
    s_next = ca.vertcat(*[fsw_next[n] for n in fsw_names])
    return ca.Function("closed_loop_fsw", [X, noise, wind, t, P], [u_cmd, s_next, log_row],
                       ["X", "noise_k", "wind_k", "t_k", "p"], ["u_cmd", "S_next", "log_k"])


def _tick_function(plant: Plant, fsw: ca.Function, sl: _Layout, pl: _Layout) -> ca.Function:
    """MX Function closed_loop_tick(X, noise_k, wind_k, t_k, p) -> (X_next, log_k, monitor)."""
    X = ca.MX.sym("X", sl.size)
    noise = ca.MX.sym("noise_k", NOISE_SIZE)
    wind = ca.MX.sym("wind_k", 3)
    t = ca.MX.sym("t_k")
    P = ca.MX.sym("p", pl.size)
    u_cmd, s_next, log_row = fsw(X, noise, wind, t, P)
    p_plant = P[pl["plant"]]
    x_next, energy, lam_next, mon = plant.tick(X[sl["x"]], u_cmd, wind, p_plant, X[sl["lam"]])
    energy_next = X[sl["energy"]] + energy[0]
    taut = ca.vertcat(mon[1] > 0, mon[2] > 0)
    prev = X[sl["taut_prev"]]
    switched = ca.logic_and(prev[0] >= 0, ca.logic_or(taut[0] != prev[0], taut[1] != prev[1]))
    limit = P[pl["lim_stretch"]] * p_plant[1]
    bad = [ca.logic_not(_finite(ca.sum1(u_cmd))), ca.logic_not(_finite(ca.sum1(wind))),
           ca.logic_not(_finite(mon[5])), ca.fabs(mon[0]) > P[pl["lim_swing"]],
           mon[3] < P[pl["lim_tilt_cos"]], mon[4] < P[pl["lim_tilt_cos"]], mon[1] > limit,
           mon[2] > limit, switched]  # fmt: skip
    alarm = bad[0]
    for b in bad[1:]:
        alarm = ca.logic_or(alarm, b)
    x_out = ca.vertcat(x_next, lam_next, u_cmd, energy_next, taut, s_next)
    return ca.Function("closed_loop_tick", [X, noise, wind, t, P],
                       [x_out, log_row, ca.vertcat(mon, alarm)],
                       ["X", "noise_k", "wind_k", "t_k", "p"], ["X_next", "log_k", "monitor"])


# --------------------------------------------------------------------------- the build
@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A built (and compiled) closed-loop tick for one system, cascade gains, dt and delay.

    ``function`` is the CasADi closed_loop_tick (uncompiled); ``compiled`` what
    :func:`compile_function` returned (``compiled.function`` is the one to call;
    ``from_cache``, ``compile_time_s``, ``codegen_time_s`` say how it was obtained);
    ``plant`` the plant it was built with; ``state_slices``, ``param_slices`` name the
    entries of X and p; ``delay`` the delay lines' length in ticks.
    """

    plant: Plant
    function: ca.Function
    compiled: CompiledFunction
    state_slices: dict[str, slice]
    param_slices: dict[str, slice]
    delay: int
    build_time_s: float
    trims: dict = field(default_factory=dict, repr=False)

    def trim(self, r1_ned_m, r2_ned_m, yaw_rad, wind_ned_m_s, p):
        """:func:`~slungload.model.trim.trim` of the plant with plant parameters ``p``,
        memoised (it is deterministic; the caller must not modify the result)."""
        key = tuple(np.concatenate([np.ravel(r1_ned_m), np.ravel(r2_ned_m), np.ravel(yaw_rad),
                                    np.ravel(wind_ned_m_s), np.ravel(p)]).astype(float).tolist())
        hit = self.trims.get(key)
        if hit is None:
            if len(self.trims) >= 64:
                self.trims.clear()
            hit = trim(self.plant, r1_ned_m, r2_ned_m, yaw_rad=yaw_rad,
                       wind_ned_m_s=wind_ned_m_s, p=p)  # fmt: skip
            self.trims[key] = hit
        return hit

    @property
    def state_size(self) -> int:
        return self.function.numel_in(0)

    @property
    def param_size(self) -> int:
        return self.function.numel_in(4)


_BUILDS: dict[tuple, ClosedLoop] = {}


def clear_build_cache() -> None:
    """Forget the closed loops built in this process (the compiled libraries stay on disk)."""
    _BUILDS.clear()


def _build_key(system) -> str:
    """The system without what the tick takes as inputs or parameters (payload mass,
    cable length, stiffness and damping: p; the wind: an input), so that sweeps over them
    reuse one build."""
    d = system.model_dump(mode="json")
    d["payload"].pop("mass_kg")
    for k in ("length_m", "stiffness_n_m", "damping_n_s_m"):
        d["cable"].pop(k)
    for k in ("wind_ned_m_s", "turbulence", "turbulence_intensity_m_s", "turbulence_seed"):
        d["environment"].pop(k)
    return json.dumps(d, sort_keys=True)


def build_closed_loop(scenario: Scenario, gains: CascadeGains | None = None, *,
                      flags=DEFAULT_FLAGS, compiled: bool = True) -> ClosedLoop:  # fmt: skip
    """The closed-loop tick for ``scenario``'s system, ``gains`` and sampling (memoised in
    this process; compiled through the disk cache of :func:`compile_function`).

    Everything else of the scenario (formation, reference, disturbances, estimator, PC,
    set-point generator) is a parameter of the tick, filled in by :func:`run_compiled`.
    """
    gains = gains or CascadeGains()
    if len(scenario.reference.segments) > MAX_SEGMENTS:
        raise ValueError(f"{len(scenario.reference.segments)} reference segments: the compiled "
                         f"loop takes at most {MAX_SEGMENTS}")  # fmt: skip
    if len(scenario.disturbances) > MAX_DISTURBANCES:
        raise ValueError(f"{len(scenario.disturbances)} disturbances: the compiled loop takes "
                         f"at most {MAX_DISTURBANCES}")  # fmt: skip
    dt = scenario.sensors.dt_s
    delay = scenario.sensors.delay_samples
    key = (_build_key(scenario.system), gains.model_dump_json(), dt, delay, tuple(flags),
           compiled)  # fmt: skip
    hit = _BUILDS.get(key)
    if hit is not None:
        return hit
    t0 = time.perf_counter()
    plant = build_plant(scenario.system)
    sl, pl = _state_layout(delay), _param_layout()
    casc = cascade_function(scenario.system, gains, dt)
    fsw = _flight_software(plant, casc, sl, pl, delay)
    fn = _tick_function(plant, fsw, sl, pl)
    build_time = time.perf_counter() - t0
    if compiled:
        info = compile_function(fn, flags=flags)
    else:
        info = CompiledFunction(fn, None, False, False, 0.0, 0.0, None)
    loop = ClosedLoop(plant, fn, info, dict(sl.slices), dict(pl.slices), delay, build_time)
    _BUILDS[key] = loop
    return loop


# --------------------------------------------------------------------------- the run
def _fill(vec: np.ndarray, slices: dict[str, slice], name: str, value) -> None:
    vec[slices[name]] = np.asarray(value, float).ravel()


def run_compiled(
    scenario: Scenario,
    payload_control: bool | None = None,
    *,
    seed: int | None = None,
    gains: CascadeGains | None = None,
    smoother: SetpointSmoother | None = None,
    pc_law: str = "paper",
    feedforward_payload_kg: float | None = None,
    duration_s: float | None = None,
    progress=None,
) -> RunResult:
    """:func:`~slungload.sim.runner.run_scenario`, compiled: the same arguments and result
    (see there), one call of the compiled closed-loop tick per 10 ms."""
    sysp = scenario.system
    est = scenario.estimation
    gains = gains or CascadeGains()
    loop = build_closed_loop(scenario, gains)
    plant = loop.plant
    p = plant_parameters(sysp)
    setup = prepare_run(scenario, plant, loop.trim, payload_control, seed=seed,
                        duration_s=duration_s, pc_law=pc_law, smoother=smoother,
                        feedforward_payload_kg=feedforward_payload_kg)  # fmt: skip
    pc, seed, n, dt = setup.pc, setup.seed, setup.n, setup.dt_s
    x, trimmed, yaw, g_fc = setup.x0, setup.trimmed, setup.yaw_rad, setup.g_fc
    m_ff, u_ff = setup.m_ff, setup.u_ff
    m = sysp.vehicle.mass_kg
    cable_length = sysp.cable.length_m
    gamma_bar = scenario.formation.gamma_bar
    wind = np.asarray(sysp.environment.wind_ned_m_s, float)
    ini = scenario.initial
    noise_all = np.ascontiguousarray(np.stack([getattr(setup.noise, k) for k in _NOISE_KINDS],
                                              axis=1).reshape(n, NOISE_SIZE))  # fmt: skip
    winds = np.ascontiguousarray(setup.winds, dtype=float)

    # ---- parameters
    ps = loop.param_slices
    P = np.zeros(loop.param_size)
    _fill(P, ps, "plant", p)
    _fill(P, ps, "g_fc", g_fc)
    _fill(P, ps, "u_ff", u_ff)
    _fill(P, ps, "yaw", yaw)
    fgdf, lin, swing_meas = setup.fgdf, setup.lin, setup.swing_measurement
    if fgdf is not None:
        _fill(P, ps, "has_fgdf", 1.0)
        _fill(P, ps, "phi", fgdf.phi)
        _fill(P, ps, "psi", fgdf.psi)
        _fill(P, ps, "r_star", fgdf.r_star)
        _fill(P, ps, "beta", fgdf.beta)
        _fill(P, ps, "alpha1", lin.alpha1)
        _fill(P, ps, "beta1", lin.beta1)
        _fill(P, ps, "x_h_bar", lin.x_h_bar)
        _fill(P, ps, "zeta_gain", swing_meas.gain_rad_per_m_s2)
    else:
        _fill(P, ps, "phi", np.eye(2))
        _fill(P, ps, "r_star", 1.0)
        _fill(P, ps, "beta", 1.0)
    _fill(P, ps, "pc_on", float(pc))
    _fill(P, ps, "pc_feedforward", float(pc_law == "feedforward"))
    _fill(P, ps, "gamma_bar", gamma_bar)
    _fill(P, ps, "offset_1", scenario.formation.offset_m(1))
    _fill(P, ps, "offset_2", scenario.formation.offset_m(2))
    _fill(P, ps, "r_sph2", scenario.formation.r_sph_m**2)
    _fill(P, ps, "k_cac", -1.0 * scenario.formation.k_a_m2_s2)  # law "descent"
    _fill(P, ps, "k_p", scenario.payload_control.k_p_m_rad_s2)
    _fill(P, ps, "k_d", scenario.payload_control.k_d_m_rad_s)
    sm = SetpointSmoother(**smoother_settings(smoother, dt))
    smooth = bool(np.isfinite(sm.bandwidth_rad_s))
    _fill(P, ps, "smooth", float(smooth))
    w = sm.bandwidth_rad_s if smooth else 1.0
    for name, value in (("sm_w2", w**2), ("sm_2w", 2 * w), ("sm_acc_xy", sm.acc_xy_max_m_s2),
                        ("sm_speed_xy", sm.speed_xy_max_m_s), ("sm_acc_z", sm.acc_z_max_m_s2),
                        ("sm_speed_z", sm.speed_z_max_m_s), ("sm_dt", sm.dt_s)):  # fmt: skip
        _fill(P, ps, name, value if smooth or name == "sm_dt" else 1.0)
    # Theorem 1's constants (mass_quadratic, vehicle 1), computed as it computes them
    mass_quadratic(1, 0.0, np.zeros(3), gamma_bar, cable_length, m, g_fc)  # validates
    gx, gy, _ = np.asarray(gamma_bar, dtype=float)
    span2 = gx**2 + gy**2
    root = float(np.sqrt(4 * cable_length**2 - span2))
    for name, value in (("mass_m", m), ("mass_neg_m", -m), ("mass_mg", m * g_fc),
                        ("mass_neg_g", -g_fc), ("mass_g2_4", g_fc**2 / 4),
                        ("mass_span_ratio", span2 / root**2), ("mass_gx", gx), ("mass_gy", gy),
                        ("mass_root", root),
                        ("mass_lp_gain", dt / est.mass_lowpass_tau_s)):  # fmt: skip
        _fill(P, ps, name, value)
    segs = scenario.reference.segments
    starts = np.full(MAX_SEGMENTS, np.inf)
    r0s = np.zeros((MAX_SEGMENTS, 3))
    vs = np.zeros((MAX_SEGMENTS, 3))
    for j, s in enumerate(segs):
        starts[j], r0s[j], vs[j] = s.t_start_s, s.r0_ned_m, s.v_ned_m_s
    _fill(P, ps, "seg_start", starts)
    _fill(P, ps, "seg_r0", r0s)
    _fill(P, ps, "seg_v", vs)
    d_start = np.full(MAX_DISTURBANCES, np.inf)
    d_end = np.full(MAX_DISTURBANCES, -np.inf)
    d_agent = np.zeros((2, MAX_DISTURBANCES))
    d_a = np.zeros((MAX_DISTURBANCES, 3))
    for j, d in enumerate(scenario.disturbances):
        d_start[j], d_end[j], d_a[j] = d.t_start_s, d.t_end_s, d.a_ned_m_s2
        d_agent[d.agent - 1, j] = 1.0
    _fill(P, ps, "dist_agent1", d_agent[0])
    _fill(P, ps, "dist_agent2", d_agent[1])
    _fill(P, ps, "dist_start", d_start)
    _fill(P, ps, "dist_end", d_end)
    _fill(P, ps, "dist_a", d_a)
    _fill(P, ps, "lim_swing", math.radians(MAX_SWING_DEG))
    _fill(P, ps, "lim_tilt_cos", math.cos(math.radians(MAX_TILT_DEG)))
    _fill(P, ps, "lim_stretch", MAX_STRETCH_FRACTION)

    # ---- initial state
    ss = loop.state_slices
    X0 = np.zeros(loop.state_size)
    _fill(X0, ss, "x", x)
    lam0 = plant.inflow(x, trimmed.u, winds[0] if n else wind, p)
    _fill(X0, ss, "lam", np.asarray(lam0).ravel())
    _fill(X0, ss, "u_prev", trimmed.u)
    _fill(X0, ss, "taut_prev", [-1.0, -1.0])
    _fill(X0, ss, "first", 1.0)
    for i, name in ((1, "cascade_1"), (2, "cascade_2")):
        _fill(X0, ss, name, np.concatenate([np.zeros(3), x[vehicle_slices(i)["v"]],
                                            np.zeros(6)]))  # fmt: skip
    r_mid0 = (np.asarray(ini.r1_ned_m) + np.asarray(ini.r2_ned_m)) / 2
    v_mid0 = (np.asarray(ini.v1_ned_m_s) + np.asarray(ini.v2_ned_m_s)) / 2
    for name in ("smoother_1", "smoother_2"):
        _fill(X0, ss, name, np.concatenate([r_mid0, v_mid0]))
    if fgdf is not None:
        _fill(X0, ss, "x_prior", fgdf.x_prior)
        _fill(X0, ss, "E_prior", fgdf.E_prior.ravel())
    _fill(X0, ss, "u_hat_1", u_ff[0:3])
    _fill(X0, ss, "u_hat_2", u_ff[3:6])
    _fill(X0, ss, "mass_lp", math.nan)

    # ---- the loop
    log = _loop(loop, X0, P, noise_all, winds, n, dt, progress)
    series = {}
    for name, width in LOG_FIELDS:
        col = log[:, _LOG[name]]
        series[name] = np.ascontiguousarray(col[:, 0] if width == 1 else col)

    return finish_run(scenario, pc, seed, m_ff, series, fgdf is not None)


def _loop(loop: ClosedLoop, X0, P, noise_all, winds, n: int, dt: float, progress) -> np.ndarray:
    call = BufferedCall(loop.compiled.function)
    X, noise_in, wind_in, t_in, p_in = call.inputs
    X_next, log_k, monitor = call.outputs
    X[:] = X0
    p_in[:] = P
    log = np.empty((n, _LOG.size))
    evaluate = call.evaluate
    buffered = call.buffered
    alarm = len(MONITOR_NAMES)
    checker = _Checker(loop, P)
    for k in range(n):
        noise_in[:] = noise_all[k]
        wind_in[:] = winds[k]
        t_in[0] = k * dt
        if buffered:
            evaluate()
        else:
            call()
        if monitor[alarm]:
            checker.check(k, X, X_next, wind_in, monitor)
        X[:] = X_next
        log[k] = log_k
        if progress is not None and k % 100 == 0:
            progress(k, n)
    return log


class _Checker:
    """PlantSimulator's checks, run when the compiled tick raises its alarm flag."""

    def __init__(self, loop: ClosedLoop, P: np.ndarray) -> None:
        self.dt_s = loop.plant.dt_s
        self.u_slice = loop.state_slices["u_prev"]
        self.x_slice = loop.state_slices["x"]
        self.taut_slice = loop.state_slices["taut_prev"]
        self.length = float(P[loop.param_slices["plant"]][1])
        self.swing_limit = math.radians(MAX_SWING_DEG)
        self.tilt_cos = math.cos(math.radians(MAX_TILT_DEG))
        self.stretch_limit = MAX_STRETCH_FRACTION
        self.max_switches = MAX_SLACK_SWITCHES_PER_S
        self.switch_ticks: deque[int] = deque()

    def _t(self, ticks: int) -> float:
        t = 0.0
        for _ in range(ticks):
            t += self.dt_s  # PlantSimulator accumulates its clock
        return t

    def _fail(self, ticks: int, why: str):
        raise SimulationDiverged(f"t = {self._t(ticks) + self.dt_s:.3f} s: {why}")

    def check(self, k: int, X: np.ndarray, X_next: np.ndarray, wind: np.ndarray,
              monitor: np.ndarray) -> None:  # fmt: skip
        why = nonfinite_inputs(X_next[self.u_slice], wind)
        if why is not None:
            raise SimulationDiverged(f"t = {self._t(k):.3f} s: {why}")
        why = divergence(monitor, X_next[self.x_slice], self.length, self._t(k),
                         swing_limit_rad=self.swing_limit, tilt_cos=self.tilt_cos,
                         stretch_fraction=self.stretch_limit)  # fmt: skip
        if why is not None:
            self._fail(k, why)
        prev, now = X[self.taut_slice], X_next[self.taut_slice]
        if prev[0] >= 0 and not np.array_equal(prev, now):
            why = chatter(self.switch_ticks, k, self.dt_s, self.max_switches)
            if why is not None:
                self._fail(k, why)
