"""`slungload calibrate`: a small calibration end to end, and its bookkeeping."""

import dataclasses
import json
import math

import numpy as np
import pytest

from slungload.cli import main
from slungload.control.px4_params import SUPPORTED, flight_settings, load_profile
from slungload.params import ParameterError
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario
from slungload.studies.calibrate import (
    PARAMETERS,
    PREDICTIONS,
    TARGETS,
    CalibParameter,
    _cost,
    calibrate,
    sweep,
)


def test_ranges_are_inside_px4s():
    for p in PARAMETERS:
        spec = SUPPORTED[p.name]
        assert spec.lo <= p.low < p.high <= spec.hi, p.name


def test_cost_is_the_rms_relative_error_and_missing_figures_cost_one():
    exact = dict(TARGETS)
    assert _cost(exact, TARGETS) == 0.0
    off = {k: 1.1 * v for k, v in TARGETS.items()}
    assert _cost(off, TARGETS) == pytest.approx(0.1)
    one_missing = dict(exact) | {next(iter(TARGETS)): None}
    assert _cost(one_missing, TARGETS) == pytest.approx(math.sqrt(1 / len(TARGETS)))


def test_small_calibration_end_to_end(tmp_path):
    params = (CalibParameter("MPC_ACC_HOR", 2.0, 4.0, "m/s^2", "test"),
              CalibParameter("MPC_XY_P", 0.4, 1.0, "1/s", "test"))
    cal = calibrate(maxiter=0, popsize=1, refine_evals=2, sweep_points=2, scheduler="inline",
                    parameters=params, predict=False)
    assert set(cal.fitted) == {"MPC_ACC_HOR", "MPC_XY_P"}
    for p in params:
        assert p.low <= cal.fitted[p.name] <= p.high
    out = cal.to_json()
    # the reported residuals are the fitted point's, and the cost is their RMS
    errs = [r["rel_error_pct"] / 100 if r["ours"] is not None else 1.0
            for r in out["residuals_fitted"]]
    assert cal.cost == pytest.approx(float(np.sqrt(np.mean(np.square(errs)))))
    assert cal.cost <= min(h["cost"] for h in cal.history) + 0.05  # rounding to 3 digits
    assert out["evaluations"] == len(cal.history) >= 2 + 2 + 2 * 2
    # every evaluation is a Case 2 pair; the sweeps' 2 x 2 points run Case 3 as well
    assert out["wall_s"] > 0 and out["runs"] == 2 * out["evaluations"] + 2 * 4
    assert set(out["sweeps"]) == {"MPC_ACC_HOR", "MPC_XY_P"}
    assert all(len(v) == 2 for v in out["sweeps"].values())
    labels = {"case2 PC off I_zeta", "case3 PC off t_m", "case3 PC off I_zeta",
              "case3 PC off E_prop", "case3 PC on E_prop", "table2_rms_rel_error"}
    for prm in params:
        pts = out["sweeps"][prm.name]
        assert [p["value"] for p in pts] == [prm.low, prm.high]
        for p in pts:
            assert labels <= set(p)
    assert {s["figure"] for s in out["sensitivity"]} >= {"case3 PC off I_zeta"}
    # a sweep point's Case 3 figures are those of a direct run of that point's profile
    value, figs = cal.sweeps["MPC_XY_P"][0]
    point = cal.fitted | {"MPC_XY_P": value}
    f = tmp_path / "point.toml"
    f.write_text(dataclasses.replace(cal, fitted=point).profile_toml())
    for pc in (False, True):
        ind = run_scenario(load_scenario("case3"), pc, profile=f).indicators
        for col in ("t_m_s", "I_zeta_deg_s", "E_prop_kJ"):
            ours = figs[("case3", pc, col)]
            direct = getattr(ind, col)
            assert (ours is None) == (direct is None or not ind.completed), (pc, col)
            if ours is not None:
                assert ours == pytest.approx(direct, rel=1e-9), (pc, col)
    # the sweep's Table 2 RMS error is its Case 2 figures'
    assert out["sweeps"]["MPC_XY_P"][0]["table2_rms_rel_error"] == _cost(figs, TARGETS)
    assert set(PREDICTIONS) <= set(figs)
    # the profile it writes loads and carries the fitted values over the base profile
    f = tmp_path / "fitted.toml"
    f.write_text(cal.profile_toml())
    s = flight_settings(load_profile(f))
    assert s.generator == "px4"
    assert s.trajectory.MPC_ACC_HOR == cal.fitted["MPC_ACC_HOR"]
    assert s.gains.pos_xy_p == cal.fitted["MPC_XY_P"]
    assert s.gains.vel_xy_i == 0.1  # the base profile's


def test_cli_calibrate_json(capsys):
    code = main(["calibrate", "--scheduler", "inline", "--maxiter", "0", "--popsize", "1",
                 "--refine", "0", "--sweep-points", "0", "--no-predict", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["fitted"]) == {p.name for p in PARAMETERS}
    assert len(out["residuals_fitted"]) == 6 and out["wall_s"] > 0
    assert out["residuals_predicted"][0]["ours"] is None  # --no-predict


@pytest.mark.parametrize("argv", [["calibrate", "--maxiter", "-1"],
                                  ["calibrate", "--popsize", "0"],
                                  ["calibrate", "--base-profile", "nope"]])
def test_cli_calibrate_bad_input(argv, capsys):
    assert main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_sweep_keeps_every_other_name_at_the_center():
    center = {"MPC_ACC_HOR": 2.5, "MPC_XY_P": 0.6, "MPC_JERK_AUTO": 3.0}
    one = (CalibParameter("MPC_XY_P", 0.5, 0.7, "1/s", "test"),)
    sw = sweep(center, points=1, parameters=one, scheduler="inline")
    [(value, figs)] = sw["MPC_XY_P"]
    assert value == 0.5
    changes = {"setpoint_generator": "px4", "px4.MPC_ACC_HOR": 2.5, "px4.MPC_XY_P": 0.5,
               "px4.MPC_JERK_AUTO": 3.0}  # fmt: skip
    ind = run_scenario(load_scenario("case3").updated(changes), False).indicators
    assert figs[("case3", False, "I_zeta_deg_s")] == pytest.approx(ind.I_zeta_deg_s, rel=1e-9)
    assert {k[0] for k in figs} == {"case2", "case3"}
    with pytest.raises(ParameterError, match="NOPE"):
        sweep({"NOPE": 1.0}, points=1, parameters=one, scheduler="inline")
