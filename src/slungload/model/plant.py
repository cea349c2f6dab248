"""The coupled plant: two multirotors, their motors, two elastic cables and the payload.

Written once in CasADi SX: :func:`build_plant` returns the state derivative, one RK4 step,
the 100 Hz tick (``substeps`` RK4 steps at ``rate_hz``, inputs held) and the outputs a user
plots. :class:`slungload.model.simulator.PlantSimulator` compiles the tick and steps it.

With n rotors per vehicle (``Plant.n_rotors``, from the system's rotor layout; 8 for the
paper's octarotor), state x (2 (13 + n) + 6: 48 for the octarotor), per vehicle i = 1, 2
(13 + n each), then the payload (6):
  r_i (NED m, CG), v_i (NED m/s), q_i (body-to-NED unit quaternion, scalar first),
  omega_i (body FRD rad/s), Omega_i (n rotor speeds, rad/s); r_l (NED m), v_l (NED m/s).
Input u: ``actuators="rotors"``: 2 n motor speed commands (rad/s, vehicle 1 then 2);
``actuators="forces"`` (test mode, rotors replaced by ideal actuators): per vehicle a force
at the CG (NED N) and a torque (body N m), [F1, tau1, F2, tau2] (12).
Wind w (NED m/s, velocity of the air). Parameters p = [m_l, L, K, C] (kg, m, N/m, N s/m),
so that campaigns over payload mass and cable need no recompilation; everything else
comes from the :class:`~slungload.params.SystemParams` the plant is built with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from slungload.model.cable import cable_state, sphere_drag_n
from slungload.model.environment import (
    geopotential_altitude_m,
    isa_density_kg_m3,
    wgs84_gravity_m_s2,
)
from slungload.model.multirotor import MultirotorGeometry, multirotor_geometry, rotor_frame
from slungload.model.rotation import quat_derivative, quat_to_dcm, quat_to_euler
from slungload.model.rotor import rotor_loads
from slungload.params import Record, SystemParams

__all__ = [
    "PlantOptions",
    "Plant",
    "build_plant",
    "state_size",
    "vehicle_state_size",
    "PARAM_NAMES",
    "vehicle_slices",
    "payload_slices",
    "plant_parameters",
    "swing_angle",
    "MONITOR_NAMES",
]

PARAM_NAMES = ("payload_mass_kg", "cable_length_m", "cable_stiffness_n_m", "cable_damping_n_s_m")
MONITOR_NAMES = ("zeta", "stretch_1", "stretch_2", "cos_tilt_1", "cos_tilt_2", "state_sum")


class PlantOptions(Record):
    """How the plant is built. The switches exist for tests and studies of single effects.

    ``actuators``: ``"rotors"`` (blade-element rotors and motors) or ``"forces"`` (ideal
    force and torque actuators). ``pinned_vehicles``: the vehicles keep their velocity
    and body rates (a prescribed uniform motion) whatever acts on them. ``aerodynamic_drag``:
    frame and payload drag. ``cable_damping``, ``motor_lag``: Eq. 42's C term and the motor
    lag. ``gravity``: ``"wgs84"`` at each body's altitude, ``"constant"`` (the site's
    ground value) or ``"system"`` (uniform ``SystemParams.g_m_s2``, for similarity studies
    and other planets). ``rate_hz`` and ``substeps``: RK4 rate and steps per tick.
    """

    actuators: Literal["rotors", "forces"] = "rotors"
    pinned_vehicles: bool = False
    aerodynamic_drag: bool = True
    cable_damping: bool = True
    motor_lag: bool = True
    gravity: Literal["wgs84", "constant", "system"] = "wgs84"
    rate_hz: float = 500.0
    substeps: int = 5


def vehicle_state_size(n_rotors: int) -> int:
    """States of one vehicle with ``n_rotors`` rotors: r, v, q, omega and the rotor speeds."""
    return 3 + 3 + 4 + 3 + n_rotors


def state_size(n_rotors: int) -> int:
    """Plant states with ``n_rotors`` rotors per vehicle (48 for two octarotors)."""
    return 2 * vehicle_state_size(n_rotors) + 6


def vehicle_slices(i: int, n_rotors: int) -> dict[str, slice]:
    """Slices of vehicle i's (1 or 2) position, velocity, quaternion, rates and rotor speeds
    in the state of a plant with ``n_rotors`` rotors per vehicle."""
    o = (i - 1) * vehicle_state_size(n_rotors)
    return {
        "r": slice(o, o + 3),
        "v": slice(o + 3, o + 6),
        "q": slice(o + 6, o + 10),
        "omega": slice(o + 10, o + 13),
        "rotor": slice(o + 13, o + 13 + n_rotors),
    }


def payload_slices(n_rotors: int) -> tuple[slice, slice]:
    """(r_l, v_l) slices of the payload's position and velocity in the state."""
    o = 2 * vehicle_state_size(n_rotors)
    return slice(o, o + 3), slice(o + 3, o + 6)


