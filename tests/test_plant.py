"""The rigid-body plant: trim, calibration, cables, outputs, bad input and divergence."""

import math
import warnings

import numpy as np
import pytest

from slungload.model.plant import (
    MONITOR_NAMES,
    PlantOptions,
    build_plant,
    payload_slices,
    plant_parameters,
)
from slungload.model.plant import vehicle_slices as plant_vehicle_slices
from slungload.model.simulator import PlantSimulator, SimulationDiverged
from slungload.model.trim import initial_state, trim
from slungload.params import CableParams, ParameterError, RotorParams, SystemParams


def vehicle_slices(i):
    """State slices of vehicle i in the default (octarotor) plant."""
    return plant_vehicle_slices(i, 8)


PAYLOAD_R, PAYLOAD_V = payload_slices(8)

R1, R2 = np.array([20.0, 5.0, -20.0]), np.array([20.0, -5.0, -20.0])  # Case 2's final hover


@pytest.fixture(scope="module")
def plant():
    return build_plant()


@pytest.fixture(scope="module")
def trimmed(plant):
    return trim(plant, R1, R2)


@pytest.fixture(scope="module")
def sim(plant):
    return PlantSimulator(plant)


def outputs(plant, x, u, w=(0.0, 0.0, 0.0)):
    y = np.array(plant.outputs(x, u, w, plant_parameters(plant.system))).ravel()
    return plant.output_dict(y)


def test_trim_is_an_equilibrium_that_holds_for_10_s(plant, trimmed, sim):
    x_dot = np.array(plant.derivative(trimmed.x, trimmed.u, trimmed.wind_ned_m_s,
                                      trimmed.p)).ravel()  # fmt: skip
    assert trimmed.max_acceleration < 1e-6
    assert np.abs(x_dot).max() < 1e-6  # velocities are zero too
    sim.reset(trimmed.x)
    for _ in range(1000):
        sim.step(trimmed.u)
    for part in ("r",):
        for i in (1, 2):
            sl = vehicle_slices(i)[part]
            assert np.abs(sim.x[sl] - trimmed.x[sl]).max() < 1e-3
    assert np.abs(sim.x[PAYLOAD_R] - trimmed.x[PAYLOAD_R]).max() < 1e-3


def test_trim_with_wind_and_yaw(plant):
    t = trim(plant, R1, R2, yaw_rad=(0.5, -1.0), wind_ned_m_s=(-2.0, 1.5, 0.0))
    assert t.max_acceleration < 1e-6
    assert np.allclose(t.eta_rad[:, 2], [0.5, -1.0])
    y = outputs(plant, t.x, t.u, t.wind_ned_m_s)
    # the payload's drag in the wind swings it downwind: zeta non-zero
    assert abs(y["zeta"][0]) > 1e-4


def test_hover_shaft_power_is_the_calibrated_14_kw(plant, trimmed):
    y = outputs(plant, trimmed.x, trimmed.u)
    assert y["agent_power_1"][0] == pytest.approx(14.0e3, rel=0.05)
    assert y["agent_power_1"][0] == pytest.approx(14.0e3, rel=1e-3)  # calibration point
    assert y["agent_power_1"][0] == pytest.approx(y["agent_power_2"][0], rel=1e-9)
    assert np.allclose(y["shaft_power_1"], y["torque_1"] * y["rotor_speed_1"])


def test_static_stretch_equals_tension_over_stiffness(plant, trimmed):
    y = outputs(plant, trimmed.x, trimmed.u)
    k = plant.system.cable.stiffness_n_m
    for i in (1, 2):
        assert y[f"stretch_{i}"][0] == pytest.approx(y[f"tension_{i}"][0] / k, rel=1e-12)
    # by hand: about 520 N and 5.72 mm for 100 kg at gamma_bar = [0, 10, 0] m
    assert y["tension_1"][0] == pytest.approx(520.0, rel=2e-3)
    assert y["stretch_1"][0] == pytest.approx(5.718e-3, rel=2e-3)


def test_hook_offset_needs_a_roll_torque(plant, trimmed):
    """The slanted cable pulls 5 cm below the CG: the rotors must hold its moment.

    By hand: moment = |p_H| T sin(angle between the cable and body z). The design figure
    quotes 8.66 N m = 0.05 m x 173 N, the cable's horizontal pull on a LEVEL body; the
    vehicle rolls 8.36 deg into the pull, which leaves 100 N across its z axis: 5.0 N m.
    """
    y = outputs(plant, trimmed.x, trimmed.u)
    arm = plant.geometry.rotor_positions_b
    rotor_roll = -np.sum(arm[:, 1] * y["thrust_1"])
    rotor_pitch = np.sum(arm[:, 0] * y["thrust_1"])
    sl = vehicle_slices(1)
    phi = trimmed.eta_rad[0, 0]
    z_body_ned = np.array([0.0, -np.sin(phi), np.cos(phi)])
    hook = trimmed.x[sl["r"]] + 0.05 * z_body_ned
    c = trimmed.x[PAYLOAD_R] - hook
    c_hat = c / np.linalg.norm(c)
    by_hand = 0.05 * y["tension_1"][0] * np.linalg.norm(np.cross(c_hat, z_body_ned))
    assert abs(rotor_roll) == pytest.approx(by_hand, rel=1e-9)
    assert abs(rotor_roll) == pytest.approx(5.0, rel=0.01)
    assert abs(rotor_pitch) < 1e-9


