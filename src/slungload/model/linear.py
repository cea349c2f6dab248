"""Hover equilibrium (Eq. 22), exact linearisation and the swing model (Eqs. 28-32).

The equilibrium is the hover of Sec. 3.1: vehicle 1 at r1, vehicle 2 at r1 - gamma_bar
(gamma_bar horizontal, NED, m), payload at rest below the midpoint (zeta = 0). A and B
are CasADi's exact Jacobians of y_dot = f(y, u) there; A_zeta, B_zeta are the swing rows
and columns (zeta, zeta_dot) of A and B, and Phi, Psi their zero-order-hold discretisation
over dt, computed by the block matrix exponential expm([[A, B], [0, 0]] dt), which needs
no inverse of A_zeta (the paper's Psi = A_zeta^-1 (Phi - I) B_zeta when it exists).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from slungload.model.pointmass import pointmass_model
from slungload.params import Formation, ParameterError, PointMassParams, check_formation_fits

__all__ = [
    "LinearModel",
    "equilibrium_force",
    "equilibrium_force_affine",
    "equilibrium_state",
    "linearize",
    "discretize",
    "SWING_INDICES",
]

SWING_INDICES = (6, 13)  # zeta and zeta_dot in y


def equilibrium_force(params: PointMassParams, gamma_bar_m) -> np.ndarray:
    """u_bar = [u1; u2] of Eq. 22 (NED, N) for a horizontal gamma_bar (xi_1 = +1, xi_2 = -1)."""
    gx, gy, gz = np.asarray(gamma_bar_m, dtype=float)
    if gz != 0.0:
        raise ParameterError(f"gamma_bar_m = {[gx, gy, gz]}: must be horizontal (gamma_z = 0)")
    m, m_l, L, g = (params.vehicle_mass_kg, params.payload_mass_kg,
                    params.cable_length_m, params.g_m_s2)  # fmt: skip
    span2 = gx**2 + gy**2
    if not span2 < 4 * L**2:
        raise ParameterError(
            f"gamma_bar_m = {[gx, gy, gz]}: |gamma_bar| must be below 2 L = {2 * L:g} m"
        )
    root = np.sqrt(4 * L**2 - span2)
    total = 2 * m + m_l
    u = []
    for xi in (1.0, -1.0):
        u += [g * m_l * xi * gx / (2 * root), g * m_l * xi * gy / (2 * root), -g * total / 2]
    return np.array(u)


def equilibrium_force_affine(params: PointMassParams, gamma_bar_m) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """u_bar(m_l) = base + m_l per_kg: Eq. 22 is linear in the payload mass. Returns
    (base, the vehicles' own weight, NED N; per_kg, NED N/kg); ``params``' payload mass is
    not used (any payload mass, 0 included, follows from the pair)."""
    per_kg_plus_base = equilibrium_force(params.model_copy(update={"payload_mass_kg": 1.0}),
                                         gamma_bar_m)
    base = np.tile([0.0, 0.0, -params.g_m_s2 * params.vehicle_mass_kg], 2)
    return base, per_kg_plus_base - base


def equilibrium_state(formation: Formation) -> np.ndarray:
    """y_bar = [r1, r1 - gamma_bar, 0, 0_7] (NED m, rad; velocities zero)."""
    r1 = formation.r1
    return np.concatenate([r1, r1 - formation.gamma_bar, [0.0], np.zeros(7)])


def discretize(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold (Phi, Psi) of x_dot = a x + b u over dt_s by the block expm."""
    if not dt_s > 0:
        raise ParameterError(f"dt_s = {dt_s!r}: must be > 0")
    n, k = b.shape
    block = np.zeros((n + k, n + k))
    block[:n, :n] = a
    block[:n, n:] = b
    e = scipy.linalg.expm(block * dt_s)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True)
class LinearModel:
    """The point-mass model linearised about hover, with its swing sub-model.

    Attributes
    ----------
    params, formation : what was linearised
    dt_s : sample time of Phi, Psi, s
    y_bar : equilibrium state (14), NED m, rad, m/s, rad/s
    u_bar : equilibrium force (6), NED N (Eq. 22)
    A, B : exact Jacobians (14x14, 14x6) at (y_bar, u_bar)
    A_zeta, B_zeta : swing model (2x2, 2x6), Eqs. 30-32
    Phi, Psi : its discretisation over dt_s (2x2, 2x6)
    """

    params: PointMassParams
    formation: Formation
    dt_s: float
    y_bar: np.ndarray
    u_bar: np.ndarray
    A: np.ndarray
    B: np.ndarray
    A_zeta: np.ndarray
    B_zeta: np.ndarray
    Phi: np.ndarray
    Psi: np.ndarray

    @property
    def alpha1(self) -> np.ndarray:
        """alpha_1 of Eq. 34: A rows 8-10, columns 1-6 (1/s^2)."""
        return self.A[7:10, 0:6]

    @property
    def beta1(self) -> np.ndarray:
        """beta_1 of Eq. 35: B rows 8-10 (1/kg)."""
        return self.B[7:10, :]

    @property
    def lambda1(self) -> np.ndarray:
        """lambda_1 of Eq. 36: A rows 8-10, column 7 (m/(s^2 rad))."""
        return self.A[7:10, 6]

    @property
    def x_h_bar(self) -> np.ndarray:
        """Equilibrium x_H = [gamma_y, -gamma_x, 0] / gamma (NED, unit)."""
        gx, gy, _ = self.formation.gamma_bar
        return np.array([gy, -gx, 0.0]) / np.hypot(gx, gy)

    @property
    def swing_frequency_rad_s(self) -> float:
        """Undamped swing frequency sqrt(-A_zeta[1, 0]), rad/s."""
        return float(np.sqrt(-self.A_zeta[1, 0]))

    @property
    def swing_period_s(self) -> float:
        """Free swing period 2 pi / sqrt(-A14,7), s."""
        return 2.0 * np.pi / self.swing_frequency_rad_s


def linearize(
    params: PointMassParams | None = None,
    formation: Formation | None = None,
    dt_s: float = 0.01,
) -> LinearModel:
    """Linearise the point-mass model about the hover of ``formation`` (defaults: paper's)."""
    params = params or PointMassParams()
    formation = formation or Formation()
    check_formation_fits(formation, params.cable_length_m)
    y_bar = equilibrium_state(formation)
    u_bar = equilibrium_force(params, formation.gamma_bar)
    a_dm, b_dm = pointmass_model().jacobians(y_bar, u_bar, params.vector())
    a, b = np.array(a_dm), np.array(b_dm)
    idx = list(SWING_INDICES)
    a_zeta, b_zeta = a[np.ix_(idx, idx)], b[idx, :]
    phi, psi = discretize(a_zeta, b_zeta, dt_s)
    return LinearModel(params, formation, float(dt_s), y_bar, u_bar, a, b,
                       a_zeta, b_zeta, phi, psi)  # fmt: skip
