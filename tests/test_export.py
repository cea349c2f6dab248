"""Exports of M, C mu and G (slungload.model.export) reproduce the CasADi model.

casadi: the saved Functions load and evaluate identically; c: the generated C, compiled
with gcc and loaded with casadi.external, agrees to 1e-12; latex: the sympy expressions
behind the document (plain conversion and the printed, cse'd paper form) agree to 1e-10.
"""

import re
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from slungload.model import export
from slungload.model.export import (
    LAMBDA_SYMBOLS,
    MU_SYMBOLS,
    P_SYMBOLS,
    casadi_to_sympy,
    export_model,
    paper_form,
)
from slungload.model.pointmass import pointmass_model
from slungload.output_dir import MARKER
from slungload.params import ParameterError

N_POINTS = 12


def _functions():
    model = pointmass_model()
    return {"M": model.mass_matrix, "C_mu": model.coriolis, "G": model.gravity}


def _random_point(rng):
    """(lambda, mu, p) inside the model's domain: 0.1 L < |r1 - r2| < 1.9 L, the
    horizontal part of r1 - r2 at least 10 % of it, |zeta| < 1.2 rad."""
    L = rng.uniform(2.0, 30.0)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    while np.hypot(direction[0], direction[1]) < 0.1:
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
    r2 = rng.normal(0.0, 50.0, 3)
    r1 = r2 + rng.uniform(0.1, 1.9) * L * direction
    lam = np.concatenate([r1, r2, [rng.uniform(-1.2, 1.2)]])
    mu = np.concatenate([rng.normal(0.0, 3.0, 6), [rng.normal(0.0, 1.0)]])
    p = np.array(
        [rng.uniform(1.0, 150.0), rng.uniform(0.5, 300.0), L, rng.uniform(9.7, 9.9),
         rng.uniform(0.0, 5.0)]
    )  # fmt: skip
    return lam, mu, p


def _args(fn, lam, mu, p):
    values = {"lambda": lam, "mu": mu, "p": p}
    return [values[fn.name_in(i)] for i in range(fn.n_in())]


def _value(fn, lam, mu, p):
    return np.array(fn(*_args(fn, lam, mu, p)), dtype=float)


def _assert_close(got, ref, rtol):
    """Entrywise |got - ref| <= rtol * max |ref| (round-off scales with the largest term)."""
    got, ref = np.asarray(got, dtype=float).reshape(ref.shape), np.asarray(ref)
    assert np.all(np.isfinite(got))
    assert np.abs(got - ref).max() <= rtol * np.abs(ref).max(), (got, ref)


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(20261213)
    return [_random_point(rng) for _ in range(N_POINTS)]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    base = tmp_path_factory.mktemp("export")
    return {fmt: (base / fmt, export_model(fmt, base / fmt)) for fmt in export.FORMATS}


def test_casadi_round_trip(exported, points):
    out, files = exported["casadi"]
    names = sorted(f.name for f in files)
    assert names == ["C_mu.casadi", "G.casadi", "M.casadi", "README.txt"]
    assert sorted(f.name for f in out.iterdir()) == sorted([*names, MARKER])
    readme = (out / "README.txt").read_text()
    assert "casadi.Function.load" in readme and "lambda" in readme and "NED" in readme
    for name, fn in _functions().items():
        loaded = ca.Function.load(str(out / f"{name}.casadi"))
        assert loaded.name() == name
        assert [loaded.name_in(i) for i in range(loaded.n_in())] == fn.name_in()
        for lam, mu, p in points:
            np.testing.assert_array_equal(_value(loaded, lam, mu, p), _value(fn, lam, mu, p))


