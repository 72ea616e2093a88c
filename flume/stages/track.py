"""The ``track`` stage: detect and link the opaque bead(s) of a recording -> ``tracks.csv``,
``intruder.csv`` and the overlay and trajectory figures.

The measurement is :func:`flume.tracking.tracks.measure_tracks` (mode ``intruder``: the window
tracker; mode ``all``: every opaque bead); the heights are measured from the bed line of
``lines.json`` (the ``lines`` stage).
"""

from __future__ import annotations

import argparse
import logging
from typing import TYPE_CHECKING, Any

from flume.lines_json import LINES_FILE, read_lines

if TYPE_CHECKING:
    from flume.config import Experiment
    from flume.rundir import RunDir

NAME = "track"
NEEDS: tuple[str, ...] = ("lines",)
OUTPUTS: tuple[str, ...] = ("tracks.csv", "intruder.csv")
HELP = "detect and track the opaque intruder (or every opaque bead): tracks.csv, intruder.csv"
DESCRIPTION = (
    "Detect opaque beads with sub-pixel centres, link them with trackpy and write "
    "tracks.csv and intruder.csv (x_mm streamwise, z_mm upward) plus figures."
)

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``python -m flume track``."""
    parser.add_argument(
        "--mode",
        choices=("intruder", "all"),
        default=None,
        help="'intruder': one opaque bead, windowed search (default from the experiment file); "
        "'all': every opaque bead in every frame",
    )
    parser.add_argument(
        "--every",
        type=int,
        default=None,
        metavar="N",
        help="track every N-th frame [frames] (default from the experiment file, 1)",
    )
    parser.add_argument(
        "--table",
        choices=("csv", "parquet"),
        default=None,
        help="format of the tracks table: tracks.csv or tracks.parquet (needs pyarrow, the "
        "'parquet' extra; default from the experiment file, csv)",
    )


def options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    return {"mode": args.mode, "every": args.every, "table": args.table}


def _bed_row(run_dir: RunDir) -> float:
    """Mean bed-line row [px, full frame] from ``lines.json`` (the ``lines`` stage)."""
    return read_lines(run_dir.require(LINES_FILE, "lines")).bed_row_px


def run(
    exp: Experiment,
    run_dir: RunDir,
    *,
    mode: str | None = None,
    every: int | None = None,
    table: str | None = None,
    force: bool = False,
    progress: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """The ``track`` stage: write ``tracks.csv``, ``intruder.csv`` and the figures into ``run_dir``.

    Parameters
    ----------
    exp : flume.config.Experiment
    run_dir : flume.rundir.RunDir
    mode : {"intruder", "all"}, optional
        Default: ``exp.processing.track.mode``.
    every : int, optional
        Frame stride [frames]; default ``exp.processing.track.every``.
    table : {"csv", "parquet"}, optional
        Format of the tracks table (``tracks.csv`` or ``tracks.parquet``); default
        ``exp.processing.track.table``. In mode ``all`` the tracks are linked and written frame by
        frame, so memory does not grow with the recording's length.
    force : bool
        Overwrite existing outputs.
    progress : bool
        Show progress bars.

    Returns
    -------
    dict
        The summary of :func:`flume.tracking.tracks.measure_tracks`.
    """
    from flume.io import (
        open_recording,  # lazy: OpenCV and tifffile load when the stage reads frames
    )
    from flume.rundir import TableWriter  # lazy: as above
    from flume.tracking.tracks import (  # lazy: the stage table stays light; the algorithm loads when the stage runs
        measure_tracks,
        resolve_mode,
    )

    mode, every = resolve_mode(exp, mode, every)  # a wrong mode fails before anything is read
    table = table or exp.processing.track.table
    if table not in ("csv", "parquet"):
        raise ValueError(f"table = {table!r}; expected 'csv' or 'parquet'")
    run_dir.check_writable((*OUTPUTS, "tracks.parquet"), force)
    bed_row = _bed_row(run_dir)  # before the long part: a missing input fails fast
    tracks_name = f"tracks.{table}"
    # mode all streams its tracks into the file; a writer opened early also fails fast on a
    # missing pyarrow
    writer = TableWriter(run_dir.path / tracks_name) if mode == "all" else None
    try:
        with open_recording(exp) as rec:
            res = measure_tracks(
                rec,
                exp,
                bed_row_px=bed_row,
                mode=mode,
                every=every,
                progress=progress,
                tracks_writer=writer,
            )
            run_dir.record_bad_frames("track", rec)
    except BaseException as exc:
        if writer is not None:
            writer.abort(exc)
        raise
    if writer is not None:
        writer.close(columns=list(res.tracks.columns))
    elif table == "parquet":
        with TableWriter(run_dir.path / tracks_name) as w:
            w.write(res.tracks)
    else:
        run_dir.write_csv(tracks_name, res.tracks)
    # the other format of a previous --force run would be read in place of this one
    other = run_dir.path / ("tracks.csv" if table == "parquet" else "tracks.parquet")
    other.unlink(missing_ok=True)
    run_dir.write_csv("intruder.csv", res.intruder)
    if figures:
        _figures(run_dir, res.tracks, res.intruder, res.sample_frames, exp, res.status)
    run_dir.record_stage("track", {**res.options, "table": table}, exp)
    return res.summary


def _figures(run_dir, tracks, intruder, sample_frames, exp, status) -> None:
    from flume.plots.tracking import (  # lazy: matplotlib loads when the stage draws
        plot_overlay,
        plot_trajectory,
    )

    fig_dir = run_dir.figures_dir
    for f, img in sample_frames.items():
        plot_overlay(
            img,
            tracks[tracks["frame"] == f],
            fig_dir / f"track_overlay_{f:06d}",
            roi_offset=exp.recording.roi[:2] if exp.recording.roi else (0, 0),
            intruder=intruder[intruder["frame"] == f],
            title=f"{exp.name}: frame {f}",
            # one intruder: a crop of four diameters around it (--mode all: the whole frame)
            crop_px=4.0 * exp.d_l_px if tracks["particle"].nunique() <= 1 else None,
        )
    if len(intruder):
        plot_trajectory(
            intruder,
            fig_dir / "trajectory",
            mm_per_px=exp.recording.mm_per_px,
            title=f"{exp.name}" + ("" if status == "ok" else " (partial)"),
        )


def console_summary(result: dict[str, Any], run_dir: RunDir) -> str:
    text = (
        f"track: {result['intruder_frames']} intruder positions in {result['frames_searched']} "
        f"frames searched, {result['n_tracks']} track(s) -> {run_dir.display}"
    )
    if result["status"] != "ok":
        text += f"\nPARTIAL RESULT: {result['message']}"
    return text
