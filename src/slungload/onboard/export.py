"""``slungload export onboard``: agent 1's on-board chain as dependency-free C99, tested.

:func:`export_onboard` writes into a results directory (:mod:`slungload.output_dir`:
checked first, written atomically, marked):

- ``slungload_chain.c``, ``slungload_chain.h``: CasADi's C of
  :meth:`~slungload.onboard.chain.OnboardChain.step_function` and ``init_function`` (the
  simulation's components with the scenario's numbers as constants). CasADi's functions
  take work arrays and a memory index this chain does not use, so the file starts with
  ``#pragma GCC diagnostic ignored "-Wunused-parameter"`` (that file only) and with the
  ``SLUNGLOAD_FLOAT32`` switch of ``casadi_real``;
- ``slungload_onboard.h``, ``slungload_onboard.c``: the C API (``slungload_init``,
  ``slungload_step``; structs with named fields and units), from templates in
  ``onboard/templates`` with the layouts' fields filled in;
- ``slungload_replay.c``: the harness (replay a recorded run, two instances interleaved,
  or time the step: the mean, and with the MPC each step alone, solve ticks apart);
- with the transport MPC (:mod:`slungload.onboard.mpc`): ``slungload_mpc.[ch]`` (the MPC
  with its matrices as constant tables), ``slungload_qp.c`` (the solve, one unit over
  OSQP's generated embedded solver, whose own warnings are silenced there) and the
  solver's sources per precision, ``osqp64/`` and ``osqp32/``
  (:func:`slungload.control.mpc_codegen.write_sources`);
- ``README.md``: the interface, the build lines, the file format and the measured figures;
- where a C compiler is found (``$CC``, default ``gcc``): ``replay/inputs.bin`` and
  ``replay/expected.bin`` from a run of the scenario (with the MPC, the stepped engine's
  run with the Python MPC logged, :func:`slungload.onboard.mpc.record_run`), and
  ``figures.json``: both builds compiled with :data:`CFLAGS`, replayed and compared with
  the simulation, ``nm`` (no heap functions, no writable data outside the QP solver's
  workspace), ``-fstack-usage``, ``size`` and the time per step (and per solve). Without
  a compiler the C files and the README are written and a warning says they were not
  tested.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import tempfile
import warnings
from dataclasses import dataclass, field
from importlib import metadata, resources
from pathlib import Path

import casadi as ca
import numpy as np

from slungload.core.layout import Layout
from slungload.onboard import mpc as onboard_mpc
from slungload.onboard.chain import (
    ONBOARD_INPUTS,
    ONBOARD_OUTPUTS,
    OnboardChain,
    build_chain,
    expected_outputs,
    replay_inputs,
)
from slungload.output_dir import check_dir, results_dir
from slungload.sim.scenario import Scenario

__all__ = ["CFLAGS", "KIND", "ExportResult", "export_onboard", "generate_sources",
           "compile_builds", "measure", "compare_replay", "write_table", "read_table"]

CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")
"""The flags every build uses (the float32 build adds ``-DSLUNGLOAD_FLOAT32``)."""
KIND = "onboard"
CHAIN = "slungload_chain"
API = "slungload_onboard"
HARNESS = "slungload_replay"
MPC = "slungload_mpc"
QP = "slungload_qp"
QP_DIRS = {"float64": "osqp64", "float32": "osqp32"}
"""The generated solver's directory per precision (OSQP's sources, workspace, wrapper)."""
PRECISIONS = {"float64": (), "float32": ("-DSLUNGLOAD_FLOAT32",)}
HEAP_SYMBOLS = ("malloc", "calloc", "realloc", "free", "aligned_alloc", "posix_memalign")
_MAGIC = b"SLREPLAY"
_FLOAT_SWITCH = """\
/* slungload: -DSLUNGLOAD_FLOAT32 builds the chain in single precision. */
#ifdef SLUNGLOAD_FLOAT32
#define casadi_real float
#endif
"""
_GENERATED_PREAMBLE = {".h": _FLOAT_SWITCH, ".c": _FLOAT_SWITCH + """\
/* slungload: CasADi's generated functions take work arrays and a memory index that this
 * chain does not use: -Wunused-parameter is silenced for this generated file only (the
 * API and the harness build clean with -Wall -Wextra -Werror). */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
