"""The ``slungload campaign`` command: its arguments and what it prints.

Building the parser imports nothing of the campaign machinery (Dask, pandas, the
scenario), so ``slungload`` starts as fast for the other commands.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from slungload.limits import LIMITS

__all__ = ["add_campaign_arguments", "campaign_command"]


def add_campaign_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``FILE [--scheduler ADDRESS] [--workers N] [--out DIR] [--json]``."""
    parser.add_argument("file", metavar="FILE",
                        help="campaign TOML file (or a packaged example's name)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="address of a running Dask scheduler (default: a local cluster)")
    parser.add_argument("--workers", type=LIMITS["--workers"], default=None, metavar="N",
                        help="local worker processes (default one per core); with "
                        "--scheduler, wait for N workers")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="results directory (default campaigns/NAME); runs stored there "
                        "are not run again")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    return parser


def campaign_command(args: argparse.Namespace) -> int:
    """The ``slungload campaign`` command: run, then print the result (or its JSON)."""
    from slungload.sim.plausibility import check_plausible
    from slungload.studies.campaign.run import run_campaign
    from slungload.studies.campaign.spec import load_campaign
    from slungload.studies.campaign.store import read_runs

    spec = load_campaign(args.file)
    check_plausible(spec.base)  # the base scenario; each grid point at its run's start
    out = Path(args.out) if args.out is not None else Path("campaigns") / spec.name
    try:
        quiet = getattr(args, "quiet", False) or args.json
        result = run_campaign(spec, scheduler=args.scheduler, workers=args.workers, out=out,
                              progress=False if quiet else None)  # fmt: skip
    except KeyboardInterrupt:
        stored = len(read_runs(out)) if (out / "runs").is_dir() else 0
        raise KeyboardInterrupt(f"{stored} of {spec.n_runs} runs stored in {out}; run the "
                                "same command again to resume") from None
    if args.json:
        print(result.to_json())
        return 0
    ex = result.summary["execution"]
    print(f"campaign {result.spec.name}: {result.runs} runs, {result.failed} failed; "
          f"{ex['executed']} run now ({result.runs_per_s:.2f} runs/s on {ex['workers']} "
          f"workers), {ex['skipped']} already stored")
    keys = ("t_m_s", "I_zeta_deg_s", "E_prop_kJ", "zeta_rms_error_deg", "mass_error_kg")
    print(f"{'controller':<12}{'ok':>6}{'completed':>11}" + "".join(f"{k:>20}" for k in keys))
    for name, g in result.summary["controllers"].items():
        cells = []
        for k in keys:
            s = g["metrics"].get(k)
            cells.append(f"{s['mean']:>11.4g} +-{s['std']:<7.3g}" if s else f"{'-':>20}")
        print(f"{name:<12}{g['ok']:>6}{g['completed']:>11}" + "".join(cells))
    for name, c in result.summary["comparison"].items():
        parts = [f"{k} {c[k]['mean_change_pct']:+.1f} %" for k in ("t_m_s", "I_zeta_deg_s",
                                                                   "E_prop_kJ") if k in c]
        print(f"{name} (paired, {c['pairs']} pairs): " + ", ".join(parts))
    print(f"results in {result.out}")
    return 0
