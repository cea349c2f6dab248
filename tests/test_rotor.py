"""Blade-element rotor (slungload.model.rotor): closed-form hover, inflow convergence,
momentum theory, signs, symmetry, symbolic use, and the loaded-hover power calibration."""

from __future__ import annotations

import itertools
import math
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from slungload.model.rotor import (
    IN_PLANE_EPS_M_S,
    ROTOR_OUTPUTS,
    disk_area,
    hover_inflow_ratio,
    hover_solution,
    ideal_hover_power,
    omega_for_thrust,
    profile_drag_for_power,
    rotor_function,
    rotor_loads,
    solidity,
)
from slungload.params import PropellerParams, RotorParams

PROP = PropellerParams()
ROTOR = RotorParams()
RHO = 1.2226


def _eval(f: ca.Function, v, omega, rho=RHO) -> dict[str, np.ndarray]:
    out = f(v_hub_air_b=np.asarray(v, dtype=float), omega=omega, rho=rho)
    return {k: np.array(out[k]).squeeze() for k in ROTOR_OUTPUTS}


def _batch(f: ca.Function, v: np.ndarray, omega: np.ndarray, rho=RHO) -> dict[str, np.ndarray]:
    """Evaluate f on columns v (3 x n) and omega (n)."""
    fm = f.map(v.shape[1])
    out = fm(v, omega.reshape(1, -1), rho)
    return {k: np.array(o) for k, o in zip(ROTOR_OUTPUTS, out, strict=True)}


@pytest.fixture(scope="module")
def f_rotor() -> ca.Function:
    return rotor_function(PROP, ROTOR)


@pytest.mark.parametrize("chord", ["mean", "c75"])
@pytest.mark.parametrize("omega", [100.0, 207.0, 350.0])
@pytest.mark.parametrize("rho", [1.0, RHO])
def test_hover_matches_closed_form(chord, omega, rho):
    f = rotor_function(PROP, ROTOR, chord=chord)
    got = _eval(f, [0.0, 0.0, 0.0], omega, rho)
    ref = hover_solution(omega, rho, PROP, ROTOR, chord=chord)
    for key, want in [
        ("thrust", ref.thrust),
        ("torque", ref.torque),
        ("power", ref.power),
        ("c_t", ref.c_t),
        ("inflow_ratio", ref.inflow_ratio),
    ]:
        assert got[key] == pytest.approx(want, rel=1e-10, abs=0.0), key
    assert np.allclose(got["h_force_b"], 0.0, atol=1e-12)
    assert got["power"] == pytest.approx(got["torque"] * omega, rel=1e-14)
    # closed form: lambda = sqrt(C_T/2) and C_T = (sigma a/2)(theta_0/3 + theta_t/4 - lambda/2)
    k = solidity(PROP, chord) * PROP.lift_slope_per_rad / 2
    lam = ref.inflow_ratio
    assert lam == pytest.approx(math.sqrt(ref.c_t / 2), rel=1e-14)
    b = PROP.root_pitch_rad / 3 + PROP.twist_rad / 4
    assert ref.c_t == pytest.approx(k * (b - lam / 2), rel=1e-14)


def test_inflow_converges_over_envelope(f_rotor):
    omegas = np.linspace(100.0, 350.0, 11)
    climbs = np.linspace(-3.0, 3.0, 13)
    speeds = np.linspace(0.0, 15.0, 16)
    angles = np.deg2rad([0.0, 37.0, 90.0, 200.0])
    pts = np.array(list(itertools.product(omegas, climbs, speeds, angles)))
    om, climb, vh, ang = pts.T
    v = np.vstack([vh * np.cos(ang), vh * np.sin(ang), -climb])  # climb along -z_b
    out = _batch(f_rotor, v, om)
    res = np.abs(out["inflow_residual"]).ravel()
    assert np.all(np.isfinite(res))
    assert res.max() < 1e-12
    # independent check of the residual from the outputs
    mu, lam, lam_c, c_t = (
        out[k].ravel() for k in ("advance_ratio", "inflow_ratio", "climb_inflow_ratio", "c_t")
    )
    assert np.allclose(lam_c, climb / (om * PROP.radius_m), rtol=1e-14, atol=1e-16)
    assert np.max(np.abs(lam - lam_c - c_t / (2 * np.sqrt(mu**2 + lam**2)))) < 1e-12
    assert np.all(out["thrust"] > 0)


