"""The payload MPC's solve tick as C beside its embedded OSQP solver.

At a solve tick :class:`~slungload.control.swing_mpc.SwingMPC` updates its state
estimate, builds the target path, maps both to the QP's vectors, warm-starts the solver
from its last plan shifted by one solve period, solves and takes the plan's first blocks
(clipped to the box; on a failed solve the last plan's next block). The Python MPC does
it with numpy (:meth:`SwingMPC._solve_tick`); :func:`solve_tick_source` writes the same
arithmetic as C (matrices as ``static const`` arrays of their nonzero columns, the run's
state in one static struct; no heap; the observer only on the states that reach the QP,
:func:`needed_states`), compiled with the QP's solver
(:mod:`slungload.control.mpc_codegen`), so a solve tick is one C call::

    int <prefix>mpc_tick(OSQPInt k, const OSQPFloat *pc_in, const OSQPFloat *state,
                         const OSQPFloat *ref_r, const OSQPFloat *ref_v, OSQPFloat *out);
    void <prefix>mpc_reset(void);
    void <prefix>mpc_last_qp(OSQPFloat *q, OSQPFloat *l, OSQPFloat *u, OSQPFloat *warm,
                             OSQPInt *warmed);

``pc_in``: the payload controller's inputs of tick ``k``
(:data:`~slungload.control.interface.PAYLOAD_CONTROL_INPUTS`), ``state`` the per-tick
component's state (:data:`~slungload.control.mpc_component.MPC_STATE`: the set points
after the last tick), ``ref_r``, ``ref_v``: the reference path r_r, v_r per tick from
tick 0 (rows of 2, NED m and m/s; at least k + the horizon's last point; transport only,
else unused). ``out`` (:data:`OUT_FIELDS`): agent 1's block, agent 2's from this solve
and from the last one (m/s^2), OSQP's status value and iterations, the plan's largest
swing slack (deg; NaN after a failed solve), its box excess before the clip (m/s^2) and 1
when the solve was used (0: the last plan's next block). Returns OSQP's exit flag.
``<prefix>mpc_last_qp`` copies out the last solve's q (nz), l, u (m, after the clip to
+-OSQP_INFTY), warm start (nz) and whether it was warm-started.
``<prefix>mpc_reset`` starts a run: no estimate (the first solve takes the least-squares
state of its measurements), no plan, no warm start. The solver's own reset is
``<prefix>reset``.
"""

from __future__ import annotations

import numpy as np

from slungload.control.interface import PAYLOAD_CONTROL_INPUTS
from slungload.control.mpc_component import MPC_STATE

__all__ = ["OUT_FIELDS", "needed_states", "solve_tick_source", "OSQP_INFINITY"]

OSQP_INFINITY = 1e30
OUT_FIELDS = ("u_1", 2), ("u2_new", 2), ("u2_old", 2), ("status", 1), ("iterations", 1), \
    ("slack_deg", 1), ("bound_excess_m_s2", 1), ("used", 1)  # fmt: skip


def _array(name: str, values, kind: str = "OSQPFloat") -> str:
    """A static array; a matrix is stored column by column."""
    v = np.asarray(values).ravel(order="F")
    if kind == "OSQPFloat":
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name}: non-finite entries")
        body = ",".join(repr(float(x)) for x in v)
    else:
        body = ",".join(str(int(x)) for x in v)
    return f"static const {kind} {name}[{max(v.size, 1)}] = {{{body or '0'}}};\n"


def _matrix(name: str, a: np.ndarray) -> str:
    """A matrix as its nonzero columns, each from its first to its last nonzero row (the
    segments stored one after the other), with their column indices, first rows and
    lengths: a product skips the zero columns and the zero ends of the others exactly
    (many states do not reach over a period, and the per-tick data stay small)."""
    a = np.asarray(a, float)
    cols = np.flatnonzero(np.any(a != 0.0, axis=0))
    first, size, parts = [0], [0], [np.zeros(1)]  # placeholders of a zero matrix
    if cols.size:
        rows = [np.flatnonzero(a[:, c]) for c in cols]
        first = [r[0] for r in rows]
        size = [r[-1] + 1 - r[0] for r in rows]
        parts = [a[r[0] : r[-1] + 1, c] for r, c in zip(rows, cols, strict=True)]
    return (_array(f"{name}_x", np.concatenate(parts))
            + _array(f"{name}_j", cols if cols.size else [0], "OSQPInt")
            + _array(f"{name}_r", first, "OSQPInt") + _array(f"{name}_n", size, "OSQPInt")
            + f"#define {name}_NJ {cols.size}\n")


