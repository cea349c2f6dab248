"""Campaigns: the variation spec, run identity, failure recording, resumption, Dask runs.

The example campaigns are read by path (tests/../src/slungload/data/campaigns), so the
tests do not depend on how the package data are installed.
"""

import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from slungload.params import ParameterError
from slungload.studies.campaign import (
    CONTROLLERS,
    Controller,
    add_campaign_arguments,
    campaign_command,
    load_campaign,
    read_runs,
    register_controller,
    run_campaign,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "src" / "slungload" / "data" / "campaigns"


def campaign(**fields):
    """A small Case 2 campaign as parsed TOML; ``fields`` update the [campaign] table."""
    table = {"name": "t", "scenario": "case2", "seed": 3, "replicates": 2,
             "controllers": ["off", "pd"], "run": {"duration_s": 8.0}}  # fmt: skip
    table.update(fields)
    return {"campaign": table}


def without_wall_time(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=["wall_s"]).sort_values("run_id").reset_index(drop=True)


# ------------------------------------------------------------------------- the spec
def test_examples_load_and_plan():
    seeds = load_campaign(EXAMPLES / "case2_pc_seeds.toml")
    assert seeds.n_runs == len(seeds.plan()) == 200
    assert [c.name for c in seeds.controllers] == ["off", "pd"]
    assert len(set(seeds.seeds)) == 100 and seeds.param_columns == ()
    plan = seeds.plan()
    assert len({t.run_id for t in plan}) == 200
    # the controllers are paired: the same seeds for both
    assert [t.seed for t in plan if t.controller.name == "off"] == [
        t.seed for t in plan if t.controller.name == "pd"]

    mass = load_campaign(EXAMPLES / "case1_mass_wind.toml")
    assert mass.base.name == "case1" and mass.n_runs == 3 * 18 * 2
    assert mass.param_columns == ("system.payload.mass_kg", "wind_ned_m_s")
    assert mass.base.estimation.payload_mass_kg is None  # the mass unknown on board
    t = mass.plan()[-1]
    assert t.params["system.payload.mass_kg"] == 150.0
    assert t.changes["system.environment.wind_ned_m_s"] == pytest.approx([3.54, -3.54, 0.0])
    speeds = {round(float(np.linalg.norm(p.changes["system.environment.wind_ned_m_s"])), 1)
              for p in mass.plan()}
    assert speeds == {0.0, 2.5, 5.0}


@pytest.mark.parametrize("change, needles", [
    ({"bogus": 1}, ["campaign.bogus", "unknown field"]),
    ({"grid": {"system.payload.mass": [50.0]}},
     ['campaign.grid."system.payload.mass"', "unknown field 'mass'", "mass_kg"]),
    ({"grid": {"system.payload.mass_kg": [50.0, -5.0]}},
     ['campaign.grid."system.payload.mass_kg".values.1', "-5.0", "greater than 0"]),
    ({"grid": {"system.payload.mass_kg": []}}, ["system.payload.mass_kg", "at least one"]),
    ({"grid": {"system.formation.gamma_bar_m": [[0, 10, 0]]}}, ["derived"]),
    ({"grid": {"seed": [1, 2]}}, ['campaign.grid."seed"', "replicates"]),
    ({"grid": {"initial.r1_ned_m.3": [1.0]}}, ["initial.r1_ned_m.3", "3 entries"]),
    ({"grid": {"run.duration": [1.0]}}, ["run.duration", "duration_s"]),
    ({"grid": {"system.environment.wind_ned_m_s": {"values": [1.0], "direction": [1, 0]}}},
     ["wind_ned_m_s", "direction"]),
    ({"grid": {"system.environment.wind_ned_m_s": {"values": [1.0], "dir": [1, 0, 0]}}},
     ["wind_ned_m_s", "dir", "unknown field"]),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": {
        "dist": "gauss", "mean": 100, "std": 5}}}},
     ['campaign.random.parameters."system.payload.mass_kg".dist', "'gauss'", "normal"]),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": {
        "dist": "uniform", "low": 150, "high": 50}}}},
     ['"system.payload.mass_kg".high', "150", "must be above low"]),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": {
        "dist": "normal", "mean": 100, "std": 0}}}},
     ['"system.payload.mass_kg".std', "greater than 0"]),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": {
        "dist": "loguniform", "low": 0, "high": 5}}}}, ['"system.payload.mass_kg".low']),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": {
        "dist": "uniform", "low": 50, "hi": 150}}}}, ['"system.payload.mass_kg".hi',
                                                     "unknown field"]),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": {
        "dist": "normal", "mean": 100, "std": 1, "low": 200}}}}, ["low", "0.1 %"]),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": {
        "dist": "choice", "values": []}}}}, ['"system.payload.mass_kg".values']),
    ({"random": {"draws": 3, "parameters": {"system.payload.mass_kg": 5}}},
     ['"system.payload.mass_kg"', "table"]),
    ({"random": {"draws": 0, "parameters": {"system.payload.mass_kg": {
        "dist": "uniform", "low": 50, "high": 150}}}}, ["campaign.random.draws", "0"]),
    ({"random": {"draws": 2, "parameters": {}}}, ["campaign.random.parameters"]),
    ({"seeds": [1, 2]}, ["campaign.seeds", "not both"]),
    ({"replicates": None, "seeds": [1, 1]}, ["campaign.seeds", "distinct"]),
    ({"replicates": 0}, ["campaign.replicates"]),
    ({"seed": -1}, ["campaign.seed"]),
    ({"controllers": ["off", "lqr"]}, ["campaign.controllers.1", "'lqr'", "unknown controller"]),
    ({"controllers": ["off", "off"]}, ["campaign.controllers.1", "twice"]),
    ({"name": "a b"}, ["campaign.name"]),
    ({"run": {"duration_s": -1.0}}, ["campaign.run.duration_s"]),
    ({"scenario": "case9"}, ["case9"]),
])  # fmt: skip
def test_bad_specs_name_the_field(change, needles):
    data = campaign(**change)
    data["campaign"] = {k: v for k, v in data["campaign"].items() if v is not None}
    with pytest.raises(ParameterError) as err:
        load_campaign(data)
    for needle in needles:
        assert needle in str(err.value), (needle, str(err.value))


