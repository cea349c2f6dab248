"""Export the point-mass model's M(lambda), C(lambda, mu) mu and G(lambda) (Eq. 21).

The paper (Sec. 2.2) withholds these terms as "highly-nonlinear and lengthy"; this module
writes the exact ones of :mod:`slungload.model.pointmass` in three forms:

``"casadi"``
    ``M.casadi``, ``C_mu.casadi``, ``G.casadi``: the CasADi Functions serialised by
    ``Function.save``; load them with ``casadi.Function.load``.
``"c"``
    ``pointmass_model.c`` and ``pointmass_model.h``: CasADi-generated C of the three
    functions, named ``pointmass_M``, ``pointmass_C_mu`` and ``pointmass_G``.
``"latex"``
    ``pointmass_model.tex``: a standalone document giving every entry in the paper's
    symbols. The CasADi SX graph is converted to sympy (:func:`casadi_to_sympy`), the
    relative position gamma = r1 - r2 and the paper's beta (Eq. 6), gamma (Eq. 7) and
    ||l|| = sqrt(L^2 - gamma^2/4) (Eq. 8, written ell) are named, and sympy's ``cse``
    names the remaining common subexpressions w_1, w_2, ... (:func:`paper_form`).

Every export includes a ``README.txt`` on inputs, outputs, ordering
and units. Every input and output is in SI units, positions in the Earth NED frame:
lambda = [r1 (m), r2 (m), zeta (rad)], mu = [v1 (m/s), v2 (m/s), zeta_dot (rad/s)],
p = [m (kg), m_l (kg), L (m), g (m/s^2), d (N m s/rad)]; d does not enter M, C mu or G.

Files are written to a temporary directory beside ``out_dir``, which is marked as
slungload's results and moved into place only once all of them are complete
(:mod:`slungload.output_dir`: a directory slungload did not write is never replaced).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp

from slungload.model.pointmass import pointmass_model
from slungload.params import ParameterError

__all__ = [
    "FORMATS",
    "LAMBDA_SYMBOLS",
    "MU_SYMBOLS",
    "P_SYMBOLS",
    "PaperForm",
    "casadi_to_sympy",
    "paper_form",
    "latex_document",
    "export_model",
]

FORMATS = ("latex", "c", "casadi")

LAMBDA_SYMBOLS = sp.symbols("r_x1 r_y1 r_z1 r_x2 r_y2 r_z2 zeta", real=True)
MU_SYMBOLS = sp.symbols("v_x1 v_y1 v_z1 v_x2 v_y2 v_z2 zetadot", real=True)
P_SYMBOLS = (*sp.symbols("m m_l L g", positive=True), sp.Symbol("d", nonnegative=True))
_DEFAULT_SYMBOLS = {"lambda": LAMBDA_SYMBOLS, "mu": MU_SYMBOLS, "p": P_SYMBOLS}

# Named geometric quantities of Sec. 2.2: gamma = r1 - r2, beta (Eq. 6), gamma (Eq. 7),
# ell = ||l|| = sqrt(L^2 - gamma^2/4) (Eq. 8). beta > 0 and ell > 0 wherever the model is
# defined (vehicles not vertically above each other, gamma < 2L).
_GX, _GY, _GZ = sp.symbols("gamma_x gamma_y gamma_z", real=True)
_BETA, _GAMMA, _ELL = sp.symbols("beta gamma ell", positive=True)

_C_PREFIX = "pointmass_"
_BASENAME = "pointmass_model"


def _constant(value: float) -> sp.Expr:
    """A CasADi constant as an exact sympy number where the float is one."""
    if not np.isfinite(value):
        return sp.nan if np.isnan(value) else (sp.oo if value > 0 else -sp.oo)
    if float(value).is_integer():
        return sp.Integer(int(value))
    frac = Fraction(value).limit_denominator(1 << 12)
    if float(frac) == value:
        return sp.Rational(frac.numerator, frac.denominator)
    return sp.Float(repr(float(value)), 17)


_UNARY: dict[int, Callable[[sp.Expr], sp.Expr]] = {
    ca.OP_ASSIGN: lambda a: a,
    ca.OP_NEG: lambda a: -a,
    ca.OP_TWICE: lambda a: 2 * a,
    ca.OP_SQ: lambda a: a**2,
    ca.OP_SQRT: sp.sqrt,
    ca.OP_INV: lambda a: 1 / a,
    ca.OP_EXP: sp.exp,
    ca.OP_LOG: sp.log,
    ca.OP_SIN: sp.sin,
    ca.OP_COS: sp.cos,
    ca.OP_TAN: sp.tan,
    ca.OP_ASIN: sp.asin,
    ca.OP_ACOS: sp.acos,
    ca.OP_ATAN: sp.atan,
    ca.OP_SINH: sp.sinh,
    ca.OP_COSH: sp.cosh,
    ca.OP_TANH: sp.tanh,
    ca.OP_ASINH: sp.asinh,
    ca.OP_ACOSH: sp.acosh,
    ca.OP_ATANH: sp.atanh,
    ca.OP_FABS: sp.Abs,
    ca.OP_SIGN: sp.sign,
    ca.OP_FLOOR: sp.floor,
    ca.OP_CEIL: sp.ceiling,
    ca.OP_ERF: sp.erf,
}
_BINARY: dict[int, Callable[[sp.Expr, sp.Expr], sp.Expr]] = {
    ca.OP_ADD: lambda a, b: a + b,
    ca.OP_SUB: lambda a, b: a - b,
    ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b,
    ca.OP_POW: lambda a, b: a**b,
    ca.OP_CONSTPOW: lambda a, b: a**b,
    ca.OP_ATAN2: sp.atan2,
    ca.OP_FMIN: sp.Min,
    ca.OP_FMAX: sp.Max,
    ca.OP_HYPOT: lambda a, b: sp.sqrt(a**2 + b**2),
}
_OP_NAMES = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


def _input_symbols(fn: ca.Function, i: int) -> Sequence[sp.Expr]:
    name, n = fn.name_in(i), fn.nnz_in(i)
    syms = _DEFAULT_SYMBOLS.get(name)
    if syms is not None and len(syms) == n:
        return syms
    return sp.symbols(f"{name}_0:{n}", real=True)


def casadi_to_sympy(
    fn: ca.Function,
    inputs: Sequence[Sequence[sp.Expr]] | None = None,
    rewrite: Callable[[sp.Expr], sp.Expr] | None = None,
) -> list[sp.ImmutableMatrix]:
    """The outputs of an SX Function as sympy matrices, one per output.

    Walks the Function's algorithm (``f.instruction_*``) over a work vector of sympy
    expressions. ``inputs[i]`` holds one expression per non-zero of input i; by default
    inputs named ``lambda``, ``mu``, ``p`` get :data:`LAMBDA_SYMBOLS`, :data:`MU_SYMBOLS`,
    :data:`P_SYMBOLS`, others symbols ``<name>_k``. ``rewrite``, if given, is applied to
    the result of every operation (e.g. to name known subexpressions). Structural zeros
    of an output are sympy zeros.
    """
    if not fn.is_a("SXFunction"):
        raise TypeError(f"{fn.name()}: casadi_to_sympy needs an SX Function")
    if inputs is None:
        inputs = [_input_symbols(fn, i) for i in range(fn.n_in())]
    if len(inputs) != fn.n_in() or any(len(inputs[i]) != fn.nnz_in(i) for i in range(fn.n_in())):
        raise ValueError(f"{fn.name()}: inputs must give one expression per input non-zero")
    triplets = [fn.sparsity_out(i).get_triplet() for i in range(fn.n_out())]
    outs = [sp.zeros(*fn.size_out(i)) for i in range(fn.n_out())]
    work: dict[int, sp.Expr] = {}
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        arg = fn.instruction_input(k)
        res = fn.instruction_output(k)
        if op == ca.OP_OUTPUT:  # res = [output index, non-zero], arg = [work index]
            rows, cols = triplets[res[0]]
            outs[res[0]][rows[res[1]], cols[res[1]]] = work[arg[0]]
            continue
        if op == ca.OP_INPUT:  # arg = [input index, non-zero]
            value = sp.sympify(inputs[arg[0]][arg[1]])
        elif op == ca.OP_CONST:
            value = _constant(fn.instruction_constant(k))
        elif op in _UNARY:
            value = _UNARY[op](work[arg[0]])
        elif op in _BINARY:
            value = _BINARY[op](work[arg[0]], work[arg[1]])
        else:
            raise NotImplementedError(
                f"{fn.name()}: CasADi operation {_OP_NAMES.get(op, op)} has no sympy form"
            )
        if rewrite is not None and op not in (ca.OP_INPUT, ca.OP_CONST):
            value = rewrite(value)
        work[res[0]] = value
    return [sp.ImmutableMatrix(m) for m in outs]


class _GeometryRewriter:
    """Names beta^2, gamma^2 and ell^2 where they appear, and shortens small expressions
    in gamma_x, gamma_y, gamma_z, beta, gamma, ell, L by reducing them modulo
    beta^2 = gamma_x^2 + gamma_y^2, gamma^2 = beta^2 + gamma_z^2, ell^2 = L^2 - gamma^2/4.
    Every rewrite is an identity, so the result equals the input wherever the model is
    defined."""

    def __init__(self, L: sp.Symbol) -> None:
        gx2, gy2, gz2 = _GX**2, _GY**2, _GZ**2
        named = {
            gx2 + gy2: _BETA**2,
            gx2 + gy2 + gz2: _GAMMA**2,
            _BETA**2 + gz2: _GAMMA**2,
            L**2 - _GAMMA**2 / 4: _ELL**2,
            L**2 - _BETA**2 / 4 - gz2 / 4: _ELL**2,
            L**2 - (gx2 + gy2 + gz2) / 4: _ELL**2,
            4 * L**2 - _GAMMA**2: 4 * _ELL**2,
        }
        self.named = named | {-k: -v for k, v in named.items()}
        self.symbols = {_GX, _GY, _GZ, _BETA, _GAMMA, _ELL, L}
        self.relations = [
            _BETA**2 - gx2 - gy2,
            _GAMMA**2 - _BETA**2 - gz2,
            _ELL**2 - L**2 + _GAMMA**2 / 4,
        ]
        self.gens = (_ELL, _GAMMA, _BETA, _GX, _GY, _GZ, L)
        self.cache: dict[sp.Expr, sp.Expr] = {}

    def __call__(self, expr: sp.Expr) -> sp.Expr:
        expr = self.named.get(expr, expr)
        if not expr.is_Add or not expr.free_symbols <= self.symbols:
            return expr
        if expr not in self.cache:
            self.cache[expr] = self._shorten(expr)
        return self.cache[expr]

    def tidy(self, expr: sp.Expr) -> sp.Expr:
        """Pull common factors out of sums (gamma_x^2 w + gamma_y^2 w = beta^2 w) where
        that shortens ``expr``; cheap enough for every cse piece."""
        short = sp.factor_terms(expr).xreplace(self.named)
        return short if sp.count_ops(short) < sp.count_ops(expr) else expr

    def _shorten(self, expr: sp.Expr) -> sp.Expr:
        ops = sp.count_ops(expr)
        if ops > 40:
            return expr
        try:
            num, den = sp.fraction(sp.together(expr))
            rem = sp.reduced(sp.expand(num), self.relations, *self.gens, order="lex")[1]
            short = sp.factor(rem).xreplace(self.named) / den
        except (sp.PolynomialError, sp.CoercionFailed, ValueError):  # pragma: no cover
            return expr
        return short if sp.count_ops(short) < ops else expr


Definition = tuple[sp.Symbol, sp.Expr]


@dataclass(frozen=True)
class PaperForm:
    """M, C mu and G in the paper's symbols, as printed in the LaTeX export.

    ``geometry`` defines gamma_x, gamma_y, gamma_z (components of r1 - r2), beta, gamma
    and ell = ||l|| from lambda and L. ``definitions_M``, ``definitions_C_mu`` and
    ``definitions_G`` are the common subexpressions w_k first needed by M, C mu and G;
    each is in terms of the inputs, the geometry and earlier w's. Evaluating ``geometry``
    then :attr:`definitions` in order, then ``M``, ``C_mu``, ``G``, gives the model.
    """

    geometry: tuple[Definition, ...]
    definitions_M: tuple[Definition, ...]
    definitions_C_mu: tuple[Definition, ...]
    definitions_G: tuple[Definition, ...]
    M: sp.ImmutableMatrix
    C_mu: sp.ImmutableMatrix
    G: sp.ImmutableMatrix

    @property
    def definitions(self) -> tuple[Definition, ...]:
        """All w_k in evaluation order (w_1, w_2, ...)."""
        return self.definitions_M + self.definitions_C_mu + self.definitions_G


def _inline_trivial(
    defs: list[Definition], exprs: list[sp.Expr]
) -> tuple[list[Definition], list[sp.Expr]]:
    """Substitute cse definitions of one symbol and at most three operations (w = 1/ell,
    w = gamma_x^2, w = -w_k, w = cos zeta, ...) into the others."""
    subs: dict[sp.Symbol, sp.Expr] = {}
    kept: list[Definition] = []
    for sym, expr in defs:
        expr = expr.xreplace(subs)
        if len(expr.free_symbols) <= 1 and sp.count_ops(expr) <= 3:
            subs[sym] = expr
        else:
            kept.append((sym, expr))
    return kept, [e.xreplace(subs) for e in exprs]


def _group_definitions(
    defs: list[Definition], groups: list[list[sp.Expr]]
) -> tuple[list[list[Definition]], list[list[sp.Expr]]]:
    """Split ``defs`` by the first group of expressions that needs each (directly or
    through other definitions) and renumber w_1, w_2, ... in that order. Each group keeps
    the cse order, so every definition still follows the ones it uses."""
    uses = {sym: expr.free_symbols for sym, expr in defs}
    placed: set[sp.Symbol] = set()
    grouped: list[list[Definition]] = []
    for exprs in groups:
        need: set[sp.Symbol] = set()
        todo = [s for e in exprs for s in e.free_symbols if s in uses]
        while todo:
            s = todo.pop()
            if s not in need:
                need.add(s)
                todo += [t for t in uses[s] if t in uses]
        grouped.append([(s, e) for s, e in defs if s in need and s not in placed])
        placed |= need
    order = [s for group in grouped for s, _ in group]
    if len(order) != len(defs):  # a definition no entry uses: keep it, last
        grouped[-1] += [(s, e) for s, e in defs if s not in placed]
        order = [s for group in grouped for s, _ in group]
    rename = {old: sp.Symbol(f"w_{k}") for k, old in enumerate(order, start=1)}
    grouped = [[(rename[s], e.xreplace(rename)) for s, e in group] for group in grouped]
    return grouped, [[e.xreplace(rename) for e in exprs] for exprs in groups]


def _check_symmetric(fn: ca.Function, n_points: int = 3) -> None:
    """Raise if M(lambda) is not symmetric at random points of the model's domain."""
    rng = np.random.default_rng(0)
    for _ in range(n_points):
        L = rng.uniform(5.0, 20.0)
        d = rng.normal(size=3)
        lam = np.concatenate([d * L / 2 / np.linalg.norm(d), [0, 0, 0], [rng.uniform(-1, 1)]])
        p = [rng.uniform(1, 100), rng.uniform(1, 100), L, 9.8, 0.0]
        m = np.array(fn(lam, p))
        if np.abs(m - m.T).max() > 1e-12 * np.abs(m).max():
            raise RuntimeError(f"{fn.name()} is not symmetric; cannot print its upper triangle")


