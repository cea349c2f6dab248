"""PX4's normalised rate loop: the torque normalisation against PX4's pseudo-inverse
allocation in closed form, the rate controller's torque against PX4's RateControl, the
parameter names that switch it on, and PX4's default gains flying a small quadrotor."""

import math

import numpy as np
import pytest

from slungload.control.cascade import CascadeController, CascadeGains, px4_torque_scale
from slungload.control.px4_params import RATE_LOOP_NAMES, flight_settings, list_profiles
from slungload.model.linear import equilibrium_force
from slungload.model.multirotor import effectiveness_matrix, multirotor_geometry
from slungload.model.plant import build_plant
from slungload.model.rotor import hover_solution
from slungload.model.simulator import PlantSimulator
from slungload.model.trim import trim
from slungload.params import PointMassParams, SystemParams
from slungload.vehicles import apply_preset

K_T, K_Q, W_MAX = 0.04, 0.002, 400.0


def test_torque_scale_of_a_quad_x_in_closed_form():
    """Quad X, hubs at (+-d, +-d): B = E W_max^2 has orthogonal rows, so pinv's roll column
    is +-1 / (4 C_T d) (C_T = k_T W_max^2, PX4's CA_ROTOR_CT) and its yaw column
    +-1 / (4 C_T K_M) (K_M = k_Q / k_T): PX4's scales give a unit set point
    2 sqrt(2) C_T d of roll and pitch torque and 4 C_T K_M of yaw torque."""
    sy = SystemParams(rotor={"layout": "quad-x"})
    g = multirotor_geometry(sy.vehicle, sy.rotor, sy.propeller, sy.cable)
    d = 1.5 / math.sqrt(2)
    c_t = K_T * W_MAX**2
    scale = px4_torque_scale(effectiveness_matrix(g, K_T, K_Q), W_MAX)
    np.testing.assert_allclose(scale, [2 * math.sqrt(2) * c_t * d] * 2
                               + [4 * c_t * K_Q / K_T], rtol=1e-12)  # fmt: skip


def test_torque_scale_of_a_hexa_x_by_px4s_formula_on_its_own_matrix():
    """Hexa X: PX4's matrix written from its CA_ROTOR definitions (moment
    C_T (p x a) - C_T K_M spin a... per rotor, here with PX4's KM sign = spin) and its scale
    formula evaluated directly."""
    sy = SystemParams(rotor={"layout": "hexa-x"})
    g = multirotor_geometry(sy.vehicle, sy.rotor, sy.propeller, sy.cable)
    c_t, km = K_T * W_MAX**2, K_Q / K_T
    cols = []
    for p, s in zip(g.rotor_positions_b, g.spin, strict=True):
        axis = np.array([0.0, 0.0, -1.0])
        moment = c_t * np.cross(p, axis) - c_t * km * s * axis
        cols.append([*moment, -c_t * axis[2]])  # roll, pitch, yaw, thrust (up)
    mix = np.linalg.pinv(np.array(cols).T)
    s_rp = math.sqrt(max(mix[:, 0] @ mix[:, 0], mix[:, 1] @ mix[:, 1]) / 3)
    expect = [1 / s_rp, 1 / s_rp, 1 / mix[:, 2].max()]
    np.testing.assert_allclose(px4_torque_scale(effectiveness_matrix(g, K_T, K_Q), W_MAX),
                               expect, rtol=1e-12)


@pytest.mark.parametrize("layout", ["quad-x", "octa-x"])
def test_rate_controller_torque_is_pxs_definition(layout):
    """At the attitude set point, body rates w and the previous rates w_prev: the torque
    the allocation asks for is scale x rho x (K (P e - D (w - w_prev) / dt) + FF w_sp),
    e = -w (no rate set point), integral zero, per axis."""
    sy = SystemParams(rotor={"layout": layout})
    gains = CascadeGains(px4_rate=True, px4_rollrate_p=0.2, px4_rollrate_k=1.5,
                         px4_rollrate_d=0.004, px4_pitchrate_p=0.1, px4_yawrate_p=0.3,
                         omega_min_rad_s=1.0)  # fmt: skip
    ctrl = CascadeController(sy, gains)
    w = np.array([0.02, -0.03, 0.01])
    w_prev = np.array([0.0, -0.02, 0.01])
    ctrl.state[9:12] = w_prev
    m = sy.vehicle.mass_kg
    r = np.array([0.0, 0.0, -20.0])
    out = ctrl.step(r, np.zeros(3), [1.0, 0, 0, 0], w, r, u_ff=[0.0, 0.0, -m * 9.8])
    rho = 1.2191  # the ISA at 50 m (the default site's ground is at 30 m)
    ref = hover_solution(200.0, 1.0, sy.propeller, sy.rotor)
    g = multirotor_geometry(sy.vehicle, sy.rotor, sy.propeller, sy.cable)
    e_unit = effectiveness_matrix(g, ref.thrust / 4e4, ref.torque / 4e4)
    tau = (e_unit * rho) @ out**2
    k = {"p": np.array([1.5 * 0.2, 0.1, 0.3]), "d": np.array([1.5 * 0.004, 0.003, 0.0])}
    tau_n = k["p"] * -w - k["d"] * (w - w_prev) / 0.01
    expect = px4_torque_scale(e_unit, sy.rotor.max_speed_rad_s) * rho * tau_n
    np.testing.assert_allclose(tau[1:], expect, rtol=2e-4, atol=1e-6 * np.abs(expect).max())


