"""Figures of the track stage: detection overlays and the intruder trajectory (thesis IV.5, IV.6).

The overlays are raster images of the frame itself (the fitted circles drawn on its pixels), so
they are drawn with OpenCV straight into a PNG: tens of milliseconds where a matplotlib figure
of the same crop took 0.1-0.25 s (and 3 s for a whole frame of 300 beads with their ids). The
trajectory is a matplotlib figure (PNG and PDF) of at most :data:`MAX_POINTS` points per curve.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from flume.rundir import atomic_write

__all__ = ["MAX_POINTS", "plot_overlay", "plot_trajectory"]

#: largest number of points a trajectory curve is drawn with (a longer recording is decimated:
#: an hour at 260 frames/s is 936,000 positions, far beyond the ~2,000 px of a figure)
MAX_POINTS = 4000

# BGR colours of the overlays (those of the figure captions)
_RELIABLE = (0, 255, 0)
_UNRELIABLE = (0, 0, 255)
_INTRUDER = (255, 191, 0)
_ID = (0, 255, 255)


def plot_overlay(
    frame: np.ndarray,
    detections: pd.DataFrame,
    path_without_suffix: str | Path,
    *,
    roi_offset: tuple[int, int] = (0, 0),
    intruder: pd.DataFrame | None = None,
    title: str = "",
    crop_px: float | None = None,
) -> list[Path]:
    """A frame with its detections drawn: fitted circles (green reliable, red unreliable), the
    intruder in blue, particle ids; written as ``<path>.png``.

    Parameters
    ----------
    frame : (H, W) ndarray
        The grey frame (cropped to the ROI).
    detections : DataFrame
        ``x_px, y_px, diameter_px`` (full-frame px), optional ``reliable`` and ``particle``.
    roi_offset : (int, int)
        (x0, y0) of the ROI, subtracted to draw full-frame coordinates on the cropped frame.
    intruder : DataFrame, optional
        The intruder's row(s) in this frame.
    title : str
        Written in a band above the image, with the counts and the pixel window shown.
    crop_px : float, optional
        Draw only the square of half side ``crop_px`` [px] around the intruder (when it is in
        the frame): what the report needs to judge the fit, at a fraction of the size and time
        of the whole frame.

    Returns
    -------
    list of Path
        The file written.
    """
    H, W = frame.shape
    x0, y0 = roi_offset
    xa, ya, xb, yb = 0, 0, W, H
    if crop_px is not None and intruder is not None and len(intruder):
        cx, cy = float(intruder["x_px"].iloc[0]) - x0, float(intruder["y_px"].iloc[0]) - y0
        xa, xb = max(0, int(cx - crop_px)), min(W, int(cx + crop_px) + 1)
        ya, yb = max(0, int(cy - crop_px)), min(H, int(cy + crop_px) + 1)
        detections = detections[
            (detections["x_px"] - x0).between(xa - crop_px, xb + crop_px)
            & (detections["y_px"] - y0).between(ya - crop_px, yb + crop_px)
        ]
    w, h = xb - xa, yb - ya
    # pixels enlarged (nearest) so that a crop is ~600 px wide and a fit is judged against them;
    # a whole frame stays at its own size
    scale = int(np.clip(600 // max(w, h, 1), 1, 4))
    img = cv2.resize(
        np.ascontiguousarray(frame[ya:yb, xa:xb]),
        (w * scale, h * scale),
        interpolation=cv2.INTER_NEAREST,
    )
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    SHIFT = 4  # sub-pixel drawing: coordinates in 1/16 px

    def pt(x: float, y: float) -> tuple[int, int]:
        # pixel i of the crop covers [i - 0.5, i + 0.5]: its centre is at (i + 0.5) s - 0.5
        u = ((x - x0 - xa) + 0.5) * scale - 0.5
        v = ((y - y0 - ya) + 0.5) * scale - 0.5
        return round(u * (1 << SHIFT)), round(v * (1 << SHIFT))

    def circle(x: float, y: float, d: float, colour, thick: int) -> None:
        r = round(0.5 * d * scale * (1 << SHIFT))
        cv2.circle(img, pt(x, y), r, colour, thick, cv2.LINE_AA, SHIFT)

    rel = detections["reliable"].astype(bool).to_numpy() if "reliable" in detections else None
    ids = detections["particle"].to_numpy() if "particle" in detections else None
    xs, ys = detections["x_px"].to_numpy(float), detections["y_px"].to_numpy(float)
    ds = detections["diameter_px"].to_numpy(float)
    for k in range(len(detections)):
        colour = _RELIABLE if rel is None or rel[k] else _UNRELIABLE
        circle(xs[k], ys[k], ds[k], colour, 1)
        c = tuple(v >> SHIFT for v in pt(xs[k], ys[k]))
        cv2.drawMarker(img, c, colour, cv2.MARKER_CROSS, 3 + 2 * scale, 1)
        if ids is not None and len(detections) <= 400:
            cv2.putText(img, str(ids[k]), (c[0] - 4, c[1] - 4), cv2.FONT_HERSHEY_PLAIN, 0.6, _ID, 1)
    if intruder is not None:
        for r in intruder.itertuples():
            circle(r.x_px, r.y_px, r.diameter_px, _INTRUDER, 2)
    n_bad = int((~rel).sum()) if rel is not None else 0
    lines = [
        title,
        f"{len(detections)} detections, {n_bad} unreliable (red)",
        f"ROI columns {xa}-{xb - 1}, rows {ya}-{yb - 1} px" + (f", x{scale}" if scale > 1 else ""),
    ]
    band = np.full((16 * len(lines) + 6, img.shape[1], 3), 255, np.uint8)
    for i, text in enumerate(lines):
        cv2.putText(band, text, (4, 16 * i + 15), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
    ok, png = cv2.imencode(".png", np.vstack([band, img]))
    if not ok:  # pragma: no cover - OpenCV encodes any 8-bit BGR image
        raise OSError(f"OpenCV could not encode the overlay {path_without_suffix}")
    target = Path(path_without_suffix)
    target = target.with_name(target.name + ".png")
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(target, "wb") as fh:
        fh.write(png.tobytes())
    return [target]


def _decimated(fr: np.ndarray, n: int, max_points: int) -> np.ndarray:
    """Indices of at most about ``max_points`` rows of ``n``: every k-th, plus the last one."""
    if n <= max_points:
        return np.arange(n)
    k = -(-n // max_points)
    return np.unique(np.r_[np.arange(0, n, k), n - 1])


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
    apart. Unreliable centres are drawn as red dots. A trajectory longer than
    :data:`MAX_POINTS` positions is drawn through every k-th one (a gap between two of them
    still breaks the line); the bed line is the median over every position.
    """
    from flume.plots.style import new_figure, save_figure  # lazy: matplotlib, for this figure

    df = intruder.sort_values("frame")
    fr_all = df["frame"].to_numpy()
    step_all = np.median(np.diff(fr_all)) if len(fr_all) > 1 else 1
    gap_all = np.r_[False, np.diff(fr_all) > 5 * step_all]
    keep = _decimated(fr_all, len(df), MAX_POINTS)
    # a gap anywhere between two kept rows breaks the line there
    n_gaps = np.cumsum(gap_all)[keep]
    brk = np.r_[False, np.diff(n_gaps) > 0] if len(keep) else np.zeros(0, bool)
    full = df
    df = df.iloc[keep]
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
    if "depth_mm" in full and np.isfinite(full["depth_mm"]).any():
        hb = float(np.nanmedian(full["z_mm"] + full["depth_mm"]))
        for a in (a1, a2):
            a.axhline(hb, color="tab:green", ls="--", lw=0.8, label="bed line")
    fig.suptitle(title)
    # the track stage's check of the tracking, drawn in a fraction of a second: PNG only, at
    # 120 dpi (1,200 px wide, the report's width), margins set by hand (a tight bounding box
    # draws the figure once more); the print versions of these curves are the stats stage's
    # stats_z_t and stats_z_x, PNG and PDF
    fig.subplots_adjust(left=0.07, right=0.985, bottom=0.13, top=0.88, wspace=0.25)
    return save_figure(fig, path_without_suffix, ("png",), dpi=120, tight=False)
