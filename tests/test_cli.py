import json
import subprocess
import sys

import numpy as np
import pytest

from slungload.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_linearize_json_reproduces_eqs_50_to_53(capsys):
    code, out, _ = run(capsys, "linearize", "--json")
    assert code == 0
    d = json.loads(out)
    for key in ("A", "B", "A_zeta", "B_zeta", "Phi", "Psi", "poles", "swing_period_s",
                "observability_rank"):
        assert key in d
    assert np.array(d["A"]).shape == (14, 14) and np.array(d["B"]).shape == (14, 6)
    assert np.round(d["A_zeta"], 4).tolist() == [[0, 1], [-1.1876, 0]]
    assert np.round(np.array(d["B_zeta"]) * 1e3, 4).tolist()[1] == [-0.5051, 0, 0, -0.5051, 0, 0]
    phi = np.array(d["Phi"])
    assert [round(phi[0, 0], 4), round(phi[0, 1], 3), round(phi[1, 0], 4),
            round(phi[1, 1], 4)] == [0.9999, 0.010, -0.0119, 0.9999]
    assert np.round(np.array(d["Psi"]) * 1e5, 4).tolist() == [
        [-0.0025, 0, 0, -0.0025, 0, 0], [-0.5051, 0, 0, -0.5051, 0, 0]]
    assert d["observability_rank"] == 2
    assert all(len(p) == 2 for p in d["poles"]) and len(d["poles"]) == 14
    assert d["swing_period_s"] == pytest.approx(5.7657, abs=1e-4)


def test_linearize_human_output_shows_the_printed_digits(capsys):
    code, out, _ = run(capsys, "linearize")
    assert code == 0
    for text in ("A_zeta", "-1.188", "-0.0005051", "0.9999", "-0.01188", "-2.525e-08",
                 "-5.051e-06", "period 5.76571 s", "observability rank of (A_zeta, H): 2"):
        assert text in out