def test_payload_control_needs_a_filter_mass(tmp_path):
    """A scenario with the mass unknown and no prior has no filter, so "pd" cannot run it
    (Case 1 itself flies an 80 kg prior, which the filter's model can start from)."""
    from slungload.sim.scenario import load_scenario

    path = tmp_path / "no_prior.toml"
    load_scenario("case1").updated({"estimation.payload_mass_prior_kg": None}).to_toml(path)
    with pytest.raises(ParameterError, match=r"campaign.controllers.1 = 'pd'.*payload control"):
        load_campaign(campaign(scenario=str(path), controllers=["off", "pd"]))
    load_campaign(campaign(scenario="case1", controllers=["off", "pd"]))


def test_same_runs_same_ids_however_written(tmp_path):
    spec = load_campaign(campaign(grid={"system.payload.mass_kg": [50, 100]}))
    ids = [t.run_id for t in spec.plan()]
    again = load_campaign(campaign(grid={"system.payload.mass_kg": [50.0, 100.0]}))
    assert [t.run_id for t in again.plan()] == ids  # 50 and 50.0 are the same run
    # the base scenario's name, description and seed do not change what a run computes
    base = spec.base.updated({"name": "renamed", "description": "other words", "seed": 9})
    path = tmp_path / "base.toml"
    base.to_toml(path)
    renamed = load_campaign(campaign(scenario=str(path),
                                     grid={"system.payload.mass_kg": [50, 100]}))
    assert [t.run_id for t in renamed.plan()] == ids
    # the physics does
    other = load_campaign(campaign(grid={"system.payload.mass_kg": [50, 101]}))
    assert [t.run_id for t in other.plan()][:4] == ids[:4]
    assert not set([t.run_id for t in other.plan()][4:]) & set(ids)
    # the campaign written out (base scenario inlined) plans the same runs
    rewritten = load_campaign(tomllib.loads(spec.to_toml()))
    assert [t.run_id for t in rewritten.plan()] == ids


