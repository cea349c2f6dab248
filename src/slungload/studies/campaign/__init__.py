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
    # stop_at_final = false         # run every run to its end (default: stop each run
                                    # once its indicators are final; the same rows)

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
reuses it, with the trims and on-board linearisations; several runs go to one Dask task.
Each run stops once its indicators are final (``run_scenario(stop_at_final=True)``:
the stop criterion has fired), which gives the row of the full-length run. A run that
raises is stored with ``status = "failed"`` and its error; a run whose worker dies is
rescheduled by Dask on another worker (up to ``distributed.scheduler.allowed-failures``
times, then stored as ``"lost"`` and retried on the next invocation).

Results in ``out``: ``runs/part-*.parquet`` (the table, appended in parts, one row per
run; read it with :func:`read_runs`), ``plan.parquet`` (every planned run),
``campaign.toml`` (the campaign with its base scenario inlined, runnable as is),
``summary.json`` / ``summary.csv`` (statistics per variation point and controller, per
controller, and paired controller comparisons) and ``plots/*.png``.

The package, one concept per module (each imports only those above it):

=============== =========================================================================
columns         the runs table's columns (:data:`METRICS`)
controllers     the controller axis (:class:`Controller`, :func:`register_controller`)
schema          the ``[campaign]`` table's records and the random-draw distributions
axes            dotted paths into the scenario, :class:`GridAxis`, :class:`RandomAxis`
plan            variation points, noise seeds, run ids, :class:`RunTask`
spec            :class:`CampaignSpec`, :func:`load_campaign`, :func:`list_campaigns`
execute         :func:`execute_run` on a worker, the Dask cluster, warm-up, lost runs
store           the Parquet parts of the runs table, :func:`read_runs`, resumption
summary         :func:`summarize`: statistics and paired controller comparisons
plots           the PNG figures of a runs table
run             :func:`run_campaign` and its :class:`CampaignResult`
command         the ``slungload campaign`` command (:func:`campaign_command`)
=============== =========================================================================

The names below are imported on first use (``import slungload.studies.campaign`` stays
light, so the command line builds its parser without loading Dask or pandas).
"""

from __future__ import annotations

import importlib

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

_HOMES = {
    "CONTROLLERS": "controllers", "Controller": "controllers", "controller": "controllers",
    "controller_names": "controllers", "register_controller": "controllers",
    "METRICS": "columns", "GridAxis": "axes", "RandomAxis": "axes", "RunTask": "plan",
    "CampaignSpec": "spec", "list_campaigns": "spec", "load_campaign": "spec",
    "execute_run": "execute", "read_runs": "store", "summarize": "summary",
    "CampaignResult": "run", "run_campaign": "run",
    "add_campaign_arguments": "command", "campaign_command": "command",
}  # fmt: skip


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{home}"), name)


def __dir__() -> list[str]:
    return sorted(__all__)
