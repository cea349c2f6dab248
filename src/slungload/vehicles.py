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

from slungload.params import (
    CableParams,
    ParameterError,
    PropellerParams,
    RotorParams,
    VehicleParams,
    read_toml,
)

__all__ = ["list_presets", "load_preset", "apply_preset", "PRESET_TABLES"]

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
