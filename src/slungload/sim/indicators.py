"""Performance indicators of Sec. 4.4 from time series (numpy arrays, SI units).

- maneuver time t_m: the run is concluded when, simultaneously, 1) the formation residual
  e_r (Sec. 4.4; Case 3 uses the speed error e_rs < 0.02 m/s instead) is below its threshold
  and 2) |zeta| has stayed below 0.5 deg for 5 s (:func:`maneuver_time`);
- I_zeta(t_m) = int_0^t_m |zeta| dt, deg s (Eq. 48), and zeta_av = I_zeta / t_m, deg;
- E_prop = int_0^t_m sum_j P_sh,j dt (Eq. 49), kJ, for agent 1;
- and, for the estimator: the RMS error of the swing estimate, the measurement noise
  variance R of zeta_m (Eq. 38), and peaks (cable tension).

The paper leaves open whether the 5 s in which |zeta| stays below 0.5 deg count towards t_m
(t_m at the end of that window) or not (t_m at its start); the two differ by exactly 5 s.
:func:`maneuver_time` returns both; ``counting`` selects which one is "the" t_m and is used
as the upper limit of the integrals. The default is "end": the stop criterion fires then, and
that is when the simulation (and the energy bill) ends.

Times are on the run's axis, which starts at t = 0 as the paper's; integrals run from the
first sample t[0] to t_m, and zeta_av divides by t_m - t[0].
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

__all__ = [
    "ManeuverTime",
    "Indicators",
    "maneuver_time",
    "formation_residual",
    "swing_integral_deg_s",
    "average_swing_deg",
    "propulsive_energy_kj",
    "rms_error_deg",
    "measurement_noise_variance",
    "peak",
    "compute_indicators",
]

Counting = Literal["end", "start"]
_DEFAULT_ZETA_THRESHOLD_RAD = math.radians(0.5)


def _time_axis(t_s) -> np.ndarray:
    t = np.asarray(t_s, dtype=float).reshape(-1)
    if t.size < 2:
        raise ValueError("t_s: need at least two samples")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("t_s: must be finite and strictly increasing")
    return t


def _series(name: str, x, n: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape[:1] != (n,):
        raise ValueError(f"{name}: shape {a.shape}: first axis must match t_s ({n} samples)")
    return a


def _check_counting(counting: str) -> None:
    if counting not in ("end", "start"):
        raise ValueError(f"counting = {counting!r}: must be 'end' or 'start'")


@dataclass(frozen=True)
class ManeuverTime:
    """Result of :func:`maneuver_time`.

    Attributes
    ----------
    completed : whether the stop criterion was met within the record
    window_end_s : t_m counting the hold: the first sample time at which both conditions
        hold (None if not completed), s
    window_start_s : window_end_s - hold_s, t_m not counting the hold, s
    counting : which of the two :attr:`t_m_s` returns
    hold_s : the hold time used, s
    """

    completed: bool
    window_end_s: float | None
    window_start_s: float | None
    counting: Counting
    hold_s: float

    @property
    def t_m_s(self) -> float | None:
        """t_m by the chosen counting, s (None if not completed)."""
        return self.window_end_s if self.counting == "end" else self.window_start_s


def maneuver_time(t_s, e_r, zeta_rad, *, e_threshold: float = 0.2,
                  zeta_threshold_rad: float = _DEFAULT_ZETA_THRESHOLD_RAD,
                  hold_s: float = 5.0, counting: Counting = "end",
                  e_must_hold: bool = False) -> ManeuverTime:  # fmt: skip
    """Maneuver time t_m of Sec. 4.4, on the samples.

    The end of the window is the first sample time t_k at which
    1) e_r(t_k) < e_threshold, and
    2) |zeta(t_j)| < zeta_threshold_rad at every sample t_j in [t_k - hold_s, t_k], with the
       window inside the record (t_k - hold_s >= t[0]).
    The start is exactly t_k - hold_s. With ``e_must_hold`` condition 1 must also hold at every
    sample of the window (a stricter reading; the paper's text applies the hold to zeta only).

    Parameters
    ----------
    t_s : (N,) sample times, s, strictly increasing
    e_r : (N,) the error signal of condition 1: e_r of :func:`formation_residual` (m and m/s
        mixed, threshold 0.2) or, for Case 3, the speed error e_rs (m/s, threshold 0.02)
    zeta_rad : (N,) true swing angle, rad
    """
    t = _time_axis(t_s)
    e = _series("e_r", e_r, t.size).reshape(-1)
    z = np.abs(_series("zeta_rad", zeta_rad, t.size).reshape(-1))
    _check_counting(counting)
    if not hold_s >= 0:
        raise ValueError(f"hold_s = {hold_s!r}: must be >= 0 (s)")
    tol = 1e-9 * max(1.0, float(np.max(np.abs(t))))
    loud = ~(z < zeta_threshold_rad)  # NaN counts as violated
    e_ok = e < e_threshold
    # time of the last sample that violates the zeta bound, up to and including sample k
    idx = np.arange(t.size)
    last_loud = np.maximum.accumulate(np.where(loud, idx, -1))
    last_loud_t = np.where(last_loud >= 0, t[np.maximum(last_loud, 0)], -np.inf)
    quiet_window = (last_loud_t < t - hold_s - tol) & (t - hold_s >= t[0] - tol)
    ok = quiet_window & e_ok
    if e_must_hold:
        last_bad = np.maximum.accumulate(np.where(~e_ok, idx, -1))
        last_bad_t = np.where(last_bad >= 0, t[np.maximum(last_bad, 0)], -np.inf)
        ok &= last_bad_t < t - hold_s - tol
    hits = np.flatnonzero(ok)
    if hits.size == 0:
        return ManeuverTime(False, None, None, counting, float(hold_s))
    end = float(t[hits[0]])
    return ManeuverTime(True, end, end - float(hold_s), counting, float(hold_s))


def formation_residual(delta1, eps1, delta2, eps2) -> np.ndarray:
    """e_r = ||[delta1; eps1; delta2; eps2]|| (Sec. 4.4), per sample.

    delta_i = d_bar_i - d_i (m) and eps_i = v_r - v_i (m/s), arrays (..., 3); returns (...).
    The norm mixes m and m/s, as the paper's does.
    """
    parts = [np.asarray(p, dtype=float) for p in (delta1, eps1, delta2, eps2)]
    for name, p in zip(("delta1", "eps1", "delta2", "eps2"), parts, strict=True):
        if p.shape[-1:] != (3,):
            raise ValueError(f"{name}: shape {p.shape}: last axis must have 3 components")
    return np.linalg.norm(np.concatenate(np.broadcast_arrays(*parts), axis=-1), axis=-1)


def _integral_to(t: np.ndarray, y: np.ndarray, t_end: float) -> float:
    """Trapezoid integral of y(t) from t[0] to t_end, y linearly interpolated at t_end."""
    if not t[0] <= t_end <= t[-1] + 1e-9 * max(1.0, abs(t[-1])):
        raise ValueError(f"t_m = {t_end!r}: must lie in the record [{t[0]}, {t[-1]}] s")
    t_end = min(t_end, t[-1])
    n = int(np.searchsorted(t, t_end, side="right"))  # samples t <= t_end
    tt, yy = t[:n], y[:n]
    if tt[-1] < t_end:
        y_end = yy[-1] + (y[n] - yy[-1]) * (t_end - tt[-1]) / (t[n] - tt[-1])
        tt, yy = np.append(tt, t_end), np.append(yy, y_end)
    return float(np.sum(0.5 * (yy[1:] + yy[:-1]) * np.diff(tt)))


def swing_integral_deg_s(t_s, zeta_rad, t_m_s: float) -> float:
    """I_zeta(t_m) = int_{t[0]}^{t_m} |zeta| dt (Eq. 48), deg s, by the trapezoid rule on
    |zeta| (|zeta| interpolated linearly at t_m if it falls between samples)."""
    t = _time_axis(t_s)
    z = np.degrees(np.abs(_series("zeta_rad", zeta_rad, t.size).reshape(-1)))
    return _integral_to(t, z, float(t_m_s))


def average_swing_deg(i_zeta_deg_s: float, t_m_s: float, t0_s: float = 0.0) -> float:
    """zeta_av = I_zeta(t_m) / (t_m - t0), deg (Sec. 4.4; t0 = 0 as in the paper)."""
    duration = float(t_m_s) - float(t0_s)
    if not duration > 0:
        raise ValueError(f"t_m_s = {t_m_s!r}: must be after t0_s = {t0_s!r}")
    return float(i_zeta_deg_s) / duration


def propulsive_energy_kj(t_s, t_m_s: float, *, shaft_power_w=None, tick_energy_j=None,
                         cumulative_energy_j=None) -> float:  # fmt: skip
    """E_prop = int_{t[0]}^{t_m} sum_j P_sh,j dt (Eq. 49), kJ. Give exactly one of:

    shaft_power_w : (N,) or (N, n_rotors), W, at the sample times (summed over rotors);
        integrated by the trapezoid rule;
    tick_energy_j : (N,), J, the energy delivered over [t_k, t_k+1) by tick k (e.g. the exact
        integral kept by the plant); the ticks that start before t_m are summed, the tick that
        straddles t_m pro rata (the last sample's tick is taken to last as long as the one
        before it);
    cumulative_energy_j : (N,), J, energy delivered since t[0] at each sample; interpolated
        linearly at t_m, minus its value at t[0].
    """
    t = _time_axis(t_s)
    given = [x is not None for x in (shaft_power_w, tick_energy_j, cumulative_energy_j)]
    if sum(given) != 1:
        raise ValueError("give exactly one of shaft_power_w, tick_energy_j, "
                         "cumulative_energy_j")  # fmt: skip
    t_m = float(t_m_s)
    if shaft_power_w is not None:
        p = _series("shaft_power_w", shaft_power_w, t.size)
        p = p.reshape(t.size, -1).sum(axis=1)
        return _integral_to(t, p, t_m) / 1000.0
    if cumulative_energy_j is not None:
        c = _series("cumulative_energy_j", cumulative_energy_j, t.size).reshape(-1)
        if not t[0] <= t_m <= t[-1] + 1e-9 * max(1.0, abs(t[-1])):
            raise ValueError(f"t_m = {t_m!r}: must lie in the record [{t[0]}, {t[-1]}] s")
        return (float(np.interp(t_m, t, c)) - float(c[0])) / 1000.0
    e = _series("tick_energy_j", tick_energy_j, t.size).reshape(-1)
    if not t[0] <= t_m <= t[-1] + (t[-1] - t[-2]):
        raise ValueError(f"t_m = {t_m!r}: must lie in the record [{t[0]}, {t[-1]}] s")
    ends = np.append(t[1:], t[-1] + (t[-1] - t[-2]))
    frac = np.clip((t_m - t) / (ends - t), 0.0, 1.0)
    return float(np.sum(e * frac)) / 1000.0


def _after_mask(t: np.ndarray, after_s: float, before_s: float | None) -> np.ndarray:
    m = t >= after_s
    if before_s is not None:
        m &= t <= before_s
    if not np.any(m):
        raise ValueError(f"no samples in [{after_s}, {before_s}] s")
    return m


def rms_error_deg(true_rad, estimate_rad, t_s, after_s: float = 5.0,
                  before_s: float | None = None) -> float:  # fmt: skip
    """RMS of (estimate - true) over the samples with after_s <= t <= before_s, deg.

    Inputs in rad (or rad/s, giving deg/s); after_s skips the estimator's transient.
    """
    t = _time_axis(t_s)
    x = _series("true_rad", true_rad, t.size).reshape(-1)
    y = _series("estimate_rad", estimate_rad, t.size).reshape(-1)
    m = _after_mask(t, after_s, before_s)
    return float(np.degrees(np.sqrt(np.mean((y[m] - x[m]) ** 2))))


def measurement_noise_variance(zeta_m_rad, zeta_true_rad, t_s, after_s: float = 5.0,
                               before_s: float | None = None, *,
                               about: Literal["mean", "zero"] = "mean") -> float:  # fmt: skip
    """The paper's R: variance of the measurement error zeta_m - zeta, rad^2.

    ``about="mean"`` (default): the variance about the error's mean (ddof 0), the noise
    covariance proper; a constant bias (from the accelerometer biases) is left out.
    ``about="zero"``: the mean square, bias included. Samples with after_s <= t <= before_s.
    """
    t = _time_axis(t_s)
    zm = _series("zeta_m_rad", zeta_m_rad, t.size).reshape(-1)
    zt = _series("zeta_true_rad", zeta_true_rad, t.size).reshape(-1)
    m = _after_mask(t, after_s, before_s)
    err = zm[m] - zt[m]
    if about == "mean":
        return float(np.var(err))
    if about == "zero":
        return float(np.mean(err**2))
    raise ValueError(f"about = {about!r}: must be 'mean' or 'zero'")


def peak(x) -> float:
    """max |x| over all samples (NaNs ignored)."""
    a = np.asarray(x, dtype=float)
    if a.size == 0 or np.all(np.isnan(a)):
        raise ValueError("peak: no finite samples")
    return float(np.nanmax(np.abs(a)))


@dataclass(frozen=True)
class Indicators:
    """Sec. 4.4 indicators of one run; field names are the CLI's JSON keys.

    Attributes
    ----------
    t_m_s : maneuver time by ``t_m_counting``, s (None if not completed)
    t_m_window_start_s : t_m not counting the 5 s hold, s (None if not completed)
    t_m_window_end_s : t_m counting the hold, s (None if not completed)
    t_m_counting : "end" or "start": which of the two t_m_s is, and the integrals' limit
    I_zeta_deg_s : int |zeta| dt up to t_m, deg s (None if not completed)
    zeta_av_deg : I_zeta / t_m, deg (None if not completed)
    E_prop_kJ : agent 1's propulsive energy up to t_m, kJ (None if not completed or no power)
    zeta_rms_error_deg : RMS error of the swing estimate after the transient, deg (None
        without an estimate)
    R_measured_rad2 : variance of zeta_m - zeta after the transient, rad^2 (None without
        zeta_m)
    peak_tension_n : peak cable tension, N (None without it)
    completed : whether the stop criterion was met
    """

    t_m_s: float | None
    t_m_window_start_s: float | None
    t_m_window_end_s: float | None
    t_m_counting: Counting
    I_zeta_deg_s: float | None
    zeta_av_deg: float | None
    E_prop_kJ: float | None
    zeta_rms_error_deg: float | None
    R_measured_rad2: float | None
    peak_tension_n: float | None
    completed: bool

    def to_dict(self) -> dict[str, float | bool | str | None]:
        """Plain JSON-ready dict (Python floats, bools, None)."""
        return asdict(self)


def compute_indicators(t_s, e_r, zeta_rad, *, zeta_estimate_rad=None, zeta_measured_rad=None,
                       shaft_power_w=None, tick_energy_j=None, cumulative_energy_j=None,
                       tension_n=None, e_threshold: float = 0.2,
                       zeta_threshold_rad: float = _DEFAULT_ZETA_THRESHOLD_RAD,
                       hold_s: float = 5.0, counting: Counting = "end",
                       after_s: float = 5.0) -> Indicators:  # fmt: skip
    """All indicators of one run from its time series (see the field docs of
    :class:`Indicators`). ``e_r`` and ``e_threshold``: as :func:`maneuver_time` (Case 3
    passes e_rs and 0.02). The energy input: one of the three forms of
    :func:`propulsive_energy_kj`, or none. ``tension_n`` may be (N,) or (N, n_cables)."""
    t = _time_axis(t_s)
    mt = maneuver_time(t, e_r, zeta_rad, e_threshold=e_threshold,
                       zeta_threshold_rad=zeta_threshold_rad, hold_s=hold_s,
                       counting=counting)  # fmt: skip
    t_m = mt.t_m_s
    i_zeta = zeta_av = e_prop = None
    if mt.completed and t_m is not None and t_m > t[0]:
        i_zeta = swing_integral_deg_s(t, zeta_rad, t_m)
        zeta_av = average_swing_deg(i_zeta, t_m, float(t[0]))
        if any(x is not None for x in (shaft_power_w, tick_energy_j, cumulative_energy_j)):
            e_prop = propulsive_energy_kj(t, t_m, shaft_power_w=shaft_power_w,
                                          tick_energy_j=tick_energy_j,
                                          cumulative_energy_j=cumulative_energy_j)  # fmt: skip
    settled = t[-1] > t[0] + after_s  # a run shorter than the transient has no such figures
    rms = (None if zeta_estimate_rad is None or not settled
           else rms_error_deg(zeta_rad, zeta_estimate_rad, t, after_s))  # fmt: skip
    r_meas = (None if zeta_measured_rad is None or not settled
              else measurement_noise_variance(zeta_measured_rad, zeta_rad, t, after_s))  # fmt: skip
    tension = None if tension_n is None else peak(tension_n)
    return Indicators(
        t_m_s=t_m,
        t_m_window_start_s=mt.window_start_s,
        t_m_window_end_s=mt.window_end_s,
        t_m_counting=counting,
        I_zeta_deg_s=i_zeta,
        zeta_av_deg=zeta_av,
        E_prop_kJ=e_prop,
        zeta_rms_error_deg=rms,
        R_measured_rad2=r_meas,
        peak_tension_n=tension,
        completed=mt.completed,
    )
