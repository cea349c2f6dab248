"""The flight software of both agents, composed once from its components.

One 100 Hz tick is five stages, each a CasADi function ``(S, B, P) -> (S_next, B_next)``
of the flight software's state S, a signal bus B and the parameters P (all named by
:class:`~slungload.core.layout.Layout` s):

1. ``sense``: the plant's outputs, both agents' measurements (Sec. 4.3 noise), the
   reference r_r(t) (shaped where the payload controller shapes it:
   :mod:`slungload.control.input_shaper`), what the agents exchange over the t_d delay
   lines (Fig. 3: agent 2's position, reconstructed force and attitude to agent 1;
   agent 1's own data delayed to match) and Eq. 38's zeta_m: the estimator's inputs
   (:mod:`slungload.estimation.interface`);
2. ``estimate``: the swing estimator (plug-in point);
3. ``exchange``: the estimate and agent 1's position to agent 2 (t_d late), and the set
   points without payload control: the payload controller's inputs
   (:mod:`slungload.control.interface`);
4. ``control``: the payload controller (plug-in point);
5. ``command``: collision avoidance (Eqs. 44-46, law "descent"), the injected
   disturbances, each agent's set-point generator (with a_PC through it for the
   ``feedforward`` law) and cascade (Eq. 43 with a_PC added for the ``paper`` law, u_bar_i
   fed forward, u_bar_i of the adapted payload mass when the mass is unknown on board),
   force reconstruction, the payload-mass estimates (Theorem 1 with its low-pass; the
   pair method with its filter, :mod:`slungload.estimation.mass_observer`) and the guard
   that adapts the mass, the motor commands and the log row. The plant's parameters
   follow the scenario's payload changes (:func:`plant_parameters_at`).

Eq. 38 at tick k pairs agent 1's acceleration with the forces reconstructed at tick k - 1
(the latest there are), and the estimator predicts with the same forces.

The three ways the flight software runs compose these same functions: the compiled
engine inlines all five into one C function with the plant's tick
(:attr:`FlightSoftware.tick`); the stepped engine calls them one by one, with a
plain-Python plug-in in place of stage 2 or 4 where one is given; the closed-loop analysis
takes the Jacobian of :attr:`FlightSoftware.tick`. Switches (estimator present, payload
control on, its law) and every scenario number are parameters, so one build serves every
scenario of a system, cascade tuning, delay and choice of plug-ins.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from slungload.control.cascade import CascadeGains, cascade_component
from slungload.control.formation import collision_avoidance_component
from slungload.control.input_shaper import shaped_reference_component
from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.control.px4_params import GENERATORS
from slungload.control.px4_trajectory import px4_trajectory_component, with_extra_acceleration
from slungload.control.setpoint import smoother_component
from slungload.core.component import Component, stack
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.estimation.forces import reconstruction_component
from slungload.estimation.interface import ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS
from slungload.estimation.mass_observer import mass_guard_component, pair_mass_component
from slungload.estimation.payload_mass import mass_component
from slungload.estimation.swing_measurement import swing_measurement_component
from slungload.model.plant import MONITOR_NAMES, PARAM_NAMES, Plant
from slungload.model.rotation import euler_to_dcm, quat_to_dcm
from slungload.sim.disturbance import disturbance_component
from slungload.sim.scenario import MAX_PAYLOAD_CHANGES
from slungload.sim.sensors import (
    MEASUREMENT_LAYOUT,
    NOISE_LAYOUT,
    delay_line_component,
    measurement_component,
)

__all__ = ["GENERATORS", "LOG_FIELDS", "LOG_LAYOUT", "MODEL_GRID_SIZE", "plant_side",
           "DELAY_TO_AGENT1", "DELAY_OWN1", "DELAY_OWN1_ONBOARD", "DELAY_TO_AGENT2",
           "SWING_LAYOUT", "per_agent",
           "FlightSoftware", "Stage", "build_flight_software", "control_inputs_function",
           "own_acceleration_ned",
           "plant_parameters_at"]


def per_agent(width: int) -> Layout:
    """Both agents' values of one quantity stacked, [v_1; v_2] (``width`` each)."""
    return Layout.of(("agent_1", width), ("agent_2", width))


_PAIR3 = per_agent(3)
_PAIR1 = per_agent(1)

SWING_LAYOUT = Layout.of(("zeta", 1), ("zeta_dot", 1))
"""A swing state [zeta (rad), zeta_dot (rad/s)]: the estimate x_hat and the true swing."""

DELAY_TO_AGENT1 = Layout.of(("r_2", 3), ("u_hat_2", 3), ("eta_2", 3))
"""What agent 2 sends agent 1 over the t_d delay line: its measured position (NED m),
reconstructed input force u^_2 (NED N) and measured attitude (ZYX rad)."""
DELAY_OWN1_ONBOARD = Layout.of(("a_1", 3), ("r_1", 3), ("u_hat_1", 3))
"""What agent 1 delays of its own for Eq. 38 and its estimator, t_d to match agent 2's
data: its acceleration (NED m/s^2), measured position (NED m) and reconstructed input
force u^_1 (NED N). The leading fields of :data:`DELAY_OWN1`; agent 1's on-board chain
(:mod:`slungload.onboard.chain`) delays exactly these."""
DELAY_OWN1 = DELAY_OWN1_ONBOARD + Layout.of(("swing_true", 2), ("eta_1", 3))
"""Agent 1's own data in the simulation's delay line: :data:`DELAY_OWN1_ONBOARD`, then
the simulation's true swing (:data:`SWING_LAYOUT`, for the ``ideal`` estimator only) and
agent 1's measured attitude (ZYX rad, for the pair mass method)."""
DELAY_TO_AGENT2 = Layout.of(("x_hat", 2), ("r_1", 3))
"""What agent 1 sends agent 2 over the t_d delay line: the swing estimate
(:data:`SWING_LAYOUT`) and its measured position (NED m)."""

