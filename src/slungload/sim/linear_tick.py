"""The flight software's own tick, closed with the plant, linearised at a hover.

One 100 Hz tick of the deterministic closed loop (:attr:`~slungload.sim.flight_software.
FlightSoftware.tick`: plant with its RK4 steps and rotor inflow, measurements, the t_d
delay lines, estimator, payload controller, collision avoidance, set-point generators,
cascades, force reconstruction, Theorem 1) as a CasADi function of the loop state X,
with no sensor noise, no wind, a constant reference at the hover point and the ``ideal``
estimator, and its fixed point (Gauss-Newton). Nothing here re-implements the flight
software. Two users: :mod:`slungload.analysis.closed_loop` (the poles: which gains damp
the swing) and the payload MPC's prediction model (:mod:`slungload.sim.mpc_prediction`).

The payload controller of the linearised tick is Eq. 47 plus an injected acceleration
a_in = [a_pc_1; a_pc_2] (NED m/s^2, zero by default): theta = [k_p, k_d, c_paper, c_ff]
(:func:`law_parameters`) sets Eq. 47's gains, payload control on (``c_paper + c_ff``) and
the ``feedforward`` law (``c_ff``); :attr:`ClosedLoop.input_jacobian` is dX_next / da_in,
the tick's response to a payload controller's output, whichever law carries it.

States that feed nothing back (agent 1's shaft energy, the cables' taut flags, the delay
lines' "first" flags, the payload-mass estimators and guard and the attitudes the delay
lines carry for them, which the known mass leaves log-only) and velocity- or rate-integral
states whose gain is zero are frozen (held constant) and left out of the Jacobian, or the loop
would have no fixed point. The fixed point is found by Gauss-Newton on F(X) - X = 0
started from the trim and the integrator values that hold it, with |q_i|^2 = 1 appended
(least squares, so that a conserved quaternion norm cannot stall it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.control.cascade import CASCADE_STATE_NAMES, CascadeGains
from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.control.payload_pd import both_agents
from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.estimation.ideal import IDEAL_PLUGIN
from slungload.model.plant import Plant, PlantOptions, build_plant
from slungload.model.rotation import quat_to_dcm
from slungload.model.trim import hover_effectiveness, trim
from slungload.params import SystemParams
from slungload.sim.context import run_context
from slungload.sim.engine import Build, RunInputs, loop_inputs
from slungload.sim.flight_software import FlightSoftware, build_flight_software
from slungload.sim.scenario import Scenario

__all__ = ["LAWS", "ClosedLoop", "law_parameters", "build_closed_loop", "equilibrium",
           "INPUT_PLUGIN"]

LAWS = ("off", "paper", "feedforward")


def _input_body(_s, u, p):
    a_in = p["a_in"]
    eq47 = both_agents(u, p["k_p"], p["k_d"])
    return {}, {"a_pc_1": eq47["a_pc_1"] + a_in[0:3], "a_pc_2": eq47["a_pc_2"] + a_in[3:6]}


def _input_component() -> Component:
    return Component.define("payload_pd_plus_input", state=Layout(),
                            inputs=PAYLOAD_CONTROL_INPUTS, outputs=PAYLOAD_CONTROL_OUTPUTS,
                            params=Layout.of(("k_p", 1), ("k_d", 1), ("a_in", 6)),
                            body=_input_body)  # fmt: skip


def _input_parameters(context) -> dict:
    pc = context.scenario.payload_control
    return {"k_p": pc.k_p_m_rad_s2, "k_d": pc.k_d_m_rad_s, "a_in": np.zeros(6)}


INPUT_PLUGIN = Plugin("pd_plus_input", "payload_controller",
                      "Eq. 47 plus an injected a_PC (the linearised tick's input)",
                      component=_input_component, parameters=_input_parameters)
"""The linearised tick's payload controller: Eq. 47 (parameters ``k_p``, ``k_d``) plus
``a_in`` = [a_pc_1; a_pc_2] (NED m/s^2), added to both agents' outputs. Not registered:
with a_in = 0 it is the registry's ``pd``."""


