"""The paper's PD payload controller (Eq. 47): a_PC = (k_p zeta + k_d zeta_dot) x_H.

The same horizontal acceleration offset for both agents (NED m/s^2), along
x_H(r1, r2) of Eq. 3 built from the exchanged positions, from the swing estimate
(zeta rad, zeta_dot rad/s). Defaults k_p = 9 m/(rad s^2), k_d = 2 m/(rad s).
:data:`PD_PLUGIN` is the flight software's form (the payload-controller protocol of
:mod:`slungload.control.interface`), each agent on what it knows.
"""

from __future__ import annotations

from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.model.pointmass import x_h

__all__ = ["payload_pd", "both_agents", "pd_component", "PD_PLUGIN"]


def payload_pd(zeta_rad, zeta_dot_rad_s, r1_ned_m, r2_ned_m, k_p: float = 9.0,
               k_d: float = 2.0):  # fmt: skip
    """a_PC of Eq. 47, NED m/s^2."""
    return (k_p * zeta_rad + k_d * zeta_dot_rad_s) * x_h(r1_ned_m, r2_ned_m)


def both_agents(u, k_p, k_d) -> dict:
    """Eq. 47 for both agents from the payload-controller protocol's inputs ``u``, each on
    its own swing estimate and positions: ``{"a_pc_1": ..., "a_pc_2": ...}`` (CasADi)."""
    x1, x2 = u["x_hat_1"], u["x_hat_2"]
    return {"a_pc_1": payload_pd(x1[0], x1[1], u["r1_1"], u["r2_1"], k_p, k_d),
            "a_pc_2": payload_pd(x2[0], x2[1], u["r1_2"], u["r2_2"], k_p, k_d)}


def _body(_s, u, p):
    return {}, both_agents(u, p["k_p"], p["k_d"])


def pd_component() -> Component:
    """Eq. 47 for both agents; parameters ``k_p`` (m/(rad s^2)), ``k_d`` (m/(rad s))."""
    return Component.define("payload_pd", state=Layout(), inputs=PAYLOAD_CONTROL_INPUTS,
                            outputs=PAYLOAD_CONTROL_OUTPUTS,
                            params=Layout.of(("k_p", 1), ("k_d", 1)), body=_body)


def _parameters(context) -> dict:
    pc = context.scenario.payload_control
    return {"k_p": pc.k_p_m_rad_s2, "k_d": pc.k_d_m_rad_s}


PD_PLUGIN = Plugin("pd", "payload_controller", "the paper's PD law (Eq. 47)",
                   component=pd_component, parameters=_parameters)
