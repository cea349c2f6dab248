"""Executing a campaign's runs: one run on a worker, the Dask cluster, warm-up, losses.

:func:`execute_run` runs one planned run and returns its table row (a run that raises is
a ``"failed"`` row). :func:`dask_client` starts a ``LocalCluster`` (single-threaded worker
processes sharing the compile cache, ignoring Ctrl-C: this process stops them) or
connects to a scheduler; :func:`warm_workers` builds the base closed loop on every worker
first; :func:`run_dask` keeps a window of runs in flight, several to a Dask task
(:func:`execute_runs`, :func:`batch_size`), and turns a run whose worker died too often
(Dask reschedules it up to ``distributed.scheduler.allowed-failures`` times) or that was
cancelled into a ``"lost"`` row, retried on the next invocation.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from slungload.params import ParameterError
from slungload.sim.scenario import Scenario
from slungload.studies.campaign.columns import INDICATOR_COLUMNS
from slungload.studies.campaign.plan import RunTask
from slungload.studies.campaign.spec import CampaignSpec

__all__ = ["batch_size", "check_address", "dask_client", "execute_run", "execute_runs",
           "local_cores", "run_dask", "warm_worker", "warm_workers"]

def warm_worker(base: Scenario) -> dict:
    """Build (compile, or load from the disk cache) the base scenario's closed loop."""
    from slungload.core.codegen import cache_dir
    from slungload.sim.runner import warm_build

    t0 = time.perf_counter()
    info = warm_build(base)
    return {"seconds": time.perf_counter() - t0, "compiled": info.compiled,
            "from_cache": info.from_cache, "cache_dir": str(cache_dir()),
            "pid": os.getpid()}  # fmt: skip


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def _tilt_max_deg(series: dict, n: int) -> float:
    """The largest tilt of either vehicle (angle of its body z axis from the vertical,
    from the true ZYX attitude) over the first ``n`` samples, deg."""
    tilts = [np.arccos(np.clip(np.cos(series[k][:n, 0]) * np.cos(series[k][:n, 1]), -1, 1))
             for k in ("eta_1_rad", "eta_2_rad")]  # fmt: skip
    both = np.concatenate(tilts)
    return float(np.degrees(np.nanmax(both))) if both.size else math.nan


def execute_run(base: Scenario, task: RunTask) -> dict[str, Any]:
    """Run one planned run (on a worker); returns its table row. Never raises for the
    run's own errors: those are the row's ``status = "failed"`` and ``error``. The run
    stops once its indicators are final (``run_scenario(stop_at_final=True)``) unless
    the campaign's ``[campaign.run] stop_at_final = false``; the row is the same."""
    from slungload.sim.runner import run_scenario

    t0 = time.perf_counter()
    row: dict[str, Any] = {"run_id": task.run_id, "index": task.index, "point": task.point,
                           "replicate": task.replicate, "controller": task.controller.name,
                           "seed": task.seed, "status": "failed", "error": None,
                           **task.params, "completed": False}  # fmt: skip
    scenario = None
    try:
        scenario = base.updated(task.changes) if task.changes else base
        kwargs = task.controller.run_kwargs(scenario) | dict(task.run_options)
        kwargs.setdefault("stop_at_final", True)  # the same row, sooner
        result = run_scenario(scenario, seed=task.seed, **kwargs)
        ind = result.indicators.to_dict()
        for k in INDICATOR_COLUMNS:
            row[k] = _float(ind[k])
        row["completed"] = bool(ind["completed"])
        # max |zeta| over the samples the indicators judge (up to t_m when completed)
        t = result.series["t_s"]
        until = result.summary.get("indicators_until_s")
        n = t.size if until is None else int(np.searchsorted(t, until, side="right"))
        zeta = np.asarray(result.series["zeta_rad"][:n], float)
        row["zeta_max_deg"] = float(np.degrees(np.nanmax(np.abs(zeta)))) if zeta.size else math.nan
        row["tilt_max_deg"] = _tilt_max_deg(result.series, n)
        true_mass = scenario.system.payload.mass_kg
        m = result.mass_estimate_kg
        row["mass_estimate_kg"] = _float(m)
        row["mass_error_kg"] = _float(None if m is None else m - true_mass)
        row["mass_error_pct"] = _float(None if m is None else 100 * (m - true_mass) / true_mass)
        row["feedforward_payload_kg"] = _float(result.summary.get("feedforward_payload_kg"))
        row["mass_estimate_sd_kg"] = _float(result.mass_estimate_sd_kg)
        for method in ("paper", "pair"):
            mm = result.summary.get(f"mass_{method}_kg")
            row[f"mass_{method}_kg"] = _float(mm)
            row[f"mass_{method}_error_pct"] = _float(
                None if mm is None else 100 * (mm - true_mass) / true_mass)
        row["status"] = "ok"
    except Exception as exc:  # the run's own failure: recorded, never dropped
        row["error"] = f"{type(exc).__name__}: {exc}"
    if scenario is not None:
        row["payload_mass_kg"] = float(scenario.system.payload.mass_kg)
        row["wind_speed_m_s"] = float(np.linalg.norm(scenario.system.environment.wind_ned_m_s))
        wn, we, _ = scenario.system.environment.wind_ned_m_s
        row["wind_direction_deg"] = float(np.degrees(np.arctan2(we, wn)) % 360.0)
    row["wall_s"] = time.perf_counter() - t0
    return row


