"""Paper-vs-ours report: the numbers the paper reports against ours.

:func:`reproduce` runs each case with payload control off and on (only off when the
scenario has no filter model, i.e. Case 1, whose payload mass is to be estimated), writes
each case's results directory (:func:`slungload.sim.results.write_results`, figures by
:func:`slungload.analysis.plots.case_figures`), linearises the point-mass model with the
paper's values for Eqs. 50-53 and writes ``report.md`` (:func:`report_markdown`)
atomically: the report appears complete or not at all.

The paper's numbers are data here (:data:`PAPER_LINEAR`, :data:`PAPER_CASE1`,
:data:`PAPER_FGDF`, :data:`PAPER_TABLES`), kept as the strings the paper prints, so that
each comparison knows the printed precision: a value of ours "agrees" when it lies within
half a unit of the paper's last printed digit, is "within tolerance" when it lies within
the row's stated tolerance (:data:`TOLERANCES`), and "differs" otherwise. The report has
one table per case (paper, ours, the difference, in percentage points for percentages,
the tolerance, the verdict and, beside the first row of each explanation key, its
explanation) and ends with a summary of which differences matter and why.

Maneuver time. Sec. 4.4 leaves open whether the 5 s hold on |zeta| counts towards t_m.
The primary convention is the indicators' (``Indicators.t_m_counting``,
by default the window end: the stop criterion fires then, and the simulation and the energy
bill end then); the report gives both, I_zeta, zeta_av and E_prop recomputed to each t_m.

Explanations. Every difference must be explained; the text comes from the
``explanations`` mapping, one key per group of rows (the ``Key`` column of the report):

- ``linear.A_zeta``, ``linear.B_zeta``, ``linear.Phi``, ``linear.Psi``: Eqs. 50-53;
- ``case1.mass``: the Theorem 1 estimate 99.76 kg and its error -0.24 %;
- ``case1.attitude``: agent 1's steady attitude phi, theta, alpha;
- ``caseN.t_m``, ``caseN.I_zeta``, ``caseN.zeta_av``, ``caseN.E_prop`` (N = 2, 3):
  the Table 2/3 values without and with PC;
- ``caseN.t_m.change`` (likewise ``.I_zeta.change`` ...): the percentage changes with PC;
- ``case2.fgdf_R``: the measurement noise variance R of zeta_m (true 1.98e-5 rad^2);
- ``case2.fgdf_config``: the filter's inputs (beta, R*, E^-(0)), ours by construction.

A key whose rows all agree to the printed precision needs no text; any other key without
text renders as "(no explanation yet)". :data:`EXPLANATIONS` holds the team's texts
(empty strings are placeholders); keys it does not know are listed at the end of the
report, so that a misspelt key does not vanish.
"""

from __future__ import annotations

import math
import os
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from decimal import Decimal
from pathlib import Path

import numpy as np

from slungload.analysis.plots import FIGURE_FILES, case_figures
from slungload.sim.indicators import (
    average_swing_deg,
    propulsive_energy_kj,
    swing_integral_deg_s,
)

__all__ = [
    "EXPLANATIONS",
    "MISSING",
    "PAPER_CASE1",
    "PAPER_FGDF",
    "PAPER_LINEAR",
    "PAPER_TABLES",
    "Row",
    "TOLERANCES",
    "TableEntry",
    "check_unique_labels",
    "explanation_keys",
    "linearization_dict",
    "report_markdown",
    "reproduce",
]

MISSING = "(no explanation yet)"

# --------------------------------------------------------------------------- the paper

#: Eqs. 50-53 as printed (m = 70 kg, m_l = 99.76 kg, L = 15 m, gamma_bar = [0, 10, 0] m,
#: dt = 0.01 s). The paper names Psi "Gamma" in Eq. 53. Each entry: (equation, matrix).
PAPER_LINEAR: dict[str, tuple[str, tuple[tuple[str, ...], ...]]] = {
    "A_zeta": ("Eq. 50", (("0", "1"), ("-1.1876", "0"))),
    "B_zeta": ("Eq. 51", (("0", "0", "0", "0", "0", "0"),
                          ("-0.5051e-3", "0", "0", "-0.5051e-3", "0", "0"))),
    "Phi": ("Eq. 52", (("0.9999", "0.010"), ("-0.0119", "0.9999"))),
    "Psi": ("Eq. 53", (("-0.0025e-5", "0", "0", "-0.0025e-5", "0", "0"),
                       ("-0.5051e-5", "0", "0", "-0.5051e-5", "0", "0"))),
}  # fmt: skip

#: Case 1 (Sec. 4.5): Theorem 1's estimate (LP tau 0.5 s, mean of the last 10 s of 60 s),
#: its error against the true 100 kg, and agent 1's steady measured attitude.
PAPER_CASE1: dict[str, str] = {
    "mass_kg": "99.76",
    "mass_error_pct": "-0.24",
    "phi_deg": "7.88",
    "theta_deg": "-0.71",
    "alpha_deg": "7.91",
}

#: Case 2's FGDF (Sec. 4.5): true measurement noise variance R and the inputs.
PAPER_FGDF: dict[str, str] = {
    "R_rad2": "1.98e-5",
    "beta": "0.998",
    "R_star_rad2": "1.95e-5",
    "E_minus0_11": "8e-8",
    "E_minus0_22": "9e-8",
}


@dataclass(frozen=True)
class TableEntry:
    """One line of Table 2 or 3: without PC, with PC, and the printed change in %."""

    without_pc: str
    with_pc: str
    change_pct: str


#: Tables 2 and 3: t_m (s), I_zeta(t_m) (deg s), zeta_av (deg), E_prop (kJ).
PAPER_TABLES: dict[str, dict[str, TableEntry]] = {
    "case2": {
        "t_m": TableEntry("71.2", "42.1", "-40.9"),
        "I_zeta": TableEntry("299.71", "172.03", "-42.6"),
        "zeta_av": TableEntry("4.21", "4.08", "-3.1"),
        "E_prop": TableEntry("995.7", "589.6", "-40.8"),
    },
    "case3": {
        "t_m": TableEntry("60.4", "44.8", "-25.7"),
        "I_zeta": TableEntry("62.60", "34.76", "-44.5"),
        "zeta_av": TableEntry("1.04", "0.78", "-25.2"),
        "E_prop": TableEntry("845.6", "630.5", "-25.4"),
    },
}

