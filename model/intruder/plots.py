"""Figures of the model against experiments: z(x) (thesis IV.13, IV.15) and z(t) (IV.14)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from flume.plots.style import new_figure, save_figure
from model.intruder.prediction import Prediction

__all__ = ["plot_trajectory_zt", "plot_trajectory_zx"]


def plot_trajectory_zx(
    predictions: Sequence[tuple[str, Prediction]],
    measured: Sequence[tuple[str, pd.DataFrame]] = (),
    *,
    z_bed_mm: float | None = None,
    mean_slope: float | None = None,
    slope_origin_mm: tuple[float, float] | None = None,
    path_without_suffix: str | Path | None = None,
):
    """z(x): model trajectories, measured trajectories and the campaign's mean slope.

    Parameters
    ----------
    predictions : sequence of (label, Prediction)
    measured : sequence of (label, DataFrame with x_mm, z_mm)
    z_bed_mm : float, optional
        Bed-line elevation, drawn as a horizontal line.
    mean_slope : float, optional
        Campaign's mean slope tan(alpha), drawn through ``slope_origin_mm`` (x, z) [mm].
    path_without_suffix : path, optional
        Save as PNG + PDF there (and close the figure); otherwise return the figure.
    """
    fig, ax = new_figure()
    for i, (label, tr) in enumerate(measured):
        ax.plot(
            tr["x_mm"],
            tr["z_mm"],
            ".",
            ms=2,
            color="0.55",
            alpha=0.6,
            label=label if i < 6 else None,
        )
    for label, pred in predictions:
        t = pred.trajectory
        ax.plot(t["x_mm"], t["z_mm"], "-", lw=1.8, label=f"{label} (slope {pred.slope:.3g})")
    if mean_slope is not None and slope_origin_mm is not None and np.isfinite(mean_slope):
        x0, z0 = slope_origin_mm
        top = z_bed_mm if z_bed_mm is not None else z0 + 1.0
        x1 = x0 + (top - z0) / mean_slope if mean_slope > 0 else x0 + 1.0
        ax.plot(
            [x0, x1],
            [z0, z0 + mean_slope * (x1 - x0)],
            "k--",
            lw=1.2,
            label=f"mean measured slope {mean_slope:.3g}",
        )
    if z_bed_mm is not None:
        ax.axhline(z_bed_mm, color="0.3", lw=0.8, ls=":", label="bed line")
    ax.set_xlabel("x (mm, downstream)")
    ax.set_ylabel("z (mm)")
    ax.set_title("intruder trajectory z(x)")
    ax.legend(loc="best")
    if path_without_suffix is not None:
        return save_figure(fig, path_without_suffix)
    return fig


def plot_trajectory_zt(
    predictions: Sequence[tuple[str, Prediction]],
    measured: Sequence[tuple[str, pd.DataFrame]] = (),
    *,
    z_bed_mm: float | None = None,
    path_without_suffix: str | Path | None = None,
):
    """z(t) of the model and of the repetitions, time from each start.

    ``measured`` DataFrames hold t_s and z_mm; each is shifted so that its first row is t = 0.
    """
    fig, ax = new_figure()
    for i, (label, tr) in enumerate(measured):
        ax.plot(
            tr["t_s"] - tr["t_s"].iloc[0],
            tr["z_mm"],
            "-",
            lw=0.8,
            color="0.55",
            alpha=0.7,
            label=label if i < 6 else None,
        )
    for label, pred in predictions:
        t = pred.trajectory
        ax.plot(t["t_s"], t["z_mm"], "-", lw=1.8, label=f"{label} ({pred.duration_s:.3g} s)")
    if z_bed_mm is not None:
        ax.axhline(z_bed_mm, color="0.3", lw=0.8, ls=":", label="bed line")
    ax.set_xlabel("t from start (s)")
    ax.set_ylabel("z (mm)")
    ax.set_title("intruder elevation z(t)")
    ax.legend(loc="best")
    if path_without_suffix is not None:
        return save_figure(fig, path_without_suffix)
    return fig
