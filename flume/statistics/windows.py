"""The display step and the time windows of the statistics, derived from the trajectory.

The thesis analyses 100-1,600 s recordings at a display step of 0.5 s (IV.6) and uses fixed
windows (first 2 s for the initial depth, last 60 s for the approach, MSD lags of 0.5-50 s). On a
recording of a few seconds the same numbers leave a handful of positions and the fits silently go
wrong. Each window is therefore a setting whose default (``None``, i.e. key left out of the TOML)
is derived from the trajectory; a number given in ``[processing.stats]`` is used as it is. The
values used are written to ``summary.json`` (``position_step_s``, ``initial_window_s``,
``approach_window_s``, ``msd_tau_edges_s``, with ``window_rules``).

Display step (``position_step_s``, :func:`choose_display_step`)
    The slope fit needs ``n_rise`` positions on the rise (:func:`rise_points_needed`):

    * the hinge fit places the start of the rise to within about one display step, so the
      slope fit may take in one plateau position. On a straight rise of n evenly spaced
      positions, one extra position at the foot lowers the least-squares slope by exactly
      ``6 / ((n + 1)(n + 2))`` of itself; keeping that below ``tan_alpha_rel_tol`` (1 %)
      takes n >= 23;
    * the slope's standard error from the position noise sigma_z (estimated from the second
      differences of z at the frame rate, :func:`flume.statistics.time_series.position_noise_mm`) is
      ``sigma_z sqrt(12 / n) / L_x`` for n positions spread over a rise of streamwise length
      L_x, i.e. relative error ``sigma_z sqrt(12 / n) / dz_rise``; keeping it below
      ``tan_alpha_rel_tol`` takes ``n >= 12 (sigma_z / (tol * dz_rise))**2``;
    * and at least ``fit_min_points``.

    The step is then the thesis' ``max_position_step_s`` (0.5 s) unless that leaves fewer
    positions: first ``span / (2 n_rise)`` over the tracked span up to t_end (room for a
    plateau and a rise of ``n_rise`` positions each), then, once a first hinge fit has found the
    rise, ``rise duration / n_rise``. The step is a whole number of tracking intervals, never
    less than one. A recording whose rise is too short even at the frame rate is analysed at
    the frame rate and its slope is flagged (``low_confidence`` in :mod:`flume.statistics.analysis`).
``initial_window_s`` (:func:`initial_window`)
    The first ``min(2 s, half the plateau)`` of the track (the thesis' 2 s, but never into the
    rise); without a plateau, ``min(2 s, 10 % of the span)``.
``approach_window_s`` (:func:`approach_window`)
    ``min(60 s, twice the rise duration, the span to t_end)``: the rise and as long again before
    it, so the convexity that ends the plateau is shown (figure IV.7); without a rise,
    ``min(60 s, span)``.
``msd_tau_edges_s`` (:func:`msd_tau_edges`)
    Decades from the display step to the longest lag with enough independent displacements
    (:func:`flume.statistics.msd.auto_msd_tau_edges`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import pandas as pd

from flume.statistics.msd import auto_msd_tau_edges
from flume.statistics.plateau import Plateau, find_plateau
from flume.statistics.time_series import display_positions

if TYPE_CHECKING:  # pragma: no cover
    from flume.config import StatsSettings

__all__ = [
    "THESIS_APPROACH_WINDOW_S",
    "THESIS_INITIAL_WINDOW_S",
    "approach_window",
    "choose_display_step",
    "initial_window",
    "msd_tau_edges",
    "positions_and_plateau",
    "rise_points_needed",
]

#: the thesis' fixed windows (IV.6, IV.7.1), the upper bounds of the scaled defaults
THESIS_INITIAL_WINDOW_S = 2.0
THESIS_APPROACH_WINDOW_S = 60.0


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


def _whole_steps(step_s: float, dt_s: float) -> float:
    """``step_s`` rounded down to a whole number of tracking intervals, at least one."""
    return max(1, math.floor(step_s / dt_s + 1e-9)) * dt_s


def positions_and_plateau(
    upto: pd.DataFrame, step_s: float, min_rise_mm: float, min_points: int
) -> tuple[pd.DataFrame, Plateau]:
    """The display positions of ``upto`` at ``step_s`` and the plateau found on them."""
    pos = display_positions(upto, step_s)
    plateau = find_plateau(
        pos["t_s"].to_numpy(float),
        pos["x_mm"].to_numpy(float),
        pos["z_mm"].to_numpy(float),
        min_rise_mm=min_rise_mm,
        min_points=min_points,
    )
    return pos, plateau


def choose_display_step(
    upto: pd.DataFrame,
    t_end_s: float,
    st: StatsSettings,
    dt_s: float,
    min_rise_mm: float,
    noise_mm: float,
) -> tuple[float, pd.DataFrame, Plateau, int, str]:
    """The display step (see the module docstring), its positions, plateau, n_rise and rule.

    Parameters
    ----------
    upto : DataFrame
        Reliable tracked positions up to t_end (frame rate).
    t_end_s : float
        t_end (s).
    st : StatsSettings
        ``[processing.stats]``.
    dt_s : float
        Tracking interval (s).
    min_rise_mm : float
        Smallest rise accepted (mm).
    noise_mm : float
        Position noise in z (mm), nan if unknown.

    Returns
    -------
    (step_s, positions, plateau, n_rise, rule)
    """
    n_rise = rise_points_needed(st.tan_alpha_rel_tol, st.fit_min_points)
    if st.position_step_s is not None:
        step = max(1, round(st.position_step_s / dt_s)) * dt_s
        pos, plateau = positions_and_plateau(upto, step, min_rise_mm, st.fit_min_points)
        if plateau.found:
            n_rise = rise_points_needed(
                st.tan_alpha_rel_tol, st.fit_min_points, noise_mm=noise_mm, rise_mm=plateau.rise_mm
            )
        return step, pos, plateau, n_rise, "set in [processing.stats] position_step_s"
    span = float(upto["t_s"].iloc[-1] - upto["t_s"].iloc[0])
    step = _whole_steps(min(st.max_position_step_s, span / (2 * n_rise)), dt_s)
    rule = f"min({st.max_position_step_s:g} s, span {span:.4g} s / (2 x {n_rise}))"
    pos, plateau = positions_and_plateau(upto, step, min_rise_mm, st.fit_min_points)
    if not plateau.found and step > dt_s:
        # a rise much shorter than the plateau holds too few positions at this step to be found:
        # look again ten times finer before concluding there is none
        fine = _whole_steps(step / 10, dt_s)
        pos_f, plat_f = positions_and_plateau(upto, fine, min_rise_mm, st.fit_min_points)
        if plat_f.found:
            step, pos, plateau = fine, pos_f, plat_f
            rule += " / 10 (no rise found at the coarser step)"
    for _ in range(3):  # refine on the rise found; again if the rise moved or has gaps
        if not plateau.found:
            break
        n_rise = rise_points_needed(
            st.tan_alpha_rel_tol, st.fit_min_points, noise_mm=noise_mm, rise_mm=plateau.rise_mm
        )
        t_rise = t_end_s - plateau.end_s
        n_have = int((pos["t_s"] >= plateau.end_s).sum())
        if n_have >= n_rise:
            break
        # display steps without a tracked frame hold no position: scale by the positions found
        new = _whole_steps(min(t_rise / n_rise, step * max(n_have, 1) / n_rise), dt_s)
        if new >= step - 1e-12:
            break
        step = new
        rule = f"rise {t_rise:.4g} s / {n_rise} positions"
        pos, plateau = positions_and_plateau(upto, step, min_rise_mm, st.fit_min_points)
    return step, pos, plateau, n_rise, rule


def initial_window(
    st: StatsSettings, plateau: Plateau, t0_s: float, span_s: float, dt_s: float
) -> tuple[float, str]:
    """``initial_window_s`` (s) and its rule: set, or from the plateau or the span (module docstring).

    ``t0_s`` is the first reliable tracked time, ``span_s`` the reliable span to t_end and ``dt_s``
    the tracking interval; a derived window holds at least ``fit_min_points`` frame intervals.
    """
    if st.initial_window_s is not None:
        return st.initial_window_s, "set in [processing.stats] initial_window_s"
    if plateau.found and plateau.end_s > t0_s:
        window = min(THESIS_INITIAL_WINDOW_S, 0.5 * (plateau.end_s - t0_s))
        rule = f"min({THESIS_INITIAL_WINDOW_S:g} s, half the plateau)"
    else:
        window = min(THESIS_INITIAL_WINDOW_S, 0.1 * span_s)
        rule = f"min({THESIS_INITIAL_WINDOW_S:g} s, 10 % of the span)"
    return max(window, (st.fit_min_points - 1) * dt_s), rule


def approach_window(
    st: StatsSettings, plateau: Plateau, t_end_s: float, t0_s: float, span_s: float
) -> tuple[float, str]:
    """``approach_window_s`` (s) and its rule: set, or twice the rise, or the span."""
    if st.approach_window_s is not None:
        return st.approach_window_s, "set in [processing.stats] approach_window_s"
    if plateau.found:
        window = min(THESIS_APPROACH_WINDOW_S, 2 * (t_end_s - plateau.end_s), t_end_s - t0_s)
        return window, f"min({THESIS_APPROACH_WINDOW_S:g} s, twice the rise, the span to t_end)"
    return min(THESIS_APPROACH_WINDOW_S, span_s), f"min({THESIS_APPROACH_WINDOW_S:g} s, the span)"


def msd_tau_edges(st: StatsSettings, step_s: float, span_s: float) -> tuple[list[float], str]:
    """``msd_tau_edges_s`` (s) and their rule: set, or decades over the display-position span."""
    if st.msd_tau_edges_s is not None:
        return list(st.msd_tau_edges_s), "set in [processing.stats] msd_tau_edges_s"
    return (
        auto_msd_tau_edges(step_s, span_s, st.msd_min_independent),
        f"decades from the step to span / {st.msd_min_independent:g} independent displacements",
    )
