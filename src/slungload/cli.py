"""The ``slungload`` command line. Thin: parse, call one function, print.

Bad input exits with status 2 and one line naming the problem, without a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Sequence

import numpy as np

from slungload.jsonout import json_text
from slungload.limits import LIMITS, OneLineParser, one_line
from slungload.params import (
    Formation,
    ParameterError,
    PointMassParams,
    SamplingParams,
    check_formation_fits,
)
from slungload.studies.campaign.command import add_campaign_arguments

__all__ = ["main", "build_parser", "add_campaign_arguments"]

PAPER_CASE2_PAYLOAD_KG = 99.76  # the paper's Case 1 estimate, used for Eqs. 50-53


def _add_pointmass_args(p: argparse.ArgumentParser, payload_default: float | None) -> None:
    if payload_default is not None:
        p.add_argument("--payload-mass", type=LIMITS["--payload-mass"], default=payload_default,
                       metavar="ML", help=f"payload mass m_l, kg (default {payload_default})")
    p.add_argument("--cable-length", type=LIMITS["--cable-length"], default=15.0, metavar="L",
                   help="cable length L, m (default 15)")
    p.add_argument("--vehicle-mass", type=LIMITS["--vehicle-mass"], default=70.0, metavar="M",
                   help="vehicle mass m, kg (default 70)")
    p.add_argument("--g", type=LIMITS["--g"], default=9.80665, metavar="G",
                   help="gravity g, m/s^2 (default 9.80665)")


def _add_json(p: argparse.ArgumentParser, what: str = "print one JSON object") -> None:
    p.add_argument("--json", action="store_true", help=what)


def _add_overwrite(p: argparse.ArgumentParser) -> None:
    p.add_argument("--overwrite", action="store_true",
                   help="replace earlier slungload results at --out (never other files)")


def _add_quiet(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar on stderr (it is shown only when stderr is a "
                   "terminal)")


def _linearize_parser(sub) -> None:
    lin = sub.add_parser("linearize", help="linearise the point-mass model about hover",
                         description="Exact linearisation about hover (Sec. 3.1, Eqs. 50-53). "
                         "Defaults are the paper's Case 2.")
    lin.add_argument("--gamma-bar", type=LIMITS["--gamma-bar"], nargs=3, default=[0.0, 10.0, 0.0],
                     metavar=("GX", "GY", "GZ"), help="r1 - r2 at hover, NED m (default 0 10 0)")
    _add_pointmass_args(lin, PAPER_CASE2_PAYLOAD_KG)
    lin.add_argument("--drag", type=LIMITS["--drag"], default=0.0, metavar="D",
                     help="payload swing damping d, N m s/rad (default 0)")
    lin.add_argument("--dt", type=LIMITS["--dt"], default=0.01, metavar="S",
                     help="sample time of Phi, Psi, s (default 0.01)")
    _add_json(lin)


def _mass_parser(sub) -> None:
    mass = sub.add_parser("mass", help="payload mass from hover attitudes (Theorem 1)",
                          description="Payload mass from the hover attitude and disturbance "
                          "force of one vehicle, or of both (then the physical root is "
                          "picked by agreement).")
    mass.add_argument("--gamma-bar", type=LIMITS["--gamma-bar"], nargs=3, required=True,
                      metavar=("GX", "GY", "GZ"), help="r1 - r2 at hover, NED m (required)")
    mass.add_argument("--attitude", type=LIMITS["--attitude"], nargs=2, required=True,
                      metavar=("PHI_DEG", "THETA_DEG"), help="hover roll and pitch, deg "
                      "(required)")
    mass.add_argument("--disturbance", type=LIMITS["--disturbance"], nargs=3, required=True,
                      metavar=("FX", "FY", "FZ"), help="disturbance force f_d, NED N (required)")
    mass.add_argument("--vehicle", type=int, choices=(1, 2), default=None,
                      help="which vehicle --attitude/--disturbance belong to (default 1)")
    mass.add_argument("--attitude2", type=LIMITS["--attitude2"], nargs=2,
                      metavar=("PHI_DEG", "THETA_DEG"),
                      help="vehicle 2's hover roll and pitch, deg (two-vehicle form; default: "
                      "one vehicle only)")
    mass.add_argument("--disturbance2", type=LIMITS["--disturbance2"], nargs=3,
                      metavar=("FX", "FY", "FZ"),
                      help="vehicle 2's disturbance force, NED N (two-vehicle form; default: "
                      "one vehicle only)")
    mass.add_argument("--rel-tol", type=LIMITS["--rel-tol"], default=0.02, metavar="TOL",
                      help="relative agreement the two vehicles' roots need (default 0.02)")
    _add_pointmass_args(mass, None)
    _add_json(mass)


def _run_parser(sub) -> None:
    run = sub.add_parser("run", help="run a scenario in closed loop (Sec. 4)",
                         description="Closed-loop run of a scenario: a case name (case1, "
                         "case2, case3) or a scenario TOML file.")
    run.add_argument("scenario", metavar="SCENARIO",
                     help="case1, case2, case3, lab-quad or a scenario TOML file")
    run.add_argument("--pc", choices=("on", "off", "both"), default=None,
                     help="payload control (Eq. 47); default: as the scenario says")
    run.add_argument("--payload-controller", default=None, metavar="NAME",
                     help="off, or a registered payload controller: pd (Eq. 47), mpc "
                     "(OSQP), damper, ... (default: the scenario's; --pc on|off|both "
                     "switches it)")
    run.add_argument("--estimator", default=None, metavar="NAME",
                     help="a registered swing estimator: fgdf, kf, ideal, ... (default: the "
                     "scenario's)")
    run.add_argument("--engine", choices=("compiled", "stepped"), default=None,
                     help="compiled: one C call per tick; stepped: the same stages one by one "
                     "(default compiled, stepped for plain-Python plug-ins)")
    run.add_argument("--pc-law", choices=("paper", "feedforward"), default=None,
                     help="where a_PC enters: Eq. 43 as printed, or through the set-point "
                     "generator (default: the payload controller's, feedforward for the "
                     "mpc in transport mode and for ocp, else paper)")
    run.add_argument("--mpc-mode", choices=("lq", "transport", "regulate"), default=None,
                     help="the mpc payload controller's mode (default: the scenario's "
                     "mpc.mode, transport unless it says; transport needs the feedforward "
                     "PC law; 'lq' is retired)")
    run.add_argument("--mpc-zeta-max", type=LIMITS["--mpc-zeta-max"], default=None,
                     metavar="DEG", help="the long-horizon MPC's swing limit (default: the "
                     "scenario's mpc.zeta_max_deg)")
    run.add_argument("--seed", type=LIMITS["--seed"], default=None, metavar="N",
                     help="noise seed (default: the scenario's)")
    run.add_argument("--duration", type=LIMITS["--duration"], default=None, metavar="S",
                     help="simulated seconds (default: the scenario's)")
    run.add_argument("--out", metavar="DIR", default=None,
                     help="write the results directory here (default: nothing written)")
    _add_overwrite(run)
    run.add_argument("--animate", nargs="?", const="animation.gif", default=None,
                     metavar="NAME", help="also write a 3D animation of the runs into the "
                     "results directory as NAME, .gif or .mp4 (NAME defaults to "
                     "animation.gif; 10 frames/s in real time; needs --out; 'slungload "
                     "animate' has the options; default: no animation)")
    run.add_argument("--profile", default=None, metavar="NAME",
                     help="PX4 parameter profile: slungload (default), px4-default, "
                     "paper-calibrated, or a profile TOML file (docs/px4.md)")
    run.add_argument("--px4-params", default=None, metavar="FILE",
                     help="a QGroundControl parameter file (tab-separated) overriding the "
                     "profile and the scenario's [px4] table (default: none)")
    _add_quiet(run)
    _add_json(run)


def _animate_parser(sub) -> None:
    anim = sub.add_parser("animate", help="3D animation of a run (GIF or MP4)",
                          description="A 3D view of both vehicles, the cables (coloured by "
                          "tension, dashed when slack), the payload, the reference point "
                          "and trails, beside the swing angle and its estimate, from a "
                          "results directory written by 'slungload run --out'.")
    anim.add_argument("results", metavar="RESULTS_DIR",
                      help="a results directory written by 'slungload run --out'")
    anim.add_argument("--out", metavar="FILE", default=None,
                      help="FILE.gif (Pillow) or FILE.mp4 (ffmpeg on the PATH or the "
                      "imageio-ffmpeg package); default RESULTS_DIR/animation-pc-RUN.gif")
    anim.add_argument("--speed", type=LIMITS["--speed"], default=1.0, metavar="X",
                      help="simulated seconds per real second (default 1)")
    anim.add_argument("--fps", type=LIMITS["--fps"], default=10, metavar="N",
                      help="frames per second (default 10)")
    anim.add_argument("--pc", choices=("on", "off", "both"), default=None,
                      help="which run: with or without payload control, or both side by "
                      "side (default: every run the directory holds)")
    anim.add_argument("--overwrite", action="store_true",
                      help="replace an existing file at --out")
    _add_quiet(anim)
    _add_json(anim, "print one JSON object (frames, render_s, out, ...)")


def _tune_fgdf_parser(sub) -> None:
    tune = sub.add_parser("tune-fgdf", help="tune the FGDF's fading factor",
                          description="Runs the scenario without payload control, sweeps "
                          "beta and reports R~(beta) against R*, the estimation error and "
                          "beta* where R~ = R*; compares a Kalman filter with process noise.")
    tune.add_argument("scenario", metavar="SCENARIO",
                      help="case1, case2, case3, lab-quad or a scenario TOML file")
    tune.add_argument("--betas", type=LIMITS["--betas"], nargs="+", default=None,
                      metavar="BETA", help="fading factors to sweep, each in (0, 1] (default: "
                      "17 values from 0.9 to 0.9999)")
    tune.add_argument("--seed", type=LIMITS["--seed"], default=None, metavar="N",
                      help="noise seed (default: the scenario's)")
    tune.add_argument("--plot", metavar="PNG", default=None,
                      help="write the R~(beta) plot here (default: no plot)")
    tune.add_argument("--overwrite", action="store_true",
                      help="replace an existing file at --plot")
    _add_json(tune)


def _design_parser(sub) -> None:
    des = sub.add_parser("design", help="design payload-control and FGDF gains from the model",
                         description="Designs Eq. 47's k_p, k_d for the best (or a target) "
                         "swing damping from the linearised closed loop, the FGDF's R* and "
                         "fading factor from a hover run with the scenario's sensor noise, "
                         "reports the cascade's stability margins and prints a TOML "
                         "fragment to paste into the scenario (docs/vehicles.md).")
    des.add_argument("scenario", metavar="SCENARIO",
                     help="a case name (lab-quad, case2, ...) or a scenario TOML file")
    des.add_argument("--target-damping", type=LIMITS["--target-damping"], default=None,
                     metavar="Z", help="swing damping ratio to reach with the smallest gains "
                     "(default: the best the search finds)")
    des.add_argument("--seed", type=LIMITS["--seed"], default=None, metavar="N",
                     help="noise seed of the hover run (default: the scenario's)")
    _add_json(des)


def _compare_parser(sub) -> None:
    cmp_ = sub.add_parser("compare", help="compare payload controllers over seeds",
                          description="Indicators (mean and spread over seeds) per "
                          "controller and scenario, overlay plots, MPC solve times.")
    cmp_.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                      help="case names or scenario TOML files")
    cmp_.add_argument("--controllers", default=None, metavar="LIST",
                      help="comma-separated: off and registered payload controllers (pd, "
                      "mpc, damper, ...; default off,pd,mpc, or off where the scenario "
                      "has no estimation.payload_mass_kg)")
    cmp_.add_argument("--estimator", default=None, metavar="NAME",
                      help="a registered swing estimator (default: the scenario's)")
    cmp_.add_argument("--seeds", type=LIMITS["--seeds"], default=1, metavar="N",
                      help="seeds 0..N-1 (default 1)")
    cmp_.add_argument("--mpc-mode", choices=("lq", "transport", "regulate"),
                      default=None, help="the mpc controller's mode (default: the "
                      "scenario's mpc.mode, transport unless it says; 'lq' is retired)")
    cmp_.add_argument("--mpc-zeta-max", type=LIMITS["--mpc-zeta-max"], default=None,
                      metavar="DEG", help="the MPC's swing limit (default: the scenario's "
                      "mpc.zeta_max_deg)")
    cmp_.add_argument("--duration", type=LIMITS["--duration"], default=None, metavar="S",
                      help="simulated seconds of every run (default: each scenario's)")
    cmp_.add_argument("--profile", default=None, metavar="NAME",
                      help="PX4 parameter profile of every run and of the bound: slungload "
                      "(default), px4-default, paper-calibrated, or a profile TOML file")
    cmp_.add_argument("--bound", action="store_true",
                      help="add the time-optimal transfer's row (T* plus the stop "
                      "criterion's hold, at mpc.zeta_max_deg; default: only with the ocp "
                      "controller)")
    cmp_.add_argument("--out", metavar="DIR", default=None,
                      help="write comparison.json/.md and plots (default: nothing written)")
    _add_overwrite(cmp_)
    _add_quiet(cmp_)
    _add_json(cmp_)


def _campaign_parser(sub) -> None:
    parser = add_campaign_arguments(sub.add_parser(
        "campaign", help="run a campaign of closed-loop runs on Dask",
        description="Monte Carlo runs and parameter sweeps of a scenario on Dask "
        "(docs/campaigns.md)."))  # fmt: skip
    _add_quiet(parser)


def _reproduce_parser(sub) -> None:
    rep = sub.add_parser("reproduce", help="run the paper's three cases and write report.md",
                         description="Runs Cases 1-3 with and without payload control, "
                         "writes each case's results directory and report.md comparing "
                         "every number the paper reports with ours.")
    rep.add_argument("--out", default="reproduction", metavar="DIR",
                     help="output directory (default ./reproduction)")
    rep.add_argument("--pc-law", choices=("paper", "feedforward"), default="paper",
                     help="where a_PC enters (default paper: Eq. 43 as printed)")
    _add_overwrite(rep)
    rep.add_argument("--profile", default=None, metavar="NAME",
                     help="the PX4 parameter profile of the report's runs (default slungload)")
    rep.add_argument("--profiles", nargs="*", default=None, metavar="NAME",
                     help="profiles shown side by side at the end of the report (default: "
                     "every packaged profile; none to leave the section out)")
    _add_quiet(rep)


def _calibrate_parser(sub) -> None:
    cal = sub.add_parser("calibrate", help="fit unpublished parameters to the paper's Table 2",
                         description="Fits PX4 parameters (trajectory generator and "
                         "horizontal position/velocity gains, each in a stated range) to "
                         "Table 2 (Case 2 without and with PC: t_m, I_zeta, E_prop) by "
                         "differential evolution and a Nelder-Mead refinement on the "
                         "campaign engine, then predicts Table 3 and Case 1 with no refit "
                         "(docs/px4.md).")
    cal.add_argument("--maxiter", type=LIMITS["--maxiter"], default=8, metavar="N",
                     help="differential evolution's generations (default 8)")
    cal.add_argument("--popsize", type=LIMITS["--popsize"], default=5, metavar="N",
                     help="population per parameter (default 5)")
    cal.add_argument("--refine", type=LIMITS["--refine"], default=40, metavar="N",
                     help="Nelder-Mead evaluations after the global search (default 40)")
    cal.add_argument("--sweep-points", type=LIMITS["--sweep-points"], default=5, metavar="N",
                     help="points per parameter of the sweeps through the optimum (default 5)")
    cal.add_argument("--seed", type=LIMITS["--seed"], default=0, metavar="N",
                     help="search seed (default 0)")
    cal.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="Dask scheduler address, or inline (default: a local cluster)")
    cal.add_argument("--workers", type=LIMITS["--workers"], default=None, metavar="N",
                     help="local Dask workers (default one per core)")
    cal.add_argument("--base-profile", default="slungload", metavar="NAME",
                     help="the profile whose other parameters stay fixed (default slungload)")
    cal.add_argument("--write-profile", default=None, metavar="FILE",
                     help="write the fitted profile (TOML) to FILE, never overwritten "
                     "(default: not written)")
    cal.add_argument("--no-predict", action="store_true",
                     help="skip the predictions of Case 3 and Case 1")
    _add_quiet(cal)
    _add_json(cal)


def _model_parser(sub) -> None:
    model = sub.add_parser("model", help="the symbolic model",
                           description="The point-mass model's symbolic matrices.")
    model_sub = model.add_subparsers(dest="model_command", required=True,
                                     parser_class=OneLineParser)
    export = model_sub.add_parser("export", help="write M, C*mu and G as LaTeX, C or CasADi",
                                  description="Writes the point-mass model's mass matrix M, "
                                  "Coriolis term C*mu and gravity G.")
    export.add_argument("--format", required=True, choices=("latex", "c", "casadi"),
                        help="LaTeX, C source or CasADi (required)")
    export.add_argument("--out", required=True, metavar="DIR",
                        help="output directory (required)")
    _add_overwrite(export)


def _export_parser(sub) -> None:
    exp = sub.add_parser("export", help="export on-board code",
                         description="Code for the vehicles' on-board computers.")
    exp_sub = exp.add_subparsers(dest="export_command", required=True,
                                 parser_class=OneLineParser)
    onboard = exp_sub.add_parser(
        "onboard", help="agent 1's estimation and payload control as dependency-free C99",
        description="Writes C99 of agent 1's on-board chain (Eq. 38, the estimator, the "
        "payload controller, force reconstruction, Theorem 1) with the scenario's numbers, "
        "generated from the simulation's components, with a C API, a replay harness and a "
        "README; with a C compiler ($CC, default gcc) it compiles both precisions, replays "
        "the scenario's run against the simulation and measures the step.")
    onboard.add_argument("scenario", metavar="SCENARIO",
                         help="case1, case2, case3, lab-quad or a scenario TOML file")
    onboard.add_argument("--out", required=True, metavar="DIR",
                         help="output directory (required)")
    onboard.add_argument("--duration", type=LIMITS["--duration"], default=None, metavar="S",
                         help="length of the run it is tested on (default: the scenario's)")
    onboard.add_argument("--payload-controller", default=None, metavar="NAME",
                         help="pd, damper, shaper or mpc (the transport MPC with OSQP's generated "
                         "solver; default: the scenario's)")
    _add_overwrite(onboard)
    _add_json(onboard)


def _bound_parser(sub) -> None:
    b = sub.add_parser("bound", help="the time-optimal swing-free transfer (the bound)",
                       description="Solves the time-optimal transfer of the scenario on the "
                       "nonlinear point-mass model (multiple shooting on IPOPT): from the "
                       "initial hover to the reference's last segment, at rest and without "
                       "swing, within the vehicles' limits under their PX4 names and "
                       "|zeta| <= zeta_max (docs/optimal.md).")
    b.add_argument("scenario", metavar="SCENARIO",
                   help="case2, case3 or a scenario TOML file")
    b.add_argument("--zeta-max", type=LIMITS["--zeta-max"], default=2.5, metavar="DEG",
                   help="swing limit, deg (default 2.5)")
    b.add_argument("--sweep", default=None, metavar="DEGS",
                   help="comma-separated swing limits, deg, to solve as well (e.g. "
                   "1,1.5,2,2.5,3,4; default none)")
    b.add_argument("--profile", default=None, metavar="NAME",
                   help="PX4 parameter profile whose limits apply (default slungload)")
    b.add_argument("--intervals", type=LIMITS["--intervals"], default=60, metavar="N",
                   help="shooting intervals (default 60)")
    b.add_argument("--out", default=None, metavar="DIR",
                   help="write JSON, npz and figures to DIR (default: none)")
    _add_overwrite(b)
    _add_quiet(b)
    _add_json(b)


# One function per command, in the order `slungload --help` lists them. A new command adds
# its own function here (and its handler to main()'s table).
COMMAND_PARSERS = (
    _linearize_parser, _mass_parser, _run_parser, _animate_parser, _tune_fgdf_parser,
    _design_parser, _compare_parser, _campaign_parser, _reproduce_parser, _calibrate_parser,
    _model_parser, _export_parser, _bound_parser,
)  # fmt: skip


def version() -> str:
    """The installed package's version (``slungload --version``)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("slungload")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The ``slungload`` argument parser: every command's from :data:`COMMAND_PARSERS`."""
    parser = OneLineParser(prog="slungload", description="Cooperative transport of a slung "
                     "payload by two rotorcraft: model, linear analysis, estimation, "
                     "closed-loop simulation and the paper's reproduction.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser,
                                metavar="COMMAND")
    for add in COMMAND_PARSERS:
        add(sub)
    return parser


def _fmt_matrix(name: str, a: np.ndarray) -> str:
    a = np.atleast_2d(a)
    cells = [[f"{v:.4g}" if v != 0 else "0" for v in row] for row in a]
    width = max(len(c) for row in cells for c in row)
    rows = ["  [" + "  ".join(c.rjust(width) for c in row) + "]" for row in cells]
    return f"{name} =\n" + "\n".join(rows)


def _cmd_linearize(args: argparse.Namespace) -> int:
    from slungload.analysis.linear_analysis import analyse, format_modes
    from slungload.model.linear import linearize

    params = PointMassParams(
        vehicle_mass_kg=args.vehicle_mass,
        payload_mass_kg=args.payload_mass,
        cable_length_m=args.cable_length,
        g_m_s2=args.g,
        payload_drag_n_m_s_rad=args.drag,
    )
    formation = Formation(gamma_bar_m=tuple(args.gamma_bar))
    check_formation_fits(formation, params.cable_length_m)
    dt = SamplingParams(dt_s=args.dt).dt_s
    result = analyse(linearize(params, formation, dt))
    lin = result.linear
    obs_rank = result.swing_observability_rank
    if args.json:
        out = {
            "A": lin.A.tolist(),
            "B": lin.B.tolist(),
            "A_zeta": lin.A_zeta.tolist(),
            "B_zeta": lin.B_zeta.tolist(),
            "Phi": lin.Phi.tolist(),
            "Psi": lin.Psi.tolist(),
            "poles": [[float(p.real), float(p.imag)] for p in result.poles],
            "swing_poles": [[float(p.real), float(p.imag)] for p in result.swing_poles],
            "swing_frequency_rad_s": result.swing_frequency_rad_s,
            "swing_period_s": result.swing_period_s,
            "observability_rank": obs_rank,
            "observability_rank_full": result.full_observability_ranks,
            "controllability_rank_full": result.full_controllability_rank,
            "y_bar": lin.y_bar.tolist(),
            "u_bar": lin.u_bar.tolist(),
            "dt_s": lin.dt_s,
            "params": params.to_dict(),
            "formation": formation.to_dict(),
        }
        _require_finite({k: v for k, v in out.items() if not k.startswith("swing_")})
        print(json_text(out))
        return 0
    p = params
    print(f"Hover of gamma_bar = {list(formation.gamma_bar_m)} m, m = {p.vehicle_mass_kg:g} kg, "
          f"m_l = {p.payload_mass_kg:g} kg, L = {p.cable_length_m:g} m, g = {p.g_m_s2:g} m/s^2, "
          f"d = {p.payload_drag_n_m_s_rad:g} N m s/rad, dt = {lin.dt_s:g} s")
    print(_fmt_matrix("u_bar [N] (Eq. 22)", lin.u_bar))
    print(_fmt_matrix("A_zeta (Eq. 50)", lin.A_zeta))
    print(_fmt_matrix("B_zeta (Eq. 51)", lin.B_zeta))
    print(_fmt_matrix("Phi (Eq. 52)", lin.Phi))
    print(_fmt_matrix("Psi (Eq. 53)", lin.Psi))
    print(format_modes(result.modes, "poles of the full model (open loop, no control)"))
    print(f"swing frequency {result.swing_frequency_rad_s:.6g} rad/s, "
          f"period {result.swing_period_s:.6g} s")
    print(f"observability rank of (A_zeta, H): {obs_rank} of 2")
    for label, rank in result.full_observability_ranks.items():
        print(f"observability rank of the full model measuring {label}: {rank} of 14")
    print(f"controllability rank of (A, B): {result.full_controllability_rank} of 14")
    return 0


def _cmd_mass(args: argparse.Namespace) -> int:
    from slungload.estimation.payload_mass import (
        estimate_mass,
        mass_quadratic,
        single_vehicle_mass,
        tilt_angle_rad,
    )

    two = args.attitude2 is not None or args.disturbance2 is not None
    if two and (args.attitude2 is None or args.disturbance2 is None):
        raise ParameterError("two-vehicle form needs both --attitude2 and --disturbance2")
    if two and args.vehicle == 2:
        raise ParameterError("--vehicle 2 cannot be combined with --attitude2/--disturbance2")
    base = PointMassParams(vehicle_mass_kg=args.vehicle_mass, cable_length_m=args.cable_length,
                           g_m_s2=args.g)  # fmt: skip
    check_formation_fits(Formation(gamma_bar_m=tuple(args.gamma_bar)), base.cable_length_m)

    def quadratic(vehicle: int, attitude, disturbance):
        alpha = tilt_angle_rad(*np.radians(attitude))
        return mass_quadratic(vehicle, alpha, disturbance, args.gamma_bar,
                              base.cable_length_m, base.vehicle_mass_kg, base.g_m_s2)

    quads = [quadratic(args.vehicle or 1, args.attitude, args.disturbance)]
    if two:
        quads.append(quadratic(2, args.attitude2, args.disturbance2))
        estimate = estimate_mass(quads[0], quads[1], args.rel_tol)
    else:
        estimate = single_vehicle_mass(quads[0])
    if args.json:
        out = {
            "mass_kg": estimate.mass_kg,
            "decided": estimate.decided,
            "reason": estimate.reason,
            "vehicles": [{"vehicle": q.vehicle, "a": q.a, "b": q.b, "c": q.c,
                          "roots_kg": list(q.roots), "paper_root_kg": q.paper_root}
                         for q in quads],
        }  # fmt: skip
        _require_finite({k: v for k, v in out.items() if k != "mass_kg"})
        print(json_text(out))
        return 0
    _require_finite([[q.a, q.b, q.c, *q.roots] for q in quads])
    for q in quads:
        roots = ", ".join(f"{r:.6g}" for r in q.roots) or "none (complex)"
        print(f"vehicle {q.vehicle}: a = {q.a:.6g}, b = {q.b:.6g}, c = {q.c:.6g}; "
              f"roots {roots} kg")
    if estimate.decided:
        print(f"payload mass {estimate.mass_kg:.6g} kg ({estimate.reason})")
    else:
        print(f"payload mass undecided: {estimate.reason}")
    return 0


RUN_KEYS = ("t_m_s", "t_m_window_start_s", "I_zeta_deg_s", "zeta_av_deg", "E_prop_kJ",
            "zeta_rms_error_deg", "R_measured_rad2", "peak_tension_n", "completed")


def _with_mpc(scenario, args: argparse.Namespace):
    """``scenario`` with ``--mpc-mode`` and ``--mpc-zeta-max`` applied."""
    update = {}
    if getattr(args, "mpc_zeta_max", None) is not None:
        update["mpc.zeta_max_deg"] = args.mpc_zeta_max
    if getattr(args, "mpc_mode", None) is not None:
        update["mpc.mode"] = args.mpc_mode
    return scenario.updated(update) if update else scenario


def _cmd_run(args: argparse.Namespace) -> int:
    from slungload.analysis.plots import case_figures
    from slungload.output_dir import check_dir
    from slungload.sim.plausibility import check_plausible, estimate_problem
    from slungload.sim.results import run_and_save
    from slungload.sim.scenario import load_scenario

    if args.out is not None:
        check_dir(args.out, "run", overwrite=args.overwrite)
    figures = case_figures
    if args.animate is not None:
        figures = _animated_figures(args)
    scenario = _with_mpc(_with_duration(load_scenario(args.scenario), args.duration), args)
    scenario = _with_px4_layout(scenario, args)
    check_plausible(scenario)
    choice = args.payload_controller
    if choice == "off" or args.pc == "off":
        pcs = [False]
    elif args.pc == "both":
        pcs = [False, True]
    elif choice is not None or args.pc == "on":
        pcs = [True]
    else:
        pcs = [scenario.payload_control.enabled]
    options = {"estimator": args.estimator, "engine": args.engine,
               "payload_controller": None if choice == "off" else choice}
    options |= _px4_options(args, scenario)
    runs = run_and_save(scenario, pcs, seed=args.seed,
                        pc_law=args.pc_law, out=args.out, figures=figures,
                        progress=_progress(args),
                        overwrite=args.overwrite, run_options=options)  # fmt: skip
    table = {("on" if r.payload_control else "off"): r for r in runs}
    if args.json:
        out = {"scenario": scenario.name, "pc_law": runs[-1].summary["pc_law"], "runs": {
            k: {**{key: r.indicators.to_dict()[key] for key in RUN_KEYS},
                "mass_estimate_kg": r.mass_estimate_kg,
                "mass_estimate_problem": estimate_problem(
                    r.mass_estimate_kg, scenario.estimation.mass_bounds_kg),
                "mass_estimate_sd_kg": r.mass_estimate_sd_kg, "mass_method": r.mass_method,
                **{key: r.summary[key] for key in ("mass_paper_kg", "mass_pair_kg")},
                **{key: r.summary[key] for key in ("estimator", "payload_controller", "engine",
                                                   "profile", "setpoint_generator",
                                                   "px4_unsupported")},
                **_solver_stats(r)} for k, r in table.items()}}
        print(json_text(out))
        return 0
    rows = [("t_m [s]", "t_m_s"), ("I_zeta(t_m) [deg s]", "I_zeta_deg_s"),
            ("zeta_av [deg]", "zeta_av_deg"), ("E_prop [kJ]", "E_prop_kJ"),
            ("zeta RMS error [deg]", "zeta_rms_error_deg"),
            ("R measured [rad^2]", "R_measured_rad2"), ("peak tension [N]", "peak_tension_n")]
    cols = list(table)
    first = runs[-1].summary
    print(f"scenario {scenario.name} (estimator {first['estimator']}, payload controller "
          f"{first['payload_controller']}, PC law {first['pc_law']}, {first['engine']} engine)")
    header = f"{'index':<24}" + "".join(f"{'with PC' if c == 'on' else 'without PC':>14}"
                                         for c in cols)  # fmt: skip
    print(header + (f"{'change [%]':>12}" if len(cols) == 2 else ""))
    for label, key in rows:
        vals = [table[c].indicators.to_dict()[key] for c in cols]
        line = f"{label:<24}" + "".join(f"{v:>14.4g}" if v is not None else f"{'-':>14}"
                                        for v in vals)  # fmt: skip
        if len(vals) == 2 and None not in vals and vals[0]:
            line += f"{100 * (vals[1] - vals[0]) / vals[0]:>+12.1f}"
        print(line)
    for c in cols:
        r = table[c]
        done = "completed" if r.indicators.completed else "stop criterion never met"
        problem = estimate_problem(r.mass_estimate_kg, scenario.estimation.mass_bounds_kg)
        mass = "" if r.mass_estimate_kg is None else (
            f", mass estimate {r.mass_estimate_kg:.2f} kg ({r.mass_method}"
            + ("" if r.mass_estimate_sd_kg is None else f", sd {r.mass_estimate_sd_kg:.2f} kg")
            + ")") if problem is None else f", mass estimate NOT PHYSICAL: {problem}"
        print(f"{'with PC' if c == 'on' else 'without PC'}: {done}{mass}")
        stats = _solver_stats(r).get("solver")
        if stats:
            ms = stats["solve_ms"]
            print(f"  OSQP solve: median {ms['median']:.3f} ms, p99 {ms['p99']:.3f} ms, max "
                  f"{ms['max']:.3f} ms; fallbacks to PD: {stats.get('fallbacks', 0)}")
    if args.out:
        print(f"results in {args.out}")
    return 0


def _name_list(names: list[str], shown: int = 8) -> str:
    more = len(names) - shown
    return ", ".join(names[:shown]) + (f" and {more} more" if more > 0 else "")


def _with_px4_layout(scenario, args: argparse.Namespace):
    """``scenario`` with its rotor layout from --px4-params when the file holds PX4's
    rotor geometry (CA_ROTOR_COUNT); says on stderr which parts came from where."""
    from slungload.control.px4_params import read_parameter_file
    from slungload.vehicles import px4_rotor_layout

    if getattr(args, "px4_params", None) is None:
        return scenario
    params = read_parameter_file(args.px4_params)
    if "CA_ROTOR_COUNT" not in params:
        return scenario
    _, notes = px4_rotor_layout(params, str(args.px4_params))
    preset = scenario.vehicle.preset or "the scenario's [system] (default: the paper's)"
    notes.append(f"propeller, motor, mass, inertia and hook from {preset}")
    _report("note: " + "; ".join(notes))
    return scenario.updated({"vehicle.px4_params": str(args.px4_params)})


def _px4_options(args: argparse.Namespace, scenario) -> dict:
    """run_scenario's ``profile`` and ``px4_params`` from --profile and --px4-params,
    checked now (before anything runs or is written); PX4 names given but not modelled
    are listed on stderr."""
    from slungload.control.px4_params import flight_settings, read_parameter_file

    extra = None if args.px4_params is None else read_parameter_file(args.px4_params)
    settings = flight_settings(args.profile, scenario.px4, scenario.setpoint_generator, extra)
    by_reason: dict[str, list[str]] = {}
    for name, reason in sorted(settings.ignored.items()):
        if name.startswith("CA_ROTOR") and scenario.vehicle.px4_params is not None:
            continue  # the rotor layout was built from them
        by_reason.setdefault(reason, []).append(name)
    if by_reason:
        _report("note: PX4 parameters not modelled, not applied: " + "; ".join(
            f"{_name_list(names)} ({reason})" for reason, names in by_reason.items()))
    return {"profile": args.profile, "px4_params": extra}


def _animated_figures(args: argparse.Namespace):
    """The run's figures plus its animation, written into the results directory (checked
    now, before the run: a plain file name, .gif or .mp4, ffmpeg for MP4, and --out)."""
    import os

    from slungload.analysis.animation import (
        check_animation_format,
        recording_from_series,
        render_animation,
    )
    from slungload.analysis.plots import case_figures

    name = args.animate
    if args.out is None:
        raise ParameterError(f"--animate = {name!r}: needs --out DIR (the animation is "
                             "written into the results directory)")  # fmt: skip
    if not name or os.path.basename(name) != name or name in (".", ".."):
        raise ParameterError(f"--animate = {name!r}: must be a file name (NAME.gif or "
                             "NAME.mp4) without a directory")  # fmt: skip
    check_animation_format(name, what="--animate")
    progress = _progress(args)

    def figures(runs, directory):
        case_figures(runs, directory)
        recs = [recording_from_series("on" if r.payload_control else "off", r.series,
                                      r.scenario) for r in runs]  # fmt: skip
        render_animation(recs, directory / name, fps=10, speed=1.0, progress=progress,
                         what="--animate")  # fmt: skip

    return figures


def _cmd_animate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from slungload.analysis.animation import (
        check_animation_output,
        load_recordings,
        render_animation,
    )

    out = args.out
    if out is not None:  # a bad --out costs nothing: checked before reading the runs
        check_animation_output(out, overwrite=args.overwrite)
    recs = load_recordings(args.results, args.pc)
    if out is None:
        key = "both" if len(recs) == 2 else recs[0].key
        out = str(Path(args.results) / f"animation-pc-{key}.gif")
    result = render_animation(recs, out, fps=args.fps, speed=args.speed,
                              overwrite=args.overwrite,
                              progress=_progress(args))  # fmt: skip
    if args.json:
        print(json_text(result.to_dict()))
        return 0
    print(f"wrote {result.out}: {result.frames} frames at {result.fps} frames/s "
          f"({result.speed:g}x real time), {result.bytes / 1e6:.2f} MB, rendered in "
          f"{result.render_s:.1f} s")
    return 0


def _solver_stats(result) -> dict:
    """{"solver": the payload controller's statistics summary} where it keeps one (MPC)."""
    stats = getattr(result.plugins.get("payload_controller"), "stats", None)
    return {"solver": stats.summary()} if stats is not None and result.payload_control else {}


def _cmd_tune(args: argparse.Namespace) -> int:
    from slungload.output_dir import check_file, output_file
    from slungload.sim.scenario import load_scenario
    from slungload.studies.fgdf_tuning import DEFAULT_BETAS, plot_tuning, tune_fgdf

    if args.plot is not None:
        check_file(args.plot, overwrite=args.overwrite)
    scenario = load_scenario(args.scenario)
    if scenario.estimation.payload_mass_kg is None:
        raise ParameterError(f"scenario {scenario.name!r} has no filter model "
                             "(estimation.payload_mass_kg is not set)")
    result = tune_fgdf(scenario, sorted(args.betas) if args.betas else DEFAULT_BETAS,
                       seed=args.seed)  # fmt: skip
    if args.plot is not None:
        with output_file(args.plot, overwrite=args.overwrite) as tmp:
            plot_tuning(result, tmp)
    summary = result.summary()
    if args.json:
        print(json_text(summary))
        return 0
    for key, value in summary.items():
        print(f"{key:<30} {value}")
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    from slungload.sim.scenario import load_scenario
    from slungload.studies.design import design, margins_table

    scenario = load_scenario(args.scenario)
    if scenario.estimation.payload_mass_kg is None:
        raise ParameterError(f"scenario {scenario.name!r}: estimation.payload_mass_kg is not "
                             "set (the design needs the swing model's payload mass)")
    result = design(scenario, args.target_damping, seed=args.seed)
    if args.json:
        print(json_text(result.to_dict()))
        return 0
    print(f"swing mode, PC off: damping {result.damping_off:.3f} at "
          f"{result.swing_frequency_off_rad_s:.3f} rad/s")
    print(f"designed: k_p = {result.k_p:.4g} m/(rad s^2), k_d = {result.k_d:.4g} m/(rad s): "
          f"damping {result.damping_ratio:.3f} at {result.swing_frequency_rad_s:.3f} rad/s"
          + ("" if result.target_met else " (target not reached: the best found)"))
    print(f"FGDF: R* = {result.r_star_rad2:.3g} rad^2, beta = {result.beta:.4f}")
    print("cascade margins (each loop broken at its input, inner loops closed):")
    print(margins_table(result.margins))
    print()
    print(result.fragment(), end="")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from slungload.output_dir import check_dir
    from slungload.sim.context import check_run_options
    from slungload.sim.plausibility import check_plausible
    from slungload.sim.scenario import load_scenario
    from slungload.studies.compare import CONTROLLERS, compare, controller_names

    if args.out is not None:
        check_dir(args.out, "compare", overwrite=args.overwrite)
    scenarios = [_with_mpc(_with_duration(load_scenario(s), args.duration), args)
                 for s in args.scenarios]  # fmt: skip
    for sc in scenarios:
        check_plausible(sc)
    def pc_problem(sc) -> str | None:  # the one rule run and campaign apply too
        try:
            check_run_options(sc, True, "paper", None)
        except ParameterError as exc:
            return str(exc)
        return None

    if args.controllers is None:
        controllers = (CONTROLLERS if all(pc_problem(s) is None for s in scenarios)
                       else ("off",))  # fmt: skip
    else:
        controllers = tuple(c.strip() for c in args.controllers.split(","))
        for c in controllers:
            if c not in controller_names():
                raise ParameterError(f"--controllers = {args.controllers!r}: {c!r} is not one "
                                     f"of {', '.join(controller_names())}")  # fmt: skip
        if len(set(controllers)) != len(controllers):
            raise ParameterError(f"--controllers = {args.controllers!r}: lists a controller "
                                 "twice")  # fmt: skip
        for sc in scenarios:
            problem = pc_problem(sc) if set(controllers) - {"off"} else None
            if problem is not None:
                raise ParameterError(f"--controllers = {args.controllers!r}: scenario "
                                     f"{sc.name!r}: {problem}, so only 'off' can run")
    if args.profile is not None:
        from slungload.control.px4_params import load_profile

        load_profile(args.profile)  # an unknown profile is an error before anything runs
    result = compare(scenarios, controllers, args.seeds, out=args.out,
                     overwrite=args.overwrite, estimator=args.estimator,
                     progress=_progress(args), profile=args.profile,
                     bound=args.bound or "ocp" in controllers)  # fmt: skip
    if args.json:
        print(json_text(result.to_json()))
        return 0
    print(result.markdown(), end="")
    return 0


def _cmd_bound(args: argparse.Namespace) -> int:
    from slungload.analysis.transfer_report import write_bound, write_sweep
    from slungload.control.px4_params import load_profile
    from slungload.optimal.bound import transfer_bound
    from slungload.output_dir import check_dir, results_dir
    from slungload.progress import progress_bar
    from slungload.sim.scenario import load_scenario

    if args.out is not None:
        check_dir(args.out, "bound", overwrite=args.overwrite)
    sweep, limit = [], LIMITS["--zeta-max"]
    if args.sweep is not None:
        for item in args.sweep.split(","):
            try:
                sweep.append(limit(item.strip()))
            except (ValueError, argparse.ArgumentTypeError):
                raise ParameterError(f"--sweep = {args.sweep!r}: {item.strip()!r} is not a "
                                     f"finite number in {limit.describe()}") from None
    if args.profile is not None:
        load_profile(args.profile)
    scenario = load_scenario(args.scenario)
    opts = {"profile": args.profile, "n_intervals": args.intervals}
    limits = list(dict.fromkeys([args.zeta_max, *sweep]))  # each limit solved once
    bounds = []
    with progress_bar(len(limits), f"{scenario.name}: time-optimal transfer", "solves",
                      enabled=_progress(args)) as bar:  # fmt: skip
        for z in limits:
            bar.set_postfix_str(f"zeta_max {z:g} deg")
            bounds.append(transfer_bound(scenario, z, **opts))
            bar.update(1)
    main_bound = bounds[0]
    bounds_sorted = sorted(bounds, key=lambda b: b.zeta_max_deg)
    if args.out is not None:
        with results_dir(args.out, "bound", overwrite=args.overwrite) as d:
            write_bound(main_bound, d)
            if sweep:
                write_sweep(bounds_sorted, d)
    if not main_bound.solution.success:
        _report(f"IPOPT did not converge: {main_bound.solution.status}")
    if args.json:
        out = main_bound.summary()
        if sweep:
            keys = ("zeta_max_deg", "t_star_s", "t_m_s", "floor_s", "active_constraints",
                    "exceeded_constraints", "success")
            out["sweep"] = [{k: b.summary()[k] for k in keys} for b in bounds_sorted]
        print(json_text(out))
        return 0 if main_bound.solution.success else 1
    b = main_bound
    print(f"scenario {scenario.name}: time-optimal transfer at |zeta| <= {b.zeta_max_deg:g} "
          f"deg (profile {b.problem.limits.profile}, {b.solution.method}, "
          f"{b.solution.j_nodes.shape[0]} intervals, IPOPT {b.solution.status})")
    print(f"T* = {b.t_star_s:.3f} s; counted as t_m (plus the {b.hold_s:g} s hold): "
          f"{b.t_m_s:.3f} s")
    if b.floor_s is not None:
        print(f"analytic floor 2 sqrt(D / (g tan zeta_max)) = {b.floor_s:.3f} s "
              f"(D = {b.problem.distance_m:g} m)")
    print("constraints (peak on a 10 ms re-simulation / limit; * active, ! exceeded):")
    for c in b.constraints:
        mark = "!" if c.name in b.exceeded else "*" if c.active else " "
        print(f"  {mark} {c.name:<14} {c.peak:>10.4g} / {c.limit:<10.4g} {c.unit}")
    if b.exceeded:
        one = len(b.exceeded) == 1
        _report(f"warning: on the 10 ms re-simulation {', '.join(b.exceeded)} "
                f"{'exceeds its limit' if one else 'exceed their limits'} (marked !) between "
                f"the nodes: this T* is not a bound at {'it' if one else 'them'}; more "
                "--intervals")
    for x in bounds_sorted if sweep else []:
        print(f"zeta_max {x.zeta_max_deg:>5g} deg: T* = {x.t_star_s:.3f} s"
              + ("" if x.floor_s is None else f" (floor {x.floor_s:.3f} s)"))
    if args.out:
        print(f"results in {args.out}")
    return 0 if b.solution.success else 1


def _campaign(args: argparse.Namespace) -> int:
    from slungload.studies.campaign.command import campaign_command

    return campaign_command(args)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from slungload.control.px4_params import list_profiles, load_profile
    from slungload.studies.reproduce import reproduce

    for name in [args.profile, *(args.profiles or [])]:
        if name is not None:
            load_profile(name)  # an unknown profile is an error before anything runs
    opts = {"pc_law": args.pc_law} | ({"profile": args.profile} if args.profile else {})
    profiles = list_profiles() if args.profiles is None else args.profiles
    report = reproduce(args.out, run_options=opts, overwrite=args.overwrite,
                       profiles=profiles, progress=_progress(args))  # fmt: skip
    print(report)
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from slungload.control.px4_params import load_profile
    from slungload.studies.calibrate import calibrate

    load_profile(args.base_profile)
    target = None
    if args.write_profile is not None:
        target = Path(args.write_profile)
        if target.exists() or not target.parent.is_dir():
            raise ParameterError(f"--write-profile = {args.write_profile!r}: must be a new "
                                 "file in an existing directory")  # fmt: skip
    say = None if args.json or args.quiet else (
        lambda m: print(m, file=sys.stderr, flush=True))
    cal = calibrate(maxiter=args.maxiter, popsize=args.popsize, refine_evals=args.refine,
                    sweep_points=args.sweep_points, seed=args.seed, scheduler=args.scheduler,
                    workers=args.workers, base_profile=args.base_profile,
                    predict=not args.no_predict, progress=say,
                    bar=_progress(args))  # fmt: skip
    if target is not None:
        target.write_text(cal.profile_toml(), encoding="utf-8")
    out = cal.to_json()
    if args.json:
        print(json_text(out))
        return 0
    print(f"fitted ({cal.evaluations} evaluations, {cal.runs} runs, {cal.wall_s:.0f} s): "
          + ", ".join(f"{k} = {v:g}" for k, v in cal.fitted.items()))
    print(f"RMS relative error on Table 2: {100 * cal.cost:.1f} %")
    for title, key in (("fitted (Table 2)", "residuals_fitted"),
                       ("predicted (Table 3)", "residuals_predicted")):
        if out[key] and any(r["ours"] is not None for r in out[key]) or key == "residuals_fitted":
            print(title)
            for r in out[key]:
                ours = "-" if r["ours"] is None else f"{r['ours']:.1f}"
                err = "-" if r["rel_error_pct"] is None else f"{r['rel_error_pct']:+.1f} %"
                print(f"  {r['figure']:<24} paper {r['paper']:>8.2f}  ours {ours:>8}  {err}")
    print("PC reductions (ours vs paper, pp)")
    for r in out["reductions"]:
        if r["ours_pct"] is not None:
            print(f"  {r['figure']:<30} {r['ours_pct']:+6.1f} vs {r['paper_pct']:+6.1f} "
                  f"({r['difference_pp']:+.1f} pp)")
    if target is not None:
        print(f"profile written to {target}")
    return 0


def _cmd_model(args: argparse.Namespace) -> int:
    from slungload.model.export import export_model

    for path in export_model(args.format, args.out, overwrite=args.overwrite):
        print(path)
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from slungload.onboard.export import KIND, export_onboard
    from slungload.output_dir import check_dir
    from slungload.sim.scenario import load_scenario

    check_dir(args.out, KIND, overwrite=args.overwrite)
    scenario = _with_duration(load_scenario(args.scenario), args.duration)
    if args.payload_controller is not None:
        scenario = scenario.updated({"payload_control.controller": args.payload_controller})
    result = export_onboard(scenario, args.out, overwrite=args.overwrite)
    if args.json:
        print(json_text({"directory": str(result.directory), "files": result.files,
                         "tested": result.tested, "reason": result.reason,
                         "figures": result.figures}))  # fmt: skip
        return 0
    print(f"on-board C of scenario {scenario.name} in {args.out}: "
          f"{', '.join(result.files)}")
    for precision, b in result.figures.get("builds", {}).items():
        worst = max(e["max_abs_error"] for e in b["replay"].values())
        nans = sum(e["nan_mismatches"] for e in b["replay"].values())
        print(f"{precision}: replay max abs error {worst:.3g} (NaN mismatches {nans}), "
              f"{b['ns_per_step']:.0f} ns/step, stack {b['stack_bytes']} B, text "
              f"{b['text_bytes']} B, state {b['state_bytes']} B, heap symbols "
              f"{len(b['heap_symbols'])}")  # fmt: skip
        if "ns_per_solve_step" in b:
            print(f"{precision}: {b['ns_per_solve_step']:.0f} ns per solve tick, "
                  f"{b['ns_per_other_step']:.0f} ns between, largest "
                  f"{b['max_ns_per_step']:.0f} ns; QP solver's static workspace "
                  f"{b['solver_static_bytes']} B")  # fmt: skip
    return 0


def _with_duration(scenario, duration_s: float | None):
    """``scenario`` with ``--duration`` applied, through the scenario's own checks."""
    if duration_s is None:
        return scenario
    try:
        return scenario.updated({"duration_s": duration_s})
    except ParameterError as exc:
        raise ParameterError(f"--duration = {duration_s:g} (scenario {scenario.name!r}): "
                             f"{exc}") from None  # fmt: skip


def _require_finite(values) -> None:
    """Raise unless every number in ``values`` (nested lists and dicts) is finite."""
    def finite(v) -> bool:
        if isinstance(v, dict):
            return all(finite(x) for x in v.values())
        if isinstance(v, list | tuple):
            return all(finite(x) for x in v)
        return not isinstance(v, float) or math.isfinite(v)

    if not finite(values):
        raise ParameterError("the result is not finite for these inputs (outside the "
                             "model's numeric range)")


def _progress(args: argparse.Namespace) -> bool:
    """Whether to show a progress bar: stderr is a terminal, and no --json or --quiet."""
    return (sys.stderr.isatty() and not getattr(args, "json", False)
            and not getattr(args, "quiet", False))


def _report(message: str) -> None:
    print(f"slungload: {one_line(message)}", file=sys.stderr)


def _failure(exc: Exception) -> tuple[str, int]:
    """The one line and the exit status for an exception a command raised."""
    from pydantic import ValidationError

    from slungload.inputs import InputFileError
    from slungload.model.simulator import SimulationDiverged
    from slungload.model.trim import TrimError

    if isinstance(exc, ParameterError | ValidationError | InputFileError):
        return f"error: {exc}", 2
    if isinstance(exc, TrimError):  # the scenario asks for a hover that cannot be held
        return f"error: the scenario cannot start: {exc}", 2
    if isinstance(exc, SimulationDiverged):
        return f"simulation diverged: {exc}", 1
    if isinstance(exc, OSError):
        where = f": {exc.filename}" if exc.filename else ""
        return f"error: {exc.strerror or exc}{where}", 1
    return f"error: {type(exc).__name__}: {exc}", 1  # a failed run: a line, not a traceback


def main(argv: Sequence[str] | None = None, *, _guard=None, _exiting: bool = False) -> int:
    """Run the command line: exit 0 on success, 1 for a run that failed, 2 for bad input,
    130 when interrupted; every failure is one line on stderr, never a traceback
    (``SLUNGLOAD_DEBUG=1``: a failure re-raises, with its traceback). Ctrl-C at any
    moment is one line and 130, with whatever the command committed rolled back
    (:mod:`slungload.interrupts`)."""
    from slungload.interrupts import finish, install

    guard = _guard or install()
    try:
        code = _run_command(argv)
    except KeyboardInterrupt as exc:
        guard.disarm()
        _report(f"interrupted{f': {exc}' if str(exc) else ''}")
        code = 130
    return finish(guard, code, _report, exiting=_exiting)


def _run_command(argv: Sequence[str] | None) -> int:
    """Parse ``argv`` and run the command; failures become their one line and status."""
    import os

    from slungload.interrupts import current

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already reported in one line
        return exc.code if isinstance(exc.code, int) else 2
    commands = {"linearize": _cmd_linearize, "mass": _cmd_mass, "model": _cmd_model,
                "run": _cmd_run, "reproduce": _cmd_reproduce, "tune-fgdf": _cmd_tune,
                "compare": _cmd_compare, "campaign": _campaign, "export": _cmd_export,
                "calibrate": _cmd_calibrate, "design": _cmd_design,
                "animate": _cmd_animate, "bound": _cmd_bound}
    debug = os.environ.get("SLUNGLOAD_DEBUG", "") == "1"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            code = commands[args.command](args)
        except KeyboardInterrupt:
            raise
        except BrokenPipeError:  # output piped into e.g. `head`
            sys.stderr.close()
            return 0
        except Exception as exc:
            guard = current()
            if guard is not None and guard.count:  # an interrupt turned into an error
                raise KeyboardInterrupt from None
            if debug:
                raise
            message, code = _failure(exc)
            _report(message)
            return code
    for w in caught:  # only after success: a failure is its one line
        _report(f"warning: {w.message}")
    return code


if __name__ == "__main__":
    from slungload.interrupts import exit_now, install

    exit_now(main(_guard=install(), _exiting=True))
