"""A toy payload controller: Eq. 47's rate term alone, with the sign that damps.

a_PC,i = -k_d zeta_dot x_H(r1, r2) (NED m/s^2), k_d the scenario's
``payload_control.k_d_m_rad_s``. Inside the PX4-style cascade the printed sign of Eq. 47's
k_d term removes damping from the swing and the reversed one adds it (the linearised
closed loop, :mod:`slungload.analysis.closed_loop`); this controller is that reversed term
on its own. It exists to show how a payload controller is added: one file, a registry
line, and it is compiled, stepped and linearised with the rest.
"""

from __future__ import annotations

from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.model.pointmass import x_h

__all__ = ["DAMPER_PLUGIN", "damper_component"]


def _body(_s, u, p):
    k = p["k_d"]
    return {}, {"a_pc_1": -k * u["x_hat_1"][1] * x_h(u["r1_1"], u["r2_1"]),
                "a_pc_2": -k * u["x_hat_2"][1] * x_h(u["r1_2"], u["r2_2"])}


def damper_component() -> Component:
    """The damper for both agents; parameter ``k_d`` (m/(rad s))."""
    return Component.define("payload_damper", state=Layout(), inputs=PAYLOAD_CONTROL_INPUTS,
                            outputs=PAYLOAD_CONTROL_OUTPUTS, params=Layout.of(("k_d", 1)),
                            body=_body)


DAMPER_PLUGIN = Plugin(
    "damper", "payload_controller", "toy: -k_d zeta_dot x_H (Eq. 47's rate term, reversed)",
    component=damper_component,
    parameters=lambda context: {"k_d": context.scenario.payload_control.k_d_m_rad_s})
