"""The ``velocity`` stage: the granular velocity profile of a recording -> ``velocity_profile.csv``,
``ptv_profile.csv`` (with many tracked beads), the fit and inertial band in ``summary.json``, figures.

The measurement is :func:`flume.velocity.profile.measure_profile` (the method: :mod:`flume.velocity.flowfield`, then
:mod:`flume.velocity.profile`); the bed line comes from ``lines.json`` (the ``lines`` stage).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from dataclasses import asdict, replace
from typing import TYPE_CHECKING, Any

from flume.lines_json import LINES_FILE, read_lines

if TYPE_CHECKING:
    from flume.config import Experiment
    from flume.rundir import RunDir

NAME = "velocity"
NEEDS: tuple[str, ...] = ("lines",)
#: the file that means "done" (ptv_profile.csv is only written when many beads were tracked)
OUTPUTS: tuple[str, ...] = ("velocity_profile.csv",)
#: every file run() writes, refused without ``force`` when present
WRITES = (
    "velocity_profile.csv",
    "ptv_profile.csv",
    "figures/velocity_profile.png",
    "figures/velocity_roi.png",
)
HELP = "granular velocity profile u(z), exponential fit, shear rate and inertial number"
DESCRIPTION = (
    "Optical flow (Shi-Tomasi + pyramidal Lucas-Kanade) accumulated over the recording, "
    "Gaussian-kernel interpolation, row means; multi-gap flow measures deep slow layers. "
    "Writes velocity_profile.csv, summary.json (velocity_fit, inertial_band) and figures."
)

log = logging.getLogger(__name__)


def _parse_gaps(text: str) -> list[int]:
    try:
        gaps = [int(t) for t in text.replace(" ", "").split(",") if t]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"--gaps {text!r}: expected comma-separated whole frame gaps, e.g. 1,2,4,8"
        ) from exc
    if not gaps or min(gaps) < 1:
        raise argparse.ArgumentTypeError(f"--gaps {text!r}: expected gaps >= 1 frame")
    return gaps


def run(
    exp: Experiment,
    run_dir: RunDir,
    *,
    pairs: int | None = None,
    gaps: Sequence[int] | None = None,
    force: bool = False,
    progress: bool = True,
    bed_row_px: float | None = None,
) -> dict[str, Any]:
    """The ``velocity`` stage: writes ``velocity_profile.csv``, the fit and the inertial band in
    ``summary.json`` and the figures.

    Parameters
    ----------
    exp : Experiment
    run_dir : RunDir
    pairs : int, optional
        At most this many pairs per gap (default ``processing.velocity.pairs``; 0: every frame).
    gaps : sequence of int, optional
        Frame gaps (default: ``processing.velocity.gaps``, else 1, 2, 4, ... from the length).
    force : bool
        Overwrite existing outputs.
    progress : bool
        Show progress bars.
    bed_row_px : float, optional
        Mean bed-line row (full frame); default from ``lines.json``.

    Returns
    -------
    dict
        ``velocity_fit``, ``inertial_band``, ``n_rows``, ``gaps``, ``n_pairs``.
    """
    from flume.io import (
        open_recording,  # lazy: OpenCV and tifffile load when the stage reads frames
    )
    from flume.plots.profile import (  # lazy: matplotlib loads when the stage draws
        plot_profile,
        plot_roi_profile,
    )
    from flume.velocity.profile import (  # lazy: the stage table stays light; the algorithm loads when the stage runs
        PROFILE_COLUMNS,
        measure_profile,
    )

    run_dir.check_writable(WRITES, force=force)
    s = exp.processing.velocity
    if pairs is not None:
        s = replace(s, pairs=int(pairs))
    if gaps is not None:
        s = replace(s, gaps=[int(g) for g in gaps])
    water_row = None
    if bed_row_px is None:
        lines = read_lines(run_dir.require(LINES_FILE, "lines"))
        bed_row_px, water_row = lines.bed_row_px, lines.water_row_px
    tracks = run_dir.read_csv("tracks.csv") if run_dir.exists("tracks.csv") else None
    with open_recording(exp) as rec:
        m = measure_profile(
            exp, rec, bed_row_px=bed_row_px, settings=s, tracks=tracks, progress=progress
        )
    acc, fit, der = m.accumulation, m.fit, m.derived
    run_dir.write_csv("velocity_profile.csv", der[PROFILE_COLUMNS])
    summary = {
        "velocity_fit": fit.to_dict(),
        "inertial_band": m.inertial_band,
        "velocity_n_pairs": {str(g): int(n) for g, n in acc.n_pairs.items()},
    }
    if m.ptv is not None:
        run_dir.write_csv("ptv_profile.csv", m.ptv)
        summary["ptv_check"] = m.ptv_check
    run_dir.update_summary(summary)
    plot_profile(
        der, fit=fit, per_gap=m.per_gap, ptv=m.ptv, save_to=run_dir.figures_dir / "velocity_profile"
    )
    plot_roi_profile(
        acc.mean_image,
        der,
        m.calibration,
        roi_offset=acc.roi_offset,
        bed_row_px=bed_row_px,
        water_row_px=water_row,
        fit=fit,
        save_to=run_dir.figures_dir / "velocity_roi",
    )
    options = {
        "pairs": s.pairs,
        "min_pairs_gap": s.min_pairs_gap,
        "fit_min_depth_ds": s.fit_min_depth_ds,
        "gaps": acc.gaps,
        "n_pairs": acc.n_pairs,
        "kernel_sigma_px": m.kernel_sigma_px,
        "min_displacement_px": s.min_displacement_px,
        "fb_median_px": acc.fb_median_px,
        "flow_params": asdict(m.flow_params),
        "bed_row_px": bed_row_px,
    }
    run_dir.record_stage("velocity", options, exp)
    log.info(
        "%s: u_b = %.3g m/s, lambda = %.3g mm over depths %.2f-%.2f mm (%d rows)",
        exp.name,
        fit.u_b_m_s,
        fit.lambda_mm,
        *fit.depth_range_mm,
        fit.n_rows,
    )
    return {
        **summary,
        "n_rows": m.n_rows,
        "gaps": acc.gaps,
        "n_pairs": acc.n_pairs,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``python -m flume velocity``."""
    parser.add_argument(
        "--pairs",
        type=int,
        metavar="N",
        help="at most N frame pairs per gap, start frames spread over the recording; 0: every "
        "frame [pairs] (default processing.velocity.pairs, 2000)",
    )
    parser.add_argument(
        "--gaps",
        type=_parse_gaps,
        metavar="G1,G2,...",
        help="frame gaps for multi-gap flow [frames] (default 1,2,4,... up to a quarter of the "
        "recording)",
    )


def options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    return {"pairs": args.pairs, "gaps": args.gaps}


def console_summary(result: dict[str, Any], run_dir: RunDir) -> str:
    fit = result["velocity_fit"]
    name = run_dir.read_json("settings.json")["experiment"]["name"]
    return (
        f"{name}: u_b = {fit['u_b_m_s']:.4g} m/s, lambda = {fit['lambda_mm']:.3g} mm "
        f"(depths {fit['depth_range_mm'][0]:.2f}-{fit['depth_range_mm'][1]:.2f} mm, "
        f"r2 = {fit['r2']:.3f}); gaps {result['gaps']} frames; {result['n_rows']} profile rows"
    )
