"""Fading Gaussian Deterministic Filter (FGDF) for the swing state (Sec. 3.2).

Model: x^(k+1) = Phi x^(k) + Psi u^(k), z^(k) = H x^(k) + nu^(k), H = [1, 0] (Eq. 39), with
x = [zeta, zeta_dot] (rad, rad/s), u = [u1; u2] the input forces (6, NED, N) and z = zeta_m
of Eq. 38 (rad). There is no process noise; the gain minimises the faded least-squares cost
J_n = sum_k beta^(n-k) (z^(k) - H x^(k))^2 / R* over the model trajectory, which gives a
Kalman-like recursion whose prediction covariance is inflated by 1/beta:

    predict  x- = Phi x + Psi u ;              E- = Phi E Phi^T / beta
    gain     K  = E- H^T (H E- H^T + R*)^-1
    update   x  = x- + K (z - H x-) ;          E  = (I - K H) E-

This is a fading-memory Kalman filter with Q = 0 and alpha^2 = 1/beta (Dan Simon's form, as in
filterpy's ``KalmanFilter.alpha``). Only E/R* matters for the gain.

What "tick k" means
-------------------
One :meth:`FGDF.step` per flight-computer tick (100 Hz). At tick k (t_k = k dt):

- ``z`` is z^(k) = zeta_m^(k), measured at t_k;
- ``u`` is u^(k), the input force applied over [t_k, t_k+1) (zero-order hold, as Psi assumes);
  it is the same u^(k) that enters Eq. 38 at tick k;
- the returned estimate is x~^(k) = x(k|k), the swing state at t_k given z^(0..k); it does not
  depend on u^(k). After the call the filter holds the prediction x-^(k+1), E-^(k+1).

This is the paper's predict-then-update recursion with the prediction for tick k+1 moved to
the end of tick k: the filter is initialised with the paper's prior at tick 0,
x-^(0) = x(0) = 0 and E-^(0) = diag(8, 9)e-8, so the first call updates that prior with z^(0)
directly, with no prediction before it. The carried state is therefore the *prior*
(x-, E-); the posterior (x~, E) is an output.

E (the nominal covariance) is the posterior one, (I - K H) E-, whose trace is what the paper
plots in Fig. 10b. Matrices E are flattened row-major (numpy ``E.ravel()``) where a vector is
needed; they are symmetric, so the column-major order is the same.

Two forms: :func:`fgdf_component`, the CasADi step the flight software compiles into its
tick (the estimator protocol of :mod:`slungload.estimation.interface`), and the NumPy
class :class:`FGDF`, the same arithmetic with its diagnostics (gain, innovation, residual)
for offline use and sweeps; tests hold them equal.

Tuning (the paper cites it without detail): after the transient, the
effective measurement noise is R~ = <rho^2> / (1 - H K), rho = z - H x~ the post-fit residual
(see :func:`effective_measurement_noise`); sweep beta and take beta* where R~(beta*) = R*
(:func:`sweep_fading_factor`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.estimation.interface import ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS
from slungload.model.linear import LinearModel
from slungload.params import ParameterError

__all__ = [
    "FGDF_PLUGIN",
    "fgdf_component",
    "fgdf_parameters",
    "H_SWING",
    "DEFAULT_BETA",
    "DEFAULT_R_STAR_RAD2",
    "DEFAULT_E_MINUS0",
    "FGDF",
    "FGDFSteadyState",
    "FadingFactorSweep",
    "fgdf_steady_state",
    "effective_measurement_noise",
    "sweep_fading_factor",
]

H_SWING = np.array([1.0, 0.0])  # Eq. 39
DEFAULT_BETA = 0.998  # paper, Sec. 4.5
DEFAULT_R_STAR_RAD2 = 1.95e-5  # paper, Sec. 4.5 (the true R was 1.98e-5)
DEFAULT_E_MINUS0 = ((8e-8, 0.0), (0.0, 9e-8))  # paper's E-(0), rad^2, rad^2/s, rad^2/s^2


# --------------------------------------------------------------------------- validation
def _check_beta(beta) -> float:
    try:
        b = float(beta)
    except (TypeError, ValueError):
        raise ParameterError(f"beta = {beta!r}: must be a number in (0, 1]") from None
    if not 0.0 < b <= 1.0:
        raise ParameterError(f"beta = {beta!r}: the fading factor must be in (0, 1]")
    return b


def _check_r_star(r_star) -> float:
    try:
        r = float(r_star)
    except (TypeError, ValueError):
        raise ParameterError(f"r_star = {r_star!r}: must be a number > 0 (rad^2)") from None
    if not (np.isfinite(r) and r > 0.0):
        raise ParameterError(f"r_star = {r_star!r}: the assigned noise variance must be "
                             "finite and > 0 (rad^2)")  # fmt: skip
    return r


def _check_spd(name: str, e) -> np.ndarray:
    m = np.array(e, dtype=float)
    if m.shape == (2,):
        m = np.diag(m)  # a diagonal, as the scenario files give E-(0)
    elif m.shape == (4,):
        m = m.reshape(2, 2)
    if m.shape != (2, 2):
        raise ParameterError(f"{name}: shape {m.shape}: must be 2x2, 4 flattened or a "
                             "diagonal of 2")  # fmt: skip
    if not np.all(np.isfinite(m)):
        raise ParameterError(f"{name} = {m.tolist()}: must be finite")
    scale = np.max(np.abs(m))
    if abs(m[0, 1] - m[1, 0]) > 1e-12 * scale:
        raise ParameterError(f"{name} = {m.tolist()}: must be symmetric")
    m = 0.5 * (m + m.T)
    if not (scale > 0 and np.all(np.linalg.eigvalsh(m) > 0)):
        raise ParameterError(f"{name} = {m.tolist()}: must be positive definite "
                             f"(eigenvalues {np.linalg.eigvalsh(m).tolist()})")  # fmt: skip
    return m


def _check_vector(name: str, v, n: int) -> np.ndarray:
    a = np.array(v, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ParameterError(f"{name}: shape {np.shape(v)}: must have {n} elements")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} = {a.tolist()}: must be finite")
    return a


def _check_model(phi, psi) -> tuple[np.ndarray, np.ndarray]:
    phi_a = np.array(phi, dtype=float)
    if phi_a.shape != (2, 2) or not np.all(np.isfinite(phi_a)):
        raise ParameterError(f"phi: shape {phi_a.shape}: must be a finite 2x2 matrix")
    psi_a = np.array(psi, dtype=float)
    if psi_a.ndim == 1:
        psi_a = psi_a.reshape(2, -1)
    if psi_a.ndim != 2 or psi_a.shape[0] != 2 or not np.all(np.isfinite(psi_a)):
        raise ParameterError(f"psi: shape {psi_a.shape}: must be a finite 2 x n_u matrix")
    return phi_a, psi_a


# --------------------------------------------------------------------------- numerics
def _update_np(x_prior, e_prior, z, r_star):
    """One measurement update: (x~, E, K, innovation, innovation variance)."""
    c = e_prior[:, 0]  # E- H^T
    s = c[0] + r_star  # H E- H^T + R*
    k = c / s
    innov = z - x_prior[0]
    x_post = x_prior + k * innov
    e_post = e_prior - np.outer(c, c) / s  # (I - K H) E-, exactly symmetric
    return x_post, e_post, k, innov, s


def _predict_np(x_post, e_post, u, phi, psi, beta):
    x_prior = phi @ x_post + psi @ u
    p = phi @ e_post @ phi.T
    return x_prior, 0.5 * (p + p.T) / beta


# --------------------------------------------------------------------------- steady state
@dataclass(frozen=True)
class FGDFSteadyState:
    """Steady state of the FGDF Riccati recursion (independent of the data).

    Attributes
    ----------
    E_prior : steady E- (2x2; rad^2, rad^2/s, rad^2/s^2)
    E : steady posterior E = (I - K H) E-
    gain : steady K (2: 1, 1/s)
    innovation_variance_rad2 : H E- H^T + R*, rad^2
    """

    E_prior: np.ndarray
    E: np.ndarray
    gain: np.ndarray
    innovation_variance_rad2: float


def fgdf_steady_state(phi, beta: float = DEFAULT_BETA,
                      r_star: float = DEFAULT_R_STAR_RAD2) -> FGDFSteadyState:  # fmt: skip
    """Steady state by the discrete algebraic Riccati equation with Q = 0.

    With F = Phi / sqrt(beta) the prediction E-^(k+1) = F E^(k) F^T is a Kalman filter's with
    Q = 0, so E- solves X = F X F^T - F X H^T (H X H^T + R*)^-1 H X F^T: scipy's
    ``solve_discrete_are(F^T, H^T, 0, R*)``. When every eigenvalue of F is within the unit
    circle (beta = 1 with an undamped swing, or heavy damping) the limit is E- = 0, K = 0:
    the filter's memory is then infinite and the gain decays to zero.

    Closed forms (for the tests): with n = 2 states and a scalar measurement,
    det E^(k) = det E-^(k) R*/S^(k) and det E-^(k+1) = det(Phi)^2 det E^(k) / beta^2, so in
    steady state S = R* det(Phi)^2 / beta^2 and E-_11 = S - R* = R* (det(Phi)^2 / beta^2 - 1),
    exactly; for the undamped swing det Phi = 1 and E-_11 = (beta^-2 - 1) R*.
    """
    phi_a, _ = _check_model(phi, np.zeros((2, 1)))
    beta = _check_beta(beta)
    r_star = _check_r_star(r_star)
    f = phi_a / np.sqrt(beta)
    h = H_SWING.reshape(1, 2)
    if np.max(np.abs(np.linalg.eigvals(f))) <= 1.0 + 1e-12:
        zero = np.zeros((2, 2))
        return FGDFSteadyState(zero, zero.copy(), np.zeros(2), r_star)
    try:
        e_prior = scipy.linalg.solve_discrete_are(f.T, h.T, np.zeros((2, 2)),
                                                  np.array([[r_star]]))  # fmt: skip
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(f"phi, beta = {beta!r}: no stabilising steady state of the "
                             f"FGDF Riccati equation ({exc})") from exc  # fmt: skip
    e_prior = 0.5 * (e_prior + e_prior.T)
    _, e_post, k, _, s = _update_np(np.zeros(2), e_prior, 0.0, r_star)
    return FGDFSteadyState(e_prior, e_post, k, float(s))


# --------------------------------------------------------------------------- tuning
def effective_measurement_noise(residuals, gain) -> float:
    """Effective measurement noise R~ = <rho^2> / (1 - H K), rad^2.

    Parameters
    ----------
    residuals : array (N,), rad
        Post-fit residuals rho^(k) = z^(k) - H x~^(k) (:attr:`FGDF.residual`), taken after the
        filter's transient (the caller selects the samples). <.> is the plain mean of rho^2
        (mean square, not de-meaned).
    gain : array (2,) or (N, 2)
        The gain K (only H K = K[0] is used): one steady gain, or the gain of every sample,
        in which case R~ = <rho_k^2 / (1 - H K_k)>, the same for a constant gain.

    Notes
    -----
    Why: rho = (1 - H K) nu with nu = z - H x- the innovation, and 1 - H K = R*/S with
    S = H E- H^T + R* the nominal innovation variance, so R~ = (1 - H K) <nu^2> = R* <nu^2>/S.
    R~ = R* exactly when the innovations have the variance the filter assumes (the normalised
    innovation is consistent); beta* is the fading factor where that holds.
    """
    rho = np.asarray(residuals, dtype=float).reshape(-1)
    if rho.size == 0:
        raise ValueError("residuals: empty")
    k = np.asarray(gain, dtype=float)
    if k.ndim not in (1, 2) or k.shape[-1] != 2:
        raise ValueError(f"gain: shape {k.shape}: must be (2,) or (N, 2)")
    hk = k[..., 0]
    if hk.ndim == 1 and hk.shape != rho.shape:
        raise ValueError(f"gain: shape {k.shape} does not match residuals {rho.shape}")
    if np.any(hk >= 1.0):
        raise ValueError("gain: H K must be < 1")
    return float(np.mean(rho**2 / (1.0 - hk)))


@dataclass(frozen=True)
class FadingFactorSweep:
    """R~(beta) over a recorded run (:func:`sweep_fading_factor`).

    Attributes
    ----------
    betas : the fading factors tried
    r_tilde_rad2 : R~ at each beta, rad^2
    r_star_rad2 : the assigned R*
    beta_star : beta where R~ = R*, by linear interpolation between the two neighbouring
        betas whose R~ - R* change sign (the first such pair); None if it never does
    """

    betas: np.ndarray
    r_tilde_rad2: np.ndarray
    r_star_rad2: float
    beta_star: float | None


def sweep_fading_factor(z, u, phi, psi, betas: Sequence[float], *,
                        r_star: float = DEFAULT_R_STAR_RAD2, e_minus0=DEFAULT_E_MINUS0,
                        x0=(0.0, 0.0), skip_steps: int = 500) -> FadingFactorSweep:  # fmt: skip
    """Run the FGDF over z (N,), u (N, n_u) for each beta; R~ from the samples after
    ``skip_steps`` (the transient) with the per-sample gains."""
    z_a = np.asarray(z, dtype=float).reshape(-1)
    u_a = np.asarray(u, dtype=float)
    if u_a.ndim != 2 or u_a.shape[0] != z_a.size:
        raise ValueError(f"u: shape {u_a.shape}: must be (N, n_u) with N = {z_a.size}")
    if not 0 <= skip_steps < z_a.size:
        raise ValueError(f"skip_steps = {skip_steps}: must be in [0, {z_a.size})")
    bs = np.array([_check_beta(b) for b in betas])
    r_t = np.empty(bs.size)
    for i, b in enumerate(bs):
        f = FGDF(phi, psi, beta=b, r_star=r_star, e_minus0=e_minus0, x0=x0)
        rho = np.empty(z_a.size)
        hk = np.empty(z_a.size)
        for k in range(z_a.size):
            f.step(z_a[k], u_a[k])
            rho[k], hk[k] = f.residual, f.gain[0]
        r_t[i] = float(np.mean(rho[skip_steps:] ** 2 / (1.0 - hk[skip_steps:])))
    r_star = float(r_star)
    d = r_t - r_star
    beta_star = None
    for i in range(bs.size - 1):
        if d[i] == 0.0:
            beta_star = float(bs[i])
            break
        if d[i] * d[i + 1] < 0.0:
            beta_star = float(bs[i] + (bs[i + 1] - bs[i]) * d[i] / (d[i] - d[i + 1]))
            break
    else:
        if bs.size and d[-1] == 0.0:
            beta_star = float(bs[-1])
    return FadingFactorSweep(bs, r_t, r_star, beta_star)


# --------------------------------------------------------------------------- the filter
class FGDF:
    """The FGDF on the swing model; one :meth:`step` per 100 Hz tick (see the module doc).

    Parameters
    ----------
    phi : (2, 2) state transition over one tick (Eq. 52)
    psi : (2, n_u) input matrix, rad/N and rad/(s N) (Eq. 53; the paper's Gamma)
    beta : fading factor, 0 < beta <= 1 (paper 0.998)
    r_star : assigned measurement noise variance R*, rad^2 (paper 1.95e-5)
    e_minus0 : prior nominal covariance E-^(0), 2x2 symmetric positive definite
        (paper diag(8, 9)e-8); also accepted flattened (4) or as its diagonal (2), the
        scenario files' form
    x0 : prior state x-^(0) = [zeta, zeta_dot] (rad, rad/s) (paper 0)
    dt_s : the tick Phi, Psi were computed for, s (informational)

    Notes
    -----
    ``u`` is the input force the model was linearised in: the total u = [u1; u2] (NED N) of
    Eq. 30. For the hover models of :func:`slungload.model.linear.linearize`,
    B_zeta u_bar = 0 to round-off (B_zeta sees the forces along x_H; u_bar's horizontal part
    lies along gamma_bar, normal to it), so the total force and its deviation from u_bar give
    the same prediction.
    """

    def __init__(self, phi, psi, beta: float = DEFAULT_BETA,
                 r_star: float = DEFAULT_R_STAR_RAD2, e_minus0=DEFAULT_E_MINUS0,
                 x0=(0.0, 0.0), *, dt_s: float | None = None) -> None:  # fmt: skip
        self._phi, self._psi = _check_model(phi, psi)
        self._beta = _check_beta(beta)
        self._r_star = _check_r_star(r_star)
        self._e_minus0 = _check_spd("e_minus0", e_minus0)
        self._x0 = _check_vector("x0", x0, 2)
        if dt_s is not None and not (np.isfinite(dt_s) and dt_s > 0):
            raise ParameterError(f"dt_s = {dt_s!r}: must be > 0 (s)")
        self.dt_s = None if dt_s is None else float(dt_s)
        self.reset()

    @classmethod
    def from_linear(cls, lin: LinearModel, **kwargs) -> FGDF:
        """The FGDF on ``lin``'s Phi, Psi (its dt_s); keyword arguments as the constructor's."""
        kwargs.setdefault("dt_s", lin.dt_s)
        return cls(lin.Phi, lin.Psi, **kwargs)

    # ---- configuration (read-only)
    @property
    def phi(self) -> np.ndarray:
        return self._phi.copy()

    @property
    def psi(self) -> np.ndarray:
        return self._psi.copy()

    @property
    def beta(self) -> float:
        return self._beta

    @property
    def r_star(self) -> float:
        """R*, rad^2."""
        return self._r_star

    @property
    def n_inputs(self) -> int:
        return self._psi.shape[1]

    # ---- run
    def reset(self, x0=None, e_minus0=None) -> None:
        """Back to tick 0: prior x-^(0) = x0, E-^(0) = e_minus0 (the constructor's by default;
        values given here replace them for later resets too)."""
        if x0 is not None:
            self._x0 = _check_vector("x0", x0, 2)
        if e_minus0 is not None:
            self._e_minus0 = _check_spd("e_minus0", e_minus0)
        self._x_prior = self._x0.copy()
        self._e_prior = self._e_minus0.copy()
        self._x_hat = self._x0.copy()
        self._e = self._e_minus0.copy()
        self._k = np.zeros(2)
        self._innovation = float("nan")
        self._residual = float("nan")
        self._s = float("nan")
        self._steps = 0

    def step(self, z, u) -> np.ndarray:
        """Tick k: update with z = zeta_m^(k) (rad), then predict with u = u^(k) (n_u, NED N).

        Returns x~^(k) = x(k|k) = [zeta, zeta_dot] (rad, rad/s), a copy. ``z=None`` (or NaN)
        means no measurement this tick: the posterior is the prior and the gain is zero.
        """
        u_a = np.asarray(u, dtype=float).reshape(-1)
        if u_a.shape != (self.n_inputs,):
            raise ValueError(f"u: shape {np.shape(u)}: must have {self.n_inputs} elements")
        if z is not None:
            z_a = np.asarray(z, dtype=float).reshape(-1)
            if z_a.shape != (1,):
                raise ValueError(f"z: shape {np.shape(z)}: must be a scalar (rad)")
            z = float(z_a[0])
        if z is None or not np.isfinite(z):
            self._x_hat, self._e = self._x_prior.copy(), self._e_prior.copy()
            self._k = np.zeros(2)
            self._innovation = self._residual = float("nan")
            self._s = float(self._e_prior[0, 0] + self._r_star)
        else:
            x, e, k, innov, s = _update_np(self._x_prior, self._e_prior, z, self._r_star)
            self._x_hat, self._e, self._k, self._s = x, e, k, float(s)
            self._innovation = float(innov)
            self._residual = z - float(x[0])
        self._x_prior, self._e_prior = _predict_np(self._x_hat, self._e, u_a,
                                                   self._phi, self._psi, self._beta)  # fmt: skip
        self._steps += 1
        return self._x_hat.copy()

    # ---- state after the last step
    @property
    def steps(self) -> int:
        """Ticks taken since reset; after tick k's call this is k + 1."""
        return self._steps

    @property
    def x_hat(self) -> np.ndarray:
        """x(k|k) of the last tick (rad, rad/s); before the first step, x-^(0)."""
        return self._x_hat.copy()

    @property
    def E(self) -> np.ndarray:
        """Posterior nominal covariance (I - K H) E- of the last tick; before the first step,
        E-^(0)."""
        return self._e.copy()

    @property
    def trace_E(self) -> float:
        """trace E (mixed units rad^2 + rad^2/s^2, as the paper's Fig. 10b)."""
        return float(np.trace(self._e))

    @property
    def gain(self) -> np.ndarray:
        """The gain K applied at the last tick (1, 1/s); zero before the first step or when
        the last tick had no measurement."""
        return self._k.copy()

    @property
    def x_prior(self) -> np.ndarray:
        """Prediction x-^(k+1) for the next tick (rad, rad/s): the carried state."""
        return self._x_prior.copy()

    @property
    def E_prior(self) -> np.ndarray:
        """E-^(k+1), the carried covariance."""
        return self._e_prior.copy()

    @property
    def innovation(self) -> float:
        """nu = z - H x- of the last tick, rad (NaN without a measurement)."""
        return self._innovation

    @property
    def innovation_variance(self) -> float:
        """Nominal S = H E- H^T + R* of the last tick, rad^2."""
        return self._s

    @property
    def residual(self) -> float:
        """Post-fit residual rho = z - H x~ of the last tick, rad (NaN without a
        measurement); rho = (1 - H K) nu."""
        return self._residual

    # ---- analysis
    def steady_state(self) -> FGDFSteadyState:
        """Steady E-, E, K (:func:`fgdf_steady_state`)."""
        return fgdf_steady_state(self._phi, self._beta, self._r_star)

    def steady_state_gain(self) -> np.ndarray:
        """Steady gain K (1, 1/s), from the discrete Riccati equation with Q = 0 on
        Phi / sqrt(beta)."""
        return self.steady_state().gain


# --------------------------------------------------------------------------- the component
def _fgdf_body(s, u, p):
    """One tick of :meth:`FGDF.step` (update with z, skipped when z is not finite; then
    predict with u)."""
    xp, e_prior = s["x_prior"], ca.reshape(s["E_prior"], 2, 2).T
    c = e_prior[:, 0]
    s_inn = c[0] + p["r_star"]
    gain = c / s_inn
    z = u["z_rad"]
    x_upd = xp + gain * (z - xp[0])
    e_upd = e_prior - ca.mtimes(c, c.T) / s_inn
    z_ok = ca.fabs(z) < ca.inf
    x_hat = ca.if_else(z_ok, x_upd, xp)
    e_post = ca.if_else(z_ok, e_upd, e_prior)
    phi = ca.reshape(p["phi"], 2, 2).T
    psi = ca.reshape(p["psi"], -1, 2).T
    xp_next = phi @ x_hat + psi @ u["u_ned_n"]
    e_pred = ca.mtimes(ca.mtimes(phi, e_post), phi.T)
    e_pred = 0.5 * (e_pred + e_pred.T) / p["beta"]
    return ({"x_prior": xp_next, "E_prior": ca.reshape(e_pred.T, 4, 1)},
            {"x_hat": x_hat, "trace_E": e_post[0, 0] + e_post[1, 1]})  # fmt: skip


def fgdf_component() -> Component:
    """The FGDF as a flight-software component (the estimator protocol of
    :mod:`slungload.estimation.interface`). State ``x_prior`` (2), ``E_prior`` (4,
    row-major); parameters ``phi`` (4) and ``psi`` (12), row-major, ``r_star`` (rad^2),
    ``beta``."""
    return Component.define(
        "fgdf", state=Layout.of(("x_prior", 2), ("E_prior", 4)), inputs=ESTIMATOR_INPUTS,
        outputs=ESTIMATOR_OUTPUTS,
        params=Layout.of(("phi", 4), ("psi", 12), ("r_star", 1), ("beta", 1)),
        body=_fgdf_body)  # fmt: skip


def fgdf_parameters(phi, psi, beta: float = DEFAULT_BETA,
                    r_star: float = DEFAULT_R_STAR_RAD2) -> dict[str, np.ndarray]:
    """The component's parameters for a model (Phi, Psi) and a tuning, checked."""
    phi, psi = _check_model(phi, psi)
    return {"phi": phi.ravel(), "psi": psi.ravel(), "r_star": _check_r_star(r_star),
            "beta": _check_beta(beta)}


def _fgdf_parameters(context) -> dict:
    est = context.scenario.estimation
    return fgdf_parameters(context.linear.Phi, context.linear.Psi, est.beta, est.r_star_rad2)


def _fgdf_initial_state(context) -> dict:
    est = context.scenario.estimation
    return {"x_prior": _check_vector("x0", est.x0, 2),
            "E_prior": _check_spd("e_minus0", np.diag(est.e_minus0)).ravel()}


FGDF_PLUGIN = Plugin("fgdf", "estimator", "Fading Gaussian Deterministic Filter (the paper's)",
                     component=fgdf_component, parameters=_fgdf_parameters,
                     initial_state=_fgdf_initial_state)  # fmt: skip
