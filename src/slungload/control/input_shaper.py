"""Zero-vibration input shaping of the reference (the crane industry's anti-sway method).

A lightly damped mode s = -zeta w_n +- j w_d (w_d = w_n sqrt(1 - zeta^2)) driven by a
train of impulses A_i at times t_i rings, after the last one, with an amplitude
proportional to |sum_i A_i exp(-s t_i)|. The zero-vibration shapers make that sum zero
(K = exp(-zeta pi / sqrt(1 - zeta^2)), T_d = 2 pi / w_d):

- ``zv``: A = [1, K] / (1 + K) at t = [0, T_d / 2];
- ``zvd``: A = [1, 2 K, K^2] / (1 + K)^2 at t = [0, T_d / 2, T_d] (also zero slope of the
  residual over w_n: robust to a wrong frequency, at twice the delay).

The amplitudes sum to 1, so a shaped command reaches the same end point.

What is shaped: the motion profile the set-point generator
(:mod:`slungload.control.setpoint`) would fly for the reference point r_r(t) (NED m),

    r_s(t) = sum_i A_i g[r~](t - t_i),  v_s(t) = sum_i A_i g[v~](t - t_i),

with g the generator (its acceleration and speed limits) and r~ the reference as the
flight software knows it, extended before t = 0 by the formation's start (its initial
midpoint moving at its initial velocity). The generator is not linear (its limits act
in every transfer), so shaping r_r before it would not shape the motion: Case 2's 20 m
step shaped into two steps of ~10 m a half period apart gives the same speed-limited
profile, and the same swing, as the unshaped step. :func:`shaped_reference_component`
therefore runs one copy of the generator per impulse, each on the reference t_i late (the
reference is known in time: no memory of the past is needed), and sums their set points;
the flight software's own generator then follows r_s with its velocity fed forward
(nearly transparent within its limits, and a linear follower commutes with the shaper).

:data:`SHAPER_PLUGIN` is the registry's payload controller ``shaper``: no feedback
(a_PC = 0), its impulses from the scenario's ``payload_control.shaper`` (``"zv"`` or
``"zvd"``), ``shaper_frequency_rad_s`` and ``shaper_damping_ratio``: the swing mode of the
closed loop the shaper cancels. Where the scenario does not give them the plug-in tunes
itself at the start of each run (its ``prepare``, :func:`tuned_impulses`): the swing mode
of the flight software's own tick linearised at the on-board model with payload control
off (:meth:`slungload.sim.loop_modes.OnboardLoop.swing_mode`; in Case 2 0.74 rad/s,
damping ratio 0.058, where the free-vehicle pendulum would be 1.09 rad/s).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PAYLOAD_CONTROL_OUTPUTS
from slungload.control.setpoint import (
    SetpointSmoother,
    reference_component,
    smoother_component,
    smoother_parameters,
)
from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.core.plugin import Plugin
from slungload.params import ParameterError

__all__ = ["SHAPERS", "MAX_IMPULSES", "shaper_impulses", "residual_vibration",
           "shaped_reference_component", "shaping_parameters", "tuned_impulses",
           "SHAPER_PLUGIN"]

SHAPERS = ("zv", "zvd")
MAX_IMPULSES = 3
"""Impulses the compiled shaped reference takes (ZVD's three)."""


def shaper_impulses(kind: str, frequency_rad_s: float,
                    damping_ratio: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(amplitudes, times in s) of the ``kind`` shaper (``"zv"``, ``"zvd"``) for a mode of
    natural frequency ``frequency_rad_s`` (rad/s) and ``damping_ratio`` (0 <= zeta < 1)."""
    if kind not in SHAPERS:
        raise ParameterError(f"shaper = {kind!r}: must be one of {', '.join(SHAPERS)}")
    if not (math.isfinite(frequency_rad_s) and frequency_rad_s > 0):
        raise ParameterError(f"shaper frequency = {frequency_rad_s!r} rad/s: must be > 0")
    if not 0.0 <= damping_ratio < 1.0:
        raise ParameterError(f"shaper damping ratio = {damping_ratio!r}: must be in [0, 1)")
    root = math.sqrt(1.0 - damping_ratio**2)
    k = math.exp(-damping_ratio * math.pi / root)
    half = math.pi / (frequency_rad_s * root)  # T_d / 2
    if kind == "zv":
        return np.array([1.0, k]) / (1.0 + k), np.array([0.0, half])
    return np.array([1.0, 2.0 * k, k * k]) / (1.0 + k) ** 2, np.array([0.0, half, 2.0 * half])


def residual_vibration(amplitudes, times_s, frequency_rad_s: float,
                       damping_ratio: float) -> float:  # fmt: skip
    """The mode's ringing after the last impulse relative to one unit impulse at 0:
    |sum_i A_i exp(-s t_i)| exp(-zeta w_n t_N) (0: cancelled; 1: unshaped)."""
    w, z = float(frequency_rad_s), float(damping_ratio)
    s = complex(-z * w, w * math.sqrt(1.0 - z * z))
    t = np.asarray(times_s, float)
    total = np.sum(np.asarray(amplitudes, float) * np.exp(-s * t))
    return float(abs(total) * math.exp(-z * w * t[-1]))


# --------------------------------------------------------------------------- the component
_REFERENCE = reference_component()
_GENERATOR = smoother_component()
_SHAPING = Layout.of(("shaping_on", 1), ("shaper_amp", MAX_IMPULSES),
                     ("shaper_delay_s", MAX_IMPULSES), ("start_r_ned_m", 3),
                     ("start_v_ned_m_s", 3),
                     *_GENERATOR.params.prefixed("gen_").fields)  # fmt: skip
_COPIES = Layout.of(*[f for i in range(MAX_IMPULSES) for f in ((f"r_{i}", 3), (f"v_{i}", 3))])


def _body(s, u, p):
    ref_p = ca.vertcat(*[ca.vec(p[name]) for name in _REFERENCE.params.names])
    gen_p = ca.vertcat(*[ca.vec(p["gen_" + name]) for name in _GENERATOR.params.names])
    _, now = _REFERENCE.apply(ca.SX(0, 1), {"t_s": u["t_s"]}, ref_p)
    r0, v0 = p["start_r_ned_m"], p["start_v_ned_m_s"]
    r_s, v_s, s_next = ca.SX.zeros(3), ca.SX.zeros(3), {}
    for i in range(MAX_IMPULSES):
        tau = u["t_s"] - p["shaper_delay_s"][i]
        _, ref = _REFERENCE.apply(ca.SX(0, 1), {"t_s": tau}, ref_p)
        before = tau < 0  # before the run: on the formation's start, at its velocity
        r_c = ca.if_else(before, r0 + v0 * tau, s[f"r_{i}"])
        v_c = ca.if_else(before, v0, s[f"v_{i}"])
        nxt, out = _GENERATOR.apply(ca.vertcat(r_c, v_c), {
            "r_target": ca.if_else(before, r0 + v0 * tau, ref["r_ned_m"]),
            "v_target": ca.if_else(before, v0, ref["v_ned_m_s"]), "a_extra": ca.SX.zeros(3)},
            gen_p)  # fmt: skip
        s_next[f"r_{i}"], s_next[f"v_{i}"] = nxt[0:3], nxt[3:6]
        r_s += p["shaper_amp"][i] * out["r_sp"]
        v_s += p["shaper_amp"][i] * out["v_sp"]
    on = p["shaping_on"]
    return s_next, {"r_ned_m": ca.if_else(on, r_s, now["r_ned_m"]),
                    "v_ned_m_s": ca.if_else(on, v_s, now["v_ned_m_s"])}


def shaped_reference_component() -> Component:
    """The reference point, shaped (module docstring) when ``shaping_on`` is 1: input
    ``t_s``, outputs ``r_ned_m``, ``v_ned_m_s`` (NED m, m/s). State: the
    :data:`MAX_IMPULSES` copies of the set-point generator (``r_i``, ``v_i``, NED m, m/s),
    each following the reference ``shaper_delay_s[i]`` late. Parameters: those of
    :func:`~slungload.control.setpoint.reference_component` and :func:`shaping_parameters`'
    (``shaping_on`` 0: the reference as it is, the copies unused)."""
    return Component.define("shaped_reference", state=_COPIES, inputs=Layout.of(("t_s", 1)),
                            outputs=_REFERENCE.outputs, params=_REFERENCE.params + _SHAPING,
                            body=_body)  # fmt: skip


def shaping_parameters(generator: SetpointSmoother | None = None, amplitudes=None,
                       times_s=None, start_r_ned_m=(0.0, 0.0, 0.0),
                       start_v_ned_m_s=(0.0, 0.0, 0.0)) -> dict[str, np.ndarray]:  # fmt: skip
    """The shaped reference's own parameters: the set-point ``generator`` whose profile is
    shaped (its settings; default :class:`SetpointSmoother`'s), the impulse ``amplitudes``
    and ``times_s`` (s, >= 0; unused slots get amplitude 0; None: shaping off) and the
    formation's start (NED m, m/s) the reference is extended with before t = 0."""
    gen = smoother_parameters(generator or SetpointSmoother())
    values = {"gen_" + k: v for k, v in gen.items()}
    values |= {"start_r_ned_m": np.asarray(start_r_ned_m, float),
               "start_v_ned_m_s": np.asarray(start_v_ned_m_s, float)}  # fmt: skip
    if amplitudes is None:
        return values | {"shaping_on": 0.0, "shaper_amp": np.zeros(MAX_IMPULSES),
                         "shaper_delay_s": np.zeros(MAX_IMPULSES)}  # fmt: skip
    a, t = np.asarray(amplitudes, float).ravel(), np.asarray(times_s, float).ravel()
    if a.size != t.size or not 1 <= a.size <= MAX_IMPULSES:
        raise ValueError(f"{a.size} amplitudes and {t.size} times: give 1 to {MAX_IMPULSES} "
                         "of each")  # fmt: skip
    if not (np.all(np.isfinite(t)) and np.all(t >= 0)):
        raise ValueError(f"impulse times {t.tolist()}: must be finite and >= 0")
    amp, delay = np.zeros(MAX_IMPULSES), np.zeros(MAX_IMPULSES)
    amp[: a.size], delay[: t.size] = a, t
    return values | {"shaping_on": 1.0, "shaper_amp": amp, "shaper_delay_s": delay}


# --------------------------------------------------------------------------- the plug-in
def _zero_body(_s, _u, _p):
    return {}, {"a_pc_1": ca.SX.zeros(3), "a_pc_2": ca.SX.zeros(3)}


def _no_feedback_component() -> Component:
    return Component.define("payload_shaper", state=Layout(), inputs=PAYLOAD_CONTROL_INPUTS,
                            outputs=PAYLOAD_CONTROL_OUTPUTS, params=Layout(), body=_zero_body)


def tuned_impulses(context) -> tuple[np.ndarray, np.ndarray]:
    """The ``shaper`` plug-in's ``prepare``: the impulses (amplitudes, times in s) of the
    scenario's ``payload_control.shaper`` for the swing mode it cancels, the scenario's
    ``shaper_frequency_rad_s`` and ``shaper_damping_ratio`` where it gives them, else the
    closed loop's (payload control off) at the on-board model,
    ``context.closed_loop.swing_mode()``. The scenario is not changed."""
    pc = context.scenario.payload_control
    freq, damping = pc.shaper_frequency_rad_s, pc.shaper_damping_ratio
    if freq is None or damping is None:
        mode = context.closed_loop.swing_mode()
        freq = mode.frequency_rad_s if freq is None else freq
        damping = mode.damping_ratio if damping is None else damping
    return shaper_impulses(pc.shaper, freq, damping)


def _reference_shaping(context) -> dict[str, np.ndarray]:
    amp, times = context.preparation("payload_controller")
    ini = context.scenario.initial
    r0 = (np.asarray(ini.r1_ned_m, float) + np.asarray(ini.r2_ned_m, float)) / 2
    v0 = (np.asarray(ini.v1_ned_m_s, float) + np.asarray(ini.v2_ned_m_s, float)) / 2
    return shaping_parameters(context.smoother, amp, times, r0, v0)


SHAPER_PLUGIN = Plugin("shaper", "payload_controller",
                       "zero-vibration input shaper (ZV / ZVD) on the reference, no feedback",
                       component=_no_feedback_component, prepare=tuned_impulses,
                       reference_shaping=_reference_shaping)  # fmt: skip
