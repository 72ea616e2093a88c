"""Campaign figures (thesis figures IV.5-IV.10 and the MSD, over every repetition).

Each figure reads the per-run tables written by :func:`flume.stages.stats.run` (``trajectory.csv``,
``approach.csv``, ``msd.csv``, ``summary.json``, ``lines.json``) from ``runs/<name>/``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from flume.plots.statistics import draw_approach, draw_inertial_band, draw_msd, draw_z_t, draw_z_x
from flume.plots.style import new_figure, save_figure
from flume.rundir import read_json

__all__ = ["campaign_figures"]

#: thesis convention: blue circles for the low Shields number, red squares for the high one
GROUP_STYLE = {"Sh1": ("tab:blue", "o"), "Sh2": ("tab:red", "s")}
_FALLBACK = [("tab:green", "^"), ("tab:purple", "D"), ("tab:brown", "v")]


def _group_style(groups: list[str]) -> dict[str, tuple[str, str]]:
    out, k = {}, 0
    for g in groups:
        if g in GROUP_STYLE:
            out[g] = GROUP_STYLE[g]
        else:
            out[g] = _FALLBACK[k % len(_FALLBACK)]
            k += 1
    return out


def _legend(ax, **kw) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _load_runs(table: pd.DataFrame, runs_dir: Path) -> dict[str, dict[str, Any]]:
    data = {}
    for name in table["name"]:
        rd = runs_dir / name
        d: dict[str, Any] = {}
        for key, fname in (
            ("traj", "trajectory.csv"),
            ("approach", "approach.csv"),
            ("msd", "msd.csv"),
        ):
            d[key] = pd.read_csv(rd / fname) if (rd / fname).is_file() else None
        d["summary"] = read_json(rd / "summary.json", default={})
        d["lines"] = read_json(rd / "lines.json", default={})
        data[name] = d
    return data


def _groups(table: pd.DataFrame) -> list[str]:
    g = table["shields_group"].fillna("all").astype(str)
    return sorted(g.unique())


def _group_of(table: pd.DataFrame) -> pd.Series:
    return table["shields_group"].fillna("all").astype(str)


def _mm_per_px(traj: pd.DataFrame) -> float | None:
    """Image scale from the trajectory itself (z_mm is linear in y_px): no experiment file needed."""
    if traj is None or not {"y_px", "z_mm"} <= set(traj.columns) or traj["y_px"].nunique() < 2:
        return None
    slope = np.polyfit(traj["y_px"], traj["z_mm"], 1)[0]
    return abs(float(slope)) if np.isfinite(slope) and slope != 0 else None


def _fig_z_t(table, data, out: Path) -> list[Path]:
    confs = list(dict.fromkeys(table.sort_values(["shields_group", "r"])["configuration"]))
    n = len(confs)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axes = new_figure(nrow, ncol, figsize=(3.4 * ncol, 2.6 * nrow), squeeze=False)
    for ax, conf in zip(axes.flat, confs):
        sub = table[table["configuration"] == conf].sort_values("repetition")
        first = True
        for i, (_, row) in enumerate(sub.iterrows()):
            d = data[row["name"]]
            tr, h_b = d["traj"], d["lines"].get("h_b_mm")
            if tr is None or h_b is None:
                continue
            if first:
                draw_inertial_band(
                    ax, d["summary"].get("inertial_band"), label=(ax is axes.flat[0])
                )
            sigma = None
            scale = _mm_per_px(tr)
            if first and "sigma_px" in tr.columns and scale:
                sigma = tr["sigma_px"].to_numpy(float) * scale
            draw_z_t(
                ax,
                tr["t_s"],
                tr["z_mm"] - h_b,
                sigma_mm=sigma,
                colour=f"C{i}",
                label=f"rep {row['repetition']}",
                t_end_s=d["summary"].get("t_end_s"),
            )
            first = False
        ax.axhline(0, color="0.3", lw=0.6)
        ax.set_title(f"{conf} (r = {sub['r'].iloc[0]:.2g})")
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(r"$z - h_b$ (mm)")
        ax.legend(fontsize=6, loc="lower right")
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return save_figure(fig, out / "campaign_z_t")


def _fig_z_x(table, agg, data, out: Path) -> list[Path]:
    groups = _groups(table)
    fig, axes = new_figure(1, len(groups), figsize=(4.2 * len(groups), 3.4), squeeze=False)
    grp = _group_of(table)
    for ax, g in zip(axes.flat, groups):
        sub = table[grp == g]
        confs = list(dict.fromkeys(sub.sort_values("r")["configuration"]))
        xmax = 0.0
        for ci, conf in enumerate(confs):
            for k, (_, row) in enumerate(sub[sub["configuration"] == conf].iterrows()):
                d = data[row["name"]]
                tr, s = d["traj"], d["summary"]
                if tr is None:
                    continue
                dx = tr["x_mm"] - s.get("initial_x_mm", tr["x_mm"].iloc[0])
                dz = tr["z_mm"] - s.get("initial_z_mm", tr["z_mm"].iloc[0])
                draw_z_x(ax, dx, dz, colour=f"C{ci}", label=conf if k == 0 else None)
                xmax = max(xmax, float(np.nanmax(dx)))
        mean = sub["tan_alpha"].mean()
        if np.isfinite(mean) and xmax > 0:
            xx = np.array([0.0, xmax])
            ax.plot(xx, mean * xx, "k--", lw=1.0, label=rf"mean $\tan\alpha$ = {mean:.3f}")
        ax.set_title(f"Shields level {g}")
        ax.set_xlabel(r"$x - x_0$ (mm)")
        ax.set_ylabel(r"$z - z_0$ (mm)")
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return save_figure(fig, out / "campaign_z_x")


def _fig_approach(table, data, out: Path) -> list[Path]:
    groups = _groups(table)
    fig, axes = new_figure(1, len(groups), figsize=(4.2 * len(groups), 3.4), squeeze=False)
    grp = _group_of(table)
    for ax, g in zip(axes.flat, groups):
        sub = table[grp == g]
        confs = list(dict.fromkeys(sub.sort_values("r")["configuration"]))
        for ci, conf in enumerate(confs):
            for k, (_, row) in enumerate(sub[sub["configuration"] == conf].iterrows()):
                ap = data[row["name"]]["approach"]
                if ap is None or not row.get("reached_bed_line"):
                    continue
                draw_approach(
                    ax,
                    ap["t_minus_t_end_s"],
                    ap["dz_mm"],
                    colour=f"C{ci}",
                    label=conf if k == 0 else None,
                )
        ax.set_title(f"Shields level {g}")
        ax.set_xlabel(r"$t - t_{end}$ (s)")
        ax.set_ylabel(r"$z(t_{end}) - z(t)$ (mm)")
        _legend(ax, fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out / "campaign_approach")


def _errorbar_vs_r(
    agg, mean_col, lo_col, hi_col, ylabel, out: Path, name: str, *, hline: float | None = None
) -> list[Path]:
    fig, ax = new_figure()
    groups = sorted(agg["shields_group"].fillna("all").astype(str).unique())
    style = _group_style(groups)
    for g in groups:
        sub = agg[agg["shields_group"].fillna("all").astype(str) == g].dropna(subset=[mean_col])
        if sub.empty:
            continue
        c, m = style[g]
        yerr = np.vstack([sub[mean_col] - sub[lo_col], sub[hi_col] - sub[mean_col]])
        sh = sub["Shields_mean"].mean()
        lab = f"{g}" + (rf" ($\tau^*$ = {sh:.2f})" if np.isfinite(sh) else "")
        ax.errorbar(sub["r"], sub[mean_col], yerr=yerr, fmt=m, color=c, capsize=3, ms=5, label=lab)
    if hline is not None:
        ax.axhline(hline, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel(r"size ratio $r = d_l / d_s$")
    ax.set_ylabel(ylabel)
    _legend(ax)
    return save_figure(fig, out / name)


def _fig_linear(table, data, lin: dict[str, Any], out: Path) -> list[Path]:
    fig, ax = new_figure()
    names = set(lin.get("names") or [])
    xmax = 0.0
    confs = list(dict.fromkeys(table.sort_values(["shields_group", "r"])["configuration"]))
    for _, row in table.iterrows():
        if row["name"] not in names:
            continue
        d = data[row["name"]]
        tr = d["traj"]
        if tr is None or "in_fit" not in tr.columns:
            continue
        rise = tr[tr["in_fit"].astype(bool)]
        if rise.empty:
            continue
        dx = rise["x_mm"] - rise["x_mm"].iloc[0]
        dz = rise["z_mm"] - rise["z_mm"].iloc[0]
        ci = confs.index(row["configuration"])
        ax.plot(dx, dz, ".-", ms=2, lw=0.5, color=f"C{ci % 10}", alpha=0.8)
        xmax = max(xmax, float(dx.max()))
    mean, std = lin.get("tan_alpha_mean"), lin.get("tan_alpha_std")
    if mean is not None and xmax > 0:
        xx = np.array([0.0, xmax])
        ax.plot(
            xx,
            mean * xx,
            "k:",
            lw=1.5,
            label=rf"mean $\tan\alpha$ = {mean:.3f} ($\alpha$ = {lin['alpha_deg']:.1f}°)",
        )
        if std is not None:
            ax.fill_between(
                xx,
                (mean - std) * xx,
                (mean + std) * xx,
                color="0.5",
                alpha=0.2,
                label=rf"$\pm\sigma(\tan\alpha)$ = {std:.3f}",
            )
    for ci, conf in enumerate(confs):  # legend entries for the configurations
        ax.plot([], [], ".-", color=f"C{ci % 10}", label=conf)
    ax.set_xlabel(r"streamwise displacement from the plateau end (mm)")
    ax.set_ylabel(r"vertical displacement from the plateau end (mm)")
    ax.set_title(f"{lin.get('n', 0)} linear trajectories ($r^2 \\geq$ {lin.get('r2_min')})")
    ax.legend(fontsize=7, loc="upper left")
    return save_figure(fig, out / "campaign_linear")


def _fig_msd(table, data, out: Path) -> list[Path]:
    fig, ax = new_figure()
    confs = list(dict.fromkeys(table.sort_values(["shields_group", "r"])["configuration"]))
    t_all = []
    for ci, conf in enumerate(confs):
        for k, (_, row) in enumerate(table[table["configuration"] == conf].iterrows()):
            m = data[row["name"]]["msd"]
            if m is None or m.empty:
                continue
            draw_msd(
                ax, m["tau_s"], m["msd_mm2"], colour=f"C{ci % 10}", label=conf if k == 0 else None
            )
            t_all.append(m[["tau_s", "msd_mm2"]].dropna())
    if t_all:
        allm = pd.concat(t_all)
        allm = allm[allm["msd_mm2"] > 0]
        if len(allm):
            t0, t1 = allm["tau_s"].min(), allm["tau_s"].max()
            m0 = allm.loc[allm["tau_s"] == t0, "msd_mm2"].median()
            tt = np.geomspace(t0, t1, 10)
            ax.loglog(tt, m0 * tt / t0, "k:", lw=0.8, label=r"$\propto\tau$ (diffusive)")
            ax.loglog(tt, m0 * (tt / t0) ** 2, "k--", lw=0.8, label=r"$\propto\tau^2$ (ballistic)")
    ax.set_xlabel(r"lag time $\tau$ (s)")
    ax.set_ylabel(r"vertical MSD (mm$^2$)")
    _legend(ax, fontsize=7)
    return save_figure(fig, out / "campaign_msd")


def campaign_figures(
    out_dir: Path, table: pd.DataFrame, agg: pd.DataFrame, runs_dir: Path, linear: dict[str, Any]
) -> list[Path]:
    """Write every campaign figure (``campaign_*`` of :data:`flume.plots.FIGURES`) into ``out_dir``;
    returns the files written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data = _load_runs(table, runs_dir)
    written = []
    written += _fig_z_t(table, data, out_dir)
    written += _fig_z_x(table, agg, data, out_dir)
    written += _fig_approach(table, data, out_dir)
    written += _errorbar_vs_r(
        agg,
        "t_end_mean_s",
        "t_end_min_s",
        "t_end_max_s",
        r"final segregation time $t_{end}$ (s)",
        out_dir,
        "campaign_t_end",
    )
    written += _errorbar_vs_r(
        agg,
        "tan_alpha_mean",
        "tan_alpha_min",
        "tan_alpha_max",
        r"mean slope $\tan\alpha$ (–)",
        out_dir,
        "campaign_slope",
    )
    written += _fig_linear(table, data, linear, out_dir)
    written += _fig_msd(table, data, out_dir)
    return written
