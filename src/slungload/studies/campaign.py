"""Campaigns: many closed-loop runs of one base scenario, on Dask, into a Parquet table.

A campaign is a base scenario plus a declared set of variations: a grid (every
combination of the listed values), random draws from stated distributions, a set of
payload controllers and a set of noise seeds. Every run is identified by what it runs
(the base scenario's physics, the varied values, the controller, the seed and the run
options; :attr:`RunTask.run_id`), so running a campaign again skips the runs already
stored, and a crashed or interrupted campaign resumes where it stopped.

The TOML format (a ``[campaign]`` table; see ``docs/campaigns.md``)::

    [campaign]
    name = "mass-wind"              # letters, digits, _ . -
    description = "..."
    scenario = "case1"              # packaged case or a path (relative to this file);
                                    # left out: the rest of this file is the scenario
    seed = 2026                     # the campaign's seed: random draws, replicate seeds
    replicates = 4                  # noise seeds per point, drawn from `seed` ...
    # seeds = [0, 1, 2]             # ... or listed (not both; neither: the scenario's)
    controllers = ["off", "pd"]     # off, feedforward, scenario or a registered payload
                                    # controller: pd, mpc, damper, ... (default ["scenario"])

    [campaign.run]                  # options of every run (run_scenario's keywords)
    duration_s = 60.0
    feedforward_payload_kg = 100.0

    [campaign.grid]                 # dotted paths into the scenario -> values
    "system.payload.mass_kg" = [50.0, 100.0, 150.0]
    "system.environment.wind_ned_m_s" = { values = [0.0, 2.5, 5.0],
                                          direction = [-0.8, 0.6, 0.0],
                                          name = "wind_speed_m_s" }

    [campaign.random]               # `draws` points, crossed with the grid
    draws = 20
    [campaign.random.parameters]
    "payload_control.k_p_m_rad_s2" = { dist = "uniform", low = 5.0, high = 12.0 }

Paths are the scenario's fields (``Scenario.updated``), array entries by index
(``"initial.r1_ned_m.2"``), or ``run.duration_s`` / ``run.feedforward_payload_kg`` to
vary a run option. An axis with a ``direction`` varies a vector field as value times
direction (the table's column then holds the scalar). Distributions: ``uniform`` (low,
high), ``loguniform`` (low, high > 0), ``normal`` (mean, std; optional low, high:
truncated by redrawing), ``integers`` (low, high, both included), ``choice`` (values).
Unknown keys, bad distributions and grid values the scenario rejects are
:class:`~slungload.params.ParameterError` naming the field; a random draw the scenario
rejects is a failed run.

Runs: :func:`run_campaign` plans the runs, skips those stored under ``out``, and runs the
rest on ``dask.distributed`` (a ``LocalCluster``, one single-threaded worker process per
core, or an existing scheduler given by address). Each worker builds the compiled closed
loop once (or loads it from the shared compile cache, ``$SLUNGLOAD_CACHE_DIR``) and
reuses it. A run that raises is stored with ``status = "failed"`` and its error; a run
whose worker dies is rescheduled by Dask on another worker (up to
``distributed.scheduler.allowed-failures`` times, then stored as ``"lost"`` and retried
on the next invocation).

Results in ``out``: ``runs/part-*.parquet`` (the table, appended in parts, one row per
run; read it with :func:`read_runs`), ``plan.parquet`` (every planned run),
``campaign.toml`` (the campaign with its base scenario inlined, runnable as is),
``summary.json`` / ``summary.csv`` (statistics per variation point and controller, per
controller, and paired controller comparisons) and ``plots/*.png``.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import itertools
import json
import logging
import math
import os
import signal
import sys
import threading
import time
import tomllib
import types
import uuid
import zlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import numpy as np
from pydantic import BaseModel, Field, model_validator

from slungload.params import Finite, ParameterError, Positive, Record, Vector3, read_toml
from slungload.sim.scenario import Scenario, load_scenario

__all__ = [
    "CONTROLLERS",
    "METRICS",
    "CampaignResult",
    "CampaignSpec",
    "Controller",
    "GridAxis",
    "RandomAxis",
    "RunTask",
    "add_campaign_arguments",
    "campaign_command",
    "execute_run",
    "list_campaigns",
    "load_campaign",
    "read_runs",
    "register_controller",
    "controller",
    "controller_names",
    "run_campaign",
    "summarize",
]

RUN_OPTIONS = ("duration_s", "feedforward_payload_kg")
"""run_scenario keywords a campaign may set (``[campaign.run]``) or vary (``run.<name>``)."""

METRICS = ("t_m_s", "t_m_window_start_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ",
           "zeta_rms_error_deg", "R_measured_rad2", "peak_tension_n", "zeta_max_deg",
           "mass_estimate_kg", "mass_error_kg", "mass_error_pct")  # fmt: skip
"""The numeric result columns summarised and plotted."""

_INDICATOR_COLUMNS = ("t_m_s", "t_m_window_start_s", "t_m_window_end_s", "I_zeta_deg_s",
                      "zeta_av_deg", "E_prop_kJ", "zeta_rms_error_deg", "R_measured_rad2",
                      "peak_tension_n")  # fmt: skip
_ID_COLUMNS = ("run_id", "index", "point", "replicate", "controller", "seed", "status", "error")
_RESULT_COLUMNS = (*_INDICATOR_COLUMNS, "completed", "zeta_max_deg", "mass_estimate_kg",
                   "mass_error_kg", "mass_error_pct", "payload_mass_kg",
                   "feedforward_payload_kg", "wind_speed_m_s", "wall_s")  # fmt: skip
_RESERVED = frozenset(_ID_COLUMNS + _RESULT_COLUMNS)
_NAME_PATTERN = r"^[A-Za-z0-9_.\-]+$"
_FLUSH_ROWS = 64


# =============================================================================== controllers
@dataclass(frozen=True)
class Controller:
    """One value of the controller axis: how a run's payload control is set up.

    ``payload_control`` (None: as the scenario says), ``pc_law`` and ``payload_controller``
    (a name in :mod:`slungload.sim.registry`; None: the scenario's) go to
    :func:`~slungload.sim.runner.run_scenario`; ``options``, if given, is called with the
    run's scenario and returns further keywords for it (e.g. ``{"payload_controller":
    MyPlugin(scenario)}`` for an unregistered plug-in object). A controller is sent to the
    workers with each run, so ``options`` must be picklable (a module-level function, or
    anything cloudpickle can ship).
    """

    name: str
    payload_control: bool | None
    pc_law: str = "paper"
    description: str = ""
    options: Callable[[Scenario], Mapping[str, Any]] | None = None
    payload_controller: str | None = None

    def run_kwargs(self, scenario: Scenario) -> dict[str, Any]:
        """Keywords for run_scenario (payload_control, pc_law, the payload controller and
        the options')."""
        kwargs: dict[str, Any] = {"payload_control": self.payload_control,
                                  "pc_law": self.pc_law}  # fmt: skip
        if self.payload_controller is not None:
            kwargs["payload_controller"] = self.payload_controller
        if self.options is not None:
            kwargs.update(self.options(scenario))
        return kwargs


CONTROLLERS: dict[str, Controller] = {}
"""The campaign's own controller names (:func:`register_controller`): ``off``,
``feedforward`` (PD through the set-point generator), ``scenario``. Every payload
controller of :mod:`slungload.sim.registry` (``pd``, ``mpc``, ``damper``, ...) is a
controller too, by its name (:func:`controller`)."""


def register_controller(controller: Controller, *, replace: bool = False) -> Controller:
    """Add ``controller`` to :data:`CONTROLLERS` so campaigns can name it.

    A name is letters, digits, ``_`` and ``-``; registering a taken name needs
    ``replace=True``. Register at import time of the module that defines the controller
    and import that module before loading the campaign.
    """
    import re

    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_\-]*", controller.name or ""):
        raise ParameterError(f"Controller.name = {controller.name!r}: must be letters, "
                             "digits, _ and -, starting with a letter")  # fmt: skip
    if controller.name in controller_names() and not replace:
        raise ParameterError(f"Controller.name = {controller.name!r}: already registered "
                             "(pass replace=True)")  # fmt: skip
    CONTROLLERS[controller.name] = controller
    return controller