def test_campaign_as_a_section_of_a_scenario_file(tmp_path):
    path = tmp_path / "mine.toml"
    text = (EXAMPLES.parents[0] / "case2.toml").read_text()
    path.write_text(text + textwrap.dedent("""
        [campaign]
        name = "inline"
        seeds = [0, 1]
        controllers = ["off"]
        [campaign.grid]
        "payload_control.k_p_m_rad_s2" = [6.0, 9.0]
        """))
    spec = load_campaign(path)
    assert spec.base.name == "case2" and spec.n_runs == 4 and spec.seeds == (0, 1)
    reference = load_campaign(campaign(name="inline", replicates=None, seeds=[0, 1],
                                       controllers=["off"], run={},
                                       grid={"payload_control.k_p_m_rad_s2": [6.0, 9.0]}))
    assert [t.run_id for t in spec.plan()] == [t.run_id for t in reference.plan()]


def test_random_draws_deterministic_and_in_range():
    params = {
        "system.payload.mass_kg": {"dist": "uniform", "low": 50, "high": 150},
        "system.cable.length_m": {"dist": "loguniform", "low": 10, "high": 20},
        "payload_control.k_p_m_rad_s2": {"dist": "normal", "mean": 9, "std": 3, "low": 5,
                                         "high": 11},
        "system.vehicle.mass_kg": {"dist": "integers", "low": 60, "high": 62},
        "payload_control.k_d_m_rad_s": {"dist": "choice", "values": [1.0, 2.0]},
        "system.environment.wind_ned_m_s": {"dist": "uniform", "low": 0, "high": 5,
                                            "direction": [0.6, 0.8, 0], "name": "wind"},
    }  # fmt: skip
    spec = load_campaign(campaign(random={"draws": 200, "parameters": params}, replicates=1,
                                  controllers=["off"]))
    points = spec.points()
    cols = pd.DataFrame([c for _, c in points])
    assert len(points) == 200 and spec.param_columns[-1] == "wind"
    assert cols["system.payload.mass_kg"].between(50, 150).all()
    assert cols["system.cable.length_m"].between(10, 20).all()
    assert cols["payload_control.k_p_m_rad_s2"].between(5, 11).all()
    assert set(cols["system.vehicle.mass_kg"]) == {60, 61, 62}
    assert set(cols["payload_control.k_d_m_rad_s"]) == {1.0, 2.0}
    by_path = points[7][0]
    assert by_path["system.environment.wind_ned_m_s"] == pytest.approx(
        [0.6 * cols["wind"][7], 0.8 * cols["wind"][7], 0.0])
    # the same seed draws the same; another seed other values
    assert load_campaign(campaign(random={"draws": 200, "parameters": params}, replicates=1,
                                  controllers=["off"])).points() == points
    other = load_campaign(campaign(random={"draws": 200, "parameters": params}, replicates=1,
                                   controllers=["off"], seed=4)).points()
    assert other[0][1]["system.payload.mass_kg"] != points[0][1]["system.payload.mass_kg"]
    # crossed with a grid: every grid value gets the same draws
    crossed = load_campaign(campaign(random={"draws": 3, "parameters": params}, replicates=1,
                                     controllers=["off"],
                                     grid={"formation.k_a_m2_s2": [0.0, 0.05]}))
    cp = [c for _, c in crossed.points()]
    assert len(cp) == 6
    assert [p["system.payload.mass_kg"] for p in cp[:3]] == [
        p["system.payload.mass_kg"] for p in cp[3:]]


def test_controller_registry():
    assert {"off", "feedforward", "scenario"} <= set(CONTROLLERS)
    with pytest.raises(ParameterError, match="already registered"):
        register_controller(Controller("pd", True))
    with pytest.raises(ParameterError, match="Controller.name"):
        register_controller(Controller("no spaces", True))
    mpc = register_controller(Controller("mpc-test", True, "feedforward", "a later law"))
    try:
        spec = load_campaign(campaign(controllers=["off", "mpc-test"]))
        assert spec.controllers[1] is mpc
        assert mpc.run_kwargs(spec.base) == {"payload_control": True, "pc_law": "feedforward"}
    finally:
        CONTROLLERS.pop("mpc-test")


