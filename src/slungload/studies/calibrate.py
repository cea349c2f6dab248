"""Calibration of the parameters the paper does not publish, against its Table 2.

The paper gives the plant (Table 1) but not its vehicles' gains and limits nor how the
set point reaches them ("based on PX4"). :func:`calibrate` identifies a small set of them,
:data:`PARAMETERS` (PX4 names, each in a stated range that PX4 allows and a loaded 70 kg
octarotor would fly with), with PX4's jerk-limited generator
(:mod:`slungload.control.px4_trajectory`) on top of the ``base`` profile's cascade:

1. the objective is the RMS relative error of Table 2's six absolute figures (Case 2
   without and with PC: t_m, I_zeta, E_prop; t_m at the window end, the indicators'
   convention); a run whose maneuver does not complete costs 1 per missing figure;
2. a global search: scipy's differential evolution (Sobol initial population, deferred
   updating), every generation's points evaluated on the campaign engine
   (:mod:`slungload.studies.campaign`: Dask workers each holding one compiled closed
   loop; a build with PX4's generator takes the horizontal position and velocity gains
   as run parameters, so no point recompiles);
3. a local refinement (Nelder-Mead from the best point, bounded by clipping);
4. one-at-a-time sweeps through the optimum (each parameter over its range, the others
   fixed; :func:`sweep` for any point), each point run on Case 2 and Case 3: the
   sensitivity of every fitted and predicted figure, and the evidence when a figure
   cannot reach its target within the ranges;
5. with no refit, the prediction of Table 3 (Case 3 without and with PC) and Case 1's
   attitude and mass estimate.

:class:`Calibration` holds it all; ``to_json()`` is ``slungload calibrate --json``'s
object, :meth:`Calibration.profile_toml` the ``paper-calibrated`` profile's file.
"""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from slungload.params import ParameterError

__all__ = ["CalibParameter", "PARAMETERS", "TARGETS", "PREDICTIONS", "Calibration",
           "calibrate", "evaluate_points", "sweep"]


@dataclass(frozen=True)
class CalibParameter:
    """One calibrated parameter: its PX4 ``name``, range [``low``, ``high``] in ``unit``
    and why that range."""

    name: str
    low: float
    high: float
    unit: str
    why: str


PARAMETERS: tuple[CalibParameter, ...] = (
    CalibParameter("MPC_ACC_HOR", 2.0, 5.0, "m/s^2",
                   "PX4's minimum 2; at most the cascade's horizontal limit MPC_ACC_HOR_MAX 5"),
    CalibParameter("MPC_JERK_AUTO", 1.0, 8.0, "m/s^3",
                   "PX4's minimum 1; up to twice PX4's default 4 for a heavy-lift vehicle"),
    CalibParameter("MPC_XY_CRUISE", 3.0, 8.0, "m/s",
                   "PX4's minimum 3; at most 8 m/s for a 170 kg formation with a 15 m sling"),
    CalibParameter("MPC_XY_P", 0.3, 1.5, "1/s",
                   "inside PX4's [0, 2]; below 0.3 the formation barely holds"),
    CalibParameter("MPC_XY_VEL_P_ACC", 1.2, 3.0, "1/s",
                   "PX4's minimum 1.2; up to 3 (PX4 allows 5)"),
    CalibParameter("MPC_XY_VEL_I_ACC", 0.02, 0.6, "1/s^2",
                   "inside PX4's [0, 60], around its default 0.4 and our 0.1"),
)  # fmt: skip
"""The calibrated parameters and their ranges."""

