"""CasADi Function -> C -> shared library, with a content-hashed cache, and buffered calls.

The simulation plant is a CasADi Function (one 100 Hz tick = 5 RK4 steps). Evaluated by
CasADi's virtual machine it is several times slower than the same function compiled to C,
and calling either with numpy arguments costs more in numpy <-> DM conversions than the
plant itself (``benchmarks/buffer_call.py`` measures both). This module removes both costs:

:func:`compile_function`
    Generates C for a Function with :class:`casadi.CodeGenerator`, compiles it with
    ``$CC`` (default ``gcc``) :data:`DEFAULT_FLAGS` ``-shared -fPIC`` into the cache
    directory and loads it with :func:`casadi.external`. The library's file name is
    ``<function name>-<sha256>.so``, the hash taken over the generated C source, the
    compiler command and flags, the first line of ``<compiler> --version``, the CasADi
    version and the platform, so an unchanged function is compiled once per machine and
    then loaded from the cache. Libraries are written under a temporary name in the cache
    directory and renamed into place (:func:`os.replace`), so concurrent processes never
    see a half-written file; a lock file per library while it compiles (POSIX ``flock``)
    makes concurrent processes that need the same library compile it once: the others
    wait, then load it.
    Without a working compiler it warns (:class:`RuntimeWarning`)
    and returns the original, uncompiled function. The result is a
    :class:`CompiledFunction`: the Function to call plus how it was obtained (path,
    compiled or not, from the cache or not, code generation and compile times).
:func:`cache_dir`
    ``$SLUNGLOAD_CACHE_DIR`` if set, else the user cache directory for ``slungload``.
:class:`BufferedCall`
    Binds preallocated 1-D float64 numpy arrays to a Function's inputs and outputs once,
    through :meth:`casadi.Function.buffer` (a ``FunctionBuffer``); each call then
    evaluates straight from and into those arrays, with no conversion.

Typical use::

    tick = compile_function(plant_tick).function
    call = BufferedCall(tick)
    x, u = call.inputs
    for k in range(n):
        u[:] = controller(x)
        call()
        x[:] = call.outputs[0]
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = [
    "DEFAULT_FLAGS",
    "CompiledFunction",
    "BufferedCall",
    "cache_dir",
    "compile_function",
    "densify_function",
]

_CACHE_ENV = "SLUNGLOAD_CACHE_DIR"
_APP_NAME = "slungload"
# File name given to the generated C. It sets the prefix of the library's internal symbols
# (CASADI_PREFIX), so it is fixed: the source, and so the hash, must not depend on it.
_SOURCE_NAME = "slungload_codegen.c"
_LINK_FLAGS = ("-shared", "-fPIC")
DEFAULT_FLAGS = ("-O1",)
"""The optimisation flags of :func:`compile_function`. CasADi's generated code is long
straight-line arithmetic: on the closed-loop tick (400 kB of C) gcc ``-O1`` takes about
60 % of ``-O3``'s compile time and the tick runs about 8 % slower (``-O2`` compiles as
slowly as ``-O3``). On x86-64 the results are the same bit for bit (neither level
reorders floating-point arithmetic there); where gcc fuses multiply-adds (e.g. on ARM)
levels can differ in the last bits. Pass ``flags=("-O3",)`` for the fastest code."""
_LIBS = ("-lm",)


def _user_cache_dir() -> Path:
    try:
        from platformdirs import user_cache_dir
    except ImportError:
        pass
    else:
        return Path(user_cache_dir(_APP_NAME, appauthor=False))
    # platformdirs is not installed: the same locations it would give.
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return Path(base) / _APP_NAME / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / _APP_NAME
    # Linux and other Unix: the XDG base directory spec, i.e. ~/.cache/slungload by default.
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / _APP_NAME


def cache_dir() -> Path:
    """The directory compiled libraries are cached in (not created here).

    ``$SLUNGLOAD_CACHE_DIR`` if set and not empty, else the platform's user cache
    directory for ``slungload`` (``platformdirs.user_cache_dir`` when platformdirs is
    installed; without it ``$XDG_CACHE_HOME/slungload``, by default ``~/.cache/slungload``,
    on Linux).
    """
    return _resolve_cache_dir()


def _resolve_cache_dir() -> Path:
    # Separate from cache_dir(), which compile_function's parameter of that name shadows.
    env = os.environ.get(_CACHE_ENV)
    if env:
        return Path(env).expanduser()
    return _user_cache_dir()


@dataclass(frozen=True, eq=False)
class CompiledFunction:
    """What :func:`compile_function` returns.

    Attributes
    ----------
    function
        The Function to evaluate: the compiled one (a CasADi ``External``) when
        ``compiled``, else the original Function.
    path
        The shared library loaded, or ``None`` when not compiled.
    compiled
        Whether ``function`` runs compiled C.
    from_cache
        Whether the library was found in the cache (no compiler run).
    compile_time_s
        Wall time of the compiler run, s; 0.0 when loaded from the cache or not compiled.
    codegen_time_s
        Wall time of CasADi's C code generation, s (it runs every time: it gives the hash).
    key
        The sha256 hex digest naming the library, or ``None`` when no compiler was found.
    """

    function: ca.Function
    path: Path | None
    compiled: bool
    from_cache: bool
    compile_time_s: float
    codegen_time_s: float
    key: str | None


def _compiler() -> list[str] | None:
    """The compiler command (``$CC`` split shell-like, default ``gcc``) if it is found."""
    command = shlex.split(os.environ.get("CC") or "gcc")
    if not command or shutil.which(command[0]) is None:
        return None
    return command


def _fallback(fn: ca.Function, reason: str, *, codegen_time_s: float = 0.0,
              key: str | None = None) -> CompiledFunction:
    warnings.warn(
        f"could not compile CasADi function {fn.name()!r} ({reason}); it runs uncompiled, "
        "several times slower. Install gcc or set $CC to a C compiler.",
        RuntimeWarning,
        stacklevel=3,
    )
    return CompiledFunction(fn, None, False, False, 0.0, codegen_time_s, key)


def _generate_c(fn: ca.Function, directory: str) -> Path:
    generator = ca.CodeGenerator(_SOURCE_NAME, {})
    generator.add(fn)
    return Path(generator.generate(directory + os.sep))


def _run_compiler(command: Sequence[str], source: Path, target: Path) -> str | None:
    """Compile ``source`` to ``target`` atomically; the error message, or None on success."""
    # A name unique to this call, in the target's directory so that os.replace is atomic.
    tmp = target.with_name(f".{target.stem}.{os.getpid()}.{uuid.uuid4().hex}.so.tmp")
    try:
        proc = subprocess.run([*command, "-o", str(tmp), str(source), *_LIBS],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            msg = (proc.stderr or proc.stdout).strip().splitlines()
            return f"{command[0]} exited with {proc.returncode}: " + " | ".join(msg[:5])
        os.replace(tmp, target)
        return None
    except OSError as exc:
        return f"{type(exc).__name__}: {exc}"
    finally:
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def _compile_lock(target: Path):
    """Hold an exclusive lock (POSIX ``flock``) on ``.<library>.lock`` beside ``target``
    while compiling it, so concurrent processes compile one library once: the others wait,
    then find it and load it. The lock file is removed before the lock is released (a
    process arriving later finds the library itself, so needs no lock). Where ``flock`` is
    not available, or the lock file cannot be made, there is no lock: each process compiles,
    and the atomic rename still keeps the library whole."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    path = target.with_name(f".{target.name}.lock")
    try:
        handle = open(path, "a")  # noqa: SIM115 - closed below
    except OSError:
        yield
        return
    with handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        except OSError:
            pass  # a file system without locks: compile anyway
        try:
            yield
        finally:
            path.unlink(missing_ok=True)