@functools.cache
def paper_form() -> PaperForm:
    """Convert the model's M, C mu and G to sympy in the paper's symbols, with cse."""
    model = pointmass_model()
    _check_symmetric(model.mass_matrix)
    r, p = LAMBDA_SYMBOLS, P_SYMBOLS
    L = p[2]
    # r1 = gamma + r2: the terms cancel r2 exactly (M, C mu, G depend on r1 - r2 only).
    lam_in = [_GX + r[3], _GY + r[4], _GZ + r[5], *r[3:]]
    rewrite = _GeometryRewriter(L)
    (m_mat,) = casadi_to_sympy(model.mass_matrix, [lam_in, p], rewrite)
    (c_mu,) = casadi_to_sympy(model.coriolis, [lam_in, MU_SYMBOLS, p], rewrite)
    (g_vec,) = casadi_to_sympy(model.gravity, [lam_in, p], rewrite)

    upper = [(i, j) for i in range(7) for j in range(i, 7)]
    exprs = [m_mat[i, j] for i, j in upper] + list(c_mu) + list(g_vec)
    defs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_w"))
    known: dict[sp.Expr, sp.Symbol] = {}  # tidied definitions, to reuse in later pieces
    for k, (sym, e) in enumerate(defs):
        e = rewrite.tidy(e).xreplace(known)
        defs[k] = (sym, e)
        known[e] = sym
    defs, reduced = _inline_trivial(defs, [rewrite.tidy(e).xreplace(known) for e in reduced])
    n = len(upper)
    (d_m, d_c, d_g), (m_up, c_red, g_red) = _group_definitions(
        defs, [reduced[:n], reduced[n : n + 7], reduced[n + 7 :]]
    )
    m_red = sp.zeros(7, 7)
    for (i, j), e in zip(upper, m_up, strict=True):
        m_red[i, j] = m_red[j, i] = e
    geometry = (
        (_GX, r[0] - r[3]),
        (_GY, r[1] - r[4]),
        (_GZ, r[2] - r[5]),
        (_BETA, sp.sqrt(_GX**2 + _GY**2)),
        (_GAMMA, sp.sqrt(_BETA**2 + _GZ**2)),
        (_ELL, sp.sqrt(L**2 - _GAMMA**2 / 4)),
    )
    return PaperForm(
        geometry=geometry,
        definitions_M=tuple(d_m),
        definitions_C_mu=tuple(d_c),
        definitions_G=tuple(d_g),
        M=sp.ImmutableMatrix(m_red),
        C_mu=sp.ImmutableMatrix(c_red),
        G=sp.ImmutableMatrix(g_red),
    )


