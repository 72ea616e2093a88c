"""Sparse optical flow between two frames: Shi–Tomasi features, pyramidal Lucas–Kanade with a
forward–backward check, and the two outlier filters of the thesis (appendix B, steps 1–3).

Every function works on one frame pair in the coordinates of the arrays it is given (x = column,
y = row, pixels); adding the ROI offset back is the caller's job (:mod:`flume.velocity.profile`).

Compared with the reference toolbox (OpyFlow), features are detected on the *first* frame of the
pair, the LK status is honoured, every vector passes a forward–backward limit and a physical
maximum displacement, and the filters are vectorised over a KD-tree.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from flume.config import VelocitySettings

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.VelocitySettings`
_VELOCITY = VelocitySettings()

__all__ = [
    "VECTOR_COLUMNS",
    "FlowParams",
    "detect_features",
    "filter_array",
    "filter_deviation",
    "filter_isolated",
    "filter_vectors",
    "frame_features",
    "lk_vectors",
    "pair_vectors",
    "to_grey_u8",
    "track_features",
    "track_pair",
    "vector_positions",
    "window_centroid_rows",
]

log = logging.getLogger(__name__)

#: columns of a vector table
VECTOR_COLUMNS = ["x_px", "y_px", "dx_px", "dy_px", "fb_error_px"]

_LK_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
# The backward pass only decides whether a vector returns within fb_max_px (0.3 px by default):
# converging to 0.03 px is ten times finer than that, keeps the same vectors on the synthetic beds
# and costs a fifth less than the forward criteria.
_LK_BACK_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.03)


@dataclass(frozen=True)
class FlowParams:
    """Resolved optical-flow parameters of one run, all in pixels.

    Built from :class:`flume.config.VelocitySettings` and the experiment by
    :func:`flume.velocity.flowfield.flow_params`; defaults are those of the thesis (16 px windows, 3 levels).

    Parameters
    ----------
    max_corners : int
        Shi–Tomasi features per frame.
    quality_level : float
        Shi–Tomasi quality level (fraction of the best corner response).
    min_distance_px : float
        Minimum distance between two features [px].
    block_size_px : int
        Shi–Tomasi averaging block [px].
    win_size_px : int
        Lucas–Kanade window [px].
    pyramid_levels : int
        Lucas–Kanade pyramid levels (0: no pyramid).
    fb_max_px : float
        Forward–backward error limit [px].
    max_displacement_px : float or None
        Physical maximum displacement per frame [px/frame]; a vector over a gap of g frames may move
        at most g times this. None: no limit.
    isolated_radius_px : float
        Radius of the isolated-feature filter [px].
    isolated_min_neighbours : int
        A vector with fewer neighbours within the radius is rejected.
    deviation_tolerance : float
        A vector deviating from the mean of its neighbours by more than this many neighbour standard
        deviations (plus ``fb_max_px``) is rejected.
    vector_position : {"feature", "window-centroid"}
        Where a vector is placed: at its Shi–Tomasi feature (the default) or at the row of the
        gradient-weighted centroid of its LK window (:func:`window_centroid_rows`). The centroid
        removes the bias of windows straddling the bed surface (20 % to 2 % on a sheared texture),
        but on the 20 real frames it agreed less well with particle tracking (flow / PTV median
        0.82 against 0.87, in both halves of the recording), so it is not the default.
    """

    max_corners: int = _VELOCITY.max_corners
    quality_level: float = _VELOCITY.quality_level
    min_distance_px: float = _VELOCITY.min_distance_px
    block_size_px: int = 7
    win_size_px: int = _VELOCITY.win_size_px
    pyramid_levels: int = _VELOCITY.pyramid_levels
    fb_max_px: float = _VELOCITY.fb_max_px
    max_displacement_px: float | None = None
    isolated_radius_px: float = 20.0
    isolated_min_neighbours: int = _VELOCITY.isolated_min_neighbours
    deviation_tolerance: float = _VELOCITY.deviation_tolerance
    vector_position: str = _VELOCITY.vector_position


def to_grey_u8(frame: np.ndarray, *, name: str = "frame") -> np.ndarray:
    """Return a 2-D uint8 view or copy of ``frame`` (grey; wider integer types are rescaled).

    Raises
    ------
    ValueError
        If the frame is not 2-D or 3-channel.
    """
    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a[..., :3], cv2.COLOR_BGR2GRAY)
    if a.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D grey image, got shape {a.shape}")
    if a.dtype == np.uint8:
        return a
    # Only a range rescale: LK and Shi-Tomasi are invariant to it, 8 bits is what they run on.
    a = a.astype(np.float32)
    lo, hi = float(a.min()), float(a.max())
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    return np.ascontiguousarray((a - lo) * scale).astype(np.uint8)


def detect_features(
    frame: np.ndarray,
    *,
    max_corners: int = _VELOCITY.max_corners,
    quality_level: float = _VELOCITY.quality_level,
    min_distance_px: float = _VELOCITY.min_distance_px,
    block_size_px: int = 7,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Shi–Tomasi good features to track (``cv2.goodFeaturesToTrack``).

    Parameters
    ----------
    frame : (H, W) uint8 ndarray
        Grey frame.
    max_corners, quality_level, min_distance_px, block_size_px
        See :class:`FlowParams`.
    mask : (H, W) ndarray, optional
        Non-zero where features may be detected.

    Returns
    -------
    (N, 2) float32 ndarray
        Feature positions (x, y) [px]; N may be 0.
    """
    pts = cv2.goodFeaturesToTrack(
        frame,
        maxCorners=int(max_corners),
        qualityLevel=float(quality_level),
        minDistance=float(min_distance_px),
        mask=None if mask is None else (np.asarray(mask) > 0).astype(np.uint8),
        blockSize=int(block_size_px),
    )
    if pts is None:
        return np.empty((0, 2), np.float32)
    return pts.reshape(-1, 2)


