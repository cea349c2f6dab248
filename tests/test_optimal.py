"""The time-optimal transfer: the acceleration-driven model against the point-mass model,
the analytic floor, a second transcription, and the optimum re-simulated finely."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slungload.model.pointmass import pointmass_model
from slungload.optimal.model import acceleration_model
from slungload.optimal.problem import swing_floor_s, transfer_problem
from slungload.params import ParameterError, PointMassParams
from slungload.sim.scenario import load_scenario

COARSE = 24  # shooting intervals of the default-suite solve


@pytest.fixture(scope="module")
def case2():
    return load_scenario("case2")


@pytest.fixture(scope="module")
def coarse_bound(case2):
    from slungload.optimal.bound import transfer_bound

    return transfer_bound(case2, 2.5, n_intervals=COARSE)


def test_acceleration_model_matches_pointmass_forward_model():
    """The forces of the inverse rows, fed to the model's own y_dot = f(y, u), give back
    the accelerations and the swing acceleration (random states, drag on)."""
    rng = np.random.default_rng(3)
    p = PointMassParams(payload_drag_n_m_s_rad=40.0, payload_mass_kg=80.0).vector()
    am, pm = acceleration_model(), pointmass_model()
    for _ in range(5):
        x = np.zeros(20)
        x[0:3] = [1.0, 5.0, -20.0] + rng.normal(scale=0.3, size=3)
        x[3:6] = [0.0, -5.0, -20.0] + rng.normal(scale=0.3, size=3)
        x[6] = rng.uniform(-0.4, 0.4)
        x[7:14] = rng.normal(size=7)
        x[14:20] = rng.normal(size=6)
        u = np.array(am.forces(x, p)).ravel()
        y_dot = np.array(pm.dynamics(x[:14], u, p)).ravel()
        x_dot = np.array(am.dynamics(x, np.zeros(6), p)).ravel()
        np.testing.assert_allclose(y_dot, x_dot[:14], atol=1e-10)


def test_hover_forces_are_eq22(case2):
    """At rest in the formation the forces are the equilibrium u_bar of Eq. 22."""
    from slungload.model.linear import equilibrium_force

    pr = transfer_problem(case2)
    pm = case2.system.pointmass()
    u = np.array(acceleration_model().forces(pr.x0, pr.params)).ravel()
    np.testing.assert_allclose(u, equilibrium_force(pm, case2.formation.gamma_bar), atol=1e-9)


def test_floor_value_for_case2():
    """2 sqrt(D / (g tan zeta_max)): 13.67 s for 20 m at 2.5 deg."""
    f = swing_floor_s(20.0, math.radians(2.5), 9.80665)
    assert f == pytest.approx(2 * math.sqrt(20 / (9.80665 * math.tan(math.radians(2.5)))))
    assert 13.6 < f < 13.8


def test_limits_under_px4_names(case2):
    """The default profile flies the smoother: its 2 m/s caps MPC_XY_CRUISE; PX4's
    generator settings of paper-calibrated come through by name."""
    from slungload.control.px4_params import load_profile
    from slungload.optimal.limits import transfer_limits

    lim = transfer_limits(case2)
    assert lim.speed_xy_m_s == 2.0 and lim.generator == "smoother"
    cal = load_profile("paper-calibrated").params
    lim2 = transfer_limits(case2, "paper-calibrated")
    assert lim2.acc_xy_m_s2 == cal["MPC_ACC_HOR"]
    assert lim2.jerk_m_s3 == cal["MPC_JERK_AUTO"]
    assert lim2.speed_xy_m_s == cal["MPC_XY_CRUISE"]
    assert lim2.tilt_max_deg == cal["MPC_TILTMAX_AIR"]
    assert 0 < lim2.thrust_min_n < lim2.thrust_max_n


def test_bad_swing_limit_named(case2):
    with pytest.raises(ParameterError, match="zeta_max_deg"):
        transfer_problem(case2, zeta_max_deg=0.0)
    # a value of the wrong type is named too (it was a bare TypeError from math.isfinite)
    for bad in ("2.5", None, True):
        with pytest.raises(ParameterError, match=f"zeta_max_deg = {bad!r}: must be a number"):
            transfer_problem(case2, zeta_max_deg=bad)
    with pytest.raises(ParameterError, match="effort_weight = '1': must be a number"):
        transfer_problem(case2, effort_weight="1")


def test_arrival_faster_than_the_speed_limit_is_refused_before_solving(case2):
    """A last segment faster than the transfer's speed limits cannot be arrived on: a
    one-line error naming the segment's velocity, its speed and the limit, before any solve
    (IPOPT reported only Infeasible_Problem_Detected, exit 1)."""
    from slungload.optimal.bound import transfer_bound
    from slungload.optimal.problem import check_arrival_speed

    three = load_scenario("case3")
    check_arrival_speed(transfer_problem(three))  # Case 3 arrives at 2 m/s, the limit
    fast = three.updated({"reference.segments.1.v_ned_m_s": (2.5, 0.0, 0.0)})
    with pytest.raises(ParameterError, match=r"last reference segment's v_ned_m_s = "
                       r"\[2.5, 0.0, 0.0\] m/s: its horizontal speed 2.5 m/s is above the "
                       r"transfer's limit 2 m/s"):
        transfer_bound(fast, n_intervals=10**9)  # refused before the (impossible) solve
    from slungload.sim.runner import run_scenario

    with pytest.raises(ParameterError, match="horizontal speed 2.5 m/s"):  # the ocp's plan
        run_scenario(fast, True, payload_controller="ocp", duration_s=1.0)
    climb = three.updated({"reference.segments.1.v_ned_m_s": (2.0, 0.0, -3.5)})
    with pytest.raises(ParameterError, match="its climb speed 3.5 m/s is above the "
                       "transfer's limit 3 m/s"):
        check_arrival_speed(transfer_problem(climb))


def test_start_outside_the_formation_named_in_plain_numbers():
    """Case 1 starts off its formation: the error gives both vectors as plain numbers (no
    NumPy scalar reprs) in m."""
    with pytest.raises(ParameterError) as exc:
        transfer_problem(load_scenario("case1"))
    msg = str(exc.value)
    assert "np.float64" not in msg
    assert "initial r1 - r2 = [6.0, 10.4, 0.0] m" in msg and "gamma_bar = [0.0, 10.0, 0.0] m" in msg


@pytest.mark.slow
def test_bound_above_floor_and_resimulated_within_limits(coarse_bound):
    """T* is above the analytic floor; the optimal jerks flown again by CVODES every
    10 ms arrive at rest with no swing and keep every limit: the jerk exactly (held), the
    others within 3 % of their limit between the nodes (the coarse grid's
    interpolation error)."""
    b = coarse_bound
    assert b.solution.success
    assert b.floor_s is not None and b.t_star_s > b.floor_s
    assert b.t_m_s == pytest.approx(b.t_star_s + 5.0)
    assert b.arrival_error < 1e-3
    for c in b.constraints:
        if c.name.startswith("jerk"):
            assert c.peak <= c.limit * (1 + 1e-6), c
        else:  # limits < 0 are negated lower bounds (thrust_min, collision)
            assert c.peak <= c.limit + 0.03 * abs(c.limit), c
    assert "zeta" in b.active  # the optimum rides the swing limit
    assert np.max(np.abs(b.trajectory.x[-1, 6])) < 1e-4


@pytest.mark.slow
def test_cvodes_and_rk4_resimulations_agree(coarse_bound):
    from slungload.optimal.resimulate import resimulate

    b = coarse_bound
    rk = resimulate(b.problem, b.solution, 0.01, "rk4")
    np.testing.assert_allclose(rk.x, b.trajectory.x, atol=1e-6)


@pytest.mark.slow
def test_second_transcription_agrees_within_1_percent(case2, coarse_bound):
    """Trapezoidal collocation on its own grid: T* within 1 % of the shooting's."""
    from slungload.optimal.collocation import solve_collocation

    col = solve_collocation(coarse_bound.problem, 40)
    assert col.success
    assert abs(col.t_f_s - coarse_bound.t_star_s) <= 0.01 * coarse_bound.t_star_s


