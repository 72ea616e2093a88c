"""Statistics of one intruder trajectory (thesis IV.6, IV.7.1): t_end, plateau, slope, MSD, approach.

The trajectory is the ``intruder.csv`` table of the track stage (``frame, t_s, x_mm, z_mm,
depth_mm, ...``; z upward, x downstream). Two time resolutions are used:

* the **frame rate** for t_end, so that it is exact to the frame;
* a **display step** for everything else: plateau, tan(alpha), MSD and the rescaled approach.

:func:`analyse_trajectory` puts together the subjects, each in its module:

* :mod:`flume.statistics.time_series`: the checks of the track, the display-step positions, the position
  noise and the gaps;
* :mod:`flume.statistics.windows`: the display step and the time windows, which scale with the recording
  (``position_step_s``, ``initial_window_s``, ``approach_window_s``, ``msd_tau_edges_s``; the
  values used and their ``window_rules`` go to ``summary.json``);
* :mod:`flume.statistics.plateau`: the waiting plateau (hinge fit of z(x)) and tan(alpha);
* :mod:`flume.statistics.msd`: the mean-square displacement and its log-log slopes;
* this module: t_end, the initial state and regime, the rescaled approach, the trust rules and
  the summary.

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
plateau, tan(alpha)
    See :mod:`flume.statistics.plateau`.
MSD
    See :mod:`flume.statistics.msd`.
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

import logging
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from flume.jsonsafe import sanitize_json
from flume.lines_json import Lines
from flume.statistics.ascent_end import END_REASONS, TEnd, rescaled_approach, t_end
from flume.statistics.msd import MSD_MIN_LAGS, msd, msd_slopes
from flume.statistics.plateau import Plateau, RiseFit, fit_rise_slope
from flume.statistics.time_series import check_trajectory, position_noise_mm, trajectory_gaps
from flume.statistics.windows import (
    approach_window,
    choose_display_step,
    initial_window,
    msd_tau_edges,
    positions_and_plateau,
)

if TYPE_CHECKING:  # pragma: no cover
    from flume.config import Experiment

__all__ = [
    "END_REASONS",
    "SUMMARY_KEYS",
    "NoIntruderError",
    "TEnd",
    "TrajectoryAnalysis",
    "analyse_trajectory",
    "initial_state",
    "regime_at_depth",
    "rescaled_approach",
    "roi_x_mm",
    "t_end",
    "trajectory_summary",
]

logger = logging.getLogger(__name__)

#: the headline statistics of one trajectory in ``summary.json``: what the ``stats`` stage
#: reports and the campaign table (:func:`flume.campaign.aggregate.campaign_table`) collects
SUMMARY_KEYS = (
    "initial_depth_mm",
    "initial_depth_ds",
    "initial_regime",
    "t_end_s",
    "reached_bed_line",
    "end_reason",
    "plateau_end_s",
    "tan_alpha",
    "tan_alpha_se",
    "tan_alpha_r2",
    "segregation_time_s",
)

#: fewest display positions on the plateau for its end to be resolved (a level and a break)
PLATEAU_MIN_POINTS = 3


class NoIntruderError(ValueError):
    """The track stage found no intruder: there is no trajectory to analyse."""


# --------------------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------------------


@dataclass
class TrajectoryAnalysis:
    """Everything :func:`analyse_trajectory` computes: the summary and its tables."""

    summary: dict[str, Any]
    positions: pd.DataFrame  # display-step positions with ``on_plateau`` and ``in_fit`` flags
    msd: pd.DataFrame  # tau_s, msd_mm2, n_independent
    approach: pd.DataFrame  # t_minus_t_end_s, dz_mm
    warnings: list[str] = field(default_factory=list)
    h_b_mm: float = math.nan  # the bed-line elevation the depths are measured from [mm]


# --------------------------------------------------------------------------------------------------
# Library functions
# --------------------------------------------------------------------------------------------------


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
    traj = check_trajectory(traj)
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


# --------------------------------------------------------------------------------------------------
# analyse_trajectory, step by step
# --------------------------------------------------------------------------------------------------


@dataclass
class _Notes:
    """The warnings and the distrusted estimates of one analysis, in the order they arise."""

    warnings: list[str] = field(default_factory=list)
    h_b_mm: float = math.nan  # the bed-line elevation the depths are measured from [mm]
    low_confidence: dict[str, dict[str, Any]] = field(default_factory=dict)

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def distrust(self, key: str, value: Any, n: int, needed: int, why: str) -> None:
        """``key`` is not reported: its estimate goes to ``low_confidence``, ``why`` to a warning."""
        self.low_confidence[key] = {
            "value": value,
            "n_points": int(n),
            "needed": int(needed),
            "why": why,
        }
        self.warnings.append(f"{key} = {_fmt(value)} not reported: {why}")


@dataclass(frozen=True)
class _EndAndStep:
    """t_end and the display step, found together (each depends on the other)."""

    end: TEnd
    upto: pd.DataFrame  # reliable frame-rate positions up to t_end
    dt_track_s: float  # tracking interval (s)
    step_s: float  # display step (s)
    positions: pd.DataFrame  # display-step positions up to t_end
    plateau: Plateau
    n_rise: (
        int  # rise positions needed for tan(alpha) (flume.statistics.windows.rise_points_needed)
    )
    bed_reach_tol_mm: float
    rules: dict[str, str]  # window_rules of position_step_s and bed_reach_tol_mm


def _bed_line_mm(lines: Lines | dict[str, Any]) -> float:
    """h_b (mm) from ``lines.json``, or a ValueError naming the key."""
    return (lines if isinstance(lines, Lines) else Lines.from_dict(lines)).h_b_mm


def _checked_track(
    intruder_df: pd.DataFrame,
    h_b_mm: float,
    exp: Experiment,
    first_frame: int | None,
    notes: _Notes,
) -> pd.DataFrame:
    """``intruder.csv`` checked, with ``depth_mm``; warns of several ids and of a late sighting."""
    if len(intruder_df) == 0:
        raise NoIntruderError("intruder.csv holds no intruder position")
    traj = check_trajectory(intruder_df, "intruder.csv")
    if "depth_mm" not in traj.columns:
        traj = traj.assign(depth_mm=h_b_mm - traj["z_mm"])
    if "particle" in traj.columns and traj["particle"].nunique() > 1:
        notes.warn(
            f"intruder.csv holds {traj['particle'].nunique()} particle ids; taken as one track"
        )
    dt_rec = 1.0 / exp.recording.fps
    if first_frame is not None and int(traj["frame"].iloc[0]) > first_frame:
        late = (int(traj["frame"].iloc[0]) - first_frame) * dt_rec
        if late > 1.5 * dt_rec * max(1, _median_step(traj)):
            notes.warn(
                f"the intruder is found only from frame {int(traj['frame'].iloc[0])}, {late:.3g} s "
                "after the first frame searched: the plateau and the segregation time count from "
                "its first sighting"
            )
    return traj


def _reliable_positions(traj: pd.DataFrame, exp: Experiment) -> pd.DataFrame:
    """The positions whose disc is visible enough; the others are gaps for the display step."""
    if "visible_fraction" in traj.columns:
        return traj[traj["visible_fraction"] >= exp.processing.track.min_visible_fraction]
    return traj


def _reliable_upto(
    reliable: pd.DataFrame, traj: pd.DataFrame, end: TEnd, exp: Experiment
) -> pd.DataFrame:
    upto = reliable[reliable["frame"] <= end.frame]
    if upto.empty:
        raise ValueError(
            f"intruder.csv: none of the {int((traj['frame'] <= end.frame).sum())} positions "
            f"before t_end = {end.t_s:.4g} s is reliable (visible_fraction < "
            f"{exp.processing.track.min_visible_fraction})"
        )
    return upto


def _end_and_step(
    traj: pd.DataFrame,
    reliable: pd.DataFrame,
    h_b_mm: float,
    noise_mm: float,
    exp: Experiment,
    roi_x: tuple[float, float] | None,
    last_frame: int | None,
) -> _EndAndStep:
    """t_end at the frame rate, the display step from it, then t_end again on the step's mean.

    The bed-line tolerance is set, or three standard deviations of the position noise (of the
    mean over the display step once that is known).
    """
    st = exp.processing.stats

    def end_at(tol_mm: float, smooth_s: float | None) -> TEnd:
        return t_end(
            traj,
            h_b_mm - tol_mm,
            roi_x_mm=roi_x,
            margin_mm=exp.grains.d_l_mm,
            last_frame=last_frame,
            smooth_s=smooth_s,
        )

    noise0 = noise_mm if math.isfinite(noise_mm) else 0.0
    tol_set = st.bed_reach_tol_ds * exp.grains.d_s_mm if st.bed_reach_tol_ds is not None else None
    try:
        end = end_at(tol_set if tol_set is not None else 3 * noise0, None)
    except ValueError as exc:  # the intruder starts above the bed line
        raise ValueError(f"intruder.csv: {exc}") from None
    upto = _reliable_upto(reliable, traj, end, exp)
    dt_rec = 1.0 / exp.recording.fps
    dt_track = float(np.median(np.diff(upto["t_s"]))) if len(upto) > 1 else dt_rec
    min_rise = st.plateau_min_rise_ds * exp.grains.d_s_mm
    step, pos, plateau, n_rise, step_rule = choose_display_step(
        upto, end.t_s, st, dt_track, min_rise, noise_mm
    )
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
        upto = _reliable_upto(reliable, traj, end, exp)
        pos, plateau = positions_and_plateau(upto, step, min_rise, st.fit_min_points)
    return _EndAndStep(end, upto, dt_track, step, pos, plateau, n_rise, tol, rules)


def _rise_fit(
    positions: pd.DataFrame, plateau: Plateau, min_points: int
) -> tuple[RiseFit | None, np.ndarray]:
    """tan(alpha) over the positions from the plateau end, and the mask of those positions."""
    t = positions["t_s"].to_numpy(float)
    x = positions["x_mm"].to_numpy(float)
    z = positions["z_mm"].to_numpy(float)
    in_fit = np.zeros(t.size, bool)
    if not plateau.found:
        return None, in_fit
    in_fit = t >= plateau.end_s
    if in_fit.sum() >= min_points and np.ptp(x[in_fit]) > 0:
        return fit_rise_slope(x[in_fit], z[in_fit], t[in_fit]), in_fit
    in_fit[:] = False
    return None, in_fit


def _no_rise_reason(
    end_reason: str,
    plateau: Plateau,
    n_positions: int,
    step_s: float,
    min_rise_mm: float,
    min_points: int,
    notes: _Notes,
) -> str:
    """Warns when no rise is found; ``end_of_recording`` without a rise becomes ``never_rose``."""
    if not plateau.found and n_positions < PLATEAU_MIN_POINTS + min_points:
        notes.warn(
            f"too few positions ({n_positions} at {step_s:.4g} s) to look for a plateau and a rise "
            f"(needs {PLATEAU_MIN_POINTS} + {min_points}): tan(alpha) not fitted"
        )
    elif not plateau.found:
        if end_reason == "end_of_recording":
            end_reason = "never_rose"
        notes.warn(
            f"no rise after a plateau found ({n_positions} positions at {step_s:.4g} s; a rise "
            f"must reach {min_rise_mm:.3g} mm over >= {min_points} positions): tan(alpha) not "
            "fitted"
        )
    return end_reason


def _gaps(
    upto: pd.DataFrame, dt_track_s: float, step_s: float, span_s: float, notes: _Notes
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The gaps longer than a display step and their summary; warns when they fill half the span."""
    gaps = trajectory_gaps(upto, dt_track_s, step_s)
    summary = {
        "n_gaps": len(gaps),
        "longest_s": float(gaps["length_s"].max()) if len(gaps) else 0.0,
        "total_s": float(gaps["length_s"].sum()) if len(gaps) else 0.0,
    }
    if len(gaps) and summary["total_s"] > 0.5 * span_s:
        notes.warn(
            f"the track misses {summary['total_s']:.3g} s of its {span_s:.3g} s span in "
            f"{len(gaps)} gaps: the statistics rest on the positions around them"
        )
    return gaps, summary


