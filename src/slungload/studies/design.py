"""Gains designed from the model, for any scenario's vehicles (``slungload design``).

Three parts, each from the scenario's own system (vehicle, rotors, cable, payload):

* **Payload controller (Eq. 47)**: k_p, k_d from the linearised closed loop of the flight
  software's own tick (:mod:`slungload.analysis.closed_loop`, ideal swing estimate t_d
  late). A grid in the swing's natural units (k_p / g and k_d omega_s / g, omega_s the
  loop's swing frequency with payload control off) is searched for the gains with the
  largest swing damping ratio and no unstable mode, then refined about the best by a
  finer grid; with a target damping, the gains of smallest normalised size
  ((k_p / g)^2 + (k_d omega_s / g)^2) that reach it. The sign of either gain is free:
  which sign damps depends on the vehicle, the cable and the cascade.
* **FGDF**: R* is the variance of Eq. 38's measurement error (zeta_m - zeta) in a hover
  run of the scenario (payload control off, the reference held at the start, the
  scenario's sensor noise and wind), so it follows the sensors and the vehicle; the
  fading factor keeps a memory 1 / (1 - beta) of 0.59 swing periods, the ratio of the
  paper's 0.998 at 100 Hz (500 samples, 5 s) to its swing period (8.5 s).
* **Cascade margins** (python-control): gain and phase margins and crossover of each
  loop of :mod:`slungload.control.cascade` broken at its input, one axis at a time,
  continuous-time, inner loops closed: rate (PID on 1/s, the motor lag tau_m and the
  sample delay as a first-order Pade), attitude (P on the closed rate loop / s),
  horizontal velocity (PID on g x the closed attitude loop / s, per unit of
  acceleration) and position (P on the closed velocity loop / s).

:func:`design` returns a :class:`Design`; :meth:`Design.fragment` is the TOML to paste.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slungload.control.cascade import CascadeGains

__all__ = ["Design", "design", "cascade_margins", "fading_factor_for"]

PAPER_MEMORY_PERIODS = 500 * 0.01 / (2 * math.pi / 0.739)
"""The paper's FGDF memory, 1 / (1 - 0.998) samples at 100 Hz, in swing periods (Case 2's
closed-loop swing, 0.739 rad/s): 0.59."""


@dataclass(frozen=True)
class Design:
    """What ``slungload design`` found (units: k_p m/(rad s^2), k_d m/(rad s), R* rad^2,
    frequencies rad/s)."""

    scenario: str
    k_p: float
    k_d: float
    damping_ratio: float
    swing_frequency_rad_s: float
    damping_off: float
    swing_frequency_off_rad_s: float
    target_damping: float | None
    target_met: bool
    r_star_rad2: float
    beta: float
    margins: dict[str, dict[str, float]]
    grid: list[dict[str, float]] = field(default_factory=list)

    def fragment(self) -> str:
        """The TOML fragment to paste into the scenario."""
        return (
            f"# designed by `slungload design {self.scenario}`: swing damping "
            f"{self.damping_ratio:.3f} at {self.swing_frequency_rad_s:.3f} rad/s "
            f"(PC off {self.damping_off:.3f})\n"
            "[payload_control]\n"
            f"k_p_m_rad_s2 = {self.k_p:.4g}\n"
            f"k_d_m_rad_s = {self.k_d:.4g}\n\n"
            "[estimation]\n"
            f"r_star_rad2 = {self.r_star_rad2:.3g}  # Eq. 38's error variance in hover\n"
            f"beta = {self.beta:.4f}  # memory of {PAPER_MEMORY_PERIODS:.2f} swing periods\n"
        )

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "k_p_m_rad_s2": self.k_p, "k_d_m_rad_s": self.k_d,
                "damping_ratio": self.damping_ratio,
                "swing_frequency_rad_s": self.swing_frequency_rad_s,
                "damping_ratio_pc_off": self.damping_off,
                "swing_frequency_pc_off_rad_s": self.swing_frequency_off_rad_s,
                "target_damping": self.target_damping, "target_met": self.target_met,
                "r_star_rad2": self.r_star_rad2, "beta": self.beta,
                "cascade_margins": self.margins, "fragment": self.fragment()}  # fmt: skip


def fading_factor_for(swing_frequency_rad_s: float, dt_s: float) -> float:
    """beta with a memory of :data:`PAPER_MEMORY_PERIODS` swing periods at sample time dt."""
    period = 2 * math.pi / swing_frequency_rad_s
    return 1.0 - dt_s / (PAPER_MEMORY_PERIODS * period)


def _margin(loop) -> dict[str, float]:
    import control

    gm, pm, wcg, wcp = control.margin(loop)

    def num(v):
        v = float(v)
        return v if math.isfinite(v) else None

    return {"gain_margin_db": num(20 * math.log10(gm)) if gm and gm > 0 else None,
            "phase_margin_deg": num(pm), "crossover_rad_s": num(wcp),
            "phase_crossover_rad_s": num(wcg)}  # fmt: skip


def cascade_margins(gains: CascadeGains, motor_time_constant_s: float,
                    dt_s: float) -> dict[str, dict[str, float]]:
    """Margins of the cascade's loops (module docstring), per loop name."""
    import control

    s = control.tf("s")
    num, den = control.pade(dt_s, 1)
    delay = control.tf(num, den)
    motor = 1 / (motor_time_constant_s * s + 1) if motor_time_constant_s > 0 else 1
    out = {}
    inner = None
    for axis, (kp, ki, kd, katt) in {
        "roll_pitch": (gains.rate_p, gains.rate_i, gains.rate_d, gains.att_roll_p),
        "yaw": (gains.rate_yaw_p, gains.rate_yaw_i, 0.0, gains.att_yaw_p),
    }.items():
        pid = kp + ki / s + kd * s / (1 + s * dt_s)  # derivative filtered at the sample rate
        rate_loop = pid * motor * delay / s
        out[f"rate_{axis}"] = _margin(rate_loop)
        rate_closed = control.feedback(rate_loop, 1)
        att_loop = katt * rate_closed / s
        out[f"attitude_{axis}"] = _margin(att_loop)
        if axis == "roll_pitch":
            inner = control.feedback(att_loop, 1)
    vel_pid = gains.vel_xy_p + gains.vel_xy_i / s + gains.vel_xy_d * s / (1 + s * dt_s)
    vel_loop = vel_pid * inner / s  # a = g tilt, tilt set point = a_sp / g: unit gain
    out["velocity_xy"] = _margin(vel_loop)
    pos_loop = gains.pos_xy_p * control.feedback(vel_loop, 1) / s
    out["position_xy"] = _margin(pos_loop)
    return out


