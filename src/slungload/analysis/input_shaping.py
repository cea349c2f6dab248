"""The swing mode the ``shaper`` payload controller cancels, for a scenario.

The input shaper (:mod:`slungload.control.input_shaper`) cancels one mode: the swing of
the closed loop, not the free pendulum. The cascade's position loop holds the vehicles,
so the hooks move with the payload and the swing is a 0.74 rad/s mode with damping ratio
0.058 in Case 2 (PC off, default gains; :mod:`slungload.analysis.closed_loop`), where the
free-vehicle pendulum would be 1.09 rad/s. The shaper tunes itself to that mode at the
start of every run where the scenario gives no ``payload_control.shaper_frequency_rad_s``
/ ``shaper_damping_ratio`` (its ``prepare``); :func:`shaper_mode` shows the mode it will
use, taken from the flight software's own tick linearised at the on-board model
(:mod:`slungload.sim.onboard_model`: the on-board cable length and payload mass, known or
the prior, never the true one), the scenario's delay and the cascade ``gains``.
"""

from __future__ import annotations

from slungload.control.cascade import CascadeGains
from slungload.sim.loop_modes import OnboardLoop, SwingMode
from slungload.sim.onboard_model import onboard_model
from slungload.sim.scenario import Scenario

__all__ = ["shaper_mode"]


def shaper_mode(scenario: Scenario, gains: CascadeGains | None = None) -> SwingMode:
    """The closed loop's swing mode (PC off) at ``scenario``'s on-board model, with the
    cascade ``gains`` (default :class:`CascadeGains`'s); memoised per process."""
    return OnboardLoop(onboard_model(scenario), gains or CascadeGains()).swing_mode()