def _trusted_plateau_end(
    plateau: Plateau, n_plateau: int, gaps: pd.DataFrame, step_s: float, notes: _Notes
) -> float:
    """The plateau end (s), nan when too few positions precede it or it falls in a long gap."""
    plateau_end = plateau.end_s
    if plateau.found and n_plateau < PLATEAU_MIN_POINTS:
        notes.distrust(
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
        if len(g) and float(g["length_s"].iloc[0]) > 2 * step_s:
            notes.distrust(
                "plateau_end_s",
                plateau_end,
                n_plateau,
                PLATEAU_MIN_POINTS,
                f"the rise starts inside a {float(g['length_s'].iloc[0]):.3g} s gap of the track "
                f"({float(g['start_s'].iloc[0]):.4g}-{float(g['end_s'].iloc[0]):.4g} s)",
            )
            plateau_end = math.nan
    return plateau_end


def _trusted_rise_fit(
    fit: RiseFit | None, n_rise: int, step_s: float, rel_tol: float, notes: _Notes
) -> RiseFit | None:
    """The rise fit if its tan(alpha) is reported, None if it rests on too few positions."""
    if fit is None:
        return None
    if fit.n_points < n_rise:
        notes.distrust(
            "tan_alpha",
            fit.tan_alpha,
            fit.n_points,
            n_rise,
            f"the rise holds {fit.n_points} display positions at {step_s:.4g} s, fewer than the "
            f"{n_rise} that keep tan(alpha) within {100 * rel_tol:g} % "
            "(see flume.statistics.windows.rise_points_needed)",
        )
        notes.low_confidence["tan_alpha"]["se"] = fit.tan_alpha_se
        return None
    return fit if math.isfinite(fit.tan_alpha) else None


def _end_warnings(end: TEnd, end_reason: str, step_s: float, notes: _Notes) -> None:
    """Warns of a bed-line crossing inside a long gap, and of a track that does not reach it."""
    if end.reached_bed_line and end.uncertainty_s > 2 * step_s:
        notes.warn(
            f"the bed line is crossed during a {end.uncertainty_s:.3g} s gap of the track: t_end = "
            f"{end.t_s:.4g} s (last frame before it) is uncertain by that much"
        )
    if not end.reached_bed_line:
        notes.warn(
            f"the intruder does not reach the bed line ({end_reason}: {END_REASONS[end_reason]})"
        )


def _trusted_initial_state(
    traj: pd.DataFrame, window_s: float, min_points: int, notes: _Notes
) -> tuple[dict[str, float], float]:
    """:func:`initial_state` over ``window_s`` and the initial depth (mm), nan on too few frames."""
    init = initial_state(traj, window_s)
    n_init = int((traj["t_s"] <= traj["t_s"].iloc[0] + window_s).sum())
    depth0 = init.get("initial_depth_mm", math.nan)
    if n_init < min_points:
        notes.distrust(
            "initial_depth_mm",
            depth0,
            n_init,
            min_points,
            f"the initial window of {window_s:.3g} s holds {n_init} tracked frames",
        )
        return dict.fromkeys(init, math.nan), math.nan
    return init, depth0


def _msd_with_slopes(
    positions: pd.DataFrame, step_s: float, exp: Experiment, notes: _Notes
) -> tuple[pd.DataFrame, list[float], str, list[dict[str, Any]]]:
    """The MSD table, the lag-range edges and their rule, and the slopes (distrusted: None)."""
    st = exp.processing.stats
    t = positions["t_s"].to_numpy(float)
    msd_df = msd(positions, step_s)
    pos_span = float(t[-1] - t[0]) if t.size else 0.0
    edges, rule = msd_tau_edges(st, step_s, pos_span)
    slopes = msd_slopes(msd_df, edges) if edges else []
    if not edges:
        notes.warn(
            f"no MSD slope: the {pos_span:.3g} s span holds fewer than "
            f"{st.msd_min_independent:g} independent displacements of {MSD_MIN_LAGS} display steps"
        )
    for i, r in enumerate(slopes):
        n_ind = r.get("n_independent_min")
        if r["slope"] is None:
            continue
        if r["n_lags"] < MSD_MIN_LAGS or (n_ind is not None and n_ind < st.msd_min_independent):
            notes.distrust(
                f"msd[{i}].slope",
                r["slope"],
                r["n_lags"],
                MSD_MIN_LAGS,
                f"lags {r['tau_min_s']:.3g}-{r['tau_max_s']:.3g} s: {r['n_lags']} lags, "
                f"{n_ind if n_ind is None else round(n_ind, 1)} independent displacements at the "
                f"longest (needs {MSD_MIN_LAGS} lags and {st.msd_min_independent:g})",
            )
            r["slope"], r["slope_se"] = None, None
    return msd_df, edges, rule, slopes


def _end_summary(end: TEnd, end_reason: str, t_start_s: float) -> dict[str, Any]:
    """The ``summary.json`` keys of t_end and the segregation time (s)."""
    return {
        "t_start_s": t_start_s,
        "t_end_s": end.t_s,
        "t_end_frame": end.frame,
        "t_end_uncertainty_s": end.uncertainty_s,
        "reached_bed_line": end.reached_bed_line,
        "end_reason": end_reason,
        "z_end_mm": end.z_mm,
        "segregation_time_s": end.t_s - t_start_s,
    }


def _rise_summary(fit: RiseFit | None, reported_fit: RiseFit | None) -> dict[str, Any]:
    """The ``summary.json`` keys of the rise fit: tan(alpha) if reported, the fit range always."""
    return {
        "tan_alpha": reported_fit.tan_alpha if reported_fit else math.nan,
        "tan_alpha_se": reported_fit.tan_alpha_se if reported_fit else math.nan,
        "tan_alpha_r2": reported_fit.r2 if reported_fit else math.nan,
        "alpha_deg": math.degrees(math.atan(reported_fit.tan_alpha)) if reported_fit else math.nan,
        "fit_range_s": list(fit.t_range_s) if fit else None,
        "fit_range_x_mm": list(fit.x_range_mm) if fit else None,
        "fit_n_points": fit.n_points if fit else 0,
        "fit_intercept_mm": fit.intercept_mm if fit else math.nan,
    }


def analyse_trajectory(
    intruder_df: pd.DataFrame,
    lines: Lines | dict[str, Any],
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
    lines : Lines or dict
        ``lines.json`` (:func:`flume.lines_json.read_lines`, or its content; ``h_b_mm``
        needed).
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
    notes = _Notes()
    h_b = _bed_line_mm(lines)
    traj = _checked_track(intruder_df, h_b, exp, first_frame, notes)
    reliable = _reliable_positions(traj, exp)
    noise = position_noise_mm(reliable if len(reliable) > 2 else traj)
    roi_x = roi_x if roi_x is not None else roi_x_mm(exp)

    es = _end_and_step(traj, reliable, h_b, noise, exp, roi_x, last_frame)
    end, upto, pos, plateau, step = es.end, es.upto, es.positions, es.plateau, es.step_s
    rules = dict(es.rules)
    n_unreliable = int((traj["frame"] <= end.frame).sum()) - len(upto)
    t0 = float(upto["t_s"].iloc[0])
    span = float(upto["t_s"].iloc[-1]) - t0

    fit, in_fit = _rise_fit(pos, plateau, st.fit_min_points)
    min_rise = st.plateau_min_rise_ds * d_s
    end_reason = _no_rise_reason(
        end.end_reason, plateau, len(pos), step, min_rise, st.fit_min_points, notes
    )
    t = pos["t_s"].to_numpy(float)
    on_plateau = t < plateau.end_s if plateau.found else np.ones(t.size, bool)
    positions = pos.assign(on_plateau=on_plateau, in_fit=in_fit)
    n_plateau = int(on_plateau.sum()) if plateau.found else 0

    gaps, gaps_summary = _gaps(upto, es.dt_track_s, step, span, notes)
    plateau_end = _trusted_plateau_end(plateau, n_plateau, gaps, step, notes)
    reported_fit = _trusted_rise_fit(fit, es.n_rise, step, st.tan_alpha_rel_tol, notes)
    _end_warnings(end, end_reason, step, notes)

    init_w, rules["initial_window_s"] = initial_window(st, plateau, t0, span, es.dt_track_s)
    init, depth0 = _trusted_initial_state(traj, init_w, st.fit_min_points, notes)
    app_w, rules["approach_window_s"] = approach_window(st, plateau, end.t_s, t0, span)
    approach = rescaled_approach(pos, end, app_w)
    if len(approach) < st.fit_min_points:
        notes.warn(
            f"the rescaled approach over {app_w:.3g} s holds {len(approach)} positions "
            f"(fewer than {st.fit_min_points})"
        )
    msd_df, edges, rules["msd_tau_edges_s"], slopes = _msd_with_slopes(pos, step, exp, notes)

    band = (profile_summary or {}).get("inertial_band")
    regime = regime_at_depth(depth0, band)
    if regime is None and not band:
        notes.warn("initial regime unknown: no inertial band from the velocity stage")

    summary: dict[str, Any] = {
        "position_step_s": step,
        "initial_window_s": init_w,
        "approach_window_s": app_w,
        "msd_tau_edges_s": edges,
        "window_rules": rules,
        "rise_points_needed": es.n_rise,
        "position_noise_mm": noise,
        "bed_reach_tol_mm": es.bed_reach_tol_mm,
        "n_positions": len(pos),
        "n_plateau_positions": n_plateau,
        "n_unreliable_positions": n_unreliable,
        "gaps": gaps_summary,
        **_end_summary(end, end_reason, float(traj["t_s"].iloc[0])),
        "plateau_found": plateau.found,
        "plateau_end_s": plateau_end,
        "plateau_duration_s": plateau_end - plateau.start_s,
        "plateau_z_mm": plateau.z_mm,
        "plateau_x_break_mm": plateau.x_break_mm,
        **_rise_summary(fit, reported_fit),
        **init,
        "initial_depth_ds": depth0 / d_s,
        "initial_regime": regime,
        "initial_I_s": _interp_I(depth0, profile),
        "msd": slopes,
        "low_confidence": notes.low_confidence,
        "stats_warnings": notes.warnings,
    }
    for w in notes.warnings:
        logger.warning("%s: %s", exp.name, w)
    return TrajectoryAnalysis(
        sanitize_json(summary), positions, msd_df, approach, notes.warnings, h_b_mm=h_b
    )


def _median_step(traj: pd.DataFrame) -> int:
    """Median frame spacing of a track (the tracking interval, in frames)."""
    f = traj["frame"].to_numpy(np.int64)
    return max(1, int(np.median(np.diff(f)))) if f.size > 1 else 1


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float | np.floating) else str(v)


def trajectory_summary(
    intruder_df: pd.DataFrame,
    lines: Lines | dict[str, Any],
    profile_summary: dict[str, Any] | None,
    exp: Experiment,
) -> dict[str, Any]:
    """The ``summary.json`` statistics of one trajectory (see :func:`analyse_trajectory`)."""
    return analyse_trajectory(intruder_df, lines, profile_summary, exp).summary
