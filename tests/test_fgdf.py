"""The FGDF (estimation/fgdf.py) against filterpy, its CasADi twin, closed forms and data.

Data: the paper's Case 2 swing model, linearize(PointMassParams(payload_mass_kg=99.76))
(gamma_bar = [0, 10, 0] m, L = 15 m, dt = 0.01 s), driven by random input forces.
"""

import math

import numpy as np
import pytest
import scipy.signal
from filterpy.kalman import KalmanFilter

from slungload.estimation.fgdf import (
    DEFAULT_BETA,
    DEFAULT_E_MINUS0,
    DEFAULT_R_STAR_RAD2,
    FGDF,
    effective_measurement_noise,
    fgdf_steady_state,
    sweep_fading_factor,
)
from slungload.model.linear import linearize
from slungload.params import ParameterError, PointMassParams

R_TRUE = 1.98e-5  # rad^2, the paper's true R in Case 2


@pytest.fixture(scope="module")
def lin():
    return linearize(PointMassParams(payload_mass_kg=99.76))


def _forces(rng, n, scale_n=1.0):
    """Random input forces (n, 6), NED N: white noise low-passed at 0.5 Hz (2nd order)."""
    b, a = scipy.signal.butter(2, 0.5 * 2 * 0.01)
    return scale_n * scipy.signal.lfilter(b, a, rng.normal(size=(n, 6)), axis=0)


def _linear_swing(lin, u, x0=(0.0, 0.0)):
    """True swing x^(k) (n, 2) of the linear model x^(k+1) = Phi x^(k) + Psi u^(k)."""
    x = np.array(x0, float)
    out = np.empty((len(u), 2))
    for k, uk in enumerate(u):
        out[k] = x
        x = lin.Phi @ x + lin.Psi @ uk
    return out


def _pendulum_swing(lin, u, substeps=10):
    """True swing of the nonlinear pendulum zeta'' = -omega^2 sin(zeta) + B_zeta[1] u (RK4,
    zero-order-hold u): the linear model's physics with the small-angle assumption removed."""
    w2 = lin.swing_frequency_rad_s**2
    bu = u @ lin.B_zeta[1]
    h = lin.dt_s / substeps
    z, zd = 0.0, 0.0
    out = np.empty((len(u), 2))
    for k, f in enumerate(bu):
        out[k] = z, zd
        for _ in range(substeps):
            k1z, k1d = zd, -w2 * math.sin(z) + f
            k2z, k2d = zd + h / 2 * k1d, -w2 * math.sin(z + h / 2 * k1z) + f
            k3z, k3d = zd + h / 2 * k2d, -w2 * math.sin(z + h / 2 * k2z) + f
            k4z, k4d = zd + h * k3d, -w2 * math.sin(z + h * k3z) + f
            z += h / 6 * (k1z + 2 * k2z + 2 * k3z + k4z)
            zd += h / 6 * (k1d + 2 * k2d + 2 * k3d + k4d)
    return out


def _swing_with_peak(lin, rng, n, peak_deg):
    """Forces scaled so the linear swing peaks at peak_deg; (u, x_true)."""
    u = _forces(rng, n)
    x = _linear_swing(lin, u)
    s = math.radians(peak_deg) / np.max(np.abs(x[:, 0]))
    return u * s, x * s


def _run(f, z, u):
    return np.array([f.step(zk, uk) for zk, uk in zip(z, u, strict=True)])


def _rms(e):
    return float(np.sqrt(np.mean(np.square(e))))


