"""The lab-scale case (`slungload run lab-quad`): two 1.5 kg quadrotors, a 0.4 kg payload
on 1.8 m cables 1 m apart. It trims at hover, its linearised closed loop is stable with
its (designed) payload-control gains, the FGDF beats the raw swing measurement by 3x or
more, payload control cuts t_m and I_zeta, the payload mass unknown on board is
estimated within 2 %, a PX4 CA_ROTOR dump of a quad X flies it, and every controller of
`compare` completes."""

import json

import numpy as np
import pytest

from slungload.analysis.closed_loop import closed_loop_modes
from slungload.cli import main
from slungload.model.plant import build_plant
from slungload.model.trim import trim
from slungload.sim.linear_tick import build_closed_loop, law_parameters
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import list_cases, load_scenario

pytestmark = pytest.mark.slow

PX4_DUMP = "tests/data/px4_quad_x_450.params"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("lab-quad")


@pytest.fixture(scope="module")
def runs(scenario):
    return {pc: run_scenario(scenario, payload_control=pc) for pc in (False, True)}


def test_listed_and_trims_at_hover(scenario):
    assert "lab-quad" in list_cases()
    sy = scenario.system
    assert sy.rotor.rotor_count == 4 and sy.vehicle.mass_kg == 1.5
    plant = build_plant(sy)
    tr = trim(plant, scenario.initial.r1_ned_m, scenario.initial.r2_ned_m,
              wind_ned_m_s=sy.environment.wind_ned_m_s)  # fmt: skip
    assert tr.max_acceleration < 1e-8
    assert np.all(tr.u < 0.8 * sy.rotor.max_speed_rad_s)


def test_linearised_closed_loop_is_stable_with_its_gains(scenario):
    pc = scenario.payload_control
    ini = scenario.initial
    mid = (np.asarray(ini.r1_ned_m) + np.asarray(ini.r2_ned_m)) / 2
    loop = build_closed_loop(scenario.formation.gamma_bar_m, None,
                             scenario.sensors.delay_samples, system=scenario.system,
                             r_mid_ned_m=mid)  # fmt: skip
    off = closed_loop_modes(loop, law_parameters("off"))
    on = closed_loop_modes(loop, law_parameters("paper", pc.k_p_m_rad_s2, pc.k_d_m_rad_s))
    assert len(off.unstable) == 0 and len(on.unstable) == 0
    assert on.swing.damping_ratio > 3 * off.swing.damping_ratio


def test_filter_pc_and_indicators(runs):
    for res in runs.values():
        ind = res.indicators
        assert ind.completed
        assert ind.zeta_rms_error_deg * 3 <= np.degrees(np.sqrt(ind.R_measured_rad2))
    off, on = runs[False].indicators, runs[True].indicators
    assert on.t_m_s < off.t_m_s and on.I_zeta_deg_s < off.I_zeta_deg_s


def test_mass_unknown_on_board_within_2_percent(scenario):
    sc = scenario.updated({"estimation.payload_mass_kg": None,
                           "estimation.payload_mass_prior_kg": 0.3,
                           "payload_control.enabled": False})
    res = run_scenario(sc)
    assert res.indicators.completed
    assert abs(res.mass_estimate_kg - 0.4) < 0.02 * 0.4


def test_a_px4_dump_of_a_quad_x_flies_it(capsys):
    code = main(["run", "lab-quad", "--pc", "on", "--px4-params", PX4_DUMP, "--json"])
    captured = capsys.readouterr()
    assert code == 0
    out = json.loads(captured.out)
    assert out["runs"]["on"]["completed"]
    assert "4 rotors" in captured.err and "CA_ROTOR" in captured.err
    sc = load_scenario("lab-quad").updated({"vehicle.px4_params": PX4_DUMP})
    hubs = np.array([r.position_b_m for r in sc.system.rotor.rotors])
    np.testing.assert_array_equal(hubs[0], [0.159, 0.159, -0.03])
    assert [r.spin for r in sc.system.rotor.rotors] == [1, 1, -1, -1]


