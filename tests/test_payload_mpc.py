"""Payload MPC (control/payload_mpc.py): QP against independent dense solutions, the
payload-controller protocol (one step a tick, set points and time from the inputs),
fallbacks, constraints in closed loop through the registry's ``"mpc"`` entry."""

from __future__ import annotations

import logging
import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.optimize

from slungload.control.interface import PAYLOAD_CONTROL_INPUTS, PayloadController
from slungload.control.payload_mpc import (
    MPCSpec,
    PayloadMPC,
    make_mpc,
    make_payload_controller,
)
from slungload.control.payload_pd import payload_pd
from slungload.params import ParameterError
from slungload.sim import registry
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario

EXACT = dict(eps_abs=1e-11, eps_rel=1e-11, max_iter=200000, polishing=True)


R1 = np.array([0.0, 5.0, -20.0])  # NED m
R2 = np.array([0.0, -5.0, -20.0])


@pytest.fixture(scope="module")
def case2():
    return load_scenario("case2")


def tick(mpc: PayloadMPC, k: int, x_hat_1, r1=R1, r2=R2, *, x_hat_2=None, r_sp=None,
         v_sp=(0.0, 0.0, 0.0)) -> dict:  # fmt: skip
    """The protocol's inputs at tick k: both agents see the same positions (no link
    noise), set points default to the positions themselves; r_ref, v_ref are NaN (the MPC
    must not read them)."""
    r_sp_1, r_sp_2 = (r1, r2) if r_sp is None else r_sp
    inputs = {"t_s": np.array([k * mpc.dt_s]), "x_hat_1": np.asarray(x_hat_1, float),
              "r1_1": r1, "r2_1": r2,
              "x_hat_2": np.asarray(x_hat_1 if x_hat_2 is None else x_hat_2, float),
              "r2_2": r2, "r1_2": r1, "r_sp_1": np.asarray(r_sp_1, float),
              "r_sp_2": np.asarray(r_sp_2, float), "v_sp": np.asarray(v_sp, float),
              "r_ref": np.full(3, np.nan), "v_ref": np.full(3, np.nan)}  # fmt: skip
    assert set(inputs) == set(PAYLOAD_CONTROL_INPUTS.names)
    return {name: np.array(v, float) for name, v in inputs.items()}


def condensed(mpc: PayloadMPC, x0):
    """Dense condensed QP in the inputs only, built from A, B, Q, R, P (not from OSQP's
    matrices): cost 0.5 U' H U + g' U."""
    a, b = mpc.model.A, mpc.model.B
    q, r, p = mpc.q, mpc.r, mpc.p_terminal
    n, nx, nu = mpc.spec.horizon_steps, a.shape[0], b.shape[1]
    sx = np.zeros((n * nx, nx))  # x_1..x_N = Sx x0 + Su U
    su = np.zeros((n * nx, n * nu))
    ak = np.eye(nx)
    for k in range(n):
        ak = a @ ak
        sx[k * nx:(k + 1) * nx] = ak
        for j in range(k + 1):
            su[k * nx:(k + 1) * nx, j * nu:(j + 1) * nu] = np.linalg.matrix_power(a, k - j) @ b
    qbar = np.zeros((n * nx, n * nx))
    for k in range(n):
        qbar[k * nx:(k + 1) * nx, k * nx:(k + 1) * nx] = q if k < n - 1 else p
    h = 2 * (su.T @ qbar @ su + np.kron(np.eye(n), r))
    g = 2 * su.T @ qbar @ sx @ x0
    return h, g, sx, su


def test_qp_matches_numpy_kkt_with_fixed_agent2_inputs(case2):
    mpc = make_mpc(case2, MPCSpec(horizon_steps=10, **EXACT))
    x0 = np.zeros(mpc.model.n_states)
    x0[6], x0[13] = math.radians(1.0), math.radians(-0.5)
    x0[0], x0[4] = 0.2, -0.1
    fixed = [np.array([0.1, -0.05])] * mpc.delay_ticks
    plan, status, _ = mpc.solve(x0, fixed)
    assert status == "solved"
    h, g, _, _ = condensed(mpc, x0)
    nu, d = 4, mpc.delay_ticks
    rows = [j * nu + c for j in range(d) for c in (2, 3)]
    e = np.zeros((len(rows), h.shape[0]))
    e[np.arange(len(rows)), rows] = 1.0
    kkt = np.block([[h, e.T], [e, np.zeros((len(rows), len(rows)))]])
    rhs = np.concatenate([-g, np.concatenate(fixed)])
    u_dense = np.linalg.solve(kkt, rhs)[: h.shape[0]].reshape(-1, nu)
    assert np.max(np.abs(u_dense)) < mpc.spec.a_max_m_s2  # no bound active
    np.testing.assert_allclose(plan, u_dense, atol=1e-6, rtol=0)
    # the predicted states satisfy the dynamics
    z = mpc.last_solution
    xs = z[: (mpc.spec.horizon_steps + 1) * mpc.model.n_states].reshape(-1, mpc.model.n_states)
    np.testing.assert_allclose(xs[1:], xs[:-1] @ mpc.model.A.T + plan @ mpc.model.B.T,
                               atol=1e-9)  # fmt: skip