# ----------------------------------------------------------------------------- filterpy
def test_equals_filterpy_fading_memory_kalman_filter(lin):
    """FGDF == filterpy KalmanFilter with Q = 0 and alpha = 1/sqrt(beta).

    filterpy's predict is P = alpha^2 F P F^T + Q (``_alpha_sq``: the setter squares alpha),
    so alpha multiplies P's square root and alpha^2 = 1/beta. Its update uses the Joseph form
    (I-KH) P (I-KH)^T + K R K^T, equal to (I - K H) P for the optimal K: the two agree to
    round-off. Measured here over 3000 ticks: max |dx| 6e-16 rad (swing up to 0.12 rad),
    max |dE|/max|E| 6e-14, max |dK|/max|K| 6e-14.
    """
    rng = np.random.default_rng(7)
    n = 3000
    u = rng.normal(0.0, 300.0, size=(n, 6))  # white random forces, N
    x_true = _linear_swing(lin, u, x0=(0.05, -0.02))
    z = x_true[:, 0] + rng.normal(0.0, math.sqrt(R_TRUE), n)

    f = FGDF.from_linear(lin)
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=6)
    kf.F, kf.B = lin.Phi.copy(), lin.Psi.copy()
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[DEFAULT_R_STAR_RAD2]])
    kf.Q = np.zeros((2, 2))
    kf.P = np.array(DEFAULT_E_MINUS0)
    kf.x = np.zeros((2, 1))
    kf.alpha = 1.0 / math.sqrt(DEFAULT_BETA)
    assert kf._alpha_sq == pytest.approx(1.0 / DEFAULT_BETA, rel=1e-15)

    dx = de = dk = 0.0
    for k in range(n):
        x_hat = f.step(z[k], u[k])
        kf.update(z[k])
        dx = max(dx, np.max(np.abs(x_hat - kf.x_post.ravel())))
        de = max(de, np.max(np.abs(f.E - kf.P_post)) / np.max(np.abs(kf.P_post)))
        dk = max(dk, np.max(np.abs(f.gain - kf.K.ravel())) / np.max(np.abs(kf.K)))
        kf.predict(u=u[k].reshape(6, 1))
        dx = max(dx, np.max(np.abs(f.x_prior - kf.x_prior.ravel())))
        de = max(de, np.max(np.abs(f.E_prior - kf.P_prior)) / np.max(np.abs(kf.P_prior)))
    assert dx < 1e-12  # rad, rad/s
    assert de < 1e-12  # relative to |E|, whose entries are ~1e-8
    assert dk < 1e-12


# ----------------------------------------------------------------------------- CasADi
def test_component_equals_the_numpy_filter(lin):
    """The flight software's FGDF component (CasADi) and the NumPy class, tick by tick."""
    from slungload.core.component import Stepper
    from slungload.estimation.fgdf import fgdf_component, fgdf_parameters

    rng = np.random.default_rng(11)
    n = 2000
    u, x_true = _swing_with_peak(lin, rng, n, 5.0)
    z = x_true[:, 0] + rng.normal(0.0, math.sqrt(R_TRUE), n)
    z[500] = np.nan  # a missing measurement: both skip the update
    f = FGDF.from_linear(lin)
    comp = fgdf_component()
    st = Stepper(comp, fgdf_parameters(lin.Phi, lin.Psi),
                 {"x_prior": f.x_prior, "E_prior": f.E_prior.ravel()})
    zeros = {name: np.zeros(comp.inputs.width(name)) for name in comp.inputs.names}
    worst = 0.0
    for k in range(n):
        x_hat = f.step(z[k], u[k])
        out = st.step(**(zeros | {"z_rad": [z[k]], "u_ned_n": u[k]}))
        state = st.state
        worst = max(worst, np.max(np.abs(out["x_hat"] - x_hat)),
                    np.max(np.abs(state["x_prior"] - f.x_prior)),
                    abs(out["trace_E"][0] - f.trace_E) / f.trace_E,
                    np.max(np.abs(state["E_prior"] - f.E_prior.ravel())) / np.max(f.E_prior))
    assert worst < 1e-12


# ----------------------------------------------------------------------------- tick meaning
def test_tick_semantics(lin):
    """Tick 0 updates the paper's prior E-(0) with z(0) directly; x(k|k) does not depend on
    u(k); z=None skips the update; reset() goes back to tick 0."""
    f = FGDF.from_linear(lin)
    e0 = np.array(DEFAULT_E_MINUS0)
    z0 = 0.01
    k0 = e0[:, 0] / (e0[0, 0] + DEFAULT_R_STAR_RAD2)
    x_hat = f.step(z0, np.zeros(6))
    np.testing.assert_allclose(x_hat, k0 * z0, rtol=1e-15)
    np.testing.assert_allclose(f.gain, k0, rtol=1e-15)
    assert f.steps == 1
    assert f.residual == pytest.approx(z0 - x_hat[0], rel=1e-15)
    assert f.residual == pytest.approx((1 - k0[0]) * f.innovation, rel=1e-12)

    g = FGDF.from_linear(lin)
    u = np.full(6, 200.0)
    assert np.array_equal(g.step(z0, u), x_hat)  # x(0|0) ignores u(0) ...
    assert not np.allclose(g.x_prior, f.x_prior)  # ... which only enters x-(1)
    np.testing.assert_allclose(g.x_prior, lin.Phi @ x_hat + lin.Psi @ u, rtol=1e-15)
    np.testing.assert_allclose(g.E_prior, lin.Phi @ g.E @ lin.Phi.T / DEFAULT_BETA, rtol=1e-14)

    prior, e_prior = g.x_prior, g.E_prior
    g.step(None, np.zeros(6))
    assert np.array_equal(g.x_hat, prior) and np.array_equal(g.E, e_prior)
    assert np.array_equal(g.gain, np.zeros(2))
    g.reset()
    assert g.steps == 0
    diag = FGDF.from_linear(lin, e_minus0=(8e-8, 9e-8))  # the scenario files' diagonal
    assert np.array_equal(diag.E_prior, e0)
    assert np.array_equal(g.x_prior, np.zeros(2)) and np.array_equal(g.E_prior, e0)
    assert g.trace_E == pytest.approx(17e-8)


