"""Run scenarios and write results directories.

A results directory holds ``summary.json`` (indicators, versions, seed, scenario hash),
``scenario.toml`` as run, one ``series-pc-on.npz`` / ``series-pc-off.npz`` per run, and
the figures, and the manifest of :mod:`slungload.output_dir`. It is written into a
temporary directory beside the target and renamed into place when complete, so an
interrupted run never leaves half-written results; an existing directory is replaced only
if slungload wrote it and ``overwrite`` is given.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np

from slungload.inputs import load_series
from slungload.jsonout import json_text
from slungload.output_dir import check_dir, results_dir
from slungload.sim.plausibility import estimate_problem
from slungload.sim.runner import RunResult, run_scenario
from slungload.sim.scenario import Scenario

__all__ = ["load_series", "run_and_save", "write_results"]


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("slungload", "casadi", "numpy", "scipy", "control"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def write_results(runs: list[RunResult], out: str | Path, figures=None, *,
                  overwrite: bool = False) -> Path:  # fmt: skip
    """Write ``runs`` (of one scenario) to ``out`` atomically; ``figures`` is an optional
    callable(runs, directory) that draws PNGs into the directory. ``overwrite``: replace
    earlier slungload results there (never a directory slungload did not write)."""
    with results_dir(out, "run", overwrite=overwrite) as tmp:
        scenario = runs[0].scenario
        scenario.to_toml(tmp / "scenario.toml")
        summary = {"scenario": scenario.name, "scenario_hash": scenario.scenario_hash(),
                   "versions": _versions(), "runs": {}}  # fmt: skip
        for r in runs:
            key = "on" if r.payload_control else "off"
            np.savez_compressed(tmp / f"series-pc-{key}.npz", **r.series)
            summary["runs"][key] = {**r.summary, "mass_estimate_kg": r.mass_estimate_kg,
                                    "mass_estimate_problem": estimate_problem(
                                        r.mass_estimate_kg,
                                        scenario.estimation.mass_bounds_kg)}
        (tmp / "summary.json").write_text(json_text(summary, indent=2))
        if figures is not None:
            figures(runs, tmp)
    return Path(out)


def run_and_save(scenario: Scenario, payload_control: list[bool], *, seed=None,
                 duration_s=None, pc_law="paper", out=None, progress=False,
                 figures=None, overwrite=False, run_options=None) -> list[RunResult]:  # fmt: skip
    """Run the scenario once per entry of ``payload_control``; write ``out`` if given
    (checked before running). ``progress``: show a tqdm bar of simulated time.
    ``run_options``: ``estimator``, ``engine``, ``payload_controller`` for
    :func:`~slungload.sim.runner.run_scenario` (None: the scenario's; the payload
    controller is passed to the runs with payload control only)."""
    options = {k: v for k, v in (run_options or {}).items() if v is not None}
    if out is not None:
        check_dir(out, "run", overwrite=overwrite)
    runs = []
    for pc in payload_control:
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round((duration_s or scenario.duration_s) * 100), unit="tick",
                       desc=f"{scenario.name} PC {'on' if pc else 'off'}", leave=False)

        def tick(k, n, bar=bar):
            if bar is not None:
                bar.update(k - bar.n)

        kw = options if pc else {k: v for k, v in options.items() if k != "payload_controller"}
        runs.append(run_scenario(scenario, pc, seed=seed, duration_s=duration_s,
                                 pc_law=pc_law, progress=tick, **kw))  # fmt: skip
        if bar is not None:
            bar.close()
    if out is not None:
        write_results(runs, out, figures, overwrite=overwrite)
    return runs
