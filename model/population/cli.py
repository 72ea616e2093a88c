"""The population commands: ``python -m model continuum --from-run RUN [RUN ...]`` and
``python -m model population CAMPAIGN_DIR --closure NAME --out DIR``.

:func:`population_from_runs` (``continuum --from-run``): the flume bed of the runs (averaged,
with spread), a dilute population of large grains at their measured initial depths (release),
either continuum solver, and the intruder model from the mean depth on the same bed.

:func:`population_against_campaign` (``population``): the same on the finished repetitions of a
campaign, started from their depths at the alignment origin (end of the plateau, or release),
against the repetitions' mean z(t) and spread.

Outputs (atomic; nothing overwritten without ``force``): ``flume_bed.csv`` (per depth, mm and SI
beside the dimensionless z~, gdot~, p~, tau~; ``source`` says where the fit filled a depth),
``population.csv`` (t_s and t~, mean elevation and spread in mm and d_l, masses),
``population_profiles.csv`` (phi^l(z) at 21 times), ``coefficients.csv`` (S_r, D and w_l [m/s],
D [m^2/s] in the dilute limit), ``intruder.csv`` (the intruder model), ``summary.json`` (written
last), figures ``flume_bed``, ``population_map``, ``population_z_t``; the campaign adds
``repetitions.csv`` (each repetition aligned), ``curves.csv`` (the three curves on one time grid)
and ``figures/population_vs_campaign`` instead of ``population_z_t``.
"""

from __future__ import annotations

import argparse
import logging
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from flume.campaign.discovery import parse_name
from flume.rundir import RunDir, package_versions
from model.continuum import SOLVERS
from model.continuum.advection_diffusion import RECONSTRUCTIONS
from model.continuum.flume_bed import FlumeBed, flume_bed
from model.continuum.multiphase import multiphase_options
from model.population.campaign import (
    ALIGNMENTS,
    Repetition,
    finished_runs,
    mean_curve,
    read_repetition,
)
from model.population.population import (
    CONSTANTS,
    POPULATION_CLOSURES,
    PopulationResult,
    PopulationStart,
    intruder_curve,
    reach_time,
    run_population,
)

__all__ = [
    "CAMPAIGN_OUTPUTS",
    "FROM_RUN_OUTPUTS",
    "add_cli",
    "add_population_options",
    "default_width_mm",
    "from_run_command",
    "population_against_campaign",
    "population_from_runs",
    "population_options",
    "select_configuration",
]

log = logging.getLogger(__name__)

_COMMON = (
    "flume_bed.csv",
    "population.csv",
    "population_profiles.csv",
    "coefficients.csv",
    "intruder.csv",
    "summary.json",
)
FROM_RUN_OUTPUTS = (
    *_COMMON,
    "figures/flume_bed.png",
    "figures/population_map.png",
    "figures/population_z_t.png",
)
CAMPAIGN_OUTPUTS = (
    *_COMMON,
    "repetitions.csv",
    "curves.csv",
    "figures/flume_bed.png",
    "figures/population_map.png",
    "figures/population_vs_campaign.png",
)


def default_width_mm(bed: FlumeBed) -> float:
    """Each Gaussian's width: the runs' plateau jitter if wider, else lambda/5 (module doc of
    :mod:`model.population.population`) [mm]."""
    jitter = [r.start_width_mm for r in bed.runs if math.isfinite(r.start_width_mm)]
    return float(max([bed.fit.lambda_m * 1e3 / 5.0, *jitter]))


def _population_kwargs(options: dict[str, Any]) -> dict[str, Any]:
    keys = (
        "closure",
        "solver",
        "constants",
        "n_cells",
        "t_end_s",
        "diffusion_factor",
        "reconstruction",
        "rtol",
        "atol",
        "reach_tol_mm",
        "multiphase",
        "progress",
    )
    return {k: options[k] for k in keys if k in options}


