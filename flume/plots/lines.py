"""Overlay of the mean water line and bed line on the time-averaged image (thesis figure IV.4)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from flume.plots.style import new_figure, save_figure

__all__ = ["plot_lines_overlay"]


def plot_lines_overlay(
    mean_img: np.ndarray, lines: dict[str, Any], path_without_suffix: str | Path, *, exp=None
) -> list[Path]:
    """Mean image of the ROI with the average water line (blue) and bed line (green).

    Parameters
    ----------
    mean_img : (M, N) ndarray
        Time-averaged grey image of the ROI.
    lines : dict
        The content of ``lines.json`` (full-frame rows and columns).
    path_without_suffix : str or Path
        Output path without suffix (PNG and PDF are written).
    exp : Experiment, optional
        For the title and the millimetre scale.

    Returns
    -------
    list of Path
        The files written.
    """
    x0, y0 = lines["roi"][0], lines["roi"][1]
    h, w = mean_img.shape
    aspect = h / w
    fig, ax = new_figure(figsize=(7.0, max(2.5, 7.0 * aspect + 1.2)), layout="constrained")
    ax.imshow(
        mean_img,
        cmap="gray",
        vmin=0,
        vmax=255,
        extent=(x0 - 0.5, x0 + w - 0.5, y0 + h - 0.5, y0 - 0.5),
        interpolation="nearest",
    )
    cols = np.asarray(lines["columns"], dtype=float)
    for key, colour, name in (
        ("water_line", "tab:blue", "water line"),
        ("bed_line", "tab:green", "bed line"),
    ):
        ln = lines[key]
        rows = np.asarray(ln["rows"], dtype=float)
        ax.plot(
            cols,
            rows,
            color=colour,
            lw=1.0,
            label=f"{name}: row {ln['row_mean']:.1f}, z = {ln['z_mm_mean']:.2f} mm "
            f"(grey {ln['grey_level']:.0f})",
        )
        ax.axhline(ln["row_mean"], color=colour, lw=0.6, ls="--")
    title = f"h_w = {lines['h_w_mm']:.2f} mm"
    if np.isfinite(lines.get("h_w_std_mm") or np.nan):
        title += f" (std {lines['h_w_std_mm']:.2f} mm)"
    if exp is not None:
        title = f"{exp.name}: {title}"
    ax.set_title(title)
    ax.set_xlabel("x [px]")
    ax.set_ylabel("y [px]")
    fig.legend(loc="outside lower center", ncol=1)
    ax.spines[["top", "right"]].set_visible(True)
    return save_figure(fig, path_without_suffix)
