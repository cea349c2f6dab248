"""Run a scenario in closed loop (Sec. 4): plant, sensors, two flight computers.

:func:`run_scenario` checks what a scenario leaves to run start, prepares the run in one
pass (:func:`~slungload.sim.prepare.prepare_run`: the estimator and payload controller
from the scenario, arguments or plug-in objects (:mod:`slungload.sim.registry`), the
build, the context, the plug-ins' own preparation, the parameter vector and initial
state), runs the composed flight software (:mod:`slungload.sim.flight_software`) in the
chosen engine (:mod:`slungload.sim.engine`) and computes the indicators of Sec. 4.4 from
the log.

Per agent and 100 Hz tick (t = k dt): the plant's outputs give both agents'
measurements with the Sec. 4.3 noise; agent 2 sends its position and reconstructed force
to agent 1 and agent 1 the swing estimate to agent 2, each t_d late; agent 1 forms
Eq. 38 from its own data delayed by t_d (so it matches agent 2's) and runs the estimator;
each cascade gets r_sp = r_r + d_bar_i through the set-point generator, the reference
velocity and acceleration fed forward, a_CAC + a_PC + the scenario's disturbance
(Eq. 43) and u_bar_i (Eq. 22) fed forward; agent 1 estimates the payload mass both ways
(Theorem 1 from its measured attitude and f_d~ = -m a_VC|_I, low-pass filtered; the pair
method from both vehicles' attitudes and positions, :mod:`slungload.estimation.
mass_observer`) and, with the mass unknown, adapts u_bar and the swing model to the
converged estimate; the plant advances one tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from slungload.control.cascade import CascadeGains
from slungload.control.px4_params import flight_settings
from slungload.control.px4_trajectory import Px4Trajectory
from slungload.control.setpoint import SetpointSmoother
from slungload.params import ParameterError
from slungload.sim import registry
from slungload.sim.engine import ENGINES, get_build, run_loop
from slungload.sim.flight_software import LOG_LAYOUT
from slungload.sim.indicators import (
    Indicators,
    compute_indicators,
    maneuver_time,
    measurement_noise_variance,
    rms_error_deg,
)
from slungload.sim.prepare import prepare_run, resolve_plugin
from slungload.sim.run_files import write_results
from slungload.sim.scenario import Scenario

__all__ = ["RunResult", "run_scenario", "check_run_start", "finish_run", "mass_figures",
           "final_indicators_watch", "resolve_plugin", "warm_build"]

TRANSIENT_S = 5.0  # the estimator's transient left out of its error figures
STOP_CHECK_S = 1.0  # how often (simulated time) stop_at_final looks at the log


@dataclass(repr=False)
class RunResult:
    """One closed-loop run: time series (SI, NED), indicators and the scenario it ran.

    ``series`` maps names to arrays over the ticks (``t_s`` (n,)): true ``zeta_rad``,
    ``zeta_dot_rad_s``, measured ``zeta_m_rad``, estimated ``zeta_hat_rad``,
    ``zeta_dot_hat_rad_s``, FGDF ``trace_E``, ``e_r``, ``e_rs``, ``gamma_error_m``,
    ``mass_estimate_kg`` (agent 1's estimate by the scenario's ``estimation.mass_method``,
    computed in every scenario, NaN without one; the run's ``mass_estimate_kg`` is its
    mean over the last ``estimation.mass_average_last_s`` when the mass is unknown on
    board, else None, with ``mass_estimate_sd_kg`` and ``mass_method``; both methods'
    series ``mass_paper_kg``, ``mass_pair_kg``, ``mass_sd_kg``, the adapted
    ``mass_used_kg``, the guard's ``mass_guard`` and the plant's ``payload_mass_true_kg``),
    ``r1_ned_m`` (n, 3), ``r2_ned_m``, ``tension_n`` (n, 2), ``power_1_w``,
    ``energy_1_j`` (cumulative),
    ``u_hat_1_n`` (n, 3), ``u_true_1_n`` (n, 3: control plus disturbance force from the
    plant), ``eta_1_rad`` (n, 3), agent 1's control force (thrust along -z_b) and
    disturbance (the rest: rotor in-plane forces and frame drag), estimated and true:
    ``f_c_hat_1_n``, ``f_c_true_1_n``, ``f_d_hat_1_n``, ``f_d_true_1_n`` (n, 3); for the
    animation, ``eta_2_rad`` (n, 3), the payload position ``r_payload_ned_m`` and the
    reference point ``r_ref_ned_m`` (n, 3); agent 1's on-board chain's inputs,
    ``onboard_*`` (:data:`~slungload.sim.flight_software.LOG_FIELDS`), and its
    payload-control acceleration ``a_pc_1_ned_m_s2`` (n, 3).
    ``summary`` adds the estimator, payload controller, engine and PC law of the run;
    ``plugins`` holds the run's plain-Python plug-in objects (``"estimator"``,
    ``"payload_controller"``; None for compiled ones, but the Python part of one that has
    one, :attr:`~slungload.core.plugin.Plugin.periodic`), e.g. the MPC with its ``stats``.
    """

    scenario: Scenario
    payload_control: bool
    series: dict[str, np.ndarray]
    indicators: Indicators
    mass_estimate_kg: float | None
    summary: dict = field(default_factory=dict)
    mass_estimate_sd_kg: float | None = None
    mass_method: str = "pair"
    plugins: dict = field(default_factory=dict, repr=False)

    def __repr__(self) -> str:
        """A few lines: the run (case, controller, estimator, engine, seed) and its key
        indicators; the arrays are in ``series``, every figure in ``indicators``."""
        s = self.summary
        t = self.series.get("t_s")
        span = f"{t.size} ticks to {float(t[-1]):.1f} s" if t is not None and t.size else "no ticks"
        pc = (f"payload control {s.get('payload_controller', 'on')}" if self.payload_control
              else "payload control off")
        head = (f"RunResult({self.scenario.name}: {pc}, estimator {s.get('estimator', '?')}, "
                f"{s.get('engine', '?')} engine, PC law {s.get('pc_law', '?')}, "
                f"seed {s.get('seed')}; {span})")

        def fig(label: str, value, unit: str, digits: str = ".4g") -> str:
            return f"{label} -" if value is None else f"{label} {value:{digits}}{unit}"

        ind = self.indicators
        done = "completed" if ind.completed else "stop criterion never met"
        lines = [head, "  " + ", ".join([
            done, fig("t_m", ind.t_m_s, " s"), fig("I_zeta", ind.I_zeta_deg_s, " deg s"),
            fig("E_prop", ind.E_prop_kJ, " kJ"),
            fig("zeta RMS error", ind.zeta_rms_error_deg, " deg", ".3g"),
            fig("peak tension", ind.peak_tension_n, " N")])]
        if self.mass_estimate_kg is not None:
            lines.append(f"  mass estimate {self.mass_estimate_kg:.2f} kg ({self.mass_method})")
        lines.append(f"  {len(self.series)} series in .series, all indicators in .indicators")
        return "\n".join(lines)

    def to_pandas(self):
        """The scalar series as a pandas DataFrame indexed by time (needs pandas)."""
        import pandas as pd

        cols = {}
        for k, v in self.series.items():
            if v.ndim == 1:
                cols[k] = v
            else:
                for j in range(v.shape[1]):
                    cols[f"{k}_{j}"] = v[:, j]
        return pd.DataFrame(cols).set_index("t_s")

    def save(self, directory: str | Path, *, overwrite: bool = False) -> Path:
        """Write this run as a results directory (``summary.json``, ``scenario.toml``,
        ``series-pc-on.npz`` or ``-off``), atomically and marked as slungload's, through
        :func:`~slungload.sim.run_files.write_results` like the command line; ``overwrite``
        replaces earlier slungload results there."""
        return write_results([self], directory, overwrite=overwrite)


def finish_run(scenario: Scenario, pc: bool, seed: int, m_ff: float, series: dict,
               has_filter: bool) -> RunResult:  # fmt: skip
    """Indicators and summary of a run's logged ``series`` (shared by both loops).

    Every indicator is final once the stop criterion has fired: t_m, I_zeta, zeta_av and
    E_prop run up to t_m by definition, and the figures of the whole run (the swing
    estimate's RMS error and the measured R after the 5 s transient, the peak tension) are
    taken up to t_m too when the maneuver completes (over the whole record when it does
    not), so they do not depend on how long the record goes on after the maneuver
    (``summary["indicators_until_s"]``). The mass estimate (the mean over the last
    ``estimation.mass_average_last_s`` of the record) is the one figure of the record's
    end: a run that estimates the mass is never stopped early (:func:`run_scenario`).

    The estimate's RMS error and the paper's R are taken against the swing at the tick
    the estimate is used (what the payload controller lives with). Their values against
    the swing t_d earlier, the time of the data the estimator's path delays, are in the
    summary (``zeta_rms_error_delayed_deg``, ``R_delayed_rad2``, over the same samples):
    they come out LARGER (Case 2 without PC, whole record: 0.099 against 0.065 deg),
    because Eq. 38 pairs the acceleration with forces reconstructed one tick earlier, and
    the force changes that go with the swing give zeta_m a phase lead that more than makes
    up for the delay."""
    est = scenario.estimation
    stop = scenario.stop
    d = scenario.sensors.delay_samples
    zeta = series["zeta_rad"]
    t = series["t_s"]
    error_signal = series["e_r"] if stop.kind == "formation" else series["e_rs"]
    mt = maneuver_time(t, error_signal, zeta, e_threshold=stop.threshold,
                       zeta_threshold_rad=math.radians(stop.zeta_threshold_deg),
                       hold_s=stop.hold_s)  # fmt: skip
    n = t.size  # the samples the indicators judge: up to t_m when the maneuver completed
    if mt.completed:
        n = min(t.size, max(2, int(np.searchsorted(t, mt.window_end_s, side="right"))))
    ind = compute_indicators(
        t[:n], error_signal[:n], zeta[:n],
        cumulative_energy_j=series["energy_1_j"][:n], tension_n=series["tension_n"][:n],
        e_threshold=stop.threshold, zeta_threshold_rad=math.radians(stop.zeta_threshold_deg),
        hold_s=stop.hold_s,
    )  # fmt: skip
    tj, zj = t[:n], zeta[:n]
    then = np.concatenate([np.full(d, np.nan), zj[: zj.size - d]]) if d else zj
    delayed = {}
    if has_filter and tj.size and tj[-1] > tj[0] + TRANSIENT_S:
        hat, meas = series["zeta_hat_rad"][:n], series["zeta_m_rad"][:n]
        ind = replace(ind,
                      zeta_rms_error_deg=rms_error_deg(zj, hat, tj, TRANSIENT_S),
                      R_measured_rad2=measurement_noise_variance(meas, zj, tj, TRANSIENT_S))
        delayed = {"zeta_rms_error_delayed_deg": rms_error_deg(then, hat, tj, TRANSIENT_S),
                   "R_delayed_rad2": measurement_noise_variance(meas, then, tj, TRANSIENT_S)}
    # with the mass known the estimates are side figures: taken up to t_m when the
    # maneuver completes, like the rest, so a run stopped there reports the same
    known_end = float(tj[-1]) if mt.completed and est.payload_mass_kg is not None else None
    masses = mass_figures(scenario, series, known_end)
    summary = {"scenario": scenario.name, "scenario_hash": scenario.scenario_hash(),
               "payload_control": pc, "seed": seed, "indicators": ind.to_dict(),
               "indicators_until_s": float(tj[-1]) if tj.size else None,
               **masses, "feedforward_payload_kg": m_ff, **delayed}
    result = RunResult(scenario, pc, series, ind, masses["mass_estimate_kg"], summary)
    result.mass_estimate_sd_kg = masses["mass_estimate_sd_kg"]
    result.mass_method = masses["mass_method"]
    return result


def _window_mean(values: np.ndarray, window: np.ndarray) -> float | None:
    v = values[window]
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else None


def mass_figures(scenario: Scenario, series: dict, end_s: float | None = None) -> dict:
    """The run's payload-mass figures, means over the last ``estimation.mass_average_last_s``
    of the record (or up to ``end_s``, s): ``mass_estimate_kg`` (the scenario's
    ``mass_method``) and its ``mass_estimate_sd_kg`` (the ``pair`` filter's standard
    deviation; None for ``paper``), None when the mass is known on board; ``mass_method``;
    both methods side by side (``mass_paper_kg``, ``mass_pair_kg``, ``mass_pair_sd_kg``)
    and the mass the flight software used at the end (``mass_used_kg``), in every run."""
    est = scenario.estimation
    t = series["t_s"]
    end = (t[-1] if t.size else 0.0) if end_s is None else end_s
    last = (t >= end - est.mass_average_last_s) & (t <= end)
    paper = _window_mean(series["mass_paper_kg"], last) if t.size else None
    pair = _window_mean(series["mass_pair_kg"], last) if t.size else None
    pair_sd = _window_mean(series["mass_sd_kg"], last) if t.size else None
    estimated = est.payload_mass_kg is None and t.size > 0
    chosen, sd = (pair, pair_sd) if est.mass_method == "pair" else (paper, None)
    return {"mass_estimate_kg": chosen if estimated else None,
            "mass_estimate_sd_kg": sd if estimated else None, "mass_method": est.mass_method,
            "mass_paper_kg": paper, "mass_pair_kg": pair, "mass_pair_sd_kg": pair_sd,
            "mass_used_kg": float(series["mass_used_kg"][last][-1]) if last.any() else None}


def final_indicators_watch(scenario: Scenario, every: int):
    """``(every, fn)`` for :func:`~slungload.sim.engine.run_loop`'s ``stop``: ``fn(log,
    k)`` is True once the stop criterion has fired within the ``k`` rows logged (every
    indicator of :func:`finish_run` is then final).

    Each call looks only at the rows logged since the last one it looked at (carrying the
    time of the last loud swing sample; while that is less than ``hold_s`` ago no window
    can have ended quiet, and it does not look), the conditions of
    :func:`~slungload.sim.indicators.maneuver_time`; a hit is confirmed by
    ``maneuver_time`` on all the rows so far, the function :func:`finish_run` uses, so
    the record handed on always holds the t_m of the full record."""
    stop = scenario.stop
    sl = LOG_LAYOUT.slices
    tc, ec, zc = (sl[name].start for name in
                  ("t_s", "e_r" if stop.kind == "formation" else "e_rs", "zeta_rad"))  # fmt: skip
    zeta_threshold = math.radians(stop.zeta_threshold_deg)
    hold = float(stop.hold_s)
    state = {"seen": 0, "last_loud_s": -math.inf}

    def fired(log: np.ndarray, k: int) -> bool:
        a = state["seen"]
        if k <= a or log[k - 1, tc] - hold <= state["last_loud_s"]:
            return False  # no window can have ended quiet yet: look at these rows later
        state["seen"] = k
        t = log[a:k, tc]
        loud_t = np.where(np.abs(log[a:k, zc]) < zeta_threshold, -np.inf, t)  # NaN is loud
        last = np.maximum(np.maximum.accumulate(loud_t), state["last_loud_s"])
        state["last_loud_s"] = float(last[-1])
        tol = 1e-9 * max(1.0, abs(float(t[-1])))
        ok = ((log[a:k, ec] < stop.threshold) & (last < t - hold - tol)
              & (t - hold >= log[0, tc] - tol))  # fmt: skip
        if not ok.any() or k < 2:
            return False
        return maneuver_time(log[:k, tc], log[:k, ec], log[:k, zc],
                             e_threshold=stop.threshold, zeta_threshold_rad=zeta_threshold,
                             hold_s=stop.hold_s).completed  # fmt: skip

    return every, fired


def check_run_start(scenario: Scenario, duration_s: float | None = None, *, estimator=None,
                    payload_controller=None) -> None:  # fmt: skip
    """What a scenario's validation leaves to the start of a run (a scenario file is valid
    on every machine and in every process): the run must fit in the memory free now, and
    the plug-ins it names (the scenario's ``estimation.estimator`` and
    ``payload_control.controller``, or the names given instead) must be registered now.
    One-line ParameterErrors naming the field, the value and the choices."""
    d = scenario.duration_s if duration_s is None else duration_s
    problem = scenario.run_length_problem(d)
    if problem is not None:
        label = "Scenario.duration_s" if duration_s is None else "duration_s"
        raise ParameterError(f"{label} = {d!r}: {problem}")
    for kind, path, name, given in (
            ("estimator", "estimation.estimator", scenario.estimation.estimator, estimator),
            ("payload_controller", "payload_control.controller",
             scenario.payload_control.controller, payload_controller)):  # fmt: skip
        if isinstance(given, str):
            registry.lookup(kind, given)
        if given is None and name not in registry.names(kind):
            raise ParameterError(f"Scenario.{path} = {name!r}: must be one of "
                                 f"{', '.join(registry.names(kind))}")  # fmt: skip


def run_scenario(
    scenario: Scenario,
    payload_control: bool | None = None,
    *,
    seed: int | None = None,
    gains: CascadeGains | None = None,
    smoother: SetpointSmoother | None = None,
    pc_law: str | None = None,
    estimator=None,
    payload_controller=None,
    engine: str | None = None,
    feedforward_payload_kg: float | None = None,
    duration_s: float | None = None,
    progress=None,
    stop_at_final: bool = False,
    profile=None,
    px4_params=None,
    trajectory: Px4Trajectory | None = None,
) -> RunResult:
    """Run ``scenario`` (payload control as the scenario says unless ``payload_control``).

    ``estimator``, ``payload_controller``: a registered name (:mod:`slungload.sim.registry`),
    a :class:`~slungload.core.plugin.Plugin`, or a plain-Python object following
    :class:`~slungload.estimation.interface.Estimator` /
    :class:`~slungload.control.interface.PayloadController`; default the scenario's
    ``estimation.estimator`` and ``payload_control.controller``. One given explicitly that
    cannot run is an error (an estimator where the on-board payload mass is unknown, a
    payload controller with payload control off).

    ``engine``: ``"compiled"`` (everything in one C call per tick) or ``"stepped"`` (the
    same stage functions called one by one, plain-Python plug-ins in between); default
    compiled unless a plug-in is plain Python. ``pc_law``: ``"paper"`` adds a_PC to Eq. 43
    (the position and velocity loops see it as a disturbance to reject);
    ``"feedforward"`` feeds it through each agent's set-point generator, so r_sp, v_sp and
    the acceleration feed-forward carry it consistently; None (default): the payload
    controller's own (its plug-in's ``pc_law``: ``"feedforward"`` for the MPC in
    ``transport`` mode), ``"paper"`` otherwise and with payload control off.

    Each active plug-in prepares itself before the first tick (its ``prepare``, e.g. the
    shaper's tuning to the closed loop's swing mode, the MPC's prediction model), from the
    run's context and the scenario's on-board model; the scenario is not changed.

    ``smoother``: the set-point generator's settings
    (``SetpointSmoother(bandwidth_rad_s=inf)`` for the raw reference).
    ``feedforward_payload_kg``: the payload mass in the u_bar feed-forward at the start
    (default the on-board mass, or with the mass unknown the prior
    ``estimation.payload_mass_prior_kg``, or 0; with adaptation on it then follows the
    estimate; never the true mass). ``progress``: optional callable(k, n) called every 100
    ticks.

    ``stop_at_final``: end the run once every indicator is final (:func:`finish_run`):
    the loop looks at its log once per simulated second (:data:`STOP_CHECK_S`) and stops
    at the first look after the stop criterion fired (t_m), so the record ends up to 1 s
    after t_m (``summary["stopped_at_s"]``, None when the run went to its end). The
    indicators are identical to the full run's. A run whose scenario estimates the
    payload mass (``estimation.payload_mass_kg`` not set: its estimate is the mean over
    the record's last seconds) or whose criterion never fires runs to its end. Default
    off: the record, and so the figures of ``run`` and ``reproduce``, go to the end.

    ``profile``: the PX4 parameter profile (a packaged name such as ``"slungload"``,
    ``"px4-default"``, ``"paper-calibrated"``, a path or a
    :class:`~slungload.control.px4_params.Px4Profile`; default
    :data:`~slungload.control.px4_params.DEFAULT_PROFILE`), overridden by the scenario's
    ``px4`` table and ``setpoint_generator`` and then by ``px4_params`` (name -> value, e.g.
    a QGroundControl file's). ``gains``, ``smoother`` or ``trajectory`` given explicitly win
    over the profile (``trajectory``: PX4's generator with these settings; ``smoother``:
    the smoother).
    """
    from slungload.model.simulator import SimulationDiverged
    from slungload.sim.plausibility import check_plausible, envelope, series_envelope_violation

    check_run_start(scenario, duration_s, estimator=estimator,
                    payload_controller=payload_controller)  # fmt: skip
    check_plausible(scenario)  # what the vehicles can lift and hold, before any build
    if engine is not None and engine not in ENGINES:
        raise ParameterError(f"engine = {engine!r}: must be one of {', '.join(ENGINES)}")
    inputs = prepare_run(scenario, payload_control, seed=seed, gains=gains, smoother=smoother,
                         pc_law=pc_law, estimator=estimator,
                         payload_controller=payload_controller,
                         feedforward_payload_kg=feedforward_payload_kg, duration_s=duration_s,
                         profile=profile, px4_params=px4_params,
                         trajectory=trajectory)  # fmt: skip
    fs, ctx, settings = inputs.software, inputs.context, inputs.settings
    est_plugin, pc_plugin = fs.estimator, fs.payload_controller
    python_part = est_plugin.component is None or pc_plugin.component is None
    if engine is None:
        engine = "stepped" if python_part else "compiled"
    if engine == "compiled" and python_part:
        raise ParameterError("a plain-Python plug-in runs in the stepped engine only "
                             "(engine='stepped')")  # fmt: skip
    watch = None
    if stop_at_final and scenario.estimation.payload_mass_kg is not None:
        watch = final_indicators_watch(scenario, max(1, round(STOP_CHECK_S / ctx.dt_s)))
    log = run_loop(inputs, engine, progress=progress, stop=watch)
    series = {}
    for name, sl in LOG_LAYOUT.slices.items():
        col = log[:, sl]
        series[name] = np.ascontiguousarray(col[:, 0] if sl.stop - sl.start == 1 else col)
    why = series_envelope_violation(envelope(scenario), series)
    if why is not None:
        raise SimulationDiverged(why)
    result = finish_run(scenario, ctx.pc, ctx.seed, ctx.m_ff, series, ctx.has_estimator)
    result.summary |= {"estimator": est_plugin.name, "payload_controller": pc_plugin.name,
                       "engine": engine, "pc_law": ctx.pc_law, "profile": settings.profile,
                       "setpoint_generator": inputs.generator,
                       "px4_unsupported": sorted(settings.ignored),
                       "stopped_at_s": (float(series["t_s"][-1]) if len(log) < ctx.n_ticks
                                        else None)}  # fmt: skip
    result.plugins = {"estimator": inputs.estimator,
                      "payload_controller": inputs.payload_controller or inputs.periodic}
    return result


def warm_build(scenario: Scenario, gains: CascadeGains | None = None):
    """Build and compile (or load from the disk cache) the tick of ``scenario``'s default
    plug-ins; returns the :class:`~slungload.core.codegen.CompiledFunction` record."""
    est, _ = resolve_plugin("estimator", scenario.estimation.estimator)
    pc, _ = resolve_plugin("payload_controller", scenario.payload_control.controller)
    settings = flight_settings(None, scenario.px4, scenario.setpoint_generator)
    build = get_build(scenario, gains or settings.gains, est, pc, generator=settings.generator)
    return build.compile("tick" if build.software.tick is not None else "fsw_sense")
