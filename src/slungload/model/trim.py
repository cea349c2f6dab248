"""Trim: the equilibrium in which the plant starts at rest, and the paper's
non-equilibrium starts.

Given both vehicles' CG positions (NED, m), their yaw (rad) and the wind (NED, m/s),
:func:`trim` solves for each vehicle's roll and pitch, its collective thrust and three
body torques (the rotor speeds follow from the hover effectiveness matrix, Omega^2 =
E^+ [T; tau]), and the payload position (elastic cables at their static stretch), so that
every acceleration vanishes: 15 equations, 15 unknowns, solved by Newton's method on the
CasADi residual. The rotors then deliver exactly the thrust and torques trimmed, whatever
the airspeed (E is used only to spread them over the rotors). In the ``"forces"``
test mode the unknowns are the actuator force (NED) and torque (body) at the given
attitude (level unless stated).

:func:`initial_state` starts from a trim and overrides attitudes (Case 1's) and the swing
angle zeta, keeping the cable lengths of the trim.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.model.linear import equilibrium_force
from slungload.model.multirotor import effectiveness_matrix
from slungload.model.plant import Plant, plant_parameters
from slungload.model.rotation import euler_to_quat, quat_to_dcm
from slungload.model.rotor import hover_solution
from slungload.params import ParameterError, PointMassParams

__all__ = ["TrimError", "TrimResult", "trim", "initial_state", "hover_effectiveness",
           "wind_thrust_demand", "tilt_from_vertical_deg"]


class TrimError(RuntimeError):
    """No equilibrium found: the vehicles cannot hold the hover asked for (the message
    names the positions, the wind and the point-mass estimate of what it would take)."""


@dataclass(frozen=True)
class TrimResult:
    """An equilibrium of the plant.

    Attributes
    ----------
    x : state (plant.state_size), at rest
    u : the input that holds it (2 n rotor speeds, rad/s, or 12 force-mode entries)
    wind_ned_m_s : wind (3)
    p : plant parameters [m_l, L, K, C]
    eta_rad : (2, 3) ZYX attitudes of the vehicles
    max_acceleration : largest |acceleration| of the trimmed state (m/s^2 or rad/s^2)
    """

    x: np.ndarray
    u: np.ndarray
    wind_ned_m_s: np.ndarray
    p: np.ndarray
    eta_rad: np.ndarray
    max_acceleration: float


def hover_effectiveness(plant: Plant, rho_kg_m3: float) -> np.ndarray:
    """E (4 x n) with the hover thrust and torque coefficients of the plant's rotor at rho."""
    sol = hover_solution(200.0, rho_kg_m3, plant.system.propeller, plant.system.rotor)
    return effectiveness_matrix(plant.geometry, sol.thrust / 200.0**2, sol.torque / 200.0**2)


def _drag_n(area_m2: float, rho: float, air_ned_m_s) -> np.ndarray:
    """Quadratic drag of air moving at ``air_ned_m_s`` on ``area_m2`` (m^2), N, NED."""
    w = np.asarray(air_ned_m_s, float)
    return 0.5 * rho * area_m2 * float(np.linalg.norm(w)) * w


def wind_thrust_demand(system, u_bar_n, wind_ned_m_s, rho_kg_m3: float) -> np.ndarray:
    """The thrust vectors (2, 3), NED, N, that hold a hover whose still-air forces are
    ``u_bar_n`` (Eq. 22, 6 or (2, 3)) in the constant wind ``wind_ned_m_s``: each vehicle
    also balances its own drag (its drag areas) and half of the payload's."""
    w = np.asarray(wind_ned_m_s, float)
    veh, pay = system.vehicle, system.payload
    area_h = veh.drag_area_x_m2 if abs(w[0]) >= abs(w[1]) else veh.drag_area_y_m2
    vehicle = (_drag_n(area_h, rho_kg_m3, [w[0], w[1], 0.0])
               + _drag_n(veh.drag_area_z_m2, rho_kg_m3, [0.0, 0.0, w[2]]))  # fmt: skip
    payload = _drag_n(pay.reference_area_m2 * pay.drag_coefficient, rho_kg_m3, w)
    return np.asarray(u_bar_n, float).reshape(2, 3) - vehicle - payload / 2.0


def tilt_from_vertical_deg(f_ned) -> float:
    """Angle between the thrust vector ``f_ned`` (NED) and straight up, deg."""
    f = np.asarray(f_ned, float)
    return float(np.degrees(np.arccos(np.clip(-f[2] / np.linalg.norm(f), -1.0, 1.0))))


def _acceleration_rows(plant: Plant) -> np.ndarray:
    rows = []
    for i in (1, 2):
        sl = plant.vehicle_slices(i)
        rows += list(range(sl["v"].start, sl["v"].stop)) + list(
            range(sl["omega"].start, sl["omega"].stop))
    rows += list(range(plant.payload_v.start, plant.payload_v.stop))
    return np.array(rows)


