"""Payload-mass estimation that does not need the answer: the pair's thrust directions.

Theorem 1 solved on f_d~ = -m a_VC|_I returns the payload mass fed forward in u_bar: the
velocity integral holds whatever u_bar misses, the payload's pull included, so the
"disturbance" absorbs the quantity to be estimated. The ``pair`` method here uses what
the two vehicles see together instead. In a steady hover of the formation, vehicle i's
thrust T_i along its measured body axis n_i = -z_B,i (NED) balances its weight, its
aerodynamic disturbance f_di and the cable's pull f_li:

    T_i n_i = -(m g e_z + f_di + f_li).

The two identical vehicles fly in the same wind, so their drag is common (f_d1 = f_d2),
while the cables pull them apart: with the payload below the midpoint of the hooks and
equal tensions, f_l1 - f_l2 = -m_l g gamma / sqrt(4 L^2 - |gamma|^2), gamma = hook_1 -
hook_2 (NED, m), the pull of Eq. 22. The difference of the two balances and the vertical
component of their sum,

    T_1 n_1 - T_2 n_2 - m_l g gamma / sqrt(4 L^2 - |gamma|^2) = 0       (3 rows)
    T_1 n_1z + T_2 n_2z + m_l g = -2 m g                                 (1 row)

are four linear equations in (T_1, T_2, m_l), solved by least squares each tick
(:func:`pair_mass_ls`). Only the thrust DIRECTIONS enter (the attitudes), the positions
and the cable length: not the thrust magnitude (the set point misses the rotors' real
thrust by about 2 % in Case 1's wind), not the disturbance estimate, not the
feed-forward. Left out: the vehicles' vertical drag (about 0.7 N each in Case 1), the
payload's drag (it makes the tensions unequal; 1 % at 5 m/s along gamma) and the
dynamics (the filter below averages them out).

:func:`pair_mass_component` runs it on agent 1 (agent 2's attitude and position arrive t_d
late over the link, agent 1's own are delayed to match) and filters the solution with a
scalar Kalman filter in the spirit of PX4's hover-thrust estimator: state m_l, random
walk of spectral density q (kg^2/s), measurement noise R = density / dt with the
measurement's equivalent white-noise density (kg^2 s). Its variance gives the standard
deviation; it starts from the prior with the variance of a uniform guess over the mass
bounds.

:func:`mass_guard_component` decides what the flight software uses: it moves the
adapted mass towards the estimate, at most ``rate_limit`` kg/s, only while the estimate
has converged (standard deviation below ``converged_sd`` and its rate, low-passed over
:data:`RATE_TAU_S`, below :data:`CONVERGED_RATE_KG_S`) and lies inside the bounds; its
``guard`` output says which test held it (:data:`GUARD_CODES`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.model.rotation import euler_to_dcm
from slungload.params import ParameterError

__all__ = ["CONVERGED_RATE_KG_S", "GUARD_CODES", "MASS_METHODS", "RATE_TAU_S",
           "mass_guard_component", "mass_guard_parameters", "pair_mass_component",
           "pair_mass_ls", "pair_mass_parameters", "prior_variance_kg2"]

MASS_METHODS = ("pair", "paper")
"""``pair``: this module; ``paper``: Theorem 1 on f_d~ = -m a_VC|_I
(:mod:`slungload.estimation.payload_mass`)."""
CONVERGED_RATE_KG_S = 1.0
"""The estimate counts as converged only while it changes slower than this, kg/s."""
RATE_TAU_S = 1.0
"""Time constant of the low-pass on the estimate's rate, s."""
GUARD_CODES = {0: "following the estimate", 1: "estimate not converged (holding)",
               2: "estimate outside the bounds (holding)", 3: "rate limited",
               4: "adaptation off"}  # fmt: skip
"""What the guard's ``guard`` output means."""


def _thrust_axis(eta_rad):
    """-z_B in NED of ZYX Euler angles [phi, theta, psi] (rad): the thrust direction."""
    return euler_to_dcm(eta_rad) @ ca.DM([0.0, 0.0, -1.0])


