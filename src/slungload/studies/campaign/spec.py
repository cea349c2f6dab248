"""A validated campaign (:class:`CampaignSpec`) and where campaigns come from.

:func:`load_campaign` reads a campaign TOML file, a packaged example
(:func:`list_campaigns`, ``slungload/data/campaigns/*.toml``) or parsed TOML data, checks
it (:mod:`~slungload.studies.campaign.schema`, :mod:`~slungload.studies.campaign.axes`,
the plan's size against the memory, each controller against the scenario) and returns
the spec, whose :meth:`CampaignSpec.plan` lists the runs.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from slungload.params import ParameterError, read_toml
from slungload.sim.scenario import Scenario, load_scenario
from slungload.studies.campaign.axes import GridAxis, RandomAxis, grid_axis, random_axis
from slungload.studies.campaign.columns import RESERVED
from slungload.studies.campaign.controllers import Controller, controller
from slungload.studies.campaign.plan import (
    RunTask,
    plan_runs,
    replicate_seeds,
    variation_points,
)
from slungload.studies.campaign.schema import CampaignTable, field_error, validate_table

__all__ = ["CampaignSpec", "list_campaigns", "load_campaign"]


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
        return variation_points(self.grid, self.random, self.draws, self.seed)

    def plan(self) -> list[RunTask]:
        """Every run of the campaign: points x controllers x seeds, in that order."""
        return plan_runs(self.identity_hash(), self.points(), self.run_options,
                         self.controllers, self.seeds)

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
    table = validate_table(CampaignTable, data.pop("campaign"), "campaign")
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
    grid = tuple(grid_axis(p, v, base) for p, v in table.grid.items())
    rand = tuple(random_axis(p, v) for p, v in (table.random.parameters.items()
                                                 if table.random else ()))  # fmt: skip
    paths = [a.path for a in (*grid, *rand)]
    columns = [a.column for a in (*grid, *rand)]
    for k, p in enumerate(paths):
        if p in paths[:k]:
            raise field_error("campaign.random.parameters", p, "varied twice (grid and random)")
    for c in columns:
        if columns.count(c) > 1 or c in RESERVED:
            raise field_error("campaign", c, "column name taken (give the axis a name)")
    _check_plan_size(table, grid, base)
    if table.seeds is not None:
        seeds = table.seeds
    elif table.replicates is not None:
        seeds = replicate_seeds(table.seed, table.replicates)
    else:
        seeds = (base.seed,)
    controllers = tuple(controller(n) for n in table.controllers)
    spec = CampaignSpec(table.name, table.description, base, table.seed, tuple(seeds),
                        controllers, grid, rand, table.random.draws if table.random else 0,
                        table.run.model_dump(), path,
                        _plain(table.model_dump(mode="json", exclude_none=True)))  # fmt: skip
    _check_controllers(spec)
    return spec


def _check_plan_size(table: CampaignTable, grid: tuple[GridAxis, ...], base: Scenario) -> None:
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
        raise field_error(field, table.replicates if field.endswith("replicates") else
                          draws if field.endswith("draws") else n_runs, problem)
    durations = [("campaign.run.duration_s", table.run.duration_s)]
    for axis in grid:
        if axis.path == "run.duration_s":
            where = f'campaign.grid."{axis.path}".values'
            durations += [(f"{where}.{k}", v) for k, v in enumerate(axis.values)]
    for where, d in durations:
        problem = None if d is None else base.run_length_problem(d)
        if problem is not None:
            raise field_error(where, d, f"{problem}: every run would fail")


def _check_controllers(spec: CampaignSpec) -> None:
    """Each controller must be able to run the first point (e.g. PC needs a filter mass),
    with the plug-ins the scenario names registered now."""
    from slungload.sim.context import check_run_options
    from slungload.sim.registry import names

    first = spec.points()[0][0] if spec.n_points else {}
    try:
        scenario = spec.base.updated({k: v for k, v in first.items() if not k.startswith("run.")})
    except (ParameterError, IndexError, TypeError, ValueError):
        return  # a random draw the scenario rejects: that run fails, recorded
    for kind, path, name in (("estimator", "estimation.estimator", scenario.estimation.estimator),
                             ("payload_controller", "payload_control.controller",
                              scenario.payload_control.controller)):  # fmt: skip
        if name not in names(kind):
            raise field_error(path, name,
                              f"must be one of {', '.join(names(kind))}")
    for k, c in enumerate(spec.controllers):
        try:  # a controller without a law flies its plug-in's (paper or feedforward)
            check_run_options(scenario, c.payload_control, c.pc_law or "paper", None)
        except ParameterError as exc:
            raise field_error(f"campaign.controllers.{k}", c.name, str(exc)) from None
