"""Linear MPC payload controller on OSQP (beyond the paper).

What it plans. Each 100 Hz tick the MPC plans the agents' horizontal acceleration
increments a_PC,i (NED m/s^2, the term Eq. 43 adds to the cascade's acceleration set
point, ``pc_law="paper"``) over ``horizon_steps`` ticks, to damp zeta and zeta_dot while
keeping the formation, with box bounds on the increments and a (soft) bound on each
vehicle's tilt. It is the registry's ``"mpc"`` payload controller (:data:`MPC_PLUGIN`,
plain Python: ``run_scenario(scenario, True, payload_controller="mpc")`` runs it in the
stepped engine), following the protocol of :mod:`slungload.control.interface`.

Prediction model (``MPCSpec.model``):

- ``"cascade"`` (default): the point-mass model linearised about the formation's hover
  (:func:`slungload.model.linear.linearize`, A 14x14, B 14x6) in deviation coordinates
  about the cascade's set points, closed by a model of the cascade's outer loops: the
  position P and velocity P loops and the velocity derivative on the measurement
  (``CascadeGains``; the velocity integral, slow at 0.1 1/s^2, is left out), with the
  thrust vector following its command through a first-order lag (``tau_xy_s``,
  ``tau_z_s``: the attitude, rate and motor loops). States (20): y - y_sp (14:
  r1 - r1_sp, r2 - r2_sp, zeta, v1 - v_sp, v2 - v_sp, zeta_dot) and the six force
  deviations f = u - u_bar, held as f / m (m/s^2). Input (4): [a_PC,1x, a_PC,1y,
  a_PC,2x, a_PC,2y]; the commanded force is m (a_VC + a_PC). The MPC thus knows the
  cascade will fight a_PC and plans through it.
- ``"pointmass"``: the issue's minimum: y - y_sp with u = u_bar + m a_PC directly
  (no cascade, no lag), 14 states. Kept for comparison; it damps less (see the tests).

Both are discretised by zero-order hold at the tick (:func:`~slungload.model.linear.
discretize`). The terminal cost is the discrete Riccati solution for the same Q, R, so
that without active constraints the MPC equals the infinite-horizon LQ regulator
(:attr:`PayloadMPC.lq_gain`) whatever the horizon.

QP (sparse, OSQP set up once). Variables z = [x_0..x_N, u_0..u_{N-1}, s_1..s_N]; cost
sum x_k' Q x_k + u_k' R u_k + x_N' P x_N + w_s sum s_k (+ a tiny s_k^2); constraints
x_0 = x^ (updated each tick), x_{k+1} = A_d x_k + B_d u_k, -a_max <= u_k <= a_max (per
axis), the tilt |u_bar_h,i + f_h,i,k| <= tan(tilt_max) |u_bar_z,i| per axis relaxed by
s_k >= 0 (``"cascade"`` model only; the cascade's own tilt limit stays the hard one).
Each tick updates l and u only and warm-starts from the previous solution shifted by one
stage. The returned increments are clipped to the box (a projection of at most OSQP's
tolerance), so the bounds hold exactly in every tick.

What it reads. One :meth:`PayloadMPC.step` a 100 Hz tick with the protocol's inputs, each
agent's share from what that agent has. Agent 1's share: the estimator's swing estimate
x^ = [zeta, zeta_dot] (``x_hat_1``), agent 1's sensed position (``r1_1``), agent 2's
position as received t_d late (``r2_1``) and the set points the cascades track this tick
without payload control (``r_sp_1``, ``r_sp_2``, ``v_sp``, NED m and m/s: the flight
software's set-point generator plus the formation offsets). The MPC keeps no set-point
generator of its own, and takes the tick index from the time: k = round(t_s / dt).
Vehicle velocities are not passed to plug-ins: the object estimates them from the
positions with a steady-state Kalman filter on its own prediction model (position
deviations from the set points, weighted by the model; agent 2's delayed position is read
against agent 2's set point d ticks earlier, as r2(k) - t_d v2(k)); the swing states are
the estimator's (measured with a tiny variance, so they pass through).

One solve per tick. Agent 1's share updates the observer and solves the QP. Agent 2's
share travels on the same t_d link as the swing estimate: the increment agent 2 applies
at tick k was planned at tick k - d (d = ``delay_ticks``) as stage d of that plan, and
every plan holds agent 2's increments of its first d stages fixed to those already sent.
The object therefore needs every tick, in order, from tick 0 after :meth:`PayloadMPC.reset`
(a skipped or repeated tick is an error).

Failures are never silent. If OSQP does not return ``solved`` (e.g. it runs out of
``max_iter``), the tick falls back to Eq. 47 (``payload_pd`` with the scenario's k_p,
k_d): agent 1 at once, agent 2 at the tick its share was due, on the estimate it has. Each
event is counted (:attr:`PayloadMPC.fallback_count`, :attr:`PayloadMPC.stats`) and logged
(``logging`` warning on logger ``slungload.control.payload_mpc``).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp
from pydantic import Field

from slungload.control.cascade import CascadeGains
from slungload.control.payload_pd import PD_PLUGIN, payload_pd
from slungload.model.environment import wgs84_gravity_m_s2
from slungload.model.linear import LinearModel, discretize, linearize
from slungload.params import (
    Formation,
    NonNegative,
    ParameterError,
    PointMassParams,
    Positive,
    Record,
)

__all__ = [
    "MPCSpec",
    "PredictionModel",
    "PayloadMPC",
    "prediction_model",
    "stage_weights",
    "terminal_weight",
    "linear_model_for",
    "make_mpc",
    "make_payload_controller",
    "PAYLOAD_CONTROLLERS",
]

LOGGER = logging.getLogger(__name__)
PAYLOAD_CONTROLLERS = ("off", "pd", "mpc")  # make_payload_controller's; see sim.registry
N_INPUTS = 4  # a_PC,1x, a_PC,1y, a_PC,2x, a_PC,2y
_SOLVED = "solved"


class MPCSpec(Record):
    """Weights, horizon, bounds and solver settings of the payload MPC.

    Weights are given as Bryson scales: a state or input at its scale costs 1 per tick
    (weight = 1 / scale^2); a scale of 0 ... is not allowed, use a large scale to drop a
    term. Units as the field names say.

    Attributes
    ----------
    mode : ``"lq"`` (default: this module's short-horizon :class:`PayloadMPC`, ``paper``
        law), ``"regulate"`` (damp the swing about the flight software's set points) or
        ``"transport"`` (plan the reference point's transfer: the set points themselves,
        with the ``feedforward`` PC law), both the long-horizon
        :class:`~slungload.control.swing_mpc.SwingMPC`.
    zeta_max_deg : swing limit |zeta| <= zeta_max of the long-horizon MPC, deg (soft,
        exact L1 penalty ``zeta_slack_weight`` per rad and point).
    horizon_s : its horizon, s (default 10 s, beyond one closed-loop swing period).
    n_blocks : its input blocks (move blocking) over the horizon.
    solve_every_ticks : it solves every this many ticks (the first block's length), which
        must exceed the link delay.
    point_every_s : spacing of its cost and swing-constraint points, s.
    hard_every_s : spacing of its tilt and set-point speed constraints, s.
    zeta_slack_weight : the swing limit's penalty per deg of excess and point (cost units:
        a state at its Bryson scale costs 1 per tick).
    transport_accel_m_s2 : in transport, the acceleration of the target path that closes
        the set point's offset from the reference (the QP's target; the set points' own
        acceleration is bounded by ``a_max_m_s2``), m/s^2.
    swing_max_iter : OSQP iteration budget per solve of the long-horizon MPC: at the limit
        its iterate is used (counted as inexact); its ADMM step starts at 0.1 and adapts
        (the lq mode's ``rho``, ``adaptive_rho``, ``max_iter`` are its own).
    horizon_steps : N of ``"lq"``, ticks of 10 ms (default 15: 0.15 s; the terminal
        Riccati cost carries the rest of the infinite horizon).
    model : ``"cascade"`` (point mass + outer loops + thrust lag, default) or
        ``"pointmass"`` (u = u_bar + m a_PC, no cascade), see the module doc.
    zeta_scale_deg, zeta_dot_scale_deg_s : swing angle and rate scales.
    formation_scale_m : scale of the horizontal formation error (r1 - r2) - gamma_bar.
    tracking_scale_m : scale of each vehicle's horizontal offset from its set point.
    velocity_scale_m_s : scale of each vehicle's horizontal velocity error.
    accel_scale_m_s2 : scale of each a_PC component (the input weight).
    a_max_m_s2 : bound on each horizontal component of a_PC (box), m/s^2.
    tilt_max_deg : soft bound on each vehicle's predicted tilt (per axis, the commanded
        horizontal force against the hover thrust); the cascade's 35 deg stays the hard
        one.
    tilt_slack_weight : linear cost per unit of tilt violation (commanded horizontal
        force over m) per tick, s^2/m.
    tau_xy_s, tau_z_s : time constants of the thrust-vector lag of the ``"cascade"`` model
        (attitude, rate and motor loops; vertical: motor lag), s.
    sigma_accel_m_s2 : process noise of the observer (vehicle accelerations), m/s^2.
    sigma_force_n : process noise of the observer on the force states, N.
    max_iter : OSQP iteration limit per tick (reaching it falls back to Eq. 47).
    eps_abs, eps_rel : OSQP tolerances.
    time_limit_s : OSQP time limit per solve, s (0: none).
    polishing : OSQP's solution polishing (off: it costs time; on for exact tests).
    rho, adaptive_rho : OSQP's ADMM step and whether it adapts it (fixed 1.0 by default:
        on Case 2 it needs 20 iterations a tick at the median, and no refactorisation).
    """

    mode: Literal["lq", "transport", "regulate"] = "lq"
    zeta_max_deg: Annotated[float, Field(gt=0.0, le=45.0)] = 2.5
    horizon_s: Annotated[float, Field(ge=1.0, le=30.0)] = 10.0
    n_blocks: Annotated[int, Field(ge=2, le=40)] = 8
    solve_every_ticks: Annotated[int, Field(ge=1, le=100)] = 20
    point_every_s: Annotated[float, Field(ge=0.05, le=2.0)] = 0.5
    hard_every_s: Annotated[float, Field(ge=0.05, le=5.0)] = 1.0
    zeta_slack_weight: Positive = 1.0e5
    swing_max_iter: Annotated[int, Field(ge=1)] = 100
    transport_accel_m_s2: Positive = 0.5
    horizon_steps: Annotated[int, Field(ge=1, le=500)] = 15
    model: Literal["cascade", "pointmass"] = "cascade"
    zeta_scale_deg: Positive = 1.0
    zeta_dot_scale_deg_s: Positive = 1.0
    formation_scale_m: Positive = 0.5
    tracking_scale_m: Positive = 2.0
    velocity_scale_m_s: Positive = 1.0
    accel_scale_m_s2: Positive = 0.5
    a_max_m_s2: Positive = 2.0
    tilt_max_deg: Annotated[float, Field(gt=0.0, lt=80.0)] = 30.0
    tilt_slack_weight: NonNegative = 100.0
    tau_xy_s: Positive = 0.3
    tau_z_s: Positive = 0.05
    sigma_accel_m_s2: Positive = 0.5
    sigma_force_n: Positive = 20.0
    max_iter: Annotated[int, Field(ge=1)] = 200
    eps_abs: Positive = 1e-3
    eps_rel: Positive = 1e-3
    time_limit_s: NonNegative = 0.0
    polishing: bool = False
    rho: Positive = 1.0
    adaptive_rho: bool = False


# --------------------------------------------------------------------------- model
@dataclass(frozen=True)
class PredictionModel:
    """The MPC's discrete prediction model x+ = A x + B a_PC (deviation coordinates).

    Attributes
    ----------
    A, B : (n, n), (n, 4) over ``dt_s``
    A_c, B_c : the continuous model
    kind : ``"cascade"`` or ``"pointmass"``
    linear : the point-mass linearisation it builds on
    mass_kg : vehicle mass m (force = m a)
    tilt_rows : (4, n) selection of the horizontal force deviations [f1x, f1y, f2x, f2y]
        (zero rows for ``"pointmass"``, which has no force states)
    dt_s : tick, s
    """

    A: np.ndarray
    B: np.ndarray
    A_c: np.ndarray
    B_c: np.ndarray
    kind: str
    linear: LinearModel
    mass_kg: float
    tilt_rows: np.ndarray
    dt_s: float

    @property
    def n_states(self) -> int:
        return self.A.shape[0]


def _input_map() -> np.ndarray:
    """(6, 4): a_PC components into [u1; u2] (horizontal only)."""
    e = np.zeros((6, N_INPUTS))
    e[0, 0] = e[1, 1] = e[3, 2] = e[4, 3] = 1.0
    return e


def prediction_model(lin: LinearModel, spec: MPCSpec | None = None,
                     gains: CascadeGains | None = None) -> PredictionModel:  # fmt: skip
    """Build the prediction model of ``spec.model`` on ``lin`` (see the module doc)."""
    spec = spec or MPCSpec()
    gains = gains or CascadeGains()
    m = lin.params.vehicle_mass_kg
    a, b = lin.A, lin.B
    e = _input_map()
    if spec.model == "pointmass":
        a_c, b_c = a.copy(), m * b @ e
        tilt = np.zeros((4, 14))
    else:
        kp = np.array([gains.pos_xy_p, gains.pos_xy_p, gains.pos_z_p] * 2)
        kv = np.array([gains.vel_xy_p, gains.vel_xy_p, gains.vel_z_p] * 2)
        kd = np.array([gains.vel_xy_d, gains.vel_xy_d, gains.vel_z_d] * 2)
        kc = np.zeros((6, 14))  # a_VC = Kv (Kp (r_sp - r) + v_sp - v) in deviations
        kc[np.arange(6), np.arange(6)] = -kv * kp
        kc[np.arange(6), 7 + np.arange(6)] = -kv
        s = np.zeros((6, 14))
        s[np.arange(6), 7 + np.arange(6)] = 1.0  # vehicle accelerations = S y_dot
        tinv = np.diag(1.0 / np.array([spec.tau_xy_s, spec.tau_xy_s, spec.tau_z_s] * 2))
        dk = np.diag(kd)
        bm = m * b  # the force states are held as accelerations, f / m (m/s^2)
        a_c = np.zeros((20, 20))
        a_c[:14, :14] = a
        a_c[:14, 14:] = bm
        # f_cmd / m = Kc y - Kd S (A y + B f) + E a_PC;  f_dot = (f_cmd - f) / tau
        a_c[14:, :14] = tinv @ (kc - dk @ s @ a)
        a_c[14:, 14:] = tinv @ (-dk @ s @ bm - np.eye(6))
        b_c = np.zeros((20, N_INPUTS))
        b_c[14:] = tinv @ e
        tilt = np.zeros((4, 20))
        tilt[[0, 1, 2, 3], [14, 15, 17, 18]] = 1.0
    a_d, b_d = discretize(a_c, b_c, lin.dt_s)
    return PredictionModel(a_d, b_d, a_c, b_c, spec.model, lin, m, tilt, lin.dt_s)


def stage_weights(model: PredictionModel, spec: MPCSpec) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the stage cost from ``spec``'s scales."""
    n = model.n_states
    q = np.zeros((n, n))
    q[6, 6] = 1.0 / math.radians(spec.zeta_scale_deg) ** 2
    q[13, 13] = 1.0 / math.radians(spec.zeta_dot_scale_deg_s) ** 2
    w_f = 1.0 / spec.formation_scale_m**2
    w_t = 1.0 / spec.tracking_scale_m**2
    w_v = 1.0 / spec.velocity_scale_m_s**2
    for j in (0, 1):  # horizontal axes
        i1, i2 = j, 3 + j
        q[np.ix_([i1, i2], [i1, i2])] += w_f * np.array([[1.0, -1.0], [-1.0, 1.0]])
        q[i1, i1] += w_t
        q[i2, i2] += w_t
        q[7 + i1, 7 + i1] += w_v
        q[7 + i2, 7 + i2] += w_v
    r = np.eye(N_INPUTS) / spec.accel_scale_m_s2**2
    return q, r