_TABLE_NAME = {"case2": "Table 2", "case3": "Table 3"}
_QUANTITY = {  # label, unit
    "t_m": ("t_m", "s"),
    "I_zeta": ("I_zeta(t_m)", "deg s"),
    "zeta_av": ("zeta_av", "deg"),
    "E_prop": ("E_prop", "kJ"),
}
_CASE_TITLE = {
    "case1": "Case 1: formation acquisition and payload mass (Figs. 6-9)",
    "case2": "Case 2: FGDF tuning, with and without PC (Table 2, Figs. 10-13)",
    "case3": "Case 3: close formation, ramp and disturbance (Table 3, Figs. 14-15)",
}


#: The reproduction's stated tolerances, by the explanation key's last part: ("rel", x)
#: x times |paper|, ("abs", x) in the row's unit (pp for percentages). Keys not listed
#: (the linearisation, the filter's inputs) must agree to the paper's printed digits.
#: Why these: the absolute indicators depend on the vehicle model, gains and set-point
#: limits the paper does not publish; the percentage changes with payload control are the
#: paper's result; Theorem 1's mass estimate is tested to 1 % of the true mass.
TOLERANCES: dict[str, tuple[str, float]] = {
    "mass": ("abs", 1.0),  # kg, and pp for its error
    "attitude": ("abs", 0.5),  # deg
    "t_m": ("rel", 0.15),
    "I_zeta": ("rel", 0.15),
    "zeta_av": ("rel", 0.15),
    "E_prop": ("rel", 0.15),
    "change": ("abs", 10.0),  # pp
    "fgdf_R": ("rel", 0.25),
}


def _allowed(key: str, paper: str, unit: str) -> tuple[float | None, str]:
    """(``allow``, its text) for a row of explanation key ``key`` (:data:`TOLERANCES`)."""
    spec = TOLERANCES.get(key.rsplit(".", 1)[-1])
    if spec is None:
        return None, ""
    kind, x = spec
    if kind == "rel":
        value = x * abs(float(paper))
        return value, f"±{100 * x:g} % (±{value:.3g} {unit})"
    return x, f"±{x:g} {'pp' if unit in ('%', 'pp') else unit}"


def explanation_keys() -> list[str]:
    """Every explanation key the report uses (module docstring), in report order."""
    keys = [f"linear.{name}" for name in PAPER_LINEAR] + ["case1.mass", "case1.attitude"]
    for case, table in PAPER_TABLES.items():
        keys += [f"{case}.{q}" for q in table]
        keys += [f"{case}.{q}.change" for q in table]
        if case == "case2":
            keys += ["case2.fgdf_R", "case2.fgdf_config"]
    return keys


