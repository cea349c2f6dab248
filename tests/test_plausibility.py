"""The plausibility rules of slungload.sim.plausibility against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slungload.model.rotor import hover_solution
from slungload.model.trim import tilt_from_vertical_deg
from slungload.params import ParameterError
from slungload.sim.plausibility import (
    check_plausible,
    envelope,
    estimate_problem,
    hover_demand_n,
    series_envelope_violation,
    thrust_capacity_n,
)
from slungload.sim.scenario import load_scenario


def test_tilt_is_the_angle_from_vertical():
    assert tilt_from_vertical_deg([0.0, 0.0, -10.0]) == 0.0  # straight up (NED)
    assert tilt_from_vertical_deg([10.0, 0.0, -10.0]) == pytest.approx(45.0)
    assert tilt_from_vertical_deg([1.0, 0.0, -math.sqrt(3.0)]) == pytest.approx(30.0)


def test_demand_in_still_air_is_the_point_mass_hover():
    """Still air: the vertical thrust of both vehicles carries both vehicles and the
    payload (m_l g / 2 + m g each), the horizontal parts cancel."""
    sc = load_scenario("case2")
    f = hover_demand_n(sc, 100.0)
    g, m = sc.system.g_m_s2, sc.system.vehicle.mass_kg
    assert -f[:, 2].sum() == pytest.approx((2 * m + 100.0) * g, rel=1e-12)
    assert f[:, :2].sum(axis=0) == pytest.approx([0.0, 0.0], abs=1e-9)


def test_wind_adds_the_drag_of_the_vehicles_and_the_payload():
    sc = load_scenario("case2")
    w = 20.0
    windy = sc.updated({"system.environment.wind_ned_m_s": [w, 0.0, 0.0]})
    extra = hover_demand_n(windy, 100.0) - hover_demand_n(sc, 100.0)
    v, p = sc.system.vehicle, sc.system.payload
    from slungload.sim.plausibility import _air_density

    rho = _air_density(sc)
    drag = 0.5 * rho * w**2 * (v.drag_area_x_m2 + p.reference_area_m2 * p.drag_coefficient / 2)
    assert extra[:, 0] == pytest.approx([-drag, -drag], rel=1e-12)  # thrust leans into it


def test_capacity_is_the_rotors_at_full_speed():
    sc = load_scenario("case2")
    more = sc.updated({"system.rotor.max_speed_rad_s": 2 * sc.system.rotor.max_speed_rad_s})
    assert thrust_capacity_n(more) == pytest.approx(4 * thrust_capacity_n(sc), rel=1e-12)
    one = hover_solution(sc.system.rotor.max_speed_rad_s, 1.2, sc.system.propeller,
                         sc.system.rotor).thrust  # fmt: skip
    assert thrust_capacity_n(sc) == pytest.approx(8 * one, rel=0.05)  # site air near 1.2


def test_the_largest_liftable_payload_is_the_boundary():
    """The refusal switches where the demand crosses the capacity (bisection on the mass)."""
    sc = load_scenario("case2")
    cap = thrust_capacity_n(sc)
    lo, hi = 1.0, 1e5
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = np.linalg.norm(hover_demand_n(sc, mid), axis=1).max() <= cap
        lo, hi = (mid, hi) if ok else (lo, mid)
    check_plausible(sc.updated({"system.payload.mass_kg": 0.999 * lo}))
    with pytest.raises(ParameterError, match="system.payload.mass_kg = .*cannot lift"):
        check_plausible(sc.updated({"system.payload.mass_kg": 1.001 * lo}))


@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_the_paper_cases_are_plausible(case):
    check_plausible(load_scenario(case))


def test_a_fall_through_the_ground_is_found_with_its_time():
    sc = load_scenario("case2")
    env = envelope(sc)
    t = np.arange(0.0, 10.0, 0.01)
    z0 = -20.0
    fall = z0 + 0.5 * 9.80665 * t**2  # reaches z = 0 at t = sqrt(40 / g) = 2.02 s
    r = np.stack([np.zeros_like(t), np.zeros_like(t), fall], axis=1)
    series = {"t_s": t, "r1_ned_m": r, "r2_ned_m": r + [0, 10, 0],
              "r_payload_ned_m": r + [0, 5, 14]}  # fmt: skip
    why = series_envelope_violation(env, series)
    t_hit = math.sqrt(2 * (20.0 - 14.0) / 9.80665)  # the payload, 14 m lower, hits first
    assert why.startswith(f"t = {t[np.searchsorted(t, t_hit)]:.3f} s") and "payload below the " \
        "ground" in why
    still = {k: (v if k == "t_s" else np.broadcast_to(v[:1], v.shape)) for k, v in series.items()}
    assert series_envelope_violation(env, still) is None


def test_estimates_outside_their_range_are_flagged():
    assert estimate_problem(-140.0, (1.0, 500.0)) == "-140 kg is not a physical mass"
    assert "outside" in estimate_problem(900.0, (1.0, 500.0))
    assert estimate_problem(100.0, (1.0, 500.0)) is None
    assert estimate_problem(None, (1.0, 500.0)) is None
