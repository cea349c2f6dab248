"""OSQP's embedded C for the payload MPC's QP: generated, compiled, loaded, solved.

The MPC's QP (:class:`~slungload.control.swing_mpc.SwingMPC`) has constant matrices for a
build and new vectors q, l, u every solve. OSQP's code generation writes a solver for
such a problem as plain C with every array static (no heap): the problem's scaled data,
the KKT matrix and its factorisation, the settings and the ADMM iterates, taken from a
set-up Python solver. :func:`write_sources` writes those sources (``float64`` or
``float32``) with a small wrapper, ``<prefix>wrapper.c``:

- ``int <prefix>solve(q, l, u, x_warm, x, y, iterations, status)``: update the vectors
  (l and u clipped to +-OSQP_INFTY as the Python interface does), warm-start the primal
  iterate from ``x_warm`` unless it is NULL (the duals stay from the last solve, as
  ``OSQP.warm_start(x=...)`` leaves them), solve, copy out the solution (``x`` of n,
  ``y`` of m), the iterations and OSQP's status value; returns OSQP's exit flag;
- ``void <prefix>reset(void)``: the workspace back to how it was generated (a fresh
  solver, as the Python MPC makes one per run); ``<prefix>dimensions(n, m)``;
  ``<prefix>status_text()``: the last solve's status as OSQP words it ("solved",
  "maximum iterations reached", ...).

Settings. The sources carry the Python solver's own settings (iteration budget, warm
starting, tolerances, rho, sigma, alpha, termination-check interval, scaling), so both
run the same ADMM. Two of OSQP's options have no embedded form: solution polishing and
the time limit (OSQP's embedded builds have neither a polisher nor timers);
:func:`embedded_settings_problem` names them when a spec asks for either (the MPC's
defaults ask for neither). Adaptive rho (every ``adaptive_rho_interval`` iterations, an
iteration count, not a time) needs the KKT refactorisation, so the sources are OSQP's
embedded mode 2 (matrices updatable; only vectors are updated here); mode 1 cannot
change rho and would run another iteration sequence.

:func:`compile_embedded` compiles the double-precision sources with ``gcc`` (``$CC``;
flags :data:`EMBEDDED_FLAGS`, with :data:`NATIVE_FLAGS` where the compiler takes them)
into the compile cache of :mod:`slungload.core.codegen` (a file named by a hash of the
sources, the command and, for a native build, the host's target; written atomically under
a per-library lock) and loads it with ctypes as an :class:`EmbeddedQP`. Each library holds
one solver state: the process keeps one :class:`EmbeddedQP` per library and callers
:meth:`EmbeddedQP.reset` it when a run starts.
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.resources
import os
import re
import shlex
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import osqp

from slungload.core.cache import BoundedCache
from slungload.core.codegen import _compile_lock, _compiler, _resolve_cache_dir

__all__ = ["EmbeddedQP", "EMBEDDED_FLAGS", "NATIVE_FLAGS", "compile_embedded",
           "default_flags", "embedded_settings_problem", "write_sources", "PREFIX"]

PREFIX = "slmpc_"
"""Prefix of the generated workspace's symbols and of the wrapper's functions."""


_UNSOLVED = 11  # OSQP's status value before any solve
_LOADED: BoundedCache = BoundedCache("embedded OSQP libraries", 16)
"""library path -> its EmbeddedQP (a library loaded twice would share its state anyway)."""

_WRAPPER = r"""/* The payload MPC's QP solve over OSQP's embedded workspace (generated). */
#include <string.h>
#include "osqp.h"
/* OSQP's generated workspace leaves trailing struct fields to their zero default */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#include "@P@workspace.c"
#pragma GCC diagnostic pop

#define @P@API __attribute__((visibility("default")))

@SNAP_DECL@

static int @P@snapped = 0;

static void @P@snapshot(void) {
@SNAP_SAVE@
  @P@snapped = 1;
}

