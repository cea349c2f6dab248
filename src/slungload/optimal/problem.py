"""A transfer problem: where the formation starts and must arrive, and its path limits.

:class:`TransferProblem` holds everything a transcription needs: the point-mass
parameters, the start (the scenario's initial hover, at rest, no swing), the arrival (on
the reference's last segment r0 + v (t - t0): the formation's midpoint there with its
velocity, the formation at gamma_bar, no swing, no acceleration, not before that segment
starts), the vehicles' limits (:class:`~slungload.optimal.limits.TransferLimits`), the
swing limit, the formation's separation tolerance and collision distance.

:func:`path_constraints` lists the path constraints as :class:`PathConstraint` (name,
unit, expression, limit: ``value <= limit``) on the acceleration-driven model
(:mod:`slungload.optimal.model`); both transcriptions and the re-simulation check use
the same list.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.optimal.limits import TransferLimits, transfer_limits
from slungload.optimal.model import N_STATES
from slungload.params import ParameterError

__all__ = ["TransferProblem", "PathConstraint", "path_constraints", "transfer_problem",
           "check_arrival_speed", "swing_floor_s"]


@dataclass(frozen=True)
class TransferProblem:
    """A rest-to-reference transfer of the formation (module docstring).

    Attributes
    ----------
    scenario_name : the scenario it comes from
    params : point-mass parameters p = [m, m_l, L, g, d] (5)
    x0 : start state (20) of the acceleration-driven model
    target_r0_ned_m, target_v_ned_m_s : the last reference segment r0 + v (t - t0), NED
    target_t0_s : t0, s (the arrival is not before it)
    gamma_bar_m : r1 - r2 held, NED m
    limits : the vehicles' limits
    zeta_max_rad : the swing limit |zeta| <= zeta_max, rad
    separation_tol_m : |(r1 - r2) - gamma_bar| per axis <= this, m
    collision_distance_m : |r1 - r2| >= this, m
    effort_weight : weight of the mean squared normalised jerk added to the time, s
    """

    scenario_name: str
    params: np.ndarray
    x0: np.ndarray
    target_r0_ned_m: np.ndarray
    target_v_ned_m_s: np.ndarray
    target_t0_s: float
    gamma_bar_m: np.ndarray
    limits: TransferLimits
    zeta_max_rad: float
    separation_tol_m: float
    collision_distance_m: float
    effort_weight: float = 0.0

    @property
    def zeta_max_deg(self) -> float:
        return math.degrees(self.zeta_max_rad)

    def target_midpoint(self, t_s):
        """The arrival midpoint at time t_s (NED m); t_s may be a CasADi expression."""
        if isinstance(t_s, (ca.MX, ca.SX)):
            return ca.DM(self.target_r0_ned_m) + ca.DM(self.target_v_ned_m_s) * (
                t_s - self.target_t0_s)
        return self.target_r0_ned_m + self.target_v_ned_m_s * (t_s - self.target_t0_s)

    @property
    def distance_m(self) -> float:
        """Horizontal distance from the start midpoint to the target at t0, m."""
        mid0 = 0.5 * (self.x0[0:3] + self.x0[3:6])
        return float(np.hypot(*(self.target_r0_ned_m - mid0)[0:2]))

    @property
    def rest_to_rest(self) -> bool:
        return bool(np.all(self.target_v_ned_m_s == 0.0))

    def terminal(self, x_end, t_end):
        """Terminal equality residuals (CasADi or numpy, 20 entries, zero at arrival)."""
        mid = 0.5 * (x_end[0:3] + x_end[3:6])
        gb, v = ca.DM(self.gamma_bar_m), ca.DM(self.target_v_ned_m_s)
        return ca.vertcat(mid - self.target_midpoint(t_end), x_end[0:3] - x_end[3:6] - gb,
                          x_end[6], x_end[7:10] - v, x_end[10:13] - v, x_end[13],
                          x_end[14:20])  # fmt: skip


@dataclass(frozen=True)
class PathConstraint:
    """``value(x, j, u) <= limit`` along the path (x state, j jerk, u the vehicles' forces,
    NED N, :attr:`AccelerationModel.forces`); ``squared``: value and limit are the squares
    of the quantity (smooth norms); ``unit`` of the quantity."""

    name: str
    unit: str
    value: Callable
    limit: float
    squared: bool = False
    on_input: bool = False


def path_constraints(problem: TransferProblem) -> list[PathConstraint]:
    """The transfer's path constraints (module docstring), each ``value <= limit``."""
    lim = problem.limits
    tan2 = math.tan(math.radians(lim.tilt_max_deg)) ** 2
    gb = problem.gamma_bar_m
    out = []
    for i, o in ((1, 0), (2, 3)):
        a, v, jj = slice(14 + o, 17 + o), slice(7 + o, 10 + o), slice(o, o + 3)

        out += [
            PathConstraint(f"acc_xy_{i}", "m/s^2", lambda x, j, u, a=a: x[a][0] ** 2
                           + x[a][1] ** 2, lim.acc_xy_m_s2**2, True),
            PathConstraint(f"acc_up_{i}", "m/s^2", lambda x, j, u, a=a: -x[a][2],
                           lim.acc_up_m_s2),
            PathConstraint(f"acc_down_{i}", "m/s^2", lambda x, j, u, a=a: x[a][2],
                           lim.acc_down_m_s2),
            PathConstraint(f"jerk_xy_{i}", "m/s^3", lambda x, j, u, jj=jj: j[jj][0] ** 2
                           + j[jj][1] ** 2, lim.jerk_m_s3**2, True, True),
            PathConstraint(f"jerk_z_{i}", "m/s^3", lambda x, j, u, jj=jj: j[jj][2] ** 2,
                           lim.jerk_m_s3**2, True, True),
            PathConstraint(f"speed_xy_{i}", "m/s", lambda x, j, u, v=v: x[v][0] ** 2
                           + x[v][1] ** 2, lim.speed_xy_m_s**2, True),
            PathConstraint(f"climb_{i}", "m/s", lambda x, j, u, v=v: -x[v][2],
                           lim.speed_up_m_s),
            PathConstraint(f"descent_{i}", "m/s", lambda x, j, u, v=v: x[v][2],
                           lim.speed_down_m_s),
            PathConstraint(f"tilt_{i}", "tan of the tilt", lambda x, j, u, o=o: (
                u[o] ** 2 + u[o + 1] ** 2)
                / ca.fmax(u[o + 2] ** 2, 1e-6), tan2, True),
            PathConstraint(f"thrust_max_{i}", "N", lambda x, j, u, o=o: ca.sumsqr(
                u[o:o + 3]), lim.thrust_max_n**2, True),
            PathConstraint(f"thrust_min_{i}", "N (upward, negated)",
                           lambda x, j, u, o=o: u[o + 2],
                           -lim.thrust_min_n),
        ]  # fmt: skip
    out += [
        PathConstraint("zeta", "rad", lambda x, j, u: x[6] ** 2, problem.zeta_max_rad**2,
                       True),
        *[PathConstraint(f"separation_{ax}", "m", lambda x, j, u, k=k: (
            x[k] - x[3 + k] - gb[k]) ** 2, problem.separation_tol_m**2, True)
          for k, ax in enumerate("xyz")],
        PathConstraint("collision", "m (negated)", lambda x, j, u: -ca.sumsqr(
            x[0:3] - x[3:6]), -problem.collision_distance_m**2),
    ]  # fmt: skip
    return out


