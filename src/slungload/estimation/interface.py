"""What a swing estimator receives and returns each 100 Hz tick (the plug-in protocol).

Agent 1 runs the estimator on data that reach it t_d late (its own, delayed to match
agent 2's, and agent 2's as received). Its inputs, :data:`ESTIMATOR_INPUTS`:

- ``t_s``: the flight computer's time, s;
- ``z_rad``: Eq. 38's swing measurement zeta_m from the fields below, rad;
- ``u_ned_n``: the reconstructed input forces [u^_1; u^_2] (Sec. 4.3), NED N;
- ``a1_ned_m_s2``: agent 1's acceleration (accelerometer rotated to NED, gravity added);
- ``r1_ned_m``, ``r2_ned_m``: both positions, NED m;
- ``swing_true``: the simulation's true [zeta (rad), zeta_dot (rad/s)] at the same
  (delayed) time. Not on board: only the ``ideal`` estimator, a bound for comparisons,
  reads it.

Its outputs, :data:`ESTIMATOR_OUTPUTS`: ``x_hat`` = [zeta, zeta_dot] (rad, rad/s) and
``trace_E`` (the trace of its posterior covariance, NaN where it has none).

A compiled estimator is a :class:`~slungload.core.component.Component` with these input
and output layouts; a plain-Python one implements :class:`Estimator`. Either is
registered by name in :mod:`slungload.sim.registry`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from slungload.core.layout import Layout

__all__ = ["ESTIMATOR_INPUTS", "ESTIMATOR_OUTPUTS", "Estimator"]

ESTIMATOR_INPUTS = Layout.of(("t_s", 1), ("z_rad", 1), ("u_ned_n", 6), ("a1_ned_m_s2", 3),
                             ("r1_ned_m", 3), ("r2_ned_m", 3), ("swing_true", 2))
ESTIMATOR_OUTPUTS = Layout.of(("x_hat", 2), ("trace_E", 1))


@runtime_checkable
class Estimator(Protocol):
    """A plain-Python swing estimator, stepped once a tick on agent 1."""

    def reset(self, context) -> None:
        """Start a run; ``context`` is the run's :class:`~slungload.sim.context.RunContext`."""

    def step(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One tick: :data:`ESTIMATOR_INPUTS` in, ``x_hat`` (and optionally ``trace_E``) out."""