def test_names_switch_the_normalised_loop_on_and_profiles_keep_theirs():
    for name in list_profiles():
        assert not flight_settings(name).gains.px4_rate
    fs = flight_settings(scenario_px4={"MC_PITCHRATE_I": 0.3, "MC_PR_INT_LIM": 0.25})
    assert fs.gains.px4_rate and fs.gains.px4_pitchrate_i == 0.3
    assert fs.gains.px4_rate_int_lim == (0.3, 0.25, 0.3)
    assert fs.gains.px4_rollrate_p == 0.15  # PX4's default for the others
    assert set(RATE_LOOP_NAMES) >= {f"MC_{a}RATE_{k}" for a in ("ROLL", "PITCH", "YAW")
                                    for k in ("P", "I", "D", "FF", "K")}  # fmt: skip


def _step_errors(system, gains, m_l, length, gamma, seconds=8.0):
    """Agent 1's position error (m) after a 1 m step of both set points, per tick."""
    plant = build_plant(system)
    r1, r2 = np.array([0.0, gamma / 2, -5.0]), np.array([0.0, -gamma / 2, -5.0])
    sim = PlantSimulator(plant)
    sim.reset(trim(plant, r1, r2).x)
    u_ff = equilibrium_force(PointMassParams(vehicle_mass_kg=system.vehicle.mass_kg,
                                             payload_mass_kg=m_l, cable_length_m=length,
                                             g_m_s2=9.8056), r1 - r2)  # fmt: skip
    ctrls = [CascadeController(system, gains) for _ in (1, 2)]
    step = np.array([1.0, 0.0, 0.0])
    err = []
    for _ in range(round(seconds / 0.01)):
        cmds = []
        for i, c in zip((1, 2), ctrls, strict=True):
            sl = plant.vehicle_slices(i)
            r_sp = (r1 if i == 1 else r2) + step
            cmds.append(c.step(sim.x[sl["r"]], sim.x[sl["v"]], sim.x[sl["q"]],
                               sim.x[sl["omega"]], r_sp, u_ff=u_ff[3 * i - 3:3 * i]))
        sim.step(np.concatenate(cmds))
        err.append(np.linalg.norm(sim.x[plant.vehicle_slices(1)["r"]] - r1 - step))
    return np.array(err)


def test_px4_defaults_fly_a_small_quadrotor_and_the_octarotor():
    """PX4's default rate gains (one set of numbers, normalised by each airframe's torque
    authority) hold a 1 m step on the 1.5 kg quad (error below 5 cm after 7 s) and on the
    70 kg octarotor as well as its physical-unit rate loop does (the 100 kg payload's
    swing keeps both within 25 % of each other over the last 3 s)."""
    px4 = flight_settings(scenario_px4={"MC_ROLLRATE_P": 0.15}).gains
    quad = SystemParams(**apply_preset({
        "payload": {"mass_kg": 0.4},
        "cable": {"length_m": 1.8, "stiffness_n_m": 2800.0, "damping_n_s_m": 5.0},
        "formation": {"gamma_bar_m": [0, 1.0, 0], "r1_ned_m": [0, 0.5, -5]}}, "quad-x-450"))
    assert _step_errors(quad, px4, 0.4, 1.8, 1.0)[-100:].max() < 0.05
    octa = SystemParams()
    late_px4 = _step_errors(octa, px4, 100.0, 15.0, 10.0)[-300:].max()
    late_phys = _step_errors(octa, CascadeGains(), 100.0, 15.0, 10.0)[-300:].max()
    assert late_px4 < 1.25 * late_phys
