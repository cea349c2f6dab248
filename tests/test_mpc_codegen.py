"""The payload MPC on OSQP's embedded code and in the compiled engine
(control/mpc_codegen.py, control/mpc_solve_tick.py, control/mpc_component.py): the
embedded solver against OSQP's Python interface on the same QPs, its reset, its sources
(warnings, heap), the C solve tick against the numpy one, the compiled per-tick part
against the Python one, both engines against each other and the replay of a run's QPs."""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

from slungload.control.cascade import CascadeGains
from slungload.control.interface import PAYLOAD_CONTROL_INPUTS
from slungload.control.mpc_codegen import (
    EMBEDDED_FLAGS,
    NATIVE_FLAGS,
    _host_target,
    compile_embedded,
    default_flags,
    write_sources,
)
from slungload.control.mpc_component import MPC_PARAMS, MPC_STATE, mpc_component
from slungload.control.mpc_solve_tick import needed_states
from slungload.control.setpoint import SetpointSmoother
from slungload.control.swing_mpc import PYTHON_MPC_PLUGIN, SwingMPC
from slungload.core.codegen import _compiler
from slungload.core.component import Stepper
from slungload.params import ParameterError
from slungload.sim.mpc_prediction import prediction_for
from slungload.sim.mpc_replay import replay_check
from slungload.sim.onboard_model import onboard_model
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="needs gcc")


@pytest.fixture(scope="module")
def case2():
    return load_scenario("case2")


@pytest.fixture(scope="module")
def model(case2):
    return prediction_for(onboard_model(case2), CascadeGains(), "feedforward")


def make(case2, model, solver="python", **spec) -> SwingMPC:
    return SwingMPC(model, case2.mpc.model_copy(update=spec), scenario=case2,
                    smoother=SetpointSmoother(), solver=solver)  # fmt: skip


def qp_sequence(mpc: SwingMPC, n: int, seed: int) -> list:
    """n QPs of the MPC at states near the hover with transport targets metres away,
    each warm-started (but the first) from the previous one's solution shifted."""
    rng = np.random.default_rng(seed)
    out = []
    for j in range(n):
        x0 = 1e-2 * rng.standard_normal(mpc.model.n_states)
        u2 = rng.uniform(-0.5, 0.5, 2)
        mpc._sp_r = {i: tuple(np.r_[rng.uniform(-5, 5, 2), -20.0] + mpc._offsets[i])
                     for i in (1, 2)}  # fmt: skip
        mpc._sp_v = {i: (0.0, 0.0, 0.0) for i in (1, 2)}
        tr, tv = mpc._target(0, None)
        q, lo, hi = mpc.qp_vectors(x0, u2, tr, tv)
        warm = None if j == 0 else 0.1 * rng.standard_normal(mpc._nu + mpc._ns)
        out.append((q, lo, hi, warm))
    return out


def python_solves(mpc: SwingMPC, qps) -> list:
    mpc._setup_solver()
    res = []
    for q, lo, hi, warm in qps:
        mpc.solver.update(q=q, l=lo, u=hi)
        if warm is not None:
            mpc.solver.warm_start(x=warm)
        r = mpc.solver.solve(raise_error=False)
        res.append((np.array(r.x), int(r.info.iter), str(r.info.status)))
    return res


@needs_gcc
def test_embedded_solver_equals_python_osqp_and_resets(case2, model):
    """A sequence of QPs (iterates carried from one to the next, warm starts): the
    embedded solver's solutions equal OSQP's Python interface's within 1e-6 with the same
    iterations and statuses; after reset() the same sequence gives the same results bit
    for bit (a fresh solver)."""
    mpc = make(case2, model)
    qps = qp_sequence(mpc, 6, seed=7)
    reference = python_solves(mpc, qps)
    mpc._setup_solver()
    emb = compile_embedded(mpc.solver)
    assert (emb.n, emb.m) == (mpc._nu + mpc._ns, mpc._n_rows)
    runs = []
    for _ in range(2):
        emb.reset()
        runs.append([emb.solve(*qp) for qp in qps])
    for (x, it, st), (xe, ite, ste) in zip(reference, runs[0], strict=True):
        assert np.max(np.abs(x - xe)) <= 1e-6
        assert (it, st) == (ite, ste)
    for (x1, i1, s1), (x2, i2, s2) in zip(*runs, strict=True):
        assert np.array_equal(x1, x2) and (i1, s1) == (i2, s2)