# ------------------------------------------------------------ runs in this process
def test_failures_are_recorded_never_dropped(tmp_path):
    """zeta(0) = 85 deg diverges at once: those runs are rows with their error."""
    spec = campaign(grid={"initial.zeta_deg": [0.0, 85.0]}, run={"duration_s": 2.0})
    r = run_campaign(spec, scheduler="inline", out=tmp_path, progress=False, plots=False)
    t = r.table
    assert r.runs == len(t) == 8 and r.failed == 4 and r.executed == 8
    bad = t[t["initial.zeta_deg"] == 85.0]
    assert (bad["status"] == "failed").all() and bad["error"].str.startswith(
        "SimulationDiverged: t = 0.010 s: swing angle zeta = 85.0 deg").all()
    assert bad["t_m_s"].isna().all() and not bad["completed"].any()
    good = t[t["initial.zeta_deg"] == 0.0]
    assert (good["status"] == "ok").all() and good["error"].isna().all()
    # from rest, 2 s: the swing stays far below the diverged runs' 85 deg; each run took time
    assert good["zeta_max_deg"].between(0.0, 10.0).all() and (good["wall_s"] > 0).all()
    out = json.loads(r.to_json())
    assert set(out) == {"runs", "failed", "runs_per_s", "out", "summary"}
    assert (out["runs"], out["failed"]) == (8, 4)
    assert out["summary"]["controllers"]["off"]["errors"] == {"SimulationDiverged": 2}
    # stored failures are not run again, unless asked
    again = run_campaign(spec, scheduler="inline", out=tmp_path, progress=False, plots=False)
    assert (again.executed, again.skipped, again.failed) == (0, 8, 4)
    retry = run_campaign(spec, scheduler="inline", out=tmp_path, progress=False, plots=False,
                         retry_failed=True)  # fmt: skip
    assert (retry.executed, retry.skipped) == (4, 4)
    assert len(read_runs(tmp_path)) == 8


def test_interrupted_campaign_resumes_without_redoing_runs(tmp_path):
    spec = campaign(grid={"payload_control.k_p_m_rad_s2": [6.0, 9.0]})
    seen = []

    def interrupt(row):
        seen.append(row["run_id"])
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(spec, scheduler="inline", out=tmp_path, progress=False, on_result=interrupt)
    stored = read_runs(tmp_path)
    assert sorted(stored["run_id"]) == sorted(seen)  # flushed on the way out
    done = []
    r = run_campaign(spec, scheduler="inline", out=tmp_path, progress=False,
                     on_result=lambda row: done.append(row["run_id"]))  # fmt: skip
    assert (r.runs, r.executed, r.skipped, r.failed) == (8, 5, 3, 0)
    assert not set(done) & set(seen)
    assert r.table["run_id"].is_unique and (r.table["status"] == "ok").all()
    assert len(list((tmp_path / "runs").glob("part-*.parquet"))) == 1  # compacted
    for f in ("campaign.toml", "plan.parquet", "summary.json", "summary.csv",
              "plots/histograms.png", "plots/boxplots.png",
              "plots/vs_payload_control.k_p_m_rad_s2.png"):
        assert (tmp_path / f).is_file(), f
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["groups"]) == 4 and summary["comparison"]["pd_vs_off"]["pairs"] == 4
    # the written campaign file resumes the same campaign: nothing left to do
    r2 = run_campaign(tmp_path / "campaign.toml", scheduler="inline", out=tmp_path,
                      progress=False, plots=False)  # fmt: skip
    assert (r2.executed, r2.skipped) == (0, 8)


def test_command_line_wiring(tmp_path, capsys):
    """What `slungload campaign FILE ... --json` runs, through an argparse parser."""
    import argparse

    import tomli_w

    path = tmp_path / "c.toml"
    path.write_text(tomli_w.dumps(campaign(replicates=1, run={"duration_s": 2.0})))
    parser = add_campaign_arguments(argparse.ArgumentParser(prog="slungload campaign"))
    args = parser.parse_args([str(path), "--scheduler", "inline", "--out", str(tmp_path / "o"),
                              "--json"])  # fmt: skip
    assert campaign_command(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["runs"], out["failed"], out["out"]) == (2, 0, str(tmp_path / "o"))
    assert out["runs_per_s"] > 0 and set(out["summary"]["controllers"]) == {"off", "pd"}
    args = parser.parse_args([str(path), "--scheduler", "inline", "--out", str(tmp_path / "o")])
    assert campaign_command(args) == 0
    text = capsys.readouterr().out
    assert "2 runs, 0 failed; 0 run now" in text and "2 already stored" in text
    with pytest.raises(ParameterError, match="workers = 0"):
        run_campaign(path, workers=0, out=tmp_path / "o")


