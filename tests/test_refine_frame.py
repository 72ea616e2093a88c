"""Every candidate of a frame refined together (flume.tracking.refine_frame) gives what the scalar
refinement gives bead by bead, on the real frames' candidates: the beads cut by the border and the
consensus fits included; and its vectorised pieces equal the scalar ones."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from flume.tracking.candidates import disc_peaks, estimate_levels, greedy_keep
from flume.tracking.refine import (
    _CONSENSUS_TOL_PX,
    RayGeometry,
    _leave_opaque,
    _visible_fraction,
    refine_bead,
)
from flume.tracking.refine_frame import (
    FRAME_FIT_COLUMNS,
    _on_circle,
    _visible_fraction_frame,
    refine_frame,
)


def _candidates(real_dir, index: int):
    frame = cv2.imread(str(sorted(real_dir.glob("BaumerBim*.tif"))[index]), cv2.IMREAD_GRAYSCALE)
    img = frame.astype(np.float32)
    d = 6.0 / 0.2056
    levels = estimate_levels(img, diameter_px=d)
    dist = cv2.distanceTransform(
        (img < levels.threshold).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
    )
    peaks = disc_peaks(dist, 0.55 * d / 2, 0.6 * d)
    return img, levels, RayGeometry.for_radius(d / 2), peaks[:, 1] * 1.0, peaks[:, 0] * 1.0


@pytest.mark.parametrize("index", [0, 11])
def test_frame_refinement_is_the_bead_by_bead_one(real_dir, index):
    img, levels, rays, x, y = _candidates(real_dir, index)
    # the starts a little off the peaks, as the second pass of --mode all starts off them
    x, y = x + 0.37, y - 0.21
    H, W = img.shape
    r_max = float(rays.radii[-1])
    border = (x < r_max) | (x > W - 1 - r_max) | (y < r_max) | (y > H - 1 - r_max)
    kw = dict(rays=rays, levels=levels, radius_prior_px=rays.radius_px, radius_prior_sigma=0.1)
    got = refine_frame(img, x, y, **kw, iterations=2)
    one = [refine_bead(img, a, b, **kw, iterations=2) for a, b in zip(x, y)]
    found = np.array([r is not None for r in one])
    np.testing.assert_array_equal(got["found"], found)
    # the cases the former batch left to the scalar fit are in this test: border beads found,
    # and candidates that are no bead (None)
    assert (found & border).sum() >= 20 and (~found).sum() >= 5
    for k in FRAME_FIT_COLUMNS:
        want = np.array([r[k] for r in one if r is not None])
        if want.dtype == bool:
            np.testing.assert_array_equal(got[k][found], want, err_msg=k)
        else:
            np.testing.assert_allclose(got[k][found], want, rtol=0, atol=1e-9, err_msg=k)


def test_consensus_fits_are_the_scalar_ones(real_dir):
    """Starts a few pixels off every real bead: many fits need the consensus fit (edge points of
    two populations), which the frame refinement runs vectorised."""
    img, levels, rays, x, y = _candidates(real_dir, 5)
    rng = np.random.default_rng(3)
    x = x + rng.uniform(-4, 4, x.size)
    y = y + rng.uniform(-4, 4, y.size)
    kw = dict(rays=rays, levels=levels, radius_prior_px=0.98 * rays.radius_px)
    kw["radius_prior_sigma"] = 0.03
    got = refine_frame(img, x, y, **kw, iterations=1)
    one = [refine_bead(img, a, b, **kw, iterations=1) for a, b in zip(x, y)]
    found = np.array([r is not None for r in one])
    np.testing.assert_array_equal(got["found"], found)
    # fits off the circle for a tenth of their points, or of another radius: consensus fits
    on = np.array([r["on_circle"] for r in one if r is not None])
    assert (on < 0.9).sum() >= 30
    for k in ("x_px", "y_px", "sigma_px", "diameter_px", "visible_fraction"):
        want = np.array([r[k] for r in one if r is not None])
        np.testing.assert_allclose(got[k][found], want, rtol=0, atol=1e-9, err_msg=k)


def test_on_circle_is_the_hypot_test(rng):
    r = 14.6
    ang = rng.uniform(0, 2 * np.pi, 20_000)
    # distances spread around the circle, and exactly at the two bounds (to the last bits)
    rho = np.concatenate(
        [
            rng.uniform(0, 2 * r, 10_000),
            np.nextafter(r + _CONSENSUS_TOL_PX, rng.choice([0.0, 99.0], 5_000)),
            np.nextafter(r - _CONSENSUS_TOL_PX, rng.choice([0.0, 99.0], 5_000)),
        ]
    )
    dx, dy = rho * np.cos(ang), rho * np.sin(ang)
    want = np.abs(np.hypot(dx, dy) - r) < _CONSENSUS_TOL_PX
    np.testing.assert_array_equal(_on_circle(dx, dy, r), want)
    assert 0 < want.mean() < 1


def test_visible_fraction_of_many_discs_is_the_scalar_one(rng):
    img = rng.uniform(0, 255, (120, 200)).astype(np.float32)
    n = 300
    # discs inside, cut by every border, and wholly outside the frame
    x = rng.uniform(-30, 230, n)
    y = rng.uniform(-30, 150, n)
    r = rng.uniform(3, 16, n)
    thr = rng.uniform(30, 200, n).astype(np.float32)
    got = _visible_fraction_frame(img, x, y, r, thr)
    want = [_visible_fraction(img, x[i], y[i], r[i], float(thr[i])) for i in range(n)]
    np.testing.assert_array_equal(got, want)
    assert (got == 0).any() and ((got > 0) & (got < 1)).any()


def test_greedy_keep_is_the_greedy_loop(rng):
    pts = rng.uniform(0, 100, (400, 2))
    pts[200:260] = pts[:60] + rng.normal(0, 0.5, (60, 2))  # near-duplicates
    got = greedy_keep(pts, 4.0)
    kept = []
    for i, p in enumerate(pts):
        if all(((p - pts[j]) ** 2).sum() >= 16.0 for j in kept):
            kept.append(i)
    want = np.zeros(len(pts), bool)
    want[kept] = True
    np.testing.assert_array_equal(got, want)


def _leave_opaque_reference(seg, tau, k_back):
    """The rule of _leave_opaque on whole rows: run starts counted over the ray."""
    above = seg > tau[:, None]
    start = np.zeros_like(above)
    start[:, 0] = above[:, 0]
    start[:, 1:] = above[:, 1:] & ~above[:, :-1]
    k1 = start.argmax(axis=1)
    total = start.sum(axis=1)
    k_back = min(max(k_back, 0), seg.shape[1])
    if k_back:
        ended = start[:, :k_back].sum(axis=1) - above[:, k_back - 1]
        skips = np.minimum(np.where(total > ended, ended, ended - 1), 2)
        for i in np.flatnonzero(skips > 0):
            k1[i] = np.flatnonzero(np.cumsum(start[i]) > skips[i])[0]
    return k1, total > 0


def test_leave_opaque_is_the_whole_row_rule(rng):
    # rays of random runs above and below the level: patches, early edges, none at all
    seg = (rng.random((3000, 40)) < rng.uniform(0.05, 0.9, (3000, 1))).astype(np.float32)
    tau = np.full(3000, 0.5, np.float32)
    for k_back in (0, 1, 2, 17, 39, 40, 60):
        got = _leave_opaque(seg, tau, k_back)
        want = _leave_opaque_reference(seg, tau, k_back)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])


def test_profiles_in_chunks_are_the_scalar_samples(rng):
    """More rays than one remap call takes (32,767 rows): sampled in chunks, the same samples
    to the last bit as bead by bead, NaN outside the frame."""
    from flume.tracking.refine import _ray_profiles
    from flume.tracking.refine_frame import _profiles

    img = rng.uniform(0, 255, (90, 140)).astype(np.float32)
    rays = RayGeometry.for_radius(6.0)
    n = 40_000 // rays.n_rays
    x, y = rng.uniform(-5, 145, n), rng.uniform(-5, 95, n)
    prof = _profiles(img, x, y, rays).reshape(n, rays.n_rays, -1)
    for b in rng.choice(n, 50, replace=False):
        np.testing.assert_array_equal(prof[b], _ray_profiles(img, x[b], y[b], rays))
    assert np.isnan(prof).any()