def _write_common(out: RunDir, bed: FlumeBed, res: PopulationResult, pred) -> None:
    out.write_csv("flume_bed.csv", bed.table)
    out.write_csv("population.csv", res.statistics_table())
    out.write_csv("population_profiles.csv", res.profiles_table())
    out.write_csv("coefficients.csv", res.coefficients_table())
    tr = pred.trajectory.assign(elevation_mm=-pred.trajectory["depth_mm"])
    out.write_csv("intruder.csv", tr)


def _intruder_summary(pred, tol_mm: float) -> dict[str, Any]:
    tr = pred.trajectory
    return {
        "start_depth_mm": float(tr["depth_mm"].iloc[0]),
        "duration_s": pred.duration_s,
        "reached_bed_line": pred.reached_bed_line,
        "t_reach_s": reach_time(tr["t_s"], -tr["depth_mm"], tol_mm),
        "parameters": pred.parameters,
        "warnings": pred.warnings,
    }


def _run(bed: FlumeBed, depths: Sequence[float], options: dict[str, Any]):
    """The start, the population and the intruder model (from the mean depth) on ``bed``."""
    width = options.get("start_width_mm") or default_width_mm(bed)
    start = PopulationStart(tuple(depths), width, options.get("phi_l_peak", 0.01))
    kw = _population_kwargs(options)
    mp = bed.model_parameters()
    pred = intruder_curve(
        bed, start.mean_depth_mm, closure=kw.get("closure", "rousseau"), params=mp
    )
    if kw.get("t_end_s") is None:
        # long enough to see the model's intruder arrive, and the repetitions' whole span (else
        # run_population's own default: three dilute travel times)
        spans = [options.get("t_min_s", 0.0)]
        if pred.reached_bed_line:
            spans.append(1.5 * pred.duration_s)
        kw["t_end_s"] = max(spans) if max(spans) > 0 else None
    return run_population(bed, start, model_params=mp, **kw), pred


def _finish(
    out: RunDir,
    bed: FlumeBed,
    res: PopulationResult,
    pred,
    tic: float,
    head: dict[str, Any],
    figures: bool,
    zt_name: str,
    zt: dict[str, Any],
) -> dict[str, Any]:
    """Draw the figures and write summary.json (last): ``head`` then the common keys."""
    if figures:
        from model.population import plots  # lazy: matplotlib only when figures are drawn

        plots.plot_flume_bed(bed, out.figures_dir / "flume_bed")
        plots.plot_population_map(res, out.figures_dir / "population_map")
        plots.plot_population_zt(res, out.figures_dir / zt_name, **zt)
    summary = {
        **head,
        "population": res.summary,
        "intruder_model": _intruder_summary(pred, res.summary["reach_tol_mm"]),
        "flume_bed": bed.describe(),
        "config": res.config.to_dict() | {"rheology": "flume_bed.csv (tables)"},
        "constants": res.params.to_dict(),
        "total_wall_s": time.perf_counter() - tic,
        "versions": package_versions(),
    }
    out.write_json("summary.json", summary)
    return summary


