"""A payload MPC whose horizon covers the swing: condensed, move-blocked QP on OSQP.

What it plans. Every ``solve_every_ticks`` ticks (default 20: 5 Hz) the MPC plans the
two agents' horizontal payload-control accelerations u = [a_1x, a_1y, a_2x, a_2y] (NED
m/s^2) over ``horizon_s`` (default 10 s, beyond one closed-loop swing period of about
8.5 s), piecewise constant over ``n_blocks`` blocks (move blocking: the first block is
the solve period, the others grow linearly to fill the horizon). The prediction model
(:class:`PredictionModel`, built by :mod:`slungload.sim.mpc_prediction` from the
Jacobian of the flight software's own tick) is the whole linearised closed loop, so the
MPC knows what the cascades, delays and set-point generators do with what it sends.

Two modes (``MPCSpec.mode``):

- ``"transport"``: the MPC plans the reference point's transfer itself. It needs the
  ``feedforward`` PC law (a_PC enters each agent's set-point generator): u is the set
  point's acceleration, and each tick the agent sends the a_PC that makes its generator's
  set point land exactly on the planned one (a_PC = (r_plan - r_sp) / dt^2, r_sp being
  where the generator would go this tick without payload control), which cancels the
  generator's own pull towards the reference. The target is the scenario's reference
  trajectory r_r(t) over the horizon (known in advance) plus the set point's present
  offset from it, closed at the fastest rate ``mpc.transport.closing_accel_m_s2`` and the
  speed limit allow (a feasible target: the QP trades time against swing instead of
  saturating); the
  set-point speed is bounded by the generator's speed limit.
- ``"regulate"``: the set points are the flight software's; the MPC damps the swing
  about them (either law). The target is the set-point generator's path extrapolated at
  its present velocity.

QP (condensed: the states are eliminated, variables are the 4 n_blocks block values and
one slack per swing point). Cost, on points every ``point_every_s`` over the horizon
(Bryson scales, per tick): zeta, zeta_dot; each vehicle's horizontal offset from the
target plus its formation offset; the formation error (r1 - r2) - gamma_bar; the vehicles'
and set points' velocity error; the set points' offset (transport); the inputs. The swing
constraint |zeta| <= zeta_max is soft with an exact L1 penalty (slacks in deg,
``zeta_slack_weight`` per deg and point, far above the cost's gradient, so the slack is
zero whenever the constraint can be met); the vehicles' tilt (the thrust axis's
horizontal components, |.| <= sin(tilt_max)) and the input box |u| <= a_max are hard, and
in transport the set points' speed per axis is held below the generator's limit (and its
norm clipped to it when applied), every ``hard_every_s``. OSQP is set up once per run;
each solve updates q, l and u only (precomputed affine maps of the state and the
target) and warm-starts from the last plan shifted by one solve period. A solve ends
when its primal and dual residuals meet ``eps_abs`` and ``eps_rel`` (checked every fifth
iteration; OSQP's duality-gap test is off), or at its
budget of ``swing_max_iter`` ADMM iterations (default 100, about 1 ms); an iterate that
reaches it is used all the same (the box is clipped) and counted in
:attr:`SwingMPC.inexact_ticks`.

State. The deviation of the whole loop state from the model's fixed point is estimated by
a steady-state Kalman filter run at the solve rate on the model's N-tick map, measuring
agent 1's position, agent 2's as received (t_d late), the swing estimate and both
generators' states (known exactly: the MPC reads r_sp and knows what it added). The
horizontal position is carried in absolute coordinates (the windless linearisation does
not depend on it).

Wind (offset-free). The model is linearised without wind; the observer adds one constant
state (:func:`with_wind_load`): a horizontal acceleration of the payload across the
formation line (a steady drag), whose equilibrium hangs the payload at the drag angle
atan(a / g) about y_H. The prediction runs about that equilibrium, and the swing the cost
weighs and ``zeta_max_deg`` limits is the swing about it: the total angle less the steady
drag angle, which no controller can remove (a limit on the total angle below it would be
infeasible in that wind). The closed loop's total |zeta| may thus exceed ``zeta_max_deg``
by the drag angle. The load along the line is left out: the vehicles' position loops take
it with no steady angle, so the measurements cannot tell it apart.

Agent 2's share travels on the t_d link: agent 2 applies at tick k the block planned at
the last solve at or before k - d, and each plan holds agent 2's first d ticks at what was
already sent. A failed solve (infeasible, or no finite iterate) keeps the previous plan's
next block, counted (:attr:`SwingMPC.fallback_count`) and logged (logger
``slungload.control.swing_mpc``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from functools import partial
from types import SimpleNamespace

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from slungload.control.closing import fastest_closing
from slungload.control.interface import PAYLOAD_CONTROL_INPUTS
from slungload.control.mpc_codegen import EmbeddedQP, compile_embedded, embedded_settings_problem
from slungload.control.mpc_component import MPC_STATE, mpc_component
from slungload.control.payload_mpc import MPCSpec, MPCStats
from slungload.core.cache import BoundedCache
from slungload.core.plugin import Plugin
from slungload.params import ParameterError

__all__ = ["PredictionModel", "QPSolve", "SwingMPC", "block_lengths", "with_wind_load",
           "set_point_speed_limit", "MPC_PLUGIN", "TRANSPORT_PLUGIN", "PYTHON_MPC_PLUGIN"]

LOGGER = logging.getLogger(__name__)
_SOLVED = "solved"
_STRUCTURES: BoundedCache = BoundedCache("swing-MPC QP structures", 8)
"""(id(model), spec, speed limit, noise) -> the model, the QP's and observer's matrices:
runs of one model share them (building them takes about a second)."""
_EMBEDDED: BoundedCache = BoundedCache("swing-MPC embedded solvers", 8)
"""The same key as :data:`_STRUCTURES` -> (the model, the QP's compiled embedded OSQP
(:mod:`slungload.control.mpc_codegen`; generating its sources takes a while))."""
_N_INPUTS, _N_STATE = PAYLOAD_CONTROL_INPUTS.size, MPC_STATE.size
_USABLE = (_SOLVED, "solved inaccurate", "maximum iterations reached")
"""OSQP statuses whose iterate is used: a fixed iteration budget per solve (the box is
clipped; the swing and tilt rows may then hold only to the iterate's accuracy)."""


@dataclass(frozen=True)
class PredictionModel:
    """The linearised closed-loop tick x+ = A x + B u (deviations from the fixed point).

    Attributes
    ----------
    A, B : (n, n), (n, 4); u = [a_pc_1x, a_pc_1y, a_pc_2x, a_pc_2y], NED m/s^2
    rows : output name -> (k, n) rows: ``zeta`` ([zeta rad, zeta_dot rad/s]), ``r1``,
        ``r2`` (NED m), ``v1``, ``v2`` (NED m/s), ``tilt1``, ``tilt2`` (the thrust axis's
        north and east components), ``sp1_r``, ``sp2_r``, ``sp1_v``, ``sp2_v`` (each
        agent's set-point generator state, NED m, m/s, without the formation offset)
    values : the same outputs at the fixed point
    dt_s : tick, s; delay_ticks : the link delay t_d / dt
    law : ``"paper"`` or ``"feedforward"``
    origin_ned_m : the hover point of the linearisation (NED m; horizontal 0)
    offsets_ned_m : agent -> d_bar_i (NED m)
    gamma_bar_m : r1 - r2 desired (NED m)
    n_load : how many of the last states are constant loads (:func:`with_wind_load`)
    """

    A: np.ndarray
    B: np.ndarray
    rows: dict
    values: dict
    dt_s: float
    delay_ticks: int
    law: str
    origin_ned_m: np.ndarray
    offsets_ned_m: dict
    gamma_bar_m: np.ndarray
    n_load: int = 0

    @property
    def n_states(self) -> int:
        return self.A.shape[0]


DISTURBANCE_SIGMA_M_S2 = 0.005
"""Random-walk step of the wind-load state per second, m/s^2 / sqrt(s): slow against the
swing (the estimate settles in about 10 s, beyond a swing period, so a swing is not taken
for a load)."""


def with_wind_load(model: PredictionModel) -> PredictionModel:
    """``model`` with one more state, constant: the payload's horizontal acceleration
    across the formation line (along x_H, NED m/s^2), the part of a steady wind's drag that
    tilts the cable about y_H. x+ = A x + e w (w the load, a velocity kick of w dt per
    tick on the payload); ``zeta`` becomes the swing about the load's equilibrium (the
    total angle less its steady drag angle, ``zeta_total`` the total). The load along the
    line is left out: the vehicles' position loops take it at no steady angle, so it is
    not observable from the measured positions and swing."""
    n, dt = model.n_states, model.dt_s
    gb = np.asarray(model.gamma_bar_m, float)
    x_h = np.array([gb[1], -gb[0]]) / math.hypot(gb[0], gb[1])
    vl = model.rows["vl"][0:2]  # (2, n) unit rows on the payload's velocity
    e = dt * (vl.T @ np.linalg.solve(vl @ vl.T, x_h))
    a = np.block([[model.A, e[:, None]], [np.zeros((1, n)), np.ones((1, 1))]])
    b = np.vstack([model.B, np.zeros((1, model.B.shape[1]))])
    rows = {k: np.hstack([v, np.zeros((v.shape[0], 1))]) for k, v in model.rows.items()}
    # the steady swing under a unit load: (A - I) x + e = 0 (the translations that solve
    # it too move everything together and leave zeta alone)
    x_ss = np.linalg.lstsq(model.A - np.eye(n), -e, rcond=None)[0]
    gain = float(model.rows["zeta"][0] @ x_ss)  # rad per m/s^2, about 1/g
    rows["zeta_total"] = rows["zeta"].copy()
    rows["zeta"] = rows["zeta"].copy()
    rows["zeta"][0, n] = -gain
    values = dict(model.values, zeta_total=model.values["zeta"])
    return PredictionModel(A=a, B=b, rows=rows, values=values, dt_s=dt,
                           delay_ticks=model.delay_ticks, law=model.law,
                           origin_ned_m=model.origin_ned_m, offsets_ned_m=model.offsets_ned_m,
                           gamma_bar_m=model.gamma_bar_m, n_load=1)  # fmt: skip


_LOADED_MODELS: BoundedCache = BoundedCache("swing-MPC models with the wind load", 8)


def _with_wind_load_cached(model: PredictionModel) -> PredictionModel:
    """:func:`with_wind_load` of ``model``, kept per model (its steady-state solve takes
    about half a second)."""
    hit = _LOADED_MODELS.get(id(model))
    if hit is None or hit[0] is not model:
        hit = _LOADED_MODELS.put(id(model), (model, with_wind_load(model)))
    return hit[1]


@dataclass(frozen=True)
class QPSolve:
    """One QP solve: the solution ``x`` (None when there is none), OSQP's ``iterations``
    and ``status``, and ``solve_time_s`` (Python OSQP's own ADMM time; the embedded
    solver's: the whole call, vector update and warm start included)."""

    x: np.ndarray | None
    iterations: int
    status: str
    solve_time_s: float

    @property
    def info(self) -> SimpleNamespace:
        """The fields as OSQP's Python result names them (``iter``, ``status``,
        ``solve_time``), for code written against it."""
        return SimpleNamespace(iter=self.iterations, status=self.status,
                               solve_time=self.solve_time_s)


def set_point_speed_limit(spec: MPCSpec, smoother) -> float:
    """The set points' speed bound of the MPC's plan (m/s): in transport just below the
    generator's limit (never into its own clip), else inf."""
    speed = math.inf
    if spec.mode == "transport" and smoother is not None:
        speed = float(smoother.speed_xy_max_m_s)
    return speed * (1.0 - 1e-6)


def block_lengths(horizon_ticks: int, n_blocks: int, first: int) -> list[int]:
    """Move-blocking lengths in ticks: ``first``, then n_blocks - 1 blocks growing
    linearly (1, 2, 3, ... parts) to fill ``horizon_ticks``."""
    rest = horizon_ticks - first
    if n_blocks < 2 or rest < n_blocks - 1:
        raise ParameterError(f"horizon of {horizon_ticks} ticks cannot hold {n_blocks} blocks "
                             f"after a first one of {first}")  # fmt: skip
    w = np.arange(1, n_blocks, dtype=float)
    cuts = np.round(np.cumsum(w) / w.sum() * rest).astype(int)
    lengths = np.diff(np.concatenate([[0], cuts]))
    lengths = np.maximum(lengths, 1)
    lengths[-1] += rest - lengths.sum()
    return [int(first)] + [int(v) for v in lengths]


class SwingMPC:
    """The long-horizon payload MPC (module docstring), a plain-Python payload controller
    (:class:`~slungload.control.interface.PayloadController`).

    The compiled engine runs the ticks between solves in C (:mod:`.mpc_component`) and
    calls :meth:`solve_at` at the solve ticks; :meth:`step` is the whole MPC in Python.

    Parameters
    ----------
    model : :class:`PredictionModel`
    spec : :class:`~slungload.control.payload_mpc.MPCSpec` (``mode`` ``"transport"`` or
        ``"regulate"``)
    scenario : the run's scenario (reference trajectory, initial set point, sensor noise)
    smoother : the set-point generator's settings (speed limit in transport), or None
    solver : ``"python"`` (OSQP's Python interface, the default) or ``"embedded"`` (the
        QP's OSQP embedded C, :mod:`slungload.control.mpc_codegen`: same settings and
        iterations, solutions within 1e-6; no polishing, no time limit)
    """

    def __init__(self, model: PredictionModel, spec: MPCSpec, *, scenario,
                 smoother=None, solver: str = "python") -> None:  # fmt: skip
        if solver not in ("python", "embedded"):
            raise ParameterError(f"SwingMPC solver = {solver!r}: must be 'python' or "
                                 "'embedded'")  # fmt: skip
        if solver == "embedded" and (why := embedded_settings_problem(spec)) is not None:
            raise ParameterError(why)
        self.solver_kind = solver
        self._embedded: EmbeddedQP | None = None
        if spec.mode not in ("transport", "regulate"):
            raise ParameterError(f"mpc.mode = {spec.mode!r}: SwingMPC runs 'transport' or "
                                 "'regulate'")  # fmt: skip
        if spec.mode == "transport" and model.law != "feedforward":
            raise ParameterError("mpc.mode = 'transport' plans the set points through the "
                                 "set-point generators: run it with pc_law 'feedforward' "
                                 f"(the run has {model.law!r})")  # fmt: skip
        self.base_model = model
        model = model if model.n_load else _with_wind_load_cached(model)
        self.model, self.spec, self.scenario = model, spec, scenario
        self.dt_s, self.delay_ticks = model.dt_s, model.delay_ticks
        self._ff = model.law == "feedforward"
        self._transport = spec.mode == "transport"
        self.every = int(spec.solve_every_ticks)
        self.horizon_ticks = int(round(spec.horizon_s / self.dt_s))
        if self.every <= self.delay_ticks:
            raise ParameterError(f"mpc.solve_every_ticks = {self.every}: must exceed the link "
                                 f"delay of {self.delay_ticks} ticks")  # fmt: skip
        self.blocks = block_lengths(self.horizon_ticks, spec.n_blocks, self.every)
        self.starts = np.concatenate([[0], np.cumsum(self.blocks)[:-1]]).astype(int)
        step = max(1, int(round(spec.point_every_s / self.dt_s)))
        self.points = np.arange(step, self.horizon_ticks + 1, step)
        self._tau_list = [float(v) for v in self.points * self.dt_s]
        self.speed_limit_m_s = set_point_speed_limit(spec, smoother)
        self._offsets = {i: np.asarray(model.offsets_ned_m[i], float) for i in (1, 2)}
        sens = scenario.sensors
        self._sigma_pos = max(sens.sigma_pos_xy_m if sens.enabled else 1e-3, 1e-3)
        key = (id(self.base_model), spec.model_dump_json(), self.speed_limit_m_s,
               self._sigma_pos)  # fmt: skip
        self._key = key
        hit = _STRUCTURES.get(key)
        if hit is not None and hit[0] is self.base_model:
            self.__dict__.update(hit[1])
        else:
            before = set(self.__dict__)
            self._responses()
            self._build_qp()
            self._observer()
            self._affine_maps()
            _STRUCTURES.put(key, (self.base_model, {k: v for k, v in self.__dict__.items()
                                                    if k not in before}))  # fmt: skip
        self.reset()

    # ---- construction
    def _outputs(self, names) -> np.ndarray:
        return np.vstack([self.model.rows[n] for n in names])

    def _responses(self) -> None:
        """Step responses of every output to each input channel, and the free responses
        C A^t at the points."""
        a, b = self.model.A, self.model.B
        names = ["zeta", "r1", "r2", "v1", "v2", "tilt1", "tilt2", "sp1_r", "sp2_r", "sp1_v",
                 "sp2_v"]  # fmt: skip
        self._names = names
        c = self._outputs(names)
        sizes = [self.model.rows[n].shape[0] for n in names]
        self._out_slices = {}
        o = 0
        for n, k in zip(names, sizes, strict=True):
            self._out_slices[n] = slice(o, o + k)
            o += k
        self._c = c
        self._values = np.concatenate([self.model.values[n] for n in names])
        h = self.horizon_ticks + self.delay_ticks + 1
        z = np.zeros((a.shape[0], b.shape[1]))
        steps = np.zeros((h + 1, c.shape[0], b.shape[1]))  # S(tau): step held from tick 0
        for t in range(1, h + 1):
            z = a @ z + b
            steps[t] = c @ z
        self._steps = steps
        free = []
        ap = np.eye(a.shape[0])
        last = 0
        for t in self.points:
            ap = np.linalg.matrix_power(a, int(t - last)) @ ap
            last = t
            free.append(c @ ap)
        self._free = np.ascontiguousarray(np.concatenate(free))  # (n_points m, n)

    def _s(self, tau) -> np.ndarray:
        tau = np.clip(np.asarray(tau, int), 0, self._steps.shape[0] - 1)
        return self._steps[tau]

    def _gamma(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_points, m, 4 nb) response to the blocks and (n_points, m, 2) to agent 2's
        fixed input over ticks [0, d)."""
        nb, d = len(self.blocks), self.delay_ticks
        gam = np.zeros((len(self.points), self._c.shape[0], 4 * nb))
        for j, (s0, ln) in enumerate(zip(self.starts, self.blocks, strict=True)):
            for p, t in enumerate(self.points):
                g = self._s(t - s0) - self._s(t - s0 - ln)
                gam[p, :, 4 * j : 4 * j + 2] = g[:, 0:2]
                g2 = self._s(t - s0 - d) - self._s(t - s0 - d - ln)
                gam[p, :, 4 * j + 2 : 4 * j + 4] = g2[:, 2:4]
        fixed = np.stack([(self._s(t) - self._s(t - d))[:, 2:4] for t in self.points])
        return gam, fixed

    def _cost_map(self) -> np.ndarray:
        """E (k, m): the weighted error rows per point, applied to the outputs; their
        weights' roots and what each row's target is."""
        sp_ = self.spec
        m = self._c.shape[0]
        sl = self._out_slices
        rows, roots, targets = [], [], []

        def add(weight, pairs, target):
            r = np.zeros(m)
            for name, comp, sign in pairs:
                r[sl[name].start + comp] += sign
            rows.append(r)
            roots.append(math.sqrt(weight))
            targets.append(target)

        add(1.0 / math.radians(sp_.zeta_scale_deg) ** 2, [("zeta", 0, 1.0)], ("zero",))
        add(1.0 / math.radians(sp_.zeta_dot_scale_deg_s) ** 2, [("zeta", 1, 1.0)], ("zero",))
        w_t = 1.0 / sp_.tracking_scale_m**2
        w_f = 1.0 / sp_.formation_scale_m**2
        w_v = 1.0 / sp_.velocity_scale_m_s**2
        for ax in (0, 1):
            for i in (1, 2):
                add(w_t, [(f"r{i}", ax, 1.0)], ("pos", self._offsets[i][ax], ax))
                add(w_v, [(f"v{i}", ax, 1.0)], ("vel", 0.0, ax))
                if sp_.mode == "transport":
                    add(w_t, [(f"sp{i}_r", ax, 1.0)], ("pos", 0.0, ax))
            add(w_f, [("r1", ax, 1.0), ("r2", ax, -1.0)],
                ("const", float(self.model.gamma_bar_m[ax]), ax))
        self._row_root = np.asarray(roots)
        kind = np.array([{"zero": 0, "pos": 1, "vel": 2, "const": 3}[t[0]] for t in targets])
        self._row_kind = kind
        self._row_add = np.array([t[1] if len(t) > 1 else 0.0 for t in targets])
        self._row_axis = np.array([t[2] if len(t) > 2 else 0 for t in targets])
        return self._row_root[:, None] * np.vstack(rows)

    def _build_qp(self) -> None:
        sp_ = self.spec
        gam, fixed = self._gamma()
        self._gam, self._fixed = gam, fixed
        nb, npnt = len(self.blocks), len(self.points)
        nu = 4 * nb
        e = self._cost_map()
        self._e = e
        dt_w = sp_.point_every_s / self.dt_s  # ticks a point stands for
        self._w_point = np.full(npnt, dt_w)
        he = np.concatenate([math.sqrt(w) * e @ g for w, g in zip(self._w_point, gam,
                                                                   strict=True)])
        self._he = he
        r_u = np.repeat(np.asarray(self.blocks, float), 4) / sp_.accel_scale_m_s2**2
        p_u = he.T @ he + np.diag(r_u)
        n_s = npnt
        nz = nu + n_s
        self._nu, self._ns = nu, n_s
        p_full = np.zeros((nz, nz))
        p_full[:nu, :nu] = p_u
        p_full[nu:, nu:] = 10.0 * np.eye(n_s)  # slack in deg: 10 per deg^2 beside the L1 term
        sl = self._out_slices
        zeta_g = gam[:, sl["zeta"].start, :]  # (npnt, nu)
        rows = [np.hstack([np.eye(nu), np.zeros((nu, n_s))])]
        deg = math.radians(1.0)  # the slacks are in deg
        rows.append(np.hstack([zeta_g, -deg * np.eye(n_s)]))  # zeta - s <= zmax
        rows.append(np.hstack([zeta_g, deg * np.eye(n_s)]))  # zeta + s >= -zmax
        rows.append(np.hstack([np.zeros((n_s, nu)), np.eye(n_s)]))  # s >= 0
        every = max(1, int(round(sp_.hard_every_s / sp_.point_every_s)))
        tilt_pts = np.arange(every - 1, npnt, every)  # the hard rows' points
        self._tilt_pts = tilt_pts
        tilt_g = np.concatenate([gam[tilt_pts, sl[f"tilt{i}"], :] for i in (1, 2)], axis=1)
        rows.append(np.hstack([tilt_g.reshape(-1, nu), np.zeros((tilt_g.size // nu, n_s))]))
        if math.isfinite(self.speed_limit_m_s):
            v_g = np.concatenate([gam[tilt_pts][:, sl[f"sp{i}_v"].start + np.arange(2), :]
                                  for i in (1, 2)], axis=1)  # fmt: skip
            rows.append(np.hstack([v_g.reshape(-1, nu), np.zeros((v_g.size // nu, n_s))]))
        a_con = np.vstack(rows)
        self.qp_P = sp.triu(sp.csc_matrix(p_full), format="csc")
        self.qp_A = sp.csc_matrix(a_con)
        self._n_rows = a_con.shape[0]
        self._dense_P, self._dense_A = p_full, a_con

    @property
    def solver(self) -> osqp.OSQP:
        """OSQP's Python solver of the QP, fresh for each run: set up on its first use
        after :meth:`reset` (a run on the compiled solve tick with its library already
        built never uses it)."""
        if self._solver is None:
            self._setup_solver()
        return self._solver

    def _setup_solver(self) -> None:
        sp_ = self.spec
        nz, npnt = self._nu + self._ns, len(self.points)
        self._solver = osqp.OSQP()
        # Termination on the primal and dual residuals alone: OSQP 1.x's extra duality-gap
        # test kept warm-started solves going a third longer (Case 2: 8,890 iterations
        # against 5,780), for plans that differ within the tolerances (the same Case 2
        # t_m; on a moving reference the formation trails it by some 0.15 m more, and on
        # one at the set points' speed limit with no wind it can fall metres behind as the
        # solves stay at the budget: docs/beyond-the-paper.md).
        settings = dict(verbose=False, warm_starting=True, polishing=sp_.polishing,
                        max_iter=sp_.swing_max_iter, eps_abs=sp_.eps_abs, eps_rel=sp_.eps_rel,
                        check_termination=5, check_dualgap=False, rho=0.1,
                        adaptive_rho=True)
        if sp_.time_limit_s > 0:
            settings["time_limit"] = sp_.time_limit_s
        q0 = np.zeros(nz)
        lo, hi = self._bounds(np.zeros((npnt, self._c.shape[0])))
        self._solver.setup(self.qp_P, q0, self.qp_A, lo, hi, **settings)

    def _affine_maps(self) -> None:
        """The QP's q (inputs part) and bounds as affine maps of (x0, agent 2's fixed input,
        the target path), so a solve costs a few small products (the slow forms,
        :meth:`free_response`, :meth:`_err0`, :meth:`_bounds`, are their reference)."""
        npnt, m = len(self.points), self._c.shape[0]
        k = self._e.shape[0]
        free = self._free  # (npnt m, n)
        fixed = self._fixed.reshape(npnt * m, 2)
        vals = np.tile(self._values, npnt)
        sw = np.sqrt(self._w_point)
        e_big = np.kron(np.diag(sw), self._e)  # (npnt k, npnt m)
        he_t = self._he.T
        self._qx = he_t @ (e_big @ free)
        self._qu2 = he_t @ (e_big @ fixed)
        a_ref = np.zeros((npnt * k, 4 * npnt))
        c_ref = np.zeros(npnt * k)
        for p in range(npnt):
            for j in range(k):
                row, kind, ax = p * k + j, self._row_kind[j], self._row_axis[j]
                if kind == 1:
                    a_ref[row, 2 * p + ax] = 1.0
                if kind == 2:
                    a_ref[row, 2 * npnt + 2 * p + ax] = 1.0
                if kind in (1, 3):
                    c_ref[row] = self._row_add[j]
        d = np.kron(sw, self._row_root)
        self._qt = -he_t @ (d[:, None] * a_ref)
        self._q0 = he_t @ (e_big @ vals) - he_t @ (d * c_ref)
        sl = self._out_slices
        idx = [p * m + sl["zeta"].start for p in range(npnt)]
        for p in self._tilt_pts:
            idx += [p * m + sl[f"tilt{i}"].start + c for i in (1, 2) for c in (0, 1)]
        if math.isfinite(self.speed_limit_m_s):
            for p in self._tilt_pts:
                idx += [p * m + sl[f"sp{i}_v"].start + c for i in (1, 2) for c in (0, 1)]
        idx = np.asarray(idx)
        self._fb, self._fxb, self._vb = free[idx], fixed[idx], vals[idx]
        lo, hi = self._bounds(np.zeros((npnt, m)))
        self._lo_c, self._hi_c = lo, hi  # bounds at a zero free response
        nu, ns = self._nu, self._ns
        # rows that move with the free response: zeta (twice), then tilt and speed
        self._rows_dyn = np.concatenate([np.arange(nu, nu + 2 * ns),
                                         np.arange(nu + 3 * ns, self._n_rows)])
        self._sel_dyn = np.concatenate([np.arange(ns), np.arange(ns),
                                        np.arange(ns, idx.size)])  # fmt: skip
        mid = self.starts + 0.5 * np.asarray(self.blocks) + self.every
        self._shift_idx = np.clip(np.searchsorted(self.starts, mid, side="right") - 1, 0,
                                  len(self.blocks) - 1)  # fmt: skip

    def qp_vectors(self, x0, u2_fixed, target_r, target_v):
        """(q, l, u) of the QP (the fast affine form of :meth:`free_response`,
        :meth:`_err0`, :meth:`_bounds`)."""
        q = np.empty(self._nu + self._ns)
        t = np.concatenate([target_r.ravel(), target_v.ravel()])
        q[:self._nu] = self._qx @ x0 + self._qu2 @ u2_fixed + self._qt @ t + self._q0
        q[self._nu:] = self.spec.zeta_slack_weight
        y = self._fb @ x0 + self._fxb @ u2_fixed + self._vb
        shift = y[self._sel_dyn]
        lo, hi = self._lo_c.copy(), self._hi_c.copy()
        lo[self._rows_dyn] -= shift
        hi[self._rows_dyn] -= shift
        return q, lo, hi

    def _bounds(self, y_free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """l, u of the constraint rows given the outputs' free response (absolute)."""
        sp_ = self.spec
        sl = self._out_slices
        nu, n_s = self._nu, self._ns
        amax, zmax = sp_.a_max_m_s2, math.radians(sp_.zeta_max_deg)
        z = y_free[:, sl["zeta"].start]
        inf = np.full(n_s, np.inf)
        lo = [np.full(nu, -amax), -inf, -zmax - z, np.zeros(n_s)]
        hi = [np.full(nu, amax), zmax - z, inf, inf]
        smax = math.sin(math.radians(sp_.tilt_max_deg))
        tilt = np.concatenate([y_free[self._tilt_pts, sl[f"tilt{i}"]] for i in (1, 2)],
                              axis=1).ravel()  # fmt: skip
        lo.append(-smax - tilt)
        hi.append(smax - tilt)
        if math.isfinite(self.speed_limit_m_s):
            v = np.concatenate([y_free[self._tilt_pts][:, sl[f"sp{i}_v"].start + np.arange(2)]
                                for i in (1, 2)], axis=1).ravel()  # fmt: skip
            lo.append(-self.speed_limit_m_s - v)
            hi.append(self.speed_limit_m_s - v)
        return np.concatenate(lo), np.concatenate(hi)

    def _observer(self) -> None:
        """Steady-state Kalman gain on the solve-rate map x(k + N) = A^N x(k) + ..."""
        mdl = self.model
        n, N, d, dt = mdl.n_states, self.every, self.delay_ticks, self.dt_s
        a, b = mdl.A, mdl.B
        self._a_n = np.linalg.matrix_power(a, N)
        # input contributions over one solve period: agent 1 (N ticks), agent 2 [0,d), [d,N)
        pw = [np.eye(n)]
        for _ in range(N):
            pw.append(a @ pw[-1])
        def part(lo_, hi_, cols):  # noqa: E306
            return sum(pw[N - 1 - i] @ b[:, cols] for i in range(lo_, hi_))
        self._m1 = part(0, N, [0, 1])
        self._m2a = part(0, d, [2, 3]) if d else np.zeros((n, 2))
        self._m2b = part(d, N, [2, 3])
        rw = mdl.rows
        zt = rw.get("zeta_total", rw["zeta"])  # the swing sensed: the total angle
        c = np.vstack([rw["r1"], rw["r2"] - d * dt * rw["v2"],
                       zt[0:1] - d * dt * zt[1:2], zt[1:2],
                       rw["sp1_r"], rw["sp1_v"], rw["sp2_r"], rw["sp2_v"]])  # fmt: skip
        sig = self._sigma_pos
        rn = np.diag([sig**2] * 6 + [math.radians(0.05) ** 2, math.radians(0.2) ** 2]
                     + [1e-8] * 12)  # fmt: skip
        vel_rows = np.vstack([rw["v1"], rw["v2"]])
        # process noise: vehicle accelerations (through their velocity states) and a floor
        qn = N * (self.spec.sigma_accel_m_s2 * dt) ** 2 * (vel_rows.T @ vel_rows)
        qn += 1e-10 * np.eye(n)
        nl = mdl.n_load
        if nl:  # the loads walk slowly
            qn[n - nl:, n - nl:] += N * dt * DISTURBANCE_SIGMA_M_S2**2 * np.eye(nl)
        p = scipy.linalg.solve_discrete_are(self._a_n.T, c.T, qn, rn)
        self._obs_c = c
        self._obs_gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + rn)
        self._c_values = np.concatenate([
            mdl.values["r1"], mdl.values["r2"] - d * dt * mdl.values["v2"],
            mdl.values["zeta"][0:1] - d * dt * mdl.values["zeta"][1:2], mdl.values["zeta"][1:2],
            mdl.values["sp1_r"], mdl.values["sp1_v"], mdl.values["sp2_r"], mdl.values["sp2_v"]])

    # ---- run
    def reset(self, context=None) -> None:
        """Back to before tick 0. ``context``: the run's RunContext (checked: tick, delay,
        PC law) or None."""
        if context is not None:
            if abs(context.dt_s - self.dt_s) > 1e-12 or context.delay_ticks != self.delay_ticks:
                raise ParameterError("SwingMPC: built for another tick or link delay than the "
                                     "run's")  # fmt: skip
            if context.pc_law != self.model.law:
                raise ParameterError(f"SwingMPC predicts with pc_law {self.model.law!r}, the "
                                     f"run has {context.pc_law!r}")  # fmt: skip
        self._solver = None  # a fresh one on first use: a run never sees the last one's iterates
        self._no_path = np.zeros(2)
        self._bound = None  # the arrays the C solve tick reads
        if self.solver_kind == "embedded":
            hit = _EMBEDDED.get(self._key)
            if hit is None or hit[0] is not self.base_model:
                hit = _EMBEDDED.put(self._key, (self.base_model,
                                                compile_embedded(self.solver, mpc=self)))
            self._embedded = hit[1]
            self._embedded.reset()  # the generated state: the fresh solver's
            self._embedded.owner = self  # one run at a time per library (its state is C's)
        self._ref_r = self._ref_v = None
        if context is not None and self.spec.mode == "transport":
            self._reference_path(context.n_ticks)
        ini = self.scenario.initial
        r_mid0 = 0.5 * (np.asarray(ini.r1_ned_m, float) + np.asarray(ini.r2_ned_m, float))
        v_mid0 = 0.5 * (np.asarray(ini.v1_ned_m_s, float) + np.asarray(ini.v2_ned_m_s, float))
        self._x = None  # the observer starts at the first solve from the measurements
        self._sp_r = {i: tuple(r_mid0 + self._offsets[i]) for i in (1, 2)}  # after last tick
        self._sp_v = {i: tuple(v_mid0) for i in (1, 2)}
        self._u1 = np.zeros(2)  # agent 1's block in force (model input)
        self._u2_sent: dict[int, np.ndarray] = {}  # solve tick -> agent 2's block
        self._plan = np.zeros(4 * len(self.blocks))
        self._last_solve = None
        self._k = -1
        self.stats = MPCStats()
        self.last_status = ""
        self.last_solution = None
        self.inexact_ticks: list[int] = []  # solves whose iterate ran out of iterations
        self.swing_slack_deg: list[float] = []  # per solve: the plan's largest swing slack

    @property
    def every_ticks(self) -> int:
        """The solve period, ticks (the compiled engine calls :meth:`solve_at` so often)."""
        return self.every

    @property
    def fallback_count(self) -> int:
        return len(self.stats.fallback_ticks)

    def _u2_at(self, k: int) -> np.ndarray:
        """Agent 2's model input at tick k: the block sent by the last solve <= k - d."""
        if k < self.delay_ticks:
            return np.zeros(2)
        k0 = (k - self.delay_ticks) // self.every * self.every
        return self._u2_sent.get(k0, np.zeros(2))

    def _target(self, k: int, inputs) -> tuple[np.ndarray, np.ndarray]:
        """(n_points, 2) target midpoint positions and velocities, NED m, m/s."""
        if self.spec.mode == "transport":
            return self._transport_target(k)
        r0 = np.asarray(inputs["r_sp_1"], float)[0:2] - self._offsets[1][0:2]
        v0 = np.asarray(inputs["v_sp"], float)[0:2]
        tau = self.points * self.dt_s
        return r0 + tau[:, None] * v0, np.tile(v0, (len(tau), 1))

    def _reference_path(self, n_ticks: int) -> None:
        """r_r, v_r (horizontal, NED m, m/s) at ticks 0 .. n_ticks (+ a horizon)."""
        t = np.arange(n_ticks + self.horizon_ticks + 1) * self.dt_s
        ref = self.scenario.reference
        self._ref_r = np.ascontiguousarray(ref.position(t)[:, 0:2])  # rows for the C tick
        self._ref_v = np.ascontiguousarray(ref.velocity(t)[:, 0:2])

    def _transport_target(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The reference path r_r(t) plus the set point's present offset from it, closed
        along its direction at the fastest rate the limits allow
        (``mpc.transport.closing_accel_m_s2``, the set-point speed limit less the
        reference's speed): a feasible target, so the QP trades time against swing instead
        of saturating everywhere."""
        if self._ref_r is None or k + self.points[-1] >= len(self._ref_r):
            self._reference_path(k + self.points[-1] + 1)
        r_path, v_path = self._ref_r[k + self.points], self._ref_v[k + self.points]
        e0 = np.asarray(self._sp_r[1][0:2]) - self._offsets[1][0:2] - self._ref_r[k]
        ev = np.asarray(self._sp_v[1][0:2]) - self._ref_v[k]
        d0 = float(np.hypot(*e0))
        if d0 < 1e-6:
            return r_path, v_path
        n = e0 / d0
        acc = self.spec.transport.closing_accel_m_s2
        v_ref = float(np.max(np.hypot(v_path[:, 0], v_path[:, 1])))
        v_max = max(min(self.speed_limit_m_s, 1e3) - v_ref, 0.5)
        d, rt = fastest_closing(d0, min(float(ev @ n), 0.0), acc, v_max, self._tau_list)
        return r_path + d[:, None] * n, v_path + rt[:, None] * n

    def _measure(self, inputs) -> np.ndarray:
        return np.concatenate([
            np.asarray(inputs["r1_1"], float), np.asarray(inputs["r2_1"], float),
            np.asarray(inputs["x_hat_1"], float),
            np.asarray(self._sp_r[1]) - self._offsets[1], self._sp_v[1],
            np.asarray(self._sp_r[2]) - self._offsets[2], self._sp_v[2]])  # fmt: skip

    def _update_observer(self, k: int, inputs) -> np.ndarray:
        z = self._measure(inputs) - self._c_values
        if self._x is None:  # first solve: least squares on the measurements
            self._x = np.linalg.lstsq(self._obs_c, z, rcond=None)[0]
            self._x = self._x + self._obs_gain @ (z - self._obs_c @ self._x)
            return self._x
        N, d = self.every, self.delay_ticks
        k0 = k - N
        u2a = self._u2_at(k0)  # ticks [k0, k0 + d) of the last period
        u2b = self._u2_at(k0 + d)
        x_pred = self._a_n @ self._x + self._m1 @ self._u1 + self._m2a @ u2a + self._m2b @ u2b
        self._x = x_pred + self._obs_gain @ (z - self._obs_c @ x_pred)
        return self._x

    def free_response(self, x0: np.ndarray, u2_fixed: np.ndarray) -> np.ndarray:
        """(n_points, m) outputs at the points with all blocks zero (absolute values)."""
        y = (self._free @ x0).reshape(len(self.points), -1)
        return y + self._fixed @ u2_fixed + self._values

    def solve(self, x0: np.ndarray, u2_fixed: np.ndarray, target_r: np.ndarray,
              target_v: np.ndarray):  # fmt: skip
        """Solve the QP from the model state ``x0`` with agent 2's first d ticks at
        ``u2_fixed`` (2,) and the target path (n_points, 2). Returns (plan (nb, 4) or None,
        status, OSQP result)."""
        q, lo, hi = self.qp_vectors(x0, u2_fixed, target_r, target_v)
        return self._solve_vectors(q, lo, hi)

    def _solve_vectors(self, q, lo, hi):
        """The QP with these vectors, warm-started from the last plan: (plan, status,
        :class:`QPSolve`)."""
        warm = None if self.last_solution is None else self._shifted(self.last_solution)
        res = self.solve_qp(q, lo, hi, warm)
        return self._plan_of(res), res.status, res

    def _plan_of(self, res: QPSolve):
        """The plan (n_blocks, 4) of a usable solve, else None; keeps the solution for the
        next warm start."""
        plan = None
        if res.status in _USABLE and res.x is not None and np.all(np.isfinite(res.x)):
            plan = np.array(res.x[:self._nu]).reshape(-1, 4)
            self.last_solution = np.array(res.x)
        else:
            self.last_solution = None
        return plan

    def solve_qp(self, q, lo, hi, warm) -> QPSolve:
        """One solve of the QP with these vectors, the primal iterate warm-started from
        ``warm`` (None: the last solve's iterates as they are), on this MPC's solver."""
        if self._embedded is not None:
            t0 = time.perf_counter()
            x, iterations, status = self._embedded.solve(q, lo, hi, warm)
            return QPSolve(x, iterations, status, time.perf_counter() - t0)
        self.solver.update(q=q, l=lo, u=hi)
        if warm is not None:
            self.solver.warm_start(x=warm)
        res = self.solver.solve(raise_error=False)
        x = None if res.x is None else np.array(res.x)
        return QPSolve(x, int(res.info.iter), str(res.info.status), float(res.info.solve_time))

    def _shifted(self, z: np.ndarray) -> np.ndarray:
        """The last solution moved on by one solve period: each block takes the old block
        that covered its middle; slacks zero."""
        out = np.zeros(self._nu + self._ns)
        out[:self._nu] = z[:self._nu].reshape(-1, 4)[self._shift_idx].ravel()
        return out

    def _err0(self, y, target_r, target_v) -> np.ndarray:
        """The weighted error rows at the free response, stacked over the points."""
        kind, ax = self._row_kind, self._row_axis
        ref = np.zeros((len(self.points), kind.size))
        ref[:, kind == 1] = target_r[:, ax[kind == 1]] + self._row_add[kind == 1]
        ref[:, kind == 2] = target_v[:, ax[kind == 2]]
        ref[:, kind == 3] = self._row_add[kind == 3]
        err = y @ self._e.T - ref * self._row_root
        return (np.sqrt(self._w_point)[:, None] * err).ravel()

    def step(self, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """One tick of the payload-controller protocol (both agents' a_PC, NED m/s^2)."""
        t0 = time.perf_counter()
        t_s = float(np.ravel(inputs["t_s"])[0])
        k = round(t_s / self.dt_s)
        if k != self._k + 1:
            raise ParameterError(f"SwingMPC: t_s = {t_s!r} s is tick {k}, after tick "
                                 f"{self._k}: it steps every tick in order from tick 0 "
                                 "(reset() to start again)")  # fmt: skip
        self._k = k
        if k % self.every == 0:
            self._solve_tick(k, t_s, inputs)
        u1, u2 = self._u1, self._u2_at(k)
        a1 = self._apply(1, u1, inputs["r_sp_1"])
        a2 = self._apply(2, u2, inputs["r_sp_2"])
        self.stats.u_applied.append((a1[0], a1[1], a2[0], a2[1]))
        self.stats.call_s.append(time.perf_counter() - t0)
        return {"a_pc_1": a1, "a_pc_2": a2}

    def solve_at(self, k: int, inputs: dict, state: dict) -> dict:
        """The solve of tick ``k`` for the compiled per-tick part (:mod:`.mpc_component`),
        one C call (:mod:`.mpc_solve_tick`): ``inputs`` the payload controller's inputs
        this tick (packed, :data:`~slungload.control.interface.PAYLOAD_CONTROL_INPUTS`),
        ``state`` that component's state (packed, :data:`~.mpc_component.MPC_STATE`: the
        set points after the last tick); returns its new blocks ``u_1``,
        ``u2_new`` (agent 2's from this solve) and ``u2_old`` (from the last one), which
        it applies until the next solve as :meth:`step` would."""
        self._k = k
        if self._embedded is None or not self._embedded.has_mpc:
            raise ParameterError("SwingMPC.solve_at runs on the embedded solver "
                                 "(solver='embedded')")  # fmt: skip
        emb = self._embedded
        if emb.owner is not self:
            raise RuntimeError("SwingMPC: another MPC of the same QP was reset since this one "
                               "was; their compiled solver holds one run's state, so runs of "
                               "one MPC go one after the other in a process (or in separate "
                               "processes)")  # fmt: skip
        if self._transport and (self._ref_r is None or k + self.points[-1] >= len(self._ref_r)):
            self._reference_path(k + self.points[-1] + 1)
        path = (self._ref_r, self._ref_v) if self._transport else (self._no_path,) * 2
        if self._bound is None or self._bound[2] is not path[0]:
            self._bound = (np.zeros(_N_INPUTS), np.zeros(_N_STATE), *path)
            emb.bind_tick(*self._bound)
        self._bound[0][:], self._bound[1][:] = inputs, state
        t0 = time.perf_counter()
        out = emb.mpc_tick(k)
        solve_s = time.perf_counter() - t0
        blocks = out[0:6].copy()  # the three blocks as views of one new array
        status, iterations, slack, excess, used = out[6:11].tolist()
        self._u1, u2_new = blocks[0:2], blocks[2:4]
        self._u2_sent[k] = u2_new
        self._u2_sent.pop(k - 3 * self.every, None)
        self._record(k, emb.status_text(int(status)), int(iterations), bool(used), slack,
                     excess, solve_s)  # fmt: skip
        return {"u_1": self._u1, "u2_new": u2_new, "u2_old": blocks[4:6]}

    def _apply(self, i: int, u: np.ndarray, r_sp_in: np.ndarray) -> np.ndarray:
        """Agent i's a_PC (3,) for the model input u (2,), and its set point after this
        tick. Transport: the a_PC that puts the set point on the planned one."""
        dt = self.dt_s
        r_old, v_old = self._sp_r[i], self._sp_v[i]
        rx, ry, rz = (float(v) for v in r_sp_in)
        if self._transport:
            vx, vy = v_old[0] + float(u[0]) * dt, v_old[1] + float(u[1]) * dt
            speed = math.hypot(vx, vy)
            if speed > self.speed_limit_m_s:  # never into the generator's own speed clip
                vx, vy = vx * self.speed_limit_m_s / speed, vy * self.speed_limit_m_s / speed
            ax, ay = (r_old[0] + vx * dt - rx) / (dt * dt), (r_old[1] + vy * dt - ry) / (dt * dt)
        else:
            ax, ay = float(u[0]), float(u[1])
        if self._ff:
            rx, ry = rx + ax * dt * dt, ry + ay * dt * dt
        self._sp_v[i] = ((rx - r_old[0]) / dt, (ry - r_old[1]) / dt, (rz - r_old[2]) / dt)
        self._sp_r[i] = (rx, ry, rz)
        return np.array([ax, ay, 0.0])

    def _solve_tick(self, k: int, t_s: float, inputs) -> None:
        x0 = self._update_observer(k, inputs)
        u2_fixed = self._u2_at(k)
        target_r, target_v = self._target(k, inputs)
        plan, status, res = self.solve(x0, u2_fixed, target_r, target_v)
        self._use_plan(k, t_s, plan, status, res)

    def _use_plan(self, k: int, t_s: float, plan, status: str, res: QPSolve) -> None:
        """Take the solve of tick k: its first blocks (clipped to the box), or on a failed
        solve the previous plan's next block; the statistics."""
        used = plan is not None
        if plan is None:
            prev = self._plan.reshape(-1, 4)
            plan = np.vstack([prev[1:], prev[-1:]])
            slack = math.nan
        else:
            slack = float(np.max(res.x[self._nu:])) if self._ns else 0.0
        self._plan = plan.ravel()
        amax = self.spec.a_max_m_s2
        self._u1 = np.clip(plan[0, 0:2], -amax, amax)
        self._u2_sent[k] = np.clip(plan[0, 2:4], -amax, amax)
        self._u2_sent.pop(k - 3 * self.every, None)
        self._record(k, status, res.iterations, used, slack,
                     float(max(np.max(np.abs(plan)) - amax, 0.0)), res.solve_time_s)

    def _record(self, k: int, status: str, iterations: int, used: bool, slack: float,
                excess: float, solve_s: float) -> None:
        """The statistics of the solve of tick k (a failed one logged)."""
        self.last_status = status
        if status != _SOLVED and used:
            self.inexact_ticks.append(k)
        if not used:
            self.stats.fallback_ticks.append(k)
            LOGGER.warning("swing MPC: OSQP status %r at tick %d (t = %.2f s, %d iterations): "
                           "the previous plan's next block (fallback %d)", status, k,
                           k * self.dt_s, iterations, self.fallback_count)  # fmt: skip
        self.swing_slack_deg.append(slack)
        self.stats.bound_violation.append(excess)
        self.stats.solve_s.append(solve_s)
        self.stats.iterations.append(iterations)
        self.stats.status.append(status)
        self.stats.slack_m_s2.append(0.0)  # the tilt rows are hard here


def _spec(context_or_scenario, mode: str | None) -> MPCSpec:
    spec = context_or_scenario.mpc if hasattr(context_or_scenario, "mpc") else \
        context_or_scenario.scenario.mpc  # fmt: skip
    return spec if mode is None else spec.model_copy(update={"mode": mode})


def _pc_law(mode: str | None, scenario) -> str:
    return "feedforward" if _spec(scenario, mode).mode == "transport" else "paper"


def _prepare(mode: str | None, context):
    """The prediction model of the run: the flight software's tick linearised at the
    on-board model under the run's PC law."""
    spec = _spec(context, mode)
    if context.trajectory is not None:
        raise ParameterError(f"mpc.mode = {spec.mode!r}: its prediction model has the "
                             "'smoother' set-point generator, the run flies PX4's ('px4'); "
                             "use setpoint_generator = 'smoother' (profile 'slungload')")
    return context.closed_loop.prediction_model(context.pc_law)


def _make(mode: str | None, solver: str, context) -> SwingMPC:
    return SwingMPC(context.preparation("payload_controller"), _spec(context, mode),
                    scenario=context.scenario, smoother=context.smoother, solver=solver)


def _parameters(mode: str | None, context) -> dict:
    """The per-tick component's parameters (:data:`~.mpc_component.MPC_PARAMS`)."""
    spec = _spec(context, mode)
    limit = set_point_speed_limit(spec, context.smoother)
    return {"dt_s": context.dt_s, "speed_limit_m_s": min(limit, 1e30),  # 1e30: none
            "every": float(spec.solve_every_ticks), "delay": float(context.delay_ticks),
            "transport": float(spec.mode == "transport"),
            "feedforward": float(context.pc_law == "feedforward")}


def _initial_state(_mode: str | None, context) -> dict:
    """The per-tick component's state at tick 0: the set points at the formation's
    midpoint plus each offset (as :meth:`SwingMPC.reset`), no blocks; zeros with payload
    control off (the stage's outputs are not used, and nothing was prepared)."""
    if not context.pc:
        return {name: np.zeros(MPC_STATE.width(name)) for name in MPC_STATE.names}
    offsets = context.preparation("payload_controller").offsets_ned_m
    ini = context.scenario.initial
    r_mid0 = 0.5 * (np.asarray(ini.r1_ned_m, float) + np.asarray(ini.r2_ned_m, float))
    v_mid0 = 0.5 * (np.asarray(ini.v1_ned_m_s, float) + np.asarray(ini.v2_ned_m_s, float))
    out = {f"sp_r_{i}": r_mid0 + np.asarray(offsets[i], float) for i in (1, 2)}
    out |= {f"sp_v_{i}": v_mid0 for i in (1, 2)}
    return out | {n: np.zeros(2) for n in MPC_STATE.names if n.startswith("u")}


def _plugin(mode: str | None) -> Plugin:
    """The ``mpc`` plug-in with the scenario's ``mpc.mode`` (``mode`` None) or ``mode``:
    the ticks between solves compiled (:mod:`.mpc_component`), the solve at its rate on
    the embedded OSQP (:meth:`SwingMPC.solve_at`)."""
    label = "mpc.mode transport or regulate" if mode is None else f"mode {mode!r}"
    return Plugin("mpc", "payload_controller", "model-predictive payload control on OSQP "
                  f"(compiled, OSQP's embedded solver; {label})", component=mpc_component,
                  parameters=partial(_parameters, mode),
                  initial_state=partial(_initial_state, mode),
                  python=partial(_make, mode, "python"),
                  periodic=partial(_make, mode, "embedded"),
                  prepare=partial(_prepare, mode), pc_law=partial(_pc_law, mode))  # fmt: skip


MPC_PLUGIN = _plugin(None)
"""The registry's ``mpc``: :class:`SwingMPC` in the scenario's ``mpc.mode``, its prediction
model built when the run starts (``prepare``), flown with the ``feedforward`` PC law in
``transport`` (unless the run names another). Both engines run its compiled per-tick part
and its solve on OSQP's embedded code."""

TRANSPORT_PLUGIN = _plugin("transport")
"""The ``mpc`` plug-in held to ``mpc.mode = "transport"`` (not registered: the campaign's
``mpc-transport`` controller passes it)."""

PYTHON_MPC_PLUGIN = Plugin("mpc-python", "payload_controller", "the payload MPC in plain "
                           "Python on OSQP's Python interface (stepped engine)",
                           python=partial(_make, None, "python"), prepare=partial(_prepare, None),
                           pc_law=partial(_pc_law, None))  # fmt: skip
"""The whole MPC in Python (:meth:`SwingMPC.step`, OSQP's Python interface; not
registered): the reference the compiled MPC is checked against, stepped engine only."""