@pytest.mark.slow
def test_tighter_swing_limit_takes_longer(case2, coarse_bound):
    from slungload.optimal.bound import transfer_bound

    tight = transfer_bound(case2, 1.5, n_intervals=COARSE)
    assert tight.t_star_s > coarse_bound.t_star_s
    assert tight.t_star_s > tight.floor_s


def test_cli_bound_bad_input_exits_2(capsys):
    """Bad swing limits are refused before anything is solved, in one line naming them."""
    from slungload.cli import main

    assert main(["bound", "case2", "--zeta-max", "0"]) == 2
    assert "--zeta-max" in capsys.readouterr().err
    assert main(["bound", "case2", "--sweep", "1,abc"]) == 2
    assert "--sweep" in capsys.readouterr().err
    assert main(["bound", "case2", "--sweep", "1,50"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["slungload: error: --sweep = '1,50': '50' is not a finite number in "
                   "(0, 45) deg"]


def test_bound_sweep_solves_each_limit_once(capsys):
    """A limit listed twice in --sweep (or equal to --zeta-max) is solved and listed once."""
    import json

    from slungload.cli import main

    assert main(["bound", "case2", "--intervals", "10", "--zeta-max", "3",
                 "--sweep", "4,3,4", "--json"]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert [b["zeta_max_deg"] for b in out["sweep"]] == pytest.approx([3.0, 4.0])


def test_too_few_intervals_flag_the_swing_exceeded_between_nodes(capsys):
    """On 10 intervals the optimum's swing exceeds 2.5 deg between the nodes on the 10 ms
    re-simulation (peak above the limit by more than the tolerance): the bound says so (!,
    a warning, ``exceeded_constraints``), not only that the constraint is active."""
    import json

    from slungload.cli import main

    assert main(["bound", "case2", "--intervals", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    zeta = out["constraints"]["zeta"]
    assert zeta["peak"] > zeta["limit"] * 1.005 and "zeta" in out["exceeded_constraints"]
    for name, c in out["constraints"].items():  # exceeded is exactly the peaks above
        above = c["peak"] - c["limit"] > 5e-3 * max(abs(c["limit"]), 1e-9)
        assert above == (name in out["exceeded_constraints"]), name
    assert main(["bound", "case2", "--intervals", "10"]) == 0
    captured = capsys.readouterr()
    assert "  ! zeta" in captured.out
    assert "warning: on the 10 ms re-simulation zeta exceeds its limit" in captured.err


def test_comparison_carries_the_bound_row():
    """compare's JSON has ``bound`` (the first scenario's) and the table a bound row."""
    from slungload.studies.compare import Comparison

    b = {"scenario": "case2", "t_star_s": 16.0, "t_m_s": 21.0, "zeta_max_deg": 2.5}
    c = Comparison([], [], None, [b])
    assert c.to_json()["bound"] == b
    assert "bound (T* 16 s + hold)" in c.markdown() and "| 21 |" in c.markdown()
    assert "bound" not in Comparison([], [], None).to_json()
    assert "did not converge" not in c.markdown()
    failed = Comparison([], [], None, [b | {"success": False}])  # an unconverged bound
    assert "bound (T* 16 s + hold; IPOPT did not converge)" in failed.markdown()


def test_ocp_controller_refuses_the_paper_law(case2):
    """The ocp controller plans through the set-point generators: the paper's law is an
    error naming the law, before any solve."""
    from slungload.sim.runner import run_scenario

    with pytest.raises(ParameterError, match="feedforward"):
        run_scenario(case2, True, pc_law="paper", payload_controller="ocp", duration_s=0.1)


def test_an_ipopt_failure_of_the_ocp_plan_is_a_failed_run(monkeypatch, capsys):
    """IPOPT failing on the ocp controller's plan is a failure of the run (exit 1, one
    line naming IPOPT and its status), not bad input (exit 2)."""
    import dataclasses

    import slungload.optimal.shooting as shooting
    from slungload.cli import main
    from slungload.optimal import controller

    solve = shooting.solve_shooting

    def failing(problem, n_intervals):
        return dataclasses.replace(solve(problem, 10), success=False,
                                   status="Maximum_Iterations_Exceeded")  # fmt: skip

    monkeypatch.setattr(shooting, "solve_shooting", failing)
    controller._plan.cache_clear()
    try:
        code = main(["run", "case2", "--payload-controller", "ocp", "--duration", "10"])
    finally:
        controller._plan.cache_clear()  # no failed plan memoised for other tests
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and "IPOPT did not solve" in err[0]
    assert "Maximum_Iterations_Exceeded" in err[0]


def test_too_few_intervals_are_refused_before_solving(capsys):
    """Below MIN_INTERVALS the NLP has more equalities than unknowns: a one-line error
    naming the value and the least, from Python and from the command line."""
    from slungload.cli import main
    from slungload.optimal.bound import MIN_INTERVALS, transfer_bound

    with pytest.raises(ParameterError, match=f"n_intervals = 9: .*at least {MIN_INTERVALS}"):
        transfer_bound(load_scenario("case2"), 2.5, n_intervals=MIN_INTERVALS - 1)
    assert main(["bound", "case2", "--intervals", "9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--intervals" in err[0] and "[10, 1000]" in err[0]