def test_stopping_runs_at_final_indicators_changes_no_row(tmp_path):
    """Campaign runs stop once their indicators are final (the default): the same rows
    as full-length runs (stop_at_final = false), under the same run ids."""
    spec = campaign(replicates=1, run={"duration_s": 150.0})
    short = run_campaign(spec, scheduler="inline", out=tmp_path / "short", progress=False,
                         plots=False)  # fmt: skip
    full_spec = campaign(replicates=1, run={"duration_s": 150.0, "stop_at_final": False})
    full = run_campaign(full_spec, scheduler="inline", out=tmp_path / "full", progress=False,
                        plots=False)  # fmt: skip
    assert short.table["completed"].all() and (short.table["status"] == "ok").all()
    pd.testing.assert_frame_equal(without_wall_time(short.table), without_wall_time(full.table))
    # the option changes how runs execute, not what they compute: it resumes the same runs
    again = run_campaign(full_spec, scheduler="inline", out=tmp_path / "short",
                         progress=False, plots=False)  # fmt: skip
    assert (again.executed, again.skipped) == (0, 2)
    with pytest.raises(ParameterError, match="stop_at_final"):
        load_campaign(campaign(run={"stop_at_final": "sometimes"}))


# ---------------------------------------------------------------------- on Dask
@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                     dashboard_address=":0", silence_logs=logging.CRITICAL)  # fmt: skip
    client = Client(c)
    yield c, client
    client.close()
    c.close()


def test_same_table_whatever_the_number_of_workers(tmp_path, cluster):
    """Random draws and seeds come from the campaign seed; rows sorted by run id."""
    spec = campaign(random={"draws": 3, "parameters": {"payload_control.k_p_m_rad_s2": {
        "dist": "uniform", "low": 5.0, "high": 12.0}}}, run={"duration_s": 5.0})
    inline = run_campaign(spec, scheduler="inline", out=tmp_path / "inline", progress=False,
                          plots=False)  # fmt: skip
    one = run_campaign(spec, workers=1, out=tmp_path / "one", progress=False, plots=False)
    two = run_campaign(spec, scheduler=cluster[0].scheduler_address, workers=2,
                       out=tmp_path / "two", progress=False, plots=False)  # fmt: skip
    assert inline.runs == one.runs == two.runs == 12 and two.workers == 2 and one.workers == 1
    pd.testing.assert_frame_equal(without_wall_time(one.table), without_wall_time(inline.table))
    pd.testing.assert_frame_equal(without_wall_time(two.table), without_wall_time(inline.table))
    assert list(two.table["run_id"]) == sorted(two.table["run_id"])


def test_same_rows_whatever_the_batching(cluster):
    """Several runs to a Dask task (an uneven split too): the rows of the runs one by one."""
    from slungload.studies.campaign.execute import execute_run, run_dask

    spec = load_campaign(campaign(replicates=3, run={"duration_s": 3.0}))
    tasks = spec.plan()
    inline = [execute_run(spec.base, t) for t in tasks]
    for batch in (1, 4):
        rows = []
        run_dask(cluster[1], spec, tasks, rows.append, window=8, batch=batch)
        table = pd.DataFrame(rows).drop(columns="wall_s").sort_values("run_id")
        expected = pd.DataFrame(inline).drop(columns="wall_s").sort_values("run_id")
        pd.testing.assert_frame_equal(table.reset_index(drop=True),
                                      expected.reset_index(drop=True))  # fmt: skip


def test_killed_worker_loses_no_run(tmp_path, cluster):
    local, client = cluster
    spec = campaign(replicates=4, run={"duration_s": 150.0})
    pids = client.run(os.getpid)
    killed = []

    def kill_a_busy_worker(row):
        if killed:
            return
        for address, keys in client.processing().items():
            ours = [k for k in keys if str(k).startswith("slungload-run-")]
            if ours and address in pids:
                os.kill(pids[address], signal.SIGKILL)
                killed.append((address, ours))
                return

    r = run_campaign(spec, scheduler=local.scheduler_address, out=tmp_path, progress=False,
                     plots=False, on_result=kill_a_busy_worker)  # fmt: skip
    assert killed, "no worker was busy when the first result came in"
    lost_ids = {k.split("-")[2] for k in killed[0][1]}
    assert (r.runs, r.executed, r.failed) == (8, 8, 0)
    assert (r.table["status"] == "ok").all() and lost_ids <= set(r.table["run_id"])
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it, for the next tests


