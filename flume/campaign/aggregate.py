"""Aggregation of a campaign: one row per repetition, statistics per configuration (thesis IV.6,
IV.7, figures IV.8-IV.10)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from flume.campaign.discovery import CampaignEntry, parse_configuration
from flume.config import load_experiment
from flume.rundir import read_json
from flume.statistics.analysis import SUMMARY_KEYS

__all__ = [
    "DEFAULT_DEPTH_WINDOWS_DS",
    "LINEAR_R2_MIN",
    "aggregate",
    "campaign_table",
    "overall_slope",
]

#: initial-depth windows (in d_s below the bed line) for the t_end statistics, by Shields level
#: (thesis IV.7.1, figure IV.8); overridden by ``[processing.stats] depth_window_ds`` or the caller
DEFAULT_DEPTH_WINDOWS_DS: dict[str, tuple[float, float]] = {"Sh1": (1.5, 2.5), "Sh2": (2.5, 3.5)}
#: a fitted rise counts as a linear trajectory (figure IV.10) above this r^2
LINEAR_R2_MIN = 0.9


def campaign_table(entries: list[CampaignEntry], runs_dir: Path) -> pd.DataFrame:
    """One row per repetition from the finished run directories ``runs_dir/<name>/``.

    Columns: identity (``name, configuration, repetition, shields_group, width_group``), the
    configuration (``r, d_s_mm, d_l_mm, W_ds``), the flow numbers (``Shields, sigma_Shields, Re,
    Fr, Rouse, U_w_m_s, h_w_mm``), the trajectory statistics (``initial_depth_mm,
    initial_depth_ds, initial_regime, t_end_s, reached_bed_line, end_reason, plateau_end_s,
    tan_alpha, tan_alpha_se, tan_alpha_r2, msd_slope_<lo>_<hi>s``), the velocity fit
    (``u_b_m_s, lambda_mm``), the repetition's own depth window if its experiment file sets one
    (``depth_window_lo_ds, depth_window_hi_ds``) and ``run_dir`` (relative to the campaign output).
    """
    rows = []
    for e in entries:
        rd = runs_dir / e.name
        s = read_json(rd / "summary.json", default={})
        num = read_json(rd / "numbers.json", default={})
        lines = read_json(rd / "lines.json", default={})
        exp = load_experiment(e.path)
        g = exp.grains
        win = exp.processing.stats.depth_window_ds
        row: dict[str, Any] = {
            "name": e.name,
            "configuration": e.configuration,
            "repetition": e.repetition,
            **{
                k: v
                for k, v in parse_configuration(e.configuration or "").items()
                if k != "r_nominal"
            },
            "r": g.size_ratio,
            "d_s_mm": g.d_s_mm,
            "d_l_mm": g.d_l_mm,
            "W_ds": exp.flume.width_mm / g.d_s_mm,
            "Shields": num.get("Shields"),
            "sigma_Shields": num.get("sigma_Shields"),
            "Re": num.get("Re"),
            "Fr": num.get("Fr"),
            "Rouse": num.get("Rouse"),
            "U_w_m_s": num.get("U_w"),
            "h_w_mm": lines.get("h_w_mm"),
            "h_b_mm": lines.get("h_b_mm"),
        }
        for k in SUMMARY_KEYS:
            row[k] = s.get(k)
        for m in s.get("msd") or []:
            row[f"msd_slope_{m['tau_min_s']:g}_{m['tau_max_s']:g}s"] = m.get("slope")
        vf = s.get("velocity_fit") or {}
        row["u_b_m_s"] = vf.get("u_b_m_s")
        row["lambda_mm"] = vf.get("lambda_mm")
        row["depth_window_lo_ds"] = win[0] if win else None
        row["depth_window_hi_ds"] = win[1] if win else None
        row["run_dir"] = f"runs/{e.name}"
        rows.append(row)
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    num_cols = [
        "Shields",
        "sigma_Shields",
        "Re",
        "Fr",
        "Rouse",
        "U_w_m_s",
        "h_w_mm",
        "h_b_mm",
        "initial_depth_mm",
        "initial_depth_ds",
        "t_end_s",
        "plateau_end_s",
        "tan_alpha",
        "tan_alpha_se",
        "tan_alpha_r2",
        "u_b_m_s",
        "lambda_mm",
        "depth_window_lo_ds",
        "depth_window_hi_ds",
        "segregation_time_s",
    ]
    num_cols += [c for c in df.columns if c.startswith("msd_slope_")]
    for c in num_cols:
        df[c] = pd.to_numeric(df[c], errors="coerce")
    return df


def _window_for(row: pd.Series, windows: Mapping[str, tuple[float, float]]):
    lo, hi = row.get("depth_window_lo_ds"), row.get("depth_window_hi_ds")
    if lo is not None and hi is not None and np.isfinite(lo) and np.isfinite(hi):
        return float(lo), float(hi)
    w = windows.get(row.get("shields_group")) if row.get("shields_group") else None
    return (float(w[0]), float(w[1])) if w else None


def aggregate(
    campaign_df: pd.DataFrame,
    *,
    depth_windows: Mapping[str, tuple[float, float]] | None = None,
) -> pd.DataFrame:
    """Per-configuration statistics over the repetitions (figures IV.8, IV.9).

    Parameters
    ----------
    campaign_df : DataFrame
        :func:`campaign_table` output (one row per repetition).
    depth_windows : mapping, optional
        ``{shields_group: (min_ds, max_ds)}`` initial-depth windows (d_s below the bed line) of the
        repetitions counted in the t_end statistics; a repetition's own
        ``[processing.stats] depth_window_ds`` wins. A configuration without a window uses all of
        its repetitions. Default :data:`DEFAULT_DEPTH_WINDOWS_DS`.

    Returns
    -------
    DataFrame
        One row per configuration: ``configuration, shields_group, width_group, r, W_ds,
        Shields_mean, n_repetitions``; the slope over repetitions with a fitted rise
        ``n_slopes, tan_alpha_mean, tan_alpha_min, tan_alpha_max, tan_alpha_std``; t_end over the
        repetitions that reached the bed line with an initial depth inside the window
        ``depth_window_ds, n_t_end, t_end_mean_s, t_end_min_s, t_end_max_s``.
    """
    windows = dict(DEFAULT_DEPTH_WINDOWS_DS if depth_windows is None else depth_windows)
    cols = [
        "configuration",
        "shields_group",
        "width_group",
        "r",
        "W_ds",
        "Shields_mean",
        "n_repetitions",
        "n_slopes",
        "tan_alpha_mean",
        "tan_alpha_min",
        "tan_alpha_max",
        "tan_alpha_std",
        "depth_window_ds",
        "n_t_end",
        "t_end_mean_s",
        "t_end_min_s",
        "t_end_max_s",
    ]
    if campaign_df is None or campaign_df.empty:
        return pd.DataFrame(columns=cols)
    rows = []
    for conf, g in campaign_df.groupby("configuration", sort=True):
        slopes = g["tan_alpha"].dropna()
        win = _window_for(g.iloc[0], windows)
        reached = g[g["reached_bed_line"].astype(bool)]
        if win is not None:
            d = reached["initial_depth_ds"]
            reached = reached[(d >= win[0]) & (d <= win[1])]
        te = reached["t_end_s"].dropna()
        rows.append(
            {
                "configuration": conf,
                "shields_group": g["shields_group"].iloc[0],
                "width_group": g["width_group"].iloc[0],
                "r": float(g["r"].mean()),
                "W_ds": float(g["W_ds"].mean()),
                "Shields_mean": float(g["Shields"].mean())
                if g["Shields"].notna().any()
                else math.nan,
                "n_repetitions": len(g),
                "n_slopes": len(slopes),
                "tan_alpha_mean": slopes.mean() if len(slopes) else math.nan,
                "tan_alpha_min": slopes.min() if len(slopes) else math.nan,
                "tan_alpha_max": slopes.max() if len(slopes) else math.nan,
                "tan_alpha_std": slopes.std(ddof=1) if len(slopes) > 1 else math.nan,
                "depth_window_ds": f"{win[0]:g}-{win[1]:g}" if win else "all",
                "n_t_end": len(te),
                "t_end_mean_s": te.mean() if len(te) else math.nan,
                "t_end_min_s": te.min() if len(te) else math.nan,
                "t_end_max_s": te.max() if len(te) else math.nan,
            }
        )
    return pd.DataFrame(rows, columns=cols).sort_values(["shields_group", "r"], na_position="last")


def overall_slope(campaign_df: pd.DataFrame, *, r2_min: float = LINEAR_R2_MIN) -> dict[str, Any]:
    """Mean slope and standard deviation over every linear trajectory (figure IV.10).

    A trajectory is linear when its rise was fitted with r^2 >= ``r2_min``.
    """
    if campaign_df is None or campaign_df.empty or "tan_alpha" not in campaign_df:
        return {
            "n": 0,
            "tan_alpha_mean": None,
            "tan_alpha_std": None,
            "alpha_deg": None,
            "r2_min": r2_min,
            "names": [],
        }
    lin = campaign_df[(campaign_df["tan_alpha"].notna()) & (campaign_df["tan_alpha_r2"] >= r2_min)]
    mean = float(lin["tan_alpha"].mean()) if len(lin) else None
    return {
        "n": len(lin),
        "tan_alpha_mean": mean,
        "tan_alpha_std": float(lin["tan_alpha"].std(ddof=1)) if len(lin) > 1 else None,
        "alpha_deg": math.degrees(math.atan(mean)) if mean is not None else None,
        "r2_min": r2_min,
        "names": list(lin["name"]),
    }
