"""The two engines that run the composed flight software with the plant.

``compiled`` (default): the whole tick, the five flight-software stages inlined with the
plant's five RK4 steps, is one compiled C function called once per 10 ms through a
FunctionBuffer (no numpy <-> CasADi conversion in the loop). ``stepped``: the same stage
functions, each compiled on its own, called one after the other from Python, with a
plain-Python estimator or payload controller in place of its stage where one is given.
Both run the same arithmetic, so they agree to round-off.

A build (:func:`get_build`) is made once per process (the last :data:`MAX_BUILDS` kept) for
a system (less what the tick
takes as parameters or inputs: payload mass, cable constants, wind), cascade tuning, tick,
delay and pair of plug-ins; its C libraries are kept in the disk cache of
:mod:`slungload.core.codegen`. Divergence: the tick raises an alarm flag when a check of
:mod:`slungload.model.simulator` might fire; the loop then runs the check exactly and
stops with :class:`~slungload.model.simulator.SimulationDiverged` naming what and when.

A run's vectors, the parameters P and the loop state X0 at tick 0, are made once from its
build and context by :func:`loop_inputs` and handed to :func:`run_loop` as one
:class:`RunInputs` (:func:`slungload.sim.prepare.prepare_run` makes the whole of it from a
scenario).
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from slungload.control.cascade import CASCADE_STATE_NAMES, TUNABLE_GAINS, CascadeGains
from slungload.control.formation import collision_avoidance_parameters
from slungload.control.input_shaper import MAX_IMPULSES, shaping_parameters
from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.control.px4_trajectory import px4_trajectory_parameters
from slungload.control.setpoint import reference_parameters, smoother_parameters
from slungload.core.cache import BoundedCache
from slungload.core.codegen import DEFAULT_FLAGS, BufferedCall, CompiledFunction, compile_function
from slungload.core.plugin import Plugin
from slungload.estimation.interface import ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS
from slungload.estimation.mass_observer import (
    mass_guard_parameters,
    pair_mass_parameters,
    prior_variance_kg2,
)
from slungload.estimation.payload_mass import mass_parameters
from slungload.estimation.swing_measurement import swing_measurement_parameters
from slungload.interrupts import raise_if_interrupted
from slungload.model.plant import build_plant, plant_parameters
from slungload.model.simulator import (
    MAX_SLACK_SWITCHES_PER_S,
    MAX_STRETCH_FRACTION,
    MAX_SWING_DEG,
    MAX_TILT_DEG,
    SimulationDiverged,
    chatter,
    divergence,
    nonfinite_inputs,
)
from slungload.model.trim import trim
from slungload.sim.context import RunContext
from slungload.sim.disturbance import disturbance_parameters
from slungload.sim.flight_software import (
    LOG_LAYOUT,
    MODEL_GRID_SIZE,
    FlightSoftware,
    build_flight_software,
    control_inputs_function,
)
from slungload.sim.scenario import MAX_PAYLOAD_CHANGES, Scenario
from slungload.sim.sensors import NOISE_LAYOUT, noise_vectors

__all__ = ["ENGINES", "Build", "RunInputs", "get_build", "clear_build_cache", "loop_inputs",
           "run_loop"]

ENGINES = ("compiled", "stepped")


@dataclass(eq=False)
class Build:
    """A flight software with its compiled functions (made on first use) and memoised
    trims. ``software`` is the :class:`~slungload.sim.flight_software.FlightSoftware`."""

    software: FlightSoftware
    flags: tuple[str, ...] = DEFAULT_FLAGS
    _compiled: dict[str, CompiledFunction] = field(default_factory=dict, repr=False)
    trims: dict = field(default_factory=dict, repr=False)

    def compiled(self, name: str) -> ca.Function:
        """The compiled ``tick``, ``plant_step``, ``control_inputs``
        (:func:`~slungload.sim.flight_software.control_inputs_function`) or stage ``name``
        (compiled on first use)."""
        return self.compile(name).function

    def compile(self, name: str) -> CompiledFunction:
        """:func:`~slungload.core.codegen.compile_function`'s record for ``name``."""
        hit = self._compiled.get(name)
        if hit is None:
            fs = self.software
            if name == "control_inputs":
                fn = control_inputs_function(fs)
            else:
                fn = ({"tick": fs.tick, "plant_step": fs.plant_step}
                      | {s.name: s.function for s in fs.stages})[name]
            if fn is None:
                raise ValueError(f"{name!r}: this build has a plain-Python plug-in; run it "
                                 "with engine='stepped'")  # fmt: skip
            hit = compile_function(fn, flags=self.flags)
            self._compiled[name] = hit
        return hit

    def trim(self, r1_ned_m, r2_ned_m, yaw_rad, wind_ned_m_s, p):
        """:func:`~slungload.model.trim.trim` of the plant with plant parameters ``p``,
        memoised (deterministic; callers must not modify the result)."""
        key = tuple(np.concatenate([np.ravel(r1_ned_m), np.ravel(r2_ned_m), np.ravel(yaw_rad),
                                    np.ravel(wind_ned_m_s), np.ravel(p)]).astype(float).tolist())
        hit = self.trims.get(key)
        if hit is None:
            if len(self.trims) >= 64:
                self.trims.clear()
            hit = trim(self.software.plant, r1_ned_m, r2_ned_m, yaw_rad=yaw_rad,
                       wind_ned_m_s=wind_ned_m_s, p=p)  # fmt: skip
            self.trims[key] = hit
        return hit