#: The team's explanations of each difference, by key; "" is a placeholder.
EXPLANATIONS: dict[str, str] = dict.fromkeys(explanation_keys(), "")
EXPLANATIONS.update({
    "case1.mass": (
        "Case 1 runs with the mass unknown on board: the flight software flies an 80 kg "
        "prior and is never given the true 100 kg. Theorem 1 needs the disturbance force "
        "f_d; Sec. 4.3 reads it from the velocity integral, f_d~ = -m a_VC|_I. With "
        "u_bar(m_ff) fed forward the integral holds exactly what u_bar(m_ff) misses, the "
        "payload's pull included, so at equilibrium the quadratic is solved by the "
        "fed-forward mass: the paper's method returns about its prior (82 kg from 80 kg; "
        "117 kg from 120 kg). Fed the true mass, as the paper's 99.76 kg suggests it was, "
        "it gives 99.6 kg. The pair method (slungload.estimation.mass_observer) uses both "
        "vehicles' thrust directions instead: the cables' pull is mirrored across the "
        "formation, the wind drag on the two identical vehicles is common, so it needs "
        "neither the disturbance nor the thrust magnitude nor the feed-forward; it finds "
        "the mass to 0.1 % here and for 50-150 kg in Case 1's wind, and within 1.1 % in "
        "any wind up to 5 m/s (docs/mass-estimation.md)."),
    "case1.attitude": (
        "Within 0.2 deg. The octarotor's aerodynamics are ours (the paper's Ref. 11 is not "
        "public): frame drag areas of Table 1 at the centre of pressure, blade-element "
        "rotors whose in-plane H-forces push the vehicle downwind; with the [-2, 1.5, 0] "
        "m/s wind they set the steady pitch (theta) more than the roll, which the "
        "payload's lateral pull dominates."),
    "case2.t_m": (
        "Longer than the paper's by 5-9 s (window start / end). Our cascade holds the "
        "vehicles with the PX4 position loop, so the swing mode is a 0.74 rad/s (8.5 s) "
        "pendulum with a damping ratio of 0.058 from the loops alone "
        "(slungload.analysis.closed_loop), slower than the free-vehicle 5.8 s; the run "
        "ends when |zeta| has stayed below 0.5 deg for 5 s, which takes longer with an "
        "8.5 s period. The paper's gains, limits and vehicle model are not published."),
    "case2.I_zeta": (
        "Less than half the paper's because our swing is smaller: 6 deg at most against "
        "the ~20 deg the paper's I_zeta / t_m and decay suggest. The "
        "20 m step of the reference goes through our set-point generator (0.5 m/s^2, "
        "2 m/s, 1 rad/s bandwidth), as a loaded 70 kg octarotor would fly it; the "
        "paper does not say how its vehicles were limited (a raw step at PX4 defaults "
        "swings the payload ~45 deg)."),
    "case2.zeta_av": "I_zeta / t_m: the smaller swing (case2.I_zeta) over a longer t_m.",
    "case2.E_prop": (
        "E_prop / t_m is 14.0 kW in both, by the rotor calibration, so "
        "E_prop follows t_m: the difference is case2.t_m's."),
    "case2.t_m.change": (
        "Within 4 pp with the paper's law as printed (Eq. 47 added to a_sp, k_p = 9, "
        "k_d = 2). This needs the horizontal velocity integral at 0.1 1/s^2 instead of "
        "PX4's 0.4: the linearised closed loop gives the swing a damping ratio of 0.099 "
        "with PC and 0.058 without at 0.1, but only 0.031 and 0.022 at 0.4, where the "
        "integral acts near the swing frequency and fights Eq. 47; at "
        "0.4 neither run settles within 150 s. The k_d term as printed removes damping "
        "(k_p alone damps more); the 'feedforward' law (run --pc-law feedforward) damps "
        "twice as much (0.19)."),
    "case2.I_zeta.change": (
        "Within 6 pp: PC roughly halves the swing integral, as in the paper."),
    "case2.zeta_av.change": (
        "The paper's zeta_av barely changes (-3 %); ours drops 15-17 %: with our smaller "
        "swing, PC shortens the run and lowers the average swing together."),
    "case2.E_prop.change": "Follows case2.t_m.change (E_prop / t_m = 14.0 kW).",
    "case2.fgdf_R": (
        "Within 20 %: the variance of zeta_m - zeta, taken from 5 s to t_m (the manoeuvre), "
        "is the Sec. 4.3 sensor noise carried "
        "through Eq. 38. By hand, with 2 m / (g m_l) = 0.143 rad s^2/m: the accelerometer "
        "(0.015 m/s^2) gives 4.6e-6 rad^2; both vehicles' horizontal position noise "
        "(0.074 m) through alpha_1 (A8,1 = -A8,4 = -0.247 1/s^2) gives 1.4e-5; attitude "
        "noise (0.018 deg) tilting both reconstructed thrusts about 1.2e-6: together "
        "2.0e-5, the paper's 1.98e-5. The accelerometer's lever-arm terms and the lag of "
        "f_d~ during the manoeuvre add the rest of ours (over the whole 150 s record, "
        "whose quiet tail dilutes that lag, it was 2.2e-5)."),
    "case3.t_m": (
        "15-20 s longer than the paper's. Case 3 stops on the speed error e_rs < 0.02 "
        "m/s, and our formation's slowest mode is the velocity integral's (time constant "
        "about 24 s at the tuned 0.1 1/s^2, slungload.analysis.closed_loop), which the "
        "reference's change at 20 s (speed 1 -> 2 m/s and a 2 m sideways step of the "
        "reference point) and the 30-31 s disturbance excite."),
    "case3.I_zeta": (
        "Larger than the paper's without PC: our close-formation swing decays slowly "
        "(damping ratio 0.054 at gamma_bar = [4, 0, 0]) and the run is longer "
        "(case3.t_m)."),
    "case3.zeta_av": "I_zeta / t_m; within 0.2 deg of the paper's.",
    "case3.E_prop": (
        "Follows t_m; E_prop / t_m is 13.1 kW rather than 14.0 because the case's 1 m/s "
        "updraft (wind [-0.5, 2, -1] m/s) blows up through the rotors, as in a slow "
        "descent, which lowers their shaft power in our blade-element model; the paper's "
        "14.0 kW suggests its rotors did not see the vertical wind."),
    "case3.t_m.change": "Within 3 pp with the paper's law as printed (case2.t_m.change).",
    "case3.I_zeta.change": "Within 8 pp.",
    "case3.zeta_av.change": (
        "PC lowers our average swing by 37 % against the paper's 25 %: the same effect, "
        "stronger, with the smaller swing of our set-point generator."),
    "case3.E_prop.change": "Follows case3.t_m.change.",
})

# --------------------------------------------------------------------------- rows


@dataclass(frozen=True)
class Row:
    """One comparison: the paper's printed value against ours.

    Attributes
    ----------
    key : explanation key (module docstring)
    quantity : what is compared, as shown
    unit : its unit ("pp" for percentage points)
    paper : the paper's value as printed
    ours : our value (None: not available, e.g. the run did not complete)
    pc : "off", "on", "off -> on" or "" (not a with/without comparison)
    convention : t_m convention the row depends on ("window end", "window start") or ""
    tol : agreement tolerance; default half a unit of the paper's last printed digit (the
        zeros of a matrix take the precision of its other entries)
    allow : the stated tolerance of the reproduction, in the row's unit (absolute; see
        :data:`TOLERANCES`); None: the printed precision (``tolerance``)
    allow_text : how ``allow`` was set, as shown in the report
    """

    key: str
    quantity: str
    unit: str
    paper: str
    ours: float | None
    pc: str = ""
    convention: str = ""
    tol: float | None = None
    allow: float | None = None
    allow_text: str = ""

    @property
    def paper_value(self) -> float:
        return float(self.paper)

    @property
    def tolerance(self) -> float:
        """Half a unit of the paper's last printed digit, unless ``tol`` is given."""
        if self.tol is not None:
            return self.tol
        return 0.5 * 10.0 ** Decimal(self.paper).as_tuple().exponent

    @property
    def difference(self) -> float | None:
        return None if self.ours is None else self.ours - self.paper_value

    @property
    def difference_pct(self) -> float | None:
        d = self.difference
        if d is None or self.paper_value == 0:
            return None
        return 100.0 * d / abs(self.paper_value)

    @property
    def agrees(self) -> bool:
        d = self.difference
        return d is not None and abs(d) <= self.tolerance * (1 + 1e-9)

    @property
    def label(self) -> str:
        """The row's label in its table: quantity, PC and t_m convention (unique per table)."""
        extra = [x for x in ((f"PC {self.pc}" if self.pc else ""), self.convention) if x]
        return self.quantity + (f" ({', '.join(extra)})" if extra else "")

    @property
    def verdict(self) -> str:
        """"agrees" (to the printed digits), "within tolerance" (``allow``), "differs"
        or "n/a" (no value of ours)."""
        d = self.difference
        if d is None:
            return "n/a"
        if self.agrees:
            return "agrees"
        if self.allow is not None and abs(d) <= self.allow * (1 + 1e-9):
            return "within tolerance"
        return "differs"


