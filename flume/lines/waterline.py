"""The water line of a recording (thesis IV.5, "Water line and bed line detection").

Per frame, then averaged over the frames of a sample (:func:`average_water_line`)
    Backlit, the water surface shows as a dark band (the meniscus on the front wall), darkest at
    the surface itself, with air above and water below. Each frame is smoothed and thresholded at
    a grey level ``G_w`` to highlight that band: the elevation ``max(G_w - I, 0)`` is zero in air
    and in clear water and forms a ridge along the surface. A watershed (scikit-image) seeded with
    the top and the bottom rows of a search band splits the band into "above" and "below", so that
    exactly one line per column separates them; it runs along the crest of the ridge, refined to
    sub-pixel by a parabola through the three pixels around the crest. The thesis takes the
    gradient of a thresholded step; here the highlighted surface is already a ridge, which is what
    the gradient of a step would be.

    Opaque beads touching the surface (dark blobs much thicker than the band, found by a
    morphological opening with a disc of half the opaque-bead diameter, :func:`opaque_bead_mask`)
    are masked out first; the columns where they touch the line are left undetermined (NaN), as
    are columns without a visible ridge and isolated jumps (a column further than ``max_jump_px``
    from the running median of its neighbours, as when a bead occludes the surface). The gaps are
    bridged by linear interpolation along the line (:func:`bridge_gaps`) for per-frame
    statistics, and filled by the other frames in the per-column average.

Search band (:func:`estimate_surface_band`)
    The rows searched are computed once per recording from a small sample of frames: the first
    row per column darker than the air level minus a quarter of the image contrast, with a
    margin. Restricting the watershed to it keeps the seeds in air and in clear water (never in
    the bed) and makes the per-frame work small. Within the band, the lines stage samples every
    ``d_s / 4``-th column (at most 8 px apart, ``column_step``) and only the crest of the ridge
    is flooded: the air, the clear water and the ridge's flanks connected to one side below a
    level are labelled at once by their connected components, which is what the watershed would
    do (:func:`flume.lines.ridge.watershed_below`, which the bed line uses too).

Many frames at once (:func:`detect_water_lines`)
    The lines stage detects the lines of a few tens of frames per call: on a band of ~70 x 200
    pixels the fixed costs of the NumPy, OpenCV and scikit-image calls were most of the time. Every
    step is done on the stack of the frames' bands and gives each frame's line of
    :func:`detect_water_line` to the bit.

The bed line is :mod:`flume.lines.bedline`; both lines of a recording, in one pass over its frames,
:mod:`flume.lines.measure`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from flume.lines.ridge import stack_rows as _stack_rows
from flume.lines.ridge import watershed_below

__all__ = [
    "MeanWaterLine",
    "SurfaceBand",
    "average_water_line",
    "bridge_gaps",
    "detect_water_line",
    "detect_water_lines",
    "estimate_surface_band",
    "opaque_bead_mask",
    "watershed_below",
]

_SMOOTH_SIGMA_PX = 1.0  # pre-smoothing against sensor noise; the lines are averaged anyway
#: half-width of OpenCV's Gaussian kernel for that sigma on float32 (ksize = 8 sigma + 1)
_SMOOTH_RADIUS_PX = round(8 * _SMOOTH_SIGMA_PX + 1) // 2
_CREST_HALF_WIDTH = 1  # half-width [px] of the stencil of the sub-pixel crest fit


@dataclass(frozen=True)
class SurfaceBand:
    """Rows searched for the water line and the grey level that highlights it.

    Attributes
    ----------
    row0, row1 : int
        First and last+1 rows of the search band (ROI rows).
    grey_level : float
        Grey level G_w below which a pixel belongs to the highlighted surface.
    air_grey, water_grey, surface_grey : float
        Levels measured on the sample: above the line, below it, and at the line (darkest).
    thickness_px : float
        Median thickness of the dark surface band [px].
    """

    row0: int
    row1: int
    grey_level: float
    air_grey: float
    water_grey: float
    surface_grey: float
    thickness_px: float


def _smooth(frame: np.ndarray) -> np.ndarray:
    return cv2.GaussianBlur(frame.astype(np.float32), (0, 0), _SMOOTH_SIGMA_PX)


def _smooth_stack(crops: np.ndarray) -> np.ndarray:
    """:func:`_smooth` of each image of a float32 stack (n, h, w), in one call: each image gets
    the rows OpenCV's default border (reflect-101) would add, as deep as the kernel reaches, so
    the stack blurs into the same values as the images one by one."""
    n, h, w = crops.shape
    r = _SMOOTH_RADIUS_PX
    if h <= r:
        return np.stack([_smooth(c) for c in crops])
    pad = np.empty((n, h + 2 * r, w), np.float32)
    pad[:, r : r + h] = crops
    pad[:, :r] = crops[:, r:0:-1]
    pad[:, r + h :] = crops[:, h - 2 : h - 2 - r : -1]
    out = cv2.GaussianBlur(pad.reshape(-1, w), (0, 0), _SMOOTH_SIGMA_PX)
    return out.reshape(n, h + 2 * r, w)[:, r : r + h]


def _check_frame(frame: np.ndarray, what: str) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.ndim != 2:
        raise ValueError(f"{what}: expected a 2-D grey frame, got shape {frame.shape}")
    if frame.shape[0] < 8 or frame.shape[1] < 2:
        raise ValueError(
            f"{what}: frame of shape {frame.shape} is too small (>= 8 rows, 2 columns)"
        )
    return frame


def _opaque_bead_masks(
    dark: np.ndarray, bead_diameter_px: float | None, column_step: int = 1
) -> np.ndarray | None:
    """:func:`opaque_bead_mask` of each frame of a stack ``(B, M, N)``, zero where a frame has no
    bead; None when none has.

    The frames are filtered as one image, separated by rows that act as OpenCV's default border
    (the largest value for the erosion, zero for the dilations): one call per stack instead of
    one per frame, the same pixels."""
    if not bead_diameter_px:
        return None
    k = max(3, round(0.5 * bead_diameter_px) | 1)
    kx = max(1, round(0.5 * bead_diameter_px / column_step) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kx, k))
    b, h, w = dark.shape
    sep = max(k // 2, 2)
    st = _stack_rows(dark.view(np.uint8), sep, 1)
    flat = st.reshape(-1, w)
    # the disc holds its central column: no pixel survives its erosion where none survives that
    # of a column of k pixels, a rectangle OpenCV erodes at a fraction of the disc's cost
    if not cv2.erode(flat, np.ones((k, 1), np.uint8)).any():
        return None
    cv2.erode(flat, kernel, dst=flat)
    st[:, h:] = 0
    blobs = cv2.dilate(flat, kernel).reshape(b, h + sep, w)
    blobs[:, h:] = 0
    if not blobs.any():
        return None
    # a frame without blobs stays empty (its opening is empty): same as no mask
    out = cv2.dilate(blobs.reshape(-1, w), np.ones((3, 3), np.uint8), iterations=2)
    return out.reshape(b, h + sep, w)[:, :h].view(bool)


def opaque_bead_mask(
    dark: np.ndarray, bead_diameter_px: float | None, column_step: int = 1
) -> np.ndarray | None:
    """Opaque beads in a thresholded frame: dark blobs that survive an opening with a disc of half
    their diameter, dilated by two pixels.

    Parameters
    ----------
    dark : (M, N) bool ndarray
        Pixels darker than the surface grey level.
    bead_diameter_px : float or None
        Opaque-bead diameter [px]; None or 0: no mask.
    column_step : int
        Columns between those of ``dark`` (a column-decimated frame): the disc is narrowed by it,
        so that it is the same disc in the full frame.

    Returns
    -------
    (M, N) bool ndarray or None
        The beads, or None when there are none.
    """
    masks = _opaque_bead_masks(np.asarray(dark, bool)[None], bead_diameter_px, column_step)
    return None if masks is None else masks[0].copy()


def detect_water_line(
    frame: np.ndarray,
    *,
    grey_level: float | None = None,
    mask: np.ndarray | None = None,
    band: tuple[int, int] | None = None,
    bead_diameter_px: float | None = None,
    max_jump_px: float | None = None,
    column_step: int = 1,
    frame_label: str = "frame",
) -> np.ndarray:
    """Water-line row per column of one frame, by thresholding and a watershed.

    Parameters
    ----------
    frame : (M, N) ndarray
        Grey frame (ROI), rows downward.
    grey_level : float, optional
        Grey level G_w highlighting the surface (pixels darker than it). Default: Otsu's threshold
        of the frame.
    mask : (M, N) bool ndarray, optional
        Pixels to ignore (True), e.g. a known intruder.
    band : (int, int), optional
        Rows ``row0:row1`` searched (default: the whole frame). Its top row must be in the air
        and its bottom row in the water (see :func:`estimate_surface_band`).
    bead_diameter_px : float, optional
        Diameter of the opaque beads [px]; opaque beads touching the surface are masked out.
    max_jump_px : float, optional
        A column further than this from the running median of the line is a jump (occlusion) and
        is left undetermined. Default: ``max(3, bead_diameter_px / 4)`` px, or 3 px.
    column_step : int
        Run the watershed on every ``column_step``-th column only (the cost is proportional to
        the pixels) and interpolate the line linearly in between; 1 (default) keeps every column.
        The water line is smooth over a few pixels, so 2-4 change the mean line by far less than
        a pixel.
    frame_label : str
        Name of the frame in error messages.

    Returns
    -------
    (N,) ndarray of float
        Row of the water line per column [px, ROI rows, sub-pixel]; NaN where undetermined
        (occluded by an opaque bead, no visible surface, a jump). Use :func:`bridge_gaps` to fill.

    Raises
    ------
    ValueError
        If the frame shows no water surface (no highlighted ridge in most columns), or the top
        row of the band is not in the air.
    """
    frame = _check_frame(frame, frame_label)
    if grey_level is None:
        from skimage.filters import threshold_otsu

        grey_level = float(threshold_otsu(frame))
    rows, errors = detect_water_lines(
        [frame],
        grey_level=grey_level,
        mask=mask,
        band=band,
        bead_diameter_px=bead_diameter_px,
        max_jump_px=max_jump_px,
        column_step=column_step,
        frame_labels=[frame_label],
    )
    if errors[0] is not None:
        raise ValueError(errors[0])
    return rows[0]


def detect_water_lines(
    frames: Sequence[np.ndarray],
    *,
    grey_level: float,
    mask: np.ndarray | None = None,
    band: tuple[int, int] | None = None,
    bead_diameter_px: float | None = None,
    max_jump_px: float | None = None,
    column_step: int = 1,
    frame_labels: Sequence[str] | None = None,
) -> tuple[np.ndarray, list[str | None]]:
    """:func:`detect_water_line` of several frames of one recording at once.

    The per-frame steps are those of :func:`detect_water_line`, on the stack of the frames' bands:
    each NumPy and OpenCV call and the watershed run once per stack, not once per frame (on a
    band of ~70 x 200 pixels the calls' fixed costs were most of the time). The watershed of the
    stack floods each frame from its own seeds (the frames are separated by unflooded rows): only
    the order in which equal elevations of different frames leave the queue changes.

    Parameters
    ----------
    frames : sequence of (M, N) ndarray
        Grey frames of the same shape.
    grey_level, mask, band, bead_diameter_px, max_jump_px, column_step
        As for :func:`detect_water_line` (``grey_level`` required; ``mask`` for every frame).
    frame_labels : sequence of str, optional
        Names of the frames in error messages (default ``frame 0``, ``frame 1``...).

    Returns
    -------
    rows : (n, N) ndarray of float
        Water-line row per frame and column [px, ROI rows]; NaN where undetermined, and in every
        column of a frame whose line was not found.
    errors : list of (str or None)
        Per frame: why its line was not found (the message :func:`detect_water_line` raises), or
        None.

    Raises
    ------
    ValueError
        If a frame is not a 2-D image like the first, or the band does not fit the frames.
    """
    labels = list(frame_labels) if frame_labels is not None else None
    if labels is None:
        labels = [f"frame {j}" for j in range(len(frames))]
    frames = [_check_frame(f, lab) for f, lab in zip(frames, labels, strict=True)]
    if not frames:
        raise ValueError("detect_water_lines: no frame given")
    shape = frames[0].shape
    for f, lab in zip(frames, labels, strict=True):
        if f.shape != shape:
            raise ValueError(f"{lab}: shape {f.shape} differs from the first frame's {shape}")
    r0, r1 = (0, shape[0]) if band is None else (int(band[0]), int(band[1]))
    if not 0 <= r0 < r1 - 3 <= shape[0] - 3:
        raise ValueError(f"{labels[0]}: band rows {r0}:{r1} do not fit a frame of {shape[0]} rows")
    full_width = shape[1]
    column_step = max(1, int(column_step))
    g = np.float32(grey_level)
    crops = np.empty((len(frames), r1 - r0, len(range(0, full_width, column_step))), np.float32)
    for j, f in enumerate(frames):  # one conversion pass, no uint8 stack
        crops[j] = f[r0:r1, ::column_step]
    n, h, w = crops.shape
    errors: list[str | None] = [None] * n
    sm = _smooth_stack(crops)
    elev = np.maximum(g - sm, 0.0)
    dark = elev > 0
    beads = _opaque_bead_masks(dark, bead_diameter_px, column_step)
    ignore = np.zeros_like(dark) if beads is None else beads.copy()
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)[:, ::column_step]
        if mask.shape != (shape[0], w):
            raise ValueError(
                f"{labels[0]}: mask shape {mask.shape} differs from frame shape {(shape[0], w)}"
            )
        ignore |= mask[None, r0:r1]
    top_ok = ~dark[:, 0] & ~ignore[:, 0]
    top_frac = top_ok.mean(axis=1)
    for j in np.flatnonzero(top_frac < 0.5):
        errors[j] = (
            f"{labels[j]}: row {r0} (top of the water-line search) is darker than the grey level "
            f"{grey_level:.1f} in {100 * (1 - top_frac[j]):.0f} % of the columns; expected air "
            "above the water surface (check the ROI and water_grey_level)"
        )
    rows = np.full((n, full_width), np.nan)
    live = np.flatnonzero(top_frac >= 0.5)
    if live.size == 0:
        return rows, errors
    if live.size < n:  # a frame that failed must not change the others' flooding
        crops, elev, ignore, top_ok = crops[live], elev[live], ignore[live], top_ok[live]
        beads = None if beads is None else beads[live]
    below = watershed_below(elev, top_ok, ~ignore[:, -1], ignore)
    has = below.any(axis=1)
    first = np.argmax(below, axis=1)  # first "below" pixel per column
    k, line = _crest_rows(elev, crops, g, first)
    m = _CREST_HALF_WIDTH
    ok = has & (np.maximum(g - np.take_along_axis(crops, k[:, None, :], axis=1)[:, 0], 0.0) > 0)
    ok_frac = ok.mean(axis=1)
    for jj in np.flatnonzero(ok_frac < 0.5):
        j = live[jj]
        errors[j] = (
            f"{labels[j]}: no water surface visible: only {100 * ok_frac[jj]:.0f} % of the "
            f"columns show a surface darker than the grey level {grey_level:.1f} between rows "
            f"{r0} and {r1}; expected a dark water-line band below the air (check the ROI and "
            "water_grey_level)"
        )
    ok &= (k > m) & (k < h - 1 - m)  # a crest at the band edge is the band, not the surface
    if beads is not None:
        near = np.clip(k[:, None, :] + np.arange(-3, 4)[None, :, None], 0, h - 1)
        ok &= ~np.take_along_axis(beads, near, axis=1).any(axis=1)
    line = np.where(ok, line + r0, np.nan)
    if max_jump_px is None:
        max_jump_px = max(3.0, 0.25 * bead_diameter_px) if bead_diameter_px else 3.0
    win = int(2 * (bead_diameter_px or 8) / column_step) | 1
    line = _drop_jumps(line, max_jump_px, win=max(win, 3))
    if column_step > 1:
        line = _every_column(line, full_width, column_step)
    found = np.array([errors[j] is None for j in live])
    rows[live[found]] = line[found]
    return rows, errors


def _crest_rows(
    elev: np.ndarray, crops: np.ndarray, grey_level: np.float32, first: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Crest of the highlighted ridge per frame and column: its pixel row ``k`` and sub-pixel row.

    The watershed boundary (``first``, the first "below" row) lies on the crest to a pixel; the
    crest pixel is the maximum of the smoothed elevation ``elev`` around it, then the vertex of a
    least-squares parabola through the unsmoothed elevation ``max(G_w - crops, 0)`` at k-m .. k+m
    (more smoothing would shift the crest of an asymmetric band, soft meniscus above and sharp edge
    below, towards the meniscus); it is taken at those pixels only. ``elev``, ``crops`` (the
    unsmoothed bands, float32): (n, h, w); ``first``: (n, w).
    """
    n, h, w = elev.shape
    # pixels by their flat index: one index array instead of take_along_axis's three
    base = (np.arange(n)[:, None, None] * h) * w + np.arange(w)[None, None, :]
    win = np.clip(first[:, None, :] + np.arange(-3, 3)[None, :, None], 0, h - 1)
    top = np.argmax(elev.take(base + win * w), axis=1)
    k = np.take_along_axis(win, top[:, None, :], axis=1)[:, 0]
    m = _CREST_HALF_WIDTH
    x = np.arange(-m, m + 1, dtype=np.float32)[None, :, None]
    y = crops.take(base + np.clip(k[:, None, :] + x.astype(int), 0, h - 1) * w)
    y = np.maximum(grey_level - y, 0.0)
    q = x**2 - np.mean(x**2)  # orthogonal to 1 and x on the symmetric stencil
    a = (q * y).sum(axis=1) / (q**2).sum()
    b = (x * y).sum(axis=1) / (x**2).sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.where(a < 0, -b / (2 * a), 0.0)
    return k, k + np.clip(off, -m, m)


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(x, xp, f)`` for each row ``f`` of ``fp`` (n, len(xp)), sorted ``xp`` shared,
    with the same arithmetic (the slope of the segment times the distance from its left end), so
    the same numbers; NumPy's interp takes one row at a time."""
    xp = np.asarray(xp, dtype=float)
    x = np.asarray(x, dtype=float)
    j = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 1)
    j1 = np.minimum(j + 1, xp.size - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (fp[:, j1] - fp[:, j]) / (xp[j1] - xp[j])
        out = slope * (x - xp[j]) + fp[:, j]
    at_node = (x == xp[j]) | (x >= xp[-1]) | (j1 == j)
    out[:, at_node] = fp[:, j[at_node]]
    out[:, x < xp[0]] = fp[:, :1]
    return out


def _bridge_rows(rows: np.ndarray) -> np.ndarray:
    """:func:`bridge_gaps` of each row of ``rows`` (n, N), the same numbers as ``np.interp``."""
    rows = np.asarray(rows, dtype=float)
    valid = np.isfinite(rows)
    out = rows.copy()
    gaps = ~valid & valid.any(axis=1, keepdims=True)
    if not gaps.any():
        return out
    n = rows.shape[1]
    x = np.arange(n)
    prev = np.maximum.accumulate(np.where(valid, x, -1), axis=1)
    nxt = np.minimum.accumulate(np.where(valid, x, n)[:, ::-1], axis=1)[:, ::-1]
    f, c = np.nonzero(gaps)
    p, q = prev[f, c], nxt[f, c]
    left, right = p < 0, q >= n
    p_safe, q_safe = np.where(left, q, p), np.where(right, p, q)
    y0, y1 = rows[f, p_safe], rows[f, q_safe]
    with np.errstate(invalid="ignore", divide="ignore"):
        val = (y1 - y0) / (q_safe - p_safe).astype(float) * (c - p_safe).astype(float) + y0
    val = np.where(left | right, np.where(left, y1, y0), val)
    out[f, c] = val
    return out


def _every_column(rows: np.ndarray, width: int, column_step: int) -> np.ndarray:
    """Lines (n, w) found on every ``column_step``-th column, interpolated back to every column;
    the columns next to a gap stay gaps."""
    x = np.arange(width)
    xs = np.arange(0, width, column_step)
    filled = _interp_rows(x, xs, _bridge_rows(rows))
    # a column between two detected ones is a gap when either is (interpolating the gap
    # indicator and keeping what is above 0, said without the interpolation)
    gap = ~np.isfinite(rows)
    j = np.minimum(x // column_step, xs.size - 1)
    near_gap = gap[:, j] | (gap[:, np.minimum(j + 1, xs.size - 1)] & (x > xs[j]))
    return np.where(near_gap, np.nan, filled)


def _drop_jumps(rows: np.ndarray, max_jump_px: float, win: int) -> np.ndarray:
    """NaN the columns further than ``max_jump_px`` from the running median of their line (each
    row of ``rows``, (n, w), a frame's line; lines with fewer than 3 known columns unchanged)."""
    valid = np.isfinite(rows)
    filled = _bridge_rows(rows)
    # the running median of scipy.ndimage.median_filter(mode="nearest") along each line, as the
    # middle of each window partitioned: the same values, one call for all the lines
    win = min(win, rows.shape[1])
    half = win // 2
    padded = np.pad(filled, ((0, 0), (half, win - 1 - half)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(padded, win, axis=1)
    med = np.partition(windows, half, axis=2)[:, :, half]
    jump = np.abs(filled - med) > max_jump_px
    jump[valid.sum(axis=1) < 3] = False
    out = rows.copy()
    out[jump] = np.nan
    return out


def bridge_gaps(rows: np.ndarray) -> np.ndarray:
    """Fill NaN columns of a line by linear interpolation (constant beyond the ends).

    Parameters
    ----------
    rows : (N,) ndarray
        Row per column, NaN where undetermined.

    Returns
    -------
    (N,) ndarray
        A copy with the gaps bridged; all NaN if no column is known.
    """
    rows = np.asarray(rows, dtype=float)
    valid = np.isfinite(rows)
    if valid.all() or not valid.any():
        return rows.copy()
    x = np.arange(rows.size)
    return np.interp(x, x[valid], rows[valid])


def _sample_lines(
    frames: list[np.ndarray], grey_level: float, band: tuple[int, int], bead_diameter_px
) -> list[np.ndarray | None]:
    """The water line of each frame (None where not found), in one call when the frames allow."""
    try:
        rows, errors = detect_water_lines(
            frames, grey_level=grey_level, band=band, bead_diameter_px=bead_diameter_px
        )
        return [r if e is None else None for r, e in zip(rows, errors, strict=True)]
    except ValueError:  # frames of several shapes, a band that does not fit: one by one
        out = []
        for f in frames:
            try:
                out.append(
                    detect_water_line(
                        f, grey_level=grey_level, band=band, bead_diameter_px=bead_diameter_px
                    )
                )
            except ValueError:
                out.append(None)
        return out


def _first_true(a: np.ndarray) -> np.ndarray:
    """``np.argmax(a, axis=0)`` of a 2-D bool array (first True row per column, 0 if none), by
    OpenCV's reduction (the same first index, without NumPy's transposed copy)."""
    return cv2.reduceArgMax(np.ascontiguousarray(a).view(np.uint8), 0).ravel().astype(np.intp)


def _percentiles(a: np.ndarray, qs: Sequence[float]) -> np.ndarray:
    """``np.percentile(a, qs)`` (its default, linear method): the same numbers, at a fraction of
    the cost on a whole frame.

    NumPy partitions all the values around the two order statistics each percentile needs. Here
    a sorted sample of every 64th value says in which narrow range of values each lies; the
    values in that range are counted and partitioned exactly, and NumPy's interpolation formula
    is applied to the same two values (checked against ``np.percentile`` in the tests). A range
    that does not hold the statistic falls back to the full partition.
    """
    x = np.ascontiguousarray(a, dtype=np.float32).ravel()
    n = x.size
    vi = (n - 1) * (np.asarray(qs, dtype=float) / 100)
    prev = np.floor(vi)
    nxt = prev + 1
    above = vi >= n - 1
    prev[above], nxt[above] = -1, -1
    want = sorted({int(i) % n for i in np.concatenate([prev, nxt])})
    step = 64
    sample = np.sort(x[::step])
    stats: dict[int, np.float32] = {}
    windows: list[tuple[int, int, list[int]]] = []  # sample ranges, overlapping ones merged
    for k in want:  # ascending
        r = k / step
        spread = 4 * math.sqrt(r + 1) + 2  # binomial spread of the sample rank, with margin
        i0 = int(max(0, math.floor(r - spread)))
        i1 = int(min(sample.size - 1, math.ceil(r + spread)))
        if windows and i0 <= windows[-1][1]:
            windows[-1] = (windows[-1][0], max(i1, windows[-1][1]), [*windows[-1][2], k])
        else:
            windows.append((i0, i1, [k]))
    for i0, i1, ks in windows:
        v0, v1 = sample[i0], sample[i1]
        below = int(np.count_nonzero(x < v0))
        sel = x[(x >= v0) & (x <= v1)]
        inside = [k for k in ks if below <= k < below + sel.size]
        if inside:
            part = np.partition(sel, [k - below for k in inside])
            stats.update({k: part[k - below] for k in inside})
    if len(stats) < len(want):
        part = np.partition(x, want)
        stats = {k: part[k] for k in want}
    previous = np.array([stats[int(i) % n] for i in prev], dtype=x.dtype)
    following = np.array([stats[int(i) % n] for i in nxt], dtype=x.dtype)
    gamma = vi - prev
    # NumPy's _lerp, operation for operation
    diff = following - previous
    out = np.add(previous, diff * gamma)
    np.subtract(following, diff * (1 - gamma), out=out, where=gamma >= 0.5)
    return out


def estimate_surface_band(
    frames: list[np.ndarray] | np.ndarray,
    *,
    grey_level: float | None = None,
    bead_diameter_px: float | None = None,
) -> SurfaceBand:
    """Search band and grey level of the water line, from a sample of frames (once per recording).

    Parameters
    ----------
    frames : sequence of (M, N) ndarray
        A few frames spread over the recording (tens are enough).
    grey_level : float, optional
        Imposed grey level G_w; default: half-way between the surface (its darkest level, median
        over columns and frames) and the dimmer of air and water.
    bead_diameter_px : float, optional
        Opaque-bead diameter [px], used to mask beads touching the surface.

    Returns
    -------
    SurfaceBand

    Raises
    ------
    ValueError
        If the top of the ROI is not air or no surface is found.
    """
    frames = [_check_frame(f, f"sample frame {i}") for i, f in enumerate(frames)]
    if not frames:
        raise ValueError("estimate_surface_band: no frame given; expected a sample of frames")
    firsts, runs, airs, lows = [], [], [], []
    smoothed = []
    for i, f in enumerate(frames):
        sm = _smooth(f)
        smoothed.append(sm)
        air = float(np.median(sm[:2]))
        low, bright = (float(v) for v in _percentiles(sm, (1, 99)))
        if bright - low < 10:
            raise ValueError(
                f"sample frame {i}: no contrast (grey {low:.0f} to {bright:.0f}); expected bright "
                "air at the top of the ROI and a darker water surface below it"
            )
        if air < 0.5 * (low + bright):
            raise ValueError(
                f"sample frame {i}: the top rows of the ROI are dark ({air:.0f} grey, frame range "
                f"{low:.0f}-{bright:.0f}); expected air above the water line (move the ROI top "
                "above the water surface)"
            )
        # first row per column clearly darker than the air: a quarter of the contrast below it
        t0 = air - 0.25 * (air - low)
        dark = sm < t0
        has = dark.any(axis=0)
        if has.mean() < 0.5:
            raise ValueError(
                f"sample frame {i}: ROI without water surface: {100 * (1 - has.mean()):.0f} % of the "
                f"columns never get darker than {t0:.0f} grey; expected a dark water-line band"
            )
        top = _first_true(dark)
        # thickness of that first dark run: rows until the column is bright again
        after = np.arange(dark.shape[0])[:, None] > top[None, :]
        end = _first_true(after & ~dark)
        runs.append(np.where(has & (end > top), end - top, np.nan))
        firsts.append(np.where(has, top, np.nan))
        airs.append(air)
        lows.append(low)
    first = np.concatenate(firsts)
    lo, hi = np.nanpercentile(first, [2, 98])
    run = float(np.nanmedian(np.concatenate(runs))) if np.isfinite(runs[0]).any() else 4.0
    # margins: the sample may miss the highest and lowest waves; the band must reach below the
    # darkest row (about one run below the first dark row) into clear water
    pad = max(4.0, 0.5 * (hi - lo), run)
    n_rows = frames[0].shape[0]
    band0 = int(max(0, math.floor(lo - pad)))
    band1 = int(min(n_rows, math.ceil(hi + run + pad)))
    air = float(np.median(airs))
    g0 = air - 0.5 * (air - float(np.median(lows))) if grey_level is None else float(grey_level)
    # measure the surface and water levels on the detected lines, then set G_w between them
    surf, water = [], []
    for rows, sm in zip(_sample_lines(frames[:16], g0, (band0, band1), bead_diameter_px), smoothed):
        if rows is None:
            continue
        cols = np.flatnonzero(np.isfinite(rows))
        r = np.rint(rows[cols]).astype(int)
        surf.append(np.median(sm[r, cols]))
        below = np.clip(r + math.ceil(run), 0, n_rows - 1)
        water.append(np.median(sm[below, cols]))
    if not surf:
        raise ValueError(
            f"no water surface found in {len(frames)} sample frames with grey level {g0:.1f} "
            f"between rows {band0} and {band1}; set water_grey_level or check the ROI"
        )
    s_grey, w_grey = float(np.median(surf)), float(np.median(water))
    if grey_level is None:
        grey_level = s_grey + 0.5 * (min(air, w_grey) - s_grey)
    return SurfaceBand(band0, band1, float(grey_level), air, w_grey, s_grey, run)


@dataclass(frozen=True)
class MeanWaterLine:
    """The water line of a frame sample, averaged over frames.

    Attributes
    ----------
    rows : (N,) ndarray
        Time-averaged row per column [px], gaps bridged.
    rows_std : (N,) ndarray
        Standard deviation over frames per column [px] (the surface waves), NaN where never seen.
    frame_means : (n,) ndarray
        Column mean of each frame's bridged line [px] (frames with a line only).
    frame_std : float
        Standard deviation of ``frame_means`` [px] (NaN for fewer than 2 frames).
    n_frames : int
        Frames with a line in at least one column.
    undetermined_fraction : float
        Fraction of the columns and frames without a line.
    """

    rows: np.ndarray
    rows_std: np.ndarray
    frame_means: np.ndarray
    frame_std: float
    n_frames: int
    undetermined_fraction: float


def average_water_line(water: np.ndarray, *, source: str = "recording") -> MeanWaterLine:
    """Per-column time average of per-frame water lines, and their fluctuations.

    Parameters
    ----------
    water : (n, N) ndarray
        Row per frame and column [px], NaN where undetermined (:func:`detect_water_line`).
    source : str
        Name of the recording in error messages.

    Returns
    -------
    MeanWaterLine

    Raises
    ------
    ValueError
        If the line is undetermined in half of the columns and frames or more.
    """
    valid = np.isfinite(water)
    if valid.mean() < 0.5:
        raise ValueError(
            f"{source}: the water line is undetermined in {100 * (1 - valid.mean()):.0f} % "
            "of the columns and frames (occlusions or no visible surface); check the ROI and "
            "water_grey_level"
        )
    rows = bridge_gaps(np.nanmean(np.where(valid, water, np.nan), axis=0))
    frame_means = np.array([np.mean(bridge_gaps(r)) for r in water if np.isfinite(r).any()])
    frame_std = float(np.std(frame_means)) if frame_means.size > 1 else float("nan")
    return MeanWaterLine(
        rows=rows,
        rows_std=np.nanstd(water, axis=0),
        frame_means=frame_means,
        frame_std=frame_std,
        n_frames=int(valid.any(axis=1).sum()),
        undetermined_fraction=float(1 - valid.mean()),
    )