"""}


def _version() -> str:
    try:
        return metadata.version("slungload")
    except metadata.PackageNotFoundError:  # pragma: no cover
        return "unknown"


# --------------------------------------------------------------------------- replay files
def write_table(path: str | Path, rows: np.ndarray) -> Path:
    """Write (n, columns) float64 as a replay file (the harness's format)."""
    a = np.ascontiguousarray(rows, dtype="<f8")
    if a.ndim != 2:
        raise ValueError(f"rows: shape {a.shape}: must be (n, columns)")
    with open(path, "wb") as f:
        f.write(_MAGIC + np.array([a.shape[1], a.shape[0]], dtype="<u4").tobytes())
        f.write(a.tobytes())
    return Path(path)


def read_table(path: str | Path) -> np.ndarray:
    """Read a replay file: (rows, columns) float64."""
    data = Path(path).read_bytes()
    if data[:8] != _MAGIC or len(data) < 16:
        raise ValueError(f"{path}: not a replay file (no SLREPLAY header)")
    cols, rows = np.frombuffer(data[8:16], dtype="<u4")
    body = np.frombuffer(data[16:], dtype="<f8")
    if body.size != int(cols) * int(rows):
        raise ValueError(f"{path}: {body.size} values for {rows} x {cols}")
    return body.reshape(int(rows), int(cols)).copy()


# --------------------------------------------------------------------------- sources
def _c_number(x: float) -> str:
    return repr(float(x))


def _field_lines(layout: Layout, doc: dict[str, str]) -> str:
    lines = []
    for name, width in layout.fields:
        decl = f"slungload_real {name}" + (f"[{width}]" if width > 1 else "") + ";"
        lines.append(f"    {decl:<44}/* {doc[name]} */")
    return "\n".join(lines)


def _elements(layout: Layout, var: str) -> list[str]:
    return [f"{var}->{n}" + (f"[{k}]" if w > 1 else "")
            for n, w in layout.fields for k in range(w)]  # fmt: skip


def _state_lines(state: Layout) -> str:
    doc = {"started": "1 after the first call", "eta_prev_rad": "the previous call's "
           "attitude, rad", "u_hat_1": "u^_1 of the previous tick, NED N",
           "dl_own1.buffer": "t_d delay line: [a_1 (NED m/s^2), r_1 (NED m), u^_1 (NED N)] "
           "per tick, oldest first", "dl_own1.first": "1 until the first push",
           "mass.mass_lp_kg": "low-passed mass estimate, kg (NaN until a real root)"}
    lines = []
    for name, sl in state.slices.items():
        what = doc.get(name, "the estimator's state" if name.startswith("est.") else
                       "the payload controller's state")  # fmt: skip
        lines.append(f" *   x[{sl.start}, {sl.stop})  {name}: {what}")
    return "\n".join(lines)


def _template(name: str) -> str:
    return resources.files("slungload.onboard").joinpath("templates", name).read_text(
        encoding="utf-8")


def _fill(text: str, values: dict[str, str]) -> str:
    for key, value in values.items():
        text = text.replace(f"@{key}@", value)
    left = re.findall(r"@[A-Z_0-9]+@", text)
    if left:  # pragma: no cover - a template out of step with this module
        raise RuntimeError(f"unfilled template fields {sorted(set(left))}")
    return text


_MEMORY_PD = ("No heap, no global or static variables: all memory is the caller's (the\n"
              " * state, the inputs and outputs, and the call's stack), so instances are\n"
              " * independent and the functions re-entrant.")
_MEMORY_MPC = ("No heap. The chain's and the MPC's memory is the caller's (the state, the\n"
               " * inputs and outputs, the call's stack); the QP solver's workspace is\n"
               " * OSQP's generated static data (slungload_qp.c): one instance per program.")
_MPC_STEP = """    {
        slungload_real x_hat[2];
        x_hat[0] = out->zeta_hat_rad;
        x_hat[1] = out->zeta_dot_hat_rad_s;
        out->mpc_iterations = (slungload_real)slungload_mpc_step(
            &state->mpc, x_hat, in->r_ned_m, in->r2_rx_ned_m, in->r_sp_1_ned_m,
            in->r_sp_2_ned_m, out->a_pc_ned_m_s2, out->a_pc_2_ned_m_s2);
        out->mpc_block_1_m_s2[0] = state->mpc.u1[0];
        out->mpc_block_1_m_s2[1] = state->mpc.u1[1];
    }
"""


def _mpc_values(chain: OnboardChain) -> dict[str, str]:
    if chain.mpc is None:
        return {"MPC_INCLUDE": "", "MPC_INIT": "", "MPC_STEP": "", "MPC_MEMBER": "",
                "MPC_TYPES": "#define SLUNGLOAD_MPC_EVERY 0 /* no MPC: no solve ticks */\n",
                "MEMORY_NOTE": _MEMORY_PD}  # fmt: skip
    return {"MPC_INCLUDE": f'#include "{MPC}.h"\n',
            "MPC_INIT": "    slungload_mpc_init(&state->mpc);\n", "MPC_STEP": _MPC_STEP,
            "MPC_MEMBER": "    slungload_mpc_state mpc;                   /* the MPC's */\n",
            "MPC_TYPES": onboard_mpc.state_types(chain.mpc), "MEMORY_NOTE": _MEMORY_MPC}


def _qp_sources(chain: OnboardChain, d: Path) -> tuple[list[Path], dict[str, str]]:
    """OSQP's generated solver of the MPC's QP per precision, and the unit over it."""
    from slungload.control.mpc_codegen import PREFIX, write_sources

    for precision, sub in QP_DIRS.items():
        write_sources(chain.mpc.solver, d / sub, use_float=precision == "float32")
    units = sorted(p.name for p in (d / QP_DIRS["float64"] / "src").glob("*.c"))
    return [d / sub for sub in QP_DIRS.values()], {
        "QP_PREFIX": PREFIX,
        "OSQP_SOURCES": "\n".join(f'#include "src/{u}"' for u in units)}


def generate_sources(chain: OnboardChain, directory: str | Path) -> list[Path]:
    """Write the chain's C (generated and API), the harness; with the MPC also its C,
    the QP solver generated by OSQP (``osqp64/``, ``osqp32/``) and the unit over it;
    return the paths."""
    d = Path(directory)
    with tempfile.TemporaryDirectory(prefix="slungload-onboard-") as work:
        gen = ca.CodeGenerator(f"{CHAIN}.c", {"with_header": True, "main": False,
                                              "mex": False, "casadi_int": "int"})
        gen.add(chain.step_function(CHAIN))
        gen.add(chain.init_function(f"{CHAIN}_init"))
        gen.generate(work + os.sep)
        for suffix in (".c", ".h"):
            text = Path(work, CHAIN + suffix).read_text(encoding="utf-8")
            (d / f"{CHAIN}{suffix}").write_text(_GENERATED_PREAMBLE[suffix] + text,
                                                 encoding="utf-8")
    sc = chain.scenario
    values = {
        "SCENARIO": sc.name, "ESTIMATOR": chain.estimator, "CONTROLLER": chain.payload_controller,
        "VERSION": _version(), "DT_S": _c_number(chain.context.dt_s),
        "STATE_SIZE": str(chain.component.state.size), "N_INPUTS": str(chain.inputs.size),
        "N_OUTPUTS": str(chain.outputs.size), "N_CHAIN_INPUTS": str(ONBOARD_INPUTS.size),
        "N_CHAIN_OUTPUTS": str(ONBOARD_OUTPUTS.size),
        "INPUT_FIELDS": _field_lines(chain.inputs, chain.input_doc),
        "OUTPUT_FIELDS": _field_lines(chain.outputs, chain.output_doc),
        "STATE_FIELDS": _state_lines(chain.component.state),
        "PACK_INPUTS": "\n".join(f"    u[{k}] = {e};" for k, e in
                                 enumerate(_elements(ONBOARD_INPUTS, "in"))),
        "UNPACK_OUTPUTS": "\n".join(f"    {e} = y[{k}];" for k, e in
                                    enumerate(_elements(ONBOARD_OUTPUTS, "out"))),
        "FILL_INPUTS": "\n".join(f"    {e} = (slungload_real)row[{k}];" for k, e in
                                 enumerate(_elements(chain.inputs, "in"))),
        "READ_OUTPUTS": "\n".join(f"    row[{k}] = (double){e};" for k, e in
                                  enumerate(_elements(chain.outputs, "out"))),
        "OUTPUT_NAMES": ",\n".join(f'    "{n}"' for n in chain.outputs.element_names()),
    } | _mpc_values(chain)  # fmt: skip
    paths = [d / f"{CHAIN}.c", d / f"{CHAIN}.h"]
    names = [f"{API}.h", f"{API}.c", f"{HARNESS}.c"]
    if chain.mpc is not None:
        dirs, qp_values = _qp_sources(chain, d)
        values |= onboard_mpc.template_values(chain.mpc) | qp_values
        names += [f"{MPC}.h", f"{MPC}.c", f"{QP}.c"]
        paths += dirs
    for name in names:
        (d / name).write_text(_fill(_template(name + ".in"), values), encoding="utf-8")
        paths.append(d / name)
    return paths


def _units(mpc: bool) -> tuple[str, ...]:
    """The step's translation units (the harness not included)."""
    return (CHAIN, API, MPC, QP) if mpc else (CHAIN, API)


def _includes(mpc: bool, precision: str, root: str = ".") -> list[str]:
    if not mpc:
        return []
    q = f"{root}/{QP_DIRS[precision]}"
    return [f"-I{q}", f"-I{q}/inc/public", f"-I{q}/inc/private"]


# --------------------------------------------------------------------------- builds
def compiler() -> list[str] | None:
    """The C compiler command (``$CC`` split shell-like, default ``gcc``), if found."""
    command = shlex.split(os.environ.get("CC") or "gcc")
    if not command or shutil.which(command[0]) is None:
        return None
    return command


def _run(command: list[str], cwd: Path) -> str:
    proc = subprocess.run(command, cwd=cwd, capture_output=True, text=True, check=False,
                          timeout=300)  # fmt: skip
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        raise RuntimeError(f"{shlex.join(command)} exited with {proc.returncode}: "
                           + " | ".join(lines[:6]))  # fmt: skip
    return proc.stdout


def build_lines(cc: str = "gcc", *, mpc: bool = False) -> dict[str, str]:
    """The build command of each precision, run in the export directory."""
    out = {}
    for precision, extra in PRECISIONS.items():
        flags = " ".join([*CFLAGS, *extra, *_includes(mpc, precision)])
        exe = HARNESS if precision == "float64" else f"{HARNESS}_f32"
        units = " ".join(f"{u}.c" for u in (HARNESS, *reversed(_units(mpc))))
        out[precision] = f"{cc} {flags} -o {exe} {units} -lm"
    return out


def compile_builds(source_dir: Path, build_dir: Path, cc: list[str], *,
                   mpc: bool = False) -> dict[str, dict]:  # fmt: skip
    """Compile both precisions with :data:`CFLAGS` (objects with ``-fstack-usage``) and
    link the harness; {precision: {"harness", "objects", "stack_usage"}}."""
    builds = {}
    for precision, extra in PRECISIONS.items():
        out = build_dir / precision
        out.mkdir(parents=True, exist_ok=True)
        objects = {}
        for name in (*_units(mpc), HARNESS):
            obj = out / f"{name}.o"
            _run([*cc, *CFLAGS, *extra, *_includes(mpc, precision, str(source_dir)),
                  "-fstack-usage", f"-I{source_dir}", "-c", str(source_dir / f"{name}.c"),
                  "-o", str(obj)], out)  # fmt: skip
            objects[name] = obj
        harness = out / HARNESS
        _run([*cc, *CFLAGS, *extra, "-o", str(harness), *map(str, objects.values()), "-lm"],
             out)  # fmt: skip
        builds[precision] = {"harness": harness, "objects": objects,
                             "stack_usage": {n: o.with_suffix(".su") for n, o in objects.items()}}
    return builds


def _symbols(obj: Path) -> list[tuple[str, str]]:
    """(type, name) of every symbol of an object file (``nm``)."""
    out = []
    for line in _run(["nm", str(obj)], obj.parent).splitlines():
        parts = line.split()
        if len(parts) >= 2:
            out.append((parts[-2], parts[-1]))
    return out


def _stack(su: Path) -> dict[str, tuple[int, str]]:
    """{function: (bytes, qualifier)} from a ``-fstack-usage`` file."""
    out = {}
    for line in su.read_text().splitlines():
        where, size, qualifier = line.rsplit("\t", 2) if line.count("\t") >= 2 else (line, "0", "")
        out[where.rsplit(":", 1)[-1]] = (int(size), qualifier.strip())
    return out


def _snapshot_bytes(obj: Path) -> int:
    """Bytes of the generated wrapper's snapshot of the solver's initial state (the
    static ``*snap_*`` arrays its reset restores from), from ``nm -S``."""
    total = 0
    for line in _run(["nm", "-S", str(obj)], obj.parent).splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "bBdD" and "snap_" in parts[3]:
            total += int(parts[1], 16)
    return total


def _sizes(obj: Path) -> tuple[int, int]:
    """(text incl. read-only data, data + bss) bytes of an object (``size``)."""
    fields = _run(["size", str(obj)], obj.parent).splitlines()[1].split()
    return int(fields[0]), int(fields[1]) + int(fields[2])


def measure(build: dict, inputs_path: Path, *, seconds: float = 0.5) -> dict:
    """The step's figures for one build: heap and writable-data symbols (``nm``), stack
    bytes per call (``-fstack-usage``: slungload_step's frame plus the generated
    function's and the deepest of its helpers'; with the MPC plus every frame of the MPC's
    and the QP solver's objects, an upper bound; the libm calls are not counted), text
    bytes of the step's objects (``size``: code and read-only tables), the QP solver's
    static workspace bytes, state bytes and ns per step (the harness's ``--bench`` over
    the recorded inputs; with the MPC also per solve tick and between)."""
    objects = build["objects"]
    mpc = MPC in objects
    step_objects = [objects[u] for u in _units(mpc)]
    heap, writable, solver_writable = [], [], []
    for obj in step_objects:
        for kind, name in _symbols(obj):
            if name.lstrip("_") in HEAP_SYMBOLS:
                heap.append(name)
            if kind in "DdBbCGgSsVv" and len(kind) == 1:
                (solver_writable if obj == objects.get(QP) else writable).append(name)
    su_api = _stack(build["stack_usage"][API])
    su_chain = _stack(build["stack_usage"][CHAIN])
    # the generated entry point, its body (casadi_f0, when gcc did not inline it) and, as
    # an upper bound for the deepest helper it calls (casadi_fmin, ...), the largest frame
    # of any other function of the generated file
    others = [b for f, (b, _) in su_chain.items() if f not in (CHAIN, "casadi_f0")]
    stack = (su_api["slungload_step"][0] + su_chain[CHAIN][0]
             + su_chain.get("casadi_f0", (0, ""))[0] + max(others, default=0))
    su_all = [*su_api.values(), *su_chain.values()]
    for unit in (MPC, QP) if mpc else ():
        su = _stack(build["stack_usage"][unit])
        stack += sum(b for b, _ in su.values())
        su_all += su.values()
    qualifiers = sorted({q for _, q in su_all})
    text = qp_static = None
    if shutil.which("size"):
        text = sum(_sizes(obj)[0] for obj in step_objects)
        qp_static = _sizes(objects[QP])[1] if mpc else 0
    bench = json.loads(_run([str(build["harness"]), "--bench", str(inputs_path),
                             str(seconds)], build["harness"].parent).strip().splitlines()[-1])
    out = {"heap_symbols": sorted(set(heap)), "writable_data_symbols": sorted(set(writable)),
           "stack_bytes": int(stack), "stack_qualifiers": qualifiers, "text_bytes": text,
           "state_bytes": int(bench["state_bytes"]), "ns_per_step": float(bench["ns_per_step"]),
           "bench_steps": int(bench["steps"])}  # fmt: skip
    if mpc:
        out |= {"solver_static_bytes": qp_static,
                "solver_snapshot_bytes": _snapshot_bytes(objects[QP]),
                "solver_writable_symbols": len(set(solver_writable)),
                "ns_per_solve_step": float(bench["ns_per_solve_step"]),
                "ns_per_other_step": float(bench["ns_per_other_step"]),
                "max_ns_per_step": float(bench["max_ns_per_step"]),
                "timed_solve_steps": int(bench["solve_steps"])}  # fmt: skip
    return out


def compare_replay(outputs: np.ndarray, expected: np.ndarray,
                   layout: Layout = ONBOARD_OUTPUTS) -> dict:  # fmt: skip
    """{output field: {"max_abs_error", "nan_mismatches"}} of a replay against the log
    (NaN where both are NaN is agreement); ``layout``: the chain's outputs."""
    out = {}
    for name, sl in layout.slices.items():
        a, b = outputs[:, sl], expected[:, sl]
        both = np.isnan(a) & np.isnan(b)
        mismatch = int(np.count_nonzero(np.isnan(a) != np.isnan(b)))
        diff = np.abs(a - b)[~(np.isnan(a) | np.isnan(b))]
        out[name] = {"max_abs_error": float(diff.max()) if diff.size else 0.0,
                     "nan_mismatches": mismatch, "both_nan": int(np.count_nonzero(both))}
    return out


# --------------------------------------------------------------------------- the export
@dataclass
class ExportResult:
    """What :func:`export_onboard` did: ``tested`` is False without a C compiler (then
    ``reason`` says why); ``figures`` is figures.json's content."""

    directory: Path
    files: list[str]
    tested: bool
    reason: str = ""
    figures: dict = field(default_factory=dict)


def _recorded(chain: OnboardChain, duration_s: float | None):
    from slungload.sim.runner import run_scenario

    record = None
    if chain.mpc is not None:
        result, record = onboard_mpc.record_run(chain.scenario, duration_s=duration_s)
    else:
        result = run_scenario(chain.scenario, duration_s=duration_s)
    series = result.series
    expected = expected_outputs(series, record)
    expected[0, ONBOARD_OUTPUTS["u_hat_prev_ned_n"]] = chain.initial_state[
        chain.component.state["u_hat_1"]]
    return result, replay_inputs(series, record), expected


def _test(chain: OnboardChain, tmp: Path, cc: list[str], duration_s: float | None,
          bench_seconds: float) -> dict:  # fmt: skip
    result, inputs, expected = _recorded(chain, duration_s)
    replay = tmp / "replay"
    replay.mkdir()
    write_table(replay / "inputs.bin", inputs)
    write_table(replay / "expected.bin", expected)
    version = _run([*cc, "--version"], tmp).splitlines()
    figures = {"scenario": chain.scenario.name, "estimator": chain.estimator,
               "payload_controller": chain.payload_controller,
               "payload_control": result.payload_control, "ticks": int(inputs.shape[0]),
               "duration_s": float(inputs.shape[0] * chain.context.dt_s),
               "compiler": version[0].strip() if version else shlex.join(cc),
               "cflags": list(CFLAGS), "builds": {}}  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="slungload-onboard-build-") as work:
        builds = compile_builds(tmp, Path(work), cc, mpc=chain.mpc is not None)
        for precision, build in builds.items():
            out_path = Path(work) / f"outputs-{precision}.bin"
            _run([str(build["harness"]), str(replay / "inputs.bin"), str(out_path)], tmp)
            errors = compare_replay(read_table(out_path), expected, chain.outputs)
            figures["builds"][precision] = {"replay": errors,
                                            **measure(build, replay / "inputs.bin",
                                                      seconds=bench_seconds)}
    return figures


