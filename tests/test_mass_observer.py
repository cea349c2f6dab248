"""The payload-mass estimators that do not need the answer, their guard, and the flight
software's ignorance of the true mass (slungload.estimation.mass_observer)."""

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from slungload.control.cascade import CascadeGains
from slungload.core.component import Stepper
from slungload.estimation.mass_observer import (
    CONVERGED_RATE_KG_S,
    mass_guard_component,
    mass_guard_parameters,
    pair_mass_component,
    pair_mass_ls,
    pair_mass_parameters,
)
from slungload.estimation.payload_mass import (
    equilibrium_attitude_rad,
    mass_component,
    mass_parameters,
)
from slungload.model.linear import equilibrium_force
from slungload.params import ParameterError, PointMassParams
from slungload.sim import registry
from slungload.sim.context import run_context
from slungload.sim.engine import get_build, loop_inputs
from slungload.sim.prepare import prepare_run
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

G = 9.80665


def _hover(p: PointMassParams, gamma, f_d, yaw=0.0):
    """Both vehicles' equilibrium attitudes (ZYX rad) with a common disturbance f_d."""
    return [np.array([*equilibrium_attitude_rad(i, p, gamma, f_d, yaw), yaw]) for i in (1, 2)]


def test_pair_method_is_exact_at_point_mass_equilibria(rng):
    """Eq. 22-23 hovers with a common horizontal disturbance, any formation direction,
    yaw, mass and cable: the least squares returns m_l to 1e-9 (relative)."""
    for _ in range(40):
        m_l = rng.uniform(5, 300)
        p = PointMassParams(payload_mass_kg=m_l, vehicle_mass_kg=rng.uniform(20, 120),
                            cable_length_m=rng.uniform(5, 25))  # fmt: skip
        ang = rng.uniform(0, 2 * np.pi)
        span = rng.uniform(0.2, 1.8) * p.cable_length_m
        gamma = np.array([span * np.cos(ang), span * np.sin(ang), 0.0])
        f_d = np.array([*rng.normal(0, 40, 2), 0.0])
        e1, e2 = _hover(p, gamma, f_d, yaw=rng.uniform(-3, 3))
        r1 = rng.normal(0, 50, 3)
        est = pair_mass_ls(e1, e2, r1, r1 - gamma, cable_length_m=p.cable_length_m,
                           vehicle_mass_kg=p.vehicle_mass_kg, g_m_s2=p.g_m_s2)  # fmt: skip
        assert abs(est - m_l) / m_l < 1e-9


def test_pair_method_ignores_the_feed_forward_and_the_thrust_magnitude():
    """Only directions enter: the same hover read with any feed-forward gives the same
    mass (there is none in its inputs), and so does a hover whose thrusts are all scaled
    (a mis-calibrated thrust model) -- the attitude does not change."""
    p = PointMassParams(payload_mass_kg=100.0)
    gamma = np.array([0.0, 10.0, 0.0])
    e1, e2 = _hover(p, gamma, np.array([-10.6, 7.9, 0.0]))
    est = pair_mass_ls(e1, e2, [0, 5, -20], [0, -5, -20], cable_length_m=15.0,
                       vehicle_mass_kg=70.0, g_m_s2=G)  # fmt: skip
    assert est == pytest.approx(100.0, rel=1e-9)


def test_paper_component_is_exact_with_the_true_disturbance():
    """The flight software's Theorem 1 (the '+' root) at an exact hover with the true
    disturbance returns m_l to 1e-9; with f_d~ = u_bar(m_ff) - f_c (what the velocity
    integral holds when u_bar(m_ff) is fed forward) it returns m_ff instead."""
    gamma = np.array([0.0, 10.0, 0.0])
    f_d = np.array([-10.6, 7.9, 0.7])
    for m_l, m_ff in ((100.0, 80.0), (50.0, 120.0)):
        p = PointMassParams(payload_mass_kg=m_l)
        e1, _ = _hover(p, gamma, f_d)
        comp = mass_component()
        par = mass_parameters(gamma, 15.0, 70.0, G, 1.0)
        st = Stepper(comp, par, {"mass_lp_kg": np.nan})
        assert st.step(eta_rad=e1, f_d_ned_n=f_d)["root_kg"] == pytest.approx(m_l, rel=1e-9)
        f_c = equilibrium_force(p, gamma)[0:3] - f_d
        f_d_tilde = equilibrium_force(PointMassParams(payload_mass_kg=m_ff), gamma)[0:3] - f_c
        st.reset()
        root = float(st.step(eta_rad=e1, f_d_ned_n=f_d_tilde)["root_kg"][0])
        assert root == pytest.approx(m_ff, rel=1e-9)


