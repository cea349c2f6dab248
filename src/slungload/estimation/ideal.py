"""The ideal estimator: the true swing, as late as the real estimators' data.

Not an on-board algorithm: it returns the simulation's true [zeta, zeta_dot] at the time
of the data the estimator receives (t_d old), with no noise. It bounds what a perfect
filter could give a payload controller, and it is the swing the linearised closed-loop
analysis feeds back (:mod:`slungload.analysis.closed_loop`).
"""

from __future__ import annotations

import math

import casadi as ca

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.estimation.interface import ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS

__all__ = ["IDEAL_PLUGIN", "ideal_component"]


def ideal_component() -> Component:
    """x_hat = the input ``swing_true``; trace_E NaN. No state, no parameters."""
    return Component.define(
        "ideal", state=Layout(), inputs=ESTIMATOR_INPUTS, outputs=ESTIMATOR_OUTPUTS,
        params=Layout(),
        body=lambda _s, u, _p: ({}, {"x_hat": u["swing_true"], "trace_E": ca.SX(math.nan)}))


IDEAL_PLUGIN = Plugin("ideal", "estimator", "the true swing t_d late (simulation only: a "
                      "bound for comparisons)", component=ideal_component)
