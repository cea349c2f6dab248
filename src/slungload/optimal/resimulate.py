"""The optimal jerks flown on the nonlinear model again, finely, and the constraints
judged there (not only at the transcription's nodes).

:func:`resimulate` integrates the acceleration-driven model
(:mod:`slungload.optimal.model`) over each shooting interval with its jerk held, by
CVODES (tolerances 1e-10) or by fine RK4, sampling every ``dt_s``. :func:`judge`
evaluates every path constraint on those samples and reports, per constraint, the peak
and the limit in the quantity's units (norms, not squares) and whether it is active.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from slungload.optimal.model import N_INPUTS, N_STATES, acceleration_model
from slungload.optimal.problem import TransferProblem, path_constraints
from slungload.optimal.shooting import path_function
from slungload.optimal.solution import Transcribed
from slungload.params import ParameterError

__all__ = ["Resimulation", "resimulate", "judge", "ConstraintReport"]


@dataclass(frozen=True)
class Resimulation:
    """Fine samples: ``t_s`` (M,), states ``x`` (M, 20), jerks ``j`` (M, 6) (the held value;
    the last sample repeats the last interval's), forces ``u`` (M, 6, NED N), the payload
    position ``r_l`` (M, 3, NED m)."""

    t_s: np.ndarray
    x: np.ndarray
    j: np.ndarray
    u: np.ndarray
    r_l: np.ndarray


@dataclass(frozen=True)
class ConstraintReport:
    """One path constraint on the fine samples: ``peak`` and ``limit`` in ``unit`` (the
    constraint is peak <= limit), ``active`` (within 0.5 % of the limit: the optimum
    rides it), ``excess`` = max(peak - limit, 0)."""

    name: str
    unit: str
    peak: float
    limit: float
    active: bool

    @property
    def excess(self) -> float:
        return max(self.peak - self.limit, 0.0)

    def to_dict(self) -> dict:
        return {"peak": self.peak, "limit": self.limit, "unit": self.unit,
                "active": self.active}  # fmt: skip


def resimulate(problem: TransferProblem, sol: Transcribed, dt_s: float = 0.01,
               method: str = "cvodes") -> Resimulation:  # fmt: skip
    """Fly ``sol``'s held jerks (a multiple-shooting solution) on the model, samples every
    ``dt_s`` or finer (a whole number per interval), by ``"cvodes"`` or ``"rk4"`` (ten
    steps per sample)."""
    if sol.j_nodes.shape[0] != sol.x_nodes.shape[0] - 1:
        raise ParameterError("resimulate: needs held jerks, one per interval (a "
                             "multiple-shooting solution)")  # fmt: skip
    if not dt_s > 0:
        raise ParameterError(f"dt_s = {dt_s!r}: must be > 0 s")
    n = sol.j_nodes.shape[0]
    h = sol.t_f_s / n
    m = max(1, math.ceil(h / dt_s - 1e-9))
    mdl = acceleration_model()
    p = ca.DM(problem.params)
    x = ca.MX.sym("x", N_STATES)
    j = ca.MX.sym("j", N_INPUTS)
    if method == "cvodes":
        ode = {"x": x, "p": j, "ode": h * mdl.dynamics(x, j, p)}
        grid = np.linspace(0.0, 1.0, m + 1)[1:]
        integ = ca.integrator("resim", "cvodes", ode, 0.0, grid,
                              {"reltol": 1e-10, "abstol": 1e-10})  # fmt: skip

        def interval(xk, jk):
            return np.array(integ(x0=xk, p=jk)["xf"]).T
    elif method == "rk4":
        steps = mdl.rk4.mapaccum(10)

        def interval(xk, jk):
            out, cur = [], xk
            for _ in range(m):
                cur = np.array(steps(cur, np.tile(jk[:, None], (1, 10)),
                                     ca.repmat(p, 1, 10), h / m / 10)[:, -1]).ravel()
                out.append(cur)
            return np.array(out)
    else:
        raise ParameterError(f"method = {method!r}: must be 'cvodes' or 'rk4'")
    xs = [problem.x0[None, :]]
    cur = problem.x0
    for k in range(n):
        block = interval(cur, sol.j_nodes[k])
        xs.append(block)
        cur = block[-1]
    x_all = np.vstack(xs)
    j_all = np.vstack([np.repeat(sol.j_nodes, m, axis=0), sol.j_nodes[-1:]])
    t = np.linspace(0.0, sol.t_f_s, n * m + 1)
    pn = np.asarray(problem.params)
    u = np.array(mdl.forces.map(x_all.shape[0])(x_all.T, ca.repmat(ca.DM(pn), 1,
                                                 x_all.shape[0]))).T  # fmt: skip
    r_l = np.array(mdl.payload_position.map(x_all.shape[0])(x_all.T, ca.repmat(
        ca.DM(pn), 1, x_all.shape[0]))).T  # fmt: skip
    return Resimulation(t, x_all, j_all, u, r_l)


def judge(problem: TransferProblem, sim: Resimulation) -> list[ConstraintReport]:
    """Every path constraint's peak on ``sim``'s samples (module docstring)."""
    fn, _ = path_function(problem)
    vals = np.array(fn.map(sim.t_s.size)(sim.x.T, sim.j.T)).T
    out = []
    for k, c in enumerate(path_constraints(problem)):
        v = vals[:, k]
        if c.squared:
            peak, limit = float(np.sqrt(max(v.max(), 0.0))), float(np.sqrt(c.limit))
        else:
            peak, limit = float(v.max()), float(c.limit)
        scale = max(abs(limit), 1e-9)
        out.append(ConstraintReport(c.name, c.unit, peak, limit,
                                    bool(peak >= limit - 5e-3 * scale)))  # fmt: skip
    return out
