"""The linearised closed loop (slungload.analysis.closed_loop): fixed point, stability, and
which mode the swing criterion picks.

Measured with the default gains (vel_xy_i 0.1) at gamma_bar = [0, 10, 0]: with PC off the
swing mode is at 0.739 rad/s (period 8.52 s), damping ratio 0.058 (measured on the
nonlinear tick: tests/swing_reference.py). That is neither the
free-vehicle swing (1.09 rad/s, 5.78 s) nor the pinned pendulum (0.833 rad/s, 7.55 s):
the cascade holds each vehicle like a spring, so the hooks follow the payload and the
pendulum is effectively longer. The damping is the cascade's, not drag's: with the
vehicles pinned the same criterion finds the pendulum with a damping ratio of 1e-6
(quadratic drag linearised at rest is nil).
"""

import math

import numpy as np
import pytest

from slungload.analysis.closed_loop import (
    build_closed_loop,
    closed_loop_modes,
    equilibrium,
    law_parameters,
    reference_swing_frequencies,
    swing_mode,
)
from slungload.control.cascade import CascadeGains
from slungload.model.plant import PlantOptions
from slungload.model.plant import vehicle_slices as plant_vehicle_slices
from swing_reference import CASE2_SWING_DECAY_1_S, CASE2_SWING_PERIOD_S, CASE2_SWING_RAD_S

GAMMA = (0.0, 10.0, 0.0)


@pytest.fixture(scope="module")
def loop():
    return build_closed_loop(GAMMA, delay_ticks=(4, 8))


@pytest.fixture(scope="module")
def modes_off(loop):
    return closed_loop_modes(loop, law_parameters("off"))


def test_equilibrium_is_a_fixed_point(loop):
    for law in ("off", "paper", "feedforward"):
        theta = law_parameters(law)
        x, res = equilibrium(loop, theta)
        assert res < 1e-9
        step = np.array(loop.tick(x, theta)).ravel() - x
        assert np.abs(step[loop.active]).max() < 1e-9
        # frozen: only the log (agent 1's shaft energy grows by its hover power x dt; the
        # payload-mass estimators, log-only with the mass known, settle on their own)
        energy = loop.slices["energy_j"].start
        log_only = [k for name in ("pair.mass_kg", "pair.var_kg2", "mguard.previous_kg",
                                   "mguard.rate_kg_s")
                    for k in range(loop.slices[name].start, loop.slices[name].stop)]
        assert np.abs(np.delete(step, [energy, *log_only])).max() < 1e-9
        assert 100 < step[energy] < 200  # J per 10 ms: 10-20 kW
        for i in (1, 2):  # hover: at rest, unit quaternions
            sl = plant_vehicle_slices(i, 8)
            assert abs(x[sl["q"]] @ x[sl["q"]] - 1) < 1e-12
            assert np.abs(x[sl["v"]]).max() < 1e-9
        r1, r2 = x[plant_vehicle_slices(1, 8)["r"]], x[plant_vehicle_slices(2, 8)["r"]]
        np.testing.assert_allclose(r1 - r2, GAMMA, atol=1e-9)
        np.testing.assert_allclose((r1 + r2) / 2, loop.r_mid_ned_m, atol=1e-9)


def test_all_modes_stable_for_default_gains(loop, modes_off):
    for law in ("off", "paper", "feedforward"):
        m = modes_off if law == "off" else closed_loop_modes(loop, law_parameters(law))
        assert len(m.structural) == 0  # the plant restores |q|: no eigenvalue at z = 1
        bad = [(m.s[k], m.dominant_states(k, 3)) for k in m.unstable]
        assert not bad, f"{law}: unstable modes {bad}"
        assert np.abs(m.z).max() < 1.0


