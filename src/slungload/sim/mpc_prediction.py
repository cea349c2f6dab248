"""The swing MPC's prediction model: the flight software's tick, linearised, with a_PC in.

:func:`prediction_for` linearises the closed loop of one 100 Hz tick
(:func:`slungload.sim.linear_tick.build_closed_loop`: plant, delay lines, the ``ideal``
estimator, set-point generators, cascades; nothing re-implemented) at the hover of the
scenario's formation, with payload control on under the run's law (``paper``: a_PC added
to Eq. 43; ``feedforward``: a_PC through each agent's set-point generator) and Eq. 47's
gains at zero, so that the only payload-control action is the MPC's input
u = [a_pc_1x, a_pc_1y, a_pc_2x, a_pc_2y] (NED m/s^2). A = dX_next/dX over the active
states, B = dX_next/du at the fixed point; the output rows (zeta, positions, velocities,
set points, tilt) are Jacobians of the same loop state.

The set-point generators are linearised with a vanishing bandwidth (1e-6 rad/s): in the
model each agent's set point is a double integrator of what the MPC feeds it (``feedforward``)
or runs on at its present velocity (``paper``). The MPC reads the generators' actual
state each tick, and in transport mode cancels the generator's own pull towards the
reference (:mod:`slungload.control.swing_mpc`), so the model's generator is the one flown.

The model is built on board knowledge (:mod:`slungload.sim.onboard_model`): the on-board
payload mass (known, or the prior; never the true one), the nominal cable length, the
mass fed forward; it is memoised per process (building it costs a few seconds: the tick
and its Jacobians).
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np

from slungload.control.swing_mpc import PredictionModel
from slungload.core.cache import BoundedCache
from slungload.model.rotation import quat_to_dcm
from slungload.params import ParameterError
from slungload.sim.linear_tick import build_closed_loop, equilibrium, law_parameters
from slungload.sim.onboard_model import OnboardModel

__all__ = ["prediction_for", "GENERATOR_BANDWIDTH_RAD_S"]

GENERATOR_BANDWIDTH_RAD_S = 1e-6
"""Bandwidth of the set-point generators in the linearised tick (a double integrator)."""

_MODELS: BoundedCache[PredictionModel] = BoundedCache("swing-MPC prediction models", 8)


def _rows(loop, x_eq: np.ndarray) -> dict[str, np.ndarray]:
    """Output name -> (k, n_active) Jacobian rows and their values at the fixed point."""
    X = ca.MX.sym("X", loop.size)
    xs = loop.slices["plant"]
    xp = X[xs]
    outs = {"zeta": loop.swing(X)}
    for i in (1, 2):
        sl = loop.plant.vehicle_slices(i)
        outs[f"r{i}"] = xp[sl["r"]]
        outs[f"v{i}"] = xp[sl["v"]]
        outs[f"tilt{i}"] = quat_to_dcm(xp[sl["q"]])[0:2, 2]  # -thrust axis, horizontal
        outs[f"sp{i}_r"] = X[loop.slices[f"smoother_{i}.r"]]
        outs[f"sp{i}_v"] = X[loop.slices[f"smoother_{i}.v"]]
    outs["vl"] = xp[loop.plant.payload_v]  # the payload's velocity (where a force on it enters)
    act = loop.active
    names = list(outs)
    fn = ca.Function("mpc_outputs", [X], [ca.jacobian(outs[n], X) for n in names]
                     + [outs[n] for n in names])  # fmt: skip
    res = fn(x_eq)
    rows = {n: np.array(res[j])[:, act] for j, n in enumerate(names)}
    values = {n: np.array(res[len(names) + j]).ravel() for j, n in enumerate(names)}
    return rows, values


def prediction_for(onboard: OnboardModel, gains, law: str) -> PredictionModel:
    """The prediction model at the :class:`~slungload.sim.onboard_model.OnboardModel`
    ``onboard`` (its system with the on-board payload mass, the known one or else the
    prior, and the on-board cable length; formation, hover altitude, link delay, tick),
    cascade ``gains`` and PC ``law`` (``"paper"`` or ``"feedforward"``), memoised."""
    if law not in ("paper", "feedforward"):
        raise ParameterError(f"pc_law = {law!r}: the swing MPC predicts 'paper' or "
                             "'feedforward'")  # fmt: skip
    m_onboard = onboard.require_payload_mass("the swing MPC's prediction model")
    system = onboard.system
    r_mid = np.array(onboard.hover_ned_m, float)
    r_mid[:2] = 0.0  # horizontal position does not enter the (windless) linearisation
    gamma_bar = np.asarray(onboard.gamma_bar_m, float)
    d, dt = onboard.delay_ticks, onboard.dt_s
    key = json.dumps([system.model_dump(mode="json"), gains.model_dump(mode="json"), law,
                      r_mid.tolist(), gamma_bar.tolist(), d, dt, float(m_onboard)])
    return _MODELS.get_or_make(key, lambda: _build(system, gains, law, r_mid, gamma_bar, d,
                                                   dt, float(m_onboard)))


def _build(system, gains, law, r_mid, gamma_bar, d, dt, m_onboard) -> PredictionModel:
    loop = build_closed_loop(gamma_bar, gains, d, GENERATOR_BANDWIDTH_RAD_S, system, r_mid,
                             feedforward_payload_kg=m_onboard, dt_s=dt)  # fmt: skip
    theta = law_parameters(law, 0.0, 0.0)
    x_eq, res = equilibrium(loop, theta)
    if not res < 1e-8:
        raise RuntimeError(f"swing MPC: the linearised tick has no fixed point (residual "
                           f"{res:.3g})")  # fmt: skip
    act = loop.active
    a = np.array(loop.jacobian(x_eq, theta))[np.ix_(act, act)]
    b6 = np.array(loop.input_jacobian(x_eq, theta))[act]
    b = b6[:, [0, 1, 3, 4]]
    rows, values = _rows(loop, x_eq)
    offsets = {1: 0.5 * gamma_bar, 2: -0.5 * gamma_bar}  # d_bar_i (FormationSpec.offset_m)
    return PredictionModel(A=a, B=b, rows=rows, values=values, dt_s=dt, delay_ticks=d,
                           law=law, origin_ned_m=r_mid.copy(), offsets_ned_m=offsets,
                           gamma_bar_m=gamma_bar.copy())  # fmt: skip
