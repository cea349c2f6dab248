"""The payload MPC's settings and run statistics (:mod:`slungload.control.swing_mpc`).

:class:`MPCSpec` is the scenario's ``[mpc]`` section: the mode (``transport``, the
default, or ``regulate``) and the settings both modes read (horizon, weights as Bryson
scales, bounds, OSQP settings) of :class:`~slungload.control.swing_mpc.SwingMPC`, with the
settings of one mode in its own table: ``[mpc.transport]`` (:class:`TransportSettings`,
read in transport only). ``regulate`` has no settings of its own. A flat ``[mpc]`` field
that belongs to a mode is an error naming where it moved (:data:`MOVED_FIELDS`): each
setting has one place, whichever mode the run flies. :class:`MPCStats` records the solves.

The short-horizon ``lq`` mode (a 20-state hand-made model of the cascade, re-solved every
tick) is retired: it measured worse than ``transport`` on the paper's cases (Case 2 t_m
31.7 s against 24.6 s) and duplicated what the flight software's own linearised tick
gives. ``mpc.mode = "lq"`` and its own fields (:data:`RETIRED_FIELDS`) are one-line errors
naming the replacement; ``docs/beyond-the-paper.md`` has the migration.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from slungload.params import NonNegative, Positive, Record

__all__ = ["MPCSpec", "TransportSettings", "MPCStats", "RETIRED_FIELDS", "MOVED_FIELDS",
           "N_INPUTS"]

N_INPUTS = 4  # a_PC,1x, a_PC,1y, a_PC,2x, a_PC,2y
RETIRED_FIELDS = ("horizon_steps", "model", "tilt_slack_weight", "tau_xy_s", "tau_z_s",
                  "sigma_force_n", "max_iter", "rho", "adaptive_rho")
"""``[mpc]`` fields of the retired ``lq`` mode: an error when given."""
MOVED_FIELDS = {"transport_accel_m_s2": "transport.closing_accel_m_s2"}
"""Flat ``[mpc]`` fields that moved into a mode's table: old name -> new dotted path under
``mpc``; an error naming the new place when given."""


class TransportSettings(Record):
    """``[mpc.transport]``: what only the ``transport`` mode reads.

    Attributes
    ----------
    closing_accel_m_s2 : the acceleration at which the QP's target path closes the set
        point's present offset from the reference path (the set points' own acceleration
        is bounded by ``mpc.a_max_m_s2``), m/s^2.
    """

    closing_accel_m_s2: Positive = 0.5


class MPCSpec(Record):
    """The payload MPC's mode, the settings both modes read (weights, horizon, bounds,
    solver) and each mode's own table.

    Weights are given as Bryson scales: a state or input at its scale costs 1 per tick
    (weight = 1 / scale^2); a scale of 0 ... is not allowed, use a large scale to drop a
    term. Units as the field names say.

    Attributes
    ----------
    mode : ``"transport"`` (default: plan the reference point's transfer, the set points
        themselves, with the ``feedforward`` PC law) or ``"regulate"`` (damp the swing
        about the flight software's set points, either law, the paper's by default).
        ``"lq"`` (the short-horizon MPC on a hand-made cascade model) is retired: an error
        naming its replacement.
    zeta_max_deg : swing limit |zeta| <= zeta_max of the long-horizon MPC, deg (soft,
        exact L1 penalty ``zeta_slack_weight`` per rad and point).
    horizon_s : its horizon, s (default 10 s, beyond one closed-loop swing period).
    n_blocks : its input blocks (move blocking) over the horizon.
    solve_every_ticks : it solves every this many ticks (the first block's length), which
        must exceed the link delay.
    point_every_s : spacing of its cost and swing-constraint points, s.
    hard_every_s : spacing of its tilt and set-point speed constraints, s.
    zeta_slack_weight : the swing limit's penalty per deg of excess and point (cost units:
        a state at its Bryson scale costs 1 per tick).
    swing_max_iter : OSQP iteration budget per solve: at the limit its iterate is used
        (counted as inexact); its ADMM step starts at 0.1 and adapts.
    zeta_scale_deg, zeta_dot_scale_deg_s : swing angle and rate scales.
    formation_scale_m : scale of the horizontal formation error (r1 - r2) - gamma_bar.
    tracking_scale_m : scale of each vehicle's horizontal offset from its set point.
    velocity_scale_m_s : scale of each vehicle's horizontal velocity error.
    accel_scale_m_s2 : scale of each a_PC component (the input weight).
    a_max_m_s2 : bound on each horizontal component of a_PC (box), m/s^2.
    tilt_max_deg : bound on each vehicle's predicted tilt (the thrust axis's horizontal
        components, |.| <= sin(tilt_max)), hard; the cascade's 35 deg stays its own.
    sigma_accel_m_s2 : process noise of the observer (vehicle accelerations), m/s^2.
    eps_abs, eps_rel : OSQP tolerances on the primal and dual residuals (a solve ends when
        both hold; OSQP's duality-gap test is not used).
    time_limit_s : OSQP time limit per solve, s (0: none).
    polishing : OSQP's solution polishing (off: it costs time; on for exact tests).
    transport : :class:`TransportSettings`, ``[mpc.transport]``, read in transport only
        (it may be given whatever the mode, so one file serves both).

    Every field above ``transport`` serves both modes. A flat field that moved into a
    mode's table (:data:`MOVED_FIELDS`) and the fields of the retired ``lq`` mode
    (:data:`RETIRED_FIELDS`) are errors naming the replacement.
    """

    mode: Literal["transport", "regulate"] = "transport"
    zeta_max_deg: Annotated[float, Field(gt=0.0, le=45.0)] = 2.5
    horizon_s: Annotated[float, Field(ge=1.0, le=30.0)] = 10.0
    n_blocks: Annotated[int, Field(ge=2, le=40)] = 8
    solve_every_ticks: Annotated[int, Field(ge=1, le=100)] = 20
    point_every_s: Annotated[float, Field(ge=0.05, le=2.0)] = 0.5
    hard_every_s: Annotated[float, Field(ge=0.05, le=5.0)] = 1.0
    zeta_slack_weight: Positive = 1.0e5
    swing_max_iter: Annotated[int, Field(ge=1)] = 100
    zeta_scale_deg: Positive = 1.0
    zeta_dot_scale_deg_s: Positive = 1.0
    formation_scale_m: Positive = 0.5
    tracking_scale_m: Positive = 2.0
    velocity_scale_m_s: Positive = 1.0
    accel_scale_m_s2: Positive = 0.5
    a_max_m_s2: Positive = 2.0
    tilt_max_deg: Annotated[float, Field(gt=0.0, lt=80.0)] = 30.0
    sigma_accel_m_s2: Positive = 0.5
    eps_abs: Positive = 1e-3
    eps_rel: Positive = 1e-3
    time_limit_s: NonNegative = 0.0
    polishing: bool = False
    transport: TransportSettings = TransportSettings()

    @model_validator(mode="before")
    @classmethod
    def _retired(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            return data
        if data.get("mode") == "lq":
            raise ValueError("mode = 'lq' is retired (the short-horizon MPC on a hand-made "
                             "cascade model); use 'transport' (the default, pc_law "
                             "'feedforward') or 'regulate' (either law), both on the "
                             "flight software's own linearised tick")
        moved = []
        for name in sorted(set(data) & set(MOVED_FIELDS)):
            table, key = MOVED_FIELDS[name].split(".", 1)
            moved.append(f"{name} has moved to mpc.{MOVED_FIELDS[name]} (field {key} of "
                         f"table [mpc.{table}]): a {table}-mode setting")
        if moved:
            raise ValueError("; ".join(moved))
        gone = sorted(set(data) & set(RETIRED_FIELDS))
        if gone:
            raise ValueError(f"{', '.join(gone)}: settings of the retired mode 'lq', no longer "
                             "read; remove them (the MPC's horizon is horizon_s, its solver "
                             "budget swing_max_iter)")
        return data


@dataclass
class MPCStats:
    """Per-tick records of a run: OSQP ``solve_time`` (s), wall time of the whole
    :meth:`~slungload.control.swing_mpc.SwingMPC.step` (s: both agents' shares, observer and
    QP), iterations, status,
    max tilt slack (m/s^2, force over m), fallbacks (tick indices), OSQP's bound excess
    before the clip (m/s^2) and the applied increments (m/s^2). In the compiled engine the
    MPC's ticks between solves run in C: ``call_s`` and ``u_applied`` stay empty (their
    summaries NaN; the run's log has a_PC,1)."""

    solve_s: list = field(default_factory=list)
    call_s: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    status: list = field(default_factory=list)
    slack_m_s2: list = field(default_factory=list)
    fallback_ticks: list = field(default_factory=list)
    bound_violation: list = field(default_factory=list)  # OSQP's |u| - a_max before the clip
    u_applied: list = field(default_factory=list)  # (4,) per tick: a_PC,1xy, a_PC,2xy

    def summary(self) -> dict:
        t = np.asarray(self.solve_s) * 1e3
        slack = np.asarray(self.slack_m_s2, float)
        slack = slack[np.isfinite(slack)]
        c = np.asarray(self.call_s) * 1e3
        u = np.asarray(self.u_applied).reshape(-1, N_INPUTS)

        def pct(x, p):
            return float(np.percentile(x, p)) if x.size else math.nan

        return {"ticks": len(self.solve_s), "fallbacks": len(self.fallback_ticks),
                "solve_ms": {"median": pct(t, 50), "p99": pct(t, 99),
                             "max": float(t.max()) if t.size else math.nan},
                "call_ms": {"median": pct(c, 50), "p99": pct(c, 99),
                            "max": float(c.max()) if c.size else math.nan},
                "iterations_median": pct(np.asarray(self.iterations), 50),
                "max_abs_a_pc_m_s2": float(np.abs(u).max()) if u.size else math.nan,
                "max_bound_violation_before_clip_m_s2": float(max(self.bound_violation,
                                                                  default=0.0)),
                "max_slack_m_s2": float(slack.max()) if slack.size else 0.0}  # fmt: skip
