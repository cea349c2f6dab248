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


def test_a_scenario_may_name_a_plugin_registered_after_it_was_loaded(tmp_path, registered,
                                                                     capsys):
    """The file names ``pd_late``, unknown when it is written and loaded: it is valid (its
    validation does not read the registry); the run refuses it in one line, the command
    line with exit 2; once registered, the same loaded scenario runs."""
    from slungload.cli import main

    path = tmp_path / "late.toml"
    load_scenario("case2").updated({"payload_control.controller": "pd_late"}).to_toml(path)
    sc = load_scenario(path)
    assert sc.payload_control.controller == "pd_late"
    assert "pd_late" not in registry.names("payload_controller")
    with pytest.raises(ValueError, match=r"Scenario.payload_control.controller = 'pd_late': "
                                         r"must be one of pd, "):
        run_scenario(sc, True, duration_s=0.5)
    assert main(["run", str(path), "--pc", "on", "--duration", "6", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "payload_control.controller = 'pd_late'" in err[0]
    registered(replace(PD_PLUGIN, name="pd_late"))
    assert "pd_late" in registry.names("payload_controller")  # the list is read live
    late = run_scenario(sc, True, duration_s=5.0)
    pd = run_scenario(load_scenario("case2"), True, duration_s=5.0)
    assert late.summary["payload_controller"] == "pd_late"
    np.testing.assert_array_equal(late.series["zeta_rad"], pd.series["zeta_rad"])


def test_scenario_validation_does_not_read_the_machine(monkeypatch):
    """A scenario is valid whatever memory is free; the run's start checks the memory,
    with the same one-line error."""
    from slungload import limits

    monkeypatch.setattr(limits, "memory_budget_bytes", lambda: 1024.0)
    sc = load_scenario("case2")  # 15,000 ticks: far more than 1 KiB
    assert sc.updated({"duration_s": 200.0}).duration_s == 200.0
    with pytest.raises(ValueError, match=r"^Scenario.duration_s = 150.0: a run of 1.5e\+04 "
                                         r"ticks needs about .* more than the 1 KiB allowed"):
        run_scenario(sc, False)


def test_only_the_plant_tick_rate_is_accepted():
    with pytest.raises(ValueError, match=r"sensors.rate_hz = 50.0: must be 100"):
        load_scenario("case2").updated({"sensors.rate_hz": 50.0, "sensors.delay_s": 0.04})


def test_a_run_saves_as_the_command_line_writes_it(tmp_path):
    """RunResult.save is write_results: marked, strict JSON, refuses a user's directory,
    replaces its own only with overwrite."""
    import json

    from slungload.output_dir import MARKER, OutputPathError

    run = run_scenario(load_scenario("case2"), False, duration_s=6.0)
    d = run.save(tmp_path / "r")
    assert (d / MARKER).is_file() and (d / "scenario.toml").is_file()
    summary = json.loads((d / "summary.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    assert summary["runs"]["off"]["indicators"]["t_m_s"] == run.indicators.t_m_s
    np.testing.assert_array_equal(np.load(d / "series-pc-off.npz")["zeta_rad"],
                                  run.series["zeta_rad"])
    with pytest.raises(OutputPathError):
        run.save(d)  # exists: not without overwrite
    assert run.save(d, overwrite=True) == d
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep")
    with pytest.raises(OutputPathError):
        run.save(user, overwrite=True)
    assert (user / "notes.txt").read_text() == "keep"


def test_one_pass_gives_what_the_run_flies():
    """prepare_run makes everything a run needs once (the shaper tunes itself inside it):
    run_loop on its RunInputs gives run_scenario's record bit for bit, twice over (a run
    changes none of its inputs; the vectors are read-only)."""
    from slungload.sim.engine import run_loop
    from slungload.sim.flight_software import LOG_LAYOUT
    from slungload.sim.prepare import prepare_run

    sc = load_scenario("case2")
    inputs = prepare_run(sc, True, payload_controller="shaper", duration_s=3.0)
    amplitudes, times_s = inputs.context.preparation("payload_controller")
    assert np.sum(amplitudes) == pytest.approx(1.0) and times_s[0] == 0.0
    assert not inputs.parameters.flags.writeable and not inputs.initial_state.flags.writeable
    assert inputs.parameters.shape == (inputs.software.params.size,)
    assert inputs.initial_state.shape == (inputs.software.loop_state.size,)
    first, again = run_loop(inputs), run_loop(inputs)
    np.testing.assert_array_equal(first, again)
    ref = run_scenario(sc, True, payload_controller="shaper", duration_s=3.0)
    np.testing.assert_array_equal(first[:, LOG_LAYOUT["zeta_rad"]].ravel(),
                                  ref.series["zeta_rad"])
