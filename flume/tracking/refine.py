"""Sub-pixel centre of one opaque bead, its uncertainty and visible fraction (the scalar refinement).

**Sub-pixel centre** (:func:`refine_bead`): the image is sampled (bilinear) along rays from the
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
**visible_fraction**: the share of the fitted disc inside the frame, times the share of its
inner part (1.5 px clear of the blurred edge) that is at the opaque level, i.e. darker than
midway between the bead's interior and the darkest a non-opaque object looks
(``max_transmission`` of the range): grey patches of transparent beads in front count as
hidden, which the recording midpoint would not do. A bead cut by the image border keeps its
honest centre from the visible arc (the centre may lie outside the frame only if
``keep_outside`` is set) and a visible fraction below one.

The candidates it starts from are :mod:`flume.tracking.candidates`; the same steps on one bead in
several frames at once are :mod:`flume.tracking.refine_batch`, on every candidate of one frame at
once :mod:`flume.tracking.refine_frame`.

Coordinates are those of the array passed in: ``x_px`` = column, ``y_px`` = row, origin at the
centre of the top-left pixel.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from flume.config import TrackSettings
from flume.tracking.candidates import Levels

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.TrackSettings`
_TRACK = TrackSettings()

__all__ = ["RayGeometry", "refine_bead"]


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


def refine_bead(
    img: np.ndarray,
    x: float,
    y: float,
    *,
    rays: RayGeometry,
    levels: Levels,
    radius_prior_px: float | None = None,
    radius_prior_sigma: float = 0.1,
    min_visible_fraction: float = _TRACK.min_visible_fraction,
    max_transmission: float = _TRACK.max_transmission,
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
    ``n_ok`` found, interior transmission and visible fraction ``vis``; adds the flags.

    The arguments may be scalars (one bead: the flags come back as Python bools) or (B,) arrays
    of every bead of a frame (:func:`flume.tracking.refine_frame.refine_frame`): the same
    comparisons either way."""
    H, W = shape
    # share of the edge points found that lie on the final circle: well below one, a second
    # population (beads in front of part of the edge, dark enough to pass for it) may still bias
    # the centre by a pixel
    on_circle = n_edge / np.maximum(n_ok, 1)
    # a centre resting on less than a third of the perimeter (beads in front of most of the
    # edge) is ambiguous even with the radius known: kept, flagged
    well_fitted = (
        (n_edge >= 8) & (n_edge >= rays.n_rays / 3) & (spread < 0.8) & (np.abs(r - Rp) < 0.2 * Rp)
    )
    reliable = well_fitted & (on_circle >= 0.5) & (vis >= min_visible_fraction)
    reliable = reliable & (x >= 0) & (x < W) & (y >= 0) & (y < H)
    if np.ndim(reliable) == 0:
        on_circle, well_fitted, reliable = float(on_circle), bool(well_fitted), bool(reliable)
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
    rows = np.arange(above.shape[0])
    k1 = above.argmax(axis=1)  # the first run: the first sample above tau
    has = above.reshape(-1).take(rows * K + k1)
    k_back = min(max(k_back, 0), K)
    if k_back == 0:
        return k1, has
    # runs over before k_back (the one holding sample k_back - 1 is not); one is skipped only
    # when another follows it, i.e. when a sample from k_back - 1 on is above. A ray whose
    # first run starts at k_back - 1 or later has none over before it: only the others (grey
    # patches, early edges) are counted, on the first k_back samples
    early = np.flatnonzero(has & (k1 < k_back - 1))
    if early.size == 0:
        return k1, has
    a = above[early]
    head = a[:, :k_back]
    ended = np.add.reduce(head[:, :1], axis=1, dtype=np.int16)
    ended += np.add.reduce(
        np.greater(head[:, 1:], head[:, :-1]).view(np.uint8), axis=1, dtype=np.int16
    )
    ended -= head[:, -1]
    more = a[:, k_back - 1 :].any(axis=1)
    skips = np.minimum(np.where(more, ended, ended - 1), 2)
    redo = np.flatnonzero(skips > 0)
    if redo.size:
        # run numbers on those rays only (a cumulative sum is costly per row)
        a = a[redo]
        start = np.empty_like(a)
        start[:, 0] = a[:, 0]
        np.greater(a[:, 1:], a[:, :-1], out=start[:, 1:])
        run = np.cumsum(start, axis=1, dtype=np.int16)
        k1[early[redo]] = (run > skips[redo, None]).argmax(axis=1)
    return k1, has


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
