"""Vehicle presets: a multirotor's airframe, propeller, rotors and hook as a data file.

A preset is ``slungload/data/vehicles/<name>.toml`` with a ``description`` and the
tables ``[vehicle]``, ``[propeller]``, ``[rotor]`` (fields of
:class:`~slungload.params.VehicleParams`, :class:`~slungload.params.PropellerParams`,
:class:`~slungload.params.RotorParams`) and ``[cable]`` (the hook's position only: the
cable's length, stiffness and damping belong to the task, not the vehicle). Its comments
state the sources and assumptions of each value. A scenario selects one with
``[vehicle] preset = "quad-x-450"``; its own ``[system.*]`` fields then override the
preset's field by field (:func:`apply_preset`).
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from slungload.params import (
    CableParams,
    ParameterError,
    PropellerParams,
    RotorParams,
    VehicleParams,
    read_toml,
)

__all__ = ["list_presets", "load_preset", "apply_preset", "PRESET_TABLES", "px4_rotor_layout",
           "apply_px4_layout"]

PRESET_TABLES = {"vehicle": VehicleParams, "propeller": PropellerParams, "rotor": RotorParams,
                 "cable": CableParams}  # fmt: skip
"""The system sections a preset may set (``cable``: the hook fields only)."""

_HOOK_FIELDS = ("hook_st_m", "hook_bl_m", "hook_wl_m")


def _dir():
    return resources.files("slungload").joinpath("data", "vehicles")


def list_presets() -> list[str]:
    """Names of the packaged vehicle presets."""
    return sorted(f.name.removesuffix(".toml") for f in _dir().iterdir()
                  if f.name.endswith(".toml"))  # fmt: skip


def load_preset(name_or_path: str | Path) -> dict[str, Any]:
    """The system tables of a packaged preset by name or of a preset TOML file by path,
    checked: unknown tables or fields and bad values are a ParameterError naming them."""
    if isinstance(name_or_path, str) and name_or_path in list_presets():
        data = tomllib.loads(_dir().joinpath(f"{name_or_path}.toml").read_text("utf-8"))
    elif Path(name_or_path).suffix == ".toml" and Path(name_or_path).is_file():
        data = read_toml(name_or_path)
    else:
        raise ParameterError(f"vehicle.preset = {str(name_or_path)!r}: neither a packaged "
                             f"preset ({', '.join(list_presets())}) nor a .toml file")  # fmt: skip
    data.pop("description", None)
    for key, value in data.items():
        if key not in PRESET_TABLES or not isinstance(value, dict):
            raise ParameterError(f"vehicle preset {str(name_or_path)!r}: {key!r} is not a "
                                 f"table of a preset ({', '.join(PRESET_TABLES)})")  # fmt: skip
        if key == "cable":
            extra = sorted(set(value) - set(_HOOK_FIELDS))
            if extra:
                raise ParameterError(
                    f"vehicle preset {str(name_or_path)!r}: cable.{extra[0]} belongs to the "
                    f"scenario (a preset sets only {', '.join(_HOOK_FIELDS)})")
        try:
            PRESET_TABLES[key](**value)
        except ParameterError as exc:
            raise ParameterError(f"vehicle preset {str(name_or_path)!r}: {exc}") from None
    return data


def apply_preset(system: dict[str, Any], preset: str | Path) -> dict[str, Any]:
    """``system`` (a scenario's system tables) on top of the preset's: each field the
    scenario gives wins, the others come from the preset."""
    out = {k: dict(v) for k, v in load_preset(preset).items()}
    for key, value in system.items():
        if key in out and isinstance(value, dict):
            out[key] = out[key] | value
        else:
            out[key] = value
    return out


PX4_ROTOR_FIELDS = ("PX", "PY", "PZ", "AX", "AY", "AZ", "CT", "KM")
"""Per-rotor fields of PX4's control-allocation geometry, CA_ROTOR<n>_<field>."""


def px4_rotor_layout(params: dict[str, float], source: str) -> tuple[list[dict], list[str]]:
    """An explicit rotor list from PX4's control-allocation parameters: ``CA_ROTOR_COUNT``
    and per rotor n (from 0) the position ``CA_ROTOR<n>_PX/PY/PZ`` (body FRD relative to
    the CG, m, as PX4 defines it), the thrust axis ``_AX/AY/AZ`` (PX4's default
    (0, 0, -1); normalised here) and the moment coefficient ``_KM``, whose sign is the
    spin (PX4: positive for a counter-clockwise rotor). ``_CT`` (PX4's thrust
    coefficient) is not used: the blade-element rotor of the preset or scenario gives the
    thrust. Returns the rotors (dicts for :class:`~slungload.params.RotorSpec`) and notes
    saying where each part came from; a missing or bad value is a ParameterError naming
    ``source`` and the parameter."""
    if "CA_ROTOR_COUNT" not in params:
        raise ParameterError(f"{source}: CA_ROTOR_COUNT missing (PX4's rotor geometry)")
    count = params["CA_ROTOR_COUNT"]
    if count != int(count) or not 4 <= count <= 12:
        raise ParameterError(f"{source}: CA_ROTOR_COUNT = {count!r}: must be a whole number "
                             "in [4, 12]")  # fmt: skip
    rotors, defaulted = [], []
    for n in range(int(count)):
        def get(field, default=None, n=n):
            name = f"CA_ROTOR{n}_{field}"
            if name in params:
                return float(params[name])
            if default is None:
                raise ParameterError(f"{source}: {name} missing (rotor {n} of "
                                     f"CA_ROTOR_COUNT = {int(count)})")  # fmt: skip
            defaulted.append(name)
            return default

        pos = (get("PX"), get("PY"), get("PZ", 0.0))
        axis = np.array([get("AX", 0.0), get("AY", 0.0), get("AZ", -1.0)])
        norm = float(np.linalg.norm(axis))
        if not norm > 0:
            raise ParameterError(f"{source}: CA_ROTOR{n}_AX/AY/AZ = {axis.tolist()}: the thrust "
                                 "axis must not be zero")  # fmt: skip
        km = get("KM", None)
        if km == 0:
            raise ParameterError(f"{source}: CA_ROTOR{n}_KM = 0: its sign gives the spin "
                                 "(positive counter-clockwise), it must not be 0")  # fmt: skip
        rotors.append({"position_b_m": pos, "spin": 1 if km > 0 else -1,
                       "axis_b": tuple((axis / norm).tolist())})  # fmt: skip
    notes = [f"rotor layout: {int(count)} rotors (hub positions, thrust axes, spins from the "
             f"sign of KM) from {source}'s CA_ROTOR* parameters"]
    if defaulted:
        notes.append(f"PX4's defaults for {', '.join(defaulted)}")
    notes.append("CA_ROTOR*_CT not used: thrust and torque come from the blade-element "
                 "rotor (propeller and motor of the preset or the scenario)")
    return rotors, notes


def apply_px4_layout(system: dict[str, Any], params: dict[str, float],
                     source: str) -> tuple[dict[str, Any], list[str]]:
    """``system`` with its rotor layout built from the PX4 parameters ``params`` read from
    ``source`` (:func:`px4_rotor_layout`); the other rotor fields stay the preset's or
    scenario's."""
    rotors, notes = px4_rotor_layout(params, source)
    out = dict(system)
    out["rotor"] = {**dict(system.get("rotor", {})), "layout": "explicit", "rotors": rotors}
    out["rotor"].pop("first_azimuth_deg", None)
    return out, notes