def trim(
    plant: Plant,
    r1_ned_m,
    r2_ned_m,
    yaw_rad=(0.0, 0.0),
    wind_ned_m_s=(0.0, 0.0, 0.0),
    p: np.ndarray | None = None,
    attitude_rad=None,
) -> TrimResult:
    """Equilibrium of ``plant`` with the vehicles' CGs at r1, r2 (see the module docstring).

    ``attitude_rad`` ((2, 3) ZYX, force mode only) fixes the attitudes; default level.
    """
    sysp = plant.system
    p = plant_parameters(sysp) if p is None else np.asarray(p, dtype=float)
    r1, r2 = np.asarray(r1_ned_m, float), np.asarray(r2_ned_m, float)
    wind = np.asarray(wind_ned_m_s, float)
    yaw = np.asarray(yaw_rad, float)
    gamma = r1 - r2
    if np.hypot(gamma[0], gamma[1]) == 0 or not np.linalg.norm(gamma) < 2 * p[1]:
        raise ParameterError(
            f"r1 - r2 = {gamma.tolist()}: the vehicles must be apart horizontally and "
            f"closer than 2 L = {2 * p[1]:g} m"
        )
    forces = plant.options.actuators == "forces"
    m = sysp.vehicle.mass_kg

    # initial guess from the point-mass model: Eq. 22 for the horizontal part of gamma, and
    # the payload at zeta = 0 (Eqs. 5, 8) on cables at their static stretch, below the hooks
    pm = PointMassParams(vehicle_mass_kg=m, payload_mass_kg=p[0], cable_length_m=p[1],
                         g_m_s2=9.80665)  # fmt: skip
    gamma_h = np.array([gamma[0], gamma[1], 0.0])
    u_bar = equilibrium_force(pm, gamma_h)
    span = np.linalg.norm(gamma)
    tension0 = np.linalg.norm([u_bar[0], u_bar[1], p[0] * 9.80665 / 2])
    depth = np.sqrt((p[1] + tension0 / p[2]) ** 2 - span**2 / 4)
    beta = np.linalg.norm(gamma_h)
    z_h = np.array([-gamma[0] * gamma[2], -gamma[1] * gamma[2], beta**2]) / (beta * span)
    r_l0 = (r1 + r2) / 2 + depth * z_h + np.array([0.0, 0.0, plant.geometry.hook_b[2]])

    z = ca.SX.sym("z", 15)
    x = ca.SX.zeros(plant.state_size)
    u_parts = []
    eta = []
    guess = []
    e_mat = hover_effectiveness(plant, 1.2)
    e_pinv = np.linalg.pinv(e_mat)
    for i, r in ((1, r1), (2, r2)):
        sl = plant.vehicle_slices(i)
        zi = z[6 * (i - 1) : 6 * i]
        x[sl["r"]] = r
        if forces:
            eta_i = (np.zeros(3) if attitude_rad is None
                     else np.asarray(attitude_rad, float)[i - 1])  # fmt: skip
            eta_i = ca.DM(eta_i)
            eta_i[2] = yaw[i - 1]
            u_parts.append(zi)
            guess += list(u_bar[3 * (i - 1) : 3 * i]) + [0.0, 0.0, 0.0]
        else:
            eta_i = ca.vertcat(zi[0], zi[1], yaw[i - 1])
            omega2 = e_pinv @ zi[2:6]
            speeds = ca.sqrt(ca.fmax(omega2, 1.0))
            x[sl["rotor"]] = speeds
            u_parts.append(speeds)
            f_c = u_bar[3 * (i - 1) : 3 * i]  # thrust along -z_b balances it
            z_b = _unyaw(-f_c / np.linalg.norm(f_c), yaw[i - 1])
            phi0, theta0 = np.arcsin(-z_b[1]), np.arctan2(z_b[0], z_b[2])
            guess += [phi0, theta0, np.linalg.norm(f_c), 0.0, 0.0, 0.0]
        x[sl["q"]] = euler_to_quat(eta_i)
        eta.append(eta_i)
    x[plant.payload_r] = z[12:15]
    guess += list(r_l0)
    u = ca.vertcat(*u_parts)
    rows = _acceleration_rows(plant)
    x_dot = plant.derivative(x, u, wind, p)
    residual = x_dot[rows.tolist()]
    fn = ca.Function("trim_residual", [z], [residual])
    solver = ca.rootfinder("trim", "newton", fn, {"abstol": 1e-13, "max_iter": 100,
                                                  "error_on_fail": False,
                                                  "show_eval_warnings": False})  # fmt: skip
    z_sol = solver(ca.DM(guess))
    res = np.abs(np.array(fn(z_sol))).max()
    if not np.isfinite(res) or res > 1e-8:
        demand = wind_thrust_demand(sysp, u_bar, wind, 1.2)
        i = int(np.argmax(np.linalg.norm(demand, axis=1)))
        f_c = demand[i]
        tilt = tilt_from_vertical_deg(f_c)
        cable = np.degrees(np.arcsin(min(1.0, span / 2 / p[1])))
        in_wind = "in still air" if not np.any(wind) else (
            f"in the {np.linalg.norm(wind):.3g} m/s wind, its drag included")
        capacity = plant.n_rotors * hover_solution(sysp.rotor.max_speed_rad_s, 1.2,
                                                   sysp.propeller, sysp.rotor).thrust
        verdict = ("more than" if np.linalg.norm(f_c) > capacity else "less than")  # fmt: skip
        raise TrimError(
            f"no equilibrium found for r1 = {r1.tolist()} m, r2 = {r2.tolist()} m, wind = "
            f"{wind.tolist()} m/s, cable L = {p[1]:g} m (largest residual acceleration "
            f"{res:.3g}): the point-mass estimate {in_wind} asks vehicle {i + 1} for "
            f"{np.linalg.norm(f_c):.0f} N at {tilt:.1f} deg from vertical ({verdict} the "
            f"{capacity:.0f} N its rotors give in hover at full speed), the cables "
            f"{cable:.1f} deg from vertical, and the full model (rotor inflow, cable "
            "stretch, drag) has no equilibrium there; use a longer cable, a narrower "
            "formation or less wind"
        )
    state = ca.Function("trim_state", [z], [x, u, ca.horzcat(*eta).T])
    x_num, u_num, eta_num = (np.array(v) for v in state(z_sol))
    return TrimResult(x_num.ravel(), u_num.ravel(), wind, p, eta_num, float(res))


