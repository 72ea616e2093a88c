"""The end of the ascent: t_end (the last tracked time before the intruder's centre reaches the
bed line, or why the track ends before) and the rescaled approach z(t_end) - z(t) (thesis IV.7).

:func:`flume.statistics.analysis.analyse_trajectory` calls them with the trust rules around them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from flume.statistics.time_series import check_trajectory

__all__ = ["END_REASONS", "TEnd", "rescaled_approach", "t_end"]

#: why a trajectory ends (``TEnd.end_reason`` and ``summary.json`` ``end_reason``)
END_REASONS = {
    "bed_line": "the centre reached the bed line: t_end is the last frame before it",
    "left_roi": "the track ends within one intruder diameter of a streamwise ROI edge before the "
    "bed line: t_end is the last tracked frame, a lower bound of the segregation time",
    "track_lost": "the track ends inside the ROI before the recording does (intruder hidden or "
    "no longer recognised): t_end is the last tracked frame, a lower bound",
    "end_of_recording": "the intruder rose but the recording ended before it reached the bed "
    "line: t_end is the last frame, a lower bound",
    "never_rose": "tracked to the end of the recording without a rise (no plateau followed by a "
    "rise of plateau_min_rise_ds): no plateau end, no tan(alpha)",
}


@dataclass(frozen=True)
class TEnd:
    """The end of the segregation: last tracked time before the centre reaches the bed line."""

    t_s: float
    frame: int
    reached_bed_line: bool
    end_reason: str  # a key of END_REASONS
    z_mm: float
    #: time from t_end to the first frame at the bed line (s): one frame interval, more after a
    #: gap; nan when the bed line is not reached
    uncertainty_s: float = math.nan


def t_end(
    traj: pd.DataFrame,
    bed_z_mm: float,
    *,
    roi_x_mm: tuple[float, float] | None = None,
    margin_mm: float = 0.0,
    last_frame: int | None = None,
    smooth_s: float | None = None,
) -> TEnd:
    """Final segregation time: the last tracked frame before the centre reaches the bed line.

    Parameters
    ----------
    traj : DataFrame
        Full-frame-rate intruder positions (``frame``, ``t_s`` in s, ``x_mm``, ``z_mm`` in mm).
    bed_z_mm : float
        Bed-line elevation h_b (mm), same origin as ``z_mm``.
    roi_x_mm : (float, float), optional
        Streamwise bounds of the region of interest (mm), to tell "left the ROI" from a lost track.
    margin_mm : float
        Distance to a ROI edge below which the intruder is taken as leaving it (mm), e.g. d_l.
    last_frame : int, optional
        Last frame of the recording; a track that ends earlier is ``"track_lost"``.
    smooth_s : float, optional
        Test the crossing on the centred running mean of z over this time (s) instead of single
        frames, so that one noisy frame does not end the trajectory early (the display step:
        averaging over it costs at most half a step).

    Returns
    -------
    TEnd
        ``t_s`` (s), ``frame``, ``reached_bed_line``, ``end_reason`` (``"bed_line"``,
        ``"left_roi"``, ``"track_lost"`` or ``"end_of_recording"``; :func:`analyse_trajectory`
        turns the last into ``"never_rose"`` when no rise is found), the elevation there (mm) and
        ``uncertainty_s``.

    Raises
    ------
    ValueError
        If the first tracked centre is already at or above the bed line.
    """
    traj = check_trajectory(traj)
    if not np.isfinite(bed_z_mm):
        raise ValueError(f"bed_z_mm = {bed_z_mm!r}; expected a finite bed-line elevation in mm")
    z = traj["z_mm"].to_numpy(float)
    if smooth_s is not None and smooth_s > 0 and len(traj) > 2:
        # time-based window: frames on the far side of a gap do not count as neighbours
        idx = pd.to_timedelta(traj["t_s"].to_numpy(float), unit="s")
        zs = pd.Series(z, index=idx).rolling(pd.Timedelta(seconds=smooth_s), center=True).mean()
        z = zs.to_numpy(float)
    above = np.flatnonzero(z >= bed_z_mm)
    if above.size and above[0] == 0:
        z = traj["z_mm"].to_numpy(float)
        raise ValueError(
            f"the intruder centre starts at or above the bed line (z = {z[0]:.3f} mm >= h_b = "
            f"{bed_z_mm:.3f} mm at frame {int(traj['frame'].iloc[0])}); expected it buried in the bed"
        )
    unc = math.nan
    if above.size:
        i, reached, reason = int(above[0]) - 1, True, "bed_line"
        unc = float(traj["t_s"].iloc[i + 1] - traj["t_s"].iloc[i])
    else:
        i, reached = len(traj) - 1, False
        x_last = float(traj["x_mm"].iloc[i])
        if roi_x_mm is not None and (
            x_last - min(roi_x_mm) <= margin_mm or max(roi_x_mm) - x_last <= margin_mm
        ):
            reason = "left_roi"
        elif last_frame is not None and int(traj["frame"].iloc[i]) < last_frame:
            reason = "track_lost"
        else:
            reason = "end_of_recording"
    row = traj.iloc[i]
    return TEnd(float(row["t_s"]), int(row["frame"]), reached, reason, float(row["z_mm"]), unc)


def rescaled_approach(positions: pd.DataFrame, end: TEnd, window_s: float) -> pd.DataFrame:
    """z(t) - z(t_end) against t - t_end over the last ``window_s`` (figure IV.7).

    Returns
    -------
    DataFrame
        ``t_minus_t_end_s`` (s, <= 0) and ``dz_mm`` (mm, <= 0 for a rising intruder); the end
        point itself (0, 0) is included.
    """
    t = positions["t_s"].to_numpy(float)
    keep = (t >= end.t_s - window_s) & (t < end.t_s)
    df = pd.DataFrame(
        {
            "t_minus_t_end_s": np.append(t[keep] - end.t_s, 0.0),
            "dz_mm": np.append(positions["z_mm"].to_numpy(float)[keep] - end.z_mm, 0.0),
        }
    )
    return df
