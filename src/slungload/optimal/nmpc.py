"""The ``nmpc`` payload controller: a nonlinear MPC on the point-mass model.

Every ``nmpc.interval_s`` (default 0.25 s) it plans the formation's horizontal jerk over
``nmpc.horizon_s`` (default 10 s) on the nonlinear point-mass model, with the run's
vehicle limits and the swing limit ``nmpc.swing_fraction * mpc.zeta_max_deg`` (soft),
tracking the reference point r_r(t) (its position and velocity over the horizon) and
bringing the swing to rest: one SQP step per solve, warm-started from the last plan
shifted by one interval (real-time iteration, :mod:`slungload.optimal.rti`). The first
solve iterates to convergence from rest (the plan a run starts with).

The plan reaches the cascades the way the ``ocp`` controller's does
(:mod:`slungload.optimal.controller`): with the ``feedforward`` PC law each agent sends the
a_PC that puts its set-point generator's output on its vehicle's planned position
(:func:`~slungload.optimal.controller.place_setpoint`), ``nmpc.lead_s`` ahead of the plan
(less the reference point's own distance over the lead, smoothed, so a formation on a
moving reference is not flown ahead of it); the generator's velocity and acceleration
follow, so the cascade gets them as feed-forward.

What the plan starts from at each solve: the vehicles' part (the midpoint's position,
velocity and acceleration) is the last plan's at this time (the set points follow the plan,
the vehicles the set points); the swing is the last plan's, blended with agent 1's estimate
(t_d old, carried forward by the model over t_d) by ``nmpc.swing_feedback``. The estimate's
rate carries the accelerometers' biases (a steady rate at rest), so what is blended of the
rate is its departure from the plan less that departure's slow mean (time constant
``nmpc.rate_bias_tau_s``): a plan that kept damping a rate that is not there stopped short
of its target (12 cm in Case 2). Agent 2 receives each plan over the link: it follows the
plan solved at or before t - t_d. A solve whose QP fails (no usable iterate) keeps the last
plan, counted as a fallback.

The registry's ``nmpc`` (:data:`NMPC_PLUGIN`) runs the ticks between solves compiled
(:mod:`~slungload.optimal.nmpc_component`, the same arithmetic as :meth:`NmpcController.step`)
and each solve in Python (:meth:`NmpcController.solve_at`), in either engine;
:data:`PYTHON_NMPC_PLUGIN` runs every tick in Python (:meth:`NmpcController.step`, stepped
engine), the reference it is checked against.

Solve statistics are :class:`~slungload.control.payload_mpc.MPCStats` (``solve_s``: the
whole SQP step, linearisation and QP; ``iterations``: OSQP's), as the linear MPC's.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from slungload.control.closing import fastest_closing
from slungload.control.interface import PAYLOAD_CONTROL_INPUTS
from slungload.control.payload_mpc import MPCStats
from slungload.core.cache import BoundedCache
from slungload.core.plugin import Plugin
from slungload.optimal.controller import ProblemKey, next_tick, place_setpoint, run_problem
from slungload.optimal.nmpc_component import NMPC_STATE, PLAN_ROWS, nmpc_component
from slungload.optimal.rti import NU, RtiProblem, RtiSolver
from slungload.optimal.rti import NX as NX_BASE
from slungload.params import ParameterError

__all__ = ["NmpcController", "NMPC_PLUGIN", "PYTHON_NMPC_PLUGIN", "FIRST_SOLVE_ITERATIONS"]

LOGGER = logging.getLogger(__name__)
FIRST_SOLVE_ITERATIONS = 30
"""SQP iterations of a run's first solve (from rest, no previous plan)."""
_NO_PUSH = np.zeros(2)
"""The model's steady push on the payload: none (an estimate of the wind's drag from the
swing the plan did not predict made Cases 2 and 3 slower)."""
LEAD_SMOOTHING_S = 1.0
"""Time constant of the reference's distance over the lead taken off the set points, s."""
_PROBLEMS: BoundedCache = BoundedCache("nonlinear MPC problems", 4)
"""(problem, spec) -> the RTI's NLP (its CasADi functions take about a second to build)."""


def _rti_problem(problem, spec) -> RtiProblem:
    key = (ProblemKey(problem, 0.0), spec)
    return _PROBLEMS.get_or_make(key, lambda: RtiProblem(problem, spec))