def test_compare_runs_every_controller(capsys):
    code = main(["compare", "lab-quad", "--controllers", "off,pd,shaper,mpc", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    done = {r["controller"]: r["completed"] for r in out["results"]}
    assert set(done) == {"off", "pd", "shaper", "mpc"} and all(done.values())
    i_zeta = {r["controller"]: r["I_zeta_deg_s"] for r in out["results"]}
    assert max(i_zeta["pd"], i_zeta["shaper"], i_zeta["mpc"]) < i_zeta["off"]


def test_the_nonlinear_mpc_completes_the_transfer(scenario, runs):
    """The nonlinear MPC on its scaled ``[nmpc]`` table: the 3 m transfer completes (e_r
    below the case's 0.1 for the hold), faster than with no payload controller, and ends
    on the target (an earlier paper-scale table stopped 12 cm short and never completed)."""
    r = run_scenario(scenario, True, payload_controller="nmpc")
    t = r.series["t_s"]
    mid = 0.5 * (r.series["r1_ned_m"] + r.series["r2_ned_m"])
    offset = mid - scenario.reference.position(t)
    assert r.indicators.t_m_s is not None
    assert r.indicators.t_m_s < runs[False].indicators.t_m_s
    assert np.all(np.abs(np.mean(offset[t >= 30.0, 0:2], axis=0)) < 0.03)


def test_its_gains_are_the_design_commands(scenario):
    """`slungload design lab-quad --target-damping 0.3` gives the case file's k_p, k_d,
    R* and beta (rounded as written), reaches the target, and its fragment parses."""
    import tomllib

    from slungload.studies.design import design

    res = design(scenario, 0.3)
    pc, est = scenario.payload_control, scenario.estimation
    assert res.target_met and res.damping_ratio >= 0.3
    assert res.k_p == pytest.approx(pc.k_p_m_rad_s2, abs=1e-3)
    assert res.k_d == pytest.approx(pc.k_d_m_rad_s, abs=1e-3)
    assert res.r_star_rad2 == pytest.approx(est.r_star_rad2, rel=5e-3)
    assert res.beta == pytest.approx(est.beta, abs=1e-4)
    frag = tomllib.loads(res.fragment())
    assert frag["payload_control"]["k_d_m_rad_s"] == pytest.approx(res.k_d, rel=1e-3)
    assert all(m["phase_margin_deg"] > 30 for m in res.margins.values())


REAL_DUMP = "tests/data/px4_quadrotor.params"  # a real vehicle's dump (tests/data/README.md)


def _ca_rotors(path):
    """CA_ROTOR_COUNT and each rotor's PX/PY/PZ and KM, read straight from the QGC file."""
    values = {}
    for line in open(path, encoding="utf-8"):
        cols = line.split("\t")
        if len(cols) == 5 and cols[2].startswith("CA_ROTOR"):
            values[cols[2]] = float(cols[3])
    n = int(values["CA_ROTOR_COUNT"])
    hubs = [[values[f"CA_ROTOR{i}_P{a}"] for a in "XYZ"] for i in range(n)]
    return hubs, [values[f"CA_ROTOR{i}_KM"] for i in range(n)]


def test_a_real_vehicles_dump_builds_its_quad_x_and_flies_lab_quad(capsys):
    hubs, km = _ca_rotors(REAL_DUMP)
    sc = load_scenario("lab-quad").updated({"vehicle.px4_params": REAL_DUMP})
    rotors = sc.system.rotor.rotors
    # the file's hub positions (body FRD, m) and spins (PX4: KM > 0 counter-clockwise)
    np.testing.assert_array_equal([r.position_b_m for r in rotors], hubs)
    assert [r.spin for r in rotors] == [1 if k > 0 else -1 for k in km]
    # an X frame: the hubs sit on the diagonals, and diagonal rotors spin alike
    assert all(abs(abs(x) - abs(y)) < 1e-12 for x, y, _ in hubs)
    assert rotors[0].spin == rotors[1].spin != rotors[2].spin == rotors[3].spin
    code = main(["run", "lab-quad", "--pc", "on", "--px4-params", REAL_DUMP, "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads(captured.out)["runs"]["on"]["completed"]
