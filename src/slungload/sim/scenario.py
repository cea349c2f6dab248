"""Scenarios: everything one closed-loop run needs, as a typed, validated TOML record.

A :class:`Scenario` holds the plant's constants (``system``, a :class:`SystemParams`; the
constant wind is ``system.environment.wind_ned_m_s``), the start (``initial``), the
reference point the formation follows (``reference``, Sec. 4.2), the formation and its
collision avoidance (``formation``, Eqs. 44-46), the payload controller (``payload_control``,
Eq. 47), the estimators (``estimation``: FGDF of Sec. 3.2, Theorem 1), the sensors
(``sensors``, Sec. 4.3), injected set-point disturbances (``disturbances``, Case 3), the
stop criterion that defines the maneuver time t_m (``stop``, Sec. 4.4), the run's length
and the random seed.

The paper's cases ship as package data, ``slungload/data/case1.toml`` ... ``case3.toml``;
:func:`load_scenario` reads them by name, or any file by path. Like every
:class:`~slungload.params.Record`, a scenario is immutable, rejects unknown keys and raises
:class:`~slungload.params.ParameterError` naming the field, the value and the allowed range,
e.g. ``Scenario.formation.r_sph_m = 6.0: must be below |gamma_bar|/2 = 5 m (Eq. 44)``.

Derived sections. ``system.formation`` (the hover about which the models are linearised)
and ``system.sampling`` (flight-computer timing) are not written in a scenario: they follow
from ``formation.gamma_bar_m`` (with r1 = r_r(0) + gamma_bar/2) and from
``sensors.rate_hz`` / ``sensors.delay_s``. A scenario that does give them must give exactly
the derived values; :meth:`Scenario.to_dict` and :meth:`Scenario.to_toml` leave them out,
so every quantity has one place in the file.

Frames and units: positions and velocities in the Earth NED frame (z down), m and m/s;
angles in degrees where the field name says ``_deg``; times in seconds.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, Field, model_validator

from slungload.control.payload_mpc import MPCSpec
from slungload.estimation.kalman import DEFAULT_Q_RAD2_S4
from slungload.limits import RUN_BYTES_PER_TICK, memory_problem
from slungload.optimal.nmpc_spec import NMPCSpec
from slungload.params import (
    CableParams,
    Finite,
    Formation,
    NonNegative,
    ParameterError,
    Positive,
    Record,
    SamplingParams,
    SystemParams,
    Vector3,
    check_formation_fits,
)

__all__ = [
    "InitialState",
    "ReferenceSegment",
    "Reference",
    "FormationSpec",
    "PayloadControlSpec",
    "EstimationSpec",
    "SensorSpec",
    "AccelerationDisturbance",
    "PayloadChange",
    "StopCriterion",
    "Scenario",
    "load_scenario",
    "list_cases",
]

Angle90 = Annotated[float, Field(gt=-90.0, lt=90.0, allow_inf_nan=False)]
"""An angle strictly inside (-90, 90) deg."""
Attitude = tuple[Angle90, Angle90, Finite]
"""ZYX Tait-Bryan [roll, pitch, yaw], deg; roll and pitch inside (-90, 90) deg."""

_DERIVED_SYSTEM_SECTIONS = ("formation", "sampling")
MAX_DELAY_S = 1.0
"""Longest sensor and link delay, s."""
MIN_RUN_SAMPLES = 10
FLIGHT_COMPUTER_RATE_HZ = 100.0
"""The only flight-computer rate that runs: once per 0.01 s tick of the plant."""
"""Fewest flight-computer samples a run may have (the indicators need data)."""


def _issue(path: str, value: Any, text: str) -> tuple[str, str]:
    """One (field path, text) pair in the form ParameterError expects."""
    if isinstance(value, tuple):
        value = list(value)
    return path, f" = {value!r}: {text}"


def _raise(issues: list[tuple[str, str]]) -> None:
    if issues:
        raise ParameterError("; ".join(f"{p}{t}" for p, t in issues), issues)


class InitialState(Record):
    """State at t = 0 (Sec. 4.5).

    Attributes
    ----------
    r1_ned_m, r2_ned_m : CG positions of agents 1 and 2, NED, m. r1 - r2 must be apart
        horizontally, shorter than 2 L and longer than the collision sphere R_sph.
    v1_ned_m_s, v2_ned_m_s : CG velocities, NED, m/s (default at rest).
    eta1_deg, eta2_deg : ZYX attitudes [roll, pitch, yaw], deg. Both or neither; omitted
        (None): the trimmed attitudes of a hover at r1, r2 in the scenario's wind.
    zeta_deg : swing angle zeta (Sec. 2.2, rotation of the payload about y_H, the line
        r1 - r2), deg, inside (-90, 90). Omitted (None): the payload as in the trim,
        i.e. at rest in its equilibrium under gravity and the wind's drag ("payload at
        rest", Cases 2 and 3).
    zeta_dot_deg_s : swing rate, deg/s.
    """

    r1_ned_m: Vector3
    r2_ned_m: Vector3
    v1_ned_m_s: Vector3 = (0.0, 0.0, 0.0)
    v2_ned_m_s: Vector3 = (0.0, 0.0, 0.0)
    eta1_deg: Attitude | None = None
    eta2_deg: Attitude | None = None
    zeta_deg: Angle90 | None = None
    zeta_dot_deg_s: Finite = 0.0

    @model_validator(mode="after")
    def _check(self) -> InitialState:
        issues = []
        gamma = np.subtract(self.r1_ned_m, self.r2_ned_m)
        if math.hypot(gamma[0], gamma[1]) == 0.0:
            issues.append(
                _issue(
                    "r2_ned_m",
                    self.r2_ned_m,
                    "the vehicles must be apart horizontally (r1 - r2 = "
                    f"{gamma.tolist()} has no horizontal component)",
                )
            )
        if (self.eta1_deg is None) != (self.eta2_deg is None):
            given, missing = (
                ("eta1_deg", "eta2_deg") if self.eta2_deg is None else ("eta2_deg", "eta1_deg")
            )
            issues.append(
                _issue(
                    missing,
                    None,
                    f"give both attitudes or neither ({given} "
                    "is given; neither means the trimmed attitudes)",
                )
            )
        _raise(issues)
        return self

    @property
    def gamma_m(self) -> np.ndarray:
        """gamma(0) = r1(0) - r2(0), NED, m."""
        return np.subtract(self.r1_ned_m, self.r2_ned_m).astype(float)


class ReferenceSegment(Record):
    """One piece of the reference point's path: r_r(t) = r0 + v (t - t_start) for
    t_start <= t < next segment's t_start (the last one holds to the end).

    Attributes
    ----------
    t_start_s : when the segment starts, s.
    r0_ned_m : r_r(t_start), NED, m. It need not continue the previous segment (Case 3
        jumps in y at t = 20 s, as the paper writes it).
    v_ned_m_s : constant reference velocity v_r on the segment, NED, m/s.
    """

    t_start_s: NonNegative = 0.0
    r0_ned_m: Vector3
    v_ned_m_s: Vector3 = (0.0, 0.0, 0.0)


class Reference(Record):
    """What the ground station broadcasts (Sec. 4.2): the reference point P_r, moving
    piecewise linearly, and the agents' yaw set points.

    Attributes
    ----------
    segments : the pieces of r_r(t), sorted by ``t_start_s``, the first at 0 s.
    yaw_setpoint_deg : [psi_sp1, psi_sp2], deg (0 in all the paper's cases).
    """

    segments: Annotated[tuple[ReferenceSegment, ...], Field(min_length=1)]
    yaw_setpoint_deg: tuple[Finite, Finite] = (0.0, 0.0)

    @model_validator(mode="after")
    def _sorted(self) -> Reference:
        issues = []
        if self.segments[0].t_start_s != 0.0:
            issues.append(
                _issue(
                    "segments.0.t_start_s",
                    self.segments[0].t_start_s,
                    "the first segment must start at 0 s",
                )
            )
        for k in range(1, len(self.segments)):
            prev, cur = self.segments[k - 1].t_start_s, self.segments[k].t_start_s
            if not cur > prev:
                issues.append(
                    _issue(
                        f"segments.{k}.t_start_s",
                        cur,
                        f"must be after segments.{k - 1}.t_start_s = {prev!r} "
                        "(segments sorted by start time, no repeats)",
                    )
                )
        _raise(issues)
        return self

    def _pieces(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        starts = np.array([s.t_start_s for s in self.segments])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, None)
        r0 = np.array([s.r0_ned_m for s in self.segments], dtype=float)[k]
        v = np.array([s.v_ned_m_s for s in self.segments], dtype=float)[k]
        return t, starts[k], r0, v

    def position(self, t: Any) -> np.ndarray:
        """r_r(t), NED, m; shape t.shape + (3,). Before 0 s the first segment extends back."""
        t, t0, r0, v = self._pieces(t)
        return r0 + v * (t - t0)[..., np.newaxis]

    def velocity(self, t: Any) -> np.ndarray:
        """v_r(t), NED, m/s; shape t.shape + (3,). At a switch time, the new segment's."""
        return self._pieces(t)[3]

    @property
    def switch_times_s(self) -> tuple[float, ...]:
        """Start times of the segments after the first, s."""
        return tuple(s.t_start_s for s in self.segments[1:])


class FormationSpec(Record):
    """Desired formation and collision avoidance (Secs. 4.2, 4.5).

    Attributes
    ----------
    gamma_bar_m : desired r1 - r2, NED, m; horizontal, non-zero and shorter than 2 L.
        The set points are r_sp,i = r_r +/- gamma_bar/2 (d_bar_1 = -d_bar_2 = gamma_bar/2);
        the FGDF and Eq. 38 are built about this hover too.
    r_sph_m : radius R_sph of each agent's safety sphere (Eq. 44), m; R_sph < |gamma_bar|/2.
    k_a_m2_s2 : gain K_a of Eq. 45, m^2/s^2 (paper 0.05; 0 switches collision avoidance off).
    """

    gamma_bar_m: Vector3 = (0.0, 10.0, 0.0)
    r_sph_m: Positive = 2.0
    k_a_m2_s2: NonNegative = 0.05

    @model_validator(mode="after")
    def _check(self) -> FormationSpec:
        gx, gy, gz = self.gamma_bar_m
        span = math.hypot(gx, gy)
        issues = []
        if gz != 0.0:
            issues.append(
                _issue(
                    "gamma_bar_m",
                    self.gamma_bar_m,
                    f"the formation must be horizontal (gamma_z must be 0, got {gz})",
                )
            )
        elif span == 0.0:
            issues.append(
                _issue(
                    "gamma_bar_m", self.gamma_bar_m, "the vehicles must be apart (|gamma_bar| > 0)"
                )
            )
        elif not self.r_sph_m < span / 2.0:
            issues.append(
                _issue(
                    "r_sph_m",
                    self.r_sph_m,
                    f"must be below |gamma_bar|/2 = {span / 2.0:g} m (Eq. 44)",
                )
            )
        _raise(issues)
        return self

    @property
    def gamma_bar(self) -> np.ndarray:
        return np.asarray(self.gamma_bar_m, dtype=float)

    def offset_m(self, agent: int) -> np.ndarray:
        """d_bar_i: agent i's desired offset from the reference point, NED, m."""
        if agent not in (1, 2):
            raise ParameterError(f"agent = {agent!r}: must be 1 or 2")
        return (0.5 if agent == 1 else -0.5) * self.gamma_bar


class PayloadControlSpec(Record):
    """Payload controller, Eq. 47: a_PC = (k_p zeta + k_d zeta_dot) x_H, on the FGDF estimate.

    Attributes
    ----------
    enabled : whether a_PC is added to the set point (Eq. 43). The runner may run a case
        both ways for the paper's with/without comparisons.
    k_p_m_rad_s2 : k_p, m/(rad s^2) (paper 9). Either gain may be negative: which sign
        damps the swing depends on the vehicle, cable and cascade (``slungload design``).
    k_d_m_rad_s : k_d, m/(rad s) (paper 2).
    controller : which payload controller ``enabled`` switches on, by its name in
        :mod:`slungload.sim.registry`: ``"pd"`` (Eq. 47), ``"mpc"`` (the model-predictive
        controller of the ``[mpc]`` section), ``"damper"`` or one you registered; the
        command line's ``--payload-controller`` overrides it.
    shaper : the ``shaper`` controller's input shaper on the reference, ``"zv"`` (two
        impulses over half a swing period) or ``"zvd"`` (three over one period: robust to
        a wrong swing frequency); :mod:`slungload.control.input_shaper`.
    shaper_frequency_rad_s : natural frequency of the swing mode it cancels, rad/s (None:
        the closed loop's, from its linearisation at the on-board model, which the shaper
        takes itself at the start of each run: :mod:`slungload.analysis.input_shaping`).
    shaper_damping_ratio : damping ratio of that mode, 0 <= zeta < 1 (None: as above).
    """

    enabled: bool = False
    k_p_m_rad_s2: Finite = 9.0
    k_d_m_rad_s: Finite = 2.0
    controller: str = "pd"
    shaper: Literal["zv", "zvd"] = "zvd"
    shaper_frequency_rad_s: Positive | None = None
    shaper_damping_ratio: Annotated[float, Field(ge=0.0, lt=1.0)] | None = None



class EstimationSpec(Record):
    """Swing-state filter (FGDF, Sec. 3.2 and 4.5) and payload-mass estimate (Theorem 1 and
    the pair method) with its adaptation.

    Attributes
    ----------
    beta : fading factor, 0 < beta <= 1 (paper 0.998).
    r_star_rad2 : assigned measurement-noise variance R*, rad^2 (paper 1.95e-5).
    e_minus0 : diagonal of the initial prediction covariance (E^-)^(0): [rad^2, rad^2/s^2]
        (paper [8e-8, 9e-8]).
    x0 : initial estimate [zeta, zeta_dot], [rad, rad/s] (paper: null).
    payload_mass_kg : payload mass m_l the filter's model (Eqs. 30-32, 38) and the
        equilibrium force feed-forward use, kg. Cases 2 and 3: 99.76, the Case 1 estimate
        (the true mass is ``system.payload.mass_kg``, 100, which the flight software never
        reads). Omitted (None): not known on board (Case 1); it is estimated on agent 1
        (``mass_method``), starting from ``payload_mass_prior_kg``; without a prior the
        filter has no model and does not run, so payload control must be off.
    mass_lowpass_tau_s : time constant of the first-order low-pass on Theorem 1's
        solution, s (paper 0.5).
    mass_average_last_s : the estimate is the mean of the filtered value over the last
        this many seconds of the run, s (paper 10).
    estimator : the swing estimator by its name in :mod:`slungload.sim.registry`:
        ``"fgdf"`` (the paper's), ``"kf"`` (Kalman filter with process noise), ``"ideal"``
        (the true swing t_d late, simulation only) or one you registered.
    kf_q_rad2_s4 : the ``kf`` estimator's process noise, white angular acceleration of
        this spectral density, rad^2/s^4 (1e-5: the best of a sweep on Case 2).
    kf_r_rad2 : the ``kf`` estimator's measurement variance, rad^2 (None: ``r_star_rad2``).
    cable_length_m : the cable length L the on-board models use (the filter's model and
        Eq. 38, u_bar, Theorem 1, the MPC's prediction and the shaper's tuning), m; None:
        the true ``system.cable.length_m``. Set it to fly with a wrong nominal length
        (robustness studies: the plant keeps the true one).
    payload_mass_prior_kg : the payload mass the flight software assumes while the mass is
        not known (``payload_mass_kg`` omitted) and its estimate has not converged, kg.
        Omitted: no payload assumed (u_bar fed forward with m_l = 0, as a stock autopilot
        knows only its own hover thrust); the ``pair`` estimate does not depend on it.
        Payload control with the mass unknown needs it (the swing model needs a mass).
    mass_method : which payload-mass estimate the run reports and adapts to (both are
        computed and logged in every run, :mod:`slungload.estimation.mass_observer`):
        ``"pair"`` (both agents' thrust directions, the mirrored pull and the common
        wind drag; independent of the feed-forward) or ``"paper"`` (Theorem 1 on
        f_d~ = -m a_VC|_I as printed; it returns the mass fed forward).
    mass_adaptation : with the mass unknown, feed the converged estimate forward in u_bar
        and into the swing model (True), or fly the prior throughout (False).
    mass_bounds_kg : [low, high] the adapted mass must lie in; an estimate outside is not
        used (the log says so), kg.
    mass_rate_limit_kg_s : the fastest the adapted mass may change, kg/s (30: u_bar's
        vertical part then changes by at most 2.1 m/s^3 per 70 kg vehicle, half PX4's
        MPC_JERK_AUTO of 4 m/s^3, while a 30 % prior error is made up in about 1 s).
    mass_converged_sd_kg : the estimate counts as converged when its standard deviation
        is below this (and it changes by less than 1 kg/s), kg.
    mass_noise_density_kg2_s : the ``pair`` measurement's noise as an equivalent white
        noise, kg^2 s (Case 1 measured about 0.8).
    mass_process_noise_kg2_s : the ``pair`` Kalman filter's random-walk process noise,
        kg^2/s (sets how fast it follows a mass change: time constant
        sqrt(noise density / process noise), 2.5 s by default).
    """

    beta: Annotated[float, Field(gt=0.0, le=1.0)] = 0.998
    r_star_rad2: Positive = 1.95e-5
    e_minus0: tuple[Positive, Positive] = (8e-8, 9e-8)
    x0: tuple[Finite, Finite] = (0.0, 0.0)
    payload_mass_kg: Positive | None = None
    mass_lowpass_tau_s: Positive = 0.5
    mass_average_last_s: Positive = 10.0
    estimator: str = "fgdf"
    kf_q_rad2_s4: Positive = DEFAULT_Q_RAD2_S4
    kf_r_rad2: Positive | None = None
    cable_length_m: Positive | None = None
    payload_mass_prior_kg: Positive | None = None
    mass_method: Literal["pair", "paper"] = "pair"
    mass_adaptation: bool = True
    mass_bounds_kg: tuple[Positive, Positive] = (1.0, 500.0)
    mass_rate_limit_kg_s: Positive = 30.0
    mass_converged_sd_kg: Positive = 1.0
    mass_noise_density_kg2_s: Positive = 1.0
    mass_process_noise_kg2_s: Positive = 0.16

    @model_validator(mode="after")
    def _bounds(self) -> EstimationSpec:
        lo, hi = self.mass_bounds_kg
        if not hi > lo:
            _raise([_issue("mass_bounds_kg", self.mass_bounds_kg, "high must exceed low")])
        return self


class SensorSpec(Record):
    """Measurements and timing of the flight computers (Sec. 4.3). Noise is zero-mean,
    white, Gaussian; sigmas are standard deviations.

    Attributes
    ----------
    enabled : False gives ideal measurements (no noise, no bias); timing is kept.
    sigma_attitude_deg : on each Euler angle, deg (paper 0.018).
    sigma_rate_deg_s : on each body angular-rate component, deg/s (paper 0.095).
    sigma_acc_m_s2 : on each body-axis accelerometer component, m/s^2 (paper 0.015).
    bias_acc1_m_s2, bias_acc2_m_s2 : constant accelerometer biases of agents 1 and 2, body
        axes, m/s^2. The accelerometer sits at the on-board computer,
        ``system.vehicle.computer_*_m``.
    sigma_pos_xy_m, sigma_vel_xy_m_s : on the NED x and y position / velocity estimate,
        m and m/s (paper 0.074, 0.009).
    sigma_pos_z_m, sigma_vel_z_m_s : on the NED z position / velocity estimate, m and m/s
        (paper 0.034, 0.005).
    rate_hz : flight-computer rate, Hz (paper 100; sample time 1/rate_hz). Only 100 Hz
        is accepted (:data:`FLIGHT_COMPUTER_RATE_HZ`: one step per tick of the plant).
    delay_s : fixed delay t_d for local processing and the exchange between agents, s; a
        whole number of samples, at most :data:`MAX_DELAY_S` (its buffers are compiled into
        the closed loop, whose size grows with it) (paper 0.04).
    """

    enabled: bool = True
    sigma_attitude_deg: NonNegative = 0.018
    sigma_rate_deg_s: NonNegative = 0.095
    sigma_acc_m_s2: NonNegative = 0.015
    bias_acc1_m_s2: Vector3 = (0.015, -0.01, 0.002)
    bias_acc2_m_s2: Vector3 = (-0.004, 0.007, -0.02)
    sigma_pos_xy_m: NonNegative = 0.074
    sigma_vel_xy_m_s: NonNegative = 0.009
    sigma_pos_z_m: NonNegative = 0.034
    sigma_vel_z_m_s: NonNegative = 0.005
    rate_hz: Positive = 100.0
    delay_s: Annotated[float, Field(ge=0.0, le=MAX_DELAY_S, allow_inf_nan=False)] = 0.04

    @model_validator(mode="after")
    def _whole_samples(self) -> SensorSpec:
        if self.rate_hz != FLIGHT_COMPUTER_RATE_HZ:
            _raise([_issue("rate_hz", self.rate_hz,
                           f"must be {FLIGHT_COMPUTER_RATE_HZ:g}: the flight computers run "
                           "once per tick of the plant, which is 0.01 s (5 RK4 steps at "
                           "500 Hz)")])  # fmt: skip
        n = self.delay_s * self.rate_hz
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            _raise(
                [
                    _issue(
                        "delay_s",
                        self.delay_s,
                        f"must be a whole number of samples of 1/rate_hz = "
                        f"{1.0 / self.rate_hz:g} s",
                    )
                ]
            )
        return self

    @property
    def dt_s(self) -> float:
        """Sample time, s."""
        return 1.0 / self.rate_hz

    @property
    def delay_samples(self) -> int:
        """The delay in samples."""
        return round(self.delay_s * self.rate_hz)


class AccelerationDisturbance(Record):
    """An additive disturbance on one agent's acceleration set point a_sp (Eq. 43), the
    paper's a_sp1^(D) of Case 3 ("a short-term malfunction of the control system").

    Active for t_start_s <= t <= t_end_s (closed, as the paper's 30 <= t <= 31 s).

    Attributes
    ----------
    agent : 1 or 2.
    t_start_s, t_end_s : the window, s; t_end_s > t_start_s, inside the run.
    a_ned_m_s2 : the added acceleration, NED, m/s^2.
    """

    agent: Literal[1, 2]
    t_start_s: NonNegative
    t_end_s: Positive
    a_ned_m_s2: Vector3

    @model_validator(mode="after")
    def _window(self) -> AccelerationDisturbance:
        if not self.t_end_s > self.t_start_s:
            _raise(
                [_issue("t_end_s", self.t_end_s, f"must be after t_start_s = {self.t_start_s!r}")]
            )
        return self

    def active(self, t: Any) -> np.ndarray:
        """Whether the disturbance acts at time(s) t."""
        t = np.asarray(t, dtype=float)
        return (t >= self.t_start_s) & (t <= self.t_end_s)


class PayloadChange(Record):
    """The true payload mass changes in flight (part of the load dropped or picked up):
    from ``t_s`` on, the plant's payload mass is ``mass_kg``. The flight software is not
    told; its mass estimate has to follow.

    Attributes
    ----------
    t_s : when, s (inside the run).
    mass_kg : the payload mass from then on, kg.
    """

    t_s: NonNegative
    mass_kg: Positive


MAX_PAYLOAD_CHANGES = 4
"""Payload changes the compiled tick takes."""


class StopCriterion(Record):
    """What ends the maneuver, defining t_m (Sec. 4.4).

    The maneuver is complete once both hold: (1) the error falls below ``threshold``, and
    (2) |zeta| stays below ``zeta_threshold_deg`` for ``hold_s``. Whether t_m is taken at
    the start or the end of that window is the analysis' choice (the paper does not say;
    the indicators give both).

    Attributes
    ----------
    kind : "formation": e_r = |[delta_1; eps_1; delta_2; eps_2]| (m and m/s together),
        the paper's default; "speed": e_rs = |[eps_1; eps_2]|, m/s (Case 3).
    threshold : bound on e_r (paper 0.2) or e_rs (paper 0.02, m/s).
    zeta_threshold_deg : bound on |zeta|, deg (paper 0.5).
    hold_s : how long |zeta| must stay below its bound, s (paper 5).
    """

    kind: Literal["formation", "speed"] = "formation"
    threshold: Positive = 0.2
    zeta_threshold_deg: Positive = 0.5
    hold_s: NonNegative = 5.0


class VehicleChoice(Record):
    """Where the vehicles' airframe comes from: ``preset`` names a packaged vehicle preset
    (:func:`slungload.vehicles.list_presets`, e.g. ``"quad-x-450"``) or a preset TOML
    file; the scenario's ``[system.vehicle]``, ``[system.propeller]``, ``[system.rotor]``
    and ``[system.cable]`` fields override it field by field. None: the paper's
    octarotor (the defaults of :mod:`slungload.params`). ``px4_params``: a QGroundControl
    parameter file whose PX4 control-allocation geometry (``CA_ROTOR_COUNT``,
    ``CA_ROTOR<n>_PX/PY/PZ/AX/AY/AZ/KM``) replaces the rotor layout
    (:func:`slungload.vehicles.px4_rotor_layout`); propeller, motor, mass and inertia stay
    the preset's or the scenario's."""

    preset: Annotated[str, Field(min_length=1)] | None = None
    px4_params: Annotated[str, Field(min_length=1)] | None = None


class Scenario(Record):
    """One closed-loop run (see the module docstring).

    Attributes
    ----------
    name : short identifier (letters, digits, ``_ . -``), used in result names.
    description : free text.
    duration_s : simulated time, s.
    system : the plant's constants (Table 1; wind in ``system.environment``); its
        ``formation`` and ``sampling`` sections are derived (module docstring).
    vehicle : the vehicle preset under ``system`` (:class:`VehicleChoice`).
    initial, reference, formation, payload_control, estimation, sensors, disturbances,
    payload_changes (the true payload mass changing in flight, :class:`PayloadChange`),
    stop : see their classes.
    mpc : the model-predictive payload controller's horizon, weights and bounds
        (:class:`slungload.control.payload_mpc.MPCSpec`), used with ``--payload-controller
        mpc``.
    nmpc : the nonlinear MPC's horizon, weights and solver settings
        (:class:`slungload.optimal.nmpc_spec.NMPCSpec`), used with ``--payload-controller
        nmpc`` (its swing limit is ``mpc.zeta_max_deg``).
    px4 : PX4 parameters (name -> value, :data:`slungload.control.px4_params.SUPPORTED`)
        overriding the run's profile: the cascade's gains and limits and the trajectory
        generator's constraints. Unknown names are errors; known but unmodelled ones
        (:data:`~slungload.control.px4_params.UNSUPPORTED`) are reported and not applied.
    setpoint_generator : ``"smoother"`` (slungload's critically damped smoother) or
        ``"px4"`` (PX4's jerk-limited trajectory); None: the profile's.
    seed : seed of the run's random generator (sensor noise), >= 0.
    """

    name: Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.\-]+$")]
    description: str = ""
    duration_s: Positive
    system: SystemParams = SystemParams()
    vehicle: VehicleChoice = VehicleChoice()
    initial: InitialState
    reference: Reference
    formation: FormationSpec = FormationSpec()
    payload_control: PayloadControlSpec = PayloadControlSpec()
    estimation: EstimationSpec = EstimationSpec()
    sensors: SensorSpec = SensorSpec()
    disturbances: tuple[AccelerationDisturbance, ...] = ()
    payload_changes: tuple[PayloadChange, ...] = ()
    stop: StopCriterion = StopCriterion()
    mpc: MPCSpec = MPCSpec()
    nmpc: NMPCSpec = NMPCSpec()
    px4: dict[str, Any] = {}
    setpoint_generator: Literal["smoother", "px4"] | None = None
    seed: Annotated[int, Field(ge=0)] = 0

    @model_validator(mode="after")
    def _px4_names(self) -> Scenario:
        from slungload.control.px4_params import check_parameters

        check_parameters(self.px4, "px4")
        return self

    @model_validator(mode="before")
    @classmethod
    def _derive_system_sections(cls, data: Any) -> Any:
        """Fill system.formation / system.sampling from formation, reference and sensors;
        if they are given, they must equal what is derived."""
        if not isinstance(data, Mapping):
            return data
        data = dict(data)
        system = data.get("system", {})
        if isinstance(system, BaseModel):
            system = system.model_dump(exclude_unset=True)
        if not isinstance(system, Mapping):
            return data
        system = dict(system)
        choice = data.get("vehicle", {})
        preset = choice.get("preset") if isinstance(choice, Mapping) else getattr(
            choice, "preset", None)
        if isinstance(preset, str) and preset:
            from slungload.vehicles import apply_preset

            system = apply_preset(system, preset)
        px4_file = choice.get("px4_params") if isinstance(choice, Mapping) else getattr(
            choice, "px4_params", None)
        if isinstance(px4_file, str) and px4_file:
            from slungload.control.px4_params import read_parameter_file
            from slungload.vehicles import apply_px4_layout

            system, _ = apply_px4_layout(system, read_parameter_file(px4_file), px4_file)
        given = {k: system.pop(k) for k in _DERIVED_SYSTEM_SECTIONS if k in system}
        derived = _derived_sections(data, system)
        issues = []
        for key, value in given.items():
            if key not in derived:  # cannot derive (another error): let it be validated
                system[key] = value
                continue
            record = Formation if key == "formation" else SamplingParams
            try:
                value = record.model_validate(value)
            except ValueError:
                system[key] = value
                continue
            want = derived[key]
            for field in type(want).model_fields:
                a, b = getattr(value, field), getattr(want, field)
                if not np.allclose(a, b, rtol=1e-12, atol=1e-12):
                    source = (
                        "formation.gamma_bar_m and reference (r1 = r_r(0) + gamma_bar/2)"
                        if key == "formation"
                        else "sensors.rate_hz and sensors.delay_s"
                    )
                    issues.append(
                        _issue(
                            f"system.{key}.{field}",
                            a,
                            f"must equal {list(b) if isinstance(b, tuple) else b!r}"
                            f", derived from {source}; leave system.{key} out",
                        )
                    )
        _raise(issues)
        system.update(derived)
        data["system"] = system
        return data

    @model_validator(mode="after")
    def _cross_check(self) -> Scenario:
        issues = []
        L = self.system.cable.length_m
        if self.system.formation.gamma_bar_m != self.formation.gamma_bar_m:  # derived
            issues.append(
                _issue(
                    "system.formation.gamma_bar_m",
                    self.system.formation.gamma_bar_m,
                    "must equal formation.gamma_bar_m; leave system.formation out",
                )
            )
        gamma0 = float(np.linalg.norm(self.initial.gamma_m))
        if not gamma0 < 2.0 * L:
            issues.append(
                _issue(
                    "initial.r2_ned_m",
                    self.initial.r2_ned_m,
                    f"|r1 - r2| = {gamma0:g} m must be below 2 L = {2 * L:g} m",
                )
            )
        if not gamma0 > self.formation.r_sph_m:
            issues.append(
                _issue(
                    "initial.r2_ned_m",
                    self.initial.r2_ned_m,
                    f"|r1 - r2| = {gamma0:g} m must exceed formation.r_sph_m = "
                    f"{self.formation.r_sph_m:g} m (Eq. 44 is singular there)",
                )
            )
        for k, d in enumerate(self.disturbances):
            if not d.t_end_s <= self.duration_s:
                issues.append(
                    _issue(
                        f"disturbances.{k}.t_end_s",
                        d.t_end_s,
                        f"must be within the run (duration_s = {self.duration_s:g} s)",
                    )
                )
        times = [c.t_s for c in self.payload_changes]
        for k, c in enumerate(self.payload_changes):
            if not c.t_s < self.duration_s or (k and not c.t_s > times[k - 1]):
                issues.append(_issue(f"payload_changes.{k}.t_s", c.t_s,
                                     "must be inside the run and after the change before"))
        if len(times) > MAX_PAYLOAD_CHANGES:
            issues.append(_issue("payload_changes", len(times),
                                 f"at most {MAX_PAYLOAD_CHANGES} changes"))
        est = self.estimation
        if est.payload_mass_kg is None:
            if self.payload_control.enabled and est.payload_mass_prior_kg is None:
                issues.append(
                    _issue(
                        "estimation.payload_mass_kg",
                        None,
                        "payload control needs the filter, and the filter a "
                        "payload mass (Cases 2 and 3: 99.76 kg, the Case 1 "
                        "estimate) or a prior (estimation.payload_mass_prior_kg) "
                        "to start from; give one or set payload_control.enabled = "
                        "false",
                    )
                )
            if not est.mass_average_last_s <= self.duration_s:
                issues.append(
                    _issue(
                        "estimation.mass_average_last_s",
                        est.mass_average_last_s,
                        f"must not exceed duration_s = {self.duration_s:g} s",
                    )
                )
        nominal = est.cable_length_m
        span = float(np.linalg.norm(self.formation.gamma_bar))
        if nominal is not None and not span < 2.0 * nominal:
            issues.append(
                _issue(
                    "estimation.cable_length_m",
                    nominal,
                    f"the on-board cable length must exceed |gamma_bar| / 2 = {span / 2:g} m "
                    "(formation.gamma_bar_m)",
                )
            )
        problem = self._samples_problem(self.duration_s)
        if problem is not None:
            issues.append(_issue("duration_s", self.duration_s, problem))
        if not self.stop.hold_s <= self.duration_s:
            issues.append(
                _issue(
                    "stop.hold_s",
                    self.stop.hold_s,
                    f"must not exceed duration_s = {self.duration_s:g} s",
                )
            )
        _raise(issues)
        return self

    def _samples_problem(self, duration_s: float) -> str | None:
        samples = duration_s * self.sensors.rate_hz
        if not samples >= MIN_RUN_SAMPLES:
            return (f"must be at least {MIN_RUN_SAMPLES} samples "
                    f"({MIN_RUN_SAMPLES / self.sensors.rate_hz:g} s at sensors.rate_hz)")
        return None

    def run_length_problem(self, duration_s: float) -> str | None:
        """Why a run of ``duration_s`` (s) cannot run at all on this machine now (too few
        samples for the indicators, or more memory than is free), or None. Not part of
        the scenario's validation (a scenario is valid on every machine): the runner asks
        at the start of a run, a campaign when it is planned."""
        samples = duration_s * self.sensors.rate_hz
        return self._samples_problem(duration_s) or memory_problem(
            samples * RUN_BYTES_PER_TICK, f"a run of {samples:.3g} ticks")

    # --- output -------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict: None fields and the derived ``system.formation`` and
        ``system.sampling`` left out (they are rebuilt on loading)."""
        d = self.model_dump(mode="json", exclude_none=True)
        for key in _DERIVED_SYSTEM_SECTIONS:
            d["system"].pop(key, None)
        if not d.get("px4"):
            d.pop("px4", None)
        if not d.get("vehicle"):
            d.pop("vehicle", None)
        return d

    def scenario_hash(self) -> str:
        """sha256 (hex) of the canonical TOML text (:meth:`to_toml`): equal for equal
        scenarios, however they were written."""
        return hashlib.sha256(self.to_toml().encode("utf-8")).hexdigest()

    def updated(self, changes: Mapping[str, Any]) -> Scenario:
        """A validated copy with ``changes`` applied, keyed by dotted paths
        (``"payload_control.enabled"``, ``"reference.segments.1.v_ned_m_s"``); a value of
        None removes the key (back to its default)."""
        d = self.to_dict()
        for path, value in changes.items():
            *parents, last = path.split(".")
            node: Any = d
            for part in parents:
                if isinstance(node, list):
                    node = node[int(part)]
                else:
                    node = node.setdefault(part, {})
            if isinstance(node, list):
                node[int(last)] = value
            elif value is None:
                node.pop(last, None)
            else:
                node[last] = value
        return Scenario(**d)

    # --- conveniences for the runner ----------------------------------------------------

    def setpoint_ned_m(self, agent: int, t: Any) -> np.ndarray:
        """r_sp,i(t) = r_r(t) + d_bar_i, NED, m; shape t.shape + (3,)."""
        return self.reference.position(t) + self.formation.offset_m(agent)

    def disturbance_ned_m_s2(self, agent: int, t: Any) -> np.ndarray:
        """Sum of the set-point disturbances acting on ``agent`` at t, NED, m/s^2."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape + (3,))
        for d in self.disturbances:
            if d.agent == agent:
                out = out + d.active(t)[..., np.newaxis] * np.asarray(d.a_ned_m_s2, float)
        return out