@P@API void @P@reset(void) {
  if (!@P@snapped) { @P@snapshot(); return; }
@SNAP_LOAD@
}

@P@API const char *@P@status_text(void) { return @P@solver.info->status; }

@P@API void @P@dimensions(OSQPInt *n, OSQPInt *m) {
  *n = @P@data.n;
  *m = @P@data.m;
}

@P@API int @P@solve(const OSQPFloat *q, OSQPFloat *l, OSQPFloat *u, const OSQPFloat *x_warm,
                   OSQPFloat *x, OSQPFloat *y, OSQPInt *iterations, OSQPInt *status) {
  OSQPInt i, e;
  if (!@P@snapped) @P@snapshot();
  for (i = 0; i < @P@data.m; i++) { /* as the Python interface clips them */
    if (l[i] < -OSQP_INFTY) l[i] = -OSQP_INFTY;
    if (u[i] > OSQP_INFTY) u[i] = OSQP_INFTY;
  }
  e = osqp_update_data_vec(&@P@solver, q, l, u);
  if (e) return (int)e;
  if (x_warm) {
    e = osqp_warm_start(&@P@solver, x_warm, OSQP_NULL);
    if (e) return (int)e;
  }
  e = osqp_solve(&@P@solver);
  memcpy(x, @P@solver.solution->x, (size_t)@P@data.n * sizeof(OSQPFloat));
  memcpy(y, @P@solver.solution->y, (size_t)@P@data.m * sizeof(OSQPFloat));
  *iterations = @P@solver.info->iter;
  *status = @P@solver.info->status_val;
  return (int)e;
}
"""

_HEADER = r"""/* The payload MPC's QP solve over OSQP's embedded workspace (generated). */
#ifndef @UP@WRAPPER_H
#define @UP@WRAPPER_H
#include "osqp_api_types.h"
int @P@solve(const OSQPFloat *q, OSQPFloat *l, OSQPFloat *u, const OSQPFloat *x_warm,
             OSQPFloat *x, OSQPFloat *y, OSQPInt *iterations, OSQPInt *status);
