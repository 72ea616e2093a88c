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
2. **Candidates** (:func:`detect_opaque_beads`, every bead of a 2D bed): the Euclidean distance
   transform of the dark mask peaks near the centre of every
   disc, with height ~R, even when beads touch (the neck between two touching discs is much
   thinner than a disc), whereas rims, the water line and noise are thin (peak << R). Peaks above
   ``min_peak`` R and at least ``min_separation`` D apart are kept (non-maximum suppression).
   For a single bead in a dense 3D bed, :func:`find_disc_cores` (a matched filter of the disc's
   core at the opaque level, :meth:`Levels.opaque_threshold`) is used instead: there the whole
   bed is darker than the midpoint.
3. **Sub-pixel centre** (:func:`refine_bead`): the image is sampled (bilinear) along rays from the
   candidate centre. The edge is where the image leaves the opaque level, whatever lies beyond it:
   backlight, a grey bed of transparent beads across the flume width (30-60 % of the backlight at
   W/d_s = 7.5), a neighbour's dark rim touching it, a bead in front. So every level is taken
   locally: the interior level and the sensor noise from the darkest tenth of the bead's own
   inner samples, and on each ray the outside level just past the blurred step; the edge is the
   crossing halfway between the two (a symmetric blur passes through the half level, so the
   centre is unbiased by focus or motion blur). A ray gives no edge point when its step is too
   small for the noise, when it rises in stages (wider than the bead's other edges: a bead in
   front of the edge), when it leaves the frame or ends far from the expected radius; a grey patch
   on the disc (a transparent bead in front of it) that returns to the opaque level well inside
   the radius is skipped. A circle is fitted to the edge points by Gauss-Newton with a Gaussian
   prior on the radius, with outlier rejection; when a second population of points may have
   pulled it (beads in front of part of the edge), the largest set of points consistent with one
   circle of the expected radius is taken instead (RANSAC with the radius known). ``sigma_px`` is
   the centre standard deviation from the fit covariance; a detection resting on less than a third
   of the perimeter, one-sided edge points, a wrong radius or a low visible fraction is marked
   ``reliable = False``. Measured against the alternatives (gradient maximum on each ray, RANSAC
   with scikit-image's ``CircleModel``, and crossings at other levels), see ``docs/validation.md``.
4. **visible_fraction**: the share of the fitted disc inside the frame, times the share of its
   inner part (1.5 px clear of the blurred edge) that is at the opaque level, i.e. darker than
   midway between the bead's interior and the darkest a non-opaque object looks
   (``max_transmission`` of the range): grey patches of transparent beads in front count as
   hidden, which the recording midpoint would not do. A bead cut by the image border keeps its
   honest centre from the visible arc (the centre may lie outside the frame only if
   ``keep_outside`` is set) and a visible fraction below one.

The intruder tracker's fast path fits the bead in several frames at once
(:func:`refine_beads_batch`: the same steps, each one NumPy call over the rays of all frames),
leaving to :func:`refine_bead` the cases it does not cover (rays outside the frame, the
consensus fit).

Coordinates are those of the array passed in: ``x_px`` = column, ``y_px`` = row, origin at the
centre of the top-left pixel. Adding the ROI offset back is the caller's job.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

__all__ = [
    "DETECTION_COLUMNS",
    "Levels",
    "RayGeometry",
    "detect_opaque_beads",
    "estimate_levels",
    "find_disc_cores",
    "refine_bead",
    "refine_beads_batch",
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

    def opaque_threshold(self, max_transmission: float) -> float:
        """Grey level below which a pixel is the opaque bead itself: halfway between its
        interior and the darkest a non-opaque object gets (``max_transmission`` of the
        backlight). Unlike :attr:`threshold`, a grey bed (dense overlaps of transparent beads
        passing 30-60 % of the backlight) stays above it."""
        return self.dark + 0.5 * max(max_transmission * self.bright - self.dark, 0.0)


def find_disc_cores(
    img: np.ndarray, *, radius_px: float, threshold: float, max_cores: int = 3
) -> list[tuple[int, int, float]]:
    """Centres of the regions where a disc of ``radius_px`` is opaque, best first.

    A matched filter of the disc's core: the share of pixels darker than ``threshold`` in a
    square of side 1.25 R (about the area of a disc of radius 0.7 R) around every pixel, by a
    box filter (constant cost per pixel). A free opaque disc scores 1 at its centre, one half
    covered by beads in front of it about 0.5; rims, lines and dark specks of a dense bed are
    thinner than the core and score little. Returns up to ``max_cores`` ``(row, col, share)``
    with a share of at least one half, at least R apart.
    """
    k = max(3, 2 * round(0.625 * radius_px) + 1)
    if img.shape[0] < k or img.shape[1] < k:
        return []
    if img.dtype == np.uint8:
        _, mask = cv2.threshold(img, math.floor(threshold), 1.0, cv2.THRESH_BINARY_INV)
        mask = mask.astype(np.float32)
    else:
        mask = (img < threshold).astype(np.float32)
    share = cv2.boxFilter(mask, -1, (k, k), normalize=True, borderType=cv2.BORDER_CONSTANT)
    out: list[tuple[int, int, float]] = []
    for _ in range(max_cores):
        _, peak, _, (cx, cy) = cv2.minMaxLoc(share)
        if peak < 0.5:
            break
        out.append((cy, cx, float(peak)))
        r = math.ceil(radius_px)
        share[max(0, cy - r) : cy + r + 1, max(0, cx - r) : cx + r + 1] = 0.0
    return out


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
        cls,
        radius_px: float,
        *,
        r0: float = 0.35,
        r1: float | None = None,
        step_px: float | None = None,
    ) -> RayGeometry:
        # About one ray per 1.5 px of perimeter (at most 160: a large bead has edge points to spare):
        # enough points for a 0.1 px centre while keeping
        # neighbouring rays roughly independent. Radial step: a quarter pixel for small beads, up to
        # half a pixel for large ones (the bilinear profile is then still resolved; cost is linear).
        # Rays end 5 px beyond the farthest edge accepted (1.3 R): room for the blurred step and
        # the outside level read past it (default ``r1``).
        if r1 is None:
            r1 = 1.3 + 5.0 / radius_px
        if step_px is None:
            step_px = float(np.clip(radius_px / 60.0, 0.25, 0.5))
        n = int(np.clip(round(2 * np.pi * radius_px / 1.5), 24, 160))
        ang = np.arange(n) * (2 * np.pi / n)
        radii = np.arange(r0 * radius_px, r1 * radius_px + step_px, step_px)
        c, s = np.cos(ang), np.sin(ang)
        off_x = (c[:, None] * radii[None, :]).astype(np.float32)
        off_y = (s[:, None] * radii[None, :]).astype(np.float32)
        return cls(radius_px, n, radii, c, s, off_x, off_y)

    @functools.cached_property
    def tables(self) -> _RayTables:
        """Index tables of the edge search (:func:`_edge_points`), built on first use."""
        return _RayTables.build(self)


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
    max_transmission: float = 0.2,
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
        Recording grey levels (the backlight level scales the visible-fraction threshold).
    radius_prior_px : float, optional
        Expected apparent radius [px] (default: the nominal one of ``rays``).
    radius_prior_sigma : float
        Standard deviation of the radius prior, as a fraction of the radius.
    min_visible_fraction : float
        Below this visible fraction the detection is marked unreliable.
    max_transmission : float
        Largest fraction of the backlight an opaque bead's interior lets through; also the least
        a non-opaque object lets through (transparent beads in front of the opaque one show as
        grey patches of refracted backlight, 0.2-0.4 of it): a pixel of the disc counts as
        visible when it is darker than half of it (:func:`_visible_fraction`).
    iterations : int
        Re-sampling passes around the updated centre.
    converge_px : float
        Stop re-sampling early once a pass moves the centre by less than this [px] (0: always
        ``iterations`` passes).

    Returns
    -------
    dict or None
        ``x_px, y_px, sigma_px, diameter_px, visible_fraction, reliable, n_edge, arc_fraction,
        spread`` (resultant length of the edge directions: 0 all round, 1 a short arc),
        ``interior_transmission``, ``well_fitted`` (the edge geometry alone passes: a third of
        the perimeter, not one-sided, the expected radius; ``reliable`` adds the visible
        fraction, a centre inside the frame and ``on_circle``, the share of the edge points found
        that lie on the final circle, of at least one half), or None when fewer than 5 edge points are found (no disc edge
        visible there).
    """
    R0 = rays.radius_px
    Rp = R0 if radius_prior_px is None else radius_prior_px
    H, W = img.shape
    fit = None
    r_max = float(rays.radii[-1])
    n_inner = rays.tables.n_inner
    dark = levels.dark
    for it in range(iterations):
        prof = _ray_profiles(img, x, y, rays)
        # every ray inside the frame (the usual case): no NaN to handle, cheaper reductions
        inside = r_max <= x <= W - 1 - r_max and r_max <= y <= H - 1 - r_max
        interior = _interior_level(prof[:, :n_inner], inside)
        if interior is None:
            return None
        dark, noise = interior
        r_edge, ok = _edge_points(prof, rays, dark, noise, Rp, inside=inside)
        n_ok = int(np.count_nonzero(ok))
        if n_ok < 5:
            return None
        px = x + rays.cos[ok] * r_edge[ok]
        py = y + rays.sin[ok] * r_edge[ok]
        fit = _fit_circle(px, py, x, y, Rp, radius_prior_sigma * Rp)
        if fit is not None and _suspect(fit, px, py, Rp, radius_prior_sigma * Rp):
            fit = _consensus_fit(px, py, x, y, Rp, radius_prior_sigma * Rp)
        # a fit that diverged or wandered off the candidate is not this bead
        if fit is None or not (
            math.isfinite(fit["x"]) and math.isfinite(fit["y"]) and math.isfinite(fit["r"])
        ):
            return None
        shift = math.hypot(fit["x"] - x, fit["y"] - y)
        if shift > R0 or not 0.5 * R0 < fit["r"] < 2 * R0:
            return None
        x, y = fit["x"], fit["y"]
        # a start within a small fraction of a pixel: another pass would not move the centre
        if it + 1 < iterations and shift < converge_px:
            break
    assert fit is not None
    # a pixel is the opaque bead seen directly when it is nearer the interior level than the
    # darkest a non-opaque object gets (``max_transmission`` of the range): the midpoint
    vis = _visible_fraction(
        img, x, y, fit["r"], dark + 0.5 * max_transmission * (levels.bright - dark)
    )
    return _bead_result(
        x,
        y,
        fit["r"],
        fit["sigma"],
        fit["spread"],
        fit["n"],
        n_ok,
        dark / max(levels.bright, 1e-9),
        vis,
        rays=rays,
        Rp=Rp,
        shape=(H, W),
        min_visible_fraction=min_visible_fraction,
    )


def _bead_result(
    x, y, r, sigma, spread, n_edge, n_ok, interior, vis, *, rays, Rp, shape, min_visible_fraction
) -> dict:
    """The result dict of :func:`refine_bead` (and of :func:`refine_beads_batch`) from a final
    fit: centre ``x, y``, radius ``r``, ``sigma``, ``spread`` and ``n_edge`` points kept of the
    ``n_ok`` found, interior transmission and visible fraction ``vis``; adds the flags."""
    H, W = shape
    # share of the edge points found that lie on the final circle: well below one, a second
    # population (beads in front of part of the edge, dark enough to pass for it) may still bias
    # the centre by a pixel
    on_circle = n_edge / max(n_ok, 1)
    # a centre resting on less than a third of the perimeter (beads in front of most of the
    # edge) is ambiguous even with the radius known: kept, flagged
    well_fitted = bool(
        n_edge >= 8 and n_edge >= rays.n_rays / 3 and spread < 0.8 and abs(r - Rp) < 0.2 * Rp
    )
    reliable = bool(
        well_fitted
        and on_circle >= 0.5
        and vis >= min_visible_fraction
        and 0 <= x < W
        and 0 <= y < H
    )
    return {
        "x_px": x,
        "y_px": y,
        "interior_transmission": interior,
        "sigma_px": sigma,
        "diameter_px": 2 * r,
        "visible_fraction": vis,
        "reliable": reliable,
        "n_edge": n_edge,
        "arc_fraction": n_edge / rays.n_rays,
        "spread": spread,
        "well_fitted": well_fitted,
        "on_circle": on_circle,
    }


def _ray_profiles(img: np.ndarray, x: float, y: float, rays: RayGeometry) -> np.ndarray:
    """(N, K) bilinear samples along the rays from (x, y), one remap call; NaN outside."""
    return cv2.remap(
        img,
        rays.off_x + np.float32(x),
        rays.off_y + np.float32(y),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )


def _interior_level(inner: np.ndarray, inside: bool) -> tuple[float, float] | None:
    """Opaque level and sensor noise [grey] of a bead's interior (the samples inside 0.6 R).

    Transparent beads in front of the opaque one are grey patches that may cover most of that
    region, so both come from the darkest tenth of the samples: the noise from the spacing of
    the 2nd and 10th percentiles (0.772 sigma for Gaussian noise), the level from the 10th
    percentile plus 1.28 sigma (the mean of the uncovered part). The noise is at least half a
    grey level (quantisation of a noiseless frame).
    """
    a = inner.reshape(-1) if inside else inner[np.isfinite(inner)]
    if a.size < 20:
        return None
    k02, k10 = int(0.02 * a.size), int(0.10 * a.size)
    part = np.partition(a, (k02, k10))
    noise = max(float(part[k10] - part[k02]) / 0.772, 0.5)
    return float(part[k10]) + 1.2816 * noise, noise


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
    noise: float,
    radius_px: float,
    *,
    inside: bool = False,
    outer_px: tuple[float, float] = (0.75, 1.5),
    leave_sigma: float = 4.0,
    min_step_sigma: float = 8.0,
    cover_margin_px: float = 2.0,
    max_width_ratio: float = 2.0,
    passes: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-ray edge radius [px] and validity, vectorised over rays.

    The edge is where the image leaves the opaque level, whatever lies beyond it (backlight, a
    grey bed, a neighbour's dark rim, a bead in front), so every level is taken on the ray
    itself, none from the recording:

    1. :func:`_leave_opaque`: the first sample ``leave_sigma`` noise sigma above the interior
       level, from half the radius on; a grey patch on the disc (a transparent bead in front)
       that returns to the interior level well inside the radius is skipped.
    2. The outside level: the mean of the samples ``outer_px`` beyond that point (past the
       blurred step, before the next rim further out).
    3. The crossing of the level halfway between the interior and that outside level (a
       symmetric blur passes through the half level at the edge), searched from 1.5 px before
       the point of step 1, linearly interpolated between samples.
    4. :func:`_clean_edges`: rays whose step is below ``min_step_sigma`` noise sigma (the edge
       cannot be placed to a fraction of a pixel), whose rise is more than ``max_width_ratio``
       times the bead's median rise (a staged edge: a bead in front of it, or a rim merged with
       it), that leave the frame or that end far from ``radius_px`` give no point.
    ``inside``: every sample is in the frame (no NaN).

    This runs once or twice per frame on ~100 rays of ~60 samples, where NumPy's per-call
    overhead, not arithmetic, is the cost: samples are gathered by flat index
    (:class:`_RayTables`, built once per geometry) and every step is one call over all rays.
    """
    tb = rays.tables
    if (outer_px[0], outer_px[1]) != tb.outer_px:
        tb = _RayTables.build(rays, outer_px)
    step = tb.step
    seg = prof[:, tb.start :]
    flat = prof.reshape(-1)  # a view: remap returns a contiguous array
    tau = dark + leave_sigma * noise
    k_back = int(np.searchsorted(tb.radii, radius_px - cover_margin_px))
    k1, has = _leave_opaque(seg, tau, k_back)
    # the crossing is searched from 1.5 px before the leaving point, in both passes
    k0 = np.maximum(k1 - round(1.5 / step), 1)
    from_k0 = tb.cols >= k0[:, None]
    # the outside level is taken just past the blurred step: first just beyond the point where
    # the ray leaves the opaque level, then beyond the first crossing by the bead's median rise
    # width (25-75 %), so that a wide blur does not pull the half level, and the radius, inward
    k_ref = k1
    for p in range(passes):  # two: a third moves the window into what lies beyond (dense beds)
        idx = k_ref[:, None] + tb.outer_win
        np.minimum(idx, tb.n_seg - 1, out=idx)
        idx += tb.row_off
        outside = np.add.reduce(flat.take(idx), axis=1)
        # np.mean's division (by an intp count), so the levels match it to the last bit
        np.true_divide(outside, tb.n_outer, out=outside, casting="unsafe")
        half = 0.5 * (dark + outside)
        above = seg >= half[:, None]
        above &= from_k0
        k = above.argmax(axis=1)  # the method: np.argmax's dispatch costs as much here
        has2 = above.reshape(-1).take(tb.row_seg + k)
        np.maximum(k, 1, out=k)
        kk = tb.row_off[:, 0] + k
        v0 = flat.take(kk - 1)
        v1 = flat.take(kk)
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = (half - v0) / (v1 - v0)
        np.maximum(frac, 0.0, out=frac)  # np.clip's dispatch costs more than the two calls
        np.minimum(frac, 1.0, out=frac)
        r_edge = tb.radii[0] + (k - 1 + frac) * step
        ok = has & has2
        clean, width = _clean_edges(
            flat, tb, k, dark, outside, noise, min_step_sigma, max_width_ratio, ok
        )
        good = ok & clean
        if np.count_nonzero(good) < 5 or p + 1 == passes:
            break
        w_med = _median(width[good])
        k_ref = k + max(0, round((w_med - outer_px[0]) / step))
    ok &= clean
    if not inside:
        # a NaN before the crossing means the ray left the frame: the edge there is not seen
        w = max(2, round(outer_px[1] / step))
        seen = np.cumsum(np.isnan(seg), axis=1)[tb.rows, np.minimum(k + w, seg.shape[1] - 1)]
        ok &= seen == 0
    ok &= np.isfinite(r_edge) & (np.abs(r_edge - radius_px) < 0.3 * radius_px)
    return r_edge, ok


@dataclass(frozen=True)
class _RayTables:
    """Index tables of the edge search for one :class:`RayGeometry`, built once: the per-frame
    search then gathers samples by flat index into the (N, K) profiles instead of building index
    grids on every call."""

    start: int  # first sample of the edge search (half the nominal radius)
    n_inner: int  # samples inside 0.6 R: the interior level
    n_seg: int  # samples from there to the end of the ray
    step: float  # radial step [px]
    radii: np.ndarray  # (n_seg,) radii of those samples [px]
    rows: np.ndarray  # (N,) ray numbers
    cols: np.ndarray  # (1, n_seg) sample numbers of the search segment
    row_off: np.ndarray  # (N, 1) flat index of each ray's first search sample in the profiles
    row_seg: np.ndarray  # (N,) flat index of each ray's first sample in an (N, n_seg) array
    outer_px: tuple[float, float]  # where the outside level is read, past the leaving point [px]
    outer_win: np.ndarray  # (1, m) sample offsets of that window
    n_outer: np.intp  # m
    span: int  # samples searched either side of the crossing for the rise width (3 px)
    around: np.ndarray  # (1, 2 span): offsets 0..span-1 then -1..-span

    @classmethod
    def build(cls, rays: RayGeometry, outer_px: tuple[float, float] = (0.75, 1.5)) -> _RayTables:
        step = float(rays.radii[1] - rays.radii[0])
        start = int(np.searchsorted(rays.radii, 0.5 * rays.radius_px))
        K = rays.radii.size
        n_seg = K - start
        rows = np.arange(rays.n_rays)
        win = np.arange(round(outer_px[0] / step), max(2, round(outer_px[1] / step)) + 1)
        span = round(3.0 / step)
        around = np.concatenate([np.arange(span), -1 - np.arange(span)])
        return cls(
            start=start,
            n_inner=int(np.searchsorted(rays.radii, 0.6 * rays.radius_px)),
            n_seg=n_seg,
            step=step,
            radii=rays.radii[start:],
            rows=rows,
            cols=np.arange(n_seg)[None, :],
            row_off=(rows * K + start)[:, None],
            row_seg=rows * n_seg,
            outer_px=(float(outer_px[0]), float(outer_px[1])),
            outer_win=win[None, :],
            n_outer=np.intp(win.size),
            span=span,
            around=around[None, :],
        )


def _leave_opaque(
    seg: np.ndarray, tau: float | np.ndarray, k_back: int
) -> tuple[np.ndarray, np.ndarray]:
    """First sample above ``tau`` (one level, or one per ray) on each ray, skipping grey patches.

    A transparent bead in front of the opaque one (W/d_s > 1) is a grey patch on it; a ray that
    crosses such a patch and returns below ``tau`` before sample ``k_back`` (the expected radius
    less a margin) has not reached the edge yet: it is searched again beyond the patch (twice:
    two front beads on one ray). In runs of samples above ``tau``: the start of run 1 + s, s the
    number of runs that end before ``k_back`` and are followed by another, at most 2. Returns
    the sample indices and whether the ray rises above ``tau`` at all.
    """
    K = seg.shape[1]
    above = seg > (tau[:, None] if np.ndim(tau) else tau)
    # run starts: a sample above after one that is not
    start = np.empty_like(above)
    start[:, 0] = above[:, 0]
    np.greater(above[:, 1:], above[:, :-1], out=start[:, 1:])
    k1 = start.argmax(axis=1)  # the first run: the first sample above tau
    su = start.view(np.uint8)
    total = np.add.reduce(su, axis=1, dtype=np.int16)
    k_back = min(max(k_back, 0), K)
    if k_back == 0:
        return k1, total > 0
    # runs over before k_back (the one holding sample k_back - 1 is not); one is skipped only
    # when another follows it
    ended = np.add.reduce(su[:, :k_back], axis=1, dtype=np.int16) - above[:, k_back - 1]
    skips = np.minimum(np.where(total > ended, ended, ended - 1), 2)
    redo = np.flatnonzero(skips > 0)
    if redo.size:
        # run numbers on those rays only (a cumulative sum is costly per row)
        run = np.cumsum(start[redo], axis=1, dtype=np.int16)
        k1[redo] = (run > skips[redo, None]).argmax(axis=1)
    return k1, total > 0


def _clean_edges(
    flat: np.ndarray,
    tb: _RayTables,
    k: np.ndarray,
    dark: float,
    outside: np.ndarray,
    noise: float,
    min_step_sigma: float,
    max_width_ratio: float,
    usable: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Rays whose edge is a clean step: high enough above the noise, and rising as fast as the
    bead's other edges (the blur sets the width of a clean step; a bead in front of the edge or
    a rim merged with it makes a wider, staged rise). ``flat``: the ray profiles, flattened;
    ``k``: each ray's first sample past the half crossing. Returns the mask and the rise widths
    [px]."""
    rise = outside - dark
    ok = rise > min_step_sigma * noise
    # rise width: from the last sample below the 25 % level before the crossing to the first
    # one above the 75 % level after it (the contiguous rise, not later structure), within
    # ``span`` samples either way; a column of True after each half gives ``span`` when none is
    span = tb.span
    idx = k[:, None] + tb.around
    np.maximum(idx, 0, out=idx)
    np.minimum(idx, tb.n_seg - 1, out=idx)
    idx += tb.row_off
    near = flat.take(idx)
    hit = np.ones((k.size, 2 * span + 2), dtype=bool)
    np.greater_equal(near[:, :span], (dark + 0.75 * rise)[:, None], out=hit[:, :span])
    np.less_equal(near[:, span:], (dark + 0.25 * rise)[:, None], out=hit[:, span + 1 : -1])
    kf = hit[:, : span + 1].argmax(axis=1)
    kb = hit[:, span + 1 :].argmax(axis=1)
    width = (kf + kb + 1) * tb.step
    good = ok & usable
    if np.count_nonzero(good) >= 5:
        w_med = _median(width[good])
        ok &= width <= max_width_ratio * max(w_med, tb.step)
    return ok, width


def _fit_circle(px, py, x0, y0, r_prior, r_sigma, rounds: int = 3):
    """Geometric circle fit with a radius prior and iterative outlier rejection.

    Hand-written Gauss-Newton (3 parameters, a few dozen points): scipy.optimize.least_squares
    costs ~1 ms per call, too slow for a per-frame loop at thousands of frames/s, and the prior on
    the radius is a single extra residual row. At this size NumPy's per-call overhead, not
    arithmetic, is the cost, so the points are complex numbers z: with w = (z - c) / |z - c| the
    unit edge directions, the normal matrix needs only sum(w), sum(w^2) (the sums of ux^2 - uy^2
    and 2 ux uy; ux^2 + uy^2 = 1) and the point count, and the right-hand side sum(w d), sum(d).
    """
    # start from the candidate centre: with a one-sided arc the mean of the points is off-centre
    c = complex(float(x0), float(y0))
    r = float(r_prior)
    z_all = px + 1j * py
    n_all = z_all.size
    keep = None  # None: every point (no copy)
    sigma_e = 0.3
    for rnd in range(rounds):
        z = z_all if keep is None else z_all[keep]
        n = z.size
        wp2 = (sigma_e / r_sigma) ** 2  # prior row, weighted relative to the edge noise
        for _ in range(6):
            t = z - c
            d = np.abs(t)
            np.maximum(d, 1e-9, out=d)
            t /= d  # unit directions w
            d -= r  # residuals
            s1 = complex(t.sum())
            s2 = complex(np.dot(t, t))
            sd = complex(np.dot(t, d))
            # J = -(ux, uy, 1): A = J.T J, b = J.T res (with the prior row on r)
            delta = _solve3(
                0.5 * (n + s2.real),
                0.5 * s2.imag,
                s1.real,
                0.5 * (n - s2.real),
                s1.imag,
                n + wp2,
                sd.real,
                sd.imag,
                float(d.sum()) - wp2 * (r - r_prior),
            )
            if delta is None:
                return None
            c += complex(delta[0], delta[1])
            r += delta[2]
            if (
                max(abs(delta[0]), abs(delta[1]), abs(delta[2])) < 1e-3
            ):  # px, << the 0.05 px scatter
                break
        res_all = np.abs(z_all - c) - r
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
                and (keep is None or bool((new_keep == keep).all()))
            ):
                break
            keep = None if n_new == n_all else new_keep
    z = z_all if keep is None else z_all[keep]
    t = z - c
    t /= np.abs(t)
    n = z.size
    s1 = complex(t.sum())
    s2 = complex(np.dot(t, t))
    a, b_, c_ = 0.5 * (n + s2.real), 0.5 * s2.imag, s1.real
    e, f = 0.5 * (n - s2.real), s1.imag
    i = n + (sigma_e / r_sigma) ** 2
    # diagonal of the inverse normal matrix (adjugate / determinant): the centre variances
    det = a * (e * i - f * f) + b_ * (c_ * f - b_ * i) + c_ * (b_ * f - c_ * e)
    if not det > 0:
        return None
    var_x = sigma_e**2 * (e * i - f * f) / det
    var_y = sigma_e**2 * (a * i - c_ * c_) / det
    spread = math.hypot(c_, f) / n  # resultant length of the unit edge directions
    sigma = math.sqrt(0.5 * (var_x + var_y))
    return {"x": c.real, "y": c.imag, "r": r, "sigma": sigma, "n": n, "spread": spread}


def _suspect(fit: dict, px: np.ndarray, py: np.ndarray, r_prior: float, r_sigma: float) -> bool:
    """A least-squares fit that a second population of edge points may have pulled: more than a
    tenth of the points off the circle by over ``_CONSENSUS_TOL_PX``, or a radius more than two
    prior sigmas from the expected one (beads in front of the edge shorten their rays)."""
    res = np.abs(np.hypot(px - fit["x"], py - fit["y"]) - fit["r"])
    return bool(
        np.count_nonzero(res > _CONSENSUS_TOL_PX) > 0.1 * px.size
        or abs(fit["r"] - r_prior) > 2 * r_sigma
    )


#: consensus tolerance [px]: an edge point within it lies on the circle (the accuracy asked of a
#: partly hidden bead is 1 px; clean edges scatter by a few tenths)
_CONSENSUS_TOL_PX = 1.0


def _consensus_fit(px, py, x0, y0, r_prior, r_sigma, n_pairs: int = 48) -> dict | None:
    """Circle fit on the largest set of edge points consistent with one circle of the expected
    radius, then the least-squares fit on that set.

    Transparent beads in front of the edge (or a merged rim) give a second, shorter population
    of edge points that can hold a third of the rays and more, which the residual-based
    rejection of :func:`_fit_circle` does not separate. A circle of known radius through two
    edge points has two possible centres; pairs a quarter and a third of the points apart (by
    ray order, so well separated on the arc) give candidate centres (the one nearer the start),
    and the candidate with most points within ``_CONSENSUS_TOL_PX`` wins. This is RANSAC with
    the radius known (scikit-image's ``ransac`` with ``CircleModel`` fits the radius too and costs
    ~10 ms per bead, too slow per frame); the candidates are deterministic.
    """
    n = px.size
    if n < 6:
        return None
    step = max(1, n // n_pairs)
    i = np.arange(0, n, step)
    j = np.concatenate([(i + n // 4) % n, (i + n // 3) % n])
    i = np.concatenate([i, i])
    mx, my = 0.5 * (px[i] + px[j]), 0.5 * (py[i] + py[j])
    dx, dy = px[j] - px[i], py[j] - py[i]
    c = np.hypot(dx, dy)
    good = (c > 1e-6) & (c < 2 * r_prior)
    if not good.any():
        return None
    mx, my, dx, dy, c = mx[good], my[good], dx[good], dy[good], c[good]
    h = np.sqrt(r_prior**2 - (0.5 * c) ** 2)
    nx, ny = -dy / c, dx / c
    cand_x = np.concatenate([mx + h * nx, mx - h * nx])
    cand_y = np.concatenate([my + h * ny, my - h * ny])
    res = np.abs(np.hypot(px[None, :] - cand_x[:, None], py[None, :] - cand_y[:, None]) - r_prior)
    votes = np.count_nonzero(res < _CONSENSUS_TOL_PX, axis=1)
    # most votes; among equals, the candidate nearest the start
    d0 = np.hypot(cand_x - x0, cand_y - y0)
    best = np.lexsort((d0, -votes))[0]
    keep = res[best] < _CONSENSUS_TOL_PX
    if np.count_nonzero(keep) < 5:
        return None
    return _fit_circle(px[keep], py[keep], cand_x[best], cand_y[best], r_prior, r_sigma)


def _solve3(
    a: float, b_: float, c: float, e: float, f: float, i: float, u: float, v: float, w: float
) -> tuple[float, float, float] | None:
    """Solution of the symmetric 3x3 system ((a, b_, c), (b_, e, f), (c, f, i)) d = (u, v, w)
    by Cramer's rule (np.linalg.solve's dispatch costs ~10 times the arithmetic here), or None
    when the matrix is singular."""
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
    # Plateaus and near-ties give several maxima per disc: suppress by distance, greedily in
    # that order (a candidate is kept when no kept one is nearer than min_distance). The close
    # pairs come from a KD-tree: a dense 2D frame has ~700 candidates, and comparing each with
    # every kept one in Python cost half a second per frame
    d2_min = min_distance**2
    pairs = cKDTree(cand).query_pairs(min_distance, output_type="ndarray")
    if len(pairs):
        diff = cand[pairs[:, 0]] - cand[pairs[:, 1]]
        pairs = pairs[(diff * diff).sum(axis=1) < d2_min]
    neighbours: list[list[int]] = [[] for _ in range(len(cand))]
    for i, j in pairs.tolist():
        neighbours[max(i, j)].append(min(i, j))  # the later one is suppressed by the earlier
    kept = np.zeros(len(cand), dtype=bool)
    for i, earlier in enumerate(neighbours):
        kept[i] = not any(kept[j] for j in earlier)
    return cand[kept]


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
        Refine all the candidates of the frame together (:func:`refine_beads_batch`, with
        :func:`refine_bead` for the beads it leaves: cut by the border, a consensus fit);
        the centres are those of bead-by-bead refinement (``False``) to float32 round-off.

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
    refine = functools.partial(
        _refine_many,
        img,
        rays=rays,
        levels=levels,
        min_visible_fraction=min_visible_fraction,
        max_transmission=max_transmission,
        batched=batched,
    )
    rows = []
    if len(peaks):
        found = refine(peaks[:, 1].astype(float), peaks[:, 0].astype(float), R0, 0.1, 2)
        for (r, c), res in zip(peaks, found):
            # an opaque bead blocks the backlight: its interior must be as dark as the
            # recording's opaque level allows (dense overlaps of transparent-bead rims are dark)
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
        found = refine(df["x_px"].to_numpy(float), df["y_px"].to_numpy(float), r_app, 0.03, 1)
        for score, res in zip(df["score"].to_numpy(), found):
            if res is None:
                continue
            res["score"] = float(score)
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
) -> list[dict | None]:
    """:func:`refine_bead` at every start ``(x, y)`` of one frame: the clean cases in one batch
    (:func:`refine_beads_batch`, the frame passed once per bead), the others bead by bead.

    Why: bead by bead, a dense 2D frame (~700 candidates) costs ~130 small NumPy calls per fit,
    about a second per frame; batched, each step is one call over all the candidates' rays."""
    kw = dict(
        rays=rays,
        levels=levels,
        radius_prior_px=radius_prior_px,
        radius_prior_sigma=radius_prior_sigma,
        min_visible_fraction=min_visible_fraction,
        max_transmission=max_transmission,
    )
    n = len(x)
    out: list[dict | None] = [None] * n
    # OpenCV's remap takes maps of fewer than 32,767 rows: beads x rays per call below that
    chunk = max(1, 30_000 // rays.n_rays)
    for a in range(0, n if batched and n > 1 else 0, chunk):
        out[a : a + chunk] = refine_beads_batch(
            [img] * len(x[a : a + chunk]),
            x[a : a + chunk],
            y[a : a + chunk],
            iterations=iterations,
            keep_transmissive=True,
            **kw,
        )
    for j in range(n):
        if out[j] is None:
            out[j] = refine_bead(img, float(x[j]), float(y[j]), iterations=iterations, **kw)
        else:
            out[j].pop("start_x")
            out[j].pop("start_y")
    return out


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


def refine_beads_batch(
    frames,
    x: np.ndarray,
    y: np.ndarray,
    *,
    rays: RayGeometry,
    levels: Levels,
    radius_prior_px: float,
    radius_prior_sigma: float,
    min_visible_fraction: float = 0.6,
    max_transmission: float = 0.2,
    converge_px: float = 0.0,
    iterations: int = 2,
    keep_transmissive: bool = False,
) -> list[dict | None]:
    """:func:`refine_bead` (``iterations`` passes, ``converge_px`` as there) on B beads at
    once (one in each of B frames, or several in one frame passed B times), for the common
    case only: every ray inside the frame and a plain least-squares fit.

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
    # several beads of one float32 frame: sampled there (the same samples as refine_bead)
    one_frame = frames[0].dtype == np.float32 and all(f is frames[0] for f in frames)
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
        res = _batch_pass(
            crops,
            x[todo] - xa,
            y[todo] - ya,
            rays,
            Rp,
            r_sigma,
            frame=frames[0] if one_frame else None,
            frame_xy=(x[todo], y[todo]),
        )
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


def _batch_pass(
    crops, x, y, rays: RayGeometry, Rp: float, r_sigma: float, frame=None, frame_xy=None
) -> dict:
    """One sampling pass of :func:`refine_beads_batch` over B crops: profiles, interior levels,
    edge points (the steps of :func:`_edge_points`, per-ray levels), circle fit. Returns per
    frame arrays ``x, y, r, sigma, spread, n, n_ok, dark`` and ``fine`` (the fit stands).

    With ``frame`` (every bead in that one frame) and ``frame_xy`` (the starts in its
    coordinates), the rays are sampled in the frame itself, at the float32 positions of
    :func:`_ray_profiles`: the same samples to the last bit."""
    B, S, _ = crops.shape
    N = rays.n_rays
    tb = rays.tables
    r_max = float(rays.radii[-1])
    fine = (x >= r_max) & (x <= S - 1 - r_max) & (y >= r_max) & (y <= S - 1 - r_max)
    # the crops stacked into one (B S, S) image: one remap call; no ray leaves its crop (``fine``).
    # The positions carry the whole-crop offsets in float32: ~1e-4 px of rounding at B S ~ 2,000
    # rows, far below the 0.02-0.05 px scatter of the centre, but not the last bit of
    # :func:`_ray_profiles`
    if frame is not None:
        src = frame
        mx = rays.off_x[None] + frame_xy[0].astype(np.float32)[:, None, None]
        my = rays.off_y[None] + frame_xy[1].astype(np.float32)[:, None, None]
    else:
        src = crops.reshape(B * S, S)
        yoff = (np.arange(B) * S).astype(np.float32)
        mx = rays.off_x[None] + x.astype(np.float32)[:, None, None]
        my = (rays.off_y[None] + y.astype(np.float32)[:, None, None]) + yoff[:, None, None]
    prof = cv2.remap(
        src,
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


def _edge_points_batch(prof, rays: RayGeometry, dark, noise, radius_px: float, B: int):
    """:func:`_edge_points` (default settings, every sample in the frame) on the rays of B
    frames stacked, ``prof`` (B N, K), with the interior level ``dark`` and ``noise`` [grey] of
    each frame (B,). Returns the edge radii [px] and validity, (B N,), and per frame whether
    the first pass found 5 clean edges (where not, :func:`_edge_points` keeps that pass).

    The per-frame scalars of :func:`_edge_points` are per-ray arrays here; they are compared
    with the float32 samples in float32, as NumPy casts a Python float to the array's type."""
    N = rays.n_rays
    tb = rays.tables
    outer_px = tb.outer_px
    step = tb.step
    BN, K = prof.shape
    rows = np.arange(BN)
    row_off = (rows * K + tb.start)[:, None]
    row_seg = rows * tb.n_seg
    dark_r = np.repeat(dark.astype(np.float32), N)
    noise_r = np.repeat(noise, N)
    seg = prof[:, tb.start :]
    flat = prof.reshape(-1)
    tau = np.repeat((dark + 4.0 * noise).astype(np.float32), N)
    k_back = int(np.searchsorted(tb.radii, radius_px - 2.0))
    k1, has = _leave_opaque(seg, tau, k_back)
    k0 = np.maximum(k1 - round(1.5 / step), 1)
    from_k0 = tb.cols >= k0[:, None]
    k_ref = k1
    for p in range(2):
        idx = k_ref[:, None] + tb.outer_win
        np.minimum(idx, tb.n_seg - 1, out=idx)
        idx += row_off
        outside = np.add.reduce(flat.take(idx), axis=1)
        np.true_divide(outside, tb.n_outer, out=outside, casting="unsafe")
        half = 0.5 * (dark_r + outside)
        above = seg >= half[:, None]
        above &= from_k0
        k = above.argmax(axis=1)
        has2 = above.reshape(-1).take(row_seg + k)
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
        clean, width = _clean_edges_batch(flat, tb, row_off, k, dark_r, outside, noise_r, ok, B)
        if p == 1:
            break
        good = (ok & clean).reshape(B, N)
        enough = np.count_nonzero(good, axis=1) >= 5
        # frames with fewer than 5 clean edges stop here in :func:`_edge_points`; they fail the
        # batch anyway (fewer than 5 points), so the second pass runs on every frame
        w_med = _masked_median(width.reshape(B, N), good)
        shift = np.maximum(0, np.round((np.nan_to_num(w_med) - outer_px[0]) / step)).astype(int)
        k_ref = k + np.repeat(shift, N)
    ok &= clean
    ok &= np.isfinite(r_edge) & (np.abs(r_edge - radius_px) < 0.3 * radius_px)
    return r_edge, ok, enough


def _clean_edges_batch(flat, tb: _RayTables, row_off, k, dark_r, outside, noise_r, usable, B):
    """:func:`_clean_edges` (default settings) with per-ray levels and the median rise width
    taken per frame."""
    rise = outside - dark_r
    ok = rise > (8.0 * noise_r).astype(np.float32)
    span = tb.span
    idx = k[:, None] + tb.around
    np.maximum(idx, 0, out=idx)
    np.minimum(idx, tb.n_seg - 1, out=idx)
    idx += row_off
    near = flat.take(idx)
    hit = np.ones((k.size, 2 * span + 2), dtype=bool)
    np.greater_equal(near[:, :span], (dark_r + 0.75 * rise)[:, None], out=hit[:, :span])
    np.less_equal(near[:, span:], (dark_r + 0.25 * rise)[:, None], out=hit[:, span + 1 : -1])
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
    Cramer's rule on arrays; a frame stops iterating (and rejecting outliers) when
    :func:`_fit_circle` would. Returns per-frame arrays ``x, y, r, sigma, spread, n, fine``."""
    B = z.shape[0]
    c = c0.astype(complex).copy()
    r = np.full(B, float(r_prior))
    keep = m.copy()
    sigma_e = np.full(B, 0.3)
    fine = np.count_nonzero(m, axis=1) >= 5
    rnd_active = fine.copy()
    for rnd in range(rounds):
        w = keep.astype(float)
        n = w.sum(axis=1)
        wp2 = (sigma_e / r_sigma) ** 2
        gn_active = rnd_active.copy()
        for _ in range(6):
            t = z - c[:, None]
            d = np.abs(t)
            np.maximum(d, 1e-9, out=d)
            t /= d
            d -= r[:, None]
            tw = t * w
            s1 = tw.sum(axis=1)
            s2 = (tw * t).sum(axis=1)
            sd = (tw * d).sum(axis=1)
            sdd = (w * d).sum(axis=1)
            a = 0.5 * (n + s2.real)
            b_ = 0.5 * s2.imag
            cc = s1.real
            e = 0.5 * (n - s2.real)
            f = s1.imag
            i = n + wp2
            u, v, ww = sd.real, sd.imag, sdd - wp2 * (r - r_prior)
            q0 = e * i - f * f
            q1 = cc * f - b_ * i
            q2 = b_ * f - cc * e
            det = a * q0 + b_ * q1 + cc * q2
            sing = ~(np.abs(det) > 1e-12 * np.maximum(np.abs(a * e * i), 1e-300))
            fine &= ~(sing & gn_active)
            gn_active &= ~sing
            det = np.where(sing, 1.0, det)
            d0 = (q0 * u + q1 * v + q2 * ww) / det
            d1 = (q1 * u + (a * i - cc * cc) * v + (b_ * cc - a * f) * ww) / det
            d2 = (q2 * u + (b_ * cc - a * f) * v + (a * e - b_ * b_) * ww) / det
            c = np.where(gn_active, c + (d0 + 1j * d1), c)
            r = np.where(gn_active, r + d2, r)
            gn_active &= ~(np.maximum(np.maximum(np.abs(d0), np.abs(d1)), np.abs(d2)) < 1e-3)
            if not gn_active.any():
                break
        res_all = np.abs(z - c[:, None]) - r[:, None]
        n_in = np.count_nonzero(keep, axis=1)
        fine &= ~(rnd_active & (n_in < 5))
        rnd_active &= n_in >= 5
        rk = np.where(keep, res_all, 0.0)
        sigma_new = np.maximum(np.sqrt((rk * rk).sum(axis=1) / np.maximum(n_in - 3, 1)), 0.02)
        sigma_e = np.where(rnd_active, sigma_new, sigma_e)
        if rnd == rounds - 1 or not rnd_active.any():
            break
        med = _masked_median(res_all, keep)
        mad = 1.4826 * _masked_median(np.abs(res_all - med[:, None]), keep)
        tol = np.maximum(3.0 * mad, 0.5)
        new_keep = (np.abs(res_all) < tol[:, None]) & m
        n_new = np.count_nonzero(new_keep, axis=1)
        same = (new_keep == keep).all(axis=1)
        stop = (n_new < 5) | same
        upd = rnd_active & ~stop
        keep = np.where(upd[:, None], new_keep, keep)
        rnd_active &= ~stop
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
