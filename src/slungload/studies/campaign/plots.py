"""Figures of a campaign's runs table (:mod:`slungload.studies.campaign`), as PNG files.

:func:`campaign_figures` draws, from the successful runs:

================= ===========================================================================
file              content
================= ===========================================================================
histograms.png    a histogram of each indicator, the controllers overlaid
boxplots.png      a box plot of each indicator per controller (PD vs off vs ..., when
                  several controllers are swept)
vs_<param>.png    each indicator against a swept parameter: every run (dots) and the mean
                  over the seeds (line), one line per controller and, when one other
                  parameter has at most 8 values, per value of it; non-numeric parameters
                  as box plots per value
================= ===========================================================================

Indicators without a finite value are left out. Figures are drawn with
:class:`matplotlib.figure.Figure` (no pyplot, no backend change).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from slungload.studies.campaign.columns import METRICS

__all__ = ["LABELS", "campaign_figures"]

LABELS = {
    "t_m_s": "t_m [s]",
    "t_m_window_start_s": "t_m, window start [s]",
    "I_zeta_deg_s": "I_zeta(t_m) [deg s]",
    "zeta_av_deg": "zeta_av [deg]",
    "E_prop_kJ": "E_prop [kJ]",
    "zeta_rms_error_deg": "swing estimate RMS error [deg]",
    "R_measured_rad2": "R measured [rad^2]",
    "peak_tension_n": "peak tension [N]",
    "zeta_max_deg": "max |zeta| [deg]",
    "tilt_max_deg": "max vehicle tilt [deg]",
    "mass_estimate_kg": "mass estimate [kg]",
    "mass_error_kg": "mass estimate error [kg]",
    "mass_error_pct": "mass estimate error [%]",
}
"""Axis labels of the plotted columns."""

_MAX_LINES = 8


def _metrics(ok) -> list[str]:
    return [m for m in METRICS
            if m in ok.columns and np.isfinite(ok[m].to_numpy(float)).any()]  # fmt: skip


def _grid(n: int):
    from matplotlib.figure import Figure

    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.\-]+", "_", name).strip("_") or "param"


def _histograms(ok, metrics, controllers, path: Path) -> Path:
    fig, axes = _grid(len(metrics))
    for ax, m in zip(axes, metrics, strict=True):
        finite = ok[m].to_numpy(float)
        finite = finite[np.isfinite(finite)]
        lo, hi = float(finite.min()), float(finite.max())
        bins = np.linspace(lo, hi, 21) if hi > lo else 10
        for c in controllers:
            x = ok.loc[ok["controller"] == c, m].to_numpy(float)
            x = x[np.isfinite(x)]
            if x.size:
                ax.hist(x, bins=bins, alpha=0.55, label=f"{c} (n={x.size})")
        ax.set_xlabel(LABELS.get(m, m))
        ax.set_ylabel("runs")
        ax.legend(fontsize="small")
    fig.suptitle("indicators over the campaign's runs")
    fig.savefig(path, dpi=90)
    return path


def _boxplots(ok, metrics, controllers, path: Path) -> Path:
    fig, axes = _grid(len(metrics))
    for ax, m in zip(axes, metrics, strict=True):
        data, labels = [], []
        for c in controllers:
            x = ok.loc[ok["controller"] == c, m].to_numpy(float)
            x = x[np.isfinite(x)]
            if x.size:
                data.append(x)
                labels.append(c)
        ax.boxplot(data, tick_labels=labels)
        ax.set_ylabel(LABELS.get(m, m))
    fig.suptitle("indicators per controller")
    fig.savefig(path, dpi=90)
    return path


def _numeric(series) -> bool:
    return series.dtype.kind in "fiu"


def _against(ok, param: str, params: list[str], metrics, controllers, path: Path) -> Path:
    fig, axes = _grid(len(metrics))
    others = [p for p in params if p != param]
    split = None
    if len(others) == 1 and 1 < ok[others[0]].nunique() <= _MAX_LINES:
        split = others[0]
    numeric = _numeric(ok[param])
    for ax, m in zip(axes, metrics, strict=True):
        if not numeric:
            values = sorted(ok[param].dropna().unique(), key=str)
            data = [ok.loc[ok[param] == v, m].to_numpy(float) for v in values]
            data = [d[np.isfinite(d)] for d in data]
            ax.boxplot(data, tick_labels=[str(v) for v in values])
            ax.tick_params(axis="x", labelrotation=30)
        else:
            for c in controllers:
                rows = ok[ok["controller"] == c]
                groups = [(None, rows)] if split is None else [
                    (v, rows[rows[split] == v]) for v in sorted(rows[split].dropna().unique())]
                for v, g in groups:
                    if not len(g):
                        continue
                    label = c if v is None else f"{c}, {split} = {v:g}" if isinstance(
                        v, float) else f"{c}, {split} = {v}"
                    if len(controllers) == 1 and v is not None:
                        label = f"{split} = {v:g}" if isinstance(v, float) else f"{split} = {v}"
                    x = g[param].to_numpy(float)
                    y = g[m].to_numpy(float)
                    keep = np.isfinite(x) & np.isfinite(y)
                    if not keep.any():
                        continue
                    (line,) = ax.plot([], [])
                    colour = line.get_color()
                    ax.plot(x[keep], y[keep], ".", color=colour, alpha=0.35, markersize=4)
                    mean = g[keep].groupby(param)[m].mean()
                    ax.plot(mean.index.to_numpy(float), mean.to_numpy(float), "-o",
                            color=colour, markersize=3, label=label)  # fmt: skip
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize="x-small")
        ax.set_xlabel(param)
        ax.set_ylabel(LABELS.get(m, m))
    fig.suptitle(f"indicators against {param}" + ("" if split is None else f" (per {split})"))
    fig.savefig(path, dpi=90)
    return path


def campaign_figures(table, spec, directory: str | Path) -> list[Path]:
    """Draw the figures of ``table`` (the runs table) into ``directory``; ``spec``: the
    campaign (its controllers and parameter columns). Returns the files written."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    ok = table[table["status"] == "ok"]
    if not len(ok):
        return []
    metrics = _metrics(ok)
    if not metrics:
        return []
    controllers = [c.name for c in spec.controllers if (ok["controller"] == c.name).any()]
    files = [_histograms(ok, metrics, controllers, directory / "histograms.png"),
             _boxplots(ok, metrics, controllers, directory / "boxplots.png")]
    params = [p for p in spec.param_columns if p in ok.columns]
    for p in params:
        if ok[p].nunique() > 1:
            files.append(_against(ok, p, params, metrics, controllers,
                                  directory / f"vs_{_safe(p)}.png"))  # fmt: skip
    return files
