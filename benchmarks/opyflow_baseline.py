"""OpyFlow (the thesis' own tool, appendix B) run on frames held in memory, for the benchmarks.

Benchmark-only: ``opyf`` (and the VTK it interpolates and filters with) is never a dependency of
the packages (``pip install ".[bench]"``). The four steps of appendix B, with OpyFlow's own
functions:

1. good features to track and pyramidal Lucas-Kanade with the way-back check
   (``opyf.Track.opyfFlowGoodFlag``: 16 x 16 windows, three pyramid levels);
2. per pair, OpyFlow's two filters (``opyf.Filters``: features with fewer than
   ``min_neighbours`` others within ``radius_px``, and velocities deviating from their
   neighbourhood's mean by more than ``max_deviation`` standard deviations), as
   ``opyf.Analyzer.applyFilters`` does;
3. every vector of the recording accumulated, then VTK's Gaussian interpolation on a 2 px grid
   (``opyf.Interpolate.npInterpolateVTK2D``);
4. the row mean of the interpolated field (eq. B.3). Cells with no vector within the kernel
   radius come out of VTK as exact zeros; they are left out of the mean (NaN), which only helps
   OpyFlow (B.3 would count them as rest).

The feature parameters are the project's (OpyFlow's own corner settings measured worse), the
kernel the project's d_s / 8 (VTK's ``exp(-(s r / R)^2)`` with ``R = 3 sigma``), so the
comparison isolates the row statistic and the multi-gap merge.

For the ablation of ``docs/validation.md`` (issue 19) single elements can be swapped for the
project's: the LK stop (``lk_eps_px``, ``lk_iterations``), the vector position (``position``), the
filters (``filters``), the interpolation (``interpolation``) and the row statistic (``row_trim``).
"""

from __future__ import annotations

import contextlib
import io
import math
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["OpyflowResult", "opyflow_profile"]


@dataclass(frozen=True)
class OpyflowResult:
    """Row profile of OpyFlow: grid rows [px, full frame], streamwise displacement per frame [px,
    signed as the image columns], vectors accumulated, pairs and wall-clock seconds."""

    y_px: np.ndarray
    u_px_frame: np.ndarray
    n_vectors: int
    n_pairs: int
    seconds: float


