"""The transport MPC on board: its tables and C, and a recorded run to check them against.

The simulation's :class:`~slungload.control.swing_mpc.SwingMPC` runs on agent 1's side for
both agents (agent 2's block travels on the t_d link): every ``solve_every_ticks`` ticks
its observer, the transport target, the QP vectors' affine maps and one QP solve; every
tick the plan applied to the two set points. On board it is C with every matrix a
constant table written into the source (:func:`tables`, from the scenario's SwingMPC,
built as a run builds it: :func:`swing_mpc`) and the same steps in the same order
(template ``slungload_mpc.c.in``). The QP itself is solved by the function
``slungload_qp_solve`` (``slungload_qp.h``): OSQP's generated embedded solver for this
QP, or, in the tests, the Python solve's logged iterates.

:func:`record_run` runs a scenario in the stepped engine with the Python MPC and logs
what its C form needs to be replayed and checked: per tick the set points it was given
(``r_sp_1``, ``r_sp_2``) and both a_PC it returned; per solve the QP vectors, the warm
start, the iterate, whether it was usable and the iterations.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from slungload.control.cascade import CascadeGains
from slungload.control.swing_mpc import PYTHON_MPC_PLUGIN, SwingMPC
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.params import ParameterError
from slungload.sim.prepare import prepare_run
from slungload.sim.scenario import Scenario

__all__ = ["MPC_NAME", "MPC_EXTRA_INPUTS", "MPC_EXTRA_OUTPUTS", "MPC_INPUT_DOC",
           "MPC_OUTPUT_DOC", "is_mpc", "python_plugin", "swing_mpc", "swing_mpc_of", "tables",
           "scalars", "c_tables", "template_values", "state_types", "record_run",
           "MPCRecord"]

MPC_NAME = "mpc"
"""The registry's name of the transport MPC."""
MPC_EXTRA_INPUTS = Layout.of(("r_sp_1_ned_m", 3), ("r_sp_2_ned_m", 3))
MPC_INPUT_DOC = {
    "r_sp_1_ned_m": "agent 1's set point this tick without payload control (the set-point "
                    "generator's, plus the formation offset), NED, m",
    "r_sp_2_ned_m": "agent 2's set point this tick without payload control, NED, m (the "
                    "MPC applies agent 2's block to it, as the simulation does)",
}  # fmt: skip
MPC_EXTRA_OUTPUTS = Layout.of(("a_pc_2_ned_m_s2", 3), ("mpc_block_1_m_s2", 2),
                              ("mpc_iterations", 1))
MPC_OUTPUT_DOC = {
    "a_pc_2_ned_m_s2": "agent 2's payload-control acceleration this tick (the block sent "
                       "t_d ago applied to agent 2's set point), NED, m/s^2",
    "mpc_block_1_m_s2": "agent 1's block of the plan in use: its set point's planned "
                        "horizontal acceleration [north, east], NED, m/s^2",
    "mpc_iterations": "ADMM iterations of this tick's QP solve (0 between solves)",
}  # fmt: skip


def is_mpc(scenario: Scenario) -> bool:
    """Whether ``scenario`` flies the transport MPC with payload control on."""
    return (scenario.payload_control.enabled
            and scenario.payload_control.controller == MPC_NAME)  # fmt: skip


def python_plugin(scenario: Scenario) -> Plugin:
    """The whole MPC in plain Python on OSQP's Python interface
    (:data:`~slungload.control.swing_mpc.PYTHON_MPC_PLUGIN`, the reference the compiled
    MPC is checked against: the run builds no compiled MPC and hands the
    :class:`SwingMPC` object over); ParameterError for a mode other than ``transport``."""
    if scenario.mpc.mode != "transport":
        raise ParameterError(f"mpc.mode = {scenario.mpc.mode!r}: the on-board export has "
                             "the transport MPC only; use mpc.mode = 'transport'")
    return PYTHON_MPC_PLUGIN


def swing_mpc_of(run) -> SwingMPC:
    """The :class:`SwingMPC` of a prepared run (:func:`~slungload.sim.prepare.prepare_run`
    with :func:`python_plugin`), reset for tick 0 of that run."""
    mpc = run.payload_controller
    mpc.reset(run.context)
    return mpc


def swing_mpc(scenario: Scenario, gains: CascadeGains | None = None) -> SwingMPC:
    """The :class:`SwingMPC` a run of ``scenario`` builds, reset for tick 0."""
    run = prepare_run(scenario, gains=gains or CascadeGains(),
                      payload_controller=python_plugin(scenario))  # fmt: skip
    return swing_mpc_of(run)