@needs_gcc
def test_native_build_computes_the_portable_builds_bits(case2, model):
    """The default build adds the host's instructions (-march=native) but no fused
    multiply-adds (-ffp-contract=off), so its solutions equal the portable build's bit for
    bit, with the same iterations; the two are separate libraries (the host is in the
    native one's cache key)."""
    if _host_target(tuple(_compiler())) is None:
        pytest.skip(f"the compiler does not take {' '.join(NATIVE_FLAGS)}")
    mpc = make(case2, model)
    qps = qp_sequence(mpc, 6, seed=11)
    mpc._setup_solver()
    native = compile_embedded(mpc.solver)
    portable = compile_embedded(mpc.solver, flags=EMBEDDED_FLAGS)
    assert native.path != portable.path
    for qp in qps:
        (x1, i1, s1), (x2, i2, s2) = native.solve(*qp), portable.solve(*qp)
        assert np.array_equal(x1, x2) and (i1, s1) == (i2, s2)


def test_a_compiler_without_native_flags_gets_the_portable_build(monkeypatch, tmp_path):
    """default_flags: a compiler that refuses -march=native (here one that fails every
    call) gets EMBEDDED_FLAGS alone; gcc gets NATIVE_FLAGS too exactly when it compiles a
    file with them."""
    monkeypatch.setenv("CC", "false")
    assert default_flags() == EMBEDDED_FLAGS
    if GCC is not None:
        monkeypatch.setenv("CC", "gcc")
        src = tmp_path / "t.c"
        src.write_text("double f(double a, double b) { return a * b + 1.0; }\n")
        takes = subprocess.run(["gcc", *NATIVE_FLAGS, "-c", str(src), "-o",
                                str(tmp_path / "t.o")], capture_output=True).returncode == 0
        assert default_flags() == (*EMBEDDED_FLAGS, *(NATIVE_FLAGS if takes else ()))


def test_options_without_an_embedded_form_are_errors(case2, model):
    with pytest.raises(ParameterError, match="mpc.polishing = true"):
        make(case2, model, solver="embedded", polishing=True)
    with pytest.raises(ParameterError, match="mpc.time_limit_s = 0.01"):
        make(case2, model, solver="embedded", time_limit_s=0.01)
    with pytest.raises(ParameterError, match="solver = 'gpu'"):
        make(case2, model, solver="gpu")


def _objects(folder, flags) -> list:
    """Compile the sources in ``folder`` one by one; the objects."""
    objs = []
    inc = [f"-I{folder}/inc/public", f"-I{folder}/inc/private", f"-I{folder}"]
    for src in [*sorted((folder / "src").glob("*.c")), folder / "slmpc_wrapper.c",
                folder / "slmpc_mpc.c"]:  # fmt: skip
        strict = src.parent == folder  # the generated files; OSQP's own warn under -Wextra
        obj = src.with_suffix(".o")
        cmd = [GCC, "-std=c99", "-O2", "-c", *inc, str(src), "-o", str(obj)]
        cmd += ["-Wall", "-Wextra", "-Werror"] if strict else []
        proc = subprocess.run(cmd + flags, capture_output=True, text=True, check=False)
        assert proc.returncode == 0, f"{src.name}: {proc.stderr[:500]}"
        objs.append(obj)
    return objs


@needs_gcc
@pytest.mark.parametrize("mode", ["transport", "regulate"])
def test_sources_compile_cleanly_with_no_heap(case2, model, mode, tmp_path):
    """The float32 sources of both modes: the generated files compile with -std=c99
    -Wall -Wextra -Werror, and no object refers to malloc, calloc, realloc or free."""
    mpc = make(case2, model, mode=mode)
    folder = write_sources(mpc.solver, tmp_path / "src32", use_float=True, mpc=mpc)
    assert "#define OSQP_USE_FLOAT" in (folder / "osqp_configure.h").read_text()
    heap = {"malloc", "calloc", "realloc", "free"}
    for obj in _objects(folder, []):
        nm = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True,
                            check=True).stdout.split()  # fmt: skip
        assert not heap & set(nm), obj.name


def _pc_inputs(rng, mpc):
    """Payload-controller inputs and component state near the hover."""
    pc = np.zeros(PAYLOAD_CONTROL_INPUTS.size)
    sl = PAYLOAD_CONTROL_INPUTS.slices
    for i, name in ((1, "r1_1"), (2, "r2_1")):
        pc[sl[name]] = mpc._offsets[i] + np.r_[rng.uniform(-1, 1, 2), 0.1 * rng.standard_normal()]
    pc[sl["x_hat_1"]] = np.radians(rng.uniform(-2, 2, 2))
    pc[sl["r_sp_1"]] = mpc._offsets[1] + np.r_[rng.uniform(-0.5, 0.5, 2), 0.0]
    pc[sl["v_sp"]] = np.r_[rng.uniform(-0.3, 0.3, 2), 0.0]
    st = np.zeros(MPC_STATE.size)
    ss = MPC_STATE.slices
    for i in (1, 2):
        st[ss[f"sp_r_{i}"]] = mpc._offsets[i] + np.r_[rng.uniform(-3, 3, 2), 0.0]
        st[ss[f"sp_v_{i}"]] = np.r_[rng.uniform(-0.5, 0.5, 2), 0.0]
    return pc, st