def _finite(x) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def linearization_dict(lin) -> dict[str, np.ndarray]:
    """The Eq. 50-53 matrices of a :class:`~slungload.model.linear.LinearModel`."""
    return {"A_zeta": lin.A_zeta, "B_zeta": lin.B_zeta, "Phi": lin.Phi, "Psi": lin.Psi}


def _linear_rows(linearization: Mapping) -> list[Row]:
    rows = []
    for name, (eq, printed) in PAPER_LINEAR.items():
        ours = linearization.get(name)
        ours = None if ours is None else np.asarray(ours, dtype=float)
        shape = (len(printed), len(printed[0]))
        if ours is not None and ours.shape != shape:
            raise ValueError(f"linearization[{name!r}]: shape {ours.shape}, expected {shape}")
        label = f"{name} ({eq}{', printed as Gamma' if name == 'Psi' else ''})"
        zeros, tol = [], math.inf
        for i, line in enumerate(printed):
            for j, s in enumerate(line):
                if float(s) == 0.0:
                    zeros.append((i, j))
                    continue
                tol = min(tol, 0.5 * 10.0 ** Decimal(s).as_tuple().exponent)
                rows.append(Row(f"linear.{name}", f"{label}[{i + 1},{j + 1}]", "SI", s,
                                None if ours is None else float(ours[i, j])))  # fmt: skip
        if zeros:
            # the zeros are printed at the precision of the matrix's other entries
            worst = None if ours is None else max(abs(float(ours[i, j])) for i, j in zeros)
            rows.append(Row(f"linear.{name}", f"{label}: max abs of the {len(zeros)} entries "
                            "printed as 0", "SI", "0", worst,
                            tol=tol if math.isfinite(tol) else None))  # fmt: skip
    return rows


def _by_pc(runs: Sequence) -> dict[bool, object]:
    return {bool(r.payload_control): r for r in runs}


def _at_convention(run, convention: str) -> dict[str, float | None]:
    """t_m, I_zeta, zeta_av, E_prop of ``run`` with t_m at the window "end" or "start"."""
    ind = run.indicators
    t_m = ind.t_m_window_end_s if convention == "end" else ind.t_m_window_start_s
    out: dict[str, float | None] = dict.fromkeys(("t_m", "I_zeta", "zeta_av", "E_prop"))
    if not ind.completed or t_m is None:
        return out
    out["t_m"] = float(t_m)
    if convention == ind.t_m_counting:
        out.update(I_zeta=_finite(ind.I_zeta_deg_s), zeta_av=_finite(ind.zeta_av_deg),
                   E_prop=_finite(ind.E_prop_kJ))  # fmt: skip
        return out
    s = run.series
    t = np.asarray(s["t_s"], dtype=float)
    if not t_m > t[0]:
        return out
    out["I_zeta"] = swing_integral_deg_s(t, s["zeta_rad"], t_m)
    out["zeta_av"] = average_swing_deg(out["I_zeta"], t_m, float(t[0]))
    if "energy_1_j" in s and np.all(np.isfinite(s["energy_1_j"])):
        out["E_prop"] = propulsive_energy_kj(t, t_m, cumulative_energy_j=s["energy_1_j"])
    return out


_CONVENTION_NAME = {"end": "window end", "start": "window start"}


def _conventions(runs: Iterable) -> list[str]:
    primary = next((r.indicators.t_m_counting for r in runs), "end")
    return [primary, "start" if primary == "end" else "end"]


def _change(off: float | None, on: float | None) -> float | None:
    if off is None or on is None or off == 0:
        return None
    return 100.0 * (on - off) / off


def _table_rows(case: str, runs: Sequence) -> list[Row]:
    table = PAPER_TABLES[case]
    pcs = _by_pc(runs)
    rows = []
    for conv in _conventions(runs):
        vals = {pc: _at_convention(r, conv) for pc, r in pcs.items()}
        name = _CONVENTION_NAME[conv]
        for q, entry in table.items():
            label, unit = _QUANTITY[q]
            off = vals.get(False, {}).get(q)
            on = vals.get(True, {}).get(q)
            rows.append(Row(f"{case}.{q}", label, unit, entry.without_pc, off, "off", name))
            rows.append(Row(f"{case}.{q}", label, unit, entry.with_pc, on, "on", name))
        for q, entry in table.items():
            label, _ = _QUANTITY[q]
            off = vals.get(False, {}).get(q)
            on = vals.get(True, {}).get(q)
            rows.append(Row(f"{case}.{q}.change", f"change of {label} with PC", "pp",
                            entry.change_pct, _change(off, on), "off -> on", name))  # fmt: skip
    return rows


def _case1_rows(runs: Sequence) -> list[Row]:
    run = _by_pc(runs).get(False) or runs[0]
    true_mass = run.scenario.system.payload.mass_kg
    rows = []
    for key, label, short in (
            ("mass_pair_kg", "pair method (both thrust directions)", "pair method's"),
            ("mass_paper_kg", "paper's method as printed (Theorem 1 on f_d~)",
             "paper's method's")):  # fmt: skip
        mass = _finite(run.summary.get(key))
        err = None if mass is None else 100.0 * (mass - true_mass) / true_mass
        rows += [Row("case1.mass", f"payload mass, {label}, last-window mean", "kg",
                     PAPER_CASE1["mass_kg"], mass),
                 Row("case1.mass", f"error of the {short} mass against the true "
                     f"{true_mass:g} kg", "%", PAPER_CASE1["mass_error_pct"], err)]  # fmt: skip
    phi = theta = alpha = None
    eta = run.series.get("eta_1_rad")
    t = run.series.get("t_s")
    if eta is not None and t is not None and len(t):
        t = np.asarray(t, dtype=float)
        last = t >= t[-1] - run.scenario.estimation.mass_average_last_s
        e = np.asarray(eta, dtype=float)[last]
        if np.any(np.isfinite(e[:, :2])):
            p, th = np.nanmean(e[:, 0]), np.nanmean(e[:, 1])
            phi, theta = math.degrees(p), math.degrees(th)
            alpha = math.degrees(math.acos(min(1.0, math.cos(p) * math.cos(th))))
    window = f"mean of the last {run.scenario.estimation.mass_average_last_s:g} s"
    rows += [Row("case1.attitude", f"agent 1's phi ({window})", "deg", PAPER_CASE1["phi_deg"],
                 phi),
             Row("case1.attitude", f"agent 1's theta ({window})", "deg",
                 PAPER_CASE1["theta_deg"], theta),
             Row("case1.attitude", "agent 1's alpha = arccos(cos phi cos theta)", "deg",
                 PAPER_CASE1["alpha_deg"], alpha)]  # fmt: skip
    return rows