_PLANT_PARAMS = Layout.of(*[(name, 1) for name in PARAM_NAMES])
_MONITOR = Layout.of(*[(name, 1) for name in MONITOR_NAMES])

LOG_FIELDS: tuple[tuple[str, int], ...] = (
    ("t_s", 1), ("zeta_rad", 1), ("zeta_dot_rad_s", 1), ("zeta_m_rad", 1),
    ("zeta_hat_rad", 1), ("zeta_dot_hat_rad_s", 1), ("trace_E", 1), ("e_r", 1),
    ("e_rs", 1), ("gamma_error_m", 1), ("mass_estimate_kg", 1), ("power_1_w", 1),
    ("energy_1_j", 1), ("r1_ned_m", 3), ("r2_ned_m", 3), ("tension_n", 2),
    ("u_hat_1_n", 3), ("u_true_1_n", 3), ("eta_1_rad", 3), ("f_c_hat_1_n", 3),
    ("f_c_true_1_n", 3), ("f_d_hat_1_n", 3), ("f_d_true_1_n", 3), ("eta_2_rad", 3),
    ("r_payload_ned_m", 3), ("r_ref_ned_m", 3),
    # agent 1's on-board chain (slungload.onboard): its inputs each tick, and a_PC,1
    ("onboard_eta_1_rad", 3), ("onboard_f_1_b_m_s2", 3), ("onboard_r_1_ned_m", 3),
    ("onboard_r2_rx_ned_m", 3), ("onboard_u2_rx_ned_n", 3), ("onboard_thrust_1_n", 1),
    ("onboard_a_vc_i_1_ned_m_s2", 3), ("a_pc_1_ned_m_s2", 3),
    # the payload-mass estimates (slungload.estimation.mass_observer) and what is used
    ("mass_paper_kg", 1), ("mass_pair_kg", 1), ("mass_sd_kg", 1), ("mass_used_kg", 1),
    ("mass_guard", 1), ("payload_mass_true_kg", 1),
)  # fmt: skip
"""The log row: (series name, width); see :class:`~slungload.sim.runner.RunResult`. The
``onboard_*`` block is what agent 1's on-board chain reads each tick: the measured
attitude (ZYX rad), accelerometer (body m/s^2) and position (NED m), agent 2's position and
reconstructed force as received (t_d late), and its cascade's thrust set point (N) and
velocity-integral acceleration a_VC|_I (NED m/s^2). ``mass_estimate_kg`` is the estimate of
the scenario's ``estimation.mass_method``; ``mass_paper_kg`` (Theorem 1 on f_d~, LP
filtered) and ``mass_pair_kg`` (with its ``mass_sd_kg``) are both methods' estimates,
``mass_used_kg`` the mass the flight software feeds forward and models with,
``mass_guard`` the guard's code (:data:`~slungload.estimation.mass_observer.GUARD_CODES`)
and ``payload_mass_true_kg`` the plant's (truth, for the analysis only)."""
LOG_LAYOUT = Layout(LOG_FIELDS)



def plant_side(plant: Plant) -> Layout:
    """The simulation's side of the loop state: plant state, the rotors' warm-started
    inflow, the held motor commands (rad/s), agent 1's shaft energy so far (J) and the
    cables' last taut flags (-1 before the first tick). Its sizes follow the rotor count."""
    n_u = 2 * plant.n_rotors
    return Layout.of(("x", plant.state_size), ("lam", n_u), ("u_prev", n_u), ("energy_j", 1),
                     ("taut_prev", 2))

_OWN_PARAMS = Layout.of(
    ("plant", _PLANT_PARAMS.size), ("g_fc", 1), ("u_ff", _PAIR3.size), ("yaw", _PAIR1.size),
    ("has_estimator", 1), ("pc_on", 1),
    ("pc_feedforward", 1), ("offset_1", 3), ("offset_2", 3), ("gamma_bar_m", 3),
    ("mass_kg", 1), ("lim_swing", 1), ("lim_tilt_cos", 1), ("lim_stretch", 1))
"""The composition's own parameters: plant p = [m_l, L, K, C], the flight computer's
gravity (m/s^2), u_bar(m_ff) (NED N), yaw set points (rad), switches (0/1), formation
offsets d_bar_i and gamma_bar (NED m), vehicle mass (kg), divergence limits."""

MODEL_GRID_SIZE = 61
"""Payload masses at which the swing model (Eq. 38's and the estimator's parameters) is
tabulated for a run whose payload mass is unknown on board (log-spaced over the mass
bounds); the tick interpolates the table linearly at the adapted mass (within 0.3 % of
the model built at that mass, 5-400 kg). Only a build with ``adapts_model`` has it."""

_MASS_PARAMS = Layout.of(
    ("change_t_s", MAX_PAYLOAD_CHANGES), ("change_kg", MAX_PAYLOAD_CHANGES), ("mass_adapt", 1),
    ("mass_pair", 1),
    ("u_ff_base", _PAIR3.size), ("u_ff_per_kg", _PAIR3.size))
"""The payload-mass parameters: the plant's payload changes (times s, masses kg; unused
slots at t = inf), whether the flight software adapts to its mass estimate (mass unknown
on board, adaptation on: then u_bar and, in a build that adapts its model, the swing
model follow the adapted mass), the reported method (1 pair,
0 paper) and u_bar(m) = base + m per_kg (NED N). A build that adapts its model adds the
swing model's mass grid ``model_grid_kg`` (kg) and its table ``model_table``."""