def transfer_problem(scenario, *, zeta_max_deg: float = 2.5, profile=None, px4_params=None,
                     separation_tol_m: float = 0.2, effort_weight: float = 0.0,
                     payload_mass_kg: float | None = None, cable_length_m: float | None = None,
                     limits: TransferLimits | None = None) -> TransferProblem:
    """The transfer of ``scenario`` (a Scenario): from its initial hover (at rest, the
    payload hanging below the midpoint) to its reference's last segment, with the limits
    of ``profile`` (:func:`~slungload.optimal.limits.transfer_limits`).
    ``payload_mass_kg``, ``cable_length_m``: the model's (default the scenario's true ones);
    ``limits``: instead of the profile's."""
    for name, value in (("zeta_max_deg", zeta_max_deg), ("separation_tol_m", separation_tol_m),
                        ("effort_weight", effort_weight)):
        real = isinstance(value, int | float | np.integer | np.floating)
        if isinstance(value, bool) or not real:
            raise ParameterError(f"{name} = {value!r}: must be a number")
    if not (math.isfinite(zeta_max_deg) and 0.0 < zeta_max_deg < 45.0):
        raise ParameterError(f"zeta_max_deg = {zeta_max_deg!r}: must be in (0, 45) deg")
    if not (math.isfinite(separation_tol_m) and separation_tol_m > 0):
        raise ParameterError(f"separation_tol_m = {separation_tol_m!r}: must be > 0 m")
    if not (math.isfinite(effort_weight) and effort_weight >= 0):
        raise ParameterError(f"effort_weight = {effort_weight!r}: must be >= 0 s")
    sysp = scenario.system
    pm = sysp.pointmass()
    if payload_mass_kg is not None:
        pm = pm.model_copy(update={"payload_mass_kg": float(payload_mass_kg)})
    if cable_length_m is not None:
        pm = pm.model_copy(update={"cable_length_m": float(cable_length_m)})
    ini = scenario.initial
    r1, r2 = np.asarray(ini.r1_ned_m, float), np.asarray(ini.r2_ned_m, float)
    gb = np.asarray(scenario.formation.gamma_bar, float)
    if not np.allclose(r1 - r2, gb, atol=1e-9):
        raise ParameterError(f"initial r1 - r2 = {(r1 - r2).tolist()} m: the transfer starts "
                             f"in the formation, gamma_bar = {gb.tolist()} m")  # fmt: skip
    if any(np.any(np.asarray(v, float) != 0) for v in (ini.v1_ned_m_s, ini.v2_ned_m_s)):
        raise ParameterError("initial v1_ned_m_s, v2_ned_m_s: the transfer starts at rest "
                             "(both zero)")  # fmt: skip
    seg = scenario.reference.segments[-1]
    limits = limits or transfer_limits(scenario, profile, px4_params)
    x0 = np.zeros(N_STATES)
    x0[0:3], x0[3:6] = r1, r2
    return TransferProblem(
        scenario_name=scenario.name, params=pm.vector(), x0=x0,
        target_r0_ned_m=np.asarray(seg.r0_ned_m, float),
        target_v_ned_m_s=np.asarray(seg.v_ned_m_s, float),
        target_t0_s=float(seg.t_start_s), gamma_bar_m=gb,
        limits=limits,
        zeta_max_rad=math.radians(zeta_max_deg), separation_tol_m=float(separation_tol_m),
        collision_distance_m=float(scenario.formation.r_sph_m),
        effort_weight=float(effort_weight))