@dataclass(frozen=True)
class ClosedLoop:
    """One tick of the deterministic closed loop, from the flight software's own tick.

    Attributes
    ----------
    tick : Function (X, theta) -> X_next. theta = [k_p (m/(rad s^2)), k_d (m/(rad s)),
        c_paper, c_feedforward] (:func:`law_parameters`)
    jacobian : Function (X, theta) -> dX_next/dX
    input_jacobian : Function (X, theta) -> dX_next/da_in, a_in = [a_pc_1; a_pc_2] (6,
        NED m/s^2) added to the payload controller's outputs (:data:`INPUT_PLUGIN`)
    swing : Function (X) -> [zeta (rad), zeta_dot (rad/s)] of the plant
    software : the :class:`~slungload.sim.flight_software.FlightSoftware` it linearises
    slices : name -> slice of X: ``plant`` (the plant state), and every field of the loop
        state (:attr:`FlightSoftware.loop_state`)
    state_names : name of each entry of X
    frozen : indices of X held constant (log-only states, integrators whose gain is zero)
    x_guess : the start of the fixed-point iteration (trim plus the integrals holding it)
    plant, gains, system : what it was built from
    gamma_bar_m, r_mid_ned_m : formation (r1 - r2) and hover point (NED m)
    delay_ticks : (agent 1, agent 2) delay of the swing seen by Eq. 47, ticks
    generator_bandwidth_rad_s : w of the set-point generators
    u_ff_n : (6,) the equilibrium forces fed forward (NED N)
    dt_s : tick, s
    """

    tick: ca.Function
    jacobian: ca.Function
    input_jacobian: ca.Function
    swing: ca.Function
    software: FlightSoftware
    slices: dict[str, slice]
    state_names: tuple[str, ...]
    frozen: tuple[int, ...]
    x_guess: np.ndarray
    plant: Plant
    gains: CascadeGains
    system: SystemParams
    gamma_bar_m: np.ndarray
    r_mid_ned_m: np.ndarray
    delay_ticks: tuple[int, int]
    generator_bandwidth_rad_s: float
    u_ff_n: np.ndarray
    dt_s: float

    @property
    def size(self) -> int:
        return len(self.state_names)

    @property
    def active(self) -> np.ndarray:
        """Indices of X that are not frozen."""
        return np.setdiff1d(np.arange(self.size), np.asarray(self.frozen, dtype=int))


def law_parameters(law: str, k_p: float = 9.0, k_d: float = 2.0) -> np.ndarray:
    """theta of :attr:`ClosedLoop.tick` for ``law`` in :data:`LAWS`."""
    if law not in LAWS:
        raise ValueError(f"law = {law!r}: must be one of {LAWS}")
    return np.array([k_p, k_d, float(law == "paper"), float(law == "feedforward")])


def _delay(delay_ticks) -> int:
    """t_d in ticks: a count, or the (agent 1, agent 2) pair (d, 2 d) it gives."""
    d = delay_ticks if np.isscalar(delay_ticks) else tuple(delay_ticks)
    if not np.isscalar(d):
        if len(d) != 2 or d[1] != 2 * d[0]:
            raise ValueError(f"delay_ticks = {delay_ticks!r}: agent 2 sees the swing twice as "
                             "late as agent 1 (the estimate crosses the link): give d or (d, 2 d)")
        d = d[0]
    if int(d) != d or d < 0:
        raise ValueError(f"delay_ticks = {delay_ticks!r}: a tick count >= 0")
    return int(d)


def _plant_names(n_rotors: int) -> list[str]:
    names = []
    for i in (1, 2):
        names += [f"r{i}_{a}" for a in "xyz"] + [f"v{i}_{a}" for a in "xyz"]
        names += [f"q{i}_{k}" for k in range(4)] + [f"w{i}_{a}" for a in "pqr"]
        names += [f"Omega{i}_{k + 1}" for k in range(n_rotors)]
    return names + [f"rl_{a}" for a in "xyz"] + [f"vl_{a}" for a in "xyz"]


def _state_names(fs: FlightSoftware) -> tuple[str, ...]:
    names = _plant_names(fs.plant.n_rotors)
    rest = (fs.plant_side + fs.state).element_names()[len(names):]
    for i in (1, 2):  # the cascades' states by their own names
        stem = f"cascade_{i}.state"
        rest = [f"c{i}_{CASCADE_STATE_NAMES[int(n[len(stem) + 1:-1])]}"
                if n.startswith(stem + "[") else n for n in rest]
    return tuple(names + rest)


