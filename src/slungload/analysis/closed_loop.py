"""Poles of the linearised closed loop: the flight software's own tick, linearised exactly.

Which payload-control gains damp the swing once Eq. 47 acts inside a PX4-style cascade?
This module answers it with the eigenvalues of one 100 Hz tick of the deterministic
closed loop, linearised (CasADi) about its fixed point at the hover of a formation. The
tick is the one the simulations run, :attr:`slungload.sim.flight_software.FlightSoftware.tick`
(plant with its five RK4 steps and warm-started rotor inflow, measurements, the t_d delay
lines, estimator, payload controller, collision avoidance, set-point generators, cascades,
force reconstruction, Theorem 1), with no sensor noise, no wind, a constant reference at
the hover point and the ``ideal`` estimator: agent 1's payload controller sees the true
swing t_d late, agent 2's 2 t_d late (the runner's 4 / 8 ticks), no FGDF. Nothing here
re-implements the flight software.

The law and its gains are parameters of the tick: theta = [k_p, k_d, c_paper, c_ff]
(:func:`law_parameters`) sets the payload controller's k_p, k_d, payload control on
(``c_paper + c_ff``) and the ``feedforward`` law (``c_ff``), so one build serves every law.

Collision avoidance adds nothing to the linearisation: its acceleration and its gradient
vanish at gamma = gamma_bar (Eq. 46 is cubic in gamma_bar - gamma). States that feed
nothing back (agent 1's shaft energy, the cables' taut flags, the delay lines' "first"
flags, the payload-mass low-pass) and velocity- or rate-integral states whose gain is zero
are frozen (held constant) and left out of the Jacobian, or the loop would have no fixed
point.

The fixed point is found by Gauss-Newton on F(X) - X = 0 started from the trim
(:func:`~slungload.model.trim.trim`) and the integrator values that hold it, with
|q_i|^2 = 1 appended (least squares, so that a conserved quaternion norm, which would
make F(X) - X singular, cannot stall it). The plant's quaternion kinematics restore the
norm (:func:`~slungload.model.rotation.quat_derivative`, gain 1/s), which shows as a real
mode per vehicle near s = -2 1/s; eigenvalues within 1e-8 of z = 1 (none with this plant)
would be reported apart as ``structural``.

Which mode is the swing. For a pure swing perturbation dX_s (the payload turned about
the line through the hooks so that zeta changes by 1 rad, cables unstretched, everything
else at equilibrium) the free response of zeta is sum_i (c v_i)(w_i^H dX_s)/(w_i^H v_i)
z_i^k, with c = d zeta/dX, v_i, w_i right and left eigenvectors. The swing mode is the
one with the largest modal amplitude |c v_i| |w_i^H dX_s| / |w_i^H v_i| (scale-free:
it does not depend on how states or eigenvectors are scaled). Its share of the sum of
all amplitudes is reported as ``participation``; the runner-up's too, so that a swing
split over two modes shows. Checks (tests/test_closed_loop.py): with the vehicles pinned
(``PlantOptions(pinned_vehicles=True)``) it picks the pendulum about the line through the
hooks, 0.8324 rad/s against sqrt(g / sqrt(L^2 - gamma^2 / 4)) = 0.8327 rad/s, damping
1e-6 (drag linearised at rest is nil); with PC off it picks the out-of-plane swing
(payload and vehicles moving along x_H) at 0.739 rad/s, period 8.52 s, damping ratio
0.058 (gamma_bar = [0, 10, 0], default gains), and iterating the nonlinear tick from a
1 deg swing gives the same period and decay rate. The cascade holds each vehicle with a
compliant (spring-like, not inertial) position loop, so the hooks move with the payload:
the swing is slower than even the pinned pendulum, let alone the free-vehicle one
(1.09 rad/s, 5.78 s); and its damping comes from the cascade, not from drag, and shrinks
as the velocity integral gain grows.

What the table shows (default gains otherwise; true zeta, no FGDF). Eq. 47's k_p term
damps the swing and lengthens its period to about 9.8 s; its k_d term with the printed
sign removes damping, under either law, and the reversed k_d adds damping. The paper's
(9, 2) therefore damps on balance, but less the larger the velocity integral gain.
Feeding a_PC through the set-point generators ("feedforward") roughly doubles the paper
law's damping.

Run ``python -m slungload.analysis.closed_loop`` for the table of the swing mode over the
velocity-loop integral gain, the law, the sign of k_d and the delay.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slungload.control.cascade import CascadeGains
from slungload.model.linear import linearize
from slungload.params import Formation, PointMassParams, SystemParams
from slungload.sim.linear_tick import (
    LAWS,
    ClosedLoop,
    build_closed_loop,
    equilibrium,
    law_parameters,
)
from slungload.sim.loop_modes import ClosedLoopModes, SwingMode, closed_loop_modes, swing_mode

__all__ = [
    "LAWS",
    "ClosedLoop",
    "ClosedLoopModes",
    "SwingMode",
    "SwingRow",
    "build_closed_loop",
    "law_parameters",
    "equilibrium",
    "closed_loop_modes",
    "swing_mode",
    "swing_table",
    "format_table",
    "reference_swing_frequencies",
]


@dataclass(frozen=True)
class SwingRow:
    """One row of :func:`swing_table`."""

    gamma_bar_m: tuple[float, float, float]
    vel_xy_i: float
    law: str
    k_p: float
    k_d: float
    delay_ticks: tuple[int, int]
    mode: SwingMode
    residual: float
    n_unstable: int
    slowest_eigenvalue: complex
    slowest_states: tuple[str, ...]


def reference_swing_frequencies(gamma_bar_m, system: SystemParams | None = None
                                ) -> dict[str, float]:  # fmt: skip
    """Point-mass swing frequencies (rad/s): ``free`` (free vehicles, Eqs. 30-32) and
    ``pinned`` (vehicles held still: a pendulum of length sqrt(L^2 - |gamma_bar|^2 / 4)
    about the line through them)."""
    system = system or SystemParams()
    gamma_bar = np.asarray(gamma_bar_m, float)
    pm = PointMassParams(vehicle_mass_kg=system.vehicle.mass_kg,
                         payload_mass_kg=system.payload.mass_kg,
                         cable_length_m=system.cable.length_m, g_m_s2=9.80665)  # fmt: skip
    lin = linearize(pm, Formation(gamma_bar_m=tuple(gamma_bar)), 0.01)
    arm = math.sqrt(pm.cable_length_m**2 - float(gamma_bar @ gamma_bar) / 4)
    return {"free": lin.swing_frequency_rad_s, "pinned": math.sqrt(pm.g_m_s2 / arm)}


def swing_table(
    gamma_bars=((0.0, 10.0, 0.0), (4.0, 0.0, 0.0)),
    vel_xy_i=(0.0, 0.1, 0.2, 0.4),
    laws=LAWS,
    pc_gains=((9.0, 2.0), (9.0, -2.0)),
    delays=(0, 4),
    gains: CascadeGains | None = None,
    generator_bandwidth_rad_s: float = 1.0,
    progress=None,
) -> list[SwingRow]:
    """The swing mode over formations, velocity-loop integral gains, laws, Eq. 47 gains
    ``pc_gains`` ((k_p, k_d) pairs: the paper's (9, 2) and k_d reversed by default) and
    delays. ``"off"`` appears once per (formation, vel_xy_i), at the first delay."""
    base = gains or CascadeGains()
    rows = []
    for gb in gamma_bars:
        for ki in vel_xy_i:
            g = base.model_copy(update={"vel_xy_i": float(ki)})
            for j, dl in enumerate(delays):
                loop = build_closed_loop(gb, g, dl, generator_bandwidth_rad_s)
                for law in laws:
                    if law == "off" and j > 0:
                        continue
                    for kp, kd in ((0.0, 0.0),) if law == "off" else pc_gains:
                        modes = closed_loop_modes(loop, law_parameters(law, kp, kd))
                        k_slow = modes.slowest_index
                        slow_states = tuple(n for n, _ in modes.dominant_states(k_slow, 2))
                        rows.append(SwingRow(tuple(float(v) for v in gb), float(ki), law,
                                             float(kp), float(kd), loop.delay_ticks, modes.swing,
                                             modes.residual, len(modes.unstable),
                                             complex(modes.s[k_slow]), slow_states))  # fmt: skip
                        if progress is not None:
                            progress(rows[-1])
    return rows


def format_table(rows: Sequence[SwingRow]) -> str:
    """Plain-text table of :func:`swing_table` rows."""
    head = (f"{'gamma_bar':>14} {'vel_xy_i':>8} {'law':>11} {'k_p':>5} {'k_d':>5} "
            f"{'delay':>6} {'damping':>10} {'w_n rad/s':>9} {'period s':>8} "
            f"{'Re s 1/s':>9} {'share':>5} {'unst':>4}  slowest mode: s 1/s, states")  # fmt: skip
    lines = [head, "-" * len(head)]
    for r in rows:
        gb = "[" + ", ".join(f"{v:g}" for v in r.gamma_bar_m) + "]"
        d = r.delay_ticks
        dl = f"{d[0]}" if d[0] == d[1] else f"{d[0]}/{d[1]}"
        m = r.mode
        lines.append(f"{gb:>14} {r.vel_xy_i:8.2f} {r.law:>11} {r.k_p:5.1f} {r.k_d:5.1f} "
                     f"{dl:>6} {m.damping_ratio:10.4f} {m.frequency_rad_s:9.4f} "
                     f"{m.period_s:8.3f} {m.real_part_1_s:9.4f} {m.participation:5.2f} "
                     f"{r.n_unstable:4d}  {r.slowest_eigenvalue.real:8.4f}"
                     f"{abs(r.slowest_eigenvalue.imag):+.3f}j {', '.join(r.slowest_states)}")
    return "\n".join(lines)


def main() -> None:  # pragma: no cover - exercised by hand
    for gb in ((0.0, 10.0, 0.0), (4.0, 0.0, 0.0)):
        ref = reference_swing_frequencies(gb)
        print(f"gamma_bar = {list(gb)}: point-mass swing, free vehicles "
              f"{ref['free']:.4f} rad/s (T {2 * math.pi / ref['free']:.3f} s), pinned "
              f"{ref['pinned']:.4f} rad/s (T {2 * math.pi / ref['pinned']:.3f} s)")  # fmt: skip
    print(format_table(swing_table()))
    print("\nEq. 47's terms apart (k_p alone, k_d alone with either sign), delay 4/8 ticks:")
    print(format_table(swing_table(laws=("paper", "feedforward"), delays=(4,),
                                   pc_gains=((9.0, 0.0), (0.0, 2.0), (0.0, -2.0)))))


if __name__ == "__main__":  # pragma: no cover
    main()