def plant_parameters(system: SystemParams) -> np.ndarray:
    """p = [m_l, L, K, C] from a SystemParams."""
    return np.array([system.payload.mass_kg, system.cable.length_m, system.cable.stiffness_n_m,
                     system.cable.damping_n_s_m])  # fmt: skip


def swing_angle(r1, r2, r_l):
    """zeta by the paper's definition (Eqs. 3-8): the payload's angle about y_H from the
    vertical plane through the vehicles' CGs, rad (CasADi)."""
    d = r1 - r2
    beta = ca.sqrt(d[0] ** 2 + d[1] ** 2)
    gamma = ca.sqrt(ca.dot(d, d))
    x_h = ca.vertcat(d[1], -d[0], 0) / beta
    y_h = d / gamma
    z_h = ca.cross(x_h, y_h)
    l_vec = r_l - (r1 + r2) / 2
    return ca.atan2(ca.dot(x_h, l_vec), ca.dot(z_h, l_vec))


@dataclass(frozen=True)
class Plant:
    """CasADi functions of the plant and what it was built from.

    Attributes
    ----------
    derivative : Function (x, u, w, p) -> x_dot
    rk4_step : Function (x, u, w, p, lam) -> (x_next, energy (2), lam_next)
    tick : Function (x, u, w, p, lam) -> (x after ``substeps`` steps, shaft energy of each
        agent over the tick, J (2), rotor inflow ratios at the end (2 n), monitor: the
        quantities of MONITOR_NAMES)
    outputs : Function (x, u, w, p) -> y, the named outputs of ``output_slices``
    inflow : Function (x, u, w, p) -> the 2 n rotor inflow ratios solved cold
    output_slices : name -> slice into y

    ``derivative``, ``outputs`` and ``inflow`` solve each rotor's inflow cold
    (``rotor.inflow_iterations`` safeguarded Newton steps). The integrator warm-starts it:
    each RK4 stage starts from the previous stage's inflow (the first from the previous
    tick's) and takes ``rotor.warm_inflow_iterations`` Newton steps, the same solution to
    round-off at a fraction of the cost.
    """

    system: SystemParams
    options: PlantOptions
    geometry: MultirotorGeometry
    derivative: ca.Function
    rk4_step: ca.Function
    tick: ca.Function
    outputs: ca.Function
    inflow: ca.Function
    output_slices: dict[str, slice]

    @property
    def n_rotors(self) -> int:
        """Rotors per vehicle."""
        return self.geometry.n_rotors

    @property
    def state_size(self) -> int:
        return state_size(self.n_rotors)

    def vehicle_slices(self, i: int) -> dict[str, slice]:
        """:func:`vehicle_slices` of this plant."""
        return vehicle_slices(i, self.n_rotors)

    @property
    def payload_r(self) -> slice:
        return payload_slices(self.n_rotors)[0]

    @property
    def payload_v(self) -> slice:
        return payload_slices(self.n_rotors)[1]

    @property
    def input_size(self) -> int:
        return 2 * self.n_rotors if self.options.actuators == "rotors" else 12

    @property
    def dt_s(self) -> float:
        return self.options.substeps / self.options.rate_hz

    def output_dict(self, y: np.ndarray) -> dict[str, np.ndarray]:
        """Split an output vector (or an (n, ny) array of them) into named arrays."""
        y = np.asarray(y)
        return {k: y[..., s] for k, s in self.output_slices.items()}