def _hook(r_ned_m, eta_rad, hook_b_m):
    """The hook point, NED m: r + R(eta) hook_b (hook_b in body FRD, m)."""
    return r_ned_m + euler_to_dcm(eta_rad) @ hook_b_m


def _pair_solution(eta1, eta2, r1, r2, p):
    n1, n2 = _thrust_axis(eta1), _thrust_axis(eta2)
    gam = _hook(r1, eta1, p["hook_b_m"]) - _hook(r2, eta2, p["hook_b_m"])
    span2 = ca.sumsqr(gam)
    k = p["g"] / ca.sqrt(ca.fmax(4 * p["length_m"] ** 2 - span2, 1e-9))
    a = ca.horzcat(ca.vertcat(n1, n1[2]), ca.vertcat(-n2, n2[2]),
                   ca.vertcat(-k * gam, p["g"]))  # fmt: skip
    y = ca.vertcat(0, 0, 0, -2 * p["vehicle_mass_kg"] * p["g"])
    x = ca.solve(a.T @ a, a.T @ y)
    return x[2]


def pair_mass_ls(eta1_rad, eta2_rad, r1_ned_m, r2_ned_m, *, cable_length_m: float,
                 vehicle_mass_kg: float, g_m_s2: float, hook_b_m=(0.0, 0.0, 0.0)) -> float:
    """The ``pair`` least-squares payload mass (kg) from both vehicles' attitudes (ZYX rad)
    and positions (NED m) in a steady hover (module docstring); NumPy."""
    p = {"hook_b_m": ca.DM(hook_b_m), "g": g_m_s2, "length_m": cable_length_m,
         "vehicle_mass_kg": vehicle_mass_kg}
    e1, e2 = (ca.DM(np.asarray(v, float)) for v in (eta1_rad, eta2_rad))
    q1, q2 = (ca.DM(np.asarray(v, float)) for v in (r1_ned_m, r2_ned_m))
    return float(ca.evalf(_pair_solution(e1, e2, q1, q2, p)))


def _finite(x):
    return ca.fabs(x) < ca.inf


def _pair_body(s, u, p):
    z = _pair_solution(u["eta_1_rad"], u["eta_2_rad"], u["r1_ned_m"], u["r2_ned_m"], p)
    m, var = s["mass_kg"], s["var_kg2"] + p["q_d_kg2"]
    gain = var / (var + p["r_kg2"])
    ok = _finite(z)
    m_next = ca.if_else(ok, m + gain * (z - m), m)
    var_next = ca.if_else(ok, (1 - gain) * var, var)
    return ({"mass_kg": m_next, "var_kg2": var_next},
            {"root_kg": z, "mass_kg": m_next, "sd_kg": ca.sqrt(var_next)})


def pair_mass_component() -> Component:
    """The ``pair`` estimate with its Kalman filter (module docstring). Inputs: both
    vehicles' measured attitudes ``eta_1_rad``, ``eta_2_rad`` (ZYX rad) and positions
    ``r1_ned_m``, ``r2_ned_m`` (NED m); state ``mass_kg``, ``var_kg2``; outputs the
    tick's least-squares solution ``root_kg``, the filtered ``mass_kg`` and its ``sd_kg``.
    Parameters from :func:`pair_mass_parameters`."""
    return Component.define(
        "pair_mass", state=Layout.of(("mass_kg", 1), ("var_kg2", 1)),
        inputs=Layout.of(("eta_1_rad", 3), ("eta_2_rad", 3), ("r1_ned_m", 3), ("r2_ned_m", 3)),
        outputs=Layout.of(("root_kg", 1), ("mass_kg", 1), ("sd_kg", 1)),
        params=Layout.of(("hook_b_m", 3), ("g", 1), ("length_m", 1), ("vehicle_mass_kg", 1),
                         ("q_d_kg2", 1), ("r_kg2", 1)), body=_pair_body)  # fmt: skip


