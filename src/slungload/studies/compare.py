"""Payload controllers against each other: off, the paper's PD (Eq. 47) and the MPC.

:func:`compare` runs every scenario with every controller over a number of seeds (sensor
noise) and returns one row per run with the Sec. 4.4 indicators, a table of their mean
and spread per scenario and controller, and the solve statistics of each controller that
keeps them (the MPC's and the nonlinear MPC's: solve time, iterations, failed solves) over
all its runs. With ``out`` it writes ``comparison.json``, ``comparison.md`` and overlay
plots per scenario (seed 0): swing angle, formation error and agent 1's shaft power.

Controllers: ``"off"`` (no payload control) and every payload controller of the registry
(:mod:`slungload.sim.registry`): ``"pd"`` (Eq. 47), ``"mpc"``
(:mod:`slungload.control.swing_mpc`, compiled, in the scenario's ``mpc.mode``, by
default ``transport``: it plans the set points through the ``feedforward`` law),
``"shaper"`` (a ZV / ZVD input shaper on the reference,
:mod:`slungload.control.input_shaper`, which tunes itself to the linearised closed loop
at the on-board model where the scenario does not give its mode), ``"damper"`` and any
you registered. Each sets itself up and flies its own PC law (its plug-in's ``prepare``
and ``pc_law``; the paper's Eq. 43 unless it says otherwise). Each row also
holds ``max_zeta_deg``, the largest |zeta| over the samples the indicators judge (up to
t_m when the maneuver completed), deg.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slungload.jsonout import json_text
from slungload.params import ParameterError
from slungload.sim.registry import names

__all__ = ["CONTROLLERS", "controller_names", "Comparison", "compare", "max_zeta_deg",
           "run_with_controller"]

CONTROLLERS = ("off", "pd", "mpc")
"""The default comparison: no payload control, the paper's PD and the MPC."""
INDICATOR_KEYS = ("t_m_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ", "completed")
TABLE_KEYS = ("t_m_s", "I_zeta_deg_s", "zeta_av_deg", "max_zeta_deg", "E_prop_kJ")


def max_zeta_deg(result) -> float:
    """max |zeta| (deg) of a RunResult over the samples its indicators judge (up to t_m
    when the maneuver completed, the whole record otherwise)."""
    t = result.series["t_s"]
    until = result.summary.get("indicators_until_s")
    n = t.size if until is None else int(np.searchsorted(t, until, side="right"))
    zeta = np.asarray(result.series["zeta_rad"][:n], float)
    return float(np.degrees(np.nanmax(np.abs(zeta)))) if zeta.size else float("nan")


def controller_names() -> tuple[str, ...]:
    """``"off"`` and the registered payload controllers."""
    return ("off", *names("payload_controller"))


def run_with_controller(scenario, controller: str, seed: int, duration_s=None, *,
                        estimator=None, progress=None, profile=None):  # fmt: skip
    """(RunResult, the MPC's stats or None) of ``scenario`` under ``controller`` (``"off"``
    or a registered payload controller, which sets itself up and picks its PC law:
    :func:`~slungload.sim.runner.run_scenario`). ``progress``: run_scenario's
    callable(k, n); ``profile``: the PX4 parameter profile (default the packaged
    ``slungload``)."""
    from slungload.sim.runner import run_scenario

    if controller == "off":
        return run_scenario(scenario, False, seed=seed, duration_s=duration_s,
                            estimator=estimator, progress=progress, profile=profile), None
    result = run_scenario(scenario, True, seed=seed, duration_s=duration_s,
                          payload_controller=controller, estimator=estimator,
                          progress=progress, profile=profile)  # fmt: skip
    return result, getattr(result.plugins.get("payload_controller"), "stats", None)