void @P@reset(void);
void @P@dimensions(OSQPInt *n, OSQPInt *m);
const char *@P@status_text(void);
#endif
"""

# a top-level definition of the generated workspace: "<type> <name>[<size>] = ..." or ";"
_DEFINITION = re.compile(r"^(?:OSQP\w+|QDLDL_\w+|qdldl_solver)\s+(\w+)\s*(?:\[[^\]]*\])?\s*[=;]",
                         re.MULTILINE)  # fmt: skip
_DATE_LINE = re.compile(r"^ \* This file was autogenerated by OSQP on .*\n", re.MULTILINE)


def embedded_settings_problem(spec) -> str | None:
    """Why an MPC spec cannot run on the embedded solver (an option it has no form for),
    or None."""
    if spec.polishing:
        return ("mpc.polishing = true: OSQP's embedded code has no solution polishing "
                "(set it false to run the MPC compiled)")
    if spec.time_limit_s > 0:
        return (f"mpc.time_limit_s = {spec.time_limit_s!r}: OSQP's embedded code has no "
                "timer (set it 0 to run the MPC compiled)")
    return None


def write_sources(solver: osqp.OSQP, folder: Path | str, *, use_float: bool = False,
                  prefix: str = PREFIX, mpc=None) -> Path:  # fmt: skip
    """Write OSQP's embedded C for the set-up ``solver`` (its present state: settings,
    scaled data, factorisation, iterates) into ``folder``: OSQP's ``src/`` and ``inc/``,
    ``<prefix>workspace.c/.h``, ``osqp_configure.h`` and the wrapper
    ``<prefix>wrapper.c/.h`` (module docstring); ``float32`` arithmetic when
    ``use_float``. The generation date is left out, so equal problems give equal files.
    Compile ``src/*.c`` and ``<prefix>wrapper.c`` (which includes the workspace) with
    ``-Iinc/public -Iinc/private -I<folder>``. With ``mpc`` (the SwingMPC whose QP
    ``solver`` is) also ``<prefix>mpc.c/.h``: its whole solve tick in C
    (:mod:`slungload.control.mpc_solve_tick`), compiled beside the wrapper. Returns the
    folder."""
    if solver.settings.polishing:
        raise ValueError("write_sources: the solver polishes; OSQP's embedded code cannot")
    folder = Path(folder).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    src = importlib.resources.files("osqp.codegen").joinpath("codegen_src")
    with importlib.resources.as_file(src) as path:
        shutil.copytree(path, folder, dirs_exist_ok=True)
    solver.codegen(str(folder), parameters="matrices", extension_name=None,
                   force_rewrite=True, use_float=use_float, include_codegen_src=False,
                   prefix=prefix)  # fmt: skip
    for name in (f"{prefix}workspace.c", f"{prefix}workspace.h", "osqp_configure.h"):
        p = folder / name
        p.write_text(_DATE_LINE.sub("", p.read_text()))
    for name in ("Makefile", "emosqp.c"):  # OSQP's sample program: not part of the build
        (folder / name).unlink(missing_ok=True)
    workspace = (folder / f"{prefix}workspace.c").read_text()
    names = _DEFINITION.findall(workspace)
    sub = {"@P@": prefix, "@UP@": prefix.upper()}
    snap = {"@SNAP_DECL@": "\n".join(f"static unsigned char {prefix}snap_{i}[sizeof({n})];"
                                     for i, n in enumerate(names)),
            "@SNAP_SAVE@": "\n".join(f"  memcpy({prefix}snap_{i}, &{n}, sizeof({n}));"
                                     for i, n in enumerate(names)),
            "@SNAP_LOAD@": "\n".join(f"  memcpy(&{n}, {prefix}snap_{i}, sizeof({n}));"
                                     for i, n in enumerate(names))}  # fmt: skip
    text = _WRAPPER
    for key, value in (snap | sub).items():
        text = text.replace(key, value)
    (folder / f"{prefix}wrapper.c").write_text(text)
    header = _HEADER
    for key, value in sub.items():
        header = header.replace(key, value)
    (folder / f"{prefix}wrapper.h").write_text(header)
    if mpc is not None:
        from slungload.control.mpc_solve_tick import solve_tick_source

        guard = prefix.upper() + "MPC_H"
        (folder / f"{prefix}mpc.h").write_text(
            f"/* The payload MPC's solve tick (generated). */\n#ifndef {guard}\n#define {guard}\n"
            f'#include "osqp_api_types.h"\nint {prefix}mpc_tick(OSQPInt k, const OSQPFloat '
            "*pc_in, const OSQPFloat *state, const OSQPFloat *ref_r, const OSQPFloat *ref_v, "
            f"OSQPFloat *out);\nvoid {prefix}mpc_reset(void);\nvoid {prefix}mpc_last_qp("
            "OSQPFloat *q, OSQPFloat *l, OSQPFloat *u, OSQPFloat *warm, OSQPInt *warmed);\n"
            "#endif\n")  # fmt: skip
        (folder / f"{prefix}mpc.c").write_text(
            f'#include "osqp.h"\n#include "{prefix}wrapper.h"\n#include "{prefix}mpc.h"\n'
            f'#ifndef {prefix}API\n#define {prefix}API\n#endif\n'
            + solve_tick_source(mpc, prefix))  # fmt: skip
    return folder


def _unity_source(folder: Path, prefix: str) -> str:
    """One translation unit: OSQP's sources, then the wrapper (which includes the
    workspace), so the compiler sees one file."""
    files = sorted(p.name for p in (folder / "src").glob("*.c"))
    text = "".join(f'#include "src/{f}"\n' for f in files) + f'#include "{prefix}wrapper.c"\n'
    if (folder / f"{prefix}mpc.c").is_file():
        text += f'#include "{prefix}mpc.c"\n'
    return text


