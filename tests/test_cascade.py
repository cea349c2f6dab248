"""The PX4-style cascade: allocation, limits, anti-windup and closed-loop responses."""

import numpy as np
import pytest

from slungload.control.cascade import CascadeController, CascadeGains, cascade_function
from slungload.model.linear import equilibrium_force
from slungload.model.multirotor import effectiveness_matrix
from slungload.model.plant import build_plant
from slungload.model.rotation import euler_to_quat
from slungload.model.rotor import hover_solution
from slungload.model.simulator import PlantSimulator
from slungload.model.trim import trim
from slungload.params import ParameterError, PointMassParams, SystemParams

R1, R2 = np.array([20.0, 5.0, -20.0]), np.array([20.0, -5.0, -20.0])
SYSTEM = SystemParams()


@pytest.fixture(scope="module")
def loop():
    plant = build_plant(SYSTEM)
    return plant, trim(plant, R1, R2), PlantSimulator(plant)


def run_closed_loop(loop, r_sp_of_t, seconds, gains=None):
    gains = gains or CascadeGains()
    plant, trimmed, sim = loop
    g = float(np.array(plant.outputs(trimmed.x, trimmed.u, np.zeros(3), trimmed.p)).ravel()[
        plant.output_slices["gravity_1"]][0])
    u_ff = equilibrium_force(PointMassParams(payload_mass_kg=100.0, g_m_s2=g), R1 - R2)
    ctrls = [CascadeController(SYSTEM, gains) for _ in (1, 2)]
    sim.reset(trimmed.x)
    xs = []
    for k in range(round(seconds / 0.01)):
        cmds = []
        for i, c in zip((1, 2), ctrls, strict=True):
            sl = plant.vehicle_slices(i)
            r_sp = (R1 if i == 1 else R2) + r_sp_of_t(k * 0.01)
            cmds.append(c.step(sim.x[sl["r"]], sim.x[sl["v"]], sim.x[sl["q"]],
                               sim.x[sl["omega"]], r_sp, u_ff=u_ff[3 * i - 3: 3 * i]))
        sim.step(np.concatenate(cmds))
        xs.append(sim.x.copy())
    return np.array(xs), ctrls


def test_allocation_inverts_the_effectiveness_matrix():
    fn = cascade_function(SYSTEM, CascadeGains(), 0.01)
    level = euler_to_quat(np.zeros(3))
    out = fn(np.zeros(12), [0, 0, -20], np.zeros(3), level, np.zeros(3), [0, 0, -20],
             np.zeros(3), [0.3, -0.2, 0.0], [0, 0, -1177.0], 0.0)
    omega = np.array(out[0]).ravel()
    thrust = float(out[4])
    rho = 1.2191  # 50 m in the ISA, the default site's ground at 30 m
    ref = hover_solution(200.0, rho, SYSTEM.propeller, SYSTEM.rotor)
    from slungload.model.multirotor import multirotor_geometry

    geom = multirotor_geometry(SYSTEM.vehicle, SYSTEM.rotor, SYSTEM.propeller, SYSTEM.cable)
    e = effectiveness_matrix(geom, ref.thrust / 4e4, ref.torque / 4e4)
    wrench = e @ omega**2
    assert wrench[0] == pytest.approx(thrust, rel=1e-4)
    assert np.all(np.array(out[7]).ravel() == 0)  # nothing saturated


def test_tilt_limit_and_saturation_flags():
    gains = CascadeGains(tilt_max_deg=10.0)
    fn = cascade_function(SYSTEM, gains, 0.01)
    level = euler_to_quat(np.zeros(3))
    out = fn(np.zeros(12), np.zeros(3), np.zeros(3), level, np.zeros(3), np.zeros(3),
             np.zeros(3), [4.0, 0.0, 0.0], [0, 0, -1177.0], 0.0)
    q_sp = np.array(out[5]).ravel()
    tilt = np.degrees(2 * np.arccos(min(1.0, abs(q_sp[0]))))
    assert tilt == pytest.approx(10.0, abs=1e-6)
    assert np.array(out[7]).ravel()[-1] == 1


def test_anti_windup_holds_the_integral_while_saturated():
    gains = CascadeGains(tilt_max_deg=5.0, integral_limit_m_s2=100.0)
    ctrl = CascadeController(SYSTEM, gains)
    level = euler_to_quat(np.zeros(3))
    for _ in range(500):  # a far set point saturates the tilt for 5 s
        ctrl.step(np.zeros(3), np.zeros(3), level, np.zeros(3), [100.0, 0.0, 0.0],
                  u_ff=[0, 0, -1177.0])
    assert ctrl.last["saturated"][-1] == 1
    assert abs(ctrl.state[0]) < 1e-12  # never integrated while the tilt was limited
    free = CascadeController(SYSTEM, CascadeGains(integral_limit_m_s2=100.0))
    for _ in range(10):
        free.step(np.zeros(3), np.zeros(3), level, np.zeros(3), [0.5, 0.0, 0.0],
                  u_ff=[0, 0, -1177.0])
    assert free.state[0] > 0  # unsaturated: integrates


def test_hover_holds_with_the_loaded_plant(loop):
    """From the plant's trim with the point-mass u_bar fed forward (which misses the hook
    offset and the rotors' exact thrust by a few newtons, left to the integral)."""
    xs, _ = run_closed_loop(loop, lambda t: np.zeros(3), 20.0)
    for i, r in ((1, R1), (2, R2)):
        err = np.linalg.norm(xs[:, loop[0].vehicle_slices(i)["r"]] - r, axis=1)
        assert err.max() < 0.1
        assert err[-100:].max() < 0.02 and err[-100:].max() < 0.5 * err.max()


def test_formation_step_response(loop):
    """1 m step north of both set points: reaches it, overshoot bounded."""
    xs, _ = run_closed_loop(loop, lambda t: np.array([1.0, 0.0, 0.0]), 20.0)
    x_north = xs[:, 0] - R1[0]
    assert x_north.max() < 1.4
    assert abs(x_north[-1] - 1.0) < 0.15
    k90 = np.argmax(x_north > 0.9)
    assert 0.5 < k90 * 0.01 < 4.0


def test_gains_are_validated():
    with pytest.raises(ParameterError, match="tilt_max_deg = 95.0"):
        CascadeGains(tilt_max_deg=95.0)
    with pytest.raises(ParameterError, match="vel_xy_p = -1.0"):
        CascadeGains(vel_xy_p=-1.0)