_CODE = r"""
/* y += a x over the nj nonzero columns j[] of a, column c its n[c] entries from row r[c]
   (one after the other: the inner loop runs down a column, contiguous, so the compiler
   vectorises it); x and y never overlap, nor y and a */
static void @P@mv_cols(const OSQPFloat *restrict a, const OSQPInt *j, const OSQPInt *r,
                       const OSQPInt *n, OSQPInt nj, const OSQPFloat *x,
                       OSQPFloat *restrict y) {
  OSQPInt i, c;
  for (c = 0; c < nj; c++) {
    const OSQPFloat xj = x[j[c]];
    OSQPFloat *restrict yc = y + r[c];
    for (i = 0; i < n[c]; i++) yc[i] += a[i] * xj;
    a += n[c];
  }
}
#define @P@MV(name, x, y) @P@mv_cols(name##_x, name##_j, name##_r, name##_n, name##_NJ, x, y)

#if @TRANSPORT@
/* the fastest closing of a gap d0 >= 0 at rate0 <= 0 (closing.fastest_closing) at the points */
static void @P@closing(OSQPFloat d0, OSQPFloat rate0, OSQPFloat acc, OSQPFloat v_max,
                       OSQPFloat *dist, OSQPFloat *speed) {
  OSQPInt p;
  OSQPFloat v0 = -rate0 < v_max ? -rate0 : v_max;
  OSQPFloat g = acc * d0 + 0.5 * v0 * v0;
  OSQPFloat vp = sqrt(g > 0 ? g : 0), t1, d1, t2, t3, d3, tb, tc;
  if (v_max < vp) vp = v_max;
  if (v0 * v0 / (2 * acc) >= d0) { vp = v0; t1 = 0; } else { t1 = (vp - v0) / acc; }
  d1 = (v0 + vp) / 2 * t1;
  t3 = vp / acc;
  d3 = vp * t3 / 2;
  t2 = 0;
  if (vp > 0) { t2 = d0 - d1 - d3; t2 = (t2 > 0 ? t2 : 0) / vp; }
  tb = t1 + t2;
  tc = t1 + t2 + t3;
  for (p = 0; p < @NPNT@; p++) {
    OSQPFloat t = @P@tau[p], s, dd;
    if (t < t1) { s = v0 + acc * t; dd = v0 * t + 0.5 * acc * t * t; }
    else if (t < tb) { s = vp; dd = d1 + vp * (t - t1); }
    else if (t < tc) { OSQPFloat c = t - tb; s = vp - acc * c;
                       dd = d1 + vp * t2 + vp * c - 0.5 * acc * c * c; }
    else { s = 0; dd = d0; }
    dist[p] = d0 - dd > 0 ? d0 - dd : 0;
    speed[p] = -s;
  }
}
#endif

static struct {
  OSQPFloat x[@N@], last[@NZ@], plan[@NU@], u1[2], u2_cur[2], u2_prev[2];
  OSQPInt has_x, has_last;
} @P@run;

@P@API void @P@mpc_reset(void) { memset(&@P@run, 0, sizeof @P@run); }

static OSQPFloat @P@clip(OSQPFloat v) {
  return v < -@AMAX@ ? -@AMAX@ : (v > @AMAX@ ? @AMAX@ : v);
}

/* the last solve's QP: its vectors and warm start (for a replay against another solver) */
static OSQPFloat @P@q[@NZ@], @P@l[@M@], @P@u[@M@], @P@warm[@NZ@];
static OSQPInt @P@warmed;

@P@API void @P@mpc_last_qp(OSQPFloat *q, OSQPFloat *l, OSQPFloat *u, OSQPFloat *warm,
                          OSQPInt *warmed) {
  memcpy(q, @P@q, sizeof @P@q);
  memcpy(l, @P@l, sizeof @P@l);
  memcpy(u, @P@u, sizeof @P@u);
  memcpy(warm, @P@warm, sizeof @P@warm);
  *warmed = @P@warmed;
}

@P@API int @P@mpc_tick(OSQPInt k, const OSQPFloat *pc_in, const OSQPFloat *state,
                      const OSQPFloat *ref_r, const OSQPFloat *ref_v, OSQPFloat *out) {
  static OSQPFloat z[@NZM@], xp[@N@], r[@NZM@], t[4 * @NPNT@], y[@NY@], x[@NZ@], dual[@M@];
  OSQPFloat *q = @P@q, *l = @P@l, *u = @P@u, *warm = @P@warm;
  OSQPInt i, p, e, iterations, status, used;
  OSQPFloat slack, excess;
  /* the measurements: own position, agent 2's as received, the swing estimate, both set
     points less their offsets and their velocities */
  for (i = 0; i < 3; i++) {
    z[i] = pc_in[@I_r1_1@ + i];
    z[3 + i] = pc_in[@I_r2_1@ + i];
    z[8 + i] = state[@S_sp_r_1@ + i] - @P@offset_1[i];
    z[11 + i] = state[@S_sp_v_1@ + i];
    z[14 + i] = state[@S_sp_r_2@ + i] - @P@offset_2[i];
    z[17 + i] = state[@S_sp_v_2@ + i];
  }
  z[6] = pc_in[@I_x_hat_1@];
  z[7] = pc_in[@I_x_hat_1@ + 1];
  for (i = 0; i < @NZM@; i++) z[i] -= @P@c_values[i];
  /* the observer: propagate over the last period, or the least-squares start; correct */
  for (i = 0; i < @N@; i++) xp[i] = 0;
  if (@P@run.has_x) {
    @P@MV(@P@a_n, @P@run.x, xp);
    @P@MV(@P@m1, @P@run.u1, xp);
    @P@MV(@P@m2a, @P@run.u2_prev, xp);
    @P@MV(@P@m2b, @P@run.u2_cur, xp);
  } else {
    @P@MV(@P@pinv_c, z, xp);
  }
  for (i = 0; i < @NZM@; i++) r[i] = 0;
  @P@MV(@P@obs_c, xp, r);
  for (i = 0; i < @NZM@; i++) r[i] = z[i] - r[i];
  for (i = 0; i < @N@; i++) @P@run.x[i] = xp[i];
  @P@MV(@P@obs_gain, r, @P@run.x);
  @P@run.has_x = 1;
  /* the target path, t = [r (n_points x 2), v (n_points x 2)] row-major */
#if @TRANSPORT@
  {
    static OSQPFloat dist[@NPNT@], speed[@NPNT@];
    OSQPFloat e0[2], ev[2], d0;
    for (p = 0; p < @NPNT@; p++)
      for (i = 0; i < 2; i++) {
        t[2 * p + i] = ref_r[2 * (k + @P@points[p]) + i];
        t[2 * @NPNT@ + 2 * p + i] = ref_v[2 * (k + @P@points[p]) + i];
      }
    for (i = 0; i < 2; i++) {
      e0[i] = state[@S_sp_r_1@ + i] - @P@offset_1[i] - ref_r[2 * k + i];
      ev[i] = state[@S_sp_v_1@ + i] - ref_v[2 * k + i];
    }
    d0 = hypot(e0[0], e0[1]);
    if (!(d0 < 1e-6)) {
      OSQPFloat n0 = e0[0] / d0, n1 = e0[1] / d0, v_ref = 0, rate = ev[0] * n0 + ev[1] * n1;
      OSQPFloat v_max;
      for (p = 0; p < @NPNT@; p++) {
        OSQPFloat s = hypot(t[2 * @NPNT@ + 2 * p], t[2 * @NPNT@ + 2 * p + 1]);
        if (s > v_ref || p == 0) v_ref = s;
      }
      v_max = @VCAP@ - v_ref;
      if (v_max < 0.5) v_max = 0.5;
      @P@closing(d0, rate < 0 ? rate : 0, @ACC@, v_max, dist, speed);
      for (p = 0; p < @NPNT@; p++) {
        t[2 * p] += dist[p] * n0;
        t[2 * p + 1] += dist[p] * n1;
        t[2 * @NPNT@ + 2 * p] += speed[p] * n0;
        t[2 * @NPNT@ + 2 * p + 1] += speed[p] * n1;
      }
    }
  }
#else
  (void)ref_r;
  (void)ref_v;
  (void)k;
  for (p = 0; p < @NPNT@; p++)
    for (i = 0; i < 2; i++) {
      OSQPFloat r0 = pc_in[@I_r_sp_1@ + i] - @P@offset_1[i], v0 = pc_in[@I_v_sp@ + i];
      t[2 * p + i] = r0 + @P@tau[p] * v0;
      t[2 * @NPNT@ + 2 * p + i] = v0;
    }
#endif
  /* the QP's vectors from their affine maps (agent 2's first d ticks: its block in force) */
  for (i = 0; i < @NU@; i++) q[i] = @P@q0[i];
  @P@MV(@P@qx, @P@run.x, q);
  @P@MV(@P@qu2, @P@run.u2_cur, q);
  @P@MV(@P@qt, t, q);
  for (i = @NU@; i < @NZ@; i++) q[i] = @SLACK_W@;
  for (i = 0; i < @NY@; i++) y[i] = @P@vb[i];
  @P@MV(@P@fb, @P@run.x, y);
  @P@MV(@P@fxb, @P@run.u2_cur, y);
  for (i = 0; i < @M@; i++) { l[i] = @P@lo_c[i]; u[i] = @P@hi_c[i]; }
  for (i = 0; i < @NDYN@; i++) {
    l[@P@rows_dyn[i]] -= y[@P@sel_dyn[i]];
    u[@P@rows_dyn[i]] -= y[@P@sel_dyn[i]];
  }
  /* the warm start: each block takes the old block covering its middle; slacks zero */
  for (i = 0; i < @NZ@; i++) warm[i] = 0;
  for (p = 0; p < @NB@; p++)
    for (i = 0; i < 4; i++) warm[4 * p + i] = @P@run.last[4 * @P@shift[p] + i];
  @P@warmed = @P@run.has_last;
  e = @P@solve(q, l, u, @P@run.has_last ? warm : OSQP_NULL, x, dual, &iterations, &status);
  /* the plan: a usable iterate (solved, inaccurate, out of iterations; finite) */
  used = status == OSQP_SOLVED || status == OSQP_SOLVED_INACCURATE ||
         status == OSQP_MAX_ITER_REACHED;
  for (i = 0; i < @NZ@ && used; i++) used = x[i] == x[i] && x[i] - x[i] == 0;
  slack = NAN;
  if (used) {
    for (i = 0; i < @NZ@; i++) @P@run.last[i] = x[i];
    for (i = 0; i < @NU@; i++) @P@run.plan[i] = x[i];
    slack = @NS@ ? x[@NU@] : 0;
    for (i = @NU@ + 1; i < @NZ@; i++) if (x[i] > slack) slack = x[i];
  } else { /* the last plan's next block */
    for (i = 0; i < @NU@ - 4; i++) @P@run.plan[i] = @P@run.plan[i + 4];
  }
  @P@run.has_last = used;
  excess = 0;
  for (i = 0; i < @NU@; i++) {
    OSQPFloat a = fabs(@P@run.plan[i]) - @AMAX@;
    if (a > excess) excess = a;
  }
  for (i = 0; i < 2; i++) {
    @P@run.u1[i] = @P@clip(@P@run.plan[i]);
    @P@run.u2_prev[i] = @P@run.u2_cur[i];
    @P@run.u2_cur[i] = @P@clip(@P@run.plan[2 + i]);
    out[i] = @P@run.u1[i];
    out[2 + i] = @P@run.u2_cur[i];
    out[4 + i] = @P@run.u2_prev[i];
  }
  out[6] = (OSQPFloat)status;
  out[7] = (OSQPFloat)iterations;
  out[8] = slack;
  out[9] = excess;
  out[10] = (OSQPFloat)used;
  return (int)e;
}
"""


