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
    """
    import cv2
    from opyf import Filters, Interpolate, Track

    feature_params = {
        "maxCorners": int(max_corners),
        "qualityLevel": float(quality_level),
        "minDistance": float(min_distance_px),
        "blockSize": int(block_size_px),
    }
    lk_params = {
        "winSize": (16, 16),
        "maxLevel": 3,
        "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 0.03),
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
            # Analyzer.applyFilters: isolated points, then the deviation filter per component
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
            xs.append(x)
            vs.append(v)
        X, V = np.concatenate(xs), np.concatenate(vs)
        params = {
            "kernel": "Gaussian",
            "Radius": 3.0 * sigma_px,
            "Sharpness": 3.0 / math.sqrt(2.0),
        }
        out = Interpolate.npInterpolateVTK2D(X, V, target, ParametreInterpolatorVTK=params)
    ux = out[:, 0].reshape(len(gy), len(gx))
    null = (out[:, 0] == 0) & (out[:, 1] == 0)
    ux = np.where(null.reshape(ux.shape), np.nan, ux)
    with np.errstate(invalid="ignore"), contextlib.suppress(RuntimeWarning):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            u = np.nanmean(ux, axis=1)
    seconds = time.perf_counter() - t0
    return OpyflowResult(gy + y_offset, u, len(X), len(frames) - 1, seconds)
