"""Payload-mass estimation from the hover attitude (Theorem 1, Eqs. 24-27).

At the hover equilibrium, vehicle i's control force f_ci = u_bar_i - f_di (Eqs. 22-23)
is tilted from -z_E by alpha_i = arccos(cos phi_i cos theta_i). Squaring tan(alpha_i)
gives a_i m_l^2 + b_i m_l + c_i = 0. With sizeable disturbance forces both roots can be
positive; the vehicles share the true root, so :func:`estimate_mass` uses both to pick it
and says when it cannot.

Forces in NED, N; angles in rad; gamma_bar = r1 - r2 horizontal, NED, m.

:func:`mass_component` is the flight software's form on agent 1: the paper's "+" root
from the measured attitude and a disturbance estimate, low-pass filtered.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.model.linear import equilibrium_force
from slungload.params import ParameterError, PointMassParams

__all__ = [
    "MassQuadratic",
    "MassEstimate",
    "tilt_angle_rad",
    "mass_quadratic",
    "equilibrium_attitude_rad",
    "single_vehicle_mass",
    "estimate_mass",
    "mass_component",
    "mass_parameters",
]


def tilt_angle_rad(phi_rad: float, theta_rad: float) -> float:
    """alpha = arccos(cos phi cos theta): tilt of the thrust axis from -z_E, rad."""
    return float(np.arccos(np.clip(np.cos(phi_rad) * np.cos(theta_rad), -1.0, 1.0)))


def _xi(vehicle: int) -> float:
    if vehicle not in (1, 2):
        raise ParameterError(f"vehicle = {vehicle!r}: must be 1 or 2")
    return 2.0 * (1 - vehicle) + 1.0


def _gamma_terms(gamma_bar_m, cable_length_m: float) -> tuple[float, float, float, float]:
    gx, gy, gz = np.asarray(gamma_bar_m, dtype=float)
    if gz != 0.0:
        raise ParameterError(f"gamma_bar_m = {[gx, gy, gz]}: must be horizontal (gamma_z = 0)")
    span2 = gx**2 + gy**2
    if not 0.0 < span2 < 4 * cable_length_m**2:
        raise ParameterError(
            f"gamma_bar_m = {[gx, gy, gz]}: |gamma_bar| must be in (0, 2 L = "
            f"{2 * cable_length_m:g} m)"
        )
    return gx, gy, span2, float(np.sqrt(4 * cable_length_m**2 - span2))


def _real_roots(a: float, b: float, c: float) -> tuple[float, ...]:
    scale = max(abs(a), abs(b), abs(c), 1e-300)
    if abs(a) <= 1e-14 * scale:
        return () if b == 0 else (-c / b,)
    disc = b * b - 4 * a * c
    if disc < 0:
        return ()
    q = -0.5 * (b + np.copysign(np.sqrt(disc), b))  # no cancellation
    roots = [q / a, c / q] if q != 0 else [0.0, 0.0]
    return tuple(sorted(float(r) for r in roots))


@dataclass(frozen=True)
class MassQuadratic:
    """a m_l^2 + b m_l + c = 0 for one vehicle (Eqs. 24-27; a in N^2/kg^2, b N^2/kg, c N^2)."""

    vehicle: int
    a: float
    b: float
    c: float

    @property
    def roots(self) -> tuple[float, ...]:
        """Real roots, ascending, kg."""
        return _real_roots(self.a, self.b, self.c)

    @property
    def positive_roots(self) -> tuple[float, ...]:
        return tuple(r for r in self.roots if r > 0)

    @property
    def paper_root(self) -> float | None:
        """(-b + sqrt(b^2 - 4ac)) / (2a), the root used in the paper's Case 1, kg."""
        disc = self.b**2 - 4 * self.a * self.c
        if disc < 0 or self.a == 0:
            return None
        return float((-self.b + np.sqrt(disc)) / (2 * self.a))


def mass_quadratic(
    vehicle: int,
    alpha_rad: float,
    disturbance_ned_n,
    gamma_bar_m,
    cable_length_m: float = 15.0,
    vehicle_mass_kg: float = 70.0,
    g_m_s2: float = 9.80665,
) -> MassQuadratic:
    """Coefficients of Eqs. 25-27 for vehicle 1 or 2."""
    xi = _xi(vehicle)
    gx, gy, span2, root = _gamma_terms(gamma_bar_m, cable_length_m)
    fx, fy, fz = np.asarray(disturbance_ned_n, dtype=float)
    t2 = np.tan(alpha_rad) ** 2
    g, m = g_m_s2, vehicle_mass_kg
    a = g**2 / 4 * (span2 / root**2 - t2)
    b = -g * (xi * (fx * gx + fy * gy) / root + (fz + m * g) * t2)
    c = fx**2 + fy**2 - (fz + m * g) ** 2 * t2
    return MassQuadratic(vehicle, float(a), float(b), float(c))


def equilibrium_attitude_rad(
    vehicle: int,
    params: PointMassParams,
    gamma_bar_m,
    disturbance_ned_n,
    yaw_rad: float = 0.0,
) -> tuple[float, float]:
    """(phi, theta) in rad of a multirotor whose thrust (along -z_B) gives f_ci = u_bar_i - f_di.

    ZYX Euler angles with the given yaw; the inverse of what Theorem 1 measures.
    """
    _xi(vehicle)
    u_bar = equilibrium_force(params, gamma_bar_m)
    f_c = u_bar[3 * (vehicle - 1) : 3 * vehicle] - np.asarray(disturbance_ned_n, float)
    z_b = -f_c / np.linalg.norm(f_c)  # body z axis in NED
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    zx, zy = c * z_b[0] + s * z_b[1], -s * z_b[0] + c * z_b[1]  # remove yaw
    phi = float(np.arcsin(np.clip(-zy, -1.0, 1.0)))
    theta = float(np.arctan2(zx, z_b[2]))
    return phi, theta


