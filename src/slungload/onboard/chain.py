"""Agent 1's on-board estimation and control chain, composed from the simulation's components.

One call per 100 Hz tick k, on what agent 1 has at that tick (:data:`ONBOARD_INPUTS`):

1. the end of tick k-1, from the cascade's outputs of that tick (its thrust set point and
   velocity-integral acceleration, computed after the previous call's a_PC was applied)
   and the attitude of the previous call (kept in the state): force reconstruction
   (:func:`~slungload.estimation.forces.reconstruction_component`) gives u^_1(k-1) and
   f_d~(k-1), Theorem 1 with its low-pass
   (:func:`~slungload.estimation.payload_mass.mass_component`) the mass estimate of tick
   k-1. The first call has no previous tick: u^_1 keeps its initial value u_bar_1 and the
   mass estimate stays NaN, as in the simulation's tick 0;
2. tick k: agent 1's acceleration in NED
   (:func:`~slungload.sim.flight_software.own_acceleration_ned`), its position and u^_1
   through the t_d delay line (:func:`~slungload.sim.sensors.delay_line_component`
   holding :data:`~slungload.sim.flight_software.DELAY_OWN1_ONBOARD`, the leading fields
   of the simulation's line, which also carries the true swing for the ``ideal``
   estimator), Eq. 38 with agent 2's position and u^_2 as received
   (:func:`~slungload.estimation.swing_measurement.swing_measurement_component`), the
   scenario's estimator (its registry component) and agent 1's share of the payload
   controller (its registry component, on the estimate, agent 1's position now and agent
   2's as received).

This is the simulation's arithmetic in the simulation's order (sense, estimate, control;
then, after the cascade, reconstruction and Theorem 1): the stages of
:mod:`slungload.sim.flight_software` run the same components with the same parameters
(sliced from the run's parameter vector) and initial state (both from
:func:`~slungload.sim.prepare.prepare_run`, as the simulation's), with the same switches
(estimator present, payload control on). Only the cascade's place differs: the chain takes its
outputs one call late, which a flight computer running the chain once a cycle has anyway.

Outputs (:data:`ONBOARD_OUTPUTS`): tick k's swing estimate, the trace of its covariance,
zeta_m and a_PC,1; tick k-1's u^_1 and mass estimate.

With the transport MPC (``mpc``: a QP solved every ``mpc.solve_every_ticks`` ticks,
which the simulation's compiled tick calls out for) the CasADi part stops at the
estimator and the whole MPC follows it in C (:mod:`slungload.onboard.mpc`); the chain
then also reads both set points without payload control
(:data:`~slungload.onboard.mpc.MPC_EXTRA_INPUTS`) and returns agent 2's a_PC, agent 1's
planned block and the solve's iterations (:data:`~slungload.onboard.mpc.MPC_EXTRA_OUTPUTS`),
as the simulation's MPC serves both agents from agent 1's side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.control.cascade import CascadeGains
from slungload.control.interface import PAYLOAD_CONTROL_INPUTS
from slungload.core.component import Component, stack
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.onboard import mpc as onboard_mpc
from slungload.params import ParameterError
from slungload.sim import registry
from slungload.sim.context import RunContext
from slungload.sim.flight_software import (
    DELAY_OWN1_ONBOARD,
    SWING_LAYOUT,
    own_acceleration_ned,
    per_agent,
)
from slungload.sim.prepare import prepare_run
from slungload.sim.scenario import Scenario
from slungload.sim.sensors import delay_line_component

__all__ = ["ONBOARD_INPUTS", "ONBOARD_OUTPUTS", "INPUT_DOC", "OUTPUT_DOC", "OnboardChain",
           "build_chain", "replay_inputs", "expected_outputs"]

ONBOARD_INPUTS = Layout.of(
    ("t_s", 1), ("eta_rad", 3), ("f_b_m_s2", 3), ("r_ned_m", 3), ("r2_rx_ned_m", 3),
    ("u2_rx_ned_n", 3), ("thrust_prev_n", 1), ("a_vc_i_prev_ned_m_s2", 3))  # fmt: skip
"""What the chain reads each tick (see :data:`INPUT_DOC`)."""
INPUT_DOC = {
    "t_s": "flight computer time, s",
    "eta_rad": "measured attitude, ZYX Euler angles [roll, pitch, yaw], rad",
    "f_b_m_s2": "accelerometer specific force at the flight computer, body axes, m/s^2",
    "r_ned_m": "own position estimate, NED, m",
    "r2_rx_ned_m": "agent 2's position as received (t_d late), NED, m",
    "u2_rx_ned_n": "agent 2's reconstructed input force u^_2 as received (t_d late), NED, N",
    "thrust_prev_n": "own cascade's thrust set point T~ of the previous tick, N",
    "a_vc_i_prev_ned_m_s2": "own cascade's velocity-integral acceleration a_VC|_I of the "
                            "previous tick, NED, m/s^2",
}  # fmt: skip
ONBOARD_OUTPUTS = Layout.of(
    ("zeta_hat_rad", 1), ("zeta_dot_hat_rad_s", 1), ("trace_E", 1), ("zeta_m_rad", 1),
    ("a_pc_ned_m_s2", 3), ("u_hat_prev_ned_n", 3), ("mass_estimate_prev_kg", 1))  # fmt: skip
"""What the chain returns each tick (see :data:`OUTPUT_DOC`)."""
OUTPUT_DOC = {
    "zeta_hat_rad": "swing angle estimate zeta^, rad (0 without an on-board swing model)",
    "zeta_dot_hat_rad_s": "swing rate estimate zeta_dot^, rad/s",
    "trace_E": "trace of the estimator's posterior covariance, rad^2 + rad^2/s^2 (NaN "
               "where it has none)",
    "zeta_m_rad": "Eq. 38's swing measurement zeta_m, rad (NaN without a swing model)",
    "a_pc_ned_m_s2": "payload-control acceleration a_PC,1 to add to the cascade's "
                     "acceleration set point (Eq. 43), NED, m/s^2 (0 with payload control "
                     "off)",
    "u_hat_prev_ned_n": "reconstructed input force u^_1 of the previous tick, NED, N "
                        "(u_bar_1 on the first call)",
    "mass_estimate_prev_kg": "Theorem 1 payload-mass estimate, low-pass filtered, of the "
                             "previous tick, kg (NaN until the first real root)",
}  # fmt: skip

_OWN_STATE = Layout.of(("started", 1), ("eta_prev_rad", 3), ("u_hat_1", 3))
_SWITCHES = ("g_fc", "has_estimator", "pc_on")
_PARAM_PREFIXES = ("eq38", "est", "pc", "recon", "mass")
_PC_OWN_SHARE = ("t_s", "x_hat_1", "r1_1", "r2_1")


@dataclass(frozen=True, eq=False)
class OnboardChain:
    """The chain for one scenario.

    ``component``: the step ``(state, inputs, params) -> (state_next, outputs)`` (params
    symbolic, layouts ``component.state``, :data:`ONBOARD_INPUTS`, :data:`ONBOARD_OUTPUTS`,
    ``component.params``); ``params`` and ``initial_state`` the scenario's vectors;
    ``estimator``, ``payload_controller`` the registry names; ``context`` the run context
    they were taken from; ``mpc`` the scenario's
    :class:`~slungload.control.swing_mpc.SwingMPC` when the chain has the transport MPC
    (after the CasADi part, in C), else None. ``inputs``, ``outputs``: the chain's
    layouts (with the MPC, :data:`ONBOARD_INPUTS` and :data:`ONBOARD_OUTPUTS` followed by
    the MPC's extra fields), ``input_doc``, ``output_doc`` their meanings.
    """

    component: Component
    params: np.ndarray
    initial_state: np.ndarray
    estimator: str
    payload_controller: str
    context: RunContext
    mpc: object = None

    @property
    def inputs(self) -> Layout:
        return ONBOARD_INPUTS + onboard_mpc.MPC_EXTRA_INPUTS if self.mpc else ONBOARD_INPUTS

    @property
    def outputs(self) -> Layout:
        return ONBOARD_OUTPUTS + onboard_mpc.MPC_EXTRA_OUTPUTS if self.mpc else ONBOARD_OUTPUTS

    @property
    def input_doc(self) -> dict[str, str]:
        return INPUT_DOC | (onboard_mpc.MPC_INPUT_DOC if self.mpc else {})

    @property
    def output_doc(self) -> dict[str, str]:
        return OUTPUT_DOC | (onboard_mpc.MPC_OUTPUT_DOC if self.mpc else {})

    @property
    def scenario(self) -> Scenario:
        return self.context.scenario

    def step_function(self, name: str = "slungload_chain") -> ca.Function:
        """``(state, inputs) -> (state_next, outputs)`` with the scenario's parameters as
        constants (what is generated as C)."""
        c = self.component
        s, u = ca.SX.sym("state", c.state.size), ca.SX.sym("inputs", c.inputs.size)
        s_next, y = c.function(s, u, ca.DM(self.params))
        return ca.Function(name, [s, u], [s_next, y], ["state", "inputs"],
                           ["state_next", "outputs"])  # fmt: skip

    def init_function(self, name: str = "slungload_chain_init") -> ca.Function:
        """``() -> state0``: the initial state as a function (generated as C)."""
        return ca.Function(name, [], [ca.DM(self.initial_state)], [], ["state0"])

    def run(self, inputs: np.ndarray) -> np.ndarray:
        """Step the chain's CasADi part over ``inputs`` (n, ONBOARD_INPUTS.size, or the
        chain's inputs) in Python; (n, ONBOARD_OUTPUTS.size). With the MPC its a_PC is
        zero here (the MPC is C only)."""
        fn = self.step_function()
        s = self.initial_state.copy()
        out = np.empty((inputs.shape[0], ONBOARD_OUTPUTS.size))
        for k, row in enumerate(inputs):
            s_next, y = fn(s, row[:ONBOARD_INPUTS.size])
            s = np.array(s_next).ravel()
            out[k] = np.array(y).ravel()
        return out


def _plugin(kind: str, name: str) -> Plugin:
    plugin = registry.lookup(kind, name)
    label = "estimation.estimator" if kind == "estimator" else "payload_control.controller"
    if plugin.component is None or plugin.periodic is not None:
        exportable = [n for n in registry.names(kind)
                      if (p := registry.lookup(kind, n)).component is not None
                      and p.periodic is None]  # fmt: skip
        if kind == "payload_controller" and onboard_mpc.MPC_NAME not in exportable:
            exportable.append(onboard_mpc.MPC_NAME)
        what = ("a plain-Python plug-in with no CasADi component" if plugin.component is None
                else "a plug-in whose periodic part (its solve) runs in Python")
        raise ParameterError(f"{label} = {name!r}: {what}, so it cannot be exported as C; "
                             f"export with one of {', '.join(exportable)}")  # fmt: skip
    return plugin


def _check_depends(comp: Component, out: str, allowed, label: str) -> None:
    """Raise unless output ``out`` of ``comp`` depends only on the ``allowed`` inputs."""
    u = ca.SX.sym("u", comp.inputs.size)
    s = ca.SX.sym("s", comp.state.size)
    p = ca.SX.sym("p", comp.params.size)
    y = comp.function(s, u, p)[1][comp.outputs[out]]
    bad = [name for name, sl in comp.inputs.slices.items() if name not in allowed
           and ca.depends_on(y, u[sl])]  # fmt: skip
    if bad:
        raise ParameterError(f"{label}: agent 1's output reads {', '.join(bad)}, which agent 1 "
                             "does not have on board; it cannot be exported")  # fmt: skip


def build_chain(scenario: Scenario, *, gains: CascadeGains | None = None,
                duration_s: float | None = None) -> OnboardChain:  # fmt: skip
    """The chain for ``scenario``'s estimator and payload controller (ParameterError for
    one that has no CasADi component and is not the transport MPC, or that reads what
    agent 1 does not have, e.g. ``ideal``)."""
    est_name = scenario.estimation.estimator
    pc_name = scenario.payload_control.controller
    _plugin("estimator", est_name)  # exportable: a CasADi component (before any build)
    with_mpc = onboard_mpc.is_mpc(scenario)
    if not with_mpc:
        _plugin("payload_controller", pc_name)
    run = prepare_run(scenario, gains=gains or CascadeGains(), duration_s=duration_s,
                      payload_controller=onboard_mpc.python_plugin(scenario) if with_mpc
                      else None)  # fmt: skip
    mpc = onboard_mpc.swing_mpc_of(run) if with_mpc else None
    fs, ctx = run.software, run.context
    c = fs.components
    est, pc = c["est"], c.get("pc")
    _check_estimator(est, f"estimation.estimator = {est_name!r}")
    if pc is not None:
        _check_depends(pc, "a_pc_1", _PC_OWN_SHARE,
                       f"payload_control.controller = {pc_name!r}")
    delay = delay_line_component("delay_own1_onboard", DELAY_OWN1_ONBOARD.size,
                                 fs.delay_ticks)  # fmt: skip
    pc_state = pc.state.prefixed("pc.") if pc is not None else Layout.of()
    state = (_OWN_STATE + delay.state.prefixed("dl_own1.") + est.state.prefixed("est.")
             + pc_state + c["mass"].state.prefixed("mass."))  # fmt: skip
    params = Layout.of(*[(n, fs.params.width(n)) for n in _SWITCHES]) + Layout.of(
        *[f for prefix in _PARAM_PREFIXES for f in fs.params.fields
          if f[0].startswith(prefix + ".")])  # fmt: skip
    component = Component.define("onboard_chain", state=state, inputs=ONBOARD_INPUTS,
                                 outputs=ONBOARD_OUTPUTS, params=params,
                                 body=_body(c, delay, state, params))  # fmt: skip
    p_vec = np.concatenate([run.parameters[fs.params[n]] for n in params.names])
    s_all = fs.state.split(run.initial_state[fs.plant_side.size:])
    values = {"started": 0.0, "eta_prev_rad": np.zeros(3), "u_hat_1": s_all["u_hat_1"],
              "dl_own1.first": s_all["dl_own1.first"]}
    values |= {n: s_all[n] for n in state.names if n.split(".")[0] in ("est", "pc", "mass")}
    s0 = state.pack(values, default=0.0)
    return OnboardChain(component, p_vec, s0, est_name, pc_name, ctx, mpc)


def _check_estimator(est: Component, label: str) -> None:
    u = ca.SX.sym("u", est.inputs.size)
    s = ca.SX.sym("s", est.state.size)
    p = ca.SX.sym("p", est.params.size)
    s_next, y = est.function(s, u, p)
    sl = est.inputs["swing_true"]
    if ca.depends_on(ca.vertcat(s_next, y), u[sl]):
        raise ParameterError(f"{label}: it reads the simulation's true swing (swing_true), "
                             "which no flight computer has; it cannot be exported")


def _body(c: dict[str, Component], delay: Component, S: Layout, P: Layout):
    est, pc, eq38, recon, mass = c["est"], c.get("pc"), c["eq38"], c["recon"], c["mass"]

    def body(s, u, p):
        s_col, p_col = stack(S, s), stack(P, p)

        def block(layout, col, prefix):
            sl = [v for n, v in layout.slices.items() if n.startswith(prefix + ".")]
            return col[sl[0].start: sl[-1].stop] if sl else ca.SX(0, 1)

        def state(prefix):
            return block(S, s_col, prefix)

        def param(prefix):
            return block(P, p_col, prefix)

        # the end of the previous tick: after its cascade (the simulation's _command)
        started = s["started"]
        _, rec = recon.apply(ca.SX(0, 1), {"eta_rad": s["eta_prev_rad"],
                                           "thrust_n": u["thrust_prev_n"],
                                           "a_vc_i_m_s2": u["a_vc_i_prev_ned_m_s2"]},
                             param("recon"))  # fmt: skip
        mass_next, _ = mass.apply(state("mass"), {"eta_rad": s["eta_prev_rad"],
                                                  "f_d_ned_n": rec["f_d_ned_n"]},
                                  param("mass"))  # fmt: skip
        u_hat_1 = ca.if_else(started, rec["u_hat_ned_n"], s["u_hat_1"])
        mass_state = ca.if_else(started, mass_next, state("mass"))
        # this tick: _sense (agent 1's part), _estimate, agent 1's share of _control
        a1_ned = own_acceleration_ned(u["eta_rad"], u["f_b_m_s2"], p["g_fc"])
        kept = stack(DELAY_OWN1_ONBOARD, {"a_1": a1_ned, "r_1": u["r_ned_m"], "u_hat_1": u_hat_1})
        dl_next, own = delay.apply(state("dl_own1"), {"value": kept}, ca.SX(0, 1))
        own_d = DELAY_OWN1_ONBOARD.split(own["value"])
        a1_d, r1_d, u1_d = own_d["a_1"], own_d["r_1"], own_d["u_hat_1"]
        u_both = stack(per_agent(3), {"agent_1": u1_d, "agent_2": u["u2_rx_ned_n"]})
        _, z = eq38.apply(ca.SX(0, 1), {"a1_ned_m_s2": a1_d, "r1_ned_m": r1_d,
                                        "r2_ned_m": u["r2_rx_ned_m"], "u_ned_n": u_both},
                          param("eq38"))  # fmt: skip
        est_in = {"t_s": u["t_s"], "z_rad": z["z_rad"], "u_ned_n": u_both,
                  "a1_ned_m_s2": a1_d, "r1_ned_m": r1_d, "r2_ned_m": u["r2_rx_ned_m"],
                  "swing_true": ca.SX.zeros(2)}  # fmt: skip
        est_next, est_out = est.apply(state("est"), est_in, param("est"))
        has = p["has_estimator"]
        est_state = ca.if_else(has, est_next, state("est"))
        x_hat = ca.if_else(has, est_out["x_hat"], ca.SX.zeros(2))
        trace_e = ca.if_else(has, est_out["trace_E"], ca.SX(math.nan))
        parts = [("dl_own1", delay, dl_next), ("est", est, est_state),
                 ("mass", mass, mass_state)]  # fmt: skip
        a_pc = ca.SX.zeros(3)  # without a pc component: the MPC's, in C after this part
        if pc is not None:
            pc_in = {n: ca.SX.zeros(w) for n, w in PAYLOAD_CONTROL_INPUTS.fields}
            pc_in |= {"t_s": u["t_s"], "x_hat_1": x_hat, "r1_1": u["r_ned_m"],
                      "r2_1": u["r2_rx_ned_m"]}  # fmt: skip
            pc_next, pc_out = pc.apply(state("pc"), pc_in, param("pc"))
            on = p["pc_on"]
            parts.append(("pc", pc, ca.if_else(on, pc_next, state("pc"))))
            a_pc = ca.if_else(on, pc_out["a_pc_1"], ca.SX.zeros(3))
        s_next = {"started": ca.SX(1.0), "eta_prev_rad": u["eta_rad"], "u_hat_1": u_hat_1}
        for prefix, comp, col in parts:
            s_next |= {f"{prefix}.{n}": col[sl] for n, sl in comp.state.slices.items()}
        swing = SWING_LAYOUT.split(x_hat)
        y = {"zeta_hat_rad": swing["zeta"], "zeta_dot_hat_rad_s": swing["zeta_dot"],
             "trace_E": trace_e,
             "zeta_m_rad": ca.if_else(has, z["z_rad"], ca.SX(math.nan)),
             "a_pc_ned_m_s2": a_pc, "u_hat_prev_ned_n": u_hat_1,
             "mass_estimate_prev_kg": mass.state.split(mass_state)["mass_lp_kg"]}
        return s_next, y

    return body


def replay_inputs(series: dict, record=None) -> np.ndarray:
    """(n, ONBOARD_INPUTS.size): the chain's inputs at each tick of a logged run
    (``series`` of :class:`~slungload.sim.runner.RunResult` or a ``series-pc-*.npz``);
    the cascade's outputs are the previous row's (zeros on the first, unused). With an
    MPC run's ``record`` (:class:`~slungload.onboard.mpc.MPCRecord`) the MPC's extra
    inputs follow (the set points it was given)."""
    n = np.asarray(series["t_s"]).size

    def prev(name, width):
        col = np.asarray(series[name], float).reshape(n, width)
        return np.vstack([np.zeros((1, width)), col[:-1]])

    cols = {"t_s": series["t_s"], "eta_rad": series["onboard_eta_1_rad"],
            "f_b_m_s2": series["onboard_f_1_b_m_s2"], "r_ned_m": series["onboard_r_1_ned_m"],
            "r2_rx_ned_m": series["onboard_r2_rx_ned_m"],
            "u2_rx_ned_n": series["onboard_u2_rx_ned_n"],
            "thrust_prev_n": prev("onboard_thrust_1_n", 1),
            "a_vc_i_prev_ned_m_s2": prev("onboard_a_vc_i_1_ned_m_s2", 3)}
    layout = ONBOARD_INPUTS
    if record is not None:
        cols |= {"r_sp_1_ned_m": record.r_sp_1, "r_sp_2_ned_m": record.r_sp_2}
        layout = layout + onboard_mpc.MPC_EXTRA_INPUTS
    return np.hstack([np.asarray(cols[name], float).reshape(n, w)
                      for name, w in layout.fields])  # fmt: skip


def expected_outputs(series: dict, record=None) -> np.ndarray:
    """(n, ONBOARD_OUTPUTS.size): what the simulation logged for the chain's outputs at
    each call (the previous tick's u^_1 and mass estimate: NaN on the first row, and
    u^_1 there is the initial u_bar_1, which the log does not hold). With an MPC run's
    ``record`` the MPC's extra outputs follow (agent 2's a_PC, the iterations of each
    solve)."""
    n = np.asarray(series["t_s"]).size

    def prev(name, width):
        col = np.asarray(series[name], float).reshape(n, width)
        return np.vstack([np.full((1, width), np.nan), col[:-1]])

    cols = {"zeta_hat_rad": series["zeta_hat_rad"],
            "zeta_dot_hat_rad_s": series["zeta_dot_hat_rad_s"], "trace_E": series["trace_E"],
            "zeta_m_rad": series["zeta_m_rad"], "a_pc_ned_m_s2": series["a_pc_1_ned_m_s2"],
            "u_hat_prev_ned_n": prev("u_hat_1_n", 3),
            "mass_estimate_prev_kg": prev("mass_paper_kg", 1)}  # the chain has Theorem 1 only
    layout = ONBOARD_OUTPUTS
    if record is not None:
        iterations = np.zeros(n)
        iterations[record.solve_ticks] = record.iterations
        cols |= {"a_pc_2_ned_m_s2": record.a_pc_2, "mpc_block_1_m_s2": record.block_1,
                 "mpc_iterations": iterations}
        layout = layout + onboard_mpc.MPC_EXTRA_OUTPUTS
    return np.hstack([np.asarray(cols[name], float).reshape(n, w)
                      for name, w in layout.fields])  # fmt: skip