def export_onboard(scenario: Scenario, out: str | Path, *, overwrite: bool = False,
                   duration_s: float | None = None,
                   bench_seconds: float = 0.5) -> ExportResult:  # fmt: skip
    """Export agent 1's on-board chain of ``scenario`` to directory ``out`` (see the module
    docstring); ``duration_s``: the length of the recorded run it is tested on (default
    the scenario's); ``bench_seconds``: how long each build's step is timed."""
    check_dir(out, KIND, overwrite=overwrite)
    chain = build_chain(scenario, duration_s=duration_s)
    cc = compiler()
    with results_dir(out, KIND, overwrite=overwrite) as tmp:
        files = [p.name for p in generate_sources(chain, tmp)]
        figures, reason = {}, ""
        if cc is None:
            reason = (f"no C compiler ({os.environ.get('CC') or 'gcc'!r} not found): the C "
                      "files are written but were not compiled or tested")  # fmt: skip
        else:
            figures = _test(chain, tmp, cc, duration_s, bench_seconds)
            (tmp / "figures.json").write_text(json.dumps(figures, indent=2) + "\n")
            files += ["figures.json", "replay/inputs.bin", "replay/expected.bin"]
        (tmp / "README.md").write_text(readme(chain, figures, reason), encoding="utf-8")
        files.append("README.md")
    if reason:
        warnings.warn(reason, RuntimeWarning, stacklevel=2)
    return ExportResult(Path(out), files, cc is not None, reason, figures)


