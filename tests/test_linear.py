import numpy as np
import pytest
import scipy.linalg

from conftest import random_setup
from slungload.model.appendix import appendix_matrices
from slungload.model.linear import discretize, equilibrium_force, linearize
from slungload.model.pointmass import pointmass_model
from slungload.params import Formation, ParameterError, PointMassParams


def _rel_err(x, ref):
    return np.abs(x - ref) / np.maximum(np.abs(ref), 1e-300)


def test_appendix_2_equals_casadi_jacobian_at_random_points(rng):
    for _ in range(30):
        params, formation = random_setup(rng)
        lin = linearize(params, formation)
        p = params
        a_ref, b_ref = appendix_matrices(p.vehicle_mass_kg, p.payload_mass_kg,
                                         p.cable_length_m, p.g_m_s2, formation.gamma_bar)
        # rows 1-7 are [0 I]
        assert (lin.A[0:7, 0:7] == 0).all() and (lin.A[0:7, 7:14] == np.eye(7)).all()
        assert (lin.B[0:7] == 0).all()
        # every non-zero Appendix entry to 1e-9 relative; zeros to round-off
        for got, ref in ((lin.A, a_ref), (lin.B, b_ref)):
            nz = ref != 0
            assert _rel_err(got[nz], ref[nz]).max() < 1e-9
            assert np.abs(got[~nz]).max() <= 1e-12 * np.abs(ref).max()


def test_appendix_2_near_the_domain_limits_within_round_off(rng):
    """|gamma_bar| from 0.05 L to 1.98 L, headings within 0.3 deg of an axis.

    Entries proportional to gamma_x or gamma_y are then ~1e-4 of their row and lose up to
    ~1e-4 of their own value to round-off (a 40-digit evaluation of Eq. 58 agrees with the
    float Appendix, not with the float Jacobian), but relative to the row's largest entry
    the Jacobian stays within ~4e-11. Below ~0.05 L the 1/gamma^2 of the parametrisation
    (x_H is undefined at gamma = 0) costs more: ~2e-9 of the row at 0.02 L."""
    for k in range(30):
        params, _ = random_setup(rng)
        L = params.cable_length_m
        span = (0.05 + 1.93 * k / 29) * L
        angle = (k % 4) * np.pi / 2 + rng.uniform(-0.005, 0.005) + 1e-4
        gamma = (span * np.cos(angle), span * np.sin(angle), 0.0)
        lin = linearize(params, Formation(gamma_bar_m=gamma, r1_ned_m=(30.0, -40.0, -20.0)))
        a_ref, b_ref = appendix_matrices(*params.vector()[:4], gamma)
        for got, ref in ((lin.A, a_ref), (lin.B, b_ref)):
            row_scale = np.abs(ref).max(axis=1, keepdims=True)
            assert (np.abs(got - ref) / np.where(row_scale > 0, row_scale, 1.0)).max() < 1e-10


def test_equilibrium_force_balances_gravity(rng):
    model = pointmass_model()
    for _ in range(10):
        params, formation = random_setup(rng)
        lin = linearize(params, formation)
        g_vec = np.array(model.gravity(lin.y_bar[:7], params.vector())).ravel()
        assert np.allclose(g_vec[:6], lin.u_bar, rtol=1e-12, atol=1e-9 * np.abs(g_vec).max())
        assert abs(g_vec[6]) < 1e-9 * np.abs(g_vec).max()
        y_dot = model.f(lin.y_bar, lin.u_bar, params)
        assert np.abs(y_dot).max() < 1e-9


def test_equilibrium_force_total_weight():
    p = PointMassParams()
    u = equilibrium_force(p, (3.0, 4.0, 0.0))
    assert u[2] + u[5] == pytest.approx(-(2 * p.vehicle_mass_kg + p.payload_mass_kg) * p.g_m_s2)
    assert np.allclose(u[0:2], -u[3:5])


def test_paper_eqs_50_to_53():
    lin = linearize(PointMassParams(payload_mass_kg=99.76), Formation(), 0.01)
    assert round(lin.A[13, 6], 5) == -1.18756  # Eq. 50 (with m_l = 99.76 kg, g = 9.80665)
    assert np.round(lin.A_zeta, 4).tolist() == [[0, 1], [-1.1876, 0]]
    assert np.round(lin.B_zeta * 1e3, 4).tolist() == [[0] * 6, [-0.5051, 0, 0, -0.5051, 0, 0]]
    assert round(lin.Phi[0, 0], 4) == 0.9999 and round(lin.Phi[1, 1], 4) == 0.9999
    assert round(lin.Phi[0, 1], 3) == 0.010 and round(lin.Phi[1, 0], 4) == -0.0119
    assert np.round(lin.Psi * 1e5, 4).tolist() == [[-0.0025, 0, 0, -0.0025, 0, 0],
                                                  [-0.5051, 0, 0, -0.5051, 0, 0]]


def test_psi_matches_the_papers_inverse_formula(rng):
    for _ in range(5):
        params, formation = random_setup(rng)
        lin = linearize(params, formation, dt_s=rng.uniform(0.001, 0.1))
        assert np.allclose(lin.Phi, scipy.linalg.expm(lin.A_zeta * lin.dt_s), rtol=1e-12)
        psi_paper = np.linalg.solve(lin.A_zeta, (lin.Phi - np.eye(2)) @ lin.B_zeta)
        assert np.allclose(lin.Psi, psi_paper, rtol=1e-8, atol=1e-20)


def test_discretize_handles_singular_a():
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    phi, psi = discretize(a, b, 0.1)
    assert np.allclose(phi, [[1, 0.1], [0, 1]]) and np.allclose(psi, [[0.005], [0.1]])
    with pytest.raises(ParameterError, match="dt_s"):
        discretize(a, b, 0.0)


def test_drag_couples_zeta_dot_into_the_vehicles():
    d = 50.0
    params = PointMassParams(payload_mass_kg=99.76, payload_drag_n_m_s_rad=d)
    lin = linearize(params)
    m_mat = np.array(pointmass_model().mass_matrix(lin.y_bar[:7], params.vector()))
    assert np.allclose(lin.A[7:14, 13], -d * np.linalg.inv(m_mat)[:, 6], rtol=1e-10)
    assert lin.A_zeta[1, 1] == pytest.approx(-d * np.linalg.inv(m_mat)[6, 6])
    assert np.abs(lin.A[7:9, 13]).max() > 0  # horizontal rows feel it


def test_linearize_rejects_formations_that_do_not_fit():
    with pytest.raises(ParameterError, match="must be below 2 L"):
        linearize(PointMassParams(cable_length_m=4.0), Formation(gamma_bar_m=(8.0, 0.0, 0.0)))


def test_equilibrium_force_is_affine_in_the_payload_mass():
    """Eq. 22 at any payload mass equals base + m_l per_kg; at no payload each vehicle
    carries exactly its own weight."""
    from slungload.model.linear import equilibrium_force_affine

    p = PointMassParams(vehicle_mass_kg=70.0, cable_length_m=15.0, g_m_s2=9.81)
    base, per_kg = equilibrium_force_affine(p, (0.0, 10.0, 0.0))
    np.testing.assert_array_equal(base, [0, 0, -9.81 * 70, 0, 0, -9.81 * 70])
    for m_l in (1.0, 37.0, 150.0):
        u = equilibrium_force(p.model_copy(update={"payload_mass_kg": m_l}), (0.0, 10.0, 0.0))
        np.testing.assert_allclose(base + m_l * per_kg, u, rtol=1e-13, atol=1e-10)