# --- LaTeX ----------------------------------------------------------------------------

_LINE_CHARS = 150  # LaTeX source characters per displayed line, about an A4 text width


def _tex(expr: sp.Expr) -> str:
    return sp.latex(expr, fold_func_brackets=True)


def _term_pieces(term: sp.Expr) -> list[str]:
    """LaTeX of a product, split inside its one long sum factor if it is too long."""
    text = _tex(term)
    if len(text) <= _LINE_CHARS or not term.is_Mul:
        return [text]
    sums = [f for f in term.args if f.is_Add]
    if len(sums) != 1:
        return [text]
    inner = sums[0]
    rest = sp.Mul(*[f for f in term.args if f is not inner])
    if rest.could_extract_minus_sign():
        rest, inner = -rest, -inner
    head = "" if rest == 1 else _tex(rest) + " "
    pieces = _pieces(inner)
    pieces[0] = head + r"\Bigl(" + pieces[0]
    pieces[-1] += r"\Bigr)"
    return pieces


def _pieces(expr: sp.Expr) -> list[str]:
    """LaTeX of expr as chunks that may be put on separate lines of an align."""
    if not expr.is_Add:
        return _term_pieces(expr)
    out: list[str] = []
    for k, term in enumerate(expr.as_ordered_terms()):
        neg = term.could_extract_minus_sign()
        sub = _term_pieces(-term if neg else term)
        sub[0] = ("- " if neg else ("+ " if k else "")) + sub[0]
        out += sub
    return out


