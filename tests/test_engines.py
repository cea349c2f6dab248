"""The two engines of the one flight software: compiled (one C call per tick) and stepped
(the same stage functions called one by one, plain-Python plug-ins in between).

Both run the same stage functions, so they agree to round-off; measured on the full
Case 1 and Case 3 runs: bit for bit. The tolerance below (1e-9, the promised bound) leaves
that margin. Plug-ins are checked against what they must compute: the plain-Python FGDF
against the compiled one, the ideal estimator against the true swing t_d earlier.
"""

import functools
import math

import numpy as np
import pytest

from slungload.control.setpoint import SetpointSmoother
from slungload.estimation.fgdf import FGDF
from slungload.model.plant import MONITOR_NAMES, build_plant
from slungload.model.simulator import PlantSimulator, SimulationDiverged
from slungload.params import ParameterError
from slungload.sim import engine as eng
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

TOL = 1e-9


@functools.cache
def _pair(case: str, pc: bool):
    sc = load_scenario(case)
    calls = ([], [])
    a = run_scenario(sc, pc, engine="compiled", progress=lambda k, n: calls[0].append(k))
    b = run_scenario(sc, pc, engine="stepped", progress=lambda k, n: calls[1].append(k))
    return a, b, calls


# Case 1 (60 s, the slowest) and Case 3 without PC in the slow job; Case 3 with PC keeps
# the engines' agreement on a full run in the default one (beside the agreement tests of
# the shaper, PX4's generator and the payload change).
@pytest.mark.parametrize("case,pc", [pytest.param("case1", False, marks=pytest.mark.slow),
                                     pytest.param("case3", False, marks=pytest.mark.slow),
                                     ("case3", True)])
def test_full_runs_agree_between_engines(case, pc):
    a, b, calls = _pair(case, pc)
    assert a.series["t_s"][-1] == pytest.approx(a.scenario.duration_s - 0.01)
    assert list(a.series) == list(b.series)
    for key, x in a.series.items():
        y = b.series[key]
        assert x.shape == y.shape, key
        assert np.array_equal(np.isnan(x), np.isnan(y)), key
        ok = ~np.isnan(x)
        if ok.any():
            scale = max(1.0, float(np.max(np.abs(x[ok]))))
            assert np.max(np.abs(x[ok] - y[ok])) <= TOL * scale, key
    ia, ib = a.indicators.to_dict(), b.indicators.to_dict()
    for key in ia:
        if isinstance(ia[key], float):
            assert ib[key] == pytest.approx(ia[key], rel=TOL, abs=TOL, nan_ok=True), key
        else:
            assert ib[key] == ia[key], key
    assert calls[0] == calls[1] == list(range(0, a.series["t_s"].size, 100))
    assert a.summary["engine"] == "compiled" and b.summary["engine"] == "stepped"


def test_case3_disturbance_and_reference_switch_are_in_the_run():
    """The full Case 3 record holds the 20 s reference switch and the 30-31 s push."""
    a, _, _ = _pair("case3", True)
    t, r1 = a.series["t_s"], a.series["r1_ned_m"]
    v_x = np.gradient(r1[:, 0], t)
    assert np.mean(v_x[(t > 10) & (t < 19)]) == pytest.approx(1.0, abs=0.05)
    assert np.mean(v_x[(t > 40) & (t < 60)]) == pytest.approx(2.0, abs=0.01)
    # agent 1 pushed by -3 m/s^2 along x for 1 s: it slows and falls out of formation
    assert np.mean(v_x[(t > 30.5) & (t < 32)]) < 1.6
    gap = a.series["gamma_error_m"]
    assert gap[(t > 30.5) & (t < 32)].max() > 5 * gap[(t > 25) & (t < 29.9)].max()


def test_same_seed_same_run_bit_for_bit():
    sc = load_scenario("case2")
    a = run_scenario(sc, True, duration_s=1.0).series
    b = run_scenario(sc, True, duration_s=1.0).series
    c = run_scenario(sc, True, duration_s=1.0, seed=1).series
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key
    assert not np.array_equal(a["zeta_m_rad"], c["zeta_m_rad"])


class _PythonFGDF:
    """The plain-Python estimator protocol around the NumPy FGDF."""

    def __init__(self):
        self.fgdf = None

    def reset(self, context):
        est = context.scenario.estimation
        self.fgdf = FGDF.from_linear(context.linear, beta=est.beta, r_star=est.r_star_rad2,
                                     e_minus0=np.diag(est.e_minus0), x0=est.x0)

    def step(self, inputs):
        x = self.fgdf.step(inputs["z_rad"][0], inputs["u_ned_n"])
        return {"x_hat": x, "trace_E": np.array([self.fgdf.trace_E])}


@pytest.mark.slow  # the default job keeps plain-Python estimators in the stepped engine:
# test_extending (alpha_beta, both engines, bit-identical) and test_runner's plug-ins
def test_plain_python_estimator_plugs_into_the_stepped_engine():
    """The NumPy FGDF as a plug-in gives the compiled FGDF's estimate (without payload
    control the estimate does not feed back, so only the filters' round-off differs)."""
    sc = load_scenario("case2")
    a = run_scenario(sc, False, duration_s=10.0)
    b = run_scenario(sc, False, duration_s=10.0, estimator=_PythonFGDF())
    assert b.summary["engine"] == "stepped" and b.summary["estimator"] == "python"
    for key in ("zeta_hat_rad", "zeta_dot_hat_rad_s", "trace_E", "zeta_m_rad"):
        assert np.allclose(a.series[key], b.series[key], rtol=1e-9, atol=1e-12), key
    assert np.array_equal(a.series["zeta_rad"], b.series["zeta_rad"])