@dataclass
class Comparison:
    """Rows (one per scenario, controller and seed), the aggregate table, the MPC's
    solve times (ms: median, p99, max over all its solves; None without MPC runs) and, per
    controller that keeps them (mpc, nmpc), its solve statistics (``solver_stats``)."""

    rows: list[dict]
    table: list[dict]
    mpc_solve_ms: dict | None
    bounds: list[dict] | None = None
    solver_stats: dict | None = None

    def to_json(self) -> dict:
        out = {"results": self.rows, "mpc_solve_ms": self.mpc_solve_ms, "table": self.table,
               "solver_stats": self.solver_stats or {}}
        if self.bounds:
            out["bound"] = self.bounds[0]
            out["bounds"] = self.bounds
        return out

    def markdown(self) -> str:
        head = ("| scenario | controller | runs | completed | t_m (s) | I_zeta (deg s) | "
                "zeta_av (deg) | max zeta (deg) | E_prop (kJ) |")  # fmt: skip
        lines = [head, "|---|---|---|---|---|---|---|---|---|"]
        for r in self.table:
            cells = []
            for key in TABLE_KEYS:
                mean, sd = r[key]["mean"], r[key]["std"]
                cells.append("-" if mean is None else f"{mean:.4g} +- {sd:.2g}")
            lines.append(f"| {r['scenario']} | {r['controller']} | {r['runs']} | "
                         f"{r['completed']} | " + " | ".join(cells) + " |")
        for b in self.bounds or []:
            failed = "; IPOPT did not converge" if b.get("success") is False else ""
            lines.append(f"| {b['scenario']} | bound (T* {b['t_star_s']:.4g} s + hold{failed}) "
                         f"| - | - | {b['t_m_s']:.4g} | - | - | {b['zeta_max_deg']:.4g} (limit) "
                         "| - |")
        if self.solver_stats:
            lines.append("")
        for controller, st in (self.solver_stats or {}).items():
            ms = st["solve_ms"]
            lines.append(f"{controller} solve time: median {ms['median']:.3f} ms, p99 "
                         f"{ms['p99']:.3f} ms, max {ms['max']:.3f} ms over {st['solves']} "
                         f"solves; OSQP iterations median {st['iterations_median']:.0f}; "
                         f"failed solves {st['fallbacks']}.")  # fmt: skip
        return "\n".join(lines) + "\n"


def _aggregate(rows: list[dict]) -> list[dict]:
    table = []
    order = {c: i for i, c in enumerate(dict.fromkeys(r["controller"] for r in rows))}
    keys = sorted({(r["scenario"], r["controller"]) for r in rows},
                  key=lambda k: (k[0], order[k[1]]))  # fmt: skip
    for scenario, controller in keys:
        sel = [r for r in rows if r["scenario"] == scenario and r["controller"] == controller]
        entry = {"scenario": scenario, "controller": controller, "runs": len(sel),
                 "completed": sum(bool(r["completed"]) for r in sel)}  # fmt: skip
        for key in TABLE_KEYS:
            vals = np.array([r[key] for r in sel if r[key] is not None], float)
            entry[key] = ({"mean": float(vals.mean()), "std": float(vals.std(ddof=0)),
                           "min": float(vals.min()), "max": float(vals.max())}
                          if vals.size else {"mean": None, "std": None})  # fmt: skip
        table.append(entry)
    return table