class NmpcController:
    """The ``nmpc`` payload controller (module docstring), both agents: every tick in
    Python (:meth:`step`), or the solves only (:meth:`solve_at`) beside the compiled
    per-tick part."""

    def __init__(self, context) -> None:
        sc = context.scenario
        self.spec = spec = sc.nmpc
        every = spec.interval_s / context.dt_s
        if abs(every - round(every)) > 1e-9:
            raise ParameterError(f"nmpc.interval_s = {spec.interval_s!r}: must be a multiple "
                                 f"of the run's tick ({context.dt_s!r} s)")  # fmt: skip
        self.every = int(round(every))
        if self.every <= context.delay_ticks:
            raise ParameterError(f"nmpc.interval_s = {spec.interval_s!r}: must exceed the "
                                 f"link delay ({context.delay_ticks} ticks)")  # fmt: skip
        # the set points read the plan up to an interval, the link delay and the lead on
        # (_plan_ahead); past the horizon they would fly its last cubic extrapolated
        reach_s = (self.every + context.delay_ticks + _lead_ticks(context) + 1) * context.dt_s
        if reach_s > spec.horizon_s + 1e-9:
            raise ParameterError(f"nmpc.lead_s = {spec.lead_s!r}: the set points read the "
                                 f"plan {reach_s:g} s ahead (interval_s, the link delay, "
                                 f"lead_s and a tick), beyond horizon_s = {spec.horizon_s!r}"
                                 " s; a shorter lead_s or interval_s, or a longer "
                                 "horizon_s")  # fmt: skip
        self.problem = run_problem(context, "nmpc", spec.swing_fraction * sc.mpc.zeta_max_deg)
        self.nlp = _rti_problem(self.problem, spec)
        self.dt_s = context.dt_s
        self.delay_ticks = context.delay_ticks
        self.lead_ticks = _lead_ticks(context)
        self.speed_limit_m_s = _speed_limit(context)
        self._offsets = _offsets(context)
        self._reference = sc.reference
        self._g = float(self.problem.params[3])
        self._closing_accel = (float(self.problem.limits.acc_xy_m_s2)
                               if spec.closing_accel_m_s2 is None
                               else spec.closing_accel_m_s2)  # fmt: skip
        self._tau_nodes = np.arange(self.nlp.n + 1) * self.nlp.h_s
        self._tau_list = self._tau_nodes.tolist()
        self.reset(context)

    def reset(self, context=None) -> None:
        """Back to before tick 0."""
        self.solver = RtiSolver(self.nlp)
        self._k = -1
        mid0 = self.nlp.mid0_ned_m
        self._sp = {i: mid0[0:2] + self._offsets[i] for i in (1, 2)}
        self._plans: dict[int, np.ndarray] = {}  # solve tick -> _plan_ahead of its plan
        self._rate_bias = 0.0  # the slow mean of the measured rate's departure, rad/s
        self._v_ref = np.zeros((self.every, 2))  # the reference's velocity this interval
        self._w = None
        self._lead_off = _lead_off0(self._reference, self.lead_ticks * self.dt_s)
        self.stats = MPCStats()
        self.swing_slack_deg: list[float] = []
        self.parts_s: list[tuple[float, float]] = []  # per solve: (linearisation, QP), s

    @property
    def fallback_count(self) -> int:
        return len(self.stats.fallback_ticks)

    @property
    def every_ticks(self) -> int:
        """The solve period, ticks (both engines call :meth:`solve_at` so often)."""
        return self.every

    def _target(self, t_s: float, x_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The plan's target at the nodes ((N+1, 2) positions and velocities, NED m, m/s):
        the reference path r_r(t) at the nodes' times (``nmpc.closing = "none"``), or that
        plus the plan's present offset from it (``x_est``'s position and velocity against
        the reference's) closed at the fastest rate the limits allow: a target the plan can
        fly, so the position and velocity terms do not pull against each other at the speed
        limit. ``"offset"``: as the linear transport MPC's
        (:meth:`~slungload.control.swing_mpc.SwingMPC._transport_target`), along the
        offset's direction at the set-point speed limit less the reference's speed (no
        less than ``closing_speed_min_m_s``). ``"split"``: the offset's parts along and
        across the reference's velocity closed apart, the part along at the bare margin
        (none when the reference moves at the limit: a plan behind it cannot catch up),
        the part across at that margin but no less than ``closing_speed_min_m_s`` (it
        closes at the cost of falling a little further behind). Both at
        ``closing_accel_m_s2`` (None: the run's horizontal acceleration limit)."""
        t = t_s + self._tau_nodes
        r_path = self._reference.position(t)[:, 0:2]
        v_path = self._reference.velocity(t)[:, 0:2]
        mode = self.spec.closing
        if mode == "none":
            return r_path, v_path
        e0 = x_est[0:2] - r_path[0]
        ev = x_est[2:4] - v_path[0]
        v_ref = float(np.max(np.hypot(v_path[:, 0], v_path[:, 1])))
        margin = max(self.speed_limit_m_s - v_ref, 0.0)
        least = self.spec.closing_speed_min_m_s
        speed_0 = float(np.hypot(*v_path[0]))
        if mode == "offset" or speed_0 < 1e-6:
            axes = [(e0, max(margin, least))]
        else:
            along = v_path[0] / speed_0
            across = np.array([-along[1], along[0]])
            axes = [((e0 @ along) * along, margin), ((e0 @ across) * across, max(margin, least))]
        r, v = r_path.copy(), v_path.copy()
        for part, v_max in axes:
            d0 = float(np.hypot(*part))
            if d0 < 1e-6:
                continue
            n = part / d0
            if v_max <= 0.0:  # no margin: the offset held
                r += d0 * n
                continue
            d, rate = fastest_closing(d0, min(float(ev @ n), 0.0), self._closing_accel,
                                      v_max, self._tau_list)  # fmt: skip
            r += d[:, None] * n
            v += rate[:, None] * n
        return r, v

    def _estimate(self, inputs, predicted: np.ndarray | None) -> np.ndarray:
        """The plan's start: the vehicles' part from the last plan (or the start), the
        swing the last plan's blended with agent 1's estimate carried over the link delay
        by the model (``swing_feedback`` of the departure, its rate less the departure's
        slow mean over ``rate_bias_tau_s``)."""
        x = np.zeros(self.nlp.nx)
        if predicted is None:
            x[0:2] = self.nlp.mid0_ned_m[0:2]
        else:
            x[0:6] = predicted[0:6]
            x[NX_BASE:] = predicted[NX_BASE:]  # the along-track swing: the plan's, unmeasured
        x[6:8] = np.asarray(inputs["x_hat_1"], float)
        tau = self.delay_ticks * self.dt_s
        if tau > 0:  # the vehicles' part is this tick's: its acceleration stands for t_d ago
            ahead = self.solver.integrate(x, np.zeros(NU), _NO_PUSH, tau)
            x[6:8] = ahead[6:8]
        if predicted is not None:
            departure = x[6:8] - predicted[6:8]
            tau_b = self.spec.rate_bias_tau_s
            if tau_b > 0:  # the rate's steady departure is the estimate's bias, not a swing
                self._rate_bias += min(self.spec.interval_s / tau_b, 1.0) * (
                    departure[1] - self._rate_bias)
                departure[1] -= self._rate_bias
            x[6:8] = predicted[6:8] + self.spec.swing_feedback * departure
        return x

    def _solve(self, k: int, t_s: float, inputs) -> None:
        t0 = time.perf_counter()
        push = _NO_PUSH
        first = self._w is None
        w_bar = None if first else self.solver.shift(self._w, push)
        predicted = None if first else self.nlp.split(w_bar)[0][0]
        x_est = self._estimate(inputs, predicted)
        along = None
        if self.spec.along_swing and w_bar is not None:
            # its target: the quasi-static angle of the last plan's acceleration along the
            # formation's axis, so only the swing about it costs
            X = self.nlp.split(w_bar)[0]
            along = -(X[:, 4:6] @ self.nlp.axis_ned) / self._g
        target = self.nlp.target(*self._target(t_s, x_est), along)
        iterations, status, ok, slack = 0, "", True, 0.0
        if first:
            w_bar = self.nlp.rest(x_est)
            for _ in range(FIRST_SOLVE_ITERATIONS):
                step = self.solver.solve(w_bar, x_est, push, target)
                iterations += step.iterations
                w_bar = step.w
        else:
            step = self.solver.solve(w_bar, x_est, push, target)
            iterations = step.iterations
        self.parts_s.append((step.linearise_s, step.qp_s))
        status, ok, slack = step.status, step.ok, step.max_slack_deg
        if not ok:
            self.stats.fallback_ticks.append(k)
            LOGGER.warning("nonlinear MPC: OSQP status %r at tick %d (t = %.2f s): the last "
                           "plan kept (fallback %d)", status, k, t_s, self.fallback_count)
        self._w = step.w if ok else w_bar
        self._plans[k] = self._plan_ahead(self._w)
        self._plans.pop(k - 3 * self.every, None)
        ticks = k + np.arange(self.every)
        self._v_ref = self._reference.velocity(ticks * self.dt_s)[:, 0:2]
        self.swing_slack_deg.append(slack)
        self.stats.solve_s.append(time.perf_counter() - t0)
        self.stats.iterations.append(iterations)
        self.stats.status.append(status)
        self.stats.slack_m_s2.append(0.0)  # the tilt rows are hard
        self.stats.bound_violation.append(0.0)  # the jerk box is a row of the QP

    def _plan_ahead(self, w: np.ndarray) -> np.ndarray:
        """The midpoint's planned horizontal position (NED m) at the ticks after the solve
        that the set points use (up to an interval, the link delay and the lead, row i:
        i ticks on), from the plan ``w`` (the jerk held in each interval: exact cubics)."""
        X, U, _ = self.nlp.split(w)
        h = self.nlp.h_s
        tau = np.arange(self.every + self.delay_ticks + self.lead_ticks + 2) * self.dt_s
        i = np.minimum(tau // h, self.nlp.n - 1).astype(int)
        s = (tau - i * h)[:, None]
        x, u = X[i], U[i]
        return x[:, 0:2] + x[:, 2:4] * s + x[:, 4:6] * (s * s / 2) + u * (s**3 / 6)

    def step(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One tick of the payload-controller protocol (both agents' a_PC, NED m/s^2)."""
        t0 = time.perf_counter()
        k = self._k = next_tick(inputs, self.dt_s, self._k, "nmpc")
        t_s = float(np.ravel(inputs["t_s"])[0])
        if k % self.every == 0:
            self._solve(k, t_s, inputs)
        last = k // self.every * self.every
        seen_2 = max(k - self.delay_ticks, 0) // self.every * self.every
        out, ahead = {}, k + 1 + self.lead_ticks
        # the lead makes up for the cascades' lag, not for the reference's own motion: its
        # distance over the lead, smoothed (the reference's speed may step), is taken off
        lead_m = self.lead_ticks * self.dt_s * self._v_ref[k - last]
        self._lead_off += min(self.dt_s / LEAD_SMOOTHING_S, 1.0) * (lead_m - self._lead_off)
        for i, k_plan in ((1, last), (2, seen_2)):
            mid = self._plans[k_plan][ahead - k_plan] - self._lead_off
            out[f"a_pc_{i}"], self._sp[i] = place_setpoint(
                mid + self._offsets[i], self._sp[i], inputs[f"r_sp_{i}"], self.dt_s,
                self.speed_limit_m_s)  # fmt: skip
        a1, a2 = out["a_pc_1"], out["a_pc_2"]
        self.stats.u_applied.append((a1[0], a1[1], a2[0], a2[1]))
        self.stats.call_s.append(time.perf_counter() - t0)
        return out

    def solve_at(self, k: int, inputs: np.ndarray, state: np.ndarray) -> dict:
        """The solve of tick ``k`` for the compiled per-tick part
        (:mod:`~slungload.optimal.nmpc_component`): ``inputs`` the payload controller's
        inputs this tick (packed, :data:`~slungload.control.interface.PAYLOAD_CONTROL_INPUTS`),
        ``state`` that component's state (packed, :data:`~.nmpc_component.NMPC_STATE`).
        Returns its new tables: ``plan_new`` (this plan's midpoint from the tick after
        the lead on, the rows :meth:`step` reads), ``plan_old`` (the last one, as shifted
        since) and ``v_ref`` (the reference's velocity over the interval)."""
        self._k = k
        ins = {name: inputs[sl] for name, sl in PAYLOAD_CONTROL_INPUTS.slices.items()}
        self._solve(k, float(ins["t_s"][0]), ins)
        plan = self._plans[k][1 + self.lead_ticks:]
        old = state[NMPC_STATE.slices["plan_new"]].copy()
        return {"plan_new": _rows(plan), "plan_old": old, "v_ref": _rows(self._v_ref)}


def _rows(table: np.ndarray) -> np.ndarray:
    """``table`` (rows of 2) as :data:`PLAN_ROWS` rows, its last row repeated, row after row."""
    out = np.empty((PLAN_ROWS, 2))
    n = min(len(table), PLAN_ROWS)
    out[:n] = table[:n]
    out[n:] = table[n - 1]
    return out.ravel()


def _lead_ticks(context) -> int:
    return int(round(context.scenario.nmpc.lead_s / context.dt_s))


def _speed_limit(context) -> float:
    """The set points' speed bound, just below the generator's limit, m/s."""
    return context.smoother.speed_xy_max_m_s * (1.0 - 1e-6)


def _offsets(context) -> dict[int, np.ndarray]:
    """Each agent's horizontal offset from the formation's midpoint at the start, NED m."""
    ini = context.scenario.initial
    r1, r2 = np.asarray(ini.r1_ned_m, float), np.asarray(ini.r2_ned_m, float)
    mid0 = 0.5 * (r1 + r2)
    return {1: r1[0:2] - mid0[0:2], 2: r2[0:2] - mid0[0:2]}


def _lead_off0(reference, lead_s: float) -> np.ndarray:
    """The reference's distance over the lead at tick 0, NED m."""
    return lead_s * reference.velocity(np.array([0.0]))[0, 0:2]


def _parameters(context) -> dict:
    """The per-tick component's parameters (:data:`~.nmpc_component.NMPC_PARAMS`)."""
    offsets = _offsets(context)
    spec, dt = context.scenario.nmpc, context.dt_s
    every = round(spec.interval_s / dt)
    if every + context.delay_ticks + 1 > PLAN_ROWS:
        raise ParameterError(f"nmpc.interval_s = {spec.interval_s!r}: the compiled nonlinear "
                             f"MPC holds {PLAN_ROWS} ticks of plan, and the solve period and "
                             f"the link delay need {every} + {context.delay_ticks} + 1 at this "
                             f"tick ({dt!r} s); a shorter interval_s, or the plain-Python "
                             "controller (PYTHON_NMPC_PLUGIN)")  # fmt: skip
    return {"dt_s": dt, "speed_limit_m_s": _speed_limit(context),
            "every": float(every), "delay": float(context.delay_ticks),
            "lead_dt_s": _lead_ticks(context) * dt,
            "smoothing": min(dt / LEAD_SMOOTHING_S, 1.0),
            "offset_1": offsets[1], "offset_2": offsets[2]}  # fmt: skip


def _initial_state(context) -> dict:
    """The per-tick component's state at tick 0: the set points at the formation's
    midpoint plus each offset, the lead's offset at the reference's first speed (as
    :meth:`NmpcController.reset`); the plans come with the first solve."""
    ini = context.scenario.initial
    mid0 = 0.5 * (np.asarray(ini.r1_ned_m, float) + np.asarray(ini.r2_ned_m, float))
    offsets = _offsets(context)
    lead = _lead_ticks(context) * context.dt_s
    tables = {name: np.zeros(NMPC_STATE.width(name)) for name in ("plan_new", "plan_old",
                                                                    "v_ref")}  # fmt: skip
    return tables | {"sp_1": mid0[0:2] + offsets[1], "sp_2": mid0[0:2] + offsets[2],
                     "lead_off": _lead_off0(context.scenario.reference, lead)}


def _nmpc_for_run(context):
    return NmpcController(context)


NMPC_PLUGIN = Plugin("nmpc", "payload_controller",
                     "nonlinear MPC on the point-mass model (one SQP step per solve on OSQP) "
                     "flown through the set-point generators (compiled per tick, the solve "
                     "in Python; pc_law 'feedforward')", component=nmpc_component,
                     parameters=_parameters, initial_state=_initial_state,
                     periodic=_nmpc_for_run,
                     pc_law=lambda _scenario: "feedforward")  # fmt: skip
"""The registry's ``nmpc``: its ticks between solves compiled
(:mod:`~slungload.optimal.nmpc_component`), each solve in Python
(:meth:`NmpcController.solve_at`), in either engine."""

PYTHON_NMPC_PLUGIN = Plugin("nmpc-python", "payload_controller",
                            "the nonlinear MPC in plain Python, every tick (stepped engine)",
                            python=_nmpc_for_run,
                            pc_law=lambda _scenario: "feedforward")  # fmt: skip
"""The whole nonlinear MPC in Python (:meth:`NmpcController.step`; not registered): the
reference the compiled per-tick part is checked against, stepped engine only."""
