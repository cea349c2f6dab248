import control as ct
import numpy as np
import pytest

from conftest import random_setup
from slungload.analysis.linear_analysis import (
    analyse,
    controllability_rank,
    measurement_system,
    observability_rank,
    poles,
    state_space,
    swing_state_space,
)
from slungload.model.linear import linearize
from slungload.params import Formation, PointMassParams


@pytest.fixture
def paper_lin():
    return linearize(PointMassParams(payload_mass_kg=99.76))


def test_named_systems(paper_lin):
    sys = state_space(paper_lin)
    assert sys.state_labels[6] == "zeta" and sys.state_labels[13] == "zeta_dot"
    assert sys.input_labels == ["u1_x", "u1_y", "u1_z", "u2_x", "u2_y", "u2_z"]
    sw = swing_state_space(paper_lin)
    assert sw.state_labels == ["zeta", "zeta_dot"] and sw.output_labels == ["zeta_m"]
    swd = swing_state_space(paper_lin, discrete=True)
    assert swd.dt == 0.01 and np.allclose(swd.A, paper_lin.Phi)


def test_discrete_swing_equals_python_control_zoh(paper_lin):
    ref = ct.c2d(swing_state_space(paper_lin), 0.01, method="zoh")
    swd = swing_state_space(paper_lin, discrete=True)
    assert np.allclose(swd.A, ref.A, rtol=1e-12) and np.allclose(swd.B, ref.B, rtol=1e-10)


def test_poles_agree_with_python_control(rng):
    for _ in range(5):
        params, formation = random_setup(rng)
        lin = linearize(params, formation)
        ours = poles(lin)
        ref = ct.poles(state_space(lin))
        # non-zero poles agree; python-control scatters the defective zeros by ~1e-8
        for p in ours[np.abs(ours) > 1e-3]:
            assert np.min(np.abs(ref - p)) < 1e-9
        assert np.sum(np.abs(ours) == 0) == 6


def test_swing_pole_and_period(paper_lin):
    a = analyse(paper_lin)
    w = np.sqrt(-paper_lin.A[13, 6])
    assert np.allclose(sorted(a.swing_poles.imag), [-w, w])
    assert a.swing_period_s == pytest.approx(2 * np.pi / w)
    assert a.swing_period_s == pytest.approx(5.7657, abs=1e-4)
    # the swing mode is a mode of the full model too (A14,1..6 = 0)
    assert np.min(np.abs(a.poles - 1j * w)) < 1e-12


def test_undamped_without_drag_damped_with(paper_lin):
    assert np.allclose(analyse(paper_lin).modes.damping[np.abs(poles(paper_lin)) > 0], 0)
    lin_d = linearize(PointMassParams(payload_mass_kg=99.76, payload_drag_n_m_s_rad=50.0))
    a = analyse(lin_d)
    assert a.modes.damping[np.argmin(np.abs(a.poles.imag - 1.09))] > 0


def test_observability_and_controllability_match_python_control(paper_lin):
    a = analyse(paper_lin)
    assert a.swing_observability_rank == 2
    assert a.full_observability_ranks["r1, r2, a1 (paper)"] == 14
    # acceleration alone cannot see the three translations (position and velocity)
    assert a.full_observability_ranks["a1 only"] == 8
    assert a.full_controllability_rank == 14
    for q in (("r1", "r2", "a1"), ("a1",)):
        c = measurement_system(paper_lin, q).C
        assert observability_rank(paper_lin.A, c) == np.linalg.matrix_rank(
            ct.obsv(paper_lin.A, c))
    assert controllability_rank(paper_lin.A, paper_lin.B) == np.linalg.matrix_rank(
        ct.ctrb(paper_lin.A, paper_lin.B))


def test_rank_detects_an_unobservable_state():
    lin = linearize(PointMassParams(), Formation(gamma_bar_m=(4.0, 0.0, 0.0)))
    assert observability_rank(lin.A_zeta, np.array([[1.0, 0.0]])) == 2
    # measuring zeta_dot alone still sees zeta (zeta_ddot = A14,7 zeta) ...
    assert observability_rank(lin.A_zeta, np.array([[0.0, 1.0]])) == 2
    # ... but not without the pendulum's stiffness
    assert observability_rank(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0, 1.0]])) == 1


def test_format_modes_explains_zero_marginal_damped_and_unstable_poles():
    """Block-diagonal A with known poles: a double integrator (0, 0), an undamped pair
    +-2j, a damped pair (wn 2, zeta 0.1) and one real pole at +0.5."""
    import scipy.linalg

    from slungload.analysis.linear_analysis import format_modes, mode_table

    a = scipy.linalg.block_diag([[0.0, 1.0], [0.0, 0.0]], [[0.0, 1.0], [-4.0, 0.0]],
                                [[0.0, 1.0], [-4.0, -0.4]], [[0.5]])
    text = format_modes(mode_table(np.linalg.eigvals(a)), "test poles")
    lines = text.splitlines()
    assert lines[0] == "test poles [1/s] (7):"
    assert "s = 0 (x2)" in lines[1] and "free motion" in lines[1]
    undamped = [ln for ln in lines if "+-2j" in ln]
    assert len(undamped) == 1 and "damping ratio 0)" in undamped[0]
    assert f"period {np.pi:.4g} s" in undamped[0]
    damped = [ln for ln in lines if "decays" in ln]
    assert len(damped) == 1 and f"-0.2 +- {np.sqrt(4 - 0.2**2):.5g}j" in damped[0]
    assert "damping ratio 0.1:" in damped[0]
    assert any("+0.5" in ln and "grows" in ln for ln in lines)
    assert lines[-1].startswith("  -> unstable")
    assert "-0" not in text.replace("-0.2", "") and "wn 0 " not in text


def test_format_modes_calls_the_open_hover_marginally_stable():
    from slungload.analysis.linear_analysis import format_modes, mode_table

    stable = format_modes(mode_table(np.array([-1.0 + 2.0j, -1.0 - 2.0j, -3.0])))
    assert stable.splitlines()[-1] == ("  -> asymptotically stable: every pole in the left "
                                       "half-plane")
    marginal = format_modes(mode_table(np.array([0.0, 0.0, 1.5j, -1.5j])))
    assert marginal.splitlines()[-1].startswith("  -> marginally stable")
    # a defective double zero as a general eigensolver returns it (+-1e-8) still counts as 0
    scattered = format_modes(mode_table(np.array([1e-8, -1e-8, 1.5j, -1.5j])))
    assert "s = 0 (x2)" in scattered and "unstable" not in scattered