# --------------------------------------------------------------------------- README
def _table(layout: Layout, doc: dict[str, str]) -> str:
    rows = ["| field | size | meaning, unit |", "|---|---|---|"]
    rows += [f"| `{n}` | {w} | {doc[n]} |" for n, w in layout.fields]
    return "\n".join(rows)


_MPC_ROWS = (("ns_per_solve_step", "time per solve tick (every {every}th), ns"),
             ("ns_per_other_step", "time per tick between solves, ns"),
             ("max_ns_per_step", "largest time of one tick, ns"),
             ("solver_static_bytes", "QP solver's static data (data + bss), bytes"),
             ("solver_snapshot_bytes", "of which the snapshot for its reset, bytes"))


def _figures_md(figures: dict, reason: str, chain: OnboardChain) -> str:
    if not figures:
        return f"**Not tested**: {reason}. Build and replay with the lines above.\n"
    lines = [f"Measured by `slungload export onboard` with {figures['compiler']}, "
             f"`{' '.join(figures['cflags'])}`, on this scenario's run of "
             f"{figures['duration_s']:g} s ({figures['ticks']} ticks, payload control "
             f"{'on' if figures['payload_control'] else 'off'}), replayed through the step "
             "and compared with the simulation's log:", "",
             "| | float64 | float32 |", "|---|---|---|"]  # fmt: skip
    b64, b32 = figures["builds"]["float64"], figures["builds"]["float32"]
    for name in chain.outputs.names:
        e64, e32 = b64["replay"][name], b32["replay"][name]
        lines.append(f"| max abs error `{name}` | {e64['max_abs_error']:.3g} | "
                     f"{e32['max_abs_error']:.3g} |")
    for key, label in (("ns_per_step", "time per step, ns"),
                       ("stack_bytes", "stack per call, bytes (without libm)"),
                       ("text_bytes", "code (text) of the step's objects, bytes"),
                       ("state_bytes", "sizeof(slungload_state), bytes")):
        fmt = (lambda v: f"{v:.0f}") if key == "ns_per_step" else str
        lines.append(f"| {label} | {fmt(b64[key])} | {fmt(b32[key])} |")
    for key, label in _MPC_ROWS if chain.mpc is not None else ():
        label = label.format(every=chain.mpc.every)
        lines.append(f"| {label} | {b64[key]:.0f} | {b32[key]:.0f} |")
    heap = b64["heap_symbols"] + b32["heap_symbols"]
    data = b64["writable_data_symbols"] + b32["writable_data_symbols"]
    lines += ["", f"Heap functions referenced by the step's objects (`nm`): "
              f"{', '.join(heap) or 'none'}; writable data symbols: {', '.join(data) or 'none'}."
              " Mismatched NaNs (one side NaN, the other not): "
              f"{sum(e['nan_mismatches'] for e in b64['replay'].values())} (float64), "
              f"{sum(e['nan_mismatches'] for e in b32['replay'].values())} (float32)."]
    return "\n".join(lines) + "\n"


