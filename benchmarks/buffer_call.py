"""Microseconds per call of a toy 100 Hz tick: uncompiled, compiled, compiled + BufferedCall.

The tick is the plant's shape (48 states, RK4 at 500 Hz) at a toy's cost: an SX RK4 step of a
chain of damped, coupled pendulums (``--states`` states, ``--inputs`` inputs), called 5
times by an MX function. It is evaluated (a) uncompiled with numpy arguments, (b) compiled
with numpy arguments, (c) compiled through :class:`slungload.core.codegen.BufferedCall`,
and for reference (d) uncompiled through BufferedCall.
The three are timed side by side, interleaved in rounds, each round timing a batch of
calls; the figures are medians over rounds. The library is compiled afresh into a
temporary cache (``--cache-dir`` to keep one). Prints a table; ``--json`` prints one JSON
object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from slungload.core.codegen import BufferedCall, compile_function


def toy_tick(n_states: int, n_inputs: int, n_steps: int = 5, dt: float = 0.002) -> ca.Function:
    n = n_states // 2
    x = ca.SX.sym("x", 2 * n)
    u = ca.SX.sym("u", n_inputs)
    drive = ca.vertcat(*[ca.tanh(u[i % n_inputs]) for i in range(n)])

    def rhs(x):
        q, v = x[:n], x[n:]
        coupling = ca.vertcat(0, q[:-1]) - 2 * q + ca.vertcat(q[1:], 0)
        return ca.vertcat(v, -9.81 * ca.sin(q) - 0.3 * v * ca.fabs(v) + 4.0 * coupling + drive)

    k1 = rhs(x)
    k2 = rhs(x + dt / 2 * k1)
    k3 = rhs(x + dt / 2 * k2)
    k4 = rhs(x + dt * k3)
    step = ca.Function("toy_step", [x, u], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    X = ca.MX.sym("x", 2 * n)
    U = ca.MX.sym("u", n_inputs)
    y = X
    for _ in range(n_steps):
        y = step(y, U)
    return ca.Function("toy_tick", [X, U], [y], ["x", "u"], ["x_next"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--states", type=int, default=48)
    ap.add_argument("--inputs", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=200)
    ap.add_argument("--batch", type=int, default=50, help="calls per round and variant")
    ap.add_argument("--cache-dir", type=Path, default=None)
    args = ap.parse_args()

    tick = toy_tick(args.states, args.inputs)
    with tempfile.TemporaryDirectory(prefix="slungload-bench-") as tmp:
        result = compile_function(tick, cache_dir=args.cache_dir or Path(tmp), force=True)
    if not result.compiled:
        raise SystemExit("no C compiler: nothing to compare")
    compiled = result.function

    rng = np.random.default_rng(0)
    x0 = rng.uniform(-1, 1, tick.numel_in(0))
    u0 = rng.uniform(-1, 1, tick.numel_in(1))
    call = BufferedCall(compiled)
    call_uncompiled = BufferedCall(tick)
    call_uncompiled.inputs[0][:] = x0
    call_uncompiled.inputs[1][:] = u0
    call.inputs[0][:] = x0
    call.inputs[1][:] = u0
    call()
    ref = tick(x0, u0).full().ravel()
    max_err = float(np.max(np.abs(call.outputs[0] - ref)))

    variants = {
        "uncompiled_numpy": lambda: tick(x0, u0),
        "compiled_numpy": lambda: compiled(x0, u0),
        "compiled_buffered": call,
        "uncompiled_buffered": call_uncompiled,  # for reference: the VM without conversions
    }
    samples: dict[str, list[float]] = {k: [] for k in variants}
    for f in variants.values():  # warm up
        for _ in range(args.batch):
            f()
    for _ in range(args.rounds):
        for name, f in variants.items():
            t0 = time.perf_counter()
            for _ in range(args.batch):
                f()
            samples[name].append((time.perf_counter() - t0) / args.batch * 1e6)
    us = {k: statistics.median(v) for k, v in samples.items()}

    out = {
        "states": args.states,
        "inputs": args.inputs,
        "rk4_steps_per_tick": 5,
        "codegen_s": result.codegen_time_s,
        "compile_s": result.compile_time_s,
        "us_per_call": us,
        "speedup_vs_uncompiled": {k: us["uncompiled_numpy"] / v for k, v in us.items()},
        "max_abs_diff_buffered_vs_uncompiled": max_err,
        "casadi": ca.__version__,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"toy tick: {args.states} states, {args.inputs} inputs, 5 RK4 steps; "
          f"codegen {result.codegen_time_s:.3f} s, compile {result.compile_time_s:.2f} s")
    print(f"medians of {args.rounds} rounds x {args.batch} calls:")
    for name, v in us.items():
        print(f"  {name:<19} {v:9.2f} us/call  x{us['uncompiled_numpy'] / v:6.1f}")
    print(f"max |buffered - uncompiled| = {max_err:.2e}")


if __name__ == "__main__":
    main()
