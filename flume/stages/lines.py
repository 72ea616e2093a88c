"""The ``lines`` stage: water line and bed line of a recording -> ``lines.json`` and the overlay.

The detection itself is :func:`flume.lines.measure.measure_lines` (the methods: :mod:`flume.lines.waterline`,
:mod:`flume.lines.bedline`).
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from flume.lines_json import LINES_FILE

if TYPE_CHECKING:
    from flume.config import Experiment
    from flume.rundir import RunDir

NAME = "lines"
NEEDS: tuple[str, ...] = ()
OUTPUTS: tuple[str, ...] = (LINES_FILE,)
HELP = "water line and bed line -> lines.json, figures/lines_overlay"
DESCRIPTION = (
    "Detect the water line (per frame, watershed, averaged) and the bed line "
    "(time-averaged image) of a recording; write lines.json and the overlay figure."
)

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``python -m flume lines EXPERIMENT.toml --out RUN``."""
    parser.add_argument(
        "--n-frames",
        type=int,
        default=None,
        help="frames averaged, spread over the recording; all of a shorter one [frames] "
        "(default 1000)",
    )
    parser.add_argument(
        "--water-grey-level",
        type=float,
        default=None,
        help="grey level highlighting the water surface [grey] (default automatic)",
    )
    parser.add_argument(
        "--bed-grey-level",
        type=float,
        default=None,
        help="grey level below which beads are in enduring contact [grey] "
        "(default automatic from the mean and variance images)",
    )


def options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "n_frames": args.n_frames,
        "water_grey_level": args.water_grey_level,
        "bed_grey_level": args.bed_grey_level,
    }


def run(
    exp: Experiment,
    run_dir: RunDir,
    *,
    force: bool = False,
    progress: bool = True,
    n_frames: int | None = None,
    water_grey_level: float | None = None,
    bed_grey_level: float | None = None,
) -> dict[str, Any]:
    """The ``lines`` stage: detect both lines, write ``lines.json`` and the overlay figure.

    Returns
    -------
    dict
        The content of ``lines.json``.
    """
    from flume.io import (
        open_recording,  # lazy: OpenCV and tifffile load when the stage reads frames
    )
    from flume.lines.measure import (
        measure_lines,  # lazy: the stage table stays light; the algorithm loads when the stage runs
    )
    from flume.plots.lines import plot_lines_overlay  # lazy: matplotlib loads when the stage draws

    run_dir.check_writable([LINES_FILE], force=force)
    s = exp.processing.lines
    opts = {
        "n_frames": s.n_frames if n_frames is None else int(n_frames),
        "water_grey_level": s.water_grey_level if water_grey_level is None else water_grey_level,
        "bed_grey_level": s.bed_grey_level if bed_grey_level is None else bed_grey_level,
        "bed_occupancy": s.bed_occupancy,
        "n_blocks": s.n_blocks,
    }
    with open_recording(exp) as rec:
        m = measure_lines(rec, exp, replace(s, **opts), progress=progress)
    result = m.lines
    run_dir.write_json(LINES_FILE, result)
    plot_lines_overlay(m.mean_image, result, run_dir.figures_dir / "lines_overlay", exp=exp)
    run_dir.record_stage("lines", opts, exp)
    log.info(
        "lines: water row %.1f, bed row %.1f, h_w = %.2f mm",
        result["water_line"]["row_mean"],
        result["bed_line"]["row_mean"],
        result["h_w_mm"],
    )
    return result


def console_summary(result: dict[str, Any], run_dir: RunDir) -> str:
    line = (
        f"h_w = {result['h_w_mm']:.2f} mm (std {result['h_w_std_mm']:.2f} mm), water line row "
        f"{result['water_line']['row_mean']:.1f}, bed line row {result['bed_line']['row_mean']:.1f} "
        f"-> {run_dir / LINES_FILE}"
    )
    return "\n".join([line, *(f"warning: {w}" for w in result.get("warnings", []))])
