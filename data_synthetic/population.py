"""Bead populations: dense random disc packings per transverse layer, saltating beads on top.

Each transverse layer is an independent 2D random packing (periodic in x) relaxed by pairwise
overlap removal; a 3D bed seen through the flume width is the superposition of ``n_layers`` such
layers. No library packs polydisperse discs in a periodic strip with a rough free surface, so the
relaxation is written here (SciPy's KD-tree finds the contacts).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["pack_layer"]


def pack_layer(
    rng: np.random.Generator,
    diameters_px: np.ndarray,
    period_px: float,
    top_rows: np.ndarray,
    floor_row: float,
    obstacles: np.ndarray | None = None,
    n_iter: int = 120,
) -> tuple[np.ndarray, np.ndarray]:
    """Pack discs in the strip ``top_rows[i] <= y_i - r_i``, ``y_i + r_i <= floor_row`` (rows down).

    Parameters
    ----------
    rng : numpy.random.Generator
    diameters_px : (N,) ndarray
        Disc diameters [px].
    period_px : float
        Period of the strip in x [px]; positions are returned in [0, period_px).
    top_rows : (N,) ndarray
        Highest allowed row of each disc's top [px] (a per-disc value roughens the surface).
    floor_row : float
        Lowest allowed row of the discs' bottoms [px].
    obstacles : (M, 3) ndarray, optional
        Fixed discs ``(x_px, y_px, d_px)`` the packing must avoid (the intruder in a 2D bed).
    n_iter : int
        Relaxation sweeps.

    Returns
    -------
    x_px, y_px : (N,) ndarray
        Centres [px].
    """
    d = np.asarray(diameters_px, float)
    n = d.size
    r = d / 2.0
    lo = top_rows + r
    hi = np.maximum(floor_row - r, lo)
    x = rng.uniform(0.0, period_px, n)
    y = rng.uniform(lo, hi)
    if n < 2:
        return x, y
    obs = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, float).reshape(-1, 3)
    n_obs = len(obs)
    d_all = np.concatenate([d, obs[:, 2]])
    span = float(np.max(hi) - np.min(lo)) + 4 * d.max() + 1.0
    y0 = float(np.min(lo)) - 2 * d.max()
    for _ in range(n_iter):
        px = np.concatenate([x, np.mod(obs[:, 0], period_px)])
        py = np.concatenate([y, obs[:, 1]]) - y0
        pts = np.column_stack([np.mod(px, period_px), np.clip(py, 0, 2 * span - 1e-6)])
        tree = cKDTree(pts, boxsize=[period_px, 2 * span])
        pairs = tree.query_pairs(float(d_all.max()), output_type="ndarray")
        if len(pairs) == 0:
            break
        i, j = pairs[:, 0], pairs[:, 1]
        dx = pts[j, 0] - pts[i, 0]
        dx -= period_px * np.round(dx / period_px)
        dy = pts[j, 1] - pts[i, 1]
        dist = np.hypot(dx, dy)
        overlap = 0.5 * (d_all[i] + d_all[j]) - dist
        m = overlap > 1e-3
        if not np.any(m):
            break
        i, j, dx, dy, dist, overlap = i[m], j[m], dx[m], dy[m], dist[m], overlap[m]
        dist = np.maximum(dist, 1e-6)
        ux, uy = dx / dist, dy / dist
        # push both apart; an obstacle does not move, so its partner takes the whole overlap
        wi = np.where(j >= n, 1.0, 0.5)
        wj = np.where(i >= n, 1.0, 0.5)
        step = 0.55 * overlap
        mx = np.zeros(n + n_obs)
        my = np.zeros(n + n_obs)
        np.add.at(mx, i, -step * wi * ux)
        np.add.at(my, i, -step * wi * uy)
        np.add.at(mx, j, step * wj * ux)
        np.add.at(my, j, step * wj * uy)
        x = np.mod(x + mx[:n], period_px)
        y = np.clip(y + my[:n], lo, hi)
    return x, y
