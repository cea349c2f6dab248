"""Campaign throughput on a LocalCluster: the same 40-run campaign with 1 and 2 workers.

The campaign: Case 2 (150 s simulated, the full run: ``stop_at_final = false``, so the
figures compare with earlier ones; ``benchmarks/campaign_throughput.py`` measures runs
as campaigns run them), payload control off and on, 20 noise seeds each. Each worker's
closed loop is built (loaded from the compile cache) before the clock starts: runs per
second count from the first submission to the last result, so they measure the runs,
not the cluster's start-up (reported apart, with the warm-up). Each measurement writes
into a fresh directory, so no run is skipped.

    python3 benchmarks/campaign_scaling.py [--json] [--runs N]

``--json`` prints one object: ``runs_per_s_1``, ``runs_per_s_2``, ``speedup`` (their
ratio; target >= 1.7 on two cores), and per worker count the start-up, warm-up and
execution times and the mean wall time of a run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path


def campaign(n_runs: int) -> dict:
    return {"campaign": {"name": "scaling", "scenario": "case2", "seed": 7,
                         "replicates": n_runs // 2, "controllers": ["off", "pd"],
                         "run": {"duration_s": 150.0, "stop_at_final": False}}}  # fmt: skip


def measure(workers: int, n_runs: int, root: Path) -> dict:
    from slungload.studies.campaign import run_campaign

    r = run_campaign(campaign(n_runs), workers=workers, out=root / f"w{workers}",
                     progress=False, plots=False)  # fmt: skip
    assert r.executed == n_runs and r.failed == 0, (r.executed, r.failed)
    return {"workers": r.workers, "runs": r.executed, "runs_per_s": r.runs_per_s,
            "execution_s": r.execution_s, "startup_s": r.startup_s, "warmup_s": r.warmup_s,
            "mean_run_wall_s": float(r.table["wall_s"].mean()),
            "table": r.table.drop(columns=["wall_s"])}  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--runs", type=int, default=40, help="runs in the campaign (even)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="campaign-scaling-") as tmp:
        one = measure(1, args.runs, Path(tmp))
        two = measure(2, args.runs, Path(tmp))
    same = one.pop("table").equals(two.pop("table"))
    out = {"runs": args.runs, "runs_per_s_1": one["runs_per_s"],
           "runs_per_s_2": two["runs_per_s"], "speedup": two["runs_per_s"] / one["runs_per_s"],
           "same_table": same, "workers_1": one, "workers_2": two}  # fmt: skip
    if args.json:
        print(json.dumps(out))
    else:
        for r in (one, two):
            print(f"{r['workers']} worker(s): {r['runs_per_s']:.2f} runs/s ({r['runs']} runs in "
                  f"{r['execution_s']:.2f} s, {r['mean_run_wall_s']:.3f} s a run; start-up "
                  f"{r['startup_s']:.2f} s, warm-up {r['warmup_s']:.2f} s)")
        print(f"speedup {out['speedup']:.2f} (target >= 1.7); same table: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