MAX_BUILDS = 32
"""Builds kept in a process (least recently used dropped; ~2.5 MB each): a campaign that
varies the physics on one worker stays bounded."""
_BUILDS: BoundedCache[Build] = BoundedCache("flight-software builds", MAX_BUILDS)


def clear_build_cache() -> None:
    """Forget the builds of this process (the compiled libraries stay on disk); every
    cache at once: :func:`slungload.core.cache.clear_caches`."""
    _BUILDS.clear()


def _system_key(system) -> str:
    """The system without what the tick takes as parameters or inputs (payload mass,
    cable length, stiffness, damping; the wind), so sweeps over them share one build."""
    d = system.model_dump(mode="json")
    d["payload"].pop("mass_kg")
    for k in ("length_m", "stiffness_n_m", "damping_n_s_m"):
        d["cable"].pop(k)
    for k in ("wind_ned_m_s", "turbulence", "turbulence_intensity_m_s", "turbulence_seed"):
        d["environment"].pop(k)
    return json.dumps(d, sort_keys=True)


def get_build(scenario: Scenario, gains: CascadeGains, estimator: Plugin,
              payload_controller: Plugin, *, flags=DEFAULT_FLAGS,
              generator: str = "smoother") -> Build:  # fmt: skip
    """The (memoised) build for ``scenario``'s system and sampling with these plug-ins and
    set-point ``generator`` (``"smoother"`` or ``"px4"``). A build with PX4's generator
    takes the cascade's :data:`~slungload.control.cascade.TUNABLE_GAINS` as run
    parameters (``RunContext.gains``), so runs that differ only in them share it; the
    smoother's build has every gain a constant (today's arithmetic, bit for bit)."""
    dt, delay = scenario.sensors.dt_s, scenario.sensors.delay_samples
    est = scenario.estimation  # does the swing model follow the adapted mass?
    adapts = est.payload_mass_kg is None and est.mass_adaptation
    tunable = TUNABLE_GAINS if generator == "px4" else ()
    keyed = gains.model_copy(update=dict.fromkeys(tunable, 0.0)) if tunable else gains
    key = (_system_key(scenario.system), keyed.model_dump_json(), dt, delay, estimator,
           payload_controller, tuple(flags), adapts)  # fmt: skip
    if generator != "smoother":
        key += (generator,)
    hit = _BUILDS.get(key)
    if hit is None:
        fs = build_flight_software(build_plant(scenario.system), keyed if tunable else gains,
                                   dt, delay, estimator, payload_controller, generator,
                                   tunable, adapts)  # fmt: skip
        hit = _BUILDS.put(key, Build(fs, tuple(flags)))
    return hit


