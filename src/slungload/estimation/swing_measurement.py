"""Direct swing-angle measurement from vehicle 1's acceleration (Eq. 38).

zeta_m = (2 m / (g m_l)) x_H^T (a1 - alpha_1 [r1; r2] - beta_1 u), with a1 vehicle 1's
acceleration (NED, m/s^2), r1, r2 the vehicle positions (NED, m), u = [u1; u2] the input
forces (NED, N) and alpha_1, beta_1 from the linear model (Eqs. 34-35).

Two forms are offered. ``"paper"`` (default) is Eq. 38 as printed, projected on the
equilibrium x_H. ``"deviation"`` uses deviations from the equilibrium,
a1 - alpha_1 ([r1; r2] - [r1; r2]_bar) - beta_1 (u - u_bar), projected on the current
x_H(r1, r2): it keeps its accuracy when the formation is off its equilibrium heading. On
the equilibrium x_H both forms agree exactly, because x_H_bar^T (alpha_1 [r1; r2]_bar +
beta_1 u_bar) = 0.

:func:`swing_measurement_component` is the paper form as the flight software runs it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.model.linear import LinearModel
from slungload.model.pointmass import x_h

__all__ = ["SwingMeasurement", "swing_measurement_component", "swing_measurement_parameters"]


@dataclass(frozen=True)
class SwingMeasurement:
    """Eq. 38 for a given linear model; call it with arrays of shape (..., 3) and (..., 6)."""

    linear: LinearModel
    form: Literal["paper", "deviation"] = "paper"

    def __post_init__(self) -> None:
        if self.form not in ("paper", "deviation"):
            raise ValueError(f"form = {self.form!r}: must be 'paper' or 'deviation'")

    @property
    def gain_rad_per_m_s2(self) -> float:
        """2 m / (g m_l), rad per m/s^2 along x_H."""
        p = self.linear.params
        return 2.0 * p.vehicle_mass_kg / (p.g_m_s2 * p.payload_mass_kg)

    def __call__(self, a1_ned_m_s2, r1_ned_m, r2_ned_m, u_ned_n) -> np.ndarray | float:
        """zeta_m, rad, for one sample or a batch (leading axes broadcast)."""
        lin = self.linear
        a1 = np.asarray(a1_ned_m_s2, float)
        r = np.concatenate([np.asarray(r1_ned_m, float), np.asarray(r2_ned_m, float)], axis=-1)
        u = np.asarray(u_ned_n, float)
        if self.form == "paper":
            x_dir = lin.x_h_bar
            residual = a1 - r @ lin.alpha1.T - u @ lin.beta1.T
        else:
            x_dir = x_h(r1_ned_m, r2_ned_m)
            residual = a1 - (r - lin.y_bar[0:6]) @ lin.alpha1.T - (u - lin.u_bar) @ lin.beta1.T
        zeta_m = self.gain_rad_per_m_s2 * np.sum(x_dir * residual, axis=-1)
        return float(zeta_m) if np.ndim(zeta_m) == 0 else zeta_m


def _body(_s, u, p):
    alpha1 = ca.reshape(p["alpha1"], -1, 3).T
    beta1 = ca.reshape(p["beta1"], -1, 3).T
    residual = (u["a1_ned_m_s2"] - alpha1 @ ca.vertcat(u["r1_ned_m"], u["r2_ned_m"])
                - beta1 @ u["u_ned_n"])  # fmt: skip
    prod = p["x_h_bar"] * residual
    return {}, {"z_rad": p["gain"] * (prod[0] + prod[1] + prod[2])}


def swing_measurement_component() -> Component:
    """Eq. 38 (the paper form): inputs ``a1_ned_m_s2``, ``r1_ned_m``, ``r2_ned_m``,
    ``u_ned_n`` (6); output ``z_rad``; parameters ``alpha1``, ``beta1`` (3x6, row-major),
    ``x_h_bar`` (3) and ``gain`` (2 m / (g m_l), rad per m/s^2)."""
    return Component.define(
        "swing_measurement", state=Layout(),
        inputs=Layout.of(("a1_ned_m_s2", 3), ("r1_ned_m", 3), ("r2_ned_m", 3), ("u_ned_n", 6)),
        outputs=Layout.of(("z_rad", 1)),
        params=Layout.of(("alpha1", 18), ("beta1", 18), ("x_h_bar", 3), ("gain", 1)),
        body=_body)  # fmt: skip


def swing_measurement_parameters(linear: LinearModel) -> dict:
    """The component's parameters for ``linear``."""
    return {"alpha1": linear.alpha1.ravel(), "beta1": linear.beta1.ravel(),
            "x_h_bar": linear.x_h_bar, "gain": SwingMeasurement(linear).gain_rad_per_m_s2}