def _unyaw(v_ned, yaw_rad):
    """v in the NED frame turned by -yaw about the vertical."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([c * v_ned[0] + s * v_ned[1], -s * v_ned[0] + c * v_ned[1], v_ned[2]])


def _rotate(v, axis, angle):
    axis = axis / np.linalg.norm(axis)
    return (v * np.cos(angle) + np.cross(axis, v) * np.sin(angle)
            + axis * axis.dot(v) * (1 - np.cos(angle)))  # fmt: skip


def initial_state(plant: Plant, trimmed: TrimResult, zeta_rad: float | None = None,
                  eta_rad=None) -> np.ndarray:  # fmt: skip
    """A start state from ``trimmed``: optional attitudes ``eta_rad`` ((2, 3) ZYX, rad) and
    swing angle ``zeta_rad`` (paper's definition), cable lengths kept as trimmed. Rotor
    speeds stay at their trim values."""
    x = trimmed.x.copy()
    hooks_before = [_hook(plant, x, i) for i in (1, 2)]
    payload_r = plant.payload_r
    lengths = [np.linalg.norm(x[payload_r] - h) for h in hooks_before]
    if eta_rad is not None:
        eta = np.asarray(eta_rad, float)
        for i in (1, 2):
            x[plant.vehicle_slices(i)["q"]] = euler_to_quat(eta[i - 1])
    hooks = [_hook(plant, x, i) for i in (1, 2)]
    x[payload_r] = _place_payload(hooks, lengths, x[payload_r] - hooks_before[0] + hooks[0])
    if zeta_rad is not None:
        axis = hooks[0] - hooks[1]
        mid = (hooks[0] + hooks[1]) / 2
        rest = x[payload_r].copy()
        angle = 0.0
        zeta_fn = _zeta_function(plant)
        for _ in range(20):
            x[payload_r] = mid + _rotate(rest - mid, axis, angle)
            err = zeta_rad - float(zeta_fn(x))
            if abs(err) < 1e-13:
                break
            angle += err
    return x


def _hook(plant: Plant, x: np.ndarray, i: int) -> np.ndarray:
    sl = plant.vehicle_slices(i)
    return x[sl["r"]] + quat_to_dcm(x[sl["q"]]) @ plant.geometry.hook_b


def _place_payload(hooks, lengths, guess):
    """The point at distances ``lengths`` from the two hooks (a circle about the line
    through them) nearest ``guess``."""
    h1, h2 = hooks
    d = np.linalg.norm(h1 - h2)
    e = (h1 - h2) / d
    along = (d**2 + lengths[1] ** 2 - lengths[0] ** 2) / (2 * d)  # from h2 towards h1
    centre = h2 + e * along
    radius = np.sqrt(max(lengths[1] ** 2 - along**2, 0.0))
    radial = guess - centre
    radial -= e * e.dot(radial)
    return centre + radius * radial / np.linalg.norm(radial)


def _zeta_function(plant: Plant):
    sl = plant.output_slices["zeta"]
    n_u = plant.input_size

    def zeta(x):
        return np.array(plant.outputs(x, np.zeros(n_u), np.zeros(3),
                                      plant_parameters(plant.system))).ravel()[sl][0]
    return zeta

