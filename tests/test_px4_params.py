"""PX4 parameter names, profiles and QGroundControl parameter files."""

import json

import numpy as np
import pytest

from slungload.control.cascade import CascadeGains
from slungload.control.px4_params import (
    SUPPORTED,
    UNSUPPORTED,
    flight_settings,
    list_profiles,
    load_profile,
    read_parameter_file,
)
from slungload.control.px4_trajectory import Px4Trajectory
from slungload.params import ParameterError
from slungload.sim.scenario import load_scenario


def test_packaged_profiles_load_and_slungload_is_todays_tuning():
    assert {"slungload", "px4-default", "paper-calibrated"} <= set(list_profiles())
    s = flight_settings("slungload")
    assert s.generator == "smoother" and s.trajectory is None
    # today's tuning exactly: the same record, so the same build and the same arithmetic
    assert s.gains == CascadeGains()
    assert s.gains.model_dump_json() == CascadeGains().model_dump_json()


def test_px4_default_profile_holds_px4s_defaults():
    s = flight_settings("px4-default")
    assert s.generator == "px4"
    assert s.trajectory == Px4Trajectory()  # PX4's defaults are the dataclass's
    g = s.gains
    assert (g.pos_xy_p, g.vel_xy_p, g.vel_xy_i, g.vel_xy_d) == (0.95, 1.8, 0.4, 0.2)
    assert (g.tilt_max_deg, g.att_roll_p, g.att_yaw_p, g.rate_max_deg_s) == (45, 6.5, 2.8, 220)


def test_every_profile_names_only_supported_parameters():
    for name in list_profiles():
        prof = load_profile(name)
        assert set(prof.params) <= set(SUPPORTED), name


def test_layers_override_in_order_scenario_then_file():
    s = flight_settings("px4-default", {"MPC_XY_P": 0.5, "MPC_ACC_HOR": 2.5},
                        extra={"MPC_ACC_HOR": 4.0})
    assert s.gains.pos_xy_p == 0.5
    assert s.trajectory.MPC_ACC_HOR == 4.0
    assert flight_settings("slungload", scenario_generator="px4").generator == "px4"


def test_unknown_and_out_of_range_names_are_errors_naming_them():
    with pytest.raises(ParameterError, match="MPC_XY_PP"):
        flight_settings("slungload", {"MPC_XY_PP": 1.0})
    with pytest.raises(ParameterError, match=r"MPC_ACC_HOR = 1\.0: must be in \[2, 15\]"):
        flight_settings("slungload", {"MPC_ACC_HOR": 1.0})
    with pytest.raises(ParameterError, match="MC_PITCHRATE_MAX"):
        flight_settings("slungload", {"MC_PITCHRATE_MAX": 100.0})
    with pytest.raises(ParameterError, match="--profile = 'nope'"):
        flight_settings("nope")


def test_unsupported_names_are_listed_not_applied():
    s = flight_settings("slungload", {"MC_YAWRATE_MAX": 200.0, "MPC_THR_HOVER": 0.5})
    assert set(s.ignored) == {"MC_YAWRATE_MAX", "MPC_THR_HOVER"}
    assert s.gains == CascadeGains()
    assert not set(SUPPORTED) & set(UNSUPPORTED)


def test_qgc_parameter_file(tmp_path):
    f = tmp_path / "vehicle.params"
    f.write_text("# Onboard parameters for Vehicle 1\n#\n# Vehicle-Id Component-Id Name Value "
                 "Type\n1\t1\tMPC_XY_P\t0.800000011920929\t9\n1\t1\tMPC_JERK_AUTO\t6\t9\n"
                 "1\t1\tMC_YAWRATE_MAX\t200\t9\n\n")
    values = read_parameter_file(f)
    assert values == {"MPC_XY_P": 0.800000011920929, "MPC_JERK_AUTO": 6.0,
                      "MC_YAWRATE_MAX": 200.0}
    s = flight_settings("px4-default", extra=values)
    assert s.trajectory.MPC_JERK_AUTO == 6.0 and list(s.ignored) == ["MC_YAWRATE_MAX"]
    bad = tmp_path / "bad.params"
    bad.write_text("1\t1\tMPC_XY_P\n")
    with pytest.raises(ParameterError, match="'.*bad.params', line 1"):
        read_parameter_file(bad)
    bad.write_text("1\t1\tMPC_XY_P\tabc\t9\n")
    with pytest.raises(ParameterError, match="not a number"):
        read_parameter_file(bad)
    # a vehicle's full dump: groups the flight software does not model are listed, not
    # errors; a name close to a modelled one is a typo
    dump = tmp_path / "dump.params"
    dump.write_text("1\t1\tEKF2_AID_MASK\t1\t6\n1\t1\tBAT1_N_CELLS\t12\t6\n"
                    "1\t1\tMPC_XY_P\t0.8\t9\n")
    s = flight_settings("slungload", extra=read_parameter_file(dump))
    assert set(s.ignored) == {"EKF2_AID_MASK", "BAT1_N_CELLS"} and s.gains.pos_xy_p == 0.8
    with pytest.raises(ParameterError, match="EKF2_AID_MASK"):  # not in a scenario's table
        flight_settings("slungload", {"EKF2_AID_MASK": 1.0})
    typo = tmp_path / "typo.params"
    typo.write_text("1\t1\tMPC_XY_PP\t1\t9\n")
    with pytest.raises(ParameterError, match="MPC_XY_PP"):
        flight_settings("slungload", extra=read_parameter_file(typo))