def _hover_scenario(system: SystemParams, gamma_bar, r_mid, m_ff, delay: int, dt_s: float):
    """The scenario whose tick is linearised, made from ``system`` alone (its vehicles,
    payload, cable and site; no other scenario's settings): the formation ``gamma_bar``
    hovering at ``r_mid`` with the reference held there, ``m_ff`` known on board, the ideal
    estimator and Eq. 47, no noise, no wind, no disturbances, t_d = ``delay`` ticks."""
    offset = 0.5 * gamma_bar
    sysd = system.model_dump(mode="json", exclude={"formation", "sampling"})
    sysd["environment"]["wind_ned_m_s"] = [0.0] * 3
    span = float(np.linalg.norm(gamma_bar))
    return Scenario.model_validate({
        "name": "hover", "duration_s": 10 * dt_s, "stop": {"hold_s": 0.0},  # (one tick runs)
        "system": sysd,
        "initial": {"r1_ned_m": list(r_mid + offset), "r2_ned_m": list(r_mid - offset),
                    "v1_ned_m_s": [0.0] * 3, "v2_ned_m_s": [0.0] * 3},
        "reference": {"segments": [{"t_start_s": 0.0, "r0_ned_m": list(r_mid),
                                    "v_ned_m_s": [0.0] * 3}]},
        # collision avoidance: the schema's K_a, R_sph kept below |gamma_bar| / 2; its
        # gradient and Jacobian vanish at gamma = gamma_bar, the hover's
        "formation": {"gamma_bar_m": list(gamma_bar), "r_sph_m": min(2.0, span / 4)},
        # the mass is known: the mass estimators and their guard are log-only (frozen)
        "estimation": {"payload_mass_kg": m_ff, "estimator": "ideal",
                       "mass_bounds_kg": [m_ff / 10, 10 * m_ff]},
        "payload_control": {"enabled": True, "controller": "pd"},
        "sensors": {"enabled": False, "delay_s": delay * dt_s},
    })  # fmt: skip


def build_closed_loop(
    gamma_bar_m=(0.0, 10.0, 0.0),
    gains: CascadeGains | None = None,
    delay_ticks: int | Sequence[int] = 0,
    generator_bandwidth_rad_s: float = 1.0,
    system: SystemParams | None = None,
    r_mid_ned_m=(0.0, 0.0, -20.0),
    feedforward_payload_kg: float | None = None,
    plant_options: PlantOptions | None = None,
    dt_s: float = 0.01,
) -> ClosedLoop:
    """Build the closed-loop tick about the hover with vehicle i at r_mid +- gamma_bar / 2.

    ``delay_ticks``: t_d in ticks (agent 1 sees the swing that late, agent 2 twice as late;
    the runner's 4 gives 4 / 8; the pair (d, 2 d) is accepted too).
    ``feedforward_payload_kg``: mass in u_bar (default the true one).
    ``generator_bandwidth_rad_s`` must be finite (the ``"feedforward"`` law lives in the
    generator). The law and its gains are arguments of the tick (:func:`law_parameters`).
    """
    from slungload.control.setpoint import SetpointSmoother

    system = system or SystemParams()
    gains = gains or CascadeGains()
    if not (math.isfinite(generator_bandwidth_rad_s) and generator_bandwidth_rad_s > 0):
        raise ValueError(f"generator_bandwidth_rad_s = {generator_bandwidth_rad_s!r}: must be "
                         "finite and > 0")  # fmt: skip
    plant = build_plant(system, plant_options)
    if plant.options.actuators != "rotors":
        raise ValueError("the closed loop needs the rotor plant (actuators='rotors')")
    if abs(plant.dt_s - dt_s) > 1e-12:
        raise ValueError(f"dt_s = {dt_s}: the plant's tick is {plant.dt_s} s")
    d = _delay(delay_ticks)
    gamma_bar = np.asarray(gamma_bar_m, float)
    r_mid = np.asarray(r_mid_ned_m, float)
    m_ff = system.payload.mass_kg if feedforward_payload_kg is None else feedforward_payload_kg
    scenario = _hover_scenario(system, gamma_bar, r_mid, m_ff, d, dt_s)
    fs = build_flight_software(plant, gains, dt_s, d, IDEAL_PLUGIN,
                               INPUT_PLUGIN)  # fmt: skip
    trim_plant = plant  # a pinned plant (a check of the swing criterion) is trimmed free
    if plant.options.pinned_vehicles:
        trim_plant = build_plant(system, plant.options.model_copy(
            update={"pinned_vehicles": False}))

    def trim_fn(r1, r2, yaw_rad, wind, p):
        return trim(trim_plant, r1, r2, yaw_rad=yaw_rad, wind_ned_m_s=wind, p=p)

    ctx = run_context(scenario, plant, trim_fn, True, gains=gains, duration_s=dt_s,
                      smoother=SetpointSmoother(bandwidth_rad_s=generator_bandwidth_rad_s))
    inputs = loop_inputs(Build(fs), ctx)
    tick, jac, jac_u, swing, slices = _tick_functions(fs, inputs.parameters)
    names = _state_names(fs)
    frozen = _frozen(fs, gains, slices)
    guess = _guess(inputs, tick, slices)
    return ClosedLoop(tick, jac, jac_u, swing, fs, slices, names, frozen, guess, plant, gains,
                      system, gamma_bar, r_mid, (d, 2 * d), float(generator_bandwidth_rad_s),
                      ctx.u_ff, dt_s)  # fmt: skip


