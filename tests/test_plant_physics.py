"""Physics checks of the coupled plant (two octarotors, elastic cables, point-mass payload).

Frames and units: NED (z down); positions m, velocities m/s, forces N, angles rad. The
plant is built in its test modes (``actuators="forces"``: ideal force and torque actuators,
``pinned_vehicles``, drag / damping / motor lag switches) and stepped with the compiled
100 Hz tick of :class:`PlantSimulator` (5 RK4 steps at 500 Hz).

1. energy conservation with constant forces, no torques, drag, damping or lag;
2. the cables are tension-only: a slack or fast-retracting cable never pushes;
3. the swing period with pinned vehicles against 2 pi sqrt(l / g), and its residual;
4. the swing period of free vehicles held by the trim force and torque against the
   point-mass model's 2 pi / sqrt(-A14,7), and its residual (cable stretch, hook offset);
5. the force-mode trim is an equilibrium.

The figures quoted in comments were measured with casadi 3.8.2, numpy 2.4.6 on x86-64.
"""

from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np
import pytest

from slungload.model.environment import WGS84_A_M, WGS84_F, WGS84_M, wgs84_gravity_m_s2
from slungload.model.linear import linearize
from slungload.model.plant import (
    Plant,
    PlantOptions,
    build_plant,
    payload_slices,
    plant_parameters,
)
from slungload.model.plant import vehicle_slices as plant_vehicle_slices
from slungload.model.rotation import quat_to_dcm
from slungload.model.simulator import PlantSimulator
from slungload.model.trim import initial_state, trim
from slungload.params import CableParams, Formation, PointMassParams, SystemParams


def vehicle_slices(i):
    """State slices of vehicle i in the default (octarotor) plant."""
    return plant_vehicle_slices(i, 8)


PAYLOAD_R, PAYLOAD_V = payload_slices(8)

R1 = (0.0, 5.0, -20.0)  # the paper's formation: gamma_bar = [0, 10, 0] m
R2 = (0.0, -5.0, -20.0)
SYSTEM = SystemParams()  # Table 1: m = 70 kg, m_l = 100 kg, L = 15 m, K = 90950 N/m
LAT = math.radians(SYSTEM.environment.latitude_deg)
H0 = SYSTEM.environment.ground_altitude_m  # ellipsoidal height of the NED origin
MASS = SYSTEM.vehicle.mass_kg
INERTIA = SYSTEM.vehicle.inertia_body_kg_m2()
P = plant_parameters(SYSTEM)  # [m_l, L, K, C]
M_L, L, K, C = P
HOOK_AT_CG_WL = SYSTEM.vehicle.cg_wl_m  # hook_wl_m that puts the hook at the CG


# --- helpers ---------------------------------------------------------------------------


def _plant(hook_wl_m: float = SYSTEM.cable.hook_wl_m, **options) -> Plant:
    """The force-mode plant with ``options`` (built once per set of options)."""
    return _cached_plant(hook_wl_m, tuple(sorted(options.items())))


def _simulator(hook_wl_m: float = SYSTEM.cable.hook_wl_m, **options) -> PlantSimulator:
    return _cached_simulator(hook_wl_m, tuple(sorted(options.items())))


@functools.cache
def _cached_plant(hook_wl_m: float, options: tuple) -> Plant:
    system = SystemParams(cable=CableParams(hook_wl_m=hook_wl_m))
    return build_plant(system, PlantOptions(actuators="forces", **dict(options)))


@functools.cache
def _cached_simulator(hook_wl_m: float, options: tuple) -> PlantSimulator:
    return PlantSimulator(_cached_plant(hook_wl_m, options))


