"""Tuning the ``shaper`` payload controller from the linearised closed loop.

The input shaper (:mod:`slungload.control.input_shaper`) cancels one mode: the swing of
the closed loop, not the free pendulum. The cascade's position loop holds the vehicles,
so the hooks move with the payload and the swing is a 0.74 rad/s mode with damping ratio
0.058 in Case 2 (PC off, default gains; :mod:`slungload.analysis.closed_loop`), where the
free-vehicle pendulum would be 1.09 rad/s. :func:`shaper_mode` takes that mode from the
flight software's own tick linearised at the hover of the scenario's formation, with the
model the flight computers have: the on-board cable length (``estimation.cable_length_m``)
and payload mass (``estimation.payload_mass_kg``, or the prior
``estimation.payload_mass_prior_kg`` when the mass is not known on board; never the true
one), the scenario's delay, cascade gains and set-point generator, payload control
off (the shaper adds no feedback). A cable of another length than the on-board one
therefore detunes the shaper, as it would in flight.

:func:`tune_shaper` writes the mode into a scenario's ``payload_control.shaper_frequency_
rad_s`` and ``shaper_damping_ratio`` (fields it already gives are kept). Each distinct
model is linearised once per process (a few seconds).
"""

from __future__ import annotations

import json

import numpy as np

from slungload.analysis.closed_loop import SwingMode, swing_mode
from slungload.control.cascade import CascadeGains
from slungload.params import ParameterError, SystemParams
from slungload.sim.scenario import Scenario

__all__ = ["onboard_system", "shaper_mode", "tune_shaper"]

_MEMO: dict[str, SwingMode] = {}
_MEMO_SIZE = 32


def onboard_system(scenario: Scenario) -> SystemParams:
    """``scenario``'s system as the flight computers model it: the on-board cable length
    and payload mass (known, or else the prior) in place of the true ones."""
    # the scenario's own formation (the default one is the paper's, wider than a short
    # cable allows)
    d = scenario.system.model_dump(mode="json", exclude={"sampling"})
    d["cable"]["length_m"] = scenario.onboard_cable_length_m
    est = scenario.estimation
    m_onboard = est.payload_mass_kg if est.payload_mass_kg is not None else \
        est.payload_mass_prior_kg  # fmt: skip
    if m_onboard is None:
        raise ParameterError("the shaper's tuning needs estimation.payload_mass_kg or "
                             "estimation.payload_mass_prior_kg (the on-board model's payload "
                             "mass; the flight software never reads the true one)")
    d["payload"]["mass_kg"] = m_onboard
    return SystemParams.model_validate(d)


def shaper_mode(scenario: Scenario, gains: CascadeGains | None = None,
                generator_bandwidth_rad_s: float = 1.0) -> SwingMode:  # fmt: skip
    """The closed loop's swing mode (PC off) at ``scenario``'s on-board model (module
    docstring); memoised per process."""
    gains = gains or CascadeGains()
    system = onboard_system(scenario)
    gamma_bar = tuple(float(v) for v in scenario.formation.gamma_bar_m)
    ini = scenario.initial
    r_mid = tuple(float(v) for v in (np.asarray(ini.r1_ned_m) + np.asarray(ini.r2_ned_m)) / 2)
    delay = scenario.sensors.delay_samples
    key = json.dumps([system.model_dump(mode="json"), gamma_bar, r_mid, delay,
                      gains.model_dump(mode="json"), generator_bandwidth_rad_s], sort_keys=True)
    hit = _MEMO.get(key)
    if hit is None:
        hit = swing_mode("off", gains=gains, delay_ticks=delay, gamma_bar_m=gamma_bar,
                         generator_bandwidth_rad_s=generator_bandwidth_rad_s, system=system,
                         r_mid_ned_m=r_mid)  # fmt: skip
        if len(_MEMO) >= _MEMO_SIZE:
            _MEMO.clear()
        _MEMO[key] = hit
    return hit


def tune_shaper(scenario: Scenario, gains: CascadeGains | None = None,
                generator_bandwidth_rad_s: float = 1.0) -> Scenario:  # fmt: skip
    """``scenario`` with ``payload_control.shaper_frequency_rad_s`` and
    ``shaper_damping_ratio`` set to :func:`shaper_mode`'s natural frequency (rad/s) and
    damping ratio, where they are not set already."""
    pc = scenario.payload_control
    if pc.shaper_frequency_rad_s is not None and pc.shaper_damping_ratio is not None:
        return scenario
    mode = shaper_mode(scenario, gains, generator_bandwidth_rad_s)
    changes = {}
    if pc.shaper_frequency_rad_s is None:
        changes["payload_control.shaper_frequency_rad_s"] = mode.frequency_rad_s
    if pc.shaper_damping_ratio is None:
        changes["payload_control.shaper_damping_ratio"] = mode.damping_ratio
    return scenario.updated(changes)