def compile_function(
    fn: ca.Function,
    *,
    cache_dir: Path | str | None = None,
    flags: Sequence[str] = DEFAULT_FLAGS,
    force: bool = False,
) -> CompiledFunction:
    """Compile a CasADi Function to C and load it, reusing a cached library when possible.

    Parameters
    ----------
    fn
        Any CasADi Function that supports code generation (SX or MX, calling others).
        Its name, which must be a valid C identifier, is the symbol loaded.
    cache_dir
        Where libraries are kept; default :func:`cache_dir` (created if missing).
    flags
        Compiler flags before ``-shared -fPIC``; part of the hash.
    force
        Compile even if the library for this hash exists (it is replaced atomically).

    Returns
    -------
    CompiledFunction
        ``.function`` is the Function to call. If no compiler is found (``$CC``, default
        ``gcc``, not on the PATH), or compiling or loading fails, a :class:`RuntimeWarning`
        is emitted and ``.function`` is ``fn`` itself, uncompiled (``compiled=False``).
    """
    command = _compiler()
    if command is None:
        return _fallback(fn, f"no C compiler: {os.environ.get('CC') or 'gcc'!r} not found")
    try:
        version = subprocess.run([*command, "--version"], capture_output=True, text=True,
                                 check=True, timeout=60).stdout.splitlines()
    except (OSError, subprocess.SubprocessError) as exc:
        return _fallback(fn, f"{shlex.join(command)} --version failed: {exc}")
    compiler_id = version[0].strip() if version else ""

    compile_command = [*command, *flags, *_LINK_FLAGS]
    with tempfile.TemporaryDirectory(prefix="slungload-codegen-") as work:
        t0 = time.perf_counter()
        source = _generate_c(fn, work)
        codegen_time_s = time.perf_counter() - t0
        digest = hashlib.sha256()
        for part in (
            source.read_bytes(),
            shlex.join([*compile_command, *_LIBS]).encode(),
            compiler_id.encode(),
            ca.__version__.encode(),
            f"{sys.platform} {platform.machine()}".encode(),
        ):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)
        key = digest.hexdigest()

        directory = Path(cache_dir) if cache_dir is not None else _resolve_cache_dir()
        target = directory / f"{fn.name()}-{key}.so"
        if target.is_file() and not force:
            try:
                return CompiledFunction(ca.external(fn.name(), str(target)), target, True, True,
                                        0.0, codegen_time_s, key)
            except RuntimeError:
                pass  # unloadable (e.g. damaged by hand): compile it again
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            return _fallback(fn, f"cannot create cache directory {directory}: {exc}",
                             codegen_time_s=codegen_time_s, key=key)
        with _compile_lock(target):
            # another process (a parallel test worker, a campaign worker) may have compiled
            # the same library while this one waited for the lock
            if target.is_file() and not force:
                try:
                    return CompiledFunction(ca.external(fn.name(), str(target)), target, True,
                                            True, 0.0, codegen_time_s, key)
                except RuntimeError:
                    pass
            t0 = time.perf_counter()
            error = _run_compiler(compile_command, source, target)
            compile_time_s = time.perf_counter() - t0
    if error is not None:
        return _fallback(fn, error, codegen_time_s=codegen_time_s, key=key)
    try:
        compiled = ca.external(fn.name(), str(target))
    except RuntimeError as exc:
        return _fallback(fn, f"cannot load {target}: {exc}", codegen_time_s=codegen_time_s,
                         key=key)
    return CompiledFunction(compiled, target, True, False, compile_time_s, codegen_time_s, key)


