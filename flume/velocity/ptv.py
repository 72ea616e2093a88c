"""Particle-tracking (PTV) velocity profile from linked opaque-bead tracks.

When a recording holds many opaque beads (a mixture, or ``--mode all``), their tracks give a second,
independent measurement of the granular velocity profile: the streamwise velocity of every step of
every track, binned on the height of the bead centre. It checks the optical-flow profile
(:mod:`flume.velocity.profile`) on real recordings, where no exact truth exists, and it is what
particle-tracking ground truths measure: the velocity of bead *centres*.

Steps are taken between consecutive detections of a track (over the actual time between them, so the
gaps left by ``memory`` are not bridged by invented positions), and only between detections marked
reliable when that column is present.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["PTV_COLUMNS", "check_flow_profile", "compare_profiles", "ptv_profile", "track_steps"]

#: columns of ptv_profile.csv
PTV_COLUMNS = [
    "z_mm",
    "depth_mm",
    "u_m_s",
    "u_median_m_s",
    "u_sem_m_s",
    "n_steps",
    "n_tracks",
]


def track_steps(tracks: pd.DataFrame, *, h_b_mm: float | None = None) -> pd.DataFrame:
    """Streamwise velocity of every step between consecutive detections of a track.

    Parameters
    ----------
    tracks : DataFrame
        ``particle, frame, t_s, x_mm, z_mm`` (``tracks.csv``); x positive downstream, z upward.
        Rows with ``reliable = False`` are left out when that column is present.
    h_b_mm : float, optional
        Bed-line height [mm] in the same z origin; gives ``depth_mm = h_b - z``.

    Returns
    -------
    DataFrame
        One row per step: ``particle, t_s`` (step midpoint), ``z_mm`` (mean centre height of the
        step), ``depth_mm`` (when ``h_b_mm`` is given), ``u_m_s`` (downstream positive), ``dt_s``.

    Raises
    ------
    ValueError
        If a column is missing or no track has two usable detections.
    """
    need = {"particle", "frame", "t_s", "x_mm", "z_mm"}
    missing = need - set(tracks.columns)
    if missing:
        raise ValueError(
            f"tracks: missing column(s) {sorted(missing)}; expected tracks.csv columns"
        )
    t = tracks
    if "reliable" in t:
        t = t[t["reliable"].astype(bool)]
    t = t.sort_values(["particle", "frame"])
    same = t["particle"].to_numpy()[1:] == t["particle"].to_numpy()[:-1]
    tt, x, z = (t[c].to_numpy(float) for c in ("t_s", "x_mm", "z_mm"))
    dt = np.diff(tt)
    ok = same & (dt > 0)
    if not ok.any():
        raise ValueError(
            f"tracks: no track has two usable detections ({t['particle'].nunique()} particles, "
            f"{len(t)} reliable detections); is this a one-frame recording?"
        )
    steps = pd.DataFrame(
        {
            "particle": t["particle"].to_numpy()[1:][ok],
            "t_s": (0.5 * (tt[1:] + tt[:-1]))[ok],
            "z_mm": (0.5 * (z[1:] + z[:-1]))[ok],
            "u_m_s": (np.diff(x) / 1000.0)[ok] / dt[ok],
            "dt_s": dt[ok],
        }
    )
    if h_b_mm is not None:
        steps.insert(3, "depth_mm", float(h_b_mm) - steps["z_mm"])
    return steps


def ptv_profile(
    steps: pd.DataFrame,
    *,
    bin_mm: float,
    h_b_mm: float | None = None,
    min_tracks: int = 3,
) -> pd.DataFrame:
    """Velocity profile of the track steps binned on the bead-centre height.

    Parameters
    ----------
    steps : DataFrame
        :func:`track_steps` output.
    bin_mm : float
        Height of a bin [mm]; about half the tracked beads' diameter resolves the profile while
        keeping a few beads per bin.
    h_b_mm : float, optional
        Bed-line height [mm] (same origin as ``z_mm``), for ``depth_mm``.
    min_tracks : int
        Bins crossed by fewer distinct tracks are dropped: one bead is not a profile.

    Returns
    -------
    DataFrame
        :data:`PTV_COLUMNS`: per bin, the centre height ``z_mm``, ``depth_mm`` (NaN without
        ``h_b_mm``), the mean and median step velocity [m/s], the standard error of the mean
        counted over tracks (steps of one bead are correlated), ``n_steps``, ``n_tracks``. Sorted by
        depth (deepest last).

    Raises
    ------
    ValueError
        If ``bin_mm`` is not positive.
    """
    if not (bin_mm > 0 and np.isfinite(bin_mm)):
        raise ValueError(f"ptv_profile: bin_mm = {bin_mm!r}; expected a positive height in mm")
    if steps.empty:
        return pd.DataFrame(columns=PTV_COLUMNS)
    k = np.floor(steps["z_mm"].to_numpy(float) / bin_mm).astype(np.int64)
    g = steps.assign(_bin=k).groupby("_bin")
    out = pd.DataFrame(
        {
            "z_mm": (g.size().index.to_numpy() + 0.5) * bin_mm,
            "u_m_s": g["u_m_s"].mean().to_numpy(),
            "u_median_m_s": g["u_m_s"].median().to_numpy(),
            "u_std": g["u_m_s"].std(ddof=1).to_numpy(),
            "n_steps": g.size().to_numpy(),
            "n_tracks": g["particle"].nunique().to_numpy(),
        }
    )
    out = out[out["n_tracks"] >= min_tracks].copy()
    out["u_sem_m_s"] = out.pop("u_std") / np.sqrt(out["n_tracks"])
    out["depth_mm"] = np.nan if h_b_mm is None else float(h_b_mm) - out["z_mm"]
    return out.sort_values("z_mm", ascending=False)[PTV_COLUMNS].reset_index(drop=True)


def compare_profiles(
    flow: pd.DataFrame, ptv: pd.DataFrame, *, min_u_m_s: float = 0.0, min_snr: float = 3.0
) -> pd.DataFrame:
    """The optical-flow profile at the heights of the PTV bins, and their ratio.

    Parameters
    ----------
    flow : DataFrame
        ``z_mm, u_m_s`` (``velocity_profile.csv``).
    ptv : DataFrame
        :func:`ptv_profile` output (same z origin).
    min_u_m_s : float
        PTV bins slower than this [m/s] are left out (their relative error is dominated by the
        sub-pixel noise of a few steps).
    min_snr : float
        PTV bins whose mean is less than this many standard errors are left out.

    Returns
    -------
    DataFrame
        ``z_mm, u_ptv_m_s, u_flow_m_s, ratio`` (flow / PTV), one row per PTV bin where both exist.
    """
    f = flow[np.isfinite(flow["u_m_s"])].sort_values("z_mm")
    if f.empty or ptv.empty:
        return pd.DataFrame(columns=["z_mm", "u_ptv_m_s", "u_flow_m_s", "ratio"])
    z = ptv["z_mm"].to_numpy(float)
    inside = (z >= f["z_mm"].min()) & (z <= f["z_mm"].max())
    u_flow = np.where(inside, np.interp(z, f["z_mm"], f["u_m_s"]), np.nan)
    out = pd.DataFrame({"z_mm": z, "u_ptv_m_s": ptv["u_m_s"].to_numpy(float), "u_flow_m_s": u_flow})
    sem = ptv["u_sem_m_s"].to_numpy(float)
    sure = out["u_ptv_m_s"].to_numpy() > np.maximum(min_u_m_s, min_snr * np.nan_to_num(sem))
    out = out[np.isfinite(out["u_flow_m_s"]) & sure]
    out["ratio"] = out["u_flow_m_s"] / out["u_ptv_m_s"]
    return out.reset_index(drop=True)


def check_flow_profile(
    tracks: pd.DataFrame,
    flow: pd.DataFrame,
    *,
    h_b_mm: float,
    bin_mm: float,
    min_u_m_s: float = 0.0,
) -> tuple[pd.DataFrame, dict]:
    """The PTV profile of tracked beads and its agreement with an optical-flow profile.

    Parameters
    ----------
    tracks : DataFrame
        Linked tracks (:func:`track_steps`), ``z_mm`` in the flow profile's z origin.
    flow : DataFrame
        ``z_mm, u_m_s`` (``velocity_profile.csv``).
    h_b_mm : float
        Bed-line elevation [mm].
    bin_mm : float
        Height of the PTV bins [mm].
    min_u_m_s : float
        Slowest PTV bin compared [m/s] (:func:`compare_profiles`).

    Returns
    -------
    ptv : DataFrame
        :func:`ptv_profile` (``ptv_profile.csv``).
    check : dict
        ``n_tracks, n_bins_compared, bin_mm, min_u_m_s``, ``median_ratio_flow_over_ptv`` and
        ``max_abs_log_ratio`` (None when no bin is compared).

    Raises
    ------
    ValueError
        If no track has two usable detections (:func:`track_steps`).
    """
    steps = track_steps(tracks, h_b_mm=h_b_mm)
    ptv = ptv_profile(steps, bin_mm=bin_mm, h_b_mm=h_b_mm)
    cmp = compare_profiles(flow, ptv, min_u_m_s=min_u_m_s)
    lr = np.log(cmp["ratio"].to_numpy(float)) if len(cmp) else np.zeros(0)
    lr = lr[np.isfinite(lr)]
    check = {
        "n_tracks": int(tracks["particle"].nunique()),
        "n_bins_compared": int(lr.size),
        "bin_mm": bin_mm,
        "min_u_m_s": min_u_m_s,
        "median_ratio_flow_over_ptv": float(np.exp(np.median(lr))) if lr.size else None,
        "max_abs_log_ratio": float(np.abs(lr).max()) if lr.size else None,
    }
    return ptv, check