def _align_rows(lhs: str, expr: sp.Expr | str) -> str:
    """One align* row ``lhs &= expr``, broken over lines where the expression is long."""
    pieces = [expr] if isinstance(expr, str) else _pieces(expr)
    lines: list[str] = []
    for piece in pieces:
        if lines and len(lines[-1]) + len(piece) + 1 <= _LINE_CHARS:
            lines[-1] += " " + piece
        else:
            lines.append(piece)
    rows = [f"{lhs} &= {lines[0]}"]
    rows += [rf"  &\qquad {{}}{line}" for line in lines[1:]]
    return " \\\\\n".join(rows)


def _align(rows: list[str]) -> str:
    if not rows:
        return ""
    return "\\begin{align*}\n" + " \\\\\n".join(rows) + "\n\\end{align*}"


def _entry_rows(entries: list[tuple[str, sp.Expr]], what: str) -> tuple[list[str], str]:
    """align rows for named entries; repeated (or negated) entries point to the first one,
    zero entries are listed once in the returned sentence."""
    rows: list[str] = []
    zeros: list[str] = []
    seen: dict[sp.Expr, str] = {}
    for name, e in entries:
        if e == 0:
            zeros.append(name)
        elif e in seen:
            rows.append(_align_rows(name, seen[e]))
        elif -e in seen:
            rows.append(_align_rows(name, "-" + seen[-e]))
        else:
            rows.append(_align_rows(name, e))
            seen[e] = name
    if not zeros:
        return rows, ""
    if len(zeros) == len(entries):
        return rows, f"All entries of {what} are zero."
    return rows, f"All other entries of {what} are zero (${', '.join(zeros)}$)."


