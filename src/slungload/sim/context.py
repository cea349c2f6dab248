"""What a run starts from: the options checked, the trim, the noise, the on-board models.

:func:`run_context` builds a :class:`RunContext` from a scenario and the run's options (the
part of :func:`slungload.sim.prepare.prepare_run`, the one pass from a scenario to what a
run needs, that the plug-ins see).
Plug-ins receive it in ``prepare(context)``, ``reset(context)`` and their
``parameters(context)``: it holds everything the flight software may know (the scenario,
its :class:`~slungload.sim.onboard_model.OnboardModel`: the on-board payload mass, cable
length, local gravity, tick and delay; the payload mass fed forward and the point-mass
linearisation the on-board estimator uses; the linearised closed loop at that model for
plug-ins that set themselves up on it), what each plug-in's ``prepare`` returned, and the
simulation's start (trim, initial state, noise, wind).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from dataclasses import fields as dataclass_fields

import numpy as np

from slungload.control.cascade import CascadeGains
from slungload.control.px4_trajectory import Px4Trajectory
from slungload.control.setpoint import SetpointSmoother
from slungload.model.environment import wind_series
from slungload.model.linear import LinearModel, equilibrium_force, equilibrium_force_affine
from slungload.model.plant import Plant, plant_parameters
from slungload.model.trim import TrimResult, initial_state
from slungload.params import ParameterError
from slungload.sim.onboard_model import OnboardModel, onboard_linearization, onboard_model
from slungload.sim.scenario import Scenario
from slungload.sim.sensors import SensorNoise, draw_sensor_noise

__all__ = ["RunContext", "PC_LAWS", "TICK_S", "onboard_linearization", "run_context",
           "smoother_settings"]

TICK_S = 0.01  # the plant's tick (PlantOptions: 5 RK4 steps at 500 Hz)
PC_LAWS = ("paper", "feedforward")


@dataclass(frozen=True)
class RunContext:
    """One run's start and what the flight software knows.

    scenario; gains : the cascade's; smoother : the set-point generator's settings;
    pc : payload control on; pc_law : ``"paper"`` or ``"feedforward"``; seed; n_ticks;
    dt_s : the flight computer's tick, s; delay_ticks : t_d in ticks; x0 : plant state;
    trimmed : the trim it starts from; yaw_rad (2); g_fc : the flight computer's gravity,
    m/s^2; noise : the run's sensor noise; winds : (n_ticks, 3) NED m/s;
    m_ff : payload mass the flight software starts with, kg: the known on-board mass
    ``estimation.payload_mass_kg``, else the prior ``estimation.payload_mass_prior_kg``
    (0: no payload assumed); u_ff : u_bar(m_ff) (6, NED N); linear : the on-board
    point-mass linearisation at m_ff (None when no mass is known or assumed: then no swing
    estimator runs); trajectory : PX4's set-point generator's settings when the run uses
    it (then ``smoother`` is unused), else None; onboard : the
    :class:`~slungload.sim.onboard_model.OnboardModel` (``g_fc`` and ``cable_length_m``
    are its gravity and nominal cable length); prepared : plug-in kind
    (``"estimator"``, ``"payload_controller"``) -> what that plug-in's ``prepare``
    returned for this run (:meth:`preparation`); closed_loop : the run's closed-loop tick
    linearised at the on-board model, for a plug-in's ``prepare``
    (:class:`~slungload.sim.loop_modes.OnboardLoop`, set by
    :func:`~slungload.sim.prepare.prepare_run`). Nothing here holds the plant's payload
    mass: the flight software's parameters are made from this context and the scenario's
    ``estimation`` section.
    """

    scenario: Scenario
    gains: CascadeGains
    smoother: SetpointSmoother
    pc: bool
    pc_law: str
    seed: int
    n_ticks: int
    dt_s: float
    delay_ticks: int
    x0: np.ndarray
    trimmed: TrimResult
    yaw_rad: np.ndarray
    noise: SensorNoise
    winds: np.ndarray
    m_ff: float
    u_ff: np.ndarray
    linear: LinearModel | None
    onboard: OnboardModel
    trajectory: Px4Trajectory | None = None
    prepared: Mapping[str, object] = field(default_factory=dict)
    closed_loop: object | None = None

    @property
    def g_fc(self) -> float:
        """The flight computer's (local) gravity, m/s^2."""
        return self.onboard.g_m_s2

    @property
    def cable_length_m(self) -> float:
        """The cable length the on-board models use, m."""
        return self.onboard.cable_length_m

    def preparation(self, kind: str):
        """What the ``kind`` plug-in's ``prepare`` returned for this run; a RuntimeError
        when it has not been prepared (:func:`~slungload.sim.prepare.prepare_run` prepares
        each active plug-in)."""
        try:
            return self.prepared[kind]
        except KeyError:
            raise RuntimeError(f"the {kind.replace('_', ' ')} was not prepared for this run "
                               "(run it through slungload.sim.runner.run_scenario or "
                               "slungload.sim.prepare.prepare_run)") from None

    @property
    def has_estimator(self) -> bool:
        return self.linear is not None

    @property
    def mass_unknown(self) -> bool:
        """The payload mass is not known on board: it is estimated and adapted to."""
        return self.scenario.estimation.payload_mass_kg is None

    def u_ff_affine(self) -> tuple[np.ndarray, np.ndarray]:
        """u_bar (Eq. 22, both agents) = base + m_l per_kg with the on-board cable length
        and gravity: (base NED N, per_kg NED N/kg)."""
        return equilibrium_force_affine(self.onboard.point_mass(),
                                        self.scenario.formation.gamma_bar)

    def linear_at(self, payload_mass_kg: float) -> LinearModel:
        """The on-board linearisation for an assumed payload mass, kg (memoised)."""
        return self.onboard.linearization(payload_mass_kg)

    def with_linear(self, linear: LinearModel) -> RunContext:
        """This context with another on-board linearisation (the swing-model table)."""
        return replace(self, linear=linear)


