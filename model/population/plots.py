"""Figures of the flume bed and of the population (PNG + PDF, written atomically).

- :func:`plot_flume_bed`: gdot, p and mu against depth, mean and spread over the runs, the depths
  filled by the fitted exponential shaded;
- :func:`plot_population_map`: phi^l(t, elevation);
- :func:`plot_population_zt`: the population's mean elevation and spread against time, the
  intruder model's z(t) from the same bed, and the repetitions (each, their mean and spread).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from flume.plots.style import new_figure, save_figure
from model.continuum.flume_bed import FlumeBed
from model.intruder.prediction import Prediction
from model.population.campaign import Repetition
from model.population.population import PopulationResult

__all__ = ["plot_flume_bed", "plot_population_map", "plot_population_zt"]


def _fit_spans(ax, table: pd.DataFrame, kind: str = "fit", color: str = "0.85") -> None:
    """Shade the depths of one ``source`` (``fit``: no run measured them; ``mixed``: some did),
    one band per contiguous run of such depths."""
    d = table["depth_mm"].to_numpy(float)
    fit = (table["source"] == kind).to_numpy()
    half = 0.5 * float(np.median(np.diff(d))) if d.size > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], fit.astype(int), [0]])))
    for k, (i, j) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axhspan(
            d[i] - half,
            d[j - 1] + half,
            color=color,
            lw=0,
            zorder=0,
            label=("filled by the fit" if kind == "fit" else "filled in some runs")
            if k == 0
            else None,
        )


def plot_flume_bed(bed: FlumeBed, path_without_suffix: str | Path) -> list[Path]:
    """gdot [1/s], p [Pa] and mu [-] against depth [mm]: mean, +- 1 std over the runs."""
    t = bed.table
    fig, axes = new_figure(1, 3, figsize=(9.0, 3.6), sharey=True)
    d = t["depth_mm"].to_numpy(float)
    specs = (
        ("shear_rate_1_s", "shear_rate_std_1_s", "shear rate gdot [1/s]", True),
        ("pressure_pa", "pressure_std_pa", "granular pressure p [Pa]", False),
        ("mu", "mu_std", "friction coefficient mu [-]", False),
    )
    for ax, (col, std, label, log) in zip(axes, specs):
        _fit_spans(ax, t)
        _fit_spans(ax, t, "mixed", "0.93")
        m, s = t[col].to_numpy(float), t[std].to_numpy(float)
        ok = d > 0 if log else np.ones(d.size, bool)
        ax.fill_betweenx(
            d[ok], np.clip(m - s, 1e-12, None)[ok], (m + s)[ok], color="C0", alpha=0.3, lw=0
        )
        ax.plot(m[ok], d[ok], color="C0", label=f"mean of {len(bed.runs)} run(s)")
        for rt in bed.run_tables if len(bed.run_tables) > 1 else ():
            ax.plot(rt[col][ok], rt["depth_mm"][ok], color="0.5", lw=0.6)
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(label)
    axes[0].set_ylabel("depth below the bed line [mm]")
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(
        f"flume bed: H = {bed.bed_height_mm:.3g} mm, d_l = {bed.d_l_mm:.3g} mm, "
        f"r = {bed.material.size_ratio:.3g}, slope {bed.slope:.3g}",
        fontsize=9,
    )
    return save_figure(fig, path_without_suffix)


def plot_population_map(res: PopulationResult, path_without_suffix: str | Path) -> list[Path]:
    """phi^l (share of large grains among the solids) against time [s] and elevation [mm]."""
    fig, ax = new_figure(figsize=(6.0, 3.4))
    t = res.t_s
    elev = -res.bed.z_tilde_to_depth(res.z_tilde)
    mesh = ax.pcolormesh(t, elev, res.phi_l.T, cmap="viridis", shading="nearest", rasterized=True)
    fig.colorbar(mesh, ax=ax, label="phi^l [-]")
    st = res.statistics_table()
    ax.plot(st["t_s"], st["elevation_mean_mm"], color="w", lw=1.0, label="mean")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("elevation above the bed line [mm]")
    ax.set_title(f"{res.solver}, {res.closure} ({res.constants} constants)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    return save_figure(fig, path_without_suffix)


def plot_population_zt(
    res: PopulationResult,
    path_without_suffix: str | Path,
    *,
    intruder: Prediction | None = None,
    repetitions: Sequence[Repetition] = (),
    repetition_mean: pd.DataFrame | None = None,
    align: str | None = None,
) -> list[Path]:
    """Elevation [mm] against time [s]: population mean +- std, intruder model, repetitions."""
    fig, ax = new_figure(figsize=(6.4, 4.0))
    st = res.statistics_table()
    t, m, s = st["t_s"], st["elevation_mean_mm"], st["elevation_std_mm"]
    ax.fill_between(t, m - s, m + s, color="C0", alpha=0.25, lw=0)
    ax.plot(t, m, color="C0", label=f"population mean +- std ({res.solver})")
    for i, r in enumerate(repetitions):
        ax.plot(r.t_s, r.elevation_mm, color="0.6", lw=0.7, label="repetitions" if i == 0 else None)
    if repetition_mean is not None:
        rm = repetition_mean
        ax.fill_between(
            rm["t_s"],
            rm["elevation_mean_mm"] - rm["elevation_std_mm"],
            rm["elevation_mean_mm"] + rm["elevation_std_mm"],
            color="C3",
            alpha=0.2,
            lw=0,
        )
        ax.plot(rm["t_s"], rm["elevation_mean_mm"], color="C3", label="repetitions' mean +- std")
    if intruder is not None:
        tr = intruder.trajectory
        ax.plot(
            tr["t_s"], -tr["depth_mm"], color="k", ls="--", label="intruder model (its constants)"
        )
    ax.axhline(0.0, color="0.3", lw=0.8)
    tol = res.summary.get("reach_tol_mm")
    if tol:
        ax.axhline(-tol, color="0.3", lw=0.5, ls=":")
    origin = {"plateau-end": "end of the plateau", "release": "release"}.get(align or "")
    ax.set_xlabel(f"time since the {origin} [s]" if origin else "time [s]")
    ax.set_ylabel("elevation above the bed line [mm]")
    ax.set_title(f"{res.closure} ({res.constants} constants)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    return save_figure(fig, path_without_suffix)