def _is_dense(fn: ca.Function) -> bool:
    return all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in())) and all(
        fn.sparsity_out(j).is_dense() for j in range(fn.n_out())
    )


def densify_function(fn: ca.Function) -> ca.Function:
    """``fn`` with dense inputs and outputs (``fn`` itself when they already are).

    An MX wrapper of the same name and input/output names: each input is projected onto
    ``fn``'s sparsity pattern (entries outside it are ignored) and each output densified
    (structural zeros become 0.0). Compile the wrapper, rather than wrapping a compiled
    function, to keep the densification in C.
    """
    if _is_dense(fn):
        return fn
    args = [ca.MX.sym(fn.name_in(i), *fn.size_in(i)) for i in range(fn.n_in())]
    projected = [
        a if fn.sparsity_in(i).is_dense() else ca.project(a, fn.sparsity_in(i))
        for i, a in enumerate(args)
    ]
    res = [ca.densify(r) for r in fn.call(projected)]
    return ca.Function(fn.name(), args, res, fn.name_in(), fn.name_out())


class BufferedCall:
    """Evaluate a CasADi Function from and into preallocated numpy arrays.

    ``inputs[i]`` and ``outputs[j]`` are 1-D, C-contiguous float64 arrays of
    ``fn.numel_in(i)`` and ``fn.numel_out(j)`` entries, holding each matrix in
    column-major order as CasADi stores dense matrices (a 3x2 matrix ``A`` is
    ``A.ravel(order="F")``; ``outputs[j].reshape(fn.size_out(j), order="F")`` is a view of
    it as a matrix). They are bound once, at construction, and reused by every call:
    write the inputs in place (``call.inputs[0][:] = x``, never rebind them) and read the
    outputs after the call; they are overwritten by the next one. Inputs start at zero.

    The arrays are bound with :meth:`casadi.Function.buffer`, so a call is one C
    evaluation with no numpy <-> DM conversion. Functions with sparse inputs or outputs
    are first wrapped by :func:`densify_function`. If ``buffer()`` is unavailable (older
    CasADi), a call falls back to an ordinary evaluation whose results are copied into
    the same arrays (``buffered`` is False).

    ``call()`` evaluates and raises :class:`RuntimeError` if CasADi reports a failure;
    ``call.evaluate()`` evaluates without that check, for the tightest loops (with a
    buffer it is CasADi's own evaluation callable).

    ``inputs``: optional arrays to bind as the inputs instead of new zero ones (one per
    input, 1-D, C-contiguous float64 of ``fn.numel_in(i)`` entries), e.g. another call's
    ``inputs`` when two functions take the same arguments: both then read the same memory
    with no copy between them.

    One instance holds one evaluation's memory: do not call it from several threads at
    once; make one instance per thread instead.
    """

    __slots__ = ("function", "inputs", "outputs", "buffered", "evaluate", "_buffer",
                 "_in_views", "_out_views")

    def __init__(self, fn: ca.Function, inputs=None) -> None:
        fn = densify_function(fn)
        self.function = fn
        if inputs is None:
            inputs = tuple(np.zeros(fn.numel_in(i)) for i in range(fn.n_in()))
        elif len(inputs) != fn.n_in() or any(
                not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.ndim != 1
                or not a.flags.c_contiguous or a.size != fn.numel_in(i)
                for i, a in enumerate(inputs)):  # fmt: skip
            raise ValueError(f"BufferedCall({fn.name()!r}) inputs: {fn.n_in()} 1-D "
                             "C-contiguous float64 arrays of "
                             f"{[fn.numel_in(i) for i in range(fn.n_in())]} entries")
        self.inputs: tuple[np.ndarray, ...] = tuple(inputs)
        self.outputs: tuple[np.ndarray, ...] = tuple(
            np.zeros(fn.numel_out(j)) for j in range(fn.n_out()))
        # Matrix-shaped views of the same memory, for the unbuffered fallback.
        self._in_views = [a.reshape(fn.size_in(i), order="F") for i, a in enumerate(self.inputs)]
        self._out_views = [a.reshape(fn.size_out(j), order="F")
                           for j, a in enumerate(self.outputs)]
        try:
            buffer, evaluate = fn.buffer()
            for i, a in enumerate(self.inputs):
                buffer.set_arg(i, memoryview(a))
            for j, a in enumerate(self.outputs):
                buffer.set_res(j, memoryview(a))
        except (AttributeError, NotImplementedError, RuntimeError, TypeError):
            self._buffer = None
            self.buffered = False
            self.evaluate = self._copying_call
        else:
            self._buffer = buffer  # holds raw pointers into the arrays above
            self.buffered = True
            self.evaluate = evaluate

    def __call__(self) -> None:
        """Evaluate: read ``inputs``, write ``outputs``; raise if the evaluation fails.

        ``evaluate()`` does the same without the check of the return code (about 0.5 us
        less per call).
        """
        self.evaluate()
        if self._buffer is not None and (code := self._buffer.ret()):
            raise RuntimeError(f"evaluation of {self.function.name()!r} failed (code {code})")

    def _copying_call(self) -> None:
        for out, value in zip(self._out_views, self.function.call(self._in_views), strict=True):
            out[...] = value.full()

    def input(self, name: str) -> np.ndarray:
        """The input array of the input called ``name``."""
        return self.inputs[self.function.index_in(name)]

    def output(self, name: str) -> np.ndarray:
        """The output array of the output called ``name``."""
        return self.outputs[self.function.index_out(name)]

    def __repr__(self) -> str:
        mode = "buffered" if self.buffered else "copying"
        return f"BufferedCall({self.function.name()!r}, {mode})"