def plant_parameters_at(p_plant, p: dict, t_s):
    """The plant's p = [m_l, L, K, C] at time t_s with the scenario's payload changes."""
    mass = _PLANT_PARAMS["payload_mass_kg"]
    m_l = p_plant[mass]
    for j in range(MAX_PAYLOAD_CHANGES):
        m_l = ca.if_else(t_s >= p["change_t_s"][j], p["change_kg"][j], m_l)
    return ca.vertcat(m_l, p_plant[mass.stop :])


def _model_weights(grid, m):
    """Hat-function weights (K) of the piecewise-linear interpolation at m (clipped)."""
    k = grid.numel()
    m = ca.fmin(ca.fmax(m, grid[0]), grid[k - 1])
    w = []
    for j in range(k):
        left = 1.0 if j == 0 else ca.fmin(ca.fmax((m - grid[j - 1]) / (grid[j] - grid[j - 1]),
                                                  0.0), 1.0)  # fmt: skip
        right = 1.0 if j == k - 1 else ca.fmin(ca.fmax((grid[j + 1] - m) / (grid[j + 1] - grid[j]),
                                                       0.0), 1.0)  # fmt: skip
        w.append(ca.fmin(left, right) if j not in (0, k - 1) else (right if j == 0 else left))
    return ca.vertcat(*w)


def _model_block(s, p, base, offset: int, size: int, rows: int):
    """A swing-model parameter block: as given (the known mass or the prior) or, when the
    flight software adapts, interpolated from the run's table at ``mguard.used_kg``."""
    if size == 0 or "model_table" not in p:
        return base
    table = ca.reshape(p["model_table"], rows, MODEL_GRID_SIZE)
    w = _model_weights(p["model_grid_kg"], s["mguard.used_kg"])
    return ca.if_else(p["mass_adapt"], table[offset : offset + size, :] @ w, base)


@dataclass(frozen=True)
class Stage:
    """One stage: ``function(S, B, P) -> (S_next, B_next)``; ``plugin`` names the plug-in
    point it is (``"estimator"``, ``"payload_controller"``) or is None."""

    name: str
    function: ca.Function
    plugin: str | None = None


@dataclass(frozen=True, eq=False)
class FlightSoftware:
    """The composed flight software for one plant, cascade tuning, dt, delay and plug-ins.

    ``state`` (S), ``bus`` (B), ``params`` (P) are the layouts; ``stages`` the five stages;
    ``plant_step(Xp, u_cmd, wind, P) -> (Xp_next, monitor)`` the simulation's side of a
    tick (the plant's five RK4 steps, energy, taut flags; ``monitor`` is the plant's
    :data:`~slungload.model.plant.MONITOR_NAMES` plus an alarm flag, 1 when a divergence
    check may fire); ``tick(X, noise, wind, t, P) -> (X_next, log, monitor)`` all of it in
    one function, X = [Xp; S]. ``components`` are the components by prefix.
    """

    plant: Plant
    state: Layout
    bus: Layout
    params: Layout
    stages: tuple[Stage, ...]
    plant_step: ca.Function
    tick: ca.Function
    components: dict[str, Component]
    estimator: Plugin
    payload_controller: Plugin
    delay_ticks: int
    adapts_model: bool = False

    @property
    def loop_state(self) -> Layout:
        """X = [Xp; S] of :attr:`tick`."""
        return plant_side(self.plant) + self.state

    @property
    def plant_side(self) -> Layout:
        """:func:`plant_side` of this build's plant."""
        return plant_side(self.plant)

    def block(self, prefix: str) -> slice:
        """The slice of S holding component ``prefix``'s state."""
        return _block(self.state, prefix)

    def param_block(self, prefix: str) -> slice:
        return _block(self.params, prefix)


def _block(layout: Layout, prefix: str) -> slice:
    sl = [s for n, s in layout.slices.items() if n.startswith(prefix + ".")]
    if not sl:
        return slice(0, 0)
    return slice(sl[0].start, sl[-1].stop)


def _updates(prefix: str, comp: Component, column) -> dict:
    return {f"{prefix}.{name}": column[s] for name, s in comp.state.slices.items()}


def _stage(name: str, S: Layout, B: Layout, P: Layout, body: Callable,
           plugin: str | None = None) -> Stage:  # fmt: skip
    """A stage from ``body(s, b, p, state) -> (S updates, B updates)``; ``s``, ``b``, ``p``
    are dicts of fields, ``state(prefix)`` / ``param(prefix)`` a component's block."""
    s_col, b_col, p_col = ca.SX.sym("S", S.size), ca.SX.sym("B", B.size), ca.SX.sym("P", P.size)
    s, b, p = S.split(s_col), B.split(b_col), P.split(p_col)

    def blocks(prefix):
        return s_col[_block(S, prefix)], p_col[_block(P, prefix)]

    s_upd, b_upd = body(s, b, p, blocks)
    s_next = ca.vertcat(*[ca.vec(ca.SX(s_upd.get(n, s[n]))) for n in S.names])
    b_next = ca.vertcat(*[ca.vec(ca.SX(b_upd.get(n, b[n]))) for n in B.names])
    unknown = (set(s_upd) - set(S.names)) | (set(b_upd) - set(B.names))
    if unknown:
        raise KeyError(f"stage {name!r} writes unknown fields {sorted(unknown)}")
    return Stage(name, ca.Function(name, [s_col, b_col, p_col], [s_next, b_next],
                                   ["S", "B", "P"], ["S_next", "B_next"]), plugin)  # fmt: skip


def _prefixed_dict(b: dict, prefix: str) -> dict:
    n = len(prefix) + 1
    return {k[n:]: v for k, v in b.items() if k.startswith(prefix + ".")}


