"""Every candidate of one frame refined together: :func:`flume.tracking.refine.refine_bead` on
hundreds of beads of a frame at once, with no bead left to the scalar fit.

``--mode all`` refines ~350 candidates per frame, three sampling passes each. Bead by bead that
is ~130 small NumPy calls per pass (about a second per frame); here each step of a pass is one
call over the rays of all the candidates (:func:`refine_frame`): one ``cv2.remap`` of every ray
in the frame itself (the positions of :func:`flume.tracking.refine._ray_profiles`, so the same
samples to the last bit), the interior levels, the edge search
(:func:`flume.tracking.refine_batch._edge_points_batch`), the circle fit
(:func:`flume.tracking.refine_batch._fit_circle_batch`), the consensus fit of the fits a second
population of edge points may have pulled (:func:`_consensus_fit_batch`) and the visible
fraction (:func:`_visible_fraction_frame`). Beads cut by the frame border join the batch: their
rays leaving the frame read NaN (as in the scalar fit) and are masked. The results are those of
:func:`refine_bead` to floating-point round-off (``tests/test_refine_frame.py``).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from flume.config import TrackSettings
from flume.tracking.candidates import Levels
from flume.tracking.refine import _CONSENSUS_TOL_PX, RayGeometry, _bead_result
from flume.tracking.refine_batch import _edge_points_batch, _fit_circle_batch

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.TrackSettings`
_TRACK = TrackSettings()

__all__ = ["FRAME_FIT_COLUMNS", "refine_frame"]

#: the per-bead arrays :func:`refine_frame` returns (the keys of :func:`refine_bead`'s dict)
FRAME_FIT_COLUMNS = (
    "x_px",
    "y_px",
    "interior_transmission",
    "sigma_px",
    "diameter_px",
    "visible_fraction",
    "reliable",
    "n_edge",
    "arc_fraction",
    "spread",
    "well_fitted",
    "on_circle",
)


def refine_frame(
    img: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    *,
    rays: RayGeometry,
    levels: Levels,
    radius_prior_px: float,
    radius_prior_sigma: float,
    min_visible_fraction: float = _TRACK.min_visible_fraction,
    max_transmission: float = _TRACK.max_transmission,
    iterations: int = 2,
) -> dict[str, np.ndarray]:
    """:func:`refine_bead` at every start ``(x[b], y[b])`` of one frame, all beads at once.

    Parameters
    ----------
    img : (H, W) float32 ndarray
        Grey frame; ``x, y`` [px] (B,) are the starts in its coordinates.
    rays, levels, radius_prior_px, radius_prior_sigma, min_visible_fraction, max_transmission
        As in :func:`refine_bead` (one prior for every bead).
    iterations : int
        Sampling passes, each around the centre the previous one found (``converge_px = 0``
        of :func:`refine_bead`: always this many).

    Returns
    -------
    dict of (B,) ndarrays
        ``found`` (False where :func:`refine_bead` returns None) and the columns of
        :data:`FRAME_FIT_COLUMNS` (x_px, y_px, sigma_px, diameter_px [px], the flags and
        fractions as in :func:`refine_bead`; undefined where not found).
    """
    if img.dtype != np.float32 or img.ndim != 2:
        raise ValueError(f"expected a 2-D float32 frame, got {img.dtype} of shape {img.shape}")
    H, W = img.shape
    x = np.array(x, dtype=float)
    y = np.array(y, dtype=float)
    B = x.size
    R0 = rays.radius_px
    Rp = float(radius_prior_px)
    r_sigma = radius_prior_sigma * Rp
    alive = np.ones(B, dtype=bool)
    keys = ("r", "sigma", "spread", "n", "n_ok", "dark")
    last = {k: np.zeros(B) for k in keys}
    for _ in range(iterations):
        act = np.flatnonzero(alive)
        if act.size == 0:
            break
        p = _frame_pass(img, x[act], y[act], rays, Rp, r_sigma)
        # a fit that diverged or wandered off the candidate is not this bead
        fine = p["fine"]
        fine &= np.hypot(p["x"] - x[act], p["y"] - y[act]) <= R0
        fine &= (p["r"] > 0.5 * R0) & (p["r"] < 2 * R0)
        alive[act[~fine]] = False
        act = act[fine]
        x[act] = p["x"][fine]
        y[act] = p["y"][fine]
        for k in keys:
            last[k][act] = p[k][fine]
    out: dict[str, np.ndarray] = {"found": alive}
    idx = np.flatnonzero(alive)
    xs, ys, r, dark = x[idx], y[idx], last["r"][idx], last["dark"][idx]
    # the threshold of :func:`refine_bead` is a Python float compared with the float32 frame:
    # NumPy casts it to float32, so it is cast here too
    thr = (dark + 0.5 * max_transmission * (levels.bright - dark)).astype(np.float32)
    vis = _visible_fraction_frame(img, xs, ys, r, thr)
    n_edge = last["n"][idx].astype(int)
    n_ok = last["n_ok"][idx].astype(int)
    spread = last["spread"][idx]
    cols = _bead_result(
        xs,
        ys,
        r,
        last["sigma"][idx],
        spread,
        n_edge,
        n_ok,
        dark / max(levels.bright, 1e-9),
        vis,
        rays=rays,
        Rp=Rp,
        shape=(H, W),
        min_visible_fraction=min_visible_fraction,
    )
    for k, v in cols.items():
        full = np.zeros(B, dtype=v.dtype)
        full[idx] = v
        out[k] = full
    return out


def _profiles(img: np.ndarray, x: np.ndarray, y: np.ndarray, rays: RayGeometry) -> np.ndarray:
    """(B N, K) bilinear samples along the rays of B beads of one frame (NaN outside it): the
    float32 positions of :func:`flume.tracking.refine._ray_profiles`, in one remap call per
    ~30,000 rays (OpenCV's remap takes maps of fewer than 32,767 rows)."""
    B = x.size
    N, K = rays.off_x.shape
    mx = rays.off_x[None] + x.astype(np.float32)[:, None, None]
    my = rays.off_y[None] + y.astype(np.float32)[:, None, None]
    mx = mx.reshape(B * N, K)
    my = my.reshape(B * N, K)
    rows = max(N, 30_000 // N * N)
    parts = [
        cv2.remap(
            img,
            mx[a : a + rows],
            my[a : a + rows],
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=np.nan,
        )
        for a in range(0, B * N, rows)
    ]
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _interior_levels(inner: np.ndarray, inside: np.ndarray):
    """:func:`flume.tracking.refine._interior_level` per bead: ``inner`` (B, M) the samples
    inside 0.6 R (NaN outside the frame), ``inside`` (B,) whether every ray is in the frame.
    Returns the level, the noise [grey] and whether 20 samples at least were in the frame."""
    B, M = inner.shape
    p02 = np.empty(B, dtype=np.float32)
    p10 = np.empty(B, dtype=np.float32)
    valid = np.ones(B, dtype=bool)
    k02, k10 = int(0.02 * M), int(0.10 * M)
    a = np.flatnonzero(inside)
    if a.size:
        part = np.partition(inner[a], (k02, k10), axis=1)
        p02[a], p10[a] = part[:, k02], part[:, k10]
    b = np.flatnonzero(~inside)
    if b.size:
        # the samples in the frame only: NaN sorts last, the order statistics of the finite ones
        srt = np.sort(inner[b], axis=1)
        c = np.count_nonzero(np.isfinite(srt), axis=1)
        valid[b] = c >= 20
        rows = np.arange(b.size)
        p02[b] = srt[rows, (0.02 * c).astype(int)]
        p10[b] = srt[rows, (0.10 * c).astype(int)]
    noise = np.maximum((p10 - p02).astype(float) / 0.772, 0.5)
    dark = p10.astype(float) + 1.2816 * noise
    dark[~valid] = 0.0
    noise[~valid] = 1.0
    return dark, noise, valid


def _frame_pass(img, x, y, rays: RayGeometry, Rp: float, r_sigma: float) -> dict:
    """One sampling pass of :func:`refine_bead` for B beads of one frame: profiles, interior
    levels, edge points, circle fit, the consensus fit where the fit is suspect. Returns per
    bead arrays ``x, y, r, sigma, spread, n, n_ok, dark`` and ``fine`` (False where
    :func:`refine_bead` returns None)."""
    H, W = img.shape
    N = rays.n_rays
    tb = rays.tables
    B = x.size
    r_max = float(rays.radii[-1])
    prof = _profiles(img, x, y, rays)
    K = prof.shape[1]
    inside = (r_max <= x) & (x <= W - 1 - r_max) & (r_max <= y) & (y <= H - 1 - r_max)
    inner = prof.reshape(B, N, K)[:, :, : tb.n_inner].reshape(B, -1)
    dark, noise, fine = _interior_levels(inner, inside)
    r_edge, ok, enough = _edge_points_batch(
        prof, rays, dark, noise, Rp, B, nan_rays=np.repeat(~inside, N)
    )
    # fewer than 5 clean edges in the first pass: refine_bead keeps that pass, so fewer than
    # 5 points, no fit
    fine &= enough
    ok = ok.reshape(B, N)
    ok &= fine[:, None]
    n_ok = np.count_nonzero(ok, axis=1)
    fine &= n_ok >= 5
    ok &= fine[:, None]
    r_use = np.where(ok, r_edge.reshape(B, N), 0.0)
    px = x[:, None] + rays.cos[None] * r_use
    py = y[:, None] + rays.sin[None] * r_use
    z = px + 1j * py
    fit = _fit_circle_batch(z, ok, x + 1j * y, Rp, r_sigma)
    fine &= fit["fine"]
    # a fit that a second population of points may have pulled (:func:`_suspect`): the
    # consensus fit instead
    res = np.abs(np.hypot(px - fit["x"][:, None], py - fit["y"][:, None]) - fit["r"][:, None])
    off = np.count_nonzero((res > _CONSENSUS_TOL_PX) & ok, axis=1)
    suspect = fine & ((off > 0.1 * n_ok) | (np.abs(fit["r"] - Rp) > 2 * r_sigma))
    s = np.flatnonzero(suspect)
    if s.size:
        cf = _consensus_fit_batch(px[s], py[s], ok[s], x[s], y[s], Rp, r_sigma)
        for k in ("x", "y", "r", "sigma", "spread", "n"):
            fit[k][s] = cf[k]
        fine[s] = cf["fine"]
    fine &= np.isfinite(fit["x"]) & np.isfinite(fit["y"]) & np.isfinite(fit["r"])
    return {**fit, "fine": fine, "n_ok": n_ok, "dark": dark}


def _consensus_fit_batch(px, py, ok, x0, y0, r_prior: float, r_sigma: float, n_pairs: int = 48):
    """:func:`flume.tracking.refine._consensus_fit` on B point sets at once: ``px, py`` (B, N)
    the edge points [px] of each ray, ``ok`` (B, N) the rays that hold one, ``x0, y0`` (B,) the
    starts. The points of a set are taken in ray order, as there; the candidate centres of the
    pairs (a quarter and a third of the points apart) are (B, C) arrays, invalid pairs masked.
    Returns per set ``x, y, r, sigma, spread, n, fine`` (the least-squares fit on the largest
    consistent set)."""
    B, N = px.shape
    n = np.count_nonzero(ok, axis=1)
    fine = n >= 6
    # the points of each set first, in ray order (a stable sort of the masks)
    order = np.argsort(~ok, axis=1, kind="stable")
    qx = np.take_along_axis(px, order, axis=1)
    qy = np.take_along_axis(py, order, axis=1)
    valid = np.arange(N)[None, :] < n[:, None]
    nn = np.maximum(n, 1)[:, None]
    step = np.maximum(1, n // n_pairs)[:, None]
    i = np.arange(N)[None, :] * step
    pair_ok = i < n[:, None]
    i = np.minimum(i, N - 1)
    j = np.concatenate([(i + n[:, None] // 4) % nn, (i + n[:, None] // 3) % nn], axis=1)
    i = np.concatenate([i, i], axis=1)
    pair_ok = np.concatenate([pair_ok, pair_ok], axis=1)
    xi, xj = np.take_along_axis(qx, i, axis=1), np.take_along_axis(qx, j, axis=1)
    yi, yj = np.take_along_axis(qy, i, axis=1), np.take_along_axis(qy, j, axis=1)
    mx, my = 0.5 * (xi + xj), 0.5 * (yi + yj)
    dx, dy = xj - xi, yj - yi
    c = np.hypot(dx, dy)
    pair_ok &= (c > 1e-6) & (c < 2 * r_prior)
    fine &= pair_ok.any(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.sqrt(r_prior**2 - (0.5 * c) ** 2)
        nx, ny = -dy / c, dx / c
    # the candidates in the order of the scalar fit: every pair's first centre, then the second
    cand_x = np.concatenate([mx + h * nx, mx - h * nx], axis=1)
    cand_y = np.concatenate([my + h * ny, my - h * ny], axis=1)
    cand_ok = np.concatenate([pair_ok, pair_ok], axis=1)
    on = _on_circle(
        qx[:, None, :] - cand_x[:, :, None], qy[:, None, :] - cand_y[:, :, None], r_prior
    )
    on &= valid[:, None, :]
    votes = np.where(cand_ok, np.count_nonzero(on, axis=2), -1)
    # most votes; among equals, the candidate nearest the start, then the first (np.lexsort)
    d0 = np.hypot(cand_x - x0[:, None], cand_y - y0[:, None])
    top = votes == votes.max(axis=1, keepdims=True)
    best = np.argmin(np.where(top & cand_ok, d0, np.inf), axis=1)
    rows = np.arange(B)
    keep = on[rows, best]
    fine &= np.count_nonzero(keep, axis=1) >= 5
    keep &= fine[:, None]
    bx, by = cand_x[rows, best], cand_y[rows, best]
    bx = np.where(fine, bx, x0)
    by = np.where(fine, by, y0)
    fit = _fit_circle_batch(qx + 1j * qy, keep, bx + 1j * by, r_prior, r_sigma)
    fit["fine"] &= fine
    return fit


def _on_circle(dx: np.ndarray, dy: np.ndarray, r: float, rel: float = 1e-9) -> np.ndarray:
    """``abs(np.hypot(dx, dy) - r) < _CONSENSUS_TOL_PX`` (the test of
    :func:`flume.tracking.refine._consensus_fit`), decided on the squared distance wherever it is
    more than ``rel`` (relative) away from the bounds ``(r -/+ tol)**2``, far above the rounding of
    either form; the few points nearer a bound are tested as there. Why: on the (B, 4 N, N)
    arrays of every candidate centre against every point, np.hypot costs ~15 times the squares."""
    tol = _CONSENSUS_TOL_PX
    d2 = dx * dx
    d2 += dy * dy
    lo = (r - tol) ** 2 if r > tol else -1.0
    hi = (r + tol) ** 2
    on = (d2 > lo * (1 + rel)) & (d2 < hi * (1 - rel))
    near = (np.abs(d2 - lo) <= rel * abs(lo)) | (np.abs(d2 - hi) <= rel * hi)
    if near.any():
        on[near] = np.abs(np.hypot(dx[near], dy[near]) - r) < tol
    return on


def _visible_fraction_frame(img, x, y, r, threshold, edge_px: float = 1.5) -> np.ndarray:
    """:func:`flume.tracking.refine._visible_fraction` for B discs of one frame at once: the
    share of each disc inside the frame times the share of its inner part (radius ``r -
    edge_px``, inside the frame) darker than ``threshold`` (B,) [grey level, float32 as the
    scalar comparison casts it]. Pixel counts on one grid for all discs (the largest disc's
    box: the pixels beyond a smaller disc's own box are outside it, so the counts are the
    same)."""
    H, W = img.shape
    B = x.size
    if B == 0:
        return np.zeros(0)
    r_int = math.ceil(float(r.max())) + 1
    G = 2 * r_int + 1
    xi = np.round(x).astype(int)
    yi = np.round(y).astype(int)
    g = np.arange(-r_int, r_int + 1)
    gy = (yi[:, None] + g)[:, :, None]  # (B, G, 1)
    gx = (xi[:, None] + g)[:, None, :]  # (B, 1, G)
    rho2 = (gx - x[:, None, None]) ** 2 + (gy - y[:, None, None]) ** 2
    disc = rho2 <= (r * r)[:, None, None]
    in_frame = ((gy >= 0) & (gy < H)) & ((gx >= 0) & (gx < W))
    r_in = np.maximum(r - edge_px, 1.0)
    inner = rho2 <= (r_in * r_in)[:, None, None]
    inner &= in_frame
    # each disc's box of pixels as a window of the frame padded by the box size (a strided
    # view: one contiguous row copy per box row, not an index per pixel); the padding is
    # outside the frame, never counted
    pad = np.full((H + 2 * G, W + 2 * G), np.inf, dtype=img.dtype)
    pad[G : G + H, G : G + W] = img
    oy = np.clip(yi - r_int + G, 0, H + G)
    ox = np.clip(xi - r_int + G, 0, W + G)
    pix = sliding_window_view(pad, (G, G))[oy, ox]
    dark = pix < threshold[:, None, None]
    dark &= inner
    n_disc = np.count_nonzero(disc, axis=(1, 2))
    disc &= in_frame
    n_in_frame = np.count_nonzero(disc, axis=(1, 2))
    n_inner = np.count_nonzero(inner, axis=(1, 2))
    n_dark = np.count_nonzero(dark, axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        vis = (n_in_frame / n_disc) * (n_dark / n_inner)
    return np.where((n_disc > 0) & (n_inner > 0), vis, 0.0)
