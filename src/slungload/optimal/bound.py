"""The time-optimal transfer of a scenario: T*, its trajectories and active constraints.

:func:`transfer_bound` poses the scenario's transfer
(:func:`~slungload.optimal.problem.transfer_problem`), solves it by multiple shooting
(:mod:`slungload.optimal.shooting`), flies the optimal jerks again on the nonlinear model
every 10 ms (:mod:`slungload.optimal.resimulate`) and returns a :class:`TransferBound`.
Its ``t_m_s`` is T* counted as the maneuver time t_m is (:mod:`slungload.sim.indicators`,
counting ``"end"``): T* plus the stop criterion's hold (the payload at rest from T* on).
:func:`sweep` repeats it over swing limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slungload.optimal.problem import (
    TransferProblem,
    check_arrival_speed,
    swing_floor_s,
    transfer_problem,
)
from slungload.optimal.resimulate import ConstraintReport, Resimulation, judge, resimulate
from slungload.optimal.shooting import solve_shooting
from slungload.optimal.solution import Transcribed
from slungload.params import ParameterError

__all__ = ["TransferBound", "transfer_bound", "sweep", "DEFAULT_INTERVALS", "MIN_INTERVALS"]

DEFAULT_INTERVALS = 60
"""Shooting intervals of :func:`transfer_bound` (about 0.25 s each for Case 2)."""

EXCESS_TOLERANCE = 5e-3
"""A constraint's peak on the re-simulation more than this fraction above its limit is
reported as exceeded (:attr:`TransferBound.exceeded`)."""

MIN_INTERVALS = 10
"""The fewest shooting intervals: N intervals have 22 N + 21 unknowns (20 states per node,
2 jerks per interval, T) against 20 N + 40 equalities (the dynamics, both ends fixed), so
below 10 the NLP has more equalities than unknowns."""


@dataclass(frozen=True)
class TransferBound:
    """A solved transfer (module docstring).

    Attributes
    ----------
    problem : what was posed; solution : the transcription's result
    t_star_s : T*, s; t_m_s : T* plus the stop criterion's hold, s; hold_s : that hold, s
    floor_s : 2 sqrt(D / (g tan zeta_max)) for a rest-to-rest transfer (else None), s
    trajectory : the optimal jerks flown again every 10 ms (:class:`Resimulation`)
    constraints : per path constraint, its peak and limit on those samples
    arrival_error : the largest terminal residual of the re-simulation (m, m/s, rad, ...)
    """

    problem: TransferProblem
    solution: Transcribed
    t_star_s: float
    t_m_s: float
    hold_s: float
    floor_s: float | None
    trajectory: Resimulation
    constraints: tuple[ConstraintReport, ...]
    arrival_error: float

    @property
    def zeta_max_deg(self) -> float:
        return self.problem.zeta_max_deg

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the constraints the optimum rides (within 0.5 % of the limit)."""
        return tuple(c.name for c in self.constraints if c.active)

    @property
    def exceeded(self) -> tuple[str, ...]:
        """Names of the constraints whose peak on the 10 ms re-simulation is more than
        0.5 % above the limit (between the nodes: too few intervals for a bound at it)."""
        return tuple(c.name for c in self.constraints
                     if c.excess > EXCESS_TOLERANCE * max(abs(c.limit), 1e-9))  # fmt: skip

    def summary(self) -> dict:
        """A JSON-ready summary (no trajectories)."""
        s = self.solution
        return {"scenario": self.problem.scenario_name, "zeta_max_deg": self.zeta_max_deg,
                "t_star_s": self.t_star_s, "t_m_s": self.t_m_s, "hold_s": self.hold_s,
                "floor_s": self.floor_s, "distance_m": self.problem.distance_m,
                "method": s.method, "intervals": int(s.j_nodes.shape[0]),
                "success": s.success, "status": s.status, "iterations": s.iterations,
                "solve_s": s.solve_s, "arrival_error": self.arrival_error,
                "earliest_arrival_s": self.problem.target_t0_s,
                "at_earliest_arrival": bool(self.t_star_s <= self.problem.target_t0_s
                                            + 1e-6),
                "active_constraints": list(self.active),
                "exceeded_constraints": list(self.exceeded),
                "constraints": {c.name: c.to_dict() for c in self.constraints},
                "limits": self.problem.limits.px4_names(),
                "profile": self.problem.limits.profile,
                "setpoint_generator": self.problem.limits.generator}  # fmt: skip

    def arrays(self) -> dict[str, np.ndarray]:
        """The trajectories for ``numpy.savez``: t_s, x (20 states), j, u, r_l, nodes."""
        tr = self.trajectory
        return {"t_s": tr.t_s, "x": tr.x, "j_ned_m_s3": tr.j, "u_ned_n": tr.u,
                "r_l_ned_m": tr.r_l, "t_nodes_s": self.solution.t_nodes_s,
                "x_nodes": self.solution.x_nodes, "j_nodes": self.solution.j_nodes}


def bound_from_solution(problem: TransferProblem, sol: Transcribed, hold_s: float
                        ) -> TransferBound:  # fmt: skip
    """A :class:`TransferBound` from a multiple-shooting solution of ``problem``."""
    sim = resimulate(problem, sol, 0.01)
    residual = np.asarray(problem.terminal(sim.x[-1], sol.t_f_s), float).ravel()
    floor = None
    if problem.rest_to_rest:
        floor = swing_floor_s(problem.distance_m, problem.zeta_max_rad,
                              float(problem.params[3]))  # fmt: skip
    return TransferBound(problem, sol, sol.t_f_s, sol.t_f_s + hold_s, hold_s, floor, sim,
                         tuple(judge(problem, sim)), float(np.max(np.abs(residual))))


def transfer_bound(scenario, zeta_max_deg: float = 2.5, *, profile=None, px4_params=None,
                   n_intervals: int = DEFAULT_INTERVALS, effort_weight: float = 0.0,
                   separation_tol_m: float = 0.2) -> TransferBound:  # fmt: skip
    """The time-optimal transfer of ``scenario`` (a :class:`~slungload.sim.scenario.Scenario`,
    e.g. ``load_scenario("case2")``) at the swing limit ``zeta_max_deg`` with ``profile``'s
    limits (module docstring)."""
    if not (isinstance(n_intervals, int | np.integer) and n_intervals >= MIN_INTERVALS):
        raise ParameterError(f"n_intervals = {n_intervals!r}: must be an integer of at least "
                             f"{MIN_INTERVALS} (fewer leave the NLP with more equalities "
                             "than unknowns)")  # fmt: skip
    sc = scenario
    problem = transfer_problem(sc, zeta_max_deg=zeta_max_deg, profile=profile,
                               px4_params=px4_params, separation_tol_m=separation_tol_m,
                               effort_weight=effort_weight)  # fmt: skip
    check_arrival_speed(problem)
    sol = solve_shooting(problem, n_intervals)
    return bound_from_solution(problem, sol, float(sc.stop.hold_s))


def sweep(scenario, zeta_max_deg=(1.0, 1.5, 2.0, 2.5, 3.0, 4.0), **options
          ) -> list[TransferBound]:  # fmt: skip
    """:func:`transfer_bound` at each swing limit (deg), in the order given."""
    out = []
    for z in zeta_max_deg:
        if not (math.isfinite(z) and 0 < z < 45):
            from slungload.params import ParameterError

            raise ParameterError(f"zeta_max_deg = {z!r}: must be in (0, 45) deg")
        out.append(transfer_bound(scenario, z, **options))
    return out