#: Table 2 (Case 2): the fitted figures, paper values; key (case, pc, indicator column).
TARGETS: dict[tuple[str, bool, str], float] = {
    ("case2", False, "t_m_s"): 71.2, ("case2", True, "t_m_s"): 42.1,
    ("case2", False, "I_zeta_deg_s"): 299.71, ("case2", True, "I_zeta_deg_s"): 172.03,
    ("case2", False, "E_prop_kJ"): 995.7, ("case2", True, "E_prop_kJ"): 589.6,
}
#: Table 3 (Case 3): predicted with no refit.
PREDICTIONS: dict[tuple[str, bool, str], float] = {
    ("case3", False, "t_m_s"): 60.4, ("case3", True, "t_m_s"): 44.8,
    ("case3", False, "I_zeta_deg_s"): 62.60, ("case3", True, "I_zeta_deg_s"): 34.76,
    ("case3", False, "E_prop_kJ"): 845.6, ("case3", True, "E_prop_kJ"): 630.5,
}
#: Case 1: agent 1's steady attitude (deg) and the mass estimate (kg), predicted.
CASE1_PAPER = {"phi_deg": 7.88, "theta_deg": -0.71, "alpha_deg": 7.91, "mass_kg": 99.76}

MISSING_COST = 1.0
"""Objective contribution of a figure whose run did not complete (a relative error of 100 %)."""

_SHORT = {"t_m_s": "t_m", "I_zeta_deg_s": "I_zeta", "E_prop_kJ": "E_prop"}


def _label(key) -> str:
    case, pc, col = key
    return f"{case} PC {'on' if pc else 'off'} {_SHORT[col]}"


# --------------------------------------------------------------------------- evaluation
def _changes(values: Mapping[str, float]) -> dict[str, Any]:
    return {"setpoint_generator": "px4", **{f"px4.{k}": float(v) for k, v in values.items()}}


def _tasks(points: Sequence[Mapping[str, float]], base_profile: str, pcs=(False, True)):
    from slungload.studies.campaign.controllers import controller
    from slungload.studies.campaign.plan import RunTask

    tasks = []
    for p, values in enumerate(points):
        for pc in pcs:
            c = controller("pd" if pc else "off")
            opts = {"profile": base_profile, "stop_at_final": True}
            tasks.append(RunTask(uuid.uuid4().hex[:20], len(tasks), p, 0, 0, c,
                                 _changes(values), opts, {}))  # fmt: skip
    return tasks


class _Evaluator:
    """Runs points on the campaign engine: a Dask client (or inline, one after another)."""

    def __init__(self, client, base_profile: str):
        self.client = client
        self.base_profile = base_profile
        self.runs = 0
        self.run_seconds = 0.0

    def rows(self, scenario, points, pcs=(False, True)) -> list[list[dict]]:
        """Per point, the campaign rows of its runs (PC off, on)."""
        from slungload.studies.campaign.execute import execute_run, run_dask

        tasks = _tasks(points, self.base_profile, pcs)
        got: dict[str, dict] = {}
        if self.client is None:
            for t in tasks:
                got[t.run_id] = execute_run(scenario, t)
        else:
            run_dask(self.client, SimpleNamespace(base=scenario), tasks,
                     lambda row: got.__setitem__(row["run_id"], row),
                     window=max(8, 2 * len(tasks)), batch=1)  # fmt: skip
        self.runs += len(tasks)
        self.run_seconds += sum(float(r.get("wall_s", 0.0)) for r in got.values())
        out: list[list[dict]] = [[] for _ in points]
        for t in tasks:
            out[t.point].append(got[t.run_id])
        return out


def _figures(rows: Sequence[dict], case: str, pcs=(False, True)) -> dict:
    out = {}
    for pc, row in zip(pcs, rows, strict=True):
        for col in _SHORT:
            ok = row.get("status") == "ok" and row.get("completed")
            v = row.get(col) if ok else None
            out[(case, pc, col)] = None if v is None or not math.isfinite(v) else float(v)
    return out


def _cost(figures: Mapping, targets: Mapping) -> float:
    errs = []
    for key, paper in targets.items():
        v = figures.get(key)
        errs.append(MISSING_COST if v is None else (v - paper) / paper)
    return float(np.sqrt(np.mean(np.square(errs))))


def evaluate_points(points: Sequence[Mapping[str, float]], *, base_profile: str = "slungload",
                    scheduler: str | None = "inline", workers: int | None = None,
                    case: str = "case2") -> list[dict]:  # fmt: skip
    """Case ``case``'s figures (PC off and on) at each of ``points`` (PX4 name -> value,
    on PX4's generator over ``base_profile``): a list of {(case, pc, column): value}."""
    from slungload.sim.scenario import load_scenario

    scenario = load_scenario(case)
    with _client(scheduler, workers) as client:
        ev = _Evaluator(client, base_profile)
        return [_figures(r, case) for r in ev.rows(scenario, points)]