def _mpc_md(chain: OnboardChain) -> dict[str, str]:
    """The README's paragraphs that differ with the MPC."""
    if chain.mpc is None:
        return {"what": f"agent 1's share of the `{chain.payload_controller}` payload "
                        "controller", "files": "", "memory": "No heap, no global or static "
                "variables, re-entrant: instances are independent (the tests\nrun two "
                "interleaved).", "extra": "", "replay2": f"./{HARNESS} a.bin a-out.bin "
                "b.bin b-out.bin           # two instances, interleaved\n",
                "not": "Not exported: the `mpc` payload controller in a mode other than "
                       "`transport`, and plain-Python plug-ins (no C form to check against).",
                "option": "", "memory_size": f": {chain.component.state.size} reals",
                "send": "Send `zeta_hat_rad`, `zeta_dot_hat_rad_s` and your position to "
                        "agent 2 (its share of the\npayload controller); agent 2 sends its "
                        "position and u^_2."}
    m = chain.mpc
    s = onboard_mpc.scalars(m)
    return {
        "what": "the transport MPC (for both agents, as the simulation runs it)",
        "files": "`slungload_mpc.[ch]` is the MPC (its matrices as constant tables, "
                 "taken from the simulation's\nSwingMPC), `slungload_qp.c` its QP solve "
                 "over OSQP's embedded solver generated for this\nscenario's QP "
                 "(`osqp64/`, `osqp32/` for the float32 build: OSQP's sources, the "
                 "workspace\nand the wrapper, written by OSQP's code generation); ",
        "memory": "No heap. The chain's and the MPC's memory is the caller's (`slungload_state`"
                  "); the QP\nsolver's workspace is OSQP's generated static data: one "
                  "instance per program (the\nharness refuses two).",
        "extra": f"""
The MPC. Every {m.every}th call (the first included) is a solve tick: the observer (a
steady-state Kalman filter on the {s["n"]}-state prediction model's {m.every}-tick map,
least squares on the first), the transport target (the reference path plus the set
point's offset, closed at the fastest rate the limits allow), the QP's q, l, u from
their affine maps, and one solve ({s["nz"]} variables, {s["n_rows"]} rows, at most
{m.spec.swing_max_iter} ADMM iterations, warm-started from the last plan shifted by one
solve period). Every call applies the plan: agent 1's block to its set point and agent
2's block (the one sent t_d = {m.delay_ticks} ticks ago) to agent 2's, giving both a_PC.
Send agent 2 its block, or its a_PC, over the link.
""",
        "replay2": "", "not": "", "option": " --payload-controller mpc",
        "memory_size": f": {chain.component.state.size} reals and the MPC's",
        "send": "With the MPC's PC law (`feedforward`) a_PC goes through each agent's "
                "set-point generator\n(r_sp + a_PC dt^2), not into Eq. 43. Agent 2 sends "
                "its position and u^_2, and its\nset point without payload control; send "
                "agent 2 `a_pc_2_ned_m_s2`."}