def test_descent_beyond_envelope_is_finite_and_converges_with_more_iterations():
    f12 = rotor_function(PROP, ROTOR, iterations=12)
    pts = np.array(list(itertools.product(
        np.linspace(50.0, 400.0, 8), np.linspace(-10.0, 20.0, 31), np.linspace(0.0, 30.0, 11)
    )))  # fmt: skip
    om, vz, vh = pts.T
    v = np.vstack([vh, np.zeros_like(vh), vz])
    out = _batch(f12, v, om)
    assert np.abs(out["inflow_residual"]).max() < 1e-10
    # the outputs obey momentum and blade-element theory where the inflow has converged:
    # the inflow equation from the outputs themselves, T = rho A (Omega R)^2 C_T, P = Q Omega
    mu, lam, lam_c, c_t = (out[k].ravel() for k in
                           ("advance_ratio", "inflow_ratio", "climb_inflow_ratio", "c_t"))
    tip = om * PROP.radius_m
    np.testing.assert_allclose(mu, np.sqrt(vh**2 + IN_PLANE_EPS_M_S**2) / tip, rtol=1e-12)
    np.testing.assert_allclose(lam_c, -vz / tip, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(lam - lam_c - c_t / (2 * np.sqrt(mu**2 + lam**2)))) < 1e-10
    np.testing.assert_allclose(out["thrust"].ravel(), RHO * disk_area(PROP) * tip**2 * c_t,
                               rtol=1e-12)
    np.testing.assert_allclose(out["power"].ravel(), out["torque"].ravel() * om, rtol=1e-12)
    # ... and the default iteration count, where it converges too, gives the same inflow
    out8 = _batch(rotor_function(PROP, ROTOR), v, om)
    ok = np.abs(out8["inflow_residual"].ravel()) < 1e-12
    assert ok.mean() > 0.5
    np.testing.assert_allclose(out8["inflow_ratio"].ravel()[ok], lam[ok], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("omega", [100.0, 207.0, 350.0])
def test_ideal_power_is_momentum_theory(omega):
    ideal = RotorParams(profile_drag_coefficient=0.0, induced_power_factor=1.0)
    got = _eval(rotor_function(PROP, ideal), [0.0, 0.0, 0.0], omega)
    want = got["thrust"] ** 1.5 / math.sqrt(2 * RHO * disk_area(PROP))
    assert got["power"] == pytest.approx(want, rel=1e-10)
    assert ideal_hover_power(got["thrust"], RHO, PROP) == pytest.approx(want, rel=1e-14)
    ref = hover_solution(omega, RHO, PROP, ideal)
    assert ref.power == pytest.approx(ideal_hover_power(ref.thrust, RHO, PROP), rel=1e-12)


@pytest.mark.parametrize("in_plane", [0.0, 8.0, 15.0])
@pytest.mark.parametrize("omega", [100.0, 207.0, 350.0])
def test_thrust_decreases_with_climb_speed(f_rotor, in_plane, omega):
    climbs = np.linspace(-3.0, 3.0, 25)
    v = np.vstack([np.full_like(climbs, in_plane), np.zeros_like(climbs), -climbs])
    thrust = _batch(f_rotor, v, np.full_like(climbs, omega))["thrust"].ravel()
    assert np.all(np.diff(thrust) < 0)


def test_h_force_opposes_in_plane_airspeed(f_rotor):
    rng = np.random.default_rng(7)
    for _ in range(30):
        speed = rng.uniform(0.5, 15.0)
        ang = rng.uniform(0, 2 * np.pi)
        v = np.array([speed * np.cos(ang), speed * np.sin(ang), rng.uniform(-3, 3)])
        om = rng.uniform(100, 350)
        out = _eval(f_rotor, v, om)
        h = out["h_force_b"]
        vxy = np.array([v[0], v[1], 0.0])
        assert h[2] == 0.0
        assert h @ vxy < 0
        assert np.linalg.norm(np.cross(h, vxy)) < 1e-12 * np.linalg.norm(h) * speed
        assert np.allclose(out["force_b"], h + np.array([0, 0, -out["thrust"]]), atol=1e-12)
        # C_H from its formula, with mu the advance ratio
        sig, a = solidity(PROP), PROP.lift_slope_per_rad
        mu, lam = out["advance_ratio"], out["inflow_ratio"]
        th0, tht = PROP.root_pitch_rad, PROP.twist_rad
        c_h = sig * ROTOR.profile_drag_coefficient * mu / 4 + sig * a * lam * mu / 4 * (
            th0 + tht / 2
        )
        assert mu == pytest.approx(speed / (om * PROP.radius_m), rel=1e-12)
        want = RHO * disk_area(PROP) * (om * PROP.radius_m) ** 2 * c_h
        assert np.linalg.norm(h) == pytest.approx(want, rel=1e-9)


def test_loads_independent_of_in_plane_direction(f_rotor):
    angles = np.linspace(0, 2 * np.pi, 13)
    for speed, vz, omega in [(5.0, 0.0, 207.0), (15.0, -2.0, 120.0), (10.0, 3.0, 330.0)]:
        v = np.vstack([speed * np.cos(angles), speed * np.sin(angles), np.full_like(angles, vz)])
        out = _batch(f_rotor, v, np.full_like(angles, omega))
        for key in ("thrust", "torque", "power", "inflow_ratio"):
            vals = out[key].ravel()
            assert np.ptp(vals) <= 1e-12 * np.abs(vals).max(), key
        hnorm = np.linalg.norm(out["h_force_b"], axis=0)
        assert np.ptp(hnorm) <= 1e-12 * hnorm.max()


def test_torque_is_energy_form_and_matches_design_in_axial_flight(f_rotor):
    sig, a = solidity(PROP), PROP.lift_slope_per_rad
    th0, tht = PROP.root_pitch_rad, PROP.twist_rad
    cd0, kappa = ROTOR.profile_drag_coefficient, ROTOR.induced_power_factor
    omega = 207.0
    dyn_r = RHO * disk_area(PROP) * (omega * PROP.radius_m) ** 2 * PROP.radius_m
    unit = RotorParams(induced_power_factor=1.0)
    f1 = rotor_function(PROP, unit)
    for v in ([0, 0, 0], [0, 0, -2.5], [0, 0, 2.0], [12.0, -4.0, 1.0]):
        out = _eval(f_rotor, v, omega)
        mu, lam, lam_c, c_t = (
            float(out[k]) for k in ("advance_ratio", "inflow_ratio", "climb_inflow_ratio", "c_t")
        )
        c_q = c_t * (lam_c + kappa * (lam - lam_c)) + sig * cd0 / 8 * (1 + mu**2)
        assert out["torque"] == pytest.approx(dyn_r * c_q, rel=1e-12)
        # the blade-element C_Q; with kappa = 1 the two differ by mu C_H,i exactly
        c_q_design = sig * a * lam / 2 * (th0 / 3 + tht / 4 - lam / 2) + sig * cd0 / 8 * (1 + mu**2)
        c_h_i = sig * a * lam * mu / 4 * (th0 + tht / 2)
        out1 = _eval(f1, v, omega)
        assert float(out1["inflow_ratio"]) == lam  # the inflow does not depend on kappa
        assert out1["torque"] == pytest.approx(dyn_r * (c_q_design + mu * c_h_i), rel=1e-12)
        if v[0] == 0 and v[1] == 0:
            assert out1["torque"] == pytest.approx(dyn_r * c_q_design, rel=1e-12)


def test_symbolic_jacobian_and_codegen(tmp_path):
    v = ca.SX.sym("v", 3)
    omega = ca.SX.sym("omega")
    loads = rotor_loads(v, omega, RHO, PROP, ROTOR)
    x = ca.vertcat(v, omega)
    jac = ca.Function(
        "jac_tq", [v, omega], [ca.jacobian(ca.vertcat(loads.thrust, loads.torque), x)]
    )
    for om in (100.0, 207.0, 350.0):
        j = np.array(jac([0.0, 0.0, 0.0], om))
        t = hover_solution(om, RHO, PROP, ROTOR)
        # hover: C_T independent of Omega, so dT/dOmega = 2 T / Omega; symmetric in v_x, v_y
        assert j[0, 3] == pytest.approx(2 * t.thrust / om, rel=1e-9)
        assert j[1, 3] == pytest.approx(2 * t.torque / om, rel=1e-9)
        assert abs(j[0, 0]) < 1e-9 and abs(j[0, 1]) < 1e-9
        assert j[0, 2] > 0  # descending (v_z > 0) raises thrust
        # against central differences of the numeric function
        f = ca.Function("t", [v, omega], [loads.thrust])
        h = 1e-4
        fd = (float(f([0, 0, h], om)) - float(f([0, 0, -h], om))) / (2 * h)
        assert j[0, 2] == pytest.approx(fd, rel=1e-6)
    # MX symbols and plain numbers work too
    vm = ca.MX.sym("v", 3)
    fm = ca.Function("fm", [vm], [rotor_loads(vm, 207.0, RHO, PROP, ROTOR).thrust])
    num = rotor_loads(np.array([3.0, 1.0, -1.0]), 207.0, RHO, PROP, ROTOR)
    assert float(fm([3.0, 1.0, -1.0])) == pytest.approx(float(num.thrust), rel=1e-14)
    # C code of the whole rotor; compiled and loaded back if a C compiler is present
    f_rotor = rotor_function(PROP, ROTOR)
    gen = ca.CodeGenerator("rotor_gen.c")
    gen.add(f_rotor)
    gen.generate(str(tmp_path) + "/")
    source = tmp_path / "rotor_gen.c"
    assert "rotor" in source.read_text()
    gcc = shutil.which("gcc")
    if gcc is not None:
        lib = tmp_path / "rotor_gen.so"
        subprocess.run([gcc, "-O1", "-shared", "-fPIC", str(source), "-o", str(lib)], check=True)
        compiled = ca.external("rotor", str(lib))
        for v_test, om in (([0.0, 0.0, 0.0], 207.0), ([9.0, -3.0, 1.5], 150.0)):
            want = _eval(f_rotor, v_test, om)
            got = _eval(compiled, v_test, om)
            for key in ROTOR_OUTPUTS:
                assert np.allclose(got[key], want[key], rtol=1e-13, atol=1e-15), key


def test_omega_for_thrust_inverts_hover():
    for thrust in (20.0, 148.8, 400.0):
        for chord in ("mean", "c75"):
            om = omega_for_thrust(thrust, RHO, PROP, chord=chord)
            assert hover_solution(om, RHO, PROP, ROTOR, chord=chord).thrust == pytest.approx(
                thrust, rel=1e-13
            )
    arr = omega_for_thrust(np.array([50.0, 100.0]), RHO, PROP)
    assert arr.shape == (2,)
    with pytest.raises(ValueError):
        omega_for_thrust(-1.0, RHO, PROP)


def test_loaded_hover_power_calibration():
    """Table 1 propeller, rho = 1.2226 kg/m^3, 1190.3 N over 8 rotors (the loaded hover)."""
    total_thrust, n_rotors, target = 1190.3, 8, 14.0e3
    # statics of the loaded hover: 70 kg vehicle, cable 520.05 N slanted by a 5 m offset
    g, length, stiff, tension = 9.80665, 15.0, 90950.0, 520.0514
    stretched = length + tension / stiff
    s = 5.0 / stretched
    statics = math.hypot(70 * g + tension * math.sqrt(1 - s * s), tension * s)
    assert statics == pytest.approx(total_thrust, rel=2e-3)
    t = total_thrust / n_rotors
    assert t == pytest.approx(148.8, abs=0.05)
    om = omega_for_thrust(t, RHO, PROP)
    ideal = ideal_hover_power(t, RHO, PROP)
    model = hover_solution(om, RHO, PROP, ROTOR)  # the defaults: kappa 1.15, C_d0 0.01671
    f = rotor_function(PROP, ROTOR)
    assert float(_eval(f, [0, 0, 0], om)["power"]) == pytest.approx(model.power, rel=1e-10)
    cd0 = profile_drag_for_power(target / n_rotors, t, RHO, PROP, ROTOR)
    cal = RotorParams(profile_drag_coefficient=cd0)
    cal_power = hover_solution(om, RHO, PROP, cal).power
    assert n_rotors * cal_power == pytest.approx(target, rel=1e-12)
    assert n_rotors * ideal == pytest.approx(10.5e3, rel=0.01)  # ideal induced power: about 10.5 kW
    assert n_rotors * model.power == pytest.approx(target, rel=0.05)  # within +/- 5 %
    # the default C_d0 was calibrated on the plant's trim (tests/test_plant.py); this
    # statics-only estimate agrees with it to 1 %
    assert ROTOR.profile_drag_coefficient == pytest.approx(cd0, rel=0.01)
    c_t, lam = hover_inflow_ratio(PROP)
    om75 = omega_for_thrust(t, RHO, PROP, chord="c75")
    cd0_75 = profile_drag_for_power(target / n_rotors, t, RHO, PROP, ROTOR, chord="c75")
    # the derivation's figures, shown with `pytest -rP` (captured otherwise, like any output)
    print(
        f"\n[rotor] sigma {solidity(PROP):.5f}, hover C_T {c_t:.6f}, lambda_h {lam:.6f}, "
        f"C_T/sigma {c_t / solidity(PROP):.4f}\n"
        f"[rotor] loaded-hover thrust from statics {statics:.2f} N; target "
        f"{total_thrust} N -> {t:.4f} N per rotor\n"
        f"[rotor] Omega {om:.3f} rad/s ({om * 30 / math.pi:.1f} rpm), "
        f"tip speed {om * PROP.radius_m:.2f} m/s, v_h {lam * om * PROP.radius_m:.3f} m/s\n"
        f"[rotor] ideal induced power {ideal:.1f} W/rotor, {n_rotors * ideal / 1e3:.3f} kW\n"
        f"[rotor] defaults (kappa {ROTOR.induced_power_factor}, C_d0 "
        f"{ROTOR.profile_drag_coefficient}): {model.power:.1f} W/rotor "
        f"(induced {model.induced_power:.1f}, profile {model.profile_power:.1f}), "
        f"{n_rotors * model.power / 1e3:.3f} kW "
        f"({100 * (n_rotors * model.power / target - 1):+.2f} % of 14.0 kW)\n"
        f"[rotor] C_d0 for 14.0 kW at kappa 1.15: {cd0:.5f}\n"
        f"[rotor] (chord c75: Omega {om75:.3f} rad/s, C_d0 for 14.0 kW {cd0_75:.5f})"
    )
