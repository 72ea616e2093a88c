"""Optical flow on one frame pair: sub-pixel shifts, checks and outlier filters."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
import pytest

from flume.opticalflow import (
    FlowParams,
    detect_features,
    filter_deviation,
    filter_isolated,
    filter_vectors,
    track_features,
    track_pair,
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