def test_outputs_are_consistent(plant, trimmed):
    y = outputs(plant, trimmed.x, trimmed.u)
    assert np.allclose(y["r_1"], R1) and np.allclose(y["r_2"], R2)
    assert y["zeta"][0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(np.degrees(y["eta_1"]), np.degrees(trimmed.eta_rad[0]))
    # at rest the accelerometer reads minus gravity, in body axes
    f_b = y["specific_force_computer_b_1"]
    assert np.linalg.norm(f_b) == pytest.approx(y["gravity_1"][0], rel=1e-9)
    assert 1.15 < y["air_density_1"][0] < 1.23


def test_case1_start_sets_attitudes_and_swing(plant):
    r1, r2 = np.array([2.0, 5.2, -18.0]), np.array([-4.0, -5.2, -18.0])
    t = trim(plant, r1, r2)
    eta1 = np.radians([8.89, -5.19, 0.0])
    x0 = initial_state(plant, t, zeta_rad=math.radians(3.6), eta_rad=[eta1, -eta1])
    y0 = outputs(plant, t.x, t.u)
    y = outputs(plant, x0, t.u)
    assert y["zeta"][0] == pytest.approx(math.radians(3.6), abs=1e-12)
    assert np.allclose(y["eta_1"], eta1, atol=1e-12) and np.allclose(y["eta_2"], -eta1)
    for i in (1, 2):  # cable lengths kept as trimmed
        assert y[f"stretch_{i}"][0] == pytest.approx(y0[f"stretch_{i}"][0], abs=1e-12)


def test_same_inputs_same_results_bit_for_bit(plant, trimmed, sim):
    rng = np.random.default_rng(3)
    u_seq = trimmed.u + rng.normal(0, 2.0, (200, 16))
    a = sim.run(trimmed.x, u_seq).x
    b = sim.run(trimmed.x, u_seq).x
    assert np.array_equal(a, b)


def test_compiled_tick_equals_uncompiled(plant, trimmed, sim):
    ref = PlantSimulator(plant, compiled=False)
    rng = np.random.default_rng(4)
    u_seq = trimmed.u + rng.normal(0, 2.0, (20, 16))
    a = sim.run(trimmed.x, u_seq).x
    b = ref.run(trimmed.x, u_seq).x
    assert np.abs(a - b).max() < 1e-9


def test_uncompiled_fallback_warns_without_a_compiler(plant, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.warns(RuntimeWarning, match="uncompiled"):
        fallback = PlantSimulator(plant)
    assert fallback.compile_info is not None and not fallback.compile_info.compiled


def test_energy_per_tick_integrates_shaft_power(plant, trimmed, sim):
    sim.reset(trimmed.x)
    sim.step(trimmed.u)
    y = outputs(plant, trimmed.x, trimmed.u)
    assert sim.energy_j[0] == pytest.approx(y["agent_power_1"][0] * 0.01, rel=1e-9)


def test_nan_command_stops_with_time(trimmed, sim):
    sim.reset(trimmed.x)
    sim.step(trimmed.u)
    u = trimmed.u.copy()
    u[3] = np.nan
    with pytest.raises(SimulationDiverged, match=r"t = 0.010 s: command 3 not finite"):
        sim.step(u)


def test_divergence_is_reported(plant, trimmed, sim):
    """Full throttle on one side flips vehicle 1: stopped when it passes 80 deg of tilt."""
    sim.reset(trimmed.x)
    u = trimmed.u.copy()
    u[0:4] = 350.0
    with pytest.raises(SimulationDiverged, match=r"t = \d+\.\d+ s: vehicle 1 tilted"):
        for _ in range(500):
            sim.step(u)


def test_swing_limit(plant, trimmed):
    strict = PlantSimulator(plant, max_swing_deg=1.0)
    x0 = initial_state(plant, trimmed, zeta_rad=math.radians(5.0))
    strict.reset(x0)
    with pytest.raises(SimulationDiverged, match="swing angle zeta = 5.0 deg"):
        strict.step(trimmed.u)
    assert set(strict.monitor) == set(MONITOR_NAMES)


def test_bad_parameters_are_errors():
    with pytest.raises(ParameterError, match="stiffness_n_m = -5.0"):
        SystemParams(cable=CableParams(stiffness_n_m=-5.0))
    with pytest.raises(ParameterError, match=r"layout_radius_m = 1.2: propellers .* overlap"):
        build_plant(SystemParams(rotor=RotorParams(layout_radius_m=1.2)))
    with pytest.raises(ParameterError, match="actuators"):
        PlantOptions(actuators="jets")


def test_trim_rejects_coincident_vehicles(plant):
    with pytest.raises(ParameterError, match="apart horizontally"):
        trim(plant, R1, R1 + np.array([0.0, 0.0, 1.0]))


def test_no_warning_when_compiled(plant):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        PlantSimulator(plant)


def test_one_warm_inflow_step_is_converged(trimmed):
    """Warm-started inflow (1 Newton step per RK4 stage) against 3 steps: the trajectories
    of a manoeuvre in wind agree to ~1e-9 m after 5 s."""
    runs = []
    for n_warm in (1, 3):
        p = build_plant(SystemParams(rotor=RotorParams(warm_inflow_iterations=n_warm)))
        t = trim(p, R1, R2, wind_ned_m_s=(-2.0, 1.5, 0.0))
        rng = np.random.default_rng(1)
        u = t.u + 2 * np.sin(0.1 * np.arange(500))[:, None] + rng.normal(0, 0.5, (500, 16))
        runs.append(PlantSimulator(p).run(t.x, u, np.tile(t.wind_ned_m_s, (500, 1))).x)
    assert np.abs(runs[0] - runs[1]).max() < 1e-7
