"""Water line and bed line of a recording (thesis IV.5, "Water line and bed line detection").

Water line (per frame, then averaged over ``n_frames`` frames)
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
    morphological opening with a disc of half the opaque-bead diameter) are masked out first;
    the columns where they touch the line are left undetermined (NaN), as are columns without a
    visible ridge and isolated jumps (a column further than ``max_jump_px`` from the running median
    of its neighbours, as when a bead occludes the surface). The gaps are bridged by linear
    interpolation along the line for per-frame statistics, and filled by the other frames in the
    per-column average.

    The search band (rows) is computed once per recording from a small sample of frames: the
    first row per column darker than the air level minus a quarter of the image contrast, with a
    margin. Restricting the watershed to it keeps the seeds in air and in clear water (never in
    the bed) and makes the per-frame work small. Within the band, the stage samples every
    ``d_s / 4``-th column (at most 8 px apart, ``column_step``) and only the dark pixels are
    flooded: the air and the clear water connected to one seed row are labelled at once by
    their connected components, which is what the watershed would do (``_watershed_below``).

Bed line (once per recording, from the time-averaged and time-variance images)
    The thesis defines the bed line as the limit between beads in enduring contact and the
    saltating layer above, found at a grey level "below which beads are always in contact",
    chosen by eye. The automatic default is reproducible: from the mean image ``M`` and standard
    deviation image ``S`` (accumulated over the same frames as the water line), both smoothed over
    one bed-bead diameter, and their column medians ``m(row)``, ``s(row)`` below the water line:

    - the saltating layer is where ``s`` peaks (beads come and go); clear water ``W`` is the
      brightest ``m`` between the water line and that peak; the settled bed ``K`` is the median of
      ``m`` below the peak where ``s`` has fallen under half of its peak;
    - ``G_b = K + (1 - occupancy) (W - K)``: the mean grey level of a pixel covered by beads a
      fraction ``occupancy`` of the time (default 0.5, ``bed_occupancy``).

    The line is then found "the same way" as the water line: ``M`` thresholded at ``G_b``, its
    gradient, a watershed seeded just below the water line and at the bottom of the ROI, one line
    per column, refined to the sub-pixel crossing of ``G_b``. Its ``row_std`` is the standard
    deviation over ``n_blocks`` consecutive blocks of the frame sample, each giving its own mean
    image and bed line. The user can set ``G_b`` (``bed_grey_level``) as in the thesis.

``lines.json`` holds both lines (full-frame rows, see ``docs/architecture.md``), the water depth
``h_w_mm`` = mean water-line elevation minus mean bed-line elevation, its standard deviation over
frames ``h_w_std_mm`` and the bed elevation ``h_b_mm`` (from ``recording.bottom_row``, else 0).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy import ndimage
from skimage.segmentation import watershed

from flume._opencv import single_threaded

__all__ = [
    "SurfaceBand",
    "bed_grey_level_auto",
    "bridge_gaps",
    "detect_bed_line",
    "detect_lines",
    "detect_water_line",
    "estimate_surface_band",
]

log = logging.getLogger(__name__)

LINES_FILE = "lines.json"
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


def _bead_mask(
    dark: np.ndarray, bead_diameter_px: float | None, column_step: int = 1
) -> np.ndarray | None:
    """Opaque beads: dark blobs that survive an opening with a disc of half their diameter."""
    if not bead_diameter_px:
        return None
    k = max(3, round(0.5 * bead_diameter_px) | 1)
    # on a column-decimated image the disc is narrower by the step: same disc in the full frame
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
    beads = _bead_mask(dark, bead_diameter_px, column_step)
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
    below = _watershed_below(elev, top_ok, ~ignore[-1], ignore)
    has = below.any(axis=0)
    first = np.argmax(below, axis=0)  # first "below" pixel per column
    cols = np.arange(w)
    # crest of the ridge: the watershed boundary lies on it to a pixel; take the maximum of the
    # smoothed elevation around it, then the vertex of a least-squares parabola through the
    # unsmoothed pixels k-m .. k+m (more smoothing would shift the crest of an asymmetric band,
    # soft meniscus above and sharp edge below, towards the meniscus)
    raw = np.maximum(np.float32(grey_level) - frame[r0:r1].astype(np.float32), 0.0)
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
    rows = k + np.clip(off, -m, m)
    e0 = raw[k, cols]
    ok = has & (e0 > 0)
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
        # back to every column: interpolate between sampled columns, keep gaps as gaps
        x = np.arange(full_width)
        xs = np.arange(0, full_width, column_step)
        filled = np.interp(x, xs, bridge_gaps(rows)) if np.isfinite(rows).any() else np.nan + x
        near_gap = np.interp(x, xs, (~np.isfinite(rows)).astype(float)) > 0
        rows = np.where(near_gap, np.nan, filled)
    return rows


def _watershed_below(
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


# --------------------------------------------------------------------------------------------------
# Bed line (mean and variance images)
# --------------------------------------------------------------------------------------------------


def _sobel_magnitude(img: np.ndarray) -> np.ndarray:
    """``skimage.filters.sobel`` (kernels [1, 2, 1] / 4 x [1, 0, -1], mirrored border, magnitude
    ``sqrt((gx^2 + gy^2) / 2)``) with OpenCV, in float32; exactly 0 where the image is flat."""
    kw = {"ksize": 3, "scale": 0.25, "borderType": cv2.BORDER_REFLECT}
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, **kw)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, **kw)
    return np.sqrt((gx * gx + gy * gy) * np.float32(0.5))


def _smooth_along(img: np.ndarray, d_s_px: float) -> np.ndarray:
    """An image smoothed over one bead diameter along the flow (float32)."""
    k = max(1.0, d_s_px / 2.0)
    return cv2.GaussianBlur(img.astype(np.float32), (0, 0), sigmaX=k, sigmaY=1.0)


def _profiles(mean_img: np.ndarray, std_img: np.ndarray, d_s_px: float):
    """Mean and std images smoothed over one bead diameter, and their column medians."""
    m, s = _smooth_along(mean_img, d_s_px), _smooth_along(std_img, d_s_px)
    return m, s, np.median(m, axis=1), np.median(s, axis=1)


def bed_grey_level_auto(
    mean_img: np.ndarray,
    std_img: np.ndarray,
    *,
    top_row: int,
    d_s_px: float,
    occupancy: float = 0.5,
    bottom_row: int | None = None,
    water_row: float | None = None,
) -> dict[str, float]:
    """Automatic bed grey level G_b from the time-averaged and time-variance images.

    Parameters
    ----------
    mean_img, std_img : (M, N) ndarray
        Per-pixel mean and standard deviation of the grey level over the frame sample.
    top_row : int
        First row below the water line (ROI rows); the search starts there.
    d_s_px : float
        Bed-bead diameter [px] (smoothing scale).
    occupancy : float
        Fraction of the time a pixel at the bed line is covered by beads (0 < occupancy < 1).
    bottom_row : int, optional
        Row of the flume bottom (ROI rows); rows within half a bead of it and below are left out,
        so the dark flume base does not count as bed.
    water_row : float, optional
        Mean water-line row: clear water is looked for from there down (``top_row`` may already
        be in the saltating layer of a shallow flow); default ``top_row``.

    Returns
    -------
    dict
        ``grey_level`` (G_b), ``water_grey`` (W), ``bed_grey`` (K), ``std_peak_row``.

    Raises
    ------
    ValueError
        If there is no darker bed below the water line.
    """
    if not 0 < occupancy < 1:
        raise ValueError(f"bed_occupancy = {occupancy!r}; expected a fraction in (0, 1)")
    _, _, m, s = _profiles(mean_img, std_img, d_s_px)
    if bottom_row is not None:
        stop = int(bottom_row - 0.5 * d_s_px)
        if stop <= top_row + 3:
            raise ValueError(
                f"no room for a bed: the flume bottom (row {bottom_row}) is at most half a bead "
                f"below the water line search (row {top_row}); check recording.bottom_row"
            )
        m, s = m[:stop], s[:stop]
    n = m.size
    top_row = int(np.clip(top_row, 0, n - 3))
    peak = top_row + int(np.argmax(s[top_row:]))
    w0 = top_row if water_row is None else int(np.clip(np.ceil(water_row), 0, peak))
    water = float(np.max(m[w0 : peak + 1]))
    s_floor = float(np.percentile(s[peak:], 10))
    settled = np.flatnonzero(s[peak:] < s_floor + 0.5 * (s[peak] - s_floor)) + peak
    if settled.size == 0:
        settled = np.arange(peak, n)
    bed = float(np.median(m[settled]))
    if water - bed < 5:
        raise ValueError(
            f"no bed below the water line: the mean image goes from {water:.0f} grey (water) to "
            f"{bed:.0f} grey below row {peak}; expected a darker granular bed (check the ROI, or "
            "set bed_grey_level)"
        )
    grey = bed + (1.0 - occupancy) * (water - bed)
    return {"grey_level": grey, "water_grey": water, "bed_grey": bed, "std_peak_row": float(peak)}


def detect_bed_line(
    mean_img: np.ndarray,
    *,
    grey_level: float,
    top_row: int,
    d_s_px: float,
    bottom_row: int | None = None,
) -> np.ndarray:
    """Bed-line row per column from a time-averaged image, by thresholding and a watershed.

    Parameters
    ----------
    mean_img : (M, N) ndarray
        Time-averaged grey level.
    grey_level : float
        G_b: below it, beads are in enduring contact.
    top_row : int
        A row in the water just below the water line (seed "above").
    d_s_px : float
        Bed-bead diameter [px]; the mean image is smoothed over it along the flow.
    bottom_row : int, optional
        Last row of the bed to consider (seed "below"); default the last ROI row.

    Returns
    -------
    (N,) ndarray of float
        Row of the bed line per column [px, ROI rows, sub-pixel], NaN where undetermined.

    Raises
    ------
    ValueError
        If the mean image is never darker than ``grey_level`` below ``top_row``.
    """
    m = _smooth_along(mean_img, d_s_px)
    r1 = m.shape[0] if bottom_row is None else int(min(bottom_row, m.shape[0] - 1)) + 1
    r0 = int(np.clip(top_row, 0, r1 - 3))
    sub = m[r0:r1]
    bed = sub < grey_level
    if not bed.any(axis=0).mean() > 0.5:
        raise ValueError(
            f"no bed line: below row {r0} the mean image is darker than the bed grey level "
            f"{grey_level:.1f} in only {100 * bed.any(axis=0).mean():.0f} % of the columns; "
            "expected a dark bed under the water (check the ROI or bed_grey_level)"
        )
    # thesis: thresholded image -> gradient -> watershed seeded above and below
    elev = _sobel_magnitude(cv2.GaussianBlur(bed.astype(np.float32), (0, 0), 1.0))
    if bed[0].all() or not bed[-1].any():
        raise ValueError(
            f"no bed line between rows {r0} and {r1 - 1}: the top row must be water (brighter than "
            f"{grey_level:.1f}) and the bottom row bed (darker); check the ROI or bed_grey_level"
        )
    below = _watershed_below(elev, ~bed[0], bed[-1])
    first = np.argmax(below, axis=0)
    cols = np.arange(sub.shape[1])
    # sub-pixel: crossing of G_b between the last "above" row and the first "below" row
    a = sub[np.clip(first - 1, 0, None), cols]
    b = sub[first, cols]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(a != b, (a - grey_level) / (a - b), 0.5)
    rows = first - 1 + np.clip(frac, 0.0, 1.0)
    ok = below.any(axis=0) & (first > 0)
    rows = np.where(ok, rows + r0, np.nan)
    # pockets narrower than two beads are gaps between surface beads, not the bed surface
    if ok.sum() > 2:
        size = min(int(2 * d_s_px) | 1, rows.size)
        rows = np.where(
            ok, ndimage.median_filter(bridge_gaps(rows), size=size, mode="nearest"), np.nan
        )
    return rows


# --------------------------------------------------------------------------------------------------
# A whole recording
# --------------------------------------------------------------------------------------------------


def _sample_indices(n_total: int, n_frames: int) -> range:
    """``n_frames`` frame indices evenly spread over the recording (all frames if fewer)."""
    n = max(1, min(int(n_frames), n_total))
    step = max(1, n_total // n)
    return range(0, n * step, step)


def _opaque_diameter_px(exp) -> float:
    # the intruder is the opaque bead of the experiment: blobs of its size touching the surface are
    # masked; never below one bed-bead diameter, so the thin surface band always survives
    return float(max(exp.d_l_px, exp.d_s_px))


def _detect(
    recording,
    exp,
    *,
    n_frames: int,
    water_grey_level: float | None,
    bed_grey_level: float | None,
    bed_occupancy: float,
    n_blocks: int,
    progress: bool,
) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    from flume.calibration import Calibration

    n_total = len(recording)
    idx = _sample_indices(n_total, n_frames)
    n = len(idx)
    d_opq = _opaque_diameter_px(exp)
    d_s_px = float(exp.d_s_px)
    probe = [recording[i] for i in idx[:: max(1, n // 24)][:24]]
    band = estimate_surface_band(probe, grey_level=water_grey_level, bead_diameter_px=d_opq)
    shape = probe[0].shape
    x0, y0 = recording.roi_offset
    n_blocks = max(1, min(int(n_blocks), n))
    block_of = np.minimum(np.arange(n) * n_blocks // n, n_blocks - 1)
    # accumulated sums, exact for uint8 frames: float32 holds integers up to 2^24, i.e. 65,000
    # frames of 255 per block sum, and 258 frames of 255^2 for the squares, which are flushed into
    # float64 every 256 frames; mean and variance images come from them
    acc2 = np.zeros(shape, np.float64)
    acc2_32 = np.zeros(shape, np.float32)
    blocks = np.zeros((n_blocks, *shape), np.float32)
    # the water line is smooth over a bed bead: a quarter of one between sampled columns (at
    # most 8 px) changes the lines by a few hundredths of a pixel and the cost by that factor
    column_step = max(1, min(8, int(d_s_px // 4)))
    water = np.full((n, shape[1]), np.nan, np.float32)
    failures: list[str] = []
    it = recording.iter_frames(idx.start, idx.stop, idx.step)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, total=n, desc="lines", unit="frame")
    # OpenCV's worker pool would spin on the core the read-ahead thread decodes on
    with single_threaded():
        for j, (i, frame) in enumerate(it):
            if j >= n:
                break
            try:
                water[j] = detect_water_line(
                    frame,
                    grey_level=band.grey_level,
                    band=(band.row0, band.row1),
                    bead_diameter_px=d_opq,
                    column_step=column_step,
                    frame_label=f"frame {i}",
                )
            except ValueError as exc:
                failures.append(str(exc))
            cv2.accumulateSquare(frame, acc2_32)
            cv2.accumulate(frame, blocks[block_of[j]])
            if j % 256 == 255:
                acc2 += acc2_32
                acc2_32[:] = 0
    acc2 += acc2_32
    if len(failures) > 0.1 * n:
        raise ValueError(
            f"{recording.source}: the water line was not found in {len(failures)} of {n} frames; "
            f"first failure: {failures[0]}"
        )
    if failures:
        log.warning("water line not found in %d of %d frames (%s)", len(failures), n, failures[0])
    mean_img = blocks.sum(axis=0, dtype=np.float64) / n
    std_img = np.sqrt(np.maximum(acc2 / n - mean_img**2, 0.0))
    # ---- water line: per-column time average, per-frame column means for the std over frames
    valid = np.isfinite(water)
    if valid.mean() < 0.5:
        raise ValueError(
            f"{recording.source}: the water line is undetermined in {100 * (1 - valid.mean()):.0f} % "
            "of the columns and frames (occlusions or no visible surface); check the ROI and "
            "water_grey_level"
        )
    w_rows = bridge_gaps(np.nanmean(np.where(valid, water, np.nan), axis=0))
    w_frame_means = np.array([np.mean(bridge_gaps(r)) for r in water if np.isfinite(r).any()])
    # ---- bed line from the mean image, below the water line and its fluctuations
    w_col_std = np.nanstd(water, axis=0)
    # first row of clear water: below the lowest waves and the lower half of the surface band
    top = int(np.ceil(np.nanmax(w_rows + 3 * np.nan_to_num(w_col_std)) + band.thickness_px)) + 1
    bottom = None
    if exp.recording.bottom_row is not None:
        bottom = int(np.floor(exp.recording.bottom_row - y0))
    if bed_grey_level is None:
        auto = bed_grey_level_auto(
            mean_img,
            std_img,
            top_row=top,
            d_s_px=d_s_px,
            occupancy=bed_occupancy,
            bottom_row=bottom,
            water_row=float(np.mean(w_rows)),
        )
        g_bed = auto["grey_level"]
    else:
        auto, g_bed = {}, float(bed_grey_level)
    b_rows = detect_bed_line(
        mean_img, grey_level=g_bed, top_row=top, d_s_px=d_s_px, bottom_row=bottom
    )
    if np.isfinite(b_rows).mean() < 0.5:
        raise ValueError(f"{recording.source}: the bed line is undetermined in most columns")
    b_rows = bridge_gaps(b_rows)
    block_means = []
    for k in range(n_blocks):
        nk = int(np.sum(block_of == k))
        try:
            r = detect_bed_line(
                blocks[k] / nk, grey_level=g_bed, top_row=top, d_s_px=d_s_px, bottom_row=bottom
            )
        except ValueError:
            continue
        if np.isfinite(r).any():
            block_means.append(float(np.nanmean(r)))
    b_std = float(np.std(block_means)) if len(block_means) > 1 else float("nan")
    # ---- physical units (full-frame rows)
    w_rows_full, b_rows_full = w_rows + y0, b_rows + y0
    w_mean, b_mean = float(np.mean(w_rows_full)), float(np.mean(b_rows_full))
    w_std = float(np.std(w_frame_means)) if w_frame_means.size > 1 else float("nan")
    cal = Calibration.from_experiment(exp, recording.frame_shape[1], bed_row_px=b_mean)
    mmpp = exp.recording.mm_per_px
    h_w_mm = (b_mean - w_mean) * mmpp
    if h_w_mm <= 0:
        raise ValueError(
            f"{recording.source}: the water line (row {w_mean:.1f}) is not above the bed line "
            f"(row {b_mean:.1f}); expected water over the bed (check the ROI and grey levels)"
        )
    h_w_std = math.hypot(w_std, b_std if math.isfinite(b_std) else 0.0) * mmpp

    def line(rows_full, row_std, grey, n_used, kind):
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

    result = {
        "water_line": {
            **line(w_rows_full, w_std, band.grey_level, int(valid.any(axis=1).sum()), "frames"),
            # per column, over frames: the amplitude of the surface waves
            "rows_std": np.nan_to_num(w_col_std, nan=0.0),
        },
        "bed_line": line(b_rows_full, b_std, g_bed, n, f"{n_blocks} blocks of frames"),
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
            "n_failed": len(failures),
        },
        "water_undetermined_fraction": float(1 - valid.mean()),
        "method": {
            "water_band_rows": [band.row0 + y0, band.row1 + y0],
            "water_band_thickness_px": band.thickness_px,
            "water_grey_level_auto": water_grey_level is None,
            "air_grey": band.air_grey,
            "water_grey": band.water_grey,
            "surface_grey": band.surface_grey,
            "opaque_bead_diameter_px": d_opq,
            "column_step": column_step,
            "bed_grey_level_auto": bed_grey_level is None,
            "bed_occupancy": bed_occupancy,
            "bed_auto": auto,
            "bed_search_rows": [top + y0, (bottom if bottom is not None else shape[0] - 1) + y0],
        },
    }
    return result, mean_img, std_img


def detect_lines(
    recording,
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
        Frames averaged, spread evenly over the recording (default ``lines.n_frames``, 1000).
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
        ``columns``, ``roi``, ``frames`` and the ``method`` parameters. Rows are full-frame image
        rows [px]. The water line's ``row_std`` is the standard deviation over frames of its
        column mean, ``rows_std`` that over frames per column (the waves); the bed line's
        ``row_std`` is over blocks of frames (``row_std_over`` says which). ``h_w_std_mm``
        combines both; it measures the fluctuations within one recording, not the spread between
        repetitions that table IV.3 of the thesis reports.

    Raises
    ------
    ValueError
        If the ROI shows no water surface or no bed, naming what is missing.
    """
    s = exp.processing.lines
    result, _, _ = _detect(
        recording,
        exp,
        n_frames=s.n_frames if n_frames is None else n_frames,
        water_grey_level=s.water_grey_level if water_grey_level is None else water_grey_level,
        bed_grey_level=s.bed_grey_level if bed_grey_level is None else bed_grey_level,
        bed_occupancy=s.bed_occupancy if bed_occupancy is None else bed_occupancy,
        n_blocks=s.n_blocks if n_blocks is None else n_blocks,
        progress=progress,
    )
    return result
