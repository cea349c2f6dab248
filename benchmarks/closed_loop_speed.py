"""Real-time factor of the whole closed loop, Case 2 with payload control, per engine.

Plant (five RK4 steps a tick), sensors, both flight computers (Eq. 38, FGDF, payload
control, collision avoidance, set-point generators, cascades, force reconstruction,
Theorem 1) through :func:`slungload.sim.runner.run_scenario`, compile cache warm (a first
short run fills it). ``compiled``: one C call per tick; ``stepped``: the same stages
called one by one from Python. ``--json`` prints one JSON object. Target: the compiled
engine >= 400 x real time on one core.
"""

from __future__ import annotations

import statistics
import time

from slungload.jsonout import json_text
from slungload.limits import Limit, OneLineParser
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

DURATION = Limit(1.0, 3600.0, "s")
"""--duration's range (at least 100 ticks: a rate from fewer says little)."""
REPEATS = Limit(1, 100, integer=True)


def _median_wall(scenario, engine: str, duration: float, repeats: int) -> float:
    run_scenario(scenario, True, duration_s=0.1, engine=engine)  # warm the compile cache
    walls = []
    for _ in range(repeats):
        t = time.perf_counter()
        run_scenario(scenario, True, duration_s=duration, engine=engine)
        walls.append(time.perf_counter() - t)
    return statistics.median(walls)


def main() -> None:
    ap = OneLineParser(prog="closed_loop_speed.py", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--duration", type=DURATION, default=30.0, help="simulated seconds")
    ap.add_argument("--repeats", type=REPEATS, default=3)
    args = ap.parse_args()
    scenario = load_scenario("case2")
    ticks = round(args.duration / 0.01)
    result = {"simulated_s": args.duration, "repeats": args.repeats,
              "target_real_time_factor": 400.0}  # fmt: skip
    for engine in ("compiled", "stepped"):
        wall = _median_wall(scenario, engine, args.duration, args.repeats)
        result[engine] = {"real_time_factor": args.duration / wall,
                          "us_per_tick": 1e6 * wall / ticks}  # fmt: skip
    result["real_time_factor"] = result["compiled"]["real_time_factor"]
    if args.json:
        print(json_text(result))
        return
    for engine in ("compiled", "stepped"):
        r = result[engine]
        print(f"closed loop, Case 2 with PC, {engine}: {r['real_time_factor']:.0f} x real time, "
              f"{r['us_per_tick']:.1f} us per 10 ms tick")
    print("(target: compiled >= 400 x)")


if __name__ == "__main__":
    main()
