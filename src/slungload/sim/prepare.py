"""One pass from a scenario and a run's options to what the run needs.

:func:`prepare_run` resolves the plug-ins (registered names, :class:`~slungload.core.
plugin.Plugin` entries or plain-Python objects), picks the PC law, reads the PX4 settings
(profile, the scenario's ``[px4]`` table, a parameter file's values), finds the build
(:func:`~slungload.sim.engine.get_build`: its key from the scenario's system, sampling and
plug-ins), makes the run's context (:func:`~slungload.sim.context.run_context`: the trim,
the initial state, the noise, the wind, the on-board model), prepares each active
plug-in on the closed loop linearised at the on-board model, and makes the parameter
vector and the initial loop state (:func:`~slungload.sim.engine.loop_inputs`). Its
:class:`~slungload.sim.engine.RunInputs` is handed down whole: the runner runs it, the
on-board chain and the benchmarks read their vectors from it; nothing re-derives a part
of it from the scenario.
"""

from __future__ import annotations

from dataclasses import replace

from slungload.control.px4_params import flight_settings
from slungload.control.px4_trajectory import Px4Trajectory
from slungload.core.plugin import Plugin, PluginKind
from slungload.params import ParameterError
from slungload.sim import registry
from slungload.sim.context import run_context
from slungload.sim.engine import RunInputs, get_build, loop_inputs
from slungload.sim.loop_modes import OnboardLoop
from slungload.sim.scenario import Scenario

__all__ = ["prepare_run", "resolve_plugin"]

_PYTHON_PART = {kind: Plugin("python", kind, "a plain-Python plug-in object",
                             python=lambda _context: None)
                for kind in ("estimator", "payload_controller")}  # fmt: skip


def resolve_plugin(kind: PluginKind, choice) -> tuple[Plugin, object | None]:
    """(registry entry, plain-Python object or None) for a name, a
    :class:`~slungload.core.plugin.Plugin` or a plug-in object (``step(inputs)``)."""
    if isinstance(choice, str):
        return registry.lookup(kind, choice), None
    if isinstance(choice, Plugin):
        if choice.kind != kind:
            raise ParameterError(f"plug-in {choice.name!r} is a {choice.kind}, not a {kind}")
        return choice, None
    if callable(getattr(choice, "step", None)):
        return _PYTHON_PART[kind], choice
    raise ParameterError(f"{kind.replace('_', ' ')} = {choice!r}: give a registered name, a "
                         "Plugin or an object with step(inputs)")


def prepare_run(
    scenario: Scenario,
    payload_control: bool | None = None,
    *,
    seed: int | None = None,
    gains=None,
    smoother=None,
    pc_law: str | None = None,
    estimator=None,
    payload_controller=None,
    feedforward_payload_kg: float | None = None,
    duration_s: float | None = None,
    profile=None,
    px4_params=None,
    trajectory: Px4Trajectory | None = None,
) -> RunInputs:
    """Everything ``scenario`` needs to run with these options, made once (module
    docstring); the keywords are :func:`~slungload.sim.runner.run_scenario`'s.

    One-line ParameterErrors for an estimator given explicitly where the on-board payload
    mass is unknown (no swing model) and for a payload controller given with payload
    control off. The scenario is not changed."""
    est_plugin, est_obj = resolve_plugin("estimator", estimator or scenario.estimation.estimator)
    pc_plugin, pc_obj = resolve_plugin(
        "payload_controller", payload_controller or scenario.payload_control.controller)
    if pc_law is None:
        pc_on = scenario.payload_control.enabled if payload_control is None else payload_control
        pc_law = (pc_plugin.pc_law(scenario) if pc_on and pc_obj is None
                  and pc_plugin.pc_law is not None else "paper")  # fmt: skip
    settings = flight_settings(profile, scenario.px4, scenario.setpoint_generator, px4_params)
    gains = gains or settings.gains
    generator = ("px4" if trajectory is not None else "smoother" if smoother is not None
                 else settings.generator)  # fmt: skip
    if generator == "px4":
        trajectory = trajectory or settings.trajectory or Px4Trajectory()
    build = get_build(scenario, gains, est_plugin, pc_plugin, generator=generator)
    ctx = run_context(scenario, build.software.plant, build.trim, payload_control, gains=gains,
                      seed=seed, duration_s=duration_s, pc_law=pc_law, smoother=smoother,
                      feedforward_payload_kg=feedforward_payload_kg,
                      trajectory=trajectory if generator == "px4" else None)  # fmt: skip
    if estimator is not None and not ctx.has_estimator:
        raise ParameterError(f"estimator {est_plugin.name!r} cannot run in scenario "
                             f"{scenario.name!r}: the on-board payload mass "
                             "(estimation.payload_mass_kg) and its prior (estimation."
                             "payload_mass_prior_kg) are not set, so there is no swing "
                             "model")  # fmt: skip
    if payload_controller is not None and not ctx.pc:
        raise ParameterError(f"payload controller {pc_plugin.name!r} given with payload "
                             "control off")  # fmt: skip
    active = (("estimator", est_plugin, est_obj, ctx.has_estimator),
              ("payload_controller", pc_plugin, pc_obj, ctx.pc))
    ctx = replace(ctx, closed_loop=OnboardLoop(ctx.onboard, gains))
    ctx = replace(ctx, prepared={kind: plugin.prepare(ctx) for kind, plugin, obj, on in active
                                 if on and obj is None and plugin.prepare is not None})
    if est_obj is None and est_plugin.component is None and ctx.has_estimator:
        est_obj = est_plugin.python(ctx)
    if pc_obj is None and pc_plugin.component is None and ctx.pc:
        pc_obj = pc_plugin.python(ctx)
    periodic = None  # a compiled payload controller's Python part (the MPC's solve)
    if pc_obj is None and pc_plugin.component is not None and pc_plugin.periodic and ctx.pc:
        periodic = pc_plugin.periodic(ctx)
    return loop_inputs(build, ctx, estimator=est_obj, payload_controller=pc_obj,
                       settings=settings, periodic=periodic)  # fmt: skip