def test_pair_filter_variance_is_the_riccati_solution():
    """The scalar random-walk Kalman filter's variance settles at the discrete algebraic
    Riccati equation's solution (scipy), and its mean at a constant measurement."""
    par = pair_mass_parameters(cable_length_m=15.0, vehicle_mass_kg=70.0, g_m_s2=G,
                               hook_b_m=(0, 0, 0), dt_s=0.01, noise_density_kg2_s=1.0,
                               process_noise_kg2_s=0.16)  # fmt: skip
    p = PointMassParams(payload_mass_kg=100.0)
    e1, e2 = _hover(p, [0.0, 10.0, 0.0], np.zeros(3))
    st = Stepper(pair_mass_component(), par, {"mass_kg": 0.0, "var_kg2": 1e4})
    for _ in range(5000):
        out = st.step(eta_1_rad=e1, eta_2_rad=e2, r1_ned_m=[0, 5, -20], r2_ned_m=[0, -5, -20])
    prior = scipy.linalg.solve_discrete_are(np.eye(1), np.eye(1), [[par["q_d_kg2"]]],
                                            [[par["r_kg2"]]])[0, 0]  # fmt: skip
    posterior = prior * par["r_kg2"] / (prior + par["r_kg2"])
    assert float(out["sd_kg"][0]) ** 2 == pytest.approx(posterior, rel=1e-9)
    assert float(out["mass_kg"][0]) == pytest.approx(100.0, rel=1e-9)


def _guard(**kw):
    par = mass_guard_parameters(adapt=kw.pop("adapt", True), bounds_kg=(10.0, 300.0),
                                rate_limit_kg_s=10.0, converged_sd_kg=1.0, dt_s=0.01)
    return Stepper(mass_guard_component(), par,
                   {"used_kg": 80.0, "previous_kg": kw.pop("previous", np.nan), "rate_kg_s": 0.0})


def test_guard_holds_a_bad_estimate_and_limits_the_rate():
    g = _guard()
    out = g.step(estimate_kg=100.0, sd_kg=5.0)  # not converged: held at the prior
    assert out["used_kg"][0] == 80.0 and out["guard"][0] == 1
    g = _guard(previous=400.0)
    out = g.step(estimate_kg=400.0, sd_kg=0.1)  # converged, outside the bounds
    assert out["used_kg"][0] == 80.0 and out["guard"][0] == 2
    g = _guard(previous=100.0)
    for _ in range(100):  # 1 s at 10 kg/s: 10 kg of the 20 kg gap
        out = g.step(estimate_kg=100.0, sd_kg=0.1)
        assert out["guard"][0] == 3
    assert out["used_kg"][0] == pytest.approx(90.0, abs=1e-9)
    for _ in range(150):
        out = g.step(estimate_kg=100.0, sd_kg=0.1)
    assert out["used_kg"][0] == pytest.approx(100.0, abs=1e-12) and out["guard"][0] == 0
    g = _guard(previous=100.0, adapt=False)
    out = g.step(estimate_kg=100.0, sd_kg=0.1)
    assert out["used_kg"][0] == 80.0 and out["guard"][0] == 4
    g = _guard(previous=100.0)  # a fast-moving estimate is not converged
    held = []
    for k in range(300):
        out = g.step(estimate_kg=100.0 + 3 * CONVERGED_RATE_KG_S * 0.01 * k, sd_kg=0.1)
        held.append(float(out["used_kg"][0]))
    assert out["guard"][0] == 1 and held[-1] == held[200]  # held once the rate is seen


