"""The payload MPC's ticks between its solves, as a CasADi component of the flight software.

Between two solves the MPC (:class:`~slungload.control.swing_mpc.SwingMPC`) only applies
the plan it holds: agent 1 its first block, agent 2 the block that reached it over the t_d
link (the last solve's from d ticks after that solve on, the one before until then). In
``transport`` mode each agent sends the a_PC that puts its set point on the planned one
(the planned set-point velocity, its norm clipped below the generator's speed limit),
and with the ``feedforward`` law it follows its set point through what it added
(:meth:`SwingMPC._apply`, the same arithmetic). This component is that part, compiled
into the tick; the solve itself (observer, QP, embedded OSQP) runs at the solve ticks and
writes the new blocks into this component's state (:meth:`SwingMPC.solve_at`).

State (NED): ``sp_r_1``, ``sp_r_2`` (m), ``sp_v_1``, ``sp_v_2`` (m/s): each agent's set
point after the last tick and its velocity; ``u_1``: agent 1's block, ``u2_new``: agent
2's block from the last solve, ``u2_old``: from the one before (m/s^2, horizontal).
Parameters: ``dt_s`` (s), ``speed_limit_m_s`` (the set-point speed bound, m/s; a large
number for none), ``every`` (solve period, ticks), ``delay`` (t_d in ticks),
``transport`` and ``feedforward`` (0/1).
"""

from __future__ import annotations

import casadi as ca

from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.core.component import Component
from slungload.core.layout import Layout

__all__ = ["MPC_STATE", "MPC_PARAMS", "mpc_component"]

MPC_STATE = Layout.of(("sp_r_1", 3), ("sp_v_1", 3), ("sp_r_2", 3), ("sp_v_2", 3), ("u_1", 2),
                      ("u2_new", 2), ("u2_old", 2))
MPC_PARAMS = Layout.of(("dt_s", 1), ("speed_limit_m_s", 1), ("every", 1), ("delay", 1),
                       ("transport", 1), ("feedforward", 1))


def _apply(u, r_sp_in, r_old, v_old, p):
    """One agent's a_PC (3,) and its set point and velocity after this tick."""
    dt, limit = p["dt_s"], p["speed_limit_m_s"]
    vx, vy = v_old[0] + u[0] * dt, v_old[1] + u[1] * dt
    speed = ca.hypot(vx, vy)
    clip = speed > limit  # never into the generator's own speed clip
    vx = ca.if_else(clip, vx * limit / speed, vx)
    vy = ca.if_else(clip, vy * limit / speed, vy)
    rx, ry, rz = r_sp_in[0], r_sp_in[1], r_sp_in[2]
    tr = p["transport"]
    ax = ca.if_else(tr, (r_old[0] + vx * dt - rx) / (dt * dt), u[0])
    ay = ca.if_else(tr, (r_old[1] + vy * dt - ry) / (dt * dt), u[1])
    ff = p["feedforward"]
    rx = ca.if_else(ff, rx + ax * dt * dt, rx)
    ry = ca.if_else(ff, ry + ay * dt * dt, ry)
    v_new = ca.vertcat((rx - r_old[0]) / dt, (ry - r_old[1]) / dt, (rz - r_old[2]) / dt)
    return ca.vertcat(ax, ay, 0.0), ca.vertcat(rx, ry, rz), v_new


def _body(s, u, p):
    dt, every = p["dt_s"], p["every"]
    k = ca.floor(u["t_s"] / dt + 0.5)  # this tick's index
    phase = k - every * ca.floor(k / every)  # ticks since the last solve
    u2 = ca.if_else(phase >= p["delay"], s["u2_new"], s["u2_old"])
    a1, r1, v1 = _apply(s["u_1"], u["r_sp_1"], s["sp_r_1"], s["sp_v_1"], p)
    a2, r2, v2 = _apply(u2, u["r_sp_2"], s["sp_r_2"], s["sp_v_2"], p)
    state = {"sp_r_1": r1, "sp_v_1": v1, "sp_r_2": r2, "sp_v_2": v2, "u_1": s["u_1"],
             "u2_new": s["u2_new"], "u2_old": s["u2_old"]}
    return state, {"a_pc_1": a1, "a_pc_2": a2}


def mpc_component() -> Component:
    """The MPC's per-tick part (module docstring), both agents in one step."""
    return Component.define("payload_mpc", state=MPC_STATE, inputs=PAYLOAD_CONTROL_INPUTS,
                            outputs=PAYLOAD_CONTROL_OUTPUTS, params=MPC_PARAMS, body=_body)
