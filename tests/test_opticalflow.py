"""Optical flow on one frame pair: sub-pixel shifts, checks and outlier filters."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
import pytest

from flume.velocity.opticalflow import (
    FlowParams,
    detect_features,
    filter_deviation,
    filter_isolated,
    filter_vectors,
    track_features,
    track_pair,
    window_centroid_rows,
)


def _texture(rng, shape=(160, 240), blur=1.5):
    t = cv2.GaussianBlur(rng.normal(size=shape).astype(np.float32), (0, 0), blur)
    return np.clip(128 + 40 * t / t.std(), 0, 255).astype(np.float32)


def _shifted(tex, dx, dy):
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    out = cv2.warpAffine(
        tex, m, tex.shape[::-1], flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT
    )
    return np.clip(out, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("shift", [(0.37, -0.21), (2.6, 0.0), (-7.3, 1.1)])
def test_track_pair_recovers_subpixel_shift(rng, shift):
    tex = _texture(rng)
    f0, f1 = _shifted(tex, 0, 0), _shifted(tex, *shift)
    df = track_pair(f0, f1, FlowParams(max_displacement_px=20))
    assert list(df.columns) == ["x_px", "y_px", "dx_px", "dy_px", "fb_error_px"]
    assert len(df) > 100
    inner = df[(df.x_px > 20) & (df.x_px < 220) & (df.y_px > 20) & (df.y_px < 140)]
    assert abs(inner.dx_px.median() - shift[0]) < 0.03
    assert abs(inner.dy_px.median() - shift[1]) < 0.03
    assert (df.fb_error_px <= 0.3).all()


def test_features_come_from_the_first_frame(rng):
    tex = _texture(rng)
    f0, f1 = _shifted(tex, 0, 0), _shifted(tex, 1.5, 0)
    corners = detect_features(f0)
    df = track_pair(f0, f1, FlowParams(max_displacement_px=20), filters=False)
    starts = {(round(x), round(y)) for x, y in corners}
    assert {(round(x), round(y)) for x, y in df[["x_px", "y_px"]].to_numpy()} <= starts
    # at the window centroid a vector keeps its feature's column and moves to the centroid row
    params = FlowParams(max_displacement_px=20, vector_position="window-centroid")
    dc = track_pair(f0, f1, params, filters=False)
    assert {round(x) for x in dc.x_px} <= {round(x) for x, _ in corners}
    assert len(dc) == len(df)
    assert np.abs(dc.y_px.to_numpy() - df.y_px.to_numpy()).max() <= 8.0


def test_window_centroid_rows(rng):
    tex = _texture(rng).astype(np.uint8)
    tex[:60] = 200  # flat above row 60: only the textured half of a window there has gradient
    xs = np.arange(20.0, 221.0, 4.0)
    at = lambda row: np.column_stack([xs, np.full_like(xs, row)])  # noqa: E731
    # a window centred on the texture's top row weighs rows 60-68: centroid near 64
    assert 63.0 < np.median(window_centroid_rows(tex, at(60.0), win_size_px=16)) < 65.5
    # inside the texture the weight is even on average
    assert abs(np.median(window_centroid_rows(tex, at(100.0), win_size_px=16)) - 100) < 0.7
    # no gradient at all in the window: the point's own row
    np.testing.assert_array_equal(window_centroid_rows(tex, at(30.0), win_size_px=16), 30.0)
    assert window_centroid_rows(tex, np.empty((0, 2))).shape == (0,)


def test_window_centroid_places_the_sheared_surface_right(rng):
    # a texture below row 60 sheared by u = u_b exp(-(y - 60) / lam), flat "water" above: a
    # vector placed at its feature reports the mean of the rows below it, too slow for its row
    u_b, lam, top = 2.0, 10.0, 60
    tex = cv2.GaussianBlur(rng.normal(size=(200, 600)).astype(np.float32), (0, 0), 1.5)
    tex = np.clip(128 + 40 * tex / tex.std(), 0, 255).astype(np.float32)
    y = np.arange(200, dtype=np.float32)
    u = np.where(y >= top, u_b * np.exp(-(y - top) / lam), 0.0).astype(np.float32)

    def frame(t):
        map_x = np.arange(600, dtype=np.float32)[None, :] - u[:, None] * t
        map_y = np.repeat(y[:, None], 600, axis=1)
        img = cv2.remap(tex, map_x, map_y, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)
        img[:top] = 215.0
        return np.clip(img, 0, 255).astype(np.uint8)

    f0, f1 = frame(0), frame(1)
    errors = {}
    for position in ("window-centroid", "feature"):
        params = FlowParams(max_displacement_px=10, vector_position=position)
        df = track_pair(f0, f1, params, filters=False)
        df = df[(df.x_px > 20) & (df.x_px < 580)]
        rows = df[(df.y_px >= top) & (df.y_px < top + 4)]
        truth = u_b * np.exp(-(rows.y_px - top) / lam)
        errors[position] = abs(float(np.median(rows.dx_px / truth)) - 1)
    assert errors["window-centroid"] < 0.08  # 0.05 measured; 0.20 at the feature
    assert errors["window-centroid"] < errors["feature"]


def test_physical_limit_rejects_large_vectors(rng):
    tex = _texture(rng)
    f0, f1 = _shifted(tex, 0, 0), _shifted(tex, 5.0, 0)
    pts = detect_features(f0)
    assert len(track_features(f0, f1, pts, max_displacement_px=3.0)) == 0
    assert len(track_features(f0, f1, pts, max_displacement_px=8.0)) > 100


def test_forward_backward_rejects_unrelated_frames(rng):
    f0 = _shifted(_texture(rng), 0, 0)
    f1 = _shifted(_texture(np.random.default_rng(99)), 0, 0)
    df = track_pair(f0, f1, FlowParams(max_displacement_px=20), filters=False)
    same = track_pair(f0, f0, FlowParams(max_displacement_px=20), filters=False)
    assert len(df) < 0.2 * len(same)


def test_blank_frame_is_a_clear_error():
    blank = np.full((64, 64), 100, np.uint8)
    with pytest.raises(ValueError, match="good features to track"):
        track_pair(blank, blank)


def test_filter_isolated(rng):
    cluster = rng.normal([50, 50], 3, size=(40, 2))
    lone = np.array([[200.0, 10.0], [10.0, 200.0]])
    xy = np.vstack([cluster, lone])
    df = pd.DataFrame(
        {"x_px": xy[:, 0], "y_px": xy[:, 1], "dx_px": 1.0, "dy_px": 0.0, "fb_error_px": 0.0}
    )
    out = filter_isolated(df, radius_px=20, min_neighbours=3)
    assert len(out) == 40
    assert out.x_px.max() < 100


def test_filter_deviation_removes_outliers_only(rng):
    xy = rng.uniform(0, 100, size=(400, 2))
    dx = 2.0 + 0.05 * rng.normal(size=400)
    bad = np.arange(0, 400, 50)
    dx[bad] = -8.0
    df = pd.DataFrame(
        {"x_px": xy[:, 0], "y_px": xy[:, 1], "dx_px": dx, "dy_px": 0.0, "fb_error_px": 0.0}
    )
    out = filter_deviation(df, radius_px=15, tolerance=3.0, floor_px=0.1)
    assert (out.dx_px > 0).all()
    assert len(out) >= 400 - len(bad) - 4
    both = filter_vectors(df, FlowParams(isolated_radius_px=15, fb_max_px=0.1))
    assert (both.dx_px > 0).all()
