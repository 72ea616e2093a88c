"""Figures of the granular velocity profile: semilog u(depth) and the ROI view of thesis figure IV.4."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from flume.plots.style import new_figure, save_figure

__all__ = ["plot_profile", "plot_roi_profile"]


def plot_profile(
    profile: pd.DataFrame,
    *,
    fit=None,
    per_gap: pd.DataFrame | None = None,
    truth: pd.DataFrame | None = None,
    extra: dict[str, pd.DataFrame] | None = None,
    ptv: pd.DataFrame | None = None,
    ax=None,
    save_to: str | Path | None = None,
):
    """Semilog velocity profile: u [m/s] (log axis) against depth below the bed line [mm].

    Parameters
    ----------
    profile : DataFrame
        ``depth_mm, u_m_s`` (``gap_frames`` colours the points when several gaps were used).
    fit : ExponentialFit, optional
        Drawn as a dashed line over its depth range.
    per_gap : DataFrame, optional
        :func:`flume.velocity.profile.gap_profiles` output; each gap drawn as a thin line.
    truth : DataFrame, optional
        ``depth_mm, u_m_s`` of the exact profile (synthetic recordings).
    extra : dict of str to DataFrame, optional
        More labelled profiles (``depth_mm, u_m_s``) drawn as lines.
    ptv : DataFrame, optional
        :func:`flume.velocity.ptv.ptv_profile` of the tracked opaque beads, drawn as points with their
        standard error.
    ax : matplotlib Axes, optional
    save_to : path without suffix, optional
        Save PNG and PDF there (the figure is then closed).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is None:
        fig, ax = new_figure(figsize=(4.5, 5.0))
    else:
        fig = ax.figure
    if per_gap is not None and len(per_gap):
        h_b = (profile["z_mm"] + profile["depth_mm"]).iloc[0]  # depth = h_b - z, as the profile
        for g, sub in per_gap.groupby("gap_frames"):
            d = h_b - sub["z_mm"]
            u = sub["u_m_s"].where(sub["u_m_s"] > 0)
            ax.plot(u, d, lw=0.6, alpha=0.5, label=f"gap {g}")
    for label, df in (extra or {}).items():
        ax.plot(df["u_m_s"].where(df["u_m_s"] > 0), df["depth_mm"], lw=1.2, label=label)
    if truth is not None:
        ax.plot(truth["u_m_s"], truth["depth_mm"], "k-", lw=1.0, label="truth")
    ok = np.isfinite(profile["u_m_s"]) & (profile["u_m_s"] > 0)
    ax.plot(profile.loc[ok, "u_m_s"], profile.loc[ok, "depth_mm"], "r+", ms=4, label="optical flow")
    if ptv is not None and len(ptv):
        p = ptv[ptv["u_m_s"] > 0]
        ax.errorbar(
            p["u_m_s"],
            p["depth_mm"],
            xerr=np.minimum(p["u_sem_m_s"], 0.99 * p["u_m_s"]),
            fmt="o",
            ms=3.5,
            mfc="none",
            color="tab:blue",
            lw=0.8,
            label="PTV, opaque beads",
        )
    if fit is not None:
        d = np.linspace(*fit.depth_range_mm, 50)
        ax.plot(fit.u_m_s(d), d, "k--", lw=1.0, label=f"fit, λ = {fit.lambda_mm:.2f} mm")
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.axhline(0.0, color="g", lw=0.8)
    ax.set_xlabel("streamwise grain velocity u [m/s]")
    ax.set_ylabel("depth below the bed line h_b - z [mm]")
    ax.legend(loc="lower left")
    if save_to is not None:
        save_figure(fig, save_to)
    return fig


def plot_roi_profile(
    mean_image: np.ndarray,
    profile: pd.DataFrame,
    calibration,
    *,
    roi_offset: tuple[int, int] = (0, 0),
    bed_row_px: float | None = None,
    water_row_px: float | None = None,
    fit=None,
    save_to: str | Path | None = None,
):
    """Thesis figure IV.4: the mean image, the mean water (blue) and bed (green) lines and the
    velocity profile (red crosses) on a logarithmic velocity axis laid over the image.

    Parameters
    ----------
    mean_image : (H, W) ndarray
        Mean of the (cropped) frames.
    profile : DataFrame
        ``z_mm, u_m_s``.
    calibration : Calibration
        To place z on the image rows.
    roi_offset : (x0, y0)
        Offset of the cropped image in the full frame [px].
    bed_row_px, water_row_px : float, optional
        Mean line rows (full frame) [px].
    fit : ExponentialFit, optional
        Drawn as a dashed line.
    save_to : path without suffix, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    h, w = mean_image.shape
    x0, y0 = roi_offset
    fig, ax = new_figure(figsize=(8.0, 8.0 * h / w + 0.8))
    ax.imshow(
        mean_image,
        cmap="gray",
        extent=(x0 - 0.5, x0 + w - 0.5, y0 + h - 0.5, y0 - 0.5),
        aspect="auto",
    )
    if water_row_px is not None:
        ax.axhline(water_row_px, color="tab:blue", lw=1.2, label="water line")
    if bed_row_px is not None:
        ax.axhline(bed_row_px, color="tab:green", lw=1.2, label="bed line")
    ax.set_xlabel("x [px]")
    ax.set_ylabel("y [px]")
    ok = np.isfinite(profile["u_m_s"]) & (profile["u_m_s"] > 0)
    rows = calibration.row_of_z(profile["z_mm"].to_numpy(float))
    top = ax.twiny()
    top.plot(profile.loc[ok, "u_m_s"], rows[ok.to_numpy()], "r+", ms=4, label="u(z)")
    if fit is not None and bed_row_px is not None:
        d = np.linspace(*fit.depth_range_mm, 50)
        top.plot(fit.u_m_s(d), bed_row_px + d / calibration.mm_per_px, "k--", lw=1.0, label="fit")
    top.set_xscale("log")
    top.set_xlabel("u [m/s]")
    top.set_ylim(y0 + h - 0.5, y0 - 0.5)
    ax.set_ylim(y0 + h - 0.5, y0 - 0.5)
    handles = ax.get_legend_handles_labels()[0] + top.get_legend_handles_labels()[0]
    if handles:
        ax.legend(handles=handles, loc="lower left", frameon=True)
    if save_to is not None:
        save_figure(fig, save_to)
    return fig
