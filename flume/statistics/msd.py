"""Vertical mean-square displacement of one trajectory and its log-log slopes (thesis IV.7.1).

MSD
    ``MSD(tau) = <|z(t + tau) - z(t)|^2>`` over the display-step positions up to t_end, computed by
    :func:`trackpy.motion.msd` (FFT without gaps, gap-aware otherwise: display steps with no tracked
    frame are left out, never bridged). Slopes of log MSD against log tau by least squares over
    the ``msd_tau_edges_s`` ranges, on lags spaced evenly in log tau so that long lags do not
    dominate the fit.
``msd_tau_edges_s`` (:func:`auto_msd_tau_edges`, when not set)
    Decades from the display step up to ``tau_max = span / msd_min_independent``: a lag is used
    only while the track holds at least ``msd_min_independent`` (10) independent displacements of
    it; with fewer the mean square has a relative error above sqrt(2 / 10) = 45 % and a slope over
    a decade an error above ~0.2, too much to tell diffusion (1) from ballistic motion (2). A last
    range shorter than half a decade is merged into the one before.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pandas as pd
import trackpy
from scipy import stats

__all__ = ["MSD_MIN_LAGS", "auto_msd_tau_edges", "msd", "msd_slopes"]

#: fewest lags for an MSD log-log slope with a standard error
MSD_MIN_LAGS = 3


def msd(
    positions: pd.DataFrame, step_s: float, *, max_lag_s: float | None = None, column: str = "z_mm"
) -> pd.DataFrame:
    """Vertical mean-square displacement of one trajectory, gaps respected (trackpy).

    Parameters
    ----------
    positions : DataFrame
        Display-step positions with an integer ``step`` column (consecutive display steps; missing
        steps are gaps) and ``column`` in mm.
    step_s : float
        Display step (s).
    max_lag_s : float, optional
        Longest lag (s); default: the trajectory duration.
    column : str
        Position column (mm).

    Returns
    -------
    DataFrame
        ``tau_s`` (s), ``msd_mm2`` (mm^2, NaN where gaps leave no pair), ``n_independent`` (trackpy's
        estimate of independent measurements).
    """
    if "step" not in positions.columns or column not in positions.columns:
        raise ValueError(
            f"positions need columns 'step' and {column!r}, got {list(positions.columns)}"
        )
    pos = positions[["step", column]].dropna().sort_values("step")
    n_span = int(pos["step"].max() - pos["step"].min()) if len(pos) else 0
    if len(pos) < 2 or n_span < 1:
        return pd.DataFrame({"tau_s": [], "msd_mm2": [], "n_independent": []})
    max_lag = n_span if max_lag_s is None else max(1, min(n_span, round(max_lag_s / step_s)))
    traj = pd.DataFrame(
        {"frame": pos["step"].to_numpy(np.int64), column: pos[column].to_numpy(float)}
    )
    # trackpy: pixels & frames in, microns & seconds out -> mpp = 1 keeps mm, fps = 1 / step.
    res = trackpy.motion.msd(
        traj, mpp=1.0, fps=1.0 / step_s, max_lagtime=max_lag, detail=True, pos_columns=[column]
    )
    return pd.DataFrame(
        {
            "tau_s": res["lagt"].to_numpy(float),
            "msd_mm2": res["msd"].to_numpy(float),
            "n_independent": res["N"].to_numpy(float),
        }
    )


def msd_slopes(
    msd_df: pd.DataFrame, tau_edges_s: list[float] | np.ndarray, *, n_log_lags: int = 20
) -> list[dict[str, Any]]:
    """Log-log slopes of MSD(tau) per lag range (about 1 diffusive, 2 ballistic).

    Parameters
    ----------
    msd_df : DataFrame
        Output of :func:`msd` (``tau_s``, ``msd_mm2``).
    tau_edges_s : sequence of float
        Increasing range edges (s): ranges are ``[edges[i], edges[i+1]]``.
    n_log_lags : int
        Lags kept per range, the nearest to a geometric sequence, so that each decade counts the same.

    Returns
    -------
    list of dict
        ``tau_min_s``, ``tau_max_s``, ``slope``, ``slope_se``, ``n_lags`` (slope None if fewer
        than 2 usable lags) and ``n_independent_min``, trackpy's count of independent
        displacements at the longest lag used.
    """
    edges = np.asarray(tau_edges_s, float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0) or edges[0] <= 0:
        raise ValueError(
            f"tau_edges_s = {list(edges)}; expected >= 2 increasing positive lags in s"
        )
    tau = msd_df["tau_s"].to_numpy(float)
    m = msd_df["msd_mm2"].to_numpy(float)
    n_ind = (
        msd_df["n_independent"].to_numpy(float)
        if "n_independent" in msd_df.columns
        else np.full(tau.shape, np.nan)
    )
    ok = np.isfinite(m) & (m > 0)
    tau, m, n_ind = tau[ok], m[ok], n_ind[ok]
    out = []
    for lo, hi in itertools.pairwise(edges):
        inr = np.flatnonzero((tau >= lo * (1 - 1e-9)) & (tau <= hi * (1 + 1e-9)))
        if inr.size >= 2:
            target = np.geomspace(tau[inr[0]], tau[inr[-1]], n_log_lags)
            idx = np.unique(inr[np.abs(tau[inr][None, :] - target[:, None]).argmin(axis=1)])
        else:
            idx = inr
        entry: dict[str, Any] = {
            "tau_min_s": float(lo),
            "tau_max_s": float(hi),
            "slope": None,
            "slope_se": None,
            "n_lags": int(idx.size),
            "n_independent_min": float(np.nanmin(n_ind[idx])) if idx.size else None,
        }
        if idx.size >= 2:
            r = stats.linregress(np.log(tau[idx]), np.log(m[idx]))
            entry["slope"] = float(r.slope)
            entry["slope_se"] = float(r.stderr) if idx.size > 2 else None
        out.append(entry)
    return out


def auto_msd_tau_edges(step_s: float, span_s: float, min_independent: float) -> list[float]:
    """MSD lag-range edges: decades from ``step_s`` to ``span_s / min_independent`` (s).

    Returns an empty list when that leaves fewer than :data:`MSD_MIN_LAGS` lags.
    """
    tau_max = span_s / min_independent
    if not tau_max >= MSD_MIN_LAGS * step_s:
        return []
    edges = [step_s]
    while edges[-1] * 10 < tau_max:
        edges.append(edges[-1] * 10)
    if len(edges) > 1 and tau_max / edges[-1] < math.sqrt(10):
        edges[-1] = tau_max  # a last range of less than half a decade joins the one before
    else:
        edges.append(tau_max)
    return [float(e) for e in edges]
