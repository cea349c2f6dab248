"""The paper-vs-ours report and the case figures, on runs of a few seconds."""

import re

import numpy as np
import pytest

from slungload.analysis.plots import case_figures
from slungload.sim.runner import run_scenario
from slungload.sim.scenario import load_scenario
from slungload.studies import reproduce as rp

SHORT = {"duration_s": 3.0}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """One reproduction of all three cases (3 s each), recording the runner's calls."""
    calls = []

    def runner(scenario, payload_control, **opts):
        calls.append((scenario.name, payload_control, opts))
        return run_scenario(scenario, payload_control, **opts)

    out = tmp_path_factory.mktemp("repro")
    report = rp.reproduce(out, runner=runner, run_options=SHORT, explanations={})
    return out, report, calls


def _is_png(path):
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG


def test_figures_are_written(reproduced):
    out, _, _ = reproduced
    expected = {
        "case1": ["formation_error", "swing", "swing_estimate", "covariance", "forces",
                  "mass_estimate", "tension"],
        "case2": ["formation_error", "swing", "swing_estimate", "covariance", "forces",
                  "forces-pc-on", "tension"],
        "case3": ["formation_error", "swing", "swing_estimate", "covariance", "forces",
                  "tension"],
    }  # fmt: skip
    for case, names in expected.items():
        for name in names:
            assert _is_png(out / case / f"{name}.png"), (case, name)
    # Case 1's filter runs on its 80 kg prior (the mass unknown on board); Cases 2, 3
    # know the mass: no mass-estimate figure
    assert not (out / "case2" / "mass_estimate.png").exists()
    assert (out / "case2" / "summary.json").is_file()


def test_case1_runs_without_pc_only(reproduced):
    out, _, calls = reproduced
    assert [(c, pc) for c, pc, _ in calls] == [
        ("case1", False), ("case2", False), ("case2", True), ("case3", False), ("case3", True)
    ]  # fmt: skip
    assert all(opts == SHORT for _, _, opts in calls)
    assert (out / "case1" / "series-pc-off.npz").is_file()
    assert not (out / "case1" / "series-pc-on.npz").exists()


def _table_rows(text):
    return [line for line in text.splitlines() if line.startswith("| ") and "---" not in line]


def test_report_has_a_row_per_paper_number(reproduced):
    out, report, _ = reproduced
    assert report == out / "report.md"
    text = report.read_text()
    rows = _table_rows(text)

    def count(paper, *, quantity=None):
        hits = [r for r in rows if f"| {paper} |" in r and (quantity is None or quantity in r)]
        return len(hits)

    # Eqs. 50-53: each printed non-zero entry
    for name, (_, matrix) in rp.PAPER_LINEAR.items():
        nonzero = [s for line in matrix for s in line if float(s) != 0]
        assert sum(f"{name} (" in r and "printed as 0" not in r for r in rows) == len(nonzero)
    # Case 1: the mass rows twice (the pair method and the paper's, side by side)
    for key, value in rp.PAPER_CASE1.items():
        assert count(value) == (2 if key.startswith("mass") else 1), value
    # Tables 2 and 3, both t_m conventions; the percentage changes too
    for case, table in rp.PAPER_TABLES.items():
        for entry in table.values():
            for value in (entry.without_pc, entry.with_pc, entry.change_pct):
                hits = [r for r in rows if f"| {value} |" in r and f"`{case}." in r]
                assert len(hits) == 2, (case, value)
                assert any("window end" in r for r in hits)
                assert any("window start" in r for r in hits)
    assert count(rp.PAPER_FGDF["R_rad2"]) == 1
    assert "Primary here: the **window end**" in text
    # the linearisation is ours: Eq. 50 agrees to its printed precision
    a21 = next(r for r in rows if "A_zeta (Eq. 50)[2,1]" in r)
    assert "| -1.1876 |" in a21 and "| yes |" in a21


def test_report_shows_missing_explanations_and_figures(reproduced):
    out, report, _ = reproduced
    text = report.read_text()
    # 3 s runs never complete: no t_m, every table key lacks its explanation
    assert re.search(r"- `case2\.t_m`: \(no explanation yet\)", text)
    assert re.search(r"- `case3\.E_prop\.change`: \(no explanation yet\)", text)
    assert re.search(r"- `case1\.mass`: \(no explanation yet\)", text)
    # figures embedded by relative paths that exist
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert "case2/swing_estimate.png" in links
    assert all((out / link).is_file() for link in links)
    # the default explanations are placeholders for every key the report uses
    assert set(rp.EXPLANATIONS) == set(rp.explanation_keys())
    assert set(re.findall(r"`((?:linear|case\d)\.[\w.]+)`", text)) <= set(rp.explanation_keys())


def test_given_explanations_are_shown():
    text = rp.report_markdown({}, {}, {"linear.Phi": "Rounded to 4 decimals.",
                                            "case9.nothing": "stray"}, {})  # fmt: skip
    assert "- `linear.Phi`: Rounded to 4 decimals." in text
    assert "- `linear.A_zeta`: (no explanation yet)" in text  # no matrices given: n/a
    assert "`case9.nothing`" in text.split("## Summary")[1]


def test_row_agreement_uses_printed_precision():
    assert rp.Row("k", "q", "s", "71.2", 71.24).agrees
    assert not rp.Row("k", "q", "s", "71.2", 71.26).agrees
    assert rp.Row("k", "q", "SI", "-0.5051e-3", -0.50508e-3).agrees
    row = rp.Row("k", "q", "s", "60.4", 66.44)
    assert row.difference == pytest.approx(6.04)
    assert row.difference_pct == pytest.approx(10.0)
    assert rp.Row("k", "q", "s", "60.4", None).difference is None


def test_an_exception_during_a_case_leaves_no_report(tmp_path):
    def runner(scenario, payload_control, **opts):
        if scenario.name == "case2" and payload_control:
            raise RuntimeError("boom")
        return run_scenario(scenario, payload_control, **opts)

    with pytest.raises(RuntimeError, match="boom"):
        rp.reproduce(tmp_path, runner=runner, cases=("case1", "case2"),
                     run_options={"duration_s": 1.0})  # fmt: skip
    # the reproduction is one results directory, written whole or not at all: the
    # finished case1 does not stay behind as a half-written reproduction
    assert list(tmp_path.iterdir()) == []


def test_case_figures_direct_call_skips_all_nan_series(tmp_path):
    run = run_scenario(load_scenario("case2"), False, duration_s=1.0)
    run.series["zeta_m_rad"] = np.full_like(run.series["zeta_m_rad"], np.nan)
    run.series["trace_E"] = np.full_like(run.series["trace_E"], np.nan)
    paths = case_figures([run], tmp_path)
    names = {p.name for p in paths}
    assert "covariance.png" not in names
    assert {"formation_error.png", "swing.png", "swing_estimate.png"} <= names
    assert all(_is_png(p) for p in paths)


def test_report_shows_the_closed_loop_swing_modes(reproduced):
    _, report, _ = reproduced
    text = report.read_text()
    assert "## Why these gains: the linearised closed loop" in text
    assert text.count("| [0, 10, 0] | 0.1 | paper |") == 2