# --------------------------------------------------------------------------- run vectors
@dataclass(frozen=True, eq=False)
class RunInputs:
    """What one run needs, made once (:func:`loop_inputs`) and handed down.

    build : the :class:`Build` (its flight software, compiled functions and trims);
    context : the run's :class:`~slungload.sim.context.RunContext` (options, start, noise,
    wind, on-board model, what the plug-ins prepared); parameters : P,
    (``build.software.params.size``,), read-only; initial_state : X = [Xp; S] at tick 0,
    read-only; estimator, payload_controller : the plain-Python plug-in objects that run
    in place of their stages (stepped engine only), or None; settings : the
    :class:`~slungload.control.px4_params.FlightSettings` the run's gains and set-point
    generator came from (None when made without them); periodic : the Python part of
    the compiled payload controller that runs every so many ticks
    (:attr:`~slungload.core.plugin.Plugin.periodic`: the MPC's solve), or None.
    """

    build: Build
    context: RunContext
    parameters: np.ndarray
    initial_state: np.ndarray
    estimator: object | None = None
    payload_controller: object | None = None
    settings: object | None = None
    periodic: object | None = None

    @property
    def software(self) -> FlightSoftware:
        return self.build.software

    @property
    def generator(self) -> str:
        """The set-point generator: ``"px4"`` or ``"smoother"``."""
        return "px4" if self.context.trajectory is not None else "smoother"


def loop_inputs(build: Build, ctx: RunContext, *, estimator=None, payload_controller=None,
                settings=None, periodic=None) -> RunInputs:  # fmt: skip
    """The run's P and X0 from ``build`` and ``ctx`` (the plant's parameters worked out
    once for both), with the plain-Python plug-in objects and flight settings handed on."""
    fs = build.software
    plant_p = plant_parameters(ctx.scenario.system)
    par = _flight_parameters(fs, ctx, plant_p)
    x0 = _initial_loop_state(fs, ctx, plant_p)
    for v in (par, x0):
        v.flags.writeable = False
    return RunInputs(build, ctx, par, x0, estimator, payload_controller, settings, periodic)


