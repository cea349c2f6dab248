"""Injected set-point disturbances (Case 3's a_sp^(D) of agent 1, 30 <= t <= 31 s).

Each disturbance adds a constant acceleration (NED m/s^2) to one agent's Eq. 43 over a
closed time window. :func:`disturbance_component` is their sum per agent as the flight
software's component, windows and accelerations its parameters (up to
:data:`MAX_DISTURBANCES`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout

__all__ = ["MAX_DISTURBANCES", "disturbance_component", "disturbance_parameters"]

MAX_DISTURBANCES = 4
"""Disturbances the compiled tick takes (more: a larger build)."""


def _body(_s, u, p):
    t = u["t_s"]
    out = {}
    for agent in (1, 2):
        total = None
        for j in range(MAX_DISTURBANCES):
            on = ca.logic_and(ca.logic_and(p[f"agent{agent}"][j] != 0, t >= p["start_s"][j]),
                              t <= p["end_s"][j])  # fmt: skip
            term = ca.if_else(on, p["a_ned_m_s2"][3 * j : 3 * j + 3], ca.SX.zeros(3))
            total = term if total is None else total + term
        out[f"a_{agent}"] = total
    return {}, out


def disturbance_component() -> Component:
    """Input ``t_s``; outputs ``a_1``, ``a_2`` (NED m/s^2)."""
    return Component.define(
        "disturbance", state=Layout(), inputs=Layout.of(("t_s", 1)),
        outputs=Layout.of(("a_1", 3), ("a_2", 3)),
        params=Layout.of(("agent1", MAX_DISTURBANCES), ("agent2", MAX_DISTURBANCES),
                         ("start_s", MAX_DISTURBANCES), ("end_s", MAX_DISTURBANCES),
                         ("a_ned_m_s2", 3 * MAX_DISTURBANCES)), body=_body)  # fmt: skip


def disturbance_parameters(disturbances) -> dict[str, np.ndarray]:
    """Parameters for a scenario's ``disturbances`` (``agent``, ``t_start_s``, ``t_end_s``,
    ``a_ned_m_s2``); unused slots never switch on."""
    if len(disturbances) > MAX_DISTURBANCES:
        raise ValueError(f"{len(disturbances)} disturbances: the compiled tick takes at most "
                         f"{MAX_DISTURBANCES}")  # fmt: skip
    start = np.full(MAX_DISTURBANCES, np.inf)
    end = np.full(MAX_DISTURBANCES, -np.inf)
    agent = np.zeros((2, MAX_DISTURBANCES))
    acc = np.zeros((MAX_DISTURBANCES, 3))
    for j, d in enumerate(disturbances):
        start[j], end[j], acc[j] = d.t_start_s, d.t_end_s, d.a_ned_m_s2
        agent[d.agent - 1, j] = 1.0
    return {"agent1": agent[0], "agent2": agent[1], "start_s": start, "end_s": end,
            "a_ned_m_s2": acc.ravel()}
