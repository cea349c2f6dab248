"""Agent 1's on-board chain as C (slungload.onboard): what the export must show.

- the chain composed from the simulation's components reproduces the simulation's
  on-board outputs in Python, tick by tick;
- the exported C builds with ``gcc -std=c99 -Wall -Wextra -Werror -O2``, in float64 and
  float32, and replaying the Case 2 and Case 1 runs (simulated here, the whole scenario
  each) through ``slungload_step`` gives the simulation's zeta_hat, zeta_dot_hat, a_PC,1
  and mass estimate (and trace E, zeta_m, u^_1) to 1e-12 in float64; the float32 error
  is reported;
- the step's objects reference no heap function and define no writable data (``nm``);
  two instances stepped in turn give what each gives alone;
- the stack per call (``-fstack-usage``, no dynamic frames), code size (``size``), state
  size and time per step are reported;
- bad input: a plug-in with no C form, one reading the simulation's truth, no compiler;
- the transport MPC (slow): the export of Case 2 with ``mpc`` builds clean in both
  precisions with OSQP's generated solver; replaying the whole run gives the simulation's
  estimator outputs to 1e-12, the same ADMM iterations at every solve, agent 1's planned
  block and the set-point shift a_PC dt^2 of both agents within 1e-6 (float64), and
  reports the float32 error; no heap, writable data only in the solver's workspace; the
  cost per solve tick and between is reported.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slungload.onboard.chain import (
    ONBOARD_OUTPUTS,
    build_chain,
    expected_outputs,
    replay_inputs,
)
from slungload.onboard.export import (
    CFLAGS,
    HEAP_SYMBOLS,
    build_lines,
    export_onboard,
    read_table,
    write_table,
)
from slungload.onboard.mpc import record_run
from slungload.params import ParameterError
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc not found")
REQUIRED = ("zeta_hat_rad", "zeta_dot_hat_rad_s", "a_pc_ned_m_s2", "mass_estimate_prev_kg")
FLOAT64_TOL = 1e-12
SOURCES = ("slungload_replay.c", "slungload_onboard.c", "slungload_chain.c")


def _expected(series, chain):
    out = expected_outputs(series)
    out[0, ONBOARD_OUTPUTS["u_hat_prev_ned_n"]] = chain.initial_state[
        chain.component.state["u_hat_1"]]
    return out


def test_chain_reproduces_the_simulation_in_python():
    scenario = load_scenario("case2")
    chain = build_chain(scenario)
    series = run_scenario(scenario, duration_s=8.0).series
    out = chain.run(replay_inputs(series))
    expected = _expected(series, chain)
    assert np.array_equal(np.isnan(out), np.isnan(expected))
    ok = ~np.isnan(expected)
    assert np.max(np.abs(out[ok] - expected[ok])) <= FLOAT64_TOL
    assert np.max(np.abs(series["zeta_hat_rad"])) > 1e-3  # the estimate is not trivial
    assert np.max(np.abs(series["a_pc_1_ned_m_s2"])) > 1e-3  # nor is payload control


@pytest.fixture(scope="module", params=["case2", "case1"])
def exported(request, tmp_path_factory):
    """The export of a case, and that whole case simulated again here."""
    if GCC is None:
        pytest.skip("gcc not found")
    scenario = load_scenario(request.param)
    out = tmp_path_factory.mktemp(request.param) / "onboard"
    result = export_onboard(scenario, out, bench_seconds=0.05)
    run = run_scenario(scenario)
    chain = build_chain(scenario)
    return {"name": request.param, "dir": out, "result": result, "series": run.series,
            "chain": chain, "pc": run.payload_control}


def _build(directory: Path, build: Path, extra=()) -> Path:
    build.mkdir(exist_ok=True)
    exe = build / "replay"
    subprocess.run([GCC, *CFLAGS, *extra, "-o", str(exe), *SOURCES, "-lm"], cwd=directory,
                   check=True, capture_output=True, text=True)  # fmt: skip
    return exe


def _objects(directory: Path, build: Path, extra=()) -> dict[str, Path]:
    build.mkdir(exist_ok=True)
    out = {}
    for name in ("slungload_onboard", "slungload_chain"):
        obj = build / f"{name}.o"
        subprocess.run([GCC, *CFLAGS, *extra, "-c", f"{name}.c", "-o", str(obj)],
                       cwd=directory, check=True, capture_output=True, text=True)
        out[name] = obj
    return out


@needs_gcc
@pytest.mark.parametrize("precision, extra", [("float64", ()),
                                              ("float32", ("-DSLUNGLOAD_FLOAT32",))])
def test_replay_matches_the_simulation(exported, precision, extra, tmp_path):
    d, series, chain = exported["dir"], exported["series"], exported["chain"]
    exe = _build(d, tmp_path / precision, extra)  # -Werror: any warning fails the build
    inputs = write_table(tmp_path / "inputs.bin", replay_inputs(series))
    subprocess.run([str(exe), str(inputs), str(tmp_path / "out.bin")], check=True)
    out = read_table(tmp_path / "out.bin")
    expected = _expected(series, chain)
    assert out.shape == expected.shape == (series["t_s"].size, ONBOARD_OUTPUTS.size)
    assert series["t_s"][-1] >= load_scenario(exported["name"]).duration_s - 0.011
    assert np.array_equal(np.isnan(out), np.isnan(expected))
    errors = {}
    for name, sl in ONBOARD_OUTPUTS.slices.items():
        ok = ~np.isnan(expected[:, sl])
        errors[name] = float(np.max(np.abs(out[:, sl][ok] - expected[:, sl][ok]),
                                    initial=0.0))  # fmt: skip
    print(f"\n{exported['name']} {precision} max abs replay error: {errors}")
    mass = series["mass_estimate_kg"]
    assert np.isfinite(mass[-1]) and 90.0 < mass[-1] < 110.0  # a real estimate is compared
    if precision == "float64":
        assert all(e <= FLOAT64_TOL for e in errors.values()), errors
    else:  # reported; single precision keeps about 7 digits of values of order 1 to 1e3
        assert errors["zeta_hat_rad"] < 1e-5 and errors["mass_estimate_prev_kg"] < 1e-2
    # the export's own test found the same
    figures = exported["result"].figures["builds"][precision]["replay"]
    assert all(figures[n]["nan_mismatches"] == 0 for n in ONBOARD_OUTPUTS.names)
    if precision == "float64":
        assert all(figures[n]["max_abs_error"] <= FLOAT64_TOL for n in REQUIRED)


@needs_gcc
@pytest.mark.parametrize("extra", [(), ("-DSLUNGLOAD_FLOAT32",)])
def test_step_objects_use_no_heap_and_no_writable_data(exported, extra, tmp_path):
    for obj in _objects(exported["dir"], tmp_path, extra).values():
        symbols = [line.split() for line in subprocess.run(
            ["nm", str(obj)], check=True, capture_output=True, text=True).stdout.splitlines()]
        names = {s[-1].lstrip("_") for s in symbols}
        assert not names & set(HEAP_SYMBOLS), obj.name
        assert not [s for s in symbols if len(s) >= 2 and s[-2] in "DdBbCGgSs"], obj.name


@needs_gcc
def test_two_instances_interleaved_equal_each_alone(exported, tmp_path):
    if exported["name"] != "case2":
        pytest.skip("one case is enough")
    exe = _build(exported["dir"], tmp_path / "b")
    a = write_table(tmp_path / "a.bin", replay_inputs(exported["series"]))
    other = run_scenario(load_scenario("case2"), seed=7, duration_s=30.0).series
    b = write_table(tmp_path / "b.bin", replay_inputs(other))
    for src, dst in ((a, "a-alone.bin"), (b, "b-alone.bin")):
        subprocess.run([str(exe), str(src), str(tmp_path / dst)], check=True)
    subprocess.run([str(exe), str(a), str(tmp_path / "a-both.bin"), str(b),
                    str(tmp_path / "b-both.bin")], check=True)  # fmt: skip
    for name in ("a", "b"):
        alone = read_table(tmp_path / f"{name}-alone.bin")
        both = read_table(tmp_path / f"{name}-both.bin")
        assert np.array_equal(alone, both, equal_nan=True)
    assert not np.array_equal(read_table(tmp_path / "a-alone.bin")[:3000],
                              read_table(tmp_path / "b-alone.bin"), equal_nan=True)


@needs_gcc
def test_cost_figures(exported):
    builds = exported["result"].figures["builds"]
    state = exported["chain"].component.state.size
    for precision, real in (("float64", 8), ("float32", 4)):
        b = builds[precision]
        assert b["heap_symbols"] == [] and b["writable_data_symbols"] == []
        assert b["stack_qualifiers"] == ["static"]  # no variable-size frames
        assert 0 < b["stack_bytes"] < 8192
        assert 0 < b["text_bytes"] < 200_000
        assert b["state_bytes"] == state * real
        assert 0 < b["ns_per_step"] < 1e6
    readme = (exported["dir"] / "README.md").read_text()
    assert "gcc -std=c99 -Wall -Wextra -Werror -O2" in readme
    assert "-DSLUNGLOAD_FLOAT32" in readme and "max abs error `zeta_hat_rad`" in readme
    saved = json.loads((exported["dir"] / "figures.json").read_text())
    assert saved["builds"]["float64"]["state_bytes"] == state * 8


def test_plugins_without_an_onboard_form_are_refused():
    case2 = load_scenario("case2")
    with pytest.raises(ParameterError, match="payload_control.controller = 'ocp'.*pd.*mpc"):
        build_chain(case2.updated({"payload_control.controller": "ocp"}))
    with pytest.raises(ParameterError, match="controller = 'nmpc'.*periodic part.*Python"):
        build_chain(case2.updated({"payload_control.controller": "nmpc"}))
    with pytest.raises(ParameterError, match="mpc.mode = 'regulate'.*transport"):
        build_chain(case2.updated({"payload_control.controller": "mpc",
                                   "mpc.mode": "regulate"}))
    with pytest.raises(ParameterError, match="estimation.estimator = 'ideal'.*swing_true"):
        build_chain(case2.updated({"estimation.estimator": "ideal"}))


CLI = [sys.executable, "-m", "slungload.cli"]


def test_without_a_compiler_the_files_are_written_and_untested(tmp_path):
    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"))
    proc = subprocess.run([*CLI, "export", "onboard", "case2", "--out", "out"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "no C compiler" in err[0] and "not compiled or tested" in err[0]
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"slungload_chain.c", "slungload_onboard.h", "slungload_onboard.c",
            "slungload_replay.c", "README.md"} <= names  # fmt: skip
    assert "figures.json" not in names
    assert "**Not tested**" in (tmp_path / "out" / "README.md").read_text()


# --------------------------------------------------------------------------- the MPC
MPC_TOL = 1e-6  # the embedded solver's iterates against the Python solve's (same iterations)


@pytest.fixture(scope="module")
def mpc_exported(tmp_path_factory):
    """The export of Case 2 with the transport MPC (its whole run), and the run again."""
    if GCC is None:
        pytest.skip("gcc not found")
    scenario = load_scenario("case2").updated({"payload_control.controller": "mpc"})
    out = tmp_path_factory.mktemp("mpc") / "onboard"
    result = export_onboard(scenario, out, bench_seconds=0.05)
    run, record = record_run(scenario)
    chain = build_chain(scenario)
    return {"dir": out, "result": result, "series": run.series, "record": record,
            "chain": chain, "scenario": scenario}


def _mpc_replay(ex, tmp_path, precision):
    d, chain = ex["dir"], ex["chain"]
    inputs = write_table(tmp_path / "inputs.bin", replay_inputs(ex["series"], ex["record"]))
    exe = tmp_path / f"replay-{precision}"
    line = build_lines(mpc=True)[precision].split()
    at = line.index("-o")
    subprocess.run([GCC, *line[1:at + 1], str(exe), *line[at + 2:]], cwd=d, check=True,
                   capture_output=True, text=True)  # fmt: skip
    subprocess.run([str(exe), str(inputs), str(tmp_path / "out.bin")], check=True)
    expected = expected_outputs(ex["series"], ex["record"])
    expected[0, ONBOARD_OUTPUTS["u_hat_prev_ned_n"]] = chain.initial_state[
        chain.component.state["u_hat_1"]]
    return read_table(tmp_path / "out.bin"), expected, exe, inputs


def _max_error(out, expected, sl):
    ok = ~np.isnan(expected[:, sl])
    return float(np.max(np.abs(out[:, sl][ok] - expected[:, sl][ok]), initial=0.0))


@needs_gcc
@pytest.mark.slow
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_mpc_replay_matches_the_simulation(mpc_exported, precision, tmp_path):
    ex = mpc_exported
    out, expected, _, _ = _mpc_replay(ex, tmp_path, precision)
    layout, record = ex["chain"].outputs, ex["record"]
    assert out.shape == expected.shape == (record.ticks, layout.size)
    assert record.ticks == round(ex["scenario"].duration_s / ex["chain"].context.dt_s)
    assert np.array_equal(np.isnan(out), np.isnan(expected))
    errors = {n: _max_error(out, expected, sl) for n, sl in layout.slices.items()}
    dt2 = ex["chain"].context.dt_s ** 2
    shift = {n: errors[n] * dt2 for n in ("a_pc_ned_m_s2", "a_pc_2_ned_m_s2")}
    print(f"\nMPC {precision} max abs replay error: {errors}; a_PC dt^2 (m): {shift}")
    assert np.max(np.abs(record.block_1)) > 0.1  # the plans are not trivial
    assert np.count_nonzero(record.iterations) == record.solve_ticks.size > 100
    if precision == "float64":
        for name in ("zeta_hat_rad", "zeta_dot_hat_rad_s", "mass_estimate_prev_kg"):
            assert errors[name] <= FLOAT64_TOL, (name, errors[name])
        iterations = layout["mpc_iterations"]
        assert np.array_equal(out[:, iterations], expected[:, iterations])
        assert errors["mpc_block_1_m_s2"] <= MPC_TOL
        assert max(shift.values()) <= MPC_TOL
    else:  # reported; the estimator part as in the PD chain
        assert errors["zeta_hat_rad"] < 1e-5 and errors["mass_estimate_prev_kg"] < 1e-2
        assert np.all(np.isfinite(out[:, layout["mpc_block_1_m_s2"]]))
    figures = ex["result"].figures["builds"][precision]["replay"]
    assert all(figures[n]["nan_mismatches"] == 0 for n in layout.names)


@needs_gcc
@pytest.mark.slow
def test_mpc_objects_use_no_heap_and_only_the_solver_has_static_data(mpc_exported):
    builds = mpc_exported["result"].figures["builds"]
    for precision in ("float64", "float32"):
        b = builds[precision]
        assert b["heap_symbols"] == []
        assert b["writable_data_symbols"] == []  # the chain, the API and the MPC
        assert b["solver_writable_symbols"] > 0 and b["solver_static_bytes"] > 0
        assert 0 < b["ns_per_other_step"] < b["ns_per_solve_step"] <= b["max_ns_per_step"]
        assert b["timed_solve_steps"] == mpc_exported["record"].solve_ticks.size
        assert b["state_bytes"] > mpc_exported["chain"].component.state.size * 4
    readme = (mpc_exported["dir"] / "README.md").read_text()
    assert "time per solve tick" in readme and "osqp64" in readme


@needs_gcc
@pytest.mark.slow
def test_mpc_harness_refuses_two_instances(mpc_exported, tmp_path):
    _, _, exe, inputs = _mpc_replay(mpc_exported, tmp_path, "float64")
    proc = subprocess.run([str(exe), str(inputs), str(tmp_path / "a.bin"), str(inputs),
                           str(tmp_path / "b.bin")], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 1 and "one MPC instance per program" in proc.stderr
