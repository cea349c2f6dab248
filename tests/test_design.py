"""`slungload design`: the fading-factor rule reproduces the paper's, the cascade's
margins agree with an independent frequency sweep, and the scenario schema accepts
designed gains of either sign."""

import math

import numpy as np
import pytest

from slungload.control.cascade import CascadeGains
from slungload.sim.scenario import load_scenario
from slungload.studies.design import cascade_margins, fading_factor_for


def test_fading_factor_rule_gives_the_papers_beta_at_its_swing():
    assert fading_factor_for(0.739, 0.01) == pytest.approx(0.998, abs=1e-12)
    # a faster swing, a shorter memory
    assert fading_factor_for(2.34, 0.01) < 0.995


def _crossover(loop_fn, lo=1e-2, hi=1e3):
    """|L(jw)| = 1 by bisection on log w, and the phase margin there (deg)."""
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if abs(loop_fn(mid)) > 1:
            lo = mid
        else:
            hi = mid
    w = math.sqrt(lo * hi)
    return w, 180.0 + math.degrees(np.angle(loop_fn(w)))


@pytest.mark.parametrize("tau_m", [0.05, 0.03])
def test_rate_loop_margin_against_a_direct_sweep(tau_m):
    """The rate loop L(s) = (P + I/s + D s/(1 + s dt)) e^{-s dt} / ((tau s + 1) s), with
    the delay exact here (python-control's uses a Pade approximant): crossover and phase
    margin agree within 1 %."""
    g, dt = CascadeGains(), 0.01

    def loop(w):
        s = 1j * w
        pid = g.rate_p + g.rate_i / s + g.rate_d * s / (1 + s * dt)
        return pid * np.exp(-s * dt) / ((tau_m * s + 1) * s)

    w_c, pm = _crossover(loop)
    m = cascade_margins(g, tau_m, dt)["rate_roll_pitch"]
    assert m["crossover_rad_s"] == pytest.approx(w_c, rel=0.01)
    assert m["phase_margin_deg"] == pytest.approx(pm, rel=0.01)
    assert all(v["phase_margin_deg"] > 30 for v in cascade_margins(g, tau_m, dt).values())


def test_negative_designed_gains_are_accepted():
    sc = load_scenario("lab-quad").updated({"payload_control.k_p_m_rad_s2": -2.5,
                                            "payload_control.k_d_m_rad_s": -0.5})
    assert sc.payload_control.k_p_m_rad_s2 == -2.5 and sc.payload_control.k_d_m_rad_s == -0.5
