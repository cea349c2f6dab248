"""Full-length runs of the paper's cases (slow: run with `pytest -m slow`).

They check what is asked of the reproduction with the default (tuned) cascade and the
paper's payload-control law as printed: Case 1's mass estimate and attitude, the swing
estimate's accuracy, the effect of payload control in Cases 2 and 3, and that collision
avoidance keeps Case 3's close formation outside R_sph during the disturbance.
"""


import numpy as np
import pytest

from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

pytestmark = pytest.mark.slow

PAPER_CHANGE = {"case2": {"t_m_s": -40.9, "I_zeta_deg_s": -42.6, "E_prop_kJ": -40.8},
                "case3": {"t_m_s": -25.7, "I_zeta_deg_s": -44.5, "E_prop_kJ": -25.4}}


@pytest.fixture(scope="module")
def case_runs():
    return {case: {pc: run_scenario(load_scenario(case), pc) for pc in (False, True)}
            for case in ("case2", "case3")}  # fmt: skip


def test_case1_mass_and_attitude():
    r = run_scenario(load_scenario("case1"))
    assert r.mass_estimate_kg == pytest.approx(100.0, rel=0.01)
    s = r.series
    last = s["t_s"] >= s["t_s"][-1] - 10.0
    phi, theta = np.degrees(np.mean(s["eta_1_rad"][last, 0:2], axis=0))
    assert abs(phi - 7.88) < 1.0 and abs(theta - (-0.71)) < 1.0
    assert s["e_r"][-1] < 0.2


@pytest.mark.parametrize("case", ["case2", "case3"])
def test_payload_control_reduces_time_swing_and_energy(case_runs, case):
    off, on = (case_runs[case][pc].indicators.to_dict() for pc in (False, True))
    assert off["completed"] and on["completed"]
    for key, paper in PAPER_CHANGE[case].items():
        change = 100 * (on[key] - off[key]) / off[key]
        assert change < 0, key
        assert abs(change - paper) < 10.0, (key, change, paper)


def test_case2_filter_beats_the_raw_measurement(case_runs):
    r = case_runs["case2"][False]
    s = r.series
    after = s["t_s"] >= 5.0
    raw = np.sqrt(np.mean((s["zeta_m_rad"][after] - s["zeta_rad"][after]) ** 2))
    est = np.sqrt(np.mean((s["zeta_hat_rad"][after] - s["zeta_rad"][after]) ** 2))
    assert est < raw / 3
    assert 1.98e-5 / 2 < r.indicators.R_measured_rad2 < 1.98e-5 * 2


def test_case3_never_inside_the_safety_sphere(case_runs):
    sc = load_scenario("case3")
    for r in case_runs["case3"].values():
        s = r.series
        window = (s["t_s"] >= 29.0) & (s["t_s"] <= 33.0)
        gap = np.linalg.norm(s["r1_ned_m"][window] - s["r2_ned_m"][window], axis=1)
        assert gap.min() > sc.formation.r_sph_m
