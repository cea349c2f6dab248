"""Physical constants of the two-vehicle slung-load system as typed, validated records.

Defaults are the paper's Table 1 and Sec. 4.3 values. Every record is immutable, rejects
unknown fields, and raises :class:`ParameterError` naming the field, the value and the
allowed range. Records load from and write to TOML (:func:`load_params`, :meth:`to_toml`).

Frames: positions in the Earth NED frame; component locations in the structural frame
(ST positive aft, BL positive right, WL positive up), as in the paper's Sec. 2.1.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Self

import numpy as np
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

__all__ = [
    "ParameterError",
    "VehicleParams",
    "PropellerParams",
    "PayloadParams",
    "RotorParams",
    "RotorSpec",
    "LAYOUTS",
    "EnvironmentParams",
    "CableParams",
    "PointMassParams",
    "Formation",
    "SamplingParams",
    "SystemParams",
    "load_params",
    "read_toml",
    "check_formation_fits",
]

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Vector3 = tuple[Finite, Finite, Finite]
MIN_SEPARATION_M = 0.01
"""Smallest horizontal distance between the vehicles of a hover formation, m."""


class ParameterError(ValueError):
    """A parameter is out of its allowed range. The message names field, value and range.

    ``issues`` lists (field path, text) pairs, the path relative to the record that raised.
    """

    def __init__(self, message: str, issues: list[tuple[str, str]] | None = None) -> None:
        super().__init__(message)
        self.issues = issues if issues is not None else [("", f": {message}")]


_BOUND_ERRORS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal")


def _allowed_range(record: type[BaseModel], loc: tuple) -> str | None:
    """The interval a bounded field of ``record`` allows, e.g. ``[1, 30]``, when both its
    ends are bounded (pydantic's message names only the end a value fails)."""
    field = record.model_fields.get(loc[0]) if len(loc) == 1 else None
    lo = hi = None
    for m in field.metadata if field is not None else ():
        for name, side in (("gt", "("), ("ge", "["), ("lt", ")"), ("le", "]")):
            value = getattr(m, name, None)
            if value is not None:
                if name in ("gt", "ge"):
                    lo = f"{side}{value:g}"
                else:
                    hi = f"{value:g}{side}"
    return f"{lo}, {hi}" if lo and hi else None


def _issues(err: dict[str, Any], record: type[BaseModel] | None = None
            ) -> list[tuple[str, str]]:  # fmt: skip
    """(path, text) pairs for one pydantic error of ``record``; nested ParameterErrors keep
    their paths; a bounded field's error gives its whole allowed range."""
    loc = ".".join(str(p) for p in err.get("loc", ()))
    inner = err.get("ctx", {}).get("error")
    if isinstance(inner, ParameterError):
        return [(".".join(x for x in (loc, path) if x), text) for path, text in inner.issues]
    msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
    if err.get("type") == "extra_forbidden":
        return [(loc, ": unknown field")]
    if err.get("type") == "missing":
        return [(loc, ": required field is missing")]
    if loc and record is not None and err.get("type") in _BOUND_ERRORS:
        allowed = _allowed_range(record, tuple(err.get("loc", ())))
        if allowed is not None:
            msg = f"{msg} (allowed {allowed})"
    if loc:
        return [(loc, f" = {_short(err.get('input'))}: {msg}")]
    return [("", f": {msg}")]


def _short(value: Any) -> str:
    """A value as an error message shows it: its repr if short, else what it is."""
    if isinstance(value, BaseModel):
        return f"a {type(value).__name__} record"
    text = repr(value)
    if len(text) <= 80:
        return text
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list | tuple):
        return f"a list of {len(value)}"
    return text[:60] + "..."