# ----------------------------------------------------------------------------- steady state
def test_steady_state_against_closed_forms(lin):
    """The steady-state check: E-_11 = (beta^-2 - 1) R* = 7.8e-8, E-_22 ~ omega^2 E-_11 = 9.3e-8.

    E-_11 is exact: for 2 states and a scalar measurement, det E = det E- R*/S (update) and
    det E-' = det(Phi)^2 det E / beta^2 (prediction), so in steady state
    S = H E- H^T + R* = R* det(Phi)^2 / beta^2; the undamped swing has det Phi = 1.
    E-_22 is not: in the coordinates (zeta, zeta_dot/omega) Phi is a rotation by
    theta = omega dt, and the steady information matrix is
    R* E-^-1 = sum_j beta^j h_j h_j^T, h_j = [cos j theta, -sin j theta], i.e.
    (S I + [[a, -b], [-b, -a]]) / 2 with S = beta/(1-beta), a + ib = G = q/(1-q),
    q = beta e^(2 i theta). So E-_22 / (omega^2 E-_11) = (S + a)/(S - a) = 1.0148 here: the
    "omega^2 times" is right to 1.5 % because the swing turns theta/(1-beta) = 5.4 rad within
    the filter's memory, and the oscillating terms a/S ~ 0.7 % nearly average out.
    Measured: E-_11 = 7.8235e-8, E-_22 = 9.4288e-8 (omega^2 E-_11 = 9.2908e-8).
    """
    beta, r = DEFAULT_BETA, DEFAULT_R_STAR_RAD2
    f = FGDF.from_linear(lin)
    ss = f.steady_state()
    w = lin.swing_frequency_rad_s
    assert np.linalg.det(lin.Phi) == pytest.approx(1.0, abs=1e-12)
    e11 = (beta**-2 - 1) * r
    assert e11 == pytest.approx(7.8e-8, rel=0.005)
    assert ss.E_prior[0, 0] == pytest.approx(e11, rel=1e-9)
    assert ss.innovation_variance_rad2 == pytest.approx(r / beta**2, rel=1e-12)
    np.testing.assert_allclose(f.steady_state_gain()[0], 1 - beta**2, rtol=1e-9)
    # E-_22 against omega^2 E-_11 (about 9.3e-8) within 2 %, and the exact series
    assert ss.E_prior[1, 1] == pytest.approx(w**2 * e11, rel=0.02)
    s_sum = beta / (1 - beta)
    g = (q := beta * np.exp(2j * w * lin.dt_s)) / (1 - q)
    info = 0.5 * np.array([[s_sum + g.real, -g.imag], [-g.imag, s_sum - g.real]]) / r
    scale = np.diag([1.0, w])  # zeta_dot = omega * (normalised coordinate)
    np.testing.assert_allclose(ss.E_prior, scale @ np.linalg.inv(info) @ scale, rtol=1e-9)
    # the paper's E-(0) = diag(8, 9)e-8 is this steady state, to 5 %
    np.testing.assert_allclose(np.diag(ss.E_prior), [8e-8, 9e-8], rtol=0.05)
    # the recursion converges to it from the paper's E-(0)
    for _ in range(6000):
        f.step(0.0, np.zeros(6))
    np.testing.assert_allclose(f.E_prior, ss.E_prior, rtol=1e-4)
    np.testing.assert_allclose(f.gain, ss.gain, rtol=1e-4)


