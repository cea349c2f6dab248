"""The one way a run is saved: a results directory, written atomically.

A results directory holds ``summary.json`` (strict JSON: indicators, versions, seed,
scenario hash), ``scenario.toml`` as run, one ``series-pc-on.npz`` / ``series-pc-off.npz``
per run, the figures, and the manifest of :mod:`slungload.output_dir` that marks it as
slungload's. It is written into a temporary directory beside the target and renamed into
place when complete, so an interrupted run never leaves half-written results; an existing
directory is replaced only if slungload wrote it and ``overwrite`` is given. The command
line, :func:`slungload.sim.results.run_and_save` and :meth:`RunResult.save
<slungload.sim.runner.RunResult.save>` all write through :func:`write_results`.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import numpy as np

from slungload.jsonout import json_text
from slungload.output_dir import results_dir
from slungload.sim.plausibility import estimate_problem

__all__ = ["write_results"]


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("slungload", "casadi", "numpy", "scipy", "control"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def write_results(runs: list, out: str | Path, figures=None, *,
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


