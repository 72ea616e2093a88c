"""Opaque beads of a recording, frame by frame, and the trajectory tables' physical columns.

- :func:`detect_all`: every opaque bead of the intruder's diameter in every (strided) frame
  (mixtures, several intruders, the 2D real frames); the ``track`` stage links them with trackpy
  (:mod:`flume.linking`).
- :func:`to_physical`: ``t_s``, ``x_mm``, ``z_mm`` (and ``depth_mm``) in the columns of
  :data:`TRACK_COLUMNS`.

The single intruder is followed by the window tracker of :mod:`flume.intruder_tracker`; the
stage itself (run directory, figures, sub-command) is :mod:`flume.stages.track`.
"""

from __future__ import annotations

import logging

import numpy as np
import pandas as pd

from flume.detection import DETECTION_COLUMNS, RayGeometry, detect_opaque_beads, estimate_levels
from flume.progress import progress_bar

__all__ = ["TRACK_COLUMNS", "detect_all", "to_physical"]

log = logging.getLogger(__name__)

#: columns of tracks.csv (intruder.csv adds depth_mm)
TRACK_COLUMNS = [
    "frame",
    "t_s",
    "particle",
    "x_px",
    "y_px",
    "x_mm",
    "z_mm",
    "sigma_px",
    "diameter_px",
    "visible_fraction",
    "reliable",
]


def detect_all(
    recording,
    *,
    diameter_px: float,
    every: int = 1,
    start: int = 0,
    stop: int | None = None,
    max_row: float | None = None,
    min_visible_fraction: float = 0.6,
    progress: bool = True,
    batched: bool = True,
) -> pd.DataFrame:
    """Every opaque bead of diameter ``diameter_px`` in every ``every``-th frame.

    The grey levels are estimated once, on the first frame, so that the threshold is the same for
    the whole recording. Returns ``frame`` plus :data:`flume.detection.DETECTION_COLUMNS` in
    full-frame pixels. ``batched``: refine the candidates of a frame together
    (:func:`flume.detection.detect_opaque_beads`).
    """
    if every < 1:
        raise ValueError(f"every = {every!r}; expected a stride of at least 1 frame")
    x_off, y_off = recording.roi_offset
    crop_max_row = None if max_row is None else max_row - y_off
    rays = RayGeometry.for_radius(0.5 * diameter_px)
    idx = recording.indices(start, stop, every)
    levels = None
    parts = []
    for i, frame in progress_bar(
        recording.iter_frames(start, stop, every), len(idx), progress, "detect"
    ):
        if levels is None:
            levels = estimate_levels(frame, diameter_px=diameter_px)
        det = detect_opaque_beads(
            frame,
            diameter_px=diameter_px,
            levels=levels,
            max_row=crop_max_row,
            min_visible_fraction=min_visible_fraction,
            rays=rays,
            batched=batched,
        )
        det.insert(0, "frame", int(i))
        parts.append(det)
    cols = ["frame", *DETECTION_COLUMNS]
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)
    df = df[cols]
    df["x_px"] = df["x_px"].astype(float) + x_off
    df["y_px"] = df["y_px"].astype(float) + y_off
    df["frame"] = df["frame"].astype(np.int64)
    df["reliable"] = df["reliable"].astype(bool)
    df.attrs.update(frames_searched=len(idx))
    return df


def to_physical(tracks: pd.DataFrame, calibration) -> pd.DataFrame:
    """``tracks`` with ``t_s``, ``x_mm``, ``z_mm`` (and ``depth_mm`` when the bed line is known),
    columns in the order of :data:`TRACK_COLUMNS`. ``calibration`` is a
    :class:`flume.calibration.Calibration`, or None (then the physical columns are NaN)."""
    if calibration is not None:
        out = calibration.to_physical(tracks)
    else:
        out = tracks.copy()
        for c in ("t_s", "x_mm", "z_mm"):
            out[c] = np.nan
    if "depth_mm" not in out:
        out["depth_mm"] = np.nan
    extra = [c for c in out.columns if c not in TRACK_COLUMNS and c != "depth_mm"]
    return out[[*TRACK_COLUMNS, "depth_mm", *extra]]
