"""Physical plausibility of a scenario, checked at run start against the vehicles themselves.

Before anything is built or simulated, :func:`check_plausible` asks whether the vehicles
of ``scenario.system`` can lift and hold what the scenario demands. Every limit comes from
the scenario, none is a fixed number:

- thrust capacity of one vehicle, N: its rotors (the layout's count, canted ones by their
  vertical component) at ``rotor.max_speed_rad_s``
  in hover at the site's air density (ISA at the site's altitude plus the start altitude);
- the demand on vehicle i, N (NED): the point-mass hover force u_bar_i (Eq. 22) with the
  payload mass in question, minus the wind's drag on the vehicle (its drag areas) and half
  the wind's drag on the payload (its reference area and drag coefficient), i.e. the
  thrust vector that holds the hover *in this wind*; its tilt is the angle from vertical,
  arccos(-f_z / |f|);
- payload masses checked: the true payload, every ``payload_changes`` mass, the on-board
  mass and the prior the flight software starts from (each must be one the vehicles can
  lift); the prior must lie in ``estimation.mass_bounds_kg``;
- the on-board cable length: the mass Theorem 1 would read from the start hover with
  that length (the hover's tilt, its disturbance force) must be a real root inside
  ``estimation.mass_bounds_kg``.

A refusal is a :class:`~slungload.params.ParameterError` naming the field, its value, the
demand (with the wind) and what the vehicles can give. :func:`envelope` gives the flight
envelope a run must stay in (derived from the scenario) and :func:`envelope_violation`
says when a state left it. :func:`estimate_problem` says why a reported mass estimate is
not physical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slungload.model.trim import tilt_from_vertical_deg, wind_thrust_demand
from slungload.params import ParameterError, PointMassParams

__all__ = ["Envelope", "check_plausible", "envelope", "envelope_violation",
           "estimate_problem", "thrust_capacity_n", "hover_demand_n",
           "series_envelope_violation"]  # fmt: skip


def _air_density(scenario) -> float:
    from slungload.model.environment import geopotential_altitude_m, isa_density_kg_m3

    env = scenario.system.environment
    height = env.ground_altitude_m + max(0.0, -float(scenario.initial.r1_ned_m[2]))
    return float(isa_density_kg_m3(geopotential_altitude_m(height)))


def thrust_capacity_n(scenario) -> float:
    """Largest thrust one vehicle's rotors give in hover at the site's air, N."""
    from slungload.model.multirotor import multirotor_geometry
    from slungload.model.rotor import hover_solution

    sysp = scenario.system
    one = hover_solution(sysp.rotor.max_speed_rad_s, _air_density(scenario), sysp.propeller,
                         sysp.rotor)  # fmt: skip
    geometry = multirotor_geometry(sysp.vehicle, sysp.rotor, sysp.propeller, sysp.cable)
    return float(np.sum(-geometry.rotor_axes_b[:, 2])) * one.thrust


def hover_demand_n(scenario, payload_kg: float) -> np.ndarray:
    """The thrust vectors (2, 3), NED, N, that hold the scenario's formation in hover with
    a payload of ``payload_kg`` in the scenario's constant wind (point-mass model)."""
    from slungload.model.linear import equilibrium_force

    sysp = scenario.system
    pm = PointMassParams(vehicle_mass_kg=sysp.vehicle.mass_kg, payload_mass_kg=payload_kg,
                         cable_length_m=sysp.cable.length_m, g_m_s2=sysp.g_m_s2)  # fmt: skip
    u_bar = equilibrium_force(pm, scenario.formation.gamma_bar)
    return wind_thrust_demand(sysp, u_bar, sysp.environment.wind_ned_m_s,
                              _air_density(scenario))


def _lift_problem(scenario, payload_kg: float, capacity: float) -> str | None:
    demand = hover_demand_n(scenario, payload_kg)
    norms = np.linalg.norm(demand, axis=1)
    i = int(np.argmax(norms))
    if norms[i] <= capacity:
        return None
    wind = np.asarray(scenario.system.environment.wind_ned_m_s, float)
    in_wind = (f" in the {np.linalg.norm(wind):.3g} m/s wind" if np.any(wind) else "")
    return (f"holding it{in_wind} asks vehicle {i + 1} for {norms[i]:.4g} N at "
            f"{tilt_from_vertical_deg(demand[i]):.1f} deg from vertical; its rotors give at most "
            f"{capacity:.4g} N (system.rotor.max_speed_rad_s = "
            f"{scenario.system.rotor.max_speed_rad_s:g} rad/s)")