def opyflow_profile(
    frames,
    *,
    sigma_px: float,
    max_corners: int,
    quality_level: float,
    min_distance_px: float,
    block_size_px: int,
    fb_max_px: float,
    max_displacement_px: float,
    radius_px: float,
    min_neighbours: int,
    max_deviation: float,
    step_px: float = 2.0,
    y_offset: int = 0,
    lk_eps_px: float = 0.03,
    lk_iterations: int = 50,
    position: str = "midpoint",
    filters: str = "opyflow",
    interpolation: str = "vtk",
    row_trim: float | None = None,
) -> OpyflowResult:
    """OpyFlow's velocity profile of consecutive frame pairs (see the module docstring).

    Parameters
    ----------
    frames : sequence of (H, W) uint8 ndarray
        The frames, consecutive pairs (0, 1), (1, 2), ... are used.
    sigma_px : float
        Gaussian kernel standard deviation [px].
    max_corners, quality_level, min_distance_px, block_size_px :
        Shi-Tomasi parameters.
    fb_max_px : float
        Way-back (forward-backward) limit [px].
    max_displacement_px : float
        Largest displacement kept [px/frame].
    radius_px, min_neighbours, max_deviation :
        OpyFlow's filters: neighbourhood radius [px], fewest neighbours, largest deviation [std].
    step_px : float
        Interpolation grid step [px] (appendix B: 2).
    y_offset : int
        Row of the frames' first row in the full frame [px].
    lk_eps_px, lk_iterations : float, int
        Lucas-Kanade stop: smallest update [px] and most iterations (OpyFlow: 0.03 px, 50).
    position : {"midpoint", "feature"}
        Where a vector is placed: the midpoint of its displacement (OpyFlow) or its start.
    filters : {"opyflow", "project"}
        OpyFlow's two filters or the project's (:func:`flume.velocity.opticalflow.filter_array`).
    interpolation : {"vtk", "project"}
        VTK's Gaussian kernel or the project's (:class:`flume.velocity.interpolate.GridBinner`).
    row_trim : float, optional
        None: the row mean (B.3); else the project's trimmed mean with this share cut at each end.
    """
    import cv2
    from opyf import Interpolate, Track

    feature_params = {
        "maxCorners": int(max_corners),
        "qualityLevel": float(quality_level),
        "minDistance": float(min_distance_px),
        "blockSize": int(block_size_px),
    }
    lk_params = {
        "winSize": (16, 16),
        "maxLevel": 3,
        "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, lk_iterations, lk_eps_px),
    }
    h, w = frames[0].shape
    gx = np.arange(0, w, step_px, dtype=float)
    gy = np.arange(0, h, step_px, dtype=float)
    target = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    xs, vs = [], []
    t0 = time.perf_counter()
    # OpyFlow prints its progress and parameters on every call
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        prev = None
        for f in frames:
            prev, x, v = Track.opyfFlowGoodFlag(
                f,
                prev,
                feature_params,
                lk_params,
                vmin=None,
                vmax=max_displacement_px,
                wayBackGoodFlag=fb_max_px,
            )
            if len(x) < 3:
                continue
            if position == "feature":
                x = x - v / 2  # OpyFlow reports the midpoint of the displacement
            x, v = _filter(x, v, filters, radius_px, min_neighbours, max_deviation, fb_max_px)
            xs.append(x)
            vs.append(v)
        X, V = np.concatenate(xs), np.concatenate(vs)
        if interpolation == "vtk":
            params = {
                "kernel": "Gaussian",
                "Radius": 3.0 * sigma_px,
                "Sharpness": 3.0 / math.sqrt(2.0),
            }
            out = Interpolate.npInterpolateVTK2D(X, V, target, ParametreInterpolatorVTK=params)
            ux = out[:, 0].reshape(len(gy), len(gx))
            null = (out[:, 0] == 0) & (out[:, 1] == 0)
            ux = np.where(null.reshape(ux.shape), np.nan, ux)
        else:
            from flume.velocity.interpolate import GridBinner

            b = GridBinner((0.0, 0.0, float(w - 1), float(h - 1)), step_px)
            b.add(X[:, 0], X[:, 1], V)
            ux = b.interpolate(sigma_px)[0]
            gy = b.grid_y
    if row_trim is None:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            u = np.nanmean(ux, axis=1)
    else:
        from flume.velocity.interpolate import trimmed_row_mean

        u = trimmed_row_mean(ux, trim=row_trim)[0]
    seconds = time.perf_counter() - t0
    return OpyflowResult(gy + y_offset, u, len(X), len(frames) - 1, seconds)


def _filter(x, v, which, radius_px, min_neighbours, max_deviation, fb_max_px):
    """OpyFlow's two filters (``opyf.Analyzer.applyFilters``: isolated points, then the deviation
    filter per component) or the project's."""
    if which == "project":
        from flume.velocity.opticalflow import FlowParams, filter_array

        fp = FlowParams(
            isolated_radius_px=radius_px,
            isolated_min_neighbours=min_neighbours,
            deviation_tolerance=max_deviation,
            fb_max_px=fb_max_px,
        )
        arr = filter_array(np.column_stack([x, v, np.zeros(len(x))]), fp)
        return arr[:, :2], arr[:, 2:4]
    from opyf import Filters

    _, npts, _ = Filters.opyfFindPointsWithinRadiusandDeviation(
        x, v[:, 0] ** 2 + v[:, 1] ** 2, radius_px
    )
    keep = npts >= min_neighbours + 1  # the point itself is within its radius
    x, v = x[keep], v[keep]
    for c in (1, 0):
        if len(x) < 3:
            break
        dev, _, _ = Filters.opyfFindPointsWithinRadiusandDeviation(x, v[:, c], radius_px)
        keep = ~(np.nan_to_num(dev, nan=0.0) > max_deviation)
        x, v = x[keep], v[keep]
    return x, v
