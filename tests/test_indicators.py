"""Sec. 4.4 indicators (sim/indicators.py) on synthetic signals with known answers."""

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from slungload.sim.indicators import (
    Indicators,
    average_swing_deg,
    compute_indicators,
    formation_residual,
    maneuver_time,
    measurement_noise_variance,
    peak,
    propulsive_energy_kj,
    rms_error_deg,
    swing_integral_deg_s,
)

DT = 0.01
THR = math.radians(0.5)


def _grid(t_end_s, dt=DT):
    return np.arange(round(t_end_s / dt) + 1) * dt


# ----------------------------------------------------------------------------- t_m
def test_maneuver_time_step_signals_exact():
    """|zeta| = 1 deg up to t = 20 s, then 0.1 deg; e_r = 1 before 10 s, then 0.1.

    The last sample violating the bound is t = 20.00, so the first sample whose trailing
    5 s window [t - 5, t] is all quiet is 25.01 s (end counting); the start is 20.01 s."""
    t = _grid(100.0)
    zeta = np.where(t <= 20.0 + 1e-9, math.radians(1.0), math.radians(0.1))
    e_r = np.where(t < 10.0 - 1e-9, 1.0, 0.1)
    end = maneuver_time(t, e_r, zeta)
    assert end.completed
    assert end.window_end_s == pytest.approx(25.01, abs=1e-9)
    assert end.window_start_s == pytest.approx(20.01, abs=1e-9)
    assert end.t_m_s == end.window_end_s
    assert end.window_end_s - end.window_start_s == 5.0  # exactly the hold
    start = maneuver_time(t, e_r, zeta, counting="start")
    assert start.t_m_s == start.window_start_s == end.window_start_s
    # negative swing counts by its magnitude
    assert maneuver_time(t, e_r, -zeta).window_end_s == end.window_end_s
    # e_r binding: it falls below 0.2 only at 40 s, long after the swing settled
    e_late = np.where(t < 40.0 - 1e-9, 1.0, 0.1)
    late = maneuver_time(t, e_late, zeta)
    assert late.window_end_s == pytest.approx(40.0, abs=1e-9)
    assert late.window_start_s == pytest.approx(35.0, abs=1e-9)


def test_maneuver_time_decaying_sinusoid():
    """zeta = 10 deg e^(-t/8) sin(2 pi t / 5.8), e_r = 5 e^(-t/tau_e).

    By hand: the last time |zeta| = 0.5 deg is t_c (found by a root solve on the last lobe
    above the bound; the envelope alone crosses at 8 ln 20 = 23.97 s). With tau_e = 5 s,
    e_r < 0.2 from 5 ln 25 = 16.09 s, so the swing binds: t_m in (t_c + 5, t_c + 5 + dt].
    With tau_e = 12 s, e_r binds: t_m = first sample after 12 ln 25 = 38.63 s."""
    a, tau, w = math.radians(10.0), 8.0, 2 * math.pi / 5.8

    def zeta_fn(t):
        return a * np.exp(-t / tau) * np.sin(w * t)

    t = _grid(80.0)
    zeta = zeta_fn(t)
    # the last crossing of |zeta| = 0.5 deg, on a fine grid then refined
    fine = np.arange(0.0, 40.0, 1e-4)
    i = np.flatnonzero(np.abs(zeta_fn(fine)) >= THR)[-1]
    t_c = brentq(lambda s: abs(zeta_fn(s)) - THR, fine[i], fine[i + 1], xtol=1e-12)
    assert 15.0 < t_c < 8 * math.log(20)

    mt = maneuver_time(t, 5.0 * np.exp(-t / 5.0), zeta)
    assert t_c + 5.0 < mt.window_end_s <= t_c + 5.0 + DT + 1e-9
    assert mt.window_start_s == pytest.approx(mt.window_end_s - 5.0, abs=1e-12)

    mt2 = maneuver_time(t, 5.0 * np.exp(-t / 12.0), zeta)
    t_e = 12.0 * math.log(25.0)
    assert t_e < mt2.window_end_s <= t_e + DT + 1e-9
    assert mt2.window_end_s - mt2.window_start_s == pytest.approx(5.0, abs=1e-12)


def test_maneuver_time_never_met():
    t = _grid(60.0)
    zeta = math.radians(3.0) * np.sin(2 * math.pi * t / 5.8)  # never decays
    mt = maneuver_time(t, np.zeros_like(t), zeta)
    assert not mt.completed and mt.t_m_s is None and mt.window_start_s is None
    # settled swing but e_r never below the threshold
    mt = maneuver_time(t, np.full_like(t, 0.5), np.zeros_like(t))
    assert not mt.completed
    ind = compute_indicators(t, np.zeros_like(t), zeta, shaft_power_w=np.full_like(t, 1e4))
    assert not ind.completed
    assert ind.t_m_s is None and ind.I_zeta_deg_s is None and ind.E_prop_kJ is None


