"""Opaque-bead detection: sub-pixel accuracy on anti-aliased discs, rejection of rims, lines and
noise, and the real 2D flume frames."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from flume.tracking.candidates import estimate_levels
from flume.tracking.every_bead import detect_opaque_beads
from flume.tracking.refine import RayGeometry, refine_bead


def render(shape, beads, d, rng, *, bg=215.0, dark=8.0, blur=0.6, noise=2.0, ss=8, rings=()):
    """Anti-aliased dark discs (supersampled coverage) on a bright background, optional thin
    dark rings (transparent-bead rims), Gaussian blur and noise."""
    H, W = shape
    y, x = np.mgrid[0 : H * ss, 0 : W * ss]
    x = (x + 0.5) / ss - 0.5
    y = (y + 0.5) / ss - 0.5
    cov = np.zeros((H * ss, W * ss), np.float32)
    for bx, by in beads:
        cov[(x - bx) ** 2 + (y - by) ** 2 <= (d / 2) ** 2] = 1
    ring = np.zeros_like(cov)
    for rx, ry, rr in rings:
        rho = np.hypot(x - rx, y - ry)
        ring[(rho <= rr) & (rho >= rr - 2.0)] = 1
    cov = cov.reshape(H, ss, W, ss).mean((1, 3))
    ring = ring.reshape(H, ss, W, ss).mean((1, 3))
    img = bg * (1 - cov) + dark * cov
    img *= 1 - 0.5 * ring
    img = cv2.GaussianBlur(img, (0, 0), blur) + rng.normal(0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def test_isolated_and_touching_discs_subpixel(rng):
    d = 29.2
    errs = []
    for _ in range(8):
        beads = [
            (60 + rng.uniform(0, 1), 60 + rng.uniform(0, 1)),
            (60 + d + 0.2 + rng.uniform(0, 1), 60 + rng.uniform(-2, 2)),  # touching the first
            (150 + rng.uniform(0, 1), 70 + rng.uniform(0, 1)),
        ]
        df = detect_opaque_beads(render((130, 200), beads, d, rng), diameter_px=d)
        assert len(df) == 3
        for bx, by in beads:
            errs.append(np.hypot(df.x_px - bx, df.y_px - by).min())
        assert df["reliable"].all()
        assert (df["visible_fraction"] > 0.95).all()
        # the outside level is read just past the blurred step, not on the far plateau (what
        # lies beyond varies in a bed), so the apparent diameter of a sharp edge reads ~2 % small;
        # the centre is unaffected (the same on every ray)
        assert np.allclose(df["diameter_px"], d, atol=1.0)
    errs = np.array(errs)
    assert np.median(errs) < 0.1
    assert errs.max() < 0.3


def test_rejects_rims_lines_noise_and_other_sizes(rng):
    d = 30.0
    img = render(
        (160, 300),
        [(80.3, 80.7), (230.0, 70.0)],
        d,
        rng,
        rings=[(150, 100, 10), (170, 40, 9), (40, 140, 10)],
    )
    img[10:15, :] = 40  # a dark water line, 5 px thick
    df = detect_opaque_beads(img, diameter_px=d)
    assert len(df) == 2
    big = render((160, 300), [(150.0, 80.0)], 45.0, rng)  # an opaque bead 1.5x too large
    assert detect_opaque_beads(big, diameter_px=d).empty
    noise = np.clip(rng.normal(200, 10, (120, 120)), 0, 255).astype(np.uint8)
    assert detect_opaque_beads(noise, diameter_px=d).empty
    assert estimate_levels(noise, diameter_px=d).transmission > 0.5


def test_border_cut_bead_keeps_honest_centre(rng):
    d = 30.0
    img = render((100, 120), [(6.4, 50.2)], d, rng)  # centre inside, 30 % of the disc cut off
    df = detect_opaque_beads(img, diameter_px=d)
    assert len(df) == 1
    r = df.iloc[0]
    assert abs(r.x_px - 6.4) < 0.5 and abs(r.y_px - 50.2) < 0.5
    assert 0.55 < r.visible_fraction < 0.8
    gone = render((100, 120), [(-6.0, 50.0)], d, rng)  # centre outside the frame: dropped
    assert detect_opaque_beads(gone, diameter_px=d).empty


def render_covered(shape, bead, d, fronts, rng, *, bg=215.0, kappa=0.6, blur=0.7, noise=2.0):
    """An opaque disc seen through transparent beads in front of it (x, y, diameter), with the
    compositing of the synthetic renderer: over the opaque disc a front bead shows refracted
    backlight ``(1 - kappa) g bg`` (g: its transmission, rim 0.55, interior 0.93), elsewhere it
    transmits ``g``. Returns the image and the true visible fraction of the opaque disc."""
    ss = 8
    H, W = shape
    y, x = np.mgrid[0 : H * ss, 0 : W * ss]
    x = (x + 0.5) / ss - 0.5
    y = (y + 0.5) / ss - 0.5
    opaque = (x - bead[0]) ** 2 + (y - bead[1]) ** 2 <= (d / 2) ** 2
    img = np.where(opaque, 0.0, bg)
    hidden = np.zeros_like(opaque)
    for fx, fy, fd in fronts:
        rho = np.hypot(x - fx, y - fy) / (fd / 2)
        a = rho <= 1
        g = np.where(rho > 0.85, 0.55, 0.93)
        img = np.where(a, img * (1 - a + kappa * a * g) + (1 - kappa) * a * g * bg, img)
        hidden |= a & opaque
    vis = 1 - hidden.sum() / opaque.sum()
    img = img.reshape(H, ss, W, ss).mean((1, 3))
    img = cv2.GaussianBlur(img, (0, 0), blur) + rng.normal(0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8), vis


def test_beads_in_front_count_as_hidden_and_keep_the_centre(rng):
    # transparent beads in front of the opaque one are grey patches on it (refracted backlight),
    # darker than the frame midpoint: they must count as hidden, and the rays crossing them must
    # still find the edge behind them
    d, c = 44.0, (100.3, 80.6)
    cases = [
        [(c[0] + 5, c[1] - 3, 17.0), (c[0] - 16, c[1] + 11, 18.0)],  # ~0.7 visible
        [(c[0] + 2, c[1] - 8, 19.0), (c[0] - 9, c[1] + 8, 18.0), (c[0] + 12, c[1] + 9, 18.0)],
    ]
    for fronts in cases:
        img, vis = render_covered((170, 200), c, d, fronts, rng)
        df = detect_opaque_beads(img, diameter_px=d)
        assert len(df) == 1
        r = df.iloc[0]
        assert np.hypot(r.x_px - c[0], r.y_px - c[1]) < 0.3
        # (the median-threshold estimate of the disc's dark pixels said ~1.0 for both)
        assert abs(r.visible_fraction - vis) < 0.07
        assert r.reliable == (vis >= 0.6 + 0.05)
    # a front bead inside the disc hides none of its edge: the rays crossing it find the edge
    img, _ = render_covered((170, 200), c, d, [(c[0] + 4, c[1] - 2, 18.0)], rng)
    levels = estimate_levels(img, diameter_px=d)
    res = refine_bead(
        img.astype(np.float32),
        c[0] + 1,
        c[1] - 1,
        rays=RayGeometry.for_radius(d / 2),
        levels=levels,
    )
    assert res["arc_fraction"] > 0.9
    assert np.hypot(res["x_px"] - c[0], res["y_px"] - c[1]) < 0.15


def test_bad_input_messages():
    with pytest.raises(ValueError, match="2-D grey frame"):
        detect_opaque_beads(np.zeros((10, 10, 3), np.uint8), diameter_px=20)
    with pytest.raises(ValueError, match="diameter_px"):
        detect_opaque_beads(np.zeros((10, 10), np.uint8), diameter_px=float("nan"))


def test_real_frame_every_black_bead_and_nothing_else(real_dir):
    frame = cv2.imread(str(sorted(real_dir.glob("BaumerBim*.tif"))[0]), cv2.IMREAD_GRAYSCALE)
    base = cv2.imread(str(real_dir / "sequence_base_mask.tif"), cv2.IMREAD_GRAYSCALE) > 0
    d = 6.0 / 0.2056
    df = detect_opaque_beads(frame, diameter_px=d, max_row=float(np.argmax(base.any(axis=1))))
    # counted on the overlay: ~303 black beads with centres in the frame above the base
    assert 295 <= len(df) <= 310
    rows = np.round(df["y_px"]).astype(int).clip(0, frame.shape[0] - 1)
    cols = np.round(df["x_px"]).astype(int).clip(0, frame.shape[1] - 1)
    assert not base[rows, cols].any()  # nothing in the flume base
    assert (df["y_px"] > 60).all()  # nothing on the water line (rows ~10-45)
    # every detection is a black disc: its centre pixel is near black, not a transparent bead
    assert (frame[rows, cols] < 60).all()
    # no two detections on one bead
    xy = df[["x_px", "y_px"]].to_numpy()
    dist = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(dist, np.inf)
    assert dist.min() > 0.75 * d
    # the apparent diameter is consistent and the centres are precise
    assert df["diameter_px"].std() < 0.8
    assert df.loc[df["reliable"], "sigma_px"].median() < 0.1
    # the darkest large connected dark areas without a detection would be missed beads: the dark
    # area above the base is covered by the fitted discs to >= 95 %
    dark = (frame < estimate_levels(frame, diameter_px=d).threshold) & ~base
    dark[: int(df["y_px"].min() - d)] = False
    yy, xx = np.mgrid[0 : frame.shape[0], 0 : frame.shape[1]]
    covered = np.zeros_like(dark)
    for r in df.itertuples():
        covered |= (xx - r.x_px) ** 2 + (yy - r.y_px) ** 2 <= (r.diameter_px / 2 + 1.5) ** 2
    inner = dark.copy()
    inner[:, :15] = inner[:, -15:] = False  # border beads with centres outside are not reported
    inner[int(np.argmax(base.any(axis=1))) - 16 :] = False  # beads sitting in the base
    assert (inner & covered).sum() / inner.sum() > 0.97


def test_small_array_helpers_match_numpy(rng):
    from flume.tracking.refine import _median, _solve3

    for n in (5, 6, 41):
        a = rng.normal(size=n)
        assert _median(a) == pytest.approx(float(np.median(a)))
    for _ in range(5):
        m = rng.normal(size=(3, 8))
        A, b = m @ m.T, rng.normal(size=3)
        upper = (A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2])
        assert np.allclose(_solve3(*upper, *b), np.linalg.solve(A, b))
    assert _solve3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0) is None


def test_leave_opaque_skips_at_most_two_grey_patches_inside_the_disc():
    from flume.tracking.refine import _leave_opaque

    # rays of 30 samples at the opaque level (0) with the edge (100) from sample 20 on
    ray = np.zeros(30, np.float32)
    ray[20:] = 100.0
    one = ray.copy()
    one[5:8] = 40.0  # a grey patch that returns to the opaque level
    three = one.copy()
    three[10:12] = 40.0
    three[14:16] = 40.0
    dark_end = np.zeros(30, np.float32)
    dark_end[5:8] = 40.0  # a patch, then opaque to the end: no edge beyond it
    late = ray.copy()
    late[17:19] = 40.0  # a patch past the search limit (k_back = 16) is the edge
    seg = np.stack([ray, one, three, dark_end, late, np.zeros(30, np.float32)])
    k1, has = _leave_opaque(seg, tau=10.0, k_back=16)
    assert k1.tolist() == [20, 20, 14, 5, 17, 0]
    assert has.tolist() == [True, True, True, True, True, False]