def _fgdf_rows(runs: Sequence) -> list[Row]:
    pcs = _by_pc(runs)
    run = pcs.get(False) or runs[0]
    est = run.scenario.estimation
    r_meas = _finite(run.indicators.R_measured_rad2)
    which = _label(run)
    return [
        Row("case2.fgdf_R", f"R = var(zeta_m - zeta) from 5 s to t_m ({which})", "rad^2",
            PAPER_FGDF["R_rad2"], r_meas),
        Row("case2.fgdf_config", "fading factor beta (input)", "-", PAPER_FGDF["beta"],
            est.beta),
        Row("case2.fgdf_config", "assigned R* (input)", "rad^2", PAPER_FGDF["R_star_rad2"],
            est.r_star_rad2),
        Row("case2.fgdf_config", "E^-(0)[1,1] (input)", "rad^2", PAPER_FGDF["E_minus0_11"],
            est.e_minus0[0]),
        Row("case2.fgdf_config", "E^-(0)[2,2] (input)", "rad^2/s^2",
            PAPER_FGDF["E_minus0_22"], est.e_minus0[1]),
    ]  # fmt: skip


def _label(run) -> str:
    return "PC on" if run.payload_control else "PC off"


# --------------------------------------------------------------------------- markdown


def _num(x: float | None, signed: bool = False) -> str:
    if x is None:
        return "n/a"
    return f"{x:+.6g}" if signed else f"{x:.6g}"


def _stated(rows: Sequence[Row]) -> list[Row]:
    """``rows`` with the stated tolerance of :data:`TOLERANCES` where none is set."""
    out = []
    for r in rows:
        if r.allow is None:
            allow, text = _allowed(r.key, r.paper, r.unit)
            r = replace(r, allow=allow, allow_text=text)
        out.append(r)
    return out


def _difference_text(r: Row) -> str:
    d = r.difference
    if d is None:
        return "n/a"
    if r.unit in ("%", "pp"):  # a difference of percentages: percentage points
        return f"{d:+.2f} pp"
    unit = "" if r.unit in ("SI", "-") else f" {r.unit}"
    pct = r.difference_pct
    return f"{d:+.3g}{unit}" + ("" if pct is None else f" ({pct:+.1f} %)")


def _tolerance_text(r: Row) -> str:
    if r.allow is not None:
        return r.allow_text or f"±{r.allow:g}"
    unit = "" if r.unit in ("SI", "-") else f" {'pp' if r.unit in ('%', 'pp') else r.unit}"
    return f"±{r.tolerance:.3g}{unit} (printed digits)"


_VERDICT = {"agrees": "agrees", "within tolerance": "within tolerance",
            "differs": "**differs**", "n/a": "n/a (no value)"}  # fmt: skip


def _quantity_text(r: Row) -> str:
    unit = {"SI": "", "-": "", "pp": " [%]"}.get(r.unit, f" [{r.unit}]")
    return r.label + unit


def check_unique_labels(rows: Sequence[Row]) -> None:
    """Raise ValueError if two rows of one table share a label (their figures would be
    confused wherever a table is looked up by label)."""
    seen: set[str] = set()
    for r in rows:
        if r.label in seen:
            raise ValueError(f"two rows labelled {r.label!r} in one table")
        seen.add(r.label)


def _why(key: str, rows: Sequence[Row], explanations: Mapping[str, str]) -> str:
    text = " ".join((explanations.get(key) or "").split())
    if not text:
        agree = all(r.agrees for r in rows if r.key == key)
        text = "(agrees to the paper's printed digits)" if agree else MISSING
    return f"`{key}`: {text}".replace("|", "/")


def _table(rows: Sequence[Row], explanations: Mapping[str, str]) -> list[str]:
    """One table: quantity, paper, ours, difference, tolerance, verdict, and beside the
    first row of each explanation key the explanation of that key's rows."""
    check_unique_labels(rows)
    out = ["| Quantity | Paper | Ours | Ours − paper | Tolerance | Verdict | Why |",
           "|---|---|---|---|---|---|---|"]  # fmt: skip
    explained: set[str] = set()
    for r in rows:
        why = "" if r.key in explained else _why(r.key, rows, explanations)
        explained.add(r.key)
        out.append(f"| {_quantity_text(r)} | {r.paper} | {_num(r.ours)} | "
                   f"{_difference_text(r)} | {_tolerance_text(r)} | {_VERDICT[r.verdict]} | "
                   f"{why} |")  # fmt: skip
    return out


def _options_text(run_options: Mapping | None) -> str:
    parts = []
    for k, v in (run_options or {}).items():
        shown = v if isinstance(v, str | int | float | bool) else f"(a given {type(v).__name__})"
        parts.append(f"{k.replace('_', ' ')} {shown}")
    return ", ".join(parts) or "the defaults"


_GROUPS = (  # (title, predicate on the key, why it matters)
    ("The linearisation (Eqs. 50-53)", lambda k: k.startswith("linear."),
     "a closed form of the paper's model: a difference beyond the printed digits would be "
     "an error of ours"),
    ("The filter's inputs (beta, R*, E^-(0))", lambda k: k == "case2.fgdf_config",
     "set from the paper: they must be the paper's"),
    ("Theorem 1's payload mass", lambda k: k == "case1.mass",
     "the paper's estimation result, tested to 1 kg (1 % of the true mass)"),
    ("The changes with payload control (Tables 2-3)", lambda k: k.endswith(".change"),
     "the paper's control result: what payload control does, in percentage points"),
    ("The absolute indicators (t_m, I_zeta, zeta_av, E_prop)",
     lambda k: k.split(".")[-1] in ("t_m", "I_zeta", "zeta_av", "E_prop"),
     "they depend on the vehicle model, gains and set-point limits the paper does not "
     "publish, so they are compared at ±15 % and their differences explained rather than "
     "expected to vanish"),
    ("Agent 1's attitude and the noise variance R",
     lambda k: k in ("case1.attitude", "case2.fgdf_R"),
     "they follow from our vehicle's aerodynamics and sensor noise model"),
)


