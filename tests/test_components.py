"""The flight software's components one by one, against closed forms and the NumPy
functions of the same equations (the composed tick is checked in test_engines.py)."""

import math

import numpy as np
import pytest

from slungload.control.setpoint import (
    SetpointSmoother,
    reference_component,
    reference_parameters,
    smoother_component,
    smoother_parameters,
)
from slungload.core.component import Component, Stepper
from slungload.core.layout import Layout
from slungload.estimation.forces import reconstruction_component
from slungload.estimation.payload_mass import mass_component, mass_parameters, mass_quadratic
from slungload.model.rotation import euler_to_dcm
from slungload.sim.disturbance import disturbance_component, disturbance_parameters
from slungload.sim.scenario import load_scenario
from slungload.sim.sensors import delay_line_component


def _zeros(comp: Component) -> dict:
    return {n: np.zeros(comp.inputs.width(n)) for n in comp.inputs.names}


def test_layout_packs_and_splits():
    lay = Layout.of(("a", 1), ("b", 3))
    v = lay.pack({"a": 2.0, "b": [1, 2, 3]})
    assert v.tolist() == [2.0, 1.0, 2.0, 3.0] and lay["b"] == slice(1, 4)
    assert {k: x.tolist() for k, x in lay.split(v).items()} == {"a": [2.0], "b": [1, 2, 3]}
    with pytest.raises(KeyError, match="unknown fields"):
        lay.pack({"a": 1, "b": [0, 0, 0], "c": 1})
    with pytest.raises(ValueError, match="3 values for a field of 1"):
        lay.pack({"a": [1, 2, 3], "b": [0, 0, 0]})
    with pytest.raises(ValueError, match="duplicate"):
        Layout.of(("a", 1), ("a", 2))


def test_delay_line_returns_the_value_n_ticks_old():
    comp = delay_line_component("d", 2, 4)
    st = Stepper(comp, {}, {"buffer": np.zeros(8), "first": 1.0})
    outs = [st.step(value=[k, -k])["value"].tolist() for k in range(10)]
    # the first value until it has been pushed 4 times, then the one 4 ticks old
    assert outs[:5] == [[0, 0]] * 5 and outs[5:] == [[k, -k] for k in range(1, 6)]
    none = Stepper(delay_line_component("d0", 1, 0), {}, {"first": 1.0})
    assert [none.step(value=[k])["value"][0] for k in range(3)] == [0, 1, 2]


def test_smoother_follows_a_critically_damped_second_order_response():
    """Small step, no limit active: r(t) = 1 - (1 + w t) exp(-w t) to O(dt)."""
    sm = SetpointSmoother(bandwidth_rad_s=1.0, acc_xy_max_m_s2=100.0, speed_xy_max_m_s=100.0)
    comp = smoother_component()
    st = Stepper(comp, smoother_parameters(sm), {"r": np.zeros(3), "v": np.zeros(3)})
    n = 800
    r = np.array([st.step(r_target=[0.1, 0, 0], v_target=np.zeros(3),
                          a_extra=np.zeros(3))["r_sp"][0] for _ in range(n)])
    t = 0.01 * np.arange(1, n + 1)
    assert np.max(np.abs(r - 0.1 * (1 - (1 + t) * np.exp(-t)))) < 0.1 * 0.01


def test_smoother_limits_and_feed_forward():
    """A 20 m step: horizontal acceleration and speed stay within 0.5 m/s^2 and 2 m/s; the
    acceleration feed-forward is the velocity's difference quotient; off passes through."""
    sm = SetpointSmoother()
    comp = smoother_component()
    st = Stepper(comp, smoother_parameters(sm), {"r": np.zeros(3), "v": np.zeros(3)})
    v_prev = np.zeros(3)
    acc, speed = [], []
    for _ in range(3000):
        out = st.step(r_target=[20.0, 0, 0], v_target=np.zeros(3), a_extra=np.zeros(3))
        np.testing.assert_allclose(out["a_ff"], (out["v_sp"] - v_prev) / 0.01, atol=1e-9)
        v_prev = out["v_sp"]
        acc.append(np.hypot(*out["a_ff"][:2]))
        speed.append(np.hypot(*out["v_sp"][:2]))
    assert max(acc) <= 0.5 + 1e-9 and max(speed) <= 2.0 + 1e-9
    assert max(speed) == pytest.approx(2.0) and out["r_sp"][0] == pytest.approx(20.0, abs=0.05)
    raw = Stepper(comp, smoother_parameters(SetpointSmoother(bandwidth_rad_s=math.inf)),
                  {"r": np.zeros(3), "v": np.zeros(3)})
    out = raw.step(r_target=[20.0, 1, 2], v_target=[1.0, 0, 0], a_extra=np.zeros(3))
    assert out["r_sp"].tolist() == [20, 1, 2] and out["a_ff"].tolist() == [0, 0, 0]


def test_reference_and_disturbance_follow_the_scenario():
    sc = load_scenario("case3")
    ref = Stepper(reference_component(), reference_parameters(sc.reference.segments))
    dist = Stepper(disturbance_component(), disturbance_parameters(sc.disturbances))
    for t in (0.0, 10.0, 19.99, 20.0, 30.0, 30.5, 31.0, 31.01, 50.0):
        out = ref.step(t_s=[t])
        np.testing.assert_allclose(out["r_ned_m"], sc.reference.position(t), atol=1e-12)
        np.testing.assert_allclose(out["v_ned_m_s"], sc.reference.velocity(t), atol=0)
        d = dist.step(t_s=[t])
        for agent in (1, 2):
            np.testing.assert_allclose(d[f"a_{agent}"], sc.disturbance_ned_m_s2(agent, t))


def test_mass_component_is_theorem_1_low_pass_filtered():
    rng = np.random.default_rng(5)
    gamma, length, m, g = (0.0, 10.0, 0.0), 15.0, 70.0, 9.806
    comp = mass_component()
    st = Stepper(comp, mass_parameters(gamma, length, m, g, 0.02), {"mass_lp_kg": math.nan})
    lp = math.nan
    for _ in range(50):
        eta = np.radians([8.0, -0.5, 3.0]) + rng.normal(0, 0.01, 3)
        f_d = rng.normal(0, 10.0, 3)
        alpha = math.acos(math.cos(eta[0]) * math.cos(eta[1]))
        root = mass_quadratic(1, alpha, f_d, gamma, length, m, g).paper_root
        lp = root if math.isnan(lp) else lp + 0.02 * (root - lp)
        out = st.step(eta_rad=eta, f_d_ned_n=f_d)
        assert out["root_kg"][0] == pytest.approx(root, rel=1e-12)
        assert out["mass_kg"][0] == pytest.approx(lp, rel=1e-12)


def test_reconstruction_is_thrust_along_measured_body_z_plus_disturbance():
    comp = reconstruction_component()
    st = Stepper(comp, {"mass_kg": 70.0})
    eta = np.radians([8.0, -1.0, 20.0])
    out = st.step(eta_rad=eta, thrust_n=[1200.0], a_vc_i_m_s2=[0.1, -0.2, 0.05])
    f_d = -70.0 * np.array([0.1, -0.2, 0.05])
    np.testing.assert_allclose(out["f_d_ned_n"], f_d)
    np.testing.assert_allclose(out["u_hat_ned_n"], euler_to_dcm(eta) @ [0, 0, -1200.0] + f_d,
                               rtol=1e-14)