def test_linearize_options(capsys):
    code, out, _ = run(capsys, "linearize", "--gamma-bar", "4", "0", "0", "--payload-mass",
                       "100", "--cable-length", "15", "--vehicle-mass", "70", "--g", "9.81",
                       "--dt", "0.02", "--json")
    d = json.loads(out)
    assert code == 0 and d["dt_s"] == 0.02
    assert d["A_zeta"][1][0] == pytest.approx(-9.81 * 240 / (70 * np.sqrt(900 - 16)))


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["linearize", "--payload-mass", "-1"], "--payload-mass = -1: must be a finite number"),
        (["linearize", "--cable-length", "0"], "--cable-length = 0: must be a finite number"),
        (["linearize", "--vehicle-mass", "nan"], "--vehicle-mass = nan: must be a finite number"),
        (["linearize", "--gamma-bar", "0", "40", "0"], "below 2 L = 30 m"),
        (["linearize", "--gamma-bar", "0", "10", "1"], "horizontal"),
        (["linearize", "--gamma-bar", "0", "0", "0"], "|gamma_bar| >= 0.01 m"),
        (["linearize", "--dt", "0"], "--dt = 0: must be a finite number in [0.0001, 10] s"),
        (["linearize", "--dt", "x"], "--dt = 'x': must be a finite number"),
        (["mass", "--gamma-bar", "0", "10", "0", "--attitude", "95", "0",
          "--disturbance", "0", "0", "0"], "--attitude = 95: must be a finite number in (-90,"),
        (["mass", "--gamma-bar", "0", "10", "0", "--attitude", "8", "0",
          "--disturbance", "0", "0", "0", "--attitude2", "8", "0"], "--disturbance2"),
        (["model", "export", "--format", "pdf", "--out", "x"], "invalid choice: 'pdf'"),
        (["compare", "case2", "--controllers", "mpc", "--mpc-zeta-max", "0"],
         "--mpc-zeta-max = 0: must be a finite number in (0, 45] deg"),
        (["run", "case2", "--mpc-mode", "fast"], "invalid choice: 'fast'"),
        (["run", "case2", "--payload-controller", "mpc", "--mpc-mode", "transport",
          "--pc-law", "paper", "--duration", "6"], "pc_law 'feedforward'"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_mass_single_and_two_vehicle(capsys):
    code, out, _ = run(capsys, "mass", "--gamma-bar", "0", "10", "0", "--attitude", "8.38",
                       "0", "--disturbance", "0", "0", "0", "--json")
    d = json.loads(out)
    assert code == 0 and d["decided"] and d["mass_kg"] == pytest.approx(100.0, rel=1e-3)
    # vehicle 1 alone is ambiguous here: 100 kg and 133 kg
    from slungload.estimation.payload_mass import equilibrium_attitude_rad
    from slungload.params import PointMassParams

    fd1, fd2 = [85.0, 184.0, 35.0], [348.0, 253.0, -398.0]
    att = [np.degrees(equilibrium_attitude_rad(v, PointMassParams(), (0, 10, 0), fd))
           for v, fd in ((1, fd1), (2, fd2))]
    args = ["mass", "--gamma-bar", "0", "10", "0", "--attitude", *map(str, att[0]),
            "--disturbance", *map(str, fd1)]
    code, out, _ = run(capsys, *args)
    assert code == 0 and "undecided" in out and "two positive roots" in out
    code, out, _ = run(capsys, *args, "--attitude2", *map(str, att[1]),
                       "--disturbance2", *map(str, fd2), "--json")
    d = json.loads(out)
    assert d["decided"] and d["mass_kg"] == pytest.approx(100.0, rel=1e-9)
    assert len(d["vehicles"]) == 2


def test_console_script_runs():
    res = subprocess.run([sys.executable, "-m", "slungload.cli", "linearize", "--json"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0 and "swing_period_s" in json.loads(res.stdout)
    res = subprocess.run([sys.executable, "-m", "slungload.cli", "linearize", "--dt", "-1"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2 and res.stderr.count("\n") == 1


@pytest.mark.parametrize("fmt, expected", [("casadi", "M.casadi"), ("c", "pointmass_model.c"),
                                           ("latex", "pointmass_model.tex")])
def test_model_export_writes_files(capsys, tmp_path, fmt, expected):
    out = tmp_path / fmt
    code, stdout, _ = run(capsys, "model", "export", "--format", fmt, "--out", str(out))
    assert code == 0 and (out / expected).is_file() and expected in stdout


def test_run_json_and_table(capsys, tmp_path):
    code, out, _ = run(capsys, "run", "case2", "--pc", "both", "--duration", "6", "--json")
    d = json.loads(out)
    assert code == 0 and d["scenario"] == "case2" and set(d["runs"]) == {"off", "on"}
    for r in d["runs"].values():
        for key in ("t_m_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ", "mass_estimate_kg",
                    "zeta_rms_error_deg", "R_measured_rad2", "completed"):
            assert key in r
        assert r["completed"] is False and r["mass_estimate_kg"] is None
    out_dir = tmp_path / "res"
    code, out, _ = run(capsys, "run", "case1", "--duration", "10", "--out", str(out_dir))
    assert code == 0 and "without PC" in out
    assert (out_dir / "summary.json").is_file() and (out_dir / "series-pc-off.npz").is_file()
    assert (out_dir / "swing.png").is_file() and (out_dir / "formation_error.png").is_file()


@pytest.mark.parametrize("argv, needle", [
    (["run", "nosuch"], "neither a packaged case"),
    (["run", "case2", "--duration", "-1"], "--duration = -1: must be a finite number"),
])  # fmt: skip
def test_run_bad_input(capsys, argv, needle):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1


def test_payload_control_needs_a_mass_or_a_prior(capsys, tmp_path):
    from slungload.sim.scenario import load_scenario

    path = tmp_path / "no_prior.toml"
    load_scenario("case1").updated({"estimation.payload_mass_prior_kg": None}).to_toml(path)
    code = main(["run", str(path), "--pc", "on", "--duration", "10"])
    err = capsys.readouterr().err
    assert code == 2 and "payload control needs" in err and len(err.strip().splitlines()) == 1


def _options(parser, path=()):
    """(command path, action) for every option of every (sub)command."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, (*path, name))
        else:
            yield path, action


def test_every_option_has_help_and_states_its_default():
    import argparse

    from slungload.cli import build_parser

    options = list(_options(build_parser()))
    assert len(options) > 60
    for path, action in options:
        where = f"{' '.join(path)} {action.option_strings or action.dest}"
        assert action.help and action.help != argparse.SUPPRESS, where
        flag = action.nargs == 0  # store_true, --help, --version: nothing to default
        positional = not action.option_strings
        if not (flag or positional):
            assert "default" in action.help or "required" in action.help, where
            if action.required:
                assert "required" in action.help, where


def test_version_prints_the_installed_version(capsys):
    from importlib.metadata import version

    code, out, _ = run(capsys, "--version")
    assert code == 0
    assert out.strip() == f"slungload {version('slungload')}"


def test_one_parser_function_per_command():
    from slungload.cli import COMMAND_PARSERS, build_parser

    commands = next(a for a in build_parser()._actions if a.dest == "command").choices
    assert len(COMMAND_PARSERS) == len(commands)
    assert "compare" in commands and "reproduce" in commands


def test_linearize_lists_the_zero_poles_once_and_says_marginally_stable(capsys):
    code, out, _ = run(capsys, "linearize")
    assert code == 0
    assert "damping -0" not in out and "wn 0 rad/s" not in out
    assert "s = 0 (x6)" in out  # three free translations of the formation, position + speed
    assert "+-1.0898j" in out and "period 5.766 s" in out  # the swing, 2 pi / 1.0898
    assert "marginally stable" in out
