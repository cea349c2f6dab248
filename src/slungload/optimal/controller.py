"""The ``ocp`` payload controller: the time-optimal transfer flown in the closed loop.

At the start of a run it solves the scenario's time-optimal transfer
(:mod:`slungload.optimal.bound`) with what the flight software knows (the on-board payload
mass and cable length, the run's limits: :func:`~slungload.optimal.limits.limits_for_run`,
the swing limit ``mpc.zeta_max_deg``) and then hands the optimal path to the cascades the
way the transport MPC does (:mod:`slungload.control.swing_mpc`): with the ``feedforward``
PC law a_PC enters each agent's set-point generator, and each tick the agent sends the
a_PC that puts its generator's set point on the planned position of its vehicle
(a_PC = (r_plan - r_sp) / dt^2, r_sp being where the generator would go this tick without
payload control). The generator's velocity and acceleration then follow the plan, so the
cascade receives the plan's velocity and acceleration as feed-forward.

What it plans with, measured on Case 2 (seed 0) in the rigid-body loop: the cascades
follow the plan late, and the swing overshoots the planned one (3.4 deg flying a 2.5 deg
plan). So the plan's swing limit is :data:`PLAN_SWING_FRACTION` of ``mpc.zeta_max_deg``
(1.9 of 2.5 deg: 2.4 deg flown), and the set points lead the plan by :data:`LEAD_S`
(t_m 22.9 s without the lead, 22.6 s with it).

Swing feedback around the plan (``feedback=True``, off by default): Eq. 47's law on the
swing error from the plan, a_fb = (k_p (zeta_hat - zeta_plan) + k_d (zeta_dot_hat -
zeta_dot_plan)) x_H (the scenario's k_p, k_d; the estimate compared with the plan at the
time its data are from), moves each agent's planned set point by an offset that a
critically damped wash-out (:data:`WASHOUT_RAD_S`) returns to zero. Measured on Case 2 it
made things worse (t_m 25.9 s, max |zeta| 2.85 deg, against 22.6 s and 2.4 deg without),
so it is off unless asked for.
The set-point speed never exceeds the generator's limit (it would clip the set point).
Plans are memoised per problem (a solve takes seconds to a minute).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from slungload.core.plugin import Plugin
from slungload.optimal.problem import check_arrival_speed
from slungload.params import ParameterError

__all__ = ["OcpController", "OCP_PLUGIN", "next_tick", "place_setpoint", "ProblemKey",
           "run_problem",
           "WASHOUT_RAD_S", "CONTROLLER_INTERVALS", "LEAD_S",
           "PLAN_SWING_FRACTION"]

WASHOUT_RAD_S = 0.3
"""Bandwidth of the feedback offset's wash-out, rad/s (below the swing's ~0.74 rad/s)."""
LEAD_S = 0.3
"""How far the set points run ahead of the plan, s (the cascades' lag)."""
PLAN_SWING_FRACTION = 0.76
"""The plan's swing limit as a fraction of ``mpc.zeta_max_deg`` (the flown swing
overshoots the planned one)."""
CONTROLLER_INTERVALS = 40
"""Shooting intervals of the controller's plan."""


class ProblemKey:
    """A problem with its hold, hashed and compared by the numbers that define it."""

    def __init__(self, problem, hold_s: float) -> None:
        self.problem, self.hold_s = problem, hold_s
        p = problem
        self.numbers = (p.params.tobytes(), p.x0.tobytes(), p.target_r0_ned_m.tobytes(),
                        p.target_v_ned_m_s.tobytes(), p.target_t0_s, p.gamma_bar_m.tobytes(),
                        repr(p.limits), p.zeta_max_rad, p.separation_tol_m,
                        p.collision_distance_m, p.effort_weight, hold_s)  # fmt: skip

    def __hash__(self) -> int:
        return hash(self.numbers)

    def __eq__(self, other) -> bool:
        return isinstance(other, ProblemKey) and other.numbers == self.numbers


@functools.lru_cache(maxsize=8)
def _plan(key: ProblemKey):
    """The bound of ``key``'s problem (memoised per problem)."""
    from slungload.optimal.bound import bound_from_solution
    from slungload.optimal.shooting import solve_shooting

    problem, hold_s = key.problem, key.hold_s
    sol = solve_shooting(problem, CONTROLLER_INTERVALS)
    if not sol.success:  # a solver's failure, not bad input (the command exits 1, not 2)
        raise RuntimeError(f"ocp payload controller: IPOPT did not solve the transfer "
                           f"({sol.status})")  # fmt: skip
    return bound_from_solution(problem, sol, hold_s)


class OcpController:
    """The ``ocp`` payload controller (module docstring); plain Python, both agents.
    ``lead_s``: set points ahead of the plan, s; ``feedback``: Eq. 47 on the swing error
    from the plan; ``swing_fraction``: the plan's share of ``mpc.zeta_max_deg``."""

    def __init__(self, context, *, lead_s: float = LEAD_S, feedback: bool = False,
                 swing_fraction: float = PLAN_SWING_FRACTION) -> None:
        sc = context.scenario
        problem = run_problem(context, "ocp", swing_fraction * sc.mpc.zeta_max_deg)
        check_arrival_speed(problem)  # it flies a transfer that arrives on the last segment
        self.bound = _plan(ProblemKey(problem, float(sc.stop.hold_s)))
        self.dt_s = context.dt_s
        self.delay_ticks = context.delay_ticks
        self.k_p = float(sc.payload_control.k_p_m_rad_s2)
        self.k_d = float(sc.payload_control.k_d_m_rad_s)
        if not feedback:
            self.k_p = self.k_d = 0.0
        self.lead_ticks = int(round(lead_s / self.dt_s))
        self.speed_limit_m_s = context.smoother.speed_xy_max_m_s * (1.0 - 1e-6)
        self._tabulate(context.n_ticks + 2)
        self.reset(context)

    def _tabulate(self, n: int) -> None:
        """The plan at every tick: vehicles' horizontal positions and the swing; after T*
        the formation moves on along the last reference segment."""
        tr, pr = self.bound.trajectory, self.bound.problem
        t = np.arange(n + 1) * self.dt_s
        t_star = self.bound.t_star_s
        inside = np.minimum(t, t_star)
        cols = {}
        for name, k in (("r1x", 0), ("r1y", 1), ("r2x", 3), ("r2y", 4), ("zeta", 6),
                        ("zeta_dot", 13)):  # fmt: skip
            cols[name] = np.interp(inside, tr.t_s, tr.x[:, k])
        after = np.maximum(t - t_star, 0.0)
        v = pr.target_v_ned_m_s
        self._r = {1: np.column_stack([cols["r1x"] + v[0] * after, cols["r1y"] + v[1] * after]),
                   2: np.column_stack([cols["r2x"] + v[0] * after, cols["r2y"] + v[1] * after])}
        self._zeta = np.column_stack([cols["zeta"], cols["zeta_dot"]])
        self._zeta[t > t_star] = 0.0

    def reset(self, context=None) -> None:
        """Back to before tick 0."""
        self._k = -1
        self._sp = {i: self._r[i][0].copy() for i in (1, 2)}  # the set point after a tick
        self._off = {i: np.zeros(2) for i in (1, 2)}
        self._off_v = {i: np.zeros(2) for i in (1, 2)}

    def _feedback(self, x_hat, r1, r2, k_data: int) -> np.ndarray:
        ref = self._zeta[max(min(k_data, len(self._zeta) - 1), 0)]
        e = np.asarray(x_hat, float) - ref
        d = np.asarray(r1, float) - np.asarray(r2, float)
        x_h = np.array([d[1], -d[0]]) / math.hypot(d[0], d[1])
        return (self.k_p * e[0] + self.k_d * e[1]) * x_h

    def step(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One tick of the payload-controller protocol (both agents' a_PC, NED m/s^2)."""
        k = self._k = next_tick(inputs, self.dt_s, self._k, "ocp")
        dt, d = self.dt_s, self.delay_ticks
        fb = {1: self._feedback(inputs["x_hat_1"], inputs["r1_1"], inputs["r2_1"], k - d),
              2: self._feedback(inputs["x_hat_2"], inputs["r1_2"], inputs["r2_2"], k - 2 * d)}
        w = WASHOUT_RAD_S
        out = {}
        for i in (1, 2):
            off, off_v = self._off[i], self._off_v[i]
            off_v = off_v + (fb[i] - 2 * w * off_v - w * w * off) * dt
            off = off + off_v * dt
            self._off[i], self._off_v[i] = off, off_v
            n = min(k + 1 + self.lead_ticks, len(self._r[i]) - 1)
            out[f"a_pc_{i}"], self._sp[i] = place_setpoint(
                self._r[i][n] + off, self._sp[i], inputs[f"r_sp_{i}"], dt,
                self.speed_limit_m_s)  # fmt: skip
        return out


def next_tick(inputs, dt_s: float, last_tick: int, name: str) -> int:
    """The tick index of ``inputs["t_s"]`` (s), which must follow ``last_tick``: a plan
    follower steps every tick in order from tick 0 (ParameterError naming ``name``)."""
    t_s = float(np.ravel(inputs["t_s"])[0])
    k = round(t_s / dt_s)
    if k != last_tick + 1:
        raise ParameterError(f"{name} payload controller: t_s = {t_s!r} s is tick {k}, after "
                             f"tick {last_tick}: it steps every tick in order from tick 0")
    return k


def place_setpoint(target_ned_m, previous_ned_m, r_sp_ned_m, dt_s: float,
                   speed_limit_m_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(a_PC (3,), the set point after this tick (2,)) that puts an agent's ``feedforward``
    set-point generator on the horizontal ``target_ned_m`` (NED m) this tick: a_PC =
    (target - r_sp) / dt^2, ``r_sp_ned_m`` being where the generator would go without
    payload control. The step from ``previous_ned_m`` (the set point after the last tick)
    is shortened to ``speed_limit_m_s`` (the generator would clip it)."""
    target = target_ned_m
    step = target - previous_ned_m
    speed = math.hypot(*step) / dt_s
    if speed > speed_limit_m_s:
        target = previous_ned_m + step * (speed_limit_m_s / speed)
    r_sp = np.asarray(r_sp_ned_m, float)
    a = (target - r_sp[0:2]) / (dt_s * dt_s)
    return np.array([a[0], a[1], 0.0]), target


def run_problem(context, controller: str, zeta_max_deg: float):
    """The transfer problem a payload controller named ``controller`` plans in a run
    (:class:`~slungload.sim.context.RunContext`): the scenario's start and arrival, the
    run's limits (:func:`~slungload.optimal.limits.limits_for_run`), the on-board payload
    mass and cable length, the swing limit ``zeta_max_deg``. It needs the ``feedforward``
    PC law and the smoother set-point generator (the set points are placed through it)."""
    from slungload.optimal.limits import limits_for_run
    from slungload.optimal.problem import transfer_problem

    if context.pc_law != "feedforward":
        raise ParameterError(f"payload controller {controller!r} plans the set points through "
                             f"the set-point generators: run it with pc_law 'feedforward' "
                             f"(the run has {context.pc_law!r})")  # fmt: skip
    if context.trajectory is not None:
        raise ParameterError(f"payload controller {controller!r} places the set points "
                             "through the 'smoother' set-point generator; the run flies "
                             "PX4's ('px4'): use setpoint_generator = 'smoother' (profile "
                             "'slungload')")  # fmt: skip
    sc = context.scenario
    mass = sc.estimation.payload_mass_kg
    if mass is None:
        raise ParameterError(f"payload controller {controller!r} needs the on-board payload "
                             "mass (estimation.payload_mass_kg)")  # fmt: skip
    return transfer_problem(sc, zeta_max_deg=zeta_max_deg, limits=limits_for_run(context),
                            payload_mass_kg=mass,
                            cable_length_m=context.cable_length_m)  # fmt: skip


def _ocp_for_run(context):
    return OcpController(context)


OCP_PLUGIN = Plugin("ocp", "payload_controller",
                    "the time-optimal transfer (IPOPT on the point-mass model) flown through "
                    "the set-point generators (plain Python; pc_law 'feedforward')",
                    python=_ocp_for_run, pc_law=lambda _scenario: "feedforward")  # fmt: skip
