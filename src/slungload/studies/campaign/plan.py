"""Planning a campaign's runs: the variation points, the noise seeds, the run ids.

The plan is points x controllers x seeds, in that order. A point is one combination of
the grid axes' values (grid-major) crossed with one random draw. A run's id is a hash of
what it runs (the base scenario's physics, the varied values, the run options, the
controller's name and the seed; 50 and 50.0 are the same value), so a run found stored
under its id is not run again.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from slungload.studies.campaign.axes import GridAxis, RandomAxis
from slungload.studies.campaign.controllers import Controller

__all__ = ["NEUTRAL_RUN_OPTIONS", "RunTask", "plan_runs", "replicate_seeds", "run_identity",
           "variation_points"]

NEUTRAL_RUN_OPTIONS = ("stop_at_final",)
"""Run options that change how a run is executed, not what it computes: left out of the
run id (a campaign run with and without them resumes the same runs)."""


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


def replicate_seeds(seed: int, n: int) -> tuple[int, ...]:
    """n noise seeds from the campaign seed (the first k are the same for any n >= k)."""
    words = np.random.SeedSequence([seed, 0]).generate_state(n, np.uint32)
    return tuple(int(w) for w in words)


def variation_points(grid: Sequence[GridAxis], random: Sequence[RandomAxis], draws: int,
                     seed: int) -> list[tuple[dict[str, Any], dict[str, Any]]]:  # fmt: skip
    """Each point's (values by path, values by column), grid-major then draw: every
    combination of the grid's values, each with ``draws`` draws of the random axes (one
    point per combination without random axes), drawn from the campaign ``seed``."""
    draws = draws if random else 1
    samples = [axis.sample(seed, draws) for axis in random]
    out = []
    for combo in itertools.product(*(a.values for a in grid)):
        for d in range(draws):
            by_path, by_column = {}, {}
            for axis, v in zip(grid, combo, strict=True):
                by_path[axis.path], by_column[axis.column] = axis.applied(v), v
            for axis, s in zip(random, samples, strict=True):
                by_path[axis.path], by_column[axis.column] = axis.applied(s[d]), s[d]
            out.append((by_path, by_column))
    return out


def run_identity(base_hash: str, changes: Mapping[str, Any], run_options: Mapping[str, Any],
                 controller: str, seed: int) -> str:  # fmt: skip
    """A run's id: 20 hex digits of the sha256 of what it runs (``base_hash``: the base
    scenario's :meth:`~slungload.studies.campaign.spec.CampaignSpec.identity_hash`;
    :data:`NEUTRAL_RUN_OPTIONS` are left out)."""
    run_options = {k: v for k, v in run_options.items() if k not in NEUTRAL_RUN_OPTIONS}
    ident = {"scenario": base_hash, "changes": _canonical(changes),
             "run": _canonical(run_options), "controller": controller,
             "seed": int(seed)}  # fmt: skip
    text = json.dumps(ident, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]


def plan_runs(base_hash: str, points: Sequence[tuple[dict[str, Any], dict[str, Any]]],
              run_options: Mapping[str, Any], controllers: Sequence[Controller],
              seeds: Sequence[int]) -> list[RunTask]:  # fmt: skip
    """Every run: ``points`` (:func:`variation_points`) x ``controllers`` x ``seeds``, in
    that order. A path ``run.<name>`` of a point is a run option, not a scenario change;
    ``run_options`` (``[campaign.run]``, None: not set) apply to every run."""
    tasks = []
    for p, (by_path, by_column) in enumerate(points):
        changes = {k: v for k, v in by_path.items() if not k.startswith("run.")}
        run_opts = {k: v for k, v in run_options.items() if v is not None}
        run_opts.update({k[4:]: v for k, v in by_path.items() if k.startswith("run.")})
        params = {k: _column_value(v) for k, v in by_column.items()}
        for c in controllers:
            for r, seed in enumerate(seeds):
                run_id = run_identity(base_hash, changes, run_opts, c.name, seed)
                tasks.append(RunTask(run_id, len(tasks), p, r, int(seed), c, changes,
                                     run_opts, params))  # fmt: skip
    return tasks