def _segments(scenario: Scenario) -> np.ndarray:
    """(n, 5): t_start_s, r0 north, east (m), v north, east (m/s) of the reference."""
    return np.array([[s.t_start_s, s.r0_ned_m[0], s.r0_ned_m[1], s.v_ned_m_s[0],
                      s.v_ned_m_s[1]] for s in scenario.reference.segments], float)


def tables(mpc: SwingMPC) -> dict[str, np.ndarray]:
    """The constant tables of the on-board MPC (name -> array; integer arrays are
    indices), every one taken from ``mpc``'s own matrices."""
    sc = mpc.scenario
    ini = sc.initial
    r_mid0 = 0.5 * (np.asarray(ini.r1_ned_m, float) + np.asarray(ini.r2_ned_m, float))
    v_mid0 = 0.5 * (np.asarray(ini.v1_ned_m_s, float) + np.asarray(ini.v2_ned_m_s, float))
    c = mpc._obs_c
    first = np.linalg.lstsq(c, np.eye(c.shape[0]), rcond=None)[0]
    offsets = np.vstack([mpc._offsets[1], mpc._offsets[2]])
    return {
        "a_n": mpc._a_n, "m1": mpc._m1, "m2a": mpc._m2a, "m2b": mpc._m2b,
        "obs_gain": mpc._obs_gain, "obs_c": c, "c_values": mpc._c_values,
        "obs_first": first, "offsets": offsets, "r_mid0": r_mid0, "v_mid0": v_mid0,
        "segments": _segments(sc), "points": mpc.points.astype(np.int64),
        "tau": np.asarray(mpc._tau_list, float),
        "qx": mpc._qx, "qu2": mpc._qu2, "qt": mpc._qt, "q0": mpc._q0,
        "fb": mpc._fb, "fxb": mpc._fxb, "vb": mpc._vb, "lo_c": mpc._lo_c, "hi_c": mpc._hi_c,
        "rows_dyn": mpc._rows_dyn.astype(np.int64), "sel_dyn": mpc._sel_dyn.astype(np.int64),
        "shift_idx": mpc._shift_idx.astype(np.int64),
    }  # fmt: skip


def scalars(mpc: SwingMPC) -> dict[str, float | int]:
    """The on-board MPC's sizes and settings."""
    sp = mpc.spec
    return {"n": mpc.model.n_states, "n_meas": mpc._obs_c.shape[0], "nb": len(mpc.blocks),
            "nu": mpc._nu, "ns": mpc._ns, "nz": mpc._nu + mpc._ns, "n_rows": mpc._n_rows,
            "n_dyn": mpc._rows_dyn.size, "n_y": mpc._fb.shape[0],
            "n_points": len(mpc.points), "n_segments": len(mpc.scenario.reference.segments),
            "every": mpc.every, "delay": mpc.delay_ticks, "dt_s": mpc.dt_s,
            "a_max_m_s2": sp.a_max_m_s2, "speed_limit_m_s": mpc.speed_limit_m_s,
            "transport_accel_m_s2": sp.transport.closing_accel_m_s2,
            "slack_weight": sp.zeta_slack_weight}  # fmt: skip


@dataclasses.dataclass
class MPCRecord:
    """What :func:`record_run` logged (rows per tick ``ticks``; per solve ``solves``)."""

    r_sp_1: np.ndarray
    r_sp_2: np.ndarray
    a_pc_1: np.ndarray
    a_pc_2: np.ndarray
    block_1: np.ndarray
    solve_ticks: np.ndarray
    q: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    warm: np.ndarray  # NaN rows: no warm start
    x: np.ndarray  # NaN rows: no usable iterate
    usable: np.ndarray
    iterations: np.ndarray

    @property
    def ticks(self) -> int:
        return self.r_sp_1.shape[0]