def controller_names() -> tuple[str, ...]:
    """Every name the controller axis takes: :data:`CONTROLLERS` and the registry's
    payload controllers."""
    from slungload.sim.registry import names

    return (*CONTROLLERS, *(n for n in names("payload_controller") if n not in CONTROLLERS))


def controller(name: str) -> Controller:
    """The controller ``name`` (:func:`controller_names`)."""
    from slungload.sim.registry import lookup, names

    if name in CONTROLLERS:
        return CONTROLLERS[name]
    if name in names("payload_controller"):
        return Controller(name, True, "paper", description=lookup("payload_controller",
                          name).description, payload_controller=name)  # fmt: skip
    raise ParameterError(f"controller = {name!r}: must be one of {', '.join(controller_names())}")


register_controller(Controller("off", False, description="payload control off"))
register_controller(Controller("feedforward", True, "feedforward",
                               description="Eq. 47 fed through the set-point generator "
                               "(pc_law 'feedforward')", payload_controller="pd"))  # fmt: skip
register_controller(Controller("scenario", None, description="payload control as the "
                               "scenario's payload_control says"))  # fmt: skip


# ============================================================================ distributions
def _issue_error(path: str, value: Any, text: str) -> ParameterError:
    if isinstance(value, tuple):
        value = list(value)
    return ParameterError(f"{path} = {value!r}: {text}", [(path, f" = {value!r}: {text}")])


class _AxisOptions(Record):
    name: Annotated[str, Field(min_length=1, max_length=100)] | None = None
    direction: Vector3 | None = None

    @model_validator(mode="after")
    def _direction(self) -> _AxisOptions:
        if self.direction is not None and not any(self.direction):
            raise _issue_error("direction", self.direction, "must not be zero (it scales "
                               "the values into a vector)")  # fmt: skip
        return self


class Uniform(_AxisOptions):
    """Uniform on [low, high)."""

    dist: Literal["uniform"]
    low: Finite
    high: Finite

    @model_validator(mode="after")
    def _order(self) -> Uniform:
        if not self.high > self.low:
            raise _issue_error("high", self.high, f"must be above low = {self.low!r}")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return rng.uniform(self.low, self.high, n).tolist()


class LogUniform(_AxisOptions):
    """log-uniform on [low, high), 0 < low < high."""

    dist: Literal["loguniform"]
    low: Positive
    high: Positive

    @model_validator(mode="after")
    def _order(self) -> LogUniform:
        if not self.high > self.low:
            raise _issue_error("high", self.high, f"must be above low = {self.low!r}")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return np.exp(rng.uniform(math.log(self.low), math.log(self.high), n)).tolist()


class Normal(_AxisOptions):
    """Normal(mean, std), optionally truncated to [low, high] by redrawing."""

    dist: Literal["normal"]
    mean: Finite
    std: Positive
    low: Finite | None = None
    high: Finite | None = None

    @model_validator(mode="after")
    def _bounds(self) -> Normal:
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        if not hi > lo:
            raise _issue_error("high", self.high, f"must be above low = {self.low!r}")
        # the truncation must keep a reasonable mass (redrawing must terminate)
        from math import erf, sqrt

        def cdf(x):
            return 0.5 * (1 + erf((x - self.mean) / (self.std * sqrt(2))))

        if cdf(hi) - cdf(lo) < 1e-3:
            raise _issue_error("low", self.low, f"[low, high] holds less than 0.1 % of "
                               f"Normal({self.mean!r}, {self.std!r})")  # fmt: skip
        return self

    def sample(self, rng: np.random.Generator, n: int) -> list:
        x = rng.normal(self.mean, self.std, n)
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        bad = (x < lo) | (x > hi)
        while bad.any():
            x[bad] = rng.normal(self.mean, self.std, int(bad.sum()))
            bad = (x < lo) | (x > hi)
        return x.tolist()


class Integers(_AxisOptions):
    """Uniform integers low..high, both included."""

    dist: Literal["integers"]
    low: int
    high: int

    @model_validator(mode="after")
    def _order(self) -> Integers:
        if not self.high >= self.low:
            raise _issue_error("high", self.high, f"must be >= low = {self.low!r}")
        return self

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return [int(v) for v in rng.integers(self.low, self.high + 1, n)]


class Choice(_AxisOptions):
    """One of ``values``, equally likely."""

    dist: Literal["choice"]
    values: Annotated[tuple[Any, ...], Field(min_length=1)]

    def sample(self, rng: np.random.Generator, n: int) -> list:
        return [self.values[int(i)] for i in rng.integers(0, len(self.values), n)]


DISTRIBUTIONS: dict[str, type[Record]] = {"uniform": Uniform, "loguniform": LogUniform,
                                          "normal": Normal, "integers": Integers,
                                          "choice": Choice}  # fmt: skip
"""The random-draw distributions by their ``dist`` name."""


class _GridTable(_AxisOptions):
    values: Annotated[tuple[Any, ...], Field(min_length=1)]


class _RunTable(Record):
    duration_s: Positive | None = None
    feedforward_payload_kg: Positive | None = None


class _RandomTable(Record):
    draws: Annotated[int, Field(ge=1)]
    parameters: Annotated[dict[str, Any], Field(min_length=1)]


