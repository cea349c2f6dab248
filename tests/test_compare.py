"""The controller comparison and the CLI commands of the MPC issue, on short runs."""

import json

import pytest

from slungload.cli import main
from slungload.params import ParameterError
from slungload.studies.compare import compare
from swing_reference import CASE2_SWING_RAD_S


def test_compare_rows_table_and_solve_times(tmp_path):
    result = compare(["case2", "case1"], ("off", "pd", "mpc"), seeds=2, out=tmp_path,
                     duration_s=4.0)  # fmt: skip
    # case1 has no filter model: only "off"
    combos = {(r["scenario"], r["controller"]) for r in result.rows}
    assert combos == {("case2", "off"), ("case2", "pd"), ("case2", "mpc"), ("case1", "off")}
    assert len(result.rows) == 8 and {r["seed"] for r in result.rows} == {0, 1}
    assert {t["controller"] for t in result.table if t["scenario"] == "case2"} == {
        "off", "pd", "mpc"}
    s = result.mpc_solve_ms
    assert 0 < s["median"] <= s["p99"] <= s["max"]
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert set(data["results"][0]) >= {"scenario", "controller", "seed", "t_m_s",
                                       "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ", "completed"}
    assert (tmp_path / "compare-case2.png").stat().st_size > 1000
    md = (tmp_path / "comparison.md").read_text()
    assert "| case2 | mpc | 2 |" in md and "| case2 | pd |" in md and "| case2 | lq |" not in md
    assert (tmp_path / "poles-case2.png").is_file()


def test_compare_rejects_unknown_controllers():
    with pytest.raises(ParameterError, match="controller = 'lqr'"):
        compare(["case2"], ("lqr",), duration_s=1.0)
    with pytest.raises(ParameterError, match="seeds = 0"):
        compare(["case2"], seeds=0)


def test_compare_poses_the_bound_before_any_run(monkeypatch):
    """A scenario whose bound cannot be posed (Case 1 starts off its formation; a swing
    limit of 45 deg, which mpc.zeta_max_deg allows and the bound does not) is an error
    naming the scenario and the setting before any controller flies."""
    import slungload.studies.compare as cmp
    from slungload.sim.scenario import load_scenario

    def no_run(*args, **kwargs):
        raise AssertionError("a run started before the bound was posed")

    monkeypatch.setattr(cmp, "run_with_controller", no_run)
    with pytest.raises(ParameterError, match="bound of scenario 'case1'.*initial r1 - r2"):
        compare(["case1"], ("off",), duration_s=6.0, bound=True)
    wide = load_scenario("case2").updated({"mpc.zeta_max_deg": 45.0})
    with pytest.raises(ParameterError, match=r"mpc.zeta_max_deg = 45 deg.*\(0, 45\)"):
        compare([wide], ("pd",), duration_s=6.0, bound=True)


@pytest.mark.slow  # the API's run (test_compare_rows_table_and_solve_times) stays default
def test_cli_compare_tune_and_mpc_run(capsys):
    # durations at the stop criterion's 5 s hold: a shorter run is refused, as in a TOML
    assert main(["compare", "case2", "--controllers", "off,pd", "--duration", "5",
                 "--json"]) == 0  # fmt: skip
    d = json.loads(capsys.readouterr().out)
    assert len(d["results"]) == 2 and d["mpc_solve_ms"] is None
    assert main(["run", "case2", "--payload-controller", "mpc", "--duration", "5",
                 "--json"]) == 0  # fmt: skip
    d = json.loads(capsys.readouterr().out)["runs"]["on"]
    # the transport MPC runs in the compiled engine (its solve through OSQP's embedded code)
    assert d["payload_controller"] == "mpc" and d["engine"] == "compiled"
    # transport by default: one solve per mpc.solve_every_ticks (20) of the 500 ticks
    assert d["solver"]["ticks"] == 500 // 20 and d["solver"]["solve_ms"]["median"] > 0
    assert main(["tune-fgdf", "case2", "--betas", "0.99", "0.998", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert "beta_star" in d and d["beta_paper"] == 0.998
    assert main(["tune-fgdf", "case1"]) == 2
    assert "no filter model" in capsys.readouterr().err
    assert main(["run", "case2", "--payload-controller", "mpc", "--pc-law",
                 "paper"]) == 2  # transport plans through the feedforward law  # fmt: skip


def test_linear_swing_damping_off_pd():
    from slungload.analysis.linear_analysis import payload_control_modes
    from slungload.sim.onboard_model import onboard_model
    from slungload.sim.scenario import load_scenario

    lin = onboard_model(load_scenario("case2")).linearization()
    modes = {m.law: m for m in payload_control_modes(lin)}
    assert set(modes) == {"off", "pd"}
    assert 0 < modes["off"].damping < modes["pd"].damping
    # the cascade-held swing of the nonlinear tick (swing_reference), to this model's 3 %
    assert modes["off"].frequency_rad_s == pytest.approx(CASE2_SWING_RAD_S, rel=0.03)


def test_scenario_selects_the_mpc(tmp_path, capsys):
    from slungload.sim.scenario import load_scenario

    path = tmp_path / "mpc_case2.toml"
    load_scenario("case2").updated({"payload_control.controller": "mpc"}).to_toml(path)
    assert main(["run", str(path), "--duration", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"]["on"]["payload_controller"] == "mpc"
    # --pc switches the scenario's controller; --payload-controller overrides it
    assert main(["run", str(path), "--pc", "both", "--duration", "5", "--json"]) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert runs["on"]["payload_controller"] == "mpc" and "solver" not in runs["off"]
    assert main(["run", str(path), "--payload-controller", "pd", "--duration", "5",
                 "--json"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["runs"]["on"]["payload_controller"] == "pd"
