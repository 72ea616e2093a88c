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
from typing import Any

import numpy as np
import pandas as pd

from flume.calibration import Calibration
from flume.config import Experiment
from flume.io import open_recording
from flume.lines.lines_json import LINES_FILE, read_lines
from flume.plots.profile import plot_profile, plot_roi_profile
from flume.rundir import RunDir
from flume.velocity.flowfield import flow_params
from flume.velocity.profile import (
    PROFILE_COLUMNS,
    derived_profiles,
    fit_rows,
    inertial_band,
    kernel_sigma_px,
    measure_profile,
)
from flume.velocity.ptv import check_flow_profile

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

#: fewest tracks in tracks.csv for the PTV check of the profile (the intruder alone is not a profile)
MIN_PTV_TRACKS = 10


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
    with open_recording(exp) as rec:
        m = measure_profile(exp, rec, bed_row_px=bed_row_px, settings=s, progress=progress)
    acc, cal, prof, fit = m.accumulation, m.calibration, m.profile, m.fit
    params, sigma, dmin = flow_params(exp, s), kernel_sigma_px(exp, s), s.min_displacement_px
    per_gap = prof.attrs.get("per_gap")
    der = derived_profiles(prof, exp, settings=s)
    der["in_fit"] = fit_rows(der, fit, min_vectors_row=s.min_vectors_row)
    band = inertial_band(der)
    run_dir.write_csv("velocity_profile.csv", der[PROFILE_COLUMNS])
    summary = {
        "velocity_fit": fit.to_dict(),
        "inertial_band": band,
        "velocity_n_pairs": {str(g): int(n) for g, n in acc.n_pairs.items()},
    }
    ptv = _ptv_check(exp, run_dir, cal, der)
    if ptv is not None:
        run_dir.write_csv("ptv_profile.csv", ptv[0])
        summary["ptv_check"] = ptv[1]
    run_dir.update_summary(summary)
    plot_profile(
        der,
        fit=fit,
        per_gap=per_gap,
        ptv=None if ptv is None else ptv[0],
        save_to=run_dir.figures_dir / "velocity_profile",
    )
    plot_roi_profile(
        acc.mean_image,
        der,
        cal,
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
        "kernel_sigma_px": sigma,
        "min_displacement_px": dmin,
        "fb_median_px": acc.fb_median_px,
        "flow_params": asdict(params),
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
        "n_rows": int(np.isfinite(prof["u_m_s"]).sum()),
        "gaps": acc.gaps,
        "n_pairs": acc.n_pairs,
    }


def _ptv_check(
    exp: Experiment, run_dir, cal: Calibration, profile: pd.DataFrame
) -> tuple[pd.DataFrame, dict] | None:
    """PTV profile of the opaque beads in ``tracks.csv`` and its agreement with the flow profile.

    Only when the track stage followed many beads (``--mode all``, mixtures): at least
    :data:`MIN_PTV_TRACKS` tracks. Heights are recomputed from ``y_px`` with this stage's
    calibration, so both profiles share one z origin. Bins are half an opaque-bead diameter high.
    """
    if not run_dir.exists("tracks.csv"):
        return None
    tracks = run_dir.read_csv("tracks.csv")
    if "particle" not in tracks or tracks["particle"].nunique() < MIN_PTV_TRACKS:
        return None
    tracks = tracks.assign(z_mm=cal.z_mm(tracks["y_px"].to_numpy(float)))
    try:
        return check_flow_profile(
            tracks,
            profile,
            h_b_mm=cal.h_b_mm,
            bin_mm=0.5 * exp.grains.d_l_mm,
            # below 5 px per second the few steps of a bin are dominated by the centre noise
            min_u_m_s=5.0 * exp.recording.mm_per_px / 1000.0,
        )
    except ValueError as exc:
        log.warning("%s: no PTV check of the profile: %s", exp.name, exc)
        return None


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