def _definitions_block(
    defs: tuple[Definition, ...], first: bool, tail: str = "The entries are"
) -> str:
    if not defs:
        return "It uses only the quantities defined above. " + tail
    rows = [_align_rows(_tex(s), e) for s, e in defs]
    lead = "Auxiliary quantities" if first else "Further auxiliary quantities"
    return f"{lead}, to be evaluated in this order:\n" + _align(rows) + "\n" + tail


def latex_document() -> str:
    """The standalone LaTeX source of M, C mu and G (see :func:`paper_form`)."""
    form = paper_form()
    geo_rows = [_align_rows(_tex(s), e) for s, e in form.geometry]
    m_entries = [(f"M_{{{i + 1},{j + 1}}}", form.M[i, j]) for i in range(7) for j in range(i, 7)]
    m_rows, m_zero = _entry_rows(m_entries, "$M$")
    c_entries = [(f"(C\\mu)_{{{i + 1}}}", form.C_mu[i]) for i in range(7)]
    c_rows, c_zero = _entry_rows(c_entries, r"$C\mu$")
    g_rows, g_zero = _entry_rows([(f"G_{{{i + 1}}}", form.G[i]) for i in range(7)], "$G$")
    return "\n".join(
        [
            r"\documentclass[10pt]{article}",
            r"\usepackage[a4paper,margin=1.5cm]{geometry}",
            r"\usepackage{amsmath,amssymb}",
            r"\allowdisplaybreaks",
            r"\title{Point-mass slung-load model: $M(\lambda)$, $C(\lambda,\mu)\mu$, $G(\lambda)$}",
            r"\author{Generated by \texttt{slungload} from its CasADi model (Sec.~2.2)}",
            r"\date{}",
            r"\begin{document}",
            r"\maketitle",
            r"\noindent These are the terms of the equations of motion (Eqs.~20--21)",
            r"\[ \dot\lambda = \mu, \qquad",
            r"   M(\lambda)\,\dot\mu + C(\lambda,\mu)\,\mu + G(\lambda) = \tau \]",
            r"with $\lambda = [r_{x1}, r_{y1}, r_{z1}, r_{x2}, r_{y2}, r_{z2}, \zeta]^T$",
            r"(vehicle positions in the Earth NED frame, m; swing angle about $y_H$, rad) and",
            r"$\mu = [v_{x1}, v_{y1}, v_{z1}, v_{x2}, v_{y2}, v_{z2}, \dot\zeta]^T$",
            r"(m/s, rad/s). Parameters: vehicle mass $m$ and payload mass $m_l$ (kg), cable",
            r"length $L$ (m), gravitational acceleration $g$ (m/s$^2$, along $+z$ of NED).",
            r"Entries are numbered from 1 in the order of $\lambda$ and $\mu$. Units: kg in",
            r"rows and columns 1--6 of $M$, kg\,m in row and column 7, kg\,m$^2$ for",
            r"$M_{7,7}$; N in entries 1--6 of $C\mu$ and $G$, N\,m in entry 7.",
            r"The expressions are exact: they were obtained by converting the CasADi",
            r"expression graphs of $M = \partial^2 K/\partial\mu^2$,",
            r"$C\mu = \frac{\partial}{\partial\lambda}\bigl(\frac{\partial K}{\partial\mu}\bigr)"
            r"\mu - \frac{\partial K}{\partial\lambda}$ and",
            r"$G = \partial U/\partial\lambda$ (Eqs.~10, 19) to sympy and eliminating",
            r"common subexpressions. They depend on $r_1$ and $r_2$ only through",
            r"$r_1 - r_2$, and hold for $\beta > 0$, $\gamma < 2L$ and",
            r"$|\zeta| < \pi/2$ (Remark~1).",
            "",
            r"\section*{Geometry (Eqs.~4, 6--8)}",
            r"$\gamma_x, \gamma_y, \gamma_z$ are the components of $r_1 - r_2$;",
            r"$\ell = \|\mathbf{l}\|$ is the distance from the midpoint $P_m$ to the payload.",
            _align(geo_rows),
            r"\section*{Mass matrix $M(\lambda)$}",
            _definitions_block(
                form.definitions_M,
                first=True,
                tail=r"$M$ is symmetric, $M_{j,i} = M_{i,j}$; the entries with $i \le j$ are",
            ),
            _align(m_rows),
            m_zero,
            r"\section*{Coriolis and centrifugal term $C(\lambda,\mu)\,\mu$}",
            _definitions_block(form.definitions_C_mu, first=False),
            _align(c_rows),
            c_zero,
            r"\section*{Gravity term $G(\lambda)$}",
            _definitions_block(form.definitions_G, first=False),
            _align(g_rows),
            g_zero,
            r"\end{document}",
            "",
        ]
    )


