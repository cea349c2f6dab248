"""Formation set points (Fig. 5) and inter-agent collision avoidance (Eqs. 44-46).

r_sp_i = r_r(t) + d_bar_i with d_bar_1 = -d_bar_2 = [gamma_bar_x/2, gamma_bar_y/2, 0]
(NED, m); the reference velocity v_r is fed forward to both agents.

Collision avoidance uses the potential V_p(gamma) of Eq. 44 (gamma = r1 - r2, NED m),
zero at gamma = gamma_bar and infinite on the safety sphere |gamma| = R_sph, and its
gradient of Eq. 46. As printed, Eq. 45 sets a_CAC_i = xi_i K_a grad V_p (xi_1 = +1,
xi_2 = -1): that moves gamma = r1 - r2 UP the gradient, towards the sphere (the vehicles
approach each other; see tests/test_formation.py). Moving gamma down the gradient needs
a_CAC_i = -xi_i K_a grad V_p, which is what ``law="descent"`` (the default) does; the
printed law is kept as ``law="as_printed"`` so the two can be compared.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout

__all__ = ["formation_offsets", "potential", "potential_gradient", "collision_avoidance",
           "collision_avoidance_component", "collision_avoidance_parameters"]

CacLaw = Literal["descent", "as_printed"]


def formation_offsets(gamma_bar_m) -> tuple[np.ndarray, np.ndarray]:
    """(d_bar_1, d_bar_2), NED m."""
    gx, gy, _ = np.asarray(gamma_bar_m, dtype=float)
    d1 = np.array([gx / 2, gy / 2, 0.0])
    return d1, -d1


def _dot(a, b):
    return ca.dot(a, b) if isinstance(a, (ca.SX, ca.MX)) else float(np.dot(a, b))


def potential(gamma_m, gamma_bar_m, r_sph_m: float):
    """V_p of Eq. 44 (m^0: dimensionless ratio squared / 4)."""
    e = gamma_bar_m - gamma_m
    return 0.25 * (_dot(e, e) / (_dot(gamma_m, gamma_m) - r_sph_m**2)) ** 2


def potential_gradient(gamma_m, gamma_bar_m, r_sph_m: float):
    """grad V_p of Eq. 46 with respect to gamma (1/m)."""
    e = gamma_bar_m - gamma_m
    n = _dot(e, e)
    d = _dot(gamma_m, gamma_m) - r_sph_m**2
    return -e * n / d**2 - gamma_m * n**2 / d**3


def collision_avoidance(gamma_m, gamma_bar_m, r_sph_m: float, k_a_m2_s2: float,
                        law: CacLaw = "descent"):  # fmt: skip
    """(a_CAC_1, a_CAC_2), NED m/s^2, for gamma = r1 - r2 (NumPy or CasADi)."""
    if law not in ("descent", "as_printed"):
        raise ValueError(f"law = {law!r}: must be 'descent' or 'as_printed'")
    grad = potential_gradient(gamma_m, gamma_bar_m, r_sph_m)
    sign = -1.0 if law == "descent" else 1.0
    a1 = sign * k_a_m2_s2 * grad
    return a1, -a1


def _cac_body(_s, u, p):
    grad = potential_gradient(u["gamma_m"], p["gamma_bar_m"], p["r_sph_m"])
    return {}, {"a_cac_1": p["k_signed"] * grad}


def collision_avoidance_component() -> Component:
    """Agent 1's a_CAC for ``gamma_m`` = r1 - r2 as an agent sees it (agent 2's is its
    negative): parameters ``gamma_bar_m``, ``r_sph_m`` and ``k_signed`` (from
    :func:`collision_avoidance_parameters`). Stateless."""
    return Component.define(
        "collision_avoidance", state=Layout(), inputs=Layout.of(("gamma_m", 3)),
        outputs=Layout.of(("a_cac_1", 3)),
        params=Layout.of(("gamma_bar_m", 3), ("r_sph_m", 1), ("k_signed", 1)),
        body=_cac_body)  # fmt: skip


def collision_avoidance_parameters(gamma_bar_m, r_sph_m: float, k_a_m2_s2: float,
                                   law: CacLaw = "descent") -> dict:  # fmt: skip
    """The component's parameters: ``k_signed`` = -K_a for ``"descent"``, +K_a as printed."""
    if law not in ("descent", "as_printed"):
        raise ValueError(f"law = {law!r}: must be 'descent' or 'as_printed'")
    sign = -1.0 if law == "descent" else 1.0
    return {"gamma_bar_m": np.asarray(gamma_bar_m, float), "r_sph_m": r_sph_m,
            "k_signed": sign * k_a_m2_s2}