# --------------------------------------------------------------------------- the stages
def own_acceleration_ned(eta_rad, f_b_m_s2, g_fc_m_s2):
    """Agent 1's acceleration for Eq. 38, NED m/s^2: the accelerometer (body m/s^2)
    rotated with the measured attitude (ZYX rad), plus the flight computer's gravity."""
    return euler_to_dcm(eta_rad) @ f_b_m_s2 + ca.vertcat(0, 0, g_fc_m_s2)


def _sense(plant: Plant, c: dict[str, Component], model_rows: int):
    def body(s, b, p, blocks):
        y_all = plant.outputs(b["x"], b["u_prev"], b["wind"],
                              plant_parameters_at(p["plant"], p, b["t_s"]))
        y = {k: y_all[sl] for k, sl in plant.output_slices.items()}
        meas_in = {k: y[k] for k in c["meas"].inputs.names if k in y} | {
            k: b[f"noise.{k}"] for k in NOISE_LAYOUT.names}
        _, m = c["meas"].apply(ca.SX(0, 1), meas_in, ca.SX(0, 1))
        st, par = blocks("ref")
        st_next, ref = c["ref"].apply(st, {"t_s": b["t_s"]}, par)
        upd = _updates("ref", c["ref"], st_next)
        st, _ = blocks("dl_to_agent1")
        sent = stack(DELAY_TO_AGENT1, {"r_2": m["r_2"], "u_hat_2": s["u_hat_2"],
                                       "eta_2": m["eta_2"]})  # fmt: skip
        st_next, rx1 = c["dl_to_agent1"].apply(st, {"value": sent}, ca.SX(0, 1))
        upd |= _updates("dl_to_agent1", c["dl_to_agent1"], st_next)
        rx = DELAY_TO_AGENT1.split(rx1["value"])
        r2_rx, u2_rx = rx["r_2"], rx["u_hat_2"]
        a1_ned = own_acceleration_ned(m["eta_1"], m["f_1"], p["g_fc"])
        swing = stack(SWING_LAYOUT, {"zeta": y["zeta"], "zeta_dot": y["zeta_dot"]})
        st, _ = blocks("dl_own1")
        kept = stack(DELAY_OWN1, {"a_1": a1_ned, "r_1": m["r_1"], "u_hat_1": s["u_hat_1"],
                                  "swing_true": swing, "eta_1": m["eta_1"]})  # fmt: skip
        st_next, own = c["dl_own1"].apply(st, {"value": kept}, ca.SX(0, 1))
        upd |= _updates("dl_own1", c["dl_own1"], st_next)
        own_d = DELAY_OWN1.split(own["value"])
        a1_d, r1_d, u1_d = own_d["a_1"], own_d["r_1"], own_d["u_hat_1"]
        u_both = stack(_PAIR3, {"agent_1": u1_d, "agent_2": u2_rx})
        eq38_p = _model_block(s, p, blocks("eq38")[1], 0, c["eq38"].params.size, model_rows)
        _, z = c["eq38"].apply(ca.SX(0, 1), {"a1_ned_m_s2": a1_d, "r1_ned_m": r1_d,
                                             "r2_ned_m": r2_rx, "u_ned_n": u_both},
                               eq38_p)  # fmt: skip
        est_in = {"t_s": b["t_s"], "z_rad": z["z_rad"], "u_ned_n": u_both, "a1_ned_m_s2": a1_d,
                  "r1_ned_m": r1_d, "r2_ned_m": r2_rx, "swing_true": own_d["swing_true"]}
        bus = {"y": y_all, "r_ref": ref["r_ned_m"], "v_ref": ref["v_ned_m_s"]}
        bus |= {f"meas.{k}": v for k, v in m.items()}
        bus |= {f"est_in.{k}": v for k, v in est_in.items()}
        bus |= {"mass_in.eta_1": own_d["eta_1"], "mass_in.eta_2": rx["eta_2"]}
        return upd, bus

    return body


def _estimate(est: Component | None, model_rows: int, eq38_size: int):
    def body(s, b, p, blocks):
        if est is None:  # a plain-Python estimator replaces this stage
            return {}, {}
        st, par = blocks("est")
        par = _model_block(s, p, par, eq38_size, est.params.size, model_rows)
        st_next, out = est.apply(st, _prefixed_dict(b, "est_in"), par)
        has = p["has_estimator"]
        upd = {k: ca.if_else(has, v, s[k]) for k, v in _updates("est", est, st_next).items()}
        return upd, {"est_out.x_hat": ca.if_else(has, out["x_hat"], ca.SX.zeros(2)),
                     "est_out.trace_E": ca.if_else(has, out["trace_E"], ca.SX(math.nan))}

    return body


def _generator_inputs(gen: Component, b, p, agent: int, a_extra) -> dict:
    """The set-point generator's inputs for ``agent``: the reference point and its velocity,
    the extra acceleration and, for a generator with lag feedback, the agent's measured
    position less its formation offset (NED m)."""
    u = {"r_target": b["r_ref"], "v_target": b["v_ref"], "a_extra": a_extra}
    if "r_vehicle" in gen.inputs.names:
        u["r_vehicle"] = b[f"meas.r_{agent}"] - p[f"offset_{agent}"]
    return u


def _steps_once(gen: Component) -> bool:
    """Whether the set-point generator is stepped once a tick, in the exchange stage, with
    a_PC added after its profile in the command stage (PX4's generator), rather than
    evaluated in both stages (the smoother, whose limits act on a_PC too)."""
    return gen.name == "px4_trajectory"