def window_centroid_rows(
    frame: np.ndarray, points: np.ndarray, *, win_size_px: int = 16
) -> np.ndarray:
    """Centroid row [px] of each point's Lucas–Kanade window, weighted by the squared streamwise
    gradient ``I_x^2`` of ``frame``.

    Lucas–Kanade returns, for a window whose content moves non-uniformly, the displacement of its
    gradient-weighted mean (the normal equations sum ``I_x^2`` times the local shift), so that is
    where the vector is measured. A Shi–Tomasi feature is a corner and rarely the centre of that
    weight: at the bed surface a window over flat water above and textured grains below measures
    the grains, up to half a window deeper than the feature (on the sheared texture of
    ``benchmarks/bench_velocity_texture.py``: 20 % too slow at the feature's row, 1–2 % at the
    centroid's). OpenCV does not return the weights, hence this. Only the row is computed: the
    profile is a row average, and the column would cost as much again.

    Parameters
    ----------
    frame : (H, W) uint8 ndarray
        The frame the points were detected on.
    points : (N, 2) ndarray
        Feature positions (x, y) [px].
    win_size_px : int
        Lucas–Kanade window [px] (as passed to ``cv2.calcOpticalFlowPyrLK``).

    Returns
    -------
    (N,) float32 ndarray
        Window centroid rows [px]; the point's own row where the window has no gradient.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return np.empty(0, np.float32)
    half = int(win_size_px) // 2
    h, w = frame.shape
    xi = np.rint(pts[:, 0]).astype(np.intp)
    yi = np.rint(pts[:, 1]).astype(np.intp)
    # only the rows the windows cover (features sit in the bed, not in the water above)
    r0 = int(max(0, yi.min() - half - 1))
    r1 = int(min(h, yi.max() + half + 2))
    # Scharr, as LK differentiates with it (one row of margin for the derivative)
    pad_top, pad_bottom = min(r0, 1), min(h - r1, 1)
    band = frame[r0 - pad_top : r1 + pad_bottom]
    gx = cv2.Scharr(band, cv2.CV_16S, 1, 0)[pad_top : pad_top + r1 - r0]
    e = cv2.multiply(gx, gx, dtype=cv2.CV_32F)
    # zeroth and first row moments by integral images: four look-ups per point and moment
    s0 = cv2.integral(e, sdepth=cv2.CV_64F).ravel()
    np.multiply(e, np.arange(r0, r1, dtype=np.float32)[:, None], out=e)
    s1 = cv2.integral(e, sdepth=cv2.CV_64F).ravel()
    xa, xb = np.clip(xi - half, 0, w), np.clip(xi + half + 1, 0, w)
    ya, yb = np.clip(yi - half - r0, 0, r1 - r0), np.clip(yi + half + 1 - r0, 0, r1 - r0)
    stride = w + 1
    corners = (yb * stride + xb, ya * stride + xb, yb * stride + xa, ya * stride + xa)

    def box(s: np.ndarray) -> np.ndarray:
        a, b, c, d = (s.take(k) for k in corners)
        return a - b - c + d

    m0 = box(s0)
    ok = m0 > 0
    rows = pts[:, 1].copy()
    rows[ok] = box(s1)[ok] / m0[ok]
    return rows.astype(np.float32)


def vector_positions(
    frame: np.ndarray, points: np.ndarray, params: FlowParams
) -> np.ndarray | None:
    """Positions (x, y) [px] to report the vectors of ``points`` at, per ``params.vector_position``:
    the feature's column and its window's centroid row (:func:`window_centroid_rows`), or None
    (the points themselves)."""
    if params.vector_position == "feature":
        return None
    if params.vector_position == "window-centroid":
        at = np.array(points, dtype=np.float32).reshape(-1, 2)
        at[:, 1] = window_centroid_rows(frame, at, win_size_px=params.win_size_px)
        return at
    raise ValueError(
        f"vector_position = {params.vector_position!r}; expected 'window-centroid' or 'feature'"
    )


def track_features(
    frame0: np.ndarray,
    frame1: np.ndarray,
    points0: np.ndarray,
    *,
    win_size_px: int = _VELOCITY.win_size_px,
    pyramid_levels: int = _VELOCITY.pyramid_levels,
    fb_max_px: float = _VELOCITY.fb_max_px,
    max_displacement_px: float | None = None,
    report_xy: np.ndarray | None = None,
) -> pd.DataFrame:
    """Track ``points0`` from ``frame0`` to ``frame1`` with pyramidal Lucas–Kanade.

    A vector is kept only if the forward LK status is 1, the backward tracking (from the found
    position back to ``frame0``) converges within ``fb_max_px`` of the start, the end point lies in
    the frame and ``|displacement| <= max_displacement_px``.

    The backward pass starts from the original feature (``OPTFLOW_USE_INITIAL_FLOW``) on at most one
    pyramid level: a correct match stays put, a wrong one drifts to where the patch really came
    from. Measured on the real flume frames it gives the same error distribution as a full
    pyramidal backward pass for about a third of the cost.

    Parameters
    ----------
    frame0, frame1 : (H, W) uint8 ndarray
        The two grey frames.
    points0 : (N, 2) float32 ndarray
        Start positions (x, y) [px] on ``frame0``.
    win_size_px, pyramid_levels, fb_max_px, max_displacement_px
        See :class:`FlowParams` (``max_displacement_px`` here is for this pair, gap included).
    report_xy : (N, 2) ndarray, optional
        Positions to give the vectors, aligned with ``points0`` (default: ``points0``), e.g. their
        :func:`vector_positions`.

    Returns
    -------
    DataFrame
        Columns ``x_px, y_px`` (start on ``frame0``, or ``report_xy``), ``dx_px, dy_px``
        (displacement to ``frame1``), ``fb_error_px``; one row per accepted vector.
    """
    arr = lk_vectors(
        frame0,
        frame1,
        points0,
        win_size_px=win_size_px,
        pyramid_levels=pyramid_levels,
        fb_max_px=fb_max_px,
        max_displacement_px=max_displacement_px,
        report_xy=report_xy,
    )
    return _frame(arr)


def _frame(arr: np.ndarray) -> pd.DataFrame:
    return pd.DataFrame(arr, columns=VECTOR_COLUMNS)


def lk_vectors(
    frame0: np.ndarray,
    frame1: np.ndarray,
    points0: np.ndarray,
    *,
    win_size_px: int = _VELOCITY.win_size_px,
    pyramid_levels: int = _VELOCITY.pyramid_levels,
    fb_max_px: float = _VELOCITY.fb_max_px,
    max_displacement_px: float | None = None,
    report_xy: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`track_features` as an (N, 5) float array in :data:`VECTOR_COLUMNS` order.

    The array form is what the streaming loop uses: a DataFrame per frame pair would cost as much
    as the filters themselves. ``report_xy`` ((N, 2), aligned with ``points0``): the positions to
    give the vectors instead of the points tracked (:func:`vector_positions`).
    """
    p0 = np.ascontiguousarray(points0, dtype=np.float32).reshape(-1, 1, 2)
    if len(p0) == 0:
        return np.empty((0, 5))
    if report_xy is not None and len(report_xy) != len(p0):
        raise ValueError(f"report_xy has {len(report_xy)} rows for {len(p0)} points")
    win = (int(win_size_px), int(win_size_px))
    p1, st, _ = cv2.calcOpticalFlowPyrLK(
        frame0, frame1, p0, None, winSize=win, maxLevel=int(pyramid_levels), criteria=_LK_CRITERIA
    )
    ok = st.ravel() == 1
    p0, p1 = p0[ok], p1[ok]
    if len(p0) == 0:
        return np.empty((0, 5))
    at = None if report_xy is None else np.asarray(report_xy, dtype=np.float32).reshape(-1, 2)[ok]
    pb, stb, _ = cv2.calcOpticalFlowPyrLK(
        frame1,
        frame0,
        p1,
        p0.copy(),
        winSize=win,
        # Started at the expected answer, a consistent vector needs no pyramid: level 0 alone
        # halves the cost of the check and rejects the same vectors (measured on synthetic beds).
        maxLevel=0,
        criteria=_LK_BACK_CRITERIA,
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )
    p0, p1, pb = p0.reshape(-1, 2), p1.reshape(-1, 2), pb.reshape(-1, 2)
    fb = np.hypot(*(pb - p0).T)
    d = p1 - p0
    h, w = frame1.shape[:2]
    keep = (stb.ravel() == 1) & (fb <= fb_max_px)
    keep &= (p1[:, 0] >= 0) & (p1[:, 0] <= w - 1) & (p1[:, 1] >= 0) & (p1[:, 1] <= h - 1)
    if max_displacement_px is not None:
        keep &= np.hypot(*d.T) <= max_displacement_px
    at = p0 if at is None else at
    return np.column_stack([at[keep], d[keep], fb[keep]]).astype(float)


