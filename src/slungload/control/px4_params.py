"""The flight software's gains and limits under PX4's parameter names, and the profiles.

A *profile* is a named set of PX4 parameters plus the choice of set-point generator, kept
as a data file ``slungload/data/profiles/<name>.toml``::

    description = "..."
    setpoint_generator = "px4"     # or "smoother"
    [px4]
    MPC_XY_P = 0.95
    ...

:data:`SUPPORTED` lists every name the flight software reads, with what it sets, its unit
and the range PX4 allows (the parameter reference's min / max); :data:`UNSUPPORTED` the PX4
names it knows but does not model (reported, not applied); any other name is an error.
What a run flies with (:func:`flight_settings`): the profile's parameters, then the
scenario's ``[px4]`` table, then a QGroundControl parameter file
(:func:`read_parameter_file`), each overriding the one before; names not given keep the
cascade's own defaults (:class:`~slungload.control.cascade.CascadeGains`, today's tuning) and
PX4's defaults for the generator (:class:`~slungload.control.px4_trajectory.Px4Trajectory`).

The rate loop: PX4's MC_ROLLRATE_P/I/D/FF/K (and PITCH, YAW) and MC_RR/PR/YR_INT_LIM are
gains on a torque normalised by the airframe's authority (PX4's rate controller and
pseudo-inverse control allocation; :func:`slungload.control.cascade.px4_torque_scale`).
Giving any of them switches the cascade's rate loop to that normalised form with PX4's
defaults for the others (``CascadeGains.px4_rate``), so PX4's defaults fly any vehicle;
without them the rate loop keeps its gains in physical units (``CascadeGains.rate_p``
...), as every packaged profile does.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from slungload.control.cascade import CascadeGains
from slungload.control.px4_trajectory import Px4Trajectory
from slungload.inputs import InputFileError, shorten
from slungload.inputs import read_text as _read_text
from slungload.params import ParameterError

__all__ = ["SUPPORTED", "UNSUPPORTED", "GENERATORS", "DEFAULT_PROFILE", "Px4Profile",
           "FlightSettings", "list_profiles", "load_profile", "read_parameter_file",
           "PX4_VERSION", "px4_parameter_names", "suggestion",
           "check_parameters", "flight_settings", "RATE_LOOP_NAMES"]

GENERATORS = ("smoother", "px4")
DEFAULT_PROFILE = "slungload"
"""The profile a run uses unless told otherwise (today's tuning; see the README)."""


@dataclass(frozen=True)
class _Param:
    targets: tuple[str, ...]  # "gains.<field>" and/or "trajectory.<field>"
    unit: str
    lo: float
    hi: float
    lo_open: bool = False  # the lower bound itself is not allowed
    text: str = ""


SUPPORTED: dict[str, _Param] = {
    "MPC_XY_P": _Param(("gains.pos_xy_p",), "1/s", 0.0, 2.0, text="horizontal position P"),
    "MPC_Z_P": _Param(("gains.pos_z_p",), "1/s", 0.1, 1.5, text="vertical position P"),
    "MPC_XY_VEL_P_ACC": _Param(("gains.vel_xy_p",), "1/s", 1.2, 5.0,
                               text="horizontal velocity P"),
    "MPC_XY_VEL_I_ACC": _Param(("gains.vel_xy_i",), "1/s^2", 0.0, 60.0,
                               text="horizontal velocity I"),
    "MPC_XY_VEL_D_ACC": _Param(("gains.vel_xy_d",), "-", 0.1, 2.0, text="horizontal velocity D"),
    "MPC_Z_VEL_P_ACC": _Param(("gains.vel_z_p",), "1/s", 2.0, 15.0, text="vertical velocity P"),
    "MPC_Z_VEL_I_ACC": _Param(("gains.vel_z_i",), "1/s^2", 0.2, 3.0, text="vertical velocity I"),
    "MPC_Z_VEL_D_ACC": _Param(("gains.vel_z_d",), "-", 0.0, 2.0, text="vertical velocity D"),
    "MPC_XY_VEL_MAX": _Param(("gains.speed_xy_max_m_s", "trajectory.MPC_XY_VEL_MAX"), "m/s",
                             0.0, 20.0, True, "horizontal speed limit (cascade and generator)"),
    "MPC_Z_VEL_MAX_UP": _Param(("gains.speed_z_max_m_s",), "m/s", 0.5, 8.0,
                               text="vertical speed limit of the cascade (up and down)"),
    "MPC_ACC_HOR_MAX": _Param(("gains.acc_xy_max_m_s2",), "m/s^2", 2.0, 15.0,
                              text="horizontal acceleration limit of the cascade"),
    "MPC_TILTMAX_AIR": _Param(("gains.tilt_max_deg",), "deg", 20.0, 89.0, text="tilt limit"),
    "MPC_THR_MIN": _Param(("gains.thrust_min_fraction",), "-", 0.05, 1.0,
                          text="minimum collective thrust, fraction of the maximum"),
    "MPC_THR_MAX": _Param(("gains.thrust_max_fraction",), "-", 0.0, 1.0, True,
                          text="maximum collective thrust, fraction of the maximum"),
    "MC_ROLL_P": _Param(("gains.att_roll_p",), "1/s", 0.0, 12.0, text="roll attitude P"),
    "MC_PITCH_P": _Param(("gains.att_pitch_p",), "1/s", 0.0, 12.0, text="pitch attitude P"),
    "MC_YAW_P": _Param(("gains.att_yaw_p",), "1/s", 0.0, 5.0, text="yaw attitude P"),
    "MC_ROLLRATE_MAX": _Param(("gains.rate_max_deg_s",), "deg/s", 0.0, 1800.0, True,
                              text="roll and pitch rate limit (give MC_PITCHRATE_MAX equal)"),
    "MC_PITCHRATE_MAX": _Param(("gains.rate_max_deg_s",), "deg/s", 0.0, 1800.0, True,
                               text="roll and pitch rate limit (give MC_ROLLRATE_MAX equal)"),
    "MPC_ACC_HOR": _Param(("trajectory.MPC_ACC_HOR",), "m/s^2", 2.0, 15.0,
                          text="generator: horizontal acceleration"),
    "MPC_ACC_UP_MAX": _Param(("trajectory.MPC_ACC_UP_MAX",), "m/s^2", 1.0, 15.0,
                             text="generator: upward acceleration"),
    "MPC_ACC_DOWN_MAX": _Param(("trajectory.MPC_ACC_DOWN_MAX",), "m/s^2", 1.0, 15.0,
                               text="generator: downward acceleration"),
    "MPC_JERK_AUTO": _Param(("trajectory.MPC_JERK_AUTO",), "m/s^3", 1.0, 80.0,
                            text="generator: jerk"),
    "MPC_XY_CRUISE": _Param(("trajectory.MPC_XY_CRUISE",), "m/s", 3.0, 20.0,
                            text="generator: cruise speed"),
    "MPC_Z_V_AUTO_UP": _Param(("trajectory.MPC_Z_V_AUTO_UP",), "m/s", 0.5, 8.0,
                              text="generator: climb speed"),
    "MPC_Z_V_AUTO_DN": _Param(("trajectory.MPC_Z_V_AUTO_DN",), "m/s", 0.5, 4.0,
                              text="generator: descent speed"),
    "MPC_XY_TRAJ_P": _Param(("trajectory.MPC_XY_TRAJ_P",), "1/s", 0.1, 1.0,
                            text="generator: position gain towards the target"),
    "MPC_XY_ERR_MAX": _Param(("trajectory.MPC_XY_ERR_MAX",), "m", 0.0, 10.0,
                             text="generator: horizontal lag that stops it (0: off)"),
    "MPC_Z_ERR_MAX": _Param(("trajectory.MPC_Z_ERR_MAX",), "m", 0.0, 10.0,
                            text="generator: vertical lead that stops it (0: off)"),
}  # fmt: skip
"""PX4 names the flight software reads: what each sets, unit, PX4's allowed range."""

_RATE_RANGES = {"P": (0.01, 0.6), "I": (0.0, 10.0), "D": (0.0, 0.1), "FF": (0.0, 2.0),
                "K": (0.01, 5.0)}  # PX4's minimum, and its maximum where it states one
for _ax in ("ROLL", "PITCH", "YAW"):
    for _k, (_lo, _hi) in _RATE_RANGES.items():
        SUPPORTED[f"MC_{_ax}RATE_{_k}"] = _Param(
            (f"gains.px4_{_ax.lower()}rate_{_k.lower()}",), "-", _lo, _hi, _k == "K",
            f"{_ax.lower()} rate {_k} (PX4's normalised rate loop)")
for _j, _ax in enumerate(("RR", "PR", "YR")):
    SUPPORTED[f"MC_{_ax}_INT_LIM"] = _Param((f"gains.px4_rate_int_lim.{_j}",), "-", 0.0, 1.0,
                                            text="rate integral limit (normalised torque)")
RATE_LOOP_NAMES = tuple(n for n in SUPPORTED if "RATE_" in n and not n.endswith("_MAX")
                        or n.endswith("_INT_LIM"))  # fmt: skip
"""The PX4 names of the normalised rate loop: any of them switches it on."""

UNSUPPORTED: dict[str, str] = {
    "MC_YAWRATE_MAX": "the yaw rate is limited by the roll/pitch limit (MC_ROLLRATE_MAX)",
    "MPC_Z_VEL_MAX_DN": "the cascade's vertical speed limit is symmetric (MPC_Z_VEL_MAX_UP)",
    "MPC_THR_HOVER": "the thrust feed-forward is the equilibrium force u_bar (Eq. 22)",
    "MPC_USE_HTE": "no hover-thrust estimator: u_bar (Eq. 22) is fed forward",
    "MPC_JERK_MAX": "manual modes are not modelled",
    "MPC_MAN_TILT_MAX": "manual modes are not modelled",
    "MPC_VEL_MANUAL": "manual modes are not modelled",
    "MPC_POS_MODE": "manual modes are not modelled",
    "MPC_XY_MAN_EXPO": "manual modes are not modelled",
    "MPC_HOLD_MAX_XY": "manual modes are not modelled",
    "MPC_YAWRAUTO_MAX": "the yaw set point is constant in every case",
    "MPC_YAWRAUTO_ACC": "the yaw set point is constant in every case",
    "MPC_YAW_MODE": "the yaw set point is the scenario's",
    "MPC_TKO_SPEED": "no take-off or landing",
    "MPC_LAND_SPEED": "no take-off or landing",
    "MPC_THR_XY_MARG": "the tilt limit is applied on the thrust vector directly",
    "MC_YAW_WEIGHT": "the attitude error is the full quaternion error",
    "NAV_ACC_RAD": "one target point, no waypoint acceptance",
}
"""PX4 names known but not modelled, with the reason: reported, not applied."""

PX4_VERSION = "1.16"
"""The PX4 release whose parameter names :func:`px4_parameter_names` lists."""

_NOT_MODELLED = f"PX4 v{PX4_VERSION} parameters the flight software does not model"
_NOT_PX4 = (f"not PX4 v{PX4_VERSION} parameters (a newer PX4 or the vehicle's own modules); "
            "not modelled")  # fmt: skip
_SIMILAR = 0.8
"""difflib ratio above which an unknown name is taken as a misspelt modelled name."""


def px4_parameter_names() -> frozenset[str]:
    """Every parameter name PX4 :data:`PX4_VERSION` defines (packaged list, see
    ``slungload/data/px4/README.md``)."""
    text = resources.files("slungload").joinpath("data", "px4",
                                                 "parameter_names.txt").read_text("utf-8")
    return frozenset(line.strip() for line in text.splitlines() if line.strip())


def suggestion(name: str) -> str | None:
    """The modelled name (:data:`SUPPORTED`) ``name`` most likely misspells, or None."""
    close = difflib.get_close_matches(name.upper(), list(SUPPORTED), n=1, cutoff=_SIMILAR)
    return close[0] if close else None


@dataclass(frozen=True)
class Px4Profile:
    """A profile: ``name``, ``description``, ``setpoint_generator`` (``"smoother"`` or
    ``"px4"``) and its PX4 ``params`` (name -> value, units of :data:`SUPPORTED`)."""

    name: str
    description: str
    setpoint_generator: str
    params: Mapping[str, float]


@dataclass(frozen=True)
class FlightSettings:
    """What a run flies with: ``generator``, the cascade's ``gains``, the PX4 generator's
    ``trajectory`` settings (None with the smoother), the profile's ``profile`` name, the
    effective PX4 ``params`` and the unsupported names given (``ignored``, name -> reason)."""

    generator: str
    gains: CascadeGains
    trajectory: Px4Trajectory | None
    profile: str
    params: dict[str, float] = field(default_factory=dict)
    ignored: dict[str, str] = field(default_factory=dict)


def check_parameters(params: Mapping[str, object], source: str, *,
                     from_file: bool = False,
                     known: frozenset[str] | None = None) -> tuple[dict[str, float],
                                                                   dict[str, str]]:  # fmt: skip
    """Split ``params`` into (modelled values, not-modelled name -> reason).

    A name of :data:`SUPPORTED` is applied (a finite number in PX4's range); a name of
    :data:`UNSUPPORTED` or of PX4's list (:func:`px4_parameter_names`, ``known``) is
    listed as not modelled. Any other name is a :class:`ParameterError` with a "did you
    mean" from the modelled names when one is close; in a parameter file (``from_file``,
    a vehicle's dump) such a name with no close modelled name is listed as not a PX4
    name instead (newer PX4 releases and a vehicle's own modules add names). Errors name
    ``source`` and the parameter; values are cut in messages."""
    known = px4_parameter_names() if known is None else known
    values, ignored, issues = {}, {}, []
    for name, raw in params.items():
        shown = shorten(raw)
        spec = SUPPORTED.get(name)
        if spec is None:
            if name in UNSUPPORTED:
                ignored[name] = UNSUPPORTED[name]
                continue
            if name in known:
                ignored[name] = _NOT_MODELLED
                continue
            close = suggestion(name)
            if close is None and from_file:
                ignored[name] = _NOT_PX4
                continue
            hint = (f"did you mean {close}?" if close is not None else
                    f"not a PX4 v{PX4_VERSION} parameter")  # fmt: skip
            issues.append((f"{source}.{shorten(name).strip(chr(39))}", f" = {shown}: {hint}"))
            continue
        if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
            issues.append((f"{source}.{name}", f" = {shown}: must be a finite number"))
            continue
        value = float(raw)
        low_ok = value > spec.lo if spec.lo_open else value >= spec.lo
        if not (low_ok and value <= spec.hi):
            br = "(" if spec.lo_open else "["
            issues.append((f"{source}.{name}", f" = {shown}: must be in {br}{spec.lo:g}, "
                           f"{spec.hi:g}] {spec.unit} (PX4's range)"))
            continue
        values[name] = value
    if issues:
        text = "; ".join(p + t for p, t in issues[:3])
        if len(issues) > 3:
            text += f"; and {len(issues) - 3} more"
        raise ParameterError(text, issues)
    return values, ignored


def read_parameter_file(path: str | Path, what: str = "--px4-params") -> dict[str, float]:
    """The parameters of a QGroundControl parameter file: one parameter a line, tab- (or
    blank-) separated ``vehicle-id component-id name value type``; ``#`` starts a comment.
    The file is read as :func:`~slungload.inputs.read_text` does (a regular UTF-8 file
    under the size limit); a malformed line is a :class:`ParameterError` naming the file
    and line (names are checked by :func:`check_parameters`)."""
    p = Path(path)
    text = read_text(p, what)
    out: dict[str, float] = {}
    for k, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parts = body.split()
        where = f"{what} = {shorten(str(path))}, line {k}"
        if len(parts) != 5:
            raise ParameterError(f"{where}: {shorten(line.strip())}: expected 5 fields "
                                 "(vehicle-id, component-id, name, value, type)")  # fmt: skip
        name, value = parts[2], parts[3]
        try:
            number = float(value)
        except ValueError:
            raise ParameterError(f"{where}: {shorten(name)} = {shorten(value)}: not a "
                                 "number") from None  # fmt: skip
        if name in out:
            raise ParameterError(f"{where}: {shorten(name)} given twice")
        out[name] = number
    return out


def read_text(path, what: str) -> str:
    """:func:`slungload.inputs.read_text`, its refusal as a :class:`ParameterError`."""
    try:
        return _read_text(path, what)
    except InputFileError as exc:
        raise ParameterError(str(exc)) from None


def _profile_dir():
    return resources.files("slungload").joinpath("data", "profiles")


def list_profiles() -> list[str]:
    """Names of the packaged profiles."""
    return sorted(f.name.removesuffix(".toml") for f in _profile_dir().iterdir()
                  if f.name.endswith(".toml"))  # fmt: skip


def load_profile(name_or_path: str | Path) -> Px4Profile:
    """A packaged profile by name (:func:`list_profiles`) or a profile TOML file by path
    (read as :func:`~slungload.inputs.read_text` does). An empty name, a missing or bad
    file and a badly typed field are :class:`ParameterError` naming the profile."""
    if isinstance(name_or_path, str) and name_or_path in list_profiles():
        text = _profile_dir().joinpath(f"{name_or_path}.toml").read_text(encoding="utf-8")
        name = name_or_path
    else:
        path = Path(name_or_path)
        if str(name_or_path).strip() == "" or not path.exists():
            raise ParameterError(f"--profile = {shorten(str(name_or_path))}: neither a "
                                 f"packaged profile ({', '.join(list_profiles())}) nor a "
                                 "file")  # fmt: skip
        text, name = read_text(path, "--profile"), path.stem
    where = f"profile {shorten(name)}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{where}: not valid TOML ({exc})") from None
    unknown = sorted(set(data) - {"description", "setpoint_generator", "px4"})
    if unknown:
        raise ParameterError(f"{where}: unknown keys {shorten(unknown)} (description, "
                             "setpoint_generator, [px4])")  # fmt: skip
    gen = data.get("setpoint_generator", "px4")
    if gen not in GENERATORS:
        raise ParameterError(f"{where}.setpoint_generator = {shorten(gen)}: must be one of "
                             f"{', '.join(GENERATORS)}")  # fmt: skip
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ParameterError(f"{where}.description = {shorten(description)}: must be a "
                             "string")  # fmt: skip
    params = data.get("px4", {})
    if not isinstance(params, dict):
        raise ParameterError(f"{where}.px4 = {shorten(params)}: must be a table of PX4 "
                             "parameters (name = number)")  # fmt: skip
    check_parameters(params, f"{where}.px4")
    return Px4Profile(name, description, gen, dict(params))