class _CampaignTable(Record):
    name: Annotated[str, Field(min_length=1, max_length=100, pattern=_NAME_PATTERN)]
    description: str = ""
    scenario: Annotated[str, Field(min_length=1)] | None = None
    seed: Annotated[int, Field(ge=0)] = 0
    replicates: Annotated[int, Field(ge=1)] | None = None
    seeds: Annotated[tuple[Annotated[int, Field(ge=0)], ...], Field(min_length=1)] | None = None
    controllers: Annotated[tuple[str, ...], Field(min_length=1)] = ("scenario",)
    grid: dict[str, Any] = {}
    random: _RandomTable | None = None
    run: _RunTable = _RunTable()

    @model_validator(mode="after")
    def _check(self) -> _CampaignTable:
        if self.replicates is not None and self.seeds is not None:
            raise _issue_error("seeds", self.seeds, "give replicates or seeds, not both")
        if self.seeds is not None and len(set(self.seeds)) != len(self.seeds):
            raise _issue_error("seeds", self.seeds, "seeds must be distinct")
        for k, name in enumerate(self.controllers):
            if name not in controller_names():
                raise _issue_error(f"controllers.{k}", name, "unknown controller (registered: "
                                   f"{', '.join(controller_names())})")  # fmt: skip
            if name in self.controllers[:k]:
                raise _issue_error(f"controllers.{k}", name, "listed twice")
        return self


def _prefixed(exc: ParameterError, prefix: str) -> ParameterError:
    """``exc`` with its field paths put under ``prefix``."""
    issues = [(f"{prefix}.{p}" if p else prefix, t) for p, t in exc.issues]
    return ParameterError("; ".join(f"{p}{t}" for p, t in issues), issues)


def _validate(cls: type[Record], data: Any, prefix: str) -> Record:
    if not isinstance(data, Mapping):
        raise _issue_error(prefix, data, "must be a table")
    try:
        return cls(**data)
    except ParameterError as exc:
        raise _prefixed(exc, prefix) from None


# ==================================================================================== paths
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
        raise _issue_error(where, path, "not a dotted path (e.g. 'system.payload.mass_kg')")
    if parts[0] == "run":
        if len(parts) != 2 or parts[1] not in RUN_OPTIONS:
            raise _issue_error(where, path, f"run options are {', '.join(RUN_OPTIONS)}")
        return
    if path in ("name", "seed"):
        raise _issue_error(where, path, "set by the campaign (its name, and replicates / "
                           "seeds), not a variation")  # fmt: skip
    if parts[0] == "system" and len(parts) > 1 and parts[1] in ("formation", "sampling"):
        raise _issue_error(where, path, f"system.{parts[1]} is derived (from formation / "
                           "sensors): vary those instead")  # fmt: skip
    node: Any = Scenario
    trail = "Scenario"
    for part in parts:
        node = _unwrap(node)
        if isinstance(node, type) and issubclass(node, BaseModel):
            if part not in node.model_fields:
                raise _issue_error(where, path, f"unknown field {part!r} of {trail} (fields: "
                                   f"{', '.join(node.model_fields)})")  # fmt: skip
            node = node.model_fields[part].annotation
        elif get_origin(node) in (tuple, list):
            args = get_args(node)
            if not part.isdigit():
                raise _issue_error(where, path, f"{trail} is an array: index it with a number")
            i = int(part)
            if get_origin(node) is list or (len(args) == 2 and args[1] is Ellipsis):
                node = args[0]
            elif i < len(args):
                node = args[i]
            else:
                raise _issue_error(where, path, f"{trail} has {len(args)} entries")
        else:
            raise _issue_error(where, path, f"{trail} is a value, it has no field {part!r}")
        trail = f"{trail}.{part}"


# ===================================================================================== spec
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


@dataclass(frozen=True)
class RunTask:
    """One planned run. ``changes``: the scenario's dotted paths and values;
    ``run_options``: run_scenario keywords; ``params``: the table's parameter columns."""

    run_id: str
    index: int
    point: int
    replicate: int
    seed: int
    controller: Controller
    changes: Mapping[str, Any]
    run_options: Mapping[str, Any]
    params: Mapping[str, Any]


def _canonical(value: Any) -> Any:
    """JSON-ready value in which 50 and 50.0 are the same number."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | float | np.integer | np.floating):
        return float(value)
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_canonical(v) for v in value]
    return value


def _column_value(value: Any) -> Any:
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | float | np.integer | np.floating):
        return float(value)
    return json.dumps(_canonical(value))


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign (:func:`load_campaign`)."""

    name: str
    description: str
    base: Scenario
    seed: int
    seeds: tuple[int, ...]
    controllers: tuple[Controller, ...]
    grid: tuple[GridAxis, ...]
    random: tuple[RandomAxis, ...]
    draws: int
    run_options: Mapping[str, Any]
    source: Path | None = None
    _table: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @property
    def param_columns(self) -> tuple[str, ...]:
        """The table's parameter columns, in the order declared."""
        return tuple(a.column for a in (*self.grid, *self.random))

    @property
    def n_points(self) -> int:
        return math.prod(len(a.values) for a in self.grid) * (self.draws if self.random else 1)

    @property
    def n_runs(self) -> int:
        return self.n_points * len(self.controllers) * len(self.seeds)

    def identity_hash(self) -> str:
        """sha256 of the base scenario without its name, description and seed (which do
        not change what a run computes)."""
        return self.base.updated({"name": "base", "description": None,
                                  "seed": None}).scenario_hash()  # fmt: skip

    def points(self) -> list[tuple[dict[str, Any], dict[str, Any]]]:
        """Each point's (values by path, values by column), grid-major then draw."""
        draws = self.draws if self.random else 1
        samples = [axis.sample(self.seed, draws) for axis in self.random]
        out = []
        for combo in itertools.product(*(a.values for a in self.grid)):
            for d in range(draws):
                by_path, by_column = {}, {}
                for axis, v in zip(self.grid, combo, strict=True):
                    by_path[axis.path], by_column[axis.column] = axis.applied(v), v
                for axis, s in zip(self.random, samples, strict=True):
                    by_path[axis.path], by_column[axis.column] = axis.applied(s[d]), s[d]
                out.append((by_path, by_column))
        return out

    def plan(self) -> list[RunTask]:
        """Every run of the campaign: points x controllers x seeds, in that order."""
        base_hash = self.identity_hash()
        tasks = []
        for p, (by_path, by_column) in enumerate(self.points()):
            changes = {k: v for k, v in by_path.items() if not k.startswith("run.")}
            run_opts = {k: v for k, v in self.run_options.items() if v is not None}
            run_opts.update({k[4:]: v for k, v in by_path.items() if k.startswith("run.")})
            params = {k: _column_value(v) for k, v in by_column.items()}
            for c in self.controllers:
                for r, seed in enumerate(self.seeds):
                    ident = {"scenario": base_hash, "changes": _canonical(changes),
                             "run": _canonical(run_opts), "controller": c.name,
                             "seed": int(seed)}  # fmt: skip
                    text = json.dumps(ident, sort_keys=True, separators=(",", ":"))
                    run_id = hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]
                    tasks.append(RunTask(run_id, len(tasks), p, r, int(seed), c, changes,
                                         run_opts, params))  # fmt: skip
        return tasks

    def to_toml(self) -> str:
        """The campaign as TOML, with its base scenario inlined (runnable as is; the run
        ids are the same as the original's)."""
        import tomli_w

        table = {k: v for k, v in self._table.items() if k != "scenario" and v is not None}
        data = self.base.to_dict() | {"campaign": _plain(table)}
        return tomli_w.dumps(data)