@pytest.mark.slow
def test_crashed_campaign_process_resumes(tmp_path):
    """SIGKILL the whole campaign (client, scheduler and workers); run it again."""
    spec_path = tmp_path / "c.toml"
    spec = campaign(replicates=6, run={"duration_s": 150.0})
    import tomli_w

    spec_path.write_text(tomli_w.dumps(spec))
    out = tmp_path / "out"
    code = ("import sys; from slungload.studies.campaign import run_campaign; "
            f"run_campaign({str(spec_path)!r}, workers=2, out={str(out)!r}, progress=False, "
            "flush_every_s=0.0)")  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            parts = list((out / "runs").glob("part-*.parquet")) if out.exists() else []
            if len(parts) >= 2:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the campaign stored nothing in 120 s")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    stored = read_runs(out)
    assert 2 <= len(stored) < 12
    r = run_campaign(spec_path, workers=2, out=out, progress=False, plots=False)
    assert (r.runs, r.skipped, r.executed, r.failed) == (12, len(stored), 12 - len(stored), 0)
    before = stored.set_index("run_id").drop(columns="wall_s")
    after = r.table.set_index("run_id").drop(columns="wall_s").loc[before.index]
    pd.testing.assert_frame_equal(after, before)


@pytest.mark.slow
def test_a_run_that_kills_its_worker_is_recorded_as_lost(tmp_path):
    """After distributed's allowed failures the run is a "lost" row, retried next time."""
    crash = Controller("crash", False, options=lambda scenario: os._exit(3))
    spec = load_campaign(campaign(controllers=["off"], replicates=1, run={"duration_s": 2.0}))
    from dataclasses import replace

    spec = replace(spec, controllers=(CONTROLLERS["off"], crash))
    r = run_campaign(spec, workers=1, out=tmp_path, progress=False, plots=False)
    lost = r.table[r.table["controller"] == "crash"]
    assert r.runs == 2 and r.failed == 1 and (lost["status"] == "lost").all()
    assert lost["error"].str.startswith("KilledWorker").all()


def test_registry_payload_controllers_are_campaign_controllers():
    """The controller axis reads the one registry: mpc, damper (and any a user registers)."""
    from slungload.sim.scenario import load_scenario
    from slungload.studies.campaign import controller, controller_names

    assert {"off", "feedforward", "scenario", "pd", "mpc", "damper"} <= set(controller_names())
    kwargs = controller("mpc").run_kwargs(load_scenario("case2"))
    # no law: the run flies the plug-in's own (the MPC's transport: feedforward)
    assert kwargs == {"payload_control": True, "pc_law": None, "payload_controller": "mpc"}
    assert controller("feedforward").run_kwargs(load_scenario("case2"))["pc_law"] == "feedforward"
    with pytest.raises(ParameterError, match="controller = 'nope'"):
        controller("nope")


@pytest.mark.slow
def test_registry_estimators_and_controllers_run_in_a_campaign(tmp_path):
    """The second estimator (a grid over the scenario's estimation.estimator) and the toy
    payload controller (the controller axis) run compiled in a campaign, like any run."""
    spec = campaign(replicates=1, controllers=["pd", "damper"],
                    grid={"estimation.estimator": ["fgdf", "kf"]}, run={"duration_s": 8.0})
    r = run_campaign(spec, scheduler="inline", out=tmp_path, progress=False, plots=False)
    t = r.table
    assert r.runs == 4 and (t["status"] == "ok").all()
    assert set(t["controller"]) == {"pd", "damper"}
    est = t["estimation.estimator"].astype(str).str.strip('"')
    assert set(est) == {"fgdf", "kf"}
    # each combination is a different closed loop: four different swing errors
    assert t["zeta_rms_error_deg"].nunique() == 4
