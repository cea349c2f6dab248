"""End-to-end closed-loop runs, short: every case starts and runs; same seed, same run."""

import math

import numpy as np
import pytest

from slungload.control.cascade import CascadeGains
from slungload.control.setpoint import SetpointSmoother
from slungload.params import ParameterError
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario


@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_each_case_runs_a_few_seconds(case):
    sc = load_scenario(case)
    r = run_scenario(sc, duration_s=3.0)
    s = r.series
    assert len(s["t_s"]) == 300
    # the run starts with the payload at rest: the cables' vertical pulls carry its weight
    # (within 1 %: the hooks sit a few cm off the vehicles' centres, Case 1's wind drags
    # the payload), and both stay taut, above a quarter of the static share, throughout
    m_g = sc.system.payload.mass_kg * sc.system.g_m_s2
    up = 0.0
    for i, name in enumerate(("r1_ned_m", "r2_ned_m")):
        cable = s[name][0] - s["r_payload_ned_m"][0]
        up += s["tension_n"][0, i] * -cable[2] / np.linalg.norm(cable)
    assert up == pytest.approx(m_g, rel=0.01)
    assert s["tension_n"].min() > 0.25 * m_g / 2
    if sc.initial.zeta_deg is not None:
        assert s["zeta_rad"][0] == pytest.approx(math.radians(sc.initial.zeta_deg), abs=1e-9)
    assert r.summary["scenario"] == case and "indicators" in r.summary
    # print(r): a few lines naming the run, not the arrays
    text = repr(r)
    assert len(text.splitlines()) <= 4 and len(text) < 600
    s = r.summary
    assert text.startswith(f"RunResult({case}: ")
    for word in (s["estimator"], f"{s['engine']} engine", f"seed {s['seed']}",
                 f"{len(r.series['t_s'])} ticks to {r.series['t_s'][-1]:.1f} s",
                 "stop criterion never met", f"{len(r.series)} series"):
        assert word in text, word


def test_same_seed_same_run_bit_for_bit():
    sc = load_scenario("case2")
    a = run_scenario(sc, duration_s=1.0).series
    b = run_scenario(sc, duration_s=1.0).series
    c = run_scenario(sc, duration_s=1.0, seed=1).series
    for key in ("zeta_rad", "zeta_m_rad", "zeta_hat_rad", "r1_ned_m", "mass_estimate_kg"):
        assert np.array_equal(a[key], b[key], equal_nan=True)
    assert not np.array_equal(a["zeta_m_rad"], c["zeta_m_rad"])


def test_hover_without_noise_estimates_the_fed_forward_mass():
    """At rest with ideal sensors, Theorem 1 on f_d~ = -m a_VC|_I returns the payload mass
    fed forward in u_bar (here 99.76 kg, not the true 100 kg): the integral holds exactly
    what the feed-forward misses, so the quadratic is solved by the fed-forward mass."""
    sc = load_scenario("case1").updated({
        "sensors.enabled": False, "system.environment.wind_ned_m_s": [0.0, 0.0, 0.0],
        "initial.r1_ned_m": [0.0, 5.0, -20.0], "initial.r2_ned_m": [0.0, -5.0, -20.0],
        "initial.eta1_deg": None, "initial.eta2_deg": None, "initial.zeta_deg": None,
        "estimation.mass_method": "paper",
    })  # fmt: skip
    # PX4's faster velocity integral (0.4) settles within the minute: mean of 50-60 s
    r = run_scenario(sc, payload_control=False, duration_s=60.0, feedforward_payload_kg=99.76,
                     gains=CascadeGains(vel_xy_i=0.4))  # fmt: skip
    assert r.mass_estimate_kg == pytest.approx(99.76, abs=0.1)
    assert abs(r.mass_estimate_kg - 100.0) > 0.1  # not the true mass
    assert r.mass_method == "paper" and r.mass_estimate_sd_kg is None
    # the pair method, run alongside, finds the true mass whatever is fed forward
    assert r.summary["mass_pair_kg"] == pytest.approx(100.0, rel=2e-3)


def test_pc_law_and_smoother_options():
    sc = load_scenario("case2")
    r = run_scenario(sc, payload_control=True, pc_law="feedforward", duration_s=1.0)
    paper = run_scenario(sc, payload_control=True, duration_s=1.0)
    assert r.summary["pc_law"] == "feedforward" and paper.summary["pc_law"] == "paper"
    # the same a_PC enters elsewhere: the flights part (a_PC is not zero from the start)
    assert np.abs(paper.series["a_pc_1_ned_m_s2"]).max() > 0.01
    assert not np.array_equal(r.series["r1_ned_m"], paper.series["r1_ned_m"])
    raw = run_scenario(sc, payload_control=True, duration_s=1.0,
                       smoother=SetpointSmoother(bandwidth_rad_s=math.inf))  # fmt: skip
    assert not np.array_equal(raw.series["r1_ned_m"], r.series["r1_ned_m"])
    with pytest.raises(ParameterError, match="finite smoother bandwidth"):
        run_scenario(sc, payload_control=True, pc_law="feedforward", duration_s=0.1,
                     smoother=SetpointSmoother(bandwidth_rad_s=math.inf))
    with pytest.raises(ParameterError, match="rate_hz"):
        run_scenario(sc.updated({"sensors.rate_hz": 50.0, "sensors.delay_s": 0.04}),
                     duration_s=0.1)
    with pytest.raises(ParameterError, match="pc_law"):
        run_scenario(sc, pc_law="sideways", duration_s=0.1)


def test_a_shorter_run_is_the_start_of_a_longer_one():
    sc = load_scenario("case2")
    a = run_scenario(sc, duration_s=1.0).series
    b = run_scenario(sc, duration_s=2.0).series
    for key in ("zeta_m_rad", "zeta_hat_rad", "r1_ned_m"):
        assert np.array_equal(a[key], b[key][: len(a[key])])


def test_plain_python_plug_ins_replace_the_filter_and_the_controller():
    """A trivial estimator (the raw measurement, zero rate) and a controller that records
    what it is given: both are used, with the documented inputs, in the stepped engine."""
    calls = []

    class RawMeasurement:
        def step(self, inputs):
            return {"x_hat": np.array([inputs["z_rad"][0], 0.0])}

    class Recorder:
        def reset(self, context):
            calls.append(("reset", context.scenario.name))

        def step(self, inputs):
            calls.append(inputs)
            return {"a_pc_1": np.zeros(3), "a_pc_2": np.zeros(3)}

    sc = load_scenario("case2")
    r = run_scenario(sc, True, duration_s=1.0, estimator=RawMeasurement(),
                     payload_controller=Recorder())  # fmt: skip
    s = r.series
    assert r.summary["engine"] == "stepped"
    assert np.array_equal(s["zeta_hat_rad"], s["zeta_m_rad"])
    assert calls[0] == ("reset", sc.name) and len(calls) == 101
    assert np.all(np.isnan(s["trace_E"]))
    # what the controller got: the time, agent 1's estimate, both agents' views
    k = 50
    got = calls[1 + k]
    assert got["t_s"][0] == pytest.approx(k * 0.01)
    assert np.array_equal(got["x_hat_1"], [s["zeta_m_rad"][k], 0.0])
    assert np.allclose(got["r1_1"], s["r1_ned_m"][k], atol=0.5)  # sensed: 0.074 m noise
    assert np.allclose(got["r_sp_1"] - got["r_sp_2"], sc.formation.gamma_bar)
