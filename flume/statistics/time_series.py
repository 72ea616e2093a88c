"""The intruder track as a sampled time series: checks, display-step positions, noise, gaps.

The track is the ``intruder.csv`` table of the track stage (``frame, t_s, x_mm, z_mm, ...``; z
upward, x downstream). The statistics (:mod:`flume.statistics.analysis`) read it at two time resolutions: the
frame rate (t_end) and a display step (:func:`display_positions`, the step chosen by
:func:`flume.statistics.windows.choose_display_step`).

Gaps
    Frames the track misses (hidden or unreliable intruder) stay gaps: display steps without a
    tracked frame are left out, never interpolated (:func:`display_positions`,
    :func:`trajectory_gaps`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

__all__ = [
    "REQUIRED_COLUMNS",
    "check_trajectory",
    "display_positions",
    "position_noise_mm",
    "trajectory_gaps",
]

#: columns the statistics need in ``intruder.csv``
REQUIRED_COLUMNS = ("frame", "t_s", "x_mm", "z_mm")


def check_trajectory(traj: pd.DataFrame, what: str = "trajectory") -> pd.DataFrame:
    """``traj`` with the :data:`REQUIRED_COLUMNS` checked, rows without a finite position dropped,
    sorted by frame, one row per frame (the first), index reset.

    Raises ``TypeError``/``ValueError`` naming ``what`` when it is not a table of positions.
    """
    if not isinstance(traj, pd.DataFrame):
        raise TypeError(f"{what} must be a pandas DataFrame, got {type(traj).__name__}")
    missing = [c for c in REQUIRED_COLUMNS if c not in traj.columns]
    if missing:
        raise ValueError(
            f"{what} lacks column(s) {missing}; expected at least {list(REQUIRED_COLUMNS)} "
            f"(got {list(traj.columns)})"
        )
    traj = traj.dropna(subset=["t_s", "x_mm", "z_mm"])
    if traj.empty:
        raise ValueError(f"{what} has no position with finite t_s, x_mm and z_mm")
    traj = traj.sort_values("frame", kind="stable")
    traj = traj.drop_duplicates(subset="frame", keep="first")
    return traj.reset_index(drop=True)


def display_positions(traj: pd.DataFrame, step_s: float) -> pd.DataFrame:
    """Positions at the display step: the tracked frame nearest each time t0 + k * step_s.

    A display step is left out (a gap) when no tracked frame lies within half the tracking
    interval of it, so gaps of the track stay gaps and are never bridged.

    Parameters
    ----------
    traj : DataFrame
        Intruder positions (``frame``, ``t_s`` in s, ``x_mm``, ``z_mm``, ...).
    step_s : float
        Display step (s).

    Returns
    -------
    DataFrame
        The selected rows with an extra integer column ``step`` (k, counted from the first frame).
    """
    if not step_s > 0:
        raise ValueError(f"step_s = {step_s!r} s; expected a positive display step")
    traj = check_trajectory(traj)
    t = traj["t_s"].to_numpy(float)
    dt_track = float(np.median(np.diff(t))) if len(t) > 1 else step_s
    # a whole number of tracking intervals, so that every display time has a frame
    step_s = max(1, round(step_s / dt_track)) * dt_track
    k = np.rint((t - t[0]) / step_s).astype(np.int64)
    offset = np.abs(t - (t[0] + k * step_s))
    keep = offset <= 0.5 * dt_track + 1e-9 * step_s
    sel = traj.loc[keep].assign(step=k[keep], _off=offset[keep])
    sel = sel.sort_values(["step", "_off"], kind="stable").drop_duplicates("step", keep="first")
    return sel.drop(columns="_off").reset_index(drop=True)


def position_noise_mm(traj: pd.DataFrame, column: str = "z_mm") -> float:
    """Tracking noise of one coordinate (mm), from the second differences at the frame rate.

    Second differences cancel a steady motion, so what remains is the noise:
    ``Var(z[i+1] - 2 z[i] + z[i-1]) = 6 sigma^2`` for white noise; the robust (MAD) standard
    deviation is used so that jumps do not count. Only consecutive frames are used (no gap
    is bridged). Returns nan with fewer than 3 consecutive frames.
    """
    f = traj["frame"].to_numpy(np.int64)
    z = traj[column].to_numpy(float)
    if f.size < 3:
        return math.nan
    ok = (f[2:] - f[1:-1] == f[1:-1] - f[:-2]) & (f[1:-1] - f[:-2] == np.min(np.diff(f)))
    d2 = (z[2:] - 2 * z[1:-1] + z[:-2])[ok]
    d2 = d2[np.isfinite(d2)]
    if d2.size < 3:
        return math.nan
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return 1.4826 * mad / math.sqrt(6.0)


def trajectory_gaps(traj: pd.DataFrame, dt_s: float, min_gap_s: float) -> pd.DataFrame:
    """Gaps of a track: ``start_s`` (last tracked time before), ``end_s`` (first after), ``length_s``.

    A gap is a time between two consecutive tracked positions longer than ``min_gap_s``
    (the tracking interval ``dt_s`` is the normal spacing).
    """
    t = traj["t_s"].to_numpy(float)
    d = np.diff(t)
    i = np.flatnonzero(d > max(min_gap_s, 1.5 * dt_s))
    return pd.DataFrame({"start_s": t[i], "end_s": t[i + 1], "length_s": d[i]})
