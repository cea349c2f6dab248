"""CasADi -> C compilation, the content-hashed cache, the no-compiler fallback, BufferedCall."""

from __future__ import annotations

import shutil
import warnings

import casadi as ca
import numpy as np
import pytest

from slungload.core import codegen
from slungload.core.codegen import BufferedCall, cache_dir, compile_function, densify_function

HAVE_GCC = shutil.which("gcc") is not None
needs_gcc = pytest.mark.skipif(not HAVE_GCC, reason="gcc not found")


def small_sx_function(name: str = "small", scale: float = 2.0) -> ca.Function:
    """Three inputs (vector, matrix, scalar), three outputs including a 2x3 matrix."""
    x = ca.SX.sym("x", 3)
    A = ca.SX.sym("A", 2, 3)
    s = ca.SX.sym("s")
    y = ca.sin(x) * s + scale * ca.exp(-x**2)
    M = ca.mtimes(A, ca.diag(x)) + s * A**2
    q = ca.dot(x, x) + ca.sumsqr(A) * ca.cos(s)
    return ca.Function(name, [x, A, s], [y, M, q], ["x", "A", "s"], ["y", "M", "q"])


def toy_tick(n_pend: int = 4, n_steps: int = 5, dt: float = 0.002) -> ca.Function:
    """A 100 Hz-style tick: an SX RK4 step of a chain of damped pendulums, called n_steps
    times by an MX function (as the plant is built)."""
    q = ca.SX.sym("q", n_pend)
    v = ca.SX.sym("v", n_pend)
    u = ca.SX.sym("u", n_pend)
    h = ca.SX.sym("h")

    def rhs(q, v):
        coupling = ca.vertcat(0, q[:-1]) - 2 * q + ca.vertcat(q[1:], 0)
        return v, -9.81 * ca.sin(q) - 0.3 * v + 4.0 * coupling + ca.tanh(u)

    k1 = rhs(q, v)
    k2 = rhs(q + h / 2 * k1[0], v + h / 2 * k1[1])
    k3 = rhs(q + h / 2 * k2[0], v + h / 2 * k2[1])
    k4 = rhs(q + h * k3[0], v + h * k3[1])
    q1 = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    v1 = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    step = ca.Function("rk4_step", [ca.vertcat(q, v), u, h], [ca.vertcat(q1, v1)])

    X = ca.MX.sym("x", 2 * n_pend)
    U = ca.MX.sym("u", n_pend)
    y = X
    for _ in range(n_steps):
        y = step(y, U, dt)
    return ca.Function("toy_tick", [X, U], [y], ["x", "u"], ["x_next"])


def random_args(fn: ca.Function, rng) -> list[np.ndarray]:
    return [rng.uniform(-1.0, 1.0, fn.size_in(i)) for i in range(fn.n_in())]


def assert_same(f_ref: ca.Function, f_test: ca.Function, rng, trials: int = 5) -> None:
    for _ in range(trials):
        args = random_args(f_ref, rng)
        for ref, got in zip(f_ref.call(args), f_test.call(args), strict=True):
            ref, got = ref.full(), got.full()
            assert got.shape == ref.shape
            np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-300)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("SLUNGLOAD_CACHE_DIR", str(d))
    monkeypatch.delenv("CC", raising=False)
    return d


@needs_gcc
def test_sx_function_compiled_equals_uncompiled(cache, rng):
    fn = small_sx_function()
    result = compile_function(fn)
    assert result.compiled and not result.from_cache
    assert result.function.class_name() == "External"
    assert result.path.parent == cache and result.path.is_file()
    assert result.path.name == f"small-{result.key}.so"
    assert result.compile_time_s > 0 and result.codegen_time_s > 0
    assert result.function.name_in() == fn.name_in()
    assert result.function.name_out() == fn.name_out()
    assert_same(fn, result.function, rng)
    assert not list(cache.glob("*.tmp")), "temporary files left behind"


@needs_gcc
def test_mx_tick_calling_sx_step_compiled_equals_uncompiled(cache, rng):
    tick = toy_tick()
    result = compile_function(tick)
    assert result.compiled
    assert_same(tick, result.function, rng)


@needs_gcc
def test_second_call_hits_cache_and_changed_function_changes_hash(cache, rng):
    fn = small_sx_function()
    first = compile_function(fn)
    mtime = first.path.stat().st_mtime_ns
    second = compile_function(small_sx_function())  # rebuilt from scratch: same C source
    assert second.from_cache and second.compiled
    assert second.compile_time_s == 0.0
    assert second.path == first.path and second.key == first.key
    assert second.path.stat().st_mtime_ns == mtime
    assert_same(fn, second.function, rng, trials=2)

    changed = compile_function(small_sx_function(scale=3.0))
    assert not changed.from_cache and changed.key != first.key
    other_flags = compile_function(fn, flags=("-O2",))
    assert not other_flags.from_cache and other_flags.key not in (first.key, changed.key)
    assert len(list(cache.glob("*.so"))) == 3

    forced = compile_function(fn, force=True)
    assert not forced.from_cache and forced.path == first.path
    assert_same(fn, forced.function, rng, trials=2)