def _tick_functions(fs: FlightSoftware, par0: np.ndarray):
    """tick(X, theta), its Jacobians (X, a_in) and the swing of X, from ``fs.tick`` with no
    noise, no wind, at t = 0, and the parameters ``par0`` but for theta (and a_in = 0)."""
    loop = fs.loop_state
    X = ca.MX.sym("X", loop.size)
    theta = ca.MX.sym("theta", 4)
    P = fs.params
    par = ca.MX(ca.DM(par0))
    for name, value in (("pc.k_p", theta[0]), ("pc.k_d", theta[1]),
                        ("pc_on", theta[2] + theta[3]), ("pc_feedforward", theta[3])):
        par[P[name]] = value
    a_in = ca.MX.sym("a_in", 6)
    par[P["pc.a_in"]] = a_in
    x_next = fs.tick(X, ca.MX.zeros(fs.tick.numel_in(1)), ca.MX.zeros(3), 0.0, par)[0]
    x_free = ca.substitute(x_next, a_in, ca.MX.zeros(6))
    tick = ca.Function("closed_loop_tick", [X, theta], [x_free], ["X", "theta"], ["X_next"])
    jac = ca.Function("closed_loop_jacobian", [X, theta], [ca.jacobian(x_free, X)],
                      ["X", "theta"], ["A"])  # fmt: skip
    jac_u = ca.Function("closed_loop_input_jacobian", [X, theta],
                        [ca.substitute(ca.jacobian(x_next, a_in), a_in, ca.MX.zeros(6))],
                        ["X", "theta"], ["B"])  # fmt: skip
    xs = loop.slices
    y = fs.plant.outputs(X[xs["x"]], X[xs["u_prev"]], ca.MX.zeros(3), ca.DM(par0[P["plant"]]))
    out = fs.plant.output_slices
    swing = ca.Function("closed_loop_swing", [X], [ca.vertcat(y[out["zeta"]], y[out["zeta_dot"]])],
                        ["X"], ["zeta"])  # fmt: skip
    return tick, jac, jac_u, swing, {"plant": xs["x"]} | xs


def _frozen(fs: FlightSoftware, gains: CascadeGains, slices) -> tuple[int, ...]:
    """Log-only states and integrators with zero gain (module docstring)."""
    idx = []
    for name in ("energy_j", "taut_prev", "mass.mass_lp_kg", "dl_to_agent1.first",
                 "dl_own1.first", "dl_to_agent2.first", "pair.mass_kg", "pair.var_kg2",
                 "mguard.used_kg", "mguard.previous_kg", "mguard.rate_kg_s"):
        idx += list(range(slices[name].start, slices[name].stop))
    n = fs.delay_ticks
    for name in ("dl_own1.buffer", "dl_to_agent1.buffer"):  # the attitudes at the end of
        sl = slices[name]  # each slot feed only the pair mass estimate
        width = (sl.stop - sl.start) // n if n else 0
        idx += [sl.start + j * width + k for j in range(n) for k in range(width - 3, width)]
    int_gains = [gains.vel_xy_i, gains.vel_xy_i, gains.vel_z_i, None, None, None,
                 gains.rate_i, gains.rate_i, gains.rate_yaw_i]  # fmt: skip
    for i in (1, 2):
        start = slices[f"cascade_{i}.state"].start
        idx += [start + k for k, g in enumerate(int_gains) if g is not None and g == 0.0]
    return tuple(sorted(idx))


