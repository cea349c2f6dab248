"""Stopping a run once its indicators are final (run_scenario(stop_at_final=True)).

The stopped run must report exactly what the full-length run reports: the same
indicators (float for float), the same summary figures, the same record up to the stop.
"""

import math

import numpy as np
import pytest

from slungload.sim.flight_software import LOG_LAYOUT
from slungload.sim.indicators import maneuver_time
from slungload.sim.runner import STOP_CHECK_S, final_indicators_watch, run_scenario
from slungload.sim.scenario import load_scenario

FIGURES = ("indicators", "indicators_until_s", "zeta_rms_error_delayed_deg", "R_delayed_rad2",
           "mass_estimate_kg", "feedforward_payload_kg")  # fmt: skip


@pytest.mark.parametrize(("case", "pc", "seed"), [("case2", False, 11), ("case2", True, 11),
                                                  ("case3", False, 4), ("case3", True, 4)])
def test_a_stopped_run_reports_exactly_what_the_full_run_reports(case, pc, seed):
    sc = load_scenario(case)
    full = run_scenario(sc, payload_control=pc, seed=seed)
    short = run_scenario(sc, payload_control=pc, seed=seed, stop_at_final=True)
    assert full.indicators.completed and full.summary["stopped_at_s"] is None
    assert short.indicators == full.indicators  # every field, exactly
    for key in FIGURES:
        assert short.summary[key] == full.summary[key], key
    assert short.mass_estimate_kg == full.mass_estimate_kg
    t_m = full.indicators.t_m_s
    stopped = short.summary["stopped_at_s"]
    assert full.summary["indicators_until_s"] == t_m
    assert t_m <= stopped < t_m + STOP_CHECK_S  # the first look after t_m
    n = short.series["t_s"].size
    assert n < full.series["t_s"].size and short.series["t_s"][-1] == stopped
    for key, col in full.series.items():  # the record is the full one's start, bit for bit
        assert np.array_equal(short.series[key], col[:n], equal_nan=True), key


def test_runs_that_estimate_the_mass_or_never_settle_run_to_their_end():
    """Case 1 estimates the payload mass over the record's last 10 s: not final before
    the end. A run shorter than t_m never fires."""
    c1 = run_scenario(load_scenario("case1"), duration_s=50.0, stop_at_final=True)
    assert c1.indicators.completed and c1.summary["stopped_at_s"] is None
    assert c1.series["t_s"].size == 5000 and c1.mass_estimate_kg is not None
    c2 = run_scenario(load_scenario("case2"), duration_s=20.0, stop_at_final=True)
    assert not c2.indicators.completed and c2.summary["stopped_at_s"] is None
    assert c2.series["t_s"].size == 2000


@pytest.mark.parametrize("kind", ["formation", "speed"])
def test_the_watch_fires_at_the_first_look_after_the_criterion(kind, rng):
    """Synthetic logs: the watch, looking at new rows only, fires exactly at the first
    look at or after the sample where maneuver_time (on the whole record) finds t_m, also
    when the quiet window straddles looks."""
    sc = load_scenario("case2" if kind == "formation" else "case3")
    sl = LOG_LAYOUT.slices
    e_col = "e_r" if kind == "formation" else "e_rs"
    thr, zthr = sc.stop.threshold, math.radians(sc.stop.zeta_threshold_deg)
    every = 100
    for trial in range(40):
        n = 3000
        log = np.zeros((n, LOG_LAYOUT.size))
        t = np.arange(n) * 0.01
        log[:, sl["t_s"].start] = t
        # loud swing until a random time, then rare loud spikes; the error falls late
        quiet_from = rng.integers(0, 2000)
        z = np.where(np.arange(n) < quiet_from, 2 * zthr, 0.3 * zthr)
        spikes = rng.integers(quiet_from, n, size=rng.integers(0, 4))
        z[spikes] = 1.5 * zthr
        log[:, sl["zeta_rad"].start] = z * np.where(rng.random(n) < 0.5, -1, 1)
        log[:, sl[e_col].start] = np.where(np.arange(n) < rng.integers(0, n), 2 * thr, 0.5 * thr)
        mt = maneuver_time(t, log[:, sl[e_col].start], log[:, sl["zeta_rad"].start],
                           e_threshold=thr, zeta_threshold_rad=zthr, hold_s=sc.stop.hold_s)
        _, fired = final_indicators_watch(sc, every)
        first = next((k for k in range(every, n + 1, every) if fired(log, k)), None)
        if not mt.completed:
            assert first is None, trial
        else:
            hit = int(round(mt.window_end_s / 0.01))
            expected = next((k for k in range(every, n + 1, every) if k > hit), None)
            assert first == expected, (trial, hit, first)
