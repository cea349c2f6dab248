"""The nonlinear MPC: its reduced model against the acceleration-driven model, the
real-time iteration against a full solve of the same NLP, its plan against the model and
the limits, its settings' errors, and a short closed-loop run."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from slungload.optimal.model import acceleration_model
from slungload.optimal.nlp import solve_nlp
from slungload.optimal.nmpc_spec import NMPCSpec
from slungload.optimal.problem import transfer_problem
from slungload.optimal.rti import NU, NX, RtiProblem, RtiSolver
from slungload.params import ParameterError
from slungload.sim.scenario import load_scenario

SHORT = NMPCSpec(horizon_s=4.0, interval_s=0.25, qp_max_iter=20000, eps_abs=1e-8,
                 eps_rel=1e-8, along_swing=False)  # fmt: skip
"""A short horizon solved tightly: what the convergence tests need, on the model's NX
states (the along-track swing's two are added where a test says so)."""


@pytest.fixture(scope="module")
def case2():
    return load_scenario("case2")


@pytest.fixture(scope="module")
def short_nlp(case2):
    return RtiProblem(transfer_problem(case2, zeta_max_deg=2.0), SHORT)


def _start(nlp):
    x = np.zeros(NX)
    x[0:2] = nlp.mid0_ned_m[0:2]
    x[6:8] = [math.radians(0.5), math.radians(-1.0)]  # a swing to bring to rest
    return x


def _target(nlp):
    n = nlp.n
    return nlp.target(np.tile([20.0, 0.0], (n + 1, 1)), np.zeros((n + 1, 2)))


@pytest.mark.parametrize("compiled", [True, False], ids=["C", "interpreter"])
def test_linearisation_per_interval_equals_the_whole_horizon_jacobian(case2, short_nlp,
                                                                      compiled):
    """The QP's (A, l, u), assembled from per-interval Jacobians into the fixed CSC pattern,
    equal CasADi's Jacobian of the whole horizon's constraints at random iterates."""
    nlp = short_nlp if compiled else RtiProblem(
        transfer_problem(case2, zeta_max_deg=2.0), SHORT.model_copy(update={"compiled": False}))
    w_sym, g_sym, par_sym = nlp.constraints()
    whole = ca.Function("whole", [w_sym, par_sym], [g_sym, ca.jacobian(g_sym, w_sym)])
    solver = RtiSolver(nlp)
    rng = np.random.default_rng(7)
    scale = np.tile([5.0, 5.0, 2.0, 2.0, 1.0, 1.0, 0.1, 0.2, 0.1, 0.2], nlp.n + 1)
    for _ in range(5):
        w = nlp.join(rng.normal(size=(nlp.n + 1, NX)) * scale[:NX],
                     rng.normal(size=(nlp.n, NU)) * 3.0, rng.uniform(0, 1, nlp.n))
        x_est, push = rng.normal(size=NX) * scale[:NX], rng.normal(size=2) * 0.3
        g, jac = whole(w, np.concatenate([x_est, push]))
        jac = np.asarray(ca.DM(jac).full())
        a, lo, hi = solver.qp_data(w, x_est, push)
        shift = jac @ w - np.asarray(g).ravel()
        tol = 1e-12 * max(1.0, np.abs(jac).max())
        assert np.max(np.abs(a.toarray() - jac)) <= tol
        finite = np.isfinite(nlp.lbg)
        assert np.allclose(lo[finite], (nlp.lbg + shift)[finite], rtol=0, atol=1e-11)
        finite = np.isfinite(nlp.ubg)
        assert np.allclose(hi[finite], (nlp.ubg + shift)[finite], rtol=0, atol=1e-11)


@pytest.fixture(scope="module")
def converged(short_nlp):
    """The RTI iterated on one fixed state, and IPOPT on the same NLP from the start."""
    x0, push, target = _start(short_nlp), np.zeros(2), _target(short_nlp)
    solver = RtiSolver(short_nlp)
    w = short_nlp.rest(x0)
    steps = []
    for _ in range(40):
        step = solver.solve(w, x0, push, target)
        steps.append(np.max(np.abs(step.w - w)))
        w = step.w
    d, lbg, ubg = short_nlp.nlp(x0, push, target)
    free = np.full(short_nlp.n_w, np.inf)
    w_ip, _, ok, status, *_ = solve_nlp(d["x"], d["f"], d["g"], short_nlp.rest(x0), -free,
                                        free, lbg, ubg, "nmpc_check",
                                        exact_hessian=True)  # fmt: skip
    assert ok, status
    return w, w_ip, steps


def test_reduced_model_is_the_acceleration_model(short_nlp):
    """The formation model's derivative equals the 20-state model's for the rigid, level
    formation it stands for (random states and jerks), and its along-track swing is the
    pendulum of the payload's depth below the vehicles (from the cable length and the
    vehicles' distance) driven by the acceleration along the formation's axis."""
    rng = np.random.default_rng(5)
    full = acceleration_model()
    p = short_nlp.problem.params
    length, g = p[2], p[3]
    x0 = short_nlp.problem.x0
    half = 0.5 * np.linalg.norm(x0[0:3] - x0[3:6])  # the vehicles' half distance, m
    depth = math.sqrt(length**2 - half**2)
    along_nlp = RtiProblem(short_nlp.problem, SHORT.model_copy(update={"along_swing": True}))
    assert short_nlp.nx == NX and along_nlp.nx == NX + 2
    assert along_nlp.depth_m == pytest.approx(depth, rel=1e-12)
    axis = np.array([0.0, 1.0])  # Case 2: agent 1 10 m east of agent 2
    assert np.allclose(along_nlp.axis_ned, axis)
    for _ in range(5):
        x = np.concatenate([rng.normal(size=6), rng.uniform(-0.3, 0.3, 1), rng.normal(size=1),
                            rng.uniform(-0.1, 0.1, 1), rng.normal(size=1)])  # fmt: skip
        u = rng.normal(size=NU)
        xf = np.array(short_nlp.full_state(x)).astype(float).ravel()
        j6 = np.array([u[0], u[1], 0.0, u[0], u[1], 0.0])
        want = np.array(full.dynamics(xf, j6, p)).ravel()
        got = np.array(along_nlp.dynamics(x, u, np.zeros(2))).ravel()
        base = np.array(short_nlp.dynamics(x[0:NX], u, np.zeros(2))).ravel()
        np.testing.assert_array_equal(got[0:NX], base)
        mid = lambda v: 0.5 * (v[0:2] + v[3:5])  # noqa: E731
        np.testing.assert_allclose(got[0:2], mid(want[0:6]), atol=1e-12)  # velocity
        np.testing.assert_allclose(got[2:4], mid(want[7:13]), atol=1e-12)  # acceleration
        np.testing.assert_allclose(got[4:6], mid(want[14:20]), atol=1e-12)  # jerk
        np.testing.assert_allclose(got[6:8], [want[6], want[13]], atol=1e-10)  # swing
        along = -(g * x[8] + axis @ x[4:6]) / depth
        np.testing.assert_allclose(got[8:10], [x[9], along], atol=1e-12)


def test_rti_converges_to_the_full_solve(short_nlp, converged):
    """One SQP step per call, repeated on a fixed state, reaches IPOPT's solution of the
    same NLP (the steps shrink to nothing on the way)."""
    w, w_ip, steps = converged
    assert steps[-1] < 1e-6 * max(steps[0], 1.0)
    X, U, S = short_nlp.split(w)
    Xi, Ui, Si = short_nlp.split(w_ip)
    np.testing.assert_allclose(X, Xi, atol=1e-5)
    np.testing.assert_allclose(U, Ui, atol=1e-4)


def test_plan_flown_on_the_full_model_keeps_the_limits(short_nlp, converged):
    """The plan's jerks, flown on the 20-state model in 10 ms RK4 steps, give the plan's
    nodes, and the swing, speed, acceleration and jerk limits hold between the nodes."""
    w = converged[0]
    X, U, S = short_nlp.split(w)
    pr = short_nlp.problem
    lim = pr.limits
    full = acceleration_model()
    x = np.array(short_nlp.full_state(X[0])).astype(float).ravel()
    sub = 25
    h = short_nlp.h_s / sub
    peaks = {"zeta": 0.0, "speed": 0.0, "acc": 0.0}
    for k in range(short_nlp.n):
        j6 = np.array([U[k, 0], U[k, 1], 0.0, U[k, 0], U[k, 1], 0.0])
        for _ in range(sub):
            x = np.array(full.rk4(x, j6, pr.params, h)).ravel()
            peaks["zeta"] = max(peaks["zeta"], abs(x[6]))
            peaks["speed"] = max(peaks["speed"], math.hypot(x[7], x[8]))
            peaks["acc"] = max(peaks["acc"], math.hypot(x[14], x[15]))
        np.testing.assert_allclose([0.5 * (x[0] + x[3]), 0.5 * (x[1] + x[4]), x[6], x[13]],
                                   [X[k + 1, 0], X[k + 1, 1], X[k + 1, 6], X[k + 1, 7]],
                                   atol=1e-6)  # fmt: skip
    assert np.max(S) < 1e-6  # the swing limit is met without slack
    assert peaks["zeta"] <= pr.zeta_max_rad * 1.01
    assert peaks["speed"] <= lim.speed_xy_m_s * 1.001
    assert peaks["acc"] <= lim.acc_xy_m_s2 * 1.001
    assert np.all(np.hypot(U[:, 0], U[:, 1]) <= lim.jerk_m_s3 * 1.001)
    assert np.hypot(*X[-1, 2:4]) > 0.5  # it does move towards the target


def test_bad_settings_are_named():
    with pytest.raises(ParameterError, match="horizon_s.*multiple"):
        NMPCSpec(horizon_s=10.0, interval_s=0.3)
    with pytest.raises(ParameterError, match="interval_s"):
        NMPCSpec(interval_s=0.01)
    with pytest.raises(ParameterError, match="swing_fraction"):
        load_scenario("case2").updated({"nmpc.swing_fraction": 1.5})
    with pytest.raises(ParameterError, match="closing"):
        load_scenario("case2").updated({"nmpc.closing": "fast"})
    for name in ("horizon_s", "interval_s", "lead_s", "swing_fraction", "terminal_factor",
                 "swing_feedback"):  # NaN is named as not finite (not as above a bound)
        with pytest.raises(ParameterError, match=f"{name} = nan: Input should be a finite"):
            NMPCSpec(**{name: float("nan")})
    for bad in (float("inf"), float("nan"), -0.1):  # a closing speed is finite and >= 0
        with pytest.raises(ParameterError, match="closing_speed_min_m_s"):
            NMPCSpec(closing_speed_min_m_s=bad)


def test_lead_beyond_the_horizon_is_refused(case2):
    """The set points read the plan an interval, the link delay and the lead ahead: a
    horizon shorter than that (1 s against 0.5 + 0.04 + 1 + 0.01 s) is a one-line error
    naming lead_s and horizon_s before the run, not the plan's last cubic extrapolated."""
    from slungload.sim.runner import run_scenario

    sc = case2.updated({"nmpc.horizon_s": 1.0, "nmpc.interval_s": 0.5, "nmpc.lead_s": 1.0})
    with pytest.raises(ParameterError, match=r"nmpc.lead_s = 1.0: .*1.55 s ahead.*"
                       r"horizon_s = 1.0 s"):
        run_scenario(sc, True, payload_controller="nmpc", duration_s=1.0)


def test_nmpc_refuses_the_paper_law(case2):
    from slungload.sim.runner import run_scenario

    with pytest.raises(ParameterError, match="'nmpc'.*feedforward"):
        run_scenario(case2, True, payload_controller="nmpc", pc_law="paper", duration_s=0.1)


def test_short_closed_loop_run(case2):
    """Eight seconds of Case 2 under nmpc: the formation sets off towards the target, the
    swing stays within the limit allowed in the closed loop, every solve is used."""
    from slungload.sim.runner import run_scenario

    r = run_scenario(case2, True, payload_controller="nmpc", duration_s=8.0)
    c = r.plugins["payload_controller"]
    mid = 0.5 * (r.series["r1_ned_m"] + r.series["r2_ned_m"])
    assert mid[-1, 0] - mid[0, 0] > 3.0
    assert np.degrees(np.max(np.abs(r.series["zeta_rad"]))) <= 2.8
    assert len(c.stats.solve_s) == 8.0 / case2.nmpc.interval_s
    assert c.fallback_count == 0
    assert r.summary["pc_law"] == "feedforward"


def test_transfer_ends_at_rest_on_its_target(case2):
    """Case 2 under nmpc: the rest-to-rest transfer ends on the target. The measured
    swing is blended into each plan, and of the estimate's rate, which the accelerometers'
    biases offset at rest, its departure less that departure's slow mean: a plan that
    kept damping the offset settled 11-12 cm short of the target for good. (The slow mean
    also takes in some of the transfer's departures, which leave a few cm for a minute.)"""
    from slungload.sim.runner import run_scenario

    r = run_scenario(case2, True, payload_controller="nmpc")
    t = r.series["t_s"]
    mid = 0.5 * (r.series["r1_ned_m"] + r.series["r2_ned_m"])
    offset = mid - case2.reference.position(t)
    late = t >= 100.0
    assert np.all(np.abs(np.mean(offset[late, 0:2], axis=0)) < 0.02)  # its mean: the wander
    assert np.all(np.abs(offset[late, 0:2]) < 0.05)  # (about 1-3 cm) passes
    assert r.indicators.t_m_s is not None and r.indicators.t_m_s < 25.0


@pytest.mark.slow
def test_along_track_swing_model_steadies_the_vehicles_on_a_moving_reference():
    """Case 3's reference speeds up from 1 to 2 m/s at 20 s along the formation's axis.
    The payload then swings along that axis (the vehicles' heights give under the changing
    cable tensions), and the vehicles' along-track speed with it: a mode the plan's rigid,
    level formation lacks. With the along-track swing in the model (the default) their
    speed error along the track over 26-30 s stays at a third or less of what it is
    without; and the split closing target brings the 2 m step across the track to within
    0.2 m of the reference by 26 s."""
    from slungload.sim.runner import run_scenario

    case3 = load_scenario("case3")

    def along_rms(run):
        t = run.series["t_s"]
        late = (t >= 26.0) & (t < 30.0)
        v = [np.gradient(run.series[f"r{i}_ned_m"][:, 0], t)[late] - 2.0 for i in (1, 2)]
        return float(np.sqrt(np.mean(np.square(v))))

    on = run_scenario(case3, True, payload_controller="nmpc", duration_s=30.0)
    off = run_scenario(case3.updated({"nmpc.along_swing": False}), True,
                       payload_controller="nmpc", duration_s=30.0)  # fmt: skip
    assert along_rms(on) < 0.02 and along_rms(off) > 3.0 * along_rms(on)
    t = on.series["t_s"]
    mid_y = 0.5 * (on.series["r1_ned_m"][:, 1] + on.series["r2_ned_m"][:, 1])
    assert abs(mid_y[np.searchsorted(t, 26.0)]) < 0.2  # the reference's y is 0 from 20 s


def test_closing_target_starts_at_the_plan_and_ends_on_the_reference():
    """With ``nmpc.closing`` the target starts at the plan's position, closes along the
    offset's direction no faster than the speed bound, and is on the reference path (and
    its velocity) once closed; without it the target is the reference path."""
    from slungload.sim.runner import run_scenario

    case3 = load_scenario("case3")
    r = run_scenario(case3, True, payload_controller="nmpc", duration_s=0.1)
    c = r.plugins["payload_controller"]
    t_s = 22.0
    tau = np.arange(c.nlp.n + 1) * c.nlp.h_s
    r_ref = case3.reference.position(t_s + tau)[:, 0:2]
    v_ref = case3.reference.velocity(t_s + tau)[:, 0:2]
    x_est = np.zeros(NX)
    x_est[0:2] = r_ref[0] + np.array([-0.6, 0.8])  # 1 m off the reference
    x_est[2:4] = v_ref[0]
    c.spec = c.spec.model_copy(update={"closing": "none"})
    raw = c._target(t_s, x_est)
    assert np.allclose(raw[0], r_ref) and np.allclose(raw[1], v_ref)
    c.spec = c.spec.model_copy(update={"closing": "offset"})
    pos, vel = c._target(t_s, x_est)
    assert np.allclose(pos[0], x_est[0:2])
    off = pos - r_ref
    cross = off[:, 0] * 0.8 + off[:, 1] * 0.6  # across the offset's direction: none
    assert np.allclose(cross, 0.0, atol=1e-12)
    gap = off[:, 0] * -0.6 + off[:, 1] * 0.8  # along the offset's direction, m
    assert gap[0] == pytest.approx(1.0) and np.all(np.diff(gap) <= 1e-12)
    bound = max(c.speed_limit_m_s - 2.0, c.spec.closing_speed_min_m_s)
    closing_speed = np.hypot(*(vel - v_ref).T)
    assert np.all(closing_speed <= bound + 1e-9)
    assert np.allclose(pos[-1], r_ref[-1]) and np.allclose(vel[-1], v_ref[-1])
    # split: the reference moves at the speed limit, so the part along it (x) is held and
    # only the part across it (y) closes, at no more than closing_speed_min_m_s
    c.spec = c.spec.model_copy(update={"closing": "split"})
    pos, vel = c._target(t_s, x_est)
    off = pos - r_ref
    assert np.allclose(off[:, 0], -0.6) and np.allclose(vel[:, 0], v_ref[:, 0])
    assert off[0, 1] == pytest.approx(0.8) and np.all(np.diff(off[:, 1]) <= 1e-12)
    assert off[-1, 1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.abs(vel[:, 1] - v_ref[:, 1]) <= c.spec.closing_speed_min_m_s + 1e-9)


@pytest.mark.parametrize("engine", [pytest.param("stepped", marks=pytest.mark.slow),
                                    "compiled"])  # fmt: skip
def test_compiled_ticks_equal_the_python_controller(engine):
    """The registry's nmpc (its ticks between solves compiled, the solves in Python) flies
    exactly what the controller stepped in Python every tick flies: 12 s of Case 3 (a
    moving reference, the lead's offset changing, agent 2 on the plan t_d late, the
    measured swing blended into each plan), in either engine."""
    from slungload.optimal.nmpc import PYTHON_NMPC_PLUGIN
    from slungload.sim.runner import run_scenario

    case3 = load_scenario("case3")
    ref = run_scenario(case3, True, payload_controller=PYTHON_NMPC_PLUGIN, duration_s=12.0)
    run = run_scenario(case3, True, payload_controller="nmpc", engine=engine, duration_s=12.0)
    assert run.summary["engine"] == engine
    for name in ("r1_ned_m", "r2_ned_m", "zeta_rad", "a_pc_1_ned_m_s2"):
        assert np.array_equal(run.series[name], ref.series[name]), name
    assert run.plugins["payload_controller"].stats.solve_s  # the solves ran beside it


def test_compiled_ticks_refuse_a_plan_longer_than_their_tables():
    """A solve period and link delay beyond the component's tables is a one-line error
    naming interval_s, before the run."""
    from slungload.sim.runner import run_scenario

    sc = load_scenario("case2").updated({"nmpc.interval_s": 1.0, "sensors.delay_s": 0.3})
    with pytest.raises(ParameterError, match="nmpc.interval_s = 1.0.*128 ticks"):
        run_scenario(sc, True, payload_controller="nmpc", duration_s=1.0)
