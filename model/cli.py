"""Command line: ``python -m model predict|fit ...`` (also the ``flume-model`` console script).

A thin parser over :func:`model.predict` and :func:`model.fit_trajectories`.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from model.closures import CLOSURES, ModelParameters
from model.intruder.equations import METHODS, SOLVERS

__all__ = ["build_parser", "main"]

log = logging.getLogger(__name__)

EPILOG = """\
Units: lengths in mm on the command line, SI inside. Coordinates as in the run directory: x_mm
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
    s.add_argument(
        "--method",
        choices=METHODS,
        default="auto",
        help="auto: slow-manifold quadrature where St is tiny, implicit ODE solver "
        "near the bed line; full: implicit solver all the way; slow: reduced "
        "ODE all the way [default: auto]",
    )
    s.add_argument(
        "--solver",
        choices=SOLVERS,
        default="LSODA",
        help="SciPy implicit scheme for the full equations [default: LSODA]",
    )
    s.add_argument(
        "--rtol",
        type=float,
        default=1e-6,
        help="relative tolerance [-] of quadrature and solver (default 1e-6)",
    )
    s.add_argument(
        "--eps-switch",
        type=float,
        default=1e-2,
        help="slow-manifold error indicator St*w/lambda [-] above which auto uses the "
        "full equations (default 1e-2)",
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
        choices=("measured", "fit"),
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


def _solver_options(args) -> dict:
    return {
        "method": args.method,
        "solver": args.solver,
        "rtol": args.rtol,
        "eps_switch": args.eps_switch,
    }


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m model",
        description="Lagrangian model of a large intruder rising in a sheared bed (thesis II.1, "
        "IV.7.3): prediction against a measured run, and fit of the drift beta.",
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
    return parser


def _out_dir(args, default_run: str):
    from flume.rundir import RunDir

    return RunDir(args.out if args.out else Path(default_run) / "model")


def _measured_slope(run_dir: Path, track: pd.DataFrame | None) -> float | None:
    """tan_alpha of summary.json, else a least-squares slope of the rise (depth > 0)."""
    summary = run_dir / "summary.json"
    if summary.is_file():
        v = json.loads(summary.read_text()).get("tan_alpha")
        if v is not None and np.isfinite(v):
            return float(v)
    if track is None:
        return None
    from flume.stats import fit_rise_slope

    above = np.flatnonzero(track["depth_mm"].to_numpy() <= 0)  # rise: until the bed line
    rise = track.iloc[: above[0]] if above.size else track
    try:
        return fit_rise_slope(rise["x_mm"], rise["z_mm"]).tan_alpha
    except ValueError:
        return None


def _load(run: str, args, need_intruder: bool):
    from model.intruder.inputs import ExponentialProfile, load_run  # noqa: F401

    inputs = load_run(run, config=args.config, need_intruder=need_intruder)
    if args.profile == "fit":
        inputs = replace(inputs, profile=inputs.profile.fit)
    return inputs


def _predict_command(args) -> int:
    from model.intruder.equations import predict
    from model.intruder.fit import predict_for, trajectory_data_from_run
    from model.intruder.inputs import initial_position, load_run
    from model.intruder.plots import plot_trajectory_zt, plot_trajectory_zx

    out = _out_dir(args, args.run)
    outputs = [
        "prediction.csv",
        "prediction.json",
        "figures/model_z_x.png",
        "figures/model_z_t.png",
    ]
    out.check_writable(outputs, force=args.force)
    inputs = _load(args.run, args, need_intruder=args.depth0_mm is None)
    params, opts = _params(args), _solver_options(args)
    tic = time.perf_counter()
    if args.depth0_mm is None:
        data = trajectory_data_from_run(inputs, n_start=args.n_start)
        pred = predict_for(data, closure=args.closure, beta=args.beta, params=params, **opts)
        start = {"source": "measured", **data.start(), "n_start": args.n_start}
    else:
        g, fl = inputs.experiment.grains, inputs.experiment.fluid
        x0 = initial_position(inputs.intruder)["x_mm"] if inputs.intruder is not None else 0.0
        pred = predict(
            inputs.profile,
            depth0_m=args.depth0_mm * 1e-3,
            d_s_m=g.d_s_m,
            d_l_m=g.d_l_m,
            rho_p=g.rho_p,
            rho_f=fl.rho_f,
            phi_max=g.phi_max,
            closure=args.closure,
            beta=args.beta,
            params=params,
            x0_m=x0 * 1e-3,
            z_bed_m=inputs.z_bed_mm * 1e-3,
            **opts,
        )
        start = {"source": "--depth0-mm", "depth_mm": args.depth0_mm, "x_mm": x0}
    elapsed = time.perf_counter() - tic
    measured, rises, slopes = [], [], []
    for run in [args.run, *args.compare]:
        try:
            other = inputs if run == args.run else load_run(run, config=args.config)
        except (FileNotFoundError, ValueError) as exc:
            log.warning("%s: not drawn (%s)", run, exc)
            continue
        if other.intruder is not None:
            t0 = initial_position(other.intruder, args.n_start)["t_s"]
            tr = other.intruder[other.intruder["t_s"] >= t0]
            measured.append((Path(run).name, tr))
            above = np.flatnonzero(tr["depth_mm"].to_numpy() <= 0)
            rises.append((Path(run).name, tr.iloc[: above[0] + 1] if above.size else tr))
            s = _measured_slope(Path(run), other.intruder)
            if s is not None:
                slopes.append(s)
    mean_slope = (
        args.mean_slope
        if args.mean_slope is not None
        else (float(np.mean(slopes)) if slopes else None)
    )
    x0, z0 = float(pred.trajectory["x_mm"].iloc[0]), float(pred.trajectory["z_mm"].iloc[0])
    label = f"{args.closure}, beta={args.beta:g}"
    plot_trajectory_zx(
        [(label, pred)],
        measured,
        z_bed_mm=inputs.z_bed_mm,
        mean_slope=mean_slope,
        slope_origin_mm=(x0, z0),
        path_without_suffix=out.figures_dir / "model_z_x",
    )
    plot_trajectory_zt(
        [(label, pred)],
        measured,
        z_bed_mm=inputs.z_bed_mm,
        path_without_suffix=out.figures_dir / "model_z_t",
    )
    out.write_csv("prediction.csv", pred.trajectory)
    info = pred.summary()
    info["inputs"] = {
        "run": str(Path(args.run).resolve()),
        "experiment_file": str(inputs.experiment_file),
        "profile": args.profile,
        "start": start,
        "measured_slopes_dz_dx": slopes,
        "mean_measured_slope_dz_dx": mean_slope,
    }
    info["prediction_wall_time_s"] = elapsed
    out.write_json("prediction.json", info)
    print(
        f"{args.closure} beta={args.beta:g}: slope dz/dx = {pred.slope:.4g}, duration "
        f"{pred.duration_s:.4g} s ({pred.solver['method_used']}, {elapsed * 1e3:.1f} ms)"
        + (f"; mean measured slope {mean_slope:.4g}" if mean_slope is not None else "")
    )
    for w in pred.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"wrote {out.path}")
    return 0


