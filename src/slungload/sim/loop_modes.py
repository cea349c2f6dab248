"""The swing mode of the linearised closed-loop tick, and the on-board models made from it.

:func:`closed_loop_modes` takes the fixed point, Jacobian and eigenvalues of the tick
linearised by :func:`slungload.sim.linear_tick.build_closed_loop` and picks the swing
mode: the mode with the largest modal amplitude of zeta after a pure swing perturbation
(the payload turned about the line through the hooks; :mod:`slungload.analysis.closed_loop`
explains the choice and tabulates it). :class:`OnboardLoop` is what a plug-in's
``prepare`` gets from the run to set itself up on the flight software's own tick at the
on-board model (:mod:`slungload.sim.onboard_model`): the swing mode with payload control
off (the input shaper's tuning) and the MPC's prediction model
(:mod:`slungload.sim.mpc_prediction`); both memoised per process.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from slungload.control.cascade import CascadeGains
from slungload.core.cache import BoundedCache
from slungload.model.rotation import quat_to_dcm
from slungload.sim.linear_tick import ClosedLoop, build_closed_loop, equilibrium, law_parameters
from slungload.sim.mpc_prediction import prediction_for
from slungload.sim.onboard_model import OnboardModel

__all__ = ["SwingMode", "ClosedLoopModes", "closed_loop_modes", "swing_mode", "OnboardLoop",
           "SHAPER_GENERATOR_BANDWIDTH_RAD_S"]

SHAPER_GENERATOR_BANDWIDTH_RAD_S = 1.0
"""The set-point generators' bandwidth in the linearisation the shaper is tuned on, rad/s
(the mode of the loop that holds the vehicles; the generator is nearly transparent)."""

_SWING_MODES: BoundedCache = BoundedCache("closed-loop swing modes", 32)


@dataclass(frozen=True)
class SwingMode:
    """The swing mode of the linearised closed loop.

    Attributes
    ----------
    frequency_rad_s : natural frequency |s|, rad/s
    damped_frequency_rad_s : Im s, rad/s
    damping_ratio : -Re s / |s|
    period_s : 2 pi / Im s (inf if the mode is real), s
    real_part_1_s : Re s, 1/s (negative: decays; the amplitude's time constant is -1/Re s)
    eigenvalue : s, the continuous equivalent log(z) / dt, 1/s
    z : the discrete eigenvalue of the tick map
    participation : its share of zeta's free response to a pure swing (module docstring)
    runner_up_participation : the share of the next mode (conjugate excluded)
    runner_up_eigenvalue : that mode's s
    """

    frequency_rad_s: float
    damped_frequency_rad_s: float
    damping_ratio: float
    period_s: float
    real_part_1_s: float
    eigenvalue: complex
    z: complex
    participation: float
    runner_up_participation: float
    runner_up_eigenvalue: complex

    @classmethod
    def from_s(cls, s: complex, z: complex, share: float, s2: complex,
               share2: float) -> SwingMode:  # fmt: skip
        wn = abs(s)
        wd = abs(s.imag)
        return cls(float(wn), float(wd), float(-s.real / wn) if wn > 0 else math.nan,
                   2 * math.pi / wd if wd > 0 else math.inf, float(s.real), complex(s),
                   complex(z), float(share), float(share2), complex(s2))  # fmt: skip


@dataclass(frozen=True)
class ClosedLoopModes:
    """Eigen-analysis of the linearised tick.

    Attributes
    ----------
    x_eq : the fixed point (X)
    residual : max |F(x_eq) - x_eq|
    A : dF/dX at x_eq over the active (not frozen) states
    z : eigenvalues of A; s = log(z) / dt (z = 0, the delay register's, gives -inf)
    structural : indices into z of eigenvalues within 1e-8 of z = 1 (conserved quantities)
    unstable : indices into z, structural ones excluded, with |z| >= 1
    swing : the swing mode
    swing_index : its index into z
    names : names of the active states (rows of A)
    right, left : eigenvectors (columns), left ones with w^H A = z w^H
    """

    x_eq: np.ndarray
    residual: float
    A: np.ndarray
    z: np.ndarray
    s: np.ndarray
    structural: np.ndarray
    unstable: np.ndarray
    swing: SwingMode
    swing_index: int
    names: tuple[str, ...]
    right: np.ndarray
    left: np.ndarray

    @property
    def slowest_index(self) -> int:
        """Index into z of the mode with the largest Re s (structural ones excluded)."""
        re = np.where(np.isfinite(self.s.real), self.s.real, -np.inf)
        re[self.structural] = -np.inf
        return int(np.argmax(re))

    def dominant_states(self, index: int, count: int = 5) -> list[tuple[str, float]]:
        """The ``count`` states with the largest participation factors |w_k v_k| / |w^H v| in
        mode ``index``."""
        v, w = self.right[:, index], self.left[:, index]
        pf = np.abs(np.conj(w) * v) / abs(np.conj(w) @ v)
        order = np.argsort(pf)[::-1][:count]
        return [(self.names[k], float(pf[k])) for k in order]


def _swing_direction(loop: ClosedLoop, x_eq: np.ndarray) -> np.ndarray:
    """dX of a pure swing of +1 rad: the payload turned about the hook line."""
    x = x_eq[loop.slices["plant"]]
    hooks = []
    for i in (1, 2):
        sl = loop.plant.vehicle_slices(i)
        rot = np.array(quat_to_dcm(ca.DM(x[sl["q"]])))
        hooks.append(x[sl["r"]] + rot @ loop.plant.geometry.hook_b)
    axis = (hooks[0] - hooks[1]) / np.linalg.norm(hooks[0] - hooks[1])
    d = np.zeros(loop.size)
    payload_r = loop.plant.payload_r
    d[loop.slices["plant"].start + payload_r.start + np.arange(3)] = np.cross(
        axis, x[payload_r] - (hooks[0] + hooks[1]) / 2)
    return d


def closed_loop_modes(loop: ClosedLoop, theta) -> ClosedLoopModes:
    """Fixed point, Jacobian, eigenvalues and the swing mode of ``loop`` for ``theta``."""
    theta = np.asarray(theta, float)
    x_eq, res = equilibrium(loop, theta)
    act = loop.active
    a = np.array(loop.jacobian(x_eq, theta))[np.ix_(act, act)]
    z, left, right = scipy.linalg.eig(a, left=True, right=True)
    s = np.full(z.shape, -np.inf, dtype=complex)
    nz = np.abs(z) > 0
    s[nz] = np.log(z[nz].astype(complex)) / loop.dt_s
    structural = np.flatnonzero(np.abs(z - 1.0) < 1e-8)
    unstable = np.setdiff1d(np.flatnonzero(np.abs(z) >= 1.0), structural)

    # swing mode: largest modal amplitude of zeta after a pure swing perturbation
    xs = ca.MX.sym("X", loop.size)
    grad = ca.Function("dzeta", [xs], [ca.jacobian(loop.swing(xs)[0], xs)])
    c = np.array(grad(x_eq)).ravel()
    d_swing = _swing_direction(loop, x_eq)
    d_swing /= c @ d_swing
    c_a, d_a = c[act], d_swing[act]
    num = np.abs(c_a @ right) * np.abs(np.conj(left).T @ d_a)
    den = np.abs(np.einsum("ij,ij->j", np.conj(left), right))
    amp = np.where(np.isfinite(s.real), num / np.maximum(den, 1e-300), 0.0)
    amp[structural] = 0.0
    share = amp / amp.sum()
    order = np.argsort(amp)[::-1]
    best = int(order[0])
    if z[best].imag < 0:  # report the member of the pair with Im s > 0
        mates = [k for k in order[:3] if abs(z[k] - np.conj(z[best])) < 1e-9]
        best = int(mates[0]) if mates else best
    pair = {best} | {int(k) for k in order[:3] if abs(z[k] - np.conj(z[best])) < 1e-9}
    rest = [int(k) for k in order if int(k) not in pair]
    second = rest[0]
    mode = SwingMode.from_s(complex(s[best]), complex(z[best]), share[best],
                            complex(s[second]), share[second])  # fmt: skip
    names = tuple(loop.state_names[k] for k in act)
    return ClosedLoopModes(x_eq, res, a, z, s, structural, unstable, mode, best, names,
                           right, left)  # fmt: skip


def swing_mode(
    law: str = "off",
    k_p: float = 9.0,
    k_d: float = 2.0,
    gains: CascadeGains | None = None,
    delay_ticks: int | Sequence[int] = 0,
    gamma_bar_m=(0.0, 10.0, 0.0),
    generator_bandwidth_rad_s: float = 1.0,
    loop: ClosedLoop | None = None,
    **build_kwargs,
) -> SwingMode:
    """The closed loop's swing mode for one law and set of gains (see the module docstring).

    Pass a ``loop`` from :func:`build_closed_loop` to reuse it (``gains``, ``delay_ticks``,
    ``gamma_bar_m``, ``generator_bandwidth_rad_s`` are then the loop's).
    """
    if loop is None:
        loop = build_closed_loop(gamma_bar_m, gains, delay_ticks, generator_bandwidth_rad_s,
                                 **build_kwargs)  # fmt: skip
    return closed_loop_modes(loop, law_parameters(law, k_p, k_d)).swing




@dataclass(frozen=True)
class OnboardLoop:
    """The linearised closed-loop tick of one run at its on-board model: what a plug-in's
    ``prepare`` builds on. ``onboard``: the :class:`OnboardModel`; ``gains``: the run's
    cascade gains."""

    onboard: OnboardModel
    gains: CascadeGains

    def swing_mode(self) -> SwingMode:
        """The swing mode of the closed loop with payload control off at the on-board model
        (its payload mass and cable length, the formation's hover, the link delay, the
        cascade gains; generators at :data:`SHAPER_GENERATOR_BANDWIDTH_RAD_S`), memoised:
        the mode an input shaper cancels. A cable of another length than the on-board one
        therefore detunes the shaper, as it would in flight."""
        ob = self.onboard
        system = ob.system
        if system is None:
            ob.require_payload_mass("the shaper's tuning")
        key = json.dumps([system.model_dump(mode="json", exclude={"formation", "sampling"}),
                          ob.gamma_bar_m, ob.hover_ned_m, ob.delay_ticks,
                          self.gains.model_dump(mode="json"),
                          SHAPER_GENERATOR_BANDWIDTH_RAD_S], sort_keys=True)  # fmt: skip
        return _SWING_MODES.get_or_make(key, lambda: swing_mode(
            "off", gains=self.gains, delay_ticks=ob.delay_ticks, gamma_bar_m=ob.gamma_bar_m,
            generator_bandwidth_rad_s=SHAPER_GENERATOR_BANDWIDTH_RAD_S, system=system,
            r_mid_ned_m=ob.hover_ned_m))

    def prediction_model(self, pc_law: str):
        """The MPC's prediction model under ``pc_law``
        (:func:`slungload.sim.mpc_prediction.prediction_for`)."""
        return prediction_for(self.onboard, self.gains, pc_law)