def _plain(value: Any) -> Any:
    """Nested dicts and lists without None (for TOML)."""
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="json", exclude_none=True)
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _grid_axis(path: str, raw: Any, base: Scenario) -> GridAxis:
    where = f'campaign.grid."{path}"'
    _check_path(path, where)
    if isinstance(raw, Mapping):
        table = _validate(_GridTable, raw, where)
        values, direction, column = table.values, table.direction, table.name
    elif isinstance(raw, list | tuple):
        values, direction, column = tuple(raw), None, None
        if not values:
            raise _issue_error(where, raw, "give at least one value")
    else:
        raise _issue_error(where, raw, "must be a list of values or a table with values")
    if direction is not None and path.startswith("run."):
        raise _issue_error(f"{where}.direction", direction, "run options are scalars")
    if column is None:
        column = path if direction is None else f"{path}.scale"
    axis = GridAxis(path, column, values, direction)
    for k, v in enumerate(values):
        if direction is not None and not (isinstance(v, int | float) and
                                          not isinstance(v, bool) and math.isfinite(v)):
            raise _issue_error(f"{where}.values.{k}", v, "with a direction, values are numbers")
        if path.startswith("run."):
            try:
                _RunTable(**{path[4:]: v})
            except ParameterError as exc:
                raise _issue_error(f"{where}.values.{k}", v, str(exc)) from None
            continue
        try:
            base.updated({path: axis.applied(v)})
        except ParameterError as exc:
            raise _issue_error(f"{where}.values.{k}", v, str(exc)) from None
        except (IndexError, TypeError, ValueError, KeyError) as exc:
            raise _issue_error(f"{where}.values.{k}", v, f"cannot be applied ({exc})") from None
    return axis


def _random_axis(path: str, raw: Any) -> RandomAxis:
    where = f'campaign.random.parameters."{path}"'
    _check_path(path, where)
    if not isinstance(raw, Mapping):
        raise _issue_error(where, raw, "must be a table with dist = "
                           f"{' | '.join(DISTRIBUTIONS)} and its parameters")  # fmt: skip
    kind = raw.get("dist")
    if kind not in DISTRIBUTIONS:
        raise _issue_error(f"{where}.dist", kind, f"must be one of {', '.join(DISTRIBUTIONS)}")
    dist = _validate(DISTRIBUTIONS[kind], raw, where)
    if dist.direction is not None and path.startswith("run."):
        raise _issue_error(f"{where}.direction", dist.direction, "run options are scalars")
    column = dist.name or (path if dist.direction is None else f"{path}.scale")
    if dist.direction is not None and kind == "choice":
        for k, v in enumerate(dist.values):
            if not isinstance(v, int | float) or isinstance(v, bool):
                raise _issue_error(f"{where}.values.{k}", v,
                                   "with a direction, values are numbers")
    return RandomAxis(path, column, dist, dist.direction)


def _replicate_seeds(seed: int, n: int) -> tuple[int, ...]:
    """n noise seeds from the campaign seed (the first k are the same for any n >= k)."""
    words = np.random.SeedSequence([seed, 0]).generate_state(n, np.uint32)
    return tuple(int(w) for w in words)


def _campaign_dir():
    return resources.files("slungload").joinpath("data").joinpath("campaigns")


def list_campaigns() -> list[str]:
    """Names of the packaged example campaigns."""
    try:
        entries = list(_campaign_dir().iterdir())
    except (FileNotFoundError, NotADirectoryError):
        return []
    return sorted(f.name.removesuffix(".toml") for f in entries if f.name.endswith(".toml"))


def load_campaign(source: str | Path | Mapping[str, Any],
                  *, base_dir: str | Path | None = None) -> CampaignSpec:  # fmt: skip
    """A campaign from a TOML file (path), a packaged example (name, see
    :func:`list_campaigns`) or the parsed TOML data (a dict with a ``campaign`` table).

    Relative scenario paths are taken from the file's directory (or ``base_dir``).
    """
    path = None
    if isinstance(source, Mapping):
        data = dict(source)
    else:
        if isinstance(source, str) and source in list_campaigns() and not Path(source).exists():
            text = _campaign_dir().joinpath(f"{source}.toml").read_text(encoding="utf-8")
        else:
            path = Path(source)
            if not path.is_file():
                raise ParameterError(f"campaign {str(source)!r}: neither a file nor a packaged "
                                     f"campaign ({', '.join(list_campaigns()) or 'none'})")
            data = read_toml(path)
            base_dir = base_dir or path.parent
            text = None
        if text is not None:
            try:
                data = tomllib.loads(text)
            except tomllib.TOMLDecodeError as exc:  # pragma: no cover - packaged data
                raise ParameterError(f"{source}: not valid TOML ({exc})") from None
    if "campaign" not in data:
        raise ParameterError("campaign: missing: a campaign file needs a [campaign] table")
    table = _validate(_CampaignTable, data.pop("campaign"), "campaign")
    if table.scenario is not None:
        if data:
            raise ParameterError(f"{', '.join(data)}: unknown field (with campaign.scenario "
                                 "set, the file holds only the [campaign] table)")
        ref = table.scenario
        candidate = Path(ref) if base_dir is None else Path(base_dir) / ref
        base = load_scenario(candidate if candidate.is_file() else ref)
    else:
        if not data:
            raise ParameterError("campaign.scenario: missing: name a scenario, or put the "
                                 "scenario's tables in this file beside [campaign]")
        base = Scenario(**data)
    grid = tuple(_grid_axis(p, v, base) for p, v in table.grid.items())
    rand = tuple(_random_axis(p, v) for p, v in (table.random.parameters.items()
                                                 if table.random else ()))  # fmt: skip
    paths = [a.path for a in (*grid, *rand)]
    columns = [a.column for a in (*grid, *rand)]
    for k, p in enumerate(paths):
        if p in paths[:k]:
            raise _issue_error("campaign.random.parameters", p, "varied twice (grid and random)")
    for c in columns:
        if columns.count(c) > 1 or c in _RESERVED:
            raise _issue_error("campaign", c, "column name taken (give the axis a name)")
    _check_plan_size(table, grid, base)
    if table.seeds is not None:
        seeds = table.seeds
    elif table.replicates is not None:
        seeds = _replicate_seeds(table.seed, table.replicates)
    else:
        seeds = (base.seed,)
    controllers = tuple(controller(n) for n in table.controllers)
    spec = CampaignSpec(table.name, table.description, base, table.seed, tuple(seeds),
                        controllers, grid, rand, table.random.draws if table.random else 0,
                        table.run.model_dump(), path,
                        _plain(table.model_dump(mode="json", exclude_none=True)))  # fmt: skip
    _check_controllers(spec)
    return spec