def test_flight_software_cannot_read_the_true_mass():
    """Two runs whose true payload masses differ (100 and 137.3 kg, a number the flight
    software is never given): every flight-software parameter and initial state is the
    same outside the plant's own block; the stages after sensing do not depend on the
    plant's parameters at all; and the run still finds 137.3 kg."""
    base = load_scenario("case1")
    other = base.updated({"system.payload.mass_kg": 137.3})
    est = registry.lookup("estimator", "fgdf")
    runs = [prepare_run(sc, gains=CascadeGains(), estimator=est, duration_s=1.0)
            for sc in (base, other)]  # the scenario's pd, switched off in Case 1
    fs = runs[0].software
    assert runs[1].build is runs[0].build  # the true mass is no part of the build
    pars = [r.parameters for r in runs]
    plant = fs.params["plant"]
    keep = np.ones(fs.params.size, bool)
    keep[plant] = False
    assert pars[0][plant][0] == 100.0 and pars[1][plant][0] == 137.3
    assert np.array_equal(pars[0][keep], pars[1][keep])
    assert not np.any(np.isclose(pars[1][keep], 137.3, rtol=0, atol=1e-3))
    s0 = [r.initial_state[-fs.state.size:] for r in runs]
    assert np.array_equal(s0[0], s0[1], equal_nan=True)
    P = ca.SX.sym("P", fs.params.size)
    S, B = ca.SX.sym("S", fs.state.size), ca.SX.sym("B", fs.bus.size)
    for stage in fs.stages[1:]:
        s_next, b_next = stage.function(S, B, P)
        b_next = b_next[: fs.bus["log"].start]  # the log row records the truth too
        for out in (s_next, b_next):
            assert not ca.depends_on(out, P[plant]), stage.name
    r = run_scenario(other, payload_control=False, duration_s=40.0)
    assert r.mass_estimate_kg == pytest.approx(137.3, rel=0.01)


def test_case1_pair_finds_the_mass_and_paper_returns_its_prior():
    """Case 1 as shipped (mass unknown on board, 80 kg prior flown throughout): the pair
    method within 1 % of the true 100 kg with its standard deviation; the paper's method,
    in the same run, returns about its prior (82.2 kg measured)."""
    r = run_scenario(load_scenario("case1"))
    assert r.mass_method == "pair"
    assert r.mass_estimate_kg == pytest.approx(100.0, rel=0.01)
    assert 0 < r.mass_estimate_sd_kg < 2.0
    assert r.summary["mass_paper_kg"] == pytest.approx(80.0, rel=0.05)
    assert r.summary["mass_used_kg"] == 80.0  # adaptation off in Case 1


@pytest.mark.slow
def test_payload_drop_is_followed_and_adapted_to():
    """100 -> 70 kg at 30 s, adaptation on: the estimate within 2 % of 70 kg from 15 s
    after the drop on, and u_bar follows it."""
    sc = load_scenario("case1").updated({
        "estimation.mass_adaptation": True, "payload_changes": [{"t_s": 30.0, "mass_kg": 70.0}]})
    r = run_scenario(sc, duration_s=60.0)
    s = r.series
    t = s["t_s"]
    assert np.all(s["payload_mass_true_kg"][t >= 30.0] == 70.0)
    assert np.all(s["payload_mass_true_kg"][t < 29.99] == 100.0)
    after = t >= 45.0
    assert np.max(np.abs(s["mass_pair_kg"][after] - 70.0)) < 0.02 * 70.0
    assert np.max(np.abs(s["mass_pair_kg"][(t > 25) & (t < 30)] - 100.0)) < 2.0
    assert s["mass_used_kg"][-1] == pytest.approx(70.0, rel=0.02)
    assert set(np.unique(s["mass_guard"])) <= {0.0, 1.0, 3.0}


