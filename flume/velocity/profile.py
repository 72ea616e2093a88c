"""The granular velocity profile u^s(z) of the bed and what follows from it.

Method (thesis IV.5 and appendix B), each step a function:

1. :func:`flume.velocity.flowfield.accumulate_vectors`: the optical-flow vectors of the whole recording
   (the flow is stationary) streamed into per-gap grid sums, each frame read once
   (:mod:`flume.velocity.flowfield`, the pairs and gaps; :mod:`flume.velocity.opticalflow`, the vectors of a pair);
2. :func:`gap_profiles`: Gaussian-kernel interpolation (:mod:`flume.velocity.interpolate`) and row means, one
   profile per frame gap;
3. :func:`merge_gaps` / :func:`velocity_profile`: for each depth the smallest gap whose mean
   displacement is trackable (deep grains move a fraction of a pixel per frame, so the thesis' single
   gap lost them below ~1e-5 m/s);
4. :func:`fit_velocity_profile`: the exponential ``u = u_b exp(-(h_b - z) / lambda)`` fitted to the
   profile near the bed surface (:class:`ExponentialFit`);
5. :func:`derived_profiles`: shear rate, granular pressure, inertial numbers, mu(I), viscosity;
   :func:`inertial_band`: the depths where I_s = 0.01 and 0.001.

:func:`measure_profile` chains 1-5 on an open recording (and the PTV check of
:mod:`flume.velocity.ptv` when tracks are given): the ``velocity`` stage calls it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from flume import rheology
from flume.calibration import Calibration
from flume.config import Experiment, VelocitySettings
from flume.io import FrameSequence
from flume.velocity.flowfield import FlowAccumulation, accumulate_vectors, default_gaps, flow_params
from flume.velocity.interpolate import trimmed_row_mean
from flume.velocity.opticalflow import FlowParams
from flume.velocity.ptv import check_flow_profile

#: the defaults of the keyword arguments below, stated once in :class:`flume.config.VelocitySettings`
_VELOCITY = VelocitySettings()

__all__ = [
    "BAND_LEVELS",
    "MIN_PTV_TRACKS",
    "PROFILE_COLUMNS",
    "ExponentialFit",
    "ProfileMeasurement",
    "default_fit_range",
    "derived_profiles",
    "fit_rows",
    "fit_velocity_profile",
    "gap_profiles",
    "inertial_band",
    "kernel_sigma_px",
    "measure_profile",
    "merge_gaps",
    "profile_options",
    "velocity_profile",
]

log = logging.getLogger(__name__)

#: columns of velocity_profile.csv (docs/architecture.md)
PROFILE_COLUMNS = [
    "z_mm",
    "depth_mm",
    "u_m_s",
    "u_std_m_s",
    "n_vectors",
    "gap_frames",
    "shear_rate_1_s",
    "pressure_pa",
    "I_s",
    "I_l",
    "mu",
    "eta_pa_s",
    "reliable",
    "in_fit",
    "u_sem_m_s",
    "n_pairs",
    "n_columns",
]

#: per-row columns behind the value, carried from the chosen gap (velocity_profile.csv)
_ROW_EXTRA = ["u_sem_m_s", "n_pairs", "n_columns"]

#: inertial numbers bounding the quasi-static to liquid transition band (thesis figure IV.5)
BAND_LEVELS = (0.01, 0.001)

#: fewest tracks for the PTV check of the profile (the intruder alone is not a profile)
MIN_PTV_TRACKS = 10


# --------------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------------


def kernel_sigma_px(exp: Experiment, settings: VelocitySettings | None = None) -> float:
    """Gaussian kernel width [px]: the setting, or d_s / 8 (but at least half a grid step)."""
    s = settings or exp.processing.velocity
    if s.kernel_sigma_px is not None:
        return float(s.kernel_sigma_px)
    return max(exp.d_s_px / 8.0, 0.5 * s.grid_step_px)


# --------------------------------------------------------------------------------------------------
# Profiles
# --------------------------------------------------------------------------------------------------


def gap_profiles(
    acc: FlowAccumulation,
    calibration: Calibration,
    *,
    sigma_px: float,
    trim: float = _VELOCITY.row_trim,
    d_s_px: float | None = None,
) -> pd.DataFrame:
    """Row velocity profile of each frame gap.

    ``u_m_s`` is the material (area-weighted) velocity of the row: the vectors interpolated on the
    grid with a Gaussian kernel (eq. B.3's field), then a trimmed mean over the row's cells
    (:func:`trimmed_row_mean`). A median of the raw vectors of a row (``u_median_m_s``, kept for
    comparison) weights by feature, not by area, and snaps to the dominant one of the two grain
    layers a row crosses, an oscillation one grain high; a plain mean of the cells
    (``u_mean_m_s``, the thesis' B.3 without the zero bias) is biased by the rare LK mismatches
    of slow rows measured over few pairs.

    Parameters
    ----------
    acc : FlowAccumulation
    calibration : Calibration
        Scale, frame rate, flow direction and origin of z.
    sigma_px : float
        Kernel width [px].
    trim : float
        Share of a row's cells cut at each end of the trimmed mean.
    d_s_px : float, optional
        Bed-grain diameter [px]: the columns a grain spans count as one value in the standard
        error (default: independent cells).

    Returns
    -------
    DataFrame
        Long table: ``gap_frames, y_px, z_mm, u_px_frame`` (signed, downstream positive),
        ``disp_px`` (streamwise displacement over the gap, magnitude of the row estimate),
        ``u_m_s, u_sem_m_s`` (its standard error), ``u_mean_m_s, u_median_m_s, u_std_m_s`` (spread
        of the vectors), ``n_vectors, n_pairs, n_columns`` (finite cells of the row).
    """
    rows = []
    for g in acc.gaps:
        b = acc.binners[g]
        y = b.grid_y
        corr = 1.0 if d_s_px is None else max(1.0, float(d_s_px) / b.step_px)
        if b.n_added == 0:
            u_pf = u_mean_pf = se_pf = np.full(len(y), np.nan)
            n_cols = np.zeros(len(y), np.int64)
        else:
            fx = b.interpolate(sigma_px)[0]
            u_pf, se_pf, n_cols = trimmed_row_mean(fx, trim=trim, correlation_cells=corr)
            with np.errstate(invalid="ignore"), _quiet_nanmean():
                u_mean_pf = np.nanmean(fx, axis=1)
        std_pf = b.row_std()[0]
        u_med_pf = acc.row_hists[g].quantile(0.5) / g if g in acc.row_hists else np.nan
        sign = calibration.flow_sign
        rows.append(
            pd.DataFrame(
                {
                    "gap_frames": g,
                    "y_px": y,
                    "z_mm": calibration.z_mm(y),
                    "u_px_frame": sign * u_pf,
                    "disp_px": np.abs(u_pf) * g,
                    "u_m_s": calibration.u_m_s(u_pf),
                    "u_sem_m_s": np.abs(calibration.u_m_s(se_pf)),
                    "u_mean_m_s": calibration.u_m_s(u_mean_pf),
                    "u_median_m_s": calibration.u_m_s(u_med_pf),
                    "u_std_m_s": np.abs(calibration.u_m_s(std_pf)),
                    "n_vectors": b.row_counts().astype(np.int64),
                    "n_pairs": int(acc.n_pairs.get(g, 0)),
                    "n_columns": n_cols,
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


class _quiet_nanmean:
    """Silence 'Mean of empty slice' for all-NaN rows (they are meant to give NaN)."""

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings()
        self._cm.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)


def merge_gaps(
    per_gap: pd.DataFrame,
    *,
    min_displacement_px: float = _VELOCITY.min_displacement_px,
    max_shear_px: float = _VELOCITY.max_shear_px,
    support_px: float = 36.0,
    min_vectors_row: int = _VELOCITY.min_vectors_row,
    min_pairs: int = _VELOCITY.min_pairs_gap,
    smooth_rows: int = 1,
) -> pd.DataFrame:
    """One profile from per-gap profiles: per row, the smallest trackable gap.

    Three limits decide which gaps may measure a row:

    - *enough pairs*: a gap other than the smallest needs ``min_pairs`` frame pairs (column
      ``n_pairs``; a mean of fewer independent pairs is not reliable);
    - *trackable*: the row's displacement over the gap ``disp_px`` is at least
      ``min_displacement_px`` (below it the sub-pixel bias of LK on real frames dominates);
    - *not sheared*: over the gap, the displacement must not change by more than ``max_shear_px``
      across ``support_px`` (the LK window plus one grain, the height a vector averages over):
      LK assumes one translation per window, and a larger gap shears the window's texture until
      the match is biased towards the faster grains. Gap 1 is always allowed (nothing smaller).

    Per row the smallest allowed gap reaching ``min_displacement_px`` is chosen; if none does, the
    largest allowed gap is kept when it reaches ``min_displacement_px / 2``, otherwise the row has
    ``u_m_s = NaN`` (reported with the largest allowed gap). The choice is then smoothed: each row
    takes the median (in log2) of the choices over ``smooth_rows`` rows (about one d_s), when that
    gap is allowed there, so that no isolated row jumps to a gap its neighbours do not use.

    Parameters
    ----------
    per_gap : DataFrame
        Output of :func:`gap_profiles`.
    min_displacement_px : float
        Smallest trusted displacement over a gap [px].
    max_shear_px : float
        Largest displacement difference across ``support_px`` over a gap [px].
    support_px : float
        Height a vector averages over [px] (LK window + d_s).
    min_vectors_row : int
        Vectors a row needs.
    min_pairs : int
        Frame pairs a gap (other than the smallest) needs.
    smooth_rows : int
        Window of the gap-choice median [rows] (1: no smoothing).

    Returns
    -------
    DataFrame
        ``y_px, z_mm, u_m_s, u_std_m_s, n_vectors, gap_frames, disp_px, shear_px, reliable``, one
        row per grid row; ``reliable`` marks the rows measured by a gap passing every limit with at
        least ``min_displacement_px`` (the weak fallback and NaN rows are not reliable).
    """
    parts = []
    for _, sub in per_gap.groupby("gap_frames"):
        sub = sub.sort_values("y_px")
        disp = sub["disp_px"].where(sub["n_vectors"] >= min_vectors_row)
        smooth = disp.rolling(5, center=True, min_periods=2).mean().to_numpy()
        y = sub["y_px"].to_numpy(float)
        grad = np.gradient(smooth, y) if len(y) > 1 else np.zeros(len(y))
        parts.append(sub.assign(shear_px=np.abs(grad) * support_px))
    pg = pd.concat(parts).sort_values(["y_px", "gap_frames"]).reset_index(drop=True)
    g_min = pg["gap_frames"].min()
    usable = (pg["n_vectors"] >= min_vectors_row) & np.isfinite(pg["u_m_s"])
    if "n_pairs" in pg:
        usable &= (pg["gap_frames"] == g_min) | (pg["n_pairs"] >= min_pairs)
    allowed = usable & ((pg["gap_frames"] == g_min) | (pg["shear_px"] <= max_shear_px))
    allowed &= ~((pg["gap_frames"] > g_min) & ~np.isfinite(pg["shear_px"]))
    pg["allowed"] = allowed
    pg["good"] = allowed & (pg["disp_px"] >= min_displacement_px)
    pg["weak"] = allowed & (pg["disp_px"] >= 0.5 * min_displacement_px)

    good = pg[pg["good"]].drop_duplicates("y_px")
    rest = pg[~pg["y_px"].isin(good["y_px"])]
    weak = rest[rest["allowed"]].drop_duplicates("y_px", keep="last")
    weak = weak[weak["weak"]]
    chosen = pd.concat([good, weak]).set_index("y_px")["gap_frames"]
    ys = np.sort(pg["y_px"].unique())
    choice = chosen.reindex(ys)
    if smooth_rows > 1 and choice.notna().any():
        gaps = np.sort(pg["gap_frames"].unique())
        med = np.log2(choice).rolling(int(smooth_rows), center=True, min_periods=1).median()
        snapped = gaps[np.abs(np.log2(gaps)[None, :] - med.to_numpy()[:, None]).argmin(axis=1)]
        cand = pd.Series(snapped, index=ys).where(choice.notna())
        key = pd.MultiIndex.from_arrays([ys, cand.fillna(-1).astype(int).to_numpy()])
        tab = pg.set_index(["y_px", "gap_frames"])
        # a row measured by a good gap only takes a good one: smoothing never lowers reliability
        was_good = pd.Series(ys).isin(good["y_px"]).to_numpy()
        ok_good = tab["good"].reindex(key).fillna(False).to_numpy(bool)
        ok_weak = tab["weak"].reindex(key).fillna(False).to_numpy(bool)
        ok = np.where(was_good, ok_good, ok_weak)
        choice = choice.where(~ok, cand.where(ok))
    cols = ["y_px", "z_mm", "u_m_s", "u_std_m_s", "n_vectors", "gap_frames", "disp_px", "shear_px"]
    cols += [c for c in _ROW_EXTRA if c in pg]
    sel = pd.MultiIndex.from_arrays(
        [choice.dropna().index.to_numpy(), choice.dropna().astype(int).to_numpy()]
    )
    ind = pg.set_index(["y_px", "gap_frames"], drop=False)
    picked = ind.loc[sel].reset_index(drop=True)
    picked["reliable"] = picked["good"].to_numpy(bool)
    nan_rows = pg[~pg["y_px"].isin(picked["y_px"])]
    nan_rows = nan_rows[nan_rows["allowed"] | ~nan_rows["y_px"].isin(pg.loc[allowed, "y_px"])]
    nan_rows = nan_rows.drop_duplicates("y_px", keep="last").copy()
    nan_rows[[c for c in ("u_m_s", "u_std_m_s", "u_sem_m_s") if c in nan_rows]] = np.nan
    nan_rows["reliable"] = False
    out = pd.concat([picked[[*cols, "reliable"]], nan_rows[[*cols, "reliable"]]])
    return out.sort_values("y_px").reset_index(drop=True)


def velocity_profile(
    acc: FlowAccumulation,
    calibration: Calibration,
    *,
    sigma_px: float,
    min_displacement_px: float = _VELOCITY.min_displacement_px,
    max_shear_px: float = _VELOCITY.max_shear_px,
    support_px: float = 36.0,
    min_vectors_row: int = _VELOCITY.min_vectors_row,
    min_pairs: int = _VELOCITY.min_pairs_gap,
    smooth_rows: int = 1,
    trim: float = _VELOCITY.row_trim,
    d_s_px: float | None = None,
) -> pd.DataFrame:
    """The merged streamwise velocity profile u^s(z), one row per grid row.

    :func:`gap_profiles` (``sigma_px``, ``trim``, ``d_s_px``) then :func:`merge_gaps` (the other
    parameters): the row statistic that gives the velocity also decides which gap serves a row.

    Returns
    -------
    DataFrame
        ``z_mm, depth_mm, u_m_s, u_std_m_s, n_vectors, gap_frames`` (plus ``y_px``, the image row,
        ``reliable``, see :func:`merge_gaps`, and, from the chosen gap, ``u_sem_m_s`` the standard
        error of ``u_m_s``, ``n_pairs`` the frame pairs and ``n_columns`` the grid cells behind it).

    Raises
    ------
    ValueError
        If no row shows a trackable motion (the bed did not move, or the recording is too short).
    """
    per_gap = gap_profiles(acc, calibration, sigma_px=sigma_px, trim=trim, d_s_px=d_s_px)
    prof = merge_gaps(
        per_gap,
        min_displacement_px=min_displacement_px,
        max_shear_px=max_shear_px,
        support_px=support_px,
        min_vectors_row=min_vectors_row,
        min_pairs=min_pairs,
        smooth_rows=smooth_rows,
    )
    if not np.isfinite(prof["u_m_s"]).any():
        enough = per_gap[per_gap["n_vectors"] >= min_vectors_row]
        best = enough["disp_px"].max() if len(enough) else float("nan")
        raise ValueError(
            f"no motion: the largest mean row displacement is {best:.3g} px over gaps "
            f"{acc.gaps} (rows with >= {min_vectors_row} vectors), below the trackable "
            f"{min_displacement_px:.3g} px; is the bed moving, or is the recording long enough?"
        )
    prof["depth_mm"] = calibration.h_b_mm - prof["z_mm"]
    prof.attrs["per_gap"] = per_gap
    cols = ["z_mm", "depth_mm", "u_m_s", "u_std_m_s", "n_vectors", "gap_frames", "y_px"]
    return prof[[*cols, "reliable", *_ROW_EXTRA]]


def default_fit_range(
    profile: pd.DataFrame, d_s_mm: float, fit_min_depth_ds: float = 0.5
) -> tuple[float, float]:
    """Depths [mm] of the exponential fit: from ``fit_min_depth_ds`` grain diameters below the bed
    line to the deepest reliable row.

    Within about half a grain of the bed line a row sees only the lower rims of grains whose centres
    lie below it (there are no grains above), so it moves slower than the grain-centre velocity the
    exponential law describes; those rows are reported as measured but kept out of the fit.

    Parameters
    ----------
    profile : DataFrame
        ``depth_mm, u_m_s`` and optionally ``reliable`` (:func:`velocity_profile`).
    d_s_mm : float
        Bed-grain diameter [mm].
    fit_min_depth_ds : float
        Shallowest fitted depth [d_s].

    Raises
    ------
    ValueError
        If no reliable row lies below the shallowest fitted depth.
    """
    lo = float(fit_min_depth_ds) * float(d_s_mm)
    ok = np.isfinite(profile["u_m_s"].to_numpy(float)) & (profile["depth_mm"].to_numpy() >= lo)
    if "reliable" in profile:
        ok &= profile["reliable"].to_numpy(bool)
    if not ok.any():
        raise ValueError(
            f"default_fit_range: no reliable profile row deeper than {lo:g} mm "
            f"({fit_min_depth_ds:g} d_s below the bed line); the profile has "
            f"{int(np.isfinite(profile['u_m_s']).sum())} finite rows"
        )
    return lo, float(profile["depth_mm"].to_numpy()[ok].max())


# --------------------------------------------------------------------------------------------------
# Exponential fit
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ExponentialFit:
    """``u = u_b exp(-(h_b - z) / lambda)`` fitted near the bed surface.

    Attributes
    ----------
    u_b_m_s : float
        Velocity at the bed line [m/s].
    lambda_mm : float
        e-folding depth [mm].
    depth_range_mm : (float, float)
        Depths of the shallowest and deepest rows used [mm].
    r2 : float
        Coefficient of determination of the fit of ln u.
    n_rows : int
        Rows used.
    """

    u_b_m_s: float
    lambda_mm: float
    depth_range_mm: tuple[float, float]
    r2: float
    n_rows: int

    def u_m_s(self, depth_mm: np.ndarray) -> np.ndarray:
        """The fitted velocity at ``depth_mm`` [m/s]."""
        return self.u_b_m_s * np.exp(-np.asarray(depth_mm, dtype=float) / self.lambda_mm)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["depth_range_mm"] = [float(v) for v in self.depth_range_mm]
        return d


def fit_velocity_profile(
    profile: pd.DataFrame,
    *,
    depth_range_mm: tuple[float, float] | None = None,
    min_vectors_row: int = 1,
) -> ExponentialFit:
    """Least-squares fit of ln u = ln u_b - depth / lambda.

    Parameters
    ----------
    profile : DataFrame
        ``depth_mm, u_m_s`` (and ``n_vectors``), e.g. :func:`velocity_profile`.
    depth_range_mm : (float, float), optional
        Depths to use [mm]; default from the bed line (depth 0) to the deepest usable row (the
        ``velocity`` stage passes :func:`default_fit_range`). Rows marked ``reliable = False``
        are never used.
    min_vectors_row : int
        Rows with fewer vectors are not used.

    Returns
    -------
    ExponentialFit

    Raises
    ------
    ValueError
        If fewer than 3 usable rows (positive, finite u) lie in the range, or the fitted profile
        does not decrease into the bed.
    """
    d = profile["depth_mm"].to_numpy(float)
    u = profile["u_m_s"].to_numpy(float)
    use = np.isfinite(u) & (u > 0) & np.isfinite(d)
    if "reliable" in profile:
        use &= profile["reliable"].to_numpy(bool)
    if "n_vectors" in profile:
        use &= profile["n_vectors"].to_numpy() >= min_vectors_row
    lo, hi = (0.0, np.inf) if depth_range_mm is None else depth_range_mm
    use &= (d >= lo) & (d <= hi)
    if use.sum() < 3:
        raise ValueError(
            f"fit_velocity_profile: {int(use.sum())} usable profile row(s) with depth in "
            f"[{lo:g}, {hi:g}] mm (finite u > 0, >= {min_vectors_row} vectors); expected at least 3"
        )
    slope, intercept = np.polyfit(d[use], np.log(u[use]), 1)
    if slope >= 0:
        raise ValueError(
            f"fit_velocity_profile: ln u grows with depth (slope {slope:.3g} 1/mm over "
            f"{int(use.sum())} rows); expected a profile decreasing into the bed"
        )
    resid = np.log(u[use]) - (intercept + slope * d[use])
    ss_tot = np.sum((np.log(u[use]) - np.log(u[use]).mean()) ** 2)
    r2 = 1.0 - np.sum(resid**2) / ss_tot if ss_tot > 0 else float("nan")
    return ExponentialFit(
        u_b_m_s=float(np.exp(intercept)),
        lambda_mm=float(-1.0 / slope),
        depth_range_mm=(float(d[use].min()), float(d[use].max())),
        r2=float(r2),
        n_rows=int(use.sum()),
    )


def fit_rows(profile: pd.DataFrame, fit: ExponentialFit, *, min_vectors_row: int = 1) -> np.ndarray:
    """The rows of ``profile`` an exponential fit used (the ``in_fit`` column of the profile).

    Reliable rows with ``u > 0``, at least ``min_vectors_row`` vectors, in ``fit.depth_range_mm``:
    the rows :func:`fit_velocity_profile` selects, given the range it was passed.

    Returns
    -------
    (n,) bool ndarray
    """
    lo, hi = fit.depth_range_mm
    return (
        profile["reliable"].to_numpy(bool)
        & (profile["depth_mm"] >= lo).to_numpy()
        & (profile["depth_mm"] <= hi).to_numpy()
        & (profile["n_vectors"] >= min_vectors_row).to_numpy()
        & (profile["u_m_s"] > 0).to_numpy()
    )


# --------------------------------------------------------------------------------------------------
# Derived profiles
# --------------------------------------------------------------------------------------------------


def derived_profiles(
    profile: pd.DataFrame,
    exp: Experiment,
    *,
    window_mm: float | None = None,
    settings: VelocitySettings | None = None,
) -> pd.DataFrame:
    """Shear rate, granular pressure, inertial numbers, mu(I) and granular viscosity.

    The shear rate is ``du/dz = u d(ln u)/dz`` with the slope of ln u from a centred rolling linear
    regression over ``window_mm`` (default one d_s): exact for an exponential profile whatever the
    window, and far less noisy than differencing u row by row.

    Parameters
    ----------
    profile : DataFrame
        ``z_mm, depth_mm, u_m_s``.
    exp : Experiment
        Grains (d_s, d_l, rho_p, phi_max) and fluid (rho_f).
    window_mm : float, optional
        Regression window [mm].
    settings : VelocitySettings, optional
        mu(I) coefficients (default ``exp.processing.velocity``).

    Returns
    -------
    DataFrame
        A copy of ``profile`` with ``shear_rate_1_s, pressure_pa, I_s, I_l, mu, eta_pa_s`` added
        (I, mu, eta NaN at and above the bed line, where p = 0).
    """
    s = settings or exp.processing.velocity
    out = profile.copy().sort_values("z_mm").reset_index(drop=True)
    z_m = out["z_mm"].to_numpy(float) * 1e-3
    u = out["u_m_s"].to_numpy(float)
    dz_mm = np.nanmedian(np.abs(np.diff(out["z_mm"].to_numpy(float)))) if len(out) > 1 else 1.0
    win_mm = exp.grains.d_s_mm if window_mm is None else window_mm
    w = max(3, round(win_mm / dz_mm) | 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        lnu = np.where(u > 0, np.log(u), np.nan)
    frame = pd.DataFrame({"z": np.where(np.isfinite(lnu), z_m, np.nan), "y": lnu})
    frame["zy"] = frame["z"] * frame["y"]
    frame["zz"] = frame["z"] ** 2
    roll = frame.rolling(w, center=True, min_periods=max(3, w // 2)).mean()
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (roll["zy"] - roll["z"] * roll["y"]) / (roll["zz"] - roll["z"] ** 2)
    gdot = np.where(np.isfinite(lnu), u * slope.to_numpy(), np.nan)
    depth_m = out["depth_mm"].to_numpy(float) * 1e-3
    p = rheology.granular_pressure(depth_m, exp.grains.phi_max, exp.grains.rho_p, exp.fluid.rho_f)
    i_s = rheology.inertial_number(gdot, p, exp.grains.d_s_m, exp.grains.rho_p)
    i_l = rheology.inertial_number(gdot, p, exp.grains.d_l_m, exp.grains.rho_p)
    mu = rheology.friction_coefficient(i_s, mu_s=s.mu_s, mu_2=s.mu_2, I_0=s.I_0)
    eta = rheology.granular_viscosity(mu, p, gdot)
    out["shear_rate_1_s"] = gdot
    out["pressure_pa"] = p
    out["I_s"] = i_s
    out["I_l"] = i_l
    out["mu"] = mu
    out["eta_pa_s"] = eta
    return out.sort_values("z_mm", ascending=False).reset_index(drop=True)


def inertial_band(derived: pd.DataFrame, levels: Sequence[float] = BAND_LEVELS) -> dict:
    """Depths [mm] where I_s first falls below each level going down from the bed line.

    Interpolated linearly in ln I between the bracketing rows; None when the profile does not
    reach the level.

    Returns
    -------
    dict
        ``{"depth_I_s_0p01_mm": ..., "depth_I_s_0p001_mm": ...}`` for the default levels.
    """
    df = derived[np.isfinite(derived["I_s"]) & (derived["I_s"] > 0) & (derived["depth_mm"] > 0)]
    df = df.sort_values("depth_mm")
    d, li = df["depth_mm"].to_numpy(float), np.log(df["I_s"].to_numpy(float))
    out = {}
    for level in levels:
        key = "depth_I_s_" + f"{level:g}".replace(".", "p") + "_mm"
        below = np.flatnonzero(li < math.log(level))
        if len(below) == 0:
            out[key] = None
            continue
        k = int(below[0])
        if k == 0:
            out[key] = float(d[0])
            continue
        t = (math.log(level) - li[k - 1]) / (li[k] - li[k - 1])
        out[key] = float(d[k - 1] + t * (d[k] - d[k - 1]))
    return out


# --------------------------------------------------------------------------------------------------
# The measurement of a recording
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ProfileMeasurement:
    """What :func:`measure_profile` returns: every quantity of the profile, computed once.

    Attributes
    ----------
    accumulation : FlowAccumulation
        The optical-flow vectors of the recording, per gap (mean image, pairs, gaps).
    calibration : Calibration
        The image-to-physical conversion used (z origin, bed line).
    profile : DataFrame
        The merged profile (:func:`velocity_profile`; ``attrs["per_gap"]``: the gap profiles).
    fit : ExponentialFit
        The exponential fit near the bed surface.
    derived : DataFrame
        ``profile`` with the derived columns (:func:`derived_profiles`) and ``in_fit``: the
        table of ``velocity_profile.csv`` (:data:`PROFILE_COLUMNS`).
    inertial_band : dict
        The depths where I_s crosses :data:`BAND_LEVELS` (:func:`inertial_band`).
    flow_params : FlowParams
        The optical-flow parameters in pixels (:func:`flume.velocity.flowfield.flow_params`).
    kernel_sigma_px : float
        The interpolation kernel width [px] (:func:`kernel_sigma_px`).
    ptv : DataFrame or None
        The PTV profile of the tracked opaque beads (:func:`flume.velocity.ptv.ptv_profile`), when
        enough tracks were given.
    ptv_check : dict or None
        Its agreement with the flow profile (:func:`flume.velocity.ptv.check_flow_profile`).
    """

    accumulation: FlowAccumulation
    calibration: Calibration
    profile: pd.DataFrame
    fit: ExponentialFit
    derived: pd.DataFrame
    inertial_band: dict
    flow_params: FlowParams
    kernel_sigma_px: float
    ptv: pd.DataFrame | None = None
    ptv_check: dict | None = None

    @property
    def n_rows(self) -> int:
        """The profile rows with a finite velocity."""
        return int(np.isfinite(self.profile["u_m_s"]).sum())

    @property
    def per_gap(self) -> pd.DataFrame | None:
        """The per-gap profiles (:func:`gap_profiles`), for the figures."""
        return self.profile.attrs.get("per_gap")


def profile_options(exp: Experiment, settings: VelocitySettings | None = None) -> dict:
    """The keyword arguments of :func:`velocity_profile` from the experiment and its settings
    (kernel, merge limits in pixels, row statistic), as :func:`measure_profile` passes them."""
    s = settings or exp.processing.velocity
    return {
        "sigma_px": kernel_sigma_px(exp, s),
        "min_displacement_px": s.min_displacement_px,
        "max_shear_px": s.max_shear_px,
        "support_px": s.win_size_px + exp.d_s_px,
        "min_vectors_row": s.min_vectors_row,
        "min_pairs": s.min_pairs_gap,
        "smooth_rows": round(exp.d_s_px / s.grid_step_px) | 1,
        "trim": s.row_trim,
        "d_s_px": exp.d_s_px,
    }


def measure_profile(
    exp: Experiment,
    recording: FrameSequence,
    *,
    bed_row_px: float,
    settings: VelocitySettings | None = None,
    tracks: pd.DataFrame | None = None,
    progress: bool = False,
) -> ProfileMeasurement:
    """The granular velocity profile of an open recording and every quantity derived from it,
    without writing anything.

    Parameters
    ----------
    exp : Experiment
    recording : FrameSequence
        The frames (:func:`flume.io.open_recording`, or :class:`flume.io.ArrayRecording`).
    bed_row_px : float
        Mean bed-line row [px, full frame].
    settings : VelocitySettings, optional
        Default ``exp.processing.velocity``.
    tracks : DataFrame, optional
        ``tracks.csv`` of the track stage; with at least :data:`MIN_PTV_TRACKS` tracks the PTV
        profile of the opaque beads is measured and compared with the flow profile.
    progress : bool
        Show a progress bar.

    Returns
    -------
    ProfileMeasurement
    """
    s = settings or exp.processing.velocity
    gap_list = s.gaps or default_gaps(len(recording), s.max_gap, min_pairs=s.min_pairs_gap)
    params = flow_params(exp, s)
    sigma = kernel_sigma_px(exp, s)
    acc = accumulate_vectors(
        recording,
        params,
        gaps=gap_list,
        pairs=s.pairs,
        step_px=s.grid_step_px,
        progress=progress,
    )
    cal = Calibration.from_experiment(exp, recording.frame_shape[1], bed_row_px=bed_row_px)
    prof = velocity_profile(acc, cal, **profile_options(exp, s))
    fit_range = default_fit_range(prof, exp.grains.d_s_mm, s.fit_min_depth_ds)
    fit = fit_velocity_profile(prof, depth_range_mm=fit_range, min_vectors_row=s.min_vectors_row)
    der = derived_profiles(prof, exp, settings=s)
    der["in_fit"] = fit_rows(der, fit, min_vectors_row=s.min_vectors_row)
    ptv = _ptv_check(exp, tracks, cal, der)
    return ProfileMeasurement(
        acc,
        cal,
        prof,
        fit,
        der,
        inertial_band(der),
        params,
        sigma,
        None if ptv is None else ptv[0],
        None if ptv is None else ptv[1],
    )


def _ptv_check(
    exp: Experiment, tracks: pd.DataFrame | None, cal: Calibration, profile: pd.DataFrame
) -> tuple[pd.DataFrame, dict] | None:
    """PTV profile of the opaque beads in ``tracks`` and its agreement with the flow profile.

    Only when the track stage followed many beads (``--mode all``, mixtures): at least
    :data:`MIN_PTV_TRACKS` tracks. Heights are recomputed from ``y_px`` with this profile's
    calibration, so both profiles share one z origin. Bins are half an opaque-bead diameter high.
    """
    if tracks is None or "particle" not in tracks or tracks["particle"].nunique() < MIN_PTV_TRACKS:
        return None
    tracks = tracks.assign(z_mm=cal.z_mm(tracks["y_px"].to_numpy(float)))
    try:
        return check_flow_profile(
            tracks,
            profile,
            h_b_mm=cal.h_b_mm,
            bin_mm=0.5 * exp.grains.d_l_mm,
            # below 5 px per second the few steps of a bin are dominated by the centre noise
            min_u_m_s=5.0 * exp.recording.mm_per_px / 1000.0,
        )
    except ValueError as exc:
        log.warning("%s: no PTV check of the profile: %s", exp.name, exc)
        return None
