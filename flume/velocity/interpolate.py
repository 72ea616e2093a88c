"""Gaussian-kernel interpolation of scattered vectors onto a regular grid (SciPy KD-tree).

Thesis appendix B, step 3: the vectors of a whole recording are interpolated onto a grid of step
``step_px`` with Gaussian weights ``exp(-r^2 / 2 sigma^2)``; a cell with no vector within the cut-off
radius is NaN (never 0, which would bias the row means towards rest).

Long recordings hold far more vectors than fit in memory, so :class:`GridBinner` streams them: each
vector is added to the sums (count, position, value, value^2) of its nearest grid node, a few
bincounts per frame pair. At the end the Gaussian kernel runs once over the node centroids weighted
by their counts (:meth:`GridBinner.interpolate`), which equals the kernel over the raw vectors to
within the spread of positions inside a node (at most half a step).

Row means are not robust: a few mismatched LK vectors (a window locking on a neighbouring grain,
10-15 px off, forward-backward consistent) dominate the mean of a slow row measured over few
pairs. :class:`RowHistogram` streams per-row histograms on an asinh scale (relative resolution
over six decades of displacement) from which row medians are read.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats
from scipy.spatial import cKDTree
from scipy.stats import mstats

__all__ = ["GridBinner", "RowHistogram", "gaussian_grid", "grid_axes", "trimmed_row_mean"]


def grid_axes(
    extent: tuple[float, float, float, float], step_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates of a regular grid.

    Parameters
    ----------
    extent : (x0, y0, x1, y1)
        Area covered [px]; nodes at ``x0, x0 + step, ... <= x1`` (same in y).
    step_px : float
        Grid step [px].

    Returns
    -------
    grid_x, grid_y : 1-D ndarray
        Column and row coordinates of the nodes [px].
    """
    x0, y0, x1, y1 = (float(v) for v in extent)
    if not step_px > 0:
        raise ValueError(f"step_px = {step_px!r}; expected a positive grid step in px")
    if x1 < x0 or y1 < y0:
        raise ValueError(f"extent = {extent!r}; expected x0 <= x1 and y0 <= y1")
    nx = int(np.floor((x1 - x0) / step_px + 1e-9)) + 1
    ny = int(np.floor((y1 - y0) / step_px + 1e-9)) + 1
    return x0 + step_px * np.arange(nx), y0 + step_px * np.arange(ny)