def _flight_parameters(fs: FlightSoftware, ctx: RunContext, plant_p: np.ndarray) -> np.ndarray:
    """P for one run: the composition's own parameters and every component's."""
    sc = ctx.scenario
    sysp = sc.system
    m = sysp.vehicle.mass_kg
    form = sc.formation
    est = sc.estimation
    values = {
        "plant": plant_p, "g_fc": ctx.g_fc, "u_ff": ctx.u_ff, "yaw": ctx.yaw_rad,
        "has_estimator": float(ctx.has_estimator), "pc_on": float(ctx.pc),
        "pc_feedforward": float(ctx.pc_law == "feedforward"), "offset_1": form.offset_m(1),
        "offset_2": form.offset_m(2), "gamma_bar_m": form.gamma_bar, "mass_kg": m,
        "lim_swing": math.radians(MAX_SWING_DEG),
        "lim_tilt_cos": math.cos(math.radians(MAX_TILT_DEG)), "lim_stretch": MAX_STRETCH_FRACTION,
    }  # fmt: skip
    parts = {
        "ref": reference_parameters(sc.reference.segments),
        "smoother": (smoother_parameters(ctx.smoother) if ctx.trajectory is None
                     else px4_trajectory_parameters(ctx.trajectory)),
        "cac": collision_avoidance_parameters(form.gamma_bar, form.r_sph_m, form.k_a_m2_s2),
        "dist": disturbance_parameters(sc.disturbances), "recon": {"mass_kg": m},
        "cascade": {n: getattr(ctx.gains, n) for n in fs.components["cascade"].params.names},
        "mass": mass_parameters(form.gamma_bar, ctx.cable_length_m, m, ctx.g_fc,
                                ctx.dt_s / est.mass_lowpass_tau_s),
        "pair": pair_mass_parameters(
            cable_length_m=ctx.cable_length_m, vehicle_mass_kg=m, g_m_s2=ctx.g_fc,
            hook_b_m=fs.plant.geometry.hook_b, dt_s=ctx.dt_s,
            noise_density_kg2_s=est.mass_noise_density_kg2_s,
            process_noise_kg2_s=est.mass_process_noise_kg2_s),
        "mguard": mass_guard_parameters(
            adapt=ctx.mass_unknown and est.mass_adaptation, bounds_kg=est.mass_bounds_kg,
            rate_limit_kg_s=est.mass_rate_limit_kg_s,
            converged_sd_kg=est.mass_converged_sd_kg, dt_s=ctx.dt_s),
    }  # fmt: skip
    values |= _mass_values(fs, ctx)
    if ctx.has_estimator:
        parts["eq38"] = swing_measurement_parameters(ctx.linear)
        if "est" in fs.components:
            parts["est"] = _plugin_values(fs, "est", fs.estimator.parameters(ctx), "parameters")
    else:  # the estimator's stage is switched off (has_estimator 0): harmless numbers
        parts |= {n: switched_off(fs.components[n].params, 1.0) for n in ("eq38", "est")
                  if n in fs.components}  # fmt: skip
    if "pc" in fs.components:
        parts["pc"] = _plugin_values(fs, "pc", fs.payload_controller.parameters(ctx),
                                     "parameters")  # fmt: skip
    shaping = fs.payload_controller.reference_shaping
    parts["ref"] |= (shaping(ctx) if ctx.pc and shaping is not None
                     else shaping_parameters(ctx.smoother))  # fmt: skip
    for prefix, d in parts.items():
        values |= {f"{prefix}.{k}": v for k, v in d.items()}
    return _pack(fs.params, values, "parameter")


def switched_off(layout, value: float) -> dict[str, np.ndarray]:
    """Every field of ``layout`` at ``value``: the parameters or state of a block that a run
    switches off (its stage's outputs are not used), never of one that runs."""
    return {name: np.full(layout.width(name), value) for name in layout.names}


def _plugin_values(fs: FlightSoftware, prefix: str, values: dict, what: str) -> dict:
    """A plug-in's ``parameters(ctx)`` or ``initial_state(ctx)``, every entry of its
    component given: a missing (or unknown) one is an error naming the entry."""
    layout = getattr(fs.components[prefix], "params" if what == "parameters" else "state")
    plugin = fs.estimator if prefix == "est" else fs.payload_controller
    missing = [n for n in layout.names if n not in values and layout.width(n)]
    unknown = sorted(set(values) - set(layout.names))
    if missing or unknown:
        problem = (f"gives no value for {', '.join(map(repr, missing))}" if missing
                   else f"gives {', '.join(map(repr, unknown))}, not in its component")
        raise ValueError(f"plug-in {plugin.name!r}: its {what}(context) {problem} "
                         f"(its component has {', '.join(layout.names) or 'none'})")
    return values


def _pack(layout, values: dict, what: str) -> np.ndarray:
    """``layout.pack(values)`` with every entry given; a missing one is an error naming it."""
    missing = [n for n in layout.names if n not in values and layout.width(n)]
    if missing:
        raise ValueError(f"no {what} value for {', '.join(map(repr, missing))}")
    return layout.pack(values)