def _check_plan_size(table: _CampaignTable, grid: tuple[GridAxis, ...], base: Scenario) -> None:
    """Refuse, before allocating, a plan too large for memory, and run lengths the base
    scenario rejects (every run would fail)."""
    from slungload.limits import CAMPAIGN_BYTES_PER_RUN, memory_problem

    n_seeds = (len(table.seeds) if table.seeds is not None
               else table.replicates if table.replicates is not None else 1)  # fmt: skip
    draws = table.random.draws if table.random else 1
    n_runs = math.prod(len(a.values) for a in grid) * draws * len(table.controllers) * n_seeds
    problem = memory_problem(n_runs * CAMPAIGN_BYTES_PER_RUN, f"a plan of {n_runs:.3g} runs")
    if problem is not None:
        field = ("campaign.replicates" if table.replicates is not None and table.replicates > 1
                 else "campaign.random.draws" if draws > 1 else "campaign.grid")  # fmt: skip
        raise _issue_error(field, table.replicates if field.endswith("replicates") else
                           draws if field.endswith("draws") else n_runs, problem)
    durations = [("campaign.run.duration_s", table.run.duration_s)]
    for axis in grid:
        if axis.path == "run.duration_s":
            where = f'campaign.grid."{axis.path}".values'
            durations += [(f"{where}.{k}", v) for k, v in enumerate(axis.values)]
    for where, d in durations:
        problem = None if d is None else base.run_length_problem(d)
        if problem is not None:
            raise _issue_error(where, d, f"{problem}: every run would fail")


def _check_controllers(spec: CampaignSpec) -> None:
    """Each controller must be able to run the first point (e.g. PC needs a filter mass)."""
    from slungload.sim.context import check_run_options

    first = spec.points()[0][0] if spec.n_points else {}
    try:
        scenario = spec.base.updated({k: v for k, v in first.items() if not k.startswith("run.")})
    except (ParameterError, IndexError, TypeError, ValueError):
        return  # a random draw the scenario rejects: that run fails, recorded
    for k, c in enumerate(spec.controllers):
        kwargs = {"payload_control": c.payload_control, "pc_law": c.pc_law}
        try:
            check_run_options(scenario, kwargs["payload_control"], kwargs["pc_law"], None)
        except ParameterError as exc:
            raise _issue_error(f"campaign.controllers.{k}", c.name, str(exc)) from None


# ================================================================================ execution
_SYSTEMS_SEEN: set[str] = set()
_MAX_SYSTEMS = 32  # closed loops kept in a worker (~2.5 MB each) before the memo is cleared


def _warm_worker(base: Scenario) -> dict:
    """Build (compile, or load from the disk cache) the base scenario's closed loop."""
    from slungload.core.codegen import cache_dir
    from slungload.sim.runner import warm_build

    t0 = time.perf_counter()
    info = warm_build(base)
    _SYSTEMS_SEEN.add(base.system.model_dump_json())
    return {"seconds": time.perf_counter() - t0, "compiled": info.compiled,
            "from_cache": info.from_cache, "cache_dir": str(cache_dir()),
            "pid": os.getpid()}  # fmt: skip


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def execute_run(base: Scenario, task: RunTask) -> dict[str, Any]:
    """Run one planned run (on a worker); returns its table row. Never raises for the
    run's own errors: those are the row's ``status = "failed"`` and ``error``."""
    from slungload.sim.engine import clear_build_cache
    from slungload.sim.runner import run_scenario

    t0 = time.perf_counter()
    row: dict[str, Any] = {"run_id": task.run_id, "index": task.index, "point": task.point,
                           "replicate": task.replicate, "controller": task.controller.name,
                           "seed": task.seed, "status": "failed", "error": None,
                           **task.params, "completed": False}  # fmt: skip
    scenario = None
    try:
        scenario = base.updated(task.changes) if task.changes else base
        key = scenario.system.model_dump_json()
        if key not in _SYSTEMS_SEEN:
            if len(_SYSTEMS_SEEN) >= _MAX_SYSTEMS:
                clear_build_cache()
                _SYSTEMS_SEEN.clear()
            _SYSTEMS_SEEN.add(key)
        kwargs = task.controller.run_kwargs(scenario) | dict(task.run_options)
        result = run_scenario(scenario, seed=task.seed, **kwargs)
        ind = result.indicators.to_dict()
        for k in _INDICATOR_COLUMNS:
            row[k] = _float(ind[k])
        row["completed"] = bool(ind["completed"])
        zeta = np.asarray(result.series["zeta_rad"], float)
        row["zeta_max_deg"] = float(np.degrees(np.nanmax(np.abs(zeta)))) if zeta.size else math.nan
        true_mass = scenario.system.payload.mass_kg
        m = result.mass_estimate_kg
        row["mass_estimate_kg"] = _float(m)
        row["mass_error_kg"] = _float(None if m is None else m - true_mass)
        row["mass_error_pct"] = _float(None if m is None else 100 * (m - true_mass) / true_mass)
        row["feedforward_payload_kg"] = _float(result.summary.get("feedforward_payload_kg"))
        row["status"] = "ok"
    except Exception as exc:  # the run's own failure: recorded, never dropped
        row["error"] = f"{type(exc).__name__}: {exc}"
    if scenario is not None:
        row["payload_mass_kg"] = float(scenario.system.payload.mass_kg)
        row["wind_speed_m_s"] = float(np.linalg.norm(scenario.system.environment.wind_ned_m_s))
    row["wall_s"] = time.perf_counter() - t0
    return row


def _lost_row(task: RunTask, exc: BaseException) -> dict[str, Any]:
    """The row of a run whose execution was lost (its worker died too often, cancelled)."""
    return {"run_id": task.run_id, "index": task.index, "point": task.point,
            "replicate": task.replicate, "controller": task.controller.name,
            "seed": task.seed, "status": "lost", "error": f"{type(exc).__name__}: {exc}",
            **task.params, "completed": False}  # fmt: skip


def _schema(spec: CampaignSpec, tasks: list[RunTask]):
    import pyarrow as pa

    fields = [("run_id", pa.string()), ("index", pa.int64()), ("point", pa.int64()),
              ("replicate", pa.int64()), ("controller", pa.string()), ("seed", pa.int64()),
              ("status", pa.string()), ("error", pa.string())]  # fmt: skip
    for col in spec.param_columns:
        values = [t.params[col] for t in tasks[:: max(1, len(spec.controllers) * len(spec.seeds))]]
        if all(isinstance(v, bool) for v in values):
            fields.append((col, pa.bool_()))
        elif all(isinstance(v, float) for v in values):
            fields.append((col, pa.float64()))
        else:
            fields.append((col, pa.string()))
    for col in _RESULT_COLUMNS:
        fields.append((col, pa.bool_() if col == "completed" else pa.float64()))
    return pa.schema(fields)