def frame_features(
    frame: np.ndarray, params: FlowParams, mask: np.ndarray | None = None
) -> np.ndarray:
    """:func:`detect_features` with the settings of ``params`` (the first frame of a pair)."""
    return detect_features(
        frame,
        max_corners=params.max_corners,
        quality_level=params.quality_level,
        min_distance_px=params.min_distance_px,
        block_size_px=params.block_size_px,
        mask=mask,
    )


def pair_vectors(
    frame0: np.ndarray,
    frame1: np.ndarray,
    points0: np.ndarray,
    params: FlowParams,
    *,
    gap: int = 1,
    report_xy: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`lk_vectors` with the LK settings of ``params``, the displacement limit scaled by
    ``gap`` (unfiltered; :func:`track_pair` and the streaming loop of :mod:`flume.velocity.flowfield`)."""
    vmax = None if params.max_displacement_px is None else params.max_displacement_px * gap
    return lk_vectors(
        frame0,
        frame1,
        points0,
        win_size_px=params.win_size_px,
        pyramid_levels=params.pyramid_levels,
        fb_max_px=params.fb_max_px,
        max_displacement_px=vmax,
        report_xy=report_xy,
    )


def track_pair(
    frame0: np.ndarray,
    frame1: np.ndarray,
    params: FlowParams | None = None,
    *,
    gap: int = 1,
    mask: np.ndarray | None = None,
    filters: bool = True,
) -> pd.DataFrame:
    """Optical-flow vectors of one frame pair: features on ``frame0``, LK, checks, filters.

    Parameters
    ----------
    frame0, frame1 : (H, W) ndarray
        The two frames (converted to grey uint8 if needed).
    params : FlowParams, optional
        Parameters (defaults: :class:`FlowParams`).
    gap : int
        Frames between ``frame0`` and ``frame1``; scales the physical displacement limit.
    mask : (H, W) ndarray, optional
        Where features may be detected.
    filters : bool
        Apply :func:`filter_vectors`.

    Returns
    -------
    DataFrame
        ``x_px, y_px, dx_px, dy_px, fb_error_px`` [px, displacement over the whole gap].

    Raises
    ------
    ValueError
        If the frames differ in shape or fewer than 3 features are found on ``frame0``.
    """
    params = params or FlowParams()
    f0, f1 = to_grey_u8(frame0, name="frame0"), to_grey_u8(frame1, name="frame1")
    if f0.shape != f1.shape:
        raise ValueError(
            f"frame0 has shape {f0.shape} but frame1 {f1.shape}; expected equal shapes"
        )
    pts = frame_features(f0, params, mask)
    if len(pts) < 3:
        raise ValueError(
            f"frame0: {len(pts)} good features to track found (quality_level="
            f"{params.quality_level}); expected at least 3 - is the frame blank or the ROI wrong?"
        )
    arr = pair_vectors(f0, f1, pts, params, gap=gap, report_xy=vector_positions(f0, pts, params))
    return _frame(filter_array(arr, params) if filters else arr)


def _neighbour_pairs(xy: np.ndarray, radius_px: float) -> np.ndarray:
    """(M, 2) int array of index pairs i < j closer than ``radius_px``."""
    if len(xy) < 2:
        return np.empty((0, 2), np.intp)
    return cKDTree(xy).query_pairs(radius_px, output_type="ndarray")


def _isolated_keep(n: int, pairs: np.ndarray, min_neighbours: int) -> np.ndarray:
    return np.bincount(pairs.ravel(), minlength=n) >= min_neighbours


def _deviation_keep(
    v: np.ndarray, pairs: np.ndarray, tolerance: float, floor_px: float
) -> np.ndarray:
    n = len(v)
    if len(pairs) == 0:
        return np.ones(n, bool)
    # Sums over neighbours in both directions of each pair (self excluded), vectorised by bincount.
    idx = np.concatenate([pairs[:, 0], pairs[:, 1]])
    other = np.concatenate([pairs[:, 1], pairs[:, 0]])
    cnt = np.bincount(idx, minlength=n).astype(float)
    vo = v[other]
    s1 = np.stack([np.bincount(idx, vo[:, k], minlength=n) for k in range(2)], axis=1)
    s2 = np.stack([np.bincount(idx, vo[:, k] ** 2, minlength=n) for k in range(2)], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / cnt[:, None]
        var = np.clip(s2 / cnt[:, None] - mean**2, 0.0, None).sum(axis=1)
    dev = np.hypot(*(v - mean).T)
    return (cnt == 0) | (dev <= tolerance * np.sqrt(var) + floor_px)


def filter_isolated(df: pd.DataFrame, *, radius_px: float, min_neighbours: int) -> pd.DataFrame:
    """Drop vectors with fewer than ``min_neighbours`` other vectors within ``radius_px``.

    Parameters
    ----------
    df : DataFrame
        Vector table (``x_px, y_px`` used).
    radius_px : float
        Neighbourhood radius [px].
    min_neighbours : int
        Neighbours required (the vector itself not counted).

    Returns
    -------
    DataFrame
        The kept rows (index reset).
    """
    xy = df[["x_px", "y_px"]].to_numpy(float)
    keep = _isolated_keep(len(xy), _neighbour_pairs(xy, radius_px), min_neighbours)
    return df[keep].reset_index(drop=True)


def filter_deviation(
    df: pd.DataFrame, *, radius_px: float, tolerance: float, floor_px: float = 0.0
) -> pd.DataFrame:
    """Drop vectors that deviate from the mean of their neighbours.

    For each vector, the mean and standard deviation of the *other* vectors within ``radius_px``
    are computed; the vector is rejected when ``|v - mean| > tolerance * std + floor_px``.
    Vectors without neighbours are kept (that is the isolated filter's job).

    Parameters
    ----------
    df : DataFrame
        Vector table (``x_px, y_px, dx_px, dy_px``).
    radius_px : float
        Neighbourhood radius [px].
    tolerance : float
        Allowed deviation in neighbour standard deviations.
    floor_px : float
        Deviation always allowed [px] (the measurement noise, so a rigid motion is not filtered
        against a zero spread).

    Returns
    -------
    DataFrame
        The kept rows (index reset).
    """
    xy = df[["x_px", "y_px"]].to_numpy(float)
    v = df[["dx_px", "dy_px"]].to_numpy(float)
    keep = _deviation_keep(v, _neighbour_pairs(xy, radius_px), tolerance, floor_px)
    return df[keep].reset_index(drop=True)


def _cell_sums(xy: np.ndarray, values: np.ndarray, radius_px: float) -> tuple[np.ndarray, ...]:
    """Per point: the count and sums of ``values`` over the points in the square of side ~2.5 r
    around it (5x5 cells of r/2), itself excluded.

    Why by hand: an exact disc neighbourhood needs every neighbour pair (a KD-tree pair search,
    ~45,000 pairs per frame pair), which cost as much as the optical flow itself; cell sums cost one
    pass over the points plus a box filter on a small grid.
    """
    cell = max(radius_px / 2.0, 1.0)
    ij = np.floor(xy / cell).astype(np.intp)
    ij -= ij.min(axis=0)
    nx, ny = ij.max(axis=0) + 1
    flat = ij[:, 1] * nx + ij[:, 0]
    cols = np.column_stack([np.ones(len(xy)), values]).T
    out = []
    for col in cols:
        grid = np.bincount(flat, col, minlength=nx * ny).reshape(ny, nx)
        box = cv2.boxFilter(grid, -1, (5, 5), normalize=False, borderType=cv2.BORDER_CONSTANT)
        out.append(box.ravel()[flat] - col)
    return tuple(out)


def filter_array(arr: np.ndarray, params: FlowParams | None = None) -> np.ndarray:
    """:func:`filter_vectors` on an (N, 5) vector array, by cell sums (see :func:`_cell_sums`)."""
    params = params or FlowParams()
    if len(arr) == 0:
        return arr
    r = params.isolated_radius_px
    (cnt,) = _cell_sums(arr[:, :2], np.empty((len(arr), 0)), r)
    arr = arr[cnt >= params.isolated_min_neighbours]
    if len(arr) == 0:
        return arr
    v = arr[:, 2:4]
    # the variance is summed over both components: one sum of |v|^2 suffices
    cnt, s1x, s1y, s2 = _cell_sums(arr[:, :2], np.column_stack([v, (v**2).sum(axis=1)]), r)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.column_stack([s1x, s1y]) / cnt[:, None]
        var = np.clip(s2 / cnt - (mean**2).sum(axis=1), 0.0, None)
    dev = np.hypot(*(v - mean).T)
    keep = (cnt == 0) | (dev <= params.deviation_tolerance * np.sqrt(var) + params.fb_max_px)
    return arr[keep]


def filter_vectors(df: pd.DataFrame, params: FlowParams | None = None) -> pd.DataFrame:
    """The two outlier filters in order: isolated features, then deviation from the local mean.

    The neighbourhood is the square of side ~2.5 ``isolated_radius_px`` around each vector (cell
    sums, see :func:`filter_array`), the fast form used on every frame pair; :func:`filter_isolated`
    and :func:`filter_deviation` are the exact disc forms, for inspection and tests.

    Parameters
    ----------
    df : DataFrame
        Vector table.
    params : FlowParams, optional
        ``isolated_radius_px``, ``isolated_min_neighbours``, ``deviation_tolerance`` and
        ``fb_max_px`` (the deviation floor) are used.

    Returns
    -------
    DataFrame
        The kept vectors.
    """
    arr = filter_array(df[VECTOR_COLUMNS].to_numpy(float), params)
    return _frame(arr)