def _fit_command(args) -> int:
    from model.intruder.fit import fit_trajectories, trajectory_data_from_run
    from model.intruder.plots import plot_trajectory_zt, plot_trajectory_zx

    out = _out_dir(args, args.runs[0])
    out.check_writable(["fit.json", "figures/fit_z_x.png", "figures/fit_z_t.png"], force=args.force)
    data = [trajectory_data_from_run(_load(r, args, True), n_start=args.n_start) for r in args.runs]
    params = _params(args)
    res = fit_trajectories(
        data,
        closure=args.closure,
        fit_sr0=args.fit == "sr0",
        beta0=args.beta0,
        params=params,
        n_bootstrap=args.bootstrap,
        seed=args.seed,
        progress=True,
        **_solver_options(args),
    )
    info = res.summary()
    info["runs"] = [str(Path(r).resolve()) for r in args.runs]
    info["constants"] = params.to_dict()
    out.write_json("fit.json", info)
    preds = [(f"model {Path(r).name}", p) for r, p in zip(args.runs, res.predictions)]
    meas = [(Path(d.name).name, d.track) for d in data]
    plot_trajectory_zx(
        preds, meas, z_bed_mm=data[0].z_bed_mm, path_without_suffix=out.figures_dir / "fit_z_x"
    )
    plot_trajectory_zt(
        preds, meas, z_bed_mm=data[0].z_bed_mm, path_without_suffix=out.figures_dir / "fit_z_t"
    )
    text = ", ".join(f"{k} = {v:.4g} ± {res.stderr[k]:.2g}" for k, v in res.estimates.items())
    print(
        f"{args.closure}: {text} ({res.uncertainty_method}; rms residual "
        f"{res.rms_residual_mm:.3g} mm over {res.n_points} points, {res.n_runs} run(s))"
    )
    print(f"wrote {out.path}")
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
