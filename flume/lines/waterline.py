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
    ``d_s / 4``-th column (at most 8 px apart, ``column_step``) and only the dark pixels are
    flooded: the air and the clear water connected to one seed row are labelled at once by
    their connected components, which is what the watershed would do (:func:`watershed_below`,
    which the bed line uses too).

The bed line is :mod:`flume.lines.bedline`; both lines of a recording, in one pass over its frames,
:mod:`flume.lines.measure`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from skimage.segmentation import watershed

__all__ = [
    "MeanWaterLine",
    "SurfaceBand",
    "average_water_line",
    "bridge_gaps",
    "detect_water_line",
    "estimate_surface_band",
    "opaque_bead_mask",
    "watershed_below",
]

_SMOOTH_SIGMA_PX = 1.0  # pre-smoothing against sensor noise; the lines are averaged anyway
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


def _check_frame(frame: np.ndarray, what: str) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.ndim != 2:
        raise ValueError(f"{what}: expected a 2-D grey frame, got shape {frame.shape}")
    if frame.shape[0] < 8 or frame.shape[1] < 2:
        raise ValueError(
            f"{what}: frame of shape {frame.shape} is too small (>= 8 rows, 2 columns)"
        )
    return frame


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
    if not bead_diameter_px:
        return None
    k = max(3, round(0.5 * bead_diameter_px) | 1)
    kx = max(1, round(0.5 * bead_diameter_px / column_step) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kx, k))
    blobs = cv2.morphologyEx(dark.astype(np.uint8), cv2.MORPH_OPEN, kernel)
    if not blobs.any():
        return None
    return cv2.dilate(blobs, np.ones((3, 3), np.uint8), iterations=2).astype(bool)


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
    r0, r1 = (0, frame.shape[0]) if band is None else (int(band[0]), int(band[1]))
    if not 0 <= r0 < r1 - 3 <= frame.shape[0] - 3:
        raise ValueError(
            f"{frame_label}: band rows {r0}:{r1} do not fit a frame of {frame.shape[0]} rows"
        )
    if grey_level is None:
        from skimage.filters import threshold_otsu

        grey_level = float(threshold_otsu(frame))
    full_width = frame.shape[1]
    column_step = max(1, int(column_step))
    if column_step > 1:
        frame = frame[:, ::column_step]
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)[:, ::column_step]
    sm = _smooth(frame[r0:r1])
    elev = np.maximum(np.float32(grey_level) - sm, 0.0)
    dark = elev > 0
    beads = opaque_bead_mask(dark, bead_diameter_px, column_step)
    ignore = np.zeros_like(dark) if beads is None else beads
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != frame.shape:  # both already subsampled
            raise ValueError(
                f"{frame_label}: mask shape {mask.shape} differs from frame shape {frame.shape}"
            )
        ignore = ignore | mask[r0:r1]
    h, w = sm.shape
    top_ok = ~dark[0] & ~ignore[0]
    if top_ok.mean() < 0.5:
        raise ValueError(
            f"{frame_label}: row {r0} (top of the water-line search) is darker than the grey level "
            f"{grey_level:.1f} in {100 * (1 - top_ok.mean()):.0f} % of the columns; expected air above "
            "the water surface (check the ROI and water_grey_level)"
        )
    below = watershed_below(elev, top_ok, ~ignore[-1], ignore)
    has = below.any(axis=0)
    first = np.argmax(below, axis=0)  # first "below" pixel per column
    cols = np.arange(w)
    raw = np.maximum(np.float32(grey_level) - frame[r0:r1].astype(np.float32), 0.0)
    k, rows = _crest_rows(elev, raw, first)
    m = _CREST_HALF_WIDTH
    ok = has & (raw[k, cols] > 0)
    if ok.mean() < 0.5:
        raise ValueError(
            f"{frame_label}: no water surface visible: only {100 * ok.mean():.0f} % of the columns "
            f"show a surface darker than the grey level {grey_level:.1f} between rows {r0} and {r1}; "
            "expected a dark water-line band below the air (check the ROI and water_grey_level)"
        )
    ok &= (k > m) & (k < h - 1 - m)  # a crest at the band edge is the band, not the surface
    if beads is not None:
        near = np.clip(k[None, :] + np.arange(-3, 4)[:, None], 0, h - 1)
        ok &= ~beads[near, cols[None, :]].any(axis=0)
    rows = np.where(ok, rows + r0, np.nan)
    if max_jump_px is None:
        max_jump_px = max(3.0, 0.25 * bead_diameter_px) if bead_diameter_px else 3.0
    win = int(2 * (bead_diameter_px or 8) / column_step) | 1
    rows = _drop_jumps(rows, max_jump_px, win=max(win, 3))
    if column_step > 1:
        rows = _every_column(rows, full_width, column_step)
    return rows