def _exchange(c: dict[str, Component]):
    def body(s, b, p, blocks):
        st, _ = blocks("dl_to_agent2")
        x_hat = b["est_out.x_hat"]
        sent = stack(DELAY_TO_AGENT2, {"x_hat": x_hat, "r_1": b["meas.r_1"]})
        st_next, rx2 = c["dl_to_agent2"].apply(st, {"value": sent}, ca.SX(0, 1))
        rx = DELAY_TO_AGENT2.split(rx2["value"])
        sp, upd = [], {}
        gen = c["smoother"]
        for agent in (1, 2):  # the set points this tick without payload control
            gen_next, out = gen.apply(blocks(f"smoother_{agent}")[0],
                                      _generator_inputs(gen, b, p, agent, ca.SX.zeros(3)),
                                      blocks("smoother")[1])  # fmt: skip
            sp.append(out)
            if _steps_once(gen):  # its step is taken here; the command stage adds a_PC
                upd |= _updates(f"smoother_{agent}", gen, gen_next)
        pc_in = {"t_s": b["t_s"], "x_hat_1": x_hat, "r1_1": b["meas.r_1"],
                 "r2_1": b["est_in.r2_ned_m"], "x_hat_2": rx["x_hat"],
                 "r2_2": b["meas.r_2"], "r1_2": rx["r_1"],
                 "r_sp_1": sp[0]["r_sp"] + p["offset_1"], "r_sp_2": sp[1]["r_sp"] + p["offset_2"],
                 "v_sp": sp[0]["v_sp"], "r_ref": b["r_ref"], "v_ref": b["v_ref"]}
        return upd | _updates("dl_to_agent2", c["dl_to_agent2"], st_next), {
            f"pc_in.{k}": v for k, v in pc_in.items()}

    return body


def _control(pc: Component | None):
    def body(s, b, p, blocks):
        if pc is None:  # a plain-Python payload controller replaces this stage
            return {}, {}
        st, par = blocks("pc")
        st_next, out = pc.apply(st, _prefixed_dict(b, "pc_in"), par)
        on = p["pc_on"]
        upd = {k: ca.if_else(on, v, s[k]) for k, v in _updates("pc", pc, st_next).items()}
        return upd, {f"pc_out.{k}": ca.if_else(on, v, ca.SX.zeros(3)) for k, v in out.items()}

    return body


def _command(plant: Plant, c: dict[str, Component]):
    def body(s, b, p, blocks):
        meas = _prefixed_dict(b, "meas")
        r_rx = {1: b["est_in.r2_ned_m"], 2: b["pc_in.r1_2"]}
        _, cac1 = c["cac"].apply(ca.SX(0, 1), {"gamma_m": meas["r_1"] - r_rx[1]},
                                 blocks("cac")[1])  # fmt: skip
        _, cac2 = c["cac"].apply(ca.SX(0, 1), {"gamma_m": r_rx[2] - meas["r_2"]},
                                 blocks("cac")[1])  # fmt: skip
        cac = {1: cac1["a_cac_1"], 2: -cac2["a_cac_1"]}
        _, dist = c["dist"].apply(ca.SX(0, 1), {"t_s": b["t_s"]}, blocks("dist")[1])
        ff = p["pc_feedforward"]
        zero3 = ca.SX.zeros(3)
        u_ff = ca.if_else(p["mass_adapt"], p["u_ff_base"] + s["mguard.used_kg"] * p["u_ff_per_kg"],
                          p["u_ff"])  # fmt: skip
        upd, cmds, u_hat, f_d, cascade_1 = {}, [], {}, {}, None
        for agent in (1, 2):
            pc = b[f"pc_out.a_pc_{agent}"]
            st, par = blocks(f"smoother_{agent}")[0], blocks("smoother")[1]
            extra = ca.if_else(ff, pc, zero3)
            if _steps_once(c["smoother"]):  # stepped in the exchange stage: add a_PC only
                g = {k: s[f"smoother_{agent}.{k}"] for k in ("r", "v", "a")}
                r_g, v_g, a_g = with_extra_acceleration(g["r"], g["v"], g["a"], extra,
                                                        p["smoother.dt"])  # fmt: skip
                sm = {"r_sp": r_g, "v_sp": v_g, "a_ff": a_g}
                upd |= {f"smoother_{agent}.r": r_g, f"smoother_{agent}.v": v_g,
                        f"smoother_{agent}.a": a_g}  # fmt: skip
            else:
                st_next, sm = c["smoother"].apply(
                    st, _generator_inputs(c["smoother"], b, p, agent, extra), par)
                upd |= _updates(f"smoother_{agent}", c["smoother"], st_next)
            a_extra = sm["a_ff"] + cac[agent] + ca.if_else(ff, zero3, pc) + dist[f"a_{agent}"]
            st_next, out = c["cascade"].apply(blocks(f"cascade_{agent}")[0], {
                "r": meas[f"r_{agent}"], "v": meas[f"v_{agent}"], "q": meas[f"q_{agent}"],
                "omega": meas[f"omega_{agent}"], "r_sp": sm["r_sp"] + p[f"offset_{agent}"],
                "v_ff": sm["v_sp"], "a_extra": a_extra,
                "u_ff": u_ff[_PAIR3[f"agent_{agent}"]],
                "yaw_sp": p["yaw"][_PAIR1[f"agent_{agent}"]]},
                blocks("cascade")[1])  # fmt: skip
            upd |= _updates(f"cascade_{agent}", c["cascade"], st_next)
            if agent == 1:
                cascade_1 = out
            cmds.append(out["omega_cmd"])
            _, rec = c["recon"].apply(ca.SX(0, 1), {
                "eta_rad": meas[f"eta_{agent}"], "thrust_n": out["thrust_n"],
                "a_vc_i_m_s2": out["a_vc_i"]}, blocks("recon")[1])  # fmt: skip
            u_hat[agent], f_d[agent] = rec["u_hat_ned_n"], rec["f_d_ned_n"]
            upd[f"u_hat_{agent}"] = u_hat[agent]
        st_next, mass = c["mass"].apply(blocks("mass")[0], {"eta_rad": meas["eta_1"],
                                                            "f_d_ned_n": f_d[1]},
                                        blocks("mass")[1])  # fmt: skip
        upd |= _updates("mass", c["mass"], st_next)
        st_next, pair = c["pair"].apply(blocks("pair")[0], {
            "eta_1_rad": b["mass_in.eta_1"], "eta_2_rad": b["mass_in.eta_2"],
            "r1_ned_m": b["est_in.r1_ned_m"], "r2_ned_m": b["est_in.r2_ned_m"]},
            blocks("pair")[1])  # fmt: skip
        upd |= _updates("pair", c["pair"], st_next)
        use_pair = p["mass_pair"]
        estimate = ca.if_else(use_pair, pair["mass_kg"], mass["mass_kg"])
        sd = ca.if_else(use_pair, pair["sd_kg"], ca.SX(math.nan))
        st_next, guard = c["mguard"].apply(blocks("mguard")[0], {
            "estimate_kg": estimate, "sd_kg": ca.if_else(use_pair, pair["sd_kg"], 0.0)},
            blocks("mguard")[1])  # fmt: skip
        upd |= _updates("mguard", c["mguard"], st_next)
        p_true = plant_parameters_at(p["plant"], p, b["t_s"])
        masses = {"mass_paper_kg": mass["mass_kg"], "mass_pair_kg": pair["mass_kg"],
                  "mass_sd_kg": sd, "mass_used_kg": guard["used_kg"], "mass_guard": guard["guard"],
                  "payload_mass_true_kg": p_true[_PLANT_PARAMS["payload_mass_kg"]]}
        log = _log_row(plant, b, p, u_hat[1], f_d[1], estimate, cascade_1, masses)
        return upd, {"u_cmd": ca.vertcat(*cmds), "log": log}

    return body


