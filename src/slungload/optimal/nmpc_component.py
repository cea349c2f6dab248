"""The nonlinear MPC's ticks between its solves, as a CasADi component of the flight software.

Between two solves the ``nmpc`` controller (:class:`~slungload.optimal.nmpc.NmpcController`)
only places each agent's set point on the plan it holds: the midpoint's planned position
``nmpc.lead_s`` ahead, less the reference's smoothed distance over the lead, plus the
agent's offset in the formation, through
:func:`~slungload.optimal.controller.place_setpoint` (the step from the last set point
shortened to the set-point speed limit). Agent 1 follows the last solve's plan, agent 2 the
one that reached it over the t_d link (the last solve's from d ticks after that solve on,
the one before until then). This component is that part, compiled into the tick; the
solve itself runs at the solve ticks and writes the new plan into this component's state
(:meth:`NmpcController.solve_at`).

The plans are tables of the midpoint's planned horizontal position at the ticks to come
(NED m; row 0: this tick's), each shifted on by one row a tick, so the component reads
their first row; likewise the reference's velocity. A table holds :data:`PLAN_ROWS` rows:
a run needs the solve period plus the link delay, in ticks, below that.

State (NED, horizontal): ``sp_1``, ``sp_2`` (m): each agent's set point after the last
tick; ``lead_off`` (m): the reference's smoothed distance over the lead; ``plan_new``:
the last solve's plan, ``plan_old``: the one before (m, row after row); ``v_ref``: the
reference's velocity at the ticks to come (m/s). Parameters: ``dt_s`` (s),
``speed_limit_m_s`` (m/s), ``every`` (solve period, ticks), ``delay`` (t_d, ticks),
``lead_dt_s`` (the lead, s, a whole number of ticks), ``smoothing`` (the lead offset's
smoothing per tick, 0-1), ``offset_1``, ``offset_2`` (each agent from the midpoint, m).
"""

from __future__ import annotations

import casadi as ca

from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.core.component import Component
from slungload.core.layout import Layout

__all__ = ["NMPC_STATE", "NMPC_PARAMS", "PLAN_ROWS", "nmpc_component"]

PLAN_ROWS = 128
"""Rows (ticks) of each table in the component's state."""
NMPC_STATE = Layout.of(("sp_1", 2), ("sp_2", 2), ("lead_off", 2), ("plan_new", 2 * PLAN_ROWS),
                       ("plan_old", 2 * PLAN_ROWS), ("v_ref", 2 * PLAN_ROWS))
NMPC_PARAMS = Layout.of(("dt_s", 1), ("speed_limit_m_s", 1), ("every", 1), ("delay", 1),
                        ("lead_dt_s", 1), ("smoothing", 1), ("offset_1", 2), ("offset_2", 2))


def _place(target, previous, r_sp, dt, limit):
    """:func:`~slungload.optimal.controller.place_setpoint`'s arithmetic: (a_PC (3,), the
    set point after this tick (2,))."""
    step = target - previous
    speed = ca.hypot(step[0], step[1]) / dt
    clipped = previous + step * (limit / speed)
    target = ca.if_else(speed > limit, clipped, target)
    a = (target - r_sp[0:2]) / (dt * dt)
    return ca.vertcat(a[0], a[1], 0.0), target


def _shifted(table):
    """The table one row on (its last row kept: it is never read)."""
    return ca.vertcat(table[2:], table[-2:])


def _body(s, u, p):
    dt, every = p["dt_s"], p["every"]
    k = ca.floor(u["t_s"] / dt + 0.5)  # this tick's index
    phase = k - every * ca.floor(k / every)  # ticks since the last solve
    lead_m = p["lead_dt_s"] * s["v_ref"][0:2]
    lead_off = s["lead_off"] + p["smoothing"] * (lead_m - s["lead_off"])
    new, old = s["plan_new"][0:2], s["plan_old"][0:2]
    # agent 2 has the last solve's plan d ticks after it (and from the first solve on)
    seen = ca.logic_or(phase >= p["delay"], k < every)
    mid_2 = ca.if_else(seen, new, old)
    limit = p["speed_limit_m_s"]
    a1, sp_1 = _place((new - lead_off) + p["offset_1"], s["sp_1"], u["r_sp_1"], dt, limit)
    a2, sp_2 = _place((mid_2 - lead_off) + p["offset_2"], s["sp_2"], u["r_sp_2"], dt, limit)
    state = {"sp_1": sp_1, "sp_2": sp_2, "lead_off": lead_off,
             "plan_new": _shifted(s["plan_new"]), "plan_old": _shifted(s["plan_old"]),
             "v_ref": _shifted(s["v_ref"])}
    return state, {"a_pc_1": a1, "a_pc_2": a2}


def nmpc_component() -> Component:
    """The nonlinear MPC's per-tick part (module docstring), both agents in one step."""
    return Component.define("payload_nmpc", state=NMPC_STATE, inputs=PAYLOAD_CONTROL_INPUTS,
                            outputs=PAYLOAD_CONTROL_OUTPUTS, params=NMPC_PARAMS, body=_body)