@dataclass(frozen=True)
class MassEstimate:
    """Outcome of a mass estimate: ``mass_kg`` is None when it could not be decided."""

    mass_kg: float | None
    decided: bool
    reason: str
    roots_vehicle1: tuple[float, ...] = ()
    roots_vehicle2: tuple[float, ...] = ()


def single_vehicle_mass(q: MassQuadratic) -> MassEstimate:
    """The physical root from one vehicle: decided only when exactly one root is positive."""
    pos = q.positive_roots
    roots1, roots2 = (q.roots, ()) if q.vehicle == 1 else ((), q.roots)
    if len(pos) == 1:
        return MassEstimate(pos[0], True, "one positive root", roots1, roots2)
    if not pos:
        return MassEstimate(None, False, "no positive real root", roots1, roots2)
    return MassEstimate(
        None, False, f"two positive roots {pos[0]:.6g} and {pos[1]:.6g} kg: "
        "use both vehicles to decide", roots1, roots2,
    )  # fmt: skip


def estimate_mass(q1: MassQuadratic, q2: MassQuadratic, rel_tol: float = 0.02) -> MassEstimate:
    """The root both vehicles share (mean of the closest pair of positive roots), kg.

    Undecided when no pair agrees within ``rel_tol`` (relative), or when a second pair,
    disjoint from the best, also agrees: then both roots are shared and the vehicles cannot
    tell them apart (e.g. mirrored disturbances give identical quadratics).
    """
    if not rel_tol > 0:
        raise ParameterError(f"rel_tol = {rel_tol!r}: must be > 0")
    r1, r2 = q1.roots, q2.roots
    pos1, pos2 = q1.positive_roots, q2.positive_roots
    pairs = sorted(
        (abs(a - b) / (0.5 * (a + b)), i, j, 0.5 * (a + b))
        for i, a in enumerate(pos1)
        for j, b in enumerate(pos2)
    )
    if not pairs:
        return MassEstimate(None, False, "a vehicle has no positive real root", r1, r2)
    mismatch, i, j, mass = pairs[0]
    if mismatch > rel_tol:
        return MassEstimate(
            None, False, f"vehicles disagree: closest positive roots differ by "
            f"{100 * mismatch:.3g} % (> {100 * rel_tol:g} %)", r1, r2,
        )  # fmt: skip
    rivals = [p for p in pairs[1:] if p[1] != i and p[2] != j and p[0] <= rel_tol]
    if rivals:
        other = rivals[0][3]
        return MassEstimate(
            None, False, f"both roots shared by the two vehicles ({mass:.6g} and "
            f"{other:.6g} kg): cannot decide", r1, r2,
        )  # fmt: skip
    return MassEstimate(
        mass, True, f"vehicles agree within {100 * mismatch:.2g} %", r1, r2
    )


def _mass_body(s, u, p):
    eta, f_d = u["eta_rad"], u["f_d_ned_n"]
    alpha = ca.acos(ca.fmin(ca.fmax(ca.cos(eta[0]) * ca.cos(eta[1]), -1.0), 1.0))
    t2 = ca.tan(alpha) ** 2
    fx, fy, fz = f_d[0], f_d[1], f_d[2]
    fzmg = fz + p["mg"]
    qa = p["g2_4"] * (p["span_ratio"] - t2)
    qb = p["neg_g"] * ((fx * p["gx"] + fy * p["gy"]) / p["root"] + fzmg * t2)
    qc = fx**2 + fy**2 - fzmg**2 * t2
    root = (-qb + ca.sqrt(qb**2 - 4 * qa * qc)) / (2 * qa)
    lp = s["mass_lp_kg"]

    def finite(x):
        return ca.fabs(x) < ca.inf

    lp_next = ca.if_else(finite(root), ca.if_else(finite(lp), lp + p["lp_gain"] * (root - lp),
                                                  root), lp)  # fmt: skip
    return {"mass_lp_kg": lp_next}, {"root_kg": root, "mass_kg": lp_next}


def mass_component() -> Component:
    """Theorem 1 on vehicle 1 (the "+" root, :attr:`MassQuadratic.paper_root`) from the
    measured attitude ``eta_rad`` and the disturbance force ``f_d_ned_n``, then a first-order
    low-pass (state ``mass_lp_kg``, NaN until the first real root). Outputs ``root_kg`` and
    the filtered ``mass_kg``. Parameters from :func:`mass_parameters`."""
    return Component.define(
        "payload_mass", state=Layout.of(("mass_lp_kg", 1)),
        inputs=Layout.of(("eta_rad", 3), ("f_d_ned_n", 3)),
        outputs=Layout.of(("root_kg", 1), ("mass_kg", 1)),
        params=Layout.of(("mg", 1), ("neg_g", 1), ("g2_4", 1), ("span_ratio", 1), ("gx", 1),
                         ("gy", 1), ("root", 1), ("lp_gain", 1)), body=_mass_body)  # fmt: skip


def mass_parameters(gamma_bar_m, cable_length_m: float, vehicle_mass_kg: float,
                    g_m_s2: float, lowpass_gain: float) -> dict[str, float]:  # fmt: skip
    """The component's parameters (Eqs. 25-27's constants for vehicle 1); ``lowpass_gain``
    = dt / tau."""
    gx, gy, span2, root = _gamma_terms(gamma_bar_m, cable_length_m)
    return {"mg": vehicle_mass_kg * g_m_s2, "neg_g": -g_m_s2, "g2_4": g_m_s2**2 / 4,
            "span_ratio": span2 / root**2, "gx": gx, "gy": gy, "root": root,
            "lp_gain": lowpass_gain}