# --- export ----------------------------------------------------------------------------


def _functions() -> tuple[ca.Function, ca.Function, ca.Function]:
    model = pointmass_model()
    return model.mass_matrix, model.coriolis, model.gravity


def _shape(fn: ca.Function, i: int) -> str:
    sparsity = fn.sparsity_out(i)
    size = f"{sparsity.size1()}x{sparsity.size2()}"
    if sparsity.is_dense():
        return f"{size}, dense" + (", column-major" if sparsity.size2() > 1 else "")
    return f"{size}, sparse (CasADi compressed column), {sparsity.nnz()} non-zeros"


def _readme(fmt: str) -> str:
    m_fn, c_fn, g_fn = _functions()
    prefix = _C_PREFIX if fmt == "c" else ""
    names = [(prefix + fn.name()).ljust(len(prefix) + 5) for fn in (m_fn, c_fn, g_fn)]
    head = f"""\
Point-mass slung-load model (two rotorcraft and a point-mass payload, paper Sec. 2.2):

    lambda_dot = mu,   M(lambda) mu_dot + C(lambda, mu) mu + G(lambda) = tau    (Eqs. 20, 21)

exported by slungload with CasADi {ca.__version__}.

Functions
  {names[0]} (lambda[7], p[5])        -> M[7x7]   mass matrix ({_shape(m_fn, 0)}; symmetric)
  {names[1]} (lambda[7], mu[7], p[5]) -> C_mu[7]  the product C(lambda, mu) mu
  {names[2]} (lambda[7], p[5])        -> G[7]     gravity term dU/dlambda

Inputs (all SI; positions in the Earth NED frame, z down, gravity along +z)
  lambda = [r_x1, r_y1, r_z1, r_x2, r_y2, r_z2, zeta]
           r_i: position of vehicle i (m); zeta: payload swing angle about y_H (rad)
  mu     = [v_x1, v_y1, v_z1, v_x2, v_y2, v_z2, zeta_dot]
           v_i: velocity of vehicle i (m/s); zeta_dot (rad/s)
  p      = [m, m_l, L, g, d]
           vehicle mass m (kg), payload mass m_l (kg), cable length L (m),
           gravitational acceleration g (m/s^2, > 0), swing damping d (N m s/rad).
           d does not enter M, C mu or G (it is in tau = [u1; u2; 0] - diag(0,..,0,d) mu)
           but p has 5 entries for all functions.

Output units
  M:        kg in rows/columns 1-6, kg m in row/column 7 off the diagonal, kg m^2 at (7,7)
  C_mu, G:  N in entries 1-6, N m in entry 7

Domain: beta = |(r1 - r2) horizontal| > 0 (vehicles not vertically above each other),
|r1 - r2| < 2 L, |zeta| < pi/2 (M is singular at zeta = +-pi/2, Remark 1).
"""
    if fmt == "latex":
        body = f"""
Files
  {_BASENAME}.tex   a standalone LaTeX document: every entry of M, C mu and G in the
                      paper's symbols (gamma = r1 - r2, beta, ell and the common
                      subexpressions w_1, w_2, ... named); compile with pdflatex.
"""
    elif fmt == "casadi":
        body = """
Files
  M.casadi, C_mu.casadi, G.casadi   CasADi Functions serialised with Function.save

Loading (Python; MATLAB and C++ have the same Function.load)
  import casadi
  M = casadi.Function.load("M.casadi")
  C_mu = casadi.Function.load("C_mu.casadi")
  G = casadi.Function.load("G.casadi")
  M_value = M(lam, p)            # casadi.DM; numpy.array(M_value) for an ndarray
  The files need a CasADi version able to read them (same or newer than the one above).
"""
    else:
        body = f"""
Files
  {_BASENAME}.c, {_BASENAME}.h   C code generated by CasADi (casadi.CodeGenerator)

Compiling
  gcc -O2 -shared -fPIC -o lib{_BASENAME}.so {_BASENAME}.c -lm

Calling from C (casadi_real is double and casadi_int long long int; to change them,
#define both when compiling the .c file and before including the header):
  const casadi_real* arg[{_C_PREFIX}C_mu_SZ_ARG] = {{lam, mu, p}};
  casadi_real* res[{_C_PREFIX}C_mu_SZ_RES] = {{c_mu}};
  casadi_int iw[{_C_PREFIX}C_mu_SZ_IW + 1];   /* sizes of the work arrays, see the header */
  casadi_real w[{_C_PREFIX}C_mu_SZ_W + 1];
  int status = {_C_PREFIX}C_mu(arg, res, iw, w, 0);   /* 0 on success */
  {_C_PREFIX}M fills 49 doubles, column-major; {_C_PREFIX}G fills 7.

Loading the compiled library in Python
  import casadi
  M = casadi.external("{_C_PREFIX}M", "./lib{_BASENAME}.so")
  (likewise "{_C_PREFIX}C_mu", "{_C_PREFIX}G")
"""
    return head + body


