"""The ``track`` stage: detect and link the opaque bead(s) of a recording -> ``tracks.csv``,
``intruder.csv`` and the overlay and trajectory figures.

Mode ``intruder`` follows the single intruder with the window tracker of
:mod:`flume.tracking.intruder`; mode ``all`` detects every opaque bead in every frame
(:func:`flume.tracking.every_bead.detect_all`); both are linked with trackpy (:mod:`flume.tracking.linking`). The heights
are measured from the bed line of ``lines.json`` (the ``lines`` stage).
"""

from __future__ import annotations

import argparse
import logging
from typing import Any

import numpy as np
import pandas as pd

from flume.calibration import Calibration
from flume.config import Experiment
from flume.io import open_recording
from flume.lines.lines_json import LINES_FILE, read_lines
from flume.plots.tracking import plot_overlay, plot_trajectory
from flume.rundir import RunDir
from flume.tracking.every_bead import detect_all, to_physical
from flume.tracking.intruder import track_intruder
from flume.tracking.linking import link_detections, search_range_for, select_intruder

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


def options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    return {"mode": args.mode, "every": args.every}


def _edge_of(x: float, y: float, shape, roi_offset, margin: float) -> str | None:
    """Which ROI edge (as the flow sees it) a position is within ``margin`` px of."""
    H, W = shape
    x -= roi_offset[0]
    y -= roi_offset[1]
    if x < margin:
        return "left"
    if x > W - 1 - margin:
        return "right"
    if y < margin:
        return "top"
    if y > H - 1 - margin:
        return "bottom"
    return None


