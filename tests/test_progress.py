"""Progress bars: on stderr, naming what is being done and how much is left; silent when
disabled (stderr not a terminal, --quiet, --json)."""

import pytest

from slungload.cli import build_parser, main
from slungload.progress import progress_bar


def test_enabled_bar_names_the_work_and_what_is_left(capsys):
    with progress_bar(10, "doing things", "thing", enabled=True, leave=True) as bar:
        bar.update(4)
    err = capsys.readouterr()
    assert err.out == ""  # never on stdout
    assert "doing things" in err.err and "4/10" in err.err and "thing" in err.err


def test_disabled_bar_writes_nothing(capsys):
    with progress_bar(10, "doing things", "thing", enabled=False) as bar:
        bar.update(4)
        bar.set_description("still nothing")
    assert capsys.readouterr() == ("", "")


def test_compare_shows_each_run_and_the_simulated_time(capsys):
    from slungload.studies.compare import compare

    compare(["case2"], ("off",), 2, duration_s=1.0, progress=True)
    err = capsys.readouterr().err
    assert "case2 off seed 0 (run 1 of 2)" in err and "case2 off seed 1 (run 2 of 2)" in err
    assert "/2 [" in err and "simulated s" in err  # of 2 simulated s planned
    compare(["case2"], ("off",), 1, duration_s=1.0)
    assert capsys.readouterr().err == ""


def test_reproduce_shows_each_run(tmp_path, capsys):
    from slungload.sim.runner import run_scenario
    from slungload.studies.reproduce import reproduce

    told = []

    def runner(scenario, pc, **opts):
        told.append(callable(opts.get("progress")))
        return run_scenario(scenario, pc, **opts)

    reproduce(tmp_path / "r", runner=runner, cases=("case2",), run_options={"duration_s": 1.0},
              figures=None, closed_loop=False, progress=True)
    err = capsys.readouterr().err
    assert told == [True, True]
    assert "case2 PC off, profile slungload (run 1 of 2)" in err
    assert "case2 PC on, profile slungload (run 2 of 2)" in err
    assert "/2 [" in err  # simulated seconds done of the 2 planned


@pytest.mark.parametrize("command", [
    ["run", "case2"], ["animate", "somewhere"], ["compare", "case2"], ["campaign", "x.toml"],
    ["reproduce"], ["calibrate"], ["bound", "case2"],
])  # fmt: skip
def test_every_long_command_takes_quiet(command):
    args = build_parser().parse_args([*command, "--quiet"])
    assert args.quiet is True


def test_no_bar_when_stderr_is_not_a_terminal(capsys):
    code = main(["compare", "case2", "--controllers", "off", "--duration", "6"])
    err = capsys.readouterr().err
    assert code == 0 and "run 1 of 1" not in err and "simulated s" not in err


def test_bound_shows_each_solve(capsys, monkeypatch):
    import slungload.cli as cli

    monkeypatch.setattr(cli, "_progress", lambda args: True)  # as on a terminal
    assert main(["bound", "case2", "--intervals", "10", "--sweep", "2"]) == 0
    err = capsys.readouterr().err
    assert "case2: time-optimal transfer" in err and "2/2" in err and "solves" in err
    assert "zeta_max 2 deg" in err  # the solve being done