class _client:
    """Context: None for ``"inline"``, else the campaign engine's Dask client."""

    def __init__(self, scheduler, workers):
        self.scheduler, self.workers, self._cm = scheduler, workers, None

    def __enter__(self):
        if self.scheduler == "inline":
            return None
        from slungload.studies.campaign.execute import dask_client

        self._cm = dask_client(self.scheduler, self.workers)
        return self._cm.__enter__()

    def __exit__(self, *exc):
        if self._cm is not None:
            return self._cm.__exit__(*exc)
        return False


# --------------------------------------------------------------------------- result
@dataclass
class Calibration:
    """A calibration's outcome (:func:`calibrate`).

    ``fitted``: name -> value (the profile's, rounded to 3 significant digits: what the
    ``paper-calibrated`` profile holds and what every figure here is computed with);
    ``parameters``: the :class:`CalibParameter` s; ``fitted_figures`` / ``predicted_figures``:
    (case, pc, column) -> ours; ``case1``: agent 1's attitude and the mass estimate;
    ``sweeps``: name -> list of (value, figures) through the optimum, figures Case 2's and
    Case 3's (PC off and on); ``history``: every
    evaluated point (values, cost); ``evaluations``; ``wall_s``.
    """

    fitted: dict[str, float]
    parameters: tuple[CalibParameter, ...]
    cost: float
    fitted_figures: dict
    predicted_figures: dict
    case1: dict
    sweeps: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    evaluations: int = 0
    runs: int = 0
    wall_s: float = 0.0
    base_profile: str = "slungload"
    settings: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ derived figures
    @staticmethod
    def _residuals(figures: Mapping, targets: Mapping) -> list[dict]:
        out = []
        for key, paper in targets.items():
            v = figures.get(key)
            out.append({"figure": _label(key), "paper": paper, "ours": v,
                        "rel_error_pct": None if v is None else 100 * (v - paper) / paper})
        return out

    @staticmethod
    def _reductions(figures: Mapping, targets: Mapping) -> list[dict]:
        out = []
        cases = sorted({k[0] for k in targets})
        for case in cases:
            for col in _SHORT:
                p_off, p_on = targets[(case, False, col)], targets[(case, True, col)]
                o_off, o_on = figures.get((case, False, col)), figures.get((case, True, col))
                paper = 100 * (p_on - p_off) / p_off
                ours = None if o_off is None or o_on is None else 100 * (o_on - o_off) / o_off
                out.append({"figure": f"{case} {_SHORT[col]} change with PC", "paper_pct": paper,
                            "ours_pct": ours,
                            "difference_pp": None if ours is None else ours - paper})
        return out

    def sensitivity(self) -> list[dict]:
        """Per parameter and figure (fitted, then predicted): the change of the figure (%)
        per 10 % of the parameter's range, from the sweep's points either side of the
        optimum (None where the optimum's or both neighbours' figure is missing)."""
        out = []
        at_optimum = {**self.fitted_figures, **self.predicted_figures}
        for p in self.parameters:
            pts = self.sweeps.get(p.name, [])
            x0 = self.fitted[p.name]
            below = [(x, f) for x, f in pts if x < x0]
            above = [(x, f) for x, f in pts if x > x0]
            lo = max(below, key=lambda t: t[0]) if below else None
            hi = min(above, key=lambda t: t[0]) if above else None
            for key in (*TARGETS, *PREDICTIONS):
                f0 = at_optimum.get(key)
                vals = [(x, f.get(key)) for x, f in (lo, hi) if f is not None] \
                    if lo or hi else []  # fmt: skip
                pairs = [(x, v) for x, v in vals if v is not None]
                slope = None
                if f0 and pairs:
                    xs = [x0] + [x for x, _ in pairs]
                    ys = [f0] + [v for _, v in pairs]
                    if max(xs) > min(xs):
                        k = np.polyfit(xs, ys, 1)[0]
                        slope = 100 * k * 0.1 * (p.high - p.low) / f0
                out.append({"parameter": p.name, "figure": _label(key),
                            "pct_per_10pct_range": slope})
        return out

    def to_json(self) -> dict:
        return {
            "fitted": self.fitted,
            "ranges": {p.name: {"low": p.low, "high": p.high, "unit": p.unit, "why": p.why}
                       for p in self.parameters},
            "cost_rms_rel_error": self.cost,
            "residuals_fitted": self._residuals(self.fitted_figures, TARGETS),
            "residuals_predicted": self._residuals(self.predicted_figures, PREDICTIONS),
            "reductions": self._reductions(self.fitted_figures, TARGETS)
            + self._reductions(self.predicted_figures, PREDICTIONS),
            "case1": self.case1,
            "sensitivity": self.sensitivity(),
            "sweeps": {n: [{"value": x, "table2_rms_rel_error": _cost(f, TARGETS),
                            **{_label(k): v for k, v in f.items()
                               if k in TARGETS or k in PREDICTIONS}}
                           for x, f in pts] for n, pts in self.sweeps.items()},
            "evaluations": self.evaluations, "runs": self.runs, "wall_s": self.wall_s,
            "base_profile": self.base_profile, "settings": self.settings,
        }  # fmt: skip

    def profile_toml(self) -> str:
        """The ``paper-calibrated`` profile's file: the base profile's parameters with the
        generator switched to PX4's and the fitted values."""
        from slungload.control.px4_params import SUPPORTED, load_profile
        from slungload.control.px4_trajectory import Px4Trajectory

        base = load_profile(self.base_profile)
        params = dict(base.params) | self.fitted
        for name, spec in SUPPORTED.items():  # the generator's other settings: PX4's defaults
            kind, attr = spec.targets[-1].split(".")[:2]  # a target may index: "a.b.0"
            if kind == "trajectory" and name not in params:
                params[name] = getattr(Px4Trajectory(), attr)
        lines = ['description = """Calibrated against Table 2 of the paper (Case 2 without '
                 'and with PC: t_m, I_zeta, E_prop) by `slungload calibrate`: PX4\'s '
                 f'trajectory generator over the {self.base_profile!r} cascade, with '
                 + ", ".join(self.fitted) + ' fitted. Case 3 and Case 1 are predictions."""',
                 'setpoint_generator = "px4"', "",
                 f"# RMS relative error on Table 2: {100 * self.cost:.2f} % "
                 f"({self.evaluations} evaluations, {self.wall_s:.0f} s)", "[px4]"]  # fmt: skip
        lines += [f"{k} = {float(v)!r}" for k, v in params.items()]
        return "\n".join(lines) + "\n"