def test_steady_state_det_identity_with_damping():
    """E-_11 = R* (det(Phi)^2 / beta^2 - 1) holds for a damped swing too (d = 50)."""
    lin_d = linearize(PointMassParams(payload_mass_kg=99.76, payload_drag_n_m_s_rad=50.0))
    det = np.linalg.det(lin_d.Phi)
    assert det < 1.0 - 1e-6
    for beta in (0.99, 0.998, 0.9995):
        ss = fgdf_steady_state(lin_d.Phi, beta, 1.95e-5)
        assert ss.E_prior[0, 0] == pytest.approx(1.95e-5 * (det**2 / beta**2 - 1), rel=1e-8)


def test_steady_state_without_fading_is_zero(lin):
    ss = fgdf_steady_state(lin.Phi, 1.0, 1.95e-5)
    assert np.array_equal(ss.gain, np.zeros(2)) and np.array_equal(ss.E_prior, np.zeros((2, 2)))


# ----------------------------------------------------------------------------- performance
def test_estimate_beats_raw_measurement(lin):
    """A 7 deg noise-driven swing measured with R = 1.98e-5 (0.255 deg): the FGDF with the
    paper's tuning and the true forces. Linear truth: 0.013 deg RMS (19.6x better than raw);
    nonlinear pendulum truth: 0.014 deg (17x). A point-mass prototype saw 8x (its
    zeta_m also carried Eq. 38's own -0.65 zeta^3 error)."""
    rng = np.random.default_rng(5)
    n = 6000
    u, x_lin = _swing_with_peak(lin, rng, n, 7.0)
    after = np.arange(n) * lin.dt_s >= 5.0  # skip the first 5 s
    for x_true, better in ((x_lin, 10.0), (_pendulum_swing(lin, u), 8.0)):
        assert np.degrees(np.max(np.abs(x_true[:, 0]))) == pytest.approx(7.0, rel=0.02)
        z = x_true[:, 0] + rng.normal(0.0, math.sqrt(R_TRUE), n)
        est = _run(FGDF.from_linear(lin), z, u)
        raw = _rms(z[after] - x_true[after, 0])
        err = _rms(est[after, 0] - x_true[after, 0])
        assert raw == pytest.approx(math.sqrt(R_TRUE), rel=0.03)
        assert err * better < raw
        # the rate too, well under the ~0.25 deg/s a finite difference of filtered z gives
        assert np.degrees(_rms(est[after, 1] - x_true[after, 1])) < 0.05


def test_large_swing_defeats_linear_model(lin):
    """At a 34 deg swing of the pendulum (forces that swing the linear model to 32 deg) the
    linear model's period is wrong and the estimate is worse than the raw measurement, as
    a point-mass prototype found (0.8 deg vs 0.255): keep swings moderate. Measured: 0.8-0.9 deg
    against 0.255 deg raw; 0.20 deg (barely better than raw) at a 20 deg swing."""
    rng = np.random.default_rng(5)
    n = 6000
    u, _ = _swing_with_peak(lin, rng, n, 32.0)
    x_true = _pendulum_swing(lin, u)
    assert 33.0 < np.degrees(np.max(np.abs(x_true[:, 0]))) < 36.0
    z = x_true[:, 0] + rng.normal(0.0, math.sqrt(R_TRUE), n)
    est = _run(FGDF.from_linear(lin), z, u)
    after = np.arange(n) * lin.dt_s >= 5.0
    assert _rms(est[after, 0] - x_true[after, 0]) > _rms(z[after] - x_true[after, 0])