def _write_casadi(tmp: Path) -> list[str]:
    names = []
    for fn in _functions():
        name = f"{fn.name()}.casadi"
        fn.save(str(tmp / name))
        names.append(name)
    (tmp / "README.txt").write_text(_readme("casadi"))
    return [*names, "README.txt"]


def _write_c(tmp: Path) -> list[str]:
    gen = ca.CodeGenerator(f"{_BASENAME}.c", {"with_header": True})
    for fn in _functions():
        sx_in = fn.sx_in()
        gen.add(
            ca.Function(_C_PREFIX + fn.name(), sx_in, fn.call(sx_in), fn.name_in(), fn.name_out())
        )
    gen.generate(str(tmp) + os.sep)
    (tmp / "README.txt").write_text(_readme("c"))
    return [f"{_BASENAME}.c", f"{_BASENAME}.h", "README.txt"]


def _write_latex(tmp: Path) -> list[str]:
    (tmp / f"{_BASENAME}.tex").write_text(latex_document())
    (tmp / "README.txt").write_text(_readme("latex"))
    return [f"{_BASENAME}.tex", "README.txt"]


_WRITERS: dict[str, Callable[[Path], list[str]]] = {
    "latex": _write_latex,
    "c": _write_c,
    "casadi": _write_casadi,
}