def population_from_runs(
    run_dirs: Sequence[str | Path],
    out_dir: str | Path,
    *,
    force: bool = False,
    figures: bool = True,
    bed_height_mm: float | None = None,
    **options: Any,
) -> dict[str, Any]:
    """``continuum --from-run``: the flume bed of the runs, the population, the intruder model.

    Parameters
    ----------
    run_dirs : sequence of paths
        Run directories (one, or repetitions of one configuration).
    out_dir : path
    force, figures : bool
        Overwrite existing outputs; draw the figures.
    bed_height_mm : float, optional
        Modelled bed height [mm] (default from the lines or the profile, see
        :mod:`model.continuum.flume_bed`).
    **options
        ``closure, solver, constants, n_cells, t_end_s, diffusion_factor, reconstruction, rtol,
        atol, reach_tol_mm, multiphase, progress`` of :func:`run_population`, ``phi_l_peak``,
        ``start_width_mm``.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    out = RunDir(out_dir)
    out.check_writable(FROM_RUN_OUTPUTS if figures else FROM_RUN_OUTPUTS[:6], force=force)
    tic = time.perf_counter()
    bed = flume_bed(list(run_dirs), bed_height_mm=bed_height_mm)
    depths = [r.initial_depth_mm for r in bed.runs]
    missing = [str(r.run_dir) for r, d in zip(bed.runs, depths) if not math.isfinite(d)]
    if missing:
        raise ValueError(
            f"{missing[0]}/summary.json: no initial_depth_mm (run the stats stage); the "
            "population starts at the runs' measured initial depths"
        )
    res, pred = _run(bed, depths, options)
    reps = []
    for r in bed.runs:
        try:
            reps.append(read_repetition(r.run_dir, "release"))
        except (OSError, ValueError) as exc:
            log.warning("%s: measured rise not drawn (%s)", r.run_dir, exc)
    _write_common(out, bed, res, pred)
    head = {
        "command": "continuum --from-run",
        "measured": [
            {"run": str(r.run_dir), "t_end_s": r.t_end_s, "reached_bed_line": r.reached_bed_line}
            for r in reps
        ],
    }
    zt = {"intruder": pred, "repetitions": reps, "align": "release"}
    return _finish(out, bed, res, pred, tic, head, figures, "population_z_t", zt)


def _configuration_of(run: Path) -> str:
    try:
        return parse_name(run.name)[0]
    except ValueError:  # a name without -repN: the run is its own configuration
        return run.name


def select_configuration(runs: list[Path], configuration: str | None) -> list[Path]:
    """The runs of one configuration (by their names, ``Sh2W2r2.5-rep3``).

    Raises
    ------
    ValueError
        Several configurations and none chosen, or the chosen one absent, listing them.
    """
    by = {}
    for r in runs:
        by.setdefault(_configuration_of(r), []).append(r)
    if configuration is None:
        if len(by) > 1:
            raise ValueError(
                f"{runs[0].parent}: the finished repetitions belong to {len(by)} configurations "
                f"({', '.join(sorted(by))}); choose one with --configuration"
            )
        return runs
    if configuration not in by:
        raise ValueError(
            f"{runs[0].parent}: no finished repetition of configuration {configuration!r}; "
            f"found {', '.join(sorted(by))}"
        )
    return by[configuration]


def population_against_campaign(
    campaign_dir: str | Path,
    out_dir: str | Path,
    *,
    align: str = "plateau-end",
    configuration: str | None = None,
    force: bool = False,
    figures: bool = True,
    bed_height_mm: float | None = None,
    **options: Any,
) -> dict[str, Any]:
    """``population``: the campaign's repetitions against the population and the intruder model.

    Parameters
    ----------
    campaign_dir : path
        Output folder of ``python -m flume campaign`` (``runs/<name>/``).
    out_dir : path
    align : {"plateau-end", "release"}
        Origin of every time axis (see :mod:`model.population.campaign`).
    configuration : str, optional
        The configuration to use (``Sh2W2r2.5`` of ``Sh2W2r2.5-rep3``); needed when the campaign
        holds several.
    force, figures, bed_height_mm, **options
        As :func:`population_from_runs`.

    Raises
    ------
    FileNotFoundError, ValueError
        No campaign folder or ``runs/``, no finished repetition, or none with the alignment
        origin, naming the folder or file.
    """
    if align not in ALIGNMENTS:
        raise ValueError(f"align = {align!r}; expected one of {', '.join(ALIGNMENTS)}")
    out = RunDir(out_dir)
    out.check_writable(CAMPAIGN_OUTPUTS if figures else CAMPAIGN_OUTPUTS[:8], force=force)
    tic = time.perf_counter()
    runs = select_configuration(finished_runs(campaign_dir), configuration)
    reps: list[Repetition] = []
    skipped: list[dict[str, str]] = []
    for r in runs:
        try:
            reps.append(read_repetition(r, align))
        except (OSError, ValueError) as exc:
            skipped.append({"run": str(r), "reason": str(exc)})
            log.warning("%s: left out (%s)", r.name, exc)
    if not reps:
        raise ValueError(
            f"{Path(campaign_dir) / 'runs'}: none of the {len(runs)} finished repetitions can be "
            f"aligned at {align} (first reason: {skipped[0]['reason']}); try --align release"
        )
    bed = flume_bed([r.run_dir for r in reps], bed_height_mm=bed_height_mm)
    curve_reps = mean_curve(reps)
    opts = dict(options)
    opts["t_min_s"] = 1.2 * float(curve_reps["t_s"].iloc[-1])
    res, pred = _run(bed, [r.start_depth_mm for r in reps], opts)
    _write_common(out, bed, res, pred)
    rep_rows = pd.concat(
        [
            pd.DataFrame({"name": r.name, "t_s": r.t_s, "elevation_mm": r.elevation_mm})
            for r in reps
        ],
        ignore_index=True,
    )
    out.write_csv("repetitions.csv", rep_rows)
    st = res.statistics_table()
    grid_t = st["t_s"].to_numpy(float)
    rc = mean_curve(reps, grid_t)
    tr = pred.trajectory
    held = np.interp(grid_t, tr["t_s"], -tr["depth_mm"])  # after the bed line: held at 0
    curves = pd.DataFrame(
        {
            "t_s": grid_t,
            "repetitions_mean_mm": rc["elevation_mean_mm"],
            "repetitions_std_mm": rc["elevation_std_mm"],
            "n_repetitions": rc["n_repetitions"],
            "population_mean_mm": st["elevation_mean_mm"],
            "population_std_mm": st["elevation_std_mm"],
            "intruder_model_mm": held,
        }
    )
    out.write_csv("curves.csv", curves)
    ends = np.array([r.t_end_s for r in reps if r.reached_bed_line])
    tol = res.summary["reach_tol_mm"]
    head = {
        "command": "population",
        "campaign": str(Path(campaign_dir).resolve()),
        "configuration": configuration or _configuration_of(runs[0]),
        "align": align,
        "repetitions": {
            "used": [r.name for r in reps],
            "skipped": skipped,
            "start_depths_mm": [r.start_depth_mm for r in reps],
            "start_depth_mean_mm": float(np.mean([r.start_depth_mm for r in reps])),
            "start_depth_std_mm": float(np.std([r.start_depth_mm for r in reps], ddof=1))
            if len(reps) > 1
            else 0.0,
            "n_reached_bed_line": int(ends.size),
            "t_end_mean_s": float(ends.mean()) if ends.size else None,
            "t_end_std_s": float(ends.std(ddof=1)) if ends.size > 1 else None,
            "t_reach_mean_curve_s": reach_time(
                curve_reps["t_s"], curve_reps["elevation_mean_mm"].fillna(-np.inf), tol
            ),
        },
    }
    zt = {
        "intruder": pred,
        "repetitions": reps,
        "repetition_mean": curve_reps,
        "align": align,
    }
    return _finish(out, bed, res, pred, tic, head, figures, "population_vs_campaign", zt)


# ---------------------------------------------------------------------------------------------
# Command line


def add_population_options(p: argparse.ArgumentParser) -> None:
    """The population's own options (shared by ``continuum --from-run`` and ``population``)."""
    g = p.add_argument_group("population (with --from-run, and for `population`)")
    g.add_argument("--constants", choices=CONSTANTS, default="intruder",
                   help="closure constants: the intruder model's (rousseau S_r0 = 0.005, c = 31, "
                   "no size-ratio factor; guillard mu_c = mu_s) or the continuum closures' "
                   "DEM fits (S_r0 = 0.049, f(r)/f(1.5)) [default: intruder]")  # fmt: skip
    g.add_argument("--phi-l", type=float, default=0.01, dest="phi_l_peak",
                   help="largest share of large grains among the solids at the start [-] "
                   "(dilute) [default 0.01]")  # fmt: skip
    g.add_argument("--start-width-mm", type=float, default=None,
                   help="standard deviation of each start Gaussian [mm] [default: the plateau "
                   "jitter of the runs if wider, else lambda/5]")  # fmt: skip
    g.add_argument("--bed-height-mm", type=float, default=None,
                   help="modelled bed height below the bed line [mm] [default: h_b of lines.json "
                   "above the flume bottom, else the deepest profile row]")  # fmt: skip
    g.add_argument("--t-end-s", type=float, default=None,
                   help="final time [s] [default: 1.5 x the intruder model's rise, at least the "
                   "repetitions' time span]")  # fmt: skip
    g.add_argument("--reach-tol-mm", type=float, default=None,
                   help="the mean has reached the bed line when less than this below it [mm] "
                   "[default d_s/2]")  # fmt: skip
    g.add_argument("--diffusion-factor", type=float, default=1.0,
                   help="advection-diffusion: multiplies D (0: pure advection) [default 1]")  # fmt: skip