def readme(chain: OnboardChain, figures: dict, reason: str) -> str:
    """The export directory's README.md."""
    sc = chain.scenario
    lines = build_lines(mpc=chain.mpc is not None)
    md = _mpc_md(chain)
    return f"""# Agent 1's on-board chain, scenario `{sc.name}`

Dependency-free C99 of agent 1's on-board estimation and payload-control chain, written
by slungload {_version()} (`slungload export onboard {sc.name}{md["option"]}`): Eq. 38's swing
measurement, the `{chain.estimator}` estimator, {md["what"]}, force reconstruction and
the Theorem 1 payload-mass estimate, with the scenario's numbers. `slungload_chain.c` is
generated by CasADi from the same component definitions the simulation runs;
{md["files"]}`slungload_onboard.[ch]` is the API; `slungload_replay.c` the test harness.

## Interface (`slungload_onboard.h`)

```c
slungload_state s;                 /* all the chain's memory{md["memory_size"]} */
slungload_init(&s);                /* once, at the start of the flight */
slungload_step(&s, &in, &out);     /* once per {chain.context.dt_s:g} s tick; 0 = ok */
```

{md["memory"]} Units SI; NED frame (z down); ZYX Euler angles.

Timing. Call k (tick k) takes this tick's measurements and agent 2's data as received,
and the cascade's thrust set point and velocity-integral acceleration of tick k-1 (computed
after call k-1's a_PC was applied). It finishes tick k-1 first (force reconstruction with
the attitude of call k-1, kept in the state, then Theorem 1), then runs tick k (Eq. 38 on
agent 1's own data delayed by t_d = {chain.context.delay_ticks} ticks, the estimator, the
payload controller). So `u_hat_prev_ned_n` and `mass_estimate_prev_kg` are tick k-1's; the
rest tick k's. This is the simulation's arithmetic and order.
{md["extra"]}
Inputs (`slungload_inputs`):

{_table(chain.inputs, chain.input_doc)}

Outputs (`slungload_outputs`):

{_table(chain.outputs, chain.output_doc)}

{md["send"]}

## Build

float64 (default) and float32:

```sh
{lines["float64"]}
{lines["float32"]}
```

The generated `slungload_chain.c` starts with `#pragma GCC diagnostic ignored
"-Wunused-parameter"`: CasADi's functions take work arrays and a memory index this chain
does not use. The API and the harness build clean. The float32 build stores and computes
in `float`; the math.h calls (sqrt, sin, cos, tan, acos, hypot) are the double ones,
rounded to float.

## Replay

```sh
./{HARNESS} replay/inputs.bin outputs.bin            # or outputs.csv (with a header)
{md["replay2"]}./{HARNESS} --bench replay/inputs.bin 0.5    # ns per step, state bytes (JSON)
```

A replay file is an 8-byte magic `SLREPLAY`, two little-endian uint32 (columns, rows), and
rows x columns little-endian float64, one row per tick in the fields' order above.
`replay/inputs.bin` and `replay/expected.bin` (the simulation's values of the outputs)
come from a run of this scenario. From any `slungload run --out DIR` (the
`series-pc-*.npz` log the `onboard_*` inputs and `a_pc_1_ned_m_s2`):

```python
import numpy as np
from slungload.onboard.chain import replay_inputs, expected_outputs
from slungload.onboard.export import write_table, read_table
series = dict(np.load("DIR/series-pc-on.npz"))
write_table("inputs.bin", replay_inputs(series))
# ./{HARNESS} inputs.bin outputs.bin, then compare read_table("outputs.bin") with
# expected_outputs(series) (row 0's u_hat_prev is u_bar_1, which the log does not hold)
```

## Measured

{_figures_md(figures, reason, chain)}
{md["not"]}
"""
