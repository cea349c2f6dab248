"""Sensors of the flight computers (Sec. 4.3): noise drawn in advance, biases, delays.

Every noise sample of a run is drawn before it starts, from ``numpy.random.default_rng``
seeded by the scenario, in a fixed order, so the same seed gives the same run bit for
bit. Per agent and tick: Euler-angle noise (rad), body-rate noise (rad/s), accelerometer
noise (body axes, m/s^2) plus the agent's constant bias, NED position and velocity
estimate errors (m, m/s; different sigmas horizontally and vertically). The accelerometer
reads the specific force at the on-board computer (WL -0.1 m), so it feels the rotational
terms omega_dot x r and omega x (omega x r) (the plant's ``specific_force_computer_b_i``).

The flight software's components: :func:`measurement_component` (the plant's outputs plus
a tick's noise: what each agent senses) and :func:`delay_line_component` (a shift
register that holds a value for a whole number of ticks, the fixed delay t_d).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.model.rotation import euler_to_quat

__all__ = ["SensorNoise", "draw_sensor_noise", "NOISE_KINDS", "NOISE_LAYOUT",
           "MEASUREMENT_LAYOUT", "noise_vectors", "measurement_component",
           "delay_line_component"]


@dataclass(frozen=True)
class SensorNoise:
    """Noise of a whole run, arrays (n_ticks, 2 agents, 3): ``attitude_rad``, ``rate_rad_s``,
    ``acc_m_s2`` (noise plus bias, body), ``position_m``, ``velocity_m_s`` (NED).
    ``vectors``: when given, the same numbers as (n_ticks, NOISE_LAYOUT.size), the five
    arrays being views of it (:func:`draw_sensor_noise`; :func:`noise_vectors`)."""

    attitude_rad: np.ndarray
    rate_rad_s: np.ndarray
    acc_m_s2: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    vectors: np.ndarray | None = field(default=None, repr=False, compare=False)


def draw_sensor_noise(spec, n_ticks: int, seed: int) -> SensorNoise:
    """Draw a run's noise from a :class:`~slungload.sim.scenario.SensorSpec` (zeros when
    ``spec.enabled`` is False). Tick k's noise does not depend on ``n_ticks``.

    One draw of unit normals, tick-major in NOISE_LAYOUT's order (kind, agent, axis),
    scaled in place by each entry's sigma (rad, rad/s, m/s^2, m, m/s) and the
    accelerometer biases added: the tick vectors the loop reads, with no copy."""
    if not spec.enabled:
        z = np.zeros((n_ticks, 5, 2, 3))
        return SensorNoise(*(z[:, j] for j in range(5)), vectors=z.reshape(n_ticks, 30))
    # one draw, tick-major: the first k ticks of a longer run get the same noise
    unit = np.random.default_rng(seed).standard_normal((n_ticks, 5, 2, 3))
    xyz = np.array([1.0, 1.0, 0.0])
    scale = np.empty((5, 2, 3))
    scale[0] = np.radians(spec.sigma_attitude_deg)
    scale[1] = np.radians(spec.sigma_rate_deg_s)
    scale[2] = spec.sigma_acc_m_s2
    scale[3] = xyz * spec.sigma_pos_xy_m + (1 - xyz) * spec.sigma_pos_z_m
    scale[4] = xyz * spec.sigma_vel_xy_m_s + (1 - xyz) * spec.sigma_vel_z_m_s
    unit *= scale
    unit[:, 2] += np.array([spec.bias_acc1_m_s2, spec.bias_acc2_m_s2])[None, :, :]
    return SensorNoise(*(unit[:, j] for j in range(5)), vectors=unit.reshape(n_ticks, 30))


NOISE_KINDS = ("attitude_rad", "rate_rad_s", "acc_m_s2", "position_m", "velocity_m_s")
NOISE_LAYOUT = Layout.of(*[(f"{kind}_{i}", 3) for kind in NOISE_KINDS for i in (1, 2)])
"""One tick's noise: per kind of :class:`SensorNoise`, agent 1's then agent 2's (3 each)."""

_TRUE_LAYOUT = Layout.of(*[(f"{k}_{i}", 3) for i in (1, 2) for k in (
    "eta", "r", "v", "omega_b", "specific_force_computer_b")])
MEASUREMENT_LAYOUT = Layout.of(*[(f"{k}_{i}", n) for i in (1, 2) for k, n in (
    ("r", 3), ("v", 3), ("eta", 3), ("q", 4), ("omega", 3), ("f", 3))])
"""Agent i's measurement: r (NED m), v (NED m/s), eta (ZYX rad), q (body to NED), omega
(body rad/s), f (accelerometer at the on-board computer, body m/s^2)."""


def noise_vectors(noise: SensorNoise) -> np.ndarray:
    """(n_ticks, NOISE_LAYOUT.size) C-contiguous: each tick's noise in NOISE_LAYOUT order
    (``noise.vectors`` itself when it is there)."""
    if noise.vectors is not None:
        return noise.vectors
    stacked = np.stack([getattr(noise, k) for k in NOISE_KINDS], axis=1)  # (n, kind, agent, 3)
    return np.ascontiguousarray(stacked.reshape(stacked.shape[0], NOISE_LAYOUT.size))


def _measure_body(_s, u, _p):
    out = {}
    for i in (1, 2):
        eta = u[f"eta_{i}"] + u[f"attitude_rad_{i}"]
        out |= {f"r_{i}": u[f"r_{i}"] + u[f"position_m_{i}"],
                f"v_{i}": u[f"v_{i}"] + u[f"velocity_m_s_{i}"], f"eta_{i}": eta,
                f"q_{i}": euler_to_quat(eta),
                f"omega_{i}": u[f"omega_b_{i}"] + u[f"rate_rad_s_{i}"],
                f"f_{i}": u[f"specific_force_computer_b_{i}"] + u[f"acc_m_s2_{i}"]}  # fmt: skip
    return {}, out


def measurement_component() -> Component:
    """Both agents' measurements: inputs the plant's true ``eta_i``, ``r_i``, ``v_i``,
    ``omega_b_i``, ``specific_force_computer_b_i`` and the tick's noise (NOISE_LAYOUT);
    outputs MEASUREMENT_LAYOUT. Stateless, no parameters."""
    return Component.define("measurement", state=Layout(), inputs=_TRUE_LAYOUT + NOISE_LAYOUT,
                            outputs=MEASUREMENT_LAYOUT, params=Layout(), body=_measure_body)


def delay_line_component(name: str, width: int, n_ticks: int) -> Component:
    """The delay line: returns what was pushed ``n_ticks`` ticks ago, a shift register of
    ``n_ticks`` values of
    ``width`` (oldest first) and a flag ``first`` (1 until the first push, which fills the
    register with the first value). Input and output ``value``; no parameters."""

    def body(s, u, _p):
        value = u["value"]
        if n_ticks == 0:
            return {"buffer": ca.SX(0, 1), "first": ca.SX(0.0)}, {"value": value}
        buf, first = s["buffer"], s["first"]
        out = ca.if_else(first, value, buf[0:width])
        nxt = ca.if_else(first, ca.repmat(value, n_ticks, 1), ca.vertcat(buf[width:], value))
        return {"buffer": nxt, "first": ca.SX(0.0)}, {"value": out}

    return Component.define(name, state=Layout.of(("buffer", width * n_ticks), ("first", 1)),
                            inputs=Layout.of(("value", width)), outputs=Layout.of(("value", width)),
                            params=Layout(), body=body)  # fmt: skip
