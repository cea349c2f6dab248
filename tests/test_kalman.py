"""The Kalman filter with process noise (``kf``): against filterpy's KalmanFilter on the
same model and data, and in closed loop against the FGDF."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from slungload.core.component import Stepper
from slungload.estimation.kalman import kalman_component, process_noise
from slungload.model.linear import linearize
from slungload.params import Formation, PointMassParams
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario


def test_process_noise_is_white_acceleration():
    dt, q = 0.01, 2.0
    np.testing.assert_allclose(process_noise(q, dt),
                               q * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]]))


def test_matches_filterpy_on_a_noisy_forced_swing():
    lin = linearize(PointMassParams(payload_mass_kg=99.76), Formation(gamma_bar_m=(0, 10, 0)),
                    0.01)
    rng = np.random.default_rng(3)
    n = 3000
    u = rng.normal(0, 40.0, (n, 6))
    x = np.array([0.05, 0.0])
    z = np.empty(n)
    for k in range(n):  # the true swing, measured with R = 2e-5
        z[k] = x[0] + rng.normal(0, np.sqrt(2e-5))
        x = lin.Phi @ x + lin.Psi @ u[k]
    q, r = 1e-4, 2e-5
    p0 = np.diag([8e-8, 9e-8])
    comp = kalman_component()
    st = Stepper(comp, {"phi": lin.Phi.ravel(), "psi": lin.Psi.ravel(),
                        "Q": process_noise(q, 0.01).ravel(), "r": r},
                 {"x_prior": [0.0, 0.0], "P_prior": p0.ravel()})
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=6)
    kf.F, kf.B, kf.H = lin.Phi, lin.Psi, np.array([[1.0, 0.0]])
    kf.Q, kf.R, kf.P, kf.x = process_noise(q, 0.01), np.array([[r]]), p0.copy(), np.zeros(2)
    zeros = {name: np.zeros(comp.inputs.width(name)) for name in comp.inputs.names}
    worst = 0.0
    for k in range(n):
        out = st.step(**(zeros | {"z_rad": [z[k]], "u_ned_n": u[k]}))
        kf.update(z[k])
        worst = max(worst, float(np.max(np.abs(out["x_hat"] - kf.x))))
        assert out["trace_E"][0] == pytest.approx(np.trace(kf.P), rel=1e-9)
        kf.predict(u=u[k])
    assert worst < 1e-12


def test_in_closed_loop_as_good_as_the_fgdf():
    """Case 2 without PC (20 s): the two filters' swing-estimate errors are within 15 %."""
    sc = load_scenario("case2")
    fgdf = run_scenario(sc, False, duration_s=40.0)
    kf = run_scenario(sc, False, duration_s=40.0, estimator="kf")
    a, b = fgdf.indicators.zeta_rms_error_deg, kf.indicators.zeta_rms_error_deg
    assert b == pytest.approx(a, rel=0.15)
    raw = np.sqrt(np.nanmean((kf.series["zeta_m_rad"] - kf.series["zeta_rad"]) ** 2))
    assert np.radians(b) < 0.5 * raw  # filtering pays