def test_c_code_compiles_and_matches(exported, points, tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not available")
    out, files = exported["c"]
    assert sorted(f.name for f in files) == [
        "README.txt", "pointmass_model.c", "pointmass_model.h"
    ]  # fmt: skip
    assert "pointmass_C_mu" in (out / "pointmass_model.h").read_text()
    lib = tmp_path / "libpointmass_model.so"
    subprocess.run(
        [gcc, "-O1", "-shared", "-fPIC", "-o", str(lib), str(out / "pointmass_model.c"), "-lm"],
        check=True,
        capture_output=True,
        timeout=120,
    )
    for name, fn in _functions().items():
        compiled = ca.external(f"pointmass_{name}", str(lib))
        for lam, mu, p in points:
            _assert_close(_value(compiled, lam, mu, p), _value(fn, lam, mu, p), 1e-12)


@pytest.mark.slow
def test_sympy_conversion_matches_casadi(points):
    syms = {"lambda": LAMBDA_SYMBOLS, "mu": MU_SYMBOLS, "p": P_SYMBOLS}
    for fn in _functions().values():
        (expr,) = casadi_to_sympy(fn)
        args = [syms[fn.name_in(i)] for i in range(fn.n_in())]
        f = sp.lambdify(args, expr, modules="numpy", cse=True)
        for lam, mu, p in points:
            _assert_close(f(*_args(fn, lam, mu, p)), _value(fn, lam, mu, p), 1e-10)


def test_printed_paper_form_matches_casadi(points):
    """Evaluate exactly what the document prints: geometry, w_1, w_2, ..., entries."""
    form = paper_form()
    inputs = (*LAMBDA_SYMBOLS, *MU_SYMBOLS, *P_SYMBOLS)
    steps = [*form.geometry, *form.definitions]
    assert [s.name for s, _ in form.definitions] == [
        f"w_{k}" for k in range(1, len(form.definitions) + 1)
    ]
    known = list(inputs)
    compiled = []
    for sym, expr in steps:
        assert expr.free_symbols <= set(known), sym  # uses only what is defined before it
        compiled.append(sp.lambdify(known.copy(), expr, modules="math"))
        known.append(sym)
    entries = sp.lambdify(known, [form.M, form.C_mu, form.G], modules="numpy")
    fns = _functions()
    for lam, mu, p in points:
        values = [*lam, *mu, *p]
        for f in compiled:
            values.append(f(*values))
        m_val, c_val, g_val = entries(*values)
        _assert_close(m_val, _value(fns["M"], lam, mu, p), 1e-10)
        _assert_close(c_val, _value(fns["C_mu"], lam, mu, p), 1e-10)
        _assert_close(g_val, _value(fns["G"], lam, mu, p), 1e-10)


def test_latex_document(exported):
    out, files = exported["latex"]
    assert [f.name for f in files] == ["pointmass_model.tex", "README.txt"]
    assert "pointmass_model.tex" in (out / "README.txt").read_text()  # as the README says
    tex = files[0].read_text()
    assert tex.startswith(r"\documentclass")
    assert tex.count(r"\begin{document}") == 1 and tex.rstrip().endswith(r"\end{document}")
    assert tex.count(r"\begin{align*}") == tex.count(r"\end{align*}") > 0
    assert r"\usepackage{amsmath" in tex and "dmath" not in tex
    assert "M_{1,1}" in tex and "M_{7,7}" in tex and "M_{7,1}" not in tex  # upper triangle
    assert r"(C\mu)_{7}" in tex and "G_{7}" in tex
    for name in (r"r_{x1}", r"\zeta", r"\dot{\zeta}", r"m_{l}", r"\beta", r"\gamma_{x}", r"\ell"):
        assert name in tex, name
    n_defs = len(paper_form().definitions)
    for k in (1, n_defs):
        assert tex.count(f"w_{{{k}}} &= ") == 1
    # every displayed line is balanced on its own (a line break never splits a group)
    for line in re.split(r"\\\\\n", tex):
        assert line.count("{") == line.count("}"), line
        assert line.count(r"\left") == line.count(r"\right"), line
    assert tex.count(r"\Bigl(") == tex.count(r"\Bigr)")


def test_bad_format_raises_and_writes_nothing(tmp_path):
    out = tmp_path / "new"
    with pytest.raises(ParameterError, match="format") as err:
        export_model("pdf", out)
    assert "'pdf'" in str(err.value) and "'latex'" in str(err.value)
    assert not out.exists()


def test_failure_leaves_no_partial_results(tmp_path, monkeypatch):
    def half_written(tmp):
        (tmp / "pointmass_model.c").write_text("/* partial */")
        raise RuntimeError("disk full")

    monkeypatch.setitem(export._WRITERS, "c", half_written)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="disk full"):
        export_model("c", out)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # the temporary directory is gone too


def test_existing_directory_of_the_user_is_refused(tmp_path):
    # a directory slungload did not write is never replaced or merged into, even with
    # overwrite: the user's files survive and nothing is written
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(ParameterError, match="did not write"):
            export_model("CasADi", str(out), overwrite=overwrite)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert (out / "notes.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_earlier_export_is_replaced_only_with_overwrite(tmp_path):
    out = tmp_path / "out"
    export_model("latex", out)
    with pytest.raises(ParameterError, match="--overwrite"):
        export_model("casadi", out)
    assert (out / "pointmass_model.tex").is_file()
    files = export_model("casadi", out, overwrite=True)
    names = {p.name for p in out.iterdir()} - {".slungload-results.json"}
    assert names == {f.name for f in files}  # the old export is gone, not merged
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_converter_rejects_mx_functions():
    x = ca.MX.sym("x")
    with pytest.raises(TypeError, match="SX"):
        casadi_to_sympy(ca.Function("f", [x], [2 * x]))
