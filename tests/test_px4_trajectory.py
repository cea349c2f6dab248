"""PX4's jerk-limited set-point generator against closed-form jerk-limited profiles."""

import math

import numpy as np
import pytest

from slungload.control.px4_trajectory import (
    Px4Trajectory,
    braking_speed_m_s,
    simulate,
    velocity_step_time_s,
)

DT = 0.01


def _velocity_step(settings, n=600):
    # a target so far away that the velocity target is the cruise speed from the start
    return simulate(settings, (5000.0, 0.0, 0.0), n)


@pytest.mark.parametrize("acc, jerk, cruise", [(3.0, 4.0, 5.0), (2.0, 1.0, 4.0),
                                               (3.0, 4.0, 3.0), (5.0, 20.0, 8.0)])
def test_velocity_step_time_and_peaks_match_the_closed_form(acc, jerk, cruise):
    s = Px4Trajectory(MPC_ACC_HOR=acc, MPC_JERK_AUTO=jerk, MPC_XY_CRUISE=cruise,
                      MPC_XY_TRAJ_P=1.0)
    r = _velocity_step(s)
    v, a = r["v"][:, 0], r["a"][:, 0]
    t_go = velocity_step_time_s(cruise, acc, jerk)
    reached = r["t_s"][np.argmax(v >= cruise - 1e-9)]
    assert v.max() == pytest.approx(cruise, abs=1e-9)  # no overshoot of the target speed
    assert reached == pytest.approx(t_go, abs=DT + 1e-9)
    peak_closed = acc if cruise >= acc**2 / jerk else math.sqrt(cruise * jerk)
    assert a.max() == pytest.approx(peak_closed, abs=jerk * DT)
    assert a.max() <= acc + 1e-12


def test_acceleration_is_continuous_and_jerk_bounded_on_a_rest_to_rest_move():
    s = Px4Trajectory()
    r = simulate(s, (20.0, 0.0, 0.0), 3000)
    da = np.diff(r["a"][:, 0])
    assert np.abs(da).max() <= s.MPC_JERK_AUTO * DT * (1 + 1e-9)
    assert np.abs(r["a"][:, 0]).max() <= s.MPC_ACC_HOR + 1e-12
    assert r["v"][:, 0].max() == pytest.approx(s.MPC_XY_CRUISE, abs=1e-9)
    assert r["r"][-1, 0] == pytest.approx(20.0, abs=1e-3)  # arrives
    assert r["r"][:, 0].max() <= 20.0 + 1e-3  # without passing the target


def test_short_move_peak_speed_is_the_braking_speed_bound():
    # a 2 m move: the P gain and the braking speed bound the speed, not the cruise speed
    s = Px4Trajectory(MPC_XY_TRAJ_P=1.0)
    r = simulate(s, (2.0, 0.0, 0.0), 1500)
    assert r["v"][:, 0].max() < min(s.MPC_XY_CRUISE, braking_speed_m_s(4.0, 3.0, 2.0))


def test_braking_speed_is_the_root_and_a_stop_from_it_fits_the_distance():
    j, a = 4.0, 3.0
    for d in (0.5, 5.0, 20.0, 200.0):
        v = braking_speed_m_s(j, a, d)
        assert v**2 + 4 * a * a / j * v - 2 * a * d == pytest.approx(0.0, abs=1e-9 * d)
        # the time-optimal jerk-limited stop from v (zero acceleration at both ends) is
        # symmetric: distance v T / 2 with T = velocity_step_time_s(v)
        assert v * velocity_step_time_s(v, a, j) / 2 <= d