def run(
    exp: Experiment,
    run_dir: RunDir,
    *,
    mode: str | None = None,
    every: int | None = None,
    force: bool = False,
    progress: bool = True,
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
    force : bool
        Overwrite existing outputs.
    progress : bool
        Show progress bars.

    Returns
    -------
    dict
        Summary: ``status`` ("ok" or "partial"), ``message``, ``frames_searched``,
        ``frames_detected``, ``detected_fraction``, ``n_tracks``, ``intruder_frames``,
        ``sigma_px_median``, ``search_range_px``, ``lost_at_frame``, ``lost_near_edge``.
    """
    settings = exp.processing.track
    mode = mode or settings.mode
    every = int(every or settings.every)
    if mode not in ("intruder", "all"):
        raise ValueError(f"mode = {mode!r}; expected 'intruder' or 'all'")
    run_dir.check_writable(OUTPUTS, force)
    # before the long part: a missing input fails fast
    bed_row = read_lines(run_dir.require(LINES_FILE, "lines")).bed_row_px
    search_px = search_range_for(
        fps=exp.recording.fps,
        mm_per_px=exp.recording.mm_per_px,
        every=every,
        d_s_mm=exp.grains.d_s_mm,
        max_speed_m_s=settings.max_speed_m_s,
    )
    det, seen = _detect(exp, mode, every, search_px, progress)
    # search range for trackpy: one displacement bound per stride; in intruder mode the window
    # search already associates detections, and trackpy only splits the track at long gaps.
    predict = mode == "all" and search_px > 0.5 * exp.d_l_px
    tracks = link_detections(
        det, search_range_px=search_px, memory=settings.memory, predict=predict
    )
    intruder = select_intruder(tracks, exp.d_l_px, max_jump_px=search_px)
    tracks_out, intruder_out = _physical(exp, tracks, intruder, seen["full_width"], bed_row)
    status, messages, lost_at, edge = _status(exp, intruder_out, every, seen)
    for m in messages:
        log.warning(m)
    summary = _summary(exp, det, tracks, intruder_out, seen, status=status, messages=messages)
    summary.update(
        mode=mode,
        every=every,
        search_range_px=search_px,
        lost_at_frame=lost_at,
        lost_near_edge=edge,
    )
    run_dir.write_csv("tracks.csv", tracks_out)
    run_dir.write_csv("intruder.csv", intruder_out)
    _figures(run_dir, tracks_out, intruder_out, seen["sample_frames"], exp, status)
    run_dir.record_stage(
        "track",
        {
            "mode": mode,
            "every": every,
            "search_range_px": search_px,
            "predict": predict,
            "status": status,
            "searches": det.attrs.get("searches"),
        },
        exp,
    )
    return summary


def _detect(
    exp: Experiment, mode: str, every: int, search_px: float, progress: bool
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Stream the recording once: the detections, and what the rest of the stage needs of the
    recording (frames searched, ROI shape and offset, full width, overlay frames)."""
    settings = exp.processing.track
    rec_set = exp.recording
    rec = open_recording(exp)
    try:
        if mode == "intruder":
            # window growth per missed stride: the intruder moves at most one bed-bead diameter
            # per frame (the frame-rate design rule), so this bound covers any real motion
            det = track_intruder(
                rec,
                diameter_px=exp.d_l_px,
                settings=settings,
                every=every,
                step_px=search_px,
                fps=rec_set.fps,
                max_row=rec_set.bottom_row,
                progress=progress,
            )
        else:
            det = detect_all(
                rec,
                diameter_px=exp.d_l_px,
                every=every,
                max_row=rec_set.bottom_row,
                min_visible_fraction=settings.min_visible_fraction,
                progress=progress,
            )
        seen = {
            "frames_searched": int(det.attrs.get("frames_searched", 0)),
            "last_frame": det.attrs.get("last_frame"),
            "shape": rec.shape,
            "full_width": rec.frame_shape[1],
            "roi_offset": rec.roi_offset,
            "sample_frames": _sample_frames(det, rec),
        }
    finally:
        rec.close()
    return det, seen


def _physical(
    exp: Experiment,
    tracks: pd.DataFrame,
    intruder: pd.DataFrame,
    full_width: int,
    bed_row: float | None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``tracks`` and ``intruder`` in the output columns, with the physical coordinates."""
    try:
        cal = Calibration.from_experiment(exp, frame_width_px=full_width, bed_row_px=bed_row)
    except ValueError as exc:
        log.warning("%s; z_mm is left NaN", exc)
        cal = None
    tracks_out = to_physical(tracks, cal).drop(columns="depth_mm")
    intruder_out = to_physical(intruder, cal)
    tracks_out = tracks_out.drop(columns=[c for c in ("score",) if c in tracks_out])
    intruder_out = intruder_out.drop(columns=[c for c in ("score",) if c in intruder_out])
    return tracks_out, intruder_out


def _status(
    exp: Experiment, intruder_out: pd.DataFrame, every: int, seen: dict
) -> tuple[str, list[str], int | None, str | None]:
    """A partial result is written but clearly marked: no intruder at all, or lost before the
    end (near which ROI edge, if any). Returns ``(status, messages, lost_at, edge)``."""
    D = exp.d_l_px
    if intruder_out.empty:
        return (
            "partial",
            [
                f"no opaque bead of diameter {D:.1f} px (d_l = {exp.grains.d_l_mm} mm) was found "
                f"in the {seen['frames_searched']} frames searched of {exp.source_path}"
            ],
            None,
            None,
        )
    last = intruder_out.iloc[-1]
    last_searched = seen["last_frame"]
    memory = exp.processing.track.memory
    if last_searched is None or int(last["frame"]) >= int(last_searched) - every * memory:
        return "ok", [], None, None
    lost_at = int(last["frame"])
    edge = _edge_of(last["x_px"], last["y_px"], seen["shape"], seen["roi_offset"], 0.75 * D)
    where = (
        f"near the {edge} edge of the ROI (it left the field of view)"
        if edge
        else "inside the ROI (hidden or not recognised)"
    )
    msg = (
        f"intruder lost after frame {lost_at} (t = {lost_at / exp.recording.fps:.2f} s), "
        f"{where}; the trajectory stops there, nothing after it is invented"
    )
    return "partial", [msg], lost_at, edge


def _summary(
    exp: Experiment,
    det: pd.DataFrame,
    tracks: pd.DataFrame,
    intruder_out: pd.DataFrame,
    seen: dict,
    *,
    status: str,
    messages: list[str],
) -> dict[str, Any]:
    """The counts of the stage's returned summary (see :func:`run`)."""
    n = len(intruder_out)
    n_det = int(det["frame"].nunique()) if len(det) else 0
    searched = seen["frames_searched"]
    return {
        "status": status,
        "message": "; ".join(messages) if messages else "intruder tracked",
        "frames_searched": searched,
        "frames_detected": n_det,
        "detected_fraction": n_det / searched if searched else 0.0,
        "n_tracks": int(tracks["particle"].nunique()) if len(tracks) else 0,
        "intruder_frames": n,
        "intruder_unreliable": int((~intruder_out["reliable"]).sum()) if n else 0,
        "sigma_px_median": float(intruder_out["sigma_px"].median()) if n else None,
        "diameter_px_nominal": exp.d_l_px,
        "searches": det.attrs.get("searches"),
    }


def _sample_frames(det: pd.DataFrame, rec, n: int = 3) -> dict[int, np.ndarray]:
    """A few frames (first, middle, last detected) kept for the overlay figures."""
    frames = np.sort(det["frame"].unique()) if len(det) else np.array([0])
    pick = sorted({int(frames[0]), int(frames[len(frames) // 2]), int(frames[-1])})[:n]
    out = {}
    for f in pick:
        try:
            out[f] = rec[f]
        except (IndexError, OSError) as exc:  # an overlay is not worth failing the stage
            log.warning("overlay frame %d unreadable: %s", f, exc)
    return out


def _figures(run_dir, tracks, intruder, sample_frames, exp, status) -> None:
    fig_dir = run_dir.figures_dir
    for f, img in sample_frames.items():
        plot_overlay(
            img,
            tracks[tracks["frame"] == f],
            fig_dir / f"track_overlay_{f:06d}",
            roi_offset=exp.recording.roi[:2] if exp.recording.roi else (0, 0),
            intruder=intruder[intruder["frame"] == f],
            title=f"{exp.name}: frame {f}",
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