def _vehicle_terms(i, x, u, w, p, lam_guess, system, options, geometry, g_fn, rho_fn):
    """Forces, torques and outputs of vehicle i (CasADi SX). ``lam_guess`` (2 n) warm-starts
    the rotor inflow; None solves it cold."""
    n_rot = geometry.n_rotors
    sl = vehicle_slices(i, n_rot)
    payload_r, payload_v = payload_slices(n_rot)
    r, v, q, omega, rotor_speed = (x[sl[k]] for k in ("r", "v", "q", "omega", "rotor"))
    rot = quat_to_dcm(q)  # body -> NED
    altitude = system.environment.ground_altitude_m - r[2]
    rho = rho_fn(altitude)
    v_air_b = rot.T @ (v - w)
    force_b = ca.SX.zeros(3)
    torque_b = ca.SX.zeros(3)
    out = {}
    if options.actuators == "rotors":
        first = (i - 1) * n_rot
        cmd = u[first : first + n_rot]
        speed = rotor_speed if options.motor_lag else cmd
        thrusts, torques, powers, inflows = [], [], [], []
        h_total = ca.SX.zeros(3)
        for j in range(n_rot):
            p_j = ca.DM(geometry.rotor_positions_b[j])
            guess = None if lam_guess is None else lam_guess[first + j]
            v_hub_b = v_air_b + ca.cross(omega, p_j)
            if geometry.canted[j]:  # loads in the rotor's hub frame, turned into the body's
                r_j = ca.DM(rotor_frame(geometry.rotor_axes_b[j]))
                loads = rotor_loads(r_j.T @ v_hub_b, speed[j], rho, system.propeller,
                                    system.rotor, inflow_guess=guess)  # fmt: skip
                f_j = r_j @ loads.force_b
                h_total += r_j @ loads.h_force_b
                reaction = -geometry.spin[j] * loads.torque * ca.DM(geometry.rotor_axes_b[j])
                torque_b += ca.cross(p_j, f_j) + reaction
                force_b += f_j
            else:
                loads = rotor_loads(v_hub_b, speed[j], rho, system.propeller, system.rotor,
                                    inflow_guess=guess)  # fmt: skip
                f_j = loads.force_b
                force_b += f_j
                h_total += loads.h_force_b
                torque_b += ca.cross(p_j, f_j) + ca.vertcat(0, 0,
                                                            geometry.spin[j] * loads.torque)
            thrusts.append(loads.thrust)
            torques.append(loads.torque)
            powers.append(loads.power)
            inflows.append(loads.inflow_ratio)
        tau_m = system.rotor.motor_time_constant_s
        rotor_dot = (cmd - rotor_speed) / tau_m if options.motor_lag and tau_m > 0 else (
            ca.SX.zeros(n_rot))
        out.update(rotor_speed=speed, thrust=ca.vertcat(*thrusts), torque=ca.vertcat(*torques),
                   shaft_power=ca.vertcat(*powers), rotor_h_force_b=h_total,
                   inflow=ca.vertcat(*inflows))  # fmt: skip
        agent_power = ca.sum1(ca.vertcat(*powers))
        force_ned_act = ca.SX.zeros(3)
    else:
        o = 6 * (i - 1)
        force_ned_act = u[o : o + 3]
        torque_b += u[o + 3 : o + 6]
        rotor_dot = ca.SX.zeros(n_rot)
        zeros = ca.SX.zeros(n_rot)
        out.update(rotor_speed=rotor_speed, thrust=zeros, torque=zeros, shaft_power=zeros,
                   rotor_h_force_b=ca.SX.zeros(3), inflow=zeros)  # fmt: skip
        agent_power = ca.SX(0)
    if options.aerodynamic_drag:
        veh = system.vehicle
        p_cp = ca.DM(geometry.centre_of_pressure_b)
        v_cp = v_air_b + ca.cross(omega, p_cp)
        speed_cp = ca.sqrt(ca.dot(v_cp, v_cp) + 1e-6)
        areas = ca.DM([veh.drag_area_x_m2, veh.drag_area_y_m2, veh.drag_area_z_m2])
        drag_b = -0.5 * rho * speed_cp * areas * v_cp
        force_b += drag_b
        torque_b += ca.cross(p_cp, drag_b)
    else:
        drag_b = ca.SX.zeros(3)
    out["frame_drag_b"] = drag_b
    # cable at the hook
    p_h = ca.DM(geometry.hook_b)
    r_hook = r + rot @ p_h
    v_hook = v + rot @ ca.cross(omega, p_h)
    damping = p[3] if options.cable_damping else 0
    cab = cable_state(r_hook, v_hook, x[payload_r], x[payload_v], p[1], p[2], damping)
    f_cable = cab.tension_n * cab.direction_ned
    torque_b += ca.cross(p_h, rot.T @ f_cable)
    mass = system.vehicle.mass_kg
    gravity = g_fn(altitude)
    force_ned = rot @ force_b + force_ned_act + f_cable + ca.vertcat(0, 0, mass * gravity)
    inertia = ca.DM(system.vehicle.inertia_body_kg_m2())
    if options.pinned_vehicles:
        v_dot, omega_dot = ca.SX.zeros(3), ca.SX.zeros(3)
    else:
        v_dot = force_ned / mass
        omega_dot = ca.solve(inertia, torque_b - ca.cross(omega, inertia @ omega))
    q_dot = quat_derivative(q, omega)
    x_dot = ca.vertcat(v, v_dot, q_dot, omega_dot, rotor_dot)
    p_c = ca.DM(geometry.computer_b)
    specific_force_b = (rot.T @ (v_dot - ca.vertcat(0, 0, gravity)) + ca.cross(omega_dot, p_c)
                        + ca.cross(omega, ca.cross(omega, p_c)))  # fmt: skip
    out.update(eta=quat_to_euler(q), omega_b=omega, tension=cab.tension_n,
               stretch=cab.stretch_m, stretch_rate=cab.stretch_rate_m_s, agent_power=agent_power,
               specific_force_computer_b=specific_force_b, accel_ned=v_dot,
               gravity=gravity, air_density=rho)  # fmt: skip
    return x_dot, cab, out