def _overlay(name: str, runs: dict, directory: Path) -> Path:
    from slungload.analysis.plots import new_figure

    # Okabe-Ito colours (colour-blind safe), each controller its own line style too
    colors = ("#0072B2", "#D55E00", "#009E73", "#E69F00", "#CC79A7", "#56B4E9", "#000000")
    styles = ("-", "--", "-.", ":")
    fig, axes = new_figure(3, 1, figsize=(9, 8), sharex=True)
    for i, (controller, r) in enumerate(runs.items()):
        s = r.series
        kw = {"label": controller, "lw": 1, "color": colors[i % len(colors)],
              "ls": styles[i % len(styles)]}
        axes[0].plot(s["t_s"], np.degrees(s["zeta_rad"]), **kw)
        axes[1].semilogy(s["t_s"], s["e_r"], **kw)
        axes[2].plot(s["t_s"], s["power_1_w"] / 1e3, **kw)
    axes[0].set_ylabel("zeta (deg)")
    axes[1].set_ylabel("formation residual e_r\n(m and m/s mixed)")
    axes[2].set_ylabel("agent 1 shaft power (kW)")
    axes[2].set_xlabel("t (s)")
    for ax, title in zip(axes, ("(a) swing angle", "(b) formation residual e_r (Sec. 4.4)",
                                "(c) agent 1's shaft power"), strict=True):
        ax.set_title(title, loc="left", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{name}: payload controllers compared (seed 0)")
    path = directory / f"compare-{name}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def compare(scenarios, controllers=CONTROLLERS, seeds: int = 1, *, out=None,
            duration_s=None, overwrite: bool = False, estimator=None,
            progress: bool = False, bound: bool = False,
            profile=None) -> Comparison:  # fmt: skip
    """Run each scenario (case name, path or Scenario) with each controller for seeds
    0 .. seeds-1 (see the module docstring). ``out`` is checked before running and written
    atomically; ``overwrite`` replaces earlier slungload results there. ``progress``: a
    bar on stderr of simulated seconds over all runs, naming the run being done. ``bound``:
    add each scenario's time-optimal transfer (:func:`slungload.optimal.transfer_bound` at
    the scenario's ``mpc.zeta_max_deg``): T* and T* counted as t_m (plus the stop
    criterion's hold) with the same profile's limits. ``profile``: the PX4 parameter profile
    of every run (name or path; default ``slungload``)."""
    from slungload.output_dir import check_dir, results_dir
    from slungload.sim.scenario import Scenario, load_scenario

    if out is not None:
        check_dir(out, "compare", overwrite=overwrite)

    if seeds < 1:
        raise ParameterError(f"seeds = {seeds!r}: must be >= 1")
    for c in controllers:
        if c not in controller_names():
            raise ParameterError(f"controller = {c!r}: must be one of "
                                 f"{', '.join(controller_names())}")  # fmt: skip
    from slungload.progress import progress_bar
    from slungload.sim.runner import check_run_start

    loaded = [spec if isinstance(spec, Scenario) else load_scenario(spec) for spec in scenarios]
    for sc in loaded:  # names and memory, once, before anything runs
        check_run_start(sc, duration_s, estimator=estimator)
    if bound:  # the bound's problem posed (cheap) before the runs, so a bad one costs none
        from slungload.optimal.problem import check_arrival_speed, transfer_problem

        for sc in loaded:
            try:
                check_arrival_speed(transfer_problem(sc, zeta_max_deg=sc.mpc.zeta_max_deg,
                                                     profile=profile))  # fmt: skip
            except ParameterError as exc:
                raise ParameterError(f"the bound of scenario {sc.name!r} (at mpc.zeta_max_deg "
                                     f"= {sc.mpc.zeta_max_deg:g} deg): {exc}") from None
    planned = [(sc, c, seed) for sc in loaded for c in controllers
               if c == "off" or sc.estimation.payload_mass_kg is not None  # Case 1: off only
               for seed in range(seeds)]  # fmt: skip

    def span_s(sc) -> float:
        return float(duration_s or sc.duration_s)

    bar = progress_bar(sum(span_s(sc) for sc, _, _ in planned), "compare", " simulated s",
                       enabled=progress)  # fmt: skip
    rows, solve_ms, first_runs = [], {}, {}
    with bar:
        for i, (sc, controller, seed) in enumerate(planned):
            bar.set_description(f"{sc.name} {controller} seed {seed} (run {i + 1} of "
                                f"{len(planned)})")  # fmt: skip
            start, span = bar.n, span_s(sc)

            def tick(k, n, start=start, span=span):
                bar.update(start + span * k / max(n, 1) - bar.n)

            result, stats = run_with_controller(sc, controller, seed, duration_s,
                                                estimator=estimator, profile=profile,
                                                progress=tick if progress else None)  # fmt: skip
            bar.update(start + span - bar.n)
            ind = result.indicators.to_dict()
            rows.append({"scenario": sc.name, "controller": controller, "seed": seed,
                         **{k: ind[k] for k in INDICATOR_KEYS},
                         "max_zeta_deg": max_zeta_deg(result)})  # fmt: skip
            if stats is not None:
                entry = solve_ms.setdefault(controller, {"ms": [], "iterations": [],
                                                         "fallbacks": 0})  # fmt: skip
                entry["ms"] += list(np.asarray(stats.solve_s) * 1e3)
                entry["iterations"] += list(stats.iterations)
                entry["fallbacks"] += len(stats.fallback_ticks)
            if seed == 0:
                first_runs.setdefault(sc.name, {})[controller] = result
    solvers = {c: _solver_summary(e) for c, e in solve_ms.items() if e["ms"]}
    mpc = solvers["mpc"]["solve_ms"] if "mpc" in solvers else None
    bounds = None
    if bound:
        from slungload.optimal.bound import transfer_bound

        bounds = []
        for spec in scenarios:
            sc = spec if isinstance(spec, Scenario) else load_scenario(spec)
            b = transfer_bound(sc, sc.mpc.zeta_max_deg, profile=profile)
            bounds.append({"scenario": sc.name, "t_star_s": b.t_star_s, "t_m_s": b.t_m_s,
                           "zeta_max_deg": b.zeta_max_deg, "floor_s": b.floor_s,
                           "active_constraints": list(b.active),
                           "success": b.solution.success})  # fmt: skip
    comparison = Comparison(rows, _aggregate(rows), mpc, bounds, solvers)
    if out is not None:
        with results_dir(out, "compare", overwrite=overwrite) as d:
            poles = _pole_section(list(first_runs), scenarios, d)
            (d / "comparison.json").write_text(json_text(comparison.to_json(), indent=2))
            (d / "comparison.md").write_text(comparison.markdown() + poles)
            for name, runs in first_runs.items():
                _overlay(name, runs, d)
    return comparison