@dataclass(frozen=True, eq=False)
class _Library:
    path: Path
    from_cache: bool
    compile_time_s: float


_HOSTS: dict[tuple[str, ...], str | None] = {}
"""compiler command -> :func:`_host_target`'s answer (asked once per process)."""


def _host_target(command: tuple[str, ...]) -> str | None:
    """What ``-march=native`` means to the compiler ``command`` on this machine (its
    subcommands with the host's target and features, from ``-###``), or None if it does
    not take :data:`NATIVE_FLAGS`. Part of a native library's cache key, so a cache shared
    by machines of different processors never hands one another's code."""
    if command not in _HOSTS:
        try:
            proc = subprocess.run([*command, *NATIVE_FLAGS, "-###", "-E", "-x", "c",
                                   os.devnull], capture_output=True, text=True, check=False,
                                  timeout=60)  # fmt: skip
            _HOSTS[command] = proc.stderr if proc.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):  # no answer: the portable build
            _HOSTS[command] = None
    return _HOSTS[command]


def default_flags() -> tuple[str, ...]:
    """:func:`compile_embedded`'s default flags for the compiler found (``$CC``, default
    ``gcc``): :data:`EMBEDDED_FLAGS`, and :data:`NATIVE_FLAGS` if it takes them."""
    command = _compiler()
    native = command is not None and _host_target(tuple(command)) is not None
    return (*EMBEDDED_FLAGS, *(NATIVE_FLAGS if native else ()))


def _build(folder: Path, flags, cache_dir, prefix: str) -> _Library:
    command = _compiler()
    if command is None:
        raise RuntimeError(f"no C compiler: {os.environ.get('CC') or 'gcc'!r} not found (the "
                           "compiled MPC needs one; the stepped engine runs the Python MPC)")
    if flags is None:
        flags = default_flags()
    version = subprocess.run([*command, "--version"], capture_output=True, text=True,
                             check=True, timeout=60).stdout.splitlines()  # fmt: skip
    unity = folder / f"{prefix}unity.c"
    unity.write_text(_unity_source(folder, prefix))
    includes = [f"-I{folder / 'inc' / 'public'}", f"-I{folder / 'inc' / 'private'}",
                f"-I{folder}"]  # fmt: skip
    cmd = [*command, *flags, "-shared", "-fPIC", "-fvisibility=hidden", "-Wl,-Bsymbolic"]
    digest = hashlib.sha256()
    parts = [p for p in sorted(folder.rglob("*")) if p.is_file() and p.suffix in (".c", ".h")]
    host = (_host_target(tuple(command)) or "") if "-march=native" in flags else ""
    for part in [*(p.relative_to(folder).as_posix().encode() + p.read_bytes() for p in parts),
                 shlex.join(cmd).encode(), (version[0] if version else "").encode(),
                 osqp.__version__.encode(), host.encode()]:  # fmt: skip
        digest.update(len(part).to_bytes(8, "little"))
        digest.update(part)
    directory = Path(cache_dir) if cache_dir is not None else _resolve_cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    target = directory / f"osqp_mpc-{digest.hexdigest()}.so"
    if target.is_file():
        return _Library(target, True, 0.0)
    with _compile_lock(target):
        if target.is_file():
            return _Library(target, True, 0.0)
        tmp = target.with_name(f".{target.stem}.{os.getpid()}.so.tmp")
        t0 = time.perf_counter()
        proc = subprocess.run([*cmd, *includes, "-o", str(tmp), str(unity), "-lm"],
                              capture_output=True, text=True, check=False)  # fmt: skip
        if proc.returncode != 0:
            tmp.unlink(missing_ok=True)
            lines = (proc.stderr or proc.stdout).strip().splitlines()
            raise RuntimeError(f"compiling OSQP's embedded MPC solver failed: "
                               f"{' | '.join(lines[:5])}")  # fmt: skip
        os.replace(tmp, target)
        return _Library(target, False, time.perf_counter() - t0)