def test_unconstrained_mpc_is_the_lq_regulator(case2):
    """The terminal cost is the Riccati solution: u_0 = -K x0 when nothing is active."""
    mpc = make_mpc(case2, MPCSpec(horizon_steps=8, **EXACT))
    x0 = np.zeros(mpc.model.n_states)
    x0[6] = math.radians(0.5)
    plan, status, _ = mpc.solve(x0)
    assert status == "solved"
    np.testing.assert_allclose(plan[0], -mpc.lq_gain @ x0, atol=1e-7)


def test_qp_with_active_bounds_matches_bounded_least_squares(case2):
    mpc = make_mpc(case2, MPCSpec(horizon_steps=8, a_max_m_s2=0.5, **EXACT))
    x0 = np.zeros(mpc.model.n_states)
    x0[6] = math.radians(4.0)
    plan, status, _ = mpc.solve(x0)
    assert status == "solved"
    h, g, _, _ = condensed(mpc, x0)
    ch = np.linalg.cholesky(h)  # 0.5 U'HU + g'U = 0.5 |L'U + L^-1 g|^2 + const
    amax = mpc.spec.a_max_m_s2
    sol = scipy.optimize.lsq_linear(ch.T, -np.linalg.solve(ch, g), bounds=(-amax, amax),
                                    method="bvls", tol=1e-14)  # fmt: skip
    u_dense = sol.x.reshape(-1, 4)
    assert np.sum(np.isclose(np.abs(u_dense), amax)) >= 2  # bounds are active
    np.testing.assert_allclose(plan, u_dense, atol=1e-6, rtol=0)
    assert np.max(mpc.last_solution[mpc._ix_s:]) < 1e-8  # tilt not active here


def test_pointmass_model_builds_and_damps(case2):
    mpc = make_mpc(case2, MPCSpec(model="pointmass"))
    assert mpc.model.n_states == 14
    z = np.linalg.eigvals(mpc.model.A - mpc.model.B @ mpc.lq_gain)
    s = np.log(z.astype(complex)) / mpc.dt_s
    swing = s[np.argmin(np.abs(np.abs(s.imag) - 1.09))]
    assert swing.real < -0.05


def test_prediction_model_swing_matches_cascade_analysis(case2):
    """The cascade model's open-loop swing mode is the held-vehicle swing of
    analysis.closed_loop (0.739 rad/s, damping 0.058 there with every loop modelled)."""
    mpc = make_mpc(case2)
    s = np.linalg.eigvals(mpc.model.A_c)
    swing = s[np.argmin(np.abs(np.abs(s.imag) - 0.74))]
    assert abs(abs(swing.imag) - 0.739) < 0.02
    zeta = -swing.real / abs(swing)
    assert 0.03 < zeta < 0.1
    cl = np.log(np.linalg.eigvals(mpc.model.A - mpc.model.B @ mpc.lq_gain).astype(complex))
    assert np.max(cl.real) < 0  # LQ closed loop stable


def swing(k: int) -> np.ndarray:
    return np.array([math.radians(2.0) * math.cos(0.7 * k * 0.01), 0.0])


def test_agent2_gets_stage_d_of_the_plan_made_d_ticks_earlier(case2):
    mpc = make_mpc(case2)
    assert isinstance(mpc, PayloadController)
    d = mpc.delay_ticks
    plans, got = [], []
    for k in range(d + 3):
        out = mpc.step(tick(mpc, k, swing(k)))
        assert set(out) == {"a_pc_1", "a_pc_2"}
        plan = mpc.last_solution[mpc._ix_u:mpc._ix_s].reshape(-1, 4).copy()
        plans.append(plan)
        got.append(out["a_pc_2"])
        np.testing.assert_allclose(out["a_pc_1"][0:2], plan[0, 0:2])  # agent 1: stage 0 now
        assert out["a_pc_1"][2] == 0.0
    for k in range(d):
        np.testing.assert_array_equal(got[k], 0.0)  # nothing sent yet
    for k in range(d, d + 3):
        np.testing.assert_allclose(got[k][0:2], plans[k - d][d, 2:4])
        np.testing.assert_allclose(plans[k][0, 2:4], got[k][0:2], atol=1e-3)  # held (to eps)
        assert got[k][2] == 0.0
    np.testing.assert_array_equal(np.asarray(mpc.stats.u_applied)[:, 2:4],
                                  np.asarray(got)[:, 0:2])  # fmt: skip


