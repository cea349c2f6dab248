"""What the flight software may know of the world, worked out once from a scenario.

The plant flies the true system (``scenario.system``); the flight computers model it
with what they are told: the payload mass ``estimation.payload_mass_kg`` (or, when it is
not known on board, the prior ``estimation.payload_mass_prior_kg``; never the true
one), the nominal cable length ``estimation.cable_length_m`` (default the true one), the
local gravity (WGS84 normal gravity at the site's latitude and agent 1's starting
height), the formation, the tick and the link delay. :func:`onboard_model` gives that as
one :class:`OnboardModel`; every on-board consumer (the run's context, the estimator's
linearisation, the shaper's tuning, the MPC's prediction model) reads it from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slungload.core.cache import BoundedCache
from slungload.model.environment import wgs84_gravity_m_s2
from slungload.model.linear import LinearModel, linearize
from slungload.params import Formation, ParameterError, PointMassParams, SystemParams

__all__ = ["OnboardModel", "onboard_model", "onboard_linearization"]

_LINEARISATIONS: BoundedCache[LinearModel] = BoundedCache("on-board linearisations", 64)


@dataclass(frozen=True)
class OnboardModel:
    """The flight software's model of the world (module docstring).

    Attributes
    ----------
    vehicle_mass_kg : each vehicle's mass, kg
    payload_mass_kg : the payload mass the on-board models assume, kg: the known one, else
        the prior; None when neither is given (no swing model, no payload assumed)
    payload_mass_known : whether ``estimation.payload_mass_kg`` is given (else the mass
        is estimated in flight and adapted to)
    cable_length_m : the nominal cable length, m
    g_m_s2 : local gravity, m/s^2
    gamma_bar_m : the formation's r1 - r2, NED m
    hover_ned_m : the formation's midpoint at the start, NED m
    dt_s : the flight computer's tick, s
    delay_ticks : the link delay t_d in ticks
    system : ``scenario.system`` as the flight computers model it (the on-board payload
        mass and cable length in place of the true ones); None without a payload mass
    """

    vehicle_mass_kg: float
    payload_mass_kg: float | None
    payload_mass_known: bool
    cable_length_m: float
    g_m_s2: float
    gamma_bar_m: tuple[float, float, float]
    hover_ned_m: tuple[float, float, float]
    dt_s: float
    delay_ticks: int
    system: SystemParams | None

    def require_payload_mass(self, who: str) -> float:
        """The assumed payload mass, kg; a ParameterError saying ``who`` needs one."""
        if self.payload_mass_kg is None:
            raise ParameterError(f"{who} needs estimation.payload_mass_kg or "
                                 "estimation.payload_mass_prior_kg (the on-board model's "
                                 "payload mass; the flight software never reads the true "
                                 "one)")  # fmt: skip
        return self.payload_mass_kg

    def point_mass(self, payload_mass_kg: float | None = None) -> PointMassParams:
        """The point-mass model (Eqs. 30-32) with the on-board constants and
        ``payload_mass_kg`` (kg; None: the record's default, for uses that do not read
        it, such as :func:`~slungload.model.linear.equilibrium_force_affine`)."""
        mass = {} if payload_mass_kg is None else {"payload_mass_kg": payload_mass_kg}
        return PointMassParams(vehicle_mass_kg=self.vehicle_mass_kg,
                               cable_length_m=self.cable_length_m, g_m_s2=self.g_m_s2, **mass)

    def linearization(self, payload_mass_kg: float | None = None) -> LinearModel:
        """The on-board point-mass linearisation at ``payload_mass_kg`` (default the
        assumed one), memoised (:func:`onboard_linearization`)."""
        m_l = self.require_payload_mass("the on-board linearisation") if (
            payload_mass_kg is None) else payload_mass_kg
        return onboard_linearization(self.vehicle_mass_kg, m_l, self.cable_length_m,
                                     self.g_m_s2, self.gamma_bar_m, self.dt_s)


def onboard_model(scenario) -> OnboardModel:
    """``scenario``'s :class:`OnboardModel` (module docstring)."""
    est = scenario.estimation
    sysp = scenario.system
    m_l = est.payload_mass_kg if est.payload_mass_kg is not None else est.payload_mass_prior_kg
    length = sysp.cable.length_m if est.cable_length_m is None else float(est.cable_length_m)
    env = sysp.environment
    ini = scenario.initial
    height = env.ground_altitude_m - float(ini.r1_ned_m[2])
    g = float(wgs84_gravity_m_s2(math.radians(env.latitude_deg), height))
    system = None
    if m_l is not None:
        system = sysp.model_copy(update={
            "payload": sysp.payload.model_copy(update={"mass_kg": float(m_l)}),
            "cable": sysp.cable.model_copy(update={"length_m": length})})  # fmt: skip
    mid = (np.asarray(ini.r1_ned_m, float) + np.asarray(ini.r2_ned_m, float)) / 2
    return OnboardModel(
        vehicle_mass_kg=float(sysp.vehicle.mass_kg),
        payload_mass_kg=None if m_l is None else float(m_l),
        payload_mass_known=est.payload_mass_kg is not None, cable_length_m=length, g_m_s2=g,
        gamma_bar_m=tuple(float(v) for v in scenario.formation.gamma_bar_m),
        hover_ned_m=tuple(float(v) for v in mid), dt_s=scenario.sensors.dt_s,
        delay_ticks=scenario.sensors.delay_samples, system=system)  # fmt: skip


def onboard_linearization(vehicle_mass_kg: float, payload_mass_kg: float, cable_length_m: float,
                          g_m_s2: float, gamma_bar_m, dt_s: float) -> LinearModel:  # fmt: skip
    """The on-board point-mass linearisation about the hover of formation ``gamma_bar_m``
    (m), discretised at ``dt_s``: memoised per process on exactly these numbers (runs that
    differ in seed or controller share it). Its arrays are read-only."""
    key = (float(vehicle_mass_kg), float(payload_mass_kg), float(cable_length_m),
           float(g_m_s2), *(float(v) for v in np.ravel(gamma_bar_m)), float(dt_s))
    hit = _LINEARISATIONS.get(key)
    if hit is None:
        hit = linearize(PointMassParams(vehicle_mass_kg=vehicle_mass_kg,
                                        payload_mass_kg=payload_mass_kg,
                                        cable_length_m=cable_length_m, g_m_s2=g_m_s2),
                        Formation(gamma_bar_m=tuple(float(v) for v in np.ravel(gamma_bar_m))),
                        dt_s)  # fmt: skip
        for value in vars(hit).values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
        _LINEARISATIONS.put(key, hit)
    return hit
