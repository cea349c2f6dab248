"""The examples run (short option, in a scratch folder, as a user runs them) and print
physically right numbers, and their figures are real pictures (not blank)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

pytestmark = pytest.mark.slow  # the three take about two minutes together


def _run(name: str, tmp_path: Path) -> tuple[str, Path]:
    env = {**os.environ, "SLUNGLOAD_EXAMPLE_SHORT": "1", "MPLBACKEND": "Agg"}
    out = tmp_path / "figures"
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), "--out", str(out)],
                          cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=900)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout, out


def _number(pattern: str, text: str) -> float:
    found = re.search(pattern, text)
    assert found, pattern
    return float(found.group(1))


def _check_figures(stdout: str, out: Path, names: list[str]) -> None:
    printed = {Path(p).name for p in re.findall(r"^figure: (.+)$", stdout, re.M)}
    assert set(names) <= printed
    for path in re.findall(r"^figure: (.+)$", stdout, re.M):
        path = Path(path)
        assert path.is_relative_to(out) and path.is_file()
        with Image.open(path) as im:
            pixels = np.asarray(im.convert("RGB"), dtype=int)
        assert min(pixels.shape[:2]) > 200
        drawn = np.any(pixels != pixels[0, 0], axis=-1).mean()
        colours = len(np.unique(pixels.reshape(-1, 3), axis=0))
        assert drawn > 0.02 and colours > 20, (path, drawn, colours)


def test_symbolic_verification(tmp_path):
    stdout, out = _run("01_symbolic_verification.py", tmp_path)
    assert _number(r"Jacobian/Appendix agreement: (\S+)", stdout) < 1e-9
    assert _number(r"at gamma_bar = \[0\.0, 10\.0, 0\.0\]: max relative difference (\S+)",
                   stdout) < 1e-12  # fmt: skip
    # the swing inertia at hover is the payload's, m_l (L^2 - gamma^2/4)
    assert _number(r"M\[zeta, zeta\] at hover: (\S+) kg m\^2", stdout) == pytest.approx(
        100.0 * (15.0**2 - 25.0), rel=1e-12)
    assert "M[zeta, zeta] = m_l*(L**2 - 25)" in stdout
    assert "G[zeta] = g*m_l*sqrt(L**2 - 25)*sin(zeta)" in stdout
    tex = (out / "latex" / "pointmass_model.tex").read_text(encoding="utf-8")
    assert "\\begin{document}" in tex and "\\end{document}" in tex
    _check_figures(stdout, out, ["jacobian_vs_appendix.png", "mass_matrix.png"])
    assert not (tmp_path / "example-output").exists()  # --out was honoured


def test_stability_and_observability(tmp_path):
    stdout, out = _run("02_stability_observability.py", tmp_path)
    # free-vehicle point-mass swing of Case 2's formation: 1.09 rad/s, 5.76 s
    assert _number(r"L = 15 m: (\S+) rad/s", stdout) == pytest.approx(1.0903, abs=2e-3)
    assert _number(r"period (\S+) s\n", stdout) == pytest.approx(2 * np.pi / 1.0903, rel=2e-3)
    assert _number(r"measuring r1, r2, a1 \(paper\): rank (\d+)", stdout) == 14
    assert _number(r"a1 only: rank (\d+)", stdout) < 14
    assert _number(r"from zeta: rank (\d+)", stdout) == 2
    damping = {law: _number(rf"law {law}, k_p \S+, k_d \S+, delay \d+: (\S+)", stdout)
               for law in ("off", "paper", "feedforward")}  # fmt: skip
    assert 0.02 < damping["off"] < 0.1  # the cascade damps the swing a little
    assert damping["off"] < damping["paper"] < damping["feedforward"] < 1
    _check_figures(stdout, out, ["swing_vs_width_and_length.png", "swing_poles.png",
                                 "closed_loop_swing_damping.png"])  # fmt: skip


def test_pd_against_mpc(tmp_path):
    stdout, out = _run("03_pd_vs_mpc.py", tmp_path)
    assert "--short: every compared run is cut to 60 s" in stdout  # says what it cut
    assert "MPC: mode transport (pc_law feedforward) in the comparison and in the campaign" \
        in stdout
    assert "settling time t_m: case2 off: not reached within the 60 s run (--short)" in stdout
    t_pd = _number(r"t_m: case2 pd: (\S+) s", stdout)
    t_mpc = _number(r"t_m: case2 mpc: (\S+) s", stdout)
    assert 10 < t_mpc < 60 and 10 < t_pd < 60
    peak = {c: _number(rf"zeta_max: {c}: mean (\S+) deg", stdout)
            for c in ("off", "pd", "mpc-transport")}  # fmt: skip
    assert all(0.5 < v < 30 for v in peak.values())
    assert peak["pd"] < peak["off"] and peak["mpc-transport"] < peak["off"]
    assert "(0 failed)" in stdout
    _check_figures(stdout, out, ["compare-case2.png", "compare-case3.png", "indicators.png",
                                 "campaign_peak_swing.png"])  # fmt: skip