def test_tick_index_comes_from_the_time_in_order(case2):
    """k = round(t_s / dt): a repeated, skipped or late first tick is refused (agent 2's
    commitments are keyed by tick); reset starts again at tick 0."""
    mpc = make_mpc(case2)
    with pytest.raises(ParameterError, match="tick 1"):
        mpc.step(tick(mpc, 1, swing(1)))  # a run starts at tick 0
    first = mpc.step(tick(mpc, 0, swing(0)))
    with pytest.raises(ParameterError, match="tick 0"):
        mpc.step(tick(mpc, 0, swing(0)))  # the same tick again
    with pytest.raises(ParameterError, match="tick 2"):
        mpc.step(tick(mpc, 2, swing(2)))  # tick 1 skipped
    inputs = tick(mpc, 1, swing(1))
    inputs["t_s"] = inputs["t_s"] + 1e-9  # round-off in t_s: still tick 1
    mpc.step(inputs)
    assert len(mpc.stats.solve_s) == 2
    mpc.reset()
    assert len(mpc.stats.solve_s) == 0
    again = mpc.step(tick(mpc, 0, swing(0)))
    for name in ("a_pc_1", "a_pc_2"):  # OSQP keeps its last iterate: equal to its tolerance
        np.testing.assert_allclose(again[name], first[name], atol=2 * mpc.spec.eps_abs, rtol=0)


def test_acts_on_deviations_from_the_set_points_it_is_given(case2):
    """Shifting every position and set point by the same vector changes nothing (the
    model is in deviations from the inputs' set points); moving only the set points does,
    and the observer reads the vehicles as that far from them. r_ref, v_ref (NaN here)
    are not read."""
    shift = np.array([3.0, -7.0, 1.5])
    step_m = np.array([1.0, 0.0, 0.0])  # set points 1 m north of both vehicles
    base, moved, sp_only = make_mpc(case2), make_mpc(case2), make_mpc(case2)
    for k in range(40):
        xh = swing(k)
        a = base.step(tick(base, k, xh))
        b = moved.step(tick(moved, k, xh, R1 + shift, R2 + shift,
                            r_sp=(R1 + shift, R2 + shift)))  # fmt: skip
        c = sp_only.step(tick(sp_only, k, xh, r_sp=(R1 + step_m, R2 + step_m)))
        for name in ("a_pc_1", "a_pc_2"):
            assert np.all(np.isfinite(a[name]))
            np.testing.assert_allclose(b[name], a[name], atol=1e-9, rtol=0)
    np.testing.assert_allclose(moved.state_estimate, base.state_estimate, atol=1e-9)
    assert np.max(np.abs(c["a_pc_1"] - a["a_pc_1"])) > 1e-3  # the set points matter
    dev = sp_only.state_estimate - base.state_estimate
    # r1 - r1_sp and r2 - r2_sp (agent 2's read through the link) heading for -1 m north
    assert -1.1 < dev[0] < -0.6 and -1.1 < dev[3] < -0.6
    assert np.max(np.abs(dev[[1, 2, 4, 5]])) < 0.05  # east and down untouched


def test_failures_fall_back_to_eq47_counted_and_logged(case2, caplog):
    mpc = make_mpc(case2, MPCSpec(max_iter=1))
    x_hat_1 = np.array([math.radians(3.0), 0.01])
    x_hat_2 = np.array([math.radians(2.5), -0.02])  # agent 2's own (older) copy
    n = mpc.delay_ticks + 2
    with caplog.at_level(logging.WARNING, logger="slungload.control.payload_mpc"):
        for k in range(n):
            out = mpc.step(tick(mpc, k, x_hat_1, x_hat_2=x_hat_2))
    assert mpc.fallback_count == n
    assert mpc.stats.fallback_ticks == list(range(n))
    assert sum("Eq. 47" in r.message for r in caplog.records) == mpc.fallback_count
    np.testing.assert_allclose(out["a_pc_1"], payload_pd(*x_hat_1, R1, R2, 9.0, 2.0))
    # agent 2 falls back on its own estimate
    np.testing.assert_allclose(out["a_pc_2"], payload_pd(*x_hat_2, R1, R2, 9.0, 2.0))
    assert mpc.stats.summary()["fallbacks"] == mpc.fallback_count


