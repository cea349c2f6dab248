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
    """One reproduction of all three cases (3 s each), recording the runner's calls; the
    closed-loop section (about 30 s of linear analysis) has its own slow test."""
    calls, runs = [], {}

    def runner(scenario, payload_control, **opts):
        calls.append((scenario.name, payload_control, opts))
        run = runs[scenario.name, payload_control] = run_scenario(scenario, payload_control,
                                                                  **opts)
        return run

    out = tmp_path_factory.mktemp("repro")
    report = rp.reproduce(out, runner=runner, run_options=SHORT, explanations={},
                          closed_loop=False)
    return out, report, calls, runs


def _is_png(path):
    return path.is_file() and path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG


def test_figures_are_written(reproduced):
    out, _, _, _ = reproduced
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
    out, _, calls, _ = reproduced
    assert [(c, pc) for c, pc, _ in calls] == [
        ("case1", False), ("case2", False), ("case2", True), ("case3", False), ("case3", True)
    ]  # fmt: skip
    assert all(opts == SHORT for _, _, opts in calls)
    assert (out / "case1" / "series-pc-off.npz").is_file()
    assert not (out / "case1" / "series-pc-on.npz").exists()


def _table_rows(text):
    return [line for line in text.splitlines() if line.startswith("| ") and "---" not in line]


def test_report_has_a_row_per_paper_number(reproduced):
    out, report, _, _ = reproduced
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
    sections = _case_sections(text)
    for case, table in rp.PAPER_TABLES.items():
        case_rows = _table_rows(sections[case])
        for entry in table.values():
            for value in (entry.without_pc, entry.with_pc, entry.change_pct):
                hits = [r for r in case_rows if f"| {value} |" in r]
                assert len(hits) == 2, (case, value)
                assert any("window end)" in r for r in hits)
                assert any("window start)" in r for r in hits)
    assert count(rp.PAPER_FGDF["R_rad2"]) == 1
    assert "Primary here: the **window end**" in text
    # the linearisation is ours: Eq. 50 agrees to its printed precision
    a21 = next(r for r in rows if "A_zeta (Eq. 50)[2,1]" in r)
    assert "| -1.1876 |" in a21 and "| agrees |" in a21


def _case_sections(text):
    """case name -> its section of the report (from its heading to the next)."""
    parts = re.split(r"^## ", text, flags=re.M)
    return {m.group(1).lower().replace(" ", ""): part for part in parts
            if (m := re.match(r"(Case \d)", part))}


def _tables(text, header=False):
    """Each Markdown table of ``text`` as a list of rows, each a list of cells (and its
    header row first with ``header``)."""
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            current.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif current:
            tables.append(current[:1] * header + current[2:])  # without the rule
            current = []
    return tables


def test_every_table_row_label_is_unique(reproduced):
    _, report, _, _ = reproduced
    tables = _tables(report.read_text(), header=True)
    assert len(tables) >= 4  # the linearisation, Cases 1-3 (the closed loop's: below)
    for _head, *rows in tables:
        labels = [r[0] for r in rows]  # a row's label: its first cell
        assert len(labels) == len(set(labels)), [x for x in labels if labels.count(x) > 1]


def test_percentages_differ_in_points_and_no_raw_python_values(reproduced):
    _, report, _, _ = reproduced
    text = report.read_text()
    for rows in _tables(text)[:4]:
        for r in rows:
            if r[0].endswith("[%]") and r[2] != "n/a":
                assert r[3].endswith(" pp"), r  # ours - paper of a percentage: pp
                assert "%" not in r[3], r
    assert "{'" not in text and "': " not in text  # no dict
    for raw in ("None", "True", "False", "nan"):
        assert not re.search(rf"\b{raw}\b", text), raw
    case1 = _tables(_case_sections(text)["case1"])[0]
    assert all(r[4] and r[5] in ("agrees", "within tolerance", "**differs**") for r in case1)