# ----------------------------------------------------------------------------- tuning
def test_effective_measurement_noise(lin):
    """R~ = <rho^2>/(1 - HK) = R* <nu^2/S>; on data the model fits exactly it estimates the
    noise variance; the sweep brackets the beta where R~ = R*."""
    rng = np.random.default_rng(3)
    n = 6000
    u, x_true = _swing_with_peak(lin, rng, n, 7.0)
    noise = rng.normal(0.0, math.sqrt(R_TRUE), n)
    z = x_true[:, 0] + noise
    f = FGDF.from_linear(lin)
    rho, nu, s, gains = (np.empty(n) for _ in range(4))
    for k in range(n):
        f.step(z[k], u[k])
        rho[k], nu[k], s[k] = f.residual, f.innovation, f.innovation_variance
        gains[k] = f.gain[0]
    tail = slice(500, None)
    k_ss = f.steady_state_gain()
    r_tilde = effective_measurement_noise(rho[tail], k_ss)
    # per-sample gains: the identity R~ = R* <nu^2 / S> holds exactly
    r_tilde_k = effective_measurement_noise(rho[tail], np.column_stack([gains, gains])[tail])
    assert r_tilde_k == pytest.approx(DEFAULT_R_STAR_RAD2 * np.mean(nu[tail] ** 2 / s[tail]),
                                      rel=1e-10)  # fmt: skip
    assert r_tilde == pytest.approx(r_tilde_k, rel=1e-4)  # gain at steady state after 5 s
    # against this noise realisation's mean square to 1 % (the filter's own error adds
    # H E- H^T / R* ~ 0.4 %), and against R itself to 5 % (sampling: sqrt(2/N) ~ 2 %)
    assert r_tilde == pytest.approx(np.mean(noise[tail] ** 2), rel=0.01)
    assert r_tilde == pytest.approx(R_TRUE, rel=0.05)

    betas = [0.95, 0.98, 0.99, 0.998]
    sw = sweep_fading_factor(z[:3000], u[:3000], lin.Phi, lin.Psi, betas,
                             r_star=1.96e-5, skip_steps=500)  # fmt: skip
    assert sw.r_tilde_rad2.shape == (4,)
    i = int(np.flatnonzero(np.diff(np.sign(sw.r_tilde_rad2 - 1.96e-5)))[0])
    assert betas[i] < sw.beta_star < betas[i + 1]
    assert _sweep_consistent(sw, lin, z[:3000], u[:3000])


def _sweep_consistent(sw, lin, z, u):
    """The sweep's R~ at its last beta equals a hand-run filter's."""
    f = FGDF.from_linear(lin, beta=sw.betas[-1], r_star=sw.r_star_rad2)
    rho, hk = np.empty(len(z)), np.empty(len(z))
    for k in range(len(z)):
        f.step(z[k], u[k])
        rho[k], hk[k] = f.residual, f.gain[0]
    return sw.r_tilde_rad2[-1] == pytest.approx(np.mean(rho[500:] ** 2 / (1 - hk[500:])))


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"beta": 0.0}, "beta"),
        ({"beta": -0.5}, "beta"),
        ({"beta": 1.0001}, "beta"),
        ({"beta": float("nan")}, "beta"),
        ({"beta": "x"}, "beta"),
        ({"r_star": 0.0}, "r_star"),
        ({"r_star": -1e-5}, "r_star"),
        ({"r_star": float("inf")}, "r_star"),
        ({"e_minus0": [[8e-8, 1e-8], [0.0, 9e-8]]}, "e_minus0"),  # not symmetric
        ({"e_minus0": [[8e-8, 0.0], [0.0, -9e-8]]}, "e_minus0"),  # indefinite
        ({"e_minus0": [[8e-8, 9e-8], [9e-8, 8e-8]]}, "e_minus0"),  # singular-ish, indefinite
        ({"e_minus0": np.zeros((2, 2))}, "e_minus0"),
        ({"e_minus0": np.eye(3)}, "e_minus0"),
        ({"x0": [0.0, 0.0, 0.0]}, "x0"),
        ({"x0": [float("nan"), 0.0]}, "x0"),
        ({"dt_s": 0.0}, "dt_s"),
    ],
)
def test_bad_parameters_name_the_field(lin, kwargs, field):
    with pytest.raises(ParameterError, match=rf"^{field}\b"):
        FGDF.from_linear(lin, **kwargs)


def test_bad_model_and_inputs(lin):
    with pytest.raises(ParameterError, match=r"^phi\b"):
        FGDF(np.eye(3), lin.Psi)
    with pytest.raises(ParameterError, match=r"^psi\b"):
        FGDF(lin.Phi, np.zeros((3, 6)))
    with pytest.raises(ParameterError, match=r"^e_minus0\b"):
        FGDF.from_linear(lin).reset(e_minus0=-np.eye(2))
    f = FGDF.from_linear(lin)
    with pytest.raises(ValueError, match=r"^u\b"):
        f.step(0.0, np.zeros(5))
    with pytest.raises(ValueError, match=r"^z\b"):
        f.step([0.0, 1.0], np.zeros(6))
    with pytest.raises(ParameterError, match=r"^beta\b"):
        fgdf_steady_state(lin.Phi, 2.0)
    with pytest.raises(ValueError, match="gain"):
        effective_measurement_noise([1e-3, 2e-3, 1e-3], [0.004] * 3)  # (N,), not (N, 2)
    with pytest.raises(ValueError, match="H K"):
        effective_measurement_noise([1e-3], [1.0, 0.0])
