# %% [markdown]
# # The time-optimal transfer against the swing limit
#
# How fast can the two vehicles carry the payload 20 m (Case 2) when the swing must stay
# below zeta_max? This example
#
# 1. solves the time-optimal transfer (`slungload.optimal.transfer_bound`) at several
#    swing limits and draws T* against zeta_max with the analytic floor
#    2 sqrt(D / (g tan zeta_max));
# 2. flies the payload controllers in the full rigid-body closed loop (`compare`) and puts
#    each one's point on the same figure: its largest |zeta| and its t_m less the stop
#    criterion's hold (the time it took to arrive, counted as T* is).
#
# Run: `python examples/04_time_optimal.py [--short] [--out DIR]` (`--short`: three swing
# limits on a coarse grid and three controllers).

# %%
import numpy as np
from _common import options

from slungload.analysis.transfer_report import plot_sweep
from slungload.optimal.bound import transfer_bound
from slungload.sim.scenario import load_scenario
from slungload.studies.compare import compare

args = options("04_time_optimal", "T* against the swing limit, with every controller's point")
limits = (1.5, 2.5, 4.0) if args.short else (1.0, 1.5, 2.0, 2.5, 3.0, 4.0)
intervals = 30 if args.short else 60
controllers = ("mpc", "nmpc", "ocp") if args.short else ("pd", "shaper", "mpc", "nmpc", "ocp")
case2 = load_scenario("case2")

# %% [markdown]
# ## T* at each swing limit

# %%
bounds = [transfer_bound(case2, z, n_intervals=intervals) for z in limits]
for b in bounds:
    print(f"zeta_max {b.zeta_max_deg:4g} deg: T* = {b.t_star_s:6.2f} s, floor "
          f"{b.floor_s:6.2f} s, active: {', '.join(b.active)}")

# %% [markdown]
# ## The controllers in the closed loop

# %%
result = compare(["case2"], controllers)
hold = bounds[0].hold_s
points = {}
for row in result.rows:
    if row["completed"]:
        points[row["controller"]] = (row["max_zeta_deg"], row["t_m_s"] - hold)
        print(f"{row['controller']:>7}: t_m {row['t_m_s']:.2f} s (arrival {row['t_m_s'] - hold:.2f}"
              f" s), max |zeta| {row['max_zeta_deg']:.2f} deg")
path = plot_sweep(bounds, args.out / "time_optimal_sweep.png", points)
print(f"figure: {path}")
print("T* (s):", np.round([b.t_star_s for b in bounds], 3).tolist())
