# %% [markdown]
# # PD against MPC in closed-loop simulation
#
# 1. The paper's Case 2 (a 20 m step of the reference, no wind) and Case 3 (a moving
#    reference in wind) with payload control off, Eq. 47's PD law and the OSQP MPC:
#    the indicators table and overlays of the swing angle;
# 2. a small campaign over noise seeds: how the swing varies with the sensor noise draw,
#    per controller.
#
# Run: `python examples/03_pd_vs_mpc.py [--short] [--out DIR]` (the full run simulates
# the cases to their end, three seeds each, and a campaign of 8 seeds).

# %%
import time

import numpy as np
from _common import options, save

from slungload.analysis.plots import new_figure
from slungload.studies.campaign import run_campaign
from slungload.studies.compare import compare

args = options("03_pd_vs_mpc", "PD against MPC")
CONTROLLERS = ("off", "pd", "mpc")
# Both sections fly the same MPC: `mpc` is the long-horizon transport MPC (mpc.mode
# "transport", the default, with the feedforward PC law it declares); the campaign names
# it "mpc-transport".
MPC_MODE = "transport"
CAMPAIGN_CONTROLLERS = ("off", "pd", "mpc-transport")
duration = 60.0 if args.short else None  # s; None: each case's own duration
seeds = 1 if args.short else 3
if args.short:
    print("--short: every compared run is cut to 60 s of simulated time (the cases run "
          "120-150 s), one seed each; the campaign runs 30 s, 2 seeds. A t_m 'not reached' "
          "means the stop criterion was not met within the cut run.")
print(f"MPC: mode {MPC_MODE} (pc_law feedforward) in the comparison and in the campaign")

# %% [markdown]
# ## Case 2 and Case 3: off, PD and MPC
# `compare` writes `comparison.md`, overlays (`compare-case*.png`) and the linear pole
# maps (`poles-case*.png`) into its folder.

# %%
start = time.perf_counter()
result = compare(["case2", "case3"], CONTROLLERS, seeds, duration_s=duration,
                 out=args.out / "compare", overwrite=True)
print(f"compared in {time.perf_counter() - start:.1f} s")
print(result.markdown())
for entry in result.table:
    t_m = entry["t_m_s"]["mean"]
    cut = f" within the {duration:g} s run (--short)" if duration else ""
    t_m = f"not reached{cut}" if t_m is None else f"{t_m:.2f} s"
    print(f"settling time t_m: {entry['scenario']} {entry['controller']}: {t_m} "
          f"({entry['completed']} of {entry['runs']} runs completed)")
for png in sorted((args.out / "compare").glob("*.png")):
    print(f"figure: {png}")

# %%
fig, axes = new_figure(1, 2, figsize=(10, 4))
for ax, key, label in ((axes[0], "t_m_s", "settling time t_m [s]"),
                       (axes[1], "zeta_av_deg", "mean |zeta| up to t_m [deg]")):
    for k, scenario in enumerate(("case2", "case3")):
        for j, controller in enumerate(CONTROLLERS):
            entry = next(e for e in result.table
                         if e["scenario"] == scenario and e["controller"] == controller)
            value = entry[key]["mean"]
            value = np.nan if value is None else value
            ax.bar(k * 4 + j, value, color=("0.5", "tab:blue", "tab:orange")[j],
                   label=controller if k == 0 else None)
    ax.set_xticks([1, 5], ["case2", "case3"])
    ax.set_ylabel(label)
    ax.grid(alpha=0.3, axis="y")
axes[0].legend()
fig.suptitle("indicators per controller (missing bar: stop criterion not met"
             + (f" within the {duration:g} s run)" if duration else ")"))
fig.tight_layout()
save(fig, args.out, "indicators.png")

# %% [markdown]
# ## A small campaign over noise seeds
# The same noise seeds for every controller (paired); in-process here (`scheduler =
# "inline"`); leave it out to run on a local Dask cluster, one worker per core.

# %%
spec = {"campaign": {
    "name": "example-seeds", "scenario": "case2", "seed": 1,
    "replicates": 2 if args.short else 8, "controllers": list(CAMPAIGN_CONTROLLERS),
    "run": {"duration_s": 30.0 if args.short else 150.0},
}}
start = time.perf_counter()
campaign = run_campaign(spec, scheduler="inline" if args.short else None,
                        out=args.out / "campaign", progress=False)
print(f"campaign: {campaign.runs} runs ({campaign.failed} failed) in "
      f"{time.perf_counter() - start:.1f} s")
table = campaign.table
for controller in CAMPAIGN_CONTROLLERS:
    sel = table[table["controller"] == controller]["zeta_max_deg"]
    print(f"campaign peak swing zeta_max: {controller}: mean {sel.mean():.3f} deg, "
          f"spread {sel.min():.3f} .. {sel.max():.3f} deg over {len(sel)} seeds")
for png in sorted((args.out / "campaign" / "plots").glob("*.png")):
    print(f"figure: {png}")

fig, ax = new_figure(figsize=(6, 4))
data = [table[table["controller"] == c]["zeta_max_deg"].to_numpy()
        for c in CAMPAIGN_CONTROLLERS]
ax.boxplot(data, tick_labels=list(CAMPAIGN_CONTROLLERS))
ax.set_ylabel("peak swing angle zeta_max [deg]")
cut = f", runs cut to {spec['campaign']['run']['duration_s']:g} s" if args.short else ""
ax.set_title(f"Case 2 over {len(data[0])} noise seeds{cut}")
ax.grid(alpha=0.3, axis="y")
fig.tight_layout()
save(fig, args.out, "campaign_peak_swing.png")