class _Recorder:
    """A :class:`SwingMPC` stepped as usual, its inputs, outputs and solves logged."""

    def __init__(self, mpc: SwingMPC) -> None:
        self.mpc = mpc
        self.rows: list[tuple] = []
        self.solves: list[tuple] = []
        inner = mpc.solve

        def solve(x0, u2_fixed, target_r, target_v):
            q, lo, hi = mpc.qp_vectors(x0, u2_fixed, target_r, target_v)
            last = mpc.last_solution
            warm = mpc._shifted(last) if last is not None else np.full(q.size, np.nan)
            plan, status, res = inner(x0, u2_fixed, target_r, target_v)
            x = np.array(res.x, float) if plan is not None else np.full(q.size, np.nan)
            self.solves.append((mpc._k, q, lo, hi, warm, x, plan is not None,
                                int(res.iterations)))  # fmt: skip
            return plan, status, res

        mpc.solve = solve

    def reset(self, context=None) -> None:
        self.mpc.reset(context)
        self.rows.clear()
        self.solves.clear()

    def step(self, inputs):
        out = self.mpc.step(inputs)
        self.rows.append((np.asarray(inputs["r_sp_1"], float), np.asarray(inputs["r_sp_2"],
                          float), out["a_pc_1"], out["a_pc_2"],
                          np.array(self.mpc._u1, float)))  # fmt: skip
        return out

    def record(self) -> MPCRecord:
        cols = [np.array(c, float) for c in zip(*self.rows, strict=True)]
        s = list(zip(*self.solves, strict=True))
        return MPCRecord(*cols, solve_ticks=np.array(s[0], int),
                         q=np.array(s[1]), lo=np.array(s[2]), hi=np.array(s[3]),
                         warm=np.array(s[4]), x=np.array(s[5]), usable=np.array(s[6], bool),
                         iterations=np.array(s[7], int))  # fmt: skip


def record_run(scenario: Scenario, *, duration_s: float | None = None, seed=None):
    """Run ``scenario`` (the transport MPC) in the stepped engine with the Python MPC
    logged; returns (RunResult, :class:`MPCRecord`)."""
    from slungload.sim.runner import run_scenario

    plugin = python_plugin(scenario)
    box: list[_Recorder] = []

    def python(ctx):
        box.append(_Recorder(plugin.python(ctx)))
        return box[-1]

    logged = dataclasses.replace(plugin, python=python)
    result = run_scenario(scenario, duration_s=duration_s, seed=seed,
                          payload_controller=logged, engine="stepped")  # fmt: skip
    return result, box[-1].record()



# --------------------------------------------------------------------------- C sources
_FLOAT_TABLES = {
    "a_n": ("A_N", "N_X", "N_X"), "m1": ("M1", "N_X", "2"), "m2a": ("M2A", "N_X", "2"),
    "m2b": ("M2B", "N_X", "2"), "obs_gain": ("OBS_GAIN", "N_X", "N_MEAS"),
    "obs_c": ("OBS_C", "N_MEAS", "N_X"), "c_values": ("C_VALUES", "N_MEAS"),
    "obs_first": ("OBS_FIRST", "N_X", "N_MEAS"), "offsets": ("OFFSETS", "2", "3"),
    "r_mid0": ("R_MID0", "3"), "v_mid0": ("V_MID0", "3"),
    "segments": ("SEGMENTS", "N_SEGMENTS", "5"), "tau": ("TAU", "N_POINTS"),
    "qx": ("QX", "N_U", "N_X"), "qu2": ("QU2", "N_U", "2"),
    "qt": ("QT", "N_U", "4 * N_POINTS"), "q0": ("Q0", "N_U"), "fb": ("FB", "N_Y", "N_X"),
    "fxb": ("FXB", "N_Y", "2"), "vb": ("VB", "N_Y"), "lo_c": ("LO_C", "N_ROWS"),
    "hi_c": ("HI_C", "N_ROWS"),
}  # fmt: skip
"""Table name -> (C name, dimensions)."""
_INT_TABLES = {"points": ("POINTS", "N_POINTS"), "rows_dyn": ("ROWS_DYN", "N_DYN"),
               "sel_dyn": ("SEL_DYN", "N_DYN"), "shift_idx": ("SHIFT_IDX", "N_BLOCKS")}
_TABLE_DOC = {
    "A_N": "the prediction model's N-tick map A^N (N = the solve period)",
    "M1": "agent 1's block over one period", "M2A": "agent 2's input over ticks [0, d)",
    "M2B": "agent 2's input over ticks [d, N)", "OBS_GAIN": "steady-state Kalman gain",
    "OBS_C": "the observer's measurement rows", "C_VALUES": "the measurements at the fixed "
    "point", "OBS_FIRST": "least squares of the first solve (C's pseudo-inverse)",
    "OFFSETS": "the formation offsets d_bar_1, d_bar_2, NED m",
    "R_MID0": "the set points' mid point at the start, NED m",
    "V_MID0": "its velocity at the start, NED m/s",
    "SEGMENTS": "the reference: t_start s, r0 north east m, v north east m/s",
    "TAU": "the cost points' times, s", "POINTS": "the cost points, ticks ahead",
    "QX": "q's map of the state", "QU2": "q's map of agent 2's fixed input",
    "QT": "q's map of the target path", "Q0": "q's constant", "FB": "the bounded outputs' "
    "free response to the state", "FXB": "... to agent 2's fixed input", "VB": "... constant",
    "LO_C": "l at a zero free response", "HI_C": "u at a zero free response",
    "ROWS_DYN": "the constraint rows that move with the free response",
    "SEL_DYN": "which bounded output each of them takes", "SHIFT_IDX": "the warm start: "
    "the old block each new block takes",
}  # fmt: skip