@needs_gcc
def test_explicit_cache_dir_argument(cache, tmp_path, rng):
    other = tmp_path / "elsewhere" / "nested"
    result = compile_function(small_sx_function(), cache_dir=other)
    assert result.path.parent == other and not cache.exists()


def test_cache_dir_honours_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("SLUNGLOAD_CACHE_DIR", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c"
    monkeypatch.delenv("SLUNGLOAD_CACHE_DIR")
    assert cache_dir() != tmp_path / "c"
    assert "slungload" in cache_dir().parts


def test_cache_dir_without_platformdirs_follows_xdg(tmp_path, monkeypatch):
    monkeypatch.delenv("SLUNGLOAD_CACHE_DIR", raising=False)
    monkeypatch.setitem(__import__("sys").modules, "platformdirs", None)  # ImportError
    monkeypatch.setattr(codegen.sys, "platform", "linux")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "slungload"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "slungload"


def test_fallback_without_compiler(cache, monkeypatch, rng):
    monkeypatch.setenv("CC", str(cache.parent / "no-such-compiler"))
    fn = small_sx_function()
    with pytest.warns(RuntimeWarning, match="uncompiled"):
        result = compile_function(fn)
    assert not result.compiled and result.path is None and result.function is fn
    assert_same(fn, result.function, rng, trials=2)


def test_fallback_when_which_finds_nothing(cache, monkeypatch, rng):
    monkeypatch.setattr(codegen.shutil, "which", lambda name: None)
    fn = toy_tick()
    with pytest.warns(RuntimeWarning, match="uncompiled"):
        result = compile_function(fn)
    assert result.function is fn
    assert_same(fn, result.function, rng, trials=2)


@needs_gcc
def test_fallback_when_compilation_fails(cache, rng):
    fn = small_sx_function()
    with pytest.warns(RuntimeWarning, match="uncompiled"):
        result = compile_function(fn, flags=("--no-such-flag-xyz",))
    assert not result.compiled and result.function is fn
    assert not list(cache.glob("*")), "failed compilation left files in the cache"
    assert_same(fn, result.function, rng, trials=2)


@needs_gcc
def test_damaged_cache_entry_is_recompiled(cache, tmp_path, rng):
    fn = small_sx_function()
    key = compile_function(fn, cache_dir=tmp_path / "other").key  # the key ignores the dir
    damaged = cache / f"small-{key}.so"
    cache.mkdir()
    damaged.write_bytes(b"\0" * 16)
    again = compile_function(fn)
    assert again.compiled and not again.from_cache and again.path == damaged
    assert_same(fn, again.function, rng, trials=2)


def buffered_matches_call(fn: ca.Function, rng) -> None:
    call = BufferedCall(fn)
    inputs, outputs = call.inputs, call.outputs
    assert [a.shape for a in inputs] == [(fn.numel_in(i),) for i in range(fn.n_in())]
    assert [a.shape for a in outputs] == [(fn.numel_out(j),) for j in range(fn.n_out())]
    assert all(a.dtype == np.float64 for a in (*inputs, *outputs))
    for _ in range(3):
        args = random_args(fn, rng)
        for buf, a in zip(call.inputs, args, strict=True):
            buf[:] = a.ravel(order="F")
        assert call() is None
        assert call.inputs is inputs and call.outputs is outputs
        assert all(a is b for a, b in zip(call.inputs, inputs, strict=True))
        assert all(a is b for a, b in zip(call.outputs, outputs, strict=True))
        for got, ref in zip(call.outputs, fn.call(args), strict=True):
            np.testing.assert_allclose(got, ref.full().ravel(order="F"), rtol=1e-13,
                                       atol=1e-300)


def test_buffered_call_uncompiled(rng):
    fn = small_sx_function()
    call = BufferedCall(fn)
    assert call.buffered
    buffered_matches_call(fn, rng)
    buffered_matches_call(toy_tick(), rng)


@needs_gcc
def test_buffered_call_compiled(cache, rng):
    fn = compile_function(small_sx_function()).function
    buffered_matches_call(fn, rng)
    tick = compile_function(toy_tick()).function
    assert BufferedCall(tick).buffered
    buffered_matches_call(tick, rng)


def test_buffered_call_column_major_and_names(rng):
    fn = small_sx_function()
    call = BufferedCall(fn)
    x, A, s = random_args(fn, rng)
    call.input("x")[:] = x.ravel()
    call.input("A")[:] = A.ravel(order="F")
    call.input("s")[:] = s.ravel()
    call()
    M = call.output("M").reshape(fn.size_out(1), order="F")
    np.testing.assert_allclose(M, fn(x, A, s)[1].full(), rtol=1e-13)
    assert np.shares_memory(M, call.outputs[1])


def test_buffered_call_fallback_without_buffer(monkeypatch, rng):
    """Without Function.buffer (older CasADi) the call copies into the same arrays."""
    monkeypatch.delattr(ca.Function, "buffer")
    fn = small_sx_function()
    call = BufferedCall(fn)
    assert not call.buffered
    buffered_matches_call(fn, rng)
    buffered_matches_call(toy_tick(), rng)


@pytest.mark.parametrize("buffer", [True, False])
def test_buffered_call_on_another_calls_inputs(monkeypatch, rng, buffer):
    """Bound to another call's input arrays, a call reads what is written there (no copy):
    its outputs are those of a call with its own inputs holding the same values; arrays
    of the wrong number, size, type or layout are refused."""
    if not buffer:
        monkeypatch.delattr(ca.Function, "buffer")
    fn = small_sx_function()
    first = BufferedCall(fn)
    shared = BufferedCall(small_sx_function("other", scale=3.0), inputs=first.inputs)
    own = BufferedCall(small_sx_function("other", scale=3.0))
    assert all(a is b for a, b in zip(shared.inputs, first.inputs, strict=True))
    for _ in range(3):
        for a, b, v in zip(first.inputs, own.inputs, random_args(fn, rng), strict=True):
            a[:] = b[:] = v.ravel(order="F")
        shared()
        own()
        for got, ref in zip(shared.outputs, own.outputs, strict=True):
            np.testing.assert_array_equal(got, ref)
    x, A, s = first.inputs
    for bad in ((x, A), (x, A, np.zeros(2)), (x, A, np.zeros(1, dtype=np.float32)),
                (x, np.zeros((2, 3)), s), (x, np.zeros(12)[::2], s), (x, A, [0.0])):
        with pytest.raises(ValueError, match="inputs"):
            BufferedCall(fn, inputs=bad)


def test_buffered_call_sparse_io_is_densified(rng):
    z = ca.SX.sym("z", ca.Sparsity.diag(3))  # sparse input: only the diagonal
    w = ca.SX.sym("w", 3)
    out = ca.diag(w) @ z  # sparse (diagonal) output
    fn = ca.Function("sparse", [z, w], [out, ca.SX(2, 1)])
    dense = densify_function(fn)
    assert dense is not fn and densify_function(dense) is dense
    call = BufferedCall(fn)
    assert [a.size for a in call.inputs] == [9, 3]
    assert [a.size for a in call.outputs] == [9, 2]
    Z = rng.uniform(size=(3, 3))
    W = rng.uniform(size=3)
    call.outputs[1][:] = 7.0
    call.inputs[0][:] = Z.ravel(order="F")
    call.inputs[1][:] = W
    call()
    np.testing.assert_allclose(call.outputs[0].reshape(3, 3, order="F"),
                               np.diag(W * np.diag(Z)), rtol=1e-13)
    np.testing.assert_array_equal(call.outputs[1], 0.0)


def test_no_warning_on_success(cache):
    if not HAVE_GCC:
        pytest.skip("gcc not found")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compile_function(small_sx_function())


@needs_gcc
def test_concurrent_compilation_of_one_function(cache, rng):
    from concurrent.futures import ThreadPoolExecutor

    fn = small_sx_function()
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: compile_function(fn, force=True), range(4)))
    assert all(r.compiled for r in results)
    assert len({r.path for r in results}) == 1
    assert [p.name for p in cache.iterdir()] == [results[0].path.name]
    for r in results:
        assert_same(fn, r.function, rng, trials=1)


