"""Cost of PX4's jerk-limited set-point generator against the compiled loop's tick.

Two measures, Case 2 with payload control, compile cache warm:

* ``isolated``: the generator's component (:mod:`slungload.control.px4_trajectory`)
  compiled on its own and called through a FunctionBuffer, microseconds per call less the
  cost of calling (a compiled function of the same inputs and outputs that only copies),
  times the calls a tick makes (one per agent: the exchange stage steps it, the command
  stage only adds a_PC);
* ``in_loop``: the whole compiled tick (plant, sensors, both flight computers) with PX4's
  generator against the same tick with the smoother (``slungload`` profile with the
  generator switched), microseconds per tick, the two compiled ticks called in
  alternating rounds of closed-loop ticks from Case 2's start; their difference plus the
  smoother's own calls (measured alone like the generator) is the generator's cost in
  place.

Target: the generator costs less than 10 % of the tick. ``--json`` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from slungload.control.px4_trajectory import (
    Px4Trajectory,
    px4_trajectory_component,
    px4_trajectory_parameters,
)
from slungload.control.setpoint import SetpointSmoother, smoother_component, smoother_parameters
from slungload.core.codegen import BufferedCall, compile_function
from slungload.sim.scenario import load_scenario

CALLS_PER_TICK = 2  # PX4's generator: once per agent (exchange stage)
SMOOTHER_CALLS_PER_TICK = 4  # the smoother: per agent in the exchange and command stages


def isolated_us(calls: int, rounds: int, generator: str = "px4") -> float:
    if generator == "px4":
        comp = px4_trajectory_component()
        params = px4_trajectory_parameters(Px4Trajectory())
    else:
        comp = smoother_component()
        params = smoother_parameters(SetpointSmoother())
    call = BufferedCall(compile_function(comp.function).function)
    s, u, p = call.inputs
    p[:] = comp.params.pack(params)
    u[:] = comp.inputs.pack({k: v for k, v in {
        "r_target": [20, 0, -20], "v_target": [0, 0, 0], "a_extra": [0, 0, 0],
        "r_vehicle": [0, 0, -20]}.items() if k in comp.inputs.names})  # fmt: skip
    s0 = comp.state.pack({k: v for k, v in {"r": [0, 0, -20], "v": [0, 0, 0],
                                            "a": [0, 0, 0]}.items() if k in comp.state.names})
    return _time_calls(call, s0, calls, rounds)


def _time_calls(call, s0, calls: int, rounds: int) -> float:
    s, ev, out = call.inputs[0], call.evaluate, call.outputs[0]
    times = []
    for _ in range(rounds):
        s[:] = s0
        t = time.perf_counter()
        for _ in range(calls):
            ev()
            s[:] = out
        times.append((time.perf_counter() - t) / calls)
    return 1e6 * statistics.median(times)


def call_overhead_us(calls: int, rounds: int) -> float:
    """Microseconds per call of a compiled function with the generator's inputs and
    outputs that only copies its state: the cost of calling from Python, which the
    compiled tick does not pay."""
    import casadi as ca

    comp = px4_trajectory_component()
    st, u, p = (ca.SX.sym(n, k) for n, k in (("s", comp.state.size), ("u", comp.inputs.size),
                                             ("p", comp.params.size)))  # fmt: skip
    fn = ca.Function("copy", [st, u, p], [st + 0 * u[0] + 0 * p[0], ca.SX.zeros(9)])
    call = BufferedCall(compile_function(fn).function)
    return _time_calls(call, np.zeros(comp.state.size), calls, rounds)


def _tick_call(scenario, generator: str):
    """A BufferedCall of the compiled tick with its inputs at Case 2's start."""
    from slungload.control.px4_params import flight_settings
    from slungload.control.px4_trajectory import Px4Trajectory
    from slungload.control.setpoint import SetpointSmoother
    from slungload.sim.prepare import prepare_run
    from slungload.sim.sensors import noise_vectors

    settings = flight_settings("slungload", scenario_generator=generator)
    px4 = generator == "px4"
    run = prepare_run(scenario, True, gains=settings.gains, duration_s=1.0,
                      trajectory=(settings.trajectory or Px4Trajectory()) if px4 else None,
                      smoother=None if px4 else SetpointSmoother())  # fmt: skip
    call = BufferedCall(run.build.compiled("tick"))
    X, noise, wind, t, par = call.inputs
    X[:] = run.initial_state
    par[:] = run.parameters
    noise[:] = noise_vectors(run.context.noise)[0]
    wind[:] = run.context.winds[0]
    return call


def ticks_us(scenario, ticks: int, rounds: int) -> tuple[float, float]:
    """Median microseconds per compiled tick, PX4's generator and the smoother, timed in
    alternating rounds of ``ticks`` closed-loop ticks (the state fed back)."""
    calls = {g: _tick_call(scenario, g) for g in ("px4", "smoother")}
    start = {g: c.inputs[0].copy() for g, c in calls.items()}
    times: dict[str, list[float]] = {g: [] for g in calls}
    for _ in range(rounds):
        for g, c in calls.items():
            X, x_next, ev = c.inputs[0], c.outputs[0], c.evaluate
            X[:] = start[g]
            t0 = time.perf_counter()
            for k in range(ticks):
                c.inputs[3][0] = 0.01 * k
                ev()
                X[:] = x_next
            times[g].append((time.perf_counter() - t0) / ticks)
    return (1e6 * statistics.median(times["px4"]), 1e6 * statistics.median(times["smoother"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--ticks", type=int, default=1000, help="closed-loop ticks a round")
    ap.add_argument("--rounds", type=int, default=21, help="alternating rounds (median)")
    args = ap.parse_args()
    scenario = load_scenario("case2")
    overhead = call_overhead_us(20000, 7)
    gen_us = isolated_us(20000, 7) - overhead
    smooth_us = isolated_us(20000, 7, "smoother") - overhead
    t_px4, t_smooth = ticks_us(scenario, args.ticks, args.rounds)
    result = {
        "generator_call_us": gen_us, "smoother_call_us": smooth_us,
        "python_call_overhead_us": overhead, "calls_per_tick": CALLS_PER_TICK,
        "smoother_calls_per_tick": SMOOTHER_CALLS_PER_TICK,
        "tick_px4_us": t_px4, "tick_smoother_us": t_smooth,
        "isolated_fraction_of_tick": CALLS_PER_TICK * gen_us / t_px4,
        "in_loop_fraction_of_tick":
            (t_px4 - t_smooth + SMOOTHER_CALLS_PER_TICK * smooth_us) / t_px4,
        "target_fraction": 0.10, "ticks_per_round": args.ticks, "rounds": args.rounds,
    }  # fmt: skip
    if args.json:
        print(json.dumps(result))
        return
    print(f"generator alone: {gen_us:.2f} us a call, {CALLS_PER_TICK} a tick (smoother "
          f"{smooth_us:.2f} us, {SMOOTHER_CALLS_PER_TICK} a tick; calling from Python, "
          f"{overhead:.2f} us, subtracted)")
    print(f"compiled tick, Case 2 with PC: {t_px4:.1f} us with PX4's generator, "
          f"{t_smooth:.1f} us with the smoother")
    print(f"generator's share of the tick: {100 * result['isolated_fraction_of_tick']:.1f} % "
          f"(isolated), {100 * result['in_loop_fraction_of_tick']:.1f} % "
          "(in the loop: the ticks' difference plus the smoother's calls); target < 10 %")


if __name__ == "__main__":
    main()