def test_ideal_estimator_returns_the_true_swing_t_d_earlier():
    sc = load_scenario("case2")
    r = run_scenario(sc, True, duration_s=5.0, estimator="ideal")
    d = sc.sensors.delay_samples
    assert d == 4
    zeta, hat = r.series["zeta_rad"], r.series["zeta_hat_rad"]
    assert np.array_equal(hat[d:], zeta[:-d])
    assert np.all(hat[:d] == zeta[0]) and np.all(np.isnan(r.series["trace_E"]))


def test_plugins_that_cannot_run_are_errors():
    case1, case2 = load_scenario("case1"), load_scenario("case2")
    case1 = case1.updated({"estimation.payload_mass_prior_kg": None})  # no mass at all
    with pytest.raises(ParameterError, match="estimator 'kf' cannot run"):
        run_scenario(case1, duration_s=0.1, estimator="kf")
    with pytest.raises(ParameterError, match="payload control off"):
        run_scenario(case2, False, duration_s=0.1, payload_controller="damper")
    with pytest.raises(ParameterError, match="stepped engine only"):
        run_scenario(case2, False, duration_s=0.1, estimator=_PythonFGDF(), engine="compiled")
    with pytest.raises(ParameterError, match="estimator = 'nope': must be one of fgdf, kf"):
        run_scenario(case2, False, duration_s=0.1, estimator="nope")
    with pytest.raises(ParameterError, match="engine"):
        run_scenario(case2, False, duration_s=0.1, engine="warp")
    with pytest.raises(ParameterError, match="pc_law"):
        run_scenario(case2, pc_law="sideways", duration_s=0.1)
    with pytest.raises(ParameterError, match="finite smoother bandwidth"):
        run_scenario(case2, True, pc_law="feedforward", duration_s=0.1,
                     smoother=SetpointSmoother(bandwidth_rad_s=math.inf))


def test_build_is_memoised_and_serves_a_sweep_of_mass_cable_wind():
    """Payload mass, cable constants and wind are parameters or inputs of the tick."""
    base = load_scenario("case1")
    other = base.updated({"system.payload.mass_kg": 80.0, "system.cable.length_m": 12.0,
                          "system.environment.wind_ned_m_s": [1.0, -2.0, 0.0]})  # fmt: skip
    from slungload.control.cascade import CascadeGains
    from slungload.sim.registry import lookup

    plugins = (lookup("estimator", "fgdf"), lookup("payload_controller", "pd"))
    assert eng.get_build(base, CascadeGains(), *plugins) is eng.get_build(other, CascadeGains(),
                                                                         *plugins)
    eng.clear_build_cache()
    first = eng.get_build(base, CascadeGains(), *plugins).compile("tick")
    assert first.compiled and (first.from_cache or first.compile_time_s > 0)
    eng.clear_build_cache()
    again = eng.get_build(base, CascadeGains(), *plugins).compile("tick")
    assert again.from_cache and again.path == first.path
    # the swept system really is another one: 80 kg hangs on the cables, not 100 kg
    t_other = run_scenario(other, duration_s=0.1).series["tension_n"][0].sum()
    t_base = run_scenario(base, duration_s=0.1).series["tension_n"][0].sum()
    assert t_other < 0.9 * t_base


def test_divergence_is_reported_the_same_way_by_both_engines():
    sc = load_scenario("case1").updated({"initial.zeta_deg": 85.0})
    with pytest.raises(SimulationDiverged) as a:
        run_scenario(sc, duration_s=0.5)
    with pytest.raises(SimulationDiverged) as b:
        run_scenario(sc, duration_s=0.5, engine="stepped")
    assert str(a.value) == str(b.value) and "swing" in str(a.value)


def test_slack_taut_chatter_check_matches_plant_simulator():
    """The engines' checks (run when the tick's alarm fires) against PlantSimulator's on the
    same monitor sequence: cables switching every tick."""
    sc = load_scenario("case2")
    plant = build_plant(sc.system)
    sim = PlantSimulator(plant)
    from slungload.control.cascade import CascadeGains
    from slungload.sim.registry import lookup

    fs = eng.get_build(sc, CascadeGains(), lookup("estimator", "fgdf"),
                       lookup("payload_controller", "pd")).software
    par = np.zeros(fs.params.size)
    par[fs.params["plant"]] = sim.p
    checker = eng._Checker(fs, par)
    side = fs.plant_side
    taut = side["taut_prev"]
    x_prev, x_next = np.zeros(side.size), np.zeros(side.size)
    x_prev[taut] = -1.0
    errors = []
    for k in range(60):
        s = 0.01 if k % 2 else -0.01
        mon = np.array([0.0, s, 0.01, 1.0, 1.0, 1.0])
        x_next[taut] = [s > 0, 1.0]
        try:
            sim._monitor[:] = mon
            sim._check()
        except SimulationDiverged as exc:
            errors.append(("sim", k, str(exc)))
        try:
            checker.check(k, x_prev, x_next, np.zeros(3), np.append(mon, 1.0))
        except SimulationDiverged as exc:
            errors.append(("new", k, str(exc)))
        if errors:
            break
        sim.ticks += 1
        sim.t_s += sim.dt_s
        x_prev[:] = x_next
    assert len(MONITOR_NAMES) == 6
    assert [e[0] for e in errors] == ["sim", "new"]
    assert errors[0][1:] == errors[1][1:]
    assert "chatter" in errors[0][2]