def test_axes_are_synchronised_they_arrive_together():
    s = Px4Trajectory(MPC_XY_TRAJ_P=1.0)
    r = simulate(s, (3000.0, 1000.0, 0.0), 800)
    v = r["v"]
    # both axes reach their share of the cruise speed at the same tick
    vx_end, vy_end = v[-1, 0], v[-1, 1]
    assert vy_end / vx_end == pytest.approx(1 / 3, rel=1e-6)
    tx = np.argmax(v[:, 0] >= vx_end - 1e-9)
    ty = np.argmax(v[:, 1] >= vy_end - 1e-9)
    alone = velocity_step_time_s(vy_end, s.MPC_ACC_HOR, s.MPC_JERK_AUTO) / DT
    assert tx * DT == pytest.approx(velocity_step_time_s(vx_end, 3.0, 4.0), abs=DT)
    assert abs(int(tx) - int(ty)) <= 3  # re-planned every tick: a few ticks apart
    assert ty > 1.5 * alone  # where the y axis alone would have arrived
    # and the slower axis is not at its own limits: the shorter profile was stretched
    assert np.abs(r["a"][:, 1]).max() < s.MPC_ACC_HOR


def test_lagging_vehicle_stops_the_trajectory():
    s = Px4Trajectory()
    free = simulate(s, (20.0, 0.0, 0.0), 300)
    held = simulate(s, (20.0, 0.0, 0.0), 300, vehicle_follows=False)
    # the vehicle held at the start: the trajectory waits once it is MPC_XY_ERR_MAX ahead
    assert held["r"][-1, 0] <= s.MPC_XY_ERR_MAX + 0.05
    assert free["r"][-1, 0] > 3 * s.MPC_XY_ERR_MAX
    off = simulate(Px4Trajectory(MPC_XY_ERR_MAX=0.0), (20.0, 0.0, 0.0), 300,
                   vehicle_follows=False)
    assert off["r"][-1, 0] == pytest.approx(free["r"][-1, 0])  # 0 switches the stretch off


def test_vertical_move_uses_the_climb_speed_and_upward_acceleration():
    s = Px4Trajectory(MPC_XY_TRAJ_P=1.0)
    r = simulate(s, (0.0, 0.0, -500.0), 600)
    assert r["v"][:, 2].min() == pytest.approx(-s.MPC_Z_V_AUTO_UP, abs=1e-9)
    # 3 m/s < a^2/j = 4 m/s: the acceleration limit is not reached, the peak is sqrt(v j)
    peak = min(s.MPC_ACC_UP_MAX, math.sqrt(s.MPC_Z_V_AUTO_UP * s.MPC_JERK_AUTO))
    assert r["a"][:, 2].min() == pytest.approx(-peak, abs=s.MPC_JERK_AUTO * DT)
    down = simulate(Px4Trajectory(MPC_XY_TRAJ_P=1.0, MPC_JERK_AUTO=20.0), (0, 0, 500.0), 600)
    assert down["v"][:, 2].max() == pytest.approx(s.MPC_Z_V_AUTO_DN, abs=1e-9)
    assert down["a"][:, 2].max() == pytest.approx(s.MPC_ACC_DOWN_MAX, abs=20.0 * DT)


@pytest.mark.slow
def test_flight_software_with_px4_generator_agrees_between_engines_and_feeds_a_pc():
    from slungload.sim.runner import run_scenario
    from slungload.sim.scenario import load_scenario

    sc = load_scenario("case2").updated({"setpoint_generator": "px4"})
    a = run_scenario(sc, True, duration_s=4.0, engine="compiled")
    b = run_scenario(sc, True, duration_s=4.0, engine="stepped")
    assert a.summary["setpoint_generator"] == "px4"
    for k in ("r1_ned_m", "zeta_rad", "a_pc_1_ned_m_s2"):
        np.testing.assert_allclose(a.series[k], b.series[k], rtol=1e-9, atol=1e-9)
    # the feedforward law: a_PC added after the profile, in the command stage. The two laws
    # differ only in where a_PC enters: the first tick (a_PC computed, not yet flown) is
    # the same bit for bit, and every later tick's vehicle differs
    ff = run_scenario(sc, True, duration_s=4.0, pc_law="feedforward")
    assert np.any(a.series["a_pc_1_ned_m_s2"][0] != 0.0)
    for k in ("a_pc_1_ned_m_s2", "r1_ned_m", "zeta_rad"):
        np.testing.assert_array_equal(ff.series[k][0], a.series[k][0])
    moved = np.any(ff.series["r1_ned_m"][1:] != a.series["r1_ned_m"][1:], axis=1)
    assert moved.all()