def pair_mass_parameters(*, cable_length_m: float, vehicle_mass_kg: float, g_m_s2: float,
                         hook_b_m, dt_s: float, noise_density_kg2_s: float,
                         process_noise_kg2_s: float) -> dict:  # fmt: skip
    """The component's parameters: the geometry (hook in body FRD, m), and the filter's
    per-tick process variance q dt and measurement variance density / dt (kg^2)."""
    if not dt_s > 0:
        raise ParameterError(f"dt_s = {dt_s!r}: must be > 0")
    return {"hook_b_m": np.asarray(hook_b_m, float), "g": g_m_s2, "length_m": cable_length_m,
            "vehicle_mass_kg": vehicle_mass_kg, "q_d_kg2": process_noise_kg2_s * dt_s,
            "r_kg2": noise_density_kg2_s / dt_s}  # fmt: skip


def prior_variance_kg2(bounds_kg) -> float:
    """The filter's starting variance: a uniform guess over ``bounds_kg`` = [low, high]."""
    lo, hi = bounds_kg
    return (hi - lo) ** 2 / 12.0


def _guard_body(s, u, p):
    est, sd = u["estimate_kg"], u["sd_kg"]
    used, prev, rate = s["used_kg"], s["previous_kg"], s["rate_kg_s"]
    fin = ca.logic_and(_finite(est), _finite(prev))
    rate_next = ca.if_else(fin, rate + p["rate_gain"] * ((est - prev) / p["dt_s"] - rate), rate)
    converged = ca.logic_and(ca.logic_and(_finite(est), sd <= p["converged_sd_kg"]),
                             ca.fabs(rate_next) <= CONVERGED_RATE_KG_S)  # fmt: skip
    inside = ca.logic_and(est >= p["low_kg"], est <= p["high_kg"])
    step_max = p["rate_limit_kg_s"] * p["dt_s"]
    step = ca.fmin(ca.fmax(est - used, -step_max), step_max)
    follow = ca.logic_and(ca.logic_and(p["adapt"] != 0, converged), inside)
    used_next = ca.if_else(follow, used + step, used)
    code = ca.if_else(p["adapt"] == 0, 4, ca.if_else(
        ca.logic_not(converged), 1, ca.if_else(ca.logic_not(inside), 2, ca.if_else(
            ca.fabs(est - used) > step_max, 3, 0))))  # fmt: skip
    return ({"used_kg": used_next, "previous_kg": ca.if_else(_finite(est), est, prev),
             "rate_kg_s": rate_next}, {"used_kg": used_next, "guard": code})


def mass_guard_component() -> Component:
    """The adapted payload mass (module docstring). Inputs: the estimate ``estimate_kg``
    and its ``sd_kg`` (0 for a method without one); state ``used_kg`` (starts at the
    prior), ``previous_kg``, ``rate_kg_s``; outputs ``used_kg`` and ``guard``
    (:data:`GUARD_CODES`). Parameters from :func:`mass_guard_parameters`."""
    return Component.define(
        "mass_guard", state=Layout.of(("used_kg", 1), ("previous_kg", 1), ("rate_kg_s", 1)),
        inputs=Layout.of(("estimate_kg", 1), ("sd_kg", 1)),
        outputs=Layout.of(("used_kg", 1), ("guard", 1)),
        params=Layout.of(("adapt", 1), ("low_kg", 1), ("high_kg", 1), ("rate_limit_kg_s", 1),
                         ("converged_sd_kg", 1), ("rate_gain", 1), ("dt_s", 1)),
        body=_guard_body)  # fmt: skip


def mass_guard_parameters(*, adapt: bool, bounds_kg, rate_limit_kg_s: float,
                          converged_sd_kg: float, dt_s: float) -> dict:  # fmt: skip
    """The guard's parameters (bounds kg, rate limit kg/s, convergence sd kg, tick s)."""
    lo, hi = bounds_kg
    return {"adapt": float(adapt), "low_kg": lo, "high_kg": hi,
            "rate_limit_kg_s": rate_limit_kg_s, "converged_sd_kg": converged_sd_kg,
            "rate_gain": dt_s / RATE_TAU_S, "dt_s": dt_s}
