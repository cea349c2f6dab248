"""The long-horizon payload MPC (control/swing_mpc.py, sim/mpc_prediction.py): its QP
against an independent dense solution, the swing limit on the prediction, the prediction
model against the closed-loop analysis, determinism and the checks of its settings."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize

from slungload.analysis.closed_loop import build_closed_loop, closed_loop_modes, law_parameters
from slungload.control.cascade import CascadeGains
from slungload.control.closing import fastest_closing
from slungload.control.payload_mpc import MPCSpec, TransportSettings
from slungload.control.setpoint import SetpointSmoother
from slungload.control.swing_mpc import SwingMPC, block_lengths
from slungload.params import ParameterError
from slungload.sim.mpc_prediction import prediction_for
from slungload.sim.onboard_model import onboard_model
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario
from swing_reference import CASE2_SWING_PERIOD_S

EXACT = {"swing_max_iter": 50000, "eps_abs": 1e-6, "eps_rel": 1e-6, "polishing": True}


@pytest.fixture(scope="module")
def case2():
    return load_scenario("case2").updated({"mpc.mode": "transport"})


@pytest.fixture(scope="module")
def model(case2):
    return prediction_for(onboard_model(case2), CascadeGains(), "feedforward")


def transport(case2, model, **spec) -> SwingMPC:
    return SwingMPC(model, case2.mpc.model_copy(update=spec), scenario=case2,
                    smoother=SetpointSmoother())  # fmt: skip


def random_problem(mpc: SwingMPC, rng):
    """A state near the hover (positions metres off, small swing), agent 2's fixed input
    and a transport target from the set point's offset."""
    n = mpc.model.n_states
    x0 = 1e-2 * rng.standard_normal(n)
    u2 = rng.uniform(-0.5, 0.5, 2)
    mpc._sp_r = {i: tuple(np.r_[rng.uniform(-5, 5, 2), -20.0] + mpc._offsets[i]) for i in (1, 2)}
    mpc._sp_v = {i: (0.0, 0.0, 0.0) for i in (1, 2)}
    tr, tv = mpc._target(0, None)
    return x0, u2, tr, tv


def test_block_lengths_fill_the_horizon():
    b = block_lengths(1000, 8, 20)
    assert b[0] == 20 and sum(b) == 1000 and len(b) == 8
    assert all(x < y for x, y in zip(b[1:-1], b[2:], strict=False))
    with pytest.raises(ParameterError):
        block_lengths(10, 8, 5)