def build_plant(system: SystemParams | None = None, options: PlantOptions | None = None) -> Plant:
    """Derive the plant's CasADi functions for ``system`` (default: the paper's Table 1)."""
    system = system or SystemParams()
    options = options or PlantOptions()
    geometry = multirotor_geometry(system.vehicle, system.rotor, system.propeller, system.cable)
    n_rot = geometry.n_rotors
    payload_r, payload_v = payload_slices(n_rot)
    env = system.environment
    lat = math.radians(env.latitude_deg)
    if options.gravity == "wgs84":
        def g_fn(alt):
            return wgs84_gravity_m_s2(lat, alt)
    else:
        g_const = ca.SX(system.g_m_s2 if options.gravity == "system"
                        else wgs84_gravity_m_s2(lat, env.ground_altitude_m))  # fmt: skip

        def g_fn(alt):
            return g_const

    def rho_fn(alt):
        return isa_density_kg_m3(geopotential_altitude_m(alt))

    x = ca.SX.sym("x", state_size(n_rot))
    n_u = 2 * n_rot if options.actuators == "rotors" else 12
    u = ca.SX.sym("u", n_u)
    w = ca.SX.sym("w", 3)
    p = ca.SX.sym("p", len(PARAM_NAMES))
    lam = ca.SX.sym("lam", 2 * n_rot)
    args, names = [x, u, w, p], ["x", "u", "w", "p"]

    def assemble(lam_guess):
        dots, cables, outs = [], [], []
        for i in (1, 2):
            x_dot_i, cab, out = _vehicle_terms(i, x, u, w, p, lam_guess, system, options,
                                               geometry, g_fn, rho_fn)  # fmt: skip
            dots.append(x_dot_i)
            cables.append(cab)
            outs.append(out)
        r_l, v_l = x[payload_r], x[payload_v]
        m_l = p[0]
        alt_l = env.ground_altitude_m - r_l[2]
        f_payload = ca.vertcat(0, 0, m_l * g_fn(alt_l))
        for cab in cables:
            f_payload -= cab.tension_n * cab.direction_ned
        if options.aerodynamic_drag:
            cda = system.payload.drag_coefficient * system.payload.reference_area_m2
            drag_l = sphere_drag_n(v_l - w, rho_fn(alt_l), cda)
            f_payload += drag_l
        else:
            drag_l = ca.SX.zeros(3)
        a_l = f_payload / m_l
        return ca.vertcat(dots[0], dots[1], v_l, a_l), outs, a_l, drag_l

    x_dot, outs, a_l, drag_l = assemble(None)
    r1, r2 = x[vehicle_slices(1, n_rot)["r"]], x[vehicle_slices(2, n_rot)["r"]]
    r_l, v_l = x[payload_r], x[payload_v]
    zeta = swing_angle(r1, r2, r_l)
    zeta_dot = ca.jtimes(zeta, x, x_dot)

    named = []
    for i, out in zip((1, 2), outs, strict=True):
        for key in ("eta", "omega_b", "rotor_speed", "thrust", "torque", "shaft_power",
                    "agent_power", "tension", "stretch", "stretch_rate", "frame_drag_b",
                    "rotor_h_force_b", "specific_force_computer_b", "accel_ned", "gravity",
                    "air_density", "inflow"):  # fmt: skip
            named.append((f"{key}_{i}", out[key]))
    named += [("r_1", r1), ("r_2", r2), ("v_1", x[vehicle_slices(1, n_rot)["v"]]),
              ("v_2", x[vehicle_slices(2, n_rot)["v"]]), ("r_l", r_l), ("v_l", v_l), ("a_l", a_l),
              ("payload_drag", drag_l), ("zeta", zeta), ("zeta_dot", zeta_dot)]  # fmt: skip
    slices, start = {}, 0
    for name, expr in named:
        slices[name] = slice(start, start + expr.numel())
        start += expr.numel()
    y = ca.vertcat(*[ca.vec(e) for _, e in named])

    derivative = ca.Function("plant_derivative", args, [x_dot], names, ["x_dot"])
    outputs = ca.Function("plant_outputs", args, [y], names, ["y"])
    inflow_all = ca.vertcat(outs[0]["inflow"], outs[1]["inflow"])
    inflow = ca.Function("plant_inflow", args, [inflow_all], names, ["lam"])

    x_dot_w, outs_w, _, _ = assemble(lam)
    warm = ca.Function("plant_warm", [*args, lam], [
        x_dot_w, ca.vertcat(outs_w[0]["agent_power"], outs_w[1]["agent_power"]),
        ca.vertcat(outs_w[0]["inflow"], outs_w[1]["inflow"])])  # fmt: skip

    h = 1.0 / options.rate_hz
    k1, e1, l1 = warm(x, u, w, p, lam)
    k2, e2, l2 = warm(x + h / 2 * k1, u, w, p, l1)
    k3, e3, l3 = warm(x + h / 2 * k2, u, w, p, l2)
    k4, e4, l4 = warm(x + h * k3, u, w, p, l3)
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    energy = h / 6 * (e1 + 2 * e2 + 2 * e3 + e4)
    rk4_step = ca.Function("plant_rk4", [*args, lam], [x_next, energy, l4],
                           [*names, "lam"], ["x_next", "energy", "lam_next"])  # fmt: skip

    monitor = ca.Function("plant_monitor", [x, p], [_monitor_expr(x, p, geometry)])
    xm, um, wm, pm, lm = (ca.MX.sym(n, s.numel()) for n, s in
                          zip([*names, "lam"], [*args, lam], strict=True))  # fmt: skip
    xk, lk, e_tot = xm, lm, ca.MX.zeros(2)
    for _ in range(options.substeps):
        xk, e_k, lk = rk4_step(xk, um, wm, pm, lk)
        e_tot += e_k
    tick = ca.Function("plant_tick", [xm, um, wm, pm, lm], [xk, e_tot, lk, monitor(xk, pm)],
                       [*names, "lam"], ["x_next", "energy_j", "lam_next", "monitor"])
    return Plant(system, options, geometry, derivative, rk4_step, tick, outputs, inflow,
                 slices)  # fmt: skip


def _monitor_expr(x, p, geometry):
    """[zeta, stretch_1, stretch_2, cos tilt_1, cos tilt_2, sum(x)] for divergence checks."""
    n_rot = geometry.n_rotors
    payload_r = payload_slices(n_rot)[0]
    r1, r2 = x[vehicle_slices(1, n_rot)["r"]], x[vehicle_slices(2, n_rot)["r"]]
    vals = [swing_angle(r1, r2, x[payload_r])]
    tilts = []
    for i in (1, 2):
        sl = vehicle_slices(i, n_rot)
        rot = quat_to_dcm(x[sl["q"]])
        hook = x[sl["r"]] + rot @ ca.DM(geometry.hook_b)
        c = x[payload_r] - hook
        vals.append(ca.sqrt(ca.dot(c, c)) - p[1])
        tilts.append(rot[2, 2] / ca.dot(x[sl["q"]], x[sl["q"]]))
    return ca.vertcat(*vals, *tilts, ca.sum1(x))