def test_each_figure_comes_from_its_own_source(reproduced):
    """Profiles side by side: each Case 1 row shows its own method's figure (the pair
    method's error row once showed the paper method's error: two rows shared a label)."""
    import dataclasses

    _, _, _, runs = reproduced
    base = runs["case1", False]
    true = base.scenario.system.payload.mass_kg
    a = dataclasses.replace(base, summary={**base.summary, "mass_pair_kg": true + 1.0,
                                           "mass_paper_kg": true - 20.0})
    b = dataclasses.replace(base, summary={**base.summary, "mass_pair_kg": true - 2.0,
                                           "mass_paper_kg": true + 30.0})
    text = rp.profiles_section({"one": {"case1": [a]}, "two": {"case1": [b]}}, "one")
    rows = {r[0]: r[2:] for r in _tables(text)[0]}
    pair, paper = "case1 error of the pair method's", "case1 error of the paper's method's"
    pair_row = next(v for k, v in rows.items() if k.startswith(pair))
    paper_row = next(v for k, v in rows.items() if k.startswith(paper))
    assert [float(x) for x in pair_row] == pytest.approx([100 / true, -200 / true], rel=1e-3)
    assert [float(x) for x in paper_row] == pytest.approx([-2000 / true, 3000 / true],
                                                          rel=1e-3)


def test_report_has_the_usual_permissions(reproduced):
    import os

    _, report, _, _ = reproduced
    umask = os.umask(0)
    os.umask(umask)
    assert report.stat().st_mode & 0o777 == 0o666 & ~umask


def test_report_shows_missing_explanations_and_figures(reproduced):
    out, report, _, _ = reproduced
    text = report.read_text()
    # 3 s runs never complete: no t_m, every table key lacks its explanation
    assert re.search(r"\| `case2\.t_m`: \(no explanation yet\) \|", text)
    assert re.search(r"\| `case3\.E_prop\.change`: \(no explanation yet\) \|", text)
    assert re.search(r"\| `case1\.mass`: \(no explanation yet\) \|", text)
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
    assert "| `linear.Phi`: Rounded to 4 decimals. |" in text
    assert "| `linear.A_zeta`: (no explanation yet) |" in text  # no matrices given: n/a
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


def test_report_leaves_out_the_closed_loop_section_when_asked(reproduced):
    _, report, _, _ = reproduced
    assert "linearised closed loop" not in report.read_text()


@pytest.mark.slow
def test_closed_loop_section_shows_what_its_text_claims():
    """The section's table bears out its closing sentence, at both formations and both
    velocity-loop integral gains: Eq. 47's k_d as printed (+2) damps less than k_d = -2,
    both damp more than no payload control, the feedforward law damps most, PX4's larger
    integral gain (0.4) damps less than ours (0.1); no mode is unstable."""
    text = rp.closed_loop_section()
    assert text.startswith("## Why these gains: the linearised closed loop")
    rows = [line.split("|")[1:-1] for line in text.splitlines() if line.startswith("| [")]
    damping = {(r[0].strip(), float(r[1]), r[2].strip(), float(r[4])): float(r[5])
               for r in rows}  # fmt: skip
    assert len(rows) == len(damping) == 20
    assert all(r[9].strip() == "0" for r in rows)
    for gb in ("[0, 10, 0]", "[4, 0, 0]"):
        for ki in (0.1, 0.4):
            d = {(law, kd): v for (g, k, law, kd), v in damping.items() if (g, k) == (gb, ki)}
            assert d["off", 0.0] < d["paper", 2.0] < d["paper", -2.0]
            assert d["paper", 2.0] < d["feedforward", 2.0] < d["feedforward", -2.0]
        for key in (("off", 0.0), ("paper", 2.0), ("feedforward", 2.0)):
            assert damping[(gb, 0.4, *key)] < damping[(gb, 0.1, *key)]