@needs_gcc
@pytest.mark.parametrize("mode", ["transport", "regulate"])
def test_c_solve_tick_equals_the_numpy_one(case2, model, mode):
    """Four solve ticks in a row from the same inputs: the C solve tick (observer,
    target, QP vectors, embedded solve, plan) gives the blocks the numpy one gives (on
    OSQP's Python interface: within its 1e-6 of the embedded solver) with the same
    iterations and statuses."""
    c_mpc = make(case2, model, solver="embedded", mode=mode)
    py = make(case2, model, mode=mode)
    rng = np.random.default_rng(11)
    for j in range(4):
        k = j * c_mpc.every
        pc, st = _pc_inputs(rng, c_mpc)
        out = c_mpc.solve_at(k, pc, st)
        inputs = PAYLOAD_CONTROL_INPUTS.split(pc)
        state = MPC_STATE.split(st)
        py._sp_r = {i: tuple(state[f"sp_r_{i}"]) for i in (1, 2)}
        py._sp_v = {i: tuple(state[f"sp_v_{i}"]) for i in (1, 2)}
        py._solve_tick(k, k * py.dt_s, inputs)
        np.testing.assert_allclose(out["u_1"], py._u1, atol=1e-6)
        np.testing.assert_allclose(out["u2_new"], py._u2_sent[k], atol=1e-6)
        np.testing.assert_allclose(out["u2_old"], py._u2_sent.get(k - py.every, np.zeros(2)),
                                   atol=1e-6)  # fmt: skip
        assert c_mpc.stats.iterations[-1] == py.stats.iterations[-1]
        assert c_mpc.stats.status[-1] == py.stats.status[-1]


def test_the_solve_tick_keeps_exactly_the_states_the_qp_sees(case2, model):
    """needed_states: every state the QP vectors' maps or the measurements read is kept,
    no kept state's propagation reads a dropped one (so the C computes the kept states
    as the whole model would), and the linearised tick has states that never reach the
    QP (in Case 2, 123 of its 229)."""
    mpc = make(case2, model)
    keep = np.zeros(mpc.model.n_states, bool)
    keep[needed_states(mpc)] = True
    for reader in (mpc._qx, mpc._fb, mpc._obs_c):
        assert not np.any(reader[:, ~keep])
    assert not np.any(mpc._a_n[np.ix_(keep, ~keep)])
    assert 0 < keep.sum() < keep.size


@needs_gcc
def test_two_runs_of_one_compiled_mpc_at_once_are_an_error(case2, model):
    """Two MPCs of the same QP share its compiled solver's state: the one reset first
    cannot solve after the other was reset (instead of solving on the other's state)."""
    a = make(case2, model, solver="embedded")
    b = make(case2, model, solver="embedded")
    pc, st = _pc_inputs(np.random.default_rng(2), a)
    with pytest.raises(RuntimeError, match="one after the other"):
        a.solve_at(0, pc, st)
    b.solve_at(0, pc, st)


