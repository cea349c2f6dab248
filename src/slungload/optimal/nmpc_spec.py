"""The nonlinear MPC's settings: the scenario's ``[nmpc]`` table (:class:`NMPCSpec`).

The ``nmpc`` payload controller (:mod:`slungload.optimal.nmpc`) plans the formation's
horizontal jerk on the point-mass model over ``horizon_s`` in intervals of ``interval_s``
(also its solve period), one SQP step per solve (:mod:`slungload.optimal.rti`). Its swing
limit is the scenario's ``mpc.zeta_max_deg`` (the one every payload controller and the
bound are judged at) times ``swing_fraction``; the vehicles' limits are the run's
(:func:`~slungload.optimal.limits.limits_for_run`).

Weights are Bryson scales: a quantity at its scale costs 1 per shooting node (weight
1 / scale^2).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from slungload.params import NonNegative, Positive, Record

__all__ = ["NMPCSpec"]


class NMPCSpec(Record):
    """Horizon, weights, limits and solver settings of the nonlinear MPC.

    Attributes
    ----------
    horizon_s : prediction horizon, s (a multiple of ``interval_s``).
    interval_s : shooting interval and solve period, s (a multiple of the run's tick).
    substeps : RK4 steps per interval.
    lead_s : the set points run this far ahead of the plan (the cascades' lag), s.
    swing_fraction : the plan's swing limit as a fraction of ``mpc.zeta_max_deg`` (the
        rigid-body loop flies more swing than the point-mass model predicts).
    position_scale_m : the midpoint's horizontal distance from the reference point, m.
    velocity_scale_m_s : its horizontal velocity error against the reference's, m/s.
    accel_scale_m_s2 : the formation's horizontal acceleration, m/s^2.
    jerk_scale_m_s3 : its horizontal jerk (the input), m/s^3.
    zeta_scale_deg, zeta_dot_scale_deg_s : the swing angle and rate.
    terminal_factor : the last node's weights are this many times a node's.
    zeta_slack_weight : the soft swing limit's exact L1 penalty per deg of excess and node.
    qp_max_iter : OSQP's iteration budget per solve (at the limit its iterate is used).
    eps_abs, eps_rel : OSQP tolerances.
    swing_feedback : how much of the measured swing's departure from the last plan's
        prediction the next plan starts from (1: the measurement; 0: the plan alone, open
        loop).
    rate_bias_tau_s : time constant of the slow mean of the measured rate's departure
        from the plan, s, taken off that departure before the blend (0: none). The
        estimate's rate carries the accelerometers' biases (Case 2's: about -0.05 deg/s
        at rest, none without them); a plan that kept damping it stopped short of its
        target. Long against the swing's period, so a swing still passes.
    compiled : compile the per-interval linearisation to C (seconds per problem, cached
        on disk); false runs it on CasADi's interpreter (several times slower per solve).
    closing : the plan's target: ``"none"``, the reference path; ``"offset"``, the linear
        transport MPC's: the reference plus the plan's present offset from it, closed along
        its direction at ``closing_accel_m_s2`` (m/s^2; None: the run's MPC_ACC_HOR) and at
        most the set-point speed limit less the reference's speed, but no less than
        ``closing_speed_min_m_s`` (m/s; at 0 an offset is held while the reference moves at
        the limit); ``"split"``, the offset's parts along and across the reference's
        velocity closed apart (along at the bare speed margin, held when there is none;
        across at least ``closing_speed_min_m_s``). The default is ``"split"`` at
        0.25 m/s^2, whose quasi-static swing (1.5 deg) stays inside the plan's 2 deg at
        the default swing limit: the cost alone closed a step across a moving reference
        with a 4-7 s time constant. A reference at rest is closed as by ``"offset"``.
    along_swing : add the payload's swing along the formation's axis to the model (a
        pendulum of its depth below the vehicles), its swing about the quasi-static angle
        costed at ``along_swing_scale_deg`` and ``along_swing_rate_scale_deg_s`` (deg,
        deg/s). On by default: without it the vehicles swing along a moving reference
        after a change of its speed (the rigid-body loop's heights give under the
        changing cable tensions), which the plan's rigid, level formation cannot see.
    """

    horizon_s: Annotated[float, Field(ge=1.0, le=30.0, allow_inf_nan=False)] = 10.0
    interval_s: Annotated[float, Field(ge=0.05, le=1.0, allow_inf_nan=False)] = 0.25
    substeps: Annotated[int, Field(ge=1, le=8)] = 2
    lead_s: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.3
    swing_fraction: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.8
    position_scale_m: Positive = 0.75
    velocity_scale_m_s: Positive = 0.6
    accel_scale_m_s2: Positive = 1.0
    jerk_scale_m_s3: Positive = 2.0
    zeta_scale_deg: Positive = 1.0
    zeta_dot_scale_deg_s: Positive = 1.0
    terminal_factor: Annotated[float, Field(ge=1.0, le=1e4, allow_inf_nan=False)] = 10.0
    zeta_slack_weight: Positive = 1.0e3
    qp_max_iter: Annotated[int, Field(ge=1, le=100000)] = 200
    eps_abs: Positive = 1e-4
    eps_rel: Positive = 1e-4
    swing_feedback: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = 0.15
    rate_bias_tau_s: Annotated[float, Field(ge=0.0, le=1000.0, allow_inf_nan=False)] = 10.0
    compiled: bool = True
    closing: Literal["none", "offset", "split"] = "split"
    along_swing: bool = True
    along_swing_scale_deg: Positive = 1.0
    along_swing_rate_scale_deg_s: Positive = 1.0
    closing_accel_m_s2: Positive | None = 0.25
    closing_speed_min_m_s: NonNegative = 0.5

    @model_validator(mode="after")
    def _grid(self) -> NMPCSpec:
        n = self.horizon_s / self.interval_s
        if abs(n - round(n)) > 1e-9 or round(n) < 2:
            raise ValueError(f"horizon_s = {self.horizon_s!r}: must be a multiple (at least "
                             f"2) of interval_s = {self.interval_s!r} s")
        return self

    @property
    def n_intervals(self) -> int:
        return int(round(self.horizon_s / self.interval_s))
