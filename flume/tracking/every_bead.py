"""Opaque beads of a recording, frame by frame, and the trajectory tables' physical columns.

- :func:`detect_all`: every opaque bead of the intruder's diameter in every (strided) frame
  (mixtures, several intruders, the 2D real frames); the ``track`` stage links them with trackpy
  (:mod:`flume.tracking.linking`).
- :func:`to_physical`: ``t_s``, ``x_mm``, ``z_mm`` (and ``depth_mm``) in the columns of
  :data:`TRACK_COLUMNS`.

The single intruder is followed by the window tracker of :mod:`flume.tracking.intruder`; the
stage itself (run directory, figures, sub-command) is :mod:`flume.stages.track`.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Iterator
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pandas as pd

from flume.config import TrackSettings
from flume.memory import keep_freed_memory
from flume.progress import progress_bar
from flume.tracking.candidates import (
    DETECTION_COLUMNS,
    Levels,
    as_float,
    disc_peaks,
    estimate_levels,
    greedy_keep,
)
from flume.tracking.refine import RayGeometry, refine_bead
from flume.tracking.refine_frame import FRAME_FIT_COLUMNS, refine_frame

if TYPE_CHECKING:
    from flume.io import FrameSequence

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.TrackSettings`
_TRACK = TrackSettings()

__all__ = ["TRACK_COLUMNS", "detect_all", "detect_opaque_beads", "iter_detect_all", "to_physical"]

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


def detect_opaque_beads(
    frame: np.ndarray,
    *,
    diameter_px: float,
    levels: Levels | None = None,
    exclude: np.ndarray | None = None,
    max_row: float | None = None,
    min_peak: float = 0.55,
    min_separation: float = 0.6,
    max_transmission: float = _TRACK.max_transmission,
    min_visible_fraction: float = _TRACK.min_visible_fraction,
    size_tolerance: float = _TRACK.size_tolerance,
    keep_outside: bool = False,
    rays: RayGeometry | None = None,
    batched: bool = True,
) -> pd.DataFrame:
    """Every opaque bead of diameter ``diameter_px`` in a grey frame.

    Parameters
    ----------
    frame : (H, W) ndarray
        Grey frame (uint8, uint16 or float).
    diameter_px : float
        Nominal bead diameter D [px] (``d_l_mm / mm_per_px``).
    levels : Levels, optional
        Recording grey levels; estimated from this frame when omitted.
    exclude : (H, W) bool ndarray, optional
        True where nothing may be detected (e.g. the flume base); a detection whose centre falls in
        it is dropped.
    max_row : float, optional
        Largest admissible centre row [px] (e.g. the flume bottom row minus half a radius: no bead
        centre lies in the bottom wall).
    min_peak : float
        Least distance-transform peak, in units of the nominal radius, for a candidate.
    min_separation : float
        Least distance between two candidates, in units of D.
    max_transmission : float
        An opaque bead's interior (lower quartile inside 0.6 R) transmits at most this fraction
        of the backlight (black glass: ~0; overlapping transparent-bead rims: 0.3 and more); a
        frame whose darkest half-bead patch transmits more has no opaque bead. Also the least
        transmission of a non-opaque object for ``visible_fraction`` (see :func:`refine_bead`).
    min_visible_fraction : float
        Detections seeing less of their disc are kept but marked unreliable; below half of it
        (or a centre outside the frame, unless ``keep_outside``) they are dropped.
    size_tolerance : float
        Beads whose fitted diameter differs from ``diameter_px`` by more than this fraction are
        other beads (another size class) and are dropped.
    keep_outside : bool
        Keep beads whose fitted centre lies outside the frame (cut by the border).
    rays : RayGeometry, optional
        Precomputed ray geometry (built from ``diameter_px`` when omitted).
    batched : bool
        Refine all the candidates of the frame together (:func:`refine_frame`, beads cut by
        the border and consensus fits included); the results are those of bead-by-bead
        refinement (``False``, :func:`refine_bead`) to floating-point round-off.

    Returns
    -------
    DataFrame
        One row per bead: ``x_px, y_px`` [px], ``sigma_px`` (centre standard deviation) [px],
        ``diameter_px`` (fitted) [px], ``visible_fraction`` [1], ``score`` (distance-map peak / R,
        1 for a free disc) [1], ``reliable`` [bool].
    """
    if not np.isfinite(diameter_px) or diameter_px < 4:
        raise ValueError(f"diameter_px = {diameter_px!r}; expected a finite bead diameter >= 4 px")
    img = as_float(frame)
    H, W = img.shape
    if exclude is not None and exclude.shape != img.shape:
        raise ValueError(
            f"exclude mask has shape {exclude.shape}; expected the frame shape {img.shape}"
        )
    R0 = 0.5 * diameter_px
    if levels is None:
        levels = estimate_levels(img, diameter_px=diameter_px)
    if levels.transmission > max_transmission:
        log.debug(
            "darkest patch transmits %.2f of the backlight: no opaque bead", levels.transmission
        )
        return _empty()
    rays = rays or RayGeometry.for_radius(R0)
    mask = (img < levels.threshold).astype(np.uint8)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    peaks = disc_peaks(dist, min_peak * R0, min_separation * diameter_px)
    refine = functools.partial(
        _refine_many,
        img,
        rays=rays,
        levels=levels,
        min_visible_fraction=min_visible_fraction,
        max_transmission=max_transmission,
        batched=batched,
    )
    if not len(peaks):
        return _empty()
    fits = refine(peaks[:, 1].astype(float), peaks[:, 0].astype(float), R0, 0.1, 2)
    fits["score"] = dist[peaks[:, 0], peaks[:, 1]].astype(float) / R0
    # an opaque bead blocks the backlight: its interior must be as dark as the recording's
    # opaque level allows (dense overlaps of transparent-bead rims are dark)
    keep = fits.pop("found") & (fits["interior_transmission"] <= max_transmission)
    # Second pass with the apparent radius of this frame (median of well-seen beads) as a strong
    # prior, so partly seen beads are fitted with the right size.
    keep &= np.abs(fits["diameter_px"] - diameter_px) <= size_tolerance * diameter_px
    fits = {k: v[keep] for k, v in fits.items()}
    good = (fits["arc_fraction"] > 0.5) & fits["reliable"]
    if good.any():
        r_app = float(np.median(fits["diameter_px"][good])) / 2
        score = fits["score"]
        fits = refine(fits["x_px"], fits["y_px"], r_app, 0.03, 1)
        fits["score"] = score
        found = fits.pop("found")
        fits = {k: v[found] for k, v in fits.items()}
    if not len(fits["x_px"]):
        return _empty()
    fits = _deduplicate(fits, 0.5 * diameter_px)
    x, y = fits["x_px"], fits["y_px"]
    keep = fits["visible_fraction"] >= 0.5 * min_visible_fraction
    if not keep_outside:
        keep &= (x >= -0.5) & (x <= W - 0.5) & (y >= -0.5) & (y <= H - 0.5)
    if max_row is not None:
        keep &= y <= max_row
    if exclude is not None:
        ri = np.clip(np.round(y).astype(int), 0, H - 1)
        ci = np.clip(np.round(x).astype(int), 0, W - 1)
        keep &= ~exclude[ri, ci]
    return pd.DataFrame({c: fits[c][keep] for c in DETECTION_COLUMNS})


def _refine_many(
    img: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    radius_prior_px: float,
    radius_prior_sigma: float,
    iterations: int,
    *,
    rays: RayGeometry,
    levels: Levels,
    min_visible_fraction: float,
    max_transmission: float,
    batched: bool,
) -> dict[str, np.ndarray]:
    """:func:`refine_bead` at every start ``(x, y)`` of one frame, as the arrays of
    :func:`refine_frame` (``found`` and :data:`FRAME_FIT_COLUMNS`): all the candidates at once
    (``batched``), or bead by bead.

    Why: bead by bead, a dense 2D frame (~350 candidates, three passes) costs ~130 small NumPy
    calls per fit, about a second per frame; batched, each step is one call over the rays of
    all the candidates."""
    kw = dict(
        rays=rays,
        levels=levels,
        radius_prior_px=radius_prior_px,
        radius_prior_sigma=radius_prior_sigma,
        min_visible_fraction=min_visible_fraction,
        max_transmission=max_transmission,
        iterations=iterations,
    )
    if batched:
        return refine_frame(img, x, y, **kw)
    fits = [refine_bead(img, float(a), float(b), **kw) for a, b in zip(x, y)]
    out = {"found": np.array([f is not None for f in fits], dtype=bool)}
    for k in FRAME_FIT_COLUMNS:
        dtype = bool if k in ("reliable", "well_fitted") else int if k == "n_edge" else float
        out[k] = np.array([f[k] if f is not None else 0 for f in fits], dtype=dtype)
    return out


def _deduplicate(fits: dict[str, np.ndarray], min_dist: float) -> dict[str, np.ndarray]:
    """Two candidates that converged onto the same bead: keep the better-seen one (most edge
    points, then the highest distance-map peak; the first of equals). Returns the kept ones in
    row order (``y_px``, then ``x_px``)."""
    order = np.lexsort((-fits["score"], -fits["n_edge"]))  # stable, as pandas' sort_values
    xy = np.column_stack([fits["x_px"], fits["y_px"]])[order]
    kept = order[greedy_keep(xy, min_dist)]
    kept = kept[np.lexsort((fits["x_px"][kept], fits["y_px"][kept]))]
    return {k: v[kept] for k, v in fits.items()}


def _empty() -> pd.DataFrame:
    return pd.DataFrame(
        {c: pd.Series(dtype=bool if c == "reliable" else float) for c in DETECTION_COLUMNS}
        | {"n_edge": pd.Series(dtype=int), "arc_fraction": pd.Series(dtype=float)}
    )


def iter_detect_all(
    recording: FrameSequence,
    *,
    diameter_px: float,
    every: int = _TRACK.every,
    start: int = 0,
    stop: int | None = None,
    max_row: float | None = None,
    min_visible_fraction: float = _TRACK.min_visible_fraction,
    progress: bool = True,
    batched: bool = True,
) -> Iterator[pd.DataFrame]:
    """:func:`detect_all` as a stream: one table per frame read (``frame`` plus
    :data:`flume.tracking.candidates.DETECTION_COLUMNS` in full-frame pixels), in frame order,
    so that an hour of detections never needs to be held (``--mode all`` links them as they come,
    :func:`flume.tracking.linking.link_detections_iter`). Frames left out by the bad-frames
    policy yield nothing."""
    if every < 1:
        raise ValueError(f"every = {every!r}; expected a stride of at least 1 frame")
    # the same few-MB temporaries for every frame: kept in the heap, not page-faulted again
    # for each frame (~20 % of the detection on the real 2D frames; flume.memory)
    keep_freed_memory()
    x_off, y_off = recording.roi_offset
    crop_max_row = None if max_row is None else max_row - y_off
    rays = RayGeometry.for_radius(0.5 * diameter_px)
    idx = recording.indices(start, stop, every)
    levels = None
    cols = ["frame", *DETECTION_COLUMNS]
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
        det = det[cols]
        det["x_px"] = det["x_px"].astype(float) + x_off
        det["y_px"] = det["y_px"].astype(float) + y_off
        det["frame"] = det["frame"].astype(np.int64)
        det["reliable"] = det["reliable"].astype(bool)
        yield det


def detect_all(recording: FrameSequence, *, diameter_px: float, **kwargs) -> pd.DataFrame:
    """Every opaque bead of diameter ``diameter_px`` in every ``every``-th frame.

    The grey levels are estimated once, on the first frame, so that the threshold is the same for
    the whole recording. Returns ``frame`` plus :data:`flume.tracking.candidates.DETECTION_COLUMNS`
    in full-frame pixels. Keyword arguments: those of :func:`iter_detect_all` (``every``,
    ``start``, ``stop``, ``max_row`` [px], ``min_visible_fraction``, ``progress``, ``batched``:
    refine the candidates of a frame together, :func:`detect_opaque_beads`).
    """
    parts = list(iter_detect_all(recording, diameter_px=diameter_px, **kwargs))
    cols = ["frame", *DETECTION_COLUMNS]
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)
    df["frame"] = df["frame"].astype(np.int64)
    df["reliable"] = df["reliable"].astype(bool)
    idx = recording.indices(
        kwargs.get("start", 0), kwargs.get("stop"), kwargs.get("every", _TRACK.every)
    )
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
