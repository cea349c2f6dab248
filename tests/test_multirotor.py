"""Rotor layouts as data: preset and explicit layouts, the effectiveness matrix against
closed forms and against the plant's own rotor loads, the allocation's inverse, and the
plant and trim with any rotor count."""

import math

import numpy as np
import pytest

from slungload.control.cascade import CascadeGains, cascade_function
from slungload.model.multirotor import effectiveness_matrix, multirotor_geometry
from slungload.model.plant import PlantOptions, build_plant
from slungload.model.rotor import hover_solution
from slungload.model.trim import trim
from slungload.params import LAYOUTS, ParameterError, RotorParams, RotorSpec, SystemParams

K_T, K_Q = 0.04, 0.002  # N/(rad/s)^2, N m/(rad/s)^2: any positive pair
R_ARM = 1.5


def _geometry(**rotor):
    sy = SystemParams(rotor=RotorParams(**rotor))
    return multirotor_geometry(sy.vehicle, sy.rotor, sy.propeller, sy.cable), sy


def _speeds(n):
    return np.linspace(150.0, 250.0, n)  # rad/s, all different


def test_quad_x_matches_px4s_quad_x_mixer_closed_form():
    """quad-x: hubs at (+-d, +-d), d = r / sqrt(2); front-right and rear-left turn
    counter-clockwise (PX4's quad X). T = k_T sum W, roll = k_T d (W_fl + W_rl - W_fr - W_rr),
    pitch = k_T d (W_fr + W_fl - W_rl - W_rr), yaw = k_Q (W_fr + W_rl - W_fl - W_rr)."""
    g, _ = _geometry(layout="quad-x")
    d = R_ARM / math.sqrt(2)
    hub = {(round(p[0] / d), round(p[1] / d)): j for j, p in enumerate(g.rotor_positions_b)}
    fr, rr, rl, fl = hub[(1, 1)], hub[(-1, 1)], hub[(-1, -1)], hub[(1, -1)]
    assert g.spin[fr] == g.spin[rl] == 1 and g.spin[fl] == g.spin[rr] == -1
    w = _speeds(4) ** 2
    e = effectiveness_matrix(g, K_T, K_Q)
    expect = [K_T * w.sum(), K_T * d * (w[fl] + w[rl] - w[fr] - w[rr]),
              K_T * d * (w[fr] + w[fl] - w[rl] - w[rr]), K_Q * (w[fr] + w[rl] - w[fl] - w[rr])]
    np.testing.assert_allclose(e @ w, expect, rtol=1e-12, atol=1e-9)