def flight_settings(profile: str | Path | Px4Profile | None = None,
                    scenario_px4: Mapping[str, float] | None = None,
                    scenario_generator: str | None = None,
                    extra: Mapping[str, float] | None = None,
                    extra_source: str = "--px4-params") -> FlightSettings:  # fmt: skip
    """The settings of a run: ``profile`` (default :data:`DEFAULT_PROFILE`), overridden by
    the scenario's ``[px4]`` table and ``setpoint_generator``, then by ``extra`` (a
    parameter file's values; names of groups not modelled are listed in ``ignored``).
    Unknown names and values out of range raise
    :class:`ParameterError`; MC_ROLLRATE_MAX and MC_PITCHRATE_MAX must agree."""
    prof = profile if isinstance(profile, Px4Profile) else load_profile(
        DEFAULT_PROFILE if profile is None else profile)
    merged: dict[str, float] = {}
    ignored: dict[str, str] = {}
    for source, params in ((f"profile {prof.name!r}.px4", prof.params),
                           ("scenario.px4", scenario_px4 or {}),
                           (extra_source, extra or {})):  # fmt: skip
        values, skipped = check_parameters(params, source, from_file=source == extra_source)
        merged |= values
        ignored |= skipped
    roll, pitch = merged.get("MC_ROLLRATE_MAX"), merged.get("MC_PITCHRATE_MAX")
    if roll is not None and pitch is not None and roll != pitch:
        raise ParameterError(f"MC_PITCHRATE_MAX = {pitch:g}: must equal MC_ROLLRATE_MAX = "
                             f"{roll:g} (the cascade has one roll and pitch rate limit)")
    generator = scenario_generator or prof.setpoint_generator
    gain_values, traj_values = {}, {}
    int_lim = list(CascadeGains().px4_rate_int_lim)
    for name, value in merged.items():
        for target in SUPPORTED[name].targets:
            kind, attr, *index = target.split(".")
            if index:
                int_lim[int(index[0])] = value
                gain_values[attr] = tuple(int_lim)
            else:
                (gain_values if kind == "gains" else traj_values)[attr] = value
    if any(name in RATE_LOOP_NAMES for name in merged):
        gain_values["px4_rate"] = True
    try:
        gains = CascadeGains(**gain_values)
    except (ParameterError, ValueError) as exc:
        raise ParameterError(f"PX4 parameters: {exc}") from None
    trajectory = replace(Px4Trajectory(), **traj_values) if generator == "px4" else None
    return FlightSettings(generator, gains, trajectory, prof.name, merged, ignored)
