"""Files of a bound: ``bound-<scenario>.json`` (the summary), ``.npz`` (trajectories),
``.png`` (the optimal transfer), and for a sweep ``sweep-<scenario>.json`` / ``.png``
(T* against the swing limit, with the analytic floor)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from slungload.jsonout import json_text
from slungload.optimal.problem import swing_floor_s

__all__ = ["write_bound", "write_sweep", "plot_bound", "plot_sweep"]


def plot_bound(bound, path: Path) -> Path:
    """The optimal transfer: midpoint and payload along the transfer, vehicle speed and
    acceleration, swing angle, jerk; limits dashed."""
    from slungload.analysis.plots import new_figure

    tr, lim = bound.trajectory, bound.problem.limits
    t = tr.t_s
    fig, ax = new_figure(5, 1, figsize=(8, 11), sharex=True)
    mid = 0.5 * (tr.x[:, 0:3] + tr.x[:, 3:6])
    d = bound.problem.target_midpoint(bound.t_star_s) - mid[0]
    e = d[0:2] / max(np.hypot(*d[0:2]), 1e-9)
    ax[0].plot(t, (mid[:, 0:2] - mid[0, 0:2]) @ e, label="formation midpoint")
    ax[0].plot(t, (tr.r_l[:, 0:2] - mid[0, 0:2]) @ e, label="payload")
    ax[0].set_ylabel("along the transfer (m)")
    for i, o in ((1, 0), (2, 3)):
        ax[1].plot(t, np.hypot(tr.x[:, 7 + o], tr.x[:, 8 + o]), label=f"vehicle {i}")
        ax[2].plot(t, np.hypot(tr.x[:, 14 + o], tr.x[:, 15 + o]), label=f"vehicle {i}")
        ax[4].plot(t, tr.j[:, o:o + 2] @ e, label=f"vehicle {i}", drawstyle="steps-post")
    ax[1].axhline(lim.speed_xy_m_s, color="0.4", ls="--", lw=1, label="speed limit")
    ax[1].set_ylabel("speed (m/s)")
    ax[2].axhline(lim.acc_xy_m_s2, color="0.4", ls="--", lw=1, label="MPC_ACC_HOR")
    ax[2].set_ylabel("|a_xy| (m/s^2)")
    ax[3].plot(t, np.degrees(tr.x[:, 6]), label="zeta")
    for s in (1, -1):
        ax[3].axhline(s * bound.zeta_max_deg, color="0.4", ls="--", lw=1)
    ax[3].set_ylabel("zeta (deg)")
    ax[4].axhline(lim.jerk_m_s3, color="0.4", ls="--", lw=1, label="MPC_JERK_AUTO")
    ax[4].axhline(-lim.jerk_m_s3, color="0.4", ls="--", lw=1)
    ax[4].set_ylabel("jerk along (m/s^3)")
    ax[4].set_xlabel("t (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle(f"{bound.problem.scenario_name}: time-optimal transfer, T* = "
                 f"{bound.t_star_s:.2f} s at |zeta| <= {bound.zeta_max_deg:g} deg")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def plot_sweep(bounds, path: Path, points: dict | None = None) -> Path:
    """T* against the swing limit, the analytic floor (rest-to-rest only) and, in
    ``points`` (label -> (zeta_max deg, transfer time s)), other controllers' points."""
    from slungload.analysis.plots import new_figure

    fig, ax = new_figure(1, 1, figsize=(7, 4.5))
    z = np.array([b.zeta_max_deg for b in bounds])
    ax.plot(z, [b.t_star_s for b in bounds], "o-", label="T* (time-optimal transfer)")
    first = bounds[0].problem
    if first.rest_to_rest and first.distance_m > 0:
        zz = np.linspace(z.min(), z.max(), 100)
        ax.plot(zz, [swing_floor_s(first.distance_m, math.radians(v), float(first.params[3]))
                     for v in zz], "--", color="0.4",
                label="floor 2 sqrt(D / (g tan zeta_max))")  # fmt: skip
    for label, (zx, ty) in (points or {}).items():
        ax.plot([zx], [ty], "s", label=label)
    ax.set_xlabel("swing limit zeta_max (deg)")
    ax.set_ylabel("transfer time (s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{first.scenario_name}: transfer time against the swing limit")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def write_bound(bound, directory: Path) -> list[Path]:
    """bound-<scenario>-<zeta>deg.json, .npz and .png in ``directory``."""
    stem = f"bound-{bound.problem.scenario_name}-{bound.zeta_max_deg:g}deg"
    directory.mkdir(parents=True, exist_ok=True)
    js = directory / f"{stem}.json"
    js.write_text(json_text(bound.summary(), indent=2))
    npz = directory / f"{stem}.npz"
    np.savez(npz, **bound.arrays())
    return [js, npz, plot_bound(bound, directory / f"{stem}.png")]


def write_sweep(bounds, directory: Path) -> list[Path]:
    """sweep-<scenario>.json (T* per swing limit) and .png in ``directory``."""
    name = bounds[0].problem.scenario_name
    directory.mkdir(parents=True, exist_ok=True)
    js = directory / f"sweep-{name}.json"
    js.write_text(json_text([{k: b.summary()[k] for k in (
        "zeta_max_deg", "t_star_s", "t_m_s", "floor_s", "active_constraints", "success")}
        for b in bounds], indent=2))  # fmt: skip
    return [js, plot_sweep(bounds, directory / f"sweep-{name}.png")]
