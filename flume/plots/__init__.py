"""Figures by subject (matplotlib, Agg backend; OpenCV for the track overlays), and the one
registry of figures and captions.

Each module holds the figures of one subject (``lines``, ``tracking``, ``profile``,
``statistics``, ``campaign``; the model's figures are drawn by :mod:`model`); every figure is
written as PNG, and as PDF too where it is meant for print (the track stage's overlays and its
trajectory check are PNG only), under a file stem listed in :data:`FIGURES`, which the report
(:mod:`flume.report`) takes its captions and its order from.
"""

from __future__ import annotations

import re

__all__ = ["FIGURES", "caption", "figure_stems"]

#: figure file stem (``figures/<stem>.png`` and ``.pdf``) -> (stage that writes it, caption), in
#: report order. ``track_overlay`` figures carry the frame number: ``track_overlay_000123``.
FIGURES: dict[str, tuple[str, str]] = {
    "lines_overlay": (
        "lines",
        "Time-averaged image of the ROI with the mean water line (blue) and bed line (green) "
        "(thesis fig. IV.4)",
    ),
    "track_overlay": (
        "track",
        "Frame with the fitted opaque-bead circles (green reliable, red unreliable) and the "
        "intruder (blue)",
    ),
    "trajectory": (
        "track",
        "Intruder centre: z(t) with the ±2σ detection envelope (thesis fig. IV.5) and z(x) "
        "(fig. IV.6); unreliable centres in red",
    ),
    "velocity_profile": (
        "velocity",
        "Granular velocity u against the depth below the bed line (log axis), per frame gap, "
        "with the exponential fit and the PTV check when available",
    ),
    "velocity_roi": (
        "velocity",
        "Mean image with the water and bed lines and the velocity profile laid over it "
        "(thesis fig. IV.4)",
    ),
    "stats_z_t": ("stats", "Elevation of the intruder centre against time (thesis fig. IV.5)"),
    "stats_z_x": (
        "stats",
        "Trajectory z(x) with the plateau and the fitted slope (thesis fig. IV.6)",
    ),
    "stats_approach": (
        "stats",
        "Rescaled approach z(t_end) - z(t) over the last seconds (thesis fig. IV.7)",
    ),
    "stats_msd": ("stats", "Vertical mean-square displacement with its log-log slopes"),
    "campaign_z_t": (
        "campaign",
        "Elevation of the intruder centre against time, per configuration; detection "
        "envelope on the first repetition, I_s = 0.01-0.001 band (thesis fig. IV.5)",
    ),
    "campaign_z_x": (
        "campaign",
        "Trajectories z - z0 against x - x0 with the mean slope per Shields level "
        "(thesis fig. IV.6)",
    ),
    "campaign_approach": (
        "campaign",
        "Rescaled approach z(t_end) - z(t) over the last seconds (thesis fig. IV.7)",
    ),
    "campaign_t_end": (
        "campaign",
        "Mean t_end against the size ratio, min-max bars, repetitions in the "
        "initial-depth window (thesis fig. IV.8)",
    ),
    "campaign_slope": (
        "campaign",
        "Mean slope tan(alpha) against the size ratio, min-max bars (thesis fig. IV.9)",
    ),
    "campaign_linear": (
        "campaign",
        "All linear trajectories from the end of their plateau, with the mean slope "
        "and its standard deviation (thesis fig. IV.10)",
    ),
    "campaign_msd": ("campaign", "Vertical mean-square displacement of every repetition"),
    # written by ``python -m model predict|fit`` into RUN/model/figures/ (or a campaign's model/)
    "model_z_x": (
        "model",
        "Model trajectory z(x) against the measured one, with the mean measured slope drawn "
        "from the start of the fitted rise (thesis figs. IV.13, IV.15)",
    ),
    "model_z_t": (
        "model",
        "Model elevation z(t) against the measured one, time from the start (thesis fig. IV.14)",
    ),
    "fit_z_x": ("model", "Trajectories z(x) of the model with the fitted beta, per repetition"),
    "fit_z_t": ("model", "Elevations z(t) of the model with the fitted beta, per repetition"),
}

_NUMBERED = re.compile(r"^(?P<stem>.+)_(?P<n>\d+)$")


def figure_stems(*stages: str) -> list[str]:
    """The registered stems of the figures the given stages write (every stage if none given)."""
    return [k for k, (stage, _) in FIGURES.items() if not stages or stage in stages]


def caption(stem: str) -> str | None:
    """The caption of the figure file ``stem`` (``track_overlay_000123`` adds its frame), or None
    for a figure that is not registered."""
    if stem in FIGURES:
        return FIGURES[stem][1]
    m = _NUMBERED.match(stem)
    if m and m["stem"] in FIGURES:
        return f"{FIGURES[m['stem']][1]}; frame {int(m['n'])}"
    return None