def _log_row(plant: Plant, b, p, u_hat_1, f_d_1, mass_kg, cascade_1, masses):
    """The log row: what this tick's decisions were made on, and the plant's truth."""
    y = {k: b["y"][sl] for k, sl in plant.output_slices.items()}
    x = b["x"]
    r_r, v_r = b["r_ref"], b["v_ref"]
    delta1, delta2 = p["offset_1"] - (y["r_1"] - r_r), p["offset_2"] - (y["r_2"] - r_r)
    eps1, eps2 = v_r - y["v_1"], v_r - y["v_2"]
    sl1 = plant.vehicle_slices(1)
    hook = x[sl1["r"]] + quat_to_dcm(x[sl1["q"]]) @ ca.DM(plant.geometry.hook_b)
    cvec = x[plant.payload_r] - hook
    m = p["mass_kg"]
    u_true = (m * y["accel_ned_1"] - m * ca.vertcat(0, 0, y["gravity_1"])
              - y["tension_1"] * cvec / ca.norm_2(cvec))  # fmt: skip
    f_c_true = euler_to_dcm(y["eta_1"]) @ ca.vertcat(0, 0, -ca.sum1(y["thrust_1"]))
    has = p["has_estimator"]
    x_hat = b["est_out.x_hat"]
    row = {
        "t_s": b["t_s"], "zeta_rad": y["zeta"], "zeta_dot_rad_s": y["zeta_dot"],
        "zeta_m_rad": ca.if_else(has, b["est_in.z_rad"], ca.SX(math.nan)),
        "zeta_hat_rad": x_hat[SWING_LAYOUT["zeta"]],
        "zeta_dot_hat_rad_s": x_hat[SWING_LAYOUT["zeta_dot"]],
        "trace_E": b["est_out.trace_E"],
        "e_r": ca.norm_2(ca.vertcat(delta1, eps1, delta2, eps2)),
        "e_rs": ca.norm_2(ca.vertcat(eps1, eps2)),
        "gamma_error_m": ca.norm_2(p["gamma_bar_m"] - (y["r_1"] - y["r_2"])),
        "mass_estimate_kg": mass_kg, "power_1_w": y["agent_power_1"],
        "energy_1_j": b["energy_j"], "r1_ned_m": y["r_1"], "r2_ned_m": y["r_2"],
        "tension_n": ca.vertcat(y["tension_1"], y["tension_2"]), "u_hat_1_n": u_hat_1,
        "u_true_1_n": u_true, "eta_1_rad": y["eta_1"], "f_c_hat_1_n": u_hat_1 - f_d_1,
        "f_c_true_1_n": f_c_true, "f_d_hat_1_n": f_d_1, "f_d_true_1_n": u_true - f_c_true,
        "eta_2_rad": y["eta_2"], "r_payload_ned_m": y["r_l"], "r_ref_ned_m": r_r,
        "onboard_eta_1_rad": b["meas.eta_1"], "onboard_f_1_b_m_s2": b["meas.f_1"],
        "onboard_r_1_ned_m": b["meas.r_1"], "onboard_r2_rx_ned_m": b["est_in.r2_ned_m"],
        "onboard_u2_rx_ned_n": b["est_in.u_ned_n"][_PAIR3["agent_2"]],
        "onboard_thrust_1_n": cascade_1["thrust_n"],
        "onboard_a_vc_i_1_ned_m_s2": cascade_1["a_vc_i"], "a_pc_1_ned_m_s2": b["pc_out.a_pc_1"],
    } | masses  # fmt: skip
    return ca.vertcat(*[row[name] for name in LOG_LAYOUT.names])