class Record(BaseModel):
    """Base of every parameter record: frozen, no unknown keys, errors as ParameterError."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            issues = [i for e in exc.errors() for i in _issues(e, type(self))]
            name = type(self).__name__
            text = "; ".join(f"{name}{'.' if path else ''}{path}{t}" for path, t in issues)
            raise ParameterError(text, issues) from None

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (tuples as lists), suitable for TOML or JSON."""
        return self.model_dump(mode="json")

    def to_toml(self, path: str | Path | None = None) -> str:
        """TOML text of this record; written to ``path`` if given."""
        text = tomli_w.dumps(self.to_dict())
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_toml(cls, path: str | Path) -> Self:
        """Read a record from a TOML file; unknown keys and bad values are errors."""
        return cls(**read_toml(path))


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; an unreadable, non-UTF-8 or invalid file is a
    ParameterError naming the path."""
    from slungload.inputs import InputFileError, read_text

    try:
        text = read_text(path, None)
    except InputFileError as exc:
        raise ParameterError(str(exc)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML ({exc})") from None


class VehicleParams(Record):
    """One octarotor (Table 1 and Sec. 4.3). Positions in the structural frame, metres.

    Inertia tensor entries in kg m^2 about the CG in body FRD axes; ``j12``, ``j13``,
    ``j23`` are products of inertia with the aerospace sign convention, i.e. the tensor's
    off-diagonal entries are ``-j12``, ``-j13``, ``-j23``.
    """

    mass_kg: Positive = 70.0
    cg_st_m: Finite = 0.0
    cg_bl_m: Finite = 0.0
    cg_wl_m: Finite = -0.15
    j11_kg_m2: Positive = 10.61
    j22_kg_m2: Positive = 10.31
    j33_kg_m2: Positive = 19.74
    j12_kg_m2: Finite = 0.037
    j13_kg_m2: Finite = -0.043
    j23_kg_m2: Finite = -0.003
    cp_st_m: Finite = 0.0
    cp_bl_m: Finite = 0.0
    cp_wl_m: Finite = -0.125
    drag_area_x_m2: NonNegative = 0.22
    drag_area_y_m2: NonNegative = 0.22
    drag_area_z_m2: NonNegative = 1.03
    computer_st_m: Finite = 0.0
    computer_bl_m: Finite = 0.0
    computer_wl_m: Finite = -0.1

    def inertia_body_kg_m2(self) -> np.ndarray:
        """3x3 inertia tensor about the CG in body FRD axes (aerospace convention)."""
        return np.array(
            [
                [self.j11_kg_m2, -self.j12_kg_m2, -self.j13_kg_m2],
                [-self.j12_kg_m2, self.j22_kg_m2, -self.j23_kg_m2],
                [-self.j13_kg_m2, -self.j23_kg_m2, self.j33_kg_m2],
            ]
        )


class PropellerParams(Record):
    """Blade-element propeller of Table 1. Angles in rad, lengths in m."""

    n_blades: Annotated[int, Field(ge=1)] = 2
    radius_m: Positive = 0.5
    mean_chord_m: Positive = 0.086
    chord_75_m: Positive = 0.103
    lift_slope_per_rad: Positive = 5.9
    precone_rad: Finite = 0.0
    root_pitch_rad: Finite = 0.7854
    twist_rad: Finite = -0.6981


LAYOUTS = {
    # name: (arms, azimuth of the first arm in deg from the nose towards the right, coaxial)
    "quad-x": (4, 45.0, False),
    "quad-plus": (4, 0.0, False),
    "hexa-x": (6, 30.0, False),
    "hexa-plus": (6, 0.0, False),
    "octa-x": (8, 22.5, False),
    "octa-plus": (8, 0.0, False),
    "coax-quad-x": (4, 45.0, True),
    "coax-hexa-x": (6, 30.0, True),
}
"""Preset rotor layouts (PX4's airframe names): arms on a circle, spin alternating from
arm to arm; a coaxial layout has two rotors per arm, the upper and the lower spinning
opposite ways."""


class RotorSpec(Record):
    """One rotor of an explicit layout: hub position (body FRD relative to the CG, m), spin
    (+1 counter-clockwise seen from above, -1 clockwise) and thrust axis (body FRD unit
    vector along which the thrust acts; (0, 0, -1) for a flat rotor)."""

    position_b_m: Vector3
    spin: Annotated[int, Field(ge=-1, le=1)]
    axis_b: Vector3 = (0.0, 0.0, -1.0)

    @model_validator(mode="after")
    def _check(self) -> RotorSpec:
        if self.spin == 0:
            raise ValueError("spin = 0: must be +1 or -1")
        norm = math.sqrt(sum(a * a for a in self.axis_b))
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"axis_b = {list(self.axis_b)}: must be a unit vector "
                             f"(norm {norm:.6g})")  # fmt: skip
        if not -self.axis_b[2] > 0.0:
            raise ValueError(f"axis_b = {list(self.axis_b)}: the thrust must point upwards "
                             "(axis_b z < 0, FRD)")  # fmt: skip
        return self


class RotorParams(Record):
    """Rotor layout, aerodynamic calibration and motor of each vehicle.

    ``layout`` names a preset of :data:`LAYOUTS` or is ``"explicit"``. A preset puts its
    arms in one plane (WL ``plane_wl_m``) on a circle of ``layout_radius_m`` about the
    structural origin, at azimuths ``first_azimuth_deg`` + k 360/arms deg (measured from
    the nose towards the right; left out, the preset's own: 22.5 deg for the default
    ``"octa-x"``), spin alternating starting with ``first_spin`` (+1: counter-clockwise
    seen from above). ``cant_deg`` tilts every rotor's thrust axis about its arm by
    spin x cant (positive: the tilt adds yaw authority in the rotor's reaction direction).
    A coaxial preset stacks two rotors per arm ``coax_spacing_m`` apart (upper first, the
    lower spinning the other way; the rotors do not disturb each other's inflow in this
    model). ``"explicit"`` takes the rotors of ``rotors`` (hub positions relative to the
    CG, body FRD) as listed.

    ``profile_drag_coefficient`` (C_d0) and
    ``induced_power_factor`` (kappa) set the shaft power (see slungload.model.rotor):
    kappa = 1.15 is a usual hover value, and C_d0 = 0.01671 then makes agent 1's shaft
    power 14.0 kW in the loaded hover of Case 2's final state (the paper's E_prop / t_m
    in all four runs of Tables 2 and 3: 13.98 to 14.07 kW), with the default site's air
    (1.219 kg/m^3 at 50 m);
    ``inflow_iterations`` is the fixed number of safeguarded Newton steps of a cold inflow
    solution, ``warm_inflow_iterations`` the number of plain Newton steps from a warm start
    (the integrator's previous stage). The motor follows its
    speed command through a first-order lag of ``motor_time_constant_s`` (0 = none).
    """

    layout: str = "octa-x"
    layout_radius_m: Positive = 1.5
    first_azimuth_deg: Finite = 22.5
    first_spin: Annotated[int, Field(ge=-1, le=1)] = 1
    plane_wl_m: Finite = 0.0
    cant_deg: Annotated[float, Field(ge=-45.0, le=45.0, allow_inf_nan=False)] = 0.0
    coax_spacing_m: Positive = 0.15
    rotors: tuple[RotorSpec, ...] = ()
    profile_drag_coefficient: NonNegative = 0.01671
    induced_power_factor: Annotated[float, Field(ge=1.0, allow_inf_nan=False)] = 1.15
    inflow_iterations: Annotated[int, Field(ge=1, le=50)] = 8
    warm_inflow_iterations: Annotated[int, Field(ge=1, le=10)] = 1
    motor_time_constant_s: NonNegative = 0.05
    max_speed_rad_s: Positive = 400.0

    @model_validator(mode="before")
    @classmethod
    def _layout_azimuth(cls, data: Any) -> Any:
        """A preset's own first azimuth when the field is left out."""
        if isinstance(data, dict) and "first_azimuth_deg" not in data:
            preset = LAYOUTS.get(data.get("layout", "octa-x"))
            if preset is not None:
                data = {**data, "first_azimuth_deg": preset[1]}
        return data

    @model_validator(mode="after")
    def _spin(self) -> RotorParams:
        if self.first_spin == 0:
            raise ValueError("first_spin = 0: must be +1 or -1")
        if self.layout == "explicit":
            if len(self.rotors) < 4:
                raise ValueError(f"rotors = a list of {len(self.rotors)}: an explicit layout "
                                 "needs at least 4 rotors")  # fmt: skip
        elif self.layout not in LAYOUTS:
            raise ValueError(f"layout = {self.layout!r}: must be one of "
                             f"{', '.join(LAYOUTS)} or 'explicit'")  # fmt: skip
        elif self.rotors:
            raise ValueError(f"rotors = a list of {len(self.rotors)}: only with "
                             "layout = 'explicit'")  # fmt: skip
        return self

    @property
    def rotor_count(self) -> int:
        """Rotors per vehicle."""
        if self.layout == "explicit":
            return len(self.rotors)
        arms, _, coax = LAYOUTS[self.layout]
        return 2 * arms if coax else arms


class EnvironmentParams(Record):
    """Site, air and wind. The NED origin lies at ``ground_altitude_m`` above the WGS84
    ellipsoid at (``latitude_deg``, ``longitude_deg``); default site: Forli, Italy.

    ``wind_ned_m_s`` is the constant wind (velocity of the air, NED). ``turbulence``
    switches on Dryden turbulence (MIL-F-8785C low-altitude form) with the given
    ``turbulence_intensity_m_s`` (sigma of the horizontal gust) and ``turbulence_seed``.
    """

    latitude_deg: Annotated[float, Field(ge=-90.0, le=90.0)] = 44.22
    longitude_deg: Annotated[float, Field(ge=-180.0, le=180.0)] = 12.04
    ground_altitude_m: Annotated[float, Field(ge=-400.0, le=11000.0)] = 30.0
    wind_ned_m_s: Vector3 = (0.0, 0.0, 0.0)
    turbulence: bool = False
    turbulence_intensity_m_s: NonNegative = 1.0
    turbulence_seed: Annotated[int, Field(ge=0)] = 0


class PayloadParams(Record):
    """Point-mass payload with sphere drag (Table 1)."""

    mass_kg: Positive = 100.0
    reference_area_m2: NonNegative = 0.785
    drag_coefficient: NonNegative = 0.5


class CableParams(Record):
    """Elastic cable of Eq. 42 and its hook point (structural frame, m)."""

    length_m: Positive = 15.0
    stiffness_n_m: Positive = 90950.0
    damping_n_s_m: NonNegative = 215.0
    hook_st_m: Finite = 0.0
    hook_bl_m: Finite = 0.0
    hook_wl_m: Finite = -0.2


class PointMassParams(Record):
    """Parameters of the 7-DOF point-mass model of Sec. 2.2.

    ``payload_drag_n_m_s_rad`` is the paper's d in D = diag(0, ..., 0, d): the generalised
    damping on the swing rate, in N m s/rad.
    """

    vehicle_mass_kg: Positive = 70.0
    payload_mass_kg: Positive = 100.0
    cable_length_m: Positive = 15.0
    g_m_s2: Positive = 9.80665
    payload_drag_n_m_s_rad: NonNegative = 0.0

    def vector(self) -> np.ndarray:
        """Parameter vector p = [m, m_l, L, g, d] used by the CasADi functions."""
        return np.array(
            [
                self.vehicle_mass_kg,
                self.payload_mass_kg,
                self.cable_length_m,
                self.g_m_s2,
                self.payload_drag_n_m_s_rad,
            ]
        )


class Formation(Record):
    """Hover formation: gamma_bar = r1 - r2 (NED, m), horizontal and non-zero; r1 (NED, m)."""

    gamma_bar_m: Vector3 = (0.0, 10.0, 0.0)
    r1_ned_m: Vector3 = (0.0, 5.0, -20.0)

    @model_validator(mode="after")
    def _horizontal(self) -> Formation:
        gx, gy, gz = self.gamma_bar_m
        if gz != 0.0:
            raise ValueError(
                f"gamma_bar_m = {list(self.gamma_bar_m)}: the formation must be horizontal "
                f"(gamma_z must be 0, got {gz})"
            )
        if not math.hypot(gx, gy) >= MIN_SEPARATION_M:
            raise ValueError(
                f"gamma_bar_m = {list(self.gamma_bar_m)}: the vehicles must be apart "
                f"(|gamma_bar| >= {MIN_SEPARATION_M:g} m)"
            )
        return self

    @property
    def gamma_bar(self) -> np.ndarray:
        return np.asarray(self.gamma_bar_m, dtype=float)

    @property
    def r1(self) -> np.ndarray:
        return np.asarray(self.r1_ned_m, dtype=float)


def check_formation_fits(formation: Formation, cable_length_m: float) -> None:
    """Raise ParameterError unless 0 < |gamma_bar| < 2 L (both cables can reach the payload)."""
    span = float(np.linalg.norm(formation.gamma_bar))
    if not span < 2.0 * cable_length_m:
        raise ParameterError(
            f"gamma_bar_m = {list(formation.gamma_bar_m)}: |gamma_bar| = {span:g} m must be "
            f"below 2 L = {2.0 * cable_length_m:g} m"
        )


class SamplingParams(Record):
    """Flight-computer timing (Sec. 4.3): sample time and delay, s."""

    dt_s: Positive = 0.01
    delay_s: NonNegative = 0.04


class SystemParams(Record):
    """All constants of the paper's system, the root of a parameter TOML file."""

    vehicle: VehicleParams = VehicleParams()
    propeller: PropellerParams = PropellerParams()
    rotor: RotorParams = RotorParams()
    environment: EnvironmentParams = EnvironmentParams()
    payload: PayloadParams = PayloadParams()
    cable: CableParams = CableParams()
    formation: Formation = Formation()
    sampling: SamplingParams = SamplingParams()
    g_m_s2: Positive = 9.80665
    payload_drag_n_m_s_rad: NonNegative = 0.0

    @model_validator(mode="after")
    def _formation_fits(self) -> SystemParams:
        check_formation_fits(self.formation, self.cable.length_m)
        return self

    def pointmass(self) -> PointMassParams:
        """The point-mass model's parameters taken from this system."""
        return PointMassParams(
            vehicle_mass_kg=self.vehicle.mass_kg,
            payload_mass_kg=self.payload.mass_kg,
            cable_length_m=self.cable.length_m,
            g_m_s2=self.g_m_s2,
            payload_drag_n_m_s_rad=self.payload_drag_n_m_s_rad,
        )


def load_params(path: str | Path) -> SystemParams:
    """Read a :class:`SystemParams` TOML file (missing sections take the paper's values)."""
    return SystemParams.from_toml(path)
