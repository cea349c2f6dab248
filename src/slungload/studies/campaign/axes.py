"""The variation axes of a campaign: dotted paths into the scenario and their values.

A path names a field of :class:`~slungload.sim.scenario.Scenario` (``Scenario.updated``),
an array entry by index (``"initial.r1_ned_m.2"``) or a run option (``run.duration_s``,
``run.feedforward_payload_kg``). A :class:`GridAxis` takes each of its listed values, a
:class:`RandomAxis` draws from a distribution (:mod:`~slungload.studies.campaign.schema`);
with a ``direction`` the value scales that vector (the table's column holds the scalar).
"""

from __future__ import annotations

import math
import types
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel

from slungload.params import ParameterError, Record
from slungload.sim.scenario import Scenario
from slungload.studies.campaign.schema import (
    DISTRIBUTIONS,
    RUN_OPTIONS,
    GridTable,
    RunTable,
    field_error,
    validate_table,
)

__all__ = ["GridAxis", "RandomAxis", "grid_axis", "random_axis"]


def _unwrap(annotation: Any) -> Any:
    """Strip Annotated[...] and Optional[...] from a field annotation."""
    while True:
        origin = get_origin(annotation)
        if origin is Annotated:
            annotation = get_args(annotation)[0]
        elif origin in (Union, types.UnionType):
            args = [a for a in get_args(annotation) if a is not type(None)]
            if len(args) != 1:
                return annotation
            annotation = args[0]
        else:
            return annotation


def _check_path(path: str, where: str) -> None:
    """Raise ParameterError unless ``path`` names a field of a Scenario (or a run option)."""
    parts = path.split(".")
    if not path or not all(parts):
        raise field_error(where, path, "not a dotted path (e.g. 'system.payload.mass_kg')")
    if parts[0] == "run":
        if len(parts) != 2 or parts[1] not in RUN_OPTIONS:
            raise field_error(where, path, f"run options are {', '.join(RUN_OPTIONS)}")
        return
    if path in ("name", "seed"):
        raise field_error(where, path, "set by the campaign (its name, and replicates / "
                          "seeds), not a variation")  # fmt: skip
    if parts[0] == "system" and len(parts) > 1 and parts[1] in ("formation", "sampling"):
        raise field_error(where, path, f"system.{parts[1]} is derived (from formation / "
                          "sensors): vary those instead")  # fmt: skip
    node: Any = Scenario
    trail = "Scenario"
    for part in parts:
        node = _unwrap(node)
        if isinstance(node, type) and issubclass(node, BaseModel):
            if part not in node.model_fields:
                raise field_error(where, path, f"unknown field {part!r} of {trail} (fields: "
                                  f"{', '.join(node.model_fields)})")  # fmt: skip
            node = node.model_fields[part].annotation
        elif get_origin(node) is dict:  # a table of names (the scenario's [px4]): any key
            node = get_args(node)[1] if get_args(node) else Any
        elif get_origin(node) in (tuple, list):
            args = get_args(node)
            if not part.isdigit():
                raise field_error(where, path, f"{trail} is an array: index it with a number")
            i = int(part)
            if get_origin(node) is list or (len(args) == 2 and args[1] is Ellipsis):
                node = args[0]
            elif i < len(args):
                node = args[i]
            else:
                raise field_error(where, path, f"{trail} has {len(args)} entries")
        else:
            raise field_error(where, path, f"{trail} is a value, it has no field {part!r}")
        trail = f"{trail}.{part}"


@dataclass(frozen=True)
class GridAxis:
    """A grid axis: ``path`` takes each of ``values`` (times ``direction`` if given);
    the table's column ``column`` holds the value."""

    path: str
    column: str
    values: tuple
    direction: tuple[float, float, float] | None = None

    def applied(self, value: Any) -> Any:
        return _scaled(value, self.direction)


@dataclass(frozen=True)
class RandomAxis:
    """A random axis: ``path`` takes draws of ``distribution`` (times ``direction``)."""

    path: str
    column: str
    distribution: Record
    direction: tuple[float, float, float] | None = None

    def applied(self, value: Any) -> Any:
        return _scaled(value, self.direction)

    def sample(self, seed: int, n: int) -> list:
        """n draws; each axis has its own stream, from the campaign seed and its path."""
        stream = np.random.SeedSequence([seed, 1, zlib.crc32(self.path.encode("utf-8"))])
        return self.distribution.sample(np.random.default_rng(stream), n)


def _scaled(value: Any, direction) -> Any:
    if direction is None:
        return value
    return [float(value) * float(d) for d in direction]


def grid_axis(path: str, raw: Any, base: Scenario) -> GridAxis:
    where = f'campaign.grid."{path}"'
    _check_path(path, where)
    if isinstance(raw, Mapping):
        table = validate_table(GridTable, raw, where)
        values, direction, column = table.values, table.direction, table.name
    elif isinstance(raw, list | tuple):
        values, direction, column = tuple(raw), None, None
        if not values:
            raise field_error(where, raw, "give at least one value")
    else:
        raise field_error(where, raw, "must be a list of values or a table with values")
    if direction is not None and path.startswith("run."):
        raise field_error(f"{where}.direction", direction, "run options are scalars")
    if column is None:
        column = path if direction is None else f"{path}.scale"
    axis = GridAxis(path, column, values, direction)
    for k, v in enumerate(values):
        if direction is not None and not (isinstance(v, int | float) and
                                          not isinstance(v, bool) and math.isfinite(v)):
            raise field_error(f"{where}.values.{k}", v, "with a direction, values are numbers")
        if path.startswith("run."):
            try:
                RunTable(**{path[4:]: v})
            except ParameterError as exc:
                raise field_error(f"{where}.values.{k}", v, str(exc)) from None
            continue
        try:
            base.updated({path: axis.applied(v)})
        except ParameterError as exc:
            raise field_error(f"{where}.values.{k}", v, str(exc)) from None
        except (IndexError, TypeError, ValueError, KeyError) as exc:
            raise field_error(f"{where}.values.{k}", v, f"cannot be applied ({exc})") from None
    return axis


def random_axis(path: str, raw: Any) -> RandomAxis:
    where = f'campaign.random.parameters."{path}"'
    _check_path(path, where)
    if not isinstance(raw, Mapping):
        raise field_error(where, raw, "must be a table with dist = "
                          f"{' | '.join(DISTRIBUTIONS)} and its parameters")  # fmt: skip
    kind = raw.get("dist")
    if kind not in DISTRIBUTIONS:
        raise field_error(f"{where}.dist", kind, f"must be one of {', '.join(DISTRIBUTIONS)}")
    dist = validate_table(DISTRIBUTIONS[kind], raw, where)
    if dist.direction is not None and path.startswith("run."):
        raise field_error(f"{where}.direction", dist.direction, "run options are scalars")
    column = dist.name or (path if dist.direction is None else f"{path}.scale")
    if dist.direction is not None and kind == "choice":
        for k, v in enumerate(dist.values):
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise field_error(f"{where}.values.{k}", v,
                                  "with a direction, values are numbers")
    return RandomAxis(path, column, dist, dist.direction)
