"""The vehicles' limits a transfer must respect, read under their PX4 names.

:func:`transfer_limits` takes a scenario and a PX4 profile (the one a run would fly with:
:func:`slungload.control.px4_params.flight_settings`) and returns :class:`TransferLimits`:

- ``MPC_TILTMAX_AIR``: the thrust vector's tilt from the vertical, deg;
- ``MPC_ACC_HOR``: the vehicles' horizontal acceleration (norm), m/s^2;
- ``MPC_ACC_UP_MAX`` / ``MPC_ACC_DOWN_MAX``: vertical acceleration up / down, m/s^2;
- ``MPC_JERK_AUTO``: the jerk (horizontal norm, and vertically), m/s^3;
- ``MPC_XY_CRUISE``: the horizontal speed, m/s, and, when the profile's set-point
  generator is the smoother (:class:`~slungload.control.setpoint.SetpointSmoother`), its
  speed limit as well (no set point may move faster: the lower of the two is used);
- ``MPC_Z_V_AUTO_UP`` / ``MPC_Z_V_AUTO_DN``: climb / descent speed, m/s;
- ``MPC_THR_MIN`` / ``MPC_THR_MAX``: the collective thrust as fractions of the vehicle's
  maximum (all rotors at their top speed, in the air density at the start altitude), N.

Names a profile does not give take PX4's defaults (those of
:class:`~slungload.control.px4_trajectory.Px4Trajectory` and
:class:`~slungload.control.cascade.CascadeGains`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from slungload.params import ParameterError

__all__ = ["TransferLimits", "transfer_limits", "limits_for_run", "max_thrust_n"]


@dataclass(frozen=True)
class TransferLimits:
    """Limits of each vehicle during a transfer (SI units, NED; see the module docstring).

    Attributes
    ----------
    tilt_max_deg : MPC_TILTMAX_AIR, deg
    acc_xy_m_s2 : MPC_ACC_HOR, m/s^2
    acc_up_m_s2, acc_down_m_s2 : MPC_ACC_UP_MAX, MPC_ACC_DOWN_MAX, m/s^2
    jerk_m_s3 : MPC_JERK_AUTO, m/s^3
    speed_xy_m_s : min(MPC_XY_CRUISE, the smoother's speed limit when it flies), m/s
    speed_up_m_s, speed_down_m_s : MPC_Z_V_AUTO_UP, MPC_Z_V_AUTO_DN, m/s
    thrust_min_n, thrust_max_n : MPC_THR_MIN, MPC_THR_MAX times the maximum thrust, N
    profile : the profile's name; generator : its set-point generator
    """

    tilt_max_deg: float
    acc_xy_m_s2: float
    acc_up_m_s2: float
    acc_down_m_s2: float
    jerk_m_s3: float
    speed_xy_m_s: float
    speed_up_m_s: float
    speed_down_m_s: float
    thrust_min_n: float
    thrust_max_n: float
    profile: str = ""
    generator: str = ""

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if isinstance(value, str):
                continue
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"TransferLimits.{name} = {value!r}: must be finite "
                                     "and > 0")  # fmt: skip
        if not self.tilt_max_deg < 90.0:
            raise ParameterError(f"TransferLimits.tilt_max_deg = {self.tilt_max_deg!r}: "
                                 "must be below 90 deg")  # fmt: skip
        if not self.thrust_min_n < self.thrust_max_n:
            raise ParameterError(f"TransferLimits.thrust_min_n = {self.thrust_min_n!r}: "
                                 f"must be below thrust_max_n = {self.thrust_max_n!r}")

    def px4_names(self) -> dict[str, float]:
        """The limits under the PX4 names they come from (thrust limits in N)."""
        return {"MPC_TILTMAX_AIR": self.tilt_max_deg, "MPC_ACC_HOR": self.acc_xy_m_s2,
                "MPC_ACC_UP_MAX": self.acc_up_m_s2, "MPC_ACC_DOWN_MAX": self.acc_down_m_s2,
                "MPC_JERK_AUTO": self.jerk_m_s3, "MPC_XY_CRUISE": self.speed_xy_m_s,
                "MPC_Z_V_AUTO_UP": self.speed_up_m_s, "MPC_Z_V_AUTO_DN": self.speed_down_m_s,
                "MPC_THR_MIN": self.thrust_min_n, "MPC_THR_MAX": self.thrust_max_n}


def max_thrust_n(system, altitude_m: float) -> float:
    """The vehicle's collective thrust with every rotor at its top speed, N, in the ISA
    density at ``altitude_m`` (m above the ground's datum), as the cascade's thrust limit
    counts it (the airframe's rotors and their axes; thrust coefficient from the rotor's
    hover solution)."""
    from slungload.model.environment import geopotential_altitude_m, isa_density_kg_m3
    from slungload.model.multirotor import multirotor_geometry
    from slungload.model.rotor import hover_solution

    geometry = multirotor_geometry(system.vehicle, system.rotor, system.propeller,
                                   system.cable)  # fmt: skip
    ref = hover_solution(200.0, 1.0, system.propeller, system.rotor)  # per unit density
    omega_max = system.rotor.max_speed_rad_s
    axial = float(np.sum(-geometry.rotor_axes_b[:, 2]))  # rotors' thrust along body -z
    rho = isa_density_kg_m3(geopotential_altitude_m(altitude_m))
    return float(axial * ref.thrust / 200.0**2 * omega_max**2 * rho)


def transfer_limits(scenario, profile=None, px4_params=None) -> TransferLimits:
    """The limits of ``scenario`` flown with ``profile`` (name, path or None: the default
    profile), the scenario's ``[px4]`` table and ``px4_params`` (name -> value) applied."""
    from slungload.control.px4_params import flight_settings
    from slungload.control.px4_trajectory import Px4Trajectory
    from slungload.control.setpoint import SetpointSmoother

    settings = flight_settings(profile, scenario.px4, scenario.setpoint_generator, px4_params)
    traj = settings.trajectory or Px4Trajectory()
    from dataclasses import replace

    given = {k: v for k, v in settings.params.items() if hasattr(traj, k)}
    traj = replace(traj, **given)
    gains = settings.gains
    speed = traj.MPC_XY_CRUISE
    if settings.generator == "smoother":
        speed = min(speed, SetpointSmoother().speed_xy_max_m_s)
    return _limits(scenario, gains, traj, speed, settings.profile, settings.generator)


def limits_for_run(context) -> TransferLimits:
    """The limits a run flies with (a :class:`~slungload.sim.context.RunContext`): its
    cascade's tilt and thrust fractions, its PX4 generator's settings (PX4's defaults with
    the smoother) and, with the smoother, the lower of MPC_XY_CRUISE and its speed limit."""
    from slungload.control.px4_trajectory import Px4Trajectory

    sc, gains = context.scenario, context.gains
    traj = context.trajectory or Px4Trajectory()
    speed = traj.MPC_XY_CRUISE
    generator = "px4" if context.trajectory is not None else "smoother"
    if context.trajectory is None:
        speed = min(speed, context.smoother.speed_xy_max_m_s)
    return _limits(sc, gains, traj, speed, "", generator)


def _limits(scenario, gains, traj, speed_xy_m_s: float, profile: str,
            generator: str) -> TransferLimits:
    """The limits from a cascade's ``gains`` (tilt, thrust fractions), a PX4 generator's
    settings ``traj`` and the horizontal speed limit, at the scenario's start altitude."""
    altitude = scenario.system.environment.ground_altitude_m - float(
        scenario.initial.r1_ned_m[2])
    t_max = max_thrust_n(scenario.system, altitude)
    return TransferLimits(
        tilt_max_deg=float(gains.tilt_max_deg), acc_xy_m_s2=float(traj.MPC_ACC_HOR),
        acc_up_m_s2=float(traj.MPC_ACC_UP_MAX), acc_down_m_s2=float(traj.MPC_ACC_DOWN_MAX),
        jerk_m_s3=float(traj.MPC_JERK_AUTO), speed_xy_m_s=float(speed_xy_m_s),
        speed_up_m_s=float(traj.MPC_Z_V_AUTO_UP), speed_down_m_s=float(traj.MPC_Z_V_AUTO_DN),
        thrust_min_n=float(gains.thrust_min_fraction * t_max),
        thrust_max_n=float(gains.thrust_max_fraction * t_max),
        profile=profile, generator=generator)
