"""A Kalman filter with process noise on the swing model: the second swing estimator.

The same discrete swing model as the FGDF (x = [zeta, zeta_dot], x_{k+1} = Phi x_k +
Psi u_k, z_k = H x_k + v_k, Eqs. 30-40), but where the FGDF fades old data (no process
noise, prior covariance inflated by 1/beta), this filter models what the linear swing
model leaves out as white angular-acceleration noise of spectral density q:
Q = q G G^T, G = [dt^2/2, dt] (rad^2, rad^2/s, rad^2/s^2). Each tick it updates with
z = zeta_m (skipped when z is not finite), then predicts:

    S = P-_11 + R,  K = P- H^T / S,  x = x- + K (z - x-_1),  P = P- - K S K^T
    x-' = Phi x + Psi u,  P-' = Phi P Phi^T + Q

The scenario's ``[estimation]`` sets q (``kf_q_rad2_s4``) and R (``kf_r_rad2``, default the
FGDF's R*), and starts from the FGDF's x(0) and E-(0).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.estimation.interface import ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS

__all__ = ["KALMAN_PLUGIN", "DEFAULT_Q_RAD2_S4", "kalman_component", "process_noise"]

DEFAULT_Q_RAD2_S4 = 1e-5
"""Default q, rad^2/s^4: the least swing-estimate error over a sweep of q from 1e-6 to
1e-2 on Case 2 without payload control (0.089 deg RMS from 5 s to t_m, as the FGDF's)."""


def process_noise(q_rad2_s4: float, dt_s: float) -> np.ndarray:
    """Q = q G G^T with G = [dt^2 / 2, dt] (2x2)."""
    g = np.array([0.5 * dt_s**2, dt_s])
    return q_rad2_s4 * np.outer(g, g)


def _body(s, u, p):
    xp, pp = s["x_prior"], ca.reshape(s["P_prior"], 2, 2).T
    c = pp[:, 0]
    s_inn = c[0] + p["r"]
    gain = c / s_inn
    z = u["z_rad"]
    z_ok = ca.fabs(z) < ca.inf
    x_hat = ca.if_else(z_ok, xp + gain * (z - xp[0]), xp)
    p_post = ca.if_else(z_ok, pp - ca.mtimes(c, c.T) / s_inn, pp)
    phi = ca.reshape(p["phi"], 2, 2).T
    psi = ca.reshape(p["psi"], -1, 2).T
    p_pred = ca.mtimes(ca.mtimes(phi, p_post), phi.T) + ca.reshape(p["Q"], 2, 2).T
    p_pred = 0.5 * (p_pred + p_pred.T)
    return ({"x_prior": phi @ x_hat + psi @ u["u_ned_n"], "P_prior": ca.reshape(p_pred.T, 4, 1)},
            {"x_hat": x_hat, "trace_E": p_post[0, 0] + p_post[1, 1]})  # fmt: skip


def kalman_component() -> Component:
    """The filter as a component (the estimator protocol). State ``x_prior`` (2),
    ``P_prior`` (4, row-major); parameters ``phi`` (4), ``psi`` (12), ``Q`` (4), row-major,
    and ``r`` (rad^2)."""
    return Component.define(
        "kalman", state=Layout.of(("x_prior", 2), ("P_prior", 4)), inputs=ESTIMATOR_INPUTS,
        outputs=ESTIMATOR_OUTPUTS,
        params=Layout.of(("phi", 4), ("psi", 12), ("Q", 4), ("r", 1)), body=_body)


def _parameters(context) -> dict:
    est = context.scenario.estimation
    r = est.r_star_rad2 if est.kf_r_rad2 is None else est.kf_r_rad2
    return {"phi": context.linear.Phi.ravel(), "psi": context.linear.Psi.ravel(),
            "Q": process_noise(est.kf_q_rad2_s4, context.dt_s).ravel(), "r": r}


def _initial_state(context) -> dict:
    est = context.scenario.estimation
    return {"x_prior": np.asarray(est.x0, float), "P_prior": np.diag(est.e_minus0).ravel()}


KALMAN_PLUGIN = Plugin("kf", "estimator", "Kalman filter with white angular-acceleration "
                       "process noise", component=kalman_component, parameters=_parameters,
                       initial_state=_initial_state)  # fmt: skip