def _mass_values(fs: FlightSoftware, ctx: RunContext) -> dict:
    """The payload-mass parameters: the plant's payload changes, u_bar(m) as base + m
    per_kg, and (mass unknown on board, with a swing estimator) the swing model tabulated
    over the mass bounds for the tick to interpolate at the adapted mass."""
    sc = ctx.scenario
    est = sc.estimation
    times, masses = np.full(MAX_PAYLOAD_CHANGES, np.inf), np.zeros(MAX_PAYLOAD_CHANGES)
    for j, change in enumerate(sc.payload_changes):
        times[j], masses[j] = change.t_s, change.mass_kg
    u_base, u_per_kg = ctx.u_ff_affine()
    adapt = ctx.mass_unknown and est.mass_adaptation
    out = {"change_t_s": times, "change_kg": masses, "mass_adapt": float(adapt),
           "mass_pair": float(est.mass_method == "pair"), "u_ff_base": u_base,
           "u_ff_per_kg": u_per_kg}
    if not fs.adapts_model:
        return out
    grid = np.geomspace(*est.mass_bounds_kg, MODEL_GRID_SIZE)
    sl = fs.params["model_table"]
    rows = (sl.stop - sl.start) // MODEL_GRID_SIZE
    table = np.ones(rows * MODEL_GRID_SIZE)
    if adapt and ctx.has_estimator:
        cols = []
        for m_l in grid:
            lin = ctx.linear_at(m_l)
            col = [fs.components["eq38"].params.pack(swing_measurement_parameters(lin))]
            if "est" in fs.components:
                col.append(fs.components["est"].params.pack(
                    fs.estimator.parameters(ctx.with_linear(lin))))  # fmt: skip
            cols.append(np.concatenate(col))
        table = np.concatenate(cols)
    return out | {"model_grid_kg": grid, "model_table": table}


def _initial_loop_state(fs: FlightSoftware, ctx: RunContext, p: np.ndarray) -> np.ndarray:
    """X = [Xp; S] at tick 0 (``p``: the plant's parameters)."""
    plant = fs.plant
    x0 = ctx.x0
    wind0 = ctx.winds[0] if ctx.n_ticks else np.asarray(
        ctx.scenario.system.environment.wind_ned_m_s, float)
    lam0 = np.array(plant.inflow(x0, ctx.trimmed.u, wind0, p)).ravel()
    xp = fs.plant_side.pack({"x": x0, "lam": lam0, "u_prev": ctx.trimmed.u, "energy_j": 0.0,
                          "taut_prev": [-1.0, -1.0]})  # fmt: skip
    ini = ctx.scenario.initial
    r_mid0 = (np.asarray(ini.r1_ned_m) + np.asarray(ini.r2_ned_m)) / 2
    v_mid0 = (np.asarray(ini.v1_ned_m_s) + np.asarray(ini.v2_ned_m_s)) / 2
    values = {f"{n}.first": 1.0 for n in ("dl_to_agent1", "dl_own1", "dl_to_agent2")}
    for i in (1, 2):
        values[f"smoother_{i}.r"], values[f"smoother_{i}.v"] = r_mid0, v_mid0
        if f"smoother_{i}.a" in fs.state:  # PX4's generator: it starts unaccelerated
            values[f"smoother_{i}.a"] = np.zeros(3)
        v0_i = x0[plant.vehicle_slices(i)["v"]]
        values[f"cascade_{i}.state"] = np.concatenate([np.zeros(3), v0_i,
                                                       np.zeros(len(CASCADE_STATE_NAMES) - 6)])
    values["mass.mass_lp_kg"] = math.nan
    values |= {f"{n}.buffer": np.zeros(fs.state.width(f"{n}.buffer"))
               for n in ("dl_to_agent1", "dl_own1", "dl_to_agent2")}  # empty delay lines
    values["mguard.rate_kg_s"] = 0.0
    for k in range(MAX_IMPULSES):  # the shaped reference's generator copies
        values[f"ref.r_{k}"], values[f"ref.v_{k}"] = r_mid0, v_mid0
    values["pair.mass_kg"] = ctx.m_ff
    values["pair.var_kg2"] = prior_variance_kg2(ctx.scenario.estimation.mass_bounds_kg)
    values["mguard.used_kg"], values["mguard.previous_kg"] = ctx.m_ff, math.nan
    values["u_hat_1"], values["u_hat_2"] = ctx.u_ff[0:3], ctx.u_ff[3:6]
    if "est" in fs.components:
        est = (_plugin_values(fs, "est", fs.estimator.initial_state(ctx), "initial_state")
               if ctx.has_estimator else switched_off(fs.components["est"].state, 0.0))
        values |= {f"est.{k}": v for k, v in est.items()}
    if "pc" in fs.components:
        pc = _plugin_values(fs, "pc", fs.payload_controller.initial_state(ctx), "initial_state")
        values |= {f"pc.{k}": v for k, v in pc.items()}
    s0 = _pack(fs.state, values, "initial-state")
    return np.concatenate([xp, s0])


