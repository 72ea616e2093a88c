"""Statistics of one intruder trajectory (thesis IV.6, IV.7.1): t_end, plateau, slope, MSD, approach.

The trajectory is the ``intruder.csv`` table of the track stage (``frame, t_s, x_mm, z_mm,
depth_mm, ...``; z upward, x downstream). Two time resolutions are used:

* the **frame rate** for t_end, so that it is exact to the frame;
* a **display step** (``StatsSettings.position_step_s``, 0.5 s by default, thesis IV.3.2) for
  everything else: plateau, tan(alpha), MSD and the rescaled approach. At that step the
  quasi-static creep and the fast final rise are both resolved and tracking noise stays small
  against the displacements.

Rules (documented here because they define the numbers)
-------------------------------------------------------
t_end
    The time of the last tracked frame before the first frame whose centre is at or above the
    bed line, within a tolerance for the tracking noise
    (``z_mm >= h_b_mm - bed_reach_tol_ds * d_s``). Without such a frame, the last tracked frame, with
    ``reached_bed_line = False`` and ``end_reason`` ``"left_roi"`` (last centre within one
    intruder diameter of a ROI edge), ``"track_lost"`` (the track ends before the recording) or
    ``"end_of_recording"``.
plateau
    The waiting plateau is the horizontal part of z(x) before the linear rise (thesis IV.6). It is
    found by a continuous two-segment ("hinge") least-squares fit of the display-step positions
    up to t_end, ``z = z_p + tan_alpha * max(0, x - x_b)``, the break ``x_b`` chosen to minimise
    the residual sum of squares. The plateau ends at the time the intruder last crosses ``x_b``
    moving downstream (linear interpolation between display steps). A flat part of z(t) with no
    streamwise motion ends the same way, since the rise starts when x starts to grow. A rise is
    accepted only if the fitted rise is at least ``plateau_min_rise_ds * d_s`` and has at least
    ``fit_min_points`` positions; otherwise ``plateau_found`` is False and no slope is fitted.
tan(alpha)
    Ordinary least squares of z against x over the display-step positions from the plateau end to
    t_end (``scipy.stats.linregress``), with its standard error, r^2 and the fit range in s.
MSD
    ``MSD(tau) = <|z(t + tau) - z(t)|^2>`` over the display-step positions up to t_end, computed by
    :func:`trackpy.motion.msd` (FFT without gaps, gap-aware otherwise: display steps with no tracked
    frame are left out, never bridged). Slopes of log MSD against log tau by least squares over
    ``StatsSettings.msd_tau_edges_s`` ranges, on lags spaced evenly in log tau so that long lags
    do not dominate the fit.
approach
    ``z(t) - z(t_end)`` against ``t - t_end`` over the last ``approach_window_s`` (figure IV.7).
initial depth and regime
    The median depth over the first ``initial_window_s`` of the track; the regime there from the
    inertial band of the velocity stage: ``liquid`` (I_s > 0.01, shallower than the I = 0.01
    depth), ``quasi-static`` (I_s < 0.001, deeper than the I = 0.001 depth) or ``transition``.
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
    from flume.config import Experiment

__all__ = [
    "Plateau",
    "RiseFit",
    "TEnd",
    "TrajectoryAnalysis",
    "analyse_trajectory",
    "display_positions",
    "find_plateau",
    "fit_rise_slope",
    "initial_state",
    "msd",
    "msd_slopes",
    "regime_at_depth",
    "rescaled_approach",
    "t_end",
    "trajectory_summary",
]

logger = logging.getLogger(__name__)

#: columns the statistics need in ``intruder.csv``
REQUIRED_COLUMNS = ("frame", "t_s", "x_mm", "z_mm")
#: inertial numbers bounding the quasi-static / liquid transition band (thesis IV.6, figure IV.5)
I_LIQUID = 1e-2
I_QUASI_STATIC = 1e-3
#: files written by :func:`run` into the run directory
OUTPUT_FILES = ("trajectory.csv", "msd.csv", "approach.csv")


# --------------------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TEnd:
    """The end of the segregation: last tracked time before the centre reaches the bed line."""

    t_s: float
    frame: int
    reached_bed_line: bool
    end_reason: str  # "bed_line", "left_roi", "track_lost" or "end_of_recording"
    z_mm: float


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

    Returns
    -------
    TEnd
        ``t_s`` (s), ``frame``, ``reached_bed_line``, ``end_reason`` and the elevation there (mm).

    Raises
    ------
    ValueError
        If the first tracked centre is already at or above the bed line.
    """
    traj = _check_traj(traj)
    if not np.isfinite(bed_z_mm):
        raise ValueError(f"bed_z_mm = {bed_z_mm!r}; expected a finite bed-line elevation in mm")
    z = traj["z_mm"].to_numpy(float)
    above = np.flatnonzero(z >= bed_z_mm)
    if above.size and above[0] == 0:
        raise ValueError(
            f"the intruder centre starts at or above the bed line (z = {z[0]:.3f} mm >= h_b = "
            f"{bed_z_mm:.3f} mm at frame {int(traj['frame'].iloc[0])}); expected it buried in the bed"
        )
    if above.size:
        i, reached, reason = int(above[0]) - 1, True, "bed_line"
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
    return TEnd(float(row["t_s"]), int(row["frame"]), reached, reason, float(row["z_mm"]))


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
        # straight line fitted to the few display steps around the crossing instead.
        w = slice(max(i - 2, 0), min(i + 4, t.size))
        fit_x = stats.linregress(t[w], x[w]) if np.ptp(t[w]) > 0 else None
        if fit_x is not None and fit_x.slope > 0:
            end = float(
                np.clip(
                    (xb - fit_x.intercept) / fit_x.slope,
                    t[max(i - 1, 0)],
                    t[min(i + 2, t.size - 1)],
                )
            )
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
        than 2 usable lags).
    """
    edges = np.asarray(tau_edges_s, float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0) or edges[0] <= 0:
        raise ValueError(
            f"tau_edges_s = {list(edges)}; expected >= 2 increasing positive lags in s"
        )
    tau = msd_df["tau_s"].to_numpy(float)
    m = msd_df["msd_mm2"].to_numpy(float)
    ok = np.isfinite(m) & (m > 0)
    tau, m = tau[ok], m[ok]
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
        }
        if idx.size >= 2:
            r = stats.linregress(np.log(tau[idx]), np.log(m[idx]))
            entry["slope"] = float(r.slope)
            entry["slope_se"] = float(r.stderr) if idx.size > 2 else None
        out.append(entry)
    return out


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


def _roi_x_mm(exp: Experiment) -> tuple[float, float] | None:
    """Streamwise extent [mm] of the ROI in the x_mm convention (measured from the upstream edge of
    the full frame, so mirrored when the flow goes right to left)."""
    roi = exp.recording.roi
    if roi is None:
        return None
    s = exp.recording.mm_per_px
    if exp.recording.flow_sign > 0:
        return (roi[0] * s, (roi[2] - 1) * s)
    from flume.io import open_recording

    with open_recording(exp) as rec:
        width = rec.frame_shape[1]
    return ((width - roi[2]) * s, (width - 1 - roi[0]) * s)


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


def analyse_trajectory(
    intruder_df: pd.DataFrame,
    lines: dict[str, Any],
    profile_summary: dict[str, Any] | None,
    exp: Experiment,
    *,
    profile: pd.DataFrame | None = None,
    last_frame: int | None = None,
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
        The experiment (fps, d_s, d_l, ROI, ``processing.stats``).
    profile : DataFrame, optional
        ``velocity_profile.csv``, to report I_s at the initial depth.
    last_frame : int, optional
        Last frame of the recording (to tell a lost track from the end of the recording).
    """
    st = exp.processing.stats
    d_s = exp.grains.d_s_mm
    warn: list[str] = []
    if "h_b_mm" not in lines or lines["h_b_mm"] is None:
        raise ValueError(f"lines.json has no 'h_b_mm' (keys: {sorted(lines)}); run the lines stage")
    h_b = float(lines["h_b_mm"])
    traj = _check_traj(intruder_df, "intruder.csv")
    if "depth_mm" not in traj.columns:
        traj = traj.assign(depth_mm=h_b - traj["z_mm"])
    if "particle" in traj.columns and traj["particle"].nunique() > 1:
        warn.append(
            f"intruder.csv holds {traj['particle'].nunique()} particle ids; taken as one track"
        )

    end = t_end(
        traj,
        h_b - st.bed_reach_tol_ds * d_s,
        roi_x_mm=_roi_x_mm(exp),
        margin_mm=exp.grains.d_l_mm,
        last_frame=last_frame,
    )
    upto = traj[traj["frame"] <= end.frame]
    # Unreliable centres (mostly hidden disc) are gaps for the display-step statistics.
    n_unreliable = 0
    if "visible_fraction" in upto.columns:
        bad = upto["visible_fraction"] < exp.processing.track.min_visible_fraction
        n_unreliable = int(bad.sum())
        upto = upto[~bad]
    if upto.empty:
        raise ValueError("intruder.csv: no reliable position before t_end")
    pos = display_positions(upto, st.position_step_s)
    dt_track = float(np.median(np.diff(upto["t_s"]))) if len(upto) > 1 else st.position_step_s
    step = max(1, round(st.position_step_s / dt_track)) * dt_track

    t = pos["t_s"].to_numpy(float)
    x = pos["x_mm"].to_numpy(float)
    z = pos["z_mm"].to_numpy(float)
    plateau = find_plateau(
        t, x, z, min_rise_mm=st.plateau_min_rise_ds * d_s, min_points=st.fit_min_points
    )
    fit = None
    in_fit = np.zeros(t.size, bool)
    if plateau.found:
        in_fit = t >= plateau.end_s
        if in_fit.sum() >= st.fit_min_points and np.ptp(x[in_fit]) > 0:
            fit = fit_rise_slope(x[in_fit], z[in_fit], t[in_fit])
        else:
            in_fit[:] = False
    if not plateau.found:
        warn.append("no rise after a plateau found: tan(alpha) not fitted")
    on_plateau = t < plateau.end_s if plateau.found else np.ones(t.size, bool)
    positions = pos.assign(on_plateau=on_plateau, in_fit=in_fit)

    msd_df = msd(pos, step)
    slopes = msd_slopes(msd_df, st.msd_tau_edges_s)
    approach = rescaled_approach(pos, end, st.approach_window_s)

    init = initial_state(traj, st.initial_window_s)
    depth0 = init.get("initial_depth_mm", math.nan)
    band = (profile_summary or {}).get("inertial_band")
    regime = regime_at_depth(depth0, band)
    if regime is None:
        warn.append("initial regime unknown: no inertial band from the velocity stage")

    summary: dict[str, Any] = {
        "position_step_s": step,
        "n_positions": len(pos),
        "n_unreliable_positions": n_unreliable,
        "t_start_s": float(traj["t_s"].iloc[0]),
        "t_end_s": end.t_s,
        "t_end_frame": end.frame,
        "reached_bed_line": end.reached_bed_line,
        "end_reason": end.end_reason,
        "z_end_mm": end.z_mm,
        "segregation_time_s": end.t_s - float(traj["t_s"].iloc[0]),
        "plateau_found": plateau.found,
        "plateau_end_s": plateau.end_s,
        "plateau_duration_s": plateau.duration_s,
        "plateau_z_mm": plateau.z_mm,
        "plateau_x_break_mm": plateau.x_break_mm,
        "tan_alpha": fit.tan_alpha if fit else math.nan,
        "tan_alpha_se": fit.tan_alpha_se if fit else math.nan,
        "tan_alpha_r2": fit.r2 if fit else math.nan,
        "alpha_deg": math.degrees(math.atan(fit.tan_alpha)) if fit else math.nan,
        "fit_range_s": list(fit.t_range_s) if fit else None,
        "fit_range_x_mm": list(fit.x_range_mm) if fit else None,
        "fit_n_points": fit.n_points if fit else 0,
        "fit_intercept_mm": fit.intercept_mm if fit else math.nan,
        **init,
        "initial_depth_ds": depth0 / d_s,
        "initial_regime": regime,
        "initial_I_s": _interp_I(depth0, profile),
        "msd": slopes,
        "stats_warnings": warn,
    }
    for w in warn:
        logger.info("%s: %s", exp.name, w)
    return TrajectoryAnalysis(_finite_or_none(summary), positions, msd_df, approach, warn)


def trajectory_summary(
    intruder_df: pd.DataFrame,
    lines: dict[str, Any],
    profile_summary: dict[str, Any] | None,
    exp: Experiment,
) -> dict[str, Any]:
    """The ``summary.json`` statistics of one trajectory (see :func:`analyse_trajectory`)."""
    return analyse_trajectory(intruder_df, lines, profile_summary, exp).summary