def _group_status(rows: Sequence[Row]) -> str:
    n = len(rows)
    counts = {v: sum(r.verdict == v for r in rows) for v in _VERDICT}
    if counts["agrees"] == n:
        return f"all {n} agree to the printed digits"
    if counts["n/a"] == n:
        return f"no value of ours for any of the {n} (the runs ended before t_m)"
    words = {"agrees": "agree{}", "within tolerance": "within tolerance",
             "differs": "differ{} beyond it", "n/a": "without a value of ours"}
    parts = [f"{counts[v]} " + words[v].format("s" if counts[v] == 1 else "")
             for v in _VERDICT if counts[v]]  # fmt: skip
    out = f"of {n}: " + ", ".join(parts)
    off = [r for r in rows if r.verdict == "differs"]
    if off:
        shown = "; ".join(f"{r.label} ({_difference_text(r)})" for r in off[:6])
        out += f". Beyond the tolerance: {shown}" + ("; ..." if len(off) > 6 else "")
    return out


def _summary_lines(all_rows: Sequence[Row]) -> list[str]:
    counts = {v: sum(r.verdict == v for r in all_rows) for v in _VERDICT}
    lines = ["## Summary", "",
             f"{len(all_rows)} comparisons: {counts['agrees']} agree to the paper's printed "
             f"digits, {counts['within tolerance']} are within the stated tolerance, "
             f"{counts['differs']} differ beyond it and {counts['n/a']} have no value of ours "
             "(a run that did not complete has no t_m). Which differences matter:", ""]
    for title, match, why in _GROUPS:
        rows = [r for r in all_rows if match(r.key)]
        if rows:
            status = _group_status(rows)
            lines.append(f"- **{title}**: {why}. {status[0].upper()}{status[1:]}.")
    return lines + [""]


def _run_lines(runs: Sequence) -> list[str]:
    out = []
    for r in sorted(runs, key=lambda r: bool(r.payload_control)):
        t = np.asarray(r.series.get("t_s", []), dtype=float)
        span = f"{t[-1] - t[0] + (t[1] - t[0]):.2f} s" if t.size > 1 else "n/a"
        ind = r.indicators
        state = (f"completed, t_m = {ind.t_m_s:.2f} s ({ind.t_m_counting} of the window)"
                 if ind.completed and ind.t_m_s is not None
                 else "stop criterion not met within the run")  # fmt: skip
        seed = r.summary.get("seed", r.scenario.seed) if r.summary else r.scenario.seed
        out.append(f"- {_label(r)}: simulated {span} of the scenario's "
                   f"{r.scenario.duration_s:g} s, seed {seed}; {state}")  # fmt: skip
    return out + [""]


def _figure_lines(case: str, figures: Mapping[str, Sequence[str]]) -> list[str]:
    files = list(figures.get(case, ()))
    if not files:
        return ["No figures.", ""]
    out = ["Figures:", ""]
    for f in files:
        out += [f"![{case} {Path(f).stem}]({Path(f).as_posix()})", ""]
    return out


def report_markdown(results: Mapping[str, Sequence], linearization: Mapping,
                    explanations: Mapping[str, str], figures: Mapping[str, Sequence[str]],
                    *, run_options: Mapping | None = None) -> str:  # fmt: skip
    """The report (Markdown) comparing every number the paper reports with ours.

    Parameters
    ----------
    results : case name -> its runs (:class:`~slungload.sim.runner.RunResult`, PC off
        and/or on). Cases the paper has no numbers for get their indicators only.
    linearization : "A_zeta", "B_zeta", "Phi", "Psi" -> our matrices (see
        :func:`linearization_dict`); missing ones show as n/a.
    explanations : key -> text explaining the difference (module docstring); a key with
        disagreeing rows and no text renders as "(no explanation yet)".
    figures : case name -> figure paths relative to the report, embedded in that order.
    run_options : shown in the header (what was passed to the runner).
    """
    conv = _conventions(r for runs in results.values() for r in runs)
    lines = [
        "# Paper vs ours",
        "",
        "Generated by `slungload.studies.reproduce`. One table per case: for every number "
        "the paper reports, its value as printed, ours, the difference (ours − paper, in "
        "the quantity's unit and relative to the paper's value; in percentage points (pp) "
        "where the quantity is a percentage), the tolerance the row is held to and the "
        "verdict, with the explanation of the differences beside the rows it explains.",
        "",
        "Verdicts: *agrees*: within half a unit of the paper's last printed digit; *within "
        "tolerance*: within the row's stated tolerance; **differs**: beyond it (the "
        "explanation says why). Tolerances: the linearisation and the filter's inputs to "
        "the printed digits; the payload mass ±1 kg (its error ±1 pp); the attitude ±0.5 "
        "deg; t_m, I_zeta, zeta_av, E_prop ±15 % of the paper's value; their changes with "
        "payload control ±10 pp; the noise variance R ±25 %. The summary at the end says "
        "which differences matter and why.",
        "",
        f"**t_m convention.** Sec. 4.4 leaves open whether the 5 s hold of |zeta| < 0.5 deg "
        f"counts towards t_m. Primary here: the **{_CONVENTION_NAME[conv[0]]}** "
        f"(t_m when the stop criterion fires; the run and its energy bill end then); the "
        f"{_CONVENTION_NAME[conv[1]]} (exactly 5 s "
        f"{'earlier' if conv[0] == 'end' else 'later'}) is given too, with I_zeta, zeta_av "
        "and E_prop integrated up to each.",
        "",
        f"Run options: {_options_text(run_options)}.",
        "",
    ]
    all_rows: list[Row] = []

    lin_rows = _stated(_linear_rows(linearization))
    lines += ["## Linearisation (Eqs. 50-53)", "",
              "m = 70 kg, m_l = 99.76 kg, L = 15 m, gamma_bar = [0, 10, 0] m, dt = 0.01 s.",
              ""]  # fmt: skip
    lines += _table(lin_rows, explanations) + [""]
    all_rows += lin_rows

    for case, runs in results.items():
        runs = list(runs)
        lines += [f"## {_CASE_TITLE.get(case, case)}", ""]
        lines += _run_lines(runs)
        rows: list[Row] = []
        if case == "case1":
            rows = _case1_rows(runs)
        elif case in PAPER_TABLES:
            rows = _table_rows(case, runs)
            if case == "case2":
                rows += _fgdf_rows(runs)
            lines += [f"{_TABLE_NAME[case]} of the paper, row by row:", ""]
        rows = _stated(rows)
        if rows:
            lines += _table(rows, explanations) + [""]
        else:
            lines += ["The paper reports no numbers for this scenario. Our indicators:", "",
                      "| Indicator | " + " | ".join(_label(r) for r in runs) + " |",
                      "|---|" + "---|" * len(runs)]  # fmt: skip
            for key in runs[0].indicators.to_dict() if runs else ():
                cells = [r.indicators.to_dict()[key] for r in runs]
                lines.append(f"| {key} | " + " | ".join(
                    _num(c) if isinstance(c, float) else "n/a" if c is None else str(c)
                    for c in cells) + " |")  # fmt: skip
            lines.append("")
        all_rows += rows
        lines += _figure_lines(case, figures)

    used = {r.key for r in all_rows}
    unknown = sorted(k for k, v in explanations.items() if k not in used and (v or "").strip())
    n_missing = len({r.key for r in all_rows if not r.agrees}
                    - {k for k, v in explanations.items() if (v or "").strip()})  # fmt: skip
    lines += _summary_lines(all_rows)
    if n_missing:
        lines.append(f"- {n_missing} explanation keys with differences still lack a text.")
    if unknown:
        lines.append("- Explanations given for keys this report does not use (misspelt?): "
                     + ", ".join(f"`{k}`" for k in unknown))  # fmt: skip
    return "\n".join(lines) + "\n"