def gaussian_grid(
    points: ArrayLike,
    values: ArrayLike,
    *,
    step_px: float,
    sigma_px: float,
    weights: ArrayLike | None = None,
    extent: tuple[float, float, float, float] | None = None,
    cutoff_sigma: float = 3.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gaussian-kernel interpolation of scattered values onto a regular grid.

    ``field(g) = sum_i w_i K(|g - p_i|) v_i / sum_i w_i K(|g - p_i|)`` with
    ``K(r) = exp(-r^2 / 2 sigma^2)`` over the points within ``cutoff_sigma * sigma_px`` of node g,
    found with ``cKDTree.sparse_distance_matrix``. Nodes without any point in reach are NaN.

    Parameters
    ----------
    points : (N, 2) array_like
        Positions (x, y) [px].
    values : (N,) or (N, K) array_like
        Values at the points (e.g. displacements [px]).
    step_px : float
        Grid step [px].
    sigma_px : float
        Kernel standard deviation [px].
    weights : (N,) array_like, optional
        Point weights (e.g. the number of vectors a binned point stands for); default 1.
    extent : (x0, y0, x1, y1), optional
        Grid area [px]; default the bounding box of the points.
    cutoff_sigma : float
        Cut-off radius in kernel standard deviations.

    Returns
    -------
    grid_x : (nx,) ndarray
        Node columns [px].
    grid_y : (ny,) ndarray
        Node rows [px].
    field : (ny, nx) or (K, ny, nx) ndarray
        Interpolated values, NaN where no point is within the cut-off.

    Raises
    ------
    ValueError
        On empty input, mismatched lengths or non-positive step / sigma.

    Examples
    --------
    >>> gx, gy, f = gaussian_grid([[0, 0], [4, 0]], [1.0, 3.0], step_px=2, sigma_px=1)
    >>> np.round(f, 2).tolist()
    [[1.0, 2.0, 3.0]]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError("gaussian_grid: no points given; expected at least one vector")
    vals = np.asarray(values, dtype=float)
    squeeze = vals.ndim == 1
    vals = vals.reshape(len(vals), -1)
    if len(vals) != len(pts):
        raise ValueError(f"gaussian_grid: {len(pts)} points but {len(vals)} values; expected equal")
    if not sigma_px > 0:
        raise ValueError(f"sigma_px = {sigma_px!r}; expected a positive kernel width in px")
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, dtype=float).ravel()
    if len(w) != len(pts):
        raise ValueError(f"gaussian_grid: {len(pts)} points but {len(w)} weights; expected equal")
    if extent is None:
        extent = (pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())
    gx, gy = grid_axes(extent, step_px)
    nodes = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    pairs = cKDTree(pts).sparse_distance_matrix(
        cKDTree(nodes), cutoff_sigma * sigma_px, output_type="ndarray"
    )
    i, j, r = pairs["i"], pairs["j"], pairs["v"]
    k = w[i] * np.exp(-0.5 * (r / sigma_px) ** 2)
    n_nodes = len(nodes)
    den = np.bincount(j, k, minlength=n_nodes)
    num = np.stack(
        [np.bincount(j, k * vals[i, c], minlength=n_nodes) for c in range(vals.shape[1])]
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        field = np.where(den > 0, num / den, np.nan).reshape(vals.shape[1], len(gy), len(gx))
    return gx, gy, field[0] if squeeze else field


class GridBinner:
    """Streaming sums of vectors on the nodes of a regular grid (memory independent of duration).

    Parameters
    ----------
    extent : (x0, y0, x1, y1)
        Area covered [px] (full-frame coordinates).
    step_px : float
        Grid step [px].
    n_values : int
        Values per vector (e.g. 2 for dx, dy).

    Attributes
    ----------
    grid_x, grid_y : ndarray
        Node coordinates [px].
    count : (ny * nx,) ndarray
        Vectors binned on each node (after the pending batch is binned; see :meth:`centroids`).
    """

    def __init__(
        self, extent: tuple[float, float, float, float], step_px: float, n_values: int = 2
    ):
        self.grid_x, self.grid_y = grid_axes(extent, step_px)
        self.step_px = float(step_px)
        self.extent = tuple(float(v) for v in extent)
        n = len(self.grid_x) * len(self.grid_y)
        self.count = np.zeros(n)
        self.sum_xy = np.zeros((2, n))
        self.sum_v = np.zeros((n_values, n))
        self.sum_v2 = np.zeros((n_values, n))
        self.batch_size = 200_000
        self._buffer: list[np.ndarray] = []
        self._buffered = 0
        self._n_added = 0

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.grid_y), len(self.grid_x)

    def add(self, x: ArrayLike, y: ArrayLike, values: ArrayLike) -> None:
        """Add vectors at (x, y) [px] with ``values`` of shape (N, n_values).

        Vectors are buffered and binned in batches: one bincount over the whole grid per frame
        pair would cost more than the pair's optical flow on a 1024x500 frame.
        """
        x = np.asarray(x, dtype=float).ravel()
        y = np.asarray(y, dtype=float).ravel()
        v = np.asarray(values, dtype=float).reshape(len(x), -1)
        self._buffer.append(np.column_stack([x, y, v]))
        self._buffered += len(x)
        if self._buffered >= self.batch_size:
            self._flush()

    def _flush(self) -> None:
        if not self._buffer:
            return
        a = np.concatenate(self._buffer)
        self._buffer, self._buffered = [], 0
        x, y, v = a[:, 0], a[:, 1], a[:, 2:]
        ix = np.rint((x - self.extent[0]) / self.step_px).astype(np.intp)
        iy = np.rint((y - self.extent[1]) / self.step_px).astype(np.intp)
        ny, nx = self.shape
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        flat = (iy * nx + ix)[ok]
        x, y, v = x[ok], y[ok], v[ok]
        n = self.count.size
        self.count += np.bincount(flat, minlength=n)
        self.sum_xy[0] += np.bincount(flat, x, minlength=n)
        self.sum_xy[1] += np.bincount(flat, y, minlength=n)
        for c in range(v.shape[1]):
            self.sum_v[c] += np.bincount(flat, v[:, c], minlength=n)
            self.sum_v2[c] += np.bincount(flat, v[:, c] ** 2, minlength=n)
        self._n_added += int(ok.sum())

    @property
    def n_added(self) -> int:
        """Vectors added inside the extent."""
        self._flush()
        return self._n_added

    def centroids(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Occupied nodes as weighted points.

        Returns
        -------
        points : (M, 2) ndarray
            Mean position of the vectors of each occupied node [px].
        weights : (M,) ndarray
            Their number.
        means : (M, n_values) ndarray
            Their mean values.
        """
        self._flush()
        occ = self.count > 0
        c = self.count[occ]
        return (self.sum_xy[:, occ] / c).T, c, (self.sum_v[:, occ] / c).T

    def interpolate(self, sigma_px: float, cutoff_sigma: float = 3.0) -> np.ndarray:
        """Gaussian-kernel field on the grid, (n_values, ny, nx), NaN where nothing is in reach.

        Raises
        ------
        ValueError
            If no vector was added.
        """
        if self.n_added == 0:
            raise ValueError("GridBinner.interpolate: no vector was added; nothing to interpolate")
        pts, w, mean = self.centroids()
        _, _, field = gaussian_grid(
            pts,
            mean,
            step_px=self.step_px,
            sigma_px=sigma_px,
            weights=w,
            extent=self.extent,
            cutoff_sigma=cutoff_sigma,
        )
        return field

    def row_counts(self) -> np.ndarray:
        """Vectors binned on each grid row, (ny,)."""
        self._flush()
        return self.count.reshape(self.shape).sum(axis=1)

    def row_std(self) -> np.ndarray:
        """Pooled standard deviation of the vector values of each grid row, (n_values, ny); NaN for
        rows with fewer than 2 vectors."""
        ny, nx = self.shape
        n = self.row_counts()  # flushes
        s1 = self.sum_v.reshape(-1, ny, nx).sum(axis=2)
        s2 = self.sum_v2.reshape(-1, ny, nx).sum(axis=2)
        with np.errstate(invalid="ignore", divide="ignore"):
            var = (s2 - s1**2 / n) / (n - 1)
        return np.where(n > 1, np.sqrt(np.clip(var, 0.0, None)), np.nan)


class RowHistogram:
    """Streaming per-row histograms of one signed value, for row medians (memory independent of
    duration).

    Values are binned on ``t = asinh(v / scale_px)``: bins are uniform in v near zero (width about
    ``scale_px``) and logarithmic beyond, so one histogram resolves both a 1e-3 px creep and a
    20 px jump to about ``2 * limit_t / n_bins`` relative (1.4 % with the defaults); the median is
    interpolated linearly inside its bin. NumPy has no streaming quantile, hence the hand-written
    histogram.

    Parameters
    ----------
    grid_y : (ny,) ndarray
        Row coordinates of the grid [px] (regular step).
    limit_px : float
        Largest magnitude binned; larger values go to the end bins [px].
    scale_px : float
        Linear-to-logarithmic transition of the bins [px].
    n_bins : int
        Bins per row.
    """

    def __init__(
        self, grid_y: np.ndarray, limit_px: float, scale_px: float = 1e-3, n_bins: int = 2048
    ):
        self.grid_y = np.asarray(grid_y, dtype=float)
        if len(self.grid_y) < 1:
            raise ValueError("RowHistogram: grid_y is empty; expected at least one row")
        if not (limit_px > 0 and scale_px > 0):
            raise ValueError(
                f"RowHistogram: limit_px = {limit_px!r}, scale_px = {scale_px!r}; expected > 0"
            )
        self.step_px = float(self.grid_y[1] - self.grid_y[0]) if len(self.grid_y) > 1 else 1.0
        self.scale_px = float(scale_px)
        self.t_max = float(np.arcsinh(limit_px / scale_px))
        self.n_bins = int(n_bins)
        self._counts = np.zeros((len(self.grid_y), self.n_bins))
        # bin indices not yet counted: one bincount over many frame pairs instead of adding the
        # whole (ny, n_bins) table per pair, which cost as much as the rest of the filters
        self._pending: list[np.ndarray] = []
        self._n_pending = 0

    @property
    def counts(self) -> np.ndarray:
        """Per-row bin counts, (ny, n_bins)."""
        self._flush()
        return self._counts

    def _flush(self) -> None:
        if self._pending:
            flat = np.concatenate(self._pending)
            self._pending, self._n_pending = [], 0
            self._counts += np.bincount(flat, minlength=self._counts.size).reshape(
                self._counts.shape
            )

    def add(self, y: ArrayLike, values: ArrayLike) -> None:
        """Add values at rows ``y`` [px] (nearest grid row; rows outside are dropped)."""
        y = np.asarray(y, dtype=float).ravel()
        v = np.asarray(values, dtype=float).ravel()
        iy = np.rint((y - self.grid_y[0]) / self.step_px).astype(np.intp)
        t = np.arcsinh(v / self.scale_px)
        ib = np.floor((t + self.t_max) / (2 * self.t_max) * self.n_bins).astype(np.intp)
        ib = np.clip(ib, 0, self.n_bins - 1)
        ok = (iy >= 0) & (iy < len(self.grid_y)) & np.isfinite(t)
        flat = iy[ok] * self.n_bins + ib[ok]
        self._pending.append(flat)
        self._n_pending += flat.size
        if self._n_pending >= self._counts.size:
            self._flush()

    def quantile(self, q: float = 0.5) -> np.ndarray:
        """Per-row quantile ``q`` of the values [px], (ny,); NaN for empty rows."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"RowHistogram.quantile: q = {q!r}; expected 0 <= q <= 1")
        c = np.cumsum(self.counts, axis=1)
        n = c[:, -1]
        target = q * n
        k = np.array([np.searchsorted(ci, ti) for ci, ti in zip(c, target)])
        k = np.clip(k, 0, self.n_bins - 1)
        rows = np.arange(len(k))
        below = np.where(k > 0, c[rows, k - 1], 0.0)
        inside = self.counts[rows, k]
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.clip(np.where(inside > 0, (target - below) / inside, 0.5), 0.0, 1.0)
        t = -self.t_max + (k + frac) * (2 * self.t_max / self.n_bins)
        return np.where(n > 0, self.scale_px * np.sinh(t), np.nan)

    def row_counts(self) -> np.ndarray:
        """Values binned on each row, (ny,)."""
        return self.counts.sum(axis=1)


def trimmed_row_mean(
    field: np.ndarray, *, trim: float = 0.25, correlation_cells: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row, the trimmed mean of the finite cells of an interpolated field, its standard error
    and the number of cells behind it.

    The cells of a regular grid stand for equal areas, so a mean over them weights each part of a
    row by its area, as the image and the material velocity do. With few pairs, the deep rows are
    skewed across the columns (a few cells still hold one mismatched vector): the ``trim`` share
    of the cells at each end is left out (:func:`scipy.stats.trim_mean`). The standard error is
    the Winsorized one (:func:`scipy.stats.mstats.trimmed_stde`), with the cells counted as
    ``n / correlation_cells`` independent values (one grain spans several columns).

    Parameters
    ----------
    field : (ny, nx) ndarray
        Interpolated values, NaN where no vector is in reach.
    trim : float
        Share of the cells cut at each end (0 <= trim < 0.5).
    correlation_cells : float
        Columns over which the cells are correlated (>= 1).

    Returns
    -------
    mean, stderr, n_cells : (ny,) ndarray
        NaN mean where a row has no finite cell, NaN stderr with fewer than 3.
    """
    if not 0.0 <= trim < 0.5:
        raise ValueError(f"trim = {trim!r}; expected a share of cells in [0, 0.5)")
    f = np.asarray(field, dtype=float)
    ny = f.shape[0]
    mean = np.full(ny, np.nan)
    se = np.full(ny, np.nan)
    n = np.isfinite(f).sum(axis=1)
    n_eff = n / max(float(correlation_cells), 1.0)
    for r in np.flatnonzero(n > 0):
        v = f[r][np.isfinite(f[r])]
        mean[r] = stats.trim_mean(v, trim)
        if len(v) >= 3:
            # both divide by sqrt(n): rescale to the independent values (trimmed_stde fails
            # without trimming)
            raw = (
                float(mstats.trimmed_stde(v, limits=(trim, trim)))
                if trim > 0
                else float(np.std(v, ddof=1) / np.sqrt(len(v)))
            )
            se[r] = raw * np.sqrt(len(v) / max(n_eff[r], 1.0))
    return mean, se, n.astype(np.int64)
