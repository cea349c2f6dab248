"""Run scenarios and write their results directories (:mod:`slungload.sim.run_files`)."""

from __future__ import annotations

from slungload.inputs import load_series
from slungload.output_dir import check_dir
from slungload.sim.run_files import write_results
from slungload.sim.runner import RunResult, check_run_start, run_scenario
from slungload.sim.scenario import Scenario

__all__ = ["load_series", "run_and_save", "write_results"]


def run_and_save(scenario: Scenario, payload_control: list[bool], *, seed=None,
                 duration_s=None, pc_law=None, out=None, progress=False,
                 figures=None, overwrite=False, run_options=None) -> list[RunResult]:  # fmt: skip
    """Run the scenario once per entry of ``payload_control``; write ``out`` if given
    (checked before running). ``progress``: show a tqdm bar of simulated time.
    ``run_options``: ``estimator``, ``engine``, ``payload_controller`` for
    :func:`~slungload.sim.runner.run_scenario` (None: the scenario's; the payload
    controller is passed to the runs with payload control only)."""
    options = {k: v for k, v in (run_options or {}).items() if v is not None}
    if out is not None:
        check_dir(out, "run", overwrite=overwrite)
    # names and memory checked once, before the first run computes anything
    check_run_start(scenario, duration_s, estimator=options.get("estimator"),
                    payload_controller=options.get("payload_controller") if any(
                        payload_control) else None)  # fmt: skip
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