def _onboard_length_problem(scenario, length_m: float) -> str | None:
    """Why the mass Theorem 1 reads from the still-air start hover with the on-board cable
    length ``length_m`` is not a mass in ``mass_bounds_kg``, or None."""
    from slungload.estimation.payload_mass import mass_quadratic

    sysp = scenario.system
    lo, hi = scenario.estimation.mass_bounds_kg
    true_l = sysp.cable.length_m
    pm = PointMassParams(vehicle_mass_kg=sysp.vehicle.mass_kg,
                         payload_mass_kg=sysp.payload.mass_kg, cable_length_m=true_l,
                         g_m_s2=sysp.g_m_s2)  # fmt: skip
    from slungload.model.linear import equilibrium_force

    f1 = equilibrium_force(pm, scenario.formation.gamma_bar)[:3]
    alpha = math.radians(tilt_from_vertical_deg(f1))
    q = mass_quadratic(1, alpha, (0.0, 0.0, 0.0), scenario.formation.gamma_bar, length_m,
                       sysp.vehicle.mass_kg, sysp.g_m_s2)  # fmt: skip
    roots = [r for r in q.roots if lo <= r <= hi]
    if roots:
        return None
    shown = ", ".join(f"{r:.4g}" for r in q.roots) or "none (complex)"
    return (f"with it, Theorem 1 reads the start hover (true payload "
            f"{sysp.payload.mass_kg:g} kg on {true_l:g} m) as {shown} kg, no mass in "
            f"estimation.mass_bounds_kg = [{lo:g}, {hi:g}]")


def check_plausible(scenario) -> None:
    """Raise :class:`ParameterError` (one line: the field, its value, the true cause) unless
    the scenario's vehicles can lift and hold every payload mass it asks for, in its wind,
    and its on-board model and prior are physical (see the module docstring)."""
    est = scenario.estimation
    lo, hi = est.mass_bounds_kg
    prior = est.payload_mass_prior_kg
    if prior is not None and not lo <= prior <= hi:
        raise ParameterError(f"estimation.payload_mass_prior_kg = {prior:g}: outside "
                             f"estimation.mass_bounds_kg = [{lo:g}, {hi:g}]")
    capacity = thrust_capacity_n(scenario)
    masses = [("system.payload.mass_kg", scenario.system.payload.mass_kg)]
    masses += [(f"payload_changes.{k}.mass_kg", c.mass_kg)
               for k, c in enumerate(scenario.payload_changes)]  # fmt: skip
    masses += [(f"estimation.{n}", v) for n, v in
               (("payload_mass_kg", est.payload_mass_kg), ("payload_mass_prior_kg", prior))
               if v is not None]  # fmt: skip
    for field, mass in masses:
        why = _lift_problem(scenario, mass, capacity)
        if why is not None:
            raise ParameterError(f"{field} = {mass:g}: the vehicles cannot lift this payload: "
                                 f"{why}")
    if est.cable_length_m is not None and est.cable_length_m != scenario.system.cable.length_m:
        why = _onboard_length_problem(scenario, est.cable_length_m)
        if why is not None:
            raise ParameterError(f"estimation.cable_length_m = {est.cable_length_m:g}: not "
                                 f"a plausible on-board cable length: {why}")


@dataclass(frozen=True)
class Envelope:
    """Where a run's results mean anything: NED z of every body at most ``ground_z_m``
    (the ground, z = 0 at the site; down is positive), at least ``ceiling_z_m``, and every
    body's speed at most ``max_speed_m_s``."""

    ground_z_m: float
    ceiling_z_m: float
    max_speed_m_s: float


