"""One blade-element rotor: linear twist, uniform inflow, small angles, in its hub frame.

Frames, units and signs
-----------------------
Every input and output is SI (m, s, rad, kg, N, N m, W). The rotor axis is the body -z
axis (FRD body frame: x nose, y right, z down), so a level vehicle's thrust points up.
Inputs:

``v_hub_air_b`` (3)
    velocity of the hub relative to the air in BODY FRD axes, m/s. The caller computes it,
    ``R_BE (v - wind) + omega_b x r_hub_b``.
``omega``
    rotor speed Omega, rad/s, > 0 (the spin direction does not enter: this model has no
    flapping and no hub moments, so both spin directions give the same loads).
``rho``
    air density, kg/m^3.

Outputs (:class:`RotorLoads`, or the named outputs of :func:`rotor_function`):

``thrust``       T, N, along body -z (positive up for a level vehicle);
``torque``       Q, N m, the aerodynamic torque the motor must overcome (positive opposes
                 the spin). The reaction on the body is ``spin * Q`` about +z_b, ``spin`` =
                 +1 for a rotor turning counter-clockwise seen from above;
``h_force_b``    H, N, in-plane force (body x-y plane, z entry 0) opposing the in-plane
                 airspeed: the rotor "H-force";
``force_b``      the whole rotor force on the hub, ``h_force_b + [0, 0, -T]``, N;
``power``        shaft power P = Q Omega, W;
``inflow_ratio`` lambda = lambda_c + lambda_i; ``advance_ratio`` mu; ``climb_inflow_ratio``
                 lambda_c; ``c_t`` C_T; ``inflow_residual`` the residual of the inflow
                 equation after the fixed iterations (diagnostics).

Formulas
--------
With R the radius, A = pi R^2, a the lift slope, theta(r) = theta_0 + theta_t r/R (Table 1:
theta_0 = 0.7854 rad at the root, theta_t = -0.6981 rad, so 15 deg at 75 % R):

* solidity sigma = n_b c / (pi R) with c the MEAN chord (Table 1: 0.086 m) by default. The
  integrals below (1/3, 1/4, ...) are those of a blade of constant chord, whose solidity is
  blade area over disk area, n_b c_bar R / (pi R^2): the mean chord keeps the model's blade
  area equal to the real one (reading Table 1's "mean aerodynamic chord" as the blade's
  mean chord; the paper's blade-element data are not public). The thrust-weighted
  alternative, c_75 = 0.103 m, is offered as ``chord="c75"``; it raises sigma by 20 % and
  lowers the hover Omega by about 6 %, and the ideal hover power does not change (it
  depends on T only). The calibration of C_d0 and kappa (14.0 kW loaded hover) is made with the
  mean chord.
* mu = sqrt(v_x^2 + v_y^2 + eps^2) / (Omega R), eps = :data:`IN_PLANE_EPS_M_S` so that
  derivatives exist at zero in-plane speed;
* lambda_c = -v_z / (Omega R) (climb speed along -z_b; v_z is the body-down component);
* lambda = lambda_c + lambda_i, Glauert lambda_i = C_T / (2 sqrt(mu^2 + lambda^2));
* C_T = (sigma a/2)[theta_0 (1/3 + mu^2/2) + theta_t (1/4 + mu^2/4) - lambda/2];
* C_H = sigma C_d0 mu/4 + (sigma a lambda mu/4)(theta_0 + theta_t/2), directed against
  the in-plane airspeed. Because C_H is proportional to mu, the force is written
  H_b = -rho A (Omega R) (C_H/mu) [v_x, v_y, 0], smooth at zero in-plane speed;
* C_P = C_Q = C_T (lambda_c + kappa lambda_i) + (sigma C_d0/8)(1 + mu^2): the energy form,
  climb power plus induced power scaled by kappa (``induced_power_factor``) plus profile
  power (C_d0 = ``profile_drag_coefficient``);
* T = rho A (Omega R)^2 C_T, H = rho A (Omega R)^2 C_H, Q = rho A (Omega R)^2 R C_Q,
  P = Q Omega = rho A (Omega R)^3 C_P.

Agreement with the usual blade-element torque coefficient,
C_Q,BE = (sigma a lambda/2)(theta_0/3 + theta_t/4 - lambda/2) + (sigma C_d0/8)(1 + mu^2).
Expanding C_T above,

    lambda C_T = (sigma a lambda/2)(theta_0/3 + theta_t/4 - lambda/2)
                 + mu (sigma a lambda mu/4)(theta_0 + theta_t/2),

i.e. lambda C_T = C_Q,BE(induced part) + mu C_H,i with C_H,i the induced part of C_H.
At mu = 0 and kappa = 1, C_T (lambda_c + kappa lambda_i) = C_T lambda, which is exactly
the blade-element induced part, so the two forms agree exactly in axial flight (hover and climb).
In edgewise flight the energy form used here is larger by mu C_H,i (the work of the
induced H-force counted as shaft power): at the loaded-hover Omega (207 rad/s) and 15 m/s
in-plane (mu = 0.145) mu C_H,i is 7.5 % of lambda C_T (Table 1 propeller).

Inflow
------
Multiplied by 2 sqrt(mu^2 + lambda^2) > 0, the inflow equation becomes

    F(lambda) = 2 sqrt(mu^2 + lambda^2) (lambda - lambda_c) - C_T(lambda) = 0,

free of the 1/sqrt singularity. It is solved with ``rotor.inflow_iterations`` (default 8)
safeguarded Newton steps, a FIXED number (no data-dependent loop, so the expression graph
compiles to C; branches are ``casadi.if_else``). The iteration keeps a bracket [lo, hi]
with F(lo) < 0 <= F(hi); a Newton step that would leave it, or meets F' <= 0, is replaced
by bisection (this is the damping). With k = sigma a/2 and B = theta_0 (1/3 + mu^2/2) +
theta_t (1/4 + mu^2/4), so that C_T = k (B - lambda/2):

* normal case, F(0) = -2 mu lambda_c - k B <= 0 (always in climb, hover, axial flight and
  the whole operating envelope): the start is the exact AXIAL solution, the positive
  root of lambda^2 + (k/4 - lambda_c) lambda - k B/2 = 0 (it is the answer in hover and
  axial flight). Because sqrt(mu^2 + lambda^2) >= |lambda|, F >= 0 there, and F is
  increasing and convex for lambda > max(0, lambda_c), so Newton converges monotonically
  from above to the unique root lambda >= 0 and the safeguard never acts. The bracket is
  [max(0, lambda_c), start].
* descent with in-plane speed and F(0) > 0 (-lambda_c > k B/(2 mu)): the root lies in
  (lambda_c, 0), the windmill-brake side (flow up through the disk); the start is the
  axial windmill-brake estimate (the lower root of 2 lambda^2 - (2 lambda_c + k/2) lambda
  + k B = 0, clipped to the bracket).
* climb faster than the blade pitch allows, lambda_c >= 2 B (C_T(lambda_c) <= 0, negative
  thrust): the bracket is [2 B, lambda_c].

Over Omega 100-350 rad/s, climb -3..+3 m/s and in-plane speed 0-15 m/s (Table 1 propeller)
4 steps already leave |residual| below 1e-15 (tests/test_rotor.py checks 8 on a grid). On
a wider grid (Omega 50-400 rad/s, descent to 20 m/s, climb to 10 m/s, in-plane 0-30 m/s)
8 steps leave one point in 190 000 above 1e-10 (3e-6, windmill-brake descent at about
3.5 v_h with little in-plane speed); 12 steps converge everywhere.

Limitations. This is momentum theory with uniform inflow: no flapping, no hub moments, no
tip loss, no stall, no compressibility. In axial descent it keeps the branch with flow
down through the disk (lambda > 0), which exists and is smooth for any descent rate. In
the vortex-ring state (descent at roughly 0.5 to 2 times the hover induced velocity
v_h = lambda_h Omega R; lambda_h = 0.0850, so v_h = 4.3-14.9 m/s for Omega = 100-350
rad/s, 8.8 m/s in the loaded hover; the envelope's 3 m/s descent at 100 rad/s is 0.7 v_h)
momentum theory is not valid, and where in-plane speed makes F(0) change sign the selected
root can jump between the two branches (thrust and power jump with it): thrust and power
there are indicative only; an empirical vortex-ring model is not included. Omega must stay positive
(the non-dimensionals divide by Omega R): callers that can stop a rotor clamp Omega first.

Reference solutions in plain numpy: :func:`hover_solution` (mu = 0, lambda_c = 0, closed
form), :func:`omega_for_thrust` and :func:`profile_drag_for_power` (its inverses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from slungload.params import PropellerParams, RotorParams

__all__ = [
    "IN_PLANE_EPS_M_S",
    "ChordChoice",
    "RotorLoads",
    "HoverSolution",
    "solidity",
    "disk_area",
    "rotor_loads",
    "rotor_function",
    "ROTOR_INPUTS",
    "ROTOR_OUTPUTS",
    "hover_inflow_ratio",
    "hover_solution",
    "omega_for_thrust",
    "profile_drag_for_power",
    "ideal_hover_power",
]

IN_PLANE_EPS_M_S = 1e-6
"""Regularisation of the in-plane speed, m/s: |v_xy| = sqrt(v_x^2 + v_y^2 + eps^2)."""

ChordChoice = Literal["mean", "c75"]

ROTOR_INPUTS = ("v_hub_air_b", "omega", "rho")
ROTOR_OUTPUTS = (
    "thrust",
    "torque",
    "h_force_b",
    "force_b",
    "power",
    "inflow_ratio",
    "advance_ratio",
    "climb_inflow_ratio",
    "c_t",
    "inflow_residual",
)

_SX_TYPES = (ca.SX, ca.MX, ca.DM)


def _chord(prop: PropellerParams, chord: ChordChoice) -> float:
    if chord == "mean":
        return prop.mean_chord_m
    if chord == "c75":
        return prop.chord_75_m
    raise ValueError(f"chord = {chord!r}: must be 'mean' or 'c75'")


def solidity(prop: PropellerParams, chord: ChordChoice = "mean") -> float:
    """sigma = n_b c / (pi R), c the mean chord (default) or the chord at 75 % R."""
    return prop.n_blades * _chord(prop, chord) / (math.pi * prop.radius_m)


def disk_area(prop: PropellerParams) -> float:
    """A = pi R^2, m^2."""
    return math.pi * prop.radius_m**2


@dataclass(frozen=True)
class RotorLoads:
    """Loads of one rotor as CasADi expressions (SX, MX or DM like the inputs).

    thrust (N, along -z_b), torque (N m, opposing the spin), h_force_b (3, N, in-plane,
    against the in-plane airspeed), force_b (3, N, = h_force_b + [0, 0, -thrust]),
    power (W, = torque * omega), inflow_ratio lambda, advance_ratio mu, climb_inflow_ratio
    lambda_c, c_t C_T, inflow_residual (the inflow equation's residual after the
    iterations). See the module docstring for frames and formulas.
    """

    thrust: ca.SX
    torque: ca.SX
    h_force_b: ca.SX
    force_b: ca.SX
    power: ca.SX
    inflow_ratio: ca.SX
    advance_ratio: ca.SX
    climb_inflow_ratio: ca.SX
    c_t: ca.SX
    inflow_residual: ca.SX

    def as_tuple(self) -> tuple[ca.SX, ...]:
        """The fields in the order of :data:`ROTOR_OUTPUTS`."""
        return tuple(getattr(self, name) for name in ROTOR_OUTPUTS)


def _as_casadi(x):
    return x if isinstance(x, _SX_TYPES) else ca.DM(np.asarray(x, dtype=float))


def _solve_inflow(lam_c, mu, mu2, b, k: float, n_iter: int):
    """Inflow ratio lambda by ``n_iter`` safeguarded Newton steps on F (module docstring)."""
    # Axial-flight estimates: normal working state (positive root) and windmill brake.
    p = k / 4.0 - lam_c
    lam_axial = (-p + ca.sqrt(ca.fmax(p**2 + 2.0 * k * b, 0.0))) / 2.0
    q = 2.0 * lam_c + k / 2.0
    lam_windmill = (q - ca.sqrt(ca.fmax(q**2 - 8.0 * k * b, 0.0))) / 4.0
    lam_windmill = ca.fmin(ca.fmax(lam_windmill, lam_c), 0.0)
    normal = lam_c < 2.0 * b  # C_T(lambda_c) > 0
    positive = -2.0 * mu * lam_c - k * b <= 0.0  # F(0) <= 0: the root is >= 0
    lo = ca.if_else(normal, ca.if_else(positive, ca.fmax(lam_c, 0.0), lam_c), 2.0 * b)
    hi = ca.if_else(normal, ca.if_else(positive, lam_axial, 0.0), lam_c)
    lam = ca.if_else(normal, ca.if_else(positive, lam_axial, lam_windmill), lam_c)
    for _ in range(n_iter):
        s = ca.sqrt(mu2 + lam**2)
        f_val = 2.0 * s * (lam - lam_c) - k * (b - lam / 2.0)
        df = 2.0 * lam * (lam - lam_c) / s + 2.0 * s + k / 2.0
        below = f_val < 0.0
        lo = ca.if_else(below, lam, lo)
        hi = ca.if_else(below, hi, lam)
        newton = lam - f_val / df
        inside = ca.logic_and(df > 0.0, ca.logic_and(newton >= lo, newton <= hi))
        lam = ca.if_else(inside, newton, (lo + hi) / 2.0)
    return lam


def rotor_loads(
    v_hub_air_b,
    omega,
    rho,
    prop: PropellerParams,
    rotor: RotorParams,
    *,
    chord: ChordChoice = "mean",
    iterations: int | None = None,
    inflow_guess=None,
) -> RotorLoads:
    """Blade-element loads of one rotor (see the module docstring).

    ``v_hub_air_b`` (3, m/s, body FRD), ``omega`` (rad/s, > 0) and ``rho`` (kg/m^3) may be
    CasADi SX or MX symbols or expressions, DM, or numbers (converted to DM). The
    propeller and the rotor calibration (C_d0, kappa) are constants baked into the
    expressions. ``iterations`` overrides ``rotor.inflow_iterations``.

    ``inflow_guess`` (a warm start, e.g. the inflow of the previous integration stage)
    replaces the safeguarded cold start by ``rotor.warm_inflow_iterations`` plain Newton
    steps from the guess (``iterations`` then overrides that number). Newton converges
    quadratically, so a guess within 1e-4 of the root is exact to ~1e-12 after one step;
    the plant's integrator chains the inflow from stage to stage this way.
    """
    v = _as_casadi(v_hub_air_b)
    if v.numel() != 3:
        raise ValueError(f"v_hub_air_b has {v.numel()} entries: expected 3")
    v = ca.reshape(v, 3, 1)
    omega = _as_casadi(omega)
    rho = _as_casadi(rho)
    n_iter = rotor.inflow_iterations if iterations is None else int(iterations)
    if n_iter < 0:
        raise ValueError(f"iterations = {n_iter}: must be >= 0")

    radius = prop.radius_m
    area = disk_area(prop)
    sigma = solidity(prop, chord)
    a = prop.lift_slope_per_rad
    th0 = prop.root_pitch_rad
    tht = prop.twist_rad
    cd0 = rotor.profile_drag_coefficient
    kappa = rotor.induced_power_factor
    k = sigma * a / 2.0

    tip_speed = omega * radius
    vx, vy, vz = v[0], v[1], v[2]
    vxy2 = vx**2 + vy**2 + IN_PLANE_EPS_M_S**2
    mu2 = vxy2 / tip_speed**2
    mu = ca.sqrt(vxy2) / tip_speed
    lam_c = -vz / tip_speed
    b = th0 * (1.0 / 3.0 + mu2 / 2.0) + tht * (0.25 + mu2 / 4.0)

    if inflow_guess is None:
        lam = _solve_inflow(lam_c, mu, mu2, b, k, n_iter)
    else:
        lam = _as_casadi(inflow_guess)
        n_warm = rotor.warm_inflow_iterations if iterations is None else int(iterations)
        for _ in range(n_warm):  # Newton on F = 2 s (lam - lam_c) - C_T(lam)
            s = ca.sqrt(mu2 + lam**2)
            f = 2.0 * s * (lam - lam_c) - k * (b - lam / 2.0)
            df = 2.0 * s + 2.0 * lam * (lam - lam_c) / s + k / 2.0
            lam = lam - f / df
    c_t = k * (b - lam / 2.0)
    residual = lam - lam_c - c_t / (2.0 * ca.sqrt(mu2 + lam**2))
    lam_i = lam - lam_c
    c_q = c_t * (lam_c + kappa * lam_i) + sigma * cd0 / 8.0 * (1.0 + mu2)
    c_h_over_mu = sigma * cd0 / 4.0 + k / 2.0 * lam * (th0 + tht / 2.0)

    dyn = rho * area * tip_speed**2
    thrust = dyn * c_t
    torque = dyn * radius * c_q
    h_mag_per_v = rho * area * tip_speed * c_h_over_mu  # |H| / |v_xy|, N s/m
    h_force_b = ca.vertcat(-h_mag_per_v * vx, -h_mag_per_v * vy, 0.0)
    force_b = ca.vertcat(h_force_b[0], h_force_b[1], -thrust)
    return RotorLoads(
        thrust=thrust,
        torque=torque,
        h_force_b=h_force_b,
        force_b=force_b,
        power=torque * omega,
        inflow_ratio=lam,
        advance_ratio=mu,
        climb_inflow_ratio=lam_c,
        c_t=c_t,
        inflow_residual=residual,
    )


def rotor_function(
    prop: PropellerParams,
    rotor: RotorParams,
    *,
    chord: ChordChoice = "mean",
    iterations: int | None = None,
    name: str = "rotor",
) -> ca.Function:
    """CasADi SX Function of one rotor: inputs :data:`ROTOR_INPUTS` (v_hub_air_b 3x1,
    omega, rho), outputs :data:`ROTOR_OUTPUTS` with the names and units of
    :class:`RotorLoads`. Call it with numbers for numerical values, ``.map(n)`` for many.
    """
    v = ca.SX.sym("v_hub_air_b", 3)
    omega = ca.SX.sym("omega")
    rho = ca.SX.sym("rho")
    loads = rotor_loads(v, omega, rho, prop, rotor, chord=chord, iterations=iterations)
    return ca.Function(
        name, [v, omega, rho], list(loads.as_tuple()), list(ROTOR_INPUTS), list(ROTOR_OUTPUTS)
    )


# ---------------------------------------------------------------------------------------
# Plain numpy reference: axial hover in closed form.


@dataclass(frozen=True)
class HoverSolution:
    """Hover (mu = 0, lambda_c = 0) of one rotor; floats or arrays like ``omega``.

    c_t, c_q (C_Q = C_P), inflow_ratio lambda = lambda_i, thrust (N), torque (N m),
    power (W), induced_power (kappa T v_i, W), profile_power (W), omega (rad/s).
    """

    c_t: np.ndarray | float
    c_q: np.ndarray | float
    inflow_ratio: np.ndarray | float
    thrust: np.ndarray | float
    torque: np.ndarray | float
    power: np.ndarray | float
    induced_power: np.ndarray | float
    profile_power: np.ndarray | float
    omega: np.ndarray | float


def hover_inflow_ratio(prop: PropellerParams, chord: ChordChoice = "mean") -> tuple[float, float]:
    """(C_T, lambda) in hover, independent of Omega and rho.

    lambda = sqrt(C_T/2) and C_T = k (theta_0/3 + theta_t/4 - lambda/2), k = sigma a/2, give
    2 lambda^2 + (k/2) lambda - k b = 0 with b = theta_0/3 + theta_t/4; its positive root
    is lambda = (-k/2 + sqrt(k^2/4 + 8 k b)) / 4, written here in a cancellation-free form.
    """
    k = solidity(prop, chord) * prop.lift_slope_per_rad / 2.0
    b = prop.root_pitch_rad / 3.0 + prop.twist_rad / 4.0
    if b <= 0.0:
        raise ValueError(f"theta_0/3 + theta_t/4 = {b:g} rad: the rotor gives no hover thrust")
    lam = 2.0 * k * b / (k / 2.0 + math.sqrt(k**2 / 4.0 + 8.0 * k * b))
    return 2.0 * lam**2, lam


def hover_solution(
    omega,
    rho: float,
    prop: PropellerParams,
    rotor: RotorParams,
    *,
    chord: ChordChoice = "mean",
) -> HoverSolution:
    """Closed-form hover of one rotor at speed ``omega`` (rad/s) and density ``rho``."""
    omega = np.asarray(omega, dtype=float)
    c_t, lam = hover_inflow_ratio(prop, chord)
    sigma = solidity(prop, chord)
    radius = prop.radius_m
    area = disk_area(prop)
    kappa = rotor.induced_power_factor
    cd0 = rotor.profile_drag_coefficient
    c_q_i = kappa * c_t * lam
    c_q_0 = sigma * cd0 / 8.0
    tip_speed = omega * radius
    dyn = rho * area * tip_speed**2
    scalar = omega.ndim == 0

    def out(x):
        return float(x) if scalar else x

    return HoverSolution(
        c_t=c_t,
        c_q=c_q_i + c_q_0,
        inflow_ratio=lam,
        thrust=out(dyn * c_t),
        torque=out(dyn * radius * (c_q_i + c_q_0)),
        power=out(dyn * tip_speed * (c_q_i + c_q_0)),
        induced_power=out(dyn * tip_speed * c_q_i),
        profile_power=out(dyn * tip_speed * c_q_0),
        omega=out(omega),
    )


def omega_for_thrust(
    thrust,
    rho: float,
    prop: PropellerParams,
    *,
    chord: ChordChoice = "mean",
):
    """Hover rotor speed (rad/s) giving ``thrust`` (N) at ``rho``: Omega = sqrt(T / (rho A
    R^2 C_T)), exact because C_T and lambda do not depend on Omega in hover."""
    thrust = np.asarray(thrust, dtype=float)
    if np.any(thrust < 0.0):
        raise ValueError("thrust must be >= 0")
    c_t, _ = hover_inflow_ratio(prop, chord)
    om = np.sqrt(thrust / (rho * disk_area(prop) * prop.radius_m**2 * c_t))
    return float(om) if om.ndim == 0 else om


def ideal_hover_power(thrust, rho: float, prop: PropellerParams):
    """Momentum-theory hover power T^1.5 / sqrt(2 rho A), W."""
    thrust = np.asarray(thrust, dtype=float)
    p = thrust**1.5 / np.sqrt(2.0 * rho * disk_area(prop))
    return float(p) if p.ndim == 0 else p


def profile_drag_for_power(
    power: float,
    thrust: float,
    rho: float,
    prop: PropellerParams,
    rotor: RotorParams,
    *,
    chord: ChordChoice = "mean",
) -> float:
    """C_d0 giving hover shaft ``power`` (W) at ``thrust`` (N) with ``rotor``'s kappa.

    Hover P = kappa T v_i + rho A (Omega R)^3 sigma C_d0 / 8, Omega from
    :func:`omega_for_thrust`; P is linear in C_d0 and the inflow does not depend on it.
    """
    omega = omega_for_thrust(thrust, rho, prop, chord=chord)
    base = hover_solution(omega, rho, prop, rotor, chord=chord)
    induced = base.induced_power
    per_cd0 = rho * disk_area(prop) * (omega * prop.radius_m) ** 3 * solidity(prop, chord) / 8.0
    return float((power - induced) / per_cd0)


if __name__ == "__main__":  # pragma: no cover - a small report
    prop, rotor = PropellerParams(), RotorParams()
    rho, total_thrust, total_power, n_rotors = 1.2226, 1190.3, 14.0e3, 8
    t = total_thrust / n_rotors
    om = omega_for_thrust(t, rho, prop)
    hs = hover_solution(om, rho, prop, rotor)
    cd0 = profile_drag_for_power(total_power / n_rotors, t, rho, prop, rotor)
    print(f"sigma = {solidity(prop):.5f}, C_T = {hs.c_t:.6f}, lambda_h = {hs.inflow_ratio:.6f}")
    print(f"T = {t:.4f} N per rotor: Omega = {om:.3f} rad/s ({om * 60 / (2 * math.pi):.1f} rpm)")
    print(f"ideal induced power {ideal_hover_power(t, rho, prop):.1f} W per rotor")
    print(
        f"kappa {rotor.induced_power_factor}, C_d0 {rotor.profile_drag_coefficient}: "
        f"P = {hs.power:.1f} W per rotor, {n_rotors * hs.power / 1e3:.3f} kW total"
    )
    print(
        f"C_d0 for {total_power / 1e3:.1f} kW total at kappa {rotor.induced_power_factor}: "
        f"{cd0:.5f}"
    )