def _guess(inputs: RunInputs, tick, slices) -> np.ndarray:
    """The trim, the integrals that hold it, and one tick to fill the delay lines."""
    fs, ctx = inputs.software, inputs.context
    x = inputs.initial_state.copy()
    plant, gains = fs.plant, ctx.gains
    trimmed = ctx.trimmed
    x[slices["x"]] = trimmed.x
    m = plant.system.vehicle.mass_kg
    e_mat = hover_effectiveness(plant, 1.2)
    inertia = plant.system.vehicle.inertia_body_kg_m2()
    ki = np.array([gains.vel_xy_i, gains.vel_xy_i, gains.vel_z_i])
    kwi = np.array([gains.rate_i, gains.rate_i, gains.rate_yaw_i])
    for i in (1, 2):
        sl = plant.vehicle_slices(i)
        n_rot = plant.n_rotors
        omega2 = trimmed.u[n_rot * (i - 1) : n_rot * i] ** 2
        t_tau = e_mat @ omega2
        rot = np.array(quat_to_dcm(ca.DM(trimmed.x[sl["q"]])))
        a_needed = (rot @ np.array([0.0, 0.0, -t_tau[0]]) - ctx.u_ff[3 * i - 3 : 3 * i]) / m
        c0 = x[slices[f"cascade_{i}.state"]]
        c0[0:3] = np.divide(a_needed, ki, out=np.zeros(3), where=ki > 0)
        c0[6:9] = np.divide(np.linalg.solve(inertia, t_tau[1:4]), kwi, out=np.zeros(3),
                            where=kwi > 0)  # fmt: skip
    x[slices["mass.mass_lp_kg"]] = plant.system.payload.mass_kg  # (frozen; finite)
    x[slices["mguard.previous_kg"]] = ctx.m_ff  # (frozen, with the mass known; finite)
    x1 = np.array(tick(x, law_parameters("off"))).ravel()
    ticked = x1.copy()
    frozen = _frozen(fs, gains, slices)
    x1[list(frozen)] = x[list(frozen)]
    for name in ("dl_own1.buffer", "dl_to_agent1.buffer"):  # filled by the tick, frozen parts too
        x1[slices[name]] = ticked[slices[name]]
    for name in ("dl_to_agent1.first", "dl_own1.first", "dl_to_agent2.first"):
        x1[slices[name]] = 0.0
    x1[slices["taut_prev"]] = 1.0
    return x1


def _quat_indices(loop: ClosedLoop) -> list[np.ndarray]:
    o = loop.slices["plant"].start
    return [np.arange(loop.plant.vehicle_slices(i)["q"].start,
                      loop.plant.vehicle_slices(i)["q"].stop) + o for i in (1, 2)]  # fmt: skip


def equilibrium(loop: ClosedLoop, theta, tol: float = 1e-12,
                max_iter: int = 30) -> tuple[np.ndarray, float]:  # fmt: skip
    """Fixed point X = F(X, theta) with |q_i| = 1, by Gauss-Newton from ``loop.x_guess``.

    Returns (X, max |F(X) - X| over the states not frozen). Frozen states stay at their
    guesses.
    """
    theta = np.asarray(theta, float)
    x = loop.x_guess.copy()
    act = loop.active
    qi = _quat_indices(loop)
    res = math.inf
    for _ in range(max_iter):
        g = np.array(loop.tick(x, theta)).ravel() - x
        res = float(np.abs(g[act]).max())
        if res < tol:
            break
        a = np.array(loop.jacobian(x, theta))
        jg = (a - np.eye(loop.size))[np.ix_(act, act)]
        rows = [jg]
        rhs = [g[act]]
        for q in qi:
            row = np.zeros(loop.size)
            row[q] = 2 * x[q]
            rows.append(row[act][None, :])
            rhs.append(np.array([x[q] @ x[q] - 1.0]))
        step = np.linalg.lstsq(np.vstack(rows), -np.concatenate(rhs), rcond=None)[0]
        x[act] += step
    return x, res