def closed_loop_section(gains=None) -> str:
    """Markdown: the swing mode of the linearised closed loop (plant, cascades, set-point
    generators, PC with the runner's 4 / 8 tick delays) for our and PX4's velocity
    integral, each law and Eq. 47's k_d as printed and reversed, at both formations."""
    from slungload.analysis.closed_loop import swing_table

    rows = swing_table(vel_xy_i=(0.1, 0.4), delays=(4,), gains=gains)
    lines = ["## Why these gains: the linearised closed loop", "",
             "Swing mode of the closed loop linearised about hover "
             "(`slungload.analysis.closed_loop`: plant, both cascades, set-point generators, "
             "Eq. 47 on the true swing delayed 4 ticks for agent 1 and 8 for agent 2; no "
             "noise, no FGDF). vel_xy_i 0.1 is ours, 0.4 PX4's default.", "",
             "| gamma_bar (m) | vel_xy_i (1/s^2) | law | k_p | k_d | damping ratio | "
             "w_n (rad/s) | period (s) | Re s (1/s) | unstable modes |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        m = r.mode
        gb = "[" + ", ".join(f"{v:g}" for v in r.gamma_bar_m) + "]"
        lines.append(f"| {gb} | {r.vel_xy_i:g} | {r.law} | {r.k_p:g} | {r.k_d:g} | "
                     f"{m.damping_ratio:.3f} | {m.frequency_rad_s:.3f} | {m.period_s:.2f} | "
                     f"{m.real_part_1_s:.4f} | {r.n_unstable} |")  # fmt: skip
    lines += ["", "The k_d term as printed (+2) removes damping that k_d = -2 adds; with "
              "PX4's integral gain the paper's law barely damps the swing, with ours it "
              "damps it clearly; the `feedforward` law (a_PC through the set-point "
              "generator) damps most.", ""]  # fmt: skip
    return "\n".join(lines)


def profiles_section(by_profile: Mapping[str, Mapping[str, Sequence]],
                     primary: str) -> str:  # fmt: skip
    """Markdown: Table 2 and 3's absolute figures, the PC reductions and Case 1's attitude
    for each PX4 parameter profile side by side (``by_profile``: profile -> case -> runs;
    ``primary``: the profile of the report above)."""
    names = list(by_profile)
    lines = ["## Profiles side by side", "",
             f"The same cases under each PX4 parameter profile (`--profile`; the report above "
             f"is `{primary}`'s). t_m at the window end; `-`: the maneuver did not complete "
             "within the run.", "",
             "| figure | paper | " + " | ".join(f"`{n}`" for n in names) + " |",
             "|---|---|" + "---|" * len(names)]  # fmt: skip

    def fmt(x, signed=False):
        return "-" if x is None else (f"{x:+.1f}" if signed else f"{x:.4g}")

    for case in ("case2", "case3"):
        table = PAPER_TABLES[case]
        for q in ("t_m", "I_zeta", "E_prop"):
            label, unit = _QUANTITY[q]
            entry = table[q]
            vals = {}
            for n in names:
                runs = _by_pc(by_profile[n].get(case, []))
                vals[n] = {pc: (_at_convention(r, "end")[q] if r is not None else None)
                           for pc, r in ((False, runs.get(False)), (True, runs.get(True)))}
            for pc, paper in ((False, entry.without_pc), (True, entry.with_pc)):
                lines.append(f"| {case} {label} ({unit}), PC {'on' if pc else 'off'} | {paper} | "
                             + " | ".join(fmt(vals[n][pc]) for n in names) + " |")
            lines.append(f"| {case} change of {label} with PC (%) | {entry.change_pct} | "
                         + " | ".join(fmt(_change(vals[n][False], vals[n][True]), True)
                                      for n in names) + " |")  # fmt: skip
    att = {}
    for n in names:
        runs = by_profile[n].get("case1")
        rows = _case1_rows(runs) if runs else []
        check_unique_labels(rows)
        att[n] = {r.label: r.ours for r in rows}
    for r in _case1_rows(by_profile[primary]["case1"]) if by_profile.get(primary, {}).get(
            "case1") else []:
        lines.append(f"| case1 {r.label} ({r.unit}) | {r.paper} | "
                     + " | ".join(fmt(att[n].get(r.label)) for n in names) + " |")
    return "\n".join(lines + [""])


# --------------------------------------------------------------------------- running


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed into place, created with
    the usual permissions (0666 less the umask, 0644 by default, as every other output;
    not mkstemp's 0600)."""
    tmp = path.with_name(f".{path.name}-{uuid.uuid4().hex}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _case_dir_name(case) -> str:
    p = Path(str(case))
    return p.stem if p.suffix == ".toml" else str(case)


def reproduce(out_dir: str | Path, *, runner: Callable | None = None,
              cases: Sequence[str] = ("case1", "case2", "case3"),
              run_options: Mapping | None = None,
              explanations: Mapping[str, str] | None = None,
              figures: Callable | None = case_figures,
              closed_loop: bool = True, overwrite: bool = False,
              profiles: Sequence[str] | None = None, progress: bool = False) -> Path:  # fmt: skip
    """Run the paper's cases, write their results and ``out_dir/report.md``; return its path.

    Parameters
    ----------
    out_dir : where ``<case>/`` results directories and ``report.md`` go.
    runner : callable(scenario, payload_control, **run_options) -> RunResult; default
        :func:`slungload.sim.runner.run_scenario`.
    cases : packaged case names or scenario TOML paths; each runs with PC off and on,
        only off when its scenario has no filter model (``estimation.payload_mass_kg``
        unset: Case 1).
    run_options : keyword arguments for ``runner`` (e.g. ``gains``, ``pc_law``,
        ``duration_s``, ``seed``).
    explanations : key -> text (module docstring); default :data:`EXPLANATIONS`.
    figures : callable(runs, directory) drawing each case's PNGs (default
        :func:`~slungload.analysis.plots.case_figures`; None: no figures).
    closed_loop : append the linearised closed loop's swing modes behind the tuning
        (:func:`closed_loop_section`, about 20 s).
    profiles : PX4 parameter profiles (:mod:`slungload.control.px4_params`) whose Case 1-3
        figures are shown side by side at the end (:func:`profiles_section`); the
        report's own runs stand for ``run_options["profile"]`` (default ``slungload``).
    progress : a progress bar on stderr (:func:`slungload.progress.progress_bar`): the
        run being done (case, PC, profile, its number of all), simulated seconds done and
        left over all runs, then the figures and the closed-loop analysis.

    Notes
    -----
    ``out_dir`` is checked first and written atomically (:mod:`slungload.output_dir`): an
    exception leaves it as it was; ``overwrite`` replaces earlier slungload results there.
    """
    from slungload.control.px4_params import DEFAULT_PROFILE
    from slungload.model.linear import linearize
    from slungload.output_dir import check_dir, results_dir
    from slungload.params import Formation, PointMassParams
    from slungload.progress import progress_bar
    from slungload.sim.results import write_results
    from slungload.sim.runner import run_scenario
    from slungload.sim.scenario import load_scenario

    runner = runner or run_scenario
    opts = dict(run_options or {})
    final = check_dir(out_dir, "reproduce", overwrite=overwrite)
    scenarios = {_case_dir_name(case): load_scenario(case) for case in cases}
    primary = str(opts.get("profile") or DEFAULT_PROFILE)
    others = [p for p in dict.fromkeys(profiles or []) if p != primary]

    def pcs_of(scenario) -> list[bool]:
        return [False, True] if scenario.estimation.payload_mass_kg is not None else [False]

    def span_s(scenario) -> float:
        return float(opts.get("duration_s") or scenario.duration_s)

    planned = [(prof, name, pc) for prof in [primary, *others]
               for name, sc in scenarios.items() for pc in pcs_of(sc)]  # fmt: skip
    bar = progress_bar(sum(span_s(scenarios[name]) for _, name, _ in planned),
                       "reproduce", " simulated s", enabled=progress)  # fmt: skip
    done = [0]

    def run(profile: str, name: str, pc: bool, run_opts: dict):
        scenario = scenarios[name]
        done[0] += 1
        bar.set_description(f"{name} PC {'on' if pc else 'off'}, profile {profile} "
                            f"(run {done[0]} of {len(planned)})")  # fmt: skip
        start, span = bar.n, span_s(scenario)
        kw = dict(run_opts)
        if progress:  # only then: a runner given by the caller sees exactly run_options
            kw["progress"] = lambda k, n: bar.update(start + span * k / max(n, 1) - bar.n)
        result = runner(scenario, pc, **kw)
        bar.update(start + span - bar.n)  # a run that stopped at t_m counts in full
        return result

    results: dict[str, list] = {}
    figs: dict[str, list[str]] = {}
    with bar, results_dir(out_dir, "reproduce", overwrite=overwrite) as out:
        for name, scenario in scenarios.items():
            runs = [run(primary, name, pc, opts) for pc in pcs_of(scenario)]
            if figures is not None:
                bar.set_description(f"{name}: results and figures")
            case_dir = write_results(runs, out / name, figures=figures)
            pngs = {p.name for p in case_dir.glob("*.png")}
            ordered = [f for f in FIGURE_FILES if f in pngs] + sorted(pngs - set(FIGURE_FILES))
            results[name] = runs
            figs[name] = [f"{name}/{f}" for f in ordered]
        lin = linearize(PointMassParams(payload_mass_kg=99.76), Formation(), 0.01)
        text = report_markdown(results, linearization_dict(lin),
                               EXPLANATIONS if explanations is None else explanations, figs,
                               run_options=opts)  # fmt: skip
        if profiles:
            by_profile: dict[str, dict[str, list]] = {primary: results}
            for prof in others:
                popts = opts | {"profile": prof}
                by_profile[prof] = {name: [run(prof, name, pc, popts) for pc in pcs_of(sc)]
                                    for name, sc in scenarios.items()}  # fmt: skip
            text += "\n" + profiles_section(by_profile, primary)
        if closed_loop:
            bar.set_description("closed-loop analysis (linearised swing modes)")
            text += "\n" + closed_loop_section(opts.get("gains"))
        _write_atomic(out / "report.md", text)
    return final / "report.md"
