"""Figures of the track stage: detection overlays and the intruder trajectory (thesis IV.5, IV.6)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.patches import Circle

from flume.plots.style import new_figure, save_figure

__all__ = ["plot_overlay", "plot_trajectory"]


def plot_overlay(
    frame: np.ndarray,
    detections: pd.DataFrame,
    path_without_suffix: str | Path,
    *,
    roi_offset: tuple[int, int] = (0, 0),
    intruder: pd.DataFrame | None = None,
    title: str = "",
) -> list[Path]:
    """A frame with its detections drawn: fitted circles (green reliable, red unreliable), the
    intruder in blue, particle ids.

    Parameters
    ----------
    frame : (H, W) ndarray
        The grey frame (cropped to the ROI).
    detections : DataFrame
        ``x_px, y_px, diameter_px`` (full-frame px), optional ``reliable`` and ``particle``.
    roi_offset : (int, int)
        (x0, y0) of the ROI, subtracted to draw full-frame coordinates on the cropped frame.
    """
    H, W = frame.shape
    fig, ax = new_figure(figsize=(min(14.0, 2 + W / 90), min(9.0, 1 + H / 90)))
    ax.imshow(frame, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    x0, y0 = roi_offset
    lw = 0.6
    for r in detections.itertuples():
        rel = getattr(r, "reliable", True)
        c = "lime" if rel else "red"
        ax.add_patch(Circle((r.x_px - x0, r.y_px - y0), r.diameter_px / 2, fill=False, ec=c, lw=lw))
        ax.plot(r.x_px - x0, r.y_px - y0, "+", color=c, ms=3, mew=lw)
        if hasattr(r, "particle") and len(detections) <= 400:
            ax.text(
                r.x_px - x0,
                r.y_px - y0 - 3,
                str(r.particle),
                color="yellow",
                fontsize=3,
                ha="center",
                va="bottom",
            )
    if intruder is not None:
        for r in intruder.itertuples():
            ax.add_patch(
                Circle(
                    (r.x_px - x0, r.y_px - y0),
                    r.diameter_px / 2,
                    fill=False,
                    ec="deepskyblue",
                    lw=1.2,
                )
            )
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(H - 0.5, -0.5)
    ax.set_xlabel("column [px] (ROI)")
    ax.set_ylabel("row [px] (ROI)")
    n_bad = int((~detections["reliable"].astype(bool)).sum()) if "reliable" in detections else 0
    ax.set_title(f"{title}  ({len(detections)} detections, {n_bad} unreliable in red)")
    # a raster overlay: PNG only (a PDF would embed the same bitmap, ten times slower to write)
    return save_figure(fig, path_without_suffix, formats=("png",))


def plot_trajectory(
    intruder: pd.DataFrame,
    path_without_suffix: str | Path,
    *,
    mm_per_px: float,
    title: str = "",
) -> list[Path]:
    """z(t) with the detection-uncertainty envelope (thesis fig. IV.5) and z(x) (fig. IV.6).

    The envelope is z +- 2 sigma (sigma_px converted to mm). Gaps (frames without a detection)
    are left as gaps: the line is broken where consecutive detections are more than 5 strides
    apart. Unreliable centres are drawn as red dots.
    """
    df = intruder.sort_values("frame")
    fig, (a1, a2) = new_figure(1, 2, figsize=(10.0, 4.0))
    t = df["t_s"].to_numpy()
    z = df["z_mm"].to_numpy()
    x = df["x_mm"].to_numpy()
    ylab = "z [mm] (up)"
    if not np.isfinite(z).any():  # no calibration origin: show the image row, upward
        z = -df["y_px"].to_numpy() * mm_per_px
        ylab = "-row x scale [mm] (no z origin)"
    if not np.isfinite(t).any():
        t = df["frame"].to_numpy().astype(float)
    s = 2 * df["sigma_px"].to_numpy() * mm_per_px
    fr = df["frame"].to_numpy()
    step = np.median(np.diff(fr)) if len(fr) > 1 else 1
    brk = np.r_[False, np.diff(fr) > 5 * step]
    zb = np.where(brk, np.nan, z)
    a1.fill_between(t, z - s, z + s, color="tab:green", alpha=0.3, lw=0, label="±2σ detection")
    a1.plot(t, zb, color="k", lw=0.8, label="intruder centre")
    bad = ~df["reliable"].astype(bool).to_numpy() if "reliable" in df else np.zeros(len(df), bool)
    if bad.any():
        a1.plot(t[bad], z[bad], ".", color="red", ms=2, label="unreliable")
        a2.plot(x[bad], z[bad], ".", color="red", ms=2)
    a1.set_xlabel("t [s]")
    a1.set_ylabel(ylab)
    a1.legend(loc="best")
    a2.plot(x, zb, color="k", lw=0.8)
    if len(x):
        a2.plot(x[0], z[0], "o", color="tab:blue", ms=4, label="start")
        a2.legend(loc="best")
    a2.set_xlabel("x [mm] (downstream)")
    a2.set_ylabel(ylab)
    if "depth_mm" in df and np.isfinite(df["depth_mm"]).any():
        hb = float(np.nanmedian(df["z_mm"] + df["depth_mm"]))
        for a in (a1, a2):
            a.axhline(hb, color="tab:green", ls="--", lw=0.8, label="bed line")
    fig.suptitle(title)
    return save_figure(fig, path_without_suffix)