def _round(x: float) -> float:
    return float(f"{x:.3g}")


# --------------------------------------------------------------------------- the search
def calibrate(*, maxiter: int = 5, popsize: int = 4, refine_evals: int = 30,
              sweep_points: int = 5, seed: int = 0, scheduler: str | None = None,
              workers: int | None = None, base_profile: str = "slungload",
              parameters: Sequence[CalibParameter] = PARAMETERS, predict: bool = True,
              progress: Callable[[str], None] | None = None,
              bar: bool = False) -> Calibration:  # fmt: skip
    """Fit ``parameters`` to Table 2 (module docstring) and predict Case 3 and Case 1.

    ``maxiter``, ``popsize``: differential evolution's generations and population per
    parameter (evaluations: popsize x len(parameters) x (maxiter + 1)); ``refine_evals``:
    Nelder-Mead's budget (0: none); ``sweep_points``: points per parameter of the
    one-at-a-time sweeps (0: none); ``scheduler``: None a local Dask cluster of
    ``workers`` (default one per core), an address, or ``"inline"`` (this process);
    ``predict``: run Case 3 and Case 1 too. ``progress``: callable(message) told of each
    stage's result; ``bar``: a progress bar on stderr of the Case 2 points evaluated
    (each two runs, PC off and on) against those planned, naming the stage.
    """
    from scipy.optimize import differential_evolution, minimize

    from slungload.sim.scenario import load_scenario

    for name, v, lo in (("maxiter", maxiter, 0), ("popsize", popsize, 1),
                        ("refine_evals", refine_evals, 0), ("sweep_points", sweep_points, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ParameterError(f"{name} = {v!r}: must be a whole number >= {lo}")
    params = tuple(parameters)
    names = [p.name for p in params]
    lows = np.array([p.low for p in params])
    highs = np.array([p.high for p in params])
    from slungload.progress import progress_bar

    planned = (popsize * len(params) * (maxiter + 1) + refine_evals + 1
               + sweep_points * len(params))  # fmt: skip
    meter = progress_bar(planned, "calibrate: global search (differential evolution)",
                         "point", enabled=bar)  # fmt: skip

    def say(message: str) -> None:
        if progress is not None:
            if bar:
                meter.write(message)  # above the bar, which stays at the bottom
            else:
                progress(message)

    t0 = time.perf_counter()
    case2 = load_scenario("case2")
    history: list[dict] = []

    with meter, _client(scheduler, workers) as client:
        ev = _Evaluator(client, base_profile)

        def run_points(xs) -> list[tuple[float, dict]]:
            pts = [dict(zip(names, (float(v) for v in np.clip(x, lows, highs)), strict=True))
                   for x in xs]
            figs = [_figures(r, "case2") for r in ev.rows(case2, pts)]
            out = []
            for p, f in zip(pts, figs, strict=True):
                c = _cost(f, TARGETS)
                history.append({"values": p, "cost": c})
                out.append((c, f))
            meter.total = max(meter.total, len(history))  # DE may round its population up
            meter.update(len(pts))
            return out

        def mapper(_func, xs):
            xs = list(xs)
            res = run_points(xs)
            best = min(c for c, _ in res) if res else math.nan
            say(f"generation of {len(xs)} points: best cost {best:.4f} "
                f"({len(history)} evaluations)")
            return [c for c, _ in res]

        de = differential_evolution(lambda x: math.nan, list(zip(lows, highs, strict=True)),
                                    maxiter=maxiter, popsize=popsize, seed=seed, tol=0.0,
                                    init="sobol", polish=False, updating="deferred",
                                    workers=mapper)  # fmt: skip
        x_best = np.asarray(de.x, float)  # the best of the global search
        if refine_evals > 0:
            scale = highs - lows

            def local(z):
                return run_points([lows + np.clip(z, 0.0, 1.0) * scale])[0][0]

            meter.set_description("calibrate: refining (Nelder-Mead)")
            z0 = (x_best - lows) / scale
            simplex = [z0] + [np.clip(z0 + 0.1 * np.eye(len(z0))[k] * (1 if z0[k] < 0.5 else -1),
                                      0, 1) for k in range(len(z0))]  # fmt: skip
            res = minimize(local, z0, method="Nelder-Mead",
                           options={"maxfev": refine_evals, "initial_simplex": simplex,
                                    "xatol": 1e-3, "fatol": 1e-4})  # fmt: skip
            say(f"refined: cost {res.fun:.4f}")
        best = min(history, key=lambda h: h["cost"])
        fitted = {n: _round(best["values"][n]) for n in names}
        (cost, fitted_figs), = run_points([np.array([fitted[n] for n in names])])
        say(f"fitted {fitted}: cost {cost:.4f}")

        sweeps: dict[str, list] = {}
        if sweep_points > 0:
            meter.set_description("calibrate: sweeps through the optimum (Case 2 and 3)")
            sweeps = _sweep(ev, fitted, params, sweep_points, run_points)
            say("sweeps done")

        predicted, case1 = {}, {}
        if predict:
            meter.set_description("calibrate: predicting Case 3 and Case 1")
            case3 = load_scenario("case3")
            predicted = _figures(ev.rows(case3, [fitted])[0], "case3")
            case1 = _case1(fitted, base_profile)
            say("predictions done")
        n_eval = len(history)
        runs = ev.runs
    return Calibration(fitted, params, cost, fitted_figs, predicted, case1, sweeps, history,
                       n_eval, runs, time.perf_counter() - t0, base_profile,
                       {"maxiter": maxiter, "popsize": popsize, "refine_evals": refine_evals,
                        "sweep_points": sweep_points, "seed": seed})  # fmt: skip


def _sweep_points(center: Mapping[str, float], params: Sequence[CalibParameter],
                  n: int) -> list[tuple[str, float, dict[str, float]]]:  # fmt: skip
    """(name, value, point) of the one-at-a-time sweeps: each parameter at ``n`` values
    evenly over its range, everything else at ``center``."""
    out = []
    for p in params:
        for v in np.linspace(p.low, p.high, n):
            out.append((p.name, float(v), {**{k: float(x) for k, x in center.items()},
                                           p.name: float(v)}))  # fmt: skip
    return out


def _sweep(ev: _Evaluator, center, params, n: int, run_case2=None) -> dict[str, list]:
    """The sweeps through ``center`` (:func:`_sweep_points`): name -> [(value, figures)],
    figures Case 2's (fitted) and Case 3's (predicted), PC off and on. ``run_case2``:
    the calibration's evaluator of Case 2 points (which records them in its history)."""
    from slungload.sim.scenario import load_scenario

    where = _sweep_points(center, params, n)
    pts = [pt for _n, _v, pt in where]
    if run_case2 is None:
        case2 = [_figures(r, "case2") for r in ev.rows(load_scenario("case2"), pts)]
    else:
        names = [p.name for p in params]
        case2 = [f for _c, f in run_case2([np.array([pt[k] for k in names]) for pt in pts])]
    case3 = [_figures(r, "case3") for r in ev.rows(load_scenario("case3"), pts)]
    sweeps: dict[str, list] = {}
    for (name, v, _pt), f2, f3 in zip(where, case2, case3, strict=True):
        sweeps.setdefault(name, []).append((v, {**f2, **f3}))
    return sweeps


def sweep(center: Mapping[str, float], *, points: int = 5,
          parameters: Sequence[CalibParameter] = PARAMETERS, base_profile: str = "slungload",
          scheduler: str | None = None, workers: int | None = None) -> dict[str, list]:  # fmt: skip
    """One-at-a-time sweeps through ``center`` (PX4 name -> value, e.g. a profile's fitted
    values; names not given keep ``base_profile``'s) on PX4's generator over
    ``base_profile``: each of ``parameters`` at ``points`` values over its range, every
    other name at ``center``; name -> [(value, figures)], figures
    {(case, pc, column): value} of Case 2 and Case 3, PC off and on, on the campaign
    engine (``scheduler`` as in :func:`calibrate`)."""
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ParameterError(f"points = {points!r}: must be a whole number >= 1")
    from slungload.control.px4_params import SUPPORTED

    unknown = [k for k in center if k not in SUPPORTED]
    if unknown:
        raise ParameterError(f"center: {', '.join(unknown)} not a supported PX4 name")
    with _client(scheduler, workers) as client:
        return _sweep(_Evaluator(client, base_profile), center, tuple(parameters), points)


def _case1(fitted: Mapping[str, float], base_profile: str) -> dict:
    """Case 1 (PC off, the mass estimated) with the fitted parameters: agent 1's mean
    attitude over the last averaging window and the mass estimate, against the paper."""
    from slungload.sim.runner import run_scenario
    from slungload.sim.scenario import load_scenario

    sc = load_scenario("case1").updated(_changes(fitted))
    r = run_scenario(sc, False, profile=base_profile)
    t = r.series["t_s"]
    last = t >= t[-1] - sc.estimation.mass_average_last_s
    eta = r.series["eta_1_rad"][last]
    phi, theta = float(np.mean(eta[:, 0])), float(np.mean(eta[:, 1]))
    ours = {"phi_deg": math.degrees(phi), "theta_deg": math.degrees(theta),
            "alpha_deg": math.degrees(math.acos(min(1.0, math.cos(phi) * math.cos(theta)))),
            "mass_kg": r.mass_estimate_kg}  # fmt: skip
    return {k: {"paper": CASE1_PAPER[k], "ours": ours[k]} for k in CASE1_PAPER}
