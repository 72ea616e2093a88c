"""Figures of one trajectory (thesis figures IV.5-IV.7 and the MSD, for one repetition).

Axis-level helpers (``draw_*``) take an :class:`~matplotlib.axes.Axes` so that the campaign figures
(:mod:`flume.plots.campaign`) draw the same curves for many repetitions.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from flume.plots.style import new_figure, save_figure

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

    from flume.config import Experiment
    from flume.statistics.analysis import TrajectoryAnalysis

__all__ = [
    "draw_approach",
    "draw_inertial_band",
    "draw_msd",
    "draw_z_t",
    "draw_z_x",
    "run_figures",
]

BAND_COLOUR = "tab:red"
ENVELOPE_COLOUR = "tab:green"


def draw_inertial_band(
    ax: Axes, inertial_band: dict[str, Any] | None, *, label: bool = True
) -> None:
    """Shade the quasi-static / liquid transition (I_s = 0.01 to 0.001) in z - h_b (mm)."""
    if not inertial_band:
        return
    d1 = inertial_band.get("depth_I_s_0p01_mm")
    d2 = inertial_band.get("depth_I_s_0p001_mm")
    if d1 is None or d2 is None:
        return
    ax.axhspan(
        -d2,
        -d1,
        color=BAND_COLOUR,
        alpha=0.15,
        lw=0,
        label="$10^{-3} < I_s < 10^{-2}$" if label else None,
    )


def draw_z_t(
    ax: Axes,
    t_s,
    z_rel_mm,
    *,
    sigma_mm=None,
    colour=None,
    label=None,
    t_end_s: float | None = None,
    lw: float = 1.0,
) -> None:
    """z - h_b (mm) against t (s), optionally with the detection envelope +- sigma (mm)."""
    t_s = np.asarray(t_s, float)
    z_rel_mm = np.asarray(z_rel_mm, float)
    line = ax.plot(t_s, z_rel_mm, color=colour, lw=lw, label=label)[0]
    if sigma_mm is not None:
        s = np.asarray(sigma_mm, float)
        if np.isfinite(s).any():
            ax.fill_between(
                t_s,
                z_rel_mm - s,
                z_rel_mm + s,
                color=ENVELOPE_COLOUR,
                alpha=0.35,
                lw=0,
                label="detection envelope",
            )
    if t_end_s is not None and np.isfinite(t_end_s):
        ax.plot([t_end_s], [np.interp(t_end_s, t_s, z_rel_mm)], "o", ms=3, color=line.get_color())


def draw_z_x(ax: Axes, dx_mm, dz_mm, *, colour=None, label=None, marker: str = ".") -> None:
    """z - z0 against x - x0 (mm)."""
    ax.plot(dx_mm, dz_mm, marker=marker, ms=2.5, lw=0.6, color=colour, label=label)


def draw_approach(ax: Axes, t_rel_s, dz_mm, *, colour=None, label=None) -> None:
    """z(t_end) - z(t) (mm, log scale) against t - t_end (s); non-positive values are omitted."""
    t_rel_s = np.asarray(t_rel_s, float)
    gap = -np.asarray(dz_mm, float)
    ok = gap > 0
    ax.semilogy(t_rel_s[ok], gap[ok], marker=".", ms=2.5, lw=0.8, color=colour, label=label)


def draw_msd(ax: Axes, tau_s, msd_mm2, *, colour=None, label=None) -> None:
    """MSD (mm^2) against tau (s), log-log."""
    tau_s = np.asarray(tau_s, float)
    m = np.asarray(msd_mm2, float)
    ok = np.isfinite(m) & (m > 0)
    ax.loglog(tau_s[ok], m[ok], lw=1.0, color=colour, label=label)


def _reference_slopes(ax: Axes, tau_s, msd_mm2) -> None:
    """Dotted guides of slope 1 (diffusive) and 2 (ballistic) through the first point."""
    tau_s = np.asarray(tau_s, float)
    m = np.asarray(msd_mm2, float)
    ok = np.isfinite(m) & (m > 0)
    if ok.sum() < 2:
        return
    t0, m0 = tau_s[ok][0], m[ok][0]
    tt = np.geomspace(t0, tau_s[ok][-1], 20)
    ax.loglog(tt, m0 * (tt / t0), "k:", lw=0.8, label=r"$\propto\tau$")
    ax.loglog(tt, m0 * (tt / t0) ** 2, "k--", lw=0.8, label=r"$\propto\tau^2$")


def _add_ds_axis(ax: Axes, d_s_mm: float, label: str = r"$(z - h_b)/d_s$") -> None:
    sec = ax.secondary_yaxis("right", functions=(lambda v: v / d_s_mm, lambda v: v * d_s_mm))
    sec.set_ylabel(label)


def run_figures(
    figures_dir: Path,
    intruder: pd.DataFrame,
    an: TrajectoryAnalysis,
    summary: dict[str, Any],
    exp: Experiment,
    *,
    numbers: dict[str, Any] | None = None,
) -> list[Path]:
    """Write the per-run statistics figures (``stats_*`` of :data:`flume.plots.FIGURES`) into
    ``figures_dir``.

    Returns
    -------
    list of Path
        The PNG and PDF files written.
    """
    s = an.summary
    h_b = an.h_b_mm
    d_s = exp.grains.d_s_mm
    band = summary.get("inertial_band")
    written: list[Path] = []
    title = exp.name

    # --- z(t), full frame rate, with detection envelope and the I band (IV.5) ---
    fig, ax = new_figure()
    tr = intruder.sort_values("frame")
    if s.get("t_end_s") is not None:
        # after t_end the intruder is in the saltating layer and is carried away: not shown
        tr = tr[tr["t_s"] <= s["t_end_s"] + 2 * s.get("position_step_s", 0.5)]
    # hours at 260 frames/s are millions of points: a few thousand are as sharp on paper
    stride = max(1, len(tr) // 4000)
    tr = tr.iloc[::stride]
    sigma = None
    if "sigma_px" in tr.columns:
        sigma = tr["sigma_px"].to_numpy(float) * exp.recording.mm_per_px
    draw_inertial_band(ax, band)
    draw_z_t(
        ax, tr["t_s"], tr["z_mm"] - h_b, sigma_mm=sigma, colour="k", label="intruder centre", lw=0.8
    )
    ax.axhline(0.0, color="tab:green", lw=1.0, label="bed line")
    if s.get("t_end_s") is not None:
        ax.axvline(
            s["t_end_s"], color="0.4", ls="--", lw=0.8, label=f"$t_{{end}}$ = {s['t_end_s']:.2f} s"
        )
    if s.get("plateau_end_s") is not None:
        ax.axvline(
            s["plateau_end_s"],
            color="tab:blue",
            ls=":",
            lw=0.8,
            label=f"plateau end = {s['plateau_end_s']:.2f} s",
        )
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(r"elevation of the centre $z - h_b$ (mm)")
    _add_ds_axis(ax, d_s)
    ax.set_title(title)
    ax.legend(loc="best")
    written += save_figure(fig, figures_dir / "stats_z_t")

    # --- z(x) with plateau and fit (IV.6) ---
    fig, ax = new_figure()
    pos = an.positions
    x0, z0 = s.get("initial_x_mm"), s.get("initial_z_mm")
    dx = pos["x_mm"] - x0
    dz = pos["z_mm"] - z0
    on = pos["on_plateau"].to_numpy(bool)
    ax.plot(dx[on], dz[on], ".", ms=3, color="0.55", label="plateau")
    ax.plot(dx[~on], dz[~on], ".", ms=3, color="k", label="rise")
    if s.get("tan_alpha") is not None:
        xr = np.array(s["fit_range_x_mm"]) - x0
        ax.plot(
            xr,
            s["fit_intercept_mm"] + s["tan_alpha"] * (xr + x0) - z0,
            "--",
            color="tab:red",
            label=rf"$\tan\alpha$ = {s['tan_alpha']:.3f} ± {s['tan_alpha_se']:.3f}"
            rf" ($r^2$ = {s['tan_alpha_r2']:.3f})",
        )
    ax.set_xlabel(r"streamwise displacement $x - x_0$ (mm)")
    ax.set_ylabel(r"vertical displacement $z - z_0$ (mm)")
    ax.set_title(title)
    ax.legend(loc="upper left")
    written += save_figure(fig, figures_dir / "stats_z_x")

    # --- rescaled approach (IV.7) ---
    fig, ax = new_figure()
    ap = an.approach
    draw_approach(ax, ap["t_minus_t_end_s"], ap["dz_mm"], colour="k")
    ax.set_xlabel(r"$t - t_{end}$ (s)")
    ax.set_ylabel(r"$z(t_{end}) - z(t)$ (mm)")
    ax.set_title(f"{title}: last {s.get('approach_window_s') or 0:.3g} s")
    written += save_figure(fig, figures_dir / "stats_approach")

    # --- MSD ---
    fig, ax = new_figure()
    m = an.msd
    draw_msd(ax, m["tau_s"], m["msd_mm2"], colour="k", label="MSD")
    _reference_slopes(ax, m["tau_s"], m["msd_mm2"])
    txt = [
        f"{r['tau_min_s']:.3g}–{r['tau_max_s']:.3g} s: slope {r['slope']:.2f}"
        for r in s.get("msd", [])
        if r.get("slope") is not None and math.isfinite(r["slope"])
    ]
    if txt:
        ax.text(
            0.98, 0.04, "\n".join(txt), transform=ax.transAxes, ha="right", va="bottom", fontsize=8
        )
    ax.set_xlabel(r"lag time $\tau$ (s)")
    ax.set_ylabel(r"MSD $\langle|z(t+\tau)-z(t)|^2\rangle$ (mm$^2$)")
    ax.set_title(title)
    ax.legend(loc="upper left")
    written += save_figure(fig, figures_dir / "stats_msd")
    return written
