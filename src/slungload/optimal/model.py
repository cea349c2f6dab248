"""The 7-DOF point-mass model driven by the vehicles' accelerations and jerks.

A transfer's limits are on what the vehicles do (acceleration, jerk, speed, tilt, thrust),
so the optimal-control problems use the point-mass model of
:mod:`slungload.model.pointmass` with the vehicles' accelerations a = [a1; a2] (NED m/s^2)
as states and their jerks j = [j1; j2] (NED m/s^3) as inputs. With the payload at
r_l(lambda) (the model's Eq. 8, :func:`~slungload.model.pointmass.payload_position_expr`),
K and U of Eqs. 10 and 19, Lagrange's equations read, with S = d r_l / d lambda:

- for zeta: m_l S_zeta . (r_l_ddot - g e_z) = -d zeta_dot, where
  r_l_ddot = S[:, 0:6] a + S_zeta zeta_ddot + mu' (d2 r_l / d lambda2) mu: the swing's
  acceleration zeta_ddot;
- for r_i: u_i = m (a_i - g e_z) + S[:, r_i]' m_l (r_l_ddot - g e_z): the forces the
  vehicles must make for it (NED N).

These are the rows of M mu_dot + C mu + G = [u; 0] - D mu written without forming M and
C (a cheaper expression for the solver's derivatives).

State x = [r1, r2, zeta, v1, v2, zeta_dot, a1, a2] (20: NED m, rad, m/s, rad/s, m/s^2),
input j (6). With the forces u of rows 1-6 the model's own y_dot = f(y, u) returns
exactly these accelerations (a test checks it).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca

from slungload.model.pointmass import payload_position_expr

__all__ = ["AccelerationModel", "acceleration_model", "N_STATES", "N_INPUTS", "STATE_NAMES"]

N_STATES = 20
N_INPUTS = 6
STATE_NAMES = (
    "r1_x", "r1_y", "r1_z", "r2_x", "r2_y", "r2_z", "zeta",
    "v1_x", "v1_y", "v1_z", "v2_x", "v2_y", "v2_z", "zeta_dot",
    "a1_x", "a1_y", "a1_z", "a2_x", "a2_y", "a2_z",
)  # fmt: skip


@dataclass(frozen=True)
class AccelerationModel:
    """CasADi functions of the acceleration-driven model; p = [m, m_l, L, g, d].

    Attributes
    ----------
    dynamics : Function (x, j, p) -> x_dot (20)
    forces : Function (x, p) -> u (6), the vehicles' control forces, NED N
    swing_acceleration : Function (x, p) -> zeta_ddot, rad/s^2
    payload_position : Function (x, p) -> r_l, NED m
    rk4 : Function (x, j, p, h) -> x after one RK4 step of h s, j held
    """

    dynamics: ca.Function
    forces: ca.Function
    swing_acceleration: ca.Function
    payload_position: ca.Function
    rk4: ca.Function


def _build() -> AccelerationModel:
    x = ca.SX.sym("x", N_STATES)
    j = ca.SX.sym("j", N_INPUTS)
    p = ca.SX.sym("p", 5)
    h = ca.SX.sym("h")
    lam, mu, a = x[0:7], x[7:14], x[14:20]
    m, m_l, L, g, d = (p[i] for i in range(5))
    r_l = payload_position_expr(lam, L)
    jac = ca.jacobian(r_l, lam)  # 3 x 7: d r_l / d lambda
    quad = ca.jtimes(ca.jtimes(r_l, lam, mu), lam, mu)  # mu' (d2 r_l / d lambda2) mu
    e_z = ca.DM([0.0, 0.0, 1.0])
    s_z = jac[:, 6]  # d r_l / d zeta
    # the payload's acceleration less its zeta_ddot part
    acc_rest = ca.mtimes(jac[:, 0:6], a) + quad
    zeta_ddot = (ca.dot(s_z, g * e_z - acc_rest) - d * mu[6] / m_l) / ca.dot(s_z, s_z)
    acc_l = acc_rest + s_z * zeta_ddot  # the payload's acceleration, NED m/s^2
    pull = m_l * (acc_l - g * e_z)  # what the cables must supply, N
    u = ca.vertcat(m * (a[0:3] - g * e_z) + ca.mtimes(jac[:, 0:3].T, pull),
                   m * (a[3:6] - g * e_z) + ca.mtimes(jac[:, 3:6].T, pull))  # fmt: skip
    x_dot = ca.vertcat(mu, a, zeta_ddot, j)
    dynamics = ca.Function("accel_f", [x, j, p], [x_dot], ["x", "j", "p"], ["x_dot"])
    k1 = dynamics(x, j, p)
    k2 = dynamics(x + h / 2 * k1, j, p)
    k3 = dynamics(x + h / 2 * k2, j, p)
    k4 = dynamics(x + h * k3, j, p)
    rk4 = ca.Function("accel_rk4", [x, j, p, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
                      ["x", "j", "p", "h"], ["x_next"])  # fmt: skip
    return AccelerationModel(
        dynamics=dynamics,
        forces=ca.Function("accel_u", [x, p], [u], ["x", "p"], ["u"]),
        swing_acceleration=ca.Function("accel_zeta_ddot", [x, p], [zeta_ddot], ["x", "p"],
                                       ["zeta_ddot"]),  # fmt: skip
        payload_position=ca.Function("accel_r_l", [x, p], [r_l],
                                     ["x", "p"], ["r_l"]),  # fmt: skip
        rk4=rk4,
    )


@functools.cache
def acceleration_model() -> AccelerationModel:
    """The acceleration-driven model, built once per process (it is immutable)."""
    return _build()
