"""Running a campaign: plan, skip what is stored, execute, store, summarise, plot.

:func:`run_campaign` is the one entry point; it returns a :class:`CampaignResult`.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from slungload.jsonout import json_safe
from slungload.params import ParameterError
from slungload.studies.campaign.execute import (
    batch_size,
    check_address,
    dask_client,
    execute_run,
    local_cores,
    run_dask,
    warm_worker,
    warm_workers,
)
from slungload.studies.campaign.spec import CampaignSpec, load_campaign
from slungload.studies.campaign.store import (
    RowSink,
    RunStore,
    arrow_schema,
    read_runs,
    write_plan,
    write_text,
)
from slungload.studies.campaign.summary import summarize

__all__ = ["CampaignResult", "run_campaign"]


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
        return json.dumps(json_safe(self.to_dict()), allow_nan=False)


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
    if scheduler is None and workers is not None and workers > local_cores():
        raise ParameterError(f"--workers = {workers}: must be in [1, {local_cores()}] (this "
                             "machine's cores) without --scheduler")  # fmt: skip
    if scheduler not in (None, "inline"):
        check_address(scheduler)
    from slungload.output_dir import MARKER, is_marked, open_dir, remove_created

    out = _campaign_out(out if out is not None else Path("campaigns") / spec.name, spec)
    fresh = not is_marked(out)
    created = open_dir(out, "campaign", campaign=spec.name)
    try:
        return _run_planned(spec, out, scheduler, workers, progress, plots, retry_failed,
                            on_result, flush_every_s)  # fmt: skip
    except BaseException:
        if fresh and not RunStore(out / "runs").parts():  # nothing stored: leave no trace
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
    """Plan, write the plan, execute the runs not stored, then summarise and plot."""
    tasks = spec.plan()
    schema = arrow_schema(spec, tasks)
    write_text(out / "campaign.toml", spec.to_toml())
    write_plan(out / "plan.parquet", tasks, schema)
    store = RunStore(out / "runs", schema)
    stored = store.read()
    keep = {"ok"} | (set() if retry_failed else {"failed"})
    done = set(stored.loc[stored["status"].isin(keep), "run_id"]) if len(stored) else set()
    todo = [t for t in tasks if t.run_id not in done]
    skipped = len(tasks) - len(todo)
    startup = warmup = execution = 0.0
    n_workers = 0
    if todo:
        sink = RowSink(store, len(todo), progress=progress, name=spec.name,
                       on_result=on_result, flush_every_s=flush_every_s)  # fmt: skip
        try:
            if scheduler == "inline":
                n_workers = 1
                t0 = time.perf_counter()
                warm_worker(spec.base)
                warmup = time.perf_counter() - t0
                t0 = time.perf_counter()
                for task in todo:
                    sink(execute_run(spec.base, task))
                execution = time.perf_counter() - t0
            else:
                t0 = time.perf_counter()
                with dask_client(scheduler, workers) as client:
                    startup = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    n_workers = len(warm_workers(client, spec.base, uuid.uuid4().hex[:8]))
                    warmup = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    run_dask(client, spec, todo, sink, window=max(32, 4 * n_workers),
                             batch=batch_size(len(todo), n_workers))  # fmt: skip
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
    write_text(out / "summary.json", json.dumps(json_safe(summary), indent=2,
                                                allow_nan=False))
    tmp = out / f".summary.csv.{uuid.uuid4().hex}.tmp"
    summary_table.to_csv(tmp, index=False)
    os.replace(tmp, out / "summary.csv")
    figures: list[Path] = []
    if plots and len(table):
        from slungload.studies.campaign.plots import campaign_figures

        figures = campaign_figures(table, spec, out / "plots")
    failed = int((table["status"] != "ok").sum()) if len(table) else 0
    return CampaignResult(spec, out, table, json_safe(summary), summary_table, len(table),
                          failed, len(todo), skipped, n_workers, startup, warmup, execution,
                          figures)  # fmt: skip
