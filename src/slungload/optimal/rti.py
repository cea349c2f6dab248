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

The NLP over N intervals of h (multiple shooting, ``substeps`` RK4 steps per interval):
variables w = [X (8, N+1), U (2, N), S (N)]; X_0 is the estimate, continuity joins the
intervals; at the nodes 1..N the problem's path constraints on the state (the vehicles'
horizontal acceleration and speed, tilt, thrust: :func:`path_constraints`, each divided by
its limit), on U the jerk's norm and a box; the swing limit |zeta| <= zeta_max is soft,
with slacks S (deg, >= 0) under an exact L1 penalty. The cost is least squares in w, each
residual one variable over its Bryson scale: the midpoint's position and velocity against a
target path, the acceleration, the swing and its rate, the jerk; the last node's weights
``terminal_factor`` times a node's. Its Hessian is therefore constant and exact.

One solve (:meth:`RtiSolver.solve`) linearises the constraints at the current iterate
(one CasADi function gives their values and their Jacobian, whose sparsity is fixed) and
solves the QP in w itself on OSQP (set up once, its A's values, q, l and u updated, warm
started from the iterate): a full SQP step with a Gauss-Newton Hessian. Between solves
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
        self._build_dynamics()
        self._build_nlp(n)
        self._build_cost(n)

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
        x, u, w = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("w", 2)
        h = ca.SX.sym("h")
        zdd = mdl.swing_acceleration(self.full_state(x, w), p)
        xdot = ca.vertcat(x[2:6], u, x[7], zdd)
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
        X = ca.SX.sym("X", NX, n + 1)
        U = ca.SX.sym("U", NU, n)
        S = ca.SX.sym("S", n)
        x_est, push = ca.SX.sym("x_est", NX), ca.SX.sym("push", 2)
        w = ca.vertcat(ca.vec(X), ca.vec(U), S)
        zmax = self.problem.zeta_max_rad * _DEG
        g, lo, hi = [X[:, 0] - x_est], [np.zeros(NX)], [np.zeros(NX)]
        for k in range(n):
            g.append(self.step(X[:, k], U[:, k], push, self.h_s) - X[:, k + 1])
            lo.append(np.zeros(NX))
            hi.append(np.zeros(NX))
        for k in range(1, n + 1):
            g.append(self.state_rows(X[:, k]))
            lo.append(np.full(self.state_limits.size, -np.inf))
            hi.append(self.state_limits)
        for k in range(n):
            g += [self.input_row(U[:, k]), U[:, k]]
            lo += [[-np.inf], np.full(NU, -self.jerk_max_m_s3)]
            hi += [[1.0], np.full(NU, self.jerk_max_m_s3)]
        for k in range(1, n + 1):
            z_deg = X[6, k] * _DEG
            g += [z_deg - S[k - 1], z_deg + S[k - 1], S[k - 1]]
            lo += [[-np.inf], [-zmax], [0.0]]
            hi += [[zmax], [np.inf], [np.inf]]
        g = ca.vertcat(*g)
        par = ca.vertcat(x_est, push)
        self.n_w, self.n_g = int(w.numel()), int(g.numel())
        self.lbg = np.concatenate([np.ravel(v) for v in lo]).astype(float)
        self.ubg = np.concatenate([np.ravel(v) for v in hi]).astype(float)
        self.w_sym, self.g_sym, self.par_sym = w, g, par
        jac = ca.jacobian(g, w)
        self.linearise = ca.Function("rti_linearise", [w, par], [g, jac])
        """Function (w, [x_est; push]) -> (constraints, their Jacobian)."""
        self.jac_sparsity = jac.sparsity()

    def _build_cost(self, n: int) -> None:
        s = self.spec
        node = np.array([1 / s.position_scale_m] * 2 + [1 / s.velocity_scale_m_s] * 2
                        + [1 / s.accel_scale_m_s2] * 2
                        + [_DEG / s.zeta_scale_deg, _DEG / s.zeta_dot_scale_deg_s]) ** 2
        wx = np.tile(node, (n + 1, 1))
        wx[0] = 0.0  # the estimate: fixed
        wx[n] *= s.terminal_factor
        wu = np.full((n, NU), 1 / s.jerk_scale_m_s3**2)
        self.weights = np.concatenate([wx.ravel(), wu.ravel(), np.zeros(n)])
        """Diagonal weights of the squared residuals (w - target)."""
        self.linear = np.concatenate([np.zeros(NX * (n + 1) + NU * n),
                                      np.full(n, s.zeta_slack_weight)])  # fmt: skip
        """The cost's linear term (the slacks' L1 penalty)."""

    # ---- helpers
    def target(self, ref_r_ned_m: np.ndarray, ref_v_ned_m_s: np.ndarray) -> np.ndarray:
        """The cost's target in w for the midpoint's path at the nodes ((N+1, 2) each)."""
        tx = np.zeros((self.n + 1, NX))
        tx[:, 0:2], tx[:, 2:4] = ref_r_ned_m, ref_v_ned_m_s
        return np.concatenate([tx.ravel(), np.zeros(NU * self.n + self.n)])

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X (N+1, 8), U (N, 2), S (N,)) of w."""
        n = self.n
        a, b = NX * (n + 1), NX * (n + 1) + NU * n
        return w[:a].reshape(n + 1, NX), w[a:b].reshape(n, NU), w[b:]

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
        w = self.w_sym
        f = ca.sum1(ca.DM(self.weights) * (w - ca.DM(target)) ** 2) + ca.dot(
            ca.DM(self.linear), w)  # fmt: skip
        par = ca.DM(np.concatenate([x_est, push]))
        g = ca.substitute(self.g_sym, self.par_sym, par)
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
        colind, row = nlp.jac_sparsity.get_ccs()
        self._pattern = (np.asarray(row), np.asarray(colind))
        data = np.ones(len(row))
        a = sp.csc_matrix((data, *self._pattern), shape=(nlp.n_g, nlp.n_w))
        self._a = a
        self.solver = osqp.OSQP()
        self.solver.setup(P=self._p, q=np.zeros(nlp.n_w), A=a, l=np.full(nlp.n_g, -1.0),
                          u=np.full(nlp.n_g, 1.0), verbose=False, warm_starting=True,
                          polishing=False, max_iter=spec.qp_max_iter, eps_abs=spec.eps_abs,
                          eps_rel=spec.eps_rel, adaptive_rho=True,
                          check_termination=5)  # fmt: skip
        self._linearise = nlp.linearise
        if spec.compiled:
            from slungload.core.codegen import compile_function

            self._linearise = compile_function(nlp.linearise, flags=("-O1",)).function

    def solve(self, w_bar: np.ndarray, x_est: np.ndarray, push: np.ndarray,
              target: np.ndarray) -> RtiStep:  # fmt: skip
        """One SQP step from the iterate ``w_bar`` with the estimate ``x_est`` (8), the push
        ``push`` (2, NED m/s^2) and the cost's target (:meth:`RtiProblem.target`)."""
        nlp = self.nlp
        t0 = time.perf_counter()
        g, jac = self._linearise(w_bar, np.concatenate([x_est, push]))
        g = np.asarray(g).ravel()
        self._a.data = np.asarray(jac.nonzeros(), float)
        shift = self._a @ w_bar - g
        lo, hi = nlp.lbg + shift, nlp.ubg + shift
        q = -2.0 * nlp.weights * target + nlp.linear
        t1 = time.perf_counter()
        self.solver.update(q=q, l=lo, u=hi, Ax=self._a.data)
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
        last = np.asarray(nlp.step(X[-1], U[-1], push, nlp.h_s)).ravel()
        return nlp.join(np.vstack([X[1:], last]), np.vstack([U[1:], U[-1:]]),
                        np.concatenate([S[1:], S[-1:]]))