def _c_real(x: float) -> str:
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(float(x))


def _c_array(values: np.ndarray, fmt) -> str:
    if values.ndim == 1:
        return "{" + ", ".join(fmt(v) for v in values) + "}"
    rows = ",\n    ".join(_c_array(r, fmt) for r in values)
    return "{\n    " + rows + "}"


def c_tables(mpc: SwingMPC) -> str:
    """The tables as C definitions (``static const``, read-only)."""
    t = tables(mpc)
    out = []
    for key, (name, *dims) in _FLOAT_TABLES.items():
        a = np.asarray(t[key], float)
        if not np.all(np.isfinite(a) | np.isinf(a)):
            raise ValueError(f"table {key} holds NaN")
        shape = "".join(f"[{d}]" for d in dims)
        out.append(f"/* {_TABLE_DOC[name]} */\nstatic const slungload_real {name}{shape} = "
                   f"{_c_array(a, _c_real)};")
    for key, (name, dim) in _INT_TABLES.items():
        out.append(f"/* {_TABLE_DOC[name]} */\nstatic const int {name}[{dim}] = "
                   f"{_c_array(np.asarray(t[key], int), str)};")
    return "\n".join(out)


def template_values(mpc: SwingMPC) -> dict[str, str]:
    """The fields of ``slungload_mpc.c.in`` apart from the scenario and version."""
    s = scalars(mpc)
    ints = ("n", "n_meas", "nb", "nu", "nz", "n_rows", "n_dyn", "n_y", "n_points",
            "n_segments", "every", "delay")  # fmt: skip
    values = {k.upper(): str(int(s[k])) for k in ints}
    values |= {"DT_S": repr(float(s["dt_s"])), "A_MAX": repr(float(s["a_max_m_s2"])),
               "SPEED_LIMIT": _c_real(min(float(s["speed_limit_m_s"]), 1e300)),
               "TRANSPORT_ACCEL": repr(float(s["transport_accel_m_s2"])),
               "SLACK_WEIGHT": repr(float(s["slack_weight"])), "TABLES": c_tables(mpc)}
    return values


def state_types(mpc: SwingMPC) -> str:
    """The C declaration of ``slungload_mpc_state`` (for ``slungload_onboard.h``)."""
    s = scalars(mpc)
    return f"""
/* The MPC (solved every SLUNGLOAD_MPC_EVERY ticks) and its scratch. */
#define SLUNGLOAD_MPC_EVERY {s["every"]}
#define SLUNGLOAD_MPC_N_STATES {s["n"]}
#define SLUNGLOAD_MPC_N_QP_VARIABLES {s["nz"]}
#define SLUNGLOAD_MPC_N_QP_ROWS {s["n_rows"]}
typedef struct {{
    long tick;                                  /* calls since slungload_init */
    int has_x;                                  /* 1 once the observer has started */
    int has_last;                               /* 1: last_x is usable (warm start) */
    slungload_real x[{s["n"]}];{" " * 26}/* observer: the loop state's deviation */
    double sp_r[2][3];                          /* set points after the last tick, NED m */
    double sp_v[2][3];                          /* their velocities, NED m/s (double in
                                                   both builds: see apply) */
    slungload_real u1[2];                       /* agent 1's block, NED m/s^2 */
    long u2_tick[3];                            /* the last three solves' ticks */
    slungload_real u2[3][2];                    /* agent 2's blocks sent then, NED m/s^2 */
    slungload_real plan[{s["nu"]}];{" " * 25}/* the plan: blocks x [a1x a1y a2x a2y] */
    slungload_real last_x[{s["nz"]}];{" " * 23}/* the last usable QP solution */
    /* scratch of a solve tick */
    slungload_real z[{s["n_meas"]}], x_pred[{s["n"]}], target[{4 * s["n_points"]}];
    slungload_real y[{s["n_y"]}], q[{s["nz"]}], l[{s["n_rows"]}], u[{s["n_rows"]}];
    slungload_real warm[{s["nz"]}], sol[{s["nz"]}], dual[{s["n_rows"]}];
}} slungload_mpc_state;
"""
