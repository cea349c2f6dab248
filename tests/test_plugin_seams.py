"""The seams between the runner and its plug-ins: a plug-in prepares itself from the run's
context (nothing called first), every parameter and state entry is given (a forgotten
one is an error naming it), and a scenario may name a plug-in registered after it was
loaded."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from slungload.control.payload_pd import PD_PLUGIN
from slungload.sim import registry
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario


@pytest.fixture
def registered():
    """Register plug-ins for one test; forget them after."""
    added = []

    def add(plugin):
        added.append(plugin)
        return registry.register(plugin)

    yield add
    for p in added:
        registry._REGISTRY[p.kind].pop(p.name, None)


def test_a_forgotten_parameter_is_an_error_naming_it(registered):
    """Eq. 47's component with a ``parameters(ctx)`` that gives k_p only: the run refuses
    before anything flies, naming the plug-in and ``k_d`` (never k_d = 1.0)."""
    registered(replace(PD_PLUGIN, name="pd_forgetful",
                       parameters=lambda ctx: {"k_p": ctx.scenario.payload_control.k_p_m_rad_s2}))
    with pytest.raises(ValueError, match=r"plug-in 'pd_forgetful'.*'k_d'"):
        run_scenario(load_scenario("case2"), True, payload_controller="pd_forgetful",
                     duration_s=0.5)


def test_an_unknown_parameter_is_an_error_too(registered):
    registered(replace(PD_PLUGIN, name="pd_extra", parameters=lambda ctx: {
        "k_p": 9.0, "k_d": 2.0, "k_i": 1.0}))
    with pytest.raises(ValueError, match=r"plug-in 'pd_extra'.*'k_i'"):
        run_scenario(load_scenario("case2"), True, payload_controller="pd_extra",
                     duration_s=0.5)


def test_prepare_runs_once_per_run_and_its_result_reaches_the_parameters(registered):
    """A plug-in whose gains come from its own ``prepare`` flies exactly as the built-in
    PD with those gains: the runner calls it once, with the run's on-board model, before
    the parameters are made."""
    calls = []

    def prepare(ctx):
        calls.append(ctx.onboard)
        return {"k_p": 4.5, "k_d": 1.0}

    registered(replace(PD_PLUGIN, name="pd_prepared", prepare=prepare,
                       parameters=lambda ctx: ctx.preparation("payload_controller")))
    sc = load_scenario("case2")
    mine = run_scenario(sc, True, payload_controller="pd_prepared", duration_s=10.0)
    ref = run_scenario(sc.updated({"payload_control.k_p_m_rad_s2": 4.5,
                                   "payload_control.k_d_m_rad_s": 1.0}), True,
                       payload_controller="pd", duration_s=10.0)  # fmt: skip
    assert len(calls) == 1
    assert calls[0].payload_mass_kg == sc.estimation.payload_mass_kg  # never the true mass
    assert calls[0].payload_mass_kg != sc.system.payload.mass_kg
    np.testing.assert_array_equal(mine.series["zeta_rad"], ref.series["zeta_rad"])
    # with payload control off the plug-in is not active: not prepared
    run_scenario(sc, False, payload_controller=None, duration_s=0.5)
    assert len(calls) == 1
