"""Water line and bed line of a recording, in one pass over a sample of its frames (``lines.json``).

:func:`measure_lines` spreads ``n_frames`` frames evenly over the recording
(:func:`sample_indices`), estimates the water line's search band on a few of them
(:func:`flume.lines.waterline.estimate_surface_band`), then reads each sampled frame once
(:func:`scan_frames`): its water line (:func:`flume.lines.waterline.detect_water_line`) and its
contribution to the mean and variance images (:class:`flume.lines.bedline.FrameMoments`). The per-frame water lines are averaged
(:func:`flume.lines.waterline.average_water_line`); the bed line comes from the images, below the water
line (:mod:`flume.lines.bedline`). The methods are described in those two modules.

``lines.json`` holds both lines (full-frame rows, see ``docs/architecture.md``), the water depth
``h_w_mm`` = mean water-line elevation minus mean bed-line elevation, its standard deviation over
frames ``h_w_std_mm`` and the bed elevation ``h_b_mm`` (from ``recording.bottom_row``, else 0).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from flume._opencv import single_threaded
from flume.calibration import Calibration
from flume.config import Experiment, LinesSettings
from flume.lines.bedline import FrameMoments, bed_search_top, measure_bed_line, opaque_cover
from flume.lines.waterline import (
    SurfaceBand,
    average_water_line,
    detect_water_lines,
    estimate_surface_band,
)
from flume.lines_json import LINES_FILE
from flume.progress import progress_bar

if TYPE_CHECKING:
    from flume.io import FrameSequence

__all__ = [
    "LINES_FILE",
    "MIN_FRAMES_LINES",
    "LineScan",
    "LinesMeasurement",
    "detect_lines",
    "frame_count_warnings",
    "intruder_exclusion",
    "measure_lines",
    "opaque_diameter_px",
    "sample_indices",
    "scan_frames",
    "water_column_step",
]

log = logging.getLogger(__name__)

#: the lines stage's output file

#: fewest frames the lines are averaged over without a warning. The bed grey level is set by the
#: time fraction of bead cover (``bed_occupancy``, 0.5); measured on N independent frames it has a
#: standard error of 0.5 / sqrt(N), which exceeds 0.05 (a tenth of the fraction) below 100 frames.
#: Consecutive frames are not independent, so this is a floor.
MIN_FRAMES_LINES = 100

#: frames whose water lines are detected in one call (:func:`detect_water_lines`): enough to
#: spread the calls' fixed costs, few enough to keep the watershed's queue short
WATER_BATCH = 32


def sample_indices(n_total: int, n_frames: int) -> range:
    """``n_frames`` frame indices evenly spread over a recording of ``n_total`` (all if fewer)."""
    n = max(1, min(int(n_frames), n_total))
    step = max(1, n_total // n)
    return range(0, n * step, step)


def frame_count_warnings(n_used: int, n_requested: int, n_recording: int) -> list[str]:
    """Warnings about the number of frames the lines are averaged over (empty when enough).

    Parameters
    ----------
    n_used : int
        Frames sampled (:func:`sample_indices`).
    n_requested : int
        The ``n_frames`` setting.
    n_recording : int
        Frames of the recording.
    """
    if n_used >= MIN_FRAMES_LINES:
        return []
    why = (
        f"all the recording has (n_frames = {n_requested})"
        if n_used < n_requested
        else f"n_frames = {n_requested} of {n_recording}"
    )
    return [
        f"the water line and the bed line are averaged over {n_used} frames, {why}: fewer than "
        f"the {MIN_FRAMES_LINES} the bed grey level needs (the bead-cover fraction has a standard "
        "error above 0.05); h_w_mm and the bed line rest on few frames"
    ]


def opaque_diameter_px(exp) -> float:
    """Diameter [px] of the blobs masked where they touch the water surface.

    The intruder is the opaque bead of the experiment; never below one bed-bead diameter, so the
    thin surface band always survives the opening that finds the blobs.
    """
    return float(max(exp.d_l_px, exp.d_s_px))


def intruder_exclusion(
    probe: list[np.ndarray], band: SurfaceBand, exp, *, stop_row: int | None = None
) -> dict[str, Any]:
    """How the intruder is left out of the mean log image of the bed line.

    The intruder is opaque and the bed beads transparent: a pixel darker than the tracker's
    opaque level (``track.max_transmission`` of the clear-water grey) inside a blob of the
    intruder's size (:func:`flume.lines.bedline.opaque_cover`) is the intruder, and each pixel
    of the log image is averaged over the frames where it is not covered. Where the sample
    frames show more opaque blobs than a few intruders' worth (a bed with opaque beads, as the
    2D mixtures), they are bed material and stay in the average.

    Parameters
    ----------
    probe : list of (M, N) ndarray
        A few frames spread over the recording.
    band : SurfaceBand
        The water line's search band (its ``water_grey``).
    exp : Experiment
        ``d_l_px`` and ``processing.track.max_transmission``.
    stop_row : int, optional
        First ROI row not searched (half a bead above the flume bottom: the dark base is not a
        bead).

    Returns
    -------
    dict
        ``grey`` (the opaque level), ``diameter_px``, ``opaque_area_intruders`` (median over the
        probe of the covered area, in intruder discs) and ``opaque_bed_beads`` (True: not left
        out).
    """
    grey = float(exp.processing.track.max_transmission * band.water_grey)
    d_px = float(exp.d_l_px)
    disc = math.pi * d_px**2 / 4
    areas = []
    for f in probe:
        box = opaque_cover(f, grey, d_px, stop_row)
        areas.append(0.0 if box is None else float(box[1].sum()) / disc)
    area = float(np.median(areas)) if areas else 0.0
    # the cover is dilated by a tenth of the diameter on each side (1.44 discs for one intruder)
    return {
        "grey": grey,
        "diameter_px": d_px,
        "opaque_area_intruders": area,
        "opaque_bed_beads": bool(area > 3.0),
    }


def water_column_step(d_s_px: float) -> int:
    """Columns between those the water line is detected on [px]: a quarter of a bed bead, at most 8.

    The water line is smooth over a bed bead: that spacing changes the lines by a few hundredths
    of a pixel and the cost by its factor.
    """
    return max(1, min(8, int(d_s_px // 4)))


@dataclass
class LineScan:
    """One pass over the frame sample: the water line of every frame and the image moments.

    Attributes
    ----------
    water : (n, N) ndarray of float32
        Water-line row per frame and column [px, ROI rows], NaN where undetermined.
    failures : list of str
        The error of each frame whose water line was not found (its row stays NaN).
    moments : FrameMoments
        Mean, standard-deviation and block mean images of the same frames.
    """

    water: np.ndarray
    failures: list[str]
    moments: FrameMoments


def scan_frames(
    recording: FrameSequence,
    indices: range,
    band: SurfaceBand,
    *,
    bead_diameter_px: float,
    column_step: int,
    n_blocks: int,
    progress: bool = False,
    opaque: tuple[float, float, int | None] | None = None,
) -> LineScan:
    """Water line per frame and mean/variance images of the sampled frames, each read once.

    Parameters
    ----------
    recording : FrameSequence
        The frames (``iter_frames``, ``source``).
    indices : range
        The sampled frames (:func:`sample_indices`).
    band : SurfaceBand
        Search band and grey level of the water line (:func:`estimate_surface_band`).
    bead_diameter_px : float
        Opaque-bead diameter [px] (:func:`opaque_diameter_px`).
    column_step : int
        Columns between detected ones (:func:`water_column_step`).
    n_blocks : int
        Blocks of frames of :class:`FrameMoments`.
    progress : bool
        Show a tqdm progress bar.
    opaque : (grey, diameter_px, stop_row), optional
        Leave the pixels under an opaque bead (darker than ``grey``, ``diameter_px`` wide, above
        ``stop_row``) out of the mean log image (:class:`FrameMoments`).

    Returns
    -------
    LineScan

    Raises
    ------
    ValueError
        If the recording delivers fewer frames than planned.
    """
    n = len(indices)
    it = recording.iter_frames(indices.start, indices.stop, indices.step)
    it = progress_bar(it, n, progress, "lines")
    water: np.ndarray | None = None
    moments: FrameMoments | None = None
    failures: list[str] = []
    batch: list[tuple[int, int, np.ndarray]] = []

    def flush() -> None:
        # the water lines of several frames in one call: per frame, the calls' fixed costs
        # were most of the time (waterline.detect_water_lines)
        rows, errors = detect_water_lines(
            [f for _, _, f in batch],
            grey_level=band.grey_level,
            band=(band.row0, band.row1),
            bead_diameter_px=bead_diameter_px,
            column_step=column_step,
            frame_labels=[f"frame {i}" for _, i, _ in batch],
        )
        water[[j for j, _, _ in batch]] = rows
        failures.extend(e for e in errors if e is not None)
        batch.clear()

    # OpenCV's worker pool would spin on the core the read-ahead thread decodes on
    with single_threaded():
        for j, (i, frame) in enumerate(it):
            if j >= n:
                break
            if water is None:
                water = np.full((n, frame.shape[1]), np.nan, np.float32)
                og, op, stop = opaque if opaque is not None else (None, None, None)
                moments = FrameMoments(
                    frame.shape, n, n_blocks, opaque_grey=og, opaque_px=op, opaque_stop_row=stop
                )
            batch.append((j, i, frame))
            if len(batch) == WATER_BATCH:
                flush()
            moments.add(frame)
        if batch:
            flush()
    n_read = 0 if moments is None else moments.n_added
    # frames left out by the bad-frames policy are gaps, not a short recording
    n_bad = len(set(getattr(recording, "bad_frames", {})) & set(indices))
    if n_read < n - n_bad:
        raise ValueError(
            f"{getattr(recording, 'source', 'recording')}: {n_read} frames read of the {n} planned "
            f"(frames {indices.start}:{indices.stop}:{indices.step}); the recording is shorter "
            "than its length says"
        )
    return LineScan(water, failures, moments)


def _line_record(cal, rows_full, row_std, grey, n_used, kind) -> dict[str, Any]:
    """One line of ``lines.json``."""
    return {
        "row_mean": float(np.mean(rows_full)),
        "row_std": row_std,
        "row_std_over": kind,
        "rows": rows_full,
        "z_mm_mean": float(cal.z_mm(np.mean(rows_full))),
        "z_mm": cal.z_mm(rows_full),
        "grey_level": float(grey),
        "n_frames": int(n_used),
    }


@dataclass(frozen=True)
class LinesMeasurement:
    """What :func:`measure_lines` returns.

    Attributes
    ----------
    lines : dict
        The content of ``lines.json`` (see :func:`detect_lines`).
    mean_image, std_image : (M, N) ndarray
        Time-averaged and time-standard-deviation images of the ROI over the frame sample.
    """

    lines: dict[str, Any]
    mean_image: np.ndarray
    std_image: np.ndarray


def measure_lines(
    recording: FrameSequence,
    exp: Experiment,
    settings: LinesSettings | None = None,
    *,
    progress: bool = False,
) -> LinesMeasurement:
    """Mean water line and bed line of a recording, with the mean and standard-deviation images.

    Parameters
    ----------
    recording : FrameSequence
        The frames (cropped to the ROI).
    exp : Experiment
        Scale, bead sizes, ``bottom_row``.
    settings : LinesSettings, optional
        Default ``exp.processing.lines``.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    LinesMeasurement

    Raises
    ------
    ValueError
        If the ROI shows no water surface or no bed, naming what is missing.
    """
    s = settings or exp.processing.lines
    source = getattr(recording, "source", "recording")
    idx = sample_indices(len(recording), s.n_frames)
    n = len(idx)
    frame_warnings = frame_count_warnings(n, s.n_frames, len(recording))
    for w in frame_warnings:
        log.warning("%s: %s", source, w)
    d_opq = opaque_diameter_px(exp)
    d_s_px = float(exp.d_s_px)
    read = getattr(recording, "read_or_skip", recording.__getitem__)
    probe = [f for f in (read(i) for i in idx[:: max(1, n // 24)][:24]) if f is not None]
    band = estimate_surface_band(probe, grey_level=s.water_grey_level, bead_diameter_px=d_opq)
    column_step = water_column_step(d_s_px)
    bottom = None
    if exp.recording.bottom_row is not None:
        bottom = int(np.floor(exp.recording.bottom_row - recording.roi_offset[1]))
    stop = None if bottom is None else max(1, int(bottom - 0.5 * d_s_px))
    opaque = intruder_exclusion(probe, band, exp, stop_row=stop)
    scan = scan_frames(
        recording,
        idx,
        band,
        bead_diameter_px=d_opq,
        column_step=column_step,
        n_blocks=s.n_blocks,
        progress=progress,
        opaque=None
        if opaque["opaque_bed_beads"]
        else (opaque["grey"], opaque["diameter_px"], stop),
    )
    failures = scan.failures
    if len(failures) > 0.1 * n:
        raise ValueError(
            f"{source}: the water line was not found in {len(failures)} of {n} frames; "
            f"first failure: {failures[0]}"
        )
    if failures:
        log.warning("water line not found in %d of %d frames (%s)", len(failures), n, failures[0])
    mean_img, std_img = scan.moments.mean_image(), scan.moments.std_image()
    water = average_water_line(scan.water, source=source)
    x0, y0 = recording.roi_offset
    top = bed_search_top(water.rows, water.rows_std, band.thickness_px)
    bed = measure_bed_line(
        mean_img,
        std_img,
        scan.moments.block_means(),
        top_row=top,
        d_s_px=d_s_px,
        grey_level=s.bed_grey_level,
        occupancy=s.bed_occupancy,
        bottom_row=bottom,
        water_row=float(np.mean(water.rows)),
        source=source,
        definition=s.bed_definition,
        mean_log_img=scan.moments.mean_log_image(),
        block_log_means=scan.moments.block_log_means(),
        object_px=float(exp.d_l_px),
    )
    b_rows, b_std, g_bed, auto = bed.rows, bed.row_std, bed.grey_level, bed.auto
    # ---- physical units (full-frame rows)
    w_rows_full, b_rows_full = water.rows + y0, b_rows + y0
    w_mean, b_mean = float(np.mean(w_rows_full)), float(np.mean(b_rows_full))
    cal = Calibration.from_experiment(exp, recording.frame_shape[1], bed_row_px=b_mean)
    mmpp = exp.recording.mm_per_px
    h_w_mm = (b_mean - w_mean) * mmpp
    if h_w_mm <= 0:
        raise ValueError(
            f"{source}: the water line (row {w_mean:.1f}) is not above the bed line "
            f"(row {b_mean:.1f}); expected water over the bed (check the ROI and grey levels)"
        )
    w_std = water.frame_std
    h_w_std = math.hypot(w_std, b_std if math.isfinite(b_std) else 0.0) * mmpp
    n_blocks = scan.moments.n_blocks
    shape = mean_img.shape
    result = {
        "water_line": {
            **_line_record(cal, w_rows_full, w_std, band.grey_level, water.n_frames, "frames"),
            # per column, over frames: the amplitude of the surface waves
            "rows_std": np.nan_to_num(water.rows_std, nan=0.0),
        },
        "bed_line": {
            **_line_record(cal, b_rows_full, b_std, g_bed, n, f"{n_blocks} blocks of frames"),
            # what the line is, and the uncertainty of its mean row: over blocks of frames
            # (row_std), over the columns, and the standard error of row_mean combining both
            "definition": bed.definition,
            "row_std_columns": bed.row_std_columns,
            "row_sem": bed.row_sem,
            "z_mm_sem": bed.row_sem * mmpp,
        },
        "h_w_mm": h_w_mm,
        "h_w_std_mm": h_w_std,
        "h_b_mm": float(cal.h_b_mm),
        "z_origin": "bottom" if exp.recording.bottom_row is not None else "bed_line",
        "columns": (np.arange(shape[1]) + x0),
        "roi": list(recording.roi),
        "frames": {
            "start": idx.start,
            "stop": idx.stop,
            "step": idx.step,
            "n": n,
            "n_requested": int(s.n_frames),
            "n_recording": len(recording),
            "n_failed": len(failures),
        },
        "warnings": frame_warnings,
        "water_undetermined_fraction": water.undetermined_fraction,
        "method": {
            "water_band_rows": [band.row0 + y0, band.row1 + y0],
            "water_band_thickness_px": band.thickness_px,
            "water_grey_level_auto": s.water_grey_level is None,
            "air_grey": band.air_grey,
            "water_grey": band.water_grey,
            "surface_grey": band.surface_grey,
            "opaque_bead_diameter_px": d_opq,
            "column_step": column_step,
            "bed_grey_level_auto": s.bed_grey_level is None,
            "bed_occupancy": s.bed_occupancy,
            "bed_definition": bed.definition,
            "bed_auto": auto,
            "bed_opaque": opaque,
            "bed_search_rows": [top + y0, (bottom if bottom is not None else shape[0] - 1) + y0],
        },
    }
    return LinesMeasurement(result, mean_img, std_img)


def detect_lines(
    recording: FrameSequence,
    exp,
    *,
    n_frames: int | None = None,
    water_grey_level: float | None = None,
    bed_grey_level: float | None = None,
    bed_occupancy: float | None = None,
    n_blocks: int | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Mean water line and bed line of a recording (the content of ``lines.json``).

    Parameters
    ----------
    recording : flume.io.Recording
        The frames (cropped to the ROI).
    exp : Experiment
        Scale, bead sizes, ``bottom_row``; defaults from ``exp.processing.lines``.
    n_frames : int, optional
        Frames averaged, spread evenly over the recording (default ``lines.n_frames``, 1000);
        every frame of a shorter recording.
    water_grey_level, bed_grey_level : float, optional
        Imposed grey levels G_w and G_b (default: automatic, see the module docstring).
    bed_occupancy : float, optional
        Time fraction of bead cover at the bed line for the automatic G_b (default 0.5).
    n_blocks : int, optional
        Blocks of the frame sample over which the bed line's ``row_std`` is taken (default 8).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    dict
        ``water_line`` and ``bed_line`` (``row_mean``, ``row_std``, ``rows`` per column, ``z_mm``,
        ``z_mm_mean``, ``grey_level``, ``n_frames``), ``h_w_mm``, ``h_w_std_mm``, ``h_b_mm``,
        ``columns``, ``roi``, ``frames`` (the sample: ``start, stop, step, n``, with
        ``n_requested`` and ``n_recording``), ``warnings`` (fewer than :data:`MIN_FRAMES_LINES`
        frames) and the ``method`` parameters. Rows are full-frame image rows [px]. The water
        line's ``row_std`` is the standard deviation over frames of its column mean, ``rows_std``
        that over frames per column (the waves); the bed line's ``row_std`` is over blocks of
        frames (``row_std_over`` says which). ``h_w_std_mm`` combines both; it measures the
        fluctuations within one recording, not the spread between repetitions that table IV.3 of
        the thesis reports.

    Raises
    ------
    ValueError
        If the ROI shows no water surface or no bed, naming what is missing.
    """
    s = exp.processing.lines
    overrides = {
        "n_frames": n_frames,
        "water_grey_level": water_grey_level,
        "bed_grey_level": bed_grey_level,
        "bed_occupancy": bed_occupancy,
        "n_blocks": n_blocks,
    }
    s = replace(s, **{k: v for k, v in overrides.items() if v is not None})
    return measure_lines(recording, exp, s, progress=progress).lines
