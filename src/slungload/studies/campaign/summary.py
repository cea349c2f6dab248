"""Statistics of a campaign's runs table (``summary.json`` / ``summary.csv``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from slungload.jsonout import json_safe
from slungload.studies.campaign.columns import METRICS
from slungload.studies.campaign.spec import CampaignSpec

__all__ = ["summarize"]


def _stats(values) -> dict | None:
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    q = np.percentile(x, [5, 50, 95])
    return {"n": int(x.size), "mean": float(x.mean()),
            "std": float(x.std(ddof=1)) if x.size > 1 else 0.0, "min": float(x.min()),
            "p05": float(q[0]), "median": float(q[1]), "p95": float(q[2]),
            "max": float(x.max())}  # fmt: skip


def _group_stats(rows) -> dict:
    ok = rows[rows["status"] == "ok"]
    out = {"runs": int(len(rows)), "ok": int(len(ok)), "failed": int(len(rows) - len(ok)),
           "completed": int(ok["completed"].astype(bool).sum()) if len(ok) else 0,
           "metrics": {}}  # fmt: skip
    for m in METRICS:
        if m in ok.columns:
            s = _stats(ok[m])
            if s is not None:
                out["metrics"][m] = s
    errors = rows.loc[rows["status"] != "ok", "error"].dropna()
    if len(errors):
        out["errors"] = {str(k): int(v) for k, v in errors.str.split(":").str[0]
                         .value_counts().items()}  # fmt: skip
    return out


_COMPARED = ("t_m_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ", "peak_tension_n",
             "zeta_max_deg", "tilt_max_deg", "zeta_rms_error_deg")  # fmt: skip


def summarize(table, spec: CampaignSpec) -> tuple[dict, Any]:
    """Statistics of a campaign's table: per variation point and controller (``groups``,
    also returned flat as a DataFrame), per controller (``controllers``), and, with
    several controllers, paired comparisons of each against ``off`` (or the first):
    changes in % of the indicators over runs with the same point and seed."""
    import pandas as pd

    groups, flat = [], []
    controllers = [c.name for c in spec.controllers]
    for (point, ctrl), rows in table.groupby(["point", "controller"], sort=True):
        first = rows.iloc[0]
        params = {c: json_safe(first[c].item() if hasattr(first[c], "item") else first[c])
                  for c in spec.param_columns if c in rows.columns}  # fmt: skip
        g = {"point": int(point), "controller": str(ctrl), "params": params, **_group_stats(rows)}
        groups.append(g)
        line = {"point": int(point), "controller": str(ctrl), **params,
                **{k: g[k] for k in ("runs", "ok", "failed", "completed")}}  # fmt: skip
        for m, s in g["metrics"].items():
            for k in ("mean", "std", "median", "p05", "p95", "min", "max"):
                line[f"{m}_{k}"] = s[k]
        flat.append(line)
    order = {c: i for i, c in enumerate(controllers)}
    groups.sort(key=lambda g: (g["point"], order.get(g["controller"], len(order))))
    per_controller = {}
    for name in controllers:
        rows = table[table["controller"] == name]
        if len(rows):
            per_controller[name] = _group_stats(rows)
    comparison = {}
    present = [c for c in controllers if c in per_controller]
    if len(present) > 1:
        ref = "off" if "off" in present else present[0]
        ok = table[table["status"] == "ok"]
        base = ok[ok["controller"] == ref].set_index(["point", "replicate"])
        for name in present:
            if name == ref:
                continue
            other = ok[ok["controller"] == name].set_index(["point", "replicate"])
            pairs = base.merge(other, how="inner", left_index=True, right_index=True,
                               suffixes=("_ref", "_new"))
            entry: dict[str, Any] = {"pairs": int(len(pairs))}
            for m in _COMPARED:
                a = pairs[f"{m}_ref"].to_numpy(float)
                b = pairs[f"{m}_new"].to_numpy(float)
                keep = np.isfinite(a) & np.isfinite(b) & (a != 0)
                if keep.any():
                    change = 100 * (b[keep] - a[keep]) / a[keep]
                    entry[m] = {"pairs": int(keep.sum()), "mean_change_pct": float(change.mean()),
                                "median_change_pct": float(np.median(change)),
                                "mean_difference": float(np.mean(b[keep] - a[keep]))}
            comparison[f"{name}_vs_{ref}"] = entry
    summary = {"campaign": spec.name, "runs": int(len(table)),
               "ok": int((table["status"] == "ok").sum()) if len(table) else 0,
               "failed": int((table["status"] != "ok").sum()) if len(table) else 0,
               "parameters": list(spec.param_columns), "controllers": per_controller,
               "comparison": comparison, "groups": groups}  # fmt: skip
    return json_safe(summary), pd.DataFrame(flat)