class _RunStore:
    """The runs table: Parquet parts in ``out/runs``, each written whole and renamed in."""

    def __init__(self, directory: Path, schema=None) -> None:
        self.directory = Path(directory)
        self.schema = schema
        self._count = 0

    def parts(self) -> list[Path]:
        if not self.directory.is_dir():
            return []
        return sorted(self.directory.glob("part-*.parquet"))

    def _arrow(self):
        """Every stored row, the latest per run_id (a pyarrow Table, file order), or None."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = [t for t in (pq.read_table(p) for p in self.parts()) if t.num_rows]
        if not tables:
            return None
        table = tables[0] if len(tables) == 1 else pa.concat_tables(
            tables, promote_options="permissive")
        ids = table.column("run_id").to_pylist()
        last = {rid: i for i, rid in enumerate(ids)}
        if len(last) < len(ids):
            table = table.take(sorted(last.values()))
        return table

    def read(self):
        """Every stored row, the latest per run_id (pandas DataFrame, file order)."""
        import pandas as pd

        table = self._arrow()
        if table is None:
            return pd.DataFrame({c: pd.Series(dtype=object) for c in _ID_COLUMNS})
        return table.to_pandas()

    def append(self, rows: list[dict]) -> Path | None:
        if not rows:
            return None
        import pyarrow as pa

        return self._write(pa.Table.from_pylist(rows, schema=self.schema))

    def _write(self, table) -> Path:
        import pyarrow.parquet as pq

        self.directory.mkdir(parents=True, exist_ok=True)
        self._count += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._count:05d}.parquet"
        tmp = self.directory / f".{name}.{uuid.uuid4().hex}.tmp"
        pq.write_table(table, tmp)
        final = self.directory / name
        os.replace(tmp, final)
        return final

    def compact(self) -> None:
        """Rewrite the parts as one (the latest row per run), then drop the old parts
        (a crash in between leaves duplicates, which reading resolves)."""
        old = self.parts()
        if len(old) <= 1:
            return
        self._write(self._arrow())
        for p in old:
            p.unlink(missing_ok=True)


def read_runs(out: str | Path):
    """The runs table stored in a campaign's ``out`` directory (latest row per run),
    sorted by run_id (pandas DataFrame)."""
    df = _RunStore(Path(out) / "runs").read()
    return df.sort_values("run_id", kind="stable").reset_index(drop=True)


class _Sink:
    """Collects rows in the client: buffers, flushes to the store, counts, reports."""

    def __init__(self, store: _RunStore, total: int, *, progress, name: str,
                 on_result=None, flush_every_s: float = 2.0) -> None:  # fmt: skip
        self.store = store
        self.buffer: list[dict] = []
        self.flush_every_s = flush_every_s
        self.last_flush = time.monotonic()
        self.done = 0
        self.failed = 0
        self.on_result = on_result
        self.bar = None
        if progress is not False and total:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=name, unit="run", file=sys.stderr,
                            disable=None if progress is None else False, dynamic_ncols=True,
                            smoothing=0.1)  # fmt: skip
            self.bar.set_postfix(failed=0)

    def __call__(self, row: dict) -> None:
        self.buffer.append(row)
        self.done += 1
        if row["status"] != "ok":
            self.failed += 1
        if self.bar is not None:
            self.bar.update(1)
            if row["status"] != "ok":
                self.bar.set_postfix(failed=self.failed)
        now = time.monotonic()
        if len(self.buffer) >= _FLUSH_ROWS or now - self.last_flush >= self.flush_every_s:
            self.flush()
        if self.on_result is not None:
            self.on_result(row)

    def flush(self) -> None:
        rows, self.buffer = self.buffer, []
        self.store.append(rows)
        self.last_flush = time.monotonic()

    def close(self) -> None:
        try:
            self.flush()
        finally:
            if self.bar is not None:
                self.bar.close()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _check_address(address: str) -> None:
    """Raise ParameterError unless ``address`` looks like a Dask scheduler address."""
    import re

    if not re.fullmatch(r"(tcp|tls|ucx|ws|wss)://[A-Za-z0-9.\-\[\]:_]+:\d{1,5}/?", address):
        raise ParameterError(f"--scheduler = {address!r}: must be a scheduler address like "
                             "tcp://HOST:PORT, or 'inline'")  # fmt: skip


@contextlib.contextmanager
def _children_ignore_interrupt() -> Iterator[None]:
    """Processes started inside ignore SIGINT: Ctrl-C reaches the whole process group,
    and this process stops the workers itself (they would print tracebacks)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    from distributed import Client, LocalCluster

    from slungload.core.codegen import cache_dir

    if scheduler is not None:
        try:
            client = Client(scheduler)
        except (OSError, TimeoutError, ValueError) as exc:
            first = " ".join(str(exc).split())[:200]
            raise ParameterError(f"--scheduler = {scheduler!r}: cannot connect ({first})"
                                 ) from None  # fmt: skip
        try:
            need = workers or 1
            try:
                client.wait_for_workers(need, timeout=120)
            except TimeoutError:
                raise ParameterError(f"scheduler {scheduler!r}: fewer than {need} worker(s) "
                                     "connected within 120 s") from None
            yield client
        finally:
            client.close()
        return
    n = workers or _cores()
    env = {"SLUNGLOAD_CACHE_DIR": str(Path(cache_dir()).expanduser().resolve())}
    with _children_ignore_interrupt():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR, env=env)
    try:
        client = Client(cluster)
        try:
            client.wait_for_workers(n)
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _warm(client, base: Scenario, token: str) -> list[dict]:
    """Build the base closed loop on one worker first (it compiles if the cache is cold),
    then on the others (they load the library from the shared cache)."""
    addresses = sorted(client.scheduler_info(n_workers=-1)["workers"])
    out = []
    for batch in (addresses[:1], addresses[1:]):
        futs = [client.submit(_warm_worker, base, workers=[a], allow_other_workers=False,
                              pure=False, key=f"slungload-warm-{token}-{a}")
                for a in batch]  # fmt: skip
        for f in futs:
            try:
                out.append(f.result())
            except Exception as exc:  # the runs will record the same error
                out.append({"error": f"{type(exc).__name__}: {exc}"})
    return out


