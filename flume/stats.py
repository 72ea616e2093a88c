"""Statistics of one intruder trajectory (thesis IV.6, IV.7.1): t_end, plateau, slope, MSD, approach.

The trajectory is the ``intruder.csv`` table of the track stage (``frame, t_s, x_mm, z_mm,
depth_mm, ...``; z upward, x downstream). Two time resolutions are used:

* the **frame rate** for t_end, so that it is exact to the frame;
* a **display step** for everything else: plateau, tan(alpha), MSD and the rescaled approach.

Every time window scales with the recording
-------------------------------------------
The thesis analyses 100-1,600 s recordings at a display step of 0.5 s (IV.6) and uses fixed
windows (first 2 s for the initial depth, last 60 s for the approach, MSD lags of 0.5-50 s). On a
recording of a few seconds the same numbers leave a handful of positions and the fits silently go
wrong. Each window is therefore a setting whose default (``None``, i.e. key left out of the TOML)
is derived from the trajectory; a number given in ``[processing.stats]`` is used as it is. The
values used are written to ``summary.json`` (``position_step_s``, ``initial_window_s``,
``approach_window_s``, ``msd_tau_edges_s``, with ``window_rules``).

Display step (``position_step_s``)
    The slope fit needs ``n_rise`` positions on the rise (:func:`rise_points_needed`):

    * the hinge fit places the start of the rise to within about one display step, so the
      slope fit may take in one plateau position. On a straight rise of n evenly spaced
      positions, one extra position at the foot lowers the least-squares slope by exactly
      ``6 / ((n + 1)(n + 2))`` of itself; keeping that below ``tan_alpha_rel_tol`` (1 %)
      takes n >= 23;
    * the slope's standard error from the position noise sigma_z (estimated from the second
      differences of z at the frame rate) is ``sigma_z sqrt(12 / n) / L_x`` for n positions
      spread over a rise of streamwise length L_x, i.e. relative error
      ``sigma_z sqrt(12 / n) / dz_rise``; keeping it below ``tan_alpha_rel_tol`` takes
      ``n >= 12 (sigma_z / (tol * dz_rise))**2``;
    * and at least ``fit_min_points``.

    The step is then the thesis' ``max_position_step_s`` (0.5 s) unless that leaves fewer
    positions: first ``span / (2 n_rise)`` over the tracked span up to t_end (room for a
    plateau and a rise of ``n_rise`` positions each), then, once a first hinge fit has found the
    rise, ``rise duration / n_rise``. The step is a whole number of tracking intervals, never
    less than one. A recording whose rise is too short even at the frame rate is analysed at
    the frame rate and its slope is flagged (see *Trust* below).
``initial_window_s``
    The first ``min(2 s, half the plateau)`` of the track (the thesis' 2 s, but never into the
    rise); without a plateau, ``min(2 s, 10 % of the span)``.
``approach_window_s``
    ``min(60 s, twice the rise duration, the span to t_end)``: the rise and as long again before
    it, so the convexity that ends the plateau is shown (figure IV.7); without a rise,
    ``min(60 s, span)``.
``msd_tau_edges_s``
    Decades from the display step up to ``tau_max = span / msd_min_independent``: a lag is used
    only while the track holds at least ``msd_min_independent`` (10) independent displacements of
    it; with fewer the mean square has a relative error above sqrt(2 / 10) = 45 % and a slope over
    a decade an error above ~0.2, too much to tell diffusion (1) from ballistic motion (2). A last
    range shorter than half a decade is merged into the one before.

Trust
-----
A number that rests on fewer positions than its rule needs is not reported as if it were sound:
its ``summary.json`` key is null, the estimate goes to ``low_confidence[key]`` (``value``,
``n_points``, ``needed``, ``why``) and a sentence goes to ``stats_warnings`` (shown by the report
and on the console). This applies to tan(alpha) (rise positions < ``n_rise``), the plateau end
(fewer than 3 plateau positions), the initial depth (fewer than ``fit_min_points`` frames) and
each MSD slope (fewer than 3 lags or fewer than ``msd_min_independent`` independent
displacements at its longest lag).

Rules of the statistics
-----------------------
t_end
    The time of the last tracked frame before the first frame whose centre is at or above the
    bed line, within a tolerance for the tracking noise
    (``z_mm >= h_b_mm - bed_reach_tol_ds * d_s``); ``t_end_uncertainty_s`` is the time from it to
    that first frame (one frame interval, more after a gap). See :data:`END_REASONS` for a track
    that does not reach the bed line.
plateau
    The waiting plateau is the horizontal part of z(x) before the linear rise (thesis IV.6). It is
    found by a continuous two-segment ("hinge") least-squares fit of the display-step positions
    up to t_end, ``z = z_p + tan_alpha * max(0, x - x_b)``, the break ``x_b`` chosen to minimise
    the residual sum of squares. The plateau ends at the time the intruder last crosses ``x_b``
    moving downstream, read on a straight line x(t) fitted to the last ``4 * fit_min_points``
    plateau positions (on a slow plateau x advances less than the tracking noise per step). A
    flat part of z(t) with no streamwise motion ends the same way, since the rise starts when x
    starts to grow. A rise is accepted only if the fitted rise is at least ``plateau_min_rise_ds * d_s`` and has at least
    ``fit_min_points`` positions; otherwise ``plateau_found`` is False and no slope is fitted.
tan(alpha)
    Ordinary least squares of z against x over the display-step positions from the plateau end to
    t_end (``scipy.stats.linregress``), with its standard error, r^2 and the fit range in s.
MSD
    ``MSD(tau) = <|z(t + tau) - z(t)|^2>`` over the display-step positions up to t_end, computed by
    :func:`trackpy.motion.msd` (FFT without gaps, gap-aware otherwise: display steps with no tracked
    frame are left out, never bridged). Slopes of log MSD against log tau by least squares over
    the ``msd_tau_edges_s`` ranges, on lags spaced evenly in log tau so that long lags do not
    dominate the fit.
approach
    ``z(t) - z(t_end)`` against ``t - t_end`` over the last ``approach_window_s`` (figure IV.7).
initial depth and regime
    The median depth over the first ``initial_window_s`` of the track; the regime there from the
    inertial band of the velocity stage: ``liquid`` (I_s > 0.01, shallower than the I = 0.01
    depth), ``quasi-static`` (I_s < 0.001, deeper than the I = 0.001 depth) or ``transition``.
gaps
    Frames the track misses (hidden or unreliable intruder) stay gaps: display steps without a
    tracked frame are left out, never interpolated. ``gaps`` in the summary counts the gaps
    longer than one display step and gives the longest; a gap longer than two display steps
    that covers the plateau end or the bed-line crossing is named in a warning.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
import trackpy
from scipy import optimize, stats

if TYPE_CHECKING:  # pragma: no cover
    from flume.config import Experiment, StatsSettings

__all__ = [
    "END_REASONS",
    "OUTPUT_FILES",
    "NoIntruderError",
    "Plateau",
    "RiseFit",
    "TEnd",
    "TrajectoryAnalysis",
    "analyse_trajectory",
    "auto_msd_tau_edges",
    "display_positions",
    "find_plateau",
    "fit_rise_slope",
    "initial_state",
    "msd",
    "msd_slopes",
    "position_noise_mm",
    "regime_at_depth",
    "rescaled_approach",
    "rise_points_needed",
    "roi_x_mm",
    "t_end",
    "trajectory_gaps",
    "trajectory_summary",
]

logger = logging.getLogger(__name__)

#: columns the statistics need in ``intruder.csv``
REQUIRED_COLUMNS = ("frame", "t_s", "x_mm", "z_mm")
#: inertial numbers bounding the quasi-static / liquid transition band (thesis IV.6, figure IV.5)
I_LIQUID = 1e-2
I_QUASI_STATIC = 1e-3
#: the thesis' fixed windows (IV.6, IV.7.1), the upper bounds of the scaled defaults
THESIS_INITIAL_WINDOW_S = 2.0
THESIS_APPROACH_WINDOW_S = 60.0
#: files the stats stage writes into the run directory
OUTPUT_FILES = ("trajectory.csv", "msd.csv", "approach.csv")
#: fewest display positions on the plateau for its end to be resolved (a level and a break)
PLATEAU_MIN_POINTS = 3
#: fewest lags for an MSD log-log slope with a standard error
MSD_MIN_LAGS = 3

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


class NoIntruderError(ValueError):
    """The track stage found no intruder: there is no trajectory to analyse."""


# --------------------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------------------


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


@dataclass(frozen=True)
class Plateau:
    """The waiting plateau before the linear rise of z(x)."""

    found: bool
    end_s: float  # time the rise starts (s); nan if no rise was found
    start_s: float
    z_mm: float  # plateau elevation from the hinge fit (mm)
    x_break_mm: float  # streamwise position where the rise starts (mm)
    hinge_slope: float  # slope of the rising branch of the hinge fit (mm/mm)
    rise_mm: float  # fitted rise from the break to the last position (mm)

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class RiseFit:
    """Least-squares line z = z0 + tan_alpha * x over the rise."""

    tan_alpha: float
    tan_alpha_se: float
    r2: float
    intercept_mm: float
    n_points: int
    t_range_s: tuple[float, float]
    x_range_mm: tuple[float, float]


@dataclass
class TrajectoryAnalysis:
    """Everything :func:`analyse_trajectory` computes: the summary and its tables."""

    summary: dict[str, Any]
    positions: pd.DataFrame  # display-step positions with ``on_plateau`` and ``in_fit`` flags
    msd: pd.DataFrame  # tau_s, msd_mm2, n_independent
    approach: pd.DataFrame  # t_minus_t_end_s, dz_mm
    warnings: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------------------------------
# Library functions
# --------------------------------------------------------------------------------------------------


def _check_traj(traj: pd.DataFrame, what: str = "trajectory") -> pd.DataFrame:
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
    traj = _check_traj(traj)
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
    traj = _check_traj(traj)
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


def _hinge_sse(x: np.ndarray, z: np.ndarray, breaks: np.ndarray) -> tuple[np.ndarray, ...]:
    """Residual sum of squares of z = a + b * max(0, x - x_b) for each break (closed form)."""
    h = np.maximum(0.0, x[None, :] - breaks[:, None])
    hm = h.mean(axis=1, keepdims=True)
    zm = z.mean()
    dh = h - hm
    var_h = (dh**2).sum(axis=1)
    cov = (dh * (z - zm)[None, :]).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.where(var_h > 0, cov / var_h, 0.0)
    sse = ((z - zm) ** 2).sum() - b * cov
    a = zm - b * hm[:, 0]
    return sse, a, b


def find_plateau(
    t_s: np.ndarray,
    x_mm: np.ndarray,
    z_mm: np.ndarray,
    *,
    min_rise_mm: float = 0.0,
    min_points: int = 5,
) -> Plateau:
    """The waiting plateau of z(x) and the start of the rise, by a hinge least-squares fit.

    Parameters
    ----------
    t_s, x_mm, z_mm : array_like
        Display-step positions in time order (s, mm, mm), up to t_end.
    min_rise_mm : float
        Smallest fitted rise (mm) accepted as a rise.
    min_points : int
        Fewest positions required on the rising branch.

    Returns
    -------
    Plateau
        ``found`` False (and ``end_s`` nan) if no rise passes the criteria.
    """
    t = np.asarray(t_s, float)
    x = np.asarray(x_mm, float)
    z = np.asarray(z_mm, float)
    if not (t.shape == x.shape == z.shape) or t.ndim != 1:
        raise ValueError(
            f"t_s, x_mm, z_mm must be 1-D of one length, got {t.shape}, {x.shape}, {z.shape}"
        )
    nan_plateau = Plateau(
        False, math.nan, float(t[0]) if t.size else math.nan, math.nan, math.nan, math.nan, math.nan
    )
    if t.size < max(3, min_points):
        return nan_plateau
    # Candidate breaks: the streamwise positions themselves (sorted, thinned) cover every way of
    # splitting the samples; the best one is then refined continuously between its neighbours.
    xs = np.unique(x)
    cand = xs if xs.size <= 400 else np.quantile(xs, np.linspace(0, 1, 400))
    sse, _, _ = _hinge_sse(x, z, cand)
    j = int(np.nanargmin(sse))
    lo, hi = cand[max(j - 1, 0)], cand[min(j + 1, cand.size - 1)]
    if hi > lo:
        res = optimize.minimize_scalar(
            lambda xb: float(_hinge_sse(x, z, np.array([xb]))[0][0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-6 * max(1.0, float(np.ptp(x)))},
        )
        xb = float(res.x) if res.fun <= sse[j] else float(cand[j])
    else:
        xb = float(cand[j])
    _, a, b = _hinge_sse(x, z, np.array([xb]))
    a, b = float(a[0]), float(b[0])
    rise = b * (float(x.max()) - xb)
    # The rise starts when the intruder last passes x_b downstream.
    below = np.flatnonzero(x <= xb)
    if below.size == 0:
        end = float(t[0])
        n_rise = t.size
    else:
        i = int(below[-1])
        if i == t.size - 1:
            return nan_plateau
        # Tracking noise on x makes single samples cross x_b early or late: solve x(t) = x_b on a
        # straight line fitted to the plateau's last positions instead. On a slow plateau (x
        # advances less than the noise per step) the line needs many positions: as many as the
        # rise fit (min_points x 4, i.e. ~20 by default), fewer where the plateau is shorter.
        m = min(i + 1, max(3, 4 * min_points))
        w = slice(i + 1 - m, i + 1)
        fit_x = stats.linregress(t[w], x[w]) if np.ptp(t[w]) > 0 else None
        if fit_x is not None and fit_x.slope > 0:
            end = float(np.clip((xb - fit_x.intercept) / fit_x.slope, t[i + 1 - m], t[i + 1]))
        else:
            dx = x[i + 1] - x[i]
            frac = (xb - x[i]) / dx if dx > 0 else 0.0
            end = float(t[i] + np.clip(frac, 0.0, 1.0) * (t[i + 1] - t[i]))
        n_rise = t.size - (i + 1)
    found = bool(b > 0 and rise >= min_rise_mm and n_rise >= min_points)
    return Plateau(found, end if found else math.nan, float(t[0]), a, xb, b, rise)


def fit_rise_slope(x_mm: np.ndarray, z_mm: np.ndarray, t_s: np.ndarray | None = None) -> RiseFit:
    """tan(alpha): least-squares slope of z against x with its standard error and r^2.

    Parameters
    ----------
    x_mm, z_mm : array_like
        Positions over the rise (mm).
    t_s : array_like, optional
        Their times (s), only to report the fit range.

    Returns
    -------
    RiseFit
    """
    x = np.asarray(x_mm, float)
    z = np.asarray(z_mm, float)
    if x.shape != z.shape or x.size < 3:
        raise ValueError(
            f"need >= 3 positions of equal length for a slope, got {x.shape}, {z.shape}"
        )
    if np.ptp(x) == 0:
        raise ValueError("x_mm does not vary over the rise; the slope z(x) is undefined")
    res = stats.linregress(x, z)
    t = np.asarray(t_s, float) if t_s is not None else np.full(x.shape, np.nan)
    return RiseFit(
        tan_alpha=float(res.slope),
        tan_alpha_se=float(res.stderr),
        r2=float(res.rvalue**2),
        intercept_mm=float(res.intercept),
        n_points=int(x.size),
        t_range_s=(float(np.nanmin(t)), float(np.nanmax(t)))
        if t_s is not None
        else (math.nan,) * 2,
        x_range_mm=(float(x.min()), float(x.max())),
    )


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


def rise_points_needed(
    rel_tol: float,
    min_points: int = 5,
    *,
    noise_mm: float = math.nan,
    rise_mm: float = math.nan,
) -> int:
    """Positions the rise must hold for tan(alpha) to be within ``rel_tol`` (see module docstring).

    Parameters
    ----------
    rel_tol : float
        Tolerated relative error of tan(alpha), e.g. 0.01.
    min_points : int
        Floor (``fit_min_points``).
    noise_mm : float, optional
        Standard deviation of a tracked position in z (mm), :func:`position_noise_mm`.
    rise_mm : float, optional
        Height of the rise (mm); with ``noise_mm`` it adds the standard-error requirement.

    Returns
    -------
    int
        ``max(min_points, n_bias, n_noise)``: ``n_bias`` the smallest n with
        ``6 / ((n + 1)(n + 2)) <= rel_tol`` (one plateau position taken into the fit of n rise
        positions), ``n_noise = ceil(12 (noise_mm / (rel_tol rise_mm))**2)``.
    """
    if not 0 < rel_tol < 1:
        raise ValueError(f"rel_tol = {rel_tol!r}; expected a relative tolerance in (0, 1)")
    # (n + 1)(n + 2) >= 6 / tol, solved for n
    n_bias = math.ceil((-3 + math.sqrt(1 + 24 / rel_tol)) / 2)
    n_noise = 0
    if math.isfinite(noise_mm) and math.isfinite(rise_mm) and rise_mm > 0:
        n_noise = math.ceil(12 * (noise_mm / (rel_tol * rise_mm)) ** 2)
    return max(int(min_points), n_bias, n_noise)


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


def _whole_steps(step_s: float, dt_s: float) -> float:
    """``step_s`` rounded down to a whole number of tracking intervals, at least one."""
    return max(1, math.floor(step_s / dt_s + 1e-9)) * dt_s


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


def trajectory_gaps(traj: pd.DataFrame, dt_s: float, min_gap_s: float) -> pd.DataFrame:
    """Gaps of a track: ``start_s`` (last tracked time before), ``end_s`` (first after), ``length_s``.

    A gap is a time between two consecutive tracked positions longer than ``min_gap_s``
    (the tracking interval ``dt_s`` is the normal spacing).
    """
    t = traj["t_s"].to_numpy(float)
    d = np.diff(t)
    i = np.flatnonzero(d > max(min_gap_s, 1.5 * dt_s))
    return pd.DataFrame({"start_s": t[i], "end_s": t[i + 1], "length_s": d[i]})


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


def regime_at_depth(depth_mm: float, inertial_band: dict[str, Any] | None) -> str | None:
    """``"liquid"``, ``"transition"`` or ``"quasi-static"`` from the I_s = 0.01 / 0.001 depths.

    Returns None when the band is unknown.
    """
    if not inertial_band or not np.isfinite(depth_mm):
        return None
    d_liq = inertial_band.get("depth_I_s_0p01_mm")
    d_qs = inertial_band.get("depth_I_s_0p001_mm")
    if d_liq is not None and np.isfinite(d_liq) and depth_mm < d_liq:
        return "liquid"
    if d_qs is not None and np.isfinite(d_qs) and depth_mm > d_qs:
        return "quasi-static"
    if d_liq is None or d_qs is None:
        return None
    return "transition"


def initial_state(traj: pd.DataFrame, window_s: float) -> dict[str, float]:
    """Initial position: medians over the first ``window_s`` of the track (mm).

    Returns keys ``initial_x_mm``, ``initial_z_mm`` and, if ``depth_mm`` is present,
    ``initial_depth_mm``.
    """
    traj = _check_traj(traj)
    first = traj[traj["t_s"] <= traj["t_s"].iloc[0] + window_s]
    out = {
        "initial_x_mm": float(first["x_mm"].median()),
        "initial_z_mm": float(first["z_mm"].median()),
    }
    if "depth_mm" in first.columns:
        out["initial_depth_mm"] = float(first["depth_mm"].median())
    return out


def _interp_I(depth_mm: float, profile: pd.DataFrame | None) -> float | None:
    if profile is None or not {"depth_mm", "I_s"} <= set(profile.columns):
        return None
    p = profile[["depth_mm", "I_s"]].dropna()
    p = p[p["I_s"] > 0].sort_values("depth_mm")
    if len(p) < 2 or not (p["depth_mm"].min() <= depth_mm <= p["depth_mm"].max()):
        return None
    # I_s varies exponentially with depth: interpolate its logarithm.
    return float(np.exp(np.interp(depth_mm, p["depth_mm"], np.log(p["I_s"]))))


def roi_x_mm(exp: Experiment, frame_width_px: int | None = None) -> tuple[float, float] | None:
    """Streamwise extent (mm) of the ROI in the x_mm convention.

    x_mm is measured from the upstream edge of the full frame, so the ROI is mirrored when the
    flow goes right to left, which needs the frame width. Without a ROI the whole frame is the
    field of view. Returns None when the extent cannot be known (no width where one is needed).
    """
    roi = exp.recording.roi
    s = exp.recording.mm_per_px
    if roi is None:
        return None if frame_width_px is None else (0.0, (frame_width_px - 1) * s)
    if exp.recording.flow_sign > 0:
        return (roi[0] * s, (roi[2] - 1) * s)
    if frame_width_px is None:
        return None
    return ((frame_width_px - roi[2]) * s, (frame_width_px - 1 - roi[0]) * s)


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.floating | np.integer):
        return _finite_or_none(v.item())
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite_or_none(x) for x in v]
    return v


def _positions_and_plateau(
    upto: pd.DataFrame, step_s: float, min_rise_mm: float, min_points: int
) -> tuple[pd.DataFrame, Plateau]:
    pos = display_positions(upto, step_s)
    plateau = find_plateau(
        pos["t_s"].to_numpy(float),
        pos["x_mm"].to_numpy(float),
        pos["z_mm"].to_numpy(float),
        min_rise_mm=min_rise_mm,
        min_points=min_points,
    )
    return pos, plateau


def _choose_step(
    upto: pd.DataFrame,
    end: TEnd,
    st: StatsSettings,
    dt_s: float,
    min_rise_mm: float,
    noise_mm: float,
) -> tuple[float, pd.DataFrame, Plateau, int, str]:
    """The display step (see the module docstring), its positions, plateau, n_rise and rule."""
    n_rise = rise_points_needed(st.tan_alpha_rel_tol, st.fit_min_points)
    if st.position_step_s is not None:
        step = max(1, round(st.position_step_s / dt_s)) * dt_s
        pos, plateau = _positions_and_plateau(upto, step, min_rise_mm, st.fit_min_points)
        if plateau.found:
            n_rise = rise_points_needed(
                st.tan_alpha_rel_tol, st.fit_min_points, noise_mm=noise_mm, rise_mm=plateau.rise_mm
            )
        return step, pos, plateau, n_rise, "set in [processing.stats] position_step_s"
    span = float(upto["t_s"].iloc[-1] - upto["t_s"].iloc[0])
    step = _whole_steps(min(st.max_position_step_s, span / (2 * n_rise)), dt_s)
    rule = f"min({st.max_position_step_s:g} s, span {span:.4g} s / (2 x {n_rise}))"
    pos, plateau = _positions_and_plateau(upto, step, min_rise_mm, st.fit_min_points)
    if not plateau.found and step > dt_s:
        # a rise much shorter than the plateau holds too few positions at this step to be found:
        # look again ten times finer before concluding there is none
        fine = _whole_steps(step / 10, dt_s)
        pos_f, plat_f = _positions_and_plateau(upto, fine, min_rise_mm, st.fit_min_points)
        if plat_f.found:
            step, pos, plateau = fine, pos_f, plat_f
            rule += " / 10 (no rise found at the coarser step)"
    for _ in range(3):  # refine on the rise found; again if the rise moved or has gaps
        if not plateau.found:
            break
        n_rise = rise_points_needed(
            st.tan_alpha_rel_tol, st.fit_min_points, noise_mm=noise_mm, rise_mm=plateau.rise_mm
        )
        t_rise = end.t_s - plateau.end_s
        n_have = int((pos["t_s"] >= plateau.end_s).sum())
        if n_have >= n_rise:
            break
        # display steps without a tracked frame hold no position: scale by the positions found
        new = _whole_steps(min(t_rise / n_rise, step * max(n_have, 1) / n_rise), dt_s)
        if new >= step - 1e-12:
            break
        step = new
        rule = f"rise {t_rise:.4g} s / {n_rise} positions"
        pos, plateau = _positions_and_plateau(upto, step, min_rise_mm, st.fit_min_points)
    return step, pos, plateau, n_rise, rule


def analyse_trajectory(
    intruder_df: pd.DataFrame,
    lines: dict[str, Any],
    profile_summary: dict[str, Any] | None,
    exp: Experiment,
    *,
    profile: pd.DataFrame | None = None,
    last_frame: int | None = None,
    first_frame: int | None = None,
    roi_x: tuple[float, float] | None = None,
) -> TrajectoryAnalysis:
    """Every statistic of one trajectory, with its tables.

    Parameters
    ----------
    intruder_df : DataFrame
        ``intruder.csv`` (frame, t_s, x_mm, z_mm, depth_mm, visible_fraction, ...).
    lines : dict
        ``lines.json`` content (``h_b_mm`` needed).
    profile_summary : dict, optional
        ``summary.json`` of the velocity stage (``inertial_band``, ``velocity_fit``).
    exp : Experiment
        The experiment (fps, d_s, d_l, ``processing.stats``).
    profile : DataFrame, optional
        ``velocity_profile.csv``, to report I_s at the initial depth.
    last_frame, first_frame : int, optional
        First and last frame of the recording searched by the track stage (to tell a lost track
        from the end of the recording, and a late first sighting).
    roi_x : (float, float), optional
        Streamwise extent of the field of view (mm, :func:`roi_x_mm`), to tell a track that
        leaves it; default from ``exp`` when it needs no frame width.

    Raises
    ------
    NoIntruderError
        If ``intruder_df`` holds no position.
    ValueError
        If ``lines`` has no bed line, or the intruder starts above it.
    """
    st = exp.processing.stats
    d_s = exp.grains.d_s_mm
    warn: list[str] = []
    low: dict[str, dict[str, Any]] = {}

    def distrust(key: str, value: Any, n: int, needed: int, why: str) -> None:
        low[key] = {"value": value, "n_points": int(n), "needed": int(needed), "why": why}
        warn.append(f"{key} = {_fmt(value)} not reported: {why}")

    if "h_b_mm" not in lines or lines["h_b_mm"] is None:
        raise ValueError(f"lines.json has no 'h_b_mm' (keys: {sorted(lines)}); run the lines stage")
    h_b = float(lines["h_b_mm"])
    if not math.isfinite(h_b):
        raise ValueError(f"lines.json: h_b_mm = {lines['h_b_mm']!r}; expected a bed-line elevation")
    if len(intruder_df) == 0:
        raise NoIntruderError("intruder.csv holds no intruder position")
    traj = _check_traj(intruder_df, "intruder.csv")
    if "depth_mm" not in traj.columns:
        traj = traj.assign(depth_mm=h_b - traj["z_mm"])
    if "particle" in traj.columns and traj["particle"].nunique() > 1:
        warn.append(
            f"intruder.csv holds {traj['particle'].nunique()} particle ids; taken as one track"
        )
    dt_rec = 1.0 / exp.recording.fps
    if first_frame is not None and int(traj["frame"].iloc[0]) > first_frame:
        late = (int(traj["frame"].iloc[0]) - first_frame) * dt_rec
        if late > 1.5 * dt_rec * max(1, _median_step(traj)):
            warn.append(
                f"the intruder is found only from frame {int(traj['frame'].iloc[0])}, {late:.3g} s "
                "after the first frame searched: the plateau and the segregation time count from "
                "its first sighting"
            )

    # Unreliable centres (mostly hidden disc) are gaps for the display-step statistics.
    reliable = traj
    if "visible_fraction" in traj.columns:
        reliable = traj[traj["visible_fraction"] >= exp.processing.track.min_visible_fraction]
    noise = position_noise_mm(reliable if len(reliable) > 2 else traj)
    roi_x = roi_x if roi_x is not None else roi_x_mm(exp)

    def end_at(tol_mm: float, smooth_s: float | None) -> TEnd:
        return t_end(
            traj,
            h_b - tol_mm,
            roi_x_mm=roi_x,
            margin_mm=exp.grains.d_l_mm,
            last_frame=last_frame,
            smooth_s=smooth_s,
        )

    def reliable_upto(end: TEnd) -> pd.DataFrame:
        upto = reliable[reliable["frame"] <= end.frame]
        if upto.empty:
            raise ValueError(
                f"intruder.csv: none of the {int((traj['frame'] <= end.frame).sum())} positions "
                f"before t_end = {end.t_s:.4g} s is reliable (visible_fraction < "
                f"{exp.processing.track.min_visible_fraction})"
            )
        return upto

    # The bed-line tolerance: set, or three standard deviations of the position noise (of the
    # mean over the display step once that is known).
    noise0 = noise if math.isfinite(noise) else 0.0
    tol_set = st.bed_reach_tol_ds * d_s if st.bed_reach_tol_ds is not None else None
    try:
        end = end_at(tol_set if tol_set is not None else 3 * noise0, None)
    except ValueError as exc:  # the intruder starts above the bed line
        raise ValueError(f"intruder.csv: {exc}") from None
    upto = reliable_upto(end)
    dt_track = float(np.median(np.diff(upto["t_s"]))) if len(upto) > 1 else dt_rec
    min_rise = st.plateau_min_rise_ds * d_s
    step, pos, plateau, n_rise, step_rule = _choose_step(upto, end, st, dt_track, min_rise, noise)
    rules: dict[str, str] = {"position_step_s": step_rule}
    # The crossing again on the mean over one display step: a single noisy frame near the bed
    # line no longer ends the trajectory seconds early on a slow rise.
    k = max(1.0, step / dt_track)
    tol = tol_set if tol_set is not None else 3 * noise0 / math.sqrt(k)
    rules["bed_reach_tol_mm"] = (
        "set in [processing.stats] bed_reach_tol_ds"
        if tol_set is not None
        else "3 x the position noise of the mean over one display step"
    )
    end2 = end_at(tol, step if k > 1 else None)
    if end2.frame != end.frame:
        end = end2
        upto = reliable_upto(end)
        pos, plateau = _positions_and_plateau(upto, step, min_rise, st.fit_min_points)
    n_unreliable = int((traj["frame"] <= end.frame).sum()) - len(upto)
    t0 = float(upto["t_s"].iloc[0])
    span = float(upto["t_s"].iloc[-1]) - t0

    t = pos["t_s"].to_numpy(float)
    x = pos["x_mm"].to_numpy(float)
    z = pos["z_mm"].to_numpy(float)
    fit = None
    in_fit = np.zeros(t.size, bool)
    if plateau.found:
        in_fit = t >= plateau.end_s
        if in_fit.sum() >= st.fit_min_points and np.ptp(x[in_fit]) > 0:
            fit = fit_rise_slope(x[in_fit], z[in_fit], t[in_fit])
        else:
            in_fit[:] = False
    end_reason = end.end_reason
    if not plateau.found and len(pos) < PLATEAU_MIN_POINTS + st.fit_min_points:
        warn.append(
            f"too few positions ({len(pos)} at {step:.4g} s) to look for a plateau and a rise "
            f"(needs {PLATEAU_MIN_POINTS} + {st.fit_min_points}): tan(alpha) not fitted"
        )
    elif not plateau.found:
        if end_reason == "end_of_recording":
            end_reason = "never_rose"
        warn.append(
            f"no rise after a plateau found ({len(pos)} positions at {step:.4g} s; a rise must "
            f"reach {min_rise:.3g} mm over >= {st.fit_min_points} positions): tan(alpha) not fitted"
        )
    on_plateau = t < plateau.end_s if plateau.found else np.ones(t.size, bool)
    positions = pos.assign(on_plateau=on_plateau, in_fit=in_fit)
    n_plateau = int(on_plateau.sum()) if plateau.found else 0

    # gaps longer than a display step: left out, named where they cover a result
    gaps = trajectory_gaps(upto, dt_track, step)
    gaps_summary = {
        "n_gaps": len(gaps),
        "longest_s": float(gaps["length_s"].max()) if len(gaps) else 0.0,
        "total_s": float(gaps["length_s"].sum()) if len(gaps) else 0.0,
    }
    if len(gaps) and gaps_summary["total_s"] > 0.5 * span:
        warn.append(
            f"the track misses {gaps_summary['total_s']:.3g} s of its {span:.3g} s span in "
            f"{len(gaps)} gaps: the statistics rest on the positions around them"
        )

    summary_tan = fit.tan_alpha if fit else math.nan
    plateau_end = plateau.end_s
    if plateau.found and n_plateau < PLATEAU_MIN_POINTS:
        distrust(
            "plateau_end_s",
            plateau_end,
            n_plateau,
            PLATEAU_MIN_POINTS,
            f"only {n_plateau} display positions before the rise (the rise may have started "
            "before the track)",
        )
        plateau_end = math.nan
    if plateau.found and math.isfinite(plateau_end):
        g = gaps[(gaps["start_s"] < plateau_end) & (gaps["end_s"] > plateau_end)]
        if len(g) and float(g["length_s"].iloc[0]) > 2 * step:
            distrust(
                "plateau_end_s",
                plateau_end,
                n_plateau,
                PLATEAU_MIN_POINTS,
                f"the rise starts inside a {float(g['length_s'].iloc[0]):.3g} s gap of the track "
                f"({float(g['start_s'].iloc[0]):.4g}-{float(g['end_s'].iloc[0]):.4g} s)",
            )
            plateau_end = math.nan
    if fit is not None and fit.n_points < n_rise:
        distrust(
            "tan_alpha",
            fit.tan_alpha,
            fit.n_points,
            n_rise,
            f"the rise holds {fit.n_points} display positions at {step:.4g} s, fewer than the "
            f"{n_rise} that keep tan(alpha) within {100 * st.tan_alpha_rel_tol:g} % "
            "(see flume.stats.rise_points_needed)",
        )
        low["tan_alpha"]["se"] = fit.tan_alpha_se
        summary_tan = math.nan
    t_end_unc = end.uncertainty_s
    if end.reached_bed_line and t_end_unc > 2 * step:
        warn.append(
            f"the bed line is crossed during a {t_end_unc:.3g} s gap of the track: t_end = "
            f"{end.t_s:.4g} s (last frame before it) is uncertain by that much"
        )
    if not end.reached_bed_line:
        warn.append(
            f"the intruder does not reach the bed line ({end_reason}: {END_REASONS[end_reason]})"
        )

    # windows
    if st.initial_window_s is not None:
        init_w = st.initial_window_s
        rules["initial_window_s"] = "set in [processing.stats] initial_window_s"
    elif plateau.found and plateau.end_s > t0:
        init_w = min(THESIS_INITIAL_WINDOW_S, 0.5 * (plateau.end_s - t0))
        rules["initial_window_s"] = f"min({THESIS_INITIAL_WINDOW_S:g} s, half the plateau)"
    else:
        init_w = min(THESIS_INITIAL_WINDOW_S, 0.1 * span)
        rules["initial_window_s"] = f"min({THESIS_INITIAL_WINDOW_S:g} s, 10 % of the span)"
    if st.initial_window_s is None:
        init_w = max(init_w, (st.fit_min_points - 1) * dt_track)
    init = initial_state(traj, init_w)
    n_init = int((traj["t_s"] <= traj["t_s"].iloc[0] + init_w).sum())
    depth0 = init.get("initial_depth_mm", math.nan)
    if n_init < st.fit_min_points:
        distrust(
            "initial_depth_mm",
            depth0,
            n_init,
            st.fit_min_points,
            f"the initial window of {init_w:.3g} s holds {n_init} tracked frames",
        )
        init = dict.fromkeys(init, math.nan)
        depth0 = math.nan
    if st.approach_window_s is not None:
        app_w = st.approach_window_s
        rules["approach_window_s"] = "set in [processing.stats] approach_window_s"
    elif plateau.found:
        app_w = min(THESIS_APPROACH_WINDOW_S, 2 * (end.t_s - plateau.end_s), end.t_s - t0)
        rules["approach_window_s"] = (
            f"min({THESIS_APPROACH_WINDOW_S:g} s, twice the rise, the span to t_end)"
        )
    else:
        app_w = min(THESIS_APPROACH_WINDOW_S, span)
        rules["approach_window_s"] = f"min({THESIS_APPROACH_WINDOW_S:g} s, the span)"
    approach = rescaled_approach(pos, end, app_w)
    if len(approach) < st.fit_min_points:
        warn.append(
            f"the rescaled approach over {app_w:.3g} s holds {len(approach)} positions "
            f"(fewer than {st.fit_min_points})"
        )

    msd_df = msd(pos, step)
    pos_span = float(t[-1] - t[0]) if t.size else 0.0
    if st.msd_tau_edges_s is not None:
        edges = list(st.msd_tau_edges_s)
        rules["msd_tau_edges_s"] = "set in [processing.stats] msd_tau_edges_s"
    else:
        edges = auto_msd_tau_edges(step, pos_span, st.msd_min_independent)
        rules["msd_tau_edges_s"] = (
            f"decades from the step to span / {st.msd_min_independent:g} independent displacements"
        )
    slopes = msd_slopes(msd_df, edges) if edges else []
    if not edges:
        warn.append(
            f"no MSD slope: the {pos_span:.3g} s span holds fewer than "
            f"{st.msd_min_independent:g} independent displacements of {MSD_MIN_LAGS} display steps"
        )
    for i, r in enumerate(slopes):
        n_ind = r.get("n_independent_min")
        if r["slope"] is None:
            continue
        if r["n_lags"] < MSD_MIN_LAGS or (n_ind is not None and n_ind < st.msd_min_independent):
            key = f"msd[{i}].slope"
            distrust(
                key,
                r["slope"],
                r["n_lags"],
                MSD_MIN_LAGS,
                f"lags {r['tau_min_s']:.3g}-{r['tau_max_s']:.3g} s: {r['n_lags']} lags, "
                f"{n_ind if n_ind is None else round(n_ind, 1)} independent displacements at the "
                f"longest (needs {MSD_MIN_LAGS} lags and {st.msd_min_independent:g})",
            )
            r["slope"], r["slope_se"] = None, None

    band = (profile_summary or {}).get("inertial_band")
    regime = regime_at_depth(depth0, band)
    if regime is None and not band:
        warn.append("initial regime unknown: no inertial band from the velocity stage")

    reported_fit = fit if (fit is not None and math.isfinite(summary_tan)) else None
    summary: dict[str, Any] = {
        "position_step_s": step,
        "initial_window_s": init_w,
        "approach_window_s": app_w,
        "msd_tau_edges_s": edges,
        "window_rules": rules,
        "rise_points_needed": n_rise,
        "position_noise_mm": noise,
        "bed_reach_tol_mm": tol,
        "n_positions": len(pos),
        "n_plateau_positions": n_plateau,
        "n_unreliable_positions": n_unreliable,
        "gaps": gaps_summary,
        "t_start_s": float(traj["t_s"].iloc[0]),
        "t_end_s": end.t_s,
        "t_end_frame": end.frame,
        "t_end_uncertainty_s": t_end_unc,
        "reached_bed_line": end.reached_bed_line,
        "end_reason": end_reason,
        "z_end_mm": end.z_mm,
        "segregation_time_s": end.t_s - float(traj["t_s"].iloc[0]),
        "plateau_found": plateau.found,
        "plateau_end_s": plateau_end,
        "plateau_duration_s": plateau_end - plateau.start_s,
        "plateau_z_mm": plateau.z_mm,
        "plateau_x_break_mm": plateau.x_break_mm,
        "tan_alpha": reported_fit.tan_alpha if reported_fit else math.nan,
        "tan_alpha_se": reported_fit.tan_alpha_se if reported_fit else math.nan,
        "tan_alpha_r2": reported_fit.r2 if reported_fit else math.nan,
        "alpha_deg": math.degrees(math.atan(reported_fit.tan_alpha)) if reported_fit else math.nan,
        "fit_range_s": list(fit.t_range_s) if fit else None,
        "fit_range_x_mm": list(fit.x_range_mm) if fit else None,
        "fit_n_points": fit.n_points if fit else 0,
        "fit_intercept_mm": fit.intercept_mm if fit else math.nan,
        **init,
        "initial_depth_ds": depth0 / d_s,
        "initial_regime": regime,
        "initial_I_s": _interp_I(depth0, profile),
        "msd": slopes,
        "low_confidence": low,
        "stats_warnings": warn,
    }
    for w in warn:
        logger.warning("%s: %s", exp.name, w)
    return TrajectoryAnalysis(_finite_or_none(summary), positions, msd_df, approach, warn)


def _median_step(traj: pd.DataFrame) -> int:
    """Median frame spacing of a track (the tracking interval, in frames)."""
    f = traj["frame"].to_numpy(np.int64)
    return max(1, int(np.median(np.diff(f)))) if f.size > 1 else 1


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float | np.floating) else str(v)


def trajectory_summary(
    intruder_df: pd.DataFrame,
    lines: dict[str, Any],
    profile_summary: dict[str, Any] | None,
    exp: Experiment,
) -> dict[str, Any]:
    """The ``summary.json`` statistics of one trajectory (see :func:`analyse_trajectory`)."""
    return analyse_trajectory(intruder_df, lines, profile_summary, exp).summary
