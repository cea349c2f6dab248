"""Campaign throughput: 1,000 Case 2 runs (500 noise seeds x off/pd) on 2 workers.

Three campaigns in one call, each in a fresh directory (nothing skipped) on its own
LocalCluster: full-length runs (``[campaign.run] stop_at_final = false``, 150 s
simulated each) of the first half of ``--full-seeds`` seeds, the 1,000 runs as
campaigns run them (each stops once its indicators are final), then full-length runs of
the second half: the ratio is measured side by side, with any change of the shared
machine's load between the campaigns in both figures. The full-length runs are runs of
the 1,000 (the same run ids): their rows must be identical to the stopped runs' (the
wall time apart), which the benchmark checks.

    python3 benchmarks/campaign_throughput.py [--json] [--seeds 500] [--full-seeds 100]
                                              [--workers 2]

``wall_s``: the whole ``run_campaign`` call (cluster start-up, warm-up, the runs, the
store, the summary; no plots); ``runs_per_s`` = runs / wall_s; ``execution_s`` and
``execution_runs_per_s``: first submission to last result. ``--json`` prints one
object: ``runs``, ``wall_s``, ``runs_per_s`` (the 1,000-run campaign), ``full`` (the
same for the full-length runs, both parts summed), ``speedup`` (the execution rates'
ratio: like for like, as the full-length parts are shorter campaigns),
``speedup_wall`` (the runs_per_s ratio), ``same_rows``, ``compared_rows`` and
``target_met`` (wall_s < 120 and the same rows).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

TARGET_WALL_S = 120.0
SEED = 7


def campaign(seeds: int | list[int], stop_at_final: bool) -> dict:
    """The Case 2 campaign of ``seeds`` (a count: the first n replicate seeds, or a list)."""
    which = {"replicates": seeds} if isinstance(seeds, int) else {"seeds": seeds}
    return {"campaign": {"name": "throughput", "scenario": "case2", "seed": SEED, **which,
                         "controllers": ["off", "pd"],
                         "run": {"duration_s": 150.0,
                                 "stop_at_final": stop_at_final}}}  # fmt: skip


def measure(seeds: int | list[int], stop_at_final: bool, workers: int, out: Path) -> dict:
    from slungload.studies.campaign import run_campaign

    t0 = time.perf_counter()
    r = run_campaign(campaign(seeds, stop_at_final), workers=workers, out=out,
                     progress=False, plots=False)  # fmt: skip
    wall = time.perf_counter() - t0
    n = 2 * (seeds if isinstance(seeds, int) else len(seeds))
    assert r.executed == n and r.failed == 0, (r.executed, r.failed)
    return {"runs": r.executed, "wall_s": wall, "runs_per_s": r.executed / wall,
            "execution_s": r.execution_s, "execution_runs_per_s": r.runs_per_s,
            "startup_s": r.startup_s, "warmup_s": r.warmup_s, "workers": r.workers,
            "completed": int(r.table["completed"].sum()),
            "mean_run_wall_s": float(r.table["wall_s"].mean()),
            "table": r.table.drop(columns=["wall_s"])}  # fmt: skip


def combined(parts: list[dict]) -> dict:
    """Two measurements as one: sums of runs and times, rates of the sums."""
    runs = sum(p["runs"] for p in parts)
    out = {k: sum(p[k] for p in parts) for k in ("runs", "wall_s", "execution_s",
                                                  "startup_s", "warmup_s", "completed")}
    out |= {"runs_per_s": runs / out["wall_s"],
            "execution_runs_per_s": runs / out["execution_s"],
            "workers": parts[0]["workers"],
            "mean_run_wall_s": sum(p["mean_run_wall_s"] * p["runs"] for p in parts) / runs}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--seeds", type=int, default=500, help="noise seeds (2 runs each)")
    parser.add_argument("--full-seeds", type=int, default=100,
                        help="seeds of the full-length comparison (the first of --seeds)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if not 1 <= args.full_seeds <= args.seeds:
        parser.error("--full-seeds must be in [1, --seeds]")
    from slungload.studies.campaign.plan import replicate_seeds

    seeds = replicate_seeds(SEED, args.seeds)
    half = args.full_seeds // 2
    # the full-length runs before and after, so a change in the machine's load between
    # the two campaigns shows in both figures
    with tempfile.TemporaryDirectory(prefix="campaign-throughput-") as tmp:
        before = measure(list(seeds[:half]), False, args.workers, Path(tmp) / "full-1") \
            if half else None
        stopped = measure(args.seeds, True, args.workers, Path(tmp) / "stopped")
        after = measure(list(seeds[half:args.full_seeds]), False, args.workers,
                        Path(tmp) / "full-2")  # fmt: skip
    parts = [p for p in (before, after) if p is not None]
    # the plan's index depends on the number of seeds; every other column must match
    a = stopped.pop("table").set_index("run_id").drop(columns="index")
    tables = [p.pop("table").set_index("run_id").drop(columns=["index", "replicate"])
              for p in parts]
    full = combined(parts)
    same = True
    diff: set[str] = set()
    for b in tables:
        if not b.index.isin(a.index).all():
            same = False
            continue
        mine = a.loc[b.index, b.columns]
        if not mine.equals(b):
            same = False
            diff |= {c for c in b.columns if not mine[c].equals(b[c])}
    if diff and not args.json:
        print(f"columns that differ: {sorted(diff)}")
    b = pd.concat(tables)
    out = {"runs": stopped["runs"], "wall_s": stopped["wall_s"],
           "runs_per_s": stopped["runs_per_s"], "full": full,
           "speedup": stopped["execution_runs_per_s"] / full["execution_runs_per_s"],
           "speedup_wall": stopped["runs_per_s"] / full["runs_per_s"],
           "same_rows": same, "compared_rows": len(b), "stopped": stopped,
           "target_wall_s": TARGET_WALL_S,
           "target_met": stopped["wall_s"] < TARGET_WALL_S and same}  # fmt: skip
    if args.json:
        print(json.dumps(out))
    else:
        for name, r in (("stopped at final", stopped), ("full length", full)):
            print(f"{name:>16}: {r['runs']} runs in {r['wall_s']:.1f} s = {r['runs_per_s']:.2f} "
                  f"runs/s (execution {r['execution_s']:.1f} s = "
                  f"{r['execution_runs_per_s']:.2f} runs/s, {r['mean_run_wall_s']:.3f} s a run; "
                  f"start-up {r['startup_s']:.1f} s, warm-up {r['warmup_s']:.1f} s)")
        print(f"speedup {out['speedup']:.2f} (on wall_s: {out['speedup_wall']:.2f}); "
              f"{len(b)} full-length rows identical to the stopped runs': {same}; "
              f"{stopped['runs']} runs under {TARGET_WALL_S:.0f} s: {out['target_met']}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