def test_scenario_px4_table_is_checked_and_round_trips():
    sc = load_scenario("case2")
    assert "px4" not in sc.to_dict()  # an empty table leaves the file (and hash) as it was
    with pytest.raises(ParameterError, match="MPC_NOPE"):
        sc.updated({"px4.MPC_NOPE": 1.0})
    s2 = sc.updated({"px4.MPC_XY_CRUISE": 4.0, "setpoint_generator": "px4"})
    assert s2.px4 == {"MPC_XY_CRUISE": 4.0}
    assert type(s2)(**s2.to_dict()) == s2


def test_slungload_profile_reproduces_the_default_run_bit_for_bit():
    from slungload.sim.runner import run_scenario

    sc = load_scenario("case2")
    a = run_scenario(sc, True, duration_s=3.0)
    b = run_scenario(sc, True, duration_s=3.0, profile="slungload")
    c = run_scenario(sc, True, duration_s=3.0, gains=CascadeGains())
    for k in a.series:
        assert np.array_equal(a.series[k], b.series[k], equal_nan=True), k
        assert np.array_equal(a.series[k], c.series[k], equal_nan=True), k


@pytest.mark.parametrize("args, text", [
    (["--profile", "nope"], "--profile = 'nope'"),
    (["--px4-params", "BAD"], "MPC_XY_PP = 1.0: did you mean MPC_XY_P?"),
    (["--px4-params", "MISSING"], "cannot be read"),
])  # fmt: skip
def test_cli_bad_px4_inputs_one_line_exit_2_nothing_written(args, text, tmp_path, capsys):
    from slungload.cli import main

    bad = tmp_path / "bad.params"
    bad.write_text("1\t1\tMPC_XY_PP\t1.0\t9\n")
    args = [str(bad) if a == "BAD" else str(tmp_path / "none.params") if a == "MISSING" else a
            for a in args]
    out = tmp_path / "out"
    assert main(["run", "case2", "--duration", "6", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0]
    assert not out.exists()
    assert main(["reproduce", "--out", str(out), "--profile", "nope"]) == 2
    assert not out.exists()


def test_cli_run_lists_unsupported_names_and_reports_the_profile(tmp_path, capsys):
    from slungload.cli import main

    f = tmp_path / "v.params"
    f.write_text("1\t1\tMC_YAWRATE_MAX\t200\t9\n1\t1\tMPC_XY_CRUISE\t4\t9\n")
    assert main(["run", "case2", "--duration", "6", "--pc", "off", "--profile", "px4-default",
                 "--px4-params", str(f), "--json"]) == 0
    cap = capsys.readouterr()
    assert "MC_YAWRATE_MAX" in cap.err
    run = json.loads(cap.out)["runs"]["off"]
    assert run["profile"] == "px4-default" and run["setpoint_generator"] == "px4"
    assert run["px4_unsupported"] == ["MC_YAWRATE_MAX"]


@pytest.mark.slow
def test_campaign_varies_px4_parameters(tmp_path):
    from slungload.studies.campaign import run_campaign

    spec = {"campaign": {"name": "px4-sweep", "scenario": "case2", "controllers": ["off"],
                         "run": {"duration_s": 8.0},
                         "grid": {"setpoint_generator": ["px4"],
                                  "px4.MPC_XY_CRUISE": [3.0, 6.0]}}}
    res = run_campaign(spec, scheduler="inline", out=tmp_path / "c", progress=False,
                       plots=False)
    table = res.table
    assert list(table["status"]) == ["ok", "ok"]
    # a faster cruise speed swings the payload more in the first 8 s
    z = dict(zip(table["px4.MPC_XY_CRUISE"], table["zeta_max_deg"], strict=True))
    assert z[6.0] > z[3.0]
