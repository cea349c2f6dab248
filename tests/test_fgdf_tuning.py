"""FGDF tuning (studies/fgdf_tuning.py) on a short Case 2 record."""

from __future__ import annotations

import numpy as np
import pytest

from slungload.sim.scenario import load_scenario
from slungload.studies.fgdf_tuning import (
    _crossing,
    kalman_sweep,
    plot_tuning,
    tune_fgdf,
)


@pytest.fixture(scope="module")
def short():
    return tune_fgdf(load_scenario("case2"), betas=(0.9, 0.95, 0.99, 0.998, 0.9999),
                     duration_s=12.0, kalman_q=(1e-5, 1e-2, 1e1))  # fmt: skip


def test_record_is_what_the_runner_measured(short):
    from slungload.sim.runner import run_scenario

    run = run_scenario(load_scenario("case2"), False, duration_s=12.0)  # compiled loop
    np.testing.assert_allclose(short.z_rad, run.series["zeta_m_rad"], atol=1e-9)
    assert short.u_n.shape == (1200, 6)
    # agent 1's force of the previous tick (Eq. 38 pairs them so), t_d = 4 ticks late
    np.testing.assert_allclose(short.u_n[5:, 0:3], run.series["u_hat_1_n"][:-5], atol=1e-6)


def test_sweep_and_beta_star(short):
    d = short.r_tilde_rad2 - short.r_star_rad2
    assert np.all(np.diff(short.r_tilde_rad2) > 0)  # R~ grows with beta here
    if short.beta_star is not None:
        i = np.searchsorted(short.betas, short.beta_star)
        assert d[i - 1] < 0 < d[i]
    assert short.rms_error_at_paper_beta_deg < short.rms_raw_deg
    assert short.beta_paper == 0.998
    assert short.summary()["scenario"] == "case2"


def test_crossing():
    assert _crossing(np.array([0.0, 1.0, 2.0]), np.array([-1.0, -0.5, 0.5])) == 1.5
    assert _crossing(np.array([0.0, 1.0]), np.array([1.0, 2.0])) is None


def test_kalman_with_no_noise_and_no_process_noise_tracks_the_model():
    """A noiseless free swing: the Kalman filter's error is small for any q."""
    from slungload.model.linear import linearize

    lin = linearize()
    n = 800
    x = np.array([0.02, 0.0])
    zs = np.empty(n)
    for k in range(n):
        zs[k] = x[0]
        x = lin.Phi @ x
    t = np.arange(n) * lin.dt_s
    ks = kalman_sweep(zs, np.zeros((n, 6)), zs, t, lin.Phi, lin.Psi, lin.dt_s, 1.95e-5,
                      qs=(1e-6, 1e-2), e_minus0=((1e-3, 0), (0, 1e-3)))  # fmt: skip
    assert np.all(ks.rms_error_deg < 0.01)


def test_plot(short, tmp_path):
    p = plot_tuning(short, tmp_path / "tuning.png")
    assert p.stat().st_size > 10_000


@pytest.mark.slow
def test_case2_beta_star():
    res = tune_fgdf(load_scenario("case2"))
    assert res.beta_star is not None
    assert 0.9 < res.beta_star < 0.9999