# --------------------------------------------------------------------------- the plant side
def _plant_step(plant: Plant, P: Layout) -> ca.Function:
    """(Xp, u_cmd, wind, P, t) -> (Xp_next, monitor + alarm), MX; t (s) the tick's time
    (the payload changes)."""
    side = plant_side(plant)
    xp = ca.MX.sym("Xp", side.size)
    u_cmd = ca.MX.sym("u_cmd", 2 * plant.n_rotors)
    wind = ca.MX.sym("wind", 3)
    par = ca.MX.sym("P", P.size)
    t = ca.MX.sym("t")
    xs, ps = side.split(xp), P.split(par)
    p_plant = plant_parameters_at(ps["plant"], ps, t)
    x_next, energy, lam_next, mon_col = plant.tick(xs["x"], u_cmd, wind, p_plant, xs["lam"])
    def mon(name):  # indexed where used, in the order the checks read them
        return mon_col[_MONITOR[name]]

    taut = ca.vertcat(mon("stretch_1") > 0, mon("stretch_2") > 0)
    prev = xs["taut_prev"]
    switched = ca.logic_and(prev[0] >= 0, ca.logic_or(taut[0] != prev[0], taut[1] != prev[1]))
    limit = ps["lim_stretch"] * p_plant[_PLANT_PARAMS["cable_length_m"]]
    finite = [ca.fabs(ca.sum1(v)) < ca.inf for v in (u_cmd, wind, mon("state_sum"))]
    bad = [ca.logic_not(f) for f in finite] + [
        ca.fabs(mon("zeta")) > ps["lim_swing"], mon("cos_tilt_1") < ps["lim_tilt_cos"],
        mon("cos_tilt_2") < ps["lim_tilt_cos"], mon("stretch_1") > limit,
        mon("stretch_2") > limit, switched]  # fmt: skip
    alarm = bad[0]
    for flag in bad[1:]:
        alarm = ca.logic_or(alarm, flag)
    xp_next = ca.vertcat(x_next, lam_next, u_cmd, xs["energy_j"] + energy[0], taut)
    return ca.Function("plant_step", [xp, u_cmd, wind, par, t],
                       [xp_next, ca.vertcat(mon_col, alarm)],
                       ["Xp", "u_cmd", "wind", "P", "t"], ["Xp_next", "monitor"])  # fmt: skip


# --------------------------------------------------------------------------- the build
def _bus_layout(plant: Plant) -> Layout:
    return Layout.of(
        ("t_s", 1), *NOISE_LAYOUT.prefixed("noise.").fields, ("wind", 3), ("x", plant.state_size),
        ("u_prev", 2 * plant.n_rotors), ("energy_j", 1), ("y", plant.outputs.numel_out(0)),
        ("r_ref", 3), ("v_ref", 3), *MEASUREMENT_LAYOUT.prefixed("meas.").fields,
        *ESTIMATOR_INPUTS.prefixed("est_in.").fields, ("mass_in.eta_1", 3), ("mass_in.eta_2", 3),
        *ESTIMATOR_OUTPUTS.prefixed("est_out.").fields,
        *PAYLOAD_CONTROL_INPUTS.prefixed("pc_in.").fields,
        *PAYLOAD_CONTROL_OUTPUTS.prefixed("pc_out.").fields, ("u_cmd", 2 * plant.n_rotors),
        ("log", LOG_LAYOUT.size))  # fmt: skip


def build_flight_software(plant: Plant, gains: CascadeGains, dt_s: float, delay_ticks: int,
                          estimator: Plugin, payload_controller: Plugin,
                          generator: str = "smoother",
                          tunable_gains: tuple[str, ...] = (),
                          adapts_model: bool = False) -> FlightSoftware:  # fmt: skip
    """Compose the flight software (see the module docstring). ``estimator`` and
    ``payload_controller`` are registry entries; one without a CasADi form leaves its
    stage empty, for the stepped engine's plain-Python plug-in. ``generator``: each agent's
    set-point generator, ``"smoother"`` (:mod:`slungload.control.setpoint`) or ``"px4"``
    (:mod:`slungload.control.px4_trajectory`); its component sits under the prefix
    ``smoother`` either way. ``tunable_gains``: cascade gains taken as run parameters
    (prefix ``cascade``) instead of build constants
    (:data:`~slungload.control.cascade.TUNABLE_GAINS`). ``adapts_model``: the swing model
    follows the adapted payload mass (a table over the mass bounds, interpolated in the
    tick: about half as much work again per tick, so only builds for runs whose mass is
    unknown on board have it)."""
    if generator not in GENERATORS:
        raise ValueError(f"generator = {generator!r}: must be one of {', '.join(GENERATORS)}")
    est = estimator.component() if estimator.component else None
    pc = payload_controller.component() if payload_controller.component else None
    d = delay_ticks
    c: dict[str, Component] = {
        "meas": measurement_component(), "ref": shaped_reference_component(),
        "dl_to_agent1": delay_line_component("delay_to_agent1", DELAY_TO_AGENT1.size, d),
        "dl_own1": delay_line_component("delay_own1", DELAY_OWN1.size, d),
        "dl_to_agent2": delay_line_component("delay_to_agent2", DELAY_TO_AGENT2.size, d),
        "eq38": swing_measurement_component(),
        "smoother": smoother_component() if generator == "smoother" else px4_trajectory_component(),
        "cac": collision_avoidance_component(), "dist": disturbance_component(),
        "cascade": cascade_component(plant.system, gains, dt_s, tunable_gains),
        "recon": reconstruction_component(), "mass": mass_component(),
        "pair": pair_mass_component(), "mguard": mass_guard_component(),
    }  # fmt: skip
    if est is not None:
        c["est"] = est
    if pc is not None:
        c["pc"] = pc
    state_parts = [("dl_to_agent1", c["dl_to_agent1"]), ("dl_own1", c["dl_own1"]),
                   ("est", est), ("dl_to_agent2", c["dl_to_agent2"]), ("pc", pc),
                   ("smoother_1", c["smoother"]), ("smoother_2", c["smoother"]),
                   ("cascade_1", c["cascade"]), ("cascade_2", c["cascade"]),
                   ("mass", c["mass"]), ("ref", c["ref"]), ("pair", c["pair"]),
                   ("mguard", c["mguard"])]  # fmt: skip
    S = Layout.of(*[f for prefix, comp in state_parts if comp is not None
                    for f in comp.state.prefixed(prefix + ".").fields],
                  ("u_hat_1", 3), ("u_hat_2", 3))  # fmt: skip
    eq38_size = c["eq38"].params.size
    model_rows = eq38_size + (est.params.size if est is not None else 0)
    table = (Layout.of(("model_grid_kg", MODEL_GRID_SIZE),
                       ("model_table", model_rows * MODEL_GRID_SIZE))
             if adapts_model else Layout())  # fmt: skip
    P = (_OWN_PARAMS + _MASS_PARAMS + table
         + Layout.of(*[f for prefix in ("ref", "eq38", "est", "pc", "smoother", "cac", "dist",
                                        "recon", "mass", "pair", "mguard", "cascade")
                       if prefix in c
                       for f in c[prefix].params.prefixed(prefix + ".").fields]))
    B = _bus_layout(plant)
    stages = (
        _stage("fsw_sense", S, B, P, _sense(plant, c, model_rows)),
        _stage("fsw_estimate", S, B, P, _estimate(est, model_rows, eq38_size), "estimator"),
        _stage("fsw_exchange", S, B, P, _exchange(c)),
        _stage("fsw_control", S, B, P, _control(pc), "payload_controller"),
        _stage("fsw_command", S, B, P, _command(plant, c)),
    )
    plant_step = _plant_step(plant, P)
    has_all = est is not None and pc is not None
    tick = _compose(stages, plant_step, plant_side(plant), S, B, P) if has_all else None
    return FlightSoftware(plant, S, B, P, stages, plant_step, tick, c, estimator,
                          payload_controller, d, adapts_model)  # fmt: skip