def test_quad_plus_closed_form():
    """quad-plus: front (r, 0) and rear (-r, 0) counter-clockwise, right and left clockwise:
    roll = k_T r (W_left - W_right), pitch = k_T r (W_front - W_rear)."""
    g, _ = _geometry(layout="quad-plus")
    p = g.rotor_positions_b
    front, right = int(np.argmax(p[:, 0])), int(np.argmax(p[:, 1]))
    rear, left = int(np.argmin(p[:, 0])), int(np.argmin(p[:, 1]))
    np.testing.assert_allclose(p[front], [R_ARM, 0, p[front, 2]], atol=1e-12)
    w = _speeds(4) ** 2
    e = effectiveness_matrix(g, K_T, K_Q)
    s = g.spin
    expect = [K_T * w.sum(), K_T * R_ARM * (w[left] - w[right]),
              K_T * R_ARM * (w[front] - w[rear]), K_Q * (s @ w)]
    assert s[front] == s[rear] == -s[left] == -s[right]
    np.testing.assert_allclose(e @ w, expect, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_every_preset_against_the_sum_over_rotors(layout):
    """Each rotor at azimuth psi_j on the circle contributes thrust k_T W_j, roll
    -k_T r sin(psi_j) W_j, pitch k_T r cos(psi_j) W_j and yaw spin_j k_Q W_j; the spins
    cancel (as many of each); equal speeds make no torque."""
    g, sy = _geometry(layout=layout)
    arms, az0, coax = LAYOUTS[layout]
    n = g.n_rotors
    assert n == sy.rotor.rotor_count == (2 * arms if coax else arms)
    psi = np.radians(az0 + 360.0 / arms * np.arange(arms))
    psi = np.tile(psi, 2) if coax else psi
    w = _speeds(n) ** 2
    expect = [K_T * w.sum(), -K_T * R_ARM * np.sum(np.sin(psi) * w),
              K_T * R_ARM * np.sum(np.cos(psi) * w), K_Q * np.sum(g.spin * w)]
    e = effectiveness_matrix(g, K_T, K_Q)
    np.testing.assert_allclose(e @ w, expect, rtol=1e-12, atol=1e-9)
    assert g.spin.sum() == 0
    np.testing.assert_allclose(e @ np.full(n, 4e4), [K_T * 4e4 * n, 0, 0, 0], atol=1e-9)
    if coax:  # the lower rotor of an arm turns against the upper one, below it
        np.testing.assert_array_equal(g.spin[:arms], -g.spin[arms:])
        np.testing.assert_allclose(g.rotor_positions_b[arms:, 2] - g.rotor_positions_b[:arms, 2],
                                   sy.rotor.coax_spacing_m)


def test_cant_closed_form():
    """A rotor at azimuth psi, hub height h (body z), canted by spin x c about its arm:
    thrust k_T cos(c), yaw spin (k_Q cos c + k_T r sin c) per unit W (more yaw authority),
    roll cos(c) x flat - (k_T h cos(psi) spin - k_Q sin(psi)) sin(c), pitch cos(c) x flat -
    (k_T h sin(psi) spin + k_Q cos(psi)) sin(c) (the tilted thrust's lever about the CG
    and the tilted drag torque)."""
    c = 10.0
    g, _ = _geometry(layout="hexa-x", cant_deg=c)
    flat, _ = _geometry(layout="hexa-x")
    cr, sr = math.cos(math.radians(c)), math.sin(math.radians(c))
    e, e0 = effectiveness_matrix(g, K_T, K_Q), effectiveness_matrix(flat, K_T, K_Q)
    np.testing.assert_allclose(e[0], K_T * cr * np.ones(6), rtol=1e-12)
    psi = np.radians(30.0 + 60.0 * np.arange(6))
    h = g.rotor_positions_b[:, 2]
    s = g.spin
    np.testing.assert_allclose(
        e[1], e0[1] * cr - (K_T * h * np.cos(psi) * s - K_Q * np.sin(psi)) * sr, atol=1e-12)
    np.testing.assert_allclose(
        e[2], e0[2] * cr - (K_T * h * np.sin(psi) * s + K_Q * np.cos(psi)) * sr, atol=1e-12)
    np.testing.assert_allclose(e[3], g.spin * (K_Q * cr + K_T * R_ARM * sr), rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(g.rotor_axes_b, axis=1), 1.0, rtol=1e-14)


def test_explicit_list_equals_the_preset_it_copies():
    g, _ = _geometry()
    rotors = [RotorSpec(position_b_m=tuple(p), spin=int(s))
              for p, s in zip(g.rotor_positions_b, g.spin, strict=True)]
    ge, sy = _geometry(layout="explicit", rotors=rotors)
    assert sy.rotor.rotor_count == 8
    np.testing.assert_array_equal(effectiveness_matrix(ge, K_T, K_Q),
                                  effectiveness_matrix(g, K_T, K_Q))


@pytest.mark.parametrize("layout", ["quad-x", "hexa-x", "octa-x", "coax-quad-x"])
def test_allocation_inverse_round_trip(layout):
    """pinv(E) maps a wrench to speeds that produce exactly that wrench (E has full row
    rank), and for a square E (four rotors) it is the inverse."""
    g, _ = _geometry(layout=layout)
    e = effectiveness_matrix(g, K_T, K_Q)
    assert np.linalg.matrix_rank(e) == 4
    wrench = np.array([K_T * 4e4 * g.n_rotors, 3.0, -2.0, 0.5])
    w = np.linalg.pinv(e) @ wrench
    np.testing.assert_allclose(e @ w, wrench, rtol=1e-12, atol=1e-9)
    if g.n_rotors == 4:
        np.testing.assert_allclose(np.linalg.pinv(e) @ e, np.eye(4), atol=1e-12)


@pytest.mark.parametrize("rotor", [dict(layout="quad-x"), dict(layout="hexa-x", cant_deg=8.0),
                                   dict(layout="coax-quad-x")])
def test_effectiveness_agrees_with_the_plants_rotor_loads(rotor):
    """The plant's body torques and collective thrust from its blade-element rotors at zero
    airspeed and rates equal E W with E built from the hover coefficients."""
    sy = SystemParams(rotor=RotorParams(**rotor))
    plant = build_plant(sy, PlantOptions(aerodynamic_drag=False, motor_lag=False))
    n = plant.n_rotors
    omega = _speeds(n)
    x = np.zeros(plant.state_size)
    for i in (1, 2):
        sl = plant.vehicle_slices(i)
        x[sl["q"]] = [1, 0, 0, 0]
        x[sl["r"]] = [0.0, 5.0 * (3 - 2 * i), -20.0]
        x[sl["rotor"]] = omega
    x[plant.payload_r] = [0.0, 0.0, -15.0]  # 7 m from each hook: the cables are slack
    u = np.concatenate([omega, omega])
    y = plant.output_dict(np.array(plant.outputs(x, u, np.zeros(3), [100.0, 15.0, 9e4, 0.0]))
                          .ravel())  # fmt: skip
    rho = float(y["air_density_1"][0])
    ref = hover_solution(200.0, rho, sy.propeller, sy.rotor)
    e = effectiveness_matrix(plant.geometry, ref.thrust / 4e4, ref.torque / 4e4)
    wrench = e @ omega**2
    inertia = sy.vehicle.inertia_body_kg_m2()
    xdot = np.array(plant.derivative(x, u, np.zeros(3), [100.0, 15.0, 9e4, 0.0])).ravel()
    omega_dot = xdot[plant.vehicle_slices(1)["omega"]]
    np.testing.assert_allclose(inertia @ omega_dot, wrench[1:], rtol=1e-9, atol=1e-9)
    assert np.sum(y["thrust_1"] * -plant.geometry.rotor_axes_b[:, 2]) == pytest.approx(
        wrench[0], rel=1e-12)


@pytest.mark.parametrize("layout", ["quad-x", "coax-hexa-x"])
def test_plant_and_trim_follow_the_rotor_count(layout):
    sy = SystemParams(rotor=RotorParams(layout=layout))
    plant = build_plant(sy)
    n = sy.rotor.rotor_count
    assert plant.n_rotors == n and plant.state_size == 2 * (13 + n) + 6
    assert plant.input_size == 2 * n
    tr = trim(plant, [0.0, 5.0, -20.0], [0.0, -5.0, -20.0])
    assert tr.max_acceleration < 1e-8 and tr.u.shape == (2 * n,)
    fn = cascade_function(sy, CascadeGains(), 0.01)
    assert fn.numel_out(0) == n and fn.numel_out(7) == n + 1


def test_bad_layouts_are_one_line_errors():
    with pytest.raises(ParameterError, match="layout = 'tri'"):
        RotorParams(layout="tri")
    with pytest.raises(ParameterError, match="at least 4 rotors"):
        RotorParams(layout="explicit", rotors=[RotorSpec(position_b_m=(1, 0, 0), spin=1)])
    with pytest.raises(ParameterError, match="axis_b"):
        RotorSpec(position_b_m=(1, 0, 0), spin=1, axis_b=(0, 0, -2))
    with pytest.raises(ParameterError, match="only with layout = 'explicit'"):
        RotorParams(rotors=[RotorSpec(position_b_m=(1, 0, 0), spin=1)] * 4)
    with pytest.raises(ParameterError, match="overlap"):
        _geometry(layout="quad-x", layout_radius_m=0.6)