def test_closing_profile_is_the_trapezoid():
    """20 m at 0.5 m/s^2 and 2 m/s: 4 s up, 6 s cruise, 4 s down (14 s)."""
    tau = [0.0, 2.0, 4.0, 7.0, 10.0, 12.0, 14.0, 20.0]
    d, rate = fastest_closing(20.0, 0.0, 0.5, 2.0, tau)
    np.testing.assert_allclose(d, [20.0, 19.0, 16.0, 10.0, 4.0, 1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rate, [0.0, -1.0, -2.0, -2.0, -2.0, -1.0, 0.0, 0.0], atol=1e-12)


def test_qp_vectors_equal_their_slow_forms(case2, model):
    """The precomputed affine maps give the q, l, u the free response gives."""
    mpc = transport(case2, model)
    rng = np.random.default_rng(1)
    for _ in range(3):
        x0, u2, tr, tv = random_problem(mpc, rng)
        q, lo, hi = mpc.qp_vectors(x0, u2, tr, tv)
        y = mpc.free_response(x0, u2)
        np.testing.assert_allclose(q[:mpc._nu], mpc._he.T @ mpc._err0(y, tr, tv),
                                   rtol=1e-9, atol=1e-6 * np.abs(q[:mpc._nu]).max())
        lo2, hi2 = mpc._bounds(y)
        np.testing.assert_allclose(lo, lo2, atol=1e-12)
        np.testing.assert_allclose(hi, hi2, atol=1e-12)


def test_condensed_prediction_matches_the_tick_by_tick_model(case2, model):
    """The condensed free and forced responses equal iterating x+ = A x + B u tick by tick
    with the blocks' inputs (agent 2's shifted by the link delay)."""
    mpc = transport(case2, model)
    rng = np.random.default_rng(2)
    x0, u2, _, _ = random_problem(mpc, rng)
    plan = rng.uniform(-1, 1, (len(mpc.blocks), 4))
    y_cond = mpc.free_response(x0, u2) + (mpc._gam @ plan.ravel())
    ticks = simulate(mpc, x0, u2, plan)
    np.testing.assert_allclose(y_cond, ticks[mpc.points], rtol=1e-7, atol=1e-9)


def simulate(mpc: SwingMPC, x0, u2_fixed, plan) -> np.ndarray:
    """Outputs (absolute) at every tick 0..H of the model under the blocks ``plan``."""
    a, b, c = mpc.model.A, mpc.model.B, mpc._c
    d = mpc.delay_ticks
    ends = np.cumsum(mpc.blocks)
    x = x0.copy()
    out = [c @ x + mpc._values]
    for k in range(mpc.horizon_ticks):
        j1 = int(np.searchsorted(ends, k, side="right"))
        u = np.zeros(4)
        u[0:2] = plan[j1, 0:2]
        if k < d:
            u[2:4] = u2_fixed
        else:
            j2 = int(np.searchsorted(ends, k - d, side="right"))
            u[2:4] = plan[j2, 2:4]
        x = a @ x + b @ u
        out.append(c @ x + mpc._values)
    return np.array(out)


def dense_reference(p_mat, q, a_mat, lo, hi):
    """scipy's SLSQP on min z'Pz/2 + q'z, lo <= A z <= hi (objective scaled to order one)."""
    scale = np.abs(q).max()
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    cons = [{"type": "ineq", "fun": lambda z: (a_mat @ z)[fin_lo] - lo[fin_lo],
             "jac": lambda z: a_mat[fin_lo]},
            {"type": "ineq", "fun": lambda z: hi[fin_hi] - (a_mat @ z)[fin_hi],
             "jac": lambda z: -a_mat[fin_hi]}]  # fmt: skip
    ref = scipy.optimize.minimize(lambda z: (0.5 * z @ p_mat @ z + q @ z) / scale,
                                  np.zeros(q.size), jac=lambda z: (p_mat @ z + q) / scale,
                                  constraints=cons, method="SLSQP",
                                  options={"maxiter": 5000, "ftol": 1e-15})  # fmt: skip
    ref.fun *= scale
    return ref


def test_qp_matches_a_dense_reference_at_random_states(case2, model):
    """OSQP's (polished) solution equals scipy's SLSQP on the same dense QP."""
    mpc = transport(case2, model, **EXACT)
    rng = np.random.default_rng(3)
    p_mat, a_mat = mpc._dense_P, mpc._dense_A
    for _ in range(3):
        x0, u2, tr, tv = random_problem(mpc, rng)
        q, lo, hi = mpc.qp_vectors(x0, u2, tr, tv)
        mpc.last_solution = None
        plan, status, res = mpc.solve(x0, u2, tr, tv)
        assert status == "solved"
        ref = dense_reference(p_mat, q, a_mat, lo, hi)
        assert ref.status in (0, 8), ref.message  # 8: at the line search's precision
        f_osqp = 0.5 * res.x @ p_mat @ res.x + q @ res.x
        assert abs(f_osqp - ref.fun) <= 1e-6 * max(1.0, abs(ref.fun))
        np.testing.assert_allclose(res.x[:mpc._nu], ref.x[:mpc._nu], atol=1e-3)


def test_swing_limit_holds_on_the_prediction(case2, model):
    """A 20 m transfer target with zeta_max = 1 deg: the plan's predicted swing stays
    within 1 deg at the constraint points (slacks zero: the limit can be met) and within
    a hair of it between them; without the limit the same plan swings beyond it."""
    rng = np.random.default_rng(4)
    peaks = {}
    for zmax in (1.0, 45.0):
        mpc = transport(case2, model, zeta_max_deg=zmax, **EXACT)
        x0 = np.zeros(mpc.model.n_states)
        mpc._sp_r = {i: tuple(np.r_[0.0, 0.0, -20.0] + mpc._offsets[i]) for i in (1, 2)}
        tr, tv = mpc._target(0, None)
        plan, status, res = mpc.solve(x0, np.zeros(2), tr, tv)
        assert status == "solved"
        zeta = np.degrees(np.abs(simulate(mpc, x0, np.zeros(2), plan)[:, 0]))
        peaks[zmax] = (float(zeta[mpc.points].max()), float(zeta.max()),
                       float(res.x[mpc._nu:].max()))  # fmt: skip
    at_points, anywhere, slack = peaks[1.0]
    assert at_points <= 1.0 + 1e-4 and slack <= 1e-6
    assert anywhere <= 1.05
    assert peaks[45.0][1] > 1.5  # the limit, not the weights, holds it
    del rng


def test_wind_load_state_is_the_steady_drag_angle(case2, model):
    """The load state: a constant acceleration across the formation line on the payload
    hangs it at atan(a / g) (the closed form of a steady drag), and the observer, fed the
    model's outputs under such a load from rest, converges to it: the swing about the
    equilibrium (``zeta``) goes to zero, the total angle to the drag angle."""
    mpc = transport(case2, model)
    mdl, n = mpc.model, mpc.model.n_states
    assert mdl.n_load == 1 and n == model.n_states + 1
    g = case2.system.g_m_s2
    gain = -mdl.rows["zeta"][0, n - 1]  # steady zeta per m/s^2 of load
    assert abs(gain - 1.0 / g) < 0.02 / g
    load = 0.1  # m/s^2 across the line, a 5 m/s wind's drag on a 100 kg payload's order
    x_true = np.zeros(n)
    x_true[n - 1] = load
    x_hat = np.linalg.lstsq(mpc._obs_c, mpc._obs_c @ x_true, rcond=None)[0]
    for _ in range(600):  # 120 s at the solve rate, no input
        x_true = mpc._a_n @ x_true
        x_pred = mpc._a_n @ x_hat
        x_hat = x_pred + mpc._obs_gain @ (mpc._obs_c @ x_true - mpc._obs_c @ x_pred)
    assert abs(x_hat[n - 1] - load) < 0.02 * load
    zeta_total = float(mdl.rows["zeta_total"][0] @ x_true)
    assert abs(zeta_total - math.atan(load / g)) < 0.03 * load / g
    assert abs(float(mdl.rows["zeta"][0] @ x_hat)) < 1e-2 * load / g


def test_prediction_model_has_the_analysis_swing_mode(case2, model):
    """The MPC's A (paper law, its own a_PC zero) contains the closed loop's swing pole of
    the analysis (PC off: the same loop), to the generator's part, which it does not
    drive."""
    pm = prediction_for(onboard_model(case2), CascadeGains(), "paper")
    m = case2.estimation.payload_mass_kg  # the on-board mass the MPC predicts with
    system = case2.system.model_copy(update={"payload": case2.system.payload.model_copy(
        update={"mass_kg": m})})  # fmt: skip
    loop = build_closed_loop(case2.formation.gamma_bar, delay_ticks=4, system=system,
                             feedforward_payload_kg=m)  # fmt: skip
    modes = closed_loop_modes(loop, law_parameters("off"))
    z_swing = modes.z[modes.swing_index]
    z = np.linalg.eigvals(pm.A)
    assert np.min(np.abs(z - z_swing)) < 1e-6
    assert abs(modes.swing.period_s - CASE2_SWING_PERIOD_S) < 0.05


def test_transport_needs_the_feedforward_law(case2):
    pm = prediction_for(onboard_model(case2), CascadeGains(), "paper")
    with pytest.raises(ParameterError, match="feedforward"):
        SwingMPC(pm, case2.mpc, scenario=case2)
    with pytest.raises(ParameterError, match="delay"):
        SwingMPC(pm, case2.mpc.model_copy(update={"mode": "regulate", "solve_every_ticks": 4}),
                 scenario=case2)
    for bad in ({"zeta_max_deg": 0.0}, {"zeta_max_deg": 50.0}, {"horizon_s": 0.5},
                {"mode": "fast"}):
        with pytest.raises(ValueError):
            MPCSpec(**bad)
    sc = load_scenario("case2").updated({"mpc.mode": "transport"})
    with pytest.raises(ParameterError, match="pc_law"):  # the paper's law named explicitly
        run_scenario(sc, True, payload_controller="mpc", pc_law="paper", duration_s=0.1)
    # with no law named the plug-in flies its own
    run = run_scenario(sc, True, payload_controller="mpc", duration_s=0.3)
    assert run.summary["pc_law"] == "feedforward"


def test_runs_are_deterministic_and_keep_the_bounds(case2):
    """Two runs of the same scenario are bit-identical; the plan's box holds to OSQP's
    tolerance before the clip."""
    a = run_scenario(case2, True, payload_controller="mpc", pc_law="feedforward",
                     duration_s=4.0)  # fmt: skip
    b = run_scenario(case2, True, payload_controller="mpc", pc_law="feedforward",
                     duration_s=4.0)  # fmt: skip
    for key in ("zeta_rad", "r1_ned_m", "a_pc_1_ned_m_s2"):
        np.testing.assert_array_equal(a.series[key], b.series[key])
    mpc = a.plugins["payload_controller"]
    assert isinstance(mpc, SwingMPC) and mpc.fallback_count == 0
    assert len(mpc.stats.solve_s) == 4.0 / 0.01 / mpc.every
    assert max(mpc.stats.bound_violation) <= 1e-2  # OSQP's tolerance; the block is clipped
    assert np.all(np.abs(mpc._u1) <= mpc.spec.a_max_m_s2)
    # transport: the set point moves towards the goal from the start
    assert a.series["r1_ned_m"][-1, 0] > 1.0
    assert np.all(a.series["a_pc_1_ned_m_s2"][:, 2] == 0.0)  # it plans horizontally only


@pytest.mark.slow
def test_transport_meets_the_swing_free_targets():
    """Case 2 in transport: t_m <= 25 s with max |zeta| <= 3 deg; with zeta_max = 2 deg the
    closed loop's swing stays below 2.2 deg. Case 3: t_m <= 35 s, max |zeta| <= 3 deg."""
    runs = {}
    for case, zmax in (("case2", None), ("case2", 2.0), ("case3", None)):
        sc = load_scenario(case).updated({"mpc.mode": "transport"})
        if zmax is not None:
            sc = sc.updated({"mpc.zeta_max_deg": zmax})
        r = run_scenario(sc, True, payload_controller="mpc", pc_law="feedforward")
        zeta_max_deg = float(np.degrees(np.abs(r.series["zeta_rad"])).max())
        runs[case, zmax] = (r.indicators.t_m_s, zeta_max_deg)
    assert runs["case2", None][0] <= 25.0 and runs["case2", None][1] <= 3.0
    assert runs["case2", 2.0][1] < 2.2
    assert runs["case3", None][0] <= 35.0 and runs["case3", None][1] <= 3.0


def test_long_horizon_modes_refuse_the_px4_generator():
    """The prediction model is linearised with the 'smoother' generator: a run that flies
    PX4's generator must not get a plan made for another one."""
    from types import SimpleNamespace

    from slungload.control.swing_mpc import MPC_PLUGIN

    sc = load_scenario("case2").updated({"mpc.mode": "transport"})
    ctx = SimpleNamespace(scenario=sc, trajectory=object())
    with pytest.raises(ParameterError, match="'smoother' set-point generator"):
        MPC_PLUGIN.prepare(ctx)


def test_the_retired_lq_mode_points_to_its_replacement(capsys):
    """``mpc.mode = 'lq'`` and its own settings are one-line errors naming what replaces
    them; ``mpc`` means the transport mode everywhere by default."""
    from slungload.cli import main

    sc = load_scenario("case2")
    with pytest.raises(ParameterError, match=r"mpc.*mode = 'lq' is retired.*use 'transport'"):
        sc.updated({"mpc.mode": "lq"})
    with pytest.raises(ParameterError, match=r"horizon_steps, rho: settings of the retired "
                                             r"mode 'lq'"):
        sc.updated({"mpc.horizon_steps": 15, "mpc.rho": 1.0})
    assert sc.mpc.mode == MPCSpec().mode == "transport"
    assert main(["run", "case2", "--payload-controller", "mpc", "--mpc-mode", "lq"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'lq' is retired" in err[0]


def test_the_transport_table_sets_the_closing_acceleration(case2, model, tmp_path):
    """``[mpc.transport] closing_accel_m_s2`` is the target path's: from rest 20 m short of
    Case 2's reference, the target midpoint moves 0.5 a tau^2 at speed a tau until the
    speed limit, for a = 0.25 and 1.0 m/s^2. The flat field it replaced is an error naming
    its new place; the table reads from a file."""
    for acc in (0.25, 1.0):
        mpc = transport(case2, model, transport=TransportSettings(closing_accel_m_s2=acc))
        target_r, target_v = mpc._target(0, None)
        tau = mpc.points * mpc.dt_s
        early = tau < mpc.speed_limit_m_s / acc
        assert early.sum() >= 3 and not early.all()
        np.testing.assert_allclose(target_r[early, 0], 0.5 * acc * tau[early] ** 2, atol=1e-9)
        np.testing.assert_allclose(target_v[early, 0], acc * tau[early], atol=1e-9)
    with pytest.raises(ParameterError, match=r"Scenario.mpc: transport_accel_m_s2 has moved "
                                             r"to mpc.transport.closing_accel_m_s2 \(field "
                                             r"closing_accel_m_s2 of table \[mpc.transport\]"):
        case2.updated({"mpc.transport_accel_m_s2": 0.7})
    path = tmp_path / "s.toml"
    case2.to_toml(path)
    path.write_text(path.read_text().replace("closing_accel_m_s2 = 0.5",
                                             "closing_accel_m_s2 = 0.8"))
    assert load_scenario(path).mpc.transport.closing_accel_m_s2 == 0.8
    with pytest.raises(ParameterError, match=r"mpc.regulate: unknown field"):
        case2.updated({"mpc.regulate": {"closing_accel_m_s2": 0.5}})