def test_compiled_per_tick_part_equals_the_python_one(case2, model):
    """The CasADi per-tick part against SwingMPC._apply over ticks with blocks that
    drive the set point into the speed clip: the same a_PC and set points (transport,
    feedforward law) to round-off; agent 2 takes the new block d ticks after a solve."""
    mpc = make(case2, model)
    comp = mpc_component()
    params = {"dt_s": mpc.dt_s, "speed_limit_m_s": mpc.speed_limit_m_s,
              "every": float(mpc.every), "delay": float(mpc.delay_ticks), "transport": 1.0,
              "feedforward": 1.0}  # fmt: skip
    assert set(params) == set(MPC_PARAMS.names)
    rng = np.random.default_rng(5)
    start = {f"sp_r_{i}": mpc._offsets[i] + np.r_[0.0, 0.0, 0.0] for i in (1, 2)}
    start |= {f"sp_v_{i}": np.zeros(3) for i in (1, 2)}
    # blocks far beyond the box: the planned set-point speed reaches the limit in 2 ticks
    u1, u2_new, u2_old = np.array([150.0, 100.0]), np.array([-100.0, 200.0]), np.array([
        30.0, -20.0])  # fmt: skip
    start |= {"u_1": u1, "u2_new": u2_new, "u2_old": u2_old}
    stepper = Stepper(comp, params, MPC_STATE.pack(start))
    mpc._sp_r = {i: tuple(start[f"sp_r_{i}"]) for i in (1, 2)}
    mpc._sp_v = {i: (0.0, 0.0, 0.0) for i in (1, 2)}
    clipped = False
    for k in range(1, 2 * mpc.every):
        r_sp = {i: np.asarray(mpc._sp_r[i]) + np.r_[0.01 * rng.standard_normal(2), 0.0]
                for i in (1, 2)}  # fmt: skip
        u = dict.fromkeys(PAYLOAD_CONTROL_INPUTS.names, np.zeros(3))
        u |= {"t_s": k * mpc.dt_s, "x_hat_1": np.zeros(2), "x_hat_2": np.zeros(2),
              "r_sp_1": r_sp[1], "r_sp_2": r_sp[2]}
        out = stepper.step(**u)
        phase = k % mpc.every
        agent2 = u2_new if phase >= mpc.delay_ticks else u2_old
        a1 = mpc._apply(1, u1, r_sp[1])
        a2 = mpc._apply(2, agent2, r_sp[2])
        np.testing.assert_allclose(out["a_pc_1"], a1, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(out["a_pc_2"], a2, rtol=1e-12, atol=1e-9)
        state = stepper.state
        for i in (1, 2):
            np.testing.assert_allclose(state[f"sp_r_{i}"], mpc._sp_r[i], rtol=0, atol=1e-12)
            np.testing.assert_allclose(state[f"sp_v_{i}"], mpc._sp_v[i], rtol=1e-12,
                                       atol=1e-9)  # fmt: skip
        clipped |= math.hypot(*mpc._sp_v[1][0:2]) >= mpc.speed_limit_m_s * (1 - 1e-9)
    assert clipped  # the speed clip was exercised


@needs_gcc
def test_engines_run_the_mpc_bit_for_bit(case2):
    """A short Case 2 run of the registry's mpc: compiled and stepped engines give the
    same log bit for bit (the same compiled stages and the same C solve tick), and the
    run's MPC is the embedded one with its statistics."""
    runs = [run_scenario(case2, True, payload_controller="mpc", engine=e, duration_s=3.0)
            for e in ("compiled", "stepped")]  # fmt: skip
    for key, x in runs[0].series.items():
        assert np.array_equal(x, runs[1].series[key], equal_nan=True), key
    mpc = runs[0].plugins["payload_controller"]
    assert isinstance(mpc, SwingMPC) and mpc.solver_kind == "embedded"
    assert len(mpc.stats.solve_s) == 3.0 / 0.01 / mpc.every and mpc.fallback_count == 0
    assert runs[0].summary["engine"] == "compiled"


@needs_gcc
def test_replay_of_a_short_run(case2):
    """The QPs of the first 10 s of Case 2 replayed: embedded within 1e-6 of Python OSQP,
    the same iterations and statuses."""
    out = replay_check(case2, 10.0)
    assert out["solves"] == 50 and out["ok"], out
    assert out["max_abs_difference"] <= 1e-6 and out["iterations_equal"]


@pytest.mark.slow
@needs_gcc
def test_replay_of_a_whole_case2_run():
    out = replay_check("case2")
    assert out["solves"] == 750 and out["ok"], out


@pytest.mark.slow
@needs_gcc
@pytest.mark.parametrize("case", ["case2", "case3"])
def test_whole_runs_agree_with_each_other_and_the_python_mpc(case):
    """Whole Case 2 and Case 3 runs: the two engines bit for bit; against the whole MPC in
    Python (numpy, OSQP's Python interface) the same t_m and the other indicators within
    1e-6 relative (the solvers' arithmetic differs at 1e-7 per solve)."""
    sc = load_scenario(case)
    a = run_scenario(sc, True, payload_controller="mpc", engine="compiled")
    b = run_scenario(sc, True, payload_controller="mpc", engine="stepped")
    c = run_scenario(sc, True, payload_controller=PYTHON_MPC_PLUGIN)
    assert a.indicators.to_dict() == b.indicators.to_dict()
    for key, x in a.series.items():
        assert np.array_equal(x, b.series[key], equal_nan=True), key
    ia, ic = a.indicators.to_dict(), c.indicators.to_dict()
    assert ia["t_m_s"] == ic["t_m_s"]
    for key, value in ia.items():
        if isinstance(value, float):
            assert value == pytest.approx(ic[key], rel=1e-6, nan_ok=True), key


def test_replay_command_refuses_bad_input_in_one_line(capsys):
    """``python -m slungload.sim.mpc_replay``: an unknown case, a duration or tolerance
    out of range are exit 2 with one line naming the value and its range, before any run."""
    from slungload.sim.mpc_replay import main

    assert main(["nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scenario 'nope'" in err[0]
    for argv, name, allowed in ((["--duration", "-1"], "--duration", "(0, 86400] s"),
                                (["--duration", "nan"], "--duration", "(0, 86400] s"),
                                (["--tol", "nan"], "--tol", "(0, 1]"),
                                (["--tol", "0"], "--tol", "(0, 1]")):
        with pytest.raises(SystemExit) as exc:
            main(["case2", *argv])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"{name} = " in err[0] and allowed in err[0], err