def _run_dask(client, spec: CampaignSpec, todo: list[RunTask], sink: _Sink,
              window: int) -> None:  # fmt: skip
    """Submit the runs (at most ``window`` in flight), collect the rows as they come."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    pending = iter(todo)
    futures: dict[Any, RunTask] = {}
    done = as_completed()

    def submit_next() -> None:
        task = next(pending, None)
        if task is not None:
            fut = client.submit(execute_run, spec.base, task, pure=False,
                                key=f"slungload-run-{task.run_id}-{token}")  # fmt: skip
            futures[fut] = task
            done.add(fut)

    try:
        for _ in range(window):
            submit_next()
        for fut in done:
            task = futures.pop(fut)
            try:
                row = fut.result()
            except Exception as exc:  # KilledWorker, cancelled: recorded as lost
                row = _lost_row(task, exc)
            fut.release()
            submit_next()
            sink(row)
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel(list(futures))


# =================================================================================== result
@dataclass
class CampaignResult:
    """What :func:`run_campaign` returns.

    ``runs``: runs in the campaign (all stored now); ``failed``: of them, not ``ok``;
    ``executed`` / ``skipped``: run by this call / found stored; ``table``: the runs'
    rows sorted by run_id; ``summary``: statistics (also ``summary.json``);
    ``runs_per_s``: runs executed per second of execution (first submission to last
    result, after the workers are up and warm).
    """

    spec: CampaignSpec
    out: Path
    table: Any
    summary: dict
    summary_table: Any
    runs: int
    failed: int
    executed: int
    skipped: int
    workers: int
    startup_s: float
    warmup_s: float
    execution_s: float
    plots: list[Path] = field(default_factory=list)

    @property
    def runs_per_s(self) -> float:
        return self.executed / self.execution_s if self.execution_s > 0 else 0.0

    def to_dict(self) -> dict:
        return {"runs": self.runs, "failed": self.failed,
                "runs_per_s": round(self.runs_per_s, 4), "out": str(self.out),
                "summary": self.summary}  # fmt: skip

    def to_json(self) -> str:
        """``{"runs", "failed", "runs_per_s", "out", "summary"}`` as one line of JSON."""
        return json.dumps(_json_safe(self.to_dict()), allow_nan=False)


def _json_safe(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _stats(values) -> dict | None:
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    q = np.percentile(x, [5, 50, 95])
    return {"n": int(x.size), "mean": float(x.mean()),
            "std": float(x.std(ddof=1)) if x.size > 1 else 0.0, "min": float(x.min()),
            "p05": float(q[0]), "median": float(q[1]), "p95": float(q[2]),
            "max": float(x.max())}  # fmt: skip


def _group_stats(rows) -> dict:
    ok = rows[rows["status"] == "ok"]
    out = {"runs": int(len(rows)), "ok": int(len(ok)), "failed": int(len(rows) - len(ok)),
           "completed": int(ok["completed"].astype(bool).sum()) if len(ok) else 0,
           "metrics": {}}  # fmt: skip
    for m in METRICS:
        if m in ok.columns:
            s = _stats(ok[m])
            if s is not None:
                out["metrics"][m] = s
    errors = rows.loc[rows["status"] != "ok", "error"].dropna()
    if len(errors):
        out["errors"] = {str(k): int(v) for k, v in errors.str.split(":").str[0]
                         .value_counts().items()}  # fmt: skip
    return out


_COMPARED = ("t_m_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ", "peak_tension_n",
             "zeta_max_deg", "zeta_rms_error_deg")  # fmt: skip


def summarize(table, spec: CampaignSpec) -> tuple[dict, Any]:
    """Statistics of a campaign's table: per variation point and controller (``groups``,
    also returned flat as a DataFrame), per controller (``controllers``), and, with
    several controllers, paired comparisons of each against ``off`` (or the first):
    changes in % of the indicators over runs with the same point and seed."""
    import pandas as pd

    groups, flat = [], []
    controllers = [c.name for c in spec.controllers]
    for (point, ctrl), rows in table.groupby(["point", "controller"], sort=True):
        first = rows.iloc[0]
        params = {c: _json_safe(first[c].item() if hasattr(first[c], "item") else first[c])
                  for c in spec.param_columns if c in rows.columns}  # fmt: skip
        g = {"point": int(point), "controller": str(ctrl), "params": params, **_group_stats(rows)}
        groups.append(g)
        line = {"point": int(point), "controller": str(ctrl), **params,
                **{k: g[k] for k in ("runs", "ok", "failed", "completed")}}  # fmt: skip
        for m, s in g["metrics"].items():
            for k in ("mean", "std", "median", "p05", "p95", "min", "max"):
                line[f"{m}_{k}"] = s[k]
        flat.append(line)
    order = {c: i for i, c in enumerate(controllers)}
    groups.sort(key=lambda g: (g["point"], order.get(g["controller"], len(order))))
    per_controller = {}
    for name in controllers:
        rows = table[table["controller"] == name]
        if len(rows):
            per_controller[name] = _group_stats(rows)
    comparison = {}
    present = [c for c in controllers if c in per_controller]
    if len(present) > 1:
        ref = "off" if "off" in present else present[0]
        ok = table[table["status"] == "ok"]
        base = ok[ok["controller"] == ref].set_index(["point", "replicate"])
        for name in present:
            if name == ref:
                continue
            other = ok[ok["controller"] == name].set_index(["point", "replicate"])
            pairs = base.merge(other, how="inner", left_index=True, right_index=True,
                               suffixes=("_ref", "_new"))
            entry: dict[str, Any] = {"pairs": int(len(pairs))}
            for m in _COMPARED:
                a = pairs[f"{m}_ref"].to_numpy(float)
                b = pairs[f"{m}_new"].to_numpy(float)
                keep = np.isfinite(a) & np.isfinite(b) & (a != 0)
                if keep.any():
                    change = 100 * (b[keep] - a[keep]) / a[keep]
                    entry[m] = {"pairs": int(keep.sum()), "mean_change_pct": float(change.mean()),
                                "median_change_pct": float(np.median(change)),
                                "mean_difference": float(np.mean(b[keep] - a[keep]))}
            comparison[f"{name}_vs_{ref}"] = entry
    summary = {"campaign": spec.name, "runs": int(len(table)),
               "ok": int((table["status"] == "ok").sum()) if len(table) else 0,
               "failed": int((table["status"] != "ok").sum()) if len(table) else 0,
               "parameters": list(spec.param_columns), "controllers": per_controller,
               "comparison": comparison, "groups": groups}  # fmt: skip
    return _json_safe(summary), pd.DataFrame(flat)


# ====================================================================================== API
def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_plan(path: Path, tasks: list[RunTask], schema) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = ["run_id", "index", "point", "replicate", "controller", "seed"]
    cols = names + [f.name for f in schema if f.name not in _RESERVED]
    rows = [{"run_id": t.run_id, "index": t.index, "point": t.point, "replicate": t.replicate,
             "controller": t.controller.name, "seed": t.seed, **t.params} for t in tasks]
    table = pa.Table.from_pylist(rows, schema=pa.schema([schema.field(c) for c in cols]))
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def run_campaign(file: str | Path | Mapping[str, Any] | CampaignSpec, *,
                 scheduler: str | None = None, workers: int | None = None,
                 out: str | Path | None = None, progress: bool | None = True,
                 plots: bool = True, retry_failed: bool = False,
                 on_result: Callable[[dict], None] | None = None,
                 flush_every_s: float = 2.0) -> CampaignResult:  # fmt: skip
    """Run a campaign; returns a :class:`CampaignResult` (``to_json()`` for the CLI).

    ``file``: a campaign TOML file, a packaged example's name, parsed TOML data or a
    :class:`CampaignSpec`. ``scheduler``: None for a ``LocalCluster`` of ``workers``
    single-threaded worker processes (default one per core) sharing the compile cache;
    an address (``tcp://host:8786``) to use an existing Dask scheduler (``workers``:
    wait until that many are connected; the workers' own ``$SLUNGLOAD_CACHE_DIR``
    applies); ``"inline"`` to run in this process, one after the other (debugging).
    ``out``: the results directory (default ``campaigns/<name>``); runs stored there are
    skipped (failed ones too unless ``retry_failed``; lost ones are always retried).
    ``progress``: True a progress bar on stderr, None only if stderr is a terminal,
    False none. ``on_result``: called in this process with each run's row as it
    arrives. Rows are written every ``flush_every_s`` seconds (and at the end, or when
    interrupted), so a crash loses at most that much work.
    """
    spec = file if isinstance(file, CampaignSpec) else load_campaign(file)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ParameterError(f"workers = {workers!r}: must be a whole number >= 1")
    if scheduler == "inline" and workers not in (None, 1):
        raise ParameterError(f"workers = {workers!r}: the inline scheduler runs one at a time")
    if scheduler is None and workers is not None and workers > _cores():
        raise ParameterError(f"--workers = {workers}: must be in [1, {_cores()}] (this "
                             "machine's cores) without --scheduler")  # fmt: skip
    if scheduler not in (None, "inline"):
        _check_address(scheduler)
    from slungload.output_dir import MARKER, is_marked, open_dir, remove_created

    out = _campaign_out(out if out is not None else Path("campaigns") / spec.name, spec)
    fresh = not is_marked(out)
    created = open_dir(out, "campaign", campaign=spec.name)
    try:
        return _run_planned(spec, out, scheduler, workers, progress, plots, retry_failed,
                            on_result, flush_every_s)  # fmt: skip
    except BaseException:
        if fresh and not _RunStore(out / "runs").parts():  # nothing stored: leave no trace
            remove_created(created)
            for name in (MARKER, "campaign.toml", "plan.parquet", "runs"):
                with contextlib.suppress(OSError):
                    (out / name).rmdir() if name == "runs" else (out / name).unlink()
        raise


def _campaign_out(out: str | Path, spec: CampaignSpec) -> Path:
    """The checked results directory: new, empty, or this campaign's own (resumed)."""
    from slungload.output_dir import OutputPathError, check_dir, read_marker

    found = read_marker(out)
    if found is not None and found.get("kind") != "campaign":
        raise OutputPathError(f"--out = {str(out)!r}: holds slungload {found.get('kind')} "
                              "results, not a campaign's; name another directory")
    if found is not None and found.get("campaign", spec.name) != spec.name:
        raise OutputPathError(f"--out = {str(out)!r}: holds campaign "
                              f"{found.get('campaign')!r}, not {spec.name!r}; name another "
                              "directory")  # fmt: skip
    return check_dir(out, "campaign", resume=True)