_COMPILE_IN_A_PROCESS = """
import json, sys
sys.path.insert(0, sys.argv[1])
from test_codegen import toy_tick
from slungload.core.codegen import compile_function
r = compile_function(toy_tick(n_pend=12))
print(json.dumps({"from_cache": r.from_cache, "compiled": r.compiled, "path": str(r.path)}))
"""


@needs_gcc
def test_parallel_processes_compile_one_library_once(cache):
    """Two processes (as two pytest-xdist workers) needing the same library from an empty
    cache: one compiles it, the other waits on its lock and loads it from the cache."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {**os.environ, "SLUNGLOAD_CACHE_DIR": str(cache)}
    here = str(Path(__file__).parent)
    procs = [subprocess.Popen([sys.executable, "-c", _COMPILE_IN_A_PROCESS, here], env=env,
                              stdout=subprocess.PIPE, text=True) for _ in range(2)]
    results = [json.loads(p.communicate(timeout=300)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert all(r["compiled"] for r in results)
    assert sorted(r["from_cache"] for r in results) == [False, True]
    assert results[0]["path"] == results[1]["path"]
    assert [p.name for p in cache.iterdir()] == [Path(results[0]["path"]).name]  # no lock


def test_buffered_call_raises_on_failed_evaluation():
    class Failing(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("failing", {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def eval(self, arg):
            raise ValueError("boom")

    failing = Failing()
    call = BufferedCall(failing)
    assert call.buffered
    with pytest.raises(RuntimeError, match="boom"):
        call()
