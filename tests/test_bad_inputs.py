"""Bad inputs through the real command line (a process per case): each must exit with
the right status and exactly one line on stderr naming the field or path, no traceback,
and leave the disk as it was (no results, no temporary files, the user's files intact).

Bad input fails before any simulation, so a case would cost about one interpreter start:
the cases run in processes forked from one interpreter that has imported the command line
(:mod:`forked_cli`), each still a process of its own with the real exit status and output;
a few calls go through a plain subprocess, and two cases are checked to give the same
either way."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from forked_cli import ForkedCli

CLI = [sys.executable, "-m", "slungload.cli"]
LIN = ["linearize"]
MASS = ["mass", "--gamma-bar", "0", "10", "0", "--attitude", "8", "0",
        "--disturbance", "0", "0", "0"]  # fmt: skip
BAD_SCENARIO_FILES = {
    "empty.toml": b"",
    "noname.toml": b"duration_s = 10.0\n",
    "binary.toml": bytes(range(256)),
    "latin1.toml": 'name = "caf\xe9"\n'.encode("latin-1"),
    "delay.toml": None,  # case2 with sensors.delay_s = 1000, written below
    "long.toml": None,  # case2 with duration_s = 1e12
    "short_cable.toml": None,  # case2 with a 6 m cable at 10 m separation
    "wind.toml": None,  # case2 in a 30 m/s wind
    "mpc.toml": None,  # case2 with the MPC in regulate mode, which has no C form
    "prior_neg.toml": None,  # case1 with payload_mass_prior_kg = -5
    "prior_zero.toml": None,  # ... = 0
    "prior_nan.toml": None,  # ... = nan
    "mass_method.toml": None,  # case1 with mass_method = "magic"
    "typo_px4.toml": None,  # case2 with [px4] MPC_XY_CRUSE = 5.0
    "change_1e9.toml": None,  # case1 whose payload becomes 1e9 kg at 10 s
    "prior_1e9.toml": None,  # case1 with payload_mass_prior_kg = 1e9
    "onboard_1e6.toml": None,  # case1 with the on-board cable_length_m = 1e6
    "payload_1e6.toml": None,  # case2 with a 1e6 kg payload
    "wind100.toml": None,  # case2 in a 100 m/s wind
    "noprior.toml": None,  # case1 without a prior: no swing model, so no payload control
    "typo.params": b"1\t1\tMPC_XY_CRUSE\t5.0\t9\n",
    "oneline.params": b"1\t1\tMPC_XY_P\t" + b"9" * 10_000_000 + b"\t9\n",  # 10 MB, one line
    "long_line.params": b"1\t1\tMPC_XY_P\t0.9\t9 " + b"x" * 5000 + b"\n",
    "latin1_profile.toml": 'description = "caf\xe9"\n'.encode("latin-1"),
    "number_px4_profile.toml": b"px4 = 5\n",
    "number_description_profile.toml": b"description = 5\n",
}
CAMPAIGNS = {
    "short.toml": '[campaign]\nname = "c"\nscenario = "case2"\n[campaign.run]\n'
                  'duration_s = 0.001\n',
    "huge.toml": '[campaign]\nname = "c"\nscenario = "case2"\nreplicates = 100000000000\n',
    "zero.toml": '[campaign]\nname = "c"\nscenario = "case2"\n[campaign.grid]\n'
                 '"system.environment.wind_ned_m_s" = { values = [1.0], direction = [0, 0, 0] }\n',
    "ok.toml": '[campaign]\nname = "c"\nscenario = "case2"\ncontrollers = ["off"]\n'
               '[campaign.run]\nduration_s = 1.0\n',
}  # fmt: skip

# (argv, exit status, text stderr must contain); paths are relative to the working
# directory, which holds `sentinel.txt`, `proj/notes.txt`, the files above and
# `results/` (earlier slungload run results).
CASES = [
    # numeric options: a stated finite range each
    (LIN + ["--payload-mass", "1e300"], 2, "--payload-mass = 1e300: must be a finite number in"),
    (LIN + ["--gamma-bar", "0", "1e-300", "0"], 2, "|gamma_bar| >= 0.01 m"),
    (LIN + ["--gamma-bar", "1e300", "0", "0"], 2, "--gamma-bar = 1e300"),
    (LIN + ["--cable-length", "1e300"], 2, "--cable-length = 1e300"),
    (LIN + ["--drag", "1e300"], 2, "--drag = 1e300"),
    (LIN + ["--dt", "1e300"], 2, "--dt = 1e300"),
    (LIN + ["--dt", "nan"], 2, "--dt = nan"),
    (LIN + ["--g=-inf"], 2, "--g = -inf"),
    (LIN + ["--vehicle-mass", "x"], 2, "--vehicle-mass = 'x'"),
    (MASS + ["--cable-length", "1e300"], 2, "--cable-length = 1e300"),
    (MASS[:-3] + ["nan", "0", "0"], 2, "--disturbance = nan"),
    (MASS[:-3] + ["inf", "0", "0"], 2, "--disturbance = inf"),
    (MASS[:-3] + ["1e300", "0", "0"], 2, "--disturbance = 1e300"),
    (MASS + ["--rel-tol", "0"], 2, "--rel-tol = 0"),
    (["mass", "--gamma-bar", "0", "40", "0", "--attitude", "8", "0", "--disturbance", "0",
      "0", "0"], 2, "gamma_bar_m = [0.0, 40.0, 0.0]: |gamma_bar| = 40 m must be below 2 L"),
    (["run", "case2", "--duration", "inf"], 2, "--duration = inf"),
    (["run", "case2", "--duration", "-1"], 2, "--duration = -1"),
    (["run", "case2", "--duration", "nan"], 2, "--duration = nan"),
    (["run", "case2", "--duration", "1e9"], 2, "--duration = 1e9"),
    (["run", "case2", "--duration", "0.001"], 2, "Scenario.duration_s = 0.001"),
    (["run", "case1", "--duration", "3"], 2, "Scenario.stop.hold_s = 5.0: must not exceed"),
    (["run", "case2", "--seed", "-1"], 2, "--seed = -1"),
    (["tune-fgdf", "case2", "--seed", "-1"], 2, "--seed = -1"),
    (["tune-fgdf", "case2", "--betas", "0"], 2, "--betas = 0"),
    (["compare", "case2", "--duration", "inf"], 2, "--duration = inf"),
    (["compare", "case2", "--duration", "-1"], 2, "--duration = -1"),
    (["compare", "case2", "--duration", "nan"], 2, "--duration = nan"),
    (["compare", "case2", "--duration", "0.001"], 2, "Scenario.duration_s = 0.001"),
    (["compare", "case2", "--seeds", "0"], 2, "--seeds = 0"),
    (["compare", "noprior.toml", "--controllers", "pd"], 2,
     "scenario 'case1': payload control needs the filter's payload mass"),
    (["compare", "noprior.toml", "--controllers", "shaper"], 2, "so only 'off' can run"),
    (["run", "noprior.toml", "--pc", "on"], 2, "payload control needs the filter's payload "
     "mass"),
    (["compare", "case2", "--controllers", ""], 2, "--controllers = ''"),
    (["compare", "case2", "--controllers", "off,off"], 2, "twice"),
    (["compare", "case2", "--controllers", "pid"], 2, "'pid' is not one of"),
    (["campaign", "ok.toml", "--workers", "100000"], 2, "--workers = 100000"),
    (["campaign", "ok.toml", "--workers", str(os.cpu_count() + 1)], 2, "cores"),
    (["campaign", "ok.toml", "--scheduler", "not a url"], 2, "--scheduler = 'not a url'"),
    (["campaign", "ok.toml", "--scheduler", "tcp://127.0.0.1:1"], 2, "cannot connect"),
    (["campaign", "short.toml"], 2, "campaign.run.duration_s = 0.001"),
    (["campaign", "huge.toml"], 2, "campaign.replicates = 100000000000: a plan of 1e+11 runs"),
    (["campaign", "zero.toml"], 2, "direction = [0.0, 0.0, 0.0]: must not be zero"),
    (["campaign", "empty.toml"], 2, "[campaign] table"),
    (["campaign", "binary.toml"], 2, "binary.toml: not UTF-8"),
    # scenario files
    (["run", "empty.toml"], 2, "Scenario.duration_s: required field is missing"),
    (["run", "noname.toml"], 2, "Scenario.name: required field is missing"),
    (["run", "binary.toml"], 2, "binary.toml: not UTF-8"),
    (["run", "latin1.toml"], 2, "latin1.toml: not UTF-8"),
    (["run", "nosuch.toml"], 2, "neither a packaged case"),
    (["run", "delay.toml"], 2, "Scenario.sensors.delay_s = 1000.0"),
    (["run", "long.toml"], 2, "a run of 1e+14 ticks needs about"),
    (["run", "short_cable.toml"], 2, "no equilibrium found"),
    (["run", "wind.toml"], 2, "the point-mass estimate in the 30 m/s wind, its drag included "
     "asks vehicle 1 for"),
    (["run", "wind100.toml"], 2, "the point-mass estimate in the 100 m/s wind, its drag "
     "included asks vehicle 1 for"),
    # plausibility: what the vehicles can lift and hold, checked before anything is built
    (["run", "change_1e9.toml"], 2, "payload_changes.0.mass_kg = 1e+09: the vehicles cannot "
     "lift this payload: holding it in the 2.5 m/s wind asks vehicle"),
    (["compare", "change_1e9.toml"], 2, "payload_changes.0.mass_kg = 1e+09"),
    (["run", "prior_1e9.toml"], 2, "estimation.payload_mass_prior_kg = 1e+09: outside "
     "estimation.mass_bounds_kg = [1, 500]"),
    (["run", "onboard_1e6.toml"], 2, "estimation.cable_length_m = 1e+06: not a plausible "
     "on-board cable length"),
    (["run", "payload_1e6.toml"], 2, "system.payload.mass_kg = 1e+06: the vehicles cannot "
     "lift this payload"),
    (["compare", "payload_1e6.toml", "--controllers", "off"], 2, "system.payload.mass_kg"),
    (["run", "prior_neg.toml"], 2, "estimation.payload_mass_prior_kg = -5.0"),
    (["run", "prior_zero.toml"], 2, "estimation.payload_mass_prior_kg = 0.0"),
    (["run", "prior_nan.toml"], 2, "estimation.payload_mass_prior_kg = nan"),
    (["run", "mass_method.toml"], 2, "estimation.mass_method = 'magic'"),
    # input files: regular, at most 1 MiB, UTF-8, typed; PX4 names checked
    (["run", "case2", "--px4-params", "/dev/zero"], 2,
     "--px4-params = '/dev/zero': is not a regular file"),
    (["run", "case2", "--px4-params", "proj"], 2, "--px4-params = 'proj': is a directory"),
    (["run", "case2", "--px4-params", "nosuch.params"], 2,
     "--px4-params = 'nosuch.params': cannot be read"),
    (["run", "case2", "--px4-params", "oneline.params"], 2,
     "--px4-params = 'oneline.params': 10000016 bytes, more than the 1048576 B limit"),
    (["run", "case2", "--px4-params", "long_line.params"], 2,
     "line 1: '1\\t1\\tMPC_XY_P\\t0.9\\t9 xxxx"),
    (["run", "case2", "--px4-params", "binary.toml"], 2,
     "--px4-params = 'binary.toml': not UTF-8"),
    (["run", "case2", "--px4-params", "typo.params"], 2,
     "--px4-params.MPC_XY_CRUSE = 5.0: did you mean MPC_XY_CRUISE?"),
    (["run", "typo_px4.toml"], 2, "Scenario.px4.MPC_XY_CRUSE = 5.0: did you mean MPC_XY_CRUISE?"),
    (["run", "case2", "--profile", "latin1_profile.toml"], 2,
     "--profile = 'latin1_profile.toml': not UTF-8"),
    (["run", "case2", "--profile", "number_px4_profile.toml"], 2,
     "profile 'number_px4_profile'.px4 = 5: must be a table"),
    (["run", "case2", "--profile", "number_description_profile.toml"], 2,
     "profile 'number_description_profile'.description = 5: must be a string"),
    (["run", "case2", "--profile", "/dev/zero"], 2, "--profile = '/dev/zero': is not a regular"),
    (["run", "case2", "--profile", ""], 2,
     "--profile = '': neither a packaged profile (paper-calibrated, px4-default, slungload)"),
    (["reproduce", "--out", "rep", "--profile", ""], 2,
     "--profile = '': neither a packaged profile (paper-calibrated, px4-default, slungload)"),
    (["run", "/dev/zero"], 2, "neither a packaged case"),
    (["campaign", "/dev/zero"], 2, "neither a file nor a packaged campaign"),
    # damaged results directories: the damaged file named, never loaded through pickle
    *[(["animate", f"damaged_{k}", "--out", "a.gif"], 2,
       f"damaged_{k}': series-pc-off.npz: damaged series file") for k in
      ("truncated", "random", "pickled")],
    # output paths: checked before any work, never a file slungload did not write
    (["run", "case2", "--duration", "6", "--out", "."], 2, "--out = '.'"),
    (["run", "case2", "--duration", "6", "--out", ".."], 2, "--out = '..'"),
    (["run", "case2", "--duration", "6", "--out", "proj"], 2, "did not write"),
    (["run", "case2", "--duration", "6", "--out", "proj", "--overwrite"], 2, "did not write"),
    (["run", "case2", "--duration", "6", "--out", "sentinel.txt"], 2, "not a directory"),
    (["run", "case2", "--duration", "6", "--out", "sentinel.txt/x"], 2, "not a directory"),
    (["run", "case2", "--duration", "6", "--out", ""], 2, "--out = ''"),
    (["run", "case2", "--duration", "6", "--out", "results"], 2, "pass --overwrite"),
    (["run", "case2", "--duration", "6", "--out", "/proc/slungload-out"], 2,
     "--out = '/proc/slungload-out': cannot create a directory in '/proc'"),
    (["run", "case2", "--duration", "6", "--out", "/proc/self/x/y"], 2,
     "--out = '/proc/self/x/y': '/proc/self' is not writable"),
    (["run", "case2", "--duration", "6", "--out", "link", "--overwrite"], 2,
     "--out = 'link': is a symbolic link (to 'results'); name the directory itself"),
    (["run", "case2", "--duration", "6", "--out", "newlink"], 2,
     "--out = 'newlink': is a symbolic link"),
    (["tune-fgdf", "case2", "--plot", "plotlink.png", "--overwrite"], 2,
     "--plot = 'plotlink.png': is a symbolic link"),
    (["compare", "case2", "--out", "proj"], 2, "did not write"),
    (["compare", "case2", "--out", "."], 2, "--out = '.'"),
    (["reproduce", "--out", "proj"], 2, "did not write"),
    (["reproduce", "--out", "results"], 2, "pass --overwrite"),
    (["model", "export", "--format", "latex", "--out", ""], 2, "--out = ''"),
    (["model", "export", "--format", "c", "--out", "."], 2, "--out = '.'"),
    (["model", "export", "--format", "c", "--out", "proj", "--overwrite"], 2, "did not write"),
    (["campaign", "ok.toml", "--out", "proj"], 2, "did not write"),
    (["campaign", "ok.toml", "--out", "results"], 2, "not a campaign's"),
    (["tune-fgdf", "case2", "--plot", "out.xyz"], 2, "unknown format '.xyz'"),
    (["tune-fgdf", "case2", "--plot", "proj"], 2, "is a directory"),
    (["tune-fgdf", "case2", "--plot", "nodir/plot.png"], 2, "not an existing directory"),
    (["tune-fgdf", "case2", "--plot", "sentinel.txt"], 2, "unknown format"),
    (["tune-fgdf", "case1"], 2, "no filter model"),
    # the on-board C export
    (["export", "onboard", "nosuch.toml", "--out", "ob"], 2, "neither a packaged case"),
    (["export", "onboard", "case2", "--out", "sentinel.txt"], 2, "not a directory"),
    (["export", "onboard", "case2", "--out", "proj"], 2, "did not write"),
    (["export", "onboard", "case2", "--out", "results"], 2, "pass --overwrite"),
    (["export", "onboard", "case2", "--out", "ob", "--duration", "nan"], 2, "--duration = nan"),
    (["export", "onboard", "mpc.toml", "--out", "ob"], 2,
     "mpc.mode = 'regulate': the on-board export has the transport MPC only"),
]  # fmt: skip


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root``; files with their size and modification time."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns) if p.is_file() else (-1, 0)
    return out


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """tmp/work (the working directory) inside tmp, with the user's files around."""
    root = tmp_path_factory.mktemp("bad")
    (root / "outside.txt").write_text("the parent's file")
    work = root / "work"
    (work / "proj").mkdir(parents=True)
    (work / "sentinel.txt").write_text("keep me")
    (work / "proj" / "notes.txt").write_text("the user's notes")
    for name, data in BAD_SCENARIO_FILES.items():
        if data is not None:
            (work / name).write_bytes(data)
    from slungload.sim.scenario import load_scenario

    case2 = load_scenario("case2")
    # written as TOML by hand where the scenario itself would refuse the value
    (work / "delay.toml").write_text(case2.to_toml().replace("delay_s = 0.04",
                                                             "delay_s = 1000.0"))
    (work / "long.toml").write_text(case2.to_toml().replace(
        f"duration_s = {case2.duration_s!r}", "duration_s = 1e12"))
    case2.updated({"system.cable.length_m": 6.0}).to_toml(work / "short_cable.toml")
    case2.updated({"system.environment.wind_ned_m_s": [30.0, 0.0, 0.0]}).to_toml(
        work / "wind.toml")
    case2.updated({"payload_control.controller": "mpc", "mpc.mode": "regulate"}).to_toml(
        work / "mpc.toml")
    case1 = load_scenario("case1").to_toml()
    for name, value in (("neg", "-5.0"), ("zero", "0.0"), ("nan", "nan")):
        (work / f"prior_{name}.toml").write_text(case1.replace(
            "payload_mass_prior_kg = 80.0", f"payload_mass_prior_kg = {value}"))
    (work / "mass_method.toml").write_text(case1.replace('mass_method = "pair"',
                                                         'mass_method = "magic"'))
    c1 = load_scenario("case1")
    c1.updated({"payload_changes": [{"t_s": 10.0, "mass_kg": 1e9}]}).to_toml(
        work / "change_1e9.toml")
    c1.updated({"estimation.payload_mass_prior_kg": 1e9}).to_toml(work / "prior_1e9.toml")
    c1.updated({"estimation.payload_mass_prior_kg": None}).to_toml(work / "noprior.toml")
    c1.updated({"estimation.cable_length_m": 1e6}).to_toml(work / "onboard_1e6.toml")
    case2.updated({"system.payload.mass_kg": 1e6}).to_toml(work / "payload_1e6.toml")
    case2.updated({"system.environment.wind_ned_m_s": [100.0, 0.0, 0.0]}).to_toml(
        work / "wind100.toml")
    (work / "typo_px4.toml").write_text(case2.to_toml() + "\n[px4]\nMPC_XY_CRUSE = 5.0\n")
    for name, text in CAMPAIGNS.items():
        (work / name).write_text(text)
    from slungload.output_dir import results_dir

    with results_dir(work / "results", "run") as tmp:  # earlier results of ours
        (tmp / "summary.json").write_text("{}")
    (work / "link").symlink_to("results")  # a link to them
    (work / "newlink").symlink_to("nothing-yet")  # a dangling link
    (work / "plotlink.png").symlink_to("sentinel.txt")
    import io

    import numpy as np

    good = io.BytesIO()
    np.savez_compressed(good, t_s=np.arange(1000.0))
    damaged = {"truncated": good.getvalue()[: len(good.getvalue()) // 2],
               "random": np.random.default_rng(0).bytes(4096)}
    pickled = io.BytesIO()
    np.savez(pickled, t_s=np.array([{"a": 1}], dtype=object))  # needs pickle to load
    damaged["pickled"] = pickled.getvalue()
    for name, data in damaged.items():  # results directories with a damaged series file
        with results_dir(work / f"damaged_{name}", "run") as tmp:
            case2.to_toml(tmp / "scenario.toml")
            (tmp / "series-pc-off.npz").write_bytes(data)
    return root


ENV = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")


def _cli(args, cwd):
    """``python -m slungload.cli *args`` in a subprocess of its own."""
    return subprocess.run(CLI + list(args), cwd=cwd, capture_output=True, text=True,
                          timeout=120, env=ENV)  # fmt: skip


@pytest.fixture(scope="module")
def cli():
    """The command line in a process forked per call (:class:`forked_cli.ForkedCli`)."""
    forked = ForkedCli(ENV)
    yield forked.run
    forked.close()


@pytest.mark.parametrize("argv, status, needle", CASES, ids=[" ".join(c[0])[:60] for c in CASES])
def test_bad_input_is_one_line_and_touches_nothing(tree, cli, argv, status, needle):
    work = tree / "work"
    before = _tree(tree)
    res = cli(argv, work)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == status, res.stderr
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr  # one line only
    assert needle in lines[0], lines[0]
    assert res.stdout == ""
    assert _tree(tree) == before  # nothing written, nothing removed, nothing half-done
    assert len(lines[0]) < 600  # a message, not a dump of the input


@pytest.mark.parametrize("argv", [["run", "case2", "--duration", "inf"],
                                  ["run", "short_cable.toml"]])
def test_a_forked_call_is_the_subprocess_call(tree, cli, argv):
    """The forked process gives what a subprocess gives: status, stdout, stderr."""
    forked, plain = cli(argv, tree / "work"), _cli(argv, tree / "work")
    assert (forked.returncode, forked.stdout, forked.stderr) == (
        plain.returncode, plain.stdout, plain.stderr)
    assert forked.returncode == 2 and forked.stderr


def test_data_loss_cases_keep_the_sentinel(tree):
    """--out naming the working directory, its parent, or a user's directory (the
    cases above) refuses; a new directory is created, marked and a second run needs
    --overwrite, which replaces only that directory."""
    work = tree / "work"
    outside = tree / "outside.txt"
    res = _cli(["model", "export", "--format", "latex", "--out", "new/export"], work)
    assert res.returncode == 0, res.stderr
    marker = json.loads((work / "new" / "export" / ".slungload-results.json").read_text())
    assert marker["tool"] == "slungload" and marker["kind"] == "model-export"
    again = _cli(["model", "export", "--format", "c", "--out", "new/export", "--overwrite"],
                 work)  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert not (work / "new" / "export" / "pointmass_model.tex").exists()  # replaced whole
    assert (work / "sentinel.txt").read_text() == "keep me"
    assert (work / "proj" / "notes.txt").read_text() == "the user's notes"
    assert outside.read_text() == "the parent's file"
    assert sorted(p.name for p in (work / "new").iterdir()) == ["export"]  # no temporaries


def _strict(text: str):
    def reject(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=reject)


@pytest.mark.parametrize("argv", [
    LIN + ["--json"],
    LIN + ["--drag", "1e6", "--dt", "10", "--json"],  # the ranges' far corner
    MASS + ["--json"],
    ["mass", "--gamma-bar", "0", "10", "0", "--attitude", "0", "0", "--disturbance", "0",
     "0", "0", "--json"],  # undecided: mass_kg is null, not NaN
    ["run", "case2", "--duration", "6", "--json"],
    ["compare", "case2", "--controllers", "off", "--duration", "6", "--json"],
])  # fmt: skip
def test_json_output_is_strict_json(tmp_path, cli, argv):
    res = cli(argv, tmp_path)
    assert res.returncode == 0, res.stderr
    assert isinstance(_strict(res.stdout), dict)


def test_campaign_json_is_strict_and_resumes_into_its_own_directory(tree, cli, tmp_path):
    (tmp_path / "ok.toml").write_text(CAMPAIGNS["ok.toml"])
    args = ["campaign", "ok.toml", "--scheduler", "inline", "--out", "c", "--json"]
    first = cli(args, tmp_path)
    assert first.returncode == 0, first.stderr
    assert _strict(first.stdout)["runs"] == 1
    again = cli(args, tmp_path)  # resumes: its own marked directory, nothing re-run
    assert again.returncode == 0 and _strict(again.stdout)["runs"] == 1


@pytest.mark.slow
def test_tune_fgdf_json_is_strict(tmp_path):
    res = _cli(["tune-fgdf", "case2", "--json", "--plot", "p.png"], tmp_path)
    assert res.returncode == 0, res.stderr
    _strict(res.stdout)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.png"]


def _wait_for_cpu_seconds(pid: int, seconds: float, timeout_s: float = 120.0) -> None:
    """Wait until process ``pid`` has spent ``seconds`` of CPU time (user + system, from
    /proc), so a signal reaches it past its start-up however loaded the machine is."""
    tick = os.sysconf("SC_CLK_TCK")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        if (int(fields[11]) + int(fields[12])) / tick >= seconds:
            return
        time.sleep(0.05)
    raise AssertionError(f"process {pid} did not reach {seconds} s of CPU in {timeout_s} s")


def test_interrupt_is_one_line_and_exit_130(tmp_path):
    proc = subprocess.Popen(CLI + ["run", "case2", "--duration", "20000", "--out", "res"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # a 35 s run  # fmt: skip
    _wait_for_cpu_seconds(proc.pid, 2.0)  # imported, building or running, whatever the load
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["slungload: interrupted"]
    assert list(tmp_path.iterdir()) == []  # no half-written results


def test_every_numeric_option_has_a_stated_range():
    """The mechanism: no numeric option parses without a Limit."""
    import argparse

    from slungload.cli import build_parser
    from slungload.limits import Limit

    def walk(parser):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from walk(sub)
            elif action.type is not None:
                yield action

    actions = list(walk(build_parser()))
    assert actions
    for action in actions:
        if action.choices is None:
            assert isinstance(action.type, Limit), action.option_strings


def test_readme_states_every_limit():
    from slungload.limits import LIMITS

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Limits and exit codes")[1].split("\n## ")[0]
    for option in LIMITS:
        assert f"`{option}" in section, option
    for status in ("**0**", "**1**", "**2**", "**130**", "--overwrite"):
        assert status in section
    from slungload.inputs import MAX_TEXT_BYTES

    assert MAX_TEXT_BYTES == 1024 * 1024 and "**1 MiB**" in section  # the stated limit
    for rule in ("rotor.max_speed_rad_s", "mass_bounds_kg", "flight envelope",
                 "mass_estimate_problem", "probe directory", "symbolic link",
                 "SLUNGLOAD_DEBUG"):  # fmt: skip
        assert rule in section, rule


def test_a_real_px4_dump_loads():
    """A real QGroundControl dump of a PX4 quadrotor (tests/data/README.md): every name
    loads; the modelled ones are applied with the file's values, every other name is
    listed once as not modelled."""
    from slungload.control.px4_params import (
        SUPPORTED,
        flight_settings,
        px4_parameter_names,
        read_parameter_file,
    )

    path = Path(__file__).parent / "data" / "px4_quadrotor.params"
    lines = [ln.split("\t") for ln in path.read_text().splitlines() if not ln.startswith("#")]
    dump = read_parameter_file(path)
    assert len(dump) == len(lines) > 800
    settings = flight_settings(extra=dump)
    modelled = {n for n in dump if n in SUPPORTED}
    assert set(settings.params) >= modelled and len(modelled) >= 20
    for name in modelled:
        assert settings.params[name] == dump[name]
    assert set(settings.ignored) == set(dump) - modelled  # each other name listed once
    assert settings.gains.pos_xy_p == dump["MPC_XY_P"]
    known = px4_parameter_names()
    assert len(known) > 2000
    assert set(SUPPORTED) - known == {"MPC_Z_ERR_MAX"}  # modelled, but not a v1.16 name


def test_misspelt_names_are_caught_with_a_suggestion():
    from slungload.control.px4_params import check_parameters
    from slungload.params import ParameterError

    for source, kw in (("scenario.px4", {}), ("--px4-params", {"from_file": True})):
        with pytest.raises(ParameterError, match="MPC_XY_CRUSE = 5.0: did you mean "
                           "MPC_XY_CRUISE\\?"):  # fmt: skip
            check_parameters({"MPC_XY_CRUSE": 5.0}, source, **kw)
    with pytest.raises(ParameterError, match="not a PX4 v1.16 parameter"):
        check_parameters({"FOO_BAR": 1.0}, "scenario.px4")
    assert check_parameters({"BAT_LOW_THR": 0.1}, "scenario.px4")[0] == {}


def _interrupted_run(cwd: Path, delay_s: float) -> tuple[int, list[str]] | None:
    """Exit status and stderr lines of `run case2 --out D` sent SIGINT after ``delay_s``;
    None when the run ended before (no interrupt delivered)."""
    proc = subprocess.Popen([sys.executable, "-m", "slungload", "run", "case2", "--out", "D"],
                            cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    time.sleep(delay_s)
    sent = proc.poll() is None
    if sent:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    return (proc.returncode, err.strip().splitlines()) if sent else None


@pytest.mark.slow
def test_interrupts_at_random_moments_end_cleanly(tmp_path):
    """50 Ctrl-Cs of `run case2 --out D` at moments drawn over a whole run (start-up,
    imports, build, the compiled loop, writing, shutdown): every one exits 130 with one
    line and leaves the directory as it was (no D, no temporary beside it). The first
    0.15 s are left out: the interpreter's own start, before any slungload code runs,
    is Python's (its KeyboardInterrupt traceback), out of any program's reach. So is
    its end: a Ctrl-C that lands as the process exits, after the results were put in
    place, leaves the whole run (exit 0, the directory marked complete); such a moment
    is not counted among the 50."""
    import random
    import shutil

    from slungload.output_dir import MARKER

    # The span of a whole run is timed on a second run: the first may compile the closed
    # loop (a cold cache), and moments drawn over that longer span would mostly fall after
    # the faster runs that follow have ended.
    for _ in range(2):
        t0 = time.monotonic()
        whole = subprocess.run([sys.executable, "-m", "slungload", "run", "case2", "--out",
                                "D"], cwd=tmp_path, capture_output=True, text=True,
                               timeout=600)  # fmt: skip
        span = time.monotonic() - t0
        assert whole.returncode == 0, whole.stderr
        shutil.rmtree(tmp_path / "D")
    rng = random.Random(24)
    delivered = 0
    while delivered < 50:
        delay = rng.uniform(0.15, span)
        got = _interrupted_run(tmp_path, delay)
        if got is None:  # this run was faster than the first: it ended, remove it
            shutil.rmtree(tmp_path / "D")
            continue
        code, lines = got
        if code == 0 and not lines:  # it landed after the results were in place, as the
            # process ended: the run is whole (its directory marked as complete)
            assert (tmp_path / "D" / MARKER).is_file(), delay
            assert (tmp_path / "D" / "summary.json").is_file(), delay
            shutil.rmtree(tmp_path / "D")
            continue
        delivered += 1
        assert code == 130 and lines == ["slungload: interrupted"], (delay, code, lines)
        assert list(tmp_path.iterdir()) == [], delay