def test_reset_refuses_a_run_it_was_not_built_for(case2):
    mpc = make_mpc(case2)
    ok = SimpleNamespace(dt_s=mpc.dt_s, delay_ticks=mpc.delay_ticks, pc_law="paper")
    mpc.reset(ok)
    with pytest.raises(ParameterError, match="link delay"):
        mpc.reset(SimpleNamespace(**(vars(ok) | {"delay_ticks": mpc.delay_ticks + 1})))
    with pytest.raises(ParameterError, match="tick"):
        mpc.reset(SimpleNamespace(**(vars(ok) | {"dt_s": 0.02})))
    with pytest.raises(ParameterError, match="paper"):
        run_scenario(case2, True, payload_controller="mpc", pc_law="feedforward",
                     duration_s=0.05)  # fmt: skip


def test_registry_entry_and_factories(case2):
    entry = registry.lookup("payload_controller", "mpc")
    assert not entry.compiled  # plain Python: the stepped engine
    assert make_payload_controller("off", case2) is None
    assert make_payload_controller("pd", case2) is registry.lookup("payload_controller", "pd")
    assert isinstance(make_payload_controller("mpc", case2), PayloadMPC)
    with pytest.raises(ParameterError, match="payload controller"):
        make_payload_controller("lqr", case2)
    with pytest.raises(ParameterError, match="horizon_steps"):
        make_mpc(case2, MPCSpec(horizon_steps=3))  # not beyond the 4-tick link delay
    with pytest.raises(ParameterError):
        MPCSpec(a_max_m_s2=-1.0)


def test_by_name_and_by_object_run_the_same(case2):
    """The registry's entry builds the controller make_mpc builds (same trajectory, bit
    for bit), and reset(context) restarts a used object (the same trajectory to OSQP's
    tolerance: the solver keeps its last iterate as warm start)."""
    by_name = run_scenario(case2, True, payload_controller="mpc", duration_s=1.0)
    mpc = make_mpc(case2)
    first = run_scenario(case2, True, payload_controller=mpc, duration_s=1.0)
    u_first = np.asarray(mpc.stats.u_applied)
    second = run_scenario(case2, True, payload_controller=mpc, duration_s=1.0)
    assert isinstance(by_name.plugins["payload_controller"], PayloadMPC)
    assert second.plugins["payload_controller"] is mpc
    assert by_name.summary["engine"] == "stepped"
    u_name = np.asarray(by_name.plugins["payload_controller"].stats.u_applied)
    assert u_name.shape == (100, 4) and np.max(np.abs(u_name)) > 0
    np.testing.assert_array_equal(u_first, u_name)
    for name in ("zeta_rad", "r1_ned_m", "r2_ned_m"):
        np.testing.assert_array_equal(first.series[name], by_name.series[name])
    u_second = np.asarray(mpc.stats.u_applied)
    assert u_second.shape == u_name.shape  # statistics restarted
    np.testing.assert_allclose(u_second, u_name, atol=2 * mpc.spec.eps_abs, rtol=0)
    np.testing.assert_allclose(second.series["zeta_rad"], by_name.series["zeta_rad"],
                               atol=1e-5, rtol=0)  # fmt: skip


def test_closed_loop_constraints_hold_every_tick(case2):
    """A short Case 2 run with a tight bound (the scenario's [mpc] section), so that it is
    active: every applied increment within the box, OSQP's own solution within its
    tolerance of it, no fallback, the swing finite."""
    amax = 0.3
    scenario = case2.updated({"mpc.a_max_m_s2": amax})
    res = run_scenario(scenario, True, payload_controller="mpc", duration_s=8.0)
    mpc = res.plugins["payload_controller"]
    assert isinstance(mpc, PayloadMPC) and mpc.spec.a_max_m_s2 == amax
    u = np.asarray(mpc.stats.u_applied)
    assert u.shape == (800, 4)
    assert np.max(np.abs(u)) <= amax  # exactly: the clip is the last operation
    assert np.isclose(np.max(np.abs(u)), amax)  # and the bound is reached
    summary = mpc.stats.summary()
    assert summary["ticks"] == 800
    assert summary["fallbacks"] == 0
    assert summary["max_bound_violation_before_clip_m_s2"] < 5e-3  # OSQP eps 1e-3
    assert np.all(np.isfinite(res.series["zeta_rad"]))