@pytest.mark.slow
@pytest.mark.parametrize("mass_kg", [50.0, 150.0])
def test_case1_pair_within_one_percent_for_other_masses(mass_kg):
    sc = load_scenario("case1").updated({"system.payload.mass_kg": mass_kg})
    r = run_scenario(sc)
    assert r.mass_estimate_kg == pytest.approx(mass_kg, rel=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("wind", [[5.0, 0.0, 0.0], [0.0, 5.0, 0.0], [-3.54, -3.54, 0.0]])
def test_case1_pair_within_two_percent_in_a_5_m_s_wind(wind):
    sc = load_scenario("case1").updated({"system.environment.wind_ned_m_s": wind})
    r = run_scenario(sc)
    assert r.mass_estimate_kg == pytest.approx(100.0, rel=0.02)


def test_pair_parameters_check_the_tick():
    with pytest.raises(ParameterError, match="dt_s"):
        pair_mass_parameters(cable_length_m=15.0, vehicle_mass_kg=70.0, g_m_s2=G,
                             hook_b_m=(0, 0, 0), dt_s=0.0, noise_density_kg2_s=1.0,
                             process_noise_kg2_s=0.1)  # fmt: skip


def test_swing_model_table_interpolates_the_exact_model():
    """With the mass unknown, Eq. 38's and the FGDF's parameters come from a table over
    the mass bounds: interpolated at 99.76 kg they match the model built at 99.76 kg."""
    from slungload.sim.flight_software import MODEL_GRID_SIZE, _model_weights

    known = load_scenario("case2")
    unknown = known.updated({"estimation.payload_mass_kg": None,
                             "estimation.payload_mass_prior_kg": 60.0})
    est, pc = registry.lookup("estimator", "fgdf"), registry.lookup("payload_controller", "pd")
    build = get_build(unknown, CascadeGains(), est, pc)
    fs = build.software
    assert fs.adapts_model and not get_build(known, CascadeGains(), est, pc).software.adapts_model
    par = [loop_inputs(build, run_context(sc, fs.plant, build.trim, duration_s=1.0)).parameters
           for sc in (known, unknown)]  # both through the adapting build  # fmt: skip
    eq38, est_block = fs.params["eq38.alpha1"].start, fs.param_block("est")
    exact = np.concatenate([par[0][eq38 : fs.param_block("eq38").stop], par[0][est_block]])
    table = par[1][fs.params["model_table"]].reshape(MODEL_GRID_SIZE, -1).T
    w = np.array(ca.evalf(_model_weights(ca.DM(par[1][fs.params["model_grid_kg"]]), 99.76)))
    assert w.sum() == pytest.approx(1.0, abs=1e-12) and np.count_nonzero(w) == 2
    interpolated = (table @ w).ravel()
    scale = np.maximum(np.abs(exact), 1e-3 * np.max(np.abs(exact)))
    assert np.max(np.abs(interpolated - exact) / scale) < 5e-3


def _reductions(scenario):
    """PC reduction, %, of t_m, I_zeta, zeta_av and E_prop: (on - off) / off."""
    off, on = (run_scenario(scenario, pc).indicators.to_dict() for pc in (False, True))
    keys = ("t_m_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ")
    return np.array([100 * (on[k] - off[k]) / off[k] for k in keys])


@pytest.mark.slow
@pytest.mark.parametrize("case", ["case2", "case3"])
@pytest.mark.parametrize("prior_kg", [70.0, 130.0])
def test_adaptation_keeps_the_pc_reductions(case, prior_kg):
    """Started with the mass unknown on board (a prior 30 % off), adaptation on: every PC
    reduction within 5 points of the run that knows the mass (measured: within 4)."""
    known = load_scenario(case)
    unknown = known.updated({"estimation.payload_mass_kg": None,
                             "estimation.payload_mass_prior_kg": prior_kg})
    assert np.max(np.abs(_reductions(unknown) - _reductions(known))) < 5.0


@pytest.mark.slow  # the payload change flies in the default job (payload_drop_is_followed)
def test_engines_agree_with_a_payload_change_and_adaptation():
    """The stepped engine (the plant step told the time) and the compiled tick run the
    same arithmetic, payload change and adapted model included."""
    sc = load_scenario("case2").updated({
        "estimation.payload_mass_kg": None, "estimation.payload_mass_prior_kg": 70.0,
        "payload_changes": [{"t_s": 2.0, "mass_kg": 80.0}]})  # fmt: skip
    a, b = (run_scenario(sc, True, duration_s=4.0, engine=e) for e in ("compiled", "stepped"))
    assert np.all(b.series["payload_mass_true_kg"][b.series["t_s"] >= 2.0] == 80.0)
    for key in ("zeta_rad", "zeta_hat_rad", "mass_pair_kg", "mass_used_kg", "r1_ned_m"):
        assert np.array_equal(a.series[key], b.series[key], equal_nan=True), key