def test_maneuver_time_needs_a_full_window_and_case3_threshold():
    """Quiet from the start: the window [0, 5] must be in the record, so t_m = 5 s (0 s
    not counting it). Case 3's variant: speed error e_rs below 0.02 m/s."""
    t = _grid(20.0)
    mt = maneuver_time(t, np.zeros_like(t), np.zeros_like(t))
    assert mt.window_end_s == pytest.approx(5.0, abs=1e-12)
    assert mt.window_start_s == pytest.approx(0.0, abs=1e-12)
    e_rs = np.where(t < 12.0 - 1e-9, 0.05, 0.01)  # m/s
    assert not maneuver_time(t, np.full_like(t, 0.05), np.zeros_like(t),
                             e_threshold=0.02).completed  # fmt: skip
    mt3 = maneuver_time(t, e_rs, np.zeros_like(t), e_threshold=0.02)
    assert mt3.window_end_s == pytest.approx(12.0, abs=1e-9)
    # with the default 0.2 the 0.05 m/s error would already pass at 5 s
    assert maneuver_time(t, e_rs, np.zeros_like(t)).window_end_s == pytest.approx(5.0)


def test_maneuver_time_e_must_hold():
    """e_r dips below 0.2 at 10 s for 1 s, then for good at 14 s; the swing is quiet from 0.
    The paper's reading (hold on zeta only) stops at 10 s; requiring e_r too over the 5 s
    window stops at 19 s."""
    t = _grid(40.0)
    e_r = np.where(((t >= 10.0 - 1e-9) & (t < 11.0 - 1e-9)) | (t >= 14.0 - 1e-9), 0.1, 1.0)
    zeta = np.zeros_like(t)
    assert maneuver_time(t, e_r, zeta).window_end_s == pytest.approx(10.0, abs=1e-9)
    strict = maneuver_time(t, e_r, zeta, e_must_hold=True)
    assert strict.window_end_s == pytest.approx(19.0, abs=1e-9)


def test_maneuver_time_irregular_sampling_and_validation():
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0.0, 30.0, 4000))
    zeta = np.where(t < 10.0, math.radians(2.0), 0.0)
    mt = maneuver_time(t, np.zeros_like(t), zeta)
    last_loud = t[t < 10.0][-1]
    assert mt.window_end_s == t[np.flatnonzero(t > last_loud + 5.0)[0]]
    with pytest.raises(ValueError, match="counting"):
        maneuver_time(t, np.zeros_like(t), zeta, counting="middle")
    with pytest.raises(ValueError, match="t_s"):
        maneuver_time(t[::-1], np.zeros_like(t), zeta)
    with pytest.raises(ValueError, match="zeta_rad"):
        maneuver_time(t, np.zeros_like(t), zeta[:-1])


# ----------------------------------------------------------------------------- integrals
def test_swing_integral_of_abs_sine():
    """int_0^(n pi/w) |A sin(w t)| dt = 2 n A / w; zeta_av = I / t_m = 2 A / pi."""
    a_deg, w = 4.0, 2 * math.pi / 5.8
    n = 11
    t_m = n * math.pi / w
    t = np.linspace(0.0, t_m + 3.0, 200_001)
    zeta = math.radians(a_deg) * np.sin(w * t)
    i_zeta = swing_integral_deg_s(t, zeta, t_m)  # t_m falls between samples
    assert i_zeta == pytest.approx(2 * n * a_deg / w, rel=1e-6)
    assert average_swing_deg(i_zeta, t_m) == pytest.approx(2 * a_deg / math.pi, rel=1e-6)


def test_swing_integral_linear_signal_exact_between_samples():
    t = _grid(10.0)
    zeta = math.radians(1.0) * t  # 1 deg/s
    for t_m in (3.0, 3.004, 9.999):
        assert swing_integral_deg_s(t, zeta, t_m) == pytest.approx(t_m**2 / 2, rel=1e-12)
    with pytest.raises(ValueError, match="t_m"):
        swing_integral_deg_s(t, zeta, 10.5)


def test_propulsive_energy_constant_power():
    """Constant 14 kW (8 rotors x 1.75 kW): E = P t_m, whichever form the energy comes in."""
    p_w = 14_000.0
    t = _grid(80.0)
    t_m = 42.105  # between samples
    expect = p_w * t_m / 1000.0
    per_rotor = np.full((t.size, 8), p_w / 8)
    assert propulsive_energy_kj(t, t_m, shaft_power_w=per_rotor) == pytest.approx(expect)
    assert propulsive_energy_kj(t, t_m, shaft_power_w=per_rotor.sum(1)) == pytest.approx(expect)
    tick = np.full(t.size, p_w * DT)
    assert propulsive_energy_kj(t, t_m, tick_energy_j=tick) == pytest.approx(expect, rel=1e-12)
    cum = p_w * t
    assert propulsive_energy_kj(t, t_m, cumulative_energy_j=cum) == pytest.approx(expect)
    with pytest.raises(ValueError, match="exactly one"):
        propulsive_energy_kj(t, t_m)
    with pytest.raises(ValueError, match="exactly one"):
        propulsive_energy_kj(t, t_m, shaft_power_w=per_rotor, tick_energy_j=tick)