class EmbeddedQP:
    """The compiled embedded solver of one QP (double precision), called through ctypes.

    ``n``, ``m``: variables and constraint rows. :meth:`solve` takes q (n), l, u (m) and
    an optional primal warm start (n) and returns ``(x, iterations, status)`` (x a new
    array; status OSQP's string); the duals of the last solve are in :attr:`y`.
    ``path`` is the library, ``from_cache`` whether it was found compiled,
    ``compile_time_s`` the compiler's wall time (0 from the cache).
    """

    def __init__(self, library: _Library, prefix: str = PREFIX) -> None:
        self.path, self.from_cache = library.path, library.from_cache
        self.compile_time_s = library.compile_time_s
        lib = ctypes.CDLL(str(library.path))
        dims = (ctypes.c_int(), ctypes.c_int())
        getattr(lib, f"{prefix}dimensions")(ctypes.byref(dims[0]), ctypes.byref(dims[1]))
        self.n, self.m = dims[0].value, dims[1].value
        self._lib = lib
        self._solve = getattr(lib, f"{prefix}solve")
        self._solve.restype = ctypes.c_int
        self._reset = getattr(lib, f"{prefix}reset")
        self._text = getattr(lib, f"{prefix}status_text")
        self._text.restype = ctypes.c_char_p
        self._last = (-1, "")
        self._q, self._x_warm, self._x = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        self._l, self._u, self.y = np.zeros(self.m), np.zeros(self.m), np.zeros(self.m)
        self._iter, self._status = ctypes.c_int(), ctypes.c_int()
        self.owner = None  # who runs on this library's state now (its caller's business)
        ptr = ctypes.c_void_p
        self._args = [ptr(a.ctypes.data) for a in (self._q, self._l, self._u, self._x_warm,
                                                    self._x, self.y)]  # fmt: skip
        self._args += [ctypes.byref(self._iter), ctypes.byref(self._status)]
        self._cold = list(self._args)
        self._cold[3] = None
        self.has_mpc = hasattr(lib, f"{prefix}mpc_tick")
        if self.has_mpc:  # the MPC's whole solve tick (mpc_solve_tick)
            self._mpc_tick = getattr(lib, f"{prefix}mpc_tick")
            self._mpc_tick.restype = ctypes.c_int
            self._mpc_tick.argtypes = [ctypes.c_int] + [ctypes.c_void_p] * 5
            self._mpc_reset = getattr(lib, f"{prefix}mpc_reset")
            self._mpc_last_qp = getattr(lib, f"{prefix}mpc_last_qp")
            self.tick_out = np.zeros(11)
            self._ref = (None, None)
        self._reset()  # takes the snapshot of the generated state

    def reset(self) -> None:
        """The solver as generated (a fresh solver: its iterates, rho and factorisation);
        with the MPC's solve tick, that too back to the start of a run."""
        self._reset()
        if self.has_mpc:
            self._mpc_reset()

    def solve(self, q, l, u, x_warm=None) -> tuple[np.ndarray, int, str]:  # noqa: E741
        """One solve: update q, l, u, warm-start the primal iterate (if given), iterate."""
        self._q[:], self._l[:], self._u[:] = q, l, u
        if x_warm is not None:
            self._x_warm[:] = x_warm
        code = self._solve(*(self._args if x_warm is not None else self._cold))
        value = self._status.value
        if value != self._last[0]:  # the text changes only with the value
            self._last = (value, self._text().decode())
        if code and self._last[1] == "unsolved":
            raise RuntimeError(f"embedded OSQP failed with exit flag {code}")
        return self._x.copy(), int(self._iter.value), self._last[1]

    def bind_tick(self, pc_in: np.ndarray, state: np.ndarray, ref_r: np.ndarray,
                  ref_v: np.ndarray) -> None:
        """Bind the arrays :meth:`mpc_tick` reads (contiguous float64; keep them alive and
        write them in place): the inputs, the per-tick component's state, the reference
        path's rows."""
        for a in (pc_in, state, ref_r, ref_v):
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError("bind_tick: contiguous float64 arrays only")
        self._bound = (pc_in, state, ref_r, ref_v)  # the pointers below point into these
        self._tick_args = [ctypes.c_void_p(a.ctypes.data)
                           for a in (*self._bound, self.tick_out)]  # fmt: skip

    def mpc_tick(self, k: int) -> np.ndarray:
        """The MPC's solve tick k (:mod:`slungload.control.mpc_solve_tick`) on the arrays
        of :meth:`bind_tick`; returns :attr:`tick_out` (overwritten by the next call)."""
        code = self._mpc_tick(k, *self._tick_args)
        if code and int(self.tick_out[6]) == _UNSOLVED:
            raise RuntimeError(f"embedded OSQP failed with exit flag {code}")
        return self.tick_out

    def last_qp(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """The last solve tick's QP: (q, l, u, warm start or None), new arrays."""
        q, warm = np.zeros(self.n), np.zeros(self.n)
        lo, hi = np.zeros(self.m), np.zeros(self.m)
        warmed = ctypes.c_int()
        self._mpc_last_qp(*(ctypes.c_void_p(a.ctypes.data) for a in (q, lo, hi, warm)),
                          ctypes.byref(warmed))  # fmt: skip
        return q, lo, hi, (warm if warmed.value else None)

    def status_text(self, value: int) -> str:
        """OSQP's words for the last solve's status ``value``."""
        if value != self._last[0]:
            self._last = (value, self._text().decode())
        return self._last[1]


EMBEDDED_FLAGS = ("-O3", "-funroll-loops")
"""The optimisation flags of :func:`compile_embedded`. ``-funroll-loops`` takes about 8 %
off a Case 2 solve tick's C call (its median; 10 % off the 99th percentile): OSQP's
iterations are short loops of data-dependent lengths (the LDL factor's columns, the
sparse products' rows). Unrolling keeps every operation and its order, so the results
are the same bit for bit; the library's code grows from about 60 to 220 kB."""

NATIVE_FLAGS = ("-march=native", "-ffp-contract=off")
"""Added to :data:`EMBEDDED_FLAGS` by default where the compiler takes them: the host's
vector instructions take about 20 % off a Case 2 run's solve ticks (median 0.053 against
0.067 ms on an x86-64 with AVX-512). ``-ffp-contract=off``
keeps every multiplication and addition apart (no fused multiply-add, which gcc would
otherwise form wherever the host has one), so a native library computes the same bits as
the portable one and as on any other machine."""


def compile_embedded(solver: osqp.OSQP, *, mpc=None, flags=None,
                     cache_dir=None) -> EmbeddedQP:  # fmt: skip
    """The :class:`EmbeddedQP` of the set-up ``solver`` (double precision; with ``mpc``,
    the SwingMPC it belongs to, also its solve tick: :meth:`EmbeddedQP.mpc_solve`):
    sources written to a temporary folder, compiled into the cache once per problem and
    command, loaded once per process (reset to the generated state on every call).
    ``flags``: the compiler's optimisation flags (default :func:`default_flags`)."""
    with tempfile.TemporaryDirectory(prefix="slungload-osqp-") as work:
        folder = write_sources(solver, Path(work) / "osqp", mpc=mpc)
        library = _build(folder, None if flags is None else tuple(flags), cache_dir, PREFIX)
    key = str(library.path)  # one state per library: loaded once, reset by every caller
    hit = _LOADED.get(key)
    if hit is None:
        hit = _LOADED.put(key, EmbeddedQP(library))
    hit.reset()
    return hit