def export_model(fmt: str, out_dir: str | Path, *, overwrite: bool = False) -> list[Path]:
    """Write M, C mu and G of the point-mass model to ``out_dir`` in format ``fmt``.

    ``fmt`` (case-insensitive) is ``"casadi"`` (``M.casadi``, ``C_mu.casadi``,
    ``G.casadi``), ``"c"`` (``pointmass_model.c``, ``pointmass_model.h``) or ``"latex"``
    (``pointmass_model.tex``), each with ``README.txt``. ``out_dir`` must be new or empty,
    or hold earlier slungload results and ``overwrite`` be given; it is written whole
    into a temporary directory beside it and renamed into place, so a failure leaves it
    untouched. Returns the paths written. Raises :class:`ParameterError` for an unknown
    format or an output directory that may not be written.
    """
    from slungload.output_dir import check_dir, results_dir

    key = fmt.strip().lower() if isinstance(fmt, str) else None
    if key not in _WRITERS:
        allowed = ", ".join(repr(f) for f in FORMATS)
        raise ParameterError(f"format = {fmt!r}: must be one of {allowed}")
    out = check_dir(out_dir, "model-export", overwrite=overwrite)
    with results_dir(out, "model-export", overwrite=overwrite) as tmp:
        names = _WRITERS[key](tmp)
    return [out / name for name in names]