def smoother_settings(template: SetpointSmoother | None, dt_s: float) -> SetpointSmoother:
    """The set-point generator's settings (``template``'s or the defaults) at ``dt_s``."""
    template = template or SetpointSmoother()
    values = {f.name: getattr(template, f.name) for f in dataclass_fields(template)}
    return SetpointSmoother(**(values | {"dt_s": dt_s}))


def check_run_options(scenario: Scenario, payload_control: bool | None, pc_law: str,
                      smoother: SetpointSmoother | None) -> bool:  # fmt: skip
    """Validate the options of a run; returns whether payload control is on."""
    if pc_law not in PC_LAWS:
        raise ParameterError(f"pc_law = {pc_law!r}: must be 'paper' or 'feedforward'")
    pc = scenario.payload_control.enabled if payload_control is None else payload_control
    est = scenario.estimation
    if pc and est.payload_mass_kg is None and est.payload_mass_prior_kg is None:
        raise ParameterError("payload control needs the filter's payload mass "
                             "(scenario.estimation.payload_mass_kg is not set) or a prior "
                             "(estimation.payload_mass_prior_kg)")
    if pc and pc_law == "feedforward" and smoother is not None and not math.isfinite(
            smoother.bandwidth_rad_s):
        raise ParameterError("pc_law = 'feedforward' feeds a_PC through the set-point "
                             "generator: it needs a finite smoother bandwidth_rad_s")
    return pc


def run_context(scenario: Scenario, plant: Plant, trim_fn, payload_control=None, *,
                gains: CascadeGains | None = None, seed=None, duration_s=None,
                pc_law: str = "paper", smoother=None,
                feedforward_payload_kg=None, trajectory=None) -> RunContext:  # fmt: skip
    """Validate a run's options and build its :class:`RunContext`. ``trim_fn(r1, r2, yaw,
    wind, p)`` trims ``plant`` with plant parameters p = [m_l, L, K, C] (builds memoise it).

    ``feedforward_payload_kg``: the mass in u_bar at the start (default the on-board mass
    ``estimation.payload_mass_kg`` or, when that is unknown, the prior
    ``estimation.payload_mass_prior_kg``, or 0: no payload assumed). The plant's payload
    mass (``system.payload``) goes to the plant and the trim only, never to the flight
    software. ``trajectory``: PX4's generator's settings (:class:`Px4Trajectory`) when the
    run uses it, at the flight computer's tick."""
    pc = check_run_options(scenario, payload_control, pc_law, smoother)
    sysp = scenario.system
    seed = scenario.seed if seed is None else seed
    dt = scenario.sensors.dt_s
    n = round((scenario.duration_s if duration_s is None else duration_s) / dt)
    gamma_bar = scenario.formation.gamma_bar
    wind = np.asarray(sysp.environment.wind_ned_m_s, float)
    p = plant_parameters(sysp)
    ini = scenario.initial
    yaw = np.radians(scenario.reference.yaw_setpoint_deg)
    trimmed = trim_fn(ini.r1_ned_m, ini.r2_ned_m, yaw, wind, p)
    eta0 = None if ini.eta1_deg is None else np.radians([ini.eta1_deg, ini.eta2_deg])
    zeta0 = None if ini.zeta_deg is None else math.radians(ini.zeta_deg)
    x = initial_state(plant, trimmed, zeta_rad=zeta0, eta_rad=eta0)
    for i, v0 in ((1, ini.v1_ned_m_s), (2, ini.v2_ned_m_s)):
        x[plant.vehicle_slices(i)["v"]] = v0
    noise = draw_sensor_noise(scenario.sensors, n, seed)
    winds = wind_series(sysp.environment, n, dt, airspeed_m_s=float(np.linalg.norm(wind)),
                        altitude_m=-float(ini.r1_ned_m[2]))  # fmt: skip
    onboard = onboard_model(scenario)
    m_filter = onboard.payload_mass_kg
    m_ff = feedforward_payload_kg
    if m_ff is None:
        m_ff = m_filter if m_filter is not None else 0.0
    if not (math.isfinite(m_ff) and m_ff >= 0):
        raise ParameterError(f"feedforward_payload_kg = {m_ff!r}: must be a finite mass >= 0")
    u_ff = (equilibrium_force(onboard.point_mass(m_ff), gamma_bar) if m_ff > 0
            else equilibrium_force_affine(onboard.point_mass(), gamma_bar)[0])
    lin = onboard.linearization() if m_filter is not None and m_filter > 0 else None
    return RunContext(scenario, gains or CascadeGains(), smoother_settings(smoother, dt), pc,
                      pc_law, seed, n, dt, scenario.sensors.delay_samples, x, trimmed, yaw,
                      noise, np.ascontiguousarray(winds, dtype=float), m_ff, u_ff, lin,
                      onboard, None if trajectory is None else replace(trajectory, dt_s=dt))