def execute_runs(base: Scenario, tasks: list[RunTask]) -> list[dict[str, Any]]:
    """:func:`execute_run` for each of ``tasks`` in turn (one Dask task for several runs:
    one scheduling, one transfer of ``base``); returns their rows in order."""
    return [execute_run(base, task) for task in tasks]


def batch_size(n_runs: int, n_workers: int) -> int:
    """Runs per Dask task: up to 8, and at least 16 tasks per worker so the work stays
    balanced at the end (a campaign of a few runs per worker sends them one by one)."""
    return max(1, min(8, n_runs // (16 * max(1, n_workers))))


def _lost_row(task: RunTask, exc: BaseException) -> dict[str, Any]:
    """The row of a run whose execution was lost (its worker died too often, cancelled)."""
    return {"run_id": task.run_id, "index": task.index, "point": task.point,
            "replicate": task.replicate, "controller": task.controller.name,
            "seed": task.seed, "status": "lost", "error": f"{type(exc).__name__}: {exc}",
            **task.params, "completed": False}  # fmt: skip


def local_cores() -> int:
    """The cores this process may run on (the default number of local workers)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_address(address: str) -> None:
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
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A Dask client: of the scheduler at ``scheduler`` (waiting up to 120 s for
    ``workers`` workers, default 1), or of a ``LocalCluster`` of ``workers`` (default one
    per core) single-threaded worker processes sharing this process's compile cache."""
    import dask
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
    n = workers or local_cores()
    env = {"SLUNGLOAD_CACHE_DIR": str(Path(cache_dir()).expanduser().resolve())}
    # worker-saturation 1.0: a single-threaded worker holds only the task it runs (Dask's
    # default 1.1 queues a second one on it), so a run that kills its worker takes no
    # other run down with it
    with _children_ignore_interrupt(), dask.config.set(
            {"distributed.scheduler.worker-saturation": 1.0}):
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


def warm_workers(client, base: Scenario, token: str) -> list[dict]:
    """Build the base closed loop on one worker first (it compiles if the cache is cold),
    then on the others (they load the library from the shared cache)."""
    addresses = sorted(client.scheduler_info(n_workers=-1)["workers"])
    out = []
    for batch in (addresses[:1], addresses[1:]):
        futs = [client.submit(warm_worker, base, workers=[a], allow_other_workers=False,
                              pure=False, key=f"slungload-warm-{token}-{a}")
                for a in batch]  # fmt: skip
        for f in futs:
            try:
                out.append(f.result())
            except Exception as exc:  # the runs will record the same error
                out.append({"error": f"{type(exc).__name__}: {exc}"})
    return out


def run_dask(client, spec: CampaignSpec, todo: list[RunTask], sink: Callable[[dict], None],
             window: int, batch: int = 1) -> None:  # fmt: skip
    """Submit the runs, ``batch`` per Dask task (:func:`execute_runs`; at most ``window``
    runs in flight), pass each row to ``sink`` as its task comes back (the runs of a task
    whose execution was lost are ``"lost"`` rows)."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]
    batch = max(1, int(batch))
    pending = iter([todo[i:i + batch] for i in range(0, len(todo), batch)])
    futures: dict[Any, list[RunTask]] = {}
    done = as_completed()

    def submit_next() -> None:
        tasks = next(pending, None)
        if tasks is not None:  # the key names the task's first run (each run is in one)
            fut = client.submit(execute_runs, spec.base, tasks, pure=False,
                                key=f"slungload-run-{tasks[0].run_id}-{token}")  # fmt: skip
            futures[fut] = tasks
            done.add(fut)

    try:
        for _ in range(max(1, window // batch)):
            submit_next()
        for fut in done:
            tasks = futures.pop(fut)
            try:
                rows = fut.result()
            except Exception as exc:  # KilledWorker, cancelled: recorded as lost
                rows = [_lost_row(task, exc) for task in tasks]
            fut.release()
            submit_next()
            for row in rows:
                sink(row)
    finally:
        if futures:
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
