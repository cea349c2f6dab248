"""Real-time iteration on the point-mass model: one SQP step per solve, on OSQP.

The formation flies rigid and level (as in the transfer problem,
:func:`~slungload.optimal.shooting.formation_jerk`): both vehicles fly the same horizontal
jerk, so the acceleration-driven model (:mod:`slungload.optimal.model`) reduces exactly
to 8 states, x = [p_x, p_y, v_x, v_y, a_x, a_y, zeta, zeta_dot] (the midpoint's horizontal
position, velocity and acceleration, NED m, m/s, m/s^2; the swing, rad, rad/s), driven by
the horizontal jerk u = [j_x, j_y] (NED m/s^3). The vehicles' full states are the start's
with the midpoint moved (:meth:`RtiProblem.full_state`); the swing's acceleration is the
model's. A steady horizontal push w on the payload (NED m/s^2, wind drag) enters as the
vehicles' accelerations less w (what the pendulum feels is the suspension's acceleration
relative to the push).

With ``spec.along_swing`` two states follow: the payload's swing along the formation's
axis theta (rad, positive towards agent 1) and its rate. The rigid, level formation has no
such swing, but in the closed loop the vehicles' heights give under the cables' changing
tensions, and the payload swings along the axis as a pendulum of its depth below the
vehicles, D: theta_ddot = -(g theta + a . e) / D, a being the formation's horizontal
acceleration, e the axis. Its cost is on the swing about the quasi-static angle -(a . e) / g
(the target :class:`~slungload.optimal.nmpc.NmpcController` gives it), so a steady
acceleration costs nothing and what rings after it does.

The NLP over N intervals of h (multiple shooting, ``substeps`` RK4 steps per interval):
variables w = [X (8, N+1), U (2, N), S (N)]; X_0 is the estimate, continuity joins the
intervals; at the nodes 1..N the problem's path constraints on the state (the vehicles'
horizontal acceleration and speed, tilt, thrust: :func:`path_constraints`, each divided by
its limit), on U the jerk's norm and a box; the swing limit |zeta| <= zeta_max is soft,
with slacks S (deg, >= 0) under an exact L1 penalty. The cost is least squares in w, each
residual one variable over its Bryson scale: the midpoint's position and velocity against a
target path, the acceleration, the swing and its rate, the jerk; the last node's weights
``terminal_factor`` times a node's. Its Hessian is therefore constant and exact.

One solve (:meth:`RtiSolver.solve`) linearises the constraints at the current iterate and
solves the QP in w itself on OSQP (set up once, its A's values, q, l and u updated, warm
started from the iterate): a full SQP step with a Gauss-Newton Hessian. The linearisation
is per interval: one small function (:attr:`RtiProblem.interval`: the step's Jacobians in
x and u, the state rows' in x, the jerk row's in u, and each block's J z - value) mapped
over the horizon in one call (:attr:`RtiProblem.linearise`, compiled to C by default),
its values written into the Jacobian's fixed CSC pattern, and the bounds' shifts into
their rows, by index arrays built once; the linear rows (initial state, the continuity's
-x_k+1, the jerk box, the soft swing limit) are constant. Between solves
:meth:`RtiSolver.shift` moves the iterate on by one interval (the last interval's jerk
held and integrated once more), so the next linearisation point is the last plan.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp

from slungload.core.codegen import BufferedCall, compile_function
from slungload.optimal.model import acceleration_model
from slungload.optimal.nmpc_spec import NMPCSpec
from slungload.optimal.problem import TransferProblem, path_constraints

__all__ = ["RtiProblem", "RtiSolver", "RtiStep", "NX", "NU", "STATE_ROWS", "INPUT_ROW"]

NX, NU = 8, 2
STATE_ROWS = ("acc_xy_1", "speed_xy_1", "tilt_1", "tilt_2", "thrust_max_1", "thrust_max_2",
              "thrust_min_1", "thrust_min_2")
"""The transfer's path constraints the plan keeps at every node (the formation moves
rigidly and level, so one vehicle's acceleration and speed stand for both; the others
hold trivially)."""
INPUT_ROW = "jerk_xy_1"
_DEG = 180.0 / math.pi
_USABLE = ("solved", "solved inaccurate", "maximum iterations reached")


class RtiProblem:
    """The receding-horizon NLP of ``problem``'s formation under ``spec`` (module
    docstring): its CasADi functions, bounds and cost weights; plain data once built."""

    def __init__(self, problem: TransferProblem, spec: NMPCSpec) -> None:
        self.problem, self.spec = problem, spec
        self.n = n = spec.n_intervals
        self.h_s = spec.interval_s
        x0 = problem.x0
        self.mid0_ned_m = 0.5 * (x0[0:3] + x0[3:6])
        self.nx = NX + 2 if spec.along_swing else NX
        """States: :data:`NX`, and with ``spec.along_swing`` the along-track swing and
        its rate (rad, rad/s)."""
        self._build_dynamics()
        self._build_nlp(n)
        self._build_cost(n)
        self._compiled: dict[str, ca.Function] = {}

    # ---- the reduced model
    def full_state(self, x, push=None):
        """The acceleration model's 20 states for reduced state x (8) and push w (2, NED
        m/s^2, default none): the vehicles at the start's positions moved with the
        midpoint, both at the midpoint's velocity and acceleration less w, level."""
        x0 = self.problem.x0
        dp = ca.vertcat(x[0] - self.mid0_ned_m[0], x[1] - self.mid0_ned_m[1], 0)
        acc = ca.vertcat(x[4:6], 0) if push is None else ca.vertcat(x[4:6] - push, 0)
        vel = ca.vertcat(x[2], x[3], 0)
        return ca.vertcat(ca.DM(x0[0:3]) + dp, ca.DM(x0[3:6]) + dp, x[6], vel, vel, x[7],
                          acc, acc)  # fmt: skip

    def _build_dynamics(self) -> None:
        mdl = acceleration_model()
        p = ca.DM(self.problem.params)
        x, u, w = ca.SX.sym("x", self.nx), ca.SX.sym("u", NU), ca.SX.sym("w", 2)
        h = ca.SX.sym("h")
        zdd = mdl.swing_acceleration(self.full_state(x, w), p)
        # the along-track swing: a pendulum of the payload's depth below the vehicles,
        # driven by the formation's acceleration along its axis
        x0 = self.problem.x0
        axis = x0[0:2] - x0[3:5]
        self.axis_ned = axis / np.hypot(*axis)
        """The formation's horizontal axis (agent 2 to agent 1), a unit NED vector."""
        rest = np.zeros(self.nx)
        rest[0:2] = self.mid0_ned_m[0:2]
        r_l = np.asarray(mdl.payload_position(self.full_state(rest), p)).ravel()
        self.depth_m = float(r_l[2] - self.mid0_ned_m[2])
        """The payload's depth below the vehicles at rest, m (the along-track pendulum's
        length)."""
        xdot = ca.vertcat(x[2:6], u, x[7], zdd)
        if self.nx > NX:
            g = float(self.problem.params[3])
            a_axis = self.axis_ned[0] * x[4] + self.axis_ned[1] * x[5]
            xdot = ca.vertcat(xdot, x[9], -(g * x[8] + a_axis) / self.depth_m)
        f = ca.Function("formation_f", [x, u, w], [xdot])
        xk = x
        for _ in range(self.spec.substeps):
            dt = h / self.spec.substeps
            k1 = f(xk, u, w)
            k2 = f(xk + dt / 2 * k1, u, w)
            k3 = f(xk + dt / 2 * k2, u, w)
            k4 = f(xk + dt * k3, u, w)
            xk = xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.dynamics = f
        """Function (x, u, w) -> x_dot of the reduced model."""
        self.step = ca.Function("formation_step", [x, u, w, h], [xk])
        """Function (x, u, w, h) -> x after h s (``substeps`` RK4 steps), u held."""
        cons = {c.name: c for c in path_constraints(self.problem)}
        xf = self.full_state(x)
        j6 = ca.vertcat(u, 0, u, 0)
        forces = mdl.forces(xf, p)
        rows = [cons[name] for name in STATE_ROWS]
        self.state_rows = ca.Function("formation_path", [x], [ca.vertcat(*[
            c.value(xf, j6, forces) / abs(c.limit) for c in rows])])  # fmt: skip
        self.state_limits = np.array([math.copysign(1.0, c.limit) for c in rows])
        jc = cons[INPUT_ROW]
        self.input_row = ca.Function("formation_jerk", [u], [jc.value(xf, j6, forces)
                                                             / abs(jc.limit)])  # fmt: skip
        self.jerk_max_m_s3 = float(self.problem.limits.jerk_m_s3)

    def _build_nlp(self, n: int) -> None:
        """Bounds, sizes and the linearisation's pieces (module docstring: rows in order
        initial state, continuity, state rows at nodes 1..N, per interval the jerk norm
        and box, per node 1..N the soft swing limit's three rows)."""
        ns = self.state_limits.size
        self.n_w = self.nx * (n + 1) + NU * n + n
        zmax = self.problem.zeta_max_rad * _DEG
        jmax = self.jerk_max_m_s3
        inf = np.inf
        self.lbg = np.concatenate([np.zeros(self.nx * (n + 1)), np.full(ns * n, -inf),
                                   np.tile([-inf, -jmax, -jmax], n),
                                   np.tile([-inf, -zmax, 0.0], n)])  # fmt: skip
        self.ubg = np.concatenate([np.zeros(self.nx * (n + 1)), np.tile(self.state_limits, n),
                                   np.tile([1.0, jmax, jmax], n),
                                   np.tile([zmax, inf, inf], n)])  # fmt: skip
        self.n_g = self.lbg.size
        self._build_interval()
        self._build_pattern(n)

    def _build_interval(self) -> None:
        """``interval``: one interval's nonlinear rows linearised, (x_k, u_k, x_k+1, push)
        -> (the Jacobians' nonzeros, J z - r at the point), and ``linearise``: it mapped
        over the horizon on the iterate w."""
        x, u, x1 = ca.SX.sym("x", self.nx), ca.SX.sym("u", NU), ca.SX.sym("x1", self.nx)
        push = ca.SX.sym("push", 2)
        f = self.step(x, u, push, self.h_s)
        r = self.state_rows(x1)
        d = self.input_row(u)
        jacs = [ca.jacobian(e, z) for e, z in ((f, x), (f, u), (r, x1), (d, u))]
        self._block_sparsity = [j.sparsity().get_triplet() for j in jacs]
        vals = ca.vertcat(*[v for j in jacs for v in j.nonzeros()])
        offs = ca.vertcat(ca.mtimes(jacs[0], x) + ca.mtimes(jacs[1], u) - f,
                          ca.mtimes(jacs[2], x1) - r, ca.mtimes(jacs[3], u) - d)
        self.interval = ca.Function("rti_interval", [x, u, x1, push], [vals, offs])
        """Function (x_k, u_k, x_k+1, push) -> (nonzeros of d step/d x_k, d step/d u_k,
        d state rows/d x_k+1, d jerk row/d u_k; each block's J z - value at the point)."""
        n = self.n
        mapped = self.interval.map("rti_intervals", "serial", n, [3], [])
        w, p = ca.MX.sym("w", self.n_w), ca.MX.sym("push", 2)
        a = self.nx * (n + 1)
        vals_k, offs_k = mapped(ca.reshape(w[: self.nx * n], self.nx, n),
                                ca.reshape(w[a : a + NU * n], NU, n),
                                ca.reshape(w[self.nx : a], self.nx, n), p)  # fmt: skip
        self.linearise = ca.Function("rti_linearise", [w, p], [ca.vec(vals_k), ca.vec(offs_k)])
        """Function (w, push) -> every interval's ``interval`` outputs, interval after
        interval (the nonzeros' values and the bounds' shifts of the nonlinear rows)."""

    def _build_pattern(self, n: int) -> None:
        """The constraint Jacobian's fixed CSC pattern, its constant values, and where
        ``linearise``'s values and shifts go (``var_pos`` into the CSC data, ``off_rows``
        into the rows)."""
        ns = self.state_limits.size
        k = np.arange(n)
        nx = self.nx
        col_x, col_u, col_s = nx * k, nx * (n + 1) + NU * k, nx * (n + 1) + NU * n + k
        row_f, row_r = nx + nx * k, nx * (n + 1) + ns * k
        row_j = nx * (n + 1) + ns * n + 3 * k
        row_z = row_j[-1] + 3 + 3 * k
        (ar, ac), (br, bc), (cr, cc), (dr, dc) = [np.asarray(t, dtype=np.int64).reshape(2, -1)
                                                  for t in self._block_sparsity]  # fmt: skip
        # variable entries, interval-major as ``linearise`` gives them
        var_rows = np.hstack([row_f[:, None] + ar, row_f[:, None] + br, row_r[:, None] + cr,
                              row_j[:, None] + dr]).ravel()  # fmt: skip
        var_cols = np.hstack([col_x[:, None] + ac, col_u[:, None] + bc,
                              col_x[:, None] + nx + cc, col_u[:, None] + dc]).ravel()
        self.off_rows = np.hstack([row_f[:, None] + np.arange(nx),
                                   row_r[:, None] + np.arange(ns), row_j[:, None]]).ravel()
        one, z6 = np.ones(n), col_x + nx + 6
        i = np.arange(nx)
        const = [(i, i, np.ones(nx)),  # X_0 = x_est
                 ((row_f[:, None] + i).ravel(), (col_x[:, None] + nx + i).ravel(),
                  -np.ones(nx * n)),  # - X_k+1 in the continuity
                 (row_j + 1, col_u, one), (row_j + 2, col_u + 1, one),  # the jerk box
                 (row_z, z6, one * _DEG), (row_z, col_s, -one),  # z - S <= zeta_max
                 (row_z + 1, z6, one * _DEG), (row_z + 1, col_s, one),  # z + S >= -zeta_max
                 (row_z + 2, col_s, one)]  # S >= 0  # fmt: skip
        rows = np.concatenate([var_rows] + [c[0] for c in const])
        cols = np.concatenate([var_cols] + [c[1] for c in const])
        data = np.concatenate([np.zeros(var_rows.size)] + [c[2] for c in const])
        order = np.lexsort((rows, cols))
        rows, cols = rows[order], cols[order]
        if np.any((np.diff(rows) == 0) & (np.diff(cols) == 0)):
            raise AssertionError("the RTI's constraint Jacobian pattern repeats an entry")
        self.jac_indices = rows.astype(np.int32)
        self.jac_indptr = np.searchsorted(cols, np.arange(self.n_w + 1)).astype(np.int32)
        self.jac_data = data[order]
        """The Jacobian's CSC pattern (row indices, column pointers) and its constant
        values (zeros where ``linearise`` writes)."""
        position = np.empty(order.size, dtype=np.int64)
        position[order] = np.arange(order.size)
        self.var_pos = position[: var_rows.size]

    def constraints(self):
        """The constraints g(w; x_est, push) over the whole horizon as one SX expression:
        (w, g, [x_est; push]) symbols, for a full solve (:meth:`nlp`)."""
        n = self.n
        X, U, S = ca.SX.sym("X", self.nx, n + 1), ca.SX.sym("U", NU, n), ca.SX.sym("S", n)
        x_est, push = ca.SX.sym("x_est", self.nx), ca.SX.sym("push", 2)
        g = [X[:, 0] - x_est]
        g += [self.step(X[:, k], U[:, k], push, self.h_s) - X[:, k + 1] for k in range(n)]
        g += [self.state_rows(X[:, k]) for k in range(1, n + 1)]
        for k in range(n):
            g += [self.input_row(U[:, k]), U[:, k]]
        for k in range(1, n + 1):
            z_deg = X[6, k] * _DEG
            g += [z_deg - S[k - 1], z_deg + S[k - 1], S[k - 1]]
        w = ca.vertcat(ca.vec(X), ca.vec(U), S)
        return w, ca.vertcat(*g), ca.vertcat(x_est, push)

    def _build_cost(self, n: int) -> None:
        s = self.spec
        along = ([_DEG / s.along_swing_scale_deg, _DEG / s.along_swing_rate_scale_deg_s]
                 if s.along_swing else [])
        node = np.array([1 / s.position_scale_m] * 2 + [1 / s.velocity_scale_m_s] * 2
                        + [1 / s.accel_scale_m_s2] * 2
                        + [_DEG / s.zeta_scale_deg, _DEG / s.zeta_dot_scale_deg_s]
                        + along) ** 2
        wx = np.tile(node, (n + 1, 1))
        wx[0] = 0.0  # the estimate: fixed
        wx[n] *= s.terminal_factor
        wu = np.full((n, NU), 1 / s.jerk_scale_m_s3**2)
        self.weights = np.concatenate([wx.ravel(), wu.ravel(), np.zeros(n)])
        """Diagonal weights of the squared residuals (w - target)."""
        self.linear = np.concatenate([np.zeros(self.nx * (n + 1) + NU * n),
                                      np.full(n, s.zeta_slack_weight)])  # fmt: skip
        """The cost's linear term (the slacks' L1 penalty)."""

    def compiled(self, name: str) -> ca.Function:
        """The function ``name`` (``"linearise"`` or ``"step"``) compiled to C once per
        problem (``spec.compiled``; CasADi's interpreter otherwise, or without a C
        compiler)."""
        if name not in self._compiled:
            fn = getattr(self, name)
            if self.spec.compiled:
                fn = compile_function(fn, flags=("-O2",)).function
            self._compiled[name] = fn
        return self._compiled[name]

    # ---- helpers
    def target(self, ref_r_ned_m: np.ndarray, ref_v_ned_m_s: np.ndarray,
               along_rad: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """The cost's target in w for the midpoint's path at the nodes ((N+1, 2) each),
        and for the along-track swing (rad, (N+1,); default none)."""
        tx = np.zeros((self.n + 1, self.nx))
        tx[:, 0:2], tx[:, 2:4] = ref_r_ned_m, ref_v_ned_m_s
        if along_rad is not None:
            tx[:, 8] = along_rad
        return np.concatenate([tx.ravel(), np.zeros(NU * self.n + self.n)])

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X (N+1, nx), U (N, 2), S (N,)) of w."""
        n = self.n
        a, b = self.nx * (n + 1), self.nx * (n + 1) + NU * n
        return w[:a].reshape(n + 1, self.nx), w[a:b].reshape(n, NU), w[b:]

    def join(self, X, U, S) -> np.ndarray:
        return np.concatenate([np.ravel(X), np.ravel(U), np.ravel(S)])

    def rest(self, x_est: np.ndarray) -> np.ndarray:
        """An iterate holding ``x_est`` with no jerk (the first linearisation point)."""
        X = np.tile(np.asarray(x_est, float), (self.n + 1, 1))
        X[:, 4:6] = 0.0
        X[0] = x_est
        return self.join(X, np.zeros((self.n, NU)), np.zeros(self.n))

    def nlp(self, x_est, push, target):
        """The NLP with fixed parameters, for a full solve (IPOPT): dict(x, f, g), lbg, ubg."""
        w, g, par = self.constraints()
        f = ca.sum1(ca.DM(self.weights) * (w - ca.DM(target)) ** 2) + ca.dot(
            ca.DM(self.linear), w)  # fmt: skip
        g = ca.substitute(g, par, ca.DM(np.concatenate([x_est, push])))
        return {"x": w, "f": f, "g": g}, self.lbg, self.ubg


@dataclass(frozen=True)
class RtiStep:
    """One solve: the new iterate ``w``, OSQP's ``status`` and ``iterations``, whether it
    was used (``ok``), the wall time of the linearisation and of the QP (s), and the
    largest swing slack (deg)."""

    w: np.ndarray
    status: str
    iterations: int
    ok: bool
    linearise_s: float
    qp_s: float
    max_slack_deg: float


class RtiSolver:
    """OSQP on the RTI's QP (module docstring), set up once for an :class:`RtiProblem`."""

    def __init__(self, nlp: RtiProblem) -> None:
        self.nlp = nlp
        spec = nlp.spec
        self._p = sp.diags(2.0 * nlp.weights + 1e-9, format="csc")
        data = nlp.jac_data.copy()
        data[nlp.var_pos] = 1.0  # OSQP's pattern: every entry structurally nonzero
        self._a = sp.csc_matrix((data, nlp.jac_indices, nlp.jac_indptr),
                                shape=(nlp.n_g, nlp.n_w))  # fmt: skip
        self.solver = osqp.OSQP()
        self.solver.setup(P=self._p, q=np.zeros(nlp.n_w), A=self._a, l=np.full(nlp.n_g, -1.0),
                          u=np.full(nlp.n_g, 1.0), verbose=False, warm_starting=True,
                          polishing=False, max_iter=spec.qp_max_iter, eps_abs=spec.eps_abs,
                          eps_rel=spec.eps_rel, adaptive_rho=True,
                          check_termination=5)  # fmt: skip
        self._call = BufferedCall(nlp.compiled("linearise"))
        self._step = BufferedCall(nlp.compiled("step"))
        self._shift = np.zeros(nlp.n_g)

    def integrate(self, x: np.ndarray, u: np.ndarray, push: np.ndarray,
                  h_s: float) -> np.ndarray:  # fmt: skip
        """:attr:`RtiProblem.step`: the reduced state (8) after ``h_s`` s of jerk ``u``."""
        call = self._step
        for slot, value in zip(call.inputs, (x, u, push, h_s), strict=True):
            slot[:] = value
        call()
        return call.outputs[0].copy()

    def qp_data(self, w_bar: np.ndarray, x_est: np.ndarray,
                push: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:  # fmt: skip
        """The QP's constraints linearised at ``w_bar``: (A, l, u) with l <= A w <= u.
        A is this solver's matrix, its values overwritten by the next call."""
        nlp, call = self.nlp, self._call
        call.inputs[0][:] = w_bar
        call.inputs[1][:] = push
        call()
        vals, offs = call.outputs
        self._a.data[nlp.var_pos] = vals
        shift = self._shift
        shift[nlp.off_rows] = offs
        shift[:nlp.nx] = x_est
        return self._a, nlp.lbg + shift, nlp.ubg + shift

    def solve(self, w_bar: np.ndarray, x_est: np.ndarray, push: np.ndarray,
              target: np.ndarray) -> RtiStep:  # fmt: skip
        """One SQP step from the iterate ``w_bar`` with the estimate ``x_est`` (8), the push
        ``push`` (2, NED m/s^2) and the cost's target (:meth:`RtiProblem.target`)."""
        nlp = self.nlp
        t0 = time.perf_counter()
        a, lo, hi = self.qp_data(w_bar, x_est, push)
        q = -2.0 * nlp.weights * target + nlp.linear
        t1 = time.perf_counter()
        self.solver.update(q=q, l=lo, u=hi, Ax=a.data)
        self.solver.warm_start(x=w_bar)
        res = self.solver.solve(raise_error=False)
        t2 = time.perf_counter()
        status = str(res.info.status)
        x = res.x
        ok = status in _USABLE and x is not None and bool(np.all(np.isfinite(x)))
        w_new = np.array(x, float) if ok else w_bar
        slack = float(np.max(nlp.split(w_new)[2], initial=0.0)) if ok else math.nan
        return RtiStep(w_new, status, int(res.info.iter), ok, t1 - t0, t2 - t1, slack)

    def shift(self, w: np.ndarray, push: np.ndarray) -> np.ndarray:
        """The iterate moved on by one interval: the last interval's jerk held and
        integrated once more for the new last node."""
        nlp = self.nlp
        X, U, S = nlp.split(w)
        last = self.integrate(X[-1], U[-1], push, nlp.h_s)
        return nlp.join(np.vstack([X[1:], last]), np.vstack([U[1:], U[-1:]]),
                        np.concatenate([S[1:], S[-1:]]))
