"""What a payload controller receives and returns each 100 Hz tick (the plug-in protocol).

One call per tick serves both agents: each agent's share is computed from what that
agent knows. Inputs, :data:`PAYLOAD_CONTROL_INPUTS`:

- ``t_s``: time, s;
- ``x_hat_1``: agent 1's swing estimate [zeta, zeta_dot] (rad, rad/s), from data t_d old;
- ``r1_1``, ``r2_1``: agent 1's own position and agent 2's as received (t_d late), NED m;
- ``x_hat_2``: agent 2's copy of the estimate (another t_d later);
- ``r2_2``, ``r1_2``: agent 2's own position and agent 1's as received, NED m;
- ``r_sp_1``, ``r_sp_2``, ``v_sp``: the set points the cascades would track this tick
  without payload control (reference through the set-point generator, plus the formation
  offsets), NED m and m/s;
- ``r_ref``, ``v_ref``: the reference point r_r(t), v_r(t), NED m, m/s.

Outputs, :data:`PAYLOAD_CONTROL_OUTPUTS`: ``a_pc_1``, ``a_pc_2``, the accelerations Eq. 43
adds (NED m/s^2; with the ``feedforward`` law they pass through the set-point generator).

A compiled payload controller is a :class:`~slungload.core.component.Component` with
these layouts; a plain-Python one implements :class:`PayloadController`. Either is
registered by name in :mod:`slungload.sim.registry`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from slungload.core.layout import Layout

__all__ = ["PAYLOAD_CONTROL_INPUTS", "PAYLOAD_CONTROL_OUTPUTS", "PayloadController"]

PAYLOAD_CONTROL_INPUTS = Layout.of(
    ("t_s", 1), ("x_hat_1", 2), ("r1_1", 3), ("r2_1", 3), ("x_hat_2", 2), ("r2_2", 3),
    ("r1_2", 3), ("r_sp_1", 3), ("r_sp_2", 3), ("v_sp", 3), ("r_ref", 3), ("v_ref", 3))
PAYLOAD_CONTROL_OUTPUTS = Layout.of(("a_pc_1", 3), ("a_pc_2", 3))


@runtime_checkable
class PayloadController(Protocol):
    """A plain-Python payload controller, stepped once a tick for both agents."""

    def reset(self, context) -> None:
        """Start a run; ``context`` is the run's :class:`~slungload.sim.context.RunContext`."""

    def step(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One tick: :data:`PAYLOAD_CONTROL_INPUTS` in, ``a_pc_1``, ``a_pc_2`` out."""
