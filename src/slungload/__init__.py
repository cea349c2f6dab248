"""slungload: cooperative transport of a cable-suspended payload by two rotorcraft.

The public API, imported on first use (``import slungload`` itself stays light)::

    from slungload import load_scenario, run_scenario, linearize
    result = run_scenario(load_scenario("case2"), payload_control=True)

Names: :func:`load_scenario`, :class:`Scenario`, :func:`run_scenario`, :class:`RunResult`,
:func:`write_results`, :func:`linearize`, :class:`LinearModel`, :func:`pointmass_model`,
:func:`build_plant`, :func:`trim`, :class:`SystemParams`, :class:`PointMassParams`,
:class:`Formation`, :class:`CascadeGains`, :class:`FGDF`, :func:`register`, :func:`lookup`,
:class:`Plugin`, :class:`Component`, :class:`Layout`, :func:`analyse`, :func:`state_space`,
:func:`build_closed_loop`, :func:`swing_mode`, :func:`clear_caches`.
"""

from __future__ import annotations

import importlib

__all__ = [
    "load_scenario", "Scenario", "run_scenario", "RunResult", "write_results", "linearize",
    "LinearModel", "pointmass_model", "build_plant", "trim", "SystemParams", "PointMassParams",
    "Formation", "CascadeGains", "FGDF", "register", "lookup", "Plugin", "Component", "Layout",
    "analyse", "state_space", "build_closed_loop", "swing_mode", "clear_caches",
]  # fmt: skip

_HOMES = {
    "load_scenario": "slungload.sim.scenario", "Scenario": "slungload.sim.scenario",
    "run_scenario": "slungload.sim.runner", "RunResult": "slungload.sim.runner",
    "write_results": "slungload.sim.results", "linearize": "slungload.model.linear",
    "LinearModel": "slungload.model.linear", "pointmass_model": "slungload.model.pointmass",
    "build_plant": "slungload.model.plant", "trim": "slungload.model.trim",
    "SystemParams": "slungload.params", "PointMassParams": "slungload.params",
    "Formation": "slungload.params", "CascadeGains": "slungload.control.cascade",
    "FGDF": "slungload.estimation.fgdf", "register": "slungload.sim.registry",
    "lookup": "slungload.sim.registry", "Plugin": "slungload.core.plugin",
    "Component": "slungload.core.component", "Layout": "slungload.core.layout",
    "analyse": "slungload.analysis.linear_analysis",
    "state_space": "slungload.analysis.linear_analysis",
    "build_closed_loop": "slungload.analysis.closed_loop",
    "clear_caches": "slungload.core.cache",
    "swing_mode": "slungload.analysis.closed_loop",
}  # fmt: skip


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'slungload' has no attribute {name!r}")
    return getattr(importlib.import_module(home), name)


def __dir__() -> list[str]:
    return sorted(__all__)
