"""The paper's 7-DOF Lagrangian point-mass model (Sec. 2.2, Eqs. 3-21) in CasADi.

Generalised coordinates lambda = [r1, r2, zeta] (vehicle positions in NED, m; swing
angle zeta about y_H, rad), velocities mu = [v1, v2, zeta_dot] (m/s, rad/s), state
y = [lambda; mu] (14), input u = [u1; u2] (6): u_i = f_ci + f_di, the control plus
disturbance force on vehicle i in NED, N. Parameters p = [m, m_l, L, g, d]
(:meth:`slungload.params.PointMassParams.vector`).

Only the kinetic energy K (Eqs. 8, 10) and the potential U (Eq. 19) are written by hand;
CasADi derives M = d2K/dmu2, C(lambda, mu) mu = d(dK/dmu)/dlambda mu - dK/dlambda and
G = dU/dlambda, so the equations of motion M mu_dot + C mu + G = tau (Eq. 21) follow
from Eq. 9 exactly, with tau = [u1; u2; 0] - D mu.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "PARAM_NAMES",
    "PointMassModel",
    "pointmass_model",
    "payload_position_expr",
    "x_h",
    "Trajectory",
    "simulate",
]

STATE_NAMES = (
    "r1_x", "r1_y", "r1_z", "r2_x", "r2_y", "r2_z", "zeta",
    "v1_x", "v1_y", "v1_z", "v2_x", "v2_y", "v2_z", "zeta_dot",
)  # fmt: skip
INPUT_NAMES = ("u1_x", "u1_y", "u1_z", "u2_x", "u2_y", "u2_z")
PARAM_NAMES = ("m", "m_l", "L", "g", "d")


def x_h(r1_ned_m, r2_ned_m):
    """x_H of Eq. 3, the horizontal unit vector normal to the vehicles' baseline:
    [r_y1 - r_y2, r_x2 - r_x1, 0] / beta (NED, unit; beta by hypot). CasADi columns, or
    NumPy positions of shape (..., 3) (leading axes broadcast)."""
    if isinstance(r1_ned_m, (ca.SX, ca.MX)) or isinstance(r2_ned_m, (ca.SX, ca.MX)):
        d = r1_ned_m - r2_ned_m
        return ca.vertcat(d[1], -d[0], 0) / ca.hypot(d[0], d[1])
    d = np.asarray(r1_ned_m, float) - np.asarray(r2_ned_m, float)
    normal = np.stack([d[..., 1], -d[..., 0], np.zeros_like(d[..., 0])], axis=-1)
    return normal / np.hypot(d[..., 0], d[..., 1])[..., None]


def payload_position_expr(lam: ca.SX, L: ca.SX) -> ca.SX:
    """r_l(lambda) of Eq. 8 (NED, m): midpoint plus ||l|| T_EH [sin zeta, 0, cos zeta]."""
    r1, r2, zeta = lam[0:3], lam[3:6], lam[6]
    d = r1 - r2
    beta = ca.sqrt(d[0] ** 2 + d[1] ** 2)
    gamma = ca.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    x_h = ca.vertcat(d[1], -d[0], 0) / beta  # Eq. 3
    y_h = d / gamma  # Eq. 4
    z_h = ca.cross(x_h, y_h)  # Eq. 5
    l_norm = ca.sqrt(L**2 - gamma**2 / 4)
    return (r1 + r2) / 2 + l_norm * (ca.sin(zeta) * x_h + ca.cos(zeta) * z_h)


@dataclass(frozen=True)
class PointMassModel:
    """CasADi functions of the point-mass model; every one takes p = [m, m_l, L, g, d].

    Attributes
    ----------
    payload_position : Function (lambda, p) -> r_l, NED m (Eq. 8)
    payload_velocity : Function (lambda, mu, p) -> r_l dot, NED m/s (Eq. 11)
    mass_matrix : Function (lambda, p) -> M (7x7)
    coriolis : Function (lambda, mu, p) -> C(lambda, mu) mu (7)
    gravity : Function (lambda, p) -> G (7)
    generalized_force : Function (mu, u, p) -> tau = [u1; u2; 0] - D mu (7)
    kinetic_energy, potential_energy : Function (y, p) -> K, U, J
    dynamics : Function (y, u, p) -> y dot (14): y_dot = f(y, u)
    jacobians : Function (y, u, p) -> (df/dy 14x14, df/du 14x6)
    rk4_step : Function (y, u, p, h) -> y after one RK4 step of h seconds, u held
    """

    payload_position: ca.Function
    payload_velocity: ca.Function
    mass_matrix: ca.Function
    coriolis: ca.Function
    gravity: ca.Function
    generalized_force: ca.Function
    kinetic_energy: ca.Function
    potential_energy: ca.Function
    dynamics: ca.Function
    jacobians: ca.Function
    rk4_step: ca.Function

    def f(self, y: np.ndarray, u: np.ndarray, params) -> np.ndarray:
        """y_dot = f(y, u) as a numpy array, for a PointMassParams ``params``."""
        return np.asarray(self.dynamics(y, u, params.vector())).ravel()

    def energy_j(self, y: np.ndarray, params) -> float:
        """Total mechanical energy K + U, J."""
        p = params.vector()
        return float(self.kinetic_energy(y, p)) + float(self.potential_energy(y, p))


def _build() -> PointMassModel:
    lam = ca.SX.sym("lambda", 7)
    mu = ca.SX.sym("mu", 7)
    u = ca.SX.sym("u", 6)
    p = ca.SX.sym("p", 5)
    h = ca.SX.sym("h")
    m, m_l, L, g, d = (p[i] for i in range(5))
    y = ca.vertcat(lam, mu)

    r_l = payload_position_expr(lam, L)
    v_l = ca.jtimes(r_l, lam, mu)  # Eq. 11
    v1, v2 = mu[0:3], mu[3:6]
    K = 0.5 * m * (ca.dot(v1, v1) + ca.dot(v2, v2)) + 0.5 * m_l * ca.dot(v_l, v_l)  # Eq. 10
    U = -m * g * (lam[2] + lam[5]) - m_l * g * r_l[2]  # Eq. 19

    M = ca.hessian(K, mu)[0]
    dK_dmu = ca.gradient(K, mu)
    c_mu = ca.jtimes(dK_dmu, lam, mu) - ca.gradient(K, lam)
    G = ca.gradient(U, lam)
    tau = ca.vertcat(u, 0) - ca.vertcat(ca.SX.zeros(6), d * mu[6])
    mu_dot = ca.solve(M, tau - c_mu - G)
    y_dot = ca.vertcat(mu, mu_dot)

    dynamics = ca.Function("pointmass_f", [y, u, p], [y_dot], ["y", "u", "p"], ["y_dot"])
    jacobians = ca.Function(
        "pointmass_jac",
        [y, u, p],
        [ca.jacobian(y_dot, y), ca.jacobian(y_dot, u)],
        ["y", "u", "p"],
        ["A", "B"],
    )
    k1 = dynamics(y, u, p)
    k2 = dynamics(y + h / 2 * k1, u, p)
    k3 = dynamics(y + h / 2 * k2, u, p)
    k4 = dynamics(y + h * k3, u, p)
    y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    rk4_step = ca.Function(
        "pointmass_rk4", [y, u, p, h], [y_next], ["y", "u", "p", "h"], ["y_next"]
    )

    return PointMassModel(
        payload_position=ca.Function("r_l", [lam, p], [r_l], ["lambda", "p"], ["r_l"]),
        payload_velocity=ca.Function(
            "v_l", [lam, mu, p], [v_l], ["lambda", "mu", "p"], ["v_l"]
        ),
        mass_matrix=ca.Function("M", [lam, p], [M], ["lambda", "p"], ["M"]),
        coriolis=ca.Function("C_mu", [lam, mu, p], [c_mu], ["lambda", "mu", "p"], ["C_mu"]),
        gravity=ca.Function("G", [lam, p], [G], ["lambda", "p"], ["G"]),
        generalized_force=ca.Function(
            "tau", [mu, u, p], [tau], ["mu", "u", "p"], ["tau"]
        ),
        kinetic_energy=ca.Function("K", [y, p], [K], ["y", "p"], ["K"]),
        potential_energy=ca.Function("U", [y, p], [U], ["y", "p"], ["U"]),
        dynamics=dynamics,
        jacobians=jacobians,
        rk4_step=rk4_step,
    )


@functools.cache
def pointmass_model() -> PointMassModel:
    """The point-mass model, derived once per process (it is immutable)."""
    return _build()


@dataclass(frozen=True)
class Trajectory:
    """States of the point-mass model on a time grid.

    Attributes
    ----------
    t_s : times (N+1,), s
    y : states (N+1, 14), ordered as STATE_NAMES
    """

    t_s: np.ndarray
    y: np.ndarray


def simulate(
    y0: np.ndarray,
    u_ned_n: np.ndarray,
    params,
    duration_s: float,
    dt_s: float,
    method: str = "rk4",
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> Trajectory:
    """Integrate y_dot = f(y, u) from y0 over ``duration_s``, output every ``dt_s``.

    ``u_ned_n`` is a constant input (6,) or one input per interval (N, 6), held over the
    interval (N = duration_s / dt_s, rounded). ``method``: ``"rk4"`` (fixed step dt_s)
    or ``"cvodes"`` (CasADi's CVODES, BDF with tolerances rtol, atol).
    """
    from slungload.params import ParameterError

    if not dt_s > 0:
        raise ParameterError(f"dt_s = {dt_s!r}: must be > 0")
    if not duration_s > 0:
        raise ParameterError(f"duration_s = {duration_s!r}: must be > 0")
    n = int(round(duration_s / dt_s))
    u = np.asarray(u_ned_n, dtype=float)
    u_seq = np.broadcast_to(u, (n, 6)) if u.ndim == 1 else u
    if u_seq.shape != (n, 6):
        raise ParameterError(f"u_ned_n has shape {u.shape}: must be (6,) or ({n}, 6)")
    model = pointmass_model()
    p = params.vector()
    ys = np.empty((n + 1, 14))
    ys[0] = np.asarray(y0, dtype=float)
    if method == "rk4":
        steps = model.rk4_step.mapaccum(n)
        out = steps(ys[0], u_seq.T, np.tile(p[:, None], (1, n)), dt_s)
        ys[1:] = np.array(out).T
    elif method == "cvodes":
        y = ca.MX.sym("y", 14)
        pu = ca.MX.sym("pu", 11)
        ode = {"x": y, "p": pu, "ode": model.dynamics(y, pu[0:6], pu[6:11])}
        opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 100000}
        if u.ndim == 1:  # one call over the whole output grid
            grid = np.arange(1, n + 1) * dt_s
            integ = ca.integrator("pointmass_cvodes", "cvodes", ode, 0.0, grid, opts)
            ys[1:] = np.array(integ(x0=ys[0], p=np.concatenate([u, p]))["xf"]).T
        else:
            integ = ca.integrator("pointmass_cvodes", "cvodes", ode, 0.0, dt_s, opts)
            for k in range(n):
                pu_k = np.concatenate([u_seq[k], p])
                ys[k + 1] = np.array(integ(x0=ys[k], p=pu_k)["xf"]).ravel()
    else:
        raise ParameterError(f"method = {method!r}: must be 'rk4' or 'cvodes'")
    return Trajectory(np.arange(n + 1) * dt_s, ys)
