"""The batched refinement: :func:`flume.tracking.refine.refine_bead` on one bead in several frames
at once.

The intruder tracker's fast path fits the bead in several frames at once
(:func:`refine_beads_batch`: the same steps, each one NumPy call over the rays of all frames),
leaving to :func:`flume.tracking.refine.refine_bead` the cases it does not cover (rays outside
the frame, the consensus fit). Its edge search (:func:`_edge_points_batch`) and circle fit
(:func:`_fit_circle_batch`) also serve :mod:`flume.tracking.refine_frame`, which refines every
candidate of one frame at once, those cases included.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from flume.config import TrackSettings
from flume.tracking.candidates import Levels
from flume.tracking.refine import (
    _CONSENSUS_TOL_PX,
    RayGeometry,
    _bead_result,
    _leave_opaque,
    _RayTables,
)

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.TrackSettings`
_TRACK = TrackSettings()

__all__ = ["refine_beads_batch"]


def refine_beads_batch(
    frames,
    x: np.ndarray,
    y: np.ndarray,
    *,
    rays: RayGeometry,
    levels: Levels,
    radius_prior_px: float,
    radius_prior_sigma: float,
    min_visible_fraction: float = _TRACK.min_visible_fraction,
    max_transmission: float = _TRACK.max_transmission,
    converge_px: float = 0.0,
    iterations: int = 2,
    keep_transmissive: bool = False,
) -> list[dict | None]:
    """:func:`refine_bead` (``iterations`` passes, ``converge_px`` as there) on B beads at
    once, one in each of B frames (every candidate of one frame is
    :func:`flume.tracking.refine_frame.refine_frame`), for the common case only: every ray
    inside the frame and a plain least-squares fit.

    Why: a fit on one frame is ~130 NumPy calls on arrays of ~100 rays x 60 samples, each call
    costing about as much as its work; here every step is one call over the rays of the B
    frames stacked, ``(B N, K)``, with per-frame levels, medians and 3x3 solves as arrays.
    Each pass samples a square crop around its start (half size ``ceil(r_max) + 2`` px), so a
    second pass follows a first one that moved the centre by several pixels.

    Parameters
    ----------
    frames : sequence of B (H, W) ndarrays
        Grey frames; ``x, y`` [px] (B,) are the starts in frame coordinates.
    rays, levels, radius_prior_px, radius_prior_sigma, min_visible_fraction, max_transmission
        As in :func:`refine_bead` (one prior for the whole batch).
    converge_px, iterations
        As in :func:`refine_bead`.
    keep_transmissive : bool
        Return fits whose interior lets through more than ``max_transmission`` too (as
        :func:`refine_bead` does, ``interior_transmission`` telling), instead of None.

    Returns
    -------
    list
        Per frame the dict of :func:`refine_bead` in frame coordinates, plus ``start_x,
        start_y`` [px], the start of the pass that gave it; or None where the batched fit
        cannot stand for it: a ray leaves the frame, fewer than 5 edge points, a fit that a
        second population of points may have pulled (the consensus fit of :func:`refine_bead`),
        a diverged or wandered fit, an interior above ``max_transmission``. The caller runs
        :func:`refine_bead` itself there, so the batch only ever handles the clean cases.
    """
    B = len(frames)
    H, W = frames[0].shape
    x = np.asarray(x, dtype=float).copy()
    y = np.asarray(y, dtype=float).copy()
    R0 = rays.radius_px
    Rp = float(radius_prior_px)
    r_sigma = radius_prior_sigma * Rp
    m = math.ceil(float(rays.radii[-1])) + 2
    S = 2 * m + 1
    out: list[dict | None] = [None] * B
    todo = np.arange(B)
    final = np.zeros(B, dtype=bool)
    store: dict[str, np.ndarray] = {}
    last_crops = np.empty((B, S, S), dtype=np.float32)
    origin = np.zeros((B, 2))
    for it in range(iterations):
        # crops wholly inside the frame (near the border refine_bead handles the cut)
        xi = np.round(x[todo]).astype(int)
        yi = np.round(y[todo]).astype(int)
        ok = (xi - m >= 0) & (xi + m + 1 <= W) & (yi - m >= 0) & (yi + m + 1 <= H)
        todo, xi, yi = todo[ok], xi[ok], yi[ok]
        if todo.size == 0:
            break
        crops = np.empty((todo.size, S, S), dtype=np.float32)
        for j, b in enumerate(todo):
            crops[j] = frames[b][yi[j] - m : yi[j] + m + 1, xi[j] - m : xi[j] + m + 1]
        xa, ya = xi - m, yi - m
        res = _batch_pass(crops, x[todo] - xa, y[todo] - ya, rays, Rp, r_sigma)
        res["x"] += xa
        res["y"] += ya
        fine = res["fine"]
        shift = np.hypot(res["x"] - x[todo], res["y"] - y[todo])
        fine &= (shift <= R0) & (res["r"] > 0.5 * R0) & (res["r"] < 2 * R0)
        # the disc wholly inside the crop (the visible fraction reads it there)
        fine &= res["r"] < float(rays.radii[-1]) - 1.0
        # stop after the first pass where it moved the centre by less than converge_px
        done = fine & ((shift < converge_px) | (it == iterations - 1))
        res["start_x"], res["start_y"] = x[todo].copy(), y[todo].copy()
        for key, v in res.items():
            if key not in store:
                store[key] = np.zeros(B, dtype=v.dtype)
            store[key][todo[done]] = v[done]
        final[todo[done]] = True
        last_crops[todo[done]] = crops[done]
        origin[todo[done]] = np.stack([xa, ya], axis=1)[done]
        x[todo] = np.where(fine, res["x"], x[todo])
        y[todo] = np.where(fine, res["y"], y[todo])
        todo = todo[fine & ~done]
        if todo.size == 0:
            break
    idx = np.flatnonzero(final)
    if idx.size == 0:
        return out
    s = {k: v[idx] for k, v in store.items()}
    dark = s["dark"]
    interior = dark / max(levels.bright, 1e-9)
    vis = _visible_fraction_batch(
        last_crops[idx],
        s["x"] - origin[idx, 0],
        s["y"] - origin[idx, 1],
        s["r"],
        dark + 0.5 * max_transmission * (levels.bright - dark),
    )
    for j, b in enumerate(idx):
        if interior[j] > max_transmission and not keep_transmissive:
            continue
        out[b] = _bead_result(
            float(s["x"][j]),
            float(s["y"][j]),
            float(s["r"][j]),
            float(s["sigma"][j]),
            float(s["spread"][j]),
            int(s["n"][j]),
            int(s["n_ok"][j]),
            float(interior[j]),
            float(vis[j]),
            rays=rays,
            Rp=Rp,
            shape=(H, W),
            min_visible_fraction=min_visible_fraction,
        ) | {"start_x": float(s["start_x"][j]), "start_y": float(s["start_y"][j])}
    return out


def _masked_median(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Per-row median of ``v`` over ``m`` (B, N) as :func:`_median` takes it (NaN for an empty
    row): one sort of the rows with the masked-out values last."""
    c = np.count_nonzero(m, axis=1)
    srt = np.sort(np.where(m, v, np.inf), axis=1)
    rows = np.arange(v.shape[0])
    hi = srt[rows, np.maximum(c // 2, 0)]
    lo = srt[rows, np.maximum((c - 1) // 2, 0)]
    med = np.where(c % 2 == 1, hi, 0.5 * (lo + hi))
    return np.where(c > 0, med, np.nan)


def _batch_pass(crops, x, y, rays: RayGeometry, Rp: float, r_sigma: float) -> dict:
    """One sampling pass of :func:`refine_beads_batch` over B crops: profiles, interior levels,
    edge points (the steps of :func:`_edge_points`, per-ray levels), circle fit. Returns per
    frame arrays ``x, y, r, sigma, spread, n, n_ok, dark`` and ``fine`` (the fit stands)."""
    B, S, _ = crops.shape
    N = rays.n_rays
    tb = rays.tables
    r_max = float(rays.radii[-1])
    fine = (x >= r_max) & (x <= S - 1 - r_max) & (y >= r_max) & (y <= S - 1 - r_max)
    # the crops stacked into one (B S, S) image: one remap call; no ray leaves its crop (``fine``).
    # The positions carry the whole-crop offsets in float32: ~1e-4 px of rounding at B S ~ 2,000
    # rows, far below the 0.02-0.05 px scatter of the centre, but not the last bit of
    # :func:`_ray_profiles`
    yoff = (np.arange(B) * S).astype(np.float32)
    mx = rays.off_x[None] + x.astype(np.float32)[:, None, None]
    my = (rays.off_y[None] + y.astype(np.float32)[:, None, None]) + yoff[:, None, None]
    prof = cv2.remap(
        crops.reshape(B * S, S),
        mx.reshape(B * N, -1),
        my.reshape(B * N, -1),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )
    K = prof.shape[1]
    # interior level and noise per frame (:func:`_interior_level`)
    inner = prof.reshape(B, N, K)[:, :, : tb.n_inner].reshape(B, -1)
    k02, k10 = int(0.02 * inner.shape[1]), int(0.10 * inner.shape[1])
    part = np.partition(inner, (k02, k10), axis=1)
    # the levels in double precision from the float32 samples, as float() gives them there
    noise = np.maximum((part[:, k10] - part[:, k02]).astype(float) / 0.772, 0.5)
    dark = part[:, k10].astype(float) + 1.2816 * noise
    r_edge, ok, enough = _edge_points_batch(prof, rays, dark, noise, Rp, B)
    fine &= enough
    ok = ok.reshape(B, N)
    r_edge = r_edge.reshape(B, N)
    n_ok = np.count_nonzero(ok, axis=1)
    fine &= n_ok >= 5
    ok &= fine[:, None]
    r_use = np.where(ok, r_edge, 0.0)
    z = (x[:, None] + rays.cos[None] * r_use) + 1j * (y[:, None] + rays.sin[None] * r_use)
    fit = _fit_circle_batch(z, ok, x + 1j * y, Rp, r_sigma)
    fine &= fit["fine"]
    # a fit that a second population of points may have pulled (:func:`_suspect`): left to
    # :func:`refine_bead`, whose consensus fit handles it
    c = fit["x"] + 1j * fit["y"]
    res = np.abs(np.abs(z - c[:, None]) - fit["r"][:, None])
    off = np.count_nonzero((res > _CONSENSUS_TOL_PX) & ok, axis=1)
    fine &= ~((off > 0.1 * n_ok) | (np.abs(fit["r"] - Rp) > 2 * r_sigma))
    fine &= np.isfinite(fit["x"]) & np.isfinite(fit["y"]) & np.isfinite(fit["r"])
    return {**fit, "fine": fine, "n_ok": n_ok, "dark": dark}


def _edge_points_batch(
    prof, rays: RayGeometry, dark, noise, radius_px: float, B: int, nan_rays=None
):
    """:func:`_edge_points` (default settings) on the rays of B frames stacked, ``prof``
    (B N, K), with the interior level ``dark`` and ``noise`` [grey] of each frame (B,). Every
    sample is in the frame, except on the rays ``nan_rays`` (B N,) bool, if given, which may
    leave it (NaN samples; ``inside=False`` there). Returns the edge radii [px] and validity,
    (B N,), and per frame whether the first pass found 5 clean edges (where not,
    :func:`_edge_points` keeps that pass).

    The per-frame scalars of :func:`_edge_points` are per-ray arrays here; they are compared
    with the float32 samples in float32, as NumPy casts a Python float to the array's type."""
    N = rays.n_rays
    tb = rays.tables
    outer_px = tb.outer_px
    step = tb.step
    span = tb.span
    n_seg = tb.n_seg
    BN, K = prof.shape
    rows = np.arange(BN)
    row_off = (rows * K + tb.start)[:, None]
    dark_r = np.repeat(dark.astype(np.float32), N)
    noise_r = np.repeat(noise, N)
    seg = prof[:, tb.start :]
    flat = prof.reshape(-1)
    tau = np.repeat((dark + 4.0 * noise).astype(np.float32), N)
    k_back = int(np.searchsorted(tb.radii, radius_px - 2.0))
    k1, has = _leave_opaque(seg, tau, k_back)
    k0 = np.maximum(k1 - round(1.5 / step), 1)
    # the crossing is searched from k0 on: first in the _CROSS_WINDOW samples from k0, then
    # beyond them on the rays that have none there (the whole-row searches cost several times
    # the work near the edge)
    seg0 = rows * K + tb.start  # flat index of each ray's first search sample
    cross = _seg_windows(flat, seg0, k0, _CROSS_WINDOW, n_seg)
    # the outside level of the first pass, just past the leaving point, lies in that window
    win, win_start = cross, k0
    k_ref = k1
    for p in range(2):
        outside = _window_sums(
            win, win_start, k_ref + tb.outer_win[0, 0], tb.outer_win.size, flat, seg0, n_seg
        )
        np.true_divide(outside, tb.n_outer, out=outside, casting="unsafe")
        half = 0.5 * (dark_r + outside)
        above = cross >= half[:, None]
        j = above.argmax(axis=1)
        has2 = above.reshape(-1).take(rows * _CROSS_WINDOW + j)
        k = k0 + j
        rest = np.flatnonzero(~has2 & (k0 + _CROSS_WINDOW < n_seg))
        if rest.size:
            far = seg[rest] >= half[rest, None]
            far &= tb.cols >= (k0[rest] + _CROSS_WINDOW)[:, None]
            jf = far.argmax(axis=1)
            has2[rest] = far.reshape(-1).take(np.arange(rest.size) * n_seg + jf)
            k[rest] = jf
        k[~has2] = 0  # no crossing: argmax's 0, as the whole-row search gives
        np.maximum(k, 1, out=k)
        kk = row_off[:, 0] + k
        v0 = flat.take(kk - 1)
        v1 = flat.take(kk)
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = (half - v0) / (v1 - v0)
        np.maximum(frac, 0.0, out=frac)
        np.minimum(frac, 1.0, out=frac)
        r_edge = tb.radii[0] + (k - 1 + frac) * step
        ok = has & has2
        near = _seg_windows(flat, seg0, k - span, 2 * span, n_seg)  # k - span .. k + span - 1
        clean, width = _clean_edges_batch(near, tb, dark_r, outside, noise_r, ok, B)
        if p == 1:
            break
        good = (ok & clean).reshape(B, N)
        enough = np.count_nonzero(good, axis=1) >= 5
        # frames with fewer than 5 clean edges stop here in :func:`_edge_points`; they fail the
        # batch anyway (fewer than 5 points), so the second pass runs on every frame
        w_med = _masked_median(width.reshape(B, N), good)
        shift = np.maximum(0, np.round((np.nan_to_num(w_med) - outer_px[0]) / step)).astype(int)
        k_ref = k + np.repeat(shift, N)
        win, win_start = near, k - span
    ok &= clean
    if nan_rays is not None and nan_rays.any():
        # a NaN before the crossing means the ray left the frame: the edge there is not seen
        rr = np.flatnonzero(nan_rays)
        isnan = np.isnan(seg[rr])
        last = np.minimum(k[rr] + max(2, round(outer_px[1] / step)), n_seg - 1)
        first_nan = np.where(isnan.any(axis=1), isnan.argmax(axis=1), n_seg)
        ok[rr] &= first_nan > last
    ok &= np.isfinite(r_edge) & (np.abs(r_edge - radius_px) < 0.3 * radius_px)
    return r_edge, ok, enough


def _seg_windows(flat, seg0, s, width: int, n_seg: int) -> np.ndarray:
    """(B N, width) samples ``s .. s + width - 1`` (B N,) of each ray's search segment, the
    indices clipped to the segment (its end samples repeated, as the index tables of
    :func:`_edge_points` clip them). ``flat``: the ray profiles flattened; ``seg0``: the flat
    index of each segment's first sample. Each window is one strided row of the flat profiles
    (one copy per ray, not an index per sample); the few that cross a segment end are gathered
    again by clipped indices."""
    pos = seg0 + s
    cut = np.flatnonzero((s < 0) | (s + width > n_seg))
    if cut.size:
        pos[cut] = seg0[cut]  # any window in the array; replaced below
    out = sliding_window_view(flat, width)[pos]
    if cut.size:
        idx = np.clip(s[cut, None] + np.arange(width), 0, n_seg - 1)
        out[cut] = flat.take(idx + seg0[cut, None])
    return out


def _window_sums(win, win_start, s, width: int, flat, seg0, n_seg: int) -> np.ndarray:
    """``np.add.reduce`` of the index-clipped samples ``s .. s + width - 1`` (B N,) of each ray's
    search segment, read from its window ``win`` (B N, L) of the consecutive samples from
    ``win_start`` (:func:`_seg_windows`) for the rays at the most common offset (a strided view,
    no copy), gathered for the others: the same samples in the same order, the same sums."""
    col = s - win_start
    inside = (col >= 0) & (col + width <= win.shape[1])
    c = int(np.bincount(col[inside]).argmax()) if inside.any() else 0
    out = np.add.reduce(win[:, c : c + width], axis=1)
    other = np.flatnonzero(col != c)
    if other.size:
        out[other] = np.add.reduce(_seg_windows(flat, seg0[other], s[other], width, n_seg), axis=1)
    return out


#: samples searched for the half-level crossing from 1.5 px before the leaving point before
#: the rest of the ray (4 px at the quarter-pixel step: ~97 % of the crossings of a real frame)
_CROSS_WINDOW = 16


def _clean_edges_batch(near, tb: _RayTables, dark_r, outside, noise_r, usable, B):
    """:func:`_clean_edges` (default settings) with per-ray levels and the median rise width
    taken per frame; ``near`` (B N, 2 span): each ray's samples ``span`` before and after its
    crossing."""
    rise = outside - dark_r
    ok = rise > (8.0 * noise_r).astype(np.float32)
    span = tb.span
    hit = np.ones((near.shape[0], 2 * span + 2), dtype=bool)
    np.greater_equal(near[:, span:], (dark_r + 0.75 * rise)[:, None], out=hit[:, :span])
    # backwards from the sample before the crossing
    np.less_equal(
        near[:, span - 1 :: -1], (dark_r + 0.25 * rise)[:, None], out=hit[:, span + 1 : -1]
    )
    kf = hit[:, : span + 1].argmax(axis=1)
    kb = hit[:, span + 1 :].argmax(axis=1)
    width = (kf + kb + 1) * tb.step
    good = (ok & usable).reshape(B, -1)
    n_good = np.count_nonzero(good, axis=1)
    w_med = _masked_median(width.reshape(B, -1), good)
    lim = np.where(n_good >= 5, 2.0 * np.maximum(w_med, tb.step), np.inf)
    ok &= width <= np.repeat(lim, good.shape[1])
    return ok, width


def _fit_circle_batch(z, m, c0, r_prior: float, r_sigma: float, rounds: int = 3) -> dict:
    """:func:`_fit_circle` on B point sets at once: ``z`` (B, N) complex points, ``m`` (B, N)
    the points each set holds, ``c0`` (B,) complex starts. Sums are masked sums, the 3x3 solves
    Cramer's rule on arrays; a set stops iterating (and rejecting outliers) when
    :func:`_fit_circle` would, and leaves the arrays then (most converge in two or three
    Gauss-Newton steps: the later ones run on a few rows). Returns per-set arrays ``x, y, r,
    sigma, spread, n, fine``."""
    B = z.shape[0]
    c = c0.astype(complex).copy()
    r = np.full(B, float(r_prior))
    keep = m.copy()
    sigma_e = np.full(B, 0.3)
    fine = np.count_nonzero(m, axis=1) >= 5
    rnd_active = fine.copy()
    for rnd in range(rounds):
        act = np.flatnonzero(rnd_active)
        w = keep[act].astype(float)
        zz = z[act]
        wp2 = (sigma_e[act] / r_sigma) ** 2
        c[act], r[act], sing = _gauss_newton(zz, w, c[act], r[act], wp2, r_prior)
        fine[act[sing]] = False
        res_all = np.abs(zz - c[act, None]) - r[act, None]
        kk = keep[act]
        n_in = np.count_nonzero(kk, axis=1)
        fine[act[n_in < 5]] = False
        go = n_in >= 5
        rnd_active[act[~go]] = False
        act, res_all, kk, n_in = act[go], res_all[go], kk[go], n_in[go]
        rk = np.where(kk, res_all, 0.0)
        sigma_e[act] = np.maximum(np.sqrt((rk * rk).sum(axis=1) / np.maximum(n_in - 3, 1)), 0.02)
        if rnd == rounds - 1 or act.size == 0:
            break
        med = _masked_median(res_all, kk)
        mad = 1.4826 * _masked_median(np.abs(res_all - med[:, None]), kk)
        tol = np.maximum(3.0 * mad, 0.5)
        new_keep = (np.abs(res_all) < tol[:, None]) & m[act]
        n_new = np.count_nonzero(new_keep, axis=1)
        same = (new_keep == kk).all(axis=1)
        stop = (n_new < 5) | same
        keep[act[~stop]] = new_keep[~stop]
        rnd_active[act[stop]] = False
    t = z - c[:, None]
    t /= np.maximum(np.abs(t), 1e-300)
    w = keep.astype(float)
    n = w.sum(axis=1)
    tw = t * w
    s1 = tw.sum(axis=1)
    s2 = (tw * t).sum(axis=1)
    a, b_, cc = 0.5 * (n + s2.real), 0.5 * s2.imag, s1.real
    e, f = 0.5 * (n - s2.real), s1.imag
    i = n + (sigma_e / r_sigma) ** 2
    det = a * (e * i - f * f) + b_ * (cc * f - b_ * i) + cc * (b_ * f - cc * e)
    fine &= det > 0
    det = np.where(det > 0, det, 1.0)
    var_x = sigma_e**2 * (e * i - f * f) / det
    var_y = sigma_e**2 * (a * i - cc * cc) / det
    spread = np.hypot(cc, f) / np.maximum(n, 1)
    sigma = np.sqrt(np.maximum(0.5 * (var_x + var_y), 0.0))
    return {
        "x": c.real,
        "y": c.imag,
        "r": r,
        "sigma": sigma,
        "n": n.astype(int),
        "spread": spread,
        "fine": fine,
    }


def _gauss_newton(z, w, c, r, wp2, r_prior: float, steps: int = 6):
    """The Gauss-Newton steps of one round of :func:`_fit_circle` on the point sets ``z`` (M, N)
    weighted by ``w`` (0 or 1), from the centres ``c`` and radii ``r`` (M,): a set stops when a
    step moves it by less than 1e-3 px, or on a singular normal matrix (``sing``: no fit).
    Returns the centres, radii and ``sing``."""
    c = c.copy()
    r = r.copy()
    n = w.sum(axis=1)
    sing_all = np.zeros(c.size, dtype=bool)
    act = np.arange(c.size)
    for _ in range(steps):
        zz, ww, cc_, rr = z[act], w[act], c[act], r[act]
        t = zz - cc_[:, None]
        d = np.abs(t)
        np.maximum(d, 1e-9, out=d)
        t /= d
        d -= rr[:, None]
        tw = t * ww
        s1 = tw.sum(axis=1)
        s2 = (tw * t).sum(axis=1)
        sd = (tw * d).sum(axis=1)
        sdd = (ww * d).sum(axis=1)
        nn = n[act]
        a = 0.5 * (nn + s2.real)
        b_ = 0.5 * s2.imag
        cc = s1.real
        e = 0.5 * (nn - s2.real)
        f = s1.imag
        i = nn + wp2[act]
        u, v, wr = sd.real, sd.imag, sdd - wp2[act] * (rr - r_prior)
        q0 = e * i - f * f
        q1 = cc * f - b_ * i
        q2 = b_ * f - cc * e
        det = a * q0 + b_ * q1 + cc * q2
        sing = ~(np.abs(det) > 1e-12 * np.maximum(np.abs(a * e * i), 1e-300))
        sing_all[act[sing]] = True
        det = np.where(sing, 1.0, det)
        d0 = (q0 * u + q1 * v + q2 * wr) / det
        d1 = (q1 * u + (a * i - cc * cc) * v + (b_ * cc - a * f) * wr) / det
        d2 = (q2 * u + (b_ * cc - a * f) * v + (a * e - b_ * b_) * wr) / det
        upd = ~sing
        c[act[upd]] = (cc_ + (d0 + 1j * d1))[upd]
        r[act[upd]] = (rr + d2)[upd]
        more = upd & ~(np.maximum(np.maximum(np.abs(d0), np.abs(d1)), np.abs(d2)) < 1e-3)
        act = act[more]
        if act.size == 0:
            break
    return c, r, sing_all


def _visible_fraction_batch(crops, x, y, r, threshold, edge_px: float = 1.5) -> np.ndarray:
    """:func:`_visible_fraction` for B discs wholly inside their crops (the share of the disc
    in the frame is then 1): the share of the inner disc darker than ``threshold`` (B,)."""
    B = crops.shape[0]
    r_int = int(np.ceil(r.max())) + 1
    xi = np.round(x).astype(int)
    yi = np.round(y).astype(int)
    g = np.arange(-r_int, r_int + 1)
    gy = (yi[:, None] + g)[:, :, None]  # (B, G, 1)
    gx = (xi[:, None] + g)[:, None, :]  # (B, 1, G)
    rho2 = (gx - x[:, None, None]) ** 2 + (gy - y[:, None, None]) ** 2
    r_in = np.maximum(r - edge_px, 1.0)
    inner = rho2 <= (r_in * r_in)[:, None, None]
    S = crops.shape[1]
    pix = crops.reshape(-1).take(
        (np.arange(B)[:, None, None] * S + np.clip(gy, 0, S - 1)) * S + np.clip(gx, 0, S - 1)
    )
    n_inner = np.count_nonzero(inner, axis=(1, 2))
    n_dark = np.count_nonzero(inner & (pix < threshold[:, None, None]), axis=(1, 2))
    return np.where(n_inner > 0, n_dark / np.maximum(n_inner, 1), 0.0)
