"""The paper's figures (Sec. 4.5, Figs. 6-15) from closed-loop runs, as PNG files.

:func:`case_figures` draws, for the one or two runs of one case (payload control off
and/or on, overlaid where the paper overlays them):

===================== ===================================================== ==============
file                  content                                               paper
===================== ===================================================== ==============
formation_error.png   e_r with its threshold and t_m; for a "speed" stop     6a, 10a, 14
                      criterion e_gamma = |gamma_bar - gamma| and e_rs
swing.png             true zeta (deg) and zeta_dot (deg/s)                   9, 13, 15
swing_estimate.png    true, measured zeta_m and estimated zeta; true and     11, 12
                      estimated zeta_dot (runs with an FGDF only)
covariance.png        trace of the FGDF's nominal covariance E               10b
forces.png            vehicle 1's control and disturbance forces, true and   7, 8
                      estimated, three NED components (PC-off run, or the
                      only run; ``forces-pc-on.png`` for the PC-on run of
                      a pair)
mass_estimate.png     both mass methods (pair with its band, paper's), the   6b
                      mass used, the true mass (scenarios that estimate it)
tension.png           cable tensions                                         (not shown)
===================== ===================================================== ==============

Series that are missing or all-NaN are skipped, and so is a figure with nothing to draw.
The figure numbers in the titles are the paper's for its cases ``case1``..``case3``; other
scenarios get no number. The backend is set to Agg when :func:`case_figures` is called,
never at import.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["FIGURE_FILES", "PAPER_FIGURES", "case_figures", "new_figure"]


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=None, **kwargs):
    """(Figure, axes) like ``pyplot.subplots``, without pyplot: no global figure manager,
    no backend switch (safe in notebooks and worker processes)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)

#: File names in the order a report shows them.
FIGURE_FILES = (
    "formation_error.png",
    "swing.png",
    "swing_estimate.png",
    "covariance.png",
    "forces.png",
    "forces-pc-on.png",
    "mass_estimate.png",
    "tension.png",
)

#: The paper's figure numbers, per case and file (absent: the paper has no such figure).
PAPER_FIGURES: dict[str, dict[str, str]] = {
    "case1": {
        "formation_error.png": "Fig. 6a",
        "mass_estimate.png": "Fig. 6b",
        "forces.png": "Figs. 7-8",
        "swing.png": "Fig. 9",
    },
    "case2": {
        "formation_error.png": "Fig. 10a",
        "covariance.png": "Fig. 10b",
        "swing_estimate.png": "Figs. 11-12",
        "swing.png": "Fig. 13",
    },
    "case3": {
        "formation_error.png": "Fig. 14",
        "swing.png": "Fig. 15",
    },
}

# Okabe-Ito colours, distinguishable with the common colour-vision deficiencies: PC off
# blue, PC on vermillion; estimates orange, measurements grey, truth black.
_COLOR = {False: "#0072B2", True: "#D55E00"}
_STYLE = {False: "-", True: "--"}  # PC on dashed, so an overlap still shows both runs
_ESTIMATE = "#E69F00"
_GREEN = "#009E73"
_PURPLE = "#CC79A7"


def _label(run) -> str:
    return "PC on" if run.payload_control else "PC off"


def _get(run, key: str) -> np.ndarray | None:
    """The series ``key`` as a float array, or None when missing or all-NaN."""
    a = run.series.get(key)
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    if a.size == 0 or not np.any(np.isfinite(a)):
        return None
    return a


def _title(case: str, file: str, what: str) -> str:
    fig = PAPER_FIGURES.get(case, {}).get(file)
    tag = f"paper {fig}" if fig else "not in the paper"
    return f"{case}: {what} ({tag})"