# --------------------------------------------------------------------------- the loops
def run_loop(inputs: RunInputs, engine: str = "compiled", *, progress=None,
             stop=None) -> np.ndarray:  # fmt: skip
    """Run ``inputs``; returns the log, (n_ticks, LOG_LAYOUT.size). Its plain-Python
    plug-in objects (``step(inputs) -> outputs``), if any, run in place of their stages
    (stepped engine only); its ``periodic`` part of a compiled payload controller (the
    MPC's solve) runs every ``periodic.every_ticks`` ticks in either engine. ``stop``:
    optional ``(every, fn)``: ``fn(log, k)`` is called after every ``every`` ticks with
    the k rows logged so far; when it returns True the loop ends there and returns those
    k rows."""
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}: must be one of {', '.join(ENGINES)}")
    build, ctx = inputs.build, inputs.context
    x0, par = inputs.initial_state, inputs.parameters
    estimator, payload_controller = inputs.estimator, inputs.payload_controller
    noise = noise_vectors(ctx.noise)
    checker = _Checker(build.software, par)
    periodic = inputs.periodic
    if periodic is not None:
        if payload_controller is not None or "pc" not in build.software.components:
            raise ValueError("a periodic part runs beside its compiled payload controller")
        periodic.reset(ctx)
    if engine == "compiled":
        if estimator is not None or payload_controller is not None:
            raise ValueError("plain-Python plug-ins run in the stepped engine only")
        return _compiled_loop(build, x0, par, noise, ctx, checker, progress, stop, periodic)
    return _stepped_loop(build, x0, par, noise, ctx, checker, progress, estimator,
                         payload_controller, stop, periodic)  # fmt: skip


class _Periodic:
    """The compiled payload controller's periodic part (the MPC's solve): at ticks k = 0,
    every, 2 every, ... it reads the controller's inputs and its component's state and
    writes the state it returns, before the controller's stage runs."""

    def __init__(self, obj, fs: FlightSoftware, offset: int) -> None:
        self.obj, self.every = obj, int(obj.every_ticks)
        block = fs.block("pc")
        self.block = slice(offset + block.start, offset + block.stop)
        self.state = {n: slice(offset + sl.start, offset + sl.stop)
                      for n, sl in ((n, fs.state[f"pc.{n}"])
                                    for n in fs.components["pc"].state.names)}  # fmt: skip

    def __call__(self, k: int, pc_in: np.ndarray, x: np.ndarray) -> None:
        for n, value in self.obj.solve_at(k, pc_in, x[self.block]).items():
            x[self.state[n]] = value