def envelope(scenario) -> Envelope:
    """The flight envelope of ``scenario``: the ground (NED z = 0); a ceiling as far
    above the highest of the start and the reference points as that point is above the
    ground (at least one cable length); a speed limit of twice the speed a free fall from
    the ceiling reaches plus the wind, the fastest a body of this scenario can honestly
    move (far above any speed its flight software commands)."""
    points = [float(scenario.initial.r1_ned_m[2]), float(scenario.initial.r2_ned_m[2])]
    ends = [seg.t_start_s for seg in scenario.reference.segments] + [scenario.duration_s]
    times = np.concatenate([np.linspace(0.0, scenario.duration_s, 201), ends,
                            np.nextafter(ends, -np.inf)])  # fmt: skip
    points += [float(scenario.reference.position(t)[2]) for t in times if t >= 0.0]
    highest = -min(points)
    height = max(highest, scenario.system.cable.length_m)
    ceiling = -(highest + height)
    fall = math.sqrt(2.0 * scenario.system.g_m_s2 * (highest + height))
    wind = float(np.linalg.norm(scenario.system.environment.wind_ned_m_s))
    return Envelope(0.0, ceiling, 2.0 * fall + wind)


_BODIES = ("vehicle 1", "vehicle 2", "payload")


def envelope_violation(env: Envelope, positions_ned_m: np.ndarray,
                       velocities_ned_m_s: np.ndarray, names=_BODIES) -> str | None:
    """Why bodies at ``positions_ned_m`` (k, 3) moving at ``velocities_ned_m_s`` (k, 3)
    are outside ``env``, or None."""
    for name, r, v in zip(names, positions_ned_m, velocities_ned_m_s, strict=True):
        if r[2] > env.ground_z_m:
            return f"{name} below the ground (NED z = {r[2]:.2f} m)"
        if r[2] < env.ceiling_z_m:
            return (f"{name} ran away upwards (NED z = {r[2]:.1f} m, above the envelope's "
                    f"{env.ceiling_z_m:.1f} m)")
        speed = float(np.linalg.norm(v))
        if speed > env.max_speed_m_s:
            return (f"{name} ran away at {speed:.1f} m/s (the envelope's limit is "
                    f"{env.max_speed_m_s:.1f} m/s)")
    return None


def estimate_problem(mass_kg: float | None, bounds_kg) -> str | None:
    """Why the reported payload mass estimate ``mass_kg`` is not physical (not a finite
    mass in ``bounds_kg``), or None (also for no estimate)."""
    if mass_kg is None:
        return None
    lo, hi = bounds_kg
    if not math.isfinite(mass_kg) or mass_kg <= 0:
        return f"{mass_kg:g} kg is not a physical mass"
    if not lo <= mass_kg <= hi:
        return f"{mass_kg:g} kg is outside estimation.mass_bounds_kg = [{lo:g}, {hi:g}]"
    return None


def series_envelope_violation(env: Envelope, series) -> str | None:
    """When and why the run logged in ``series`` (``t_s``, ``r1_ned_m``, ``r2_ned_m``,
    ``r_payload_ned_m``) first left ``env`` (speeds from the positions' differences), as
    ``"t = ... s: ..."``, or None."""
    t = np.asarray(series["t_s"], float)
    if len(t) < 2:
        return None
    bodies = [np.asarray(series[k], float) for k in ("r1_ned_m", "r2_ned_m",
                                                     "r_payload_ned_m")]  # fmt: skip
    dt = np.diff(t)[:, None]
    speeds = [np.linalg.norm(np.diff(r, axis=0) / dt, axis=1) for r in bodies]
    first = None
    for name, r, v in zip(_BODIES, bodies, speeds, strict=True):
        bad = np.flatnonzero((r[1:, 2] > env.ground_z_m) | (r[1:, 2] < env.ceiling_z_m)
                             | (v > env.max_speed_m_s))  # fmt: skip
        if len(bad) and (first is None or bad[0] < first[0]):
            first = (bad[0], name)
    if first is None:
        return None
    k = first[0] + 1
    vel = [np.diff(r, axis=0)[k - 1] / dt[k - 1, 0] for r in bodies]
    why = envelope_violation(env, np.array([r[k] for r in bodies]), np.array(vel))
    return f"t = {t[k]:.3f} s: left the flight envelope: {why}"
