"""The ZV / ZVD input shaper: impulses, cancellation of the swing mode, the compiled shaped
reference, the closed loop with it, and the on-board (nominal) cable length."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from slungload.control.input_shaper import (
    MAX_IMPULSES,
    SHAPERS,
    residual_vibration,
    shaped_reference_component,
    shaper_impulses,
    shaping_parameters,
)
from slungload.control.setpoint import SetpointSmoother, reference_parameters
from slungload.params import ParameterError
from slungload.sim.scenario import load_scenario
from swing_reference import CASE2_SWING_DAMPING, CASE2_SWING_RAD_S

MODES = [(CASE2_SWING_RAD_S, CASE2_SWING_DAMPING), (0.7246, 0.0541), (1.09, 0.0), (2.0, 0.3),
         (0.3, 0.9)]


@pytest.mark.parametrize("kind", SHAPERS)
@pytest.mark.parametrize(("w_n", "zeta"), MODES)
def test_impulses_sum_to_one_and_follow_the_closed_form(kind, w_n, zeta):
    amp, t = shaper_impulses(kind, w_n, zeta)
    assert amp.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.all(amp > 0) and t[0] == 0.0 and np.all(np.diff(t) > 0)
    w_d = w_n * math.sqrt(1 - zeta**2)
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert t[1] == pytest.approx(math.pi / w_d, rel=1e-14)  # half a damped period
    if kind == "zv":
        np.testing.assert_allclose(amp, [1 / (1 + k), k / (1 + k)], rtol=1e-14)
    else:
        np.testing.assert_allclose(t, [0, math.pi / w_d, 2 * math.pi / w_d], rtol=1e-14)
        np.testing.assert_allclose(amp, np.array([1, 2 * k, k * k]) / (1 + k) ** 2, rtol=1e-14)
    assert residual_vibration(amp, t, w_n, zeta) < 1e-14
    assert residual_vibration([1.0], [0.0], w_n, zeta) == pytest.approx(1.0)


@pytest.mark.parametrize("kind", SHAPERS)
@pytest.mark.parametrize(("w_n", "zeta"), MODES[:4])
def test_shaped_step_leaves_a_second_order_mode_at_rest(kind, w_n, zeta):
    """Independent reference: the exact step response of w^2 / (s^2 + 2 zeta w s + w^2)
    by the matrix exponential of its state-space form (scipy); the shaped step (a sum of
    delayed steps) is at rest at 1 after the last impulse, the plain step rings."""
    amp, times = shaper_impulses(kind, w_n, zeta)
    ss = scipy.signal.lti([w_n**2], [1.0, 2 * zeta * w_n, w_n**2]).to_ss()
    a, b, c = ss.A, ss.B, ss.C

    def step(tau):
        if tau <= 0:
            return 0.0
        return (c @ np.linalg.solve(a, (scipy.linalg.expm(a * tau) - np.eye(2)) @ b)).item()

    t = np.linspace(times[-1], times[-1] + 4 * 2 * math.pi / w_n, 200)
    x = np.array([sum(ai * step(tk - ti) for ai, ti in zip(amp, times, strict=True)) for tk in t])
    plain = np.array([step(tk) for tk in t])
    assert np.max(np.abs(x - 1.0)) < 1e-9
    if zeta < 0.2:
        assert np.max(np.abs(plain - 1.0)) > 0.1  # the unshaped step rings


def test_shaper_cancels_the_linearised_closed_loop_swing_mode():
    """The mode the linear analysis finds (the compiled tick linearised, PC off, Case 2's
    formation and delay) is cancelled to round-off by shapers tuned to it: the modal
    amplitude sum_i A_i exp(-s t_i) of its continuous eigenvalue s vanishes."""
    from slungload.analysis.input_shaping import shaper_mode

    mode = shaper_mode(load_scenario("case2"))
    assert mode.frequency_rad_s == pytest.approx(CASE2_SWING_RAD_S, abs=0.005)
    assert mode.damping_ratio == pytest.approx(CASE2_SWING_DAMPING, abs=0.003)
    s = mode.eigenvalue
    for kind in SHAPERS:
        amp, t = shaper_impulses(kind, mode.frequency_rad_s, mode.damping_ratio)
        modal = abs(np.sum(amp * np.exp(-s * t)))
        assert modal < 1e-13
        # the discrete eigenvalue of the tick agrees: z^(t/dt) = exp(s t)
        assert abs(np.sum(amp * mode.z ** (-t / 0.01))) < 1e-12


def test_bad_shaper_settings_are_named():
    with pytest.raises(ParameterError, match="shaper"):
        shaper_impulses("zvdd", 1.0, 0.1)
    with pytest.raises(ParameterError, match="damping"):
        shaper_impulses("zv", 1.0, 1.0)
    with pytest.raises(ParameterError, match="frequency"):
        shaper_impulses("zv", 0.0, 0.1)
    sc = load_scenario("case2")
    for field, value in (("payload_control.shaper", "zx"),
                         ("payload_control.shaper_damping_ratio", 1.0),
                         ("payload_control.shaper_frequency_rad_s", -1.0),
                         ("estimation.cable_length_m", 4.0),
                         ("estimation.cable_length_m", 0.0)):  # fmt: skip
        with pytest.raises(ParameterError, match=field.split(".")[-1]):
            sc.updated({field: value})


def _shaped(t_s, params):
    comp = shaped_reference_component()
    p = comp.params.pack(params)
    state = comp.state.pack({}, default=0.0)
    outs = []
    for t in t_s:
        state, out = comp.function(state, ca.DM([t]), p)
        outs.append(comp.outputs.split(np.array(out).ravel()))
    return outs


def test_shaped_reference_off_is_the_reference_and_on_is_the_impulse_sum():
    case3 = load_scenario("case3")
    ref = reference_parameters(case3.reference.segments)
    times = np.arange(0.0, 40.0, 0.37)
    # shaping off: bit for bit the reference
    off = _shaped(times, ref | shaping_parameters())
    want_r = case3.reference.position(times)
    want_v = case3.reference.velocity(times)
    for k, o in enumerate(off):
        assert np.array_equal(o["r_ned_m"], want_r[k])
        assert np.array_equal(o["v_ned_m_s"], want_v[k])
    # shaping on with a pass-through generator: sum_i A_i r~(t - t_i), r~ the start before 0
    amp, delay = shaper_impulses("zvd", 0.72, 0.05)
    r0, v0 = np.array([0.0, 0.0, -20.0]), np.array([0.3, 0.0, 0.0])
    on = _shaped(times, ref | shaping_parameters(SetpointSmoother(bandwidth_rad_s=math.inf),
                                                 amp, delay, r0, v0))
    for k, t in enumerate(times):
        want = sum(a * (case3.reference.position(t - d) if t - d >= 0 else r0 + v0 * (t - d))
                   for a, d in zip(amp, delay, strict=True))
        np.testing.assert_allclose(on[k]["r_ned_m"], want, atol=1e-12)
    assert MAX_IMPULSES == 3


def test_shaper_tunes_itself_at_run_start_and_damps_case2():
    """With no mode in the scenario the shaper's ``prepare`` tunes it to the linearised
    closed loop's swing mode: the run equals one whose scenario gives that mode, and the
    scenario is left as it was."""
    from slungload.analysis.input_shaping import shaper_mode
    from slungload.sim.runner import run_scenario

    sc = load_scenario("case2")
    mode = shaper_mode(sc)
    given = sc.updated({"payload_control.shaper_frequency_rad_s": mode.frequency_rad_s,
                        "payload_control.shaper_damping_ratio": mode.damping_ratio})
    a = run_scenario(sc, True, payload_controller="shaper", duration_s=20.0)
    b = run_scenario(given, True, payload_controller="shaper", duration_s=20.0)
    np.testing.assert_array_equal(a.series["r_ref_ned_m"], b.series["r_ref_ned_m"])
    assert sc.payload_control.shaper_frequency_rad_s is None  # nothing written back
    # a mode given wrongly (twice the frequency) changes the shaped reference
    wrong = sc.updated({"payload_control.shaper_frequency_rad_s": 2 * mode.frequency_rad_s})
    c = run_scenario(wrong, True, payload_controller="shaper", duration_s=20.0)
    assert np.max(np.abs(c.series["r_ref_ned_m"] - a.series["r_ref_ned_m"])) > 0.1
    off = run_scenario(sc, False, stop_at_final=True)
    shaped = run_scenario(sc, True, payload_controller="shaper")  # the whole 150 s
    peak_off = np.max(np.abs(off.series["zeta_rad"]))
    peak_shaped = np.max(np.abs(shaped.series["zeta_rad"]))
    assert shaped.indicators.completed and off.indicators.completed
    assert peak_shaped < 0.5 * peak_off
    assert shaped.indicators.t_m_s < 0.5 * off.indicators.t_m_s
    assert np.all(shaped.series["a_pc_1_ned_m_s2"] == 0.0)  # no feedback
    # the reference the cascades follow ends where the unshaped one does (impulses sum to 1)
    np.testing.assert_allclose(shaped.series["r_ref_ned_m"][-1], [20.0, 0.0, -20.0], atol=1e-3)


def test_onboard_cable_length_is_the_nominal_one():
    from slungload.model.plant import plant_parameters
    from slungload.sim.onboard_model import onboard_linearization, onboard_model
    from slungload.sim.prepare import prepare_run

    sc = load_scenario("case2").updated({"system.cable.length_m": 18.0,
                                         "estimation.cable_length_m": 15.0})
    assert onboard_model(sc).cable_length_m == 15.0
    true_18 = load_scenario("case2").updated({"system.cable.length_m": 18.0})
    assert onboard_model(true_18).cable_length_m == 18.0  # default: the true one
    run = prepare_run(sc, True, estimator="fgdf", payload_controller="pd", duration_s=1.0)
    ctx = run.context
    assert ctx.cable_length_m == 15.0
    lin = onboard_linearization(sc.system.vehicle.mass_kg, 99.76, 15.0, ctx.g_fc,
                                sc.formation.gamma_bar, ctx.dt_s)
    assert ctx.linear is lin
    p, fs = run.parameters, run.software
    assert p[fs.params["plant"]][1] == 18.0 == plant_parameters(sc.system)[1]
    assert onboard_model(sc).system.cable.length_m == 15.0
    assert onboard_model(sc).system.payload.mass_kg == 99.76


def test_compare_runs_the_shaper_and_reports_max_zeta():
    from slungload.studies.compare import compare

    c = compare(["case2"], ("off", "shaper"), duration_s=40.0)
    rows = {r["controller"]: r for r in c.rows}
    assert set(rows) == {"off", "shaper"}
    for r in rows.values():
        assert r["max_zeta_deg"] > 0.0
    assert rows["shaper"]["max_zeta_deg"] < 0.5 * rows["off"]["max_zeta_deg"]
    assert rows["shaper"]["completed"] and not rows["off"]["completed"]  # off: t_m ~ 80 s
    table = {t["controller"]: t for t in c.table}
    assert table["shaper"]["max_zeta_deg"]["mean"] == rows["shaper"]["max_zeta_deg"]
    assert "max zeta (deg)" in c.markdown()


def test_campaign_tunes_the_shaper_on_the_worker(tmp_path):
    """The controller axis' ``shaper`` runs with its mode tuned from the nominal model;
    the table has the tilt column."""
    from slungload.studies.campaign import run_campaign

    spec = {"campaign": {"name": "t", "scenario": "case2", "seeds": [0],
                         "controllers": ["shaper"], "run": {"duration_s": 30.0},
                         "grid": {"estimation.cable_length_m": [15.0],
                                  "system.cable.length_m": [13.0, 17.0]}}}  # fmt: skip
    r = run_campaign(spec, scheduler="inline", out=tmp_path, progress=False, plots=False)
    t = r.table
    assert r.runs == 2 and (t["status"] == "ok").all() and t["completed"].all()
    assert (t["zeta_max_deg"] < 2.5).all()
    assert ((t["tilt_max_deg"] > 5.0) & (t["tilt_max_deg"] < 30.0)).all()


@pytest.mark.slow
def test_shaper_runs_the_same_in_both_engines():
    from slungload.sim.runner import run_scenario

    sc = load_scenario("case3")
    a = run_scenario(sc, True, payload_controller="shaper", engine="compiled", duration_s=25.0)
    b = run_scenario(sc, True, payload_controller="shaper", engine="stepped", duration_s=25.0)
    for key in ("zeta_rad", "r_ref_ned_m", "r1_ned_m", "e_rs"):
        x, y = a.series[key], b.series[key]
        assert np.max(np.abs(x - y)) <= 1e-9 * max(1.0, float(np.max(np.abs(x)))), key


def test_shaper_tuning_uses_the_onboard_mass_never_the_true_one():
    """The tuning model takes the known on-board mass, else the prior; with neither it is
    an error, never a silent read of the plant's payload mass."""
    from slungload.analysis.input_shaping import shaper_mode
    from slungload.params import ParameterError
    from slungload.sim.onboard_model import onboard_model
    from slungload.sim.scenario import load_scenario

    sc = load_scenario("case2").updated({"system.payload.mass_kg": 137.0})
    assert onboard_model(sc).system.payload.mass_kg == 99.76
    unknown = sc.updated({"estimation.payload_mass_kg": None,
                          "estimation.payload_mass_prior_kg": 80.0})
    assert onboard_model(unknown).system.payload.mass_kg == 80.0
    assert not onboard_model(unknown).payload_mass_known
    neither = unknown.updated({"estimation.payload_mass_prior_kg": None,
                               "payload_control.enabled": False})
    assert onboard_model(neither).system is None
    with pytest.raises(ParameterError, match="payload_mass_prior_kg"):
        shaper_mode(neither)
