# %% [markdown]
# # Stability and observability
#
# 1. Poles, damping and swing period of the linearised point-mass model (Sec. 3.1)
#    against the formation width |gamma_bar| and the cable length L (a plot);
# 2. observability ranks of the full linear model for each measurement set, and of the
#    swing subsystem from the measured swing angle;
# 3. the closed-loop swing mode, linearised exactly from the flight software's own 100 Hz
#    tick, per payload-control law and gain (`slungload.analysis.closed_loop`).
#
# Run: `python examples/02_stability_observability.py [--short] [--out DIR]`.

# %%
import time

import numpy as np
from _common import options, save

from slungload.analysis.closed_loop import LAWS, format_table, swing_table
from slungload.analysis.linear_analysis import analyse
from slungload.analysis.plots import new_figure
from slungload.control.cascade import CascadeGains
from slungload.model.linear import linearize
from slungload.params import Formation, PointMassParams

args = options("02_stability_observability", "Stability and observability")
BASE = {"vehicle_mass_kg": 70.0, "payload_mass_kg": 100.0}
DRAGS = (0.0, 2000.0)  # payload swing damping d, N m s/rad: none, and some


def swing(width_m: float, length_m: float, drag: float = 0.0):
    """The linear analysis at |gamma_bar| = width along y (NED m), cable length L (m)."""
    p = PointMassParams(**BASE, cable_length_m=length_m, payload_drag_n_m_s_rad=drag)
    return analyse(linearize(p, Formation(gamma_bar_m=(0.0, width_m, 0.0))))


# %% [markdown]
# ## Swing period and damping against the formation width and the cable length

# %%
n = 8 if args.short else 30
widths = np.linspace(2.0, 28.0, n)  # L = 15 m: |gamma_bar| < 2 L
lengths = np.linspace(6.0, 40.0, n)  # |gamma_bar| = 10 m
sweeps = {}
for drag in DRAGS:
    by_width = [swing(w, 15.0, drag) for w in widths]
    by_length = [swing(10.0, L, drag) for L in lengths]
    sweeps[drag] = (by_width, by_length)


def swing_damping(result) -> float:
    s = result.swing_poles[np.argmax(result.swing_poles.imag)]
    return float(-s.real / abs(s))


fig, axes = new_figure(2, 2, figsize=(10, 7), sharex="col")
for drag, (by_width, by_length) in sweeps.items():
    label = f"d = {drag:g} N m s/rad"
    axes[0, 0].plot(widths, [r.swing_period_s for r in by_width], label=label)
    axes[0, 1].plot(lengths, [r.swing_period_s for r in by_length], label=label)
    axes[1, 0].plot(widths, [swing_damping(r) for r in by_width], label=label)
    axes[1, 1].plot(lengths, [swing_damping(r) for r in by_length], label=label)
axes[0, 0].set_ylabel("swing period [s]")
axes[1, 0].set_ylabel("swing damping ratio [-]")
axes[1, 0].set_xlabel("formation width |gamma_bar| [m] (L = 15 m)")
axes[1, 1].set_xlabel("cable length L [m] (|gamma_bar| = 10 m)")
for ax in axes.flat:
    ax.grid(alpha=0.3)
axes[0, 0].legend()
fig.tight_layout()
save(fig, args.out, "swing_vs_width_and_length.png")

case2 = swing(10.0, 15.0)
print(f"swing at |gamma_bar| = 10 m, L = 15 m: {case2.swing_frequency_rad_s:.4f} rad/s, "
      f"period {case2.swing_period_s:.3f} s")
print("poles of the full model at that hover [1/s]:")
for s, wn, z in zip(case2.modes.poles, case2.modes.wn_rad_s, case2.modes.damping, strict=True):
    print(f"  {s.real + 0.0:+.4g} {s.imag + 0.0:+.4g}j   wn {wn:.4g} rad/s   damping {z:.3g}")
damped = sweeps[DRAGS[1]][0][int(np.argmin(abs(widths - 10.0)))]
print(f"with d = {DRAGS[1]:g} N m s/rad at |gamma_bar| ~ 10 m: swing damping ratio "
      f"{swing_damping(damped):.4f}")

fig, ax = new_figure(figsize=(6, 4.5))
for drag, marker in zip(DRAGS, ("o", "x"), strict=True):
    pts = np.concatenate([r.swing_poles for r in sweeps[drag][0]])
    ax.plot(pts.real, pts.imag, marker, ms=4, ls="none", label=f"d = {drag:g} N m s/rad")
ax.axvline(0, color="k", lw=0.6)
ax.set_xlabel("Re s [1/s]")
ax.set_ylabel("Im s [rad/s]")
ax.set_title("swing poles over the formation width (L = 15 m)")
ax.grid(alpha=0.3)
ax.legend()
fig.tight_layout()
save(fig, args.out, "swing_poles.png")

# %% [markdown]
# ## Observability per measurement set

# %%
print("observability ranks at |gamma_bar| = 10 m, L = 15 m:")
for label, rank in case2.full_observability_ranks.items():
    print(f"  full model (14 states) measuring {label}: rank {rank} of 14")
print(f"  swing subsystem (zeta, zeta_dot) from zeta: rank {case2.swing_observability_rank} "
      "of 2")
print(f"controllability rank of (A, B): {case2.full_controllability_rank} of 14")

# %% [markdown]
# ## Closed-loop swing damping per payload-control law and gain
# Each configuration builds and linearises the closed loop once (a few seconds); the
# laws and gains are parameters of that build.

# %%
vel_i = CascadeGains().vel_xy_i
if args.short:
    gains, delays = ((9.0, 2.0),), (4,)
else:
    gains = tuple((kp, kd) for kp in (3.0, 9.0, 15.0) for kd in (2.0, 0.0, -2.0))
    delays = (0, 4)
start = time.perf_counter()
rows = swing_table(gamma_bars=((0.0, 10.0, 0.0),), vel_xy_i=(vel_i,), laws=LAWS,
                   pc_gains=gains, delays=delays)
print(f"closed loop in {time.perf_counter() - start:.1f} s")
print(format_table(rows))
for r in rows:
    print(f"closed-loop swing damping: law {r.law}, k_p {r.k_p:g}, k_d {r.k_d:g}, delay "
          f"{r.delay_ticks[0]}: {r.mode.damping_ratio:.4f} (period {r.mode.period_s:.3f} s)")

fig, ax = new_figure(figsize=(8, 4.5))
labels = [f"{r.law}\n({r.k_p:g}, {r.k_d:g})\nd{r.delay_ticks[0]}" for r in rows]
ax.bar(range(len(rows)), [r.mode.damping_ratio for r in rows],
       color=["0.5" if r.law == "off" else "tab:blue" if r.law == "paper" else "tab:green"
              for r in rows])
ax.set_xticks(range(len(rows)), labels, fontsize=7)
ax.set_ylabel("closed-loop swing damping ratio [-]")
ax.set_title("swing mode of the linearised 100 Hz closed loop (k_p, k_d), delay ticks")
ax.grid(alpha=0.3, axis="y")
fig.tight_layout()
save(fig, args.out, "closed_loop_swing_damping.png")