def _derived_sections(data: Mapping[str, Any], system: Mapping[str, Any]) -> dict[str, Any]:
    """system.formation and system.sampling from the raw scenario data. A section whose
    inputs are invalid is left out (field validation then reports the cause); a formation
    too wide for the cables is reported here, under formation.gamma_bar_m."""
    out: dict[str, Any] = {}
    try:
        spec = FormationSpec.model_validate(data.get("formation", {}))
        length = CableParams.model_validate(system.get("cable", {})).length_m
    except (ValueError, TypeError, AttributeError):
        spec = None
    if spec is not None:
        try:
            r_r0 = Reference.model_validate(data["reference"]).position(0.0)
        except (ValueError, TypeError, KeyError):
            r_r0 = np.zeros(3)  # the reference's own error is reported
        r1 = r_r0 + spec.offset_m(1)
        formation = Formation(gamma_bar_m=spec.gamma_bar_m, r1_ned_m=tuple(r1.tolist()))
        try:
            check_formation_fits(formation, length)
        except ParameterError:
            span = float(np.linalg.norm(spec.gamma_bar))
            _raise(
                [
                    _issue(
                        "formation.gamma_bar_m",
                        spec.gamma_bar_m,
                        f"|gamma_bar| = {span:g} m must be below 2 L = {2 * length:g} m "
                        "(system.cable.length_m)",
                    )
                ]
            )
        out["formation"] = formation
    try:
        sensors = SensorSpec.model_validate(data.get("sensors", {}))
        out["sampling"] = SamplingParams(dt_s=sensors.dt_s, delay_s=sensors.delay_s)
    except (ValueError, TypeError):
        pass
    return out


def _data_dir():
    return resources.files("slungload").joinpath("data")


def list_cases() -> list[str]:
    """Names of the packaged scenarios (the paper's ``case1``, ``case2``, ``case3``, and
    ``lab-quad``)."""
    names = [f.name.removesuffix(".toml") for f in _data_dir().iterdir()
             if f.name.endswith(".toml") and f.is_file()]  # fmt: skip
    return sorted(names)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A packaged case by name (see :func:`list_cases`) or a scenario TOML file by path.

    Unknown keys and bad values raise :class:`ParameterError` naming the field.
    """
    if isinstance(name_or_path, str) and name_or_path in list_cases():
        text = _data_dir().joinpath(f"{name_or_path}.toml").read_text(encoding="utf-8")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:  # pragma: no cover - packaged data
            raise ParameterError(f"{name_or_path}: not valid TOML ({exc})") from None
        return Scenario(**data)
    path = Path(name_or_path)
    if not path.is_file():
        raise ParameterError(
            f"scenario {str(name_or_path)!r}: neither a packaged case "
            f"({', '.join(list_cases())}) nor a file"
        )
    return Scenario.from_toml(path)
