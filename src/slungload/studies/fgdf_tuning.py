"""FGDF tuning on a closed-loop run: R~(beta), beta*, the true error,
and a standard Kalman filter with process noise on the same measurements.

:func:`tune_fgdf` runs the scenario with payload control off (so the filter does not
act on the run) through the runner's plain-Python loop with a recording estimator: an
FGDF with the scenario's settings that keeps Eq. 38's z^(k) and the six input forces
u^(k) = [u^_1; u^_2] it is given each tick, exactly what the runner's FGDF sees (agent
1's own data t_d late and agent 2's as received). No series has to be added to the
runner. Over that record it then

- sweeps the fading factor: R~(beta) = <rho^2 / (1 - H K)> after the transient
  (:func:`slungload.estimation.fgdf.sweep_fading_factor`), and beta* where R~ = R*;
- runs each FGDF against the plant's true zeta: RMS error after the transient (the
  figure the runner reports, at the tick the estimate is used);
- runs a standard (non-fading) Kalman filter on the same Phi, Psi, H and R = R* with
  process noise Q = q G G^T, G = [dt^2 / 2, dt] (white angular acceleration of spectral
  level q / dt, rad^2/s^4 per tick), over a sweep of q: its RMS error and its R~(q), and
  q* where R~(q) = R*.

The true measurement noise (variance of z - zeta about its mean) is reported next to
the assigned R*.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from slungload.estimation.fgdf import FGDF, sweep_fading_factor
from slungload.sim.indicators import measurement_noise_variance, rms_error_deg

__all__ = ["DEFAULT_BETAS", "DEFAULT_Q", "KalmanSweep", "TuningResult", "RecordingFGDF",
           "kalman_sweep", "tune_fgdf", "plot_tuning"]  # fmt: skip

DEFAULT_BETAS = (0.9, 0.93, 0.95, 0.96, 0.97, 0.98, 0.985, 0.99, 0.993, 0.995, 0.996, 0.997,
                 0.998, 0.9985, 0.999, 0.9995, 0.9999)  # fmt: skip
DEFAULT_Q = tuple(10.0 ** np.arange(-6.0, 4.01, 0.5))
PAPER_BETA = 0.998
TRANSIENT_S = 5.0


class RecordingFGDF:
    """An FGDF plug-in estimator (the plain-Python estimator protocol) that records what it
    is fed (``z`` rad, ``u`` NED N)."""

    def __init__(self, fgdf: FGDF) -> None:
        self.fgdf = fgdf
        self.z: list[float] = []
        self.u: list[np.ndarray] = []

    def reset(self, context) -> None:
        self.fgdf.reset()
        self.z.clear()
        self.u.clear()

    def step(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        z, u = float(inputs["z_rad"][0]), np.array(inputs["u_ned_n"], dtype=float)
        self.z.append(z)
        self.u.append(u)
        return {"x_hat": self.fgdf.step(z, u), "trace_E": np.array([self.fgdf.trace_E])}


@dataclass(frozen=True)
class KalmanSweep:
    """Standard Kalman filter over a sweep of process-noise levels q (rad^2/s^4).

    ``rms_error_deg`` and ``r_tilde_rad2`` per q; ``q_star`` where R~ = R* (log-linear
    interpolation, None if it does not cross); ``q_best`` the q of least RMS error."""

    q: np.ndarray
    rms_error_deg: np.ndarray
    r_tilde_rad2: np.ndarray
    q_star: float | None
    q_best: float
    rms_error_at_q_star_deg: float | None


@dataclass(frozen=True)
class TuningResult:
    """What :func:`tune_fgdf` found (angles rad unless the name says deg).

    Attributes
    ----------
    scenario_name, seed
    betas, r_tilde_rad2 : the sweep, R~(beta)
    r_star_rad2 : assigned R*
    r_true_rad2 : the measurement's true noise variance (z - zeta about its mean)
    beta_star : beta where R~ = R* (None if the sweep does not cross)
    beta_paper : 0.998
    beta_at_true_r : beta where R~ equals the true noise variance (what beta* would be
        with R* = the true R)
    rms_error_deg : FGDF's RMS error against the true zeta per beta (after 5 s)
    rms_error_at_beta_star_deg, rms_error_at_paper_beta_deg
    rms_raw_deg : RMS of z - zeta (the raw measurement)
    best_beta : the beta of least RMS error in the sweep
    kalman : :class:`KalmanSweep`
    t_s, z_rad, u_n, zeta_true_rad : the record
    """

    scenario_name: str
    seed: int
    betas: np.ndarray
    r_tilde_rad2: np.ndarray
    r_star_rad2: float
    r_true_rad2: float
    beta_star: float | None
    beta_paper: float
    beta_at_true_r: float | None
    rms_error_deg: np.ndarray
    rms_error_at_beta_star_deg: float | None
    rms_error_at_paper_beta_deg: float
    rms_raw_deg: float
    best_beta: float
    kalman: KalmanSweep
    t_s: np.ndarray = field(repr=False)
    z_rad: np.ndarray = field(repr=False)
    u_n: np.ndarray = field(repr=False)
    zeta_true_rad: np.ndarray = field(repr=False)

    def summary(self) -> dict:
        k = self.kalman
        return {"scenario": self.scenario_name, "seed": self.seed,
                "beta_star": self.beta_star, "beta_paper": self.beta_paper,
                "beta_at_true_r": self.beta_at_true_r,
                "r_star_rad2": self.r_star_rad2, "r_true_rad2": self.r_true_rad2,
                "rms_error_at_beta_star_deg": self.rms_error_at_beta_star_deg,
                "rms_error_at_paper_beta_deg": self.rms_error_at_paper_beta_deg,
                "best_beta": self.best_beta,
                "rms_error_best_beta_deg": float(np.min(self.rms_error_deg)),
                "rms_raw_deg": self.rms_raw_deg,
                "kalman_q_star": k.q_star, "kalman_rms_at_q_star_deg": k.rms_error_at_q_star_deg,
                "kalman_q_best": k.q_best,
                "kalman_rms_best_deg": float(np.min(k.rms_error_deg))}  # fmt: skip


def _fgdf_run(z, u, phi, psi, beta, r_star, e_minus0, x0) -> np.ndarray:
    f = FGDF(phi, psi, beta=beta, r_star=r_star, e_minus0=e_minus0, x0=x0)
    out = np.empty(z.size)
    for k in range(z.size):
        out[k] = f.step(z[k], u[k])[0]
    return out


def _kalman_run(z, u, phi, psi, q_noise, r, e0, x0):
    """Standard KF (update, then predict) with process noise covariance ``q_noise`` (2x2);
    returns (zeta estimates, rho, H K)."""
    n = z.size
    x = np.array(x0, float)
    e = np.array(e0, float)
    est, rho, hk = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        s = e[0, 0] + r
        kg = e[:, 0] / s
        x = x + kg * (z[k] - x[0])
        e = e - np.outer(e[:, 0], e[:, 0]) / s
        est[k], rho[k], hk[k] = x[0], z[k] - x[0], kg[0]
        x = phi @ x + psi @ u[k]
        e = phi @ e @ phi.T + q_noise
    return est, rho, hk


def kalman_sweep(z, u, zeta_true, t_s, phi, psi, dt_s: float, r_star: float,
                 qs: Sequence[float] = DEFAULT_Q, e_minus0=((8e-8, 0), (0, 9e-8)),
                 x0=(0.0, 0.0)) -> KalmanSweep:  # fmt: skip
    """Kalman filter with Q = q G G^T (G = [dt^2/2, dt]) for each q, on the same data."""
    z, u = np.asarray(z, float), np.asarray(u, float)
    skip = t_s >= t_s[0] + TRANSIENT_S
    qs = np.asarray(qs, float)
    rms, rt = np.empty(qs.size), np.empty(qs.size)
    g = np.array([0.5 * dt_s**2, dt_s])
    gg = np.outer(g, g)
    for i, q in enumerate(qs):
        est, rho, hk = _kalman_run(z, u, phi, psi, q * gg, r_star, np.asarray(e_minus0, float),
                                   x0)  # fmt: skip
        rms[i] = rms_error_deg(zeta_true, est, t_s, TRANSIENT_S)
        rt[i] = float(np.mean(rho[skip] ** 2 / (1 - hk[skip])))
    q_star = None
    d = rt - r_star
    for i in range(qs.size - 1):
        if d[i] * d[i + 1] < 0:
            lo, hi = np.log10(qs[i]), np.log10(qs[i + 1])
            lq = lo + (hi - lo) * d[i] / (d[i] - d[i + 1])
            q_star = float(10.0**lq)
            break
    at_star = None
    if q_star is not None:
        est, _, _ = _kalman_run(z, u, phi, psi, q_star * gg, r_star,
                                np.asarray(e_minus0, float), x0)  # fmt: skip
        at_star = rms_error_deg(zeta_true, est, t_s, TRANSIENT_S)
    return KalmanSweep(qs, rms, rt, q_star, float(qs[int(np.argmin(rms))]), at_star)


def _crossing(x: np.ndarray, d: np.ndarray) -> float | None:
    """First x where d changes sign (linear interpolation), None if it does not."""
    for i in range(x.size - 1):
        if d[i] == 0.0:
            return float(x[i])
        if d[i] * d[i + 1] < 0.0:
            return float(x[i] + (x[i + 1] - x[i]) * d[i] / (d[i] - d[i + 1]))
    return None


def tune_fgdf(scenario, betas: Sequence[float] = DEFAULT_BETAS, seed: int | None = None, *,
              duration_s: float | None = None, kalman_q: Sequence[float] = DEFAULT_Q
              ) -> TuningResult:  # fmt: skip
    """Run ``scenario`` with payload control off, record Eq. 38's z and the input forces,
    sweep beta (ascending) and compare with a Kalman filter (see the module doc)."""
    from slungload.sim.runner import run_scenario

    if scenario.estimation.payload_mass_kg is None:
        raise ValueError(f"scenario {scenario.name!r}: the FGDF needs "
                         "estimation.payload_mass_kg (Case 1 has no filter)")
    from slungload.sim.onboard_model import onboard_model

    est = scenario.estimation
    lin = onboard_model(scenario).linearization()
    e0 = np.diag(est.e_minus0)
    rec = RecordingFGDF(FGDF.from_linear(lin, beta=est.beta, r_star=est.r_star_rad2,
                                         e_minus0=e0, x0=est.x0))  # fmt: skip
    run = run_scenario(scenario, False, estimator=rec, seed=seed, duration_s=duration_s)
    seed = run.summary["seed"]
    t = run.series["t_s"]
    zeta = run.series["zeta_rad"]
    z = np.asarray(rec.z)
    u = np.asarray(rec.u)
    skip = int(np.searchsorted(t, t[0] + TRANSIENT_S))
    bs = np.sort(np.asarray(betas, float))
    sweep = sweep_fading_factor(z, u, lin.Phi, lin.Psi, bs, r_star=est.r_star_rad2,
                                e_minus0=e0, x0=est.x0, skip_steps=skip)  # fmt: skip
    rms = np.array([rms_error_deg(zeta, _fgdf_run(z, u, lin.Phi, lin.Psi, b, est.r_star_rad2,
                                                  e0, est.x0), t, TRANSIENT_S) for b in bs])
    at_star = None
    if sweep.beta_star is not None:
        at_star = rms_error_deg(zeta, _fgdf_run(z, u, lin.Phi, lin.Psi, sweep.beta_star,
                                                est.r_star_rad2, e0, est.x0), t, TRANSIENT_S)
    at_paper = rms_error_deg(zeta, _fgdf_run(z, u, lin.Phi, lin.Psi, PAPER_BETA,
                                             est.r_star_rad2, e0, est.x0), t, TRANSIENT_S)
    kal = kalman_sweep(z, u, zeta, t, lin.Phi, lin.Psi, lin.dt_s, est.r_star_rad2, kalman_q,
                       e0, est.x0)  # fmt: skip
    r_true = measurement_noise_variance(z, zeta, t, TRANSIENT_S)
    return TuningResult(
        scenario.name, int(seed), bs, sweep.r_tilde_rad2, est.r_star_rad2, r_true,
        sweep.beta_star, PAPER_BETA, _crossing(bs, sweep.r_tilde_rad2 - r_true),
        rms, at_star, at_paper, rms_error_deg(zeta, z, t, TRANSIENT_S),
        float(bs[int(np.argmin(rms))]), kal, t, z, u, zeta)  # fmt: skip


def plot_tuning(result: TuningResult, path: str | Path) -> Path:
    """R~(beta) against R*, with beta* and the paper's 0.998 marked; the RMS error of the
    FGDF per beta and the Kalman filter's per q. Written as PNG."""
    from slungload.analysis.plots import new_figure

    fig, axes = new_figure(1, 3, figsize=(15, 4.2))
    one_minus = 1.0 - result.betas
    ax = axes[0]
    ax.loglog(one_minus, result.r_tilde_rad2, "o-", label="R~(beta)")
    ax.axhline(result.r_star_rad2, color="k", ls="--", label=f"R* = {result.r_star_rad2:.3g}")
    ax.axhline(result.r_true_rad2, color="g", ls=":", label=f"true R = {result.r_true_rad2:.3g}")
    if result.beta_star is not None:
        ax.axvline(1 - result.beta_star, color="r", label=f"beta* = {result.beta_star:.5f}")
    ax.axvline(1 - result.beta_paper, color="m", ls="-.", label="paper 0.998")
    ax.set_xlabel("1 - beta")
    ax.set_ylabel("rad^2")
    ax.legend(fontsize=8)
    ax.set_title(f"{result.scenario_name}: effective measurement noise")
    ax = axes[1]
    ax.semilogx(one_minus, result.rms_error_deg, "o-", label="FGDF")
    ax.axhline(result.rms_raw_deg, color="g", ls=":", label="raw z")
    ax.axhline(float(np.min(result.kalman.rms_error_deg)), color="c", ls="--",
               label="Kalman, best q")  # fmt: skip
    if result.beta_star is not None:
        ax.axvline(1 - result.beta_star, color="r")
    ax.axvline(1 - result.beta_paper, color="m", ls="-.")
    ax.set_xlabel("1 - beta")
    ax.set_ylabel("RMS error, deg")
    ax.legend(fontsize=8)
    ax.set_title("true estimation error (after 5 s)")
    ax = axes[2]
    k = result.kalman
    ax.loglog(k.q, k.r_tilde_rad2, "o-", label="Kalman R~(q)")
    ax.axhline(result.r_star_rad2, color="k", ls="--")
    ax2 = ax.twinx()
    ax2.semilogx(k.q, k.rms_error_deg, "s-", color="tab:orange", label="RMS error, deg")
    ax2.set_ylabel("RMS error, deg")
    ax.set_xlabel("q, rad^2/s^4")
    ax.set_ylabel("rad^2")
    ax.set_title("standard Kalman filter")
    ax.legend(loc="upper left", fontsize=8)
    ax2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    return p


def _main() -> None:  # pragma: no cover - manual use
    import argparse
    import json

    from slungload.sim.scenario import load_scenario

    ap = argparse.ArgumentParser(description="FGDF tuning: beta* where R~ = R*")
    ap.add_argument("scenario", nargs="?", default="case2")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()
    res = tune_fgdf(load_scenario(args.scenario), seed=args.seed, duration_s=args.duration)
    if args.plot:
        plot_tuning(res, args.plot)
    print(json.dumps(res.summary(), indent=2, default=lambda x: None if x is None or (
        isinstance(x, float) and math.isnan(x)) else x))


if __name__ == "__main__":  # pragma: no cover
    _main()