def _outputs(plant: Plant, xs: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
    """Named outputs at each row of xs (n, 48) for the constant input u, still air."""
    n = len(xs)
    ys = plant.outputs.map(n)(xs.T, np.tile(u, (n, 1)).T, np.zeros((3, n)), np.tile(P, (n, 1)).T)
    return {k: v.squeeze(-1) if v.shape[-1] == 1 else v
            for k, v in plant.output_dict(np.array(ys).T).items()}  # fmt: skip


def _run(
    plant_options: dict,
    x0: np.ndarray,
    u: np.ndarray,
    duration_s: float,
    hook_wl_m: float = SYSTEM.cable.hook_wl_m,
    simulator: PlantSimulator | None = None,
):
    """Simulate with u held; returns (t, states, outputs)."""
    sim = simulator or _simulator(hook_wl_m, **plant_options)
    n = round(duration_s / sim.dt_s)
    rec = sim.run(x0, np.tile(u, (n, 1)))
    return rec.t_s, rec.x, _outputs(sim.plant, rec.x, u)


def _period_s(t: np.ndarray, z: np.ndarray) -> float:
    """Oscillation period from the zero crossings of z (linear interpolation between
    samples), as twice the slope of a straight line fitted to the crossing times."""
    k = np.flatnonzero(np.sign(z[:-1]) != np.sign(z[1:]))
    t_cross = t[k] - z[k] * (t[k + 1] - t[k]) / (z[k + 1] - z[k])
    assert len(t_cross) >= 10
    return 2.0 * np.polyfit(np.arange(len(t_cross)), t_cross, 1)[0]


def _gravity_potential_per_kg(height_m: np.ndarray, gravity: str) -> np.ndarray:
    """Integral of g dh from the ellipsoid to ellipsoidal height h, J/kg.

    WGS84: g(h) = g_phi [1 - 2 h/a (1 + f + m - 2 f sin^2 phi) + 3 h^2/a^2], so
    int_0^h g = g_phi [h - h^2/a (1 + f + m - 2 f sin^2 phi) + h^3/a^2]. The force m g(h)
    points down (+z), h = h0 - z: -d/dz [m G(h0 - z)] = m g(h). Constant: g(h0) h.
    """
    h = np.asarray(height_m, float)
    if gravity == "constant":
        return wgs84_gravity_m_s2(LAT, H0) * h
    g_phi = wgs84_gravity_m_s2(LAT, 0.0)
    a = WGS84_A_M
    k = 1.0 + WGS84_F + WGS84_M - 2.0 * WGS84_F * math.sin(LAT) ** 2
    return g_phi * (h - k * h**2 / a + h**3 / a**2)


def _energy_j(xs: np.ndarray, y: dict, u: np.ndarray, gravity: str):
    """(E, kinetic energy) at each state: translational and rotational kinetic energy,
    gravity, the cables' elastic energy 0.5 K dL^2 (dL > 0) and -F.r_cg of each constant
    actuator force (the body torques are zero)."""
    energy = np.zeros(len(xs))
    kinetic = np.zeros(len(xs))
    for i in (1, 2):
        sl = vehicle_slices(i)
        v, w, r = xs[:, sl["v"]], xs[:, sl["omega"]], xs[:, sl["r"]]
        ke = 0.5 * MASS * np.sum(v**2, axis=1) + 0.5 * np.einsum("ni,ij,nj->n", w, INERTIA, w)
        stretch = np.maximum(y[f"stretch_{i}"], 0.0)
        kinetic += ke
        energy += (ke + MASS * _gravity_potential_per_kg(H0 - r[:, 2], gravity)
                   - r @ u[6 * (i - 1) : 6 * (i - 1) + 3] + 0.5 * K * stretch**2)  # fmt: skip
    ke_l = 0.5 * M_L * np.sum(xs[:, PAYLOAD_V] ** 2, axis=1)
    kinetic += ke_l
    energy += ke_l + M_L * _gravity_potential_per_kg(H0 - xs[:, PAYLOAD_R][:, 2], gravity)
    return energy, kinetic


def _torque_free_trim(plant: Plant):
    """Trim with the vehicles rolled so that the cable pulls the hook along body z: no
    torque is needed (secant iteration on the roll angle of vehicle 1, mirrored for 2)."""

    def at(phi):
        return trim(plant, R1, R2, attitude_rad=[[phi, 0.0, 0.0], [-phi, 0.0, 0.0]])

    a, b = 0.3, 0.35
    ta, tr = at(a), at(b)
    fa = ta.u[3]
    for _ in range(20):
        fb = tr.u[3]
        if abs(fb) < 1e-10:
            break
        a, b, fa = b, b - fb * (b - a) / (fb - fa), fb
        tr = at(b)
    assert np.max(np.abs(tr.u[[3, 4, 5, 9, 10, 11]])) < 1e-9
    return tr


def _hook_ned(x: np.ndarray, i: int, plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity of vehicle i's hook (NED), computed here from the state."""
    sl = vehicle_slices(i)
    rot = quat_to_dcm(x[sl["q"]])
    hook = plant.geometry.hook_b
    return x[sl["r"]] + rot @ hook, x[sl["v"]] + rot @ np.cross(x[sl["omega"]], hook)


# --- 1. energy -------------------------------------------------------------------------


CONSERVATIVE = dict(aerodynamic_drag=False, cable_damping=False, motor_lag=False)


def test_constant_gravity_plant_builds():
    """PlantOptions(gravity="constant") is a documented option; building it must work and
    give the site's ground value as the "gravity_i" outputs."""
    plant = build_plant(SYSTEM, PlantOptions(actuators="forces", gravity="constant"))
    y = _outputs(plant, trim(plant, R1, R2).x[None, :], np.zeros(12))
    assert y["gravity_1"][0] == pytest.approx(wgs84_gravity_m_s2(LAT, H0), rel=1e-15)


@pytest.mark.parametrize("gravity", ["wgs84", "constant"])
def test_energy_is_conserved_with_constant_forces(gravity):
    """Force mode, no drag, damping or lag, constant NED forces at the CG, zero torques:
    E = K_trans + K_rot + U_gravity + U_elastic - sum F.r_cg is constant to 1e-6 over 20 s.

    Start: the torque-free equilibrium (each vehicle rolled ~19.4 deg so that its cable
    pulls the hook along body z; a constant body torque would not be conservative), the
    payload swung to 3 deg, the vehicles given velocities and body rates, and the forces
    perturbed by a few newtons, so that everything moves while the cables stay taut.
    """
    options = dict(CONSERVATIVE, gravity=gravity)
    plant = _plant(**options)
    tr = _torque_free_trim(plant)
    x0 = initial_state(plant, tr, zeta_rad=math.radians(3.0))
    for i in (1, 2):
        x0[vehicle_slices(i)["v"]] += [0.1 * i, -0.05, 0.02]
        x0[vehicle_slices(i)["omega"]] += [0.01, -0.02 * i, 0.03]
    u = tr.u.copy()
    u[[3, 4, 5, 9, 10, 11]] = 0.0
    u[0:3] += [4.0, -3.0, 2.0]
    u[6:9] += [-2.0, 3.0, 1.0]
    t, xs, y = _run(options, x0, u, 20.0)
    energy, kinetic = _energy_j(xs, y, u, gravity)
    drift = np.max(np.abs(energy - energy[0]))
    print(f"{gravity}: E0 = {energy[0]:.1f} J, max |E - E0| = {drift:.2e} J, relative "
          f"{drift / abs(energy[0]):.2e}; kinetic energy range {np.ptp(kinetic):.1f} J, "
          f"drift / range {drift / np.ptp(kinetic):.2e}")  # fmt: skip
    # Measured (both gravity models): relative drift 9e-11 (E0 = 5.5e4 J), 1.5e-7 of the
    # 33 J kinetic energy range.
    assert drift / abs(energy[0]) < 1e-6
    assert drift / np.ptp(kinetic) < 1e-5
    # the motion is non-trivial and the cables stay taut (the tension-only kink at
    # dL = 0 would cost RK4 its order: see test_energy_error_grows_when_cables_go_slack)
    assert np.ptp(y["zeta"]) > math.radians(5.0)
    assert np.ptp(kinetic) > 10.0
    assert min(y["stretch_1"].min(), y["stretch_2"].min()) > 0.002


def test_energy_error_grows_when_cables_go_slack():
    """The tension-only rule puts a kink in the force at dL = 0. With the cables taut the
    energy error of RK4 falls like h^5 here (500 -> 1000 Hz: /32); when the payload,
    thrown up at 1 m/s, slackens them about ten times a second, the error is set by the
    steps straddling the kink and falls only like h^1.3: taut-cable accuracy figures do not
    carry over to bouncing cables."""
    drifts = {}
    for rate_hz, substeps in ((500.0, 5), (1000.0, 10)):
        options = dict(CONSERVATIVE, rate_hz=rate_hz, substeps=substeps)
        plant = _plant(**options)
        tr = _torque_free_trim(plant)
        sim = PlantSimulator(plant, max_slack_switches_per_s=1000)
        u = tr.u.copy()
        u[[3, 4, 5, 9, 10, 11]] = 0.0
        for label, v_up in (("taut", 0.1), ("slack", 1.0)):
            x0 = initial_state(plant, tr, zeta_rad=math.radians(3.0))
            x0[PAYLOAD_V] += [0.0, 0.0, -v_up]
            t, xs, y = _run(options, x0, u, 20.0, simulator=sim)
            energy, _ = _energy_j(xs, y, u, "wgs84")
            drifts[label, rate_hz] = np.max(np.abs(energy - energy[0])) / abs(energy[0])
            slack = y["stretch_1"] <= 0
            if label == "taut":
                assert not np.any(slack)
            else:
                assert np.sum(slack[1:] != slack[:-1]) > 100  # switches seen at 100 Hz
    order = {k: math.log2(drifts[k, 500.0] / drifts[k, 1000.0]) for k in ("taut", "slack")}
    print(f"relative drift over 20 s, 500 / 1000 Hz: taut {drifts['taut', 500.0]:.1e} / "
          f"{drifts['taut', 1000.0]:.1e} (order {order['taut']:.1f}), slack "
          f"{drifts['slack', 500.0]:.1e} / {drifts['slack', 1000.0]:.1e} "
          f"(order {order['slack']:.1f})")  # fmt: skip
    # Measured: taut 1.1e-9 / 3.5e-11 (order 5.0); slack 1.1e-6 / 4.6e-7 (order 1.3 to
    # 3, depending on where the steps fall on the kinks).
    assert order["taut"] > 4.0
    assert drifts["slack", 500.0] > 100 * drifts["taut", 500.0]
    assert drifts["slack", 500.0] < 1e-5


# --- 2. tension-only cables ------------------------------------------------------------


def _place_payload(x: np.ndarray, plant: Plant, distance_m: float, rel_speed_m_s: float,
                   rng) -> np.ndarray:  # fmt: skip
    """x with the payload at distance_m from hook 1 along a random downward direction and
    moving relative to the hook with rel_speed_m_s along the cable plus a random normal
    component."""
    x = x.copy()
    hook, v_hook = _hook_ned(x, 1, plant)
    d = rng.normal(size=3)
    d[2] = abs(d[2]) + 1.0
    d /= np.linalg.norm(d)
    normal = np.cross(d, rng.normal(size=3))
    x[PAYLOAD_R] = hook + distance_m * d
    x[PAYLOAD_V] = v_hook + rel_speed_m_s * d + rng.uniform(0, 10) * normal
    return x


def test_slack_cable_never_pushes(rng):
    """Closer than L to its hook the cable exerts nothing, whatever the relative velocity;
    the payload then feels the other cable and gravity only."""
    plant = _plant(aerodynamic_drag=False)
    tr = trim(plant, R1, R2)
    g_l = None
    for _ in range(50):
        x = tr.x.copy()
        for i in (1, 2):
            x[vehicle_slices(i)["v"]] = rng.normal(0.0, 3.0, 3)
            x[vehicle_slices(i)["omega"]] = rng.normal(0.0, 0.5, 3)
        x = _place_payload(x, plant, L * rng.uniform(0.5, 0.9999), rng.uniform(-20, 20), rng)
        y = _outputs(plant, x[None, :], tr.u)
        assert y["stretch_1"][0] < 0
        assert y["tension_1"][0] == 0.0
        # the payload's acceleration: gravity and cable 2 only
        h2, v2 = _hook_ned(x, 2, plant)
        c2 = x[PAYLOAD_R] - h2
        dl2 = np.linalg.norm(c2) - L
        t2 = max(K * dl2 + C * np.dot(x[PAYLOAD_V] - v2, c2) / np.linalg.norm(c2), 0) * (dl2 > 0)
        g_l = wgs84_gravity_m_s2(LAT, H0 - x[PAYLOAD_R][2])
        expected = np.array([0.0, 0.0, g_l]) - t2 * c2 / np.linalg.norm(c2) / M_L
        np.testing.assert_allclose(y["a_l"][0], expected, rtol=0, atol=1e-9)
    # both slack (payload between the hooks): free fall
    x = tr.x.copy()
    x[PAYLOAD_R] = (_hook_ned(x, 1, plant)[0] + _hook_ned(x, 2, plant)[0]) / 2
    x[PAYLOAD_V] = [3.0, -4.0, -5.0]
    y = _outputs(plant, x[None, :], tr.u)
    assert y["tension_1"][0] == 0.0 and y["tension_2"][0] == 0.0
    g_l = wgs84_gravity_m_s2(LAT, H0 - x[PAYLOAD_R][2])
    np.testing.assert_array_equal(y["a_l"][0], [0.0, 0.0, g_l])


def test_fast_retracting_cable_gives_zero_tension_not_negative(rng):
    """Stretched by dL = 1 mm (K dL = 91 N): retracting at 1 m/s (C dL_dot = -215 N) the
    cable goes limp (tension exactly 0); at 0.3 m/s it pulls K dL + C dL_dot = 26.5 N."""
    plant = _plant(aerodynamic_drag=False)
    tr = trim(plant, R1, R2)
    stretch = 1e-3
    for rate, expected in ((-1.0, 0.0), (-5.0, 0.0), (-0.3, K * stretch - 0.3 * C),
                           (0.2, K * stretch + 0.2 * C)):  # fmt: skip
        x = _place_payload(tr.x, plant, L + stretch, rate, rng)
        y = _outputs(plant, x[None, :], tr.u)
        assert y["stretch_1"][0] == pytest.approx(stretch, rel=1e-9)
        assert y["stretch_rate_1"][0] == pytest.approx(rate, rel=1e-9)
        assert y["tension_1"][0] == pytest.approx(expected, rel=1e-9, abs=0.0)
        assert y["tension_1"][0] >= 0.0


def test_tension_is_nonnegative_on_random_states(rng):
    """2000 random states (payload within +-1 cm of L from hook 1, random attitudes, rates,
    velocities): tension = max(K dL + C dL_dot, 0) for dL > 0, else 0, never negative."""
    plant = _plant(aerodynamic_drag=False)
    tr = trim(plant, R1, R2)
    n = 2000
    xs = np.tile(tr.x, (n, 1))
    for i in (1, 2):
        sl = vehicle_slices(i)
        q = rng.normal(size=(n, 4))
        xs[:, sl["q"]] = q / np.linalg.norm(q, axis=1, keepdims=True)
        xs[:, sl["omega"]] = rng.normal(0.0, 1.0, (n, 3))
        xs[:, sl["v"]] = rng.normal(0.0, 2.0, (n, 3))
    for k in range(n):
        xs[k] = _place_payload(xs[k], plant, L + rng.uniform(-0.01, 0.01), rng.normal(0, 3), rng)
    y = _outputs(plant, xs, tr.u)
    for i in (1, 2):
        expected = np.empty(n)
        for k in range(n):
            hook, v_hook = _hook_ned(xs[k], i, plant)
            c = xs[k, PAYLOAD_R] - hook
            dl = np.linalg.norm(c) - L
            dl_dot = np.dot(xs[k, PAYLOAD_V] - v_hook, c) / np.linalg.norm(c)
            expected[k] = max(K * dl + C * dl_dot, 0.0) if dl > 0 else 0.0
        assert np.all(y[f"tension_{i}"] >= 0.0)
        np.testing.assert_allclose(y[f"tension_{i}"], expected, rtol=1e-9, atol=1e-6)
    # all three regimes occur for cable 1: slack, limp while stretched, pulling
    stretched = y["stretch_1"] > 0
    assert np.sum(~stretched) > 100
    assert np.sum(stretched & (y["tension_1"] == 0)) > 100
    assert np.sum(y["tension_1"] > 0) > 100


# --- 3. swing period, pinned vehicles --------------------------------------------------


def test_swing_period_with_pinned_vehicles():
    """Vehicles pinned at rest, level, at the paper's formation; zeta(0) = 2 deg: the
    period is 2 pi sqrt(l / g), l = sqrt(L^2 - gamma^2 / 4) (gamma between the hooks, g the
    local WGS84 value at the payload), within 1 %. The residual is the static stretch T/K
    of the cables plus the finite-amplitude correction (1 + zeta0^2 / 16)."""
    options = dict(pinned_vehicles=True, aerodynamic_drag=False)
    plant = _plant(**options)
    tr = trim(_plant(), R1, R2)  # free-vehicle trim: same state, pinned vehicles at rest
    zeta0 = math.radians(2.0)
    x0 = initial_state(plant, tr, zeta_rad=zeta0)
    t, xs, y = _run(options, x0, tr.u, 60.0)
    period = _period_s(t, y["zeta"])
    # the vehicles did not move
    np.testing.assert_array_equal(xs[-1, vehicle_slices(1)["r"]], x0[vehicle_slices(1)["r"]])
    hooks = [_hook_ned(tr.x, i, plant)[0] for i in (1, 2)]
    gamma = np.linalg.norm(hooks[0] - hooks[1])
    g = wgs84_gravity_m_s2(LAT, H0 - tr.x[PAYLOAD_R][2])
    formula = 2 * math.pi * math.sqrt(math.sqrt(L**2 - gamma**2 / 4) / g)
    tension = _outputs(plant, tr.x[None, :], tr.u)["tension_1"][0]
    l_stretched = math.sqrt((L + tension / K) ** 2 - gamma**2 / 4)
    stretched = 2 * math.pi * math.sqrt(l_stretched / g)
    amplitude = stretched * (1 + zeta0**2 / 16)
    err = (period - formula) / formula
    print(f"pinned: T = {period:.6f} s; 2 pi sqrt(l/g) = {formula:.6f} s (rel {err:.2e}); "
          f"stretched L + T/K ({tension:.2f} N, {1e3 * tension / K:.3f} mm): {stretched:.6f} s "
          f"(rel {(period - stretched) / stretched:.2e}, explains "
          f"{(stretched - formula) / (period - formula):.0%}); with (1 + zeta0^2/16): "
          f"{amplitude:.6f} s (rel {(period - amplitude) / amplitude:.2e})")  # fmt: skip
    # Measured: T = 7.547996 s, formula 7.545797 s (+2.9e-4); stretched 7.547415 s (+7.7e-5,
    # 74 % of the residual); with the amplitude correction 7.547989 s (+9e-7).
    assert abs(err) < 0.01
    assert abs(period - amplitude) / amplitude < 5e-6
    assert 0.6 < (stretched - formula) / (period - formula) < 0.9


# --- 4. swing period, free vehicles held by the trim input ------------------------------


def _plant_swing_period_s(plant: Plant, tr) -> float:
    """Period of the plant's linearised swing mode (trim input held): the eigenvalue
    nearest the point-mass swing frequency."""
    x = ca.SX.sym("x", tr.x.size)
    jac = ca.Function(
        "swing_jacobian", [x], [ca.jacobian(plant.derivative(x, tr.u, np.zeros(3), P), x)]
    )
    ev = np.linalg.eigvals(np.array(jac(tr.x)))
    omega = ev.imag[np.argmin(np.abs(ev - 1.09j))]
    return 2 * math.pi / omega


@pytest.mark.parametrize("drag", [False, True], ids=["no_drag", "drag"])
def test_swing_period_with_trim_forces_held(drag):
    """Free vehicles, ideal actuators holding the force-mode trim (force and the torque
    that balances the hook offset's roll moment), zeta(0) = 1 deg: the period is the
    point-mass model's 2 pi / sqrt(-A14,7) (g local) within 3 %.

    The residual: the cable's static stretch (point-mass model with L + T/K) and the hook
    5 cm below the CG, which lets the cable's swing moment pitch the vehicles (the torques
    are constant) and lengthens the period to about 5.784 s. The simulated
    period agrees with the swing eigenvalue of the plant's own Jacobian; with the hook
    moved to the CG the attitude decouples and the period is the stretched point-mass one.
    """
    options = dict(aerodynamic_drag=drag)
    zeta0 = math.radians(1.0)
    periods, pitch = {}, {}
    for label, hook_wl in (("offset", SYSTEM.cable.hook_wl_m), ("at_cg", HOOK_AT_CG_WL)):
        plant = _plant(hook_wl, **options)
        tr = trim(plant, R1, R2)
        x0 = initial_state(plant, tr, zeta_rad=zeta0)
        t, xs, y = _run(options, x0, tr.u, 60.0, hook_wl_m=hook_wl)
        periods[label] = _period_s(t, y["zeta"])
        periods[label + "_eig"] = _plant_swing_period_s(plant, tr)
        pitch[label] = np.max(np.abs(y["eta_1"][:, 1]))
        assert np.max(np.abs(y["zeta"][-500:])) > 0.5 * zeta0  # still swinging at 60 s
    tension = _outputs(plant, tr.x[None, :], tr.u)["tension_1"][0]
    g = wgs84_gravity_m_s2(LAT, H0 - tr.x[PAYLOAD_R][2])
    pm = linearize(PointMassParams(payload_mass_kg=M_L, g_m_s2=g), Formation()).swing_period_s
    pm_stretched = linearize(PointMassParams(payload_mass_kg=M_L, g_m_s2=g,
                                             cable_length_m=L + tension / K),
                             Formation()).swing_period_s  # fmt: skip
    p_off, p_cg = periods["offset"], periods["at_cg"]

    def rel(a, b):
        return (a - b) / b

    print(
        f"drag {drag}: hook 5 cm below CG: T = {p_off:.5f} s (plant eigenvalue "
        f"{periods['offset_eig']:.5f} s), point mass {pm:.5f} s (rel {rel(p_off, pm):.2e}), "
        f"stretched {pm_stretched:.5f} s (rel {rel(p_off, pm_stretched):.2e}); max pitch "
        f"{math.degrees(pitch['offset']):.2f} deg. Hook at CG: T = {p_cg:.5f} s (eigenvalue "
        f"{periods['at_cg_eig']:.5f} s, rel to stretched point mass "
        f"{rel(p_cg, pm_stretched):.2e}, max pitch {math.degrees(pitch['at_cg']):.1e} deg)"
    )
    # Measured (drag off; drag on differs by < 1e-5 s): T = 5.7848 s (eigenvalue 5.78462 s),
    # point mass 5.76320 s (+3.7e-3), stretched 5.76443 s (+3.5e-3), pitch up to 4 deg;
    # hook at CG 5.76455 s (eigenvalue 5.76443 s, +2e-5 from the stretched point mass).
    assert abs(rel(p_off, pm)) < 0.03
    assert abs(rel(p_off, 5.784)) < 1e-3  # the hook offset's effect
    assert abs(rel(p_off, periods["offset_eig"])) < 1e-4
    assert abs(rel(p_cg, pm_stretched)) < 1e-4
    assert abs(rel(periods["at_cg_eig"], pm_stretched)) < 1e-5
    assert pitch["offset"] > math.radians(1.0)
    assert pitch["at_cg"] < math.radians(0.1)


# --- 5. trim ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "case",
    [
        dict(),
        dict(yaw_rad=(0.4, -0.7)),
        dict(wind_ned_m_s=(3.0, -2.0, 0.5)),
        dict(r1=(2.0, 4.0, -21.0), r2=(-1.0, -5.0, -19.5), yaw_rad=(0.1, 0.2)),
        dict(r1=(0.0, 5.0, -20.0), r2=(0.0, -5.0, -17.0)),
        dict(attitude_rad=((0.05, -0.03, 0.0), (0.02, 0.04, 0.0))),
    ],
    ids=["paper", "yaw", "wind", "uneven", "uneven_3m", "tilted"],
)
def test_force_mode_trim_holds(case):
    """The force-mode trim is an equilibrium: every state derivative below 1e-6."""
    case = dict(case)
    plant = _plant()  # drag, damping and lag on
    tr = trim(plant, case.pop("r1", R1), case.pop("r2", R2), **case)
    x_dot = np.array(plant.derivative(tr.x, tr.u, tr.wind_ned_m_s, tr.p)).ravel()
    print(f"max |x_dot| = {np.max(np.abs(x_dot)):.1e}, u = {np.round(tr.u, 3).tolist()}")
    assert tr.max_acceleration < 1e-6
    assert np.max(np.abs(x_dot)) < 1e-6


def test_force_mode_trim_matches_design_figures():
    """Paper formation, 100 kg: tension 520.05 N at g0 (scaled by the local g), static
    stretch T/K, roll torque about 8.66 N m per vehicle (0.05 m x 173 N)."""
    plant = _plant()
    tr = trim(plant, R1, R2)
    y = _outputs(plant, tr.x[None, :], tr.u)
    g = wgs84_gravity_m_s2(LAT, H0 - tr.x[PAYLOAD_R][2])
    assert y["tension_1"][0] == pytest.approx(520.05 * g / 9.80665, rel=1e-4)
    assert y["stretch_1"][0] == pytest.approx(y["tension_1"][0] / K, rel=1e-9)
    assert abs(tr.u[3]) == pytest.approx(8.66, rel=2e-3)
    assert tr.u[9] == pytest.approx(-tr.u[3], rel=1e-9)
