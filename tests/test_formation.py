import casadi as ca
import numpy as np
import pytest

from slungload.control.formation import (
    collision_avoidance,
    formation_offsets,
    potential,
    potential_gradient,
)
from slungload.control.payload_pd import payload_pd
from slungload.model.pointmass import x_h

GAMMA_BAR = np.array([4.0, 0.0, 0.0])


def test_offsets_put_the_midpoint_on_the_reference():
    d1, d2 = formation_offsets(GAMMA_BAR)
    assert np.allclose(d1 + d2, 0) and np.allclose(d1 - d2, GAMMA_BAR)


def test_gradient_of_eq_46_is_the_derivative_of_eq_44(rng):
    for _ in range(10):
        gamma = GAMMA_BAR + rng.normal(0, 0.8, 3)
        g = potential_gradient(gamma, GAMMA_BAR, 1.0)
        num = np.array([(potential(gamma + h, GAMMA_BAR, 1.0) - potential(gamma - h, GAMMA_BAR,
                         1.0)) / 2e-6 for h in np.eye(3) * 1e-6])  # fmt: skip
        assert np.allclose(g, num, rtol=1e-6, atol=1e-9)
    x = ca.SX.sym("g", 3)
    f = ca.Function("grad", [x], [ca.gradient(potential(x, GAMMA_BAR, 1.0), x)])
    gamma = GAMMA_BAR * 0.6
    assert np.allclose(np.array(f(gamma)).ravel(), potential_gradient(gamma, GAMMA_BAR, 1.0))


def test_descent_law_pushes_close_vehicles_apart_as_printed_pulls_them_together():
    gamma = GAMMA_BAR * 0.4  # 1.6 m apart, R_sph = 1 m
    for law, sign in (("descent", +1), ("as_printed", -1)):
        a1, a2 = collision_avoidance(gamma, GAMMA_BAR, 1.0, 0.05, law=law)
        gamma_ddot = a1 - a2  # d2/dt2 (r1 - r2)
        assert sign * np.dot(gamma_ddot, gamma) > 0
    # at the set point the potential is flat
    a1, _ = collision_avoidance(GAMMA_BAR, GAMMA_BAR, 1.0, 0.05)
    assert np.allclose(a1, 0)
    with pytest.raises(ValueError, match="law"):
        collision_avoidance(gamma, GAMMA_BAR, 1.0, 0.05, law="up")


def test_payload_pd_is_horizontal_along_x_h():
    r1, r2 = np.array([0.0, 5.0, -20.0]), np.array([0.0, -5.0, -20.0])
    assert np.allclose(x_h(r1, r2), [1, 0, 0])
    a = payload_pd(0.1, -0.2, r1, r2)
    assert np.allclose(a, [(9 * 0.1 - 2 * 0.2), 0, 0])
    s1, s2 = ca.SX.sym("r1", 3), ca.SX.sym("r2", 3)
    f = ca.Function("pc", [s1, s2], [payload_pd(0.1, -0.2, s1, s2)])
    assert np.allclose(np.array(f(r1, r2)).ravel(), a)


def test_x_h_is_the_horizontal_unit_normal_of_the_baseline_in_every_form(rng):
    # Eq. 3: x_H is horizontal, of unit length, normal to r1 - r2, and x_H x (r1 - r2)
    # projected on the horizontal points down (+z in NED)
    r1, r2 = rng.normal(0, 5, (50, 3)), rng.normal(0, 5, (50, 3))
    batch = x_h(r1, r2)
    assert np.allclose(batch[:, 2], 0) and np.allclose(np.linalg.norm(batch, axis=1), 1)
    assert np.allclose(np.sum(batch * (r1 - r2), axis=1), 0)
    level = (r1 - r2) * [1, 1, 0]
    assert np.all(np.cross(batch, level)[:, 2] > 0)
    s1, s2 = ca.SX.sym("r1", 3), ca.SX.sym("r2", 3)
    f = ca.Function("x_h", [s1, s2], [x_h(s1, s2)])
    for k in range(5):  # one sample, the batch and the CasADi form agree
        assert np.array_equal(x_h(r1[k], r2[k]), batch[k])
        assert np.allclose(np.array(f(r1[k], r2[k])).ravel(), batch[k], rtol=1e-15, atol=0)