def _mark_t_m(ax, runs, *, label: bool = True) -> None:
    """Vertical lines at each completed run's t_m (solid: window end, dotted: start)."""
    for r in runs:
        ind = r.indicators
        if not ind.completed or ind.t_m_window_end_s is None:
            continue
        c = _COLOR[r.payload_control]
        ax.axvline(ind.t_m_window_end_s, color=c, ls="--", lw=1.0,
                   label=f"t_m {_label(r)} = {ind.t_m_window_end_s:.1f} s (window end)"
                   if label else None)  # fmt: skip
        if ind.t_m_window_start_s is not None:
            ax.axvline(ind.t_m_window_start_s, color=c, ls=":", lw=1.0,
                       label=f"window start = {ind.t_m_window_start_s:.1f} s"
                       if label else None)  # fmt: skip


def _shade_disturbances(ax, scenario, *, label: bool = True) -> None:
    for j, d in enumerate(getattr(scenario, "disturbances", ())):
        ax.axvspan(d.t_start_s, d.t_end_s, color="0.85", zorder=0,
                   label=f"a_sp^(D) on agent {d.agent}" if label and j == 0 else None)  # fmt: skip


def _finish(fig, ax_list, path: Path, outside: bool = False) -> Path:
    """Grid and legend on each axes (``outside``: right of it, for crowded ones), save,
    close."""
    for ax in ax_list:
        ax.grid(True, alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        if handles and outside:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        elif handles:
            ax.legend(fontsize=8, loc="best", framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


def _formation_error(case, runs, directory: Path) -> Path | None:
    sc = runs[0].scenario
    stop = sc.stop
    file = "formation_error.png"
    if stop.kind == "speed":
        panels = [("gamma_error_m", "e_gamma = |gamma_bar - gamma| (m)", None),
                  ("e_rs", "e_rs = |[eps_1; eps_2]| (m/s)", stop.threshold)]  # fmt: skip
        what = "formation geometry e_gamma (a) and speed error e_rs (b)"
    else:
        panels = [("e_r", "e_r (m, m/s mixed)", stop.threshold)]
        what = "formation residual e_r"
    if not any(_get(r, k) is not None for r in runs for k, _, _ in panels):
        return None
    fig, axes = new_figure(len(panels), 1, figsize=(8, 3.2 * len(panels) + 0.6),
                             sharex=True, squeeze=False)  # fmt: skip
    axes = axes[:, 0]
    for i, (ax, (key, ylabel, threshold)) in enumerate(zip(axes, panels, strict=True)):
        positive = True
        for r in runs:
            t, y = _get(r, "t_s"), _get(r, key)
            if t is None or y is None:
                continue
            ax.plot(t, y, color=_COLOR[r.payload_control], ls=_STYLE[r.payload_control],
                    lw=1.2, label=_label(r))  # fmt: skip
            positive &= bool(np.all(y[np.isfinite(y)] > 0))
        if positive and ax.lines:
            ax.set_yscale("log")
        if threshold is not None:
            ax.axhline(threshold, color="k", ls="-.", lw=1.0, label=f"threshold {threshold:g}")
        if key == "gamma_error_m":
            ax.axhline(sc.formation.r_sph_m, color="0.4", ls=":", lw=1.0,
                       label=f"R_sph = {sc.formation.r_sph_m:g} m")  # fmt: skip
        if key in ("e_r", "e_rs"):
            _mark_t_m(ax, runs)
        _shade_disturbances(ax, sc)
        ax.set_ylabel(ylabel)
        if len(panels) > 1:
            ax.set_title(f"({'ab'[i]})", loc="left", fontsize=9)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(_title(case, file, what), fontsize=10)
    return _finish(fig, axes, directory / file, outside=True)


def _swing(case, runs, directory: Path) -> Path | None:
    file = "swing.png"
    if not any(_get(r, "zeta_rad") is not None for r in runs):
        return None
    fig, axes = new_figure(2, 1, figsize=(8, 6.2), sharex=True)
    for r in runs:
        t = _get(r, "t_s")
        for ax, key in zip(axes, ("zeta_rad", "zeta_dot_rad_s"), strict=True):
            y = _get(r, key)
            if t is not None and y is not None:
                ax.plot(t, np.degrees(y), color=_COLOR[r.payload_control], lw=1.0,
                        ls=_STYLE[r.payload_control],
                        label=f"true, {_label(r)}")  # fmt: skip
    z = runs[0].scenario.stop.zeta_threshold_deg
    axes[0].axhline(z, color="k", ls="-.", lw=0.8, label=f"±{z:g} deg")
    axes[0].axhline(-z, color="k", ls="-.", lw=0.8)
    _mark_t_m(axes[0], runs)
    axes[0].set_ylabel("zeta (deg)")
    axes[1].set_ylabel("zeta_dot (deg/s)")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title("(a) swing angle", loc="left", fontsize=9)
    axes[1].set_title("(b) swing rate", loc="left", fontsize=9)
    pc = "with and without PC" if len(runs) > 1 else _label(runs[0])
    fig.suptitle(_title(case, file, f"swing angle and rate, {pc}"), fontsize=10)
    return _finish(fig, axes, directory / file, outside=True)


def _has_estimate(run) -> bool:
    """Whether the run had a swing filter (Case 1 has none: its zeta_hat stays 0)."""
    filtered = (run.scenario.estimation.payload_mass_kg is not None
                or _get(run, "trace_E") is not None)  # fmt: skip
    return filtered and _get(run, "zeta_hat_rad") is not None


def _swing_estimate(case, runs, directory: Path) -> Path | None:
    file = "swing_estimate.png"
    est = [r for r in runs if _has_estimate(r) and _get(r, "t_s") is not None]
    if not est:
        return None
    fig, axes = new_figure(2, len(est), figsize=(7 * len(est), 6.2), sharex=True,
                             squeeze=False)  # fmt: skip
    for j, r in enumerate(est):
        t = _get(r, "t_s")
        a, b = axes[0, j], axes[1, j]
        zm = _get(r, "zeta_m_rad")
        if zm is not None:
            a.plot(t, np.degrees(zm), color="0.6", lw=0.5, alpha=0.8,
                   label="measured zeta_m (Eq. 38)")  # fmt: skip
        for ax, key, color, ls, lab in (
                (a, "zeta_rad", "k", "-", "true"),
                (a, "zeta_hat_rad", _ESTIMATE, "--", "estimated (FGDF)"),
                (b, "zeta_dot_rad_s", "k", "-", "true"),
                (b, "zeta_dot_hat_rad_s", _ESTIMATE, "--", "estimated (FGDF)")):  # fmt: skip
            y = _get(r, key)
            if y is not None:
                ax.plot(t, np.degrees(y), color=color, ls=ls, lw=1.0, label=lab)
        zt = _get(r, "zeta_rad")
        if zt is not None:  # the noisy measurement must not hide the rest
            lim = 1.5 * np.nanmax(np.abs(np.degrees(zt))) + 0.5
            a.set_ylim(-lim, lim)
        a.set_ylabel("zeta (deg)")
        b.set_ylabel("zeta_dot (deg/s)")
        b.set_xlabel("t (s)")
        top, bottom = "abcdefgh"[j], "abcdefgh"[len(est) + j]  # (a) (b) / (c) (d)
        a.set_title(f"({top}) swing angle, {_label(r)}", loc="left", fontsize=9)
        b.set_title(f"({bottom}) swing rate, {_label(r)}", loc="left", fontsize=9)
    fig.suptitle(_title(case, file, "true, measured and estimated swing"), fontsize=10)
    return _finish(fig, axes.ravel(), directory / file)


def _covariance(case, runs, directory: Path) -> Path | None:
    file = "covariance.png"
    drawn = [(r, _get(r, "t_s"), _get(r, "trace_E")) for r in runs]
    drawn = [d for d in drawn if d[1] is not None and d[2] is not None]
    if not drawn:
        return None
    fig, ax = new_figure(figsize=(8, 3.8))
    for r, t, y in drawn:
        # the covariance does not depend on the data: PC off and on coincide
        ax.plot(t, y, color=_COLOR[r.payload_control], lw=1.2,
                ls="--" if r.payload_control else "-", label=f"tr E, {_label(r)}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("trace E (rad² + rad²/s²)")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    fig.suptitle(_title(case, file, "FGDF nominal covariance trace"), fontsize=10)
    return _finish(fig, [ax], directory / file)


def _forces(case, run, directory: Path, file: str) -> Path | None:
    t = _get(run, "t_s")
    pairs = (("f_c_true_1_n", "f_c_hat_1_n", "control force f_c1"),
             ("f_d_true_1_n", "f_d_hat_1_n", "disturbance force f_d1"))  # fmt: skip
    if t is None or not any(_get(run, k) is not None for p in pairs for k in p[:2]):
        return None
    fig, axes = new_figure(3, 2, figsize=(11, 7.5), sharex=True)
    for col, (k_true, k_hat, name) in enumerate(pairs):
        f_true, f_hat = _get(run, k_true), _get(run, k_hat)
        for i, comp in enumerate("xyz"):
            ax = axes[i, col]
            # the noisy estimate thin and translucent underneath, the real force on top
            if f_hat is not None and np.any(np.isfinite(f_hat[:, i])):
                ax.plot(t, f_hat[:, i], color=_ESTIMATE, lw=0.6, alpha=0.7, zorder=2,
                        label="estimated")  # fmt: skip
            if f_true is not None and np.any(np.isfinite(f_true[:, i])):
                ax.plot(t, f_true[:, i], color="k", lw=1.3, zorder=3, label="real")
            ax.set_ylabel(f"{name.split()[-1]} {comp}, NED (N)")
            ax.set_title(f"({'abcdef'[2 * i + col]}) {name}, {comp} (NED)", loc="left",
                         fontsize=9)  # fmt: skip
        axes[2, col].set_xlabel("t (s)")
    paper = PAPER_FIGURES.get(case, {}).get("forces.png") if file == "forces.png" else None
    tag = f"paper {paper}" if paper else "cf. paper Figs. 7-8 (Case 1)"
    fig.suptitle(f"{case}: vehicle 1's real and estimated forces, {_label(run)} ({tag})",
                 fontsize=10)  # fmt: skip
    return _finish(fig, axes.ravel(), directory / file)


def _mass_estimate(case, runs, directory: Path) -> Path | None:
    """Both methods' estimates (the ``pair`` one with its 2-sigma band), the mass the
    flight software used, the true mass (a step where the payload changes) and the
    reported last-window mean; (b) zooms on the true mass."""
    file = "mass_estimate.png"
    est = [r for r in runs if r.scenario.estimation.payload_mass_kg is None]
    drawn = [(r, _get(r, "t_s"), _get(r, "mass_pair_kg")) for r in est]
    drawn = [d for d in drawn if d[1] is not None and d[2] is not None]
    if not drawn:
        return None
    fig, axes = new_figure(2, 1, figsize=(8, 6.4), sharex=True)
    r, t, pair = drawn[0]
    sd = _get(r, "mass_sd_kg")
    paper = _get(r, "mass_paper_kg")
    used = _get(r, "mass_used_kg")
    true = _get(r, "payload_mass_true_kg")
    if true is None:
        true = np.full(t.shape, r.scenario.system.payload.mass_kg)
    window = r.scenario.estimation.mass_average_last_s
    last = t >= t[-1] - window
    for ax in axes:
        if sd is not None:
            ax.fill_between(t, pair - 2 * sd, pair + 2 * sd, color=_COLOR[False], alpha=0.2,
                            lw=0, label="pair: +-2 sd")  # fmt: skip
        ax.plot(t, pair, color=_COLOR[False], lw=1.0,
                label="pair method (both thrust directions)")  # fmt: skip
        if paper is not None:
            ax.plot(t, paper, color=_COLOR[True], lw=1.0,
                    label="paper's method (Theorem 1 on f_d~ = -m a_VC|_I, LP)")
        if used is not None:
            ax.plot(t, used, color=_ESTIMATE, ls="--", lw=1.2,
                    label="mass the flight software used")  # fmt: skip
        if r.mass_estimate_kg is not None and np.isfinite(r.mass_estimate_kg):
            ax.plot(t[last], np.full(int(last.sum()), r.mass_estimate_kg), color=_GREEN, lw=2.5,
                    label=f"{r.mass_method}: mean of the last {window:g} s = "
                    f"{r.mass_estimate_kg:.2f} kg")  # fmt: skip
        ax.plot(t, true, color="k", ls="-.", lw=1.0, label="true mass")
        ax.set_ylabel("payload mass m_l (kg)")
    settled = t >= t[0] + 0.25 * (t[-1] - t[0])
    lo, hi = float(np.min(true[settled])), float(np.max(true[settled]))
    pad = max(0.05 * hi, 0.25 * (hi - lo))
    axes[1].set_ylim(lo - pad, hi + pad)
    axes[0].set_ylim(bottom=min(0.0, float(np.nanmin(pair[settled]))))
    axes[0].set_title("(a) whole run", loc="left", fontsize=9)
    axes[1].set_title("(b) whole run, mass axis zoomed on the true mass (its range after the "
                      "first 25 % of the run)", loc="left", fontsize=9)  # fmt: skip
    axes[1].set_xlabel("t (s)")
    fig.suptitle(_title(case, file, "payload mass estimates"), fontsize=10)
    return _finish(fig, axes, directory / file)


def _tension(case, runs, directory: Path) -> Path | None:
    file = "tension.png"
    drawn = [(r, _get(r, "t_s"), _get(r, "tension_n")) for r in runs]
    drawn = [d for d in drawn if d[1] is not None and d[2] is not None]
    if not drawn:
        return None
    fig, axes = new_figure(2, 1, figsize=(8, 6), sharex=True)
    for r, t, y in drawn:
        y = y.reshape(len(t), -1)
        for i, ax in enumerate(axes[: y.shape[1]]):
            ax.plot(t, y[:, i], color=_COLOR[r.payload_control], lw=1.0,
                    ls=_STYLE[r.payload_control], alpha=0.85,
                    label=f"cable {i + 1}, {_label(r)}")  # fmt: skip
    for i, ax in enumerate(axes):
        ax.set_ylabel(f"tension T_{i + 1} (N)")
        ax.set_title(f"({'ab'[i]}) cable {i + 1}", loc="left", fontsize=9)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(_title(case, file, "cable tensions"), fontsize=10)
    return _finish(fig, axes, directory / file)


def case_figures(runs: Sequence, directory: str | Path) -> list[Path]:
    """Draw the paper's figures for the runs of one case into ``directory``.

    Parameters
    ----------
    runs : one or two :class:`~slungload.sim.runner.RunResult` of the same scenario
        (payload control off and/or on).
    directory : where the PNG files go (created if needed).

    Returns
    -------
    The files written, in the order of :data:`FIGURE_FILES`.
    """
    runs = sorted(runs, key=lambda r: bool(r.payload_control))  # PC off first
    if not runs:
        return []
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    case = runs[0].scenario.name
    out: list[Path | None] = [
        _formation_error(case, runs, directory),
        _swing(case, runs, directory),
        _swing_estimate(case, runs, directory),
        _covariance(case, runs, directory),
        _forces(case, runs[0], directory, "forces.png"),
    ]
    if len(runs) > 1:
        out.append(_forces(case, runs[-1], directory, "forces-pc-on.png"))
    out += [_mass_estimate(case, runs, directory), _tension(case, runs, directory)]
    return [p for p in out if p is not None]
