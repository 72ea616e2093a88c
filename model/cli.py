"""Command line: ``python -m model predict|fit|continuum|continuum-sweep ...`` (also the
``flume-model`` console script).

A thin parser over :func:`model.intruder.predict_run` and :func:`model.intruder.fit_runs`; the
continuum sub-commands are registered by :mod:`model.continuum.cli`.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from flume.rundir import read_json
from model.closures import CLOSURES, ModelParameters
from model.continuum.cli import add_cli as add_continuum_cli
from model.intruder.equations import METHODS, SOLVERS, SolverOptions
from model.intruder.inputs import PROFILES
from model.intruder.run import fit_runs, predict_run
from model.population.cli import add_cli as add_population_cli

__all__ = ["build_parser", "main"]

log = logging.getLogger(__name__)

EPILOG = """\
Intruder model (predict, fit). Units: lengths in mm on the command line, SI inside. Coordinates as in the run directory: x_mm
streamwise (positive downstream), z_mm upward, depth_mm = h_b - z (positive into the bed).
The equations are the thesis' IV.6-IV.7 (beta = 0) and IV.10-IV.11 (drift beta), in units of
d_l, sqrt(g d_l), sqrt(d_l/g), rho_p g d_l; see `python -m model predict --help`.
"""


def _add_model_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("model")
    g.add_argument(
        "--closure",
        choices=CLOSURES,
        default="rousseau",
        help="lift/drag closure: guillard (F_l = 1 - exp(-70 (mu - mu_s)), c = 3) or "
        "rousseau (F_l = F_0 c p~, c = 31; thesis IV.9) [default: rousseau]",
    )
    d = ModelParameters()
    g.add_argument(
        "--sr0",
        type=float,
        default=d.S_r0,
        metavar="S_R0",
        help=f"rousseau: advection prefactor S_r0 [-] (default {d.S_r0})",
    )
    g.add_argument(
        "--c",
        type=float,
        default=None,
        metavar="C",
        help="granular drag coefficient c [-] (default 3 for guillard, 31 for rousseau)",
    )
    g.add_argument(
        "--C0",
        type=float,
        default=d.C_0,
        metavar="C_0",
        help=f"rousseau: constant C_0 [-] (default {d.C_0}, thesis III.23)",
    )
    g.add_argument(
        "--C0-mode",
        choices=("constant", "local"),
        default=d.C_0_mode,
        help="rousseau: C_0 constant, or computed locally as sqrt(p~) I_l^0.15 / mu "
        "(thesis IV.9) [default: constant]",
    )
    g.add_argument("--mu-s", type=float, default=d.mu_s, help=f"mu(I): mu_s [-] (default {d.mu_s})")
    g.add_argument("--mu-2", type=float, default=d.mu_2, help=f"mu(I): mu_2 [-] (default {d.mu_2})")
    g.add_argument("--I0", type=float, default=d.I_0, help=f"mu(I): I_0 [-] (default {d.I_0})")
    s = p.add_argument_group("solver")
    o = SolverOptions()
    s.add_argument(
        "--method",
        choices=METHODS,
        default=o.method,
        help="auto: slow-manifold quadrature where St is tiny, implicit ODE solver "
        "near the bed line; full: implicit solver all the way; slow: reduced "
        "ODE all the way [default: auto]",
    )
    s.add_argument(
        "--solver",
        choices=SOLVERS,
        default=o.solver,
        help=f"SciPy implicit scheme for the full equations [default: {o.solver}]",
    )
    s.add_argument(
        "--rtol",
        type=float,
        default=o.rtol,
        help=f"relative tolerance [-] of quadrature and solver (default {o.rtol:g})",
    )
    s.add_argument(
        "--eps-switch",
        type=float,
        default=o.eps_switch,
        help="slow-manifold error indicator St*w/lambda [-] above which auto uses the "
        f"full equations (default {o.eps_switch:g})",
    )
    s.add_argument(
        "--n-start",
        type=int,
        default=5,
        help="the measured start is the median of the first N detections (default 5)",
    )
    i = p.add_argument_group("inputs and outputs")
    i.add_argument(
        "--config",
        metavar="EXPERIMENT.toml",
        help="experiment file to use instead of the one recorded in RUN/settings.json",
    )
    i.add_argument(
        "--profile",
        choices=PROFILES,
        default="measured",
        help="bed velocity: the measured profile (log-linear interpolation) or its "
        "fitted exponential [default: measured]",
    )
    i.add_argument("--force", action="store_true", help="overwrite existing outputs in --out")


def _params(args) -> ModelParameters:
    kw = {
        "S_r0": args.sr0,
        "C_0": args.C0,
        "C_0_mode": args.C0_mode,
        "mu_s": args.mu_s,
        "mu_2": args.mu_2,
        "I_0": args.I0,
    }
    if args.c is not None:
        kw["c_guillard" if args.closure == "guillard" else "c_rousseau"] = args.c
    return ModelParameters(**kw)


def _run_options(args) -> dict:
    """The keyword arguments of predict_run and fit_runs that come from _add_model_options."""
    return {
        "closure": args.closure,
        "params": _params(args),
        "out_dir": args.out,
        "force": args.force,
        "profile": args.profile,
        "config": args.config,
        "n_start": args.n_start,
        "options": SolverOptions(
            method=args.method, solver=args.solver, rtol=args.rtol, eps_switch=args.eps_switch
        ),
    }


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m model",
        description="Models of size segregation in bedload. predict, fit: the Lagrangian model of "
        "a large intruder rising in a sheared bed (thesis II.1, IV.7.3), predicted against a "
        "measured run, and the fit of its drift beta. continuum, continuum-sweep: the continuum "
        "models of a layer of small grains (thesis chapter III).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="more log output (-vv: debug and tracebacks)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "predict",
        help="predict the trajectory from a run's measured start (or --depth0-mm)",
        description="Writes prediction.csv (t_s, x_mm, z_mm, u_m_s, w_m_s, St, F_l, ...), "
        "prediction.json (parameters, solver statistics, slope, duration, warnings) "
        "and figures/model_z_x, figures/model_z_t (PNG + PDF) into --out.",
    )
    p.add_argument(
        "run",
        metavar="RUN",
        help="run directory (velocity_profile.csv, intruder.csv, settings.json)",
    )
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default RUN/model)")
    p.add_argument(
        "--beta",
        type=float,
        default=0.0,
        help="streamwise drift beta [-] of IV.10 (0: IV.6; thesis fit 0.9) [default 0]",
    )
    p.add_argument(
        "--depth0-mm",
        type=float,
        default=None,
        help="start at this depth below the bed line [mm] instead of the measured "
        "start (then only velocity_profile.csv is needed)",
    )
    p.add_argument(
        "--compare",
        nargs="*",
        default=[],
        metavar="RUN2",
        help="other repetitions to draw in the figures (and to average the slope)",
    )
    p.add_argument(
        "--mean-slope",
        type=float,
        default=None,
        help="campaign mean slope tan(alpha) [-] to draw (default: mean of the runs' "
        "summary.json tan_alpha, else of their fitted rise slopes)",
    )
    _add_model_options(p)
    p.set_defaults(func=_predict_command)

    f = sub.add_parser(
        "fit",
        help="fit beta (and S_r0) by least squares on measured trajectories",
        description="Least squares on z(x) of one or several repetitions (plus z(t) with "
        "--fit sr0, since z(x) alone only fixes S_r0/(1-beta)). Uncertainty: "
        "bootstrap over repetitions (>= 3 runs), else the Jacobian inflated for the "
        "residuals' autocorrelation. Writes fit.json and figures/fit_z_x, fit_z_t.",
    )
    f.add_argument("runs", nargs="+", metavar="RUN", help="run directories (repetitions)")
    f.add_argument(
        "--out", metavar="DIR", default=None, help="output folder (default FIRST_RUN/model)"
    )
    f.add_argument(
        "--fit",
        choices=("beta", "sr0"),
        default="beta",
        help="beta: fit beta only; sr0: fit beta and S_r0 [default: beta]",
    )
    f.add_argument("--beta0", type=float, default=0.5, help="starting beta [-] (default 0.5)")
    f.add_argument(
        "--bootstrap",
        type=int,
        default=100,
        help="bootstrap resamples over repetitions (used with >= 3 runs; 0: none)",
    )
    f.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    _add_model_options(f)
    f.set_defaults(func=_fit_command)
    add_continuum_cli(sub)  # continuum, continuum-sweep (model/continuum/cli.py)
    add_population_cli(sub)  # population (model/population/cli.py)
    return parser


def _predict_command(args) -> int:
    pred = predict_run(
        args.run,
        beta=args.beta,
        depth0_mm=args.depth0_mm,
        compare=args.compare,
        mean_slope=args.mean_slope,
        **_run_options(args),
    )
    out = Path(args.out) if args.out else Path(args.run) / "model"
    info = read_json(out / "prediction.json")
    mean_slope = info["inputs"]["mean_measured_slope_dz_dx"]
    print(
        f"{args.closure} beta={args.beta:g}: slope dz/dx = {pred.slope:.4g}, duration "
        f"{pred.duration_s:.4g} s ({pred.solver['method_used']}, "
        f"{info['prediction_wall_time_s'] * 1e3:.1f} ms)"
        + (f"; mean measured slope {mean_slope:.4g}" if mean_slope is not None else "")
    )
    for w in pred.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {out.expanduser().resolve()}")
    return 0


def _fit_command(args) -> int:
    res = fit_runs(
        args.runs,
        fit_sr0=args.fit == "sr0",
        beta0=args.beta0,
        n_bootstrap=args.bootstrap,
        seed=args.seed,
        progress=True,
        **_run_options(args),
    )
    out = Path(args.out) if args.out else Path(args.runs[0]) / "model"
    text = ", ".join(f"{k} = {v:.4g} ± {res.stderr[k]:.2g}" for k, v in res.estimates.items())
    print(
        f"{args.closure}: {text} ({res.uncertainty_method}; rms residual "
        f"{res.rms_residual_mm:.3g} mm over {res.n_points} points, {res.n_runs} run(s))"
    )
    print(f"wrote {out.expanduser().resolve()}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 success, 2 error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError, RuntimeError) as exc:
        if args.verbose >= 2:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