def _run_planned(spec, out, scheduler, workers, progress, plots, retry_failed, on_result,
                 flush_every_s) -> CampaignResult:  # fmt: skip
    tasks = spec.plan()
    schema = _schema(spec, tasks)
    _write_text(out / "campaign.toml", spec.to_toml())
    _write_plan(out / "plan.parquet", tasks, schema)
    store = _RunStore(out / "runs", schema)
    stored = store.read()
    keep = {"ok"} | (set() if retry_failed else {"failed"})
    done = set(stored.loc[stored["status"].isin(keep), "run_id"]) if len(stored) else set()
    todo = [t for t in tasks if t.run_id not in done]
    skipped = len(tasks) - len(todo)
    startup = warmup = execution = 0.0
    n_workers = 0
    if todo:
        sink = _Sink(store, len(todo), progress=progress, name=spec.name, on_result=on_result,
                     flush_every_s=flush_every_s)  # fmt: skip
        try:
            if scheduler == "inline":
                n_workers = 1
                t0 = time.perf_counter()
                _warm_worker(spec.base)
                warmup = time.perf_counter() - t0
                t0 = time.perf_counter()
                for task in todo:
                    sink(execute_run(spec.base, task))
                execution = time.perf_counter() - t0
            else:
                t0 = time.perf_counter()
                with _dask_client(scheduler, workers) as client:
                    startup = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    n_workers = len(_warm(client, spec.base, uuid.uuid4().hex[:8]))
                    warmup = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    _run_dask(client, spec, todo, sink, window=max(32, 4 * n_workers))
                    execution = time.perf_counter() - t0
        finally:
            sink.close()
        store.compact()
    table = read_runs(out)
    planned = {t.run_id for t in tasks}
    table = table[table["run_id"].isin(planned)].reset_index(drop=True)
    summary, summary_table = summarize(table, spec)
    summary["execution"] = {"executed": len(todo), "skipped": skipped, "workers": n_workers,
                            "startup_s": startup, "warmup_s": warmup, "execution_s": execution,
                            "runs_per_s": len(todo) / execution if execution > 0 else 0.0}
    _write_text(out / "summary.json", json.dumps(_json_safe(summary), indent=2,
                                                 allow_nan=False))
    tmp = out / f".summary.csv.{uuid.uuid4().hex}.tmp"
    summary_table.to_csv(tmp, index=False)
    os.replace(tmp, out / "summary.csv")
    figures: list[Path] = []
    if plots and len(table):
        from slungload.studies.campaign_plots import campaign_figures

        figures = campaign_figures(table, spec, out / "plots")
    failed = int((table["status"] != "ok").sum()) if len(table) else 0
    return CampaignResult(spec, out, table, _json_safe(summary), summary_table, len(table),
                          failed, len(todo), skipped, n_workers, startup, warmup, execution,
                          figures)  # fmt: skip


# ====================================================================================== CLI
def add_campaign_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``FILE [--scheduler ADDRESS] [--workers N] [--out DIR] [--json]``."""
    from slungload.cli import add_campaign_arguments as add

    return add(parser)


def campaign_command(args: argparse.Namespace) -> int:
    """The ``slungload campaign`` command: run, then print the result (or its JSON)."""
    spec = load_campaign(args.file)
    out = Path(args.out) if args.out is not None else Path("campaigns") / spec.name
    try:
        result = run_campaign(spec, scheduler=args.scheduler, workers=args.workers, out=out,
                              progress=None)  # fmt: skip
    except KeyboardInterrupt:
        stored = len(read_runs(out)) if (out / "runs").is_dir() else 0
        raise KeyboardInterrupt(f"{stored} of {spec.n_runs} runs stored in {out}; run the "
                                "same command again to resume") from None
    if args.json:
        print(result.to_json())
        return 0
    ex = result.summary["execution"]
    print(f"campaign {result.spec.name}: {result.runs} runs, {result.failed} failed; "
          f"{ex['executed']} run now ({result.runs_per_s:.2f} runs/s on {ex['workers']} "
          f"workers), {ex['skipped']} already stored")
    keys = ("t_m_s", "I_zeta_deg_s", "E_prop_kJ", "zeta_rms_error_deg", "mass_error_kg")
    print(f"{'controller':<12}{'ok':>6}{'completed':>11}" + "".join(f"{k:>20}" for k in keys))
    for name, g in result.summary["controllers"].items():
        cells = []
        for k in keys:
            s = g["metrics"].get(k)
            cells.append(f"{s['mean']:>11.4g} +-{s['std']:<7.3g}" if s else f"{'-':>20}")
        print(f"{name:<12}{g['ok']:>6}{g['completed']:>11}" + "".join(cells))
    for name, c in result.summary["comparison"].items():
        parts = [f"{k} {c[k]['mean_change_pct']:+.1f} %" for k in ("t_m_s", "I_zeta_deg_s",
                                                                   "E_prop_kJ") if k in c]
        print(f"{name} (paired, {c['pairs']} pairs): " + ", ".join(parts))
    print(f"results in {result.out}")
    return 0