def test_swing_mode_with_pc_off(modes_off):
    ref = reference_swing_frequencies(GAMMA)
    assert ref["free"] == pytest.approx(2 * math.pi / 5.763, rel=1e-3)
    assert ref["pinned"] == pytest.approx(2 * math.pi / 7.545, rel=1e-3)
    sw = modes_off.swing
    # the payload swinging along x_H (with the vehicles), not any cascade mode
    top = [n for n, _ in modes_off.dominant_states(modes_off.swing_index, 2)]
    assert set(top) == {"rl_x", "vl_x"}
    # slower than the pinned pendulum (the cascade is compliant), far from free vehicles
    assert 0.65 < sw.frequency_rad_s < 0.97 * ref["pinned"]
    assert sw.frequency_rad_s == pytest.approx(CASE2_SWING_RAD_S, rel=0.02)
    assert sw.period_s == pytest.approx(CASE2_SWING_PERIOD_S, rel=0.02)
    # lightly damped, by the cascade
    assert 0.02 < sw.damping_ratio < 0.12
    assert sw.participation > 2 * sw.runner_up_participation


def test_swing_criterion_finds_the_pinned_pendulum():
    loop = build_closed_loop(GAMMA, plant_options=PlantOptions(pinned_vehicles=True))
    m = closed_loop_modes(loop, law_parameters("off"))
    assert m.residual < 1e-9
    ref = reference_swing_frequencies(GAMMA)
    assert m.swing.frequency_rad_s == pytest.approx(ref["pinned"], rel=2e-3)
    assert abs(m.swing.damping_ratio) < 1e-4
    assert m.swing.participation == pytest.approx(0.5, abs=1e-6)  # all of it, in one pair


def test_linear_swing_matches_the_nonlinear_tick(loop, modes_off):
    """Iterate the nonlinear tick from a 1 deg swing: zeta's peaks come one linear period
    apart and decay at Re s."""
    from slungload.sim.loop_modes import _swing_direction

    theta = law_parameters("off")
    x_eq = modes_off.x_eq
    d = _swing_direction(loop, x_eq)

    def zeta(x):
        return float(np.array(loop.swing(x))[0, 0])

    d /= (zeta(x_eq + 1e-6 * d) - zeta(x_eq)) / 1e-6
    x = x_eq + math.radians(1.0) * d
    n = 2600
    zs = np.empty(n)
    for k in range(n):
        zs[k] = zeta(x)
        x = np.array(loop.tick(x, theta)).ravel()
    zs -= zeta(x_eq)
    peaks = [k for k in range(1, n - 1) if zs[k] > 0 and zs[k - 1] < zs[k] >= zs[k + 1]]
    t = np.array(peaks) * loop.dt_s
    assert len(t) == 3
    sw = modes_off.swing
    assert np.diff(t).mean() == pytest.approx(sw.period_s, rel=0.01)
    rate = np.log(zs[peaks[-1]] / zs[peaks[0]]) / (t[-1] - t[0])
    assert rate == pytest.approx(sw.real_part_1_s, rel=0.05)
    # the reference values the other tests use are these nonlinear measurements
    assert np.diff(t).mean() == pytest.approx(CASE2_SWING_PERIOD_S, rel=0.01)
    assert rate == pytest.approx(CASE2_SWING_DECAY_1_S, rel=0.05)


def test_the_loop_is_the_flight_softwares_own_tick(loop):
    """No copy: the linearised loop's state is the simulation's loop state, and its swing
    damping (off, paper, k_d reversed, feedforward; vel_xy_i 0.1, 4 / 8 ticks) is the one
    the previous, separately written linearisation (its own plant step, generator and
    register of the true swing) gave: 0.0576, 0.1002, 0.1373, 0.1953 at [0, 10, 0]."""
    assert loop.size == loop.software.loop_state.size
    assert loop.delay_ticks == (4, 8)
    got = [closed_loop_modes(loop, law_parameters(law, 9.0, kd)).swing.damping_ratio
           for law, kd in (("off", 0.0), ("paper", 2.0), ("paper", -2.0), ("feedforward", 2.0))]
    assert got == pytest.approx([0.057601642, 0.100240333, 0.137266543, 0.195313510], abs=1e-8)