def _first_bus(side: Layout, B: Layout, xp, noise, wind, t):
    """The bus at the start of a tick: time, noise, wind and the plant's side."""
    xps = side.split(xp)
    b = ca.SX.zeros(B.size)
    for name, value in (("t_s", t), ("wind", wind), ("x", xps["x"]), ("u_prev", xps["u_prev"]),
                        ("energy_j", xps["energy_j"])):
        b[B[name]] = value
    b[_block(B, "noise")] = noise
    return b


def control_inputs_function(fs: FlightSoftware) -> ca.Function:
    """``control_inputs(X, noise_k, wind_k, t_k, p) -> pc_in``: the payload controller's
    inputs of the tick (the bus's ``pc_in`` block), from the stages before ``fsw_control``,
    which read nothing of the payload controller's state: what a part that runs between
    ticks (:attr:`~slungload.core.plugin.Plugin.periodic`) sees in the compiled engine."""
    side, S, B, P = fs.plant_side, fs.state, fs.bus, fs.params
    X = ca.SX.sym("X", side.size + S.size)
    noise, wind, t = ca.SX.sym("noise", NOISE_LAYOUT.size), ca.SX.sym("wind", 3), ca.SX.sym("t")
    par = ca.SX.sym("P", P.size)
    s, b = X[side.size :], _first_bus(side, B, X[: side.size], noise, wind, t)
    for stage in fs.stages:
        if stage.plugin == "payload_controller":
            break
        s, b = stage.function(s, b, par)
    return ca.Function("control_inputs", [X, noise, wind, t, par], [b[_block(B, "pc_in")]],
                       ["X", "noise_k", "wind_k", "t_k", "p"], ["pc_in"])  # fmt: skip


def _compose(stages, plant_step, side: Layout, S: Layout, B: Layout, P: Layout) -> ca.Function:
    """tick(X, noise, wind, t, P) -> (X_next, log, monitor): the stages inlined into one SX
    function, then the plant's step (MX)."""
    xp, s0 = ca.SX.sym("Xp", side.size), ca.SX.sym("S", S.size)
    noise, wind, t = ca.SX.sym("noise", NOISE_LAYOUT.size), ca.SX.sym("wind", 3), ca.SX.sym("t")
    par = ca.SX.sym("P", P.size)
    b = _first_bus(side, B, xp, noise, wind, t)
    s = s0
    for stage in stages:
        s, b = stage.function(s, b, par)
    bus = B.split(b)
    fsw = ca.Function("flight_software", [xp, s0, noise, wind, t, par],
                      [bus["u_cmd"], s, bus["log"]])  # fmt: skip
    X = ca.MX.sym("X", side.size + S.size)
    noise_m, wind_m, t_m, par_m = (ca.MX.sym(n, k) for n, k in (
        ("noise_k", NOISE_LAYOUT.size), ("wind_k", 3), ("t_k", 1), ("p", P.size)))
    xp_m, s_m = X[0 : side.size], X[side.size :]
    u_cmd, s_next, log = fsw(xp_m, s_m, noise_m, wind_m, t_m, par_m)
    xp_next, monitor = plant_step(xp_m, u_cmd, wind_m, par_m, t_m)
    return ca.Function("closed_loop_tick", [X, noise_m, wind_m, t_m, par_m],
                       [ca.vertcat(xp_next, s_next), log, monitor],
                       ["X", "noise_k", "wind_k", "t_k", "p"], ["X_next", "log_k", "monitor"])