def _compiled_loop(build, x0, par, noise, ctx, checker, progress, stop=None,
                   periodic=None) -> np.ndarray:  # fmt: skip
    call = BufferedCall(build.compiled("tick"))
    X, noise_in, wind_in, t_in, p_in = call.inputs
    X_next, log_k, monitor = call.outputs
    X[:] = x0
    p_in[:] = par
    n, dt, winds = ctx.n_ticks, ctx.dt_s, ctx.winds
    log = np.empty((n, LOG_LAYOUT.size))
    evaluate = call.evaluate if call.buffered else call
    alarm = monitor.size - 1
    xp = slice(0, build.software.plant_side.size)
    watch = _Watch(n, progress, stop)
    part, every = None, 1
    if periodic is not None:
        part = _Periodic(periodic, build.software, xp.stop)
        every = part.every
        # the controller's inputs of a tick from the tick's own input arrays (no copy)
        probe = BufferedCall(build.compiled("control_inputs"), inputs=call.inputs)
        pc_in = probe.outputs[0]
    for k in range(n):
        noise_in[:] = noise[k]
        wind_in[:] = winds[k]
        t_in[0] = k * dt
        if part is not None and k % every == 0:  # the periodic part on this tick's inputs
            probe.evaluate()
            part(k, pc_in, X)
        evaluate()
        if monitor[alarm]:
            checker.check(k, X[xp], X_next[xp], wind_in, monitor)
        X[:] = X_next
        log[k] = log_k
        if watch.done(k, log):
            return log[: k + 1]
    return log


def _stepped_loop(build, x0, par, noise, ctx, checker, progress, estimator,
                  payload_controller, stop=None, periodic=None) -> np.ndarray:  # fmt: skip
    fs = build.software
    bus = fs.bus
    plugins = {"estimator": (estimator, ctx.has_estimator, "est"),
               "payload_controller": (payload_controller, ctx.pc, "pc")}
    for obj, _, _ in plugins.values():
        if obj is not None and hasattr(obj, "reset"):
            obj.reset(ctx)
    steps, control = [], -1
    for stage in fs.stages:
        if stage.plugin == "payload_controller":
            control = len(steps)
        obj = plugins[stage.plugin][0] if stage.plugin else None
        if obj is None:
            call = BufferedCall(build.compiled(stage.name))
            call.inputs[2][:] = par
            steps.append(call)
        else:
            steps.append(_PythonStage(obj, bus, *plugins[stage.plugin][1:]))
    plant = BufferedCall(build.compiled("plant_step"))
    xp_in, u_in, wind_in, p_in, tp_in = plant.inputs
    xp_next, monitor = plant.outputs
    p_in[:] = par
    n_xp = fs.plant_side.size
    xp_in[:] = x0[:n_xp]
    s = x0[n_xp:].copy()
    b = np.zeros(bus.size)
    sl = bus.slices
    noise_sl = slice(sl[f"noise.{NOISE_LAYOUT.names[0]}"].start,
                     sl[f"noise.{NOISE_LAYOUT.names[-1]}"].stop)  # fmt: skip
    xs = fs.plant_side.slices
    n, dt, winds = ctx.n_ticks, ctx.dt_s, ctx.winds
    log = np.empty((n, LOG_LAYOUT.size))
    alarm = monitor.size - 1
    watch = _Watch(n, progress, stop)
    part, every = None, 1
    if periodic is not None:
        part = _Periodic(periodic, fs, 0)
        every = part.every
        pc_in = _block_slice(bus, "pc_in")
    for k in range(n):
        b[sl["t_s"]] = k * dt
        b[noise_sl] = noise[k]
        b[sl["wind"]] = winds[k]
        for name in ("x", "u_prev", "energy_j"):
            b[sl[name]] = xp_in[xs[name]]
        for j, step in enumerate(steps):
            if j == control and part is not None and k % every == 0:  # before its stage
                part(k, b[pc_in], s)
            if isinstance(step, _PythonStage):
                step(b)
                continue
            step.inputs[0][:] = s
            step.inputs[1][:] = b
            step.evaluate()
            s[:] = step.outputs[0]
            b[:] = step.outputs[1]
        u_in[:] = b[sl["u_cmd"]]
        wind_in[:] = winds[k]
        tp_in[0] = k * dt
        plant.evaluate()
        if monitor[alarm]:
            checker.check(k, xp_in, xp_next, wind_in, monitor)
        xp_in[:] = xp_next
        log[k] = b[sl["log"]]
        if watch.done(k, log):
            return log[: k + 1]
    return log


def _block_slice(layout, prefix: str) -> slice:
    sl = [v for name, v in layout.slices.items() if name.startswith(prefix + ".")]
    return slice(sl[0].start, sl[-1].stop)