def _hover_r_star(scenario, seed: int | None) -> float:
    """Variance of zeta_m - zeta in a hover run of ``scenario`` (PC off)."""
    from slungload.sim.runner import TRANSIENT_S, run_scenario

    ini = scenario.initial
    mid = [(a + b) / 2 for a, b in zip(ini.r1_ned_m, ini.r2_ned_m, strict=True)]
    hover = scenario.updated({
        "reference.segments": [{"t_start_s": 0.0, "r0_ned_m": mid, "v_ned_m_s": [0.0] * 3}],
        "duration_s": TRANSIENT_S + 15.0, "disturbances": [], "payload_changes": [],
    })  # fmt: skip
    from slungload.sim.indicators import measurement_noise_variance

    res = run_scenario(hover, payload_control=False, seed=seed)
    se = res.series  # the whole hover (the indicators stop at t_m, which a hover reaches)
    r = measurement_noise_variance(se["zeta_m_rad"], se["zeta_rad"], se["t_s"], TRANSIENT_S)
    if not np.isfinite(r) or not r > 0:
        raise ValueError(f"scenario {scenario.name!r}: no swing measurement in hover "
                         "(estimation.payload_mass_kg must be set)")  # fmt: skip
    return float(r)


def design(scenario, target_damping: float | None = None, gains: CascadeGains | None = None,
           seed: int | None = None, progress=None) -> Design:  # fmt: skip
    """Design k_p, k_d, R* and beta for ``scenario`` and report the cascade's margins."""
    from slungload.analysis.closed_loop import closed_loop_modes
    from slungload.sim.linear_tick import build_closed_loop, law_parameters

    if scenario.estimation.payload_mass_kg is None:
        raise ValueError(f"scenario {scenario.name!r}: the design needs the payload mass "
                         "on board (estimation.payload_mass_kg)")  # fmt: skip
    gains = gains or CascadeGains()
    ini = scenario.initial
    mid = [(a + b) / 2 for a, b in zip(ini.r1_ned_m, ini.r2_ned_m, strict=True)]
    system = scenario.system.model_copy(update={"payload": scenario.system.payload.model_copy(
        update={"mass_kg": scenario.estimation.payload_mass_kg})})
    loop = build_closed_loop(scenario.formation.gamma_bar_m, gains,
                             scenario.sensors.delay_samples, system=system,
                             r_mid_ned_m=mid)  # fmt: skip
    off = closed_loop_modes(loop, law_parameters("off")).swing
    g = 9.80665
    w_s = off.frequency_rad_s
    rows: list[dict[str, float]] = []

    def evaluate(kp_n, kd_n):
        kp, kd = kp_n * g, kd_n * g / w_s
        modes = closed_loop_modes(loop, law_parameters("paper", kp, kd))
        row = {"k_p": kp, "k_d": kd, "k_p_norm": kp_n, "k_d_norm": kd_n,
               "damping_ratio": modes.swing.damping_ratio,
               "frequency_rad_s": modes.swing.frequency_rad_s,
               "unstable": float(len(modes.unstable))}  # fmt: skip
        rows.append(row)
        if progress is not None:
            progress(row)
        return row

    coarse = [evaluate(a, b) for a in (-0.25, 0.0, 0.25, 0.5, 1.0)
              for b in (-0.5, -0.25, 0.0, 0.25, 0.5, 1.0)]  # fmt: skip

    def pick(candidates):
        stable = [r for r in candidates if r["unstable"] == 0]
        if target_damping is not None:
            ok = [r for r in stable if r["damping_ratio"] >= target_damping]
            if ok:
                return min(ok, key=lambda r: r["k_p_norm"] ** 2 + r["k_d_norm"] ** 2), True
        return (max(stable, key=lambda r: r["damping_ratio"]) if stable else None), False

    best, met = pick(coarse)
    if best is None:
        raise ValueError(f"scenario {scenario.name!r}: no payload-control gains of the "
                         "search keep the closed loop stable")  # fmt: skip
    a0, b0 = best["k_p_norm"], best["k_d_norm"]
    fine = [evaluate(a0 + da, b0 + db) for da in (-0.125, 0.0, 0.125)
            for db in (-0.125, 0.0, 0.125) if (da, db) != (0.0, 0.0)]  # fmt: skip
    best, met = pick([best, *fine])
    r_star = _hover_r_star(scenario, seed)
    beta = fading_factor_for(best["frequency_rad_s"], scenario.sensors.dt_s)
    margins = cascade_margins(gains, scenario.system.rotor.motor_time_constant_s,
                              scenario.sensors.dt_s)  # fmt: skip
    return Design(scenario.name, best["k_p"], best["k_d"], best["damping_ratio"],
                  best["frequency_rad_s"], off.damping_ratio, off.frequency_rad_s,
                  target_damping, met if target_damping is not None else True, r_star, beta,
                  margins, rows)  # fmt: skip


def margins_table(margins: dict[str, dict[str, float]]) -> str:
    """The margins as an aligned text table."""
    lines = [f"{'loop':<20} {'GM dB':>8} {'PM deg':>8} {'w_c rad/s':>10}"]
    for name, m in margins.items():
        def f(v, fmt):
            return format(v, fmt) if v is not None else "inf"
        lines.append(f"{name:<20} {f(m['gain_margin_db'], '8.1f')} "
                     f"{f(m['phase_margin_deg'], '8.1f')} {f(m['crossover_rad_s'], '10.2f')}")
    return "\n".join(lines)