def _solver_summary(entry: dict) -> dict:
    """A controller's solves over all its runs: time (ms: median, p99, max), OSQP's
    iterations (median), how many, how many failed (fallbacks)."""
    t = np.asarray(entry["ms"])
    return {"solve_ms": {"median": float(np.median(t)), "p99": float(np.percentile(t, 99)),
                         "max": float(t.max())},
            "iterations_median": float(np.median(entry["iterations"])),
            "solves": int(t.size), "fallbacks": int(entry["fallbacks"])}  # fmt: skip


def _pole_section(names, specs, directory: Path) -> str:
    """Markdown table (and a pole plot per scenario) of the swing mode of the linear model
    under no PC and PD (:func:`payload_control_modes`)."""
    from slungload.analysis.linear_analysis import (
        payload_control_modes,
        plot_payload_control_poles,
    )
    from slungload.sim.onboard_model import onboard_model
    from slungload.sim.scenario import Scenario, load_scenario

    directory.mkdir(parents=True, exist_ok=True)
    lines = ["", "Swing mode of the linear model with the cascade closed by each law:", "",
             "| scenario | law | swing pole (1/s) | damping | w_n (rad/s) |",
             "|---|---|---|---|---|"]  # fmt: skip
    for spec in specs:
        sc = spec if isinstance(spec, Scenario) else load_scenario(spec)
        if sc.name not in names or sc.estimation.payload_mass_kg is None:
            continue
        modes = payload_control_modes(onboard_model(sc).linearization(),
                                      sc.payload_control.k_p_m_rad_s2,
                                      sc.payload_control.k_d_m_rad_s)  # fmt: skip
        plot_payload_control_poles(modes, directory / f"poles-{sc.name}.png")
        for m in modes:
            p = m.swing_pole
            lines.append(f"| {sc.name} | {m.law} | {p.real:.4f} +- {p.imag:.4f}j | "
                         f"{m.damping:.3f} | {m.frequency_rad_s:.3f} |")
    return "\n".join(lines) + "\n"