def population_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of :func:`population_from_runs` from the parsed options."""
    if args.closure not in POPULATION_CLOSURES:
        raise ValueError(
            f"--closure {args.closure}: the population is compared with the intruder model, so it "
            f"needs a closure of both models: {', '.join(POPULATION_CLOSURES)}"
        )
    opts: dict[str, Any] = {
        "closure": args.closure,
        "solver": args.solver,
        "constants": args.constants,
        "n_cells": args.cells,
        "t_end_s": args.t_end_s,
        "diffusion_factor": args.diffusion_factor,
        "reach_tol_mm": args.reach_tol_mm,
        "phi_l_peak": args.phi_l_peak,
        "start_width_mm": args.start_width_mm,
        "progress": not args.no_progress,
        "bed_height_mm": args.bed_height_mm,
        "force": args.force,
        "figures": not args.no_figures,
    }
    if args.solver == "multiphase":
        opts["multiphase"] = multiphase_options(args.mp_set)
    else:  # the population's defaults: MUSCL and tighter tolerances (phi^l is small)
        opts["reconstruction"] = args.reconstruction or "muscl"
        opts["rtol"] = 1e-7 if args.rtol is None else args.rtol
        opts["atol"] = 1e-12 if args.atol is None else args.atol
    return opts


def _print(summary: dict[str, Any], out: str | Path) -> None:
    p, i = summary["population"], summary["intruder_model"]

    def f(v: Any, unit: str) -> str:
        return "never" if v is None or not math.isfinite(v) else f"{v:.4g} {unit}"

    print(
        f"{p['solver']}, {p['closure']} ({p['constants']} constants): population from "
        f"{p['start']['mean_depth_mm']:.4g} mm (spread {p['start']['spread_mm']:.3g} mm): mean "
        f"{p['elevation_mean_final_mm']:.4g} mm, std {p['elevation_std_final_mm']:.3g} mm at "
        f"{p['t_end_s']:.4g} s, reaches the bed line (within {p['reach_tol_mm']:.3g} mm) "
        f"{f(p['t_reach_s'], 's')}; intruder model {f(i['duration_s'], 's')}; mass error "
        f"{max(p['mass_error_by_phase'].values()):.2g}; solve {p['wall_s']:.3g} s, total "
        f"{summary['total_wall_s']:.3g} s"
    )
    reps = summary.get("repetitions")
    if reps:
        print(
            f"repetitions: {len(reps['used'])} used ({len(reps['skipped'])} left out), t_end "
            f"{f(reps['t_end_mean_s'], 's')} after the {summary['align']}, mean curve reaches "
            f"the bed line {f(reps['t_reach_mean_curve_s'], 's')}"
        )
    print(f"wrote {Path(out).expanduser().resolve()}")


#: options of ``continuum`` that describe the DEM configuration, not the flume bed
_DEM_ONLY = {
    "Ns": "--Ns",
    "r": "--r",
    "rheology": "--rheology",
    "set": "--set",
    "F_l": "--F-l",
    "mu_c": "--mu-c",
    "Sr0": "--Sr0",
    "D0": "--D0",
}


def from_run_command(args: argparse.Namespace) -> int:
    """``python -m model continuum --from-run RUN ...``."""
    given = [flag for name, flag in _DEM_ONLY.items() if getattr(args, name, None)]
    if given:
        raise ValueError(
            f"{', '.join(given)}: not used with --from-run (the runs give the material, the bed "
            "and its rheology; --constants chooses the closure constants)"
        )
    if args.time_scheme != "implicit":
        raise ValueError("--from-run integrates the population with the implicit scheme only")
    opts = population_options(args)
    if args.t_end is not None:
        if args.t_end_s is not None:
            raise ValueError("give --t-end (t~) or --t-end-s (s), not both")
        opts["t_end_tilde"] = args.t_end
    t_end_tilde = opts.pop("t_end_tilde", None)
    if t_end_tilde is not None:
        d_l = flume_bed(args.from_run[:1], bed_height_mm=args.bed_height_mm).material.d_l_m
        opts["t_end_s"] = t_end_tilde * math.sqrt(d_l / 9.81)
    summary = population_from_runs(args.from_run, args.out, **opts)
    _print(summary, args.out)
    return 0


def _population_command(args: argparse.Namespace) -> int:
    opts = population_options(args)
    summary = population_against_campaign(
        args.campaign, args.out, align=args.align, configuration=args.configuration, **opts
    )
    _print(summary, args.out)
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    """Register ``population`` on ``subparsers``."""
    p = subparsers.add_parser(
        "population",
        help="a campaign's repetitions against a dilute population of large grains and the "
        "intruder model on the flume's own bed",
        description="Reads the finished repetitions of CAMPAIGN_DIR (python -m flume campaign "
        "--out CAMPAIGN_DIR), aligns their z(t) at the end of the plateau (or at release), "
        "averages their flume bed (velocity_profile.csv), runs a dilute population of large "
        "grains from their depths with a continuum solver and the intruder model from their "
        "mean depth, and writes flume_bed.csv, population.csv, repetitions.csv, curves.csv (the "
        "three curves), intruder.csv, summary.json and figures into --out. Lengths in mm, "
        "times in s (the dimensionless ones beside).",
    )
    p.add_argument("campaign", metavar="CAMPAIGN_DIR", help="campaign output folder (runs/)")
    p.add_argument("--closure", choices=POPULATION_CLOSURES, default="rousseau",
                   help="closure of both models [default: rousseau]")  # fmt: skip
    p.add_argument("--solver", choices=SOLVERS, default="advection-diffusion",
                   help="continuum solver [default: advection-diffusion]")  # fmt: skip
    p.add_argument("--align", choices=ALIGNMENTS, default="plateau-end",
                   help="time origin of every curve [default: plateau-end]")  # fmt: skip
    p.add_argument("--configuration", default=None,
                   help="the configuration to compare (e.g. Sh2W2r2.5), when the campaign holds "
                   "several [default: the only one]")  # fmt: skip
    p.add_argument("--cells", type=int, default=None,
                   help="cells over the bed height [default: dz <= lambda/10 and <= width/2]")  # fmt: skip
    p.add_argument("--mp-set", action="append", default=[], metavar="NAME=VALUE",
                   help="multiphase: a MultiphaseSettings override (repeatable)")  # fmt: skip
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="CSVs and summary.json only")
    p.add_argument("--reconstruction", choices=RECONSTRUCTIONS, default=None,
                   help="advection-diffusion face states [default: muscl: the numerical "
                   "diffusion stays well below II.72's D]")  # fmt: skip
    p.add_argument("--rtol", type=float, default=None, help="BDF rtol [default 1e-7]")
    p.add_argument("--atol", type=float, default=None, help="BDF atol [default 1e-12]")
    add_population_options(p)
    p.set_defaults(func=_population_command)
