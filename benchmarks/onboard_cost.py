"""Cost of agent 1's on-board chain in C: time per step, stack, code and state size.

Exports a scenario's chain (``slungload export onboard``, default Case 2) into a
temporary directory, which compiles the float64 and float32 builds with
``gcc -std=c99 -Wall -Wextra -Werror -O2``, replays the scenario's run against the
simulation and measures the step: ``ns_per_step`` (``slungload_step`` over the recorded
inputs, repeated for ``--seconds``, on this machine), ``stack_bytes`` (per call, from
``-fstack-usage``: slungload_step's frame plus the generated function's and its deepest
helper's; libm calls not counted), ``text_bytes`` (``size`` of the step's two objects),
``state_bytes`` (``sizeof(slungload_state)``), and the replay's largest error against the
simulation. The top-level figures are the float64 build's; ``float32`` holds the other's.
``--json`` prints one JSON object. Needs a C compiler (``$CC``, default gcc).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from slungload.onboard.export import export_onboard
from slungload.sim.scenario import load_scenario

KEYS = ("ns_per_step", "stack_bytes", "text_bytes", "state_bytes")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--scenario", default="case2", help="case name or TOML (default case2)")
    ap.add_argument("--seconds", type=float, default=1.0, help="timing per build, s")
    args = ap.parse_args()
    scenario = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory(prefix="onboard-cost-") as work:
        result = export_onboard(scenario, Path(work) / "onboard", bench_seconds=args.seconds)
    if not result.tested:
        raise SystemExit(f"onboard_cost: {result.reason}")
    fig = result.figures
    builds = fig["builds"]
    out = {k: builds["float64"][k] for k in KEYS}
    for precision, b in builds.items():
        errors = {n: e["max_abs_error"] for n, e in b["replay"].items()}
        summary = {k: b[k] for k in KEYS} | {"replay_max_abs_error": errors,
                                              "heap_symbols": b["heap_symbols"]}
        if precision == "float64":
            out |= {k: v for k, v in summary.items() if k not in KEYS}
        else:
            out[precision] = summary
    out |= {"scenario": fig["scenario"], "ticks": fig["ticks"], "compiler": fig["compiler"],
            "cflags": fig["cflags"]}
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for precision in ("float64", "float32"):
        b = builds[precision]
        print(f"{precision}: {b['ns_per_step']:.0f} ns/step, stack {b['stack_bytes']} B, "
              f"text {b['text_bytes']} B, state {b['state_bytes']} B; replay max abs error "
              f"{max(e['max_abs_error'] for e in b['replay'].values()):.3g}")
    print(f"({fig['scenario']}, {fig['ticks']} ticks, {fig['compiler']})")


if __name__ == "__main__":
    main()