class _Watch:
    """After each tick: the interrupt look and the progress call every 100 ticks, and the
    stop look every ``every`` ticks (``stop = (every, fn)``; ``fn(log, ticks)`` True ends
    the run)."""

    def __init__(self, n: int, progress, stop) -> None:
        self.n, self.progress = n, progress
        self.every, self.stop_fn = stop if stop is not None else (n + 1, None)
        self.check_at = self.every - 1

    def done(self, k: int, log: np.ndarray) -> bool:
        if k % 100 == 0:
            raise_if_interrupted()  # a Ctrl-C that a library swallowed still ends the run
            if self.progress is not None:
                self.progress(k, self.n)
        if k != self.check_at:
            return False
        self.check_at += self.every
        return bool(self.stop_fn(log, k + 1))


class _PythonStage:
    """A plain-Python plug-in in place of its stage: reads its inputs from the bus and
    writes its outputs (zeros, or NaN for trace_E, when it is switched off)."""

    def __init__(self, obj, bus, active: bool, kind: str) -> None:
        ins, outs, pre_in, pre_out = ((ESTIMATOR_INPUTS, ESTIMATOR_OUTPUTS, "est_in", "est_out")
                                      if kind == "est" else
                                      (PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS, "pc_in",
                                       "pc_out"))  # fmt: skip
        sl = bus.slices
        self.obj, self.active = obj, active
        self.inputs = [(n, sl[f"{pre_in}.{n}"]) for n in ins.names]
        self.outputs = [(n, sl[f"{pre_out}.{n}"]) for n in outs.names]
        self.off = {n: (math.nan if n == "trace_E" else 0.0) for n in outs.names}

    def __call__(self, b: np.ndarray) -> None:
        if not self.active:
            for name, s in self.outputs:
                b[s] = self.off[name]
            return
        out = self.obj.step({name: b[s].copy() for name, s in self.inputs})
        for name, s in self.outputs:
            b[s] = out.get(name, self.off[name])


class _Checker:
    """The divergence checks, run exactly when the tick raises its alarm flag."""

    def __init__(self, fs: FlightSoftware, par: np.ndarray) -> None:
        self.dt_s = fs.plant.dt_s
        sl = fs.plant_side.slices
        self.u_slice, self.x_slice, self.taut_slice = sl["u_prev"], sl["x"], sl["taut_prev"]
        self.length = float(par[fs.params["plant"]][1])
        self.swing_limit = math.radians(MAX_SWING_DEG)
        self.tilt_cos = math.cos(math.radians(MAX_TILT_DEG))
        self.switch_ticks: deque[int] = deque()

    def _t(self, ticks: int) -> float:
        t = 0.0
        for _ in range(ticks):
            t += self.dt_s  # as PlantSimulator accumulates its clock
        return t

    def _fail(self, ticks: int, why: str):
        raise SimulationDiverged(f"t = {self._t(ticks) + self.dt_s:.3f} s: {why}")

    def check(self, k: int, xp: np.ndarray, xp_next: np.ndarray, wind: np.ndarray,
              monitor: np.ndarray) -> None:  # fmt: skip
        why = nonfinite_inputs(xp_next[self.u_slice], wind)
        if why is not None:
            raise SimulationDiverged(f"t = {self._t(k):.3f} s: {why}")
        why = divergence(monitor, xp_next[self.x_slice], self.length, self._t(k),
                         swing_limit_rad=self.swing_limit, tilt_cos=self.tilt_cos,
                         stretch_fraction=MAX_STRETCH_FRACTION)  # fmt: skip
        if why is not None:
            self._fail(k, why)
        prev, now = xp[self.taut_slice], xp_next[self.taut_slice]
        if prev[0] >= 0 and not np.array_equal(prev, now):
            why = chatter(self.switch_ticks, k, self.dt_s, MAX_SLACK_SWITCHES_PER_S)
            if why is not None:
                self._fail(k, why)