def terminal_weight(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(P, K): the discrete Riccati solution and LQ gain (u = -K x). Falls back to the
    Riccati recursion iterated to convergence when scipy's solver fails (uncontrollable
    marginal modes of the ``"pointmass"`` model, which carry no cost)."""
    try:
        p = scipy.linalg.solve_discrete_are(a, b, q, r)
        p = 0.5 * (p + p.T)
        if np.min(np.linalg.eigvalsh(p)) < -1e-9 * max(1.0, np.max(np.abs(p))):
            raise ValueError("not positive semi-definite")
    except (np.linalg.LinAlgError, ValueError):
        p = q.copy()
        for _ in range(200000):
            bp = b.T @ p
            k = np.linalg.solve(r + bp @ b, bp @ a)
            p_new = q + a.T @ p @ (a - b @ k)
            p_new = 0.5 * (p_new + p_new.T)
            if np.max(np.abs(p_new - p)) <= 1e-10 * max(1.0, np.max(np.abs(p_new))):
                p = p_new
                break
            p = p_new
    w, v = np.linalg.eigh(0.5 * (p + p.T))
    p = (v * np.clip(w, 0.0, None)) @ v.T  # round-off below zero removed
    p = 0.5 * (p + p.T)
    k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    return p, k


# --------------------------------------------------------------------------- the MPC
@dataclass
class MPCStats:
    """Per-tick records of a run: OSQP ``solve_time`` (s), wall time of the whole
    :meth:`PayloadMPC.step` (s: both agents' shares, observer and QP), iterations, status,
    max tilt slack (m/s^2, force over m), fallbacks (tick indices), OSQP's bound excess
    before the clip (m/s^2) and the applied increments (m/s^2)."""

    solve_s: list = field(default_factory=list)
    call_s: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    status: list = field(default_factory=list)
    slack_m_s2: list = field(default_factory=list)
    fallback_ticks: list = field(default_factory=list)
    bound_violation: list = field(default_factory=list)  # OSQP's |u| - a_max before the clip
    u_applied: list = field(default_factory=list)  # (4,) per tick: a_PC,1xy, a_PC,2xy

    def summary(self) -> dict:
        t = np.asarray(self.solve_s) * 1e3
        slack = np.asarray(self.slack_m_s2, float)
        slack = slack[np.isfinite(slack)]
        c = np.asarray(self.call_s) * 1e3
        u = np.asarray(self.u_applied).reshape(-1, N_INPUTS)

        def pct(x, p):
            return float(np.percentile(x, p)) if x.size else math.nan

        return {"ticks": len(self.solve_s), "fallbacks": len(self.fallback_ticks),
                "solve_ms": {"median": pct(t, 50), "p99": pct(t, 99),
                             "max": float(t.max()) if t.size else math.nan},
                "call_ms": {"median": pct(c, 50), "p99": pct(c, 99),
                            "max": float(c.max()) if c.size else math.nan},
                "iterations_median": pct(np.asarray(self.iterations), 50),
                "max_abs_a_pc_m_s2": float(np.abs(u).max()) if u.size else 0.0,
                "max_bound_violation_before_clip_m_s2": float(max(self.bound_violation,
                                                                  default=0.0)),
                "max_slack_m_s2": float(slack.max()) if slack.size else 0.0}  # fmt: skip


class PayloadMPC:
    """The payload MPC, a plain-Python payload controller
    (:class:`~slungload.control.interface.PayloadController`): :meth:`reset` at the start
    of a run, then :meth:`step` once a 100 Hz tick, both agents' a_PC (NED m/s^2) out.

    Parameters
    ----------
    lin : point-mass linearisation about the formation (filter's payload mass, local g,
        the flight computer's tick ``lin.dt_s``, s)
    spec : :class:`MPCSpec`
    gains : the cascade's gains (its outer loops are in the ``"cascade"`` model)
    delay_ticks : d, the link delay agent 2's share travels (scenario's t_d / dt)
    k_p, k_d : Eq. 47's gains of the fallback (m/(rad s^2), m/(rad s))
    sigma_pos_m : (xy, z) position noise the observer assumes, m
    """

    def __init__(self, lin: LinearModel, spec: MPCSpec | None = None, *,
                 gains: CascadeGains | None = None, delay_ticks: int = 4,
                 k_p: float = 9.0, k_d: float = 2.0,
                 sigma_pos_m: tuple[float, float] = (0.074, 0.034)) -> None:  # fmt: skip
        self.spec = spec or MPCSpec()
        self.lin = lin
        self.gains = gains or CascadeGains()
        self.model = prediction_model(lin, self.spec, self.gains)
        self.dt_s = lin.dt_s
        if int(delay_ticks) != delay_ticks or delay_ticks < 0:
            raise ParameterError(f"delay_ticks = {delay_ticks!r}: must be a whole number >= 0")
        self.delay_ticks = int(delay_ticks)
        if self.delay_ticks >= self.spec.horizon_steps:
            raise ParameterError(f"MPCSpec.horizon_steps = {self.spec.horizon_steps}: must "
                                 f"exceed the link delay of {self.delay_ticks} ticks")
        self.k_p, self.k_d = float(k_p), float(k_d)
        self.q, self.r = stage_weights(self.model, self.spec)
        self.p_terminal, self.lq_gain = terminal_weight(self.model.A, self.model.B,
                                                        self.q, self.r)  # fmt: skip
        u_bar = lin.u_bar
        tan_max = math.tan(math.radians(self.spec.tilt_max_deg))
        lim = np.array([tan_max * abs(u_bar[2])] * 2 + [tan_max * abs(u_bar[5])] * 2)
        m = lin.params.vehicle_mass_kg  # tilt rows act on f / m
        self._tilt_hi = (lim - u_bar[[0, 1, 3, 4]]) / m
        self._tilt_lo = (-lim - u_bar[[0, 1, 3, 4]]) / m
        self._observer_gain(sigma_pos_m)
        self._build_qp()
        self.reset()

    # ---- construction
    def _observer_gain(self, sigma_pos_m) -> None:
        """Steady-state Kalman gain of the prediction model measuring r1 - r1_sp,
        r2 - r2_sp t_d late (approximated as dr2 - t_d dv2), zeta and zeta_dot."""
        n = self.model.n_states
        c = np.zeros((8, n))
        c[0:3, 0:3] = np.eye(3)
        c[3:6, 3:6] = np.eye(3)
        c[3:6, 10:13] = -self.delay_ticks * self.dt_s * np.eye(3)
        c[6, 6] = c[7, 13] = 1.0
        sxy, sz = sigma_pos_m
        rn = np.diag([sxy**2, sxy**2, sz**2] * 2 + [1e-10, 1e-10])
        qn = np.zeros((n, n))
        dt = self.dt_s
        for i in range(7, 13):
            qn[i, i] = (self.spec.sigma_accel_m_s2 * dt) ** 2
        for i in range(0, 6):
            qn[i, i] = (0.5 * self.spec.sigma_accel_m_s2 * dt**2) ** 2
        qn[6, 6], qn[13, 13] = (1e-4 * dt) ** 2, (1e-3 * dt) ** 2
        for i in range(14, n):
            qn[i, i] = (self.spec.sigma_force_n / self.model.mass_kg) ** 2 * dt
        a = self.model.A
        p = scipy.linalg.solve_discrete_are(a.T, c.T, qn, rn)
        self.observer_c = c
        self.observer_gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + rn)  # posterior gain

    def _build_qp(self) -> None:
        nx, nu, n = self.model.n_states, N_INPUTS, self.spec.horizon_steps
        self._nx, self._nu, self._n = nx, nu, n
        soft = self.model.kind == "cascade"
        ns = n if soft else 0
        n_x, n_u = nx * (n + 1), nu * n
        self._ix_u = n_x
        self._ix_s = n_x + n_u
        nz = n_x + n_u + ns
        # cost
        blocks = [sp.kron(sp.eye(n), sp.csc_matrix(self.q)), sp.csc_matrix(self.p_terminal),
                  sp.kron(sp.eye(n), sp.csc_matrix(self.r))]  # fmt: skip
        if ns:
            blocks.append(1e-6 * sp.eye(ns))
        p_cost = sp.block_diag(blocks, format="csc")
        q_cost = np.zeros(nz)
        if ns:
            q_cost[self._ix_s:] = self.spec.tilt_slack_weight
        # dynamics: -x_{k+1} + A x_k + B u_k = 0 ; x_0 = x^
        ax = sp.kron(sp.eye(n + 1), -sp.eye(nx)) + sp.kron(sp.eye(n + 1, k=-1),
                                                           sp.csc_matrix(self.model.A))
        bu = sp.kron(sp.vstack([sp.csc_matrix((1, n)), sp.eye(n)]),
                     sp.csc_matrix(self.model.B))  # fmt: skip
        rows = [sp.hstack([ax, bu] + ([sp.csc_matrix((n_x, ns))] if ns else []))]
        lo = [np.zeros(n_x)]
        hi = [np.zeros(n_x)]
        # input box
        rows.append(sp.hstack([sp.csc_matrix((n_u, n_x)), sp.eye(n_u)]
                              + ([sp.csc_matrix((n_u, ns))] if ns else [])))  # fmt: skip
        amax = self.spec.a_max_m_s2
        lo.append(np.full(n_u, -amax))
        hi.append(np.full(n_u, amax))
        self._row_u = n_x
        if ns:
            g = sp.csc_matrix(self.model.tilt_rows)
            sel = sp.hstack([sp.csc_matrix((n, 1)), sp.eye(n)])  # stages 1..N
            gx = sp.kron(sel, g)
            ones = sp.kron(sp.eye(n), sp.csc_matrix(np.ones((4, 1))))
            z_u = sp.csc_matrix((4 * n, n_u))
            rows.append(sp.hstack([gx, z_u, -ones]))  # G x - s <= hi
            lo.append(np.full(4 * n, -np.inf))
            hi.append(np.tile(self._tilt_hi, n))
            rows.append(sp.hstack([gx, z_u, ones]))  # G x + s >= lo
            lo.append(np.tile(self._tilt_lo, n))
            hi.append(np.full(4 * n, np.inf))
            rows.append(sp.hstack([sp.csc_matrix((ns, n_x + n_u)), sp.eye(ns)]))
            lo.append(np.zeros(ns))
            hi.append(np.full(ns, np.inf))
        a_con = sp.vstack(rows, format="csc")
        self.qp_P = sp.triu(p_cost, format="csc")
        self.qp_q = q_cost
        self.qp_A = a_con
        self._l0 = np.concatenate(lo)
        self._u0 = np.concatenate(hi)
        self.solver = osqp.OSQP()
        settings = dict(verbose=False, warm_starting=True, polishing=self.spec.polishing,
                        max_iter=self.spec.max_iter, eps_abs=self.spec.eps_abs,
                        eps_rel=self.spec.eps_rel, check_termination=10, rho=self.spec.rho,
                        adaptive_rho=self.spec.adaptive_rho)  # fmt: skip
        if self.spec.time_limit_s > 0:
            settings["time_limit"] = self.spec.time_limit_s
        self.solver.setup(self.qp_P, self.qp_q, self.qp_A, self._l0.copy(), self._u0.copy(),
                          **settings)  # fmt: skip
        self._nz = nz

    # ---- run
    def reset(self, context=None) -> None:
        """Back to before tick 0 (observer, commitments, statistics). ``context``: the
        run's :class:`~slungload.sim.context.RunContext` or None; the object is built for
        its scenario, so a run with another tick, link delay or payload-control law than
        it predicts with is a ParameterError."""
        if context is not None:
            self._check_context(context)
        self._x = np.zeros(self._nx)  # posterior estimate of the prediction state
        self._u_prev = np.zeros(N_INPUTS)
        self._sp_hist: deque = deque(maxlen=self.delay_ticks + 1)
        self._committed: dict[int, np.ndarray | None] = dict.fromkeys(
            range(self.delay_ticks), np.zeros(2))
        self._k = -1  # the last tick stepped
        self.stats = MPCStats()
        self.last_solution = None
        self.last_status = ""
        self._prime()

    def _check_context(self, context) -> None:
        if abs(context.dt_s - self.dt_s) > 1e-12:
            raise ParameterError(f"PayloadMPC: built for a tick of {self.dt_s} s, the run "
                                 f"ticks at {context.dt_s} s")  # fmt: skip
        if context.delay_ticks != self.delay_ticks:
            raise ParameterError(f"PayloadMPC: built for a link delay of {self.delay_ticks} "
                                 f"ticks, the run has {context.delay_ticks}")  # fmt: skip
        if context.pc_law != "paper":
            raise ParameterError(f"PayloadMPC predicts with pc_law 'paper' (a_PC added to "
                                 f"Eq. 43), the run has {context.pc_law!r}")  # fmt: skip

    def _prime(self) -> None:
        """Pre-flight: solve once at the hover with a generous iteration limit, so that the
        first tick is warm-started like every other (not counted in the statistics)."""
        self.solver.update_settings(max_iter=max(20 * self.spec.max_iter, 4000))
        self.solve(np.zeros(self._nx), [np.zeros(2)] * self.delay_ticks)
        self.solver.update_settings(max_iter=self.spec.max_iter)

    @property
    def fallback_count(self) -> int:
        return len(self.stats.fallback_ticks)

    @property
    def state_estimate(self) -> np.ndarray:
        """The observer's current prediction-model state (deviation coordinates)."""
        return self._x.copy()

    def solve(self, x0: np.ndarray, fixed_u2: list[np.ndarray] | None = None):
        """Solve the QP from the prediction state ``x0`` (agent 2's first d increments
        held at ``fixed_u2``). Returns (u plan (N, 4), status, OSQP result)."""
        lo, hi = self._l0.copy(), self._u0.copy()
        nx, nu = self._nx, self._nu
        lo[:nx] = -x0
        hi[:nx] = -x0
        for j, v in enumerate(fixed_u2 or []):
            i = self._row_u + j * nu + 2
            lo[i:i + 2] = v
            hi[i:i + 2] = v
        self.solver.update(l=lo, u=hi)
        if self.last_solution is not None:
            z = self.last_solution
            parts = [z[:self._ix_u].reshape(-1, nx), z[self._ix_u:self._ix_s].reshape(-1, nu),
                     z[self._ix_s:].reshape(-1, 1)]
            shifted = np.concatenate([np.vstack([q[1:], q[-1:]]).ravel() if q.size else
                                      q.ravel() for q in parts])  # fmt: skip
            shifted[:nx] = x0
            self.solver.warm_start(x=shifted)
        res = self.solver.solve(raise_error=False)
        status = str(res.info.status)
        plan = None
        if status == _SOLVED and res.x is not None and np.all(np.isfinite(res.x)):
            self.last_solution = np.array(res.x)
            plan = self.last_solution[self._ix_u:self._ix_s].reshape(self._n, nu)
        else:
            self.last_solution = None
        return plan, status, res

    def _pd(self, x_hat, r1, r2) -> np.ndarray:
        return np.asarray(payload_pd(x_hat[0], x_hat[1], r1, r2, self.k_p, self.k_d), float)

    def step(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One tick of the payload-controller protocol (:mod:`slungload.control.interface`).

        ``inputs``: ``t_s`` (s; the tick k = round(t_s / dt), which must be the one after
        the last, from 0 after :meth:`reset`), agent 1's ``x_hat_1`` (rad, rad/s),
        ``r1_1``, ``r2_1`` and agent 2's ``x_hat_2``, ``r2_2``, ``r1_2`` (NED m), the set
        points ``r_sp_1``, ``r_sp_2`` (NED m) and ``v_sp`` (NED m/s); ``r_ref``, ``v_ref``
        are not used. Returns ``a_pc_1``, ``a_pc_2`` (3,), NED m/s^2, vertical 0: agent
        1's first stage of this tick's plan, agent 2's share planned d ticks earlier."""
        t0 = time.perf_counter()
        t_s = float(np.asarray(inputs["t_s"], float).reshape(-1)[0])
        k = round(t_s / self.dt_s)
        if k != self._k + 1:
            raise ParameterError(f"PayloadMPC: t_s = {t_s!r} s is tick {k}, after tick "
                                 f"{self._k}: it steps every tick in order from tick 0 "
                                 "(reset() to start again)")  # fmt: skip
        self._k = k
        setpoints = (np.asarray(inputs["r_sp_1"], float), np.asarray(inputs["r_sp_2"], float),
                     np.asarray(inputs["v_sp"], float))  # fmt: skip
        a1 = self._agent1(k, t_s, np.asarray(inputs["x_hat_1"], float),
                          np.asarray(inputs["r1_1"], float), np.asarray(inputs["r2_1"], float),
                          setpoints)  # fmt: skip
        a2 = self._agent2(k, np.asarray(inputs["x_hat_2"], float),
                          np.asarray(inputs["r2_2"], float), np.asarray(inputs["r1_2"], float))
        self.stats.u_applied.append(np.concatenate([a1, a2]))
        self.stats.call_s.append(time.perf_counter() - t0)
        return {"a_pc_1": np.array([a1[0], a1[1], 0.0]), "a_pc_2": np.array([a2[0], a2[1], 0.0])}

    def _agent1(self, k: int, t_s: float, x_hat, r1, r2_rx, setpoints) -> np.ndarray:
        """Agent 1's share at tick k: observer update, QP, agent 2's commitment for tick
        k + d. Returns a_PC,1 horizontal (2,), m/s^2."""
        d = self.delay_ticks
        r1_sp, r2_sp, _ = setpoints
        self._sp_hist.append(r2_sp)
        r2_sp_then = self._sp_hist[0]
        # observer: predict with last tick's increments, update with this tick's data
        x_pred = self.model.A @ self._x + self.model.B @ self._u_prev if k else self._x
        z = np.concatenate([r1 - r1_sp, r2_rx - r2_sp_then, x_hat])
        if k < d:  # agent 2's position not yet through the link: hold the set point
            z[3:6] = self.observer_c[3:6] @ x_pred
        x_post = x_pred + self.observer_gain @ (z - self.observer_c @ x_pred)
        x_post[6], x_post[13] = x_hat  # the estimator's swing estimate, as it is
        self._x = x_post
        fixed = [self._committed.get(k + j) for j in range(d)]
        pd_now = self._pd(x_hat, r1, r2_rx)
        fixed_vals = [pd_now[0:2] if v is None else v for v in fixed]
        plan, status, res = self.solve(x_post, fixed_vals)
        self.last_status = status
        amax = self.spec.a_max_m_s2
        if plan is None:
            self.stats.fallback_ticks.append(k)
            LOGGER.warning("payload MPC: OSQP status %r at tick %d (t = %.2f s, %d "
                           "iterations): Eq. 47 this tick (fallback %d)", status, k, t_s,
                           res.info.iter, self.fallback_count)  # fmt: skip
            a1 = pd_now[0:2]
            self._committed[k + d] = None
            slack = math.nan
        else:
            self.stats.bound_violation.append(float(max(np.max(np.abs(plan)) - amax, 0.0)))
            a1 = np.clip(plan[0, 0:2], -amax, amax)
            self._committed[k + d] = np.clip(plan[d, 2:4], -amax, amax)
            slack = (float(np.max(self.last_solution[self._ix_s:]))
                     if self._nz > self._ix_s else 0.0)  # fmt: skip
        a2_now = self._committed.get(k)
        a2_model = pd_now[0:2] if a2_now is None else a2_now
        self._u_prev = np.concatenate([a1, a2_model])
        self.stats.solve_s.append(float(res.info.solve_time))
        self.stats.iterations.append(int(res.info.iter))
        self.stats.status.append(status)
        self.stats.slack_m_s2.append(slack)
        return a1

    def _agent2(self, k: int, x_hat_rx, r2, r1_rx) -> np.ndarray:
        """Agent 2's share at tick k: the increment committed d ticks earlier, or Eq. 47
        on agent 2's own estimate and data if that tick fell back. (2,), m/s^2."""
        a2 = self._committed.pop(k, None)
        if a2 is None:  # fallback: Eq. 47 on agent 2's own estimate
            a2 = self._pd(x_hat_rx, r1_rx, r2)[0:2]
        return a2


# --------------------------------------------------------------------------- factory
def _local_gravity(scenario) -> float:
    env = scenario.system.environment
    height = env.ground_altitude_m - float(scenario.initial.r1_ned_m[2])
    return float(wgs84_gravity_m_s2(math.radians(env.latitude_deg), height))


def linear_model_for(scenario) -> LinearModel:
    """The flight computer's point-mass linearisation for ``scenario`` (the filter's
    payload mass and cable length, local gravity, the scenario's tick), as the runner
    builds it."""
    est = scenario.estimation
    sysp = scenario.system
    m_l = est.payload_mass_kg if est.payload_mass_kg is not None else est.payload_mass_prior_kg
    if m_l is None:  # the flight software never reads the true mass (system.payload)
        raise ParameterError("the MPC needs estimation.payload_mass_kg or "
                             "estimation.payload_mass_prior_kg")
    params = PointMassParams(vehicle_mass_kg=sysp.vehicle.mass_kg, payload_mass_kg=m_l,
                             cable_length_m=(scenario.system.cable.length_m
                                             if est.cable_length_m is None
                                             else est.cable_length_m),
                             g_m_s2=_local_gravity(scenario))  # fmt: skip
    gamma_bar = tuple(scenario.formation.gamma_bar_m)
    r1 = np.asarray(scenario.reference.position(0.0)) + scenario.formation.offset_m(1)
    return linearize(params, Formation(gamma_bar_m=gamma_bar, r1_ned_m=tuple(r1.tolist())),
                     scenario.sensors.dt_s)  # fmt: skip


def make_mpc(scenario, spec: MPCSpec | None = None, *,
             gains: CascadeGains | None = None) -> PayloadMPC:  # fmt: skip
    """A :class:`PayloadMPC` for ``scenario``: its formation, link delay, Eq. 47 gains
    (fallback) and sensor noise; ``spec`` default ``scenario.mpc`` when the scenario has
    that field, else :class:`MPCSpec`'s defaults. ``gains``: the cascade's, as passed to
    ``run_scenario`` (default :class:`CascadeGains`)."""
    if spec is None:
        spec = getattr(scenario, "mpc", None) or MPCSpec()
    sens = scenario.sensors
    sigma = (sens.sigma_pos_xy_m, sens.sigma_pos_z_m) if sens.enabled else (1e-3, 1e-3)
    pc = scenario.payload_control
    return PayloadMPC(linear_model_for(scenario), spec, gains=gains,
                      delay_ticks=sens.delay_samples, k_p=pc.k_p_m_rad_s2, k_d=pc.k_d_m_rad_s,
                      sigma_pos_m=(max(sigma[0], 1e-3), max(sigma[1], 1e-3)))  # fmt: skip


def make_payload_controller(name: str, scenario, **kwargs):
    """Superseded by the registry (:func:`slungload.sim.registry.lookup`, names ``"pd"``,
    ``"mpc"``, ...); kept while :mod:`slungload.studies.compare` and
    :mod:`slungload.studies.campaign` still call it.

    ``"off"``: None (run with ``payload_control=False``); ``"pd"``: the registry's Eq. 47
    entry (:data:`~slungload.control.payload_pd.PD_PLUGIN`, the scenario's gains);
    ``"mpc"``: a fresh :class:`PayloadMPC` (one per run: it keeps state) from
    :func:`make_mpc` (``kwargs`` go there). Each is a valid ``payload_controller`` of
    ``run_scenario``."""
    if name == "off":
        return None
    if name == "pd":
        return PD_PLUGIN
    if name == "mpc":
        return make_mpc(scenario, **kwargs)
    raise ParameterError(f"payload controller = {name!r}: must be one of "
                         f"{', '.join(PAYLOAD_CONTROLLERS)}")