def _crest_rows(
    elev: np.ndarray, raw: np.ndarray, first: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Crest of the highlighted ridge per column: its pixel row ``k`` and sub-pixel row.

    The watershed boundary (``first``, the first "below" row) lies on the crest to a pixel; the
    crest pixel is the maximum of the smoothed elevation ``elev`` around it, then the vertex of a
    least-squares parabola through the unsmoothed elevation ``raw`` at k-m .. k+m (more smoothing
    would shift the crest of an asymmetric band, soft meniscus above and sharp edge below, towards
    the meniscus).
    """
    h, w = elev.shape
    cols = np.arange(w)
    win = np.clip(first[None, :] + np.arange(-3, 3)[:, None], 0, h - 1)
    k = win[np.argmax(elev[win, cols[None, :]], axis=0), cols]
    m = _CREST_HALF_WIDTH
    x = np.arange(-m, m + 1, dtype=np.float32)[:, None]
    y = raw[np.clip(k[None, :] + x.astype(int), 0, h - 1), cols[None, :]]
    q = x**2 - np.mean(x**2)  # orthogonal to 1 and x on the symmetric stencil
    a = (q * y).sum(axis=0) / (q**2).sum()
    b = (x * y).sum(axis=0) / (x**2).sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.where(a < 0, -b / (2 * a), 0.0)
    return k, k + np.clip(off, -m, m)


def _every_column(rows: np.ndarray, width: int, column_step: int) -> np.ndarray:
    """A line found on every ``column_step``-th column, interpolated back to every column; the
    columns next to a gap stay gaps."""
    x = np.arange(width)
    xs = np.arange(0, width, column_step)
    filled = np.interp(x, xs, bridge_gaps(rows)) if np.isfinite(rows).any() else np.nan + x
    near_gap = np.interp(x, xs, (~np.isfinite(rows)).astype(float)) > 0
    return np.where(near_gap, np.nan, filled)


def watershed_below(
    elev: np.ndarray, top: np.ndarray, bottom: np.ndarray, ignore: np.ndarray | None = None
) -> np.ndarray:
    """The "below" side of a watershed of ``elev >= 0`` seeded at the top row (pixels ``top``,
    label 1) and the bottom row (pixels ``bottom``, label 2), masked by ``ignore``.

    Same result as ``skimage.segmentation.watershed(elev, markers, mask=~ignore) == 2`` but only
    part of the image is flooded: a zero-elevation plateau that is connected (4-connectivity, as
    the watershed's) to the seeds of one side only is labelled by that side at level 0, before
    any higher pixel is flooded, so it is labelled here by its connected component. Only the
    rest (the ridge, plateaus reached from both sides, e.g. columns without a line) and a
    one-pixel ring of labelled seeds around it go through the watershed, cropped to its rows.
    Ties between equal elevations may be broken in another order (flooding age), nothing else.

    Parameters
    ----------
    elev : (M, N) float ndarray
        Elevation, >= 0 (0: the plateaus on either side of the line).
    top, bottom : (N,) bool ndarray
        Seed pixels of the first ("above") and the last ("below") row.
    ignore : (M, N) bool ndarray, optional
        Pixels outside the watershed's mask.

    Returns
    -------
    (M, N) bool ndarray
        The pixels labelled "below".
    """
    free = elev == 0
    if ignore is not None:
        free &= ~ignore
    n, cc = cv2.connectedComponents(free.view(np.uint8), connectivity=4)
    side = np.zeros(n, np.int32)
    side[np.unique(cc[0][top])] |= 1
    side[np.unique(cc[-1][bottom])] |= 2
    side[0] = 0  # component 0: the pixels above level 0 and the ignored ones
    side[side == 3] = 0  # a plateau reached from both sides: the watershed splits it
    pre = side[cc]
    pre[0, top] = 1
    pre[-1, bottom] = 2
    todo = pre == 0
    if ignore is not None:
        todo &= ~ignore
    if not todo.any():
        return pre == 2
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    region = cv2.dilate(todo.view(np.uint8), cross).view(bool)
    if ignore is not None:
        region &= ~ignore
    rows = np.flatnonzero(region.any(axis=1))
    a, b = rows[0], rows[-1] + 1
    sub = watershed(elev[a:b], np.where(region[a:b], pre[a:b], 0), mask=region[a:b])
    out = pre == 2
    out[a:b] = np.where(region[a:b], sub == 2, out[a:b])
    return out


def _drop_jumps(rows: np.ndarray, max_jump_px: float, win: int) -> np.ndarray:
    """NaN the columns further than ``max_jump_px`` from the running median of the line."""
    valid = np.isfinite(rows)
    if valid.sum() < 3:
        return rows
    filled = bridge_gaps(rows)
    med = ndimage.median_filter(filled, size=min(win, rows.size), mode="nearest")
    out = rows.copy()
    out[np.abs(filled - med) > max_jump_px] = np.nan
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
        low, bright = (float(v) for v in np.percentile(sm, [1, 99]))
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
        top = np.argmax(dark, axis=0)
        # thickness of that first dark run: rows until the column is bright again
        after = np.arange(dark.shape[0])[:, None] > top[None, :]
        end = np.argmax(after & ~dark, axis=0)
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
    for f, sm in zip(frames[:16], smoothed[:16], strict=False):
        try:
            rows = detect_water_line(
                f, grey_level=g0, band=(band0, band1), bead_diameter_px=bead_diameter_px
            )
        except ValueError:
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
