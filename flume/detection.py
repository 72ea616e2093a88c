"""Opaque-bead detection in one backlit frame: candidates, sub-pixel centres and their uncertainty.

Image physics (thesis IV.5): the flume is lit from behind, so an opaque bead blocks the backlight
and is the darkest object of the frame, while transparent beads have a bright interior and only a
thin dark rim, the water line is a thin dark band and the flume base a wide one. The diameter of the
opaque beads in pixels is known from the experiment (``d_l_mm / mm_per_px``).

Method
------
1. **Grey levels** (:func:`estimate_levels`), from the frame itself: the backlight level is a high
   percentile of the frame; the opaque level is the darkest box-averaged patch of half a bead
   diameter. Pixels darker than their midpoint are "dark". A frame whose darkest patch still
   transmits more than ``max_transmission`` of the backlight holds no opaque bead.
2. **Candidates**: the Euclidean distance transform of the dark mask peaks near the centre of every
   disc, with height ~R, even when beads touch (the neck between two touching discs is much
   thinner than a disc), whereas rims, the water line and noise are thin (peak << R). Peaks above
   ``min_peak`` R and at least ``min_separation`` D apart are kept (non-maximum suppression).
3. **Sub-pixel centre** (:func:`refine_bead`): the image is sampled (bilinear) along rays from the
   candidate centre; on each ray the edge is the 50 % crossing between the bead interior and the
   bright level found beyond the edge on that same ray (the edge of a symmetric blur passes through
   the half level, so the centre is unbiased by focus or motion blur); a ray whose step is flatter
   at the crossing than the bead's other rays (a neighbour's dark rim right outside the edge, which
   pushes the crossing outward) is moved inward in proportion. A ray that first crosses a grey
   patch on the bead (a transparent bead in front of it, W/d_s > 1: refracted backlight, darker
   than the midpoint but not black) and returns to the interior level well inside the nominal
   radius is searched again beyond the patch, so the edge seen behind front beads is used. Rays
   that stay dark (they run into a touching neighbour or the base) or leave the image give no edge
   point, so only the arc of the boundary that is really seen is used. A circle is fitted to the
   edge points by Gauss-Newton with a Gaussian prior on the radius (strong when the arc is short, so
   that a half-seen bead keeps the known radius instead of shrinking towards the visible part),
   twice with outlier rejection. ``sigma_px`` is the centre standard deviation from the fit
   covariance; a detection with too few or too one-sided edge points, or a low visible fraction, is
   marked ``reliable = False``.
4. **visible_fraction**: the share of the fitted disc inside the frame, times the share of its
   inner part (1.5 px clear of the blurred edge) that is at the opaque level, i.e. darker than
   midway between the bead's interior and the darkest a non-opaque object looks
   (``max_transmission`` of the range): grey patches of transparent beads in front count as
   hidden, which the recording midpoint would not do. A bead cut by the image border keeps its
   honest centre from the visible arc (the centre may lie outside the frame only if
   ``keep_outside`` is set) and a visible fraction below one.

Coordinates are those of the array passed in: ``x_px`` = column, ``y_px`` = row, origin at the
centre of the top-left pixel. Adding the ROI offset back is the caller's job.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd

__all__ = [
    "DETECTION_COLUMNS",
    "Levels",
    "RayGeometry",
    "detect_opaque_beads",
    "estimate_levels",
    "refine_bead",
]

log = logging.getLogger(__name__)

#: columns of a detection table, in order
DETECTION_COLUMNS = [
    "x_px",
    "y_px",
    "sigma_px",
    "diameter_px",
    "visible_fraction",
    "score",
    "reliable",
]


@dataclass(frozen=True)
class Levels:
    """Grey levels of one recording (or frame).

    Attributes
    ----------
    dark : float
        Grey level of an opaque bead interior.
    bright : float
        Grey level of the unobstructed backlight.
    """

    dark: float
    bright: float

    @property
    def threshold(self) -> float:
        """Midpoint: pixels darker than this belong to an opaque object."""
        return 0.5 * (self.dark + self.bright)

    @property
    def transmission(self) -> float:
        """Fraction of the backlight that the darkest patch lets through (0 for black)."""
        return self.dark / max(self.bright, 1e-9)


def estimate_levels(
    frame: np.ndarray, *, diameter_px: float, bright_percentile: float = 99.0
) -> Levels:
    """Backlight and opaque grey levels of a frame.

    Parameters
    ----------
    frame : (H, W) ndarray
        Grey frame.
    diameter_px : float
        Opaque bead diameter [px]; the dark level is the minimum of a box average over D/2, which a
        bead interior fills but a rim, a line or a noisy pixel does not.
    bright_percentile : float
        Percentile of the frame taken as the backlight level [%].
    """
    img = _as_float(frame)
    bright = float(np.percentile(img, bright_percentile))
    k = max(3, round(0.5 * diameter_px))
    dark = float(cv2.blur(img, (k, k)).min())
    return Levels(dark=dark, bright=bright)


@dataclass(frozen=True)
class RayGeometry:
    """Precomputed ray sampling offsets for beads of nominal radius ``radius_px``.

    Rays run from ``r0`` to ``r1`` (in units of the radius) with ``step_px`` spacing; built once per
    recording so that per-frame refinement is one ``cv2.remap`` call.
    """

    radius_px: float
    n_rays: int
    radii: np.ndarray  # (K,) sampling radii [px]
    cos: np.ndarray  # (N,)
    sin: np.ndarray  # (N,)
    off_x: np.ndarray  # (N, K) float32 sampling offsets from the centre [px], built once
    off_y: np.ndarray  # (N, K)

    @classmethod
    def for_radius(
        cls, radius_px: float, *, r0: float = 0.35, r1: float = 1.6, step_px: float | None = None
    ) -> RayGeometry:
        # About one ray per 1.5 px of perimeter: enough points for a 0.1 px centre while keeping
        # neighbouring rays roughly independent. Radial step: a quarter pixel for small beads, up to
        # half a pixel for large ones (the bilinear profile is then still resolved; cost is linear).
        if step_px is None:
            step_px = float(np.clip(radius_px / 60.0, 0.25, 0.5))
        n = int(np.clip(round(2 * np.pi * radius_px / 1.5), 24, 256))
        ang = np.arange(n) * (2 * np.pi / n)
        radii = np.arange(r0 * radius_px, r1 * radius_px + step_px, step_px)
        c, s = np.cos(ang), np.sin(ang)
        off_x = (c[:, None] * radii[None, :]).astype(np.float32)
        off_y = (s[:, None] * radii[None, :]).astype(np.float32)
        return cls(radius_px, n, radii, c, s, off_x, off_y)


def _as_float(frame: np.ndarray) -> np.ndarray:
    if frame.ndim != 2:
        raise ValueError(f"expected a 2-D grey frame, got an array of shape {frame.shape}")
    return frame if frame.dtype == np.float32 else frame.astype(np.float32)


def refine_bead(
    img: np.ndarray,
    x: float,
    y: float,
    *,
    rays: RayGeometry,
    levels: Levels,
    radius_prior_px: float | None = None,
    radius_prior_sigma: float = 0.1,
    min_visible_fraction: float = 0.6,
    opaque_transmission: float = 0.2,
    iterations: int = 2,
    converge_px: float = 0.0,
) -> dict | None:
    """Sub-pixel centre of one opaque bead near (x, y) by a circle fit to its visible edge.

    Parameters
    ----------
    img : (H, W) float32 ndarray
        Grey frame (or crop); coordinates are in its pixel frame.
    x, y : float
        Starting centre [px], within about R/2 of the true one.
    rays : RayGeometry
        Sampling geometry for the nominal radius.
    levels : Levels
        Recording grey levels (the bright level decides which rays reach the background).
    radius_prior_px : float, optional
        Expected apparent radius [px] (default: the nominal one of ``rays``).
    radius_prior_sigma : float
        Standard deviation of the radius prior, as a fraction of the radius.
    min_visible_fraction : float
        Below this visible fraction the detection is marked unreliable.
    opaque_transmission : float
        Least fraction of the interior-to-backlight range that a non-opaque object lets through
        (transparent beads in front of the opaque one show as grey patches of refracted
        backlight, 0.2-0.4 of it; dense overlaps of rims 0.3 and more). A pixel of the disc counts
        as visible when it is darker than half of it (:func:`_visible_fraction`).
    iterations : int
        Re-sampling passes around the updated centre.
    converge_px : float
        Stop re-sampling early once a pass moves the centre by less than this [px] (0: always
        ``iterations`` passes).

    Returns
    -------
    dict or None
        ``x_px, y_px, sigma_px, diameter_px, visible_fraction, reliable, n_edge, arc_fraction,
        spread`` (resultant length of the edge directions: 0 all round, 1 a short arc), or
        None when fewer than 5 edge points are found (no disc edge visible there).
    """
    R0 = rays.radius_px
    Rp = R0 if radius_prior_px is None else radius_prior_px
    H, W = img.shape
    fit = None
    r_max = float(rays.radii[-1])
    n_inner = int(np.searchsorted(rays.radii, 0.6 * R0))
    for it in range(iterations):
        # (N, K) sampling grid, one remap call; NaN outside the frame marks rays that leave it.
        prof = cv2.remap(
            img,
            rays.off_x + np.float32(x),
            rays.off_y + np.float32(y),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=np.nan,
        )
        # every ray inside the frame (the usual case): no NaN to handle, cheaper reductions
        inside = r_max <= x <= W - 1 - r_max and r_max <= y <= H - 1 - r_max
        # interior level: the lower quartile of the samples inside 0.6 R, not their median: a
        # transparent bead in front of the opaque one shows as a grey patch (refracted backlight)
        # that may cover half of that region; the opaque level is the darkest common level.
        inner = prof[:, :n_inner]
        if inside:
            dark = _quantile(inner.ravel(), 0.25)
        else:
            dark = float(np.nanquantile(inner, 0.25)) if np.isfinite(inner).any() else levels.dark
        pts = _edge_points(prof, rays, dark, levels, inside=inside)
        if pts is None:
            return None
        r_edge, ok = pts
        if ok.sum() < 5:
            return None
        px = x + rays.cos[ok] * r_edge[ok]
        py = y + rays.sin[ok] * r_edge[ok]
        fit = _fit_circle(px, py, x, y, Rp, radius_prior_sigma * Rp)
        # a fit that diverged or wandered off the candidate is not this bead
        if fit is None or not np.isfinite([fit["x"], fit["y"], fit["r"]]).all():
            return None
        if np.hypot(fit["x"] - x, fit["y"] - y) > R0 or not 0.5 * R0 < fit["r"] < 2 * R0:
            return None
        shift = np.hypot(fit["x"] - x, fit["y"] - y)
        x, y = fit["x"], fit["y"]
        # a start within a small fraction of a pixel: another pass would not move the centre
        if it + 1 < iterations and shift < converge_px:
            break
    assert fit is not None
    n_edge = fit["n"]
    arc_fraction = n_edge / rays.n_rays
    # angular coverage: the resultant length of the inlier directions is ~0 for points all round
    # and ~1 for a short arc, where the centre is poorly constrained along the arc's axis.
    # a pixel is the opaque bead seen directly when it is nearer the interior level than the
    # darkest a non-opaque object gets (``opaque_transmission`` of the range): the midpoint, as
    # the recording threshold is the midpoint between the opaque and the backlight levels
    vis = _visible_fraction(
        img, x, y, fit["r"], dark + 0.5 * opaque_transmission * (levels.bright - dark)
    )
    reliable = bool(
        n_edge >= 8
        and fit["spread"] < 0.8
        and vis >= min_visible_fraction
        and abs(fit["r"] - Rp) < 0.2 * Rp
        and 0 <= x < W
        and 0 <= y < H
    )
    return {
        "x_px": x,
        "y_px": y,
        "interior_transmission": dark / max(levels.bright, 1e-9),
        "sigma_px": fit["sigma"],
        "diameter_px": 2 * fit["r"],
        "visible_fraction": vis,
        "reliable": reliable,
        "n_edge": n_edge,
        "arc_fraction": arc_fraction,
        "spread": fit["spread"],
    }


def _quantile(a: np.ndarray, q: float) -> float:
    """Lower ``q``-quantile (a sample of ``a``, no interpolation) of a 1-D array without NaN."""
    k = min(a.size - 1, int(q * a.size))
    return float(np.partition(a, k)[k])


def _median(a: np.ndarray) -> float:
    """Median of a 1-D array without NaN (np.median's dispatch costs ~10x the work here)."""
    n = a.size
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    p = np.partition(a, (k - 1, k))
    return 0.5 * float(p[k - 1] + p[k])


def _edge_points(
    prof: np.ndarray,
    rays: RayGeometry,
    dark: float,
    levels: Levels,
    outer_px: float = 1.5,
    inside: bool = False,
    sharp_px: float = 2.0,
    sharp_gain: float = 1.0,
    cover_margin_px: float = 2.0,
):
    """Per-ray edge radius [px] and validity, vectorised over rays.

    The edge is the half-level crossing between the bead interior and the grey level *just*
    outside the edge on the same ray. Two steps, because the surroundings are not uniform (dark
    rims of overlapping transparent beads, uneven backlight): a first crossing ``r1`` of a low
    level (a quarter of the way from the interior to the recording's backlight) finds the edge
    roughly; the local outside level is the mean of the samples 0.5-1 ``outer_px`` beyond ``r1``
    (the blurred step has reached its plateau there, while a rim further out is not seen); the
    50 % crossing between interior and that level, searched from ``r1 - 1`` px, is the edge. A ray
    whose local outside level stays below the recording midpoint ran into another dark object (a
    touching bead, the base): no edge there. Finally, rays whose profile is less sharp at the
    crossing than the bead's median (relative to their own step height) are moved inward in
    proportion (``sharp_gain`` px per unit deficit; see the comment there): a neighbouring rim
    right outside the edge flattens the step and shifts its crossing outward. A ray whose first
    crossing lies more than ``cover_margin_px`` inside the nominal radius and leads to a grey
    level (a transparent bead in front of the opaque one) is searched again from where it returns
    to the interior level, if that is also ``cover_margin_px`` inside the nominal radius (room for
    the blurred edge step after it). ``inside``: every sample is in the frame (no NaN).
    """
    R0 = rays.radius_px
    step = rays.radii[1] - rays.radii[0]
    start = int(np.searchsorted(rays.radii, 0.5 * R0))
    seg = prof[:, start:]
    n_rays, K = seg.shape
    rows = np.arange(n_rays)
    low = dark + 0.25 * (levels.bright - dark)
    above = seg >= low
    k1 = np.argmax(above, axis=1)
    has = above[rows, k1]  # argmax gives 0 for a row without any True: test the sample itself
    # local outside level: mean of the samples 0.75-1.5 px beyond r1 (past a typical optical blur,
    # before the next rim); measured on the synthetic bed texture this halves the outward bias of
    # taking the brightest sample further out
    w = max(2, round(outer_px / step))
    win_b = np.arange(w // 2, w + 1)
    idx = np.minimum(k1[:, None] + win_b[None, :], K - 1)
    b_loc = seg[rows[:, None], idx].sum(axis=1) * (1.0 / idx.shape[1])  # NaN: ray left the frame
    # A transparent bead in front of the opaque one (W/d_s > 1) is a grey patch on it (refracted
    # backlight, darker than the recording midpoint): a ray that crosses such a patch and returns
    # to the interior level before the nominal edge has not reached the edge yet. Search again
    # beyond the patch (twice: two front beads on one ray), so the visible edge behind the patch
    # is used instead of losing the ray. Rays whose first crossing is near the nominal edge (the
    # usual case, and every ray running into a touching neighbour) are not concerned.
    jj = np.arange(K)[None, :]
    r_back = R0 - cover_margin_px
    for _ in range(2):
        cov = has & (b_loc < levels.threshold) & (rays.radii[start + k1] < r_back)
        if not cov.any():
            break
        ci = np.flatnonzero(cov)
        sub = seg[ci]
        back = (sub < low) & (jj > k1[ci, None])
        kb = np.argmax(back, axis=1)
        ri = np.arange(ci.size)
        ok_b = back[ri, kb] & (rays.radii[start + kb] < r_back)
        again = (sub >= low) & (jj > kb[:, None])
        kn = np.argmax(again, axis=1)
        ok_b &= again[ri, kn]
        ci, kn = ci[ok_b], kn[ok_b]
        if ci.size == 0:
            break
        k1[ci] = kn
        idx_c = np.minimum(kn[:, None] + win_b[None, :], K - 1)
        b_loc[ci] = seg[ci[:, None], idx_c].mean(axis=1)
    half = 0.5 * (dark + b_loc)
    k0 = np.maximum(k1 - round(1.0 / step), 0)
    # first sample at or above the half level, from k0 on
    above2 = (seg >= half[:, None]) & (jj >= k0[:, None])
    k = np.argmax(above2, axis=1)
    has2 = above2[rows, k]
    np.maximum(k, 1, out=k)
    v0 = seg[rows, k - 1]
    v1 = seg[rows, k]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.clip((half - v0) / (v1 - v0), 0.0, 1.0)
    r_edge = rays.radii[start] + (k - 1 + frac) * step
    # Edge sharpness: a ray whose crossing is pushed outward (a transparent bead's dark rim right
    # outside the edge: the step runs on into the rim-to-backlight rise) has a shallower profile at
    # the crossing than the clean anti-aliased step of the other rays. Sharpness = slope at the
    # crossing (central difference over +-0.5 px) / (brightest sample within ``sharp_px`` beyond
    # the crossing - interior); a ray less sharp than the median of its bead is moved inward by
    # ``sharp_gain`` px per unit of relative sharpness deficit (on Sh1W1r1 seed 1 the edge error
    # grows about linearly with that deficit; clean rays are untouched).
    h = max(1, round(0.5 / step))
    m = max(2, round(sharp_px / step))
    Kp = prof.shape[1]
    flat = prof.ravel()  # prof is contiguous: gathers by flat index, no copy of ``seg``
    base = rows * Kp + start
    kc = base + np.minimum(np.maximum(k, h), K - 1 - h)
    slope = np.take(flat, kc + h) - np.take(flat, kc - h)
    win = np.take(flat, (base + np.minimum(k, K - m))[:, None] + np.arange(m))
    # NaN (outside the frame) only where the whole window left the frame; b_max >= the crossing
    b_max = win.max(axis=1) if inside else np.fmax.reduce(win, axis=1)
    b_max -= dark
    np.maximum(b_max, 1e-6, out=b_max)
    sharp = slope / b_max  # the common 1 / (2 h step) factor cancels in the ratio to the median
    usable = has & has2
    if not inside:
        usable &= np.isfinite(sharp)
    s_use = sharp[usable]
    if s_use.size >= 5:
        s_med = _median(s_use)
        if s_med > 0:
            sharp *= -1.0 / s_med
            sharp += 1.0
            np.maximum(sharp, 0.0, out=sharp)
            sharp *= sharp_gain
            r_edge = r_edge - sharp
    # a NaN before the crossing means the ray left the frame: the edge there is not seen
    ok = has & has2
    if not inside:
        ok &= ~(np.cumsum(np.isnan(seg), axis=1)[rows, np.minimum(k + w, K - 1)] > 0)
    ok &= (
        (b_loc >= levels.threshold)
        & np.isfinite(r_edge)
        & (r_edge > 0.6 * R0)
        & (r_edge < 1.4 * R0)
        & (v0 < half)
    )
    return r_edge, ok


def _fit_circle(px, py, x0, y0, r_prior, r_sigma, rounds: int = 3):
    """Geometric circle fit with a radius prior and iterative outlier rejection.

    Hand-written Gauss-Newton (3 parameters, a few dozen points): scipy.optimize.least_squares
    costs ~1 ms per call, too slow for a per-frame loop at thousands of frames/s, and the prior on
    the radius is a single extra residual row. The normal equations are built from one (3, n)
    matrix product per iteration: at this size NumPy's per-call overhead, not arithmetic, is the
    cost.
    """
    # start from the candidate centre: with a one-sided arc the mean of the points is off-centre
    cx, cy = float(x0), float(y0)
    r = float(r_prior)
    n_all = px.size
    keep = None  # None: every point (no copy)
    sigma_e = 0.3
    U = np.empty((3, n_all))
    U[2] = 1.0
    for rnd in range(rounds):
        qx, qy = (px, py) if keep is None else (px[keep], py[keep])
        u = U if keep is None else U[:, : qx.size]
        wp2 = (sigma_e / r_sigma) ** 2  # prior row, weighted relative to the edge noise
        for _ in range(6):
            dx = qx - cx
            dy = qy - cy
            d = np.sqrt(dx * dx + dy * dy)
            np.maximum(d, 1e-9, out=d)
            np.divide(dx, d, out=u[0])
            np.divide(dy, d, out=u[1])
            d -= r  # residuals
            # J = -u.T: A = J.T J = u u.T, b = J.T res = -u res
            A = u @ u.T
            A[2, 2] += wp2
            b = u @ d
            b[2] -= wp2 * (r - r_prior)
            delta = _solve3(A, b)
            if delta is None:
                return None
            cx += delta[0]
            cy += delta[1]
            r += delta[2]
            if max(abs(delta[0]), abs(delta[1]), abs(delta[2])) < 1e-4:
                break
        res_all = np.hypot(px - cx, py - cy) - r
        res_in = res_all if keep is None else res_all[keep]
        n = res_in.size
        if n < 5:
            return None
        sigma_e = max(float(np.sqrt(res_in @ res_in / max(n - 3, 1))), 0.02)
        if rnd < rounds - 1:
            mad = 1.4826 * _median(np.abs(res_in - _median(res_in)))
            tol = max(3.0 * mad, 0.5)
            new_keep = np.abs(res_all) < tol
            n_new = int(np.count_nonzero(new_keep))
            if n_new < 5 or (
                n_new == (n_all if keep is None else n)
                and (keep is None or np.array_equal(new_keep, keep))
            ):
                break
            keep = None if n_new == n_all else new_keep
    qx, qy = (px, py) if keep is None else (px[keep], py[keep])
    u = U[:, : qx.size]
    dx = qx - cx
    dy = qy - cy
    d = np.sqrt(dx * dx + dy * dy)
    np.divide(dx, d, out=u[0])
    np.divide(dy, d, out=u[1])
    (a, b_, c), (_, e, f), (_, _, n) = (u @ u.T).tolist()  # n: number of points
    i = n + (sigma_e / r_sigma) ** 2
    # diagonal of the inverse normal matrix (adjugate / determinant): the centre variances
    det = a * (e * i - f * f) + b_ * (c * f - b_ * i) + c * (b_ * f - c * e)
    if not det > 0:
        return None
    var_x = sigma_e**2 * (e * i - f * f) / det
    var_y = sigma_e**2 * (a * i - c * c) / det
    spread = float(np.hypot(c, f)) / n  # resultant length of the unit edge directions
    sigma = float(np.sqrt(0.5 * (var_x + var_y)))
    return {"x": cx, "y": cy, "r": r, "sigma": sigma, "n": int(d.size), "spread": spread}


def _solve3(A: np.ndarray, b: np.ndarray) -> tuple[float, float, float] | None:
    """Solution of the symmetric 3x3 system A d = b by Cramer's rule (np.linalg.solve's
    dispatch costs ~10 times the arithmetic here), or None when A is singular."""
    (a, b_, c), (_, e, f), (_, _, i) = A.tolist()
    u, v, w = b.tolist()
    c0 = e * i - f * f
    c1 = c * f - b_ * i
    c2 = b_ * f - c * e
    det = a * c0 + b_ * c1 + c * c2
    if not abs(det) > 1e-12 * max(abs(a * e * i), 1e-300):
        return None
    d0 = (c0 * u + c1 * v + c2 * w) / det
    d1 = (c1 * u + (a * i - c * c) * v + (b_ * c - a * f) * w) / det
    d2 = (c2 * u + (b_ * c - a * f) * v + (a * e - b_ * b_) * w) / det
    return d0, d1, d2


def _visible_fraction(
    img: np.ndarray, x: float, y: float, r: float, threshold: float, edge_px: float = 1.5
) -> float:
    """Visible fraction of the disc (x, y, r): the share of it inside the frame, times the share
    of its inner part (radius r - ``edge_px``, inside the frame) darker than ``threshold``.

    ``threshold`` [grey level] is close to the opaque level (not the recording midpoint): a
    transparent bead in front of the opaque one is a grey patch of refracted backlight, darker than
    the midpoint but not black, and must count as hidden. The dark share is measured on the disc
    shrunk by ``edge_px`` [px] so that the blurred edge ring, between the two levels, does not
    count as hidden; the frame border cuts the full disc (a geometric share).
    """
    H, W = img.shape
    r_in = max(r - edge_px, 1.0)
    r_int = int(np.ceil(r)) + 1
    xi, yi = round(x), round(y)
    gy = np.arange(yi - r_int, yi + r_int + 1)[:, None]
    gx = np.arange(xi - r_int, xi + r_int + 1)[None, :]
    rho2 = (gx - x) ** 2 + (gy - y) ** 2
    disc = rho2 <= r * r
    n_disc = int(np.count_nonzero(disc))
    if n_disc == 0:
        return 0.0
    # the part of the bounding box inside the frame (broadcast grids: no index arrays)
    ya, yb = max(0, yi - r_int), min(H, yi + r_int + 1)
    xa, xb = max(0, xi - r_int), min(W, xi + r_int + 1)
    if ya >= yb or xa >= xb:
        return 0.0
    win = (slice(ya - (yi - r_int), yb - (yi - r_int)), slice(xa - (xi - r_int), xb - (xi - r_int)))
    n_in_frame = int(np.count_nonzero(disc[win]))
    inner = rho2[win] <= r_in * r_in
    n_inner = int(np.count_nonzero(inner))
    if n_inner == 0:
        return 0.0
    n_dark = int(np.count_nonzero(inner & (img[ya:yb, xa:xb] < threshold)))
    return (n_in_frame / n_disc) * (n_dark / n_inner)


def _peaks(dist: np.ndarray, min_value: float, min_distance: float) -> np.ndarray:
    """Local maxima of the distance map above ``min_value``, greedily at least ``min_distance``
    apart (highest first). Returns (M, 2) array of (row, col)."""
    k = max(3, int(2 * np.floor(min_distance / 2) + 1))
    dil = cv2.dilate(dist, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    cand = np.argwhere((dist >= dil) & (dist >= min_value))
    if cand.size == 0:
        return cand
    order = np.argsort(-dist[cand[:, 0], cand[:, 1]], kind="stable")
    cand = cand[order]
    # Plateaus and near-ties give several maxima per disc: suppress by distance (KD-tree free, the
    # number of candidates is a few hundred at most).
    kept: list[np.ndarray] = []
    for c in cand:
        if all((c[0] - q[0]) ** 2 + (c[1] - q[1]) ** 2 >= min_distance**2 for q in kept):
            kept.append(c)
    return np.array(kept)


def detect_opaque_beads(
    frame: np.ndarray,
    *,
    diameter_px: float,
    levels: Levels | None = None,
    exclude: np.ndarray | None = None,
    max_row: float | None = None,
    min_peak: float = 0.55,
    min_separation: float = 0.6,
    max_transmission: float = 0.2,
    min_visible_fraction: float = 0.6,
    size_tolerance: float = 0.2,
    keep_outside: bool = False,
    rays: RayGeometry | None = None,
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

    Returns
    -------
    DataFrame
        One row per bead: ``x_px, y_px`` [px], ``sigma_px`` (centre standard deviation) [px],
        ``diameter_px`` (fitted) [px], ``visible_fraction`` [1], ``score`` (distance-map peak / R,
        1 for a free disc) [1], ``reliable`` [bool].
    """
    if not np.isfinite(diameter_px) or diameter_px < 4:
        raise ValueError(f"diameter_px = {diameter_px!r}; expected a finite bead diameter >= 4 px")
    img = _as_float(frame)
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
    peaks = _peaks(dist, min_peak * R0, min_separation * diameter_px)
    rows = []
    for r, c in peaks:
        res = refine_bead(
            img,
            float(c),
            float(r),
            rays=rays,
            levels=levels,
            min_visible_fraction=min_visible_fraction,
            opaque_transmission=max_transmission,
        )
        # an opaque bead blocks the backlight: its interior must be as dark as the recording's
        # opaque level allows (dense overlaps of transparent-bead rims are dark, not black)
        if res is None or res["interior_transmission"] > max_transmission:
            continue
        res["score"] = float(dist[r, c]) / R0
        rows.append(res)
    df = pd.DataFrame(rows) if rows else _empty()
    if df.empty:
        return _empty()
    # Second pass with the apparent radius of this frame (median of well-seen beads) as a strong
    # prior, so partly seen beads are fitted with the right size.
    df = df[(df["diameter_px"] - diameter_px).abs() <= size_tolerance * diameter_px]
    good = df[(df["arc_fraction"] > 0.5) & df["reliable"]]
    if len(good) >= 1:
        r_app = float(good["diameter_px"].median()) / 2
        out = []
        for rec in df.to_dict("records"):
            res = refine_bead(
                img,
                rec["x_px"],
                rec["y_px"],
                rays=rays,
                levels=levels,
                radius_prior_px=r_app,
                radius_prior_sigma=0.03,
                min_visible_fraction=min_visible_fraction,
                opaque_transmission=max_transmission,
                iterations=1,
            )
            if res is None:
                continue
            res["score"] = rec["score"]
            out.append(res)
        df = pd.DataFrame(out) if out else _empty()
    if df.empty:
        return _empty()
    df = _deduplicate(df, 0.5 * diameter_px)
    keep = df["visible_fraction"] >= 0.5 * min_visible_fraction
    if not keep_outside:
        keep &= (df["x_px"] >= -0.5) & (df["x_px"] <= W - 0.5) & (df["y_px"] >= -0.5)
        keep &= df["y_px"] <= H - 0.5
    if max_row is not None:
        keep &= df["y_px"] <= max_row
    if exclude is not None and len(df):
        ri = np.clip(np.round(df["y_px"].to_numpy()).astype(int), 0, H - 1)
        ci = np.clip(np.round(df["x_px"].to_numpy()).astype(int), 0, W - 1)
        keep &= ~exclude[ri, ci]
    df = df[keep]
    return df[DETECTION_COLUMNS].reset_index(drop=True)


def _deduplicate(df: pd.DataFrame, min_dist: float) -> pd.DataFrame:
    """Two candidates that converged onto the same bead: keep the better-seen one."""
    if len(df) < 2:
        return df
    df = df.sort_values(["n_edge", "score"], ascending=False).reset_index(drop=True)
    xy = df[["x_px", "y_px"]].to_numpy()
    keep = np.ones(len(df), bool)
    for i in range(len(df)):
        if not keep[i]:
            continue
        d2 = ((xy[i + 1 :] - xy[i]) ** 2).sum(axis=1)
        keep[i + 1 :][d2 < min_dist**2] = False
    return df[keep].sort_values(["y_px", "x_px"]).reset_index(drop=True)


def _empty() -> pd.DataFrame:
    return pd.DataFrame(
        {c: pd.Series(dtype=bool if c == "reliable" else float) for c in DETECTION_COLUMNS}
        | {"n_edge": pd.Series(dtype=int), "arc_fraction": pd.Series(dtype=float)}
    )