def needed_states(mpc) -> np.ndarray:
    """The indices of the model states that a solve tick needs (ascending): those the
    QP vectors' maps and the measurements read, and those the observer's propagation
    carries into them. The other states (in the linearised Case 2 tick 123 of 229) never
    reach the QP, so the C leaves them out; it computes the needed ones with the same
    products in the same order (only terms that are exactly zero are dropped)."""
    need = np.zeros(mpc.model.n_states, bool)
    for reader in (mpc._qx, mpc._fb, mpc._obs_c):
        need |= np.any(reader != 0.0, axis=0)
    while True:
        more = need | np.any(mpc._a_n[need] != 0.0, axis=0)
        if np.array_equal(more, need):
            return np.flatnonzero(need)
        need = more


def solve_tick_source(mpc, prefix: str) -> str:
    """The C of the module docstring for ``mpc`` (a constructed SwingMPC), on the states
    of :func:`needed_states`; it calls ``<prefix>solve`` of the wrapper
    (:mod:`slungload.control.mpc_codegen`)."""
    npnt = len(mpc.points)
    p = prefix
    keep = needed_states(mpc)
    arrays = {"a_n": mpc._a_n[np.ix_(keep, keep)], "m1": mpc._m1[keep],
              "m2a": mpc._m2a[keep], "m2b": mpc._m2b[keep], "obs_c": mpc._obs_c[:, keep],
              "obs_gain": mpc._obs_gain[keep], "c_values": mpc._c_values,
              "pinv_c": np.linalg.pinv(mpc._obs_c)[keep], "qx": mpc._qx[:, keep],
              "qu2": mpc._qu2, "qt": mpc._qt, "q0": mpc._q0, "fb": mpc._fb[:, keep],
              "fxb": mpc._fxb, "vb": mpc._vb,
              "tau": np.asarray(mpc._tau_list), "offset_1": mpc._offsets[1],
              "offset_2": mpc._offsets[2],
              "lo_c": np.clip(mpc._lo_c, -OSQP_INFINITY, OSQP_INFINITY),
              "hi_c": np.clip(mpc._hi_c, -OSQP_INFINITY, OSQP_INFINITY)}  # fmt: skip
    text = "/* The payload MPC's solve tick (generated): observer, target, QP, plan. */\n"
    text += "#include <math.h>\n#include <string.h>\n"
    matrices = ("a_n", "m1", "m2a", "m2b", "obs_c", "obs_gain", "pinv_c", "qx", "qu2", "qt",
                "fb", "fxb")
    text += "".join(_matrix(f"{p}{k}", v) if k in matrices else _array(f"{p}{k}", v)
                    for k, v in arrays.items())
    ints = {"rows_dyn": mpc._rows_dyn, "sel_dyn": mpc._sel_dyn, "shift": mpc._shift_idx}
    if mpc.spec.mode == "transport":  # the reference path's rows at the points
        ints["points"] = mpc.points
    text += "".join(_array(f"{p}{k}", v, "OSQPInt") for k, v in ints.items())
    sub = {"@P@": p, "@N@": str(keep.size), "@NZM@": str(mpc._c_values.size),
           "@NPNT@": str(npnt), "@NU@": str(mpc._nu), "@NS@": str(mpc._ns),
           "@NZ@": str(mpc._nu + mpc._ns), "@M@": str(mpc._n_rows), "@NY@": str(mpc._vb.size),
           "@NDYN@": str(mpc._rows_dyn.size), "@NB@": str(len(mpc.blocks)),
           "@TRANSPORT@": str(int(mpc.spec.mode == "transport")),
           "@VCAP@": repr(float(min(mpc.speed_limit_m_s, 1e3))),
           "@ACC@": repr(float(mpc.spec.transport.closing_accel_m_s2)),
           "@AMAX@": repr(float(mpc.spec.a_max_m_s2)),
           "@SLACK_W@": repr(float(mpc.spec.zeta_slack_weight))}  # fmt: skip
    sub |= {f"@I_{k}@": str(v.start) for k, v in PAYLOAD_CONTROL_INPUTS.slices.items()}
    sub |= {f"@S_{k}@": str(v.start) for k, v in MPC_STATE.slices.items()}
    code = _CODE
    for key in sorted(sub, key=len, reverse=True):
        code = code.replace(key, sub[key])
    return text + code
