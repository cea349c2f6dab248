"""Cost of agent 1's on-board chain in C, with the PD payload controller and with the MPC.

Exports a scenario's chain (``slungload export onboard``, default Case 2) into a
temporary directory, which compiles the float64 and float32 builds with
``gcc -std=c99 -Wall -Wextra -Werror -O2``, replays the scenario's run against the
simulation and measures the step: ``ns_per_step`` (``slungload_step`` over the recorded
inputs, repeated for ``--seconds``, on this machine), ``stack_bytes`` (per call, from
``-fstack-usage``: slungload_step's frame plus the generated function's and its deepest
helper's, with the MPC plus every frame of the MPC's and the QP solver's objects, an
upper bound; libm calls not counted), ``text_bytes`` (``size`` of the step's objects:
code and read-only tables), ``state_bytes`` (``sizeof(slungload_state)``), and the
replay's largest error against the simulation. The top-level figures are the PD chain's
float64 build; ``float32`` holds the other's.

Then the same scenario with the transport MPC (``payload_control.controller = "mpc"``,
OSQP's generated solver), in the same call, under ``mpc``: the same figures plus
``ns_per_solve_step`` (mean over the run's solve ticks, each step timed alone),
``ns_per_other_step`` (the ticks between), ``max_ns_per_step``, ``solver_static_bytes``
(the QP solver's static workspace, data + bss) and ``ns_per_step_over_pd`` (the mean
step's ratio to PD's, measured side by side). ``--no-mpc`` leaves it out.

``--instructions`` (needs valgrind) also counts the float64 build's instructions on this
machine's ISA over the whole replay (``valgrind --tool=callgrind``, deterministic, unlike
the times on a shared machine): ``instructions_per_step`` (``slungload_step``, inclusive,
mean), and for the MPC ``instructions_per_solve`` (``slungload_qp_solve``, inclusive, per
solve), ``instructions_per_admm_iteration`` (the same over all the run's iterations, the
solve's fixed work spread over them) and ``mpc_own_instructions_per_solve``
(``slungload_mpc_step`` less the solve: observer, target, QP vectors, per solve tick, the
applications between included). ``--json`` prints one JSON object. Needs a C compiler
(``$CC``, default gcc).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

from slungload.onboard.export import build_lines, export_onboard, read_table
from slungload.sim.scenario import load_scenario

KEYS = ("ns_per_step", "stack_bytes", "text_bytes", "state_bytes")
MPC_KEYS = ("ns_per_solve_step", "ns_per_other_step", "max_ns_per_step",
            "solver_static_bytes", "solver_snapshot_bytes")  # fmt: skip
_INCLUSIVE = re.compile(r"^\s*([\d,]+)\s.*:(\w+) \[")


def _instructions(directory: Path, mpc: bool, solves: int) -> dict:
    """Instruction counts of the float64 build over the recorded replay (callgrind)."""
    line = build_lines(mpc=mpc)["float64"].split()
    subprocess.run(line, cwd=directory, check=True, capture_output=True)
    out = directory / "callgrind.out"
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                    "./slungload_replay", "replay/inputs.bin", "outputs.bin"], cwd=directory,
                   check=True, capture_output=True)  # fmt: skip
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], check=True,
                          capture_output=True, text=True).stdout  # fmt: skip
    counts = {}
    for row in text.splitlines():
        m = _INCLUSIVE.match(row)
        if m:
            counts.setdefault(m.group(2), int(m.group(1).replace(",", "")))
    outputs = read_table(directory / "outputs.bin")
    result = {"instructions_per_step": counts["slungload_step"] / outputs.shape[0]}
    if mpc:
        iterations = outputs[:, -1]
        qp = counts["slungload_qp_solve"]
        result |= {"instructions_per_solve": qp / solves,
                   "instructions_per_admm_iteration": qp / float(iterations.sum()),
                   "mpc_own_instructions_per_solve": (counts["slungload_mpc_step"] - qp)
                   / solves, "admm_iterations_mean": float(iterations.sum()) / solves,
                   "admm_iterations_max": int(iterations.max())}  # fmt: skip
    return result


def _export(scenario, seconds: float, instructions: bool = False) -> dict:
    with tempfile.TemporaryDirectory(prefix="onboard-cost-") as work:
        result = export_onboard(scenario, Path(work) / "onboard", bench_seconds=seconds)
        if not result.tested:
            raise SystemExit(f"onboard_cost: {result.reason}")
        figures = result.figures
        if instructions:
            b64 = figures["builds"]["float64"]
            mpc = "ns_per_solve_step" in b64
            b64 |= _instructions(Path(work) / "onboard", mpc, b64.get("timed_solve_steps", 0))
    return figures


def _summary(figures: dict, keys) -> dict:
    out = {}
    for precision, b in figures["builds"].items():
        errors = {n: e["max_abs_error"] for n, e in b["replay"].items()}
        summary = {k: b[k] for k in keys if k in b} | {"replay_max_abs_error": errors,
                                             "heap_symbols": b["heap_symbols"]}
        if precision == "float64":
            out |= summary
        else:
            out[precision] = summary
    return out | {"scenario": figures["scenario"], "ticks": figures["ticks"]}


def _print(label: str, figures: dict) -> None:
    for precision, b in figures["builds"].items():
        extra = ""
        if "ns_per_solve_step" in b:
            extra = (f"; {b['ns_per_solve_step']:.0f} ns per solve tick, "
                     f"{b['ns_per_other_step']:.0f} ns between, largest "
                     f"{b['max_ns_per_step']:.0f} ns; solver workspace "
                     f"{b['solver_static_bytes']} B")  # fmt: skip
        print(f"{label} {precision}: {b['ns_per_step']:.0f} ns/step, stack "
              f"{b['stack_bytes']} B, text {b['text_bytes']} B, state {b['state_bytes']} B; "
              f"replay max abs error {max(e['max_abs_error'] for e in b['replay'].values()):.3g}"
              f"{extra}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--scenario", default="case2", help="case name or TOML (default case2)")
    ap.add_argument("--seconds", type=float, default=1.0, help="timing per build, s")
    ap.add_argument("--no-mpc", action="store_true", help="the PD chain only")
    ap.add_argument("--instructions", action="store_true",
                    help="count the float64 build's instructions (valgrind)")
    args = ap.parse_args()
    if args.instructions and shutil.which("valgrind") is None:
        raise SystemExit("onboard_cost: --instructions needs valgrind on the PATH")
    scenario = load_scenario(args.scenario)
    keys = KEYS + (("instructions_per_step",) if args.instructions else ())
    pd = _export(scenario, args.seconds, args.instructions)
    out = _summary(pd, keys) | {"compiler": pd["compiler"], "cflags": pd["cflags"]}
    mpc = None
    if not args.no_mpc:
        mpc = _export(scenario.updated({"payload_control.controller": "mpc"}), args.seconds,
                      args.instructions)  # fmt: skip
        mpc_keys = keys + MPC_KEYS + (("instructions_per_solve",
                                       "instructions_per_admm_iteration",
                                       "mpc_own_instructions_per_solve",
                                       "admm_iterations_mean", "admm_iterations_max")
                                      if args.instructions else ())  # fmt: skip
        out["mpc"] = _summary(mpc, mpc_keys)
        out["mpc"]["ns_per_step_over_pd"] = (mpc["builds"]["float64"]["ns_per_step"]
                                             / pd["builds"]["float64"]["ns_per_step"])
    if args.json:
        print(json.dumps(out, indent=2))
        return
    _print(pd["payload_controller"], pd)
    if mpc is not None:
        _print("mpc", mpc)
    print(f"({pd['scenario']}, {pd['ticks']} ticks, {pd['compiler']})")


if __name__ == "__main__":
    main()
