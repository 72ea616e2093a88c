"""Gaussian-kernel interpolation on a grid and the streaming binner."""

from __future__ import annotations

import numpy as np
import pytest

from flume.velocity.interpolate import GridBinner, gaussian_grid, grid_axes


def test_two_points_symmetric():
    gx, gy, f = gaussian_grid([[0, 0], [4, 0]], [1.0, 3.0], step_px=2, sigma_px=1)
    assert gx.tolist() == [0, 2, 4] and gy.tolist() == [0]
    assert np.allclose(f, [[1.0, 2.0, 3.0]], atol=1e-3)


def test_empty_cells_are_nan_not_zero():
    pts = [[0, 0], [1, 1]]
    _, _, f = gaussian_grid(pts, [5.0, 5.0], step_px=2, sigma_px=1, extent=(0, 0, 40, 10))
    assert np.isfinite(f[0, 0])
    assert np.isnan(f[-1, -1])
    assert np.nanmean(f) == pytest.approx(5.0)


def test_linear_field_recovered(rng):
    pts = rng.uniform(0, 100, size=(20000, 2))
    vals = np.column_stack([0.5 + 0.02 * pts[:, 1], -pts[:, 0] / 100])
    gx, gy, f = gaussian_grid(pts, vals, step_px=5, sigma_px=2, extent=(10, 10, 90, 90))
    yy, xx = np.meshgrid(gy, gx, indexing="ij")
    assert f.shape == (2, len(gy), len(gx))
    assert np.nanmax(np.abs(f[0] - (0.5 + 0.02 * yy))) < 0.01
    assert np.nanmax(np.abs(f[1] + xx / 100)) < 0.01


def test_binner_matches_direct_interpolation(rng):
    pts = rng.uniform(0, 60, size=(5000, 2))
    vals = np.sin(pts[:, 1] / 10)[:, None]
    b = GridBinner((0, 0, 60, 60), step_px=2, n_values=1)
    for chunk in np.array_split(np.arange(5000), 7):
        b.add(pts[chunk, 0], pts[chunk, 1], vals[chunk])
    assert b.n_added == 5000
    direct = gaussian_grid(pts, vals[:, 0], step_px=2, sigma_px=2, extent=(0, 0, 60, 60))[2]
    binned = b.interpolate(2.0)[0]
    assert np.nanmax(np.abs(direct - binned)) < 0.02
    assert b.row_counts().sum() == 5000
    std = b.row_std()[0]
    assert np.all(std[np.isfinite(std)] < 0.25)


def test_bad_input():
    with pytest.raises(ValueError, match="no points"):
        gaussian_grid(np.empty((0, 2)), [], step_px=1, sigma_px=1)
    with pytest.raises(ValueError, match="sigma_px"):
        gaussian_grid([[0, 0]], [1.0], step_px=1, sigma_px=0)
    with pytest.raises(ValueError, match="step_px"):
        grid_axes((0, 0, 1, 1), 0)
    with pytest.raises(ValueError, match="no vector"):
        GridBinner((0, 0, 10, 10), 1).interpolate(1.0)