def check_arrival_speed(problem: TransferProblem) -> None:
    """ParameterError unless ``problem``'s arrival velocity (the reference's last segment)
    is within the vehicles' speed limits: a transfer to it must fly it, so above them none
    exists (IPOPT would only report the problem infeasible)."""
    v, lim = problem.target_v_ned_m_s, problem.limits
    where = f"the last reference segment's v_ned_m_s = {v.tolist()} m/s"
    speed = float(np.hypot(v[0], v[1]))
    if speed > lim.speed_xy_m_s:
        raise ParameterError(f"{where}: its horizontal speed {speed:g} m/s is above the "
                             f"transfer's limit {lim.speed_xy_m_s:g} m/s (MPC_XY_CRUISE, "
                             "and the smoother's speed limit when it flies): no transfer "
                             "can arrive on it")  # fmt: skip
    for name, value, limit in (("climb", -v[2], lim.speed_up_m_s),
                               ("descent", v[2], lim.speed_down_m_s)):
        if value > limit:
            raise ParameterError(f"{where}: its {name} speed {value:g} m/s is above the "
                                 f"transfer's limit {limit:g} m/s: no transfer can arrive "
                                 "on it")  # fmt: skip


def swing_floor_s(distance_m: float, zeta_max_rad: float, g_m_s2: float) -> float:
    """2 sqrt(D / (g tan zeta_max)), s: a rest-to-rest transfer of D whose payload's
    horizontal acceleration is at most g tan(zeta_max) (the cables' pull at the swing
    limit) cannot be faster."""
    return 2.0 * math.sqrt(distance_m / (g_m_s2 * math.tan(zeta_max_rad)))