def test_propulsive_energy_ramp():
    """P = 100 t W: E = 50 t_m^2 J, trapezoid exact."""
    t = _grid(20.0)
    assert propulsive_energy_kj(t, 12.0, shaft_power_w=100.0 * t) == pytest.approx(7.2)


# ----------------------------------------------------------------------------- errors
def test_rms_error_and_measurement_noise():
    rng = np.random.default_rng(2)
    t = _grid(60.0)
    true = math.radians(5.0) * np.sin(t)
    est = true + math.radians(0.03)
    est[t < 5.0] += 1.0  # transient, skipped
    assert rms_error_deg(true, est, t) == pytest.approx(0.03, rel=1e-9)
    assert rms_error_deg(true, est, t, after_s=0.0) > 10.0
    noise = rng.normal(0.0, math.sqrt(1.98e-5), t.size)
    bias = 2e-3
    zeta_m = true + bias + noise
    after = t >= 5.0
    r = measurement_noise_variance(zeta_m, true, t)
    assert r == pytest.approx(np.var(noise[after]), rel=1e-9)
    assert r == pytest.approx(1.98e-5, rel=0.05)
    r0 = measurement_noise_variance(zeta_m, true, t, about="zero")
    assert r0 == pytest.approx(np.mean((noise[after] + bias) ** 2), rel=1e-9)
    with pytest.raises(ValueError, match="no samples"):
        rms_error_deg(true, est, t, after_s=61.0)


def test_formation_residual_and_peak():
    d1, e1 = np.array([3.0, 0.0, 0.0]), np.array([0.0, 4.0, 0.0])
    z = np.zeros(3)
    assert formation_residual(d1, e1, z, z) == pytest.approx(5.0)
    batch = np.tile(d1, (7, 1))
    out = formation_residual(batch, e1, z, np.array([0.0, 0.0, 12.0]))
    assert out.shape == (7,) and np.allclose(out, 13.0)
    with pytest.raises(ValueError, match="delta2"):
        formation_residual(d1, e1, np.zeros(2), z)
    assert peak([-7.0, 3.0, np.nan]) == 7.0
    assert peak(np.array([[1.0, -2.0], [5.0, 0.0]])) == 5.0


# ----------------------------------------------------------------------------- the record
def test_compute_indicators_and_to_dict():
    t = _grid(100.0)
    zeta = np.where(t <= 20.0 + 1e-9, math.radians(1.0), math.radians(0.1))
    e_r = np.where(t < 10.0 - 1e-9, 1.0, 0.1)
    power = np.full(t.size, 14_000.0)
    est = zeta + math.radians(0.02)
    meas = zeta + 0.004 * np.cos(37 * t)
    tension = 520.0 + 30 * np.sin(t)
    ind = compute_indicators(t, e_r, zeta, zeta_estimate_rad=est, zeta_measured_rad=meas,
                             shaft_power_w=power, tension_n=tension)  # fmt: skip
    assert isinstance(ind, Indicators) and ind.completed
    assert ind.t_m_s == pytest.approx(25.01) and ind.t_m_window_start_s == pytest.approx(20.01)
    assert ind.t_m_window_end_s == ind.t_m_s and ind.t_m_counting == "end"
    # |zeta| = 1 deg for 20 s, 0.1 deg for 5.01 s; the trapezoid across the step at 20.00-20.01
    i_expect = 20.0 * 1.0 + 0.5 * (1.0 + 0.1) * DT + 0.1 * 5.0
    assert ind.I_zeta_deg_s == pytest.approx(i_expect, rel=1e-9)
    assert ind.zeta_av_deg == pytest.approx(i_expect / 25.01, rel=1e-9)
    assert ind.E_prop_kJ == pytest.approx(14.0 * 25.01, rel=1e-9)
    assert ind.zeta_rms_error_deg == pytest.approx(0.02, rel=1e-9)
    assert ind.R_measured_rad2 == pytest.approx(np.var(0.004 * np.cos(37 * t[t >= 5.0])))
    assert ind.peak_tension_n == pytest.approx(550.0, rel=1e-4)

    start = compute_indicators(t, e_r, zeta, shaft_power_w=power, counting="start")
    assert start.t_m_s == pytest.approx(20.01)
    assert ind.t_m_s - start.t_m_s == pytest.approx(5.0, abs=1e-12)
    assert start.E_prop_kJ == pytest.approx(14.0 * 20.01, rel=1e-9)
    assert start.zeta_rms_error_deg is None and start.peak_tension_n is None

    d = ind.to_dict()
    assert set(d) >= {"t_m_s", "t_m_window_start_s", "I_zeta_deg_s", "zeta_av_deg",
                      "E_prop_kJ", "zeta_rms_error_deg", "R_measured_rad2", "peak_tension_n",
                      "completed"}  # fmt: skip
    assert json.loads(json.dumps(d)) == d
    with pytest.raises(AttributeError):
        ind.t_m_s = 1.0  # frozen