def test_zero_integral_gain_is_frozen_and_swing_mode_api():
    g = CascadeGains(vel_xy_i=0.0)
    loop = build_closed_loop((4.0, 0.0, 0.0), g, delay_ticks=0)
    names = [loop.state_names[k] for k in loop.frozen]
    cascade = [n for n in names if n.startswith(("c1_", "c2_"))]
    assert cascade == ["c1_vel_int_x", "c1_vel_int_y", "c2_vel_int_x", "c2_vel_int_y"]
    # and the states that feed nothing back: energy, taut flags, delay-line flags, mass
    # LP, the pair mass estimate and the guard (the mass is known here)
    assert set(names) - set(cascade) == {
        "energy_j", "taut_prev[0]", "taut_prev[1]", "mass.mass_lp_kg", "dl_to_agent1.first",
        "dl_own1.first", "dl_to_agent2.first", "pair.mass_kg", "pair.var_kg2",
        "mguard.used_kg", "mguard.previous_kg", "mguard.rate_kg_s"}
    sw = swing_mode("paper", 9.0, 2.0, loop=loop)
    assert sw.real_part_1_s < 0
    assert 0.5 < sw.frequency_rad_s < 0.9
    with pytest.raises(ValueError):
        law_parameters("nonsense")


def test_a_quadrotor_scenario_linearises_about_its_own_hover():
    """lab-quad (1.5 kg quadrotors, 0.4 kg on 1.8 m cables 1 m apart): the hover scenario
    is made from its on-board system alone (vehicles, payload, cable, site; mass bounds
    about its payload, no other scenario's settings), and the fixed point holds its
    formation at its hover with the payload straight under the midpoint, hanging between
    the unstretched cables' depth and that plus the stretch T / K; the swing mode lies
    below the pinned pendulum's sqrt(g / h) (the cascade lets the hooks follow) and within
    10 % of it."""
    from slungload.sim.linear_tick import _hover_scenario
    from slungload.sim.onboard_model import onboard_model
    from slungload.sim.scenario import load_scenario

    ob = onboard_model(load_scenario("lab-quad"))
    gamma, r_mid = np.array(ob.gamma_bar_m), np.array(ob.hover_ned_m)
    hover = _hover_scenario(ob.system, gamma, r_mid, 0.4, ob.delay_ticks, ob.dt_s)
    assert hover.system.vehicle == ob.system.vehicle and hover.system.rotor == ob.system.rotor
    assert hover.system.payload == ob.system.payload and hover.system.cable == ob.system.cable
    assert hover.estimation.mass_bounds_kg[0] < 0.4 < hover.estimation.mass_bounds_kg[1]
    assert hover.formation.r_sph_m < 0.5 and not hover.sensors.enabled
    loop = build_closed_loop(gamma, delay_ticks=ob.delay_ticks, system=ob.system,
                             r_mid_ned_m=r_mid, feedforward_payload_kg=0.4)
    x, res = equilibrium(loop, law_parameters("off"))
    assert res < 1e-9
    n = loop.plant.n_rotors
    r1, r2 = x[plant_vehicle_slices(1, n)["r"]], x[plant_vehicle_slices(2, n)["r"]]
    np.testing.assert_allclose((r1 + r2) / 2, r_mid, atol=1e-9)
    np.testing.assert_allclose(r1 - r2, gamma, atol=1e-9)
    names = loop.state_names
    r_l = x[[names.index(f"rl_{a}") for a in "xyz"]]
    np.testing.assert_allclose(r_l[:2], r_mid[:2], atol=1e-6)
    cable = ob.system.cable
    half = 0.5 * np.linalg.norm(gamma)
    depth = math.sqrt(cable.length_m**2 - half**2)  # hooks to payload, unstretched
    tension = 0.5 * 0.4 * ob.g_m_s2 * cable.length_m / depth
    hook_below_cg_m = float(loop.plant.geometry.hook_b[2])  # FRD, the vehicles ~level
    below_hooks = r_l[2] - r_mid[2] - hook_below_cg_m
    assert depth - 1e-3 < below_hooks < depth + tension / cable.stiffness_n_m + 1e-3
    mode = closed_loop_modes(loop, law_parameters("off")).swing
    pendulum = math.sqrt(ob.g_m_s2 / depth)
    assert 0.9 * pendulum < mode.frequency_rad_s < pendulum
