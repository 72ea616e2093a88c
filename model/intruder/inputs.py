"""Inputs of the intruder model: velocity profiles of the bed and run-directory readers.

A profile gives, at a depth below the bed line, the bed velocity u_s [m/s], the shear rate
gdot = du_s/dz [1/s] and their logarithmic depth derivatives (for the analytic Jacobian).

- :class:`ExponentialProfile`: u_s = u_b exp(-depth / lambda), gdot = u_s / lambda
  (:meth:`ExponentialProfile.from_arrays` fits one through points; the fit of a measured profile
  table with its quality is :func:`flume.velocity.profile.fit_velocity_profile`).
- :class:`MeasuredProfile`: the measured u_s(z), interpolated log-linearly (ln u piecewise linear in
  depth, as the profile is exponential at first order). The shear rate at the nodes is
  u d(ln u)/dz by central differences (exact on an exponential profile) and is interpolated
  log-linearly too, so that it is continuous. Below the deepest measured point (and between the
  shallowest point and the bed line) the fitted e-folding length extends the profile, anchored on
  the end node so that u and gdot stay continuous; such depths are flagged ``extrapolated``.
"""

from __future__ import annotations

import bisect
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy.optimize import isotonic_regression
from scipy.stats import spearmanr

from flume.config import Experiment, load_experiment
from flume.material import Material
from flume.rundir import read_json

__all__ = [
    "PROFILES",
    "ExponentialProfile",
    "MeasuredProfile",
    "ProfileSample",
    "RunInputs",
    "initial_position",
    "load_run",
    "read_intruder",
    "read_velocity_profile",
]

log = logging.getLogger(__name__)

#: bed profiles :func:`load_run` can hand to the model: the measured one or its exponential fit
PROFILES = ("measured", "fit")


class ProfileSample(NamedTuple):
    """Profile quantities at some depths (arrays of the depth's shape)."""

    u_m_s: np.ndarray  #: bed velocity u_s [m/s]
    shear_rate_1_s: np.ndarray  #: gdot = du_s/dz [1/s]
    dlnu_ddepth: np.ndarray  #: d ln(u_s) / d depth [1/m]
    dlngdot_ddepth: np.ndarray  #: d ln(gdot) / d depth [1/m]
    extrapolated: np.ndarray  #: bool, outside the measured depth range


@dataclass(frozen=True)
class ExponentialProfile:
    """u_s(depth) = u_b exp(-depth / lambda).

    Parameters
    ----------
    u_b_m_s : float
        Velocity at the bed line [m/s], > 0.
    lambda_m : float
        e-folding length [m], > 0.
    """

    u_b_m_s: float
    lambda_m: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.u_b_m_s) and self.u_b_m_s > 0):
            raise ValueError(f"ExponentialProfile: u_b_m_s = {self.u_b_m_s!r}, expected > 0 m/s")
        if not (np.isfinite(self.lambda_m) and self.lambda_m > 0):
            raise ValueError(
                f"ExponentialProfile: lambda_m = {self.lambda_m!r}, expected > 0 m (a profile "
                "decreasing into the bed)"
            )

    @property
    def length_scale_m(self) -> float:
        """Shortest length over which the profile varies [m]."""
        return self.lambda_m

    def depth_limits_m(self) -> tuple[float, float]:
        """Depth range [m] where the profile may be evaluated."""
        return 0.0, np.inf

    def evaluate(self, depth_m: np.ndarray | float) -> ProfileSample:
        d = np.asarray(depth_m, dtype=float)
        u = self.u_b_m_s * np.exp(-d / self.lambda_m)
        slope = np.full_like(d, -1.0 / self.lambda_m)
        return ProfileSample(u, u / self.lambda_m, slope, slope, np.zeros(d.shape, dtype=bool))

    def evaluate_scalar(self, depth_m: float) -> tuple[float, float, float, float]:
        """(u, gdot, dlnu/ddepth, dlngdot/ddepth) at one depth, with :mod:`math` (fast path)."""
        u = self.u_b_m_s * math.exp(-depth_m / self.lambda_m)
        s = -1.0 / self.lambda_m
        return u, u / self.lambda_m, s, s

    def describe(self) -> dict:
        return {"kind": "exponential", "u_b_m_s": self.u_b_m_s, "lambda_m": self.lambda_m}

    @classmethod
    def from_arrays(cls, depth_m: np.ndarray, u_m_s: np.ndarray) -> ExponentialProfile:
        """Log-linear least-squares fit ln u = ln u_b - depth / lambda through the finite,
        positive points (SI; used to extend a :class:`MeasuredProfile` beyond its nodes).

        Raises
        ------
        ValueError
            Fewer than 2 usable points, or a fitted profile that does not decrease into the bed.
        """
        d = np.asarray(depth_m, dtype=float)
        u = np.asarray(u_m_s, dtype=float)
        ok = np.isfinite(d) & np.isfinite(u) & (u > 0)
        if ok.sum() < 2:
            raise ValueError(
                f"ExponentialProfile.from_arrays: {int(ok.sum())} usable rows (finite u > 0); "
                "need at least 2"
            )
        slope, intercept = np.polyfit(d[ok], np.log(u[ok]), 1)
        if not slope < 0:
            raise ValueError(
                f"ExponentialProfile.from_arrays: fitted d ln(u)/d depth = {slope:.4g} 1/m >= 0; "
                "the profile does not decrease into the bed"
            )
        return cls(float(np.exp(intercept)), float(-1.0 / slope))


@dataclass(frozen=True)
class MeasuredProfile:
    """A measured bed-velocity profile, interpolated log-linearly (see the module docstring).

    Build it with :meth:`from_arrays` or :meth:`from_dataframe`.

    Attributes
    ----------
    depth_m, u_m_s, shear_rate_1_s : ndarray
        Node depths (increasing, below the bed line positive) [m], velocities [m/s], shear rates
        [1/s] of the measured rows used.
    fit : ExponentialProfile
        The fitted exponential whose e-folding length extends the profile beyond the nodes.
    max_extrapolation_m : float
        How far below the deepest node the profile may be extrapolated [m].
    """

    depth_m: np.ndarray
    u_m_s: np.ndarray
    shear_rate_1_s: np.ndarray
    fit: ExponentialProfile
    max_extrapolation_m: float
    source: str = "<arrays>"
    _knots: tuple = field(default=(), repr=False, compare=False)

    @classmethod
    def from_arrays(
        cls,
        depth_m: np.ndarray,
        u_m_s: np.ndarray,
        *,
        fit: ExponentialProfile | None = None,
        max_extrapolation_lambdas: float = 5.0,
        source: str = "<arrays>",
        weights: np.ndarray | None = None,
    ) -> MeasuredProfile:
        """Validate and build a measured profile.

        Parameters
        ----------
        depth_m, u_m_s : array_like
            Depth below the bed line [m] and bed velocity [m/s] of each row; rows with NaN or
            non-positive u are skipped (no data).
        fit : ExponentialProfile, optional
            The fitted exponential (e.g. from ``summary.json``); fitted here when omitted.
        max_extrapolation_lambdas : float
            Extrapolation allowed below the deepest node, in fitted e-folding lengths.
        source : str
            Name used in error messages (e.g. the CSV path).
        weights : array_like, optional
            Confidence of each row (e.g. inverse variance of its mean); used when measurement
            noise makes the profile locally non-monotonic.

        Raises
        ------
        ValueError
            Fewer than 3 usable rows, duplicated depths, or a profile that does not decrease
            into the bed (the message names the depth where it increases).

        Notes
        -----
        A measured profile is noisy: a row may be slightly faster than the one above it. The model
        needs a positive shear rate everywhere, so such local inversions are removed by a weighted
        isotonic (monotone decreasing) regression of ln u on depth, and a warning says how many rows
        it pooled. A profile whose overall trend is not a decrease (Spearman rank correlation of u
        with depth above -0.8) is rejected instead: smoothing would hide bad data.
        """
        d = np.asarray(depth_m, dtype=float)
        u = np.asarray(u_m_s, dtype=float)
        if d.shape != u.shape or d.ndim != 1:
            raise ValueError(
                f"{source}: depth_m {d.shape} and u_m_s {u.shape} must be 1-D of the same length"
            )
        w = np.ones_like(d) if weights is None else np.asarray(weights, dtype=float)
        ok = np.isfinite(d) & np.isfinite(u) & (u > 0) & np.isfinite(w) & (w > 0)
        d, u, w = d[ok], u[ok], w[ok]
        order = np.argsort(d, kind="stable")
        d, u, w = d[order], u[order], w[order]
        if d.size < 3:
            raise ValueError(f"{source}: {d.size} rows with finite u > 0; need at least 3")
        if np.any(np.diff(d) <= 0):
            i = int(np.flatnonzero(np.diff(d) <= 0)[0])
            raise ValueError(f"{source}: duplicated depth {d[i] * 1e3:.4g} mm in the profile")
        # Only the bed (and one row above the bed line, for interpolation at depth 0) matters.
        first = max(int(np.searchsorted(d, 0.0)) - 1, 0)
        d, u, w = d[first:], u[first:], w[first:]
        if d.size < 3:
            raise ValueError(
                f"{source}: {d.size} usable rows below the bed line; need at least 3 (is depth_mm "
                "positive into the bed?)"
            )
        bad = np.flatnonzero(np.diff(u) >= 0)
        if bad.size and spearmanr(d, u).statistic <= -0.8:
            d, u = _monotone_decreasing(d, u, w)
            log.warning(
                "%s: %d local inversion(s) of the velocity profile removed by isotonic regression "
                "(%d nodes kept)",
                source,
                bad.size,
                d.size,
            )
            bad = np.flatnonzero(np.diff(u) >= 0)
        if d.size < 3:
            raise ValueError(f"{source}: {d.size} usable rows after smoothing; need at least 3")
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"{source}: the velocity profile does not decrease into the bed: u = "
                f"{u[i]:.4g} m/s at depth {d[i] * 1e3:.4g} mm but {u[i + 1]:.4g} m/s at "
                f"{d[i + 1] * 1e3:.4g} mm; expected u strictly decreasing with depth (smooth the "
                "profile or use its exponential fit)"
            )
        gdot = -u * np.gradient(np.log(u), d)
        if np.any(gdot <= 0):
            i = int(np.flatnonzero(gdot <= 0)[0])
            raise ValueError(f"{source}: shear rate {gdot[i]:.4g} 1/s <= 0 at {d[i] * 1e3:.4g} mm")
        if fit is None:
            below = d >= 0
            fit = (
                ExponentialProfile.from_arrays(d[below], u[below])
                if below.sum() >= 2
                else ExponentialProfile.from_arrays(d, u)
            )
        ext = max_extrapolation_lambdas * fit.lambda_m
        # Extended knots: the fitted e-folding length continues both ends, anchored on the nodes.
        span = max(d[-1], 0.0) + ext + fit.lambda_m
        kd = np.concatenate([[d[0] - span], d, [d[-1] + span]])
        slope = -span / fit.lambda_m
        ku = np.concatenate([[np.log(u[0]) - slope], np.log(u), [np.log(u[-1]) + slope]])
        kg = np.concatenate([[np.log(gdot[0]) - slope], np.log(gdot), [np.log(gdot[-1]) + slope]])
        lists = (kd.tolist(), ku.tolist(), kg.tolist())
        return cls(d, u, gdot, fit, ext, source, (kd, ku, kg, lists))

    @classmethod
    def from_dataframe(
        cls,
        df: pd.DataFrame,
        *,
        fit: ExponentialProfile | None = None,
        max_extrapolation_lambdas: float = 5.0,
        source: str = "<DataFrame>",
    ) -> MeasuredProfile:
        """From a ``velocity_profile.csv`` table (columns ``depth_mm`` and ``u_m_s``)."""
        missing = {"depth_mm", "u_m_s"} - set(df.columns)
        if missing:
            raise ValueError(f"{source}: missing column(s) {sorted(missing)}")
        weights = None
        if {"u_std_m_s", "n_vectors"} <= set(df.columns):
            # inverse variance of ln(u) of the row mean: (u / se)^2 with se = std / sqrt(n)
            se = df["u_std_m_s"].to_numpy(float) / np.sqrt(
                df["n_vectors"].clip(lower=1).to_numpy(float)
            )
            with np.errstate(divide="ignore", invalid="ignore"):
                weights = np.where(se > 0, (df["u_m_s"].to_numpy(float) / se) ** 2, np.nan)
        return cls.from_arrays(
            df["depth_mm"].to_numpy(float) * 1e-3,
            df["u_m_s"].to_numpy(float),
            weights=weights,
            fit=fit,
            max_extrapolation_lambdas=max_extrapolation_lambdas,
            source=source,
        )

    @property
    def length_scale_m(self) -> float:
        """Shortest local e-folding length of u over the nodes and the fit [m]."""
        local = 1.0 / np.max(np.abs(np.diff(np.log(self.u_m_s)) / np.diff(self.depth_m)))
        return float(min(local, self.fit.lambda_m))

    def depth_limits_m(self) -> tuple[float, float]:
        """Depth range [m] where the profile may be evaluated (nodes plus extrapolation)."""
        return min(self.depth_m[0], 0.0), float(self.depth_m[-1] + self.max_extrapolation_m)

    def evaluate(self, depth_m: np.ndarray | float) -> ProfileSample:
        d = np.asarray(depth_m, dtype=float)
        kd, ku, kg, _ = self._knots
        # Hand-written piecewise log-linear evaluation: np.interp gives no segment slopes, which
        # the analytic Jacobian needs.
        i = np.clip(np.searchsorted(kd, d) - 1, 0, kd.size - 2)
        h = kd[i + 1] - kd[i]
        su = (ku[i + 1] - ku[i]) / h
        sg = (kg[i + 1] - kg[i]) / h
        u = np.exp(ku[i] + su * (d - kd[i]))
        g = np.exp(kg[i] + sg * (d - kd[i]))
        ext = (d > self.depth_m[-1]) | (d < self.depth_m[0])
        return ProfileSample(u, g, su, sg, ext)

    def evaluate_scalar(self, depth_m: float) -> tuple[float, float, float, float]:
        """(u, gdot, dlnu/ddepth, dlngdot/ddepth) at one depth (pure-Python fast path of
        :meth:`evaluate` for the implicit solver's many single-point calls)."""
        kd, ku, kg = self._knots_list
        i = min(max(bisect.bisect_left(kd, depth_m) - 1, 0), len(kd) - 2)
        h = kd[i + 1] - kd[i]
        su = (ku[i + 1] - ku[i]) / h
        sg = (kg[i + 1] - kg[i]) / h
        dd = depth_m - kd[i]
        return math.exp(ku[i] + su * dd), math.exp(kg[i] + sg * dd), su, sg

    @property
    def _knots_list(self) -> tuple[list, list, list]:
        return self._knots[3]

    def describe(self) -> dict:
        return {
            "kind": "measured",
            "source": self.source,
            "n_nodes": int(self.depth_m.size),
            "depth_range_mm": [float(self.depth_m[0] * 1e3), float(self.depth_m[-1] * 1e3)],
            "extrapolation": {
                "u_b_m_s": self.fit.u_b_m_s,
                "lambda_m": self.fit.lambda_m,
                "max_below_deepest_m": self.max_extrapolation_m,
            },
        }


# ---------------------------------------------------------------------------------------------
# Run directory readers


def read_velocity_profile(run_dir: str | Path) -> tuple[pd.DataFrame, ExponentialProfile | None]:
    """Read ``velocity_profile.csv`` and the fitted exponential of ``summary.json`` (if any)."""
    run = Path(run_dir)
    path = run / "velocity_profile.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (run the `velocity` stage first)")
    df = pd.read_csv(path)
    fit = None
    summary = run / "summary.json"
    if summary.is_file():
        vf = read_json(summary).get("velocity_fit")
        if vf:
            try:
                fit = ExponentialProfile(float(vf["u_b_m_s"]), float(vf["lambda_mm"]) * 1e-3)
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(
                    f"{summary}: velocity_fit = {vf!r} lacks valid u_b_m_s / lambda_mm ({exc})"
                ) from exc
    return df, fit


def read_intruder(run_dir: str | Path) -> pd.DataFrame:
    """Read ``intruder.csv`` (columns t_s, x_mm, z_mm, depth_mm at least), sorted by time."""
    path = Path(run_dir) / "intruder.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: not found (run the `track` stage first)")
    df = pd.read_csv(path)
    missing = {"t_s", "x_mm", "z_mm", "depth_mm"} - set(df.columns)
    if missing:
        raise ValueError(f"{path}: missing column(s) {sorted(missing)}")
    df = df.dropna(subset=["t_s", "x_mm", "z_mm", "depth_mm"]).sort_values("t_s")
    if df.empty:
        raise ValueError(f"{path}: no row with finite t_s, x_mm, z_mm, depth_mm")
    return df.reset_index(drop=True)


def initial_position(intruder: pd.DataFrame, n_start: int = 5) -> dict[str, float]:
    """Measured start of the intruder: median over its first ``n_start`` detections.

    The median damps the detection noise of a single frame. Returns t_s, x_mm, z_mm, depth_mm.
    """
    head = intruder.iloc[: max(int(n_start), 1)]
    return {k: float(head[k].median()) for k in ("t_s", "x_mm", "z_mm", "depth_mm")}


@dataclass(frozen=True)
class RunInputs:
    """Everything :func:`model.predict` needs from a run directory."""

    run_dir: Path
    profile: ExponentialProfile | MeasuredProfile
    z_bed_mm: float  #: bed-line elevation in the run's z coordinate [mm]
    intruder: pd.DataFrame | None
    experiment: Experiment
    experiment_file: Path

    @property
    def material(self) -> Material:
        """The experiment's grains, intruder and fluid."""
        return Material.from_experiment(self.experiment)


def _experiment_file(run: Path, config: str | Path | None) -> Path:
    if config is not None:
        return Path(config)
    settings = run / "settings.json"
    if not settings.is_file():
        raise FileNotFoundError(
            f"{settings}: not found; pass the experiment file explicitly (--config EXPERIMENT.toml)"
        )
    value = read_json(settings).get("experiment_file")
    if not value:
        raise ValueError(
            f"{settings}: no key 'experiment_file'; pass --config EXPERIMENT.toml explicitly"
        )
    return Path(value)


def load_run(
    run_dir: str | Path,
    *,
    config: str | Path | None = None,
    need_intruder: bool = True,
    profile: str = "measured",
    max_extrapolation_lambdas: float = 5.0,
) -> RunInputs:
    """Read a run directory: profile, bed line, intruder trajectory and experiment settings.

    Parameters
    ----------
    run_dir : path
        The run directory (``velocity_profile.csv`` required; ``intruder.csv`` if
        ``need_intruder``; ``settings.json`` unless ``config`` is given).
    config : path, optional
        Experiment TOML to use instead of the one recorded in ``settings.json``.
    need_intruder : bool
        Whether ``intruder.csv`` must exist (not needed with an explicit start depth).
    profile : {"measured", "fit"}
        The bed profile handed to the model: the measured one (:class:`MeasuredProfile`, log-linear
        interpolation) or its fitted exponential (:class:`ExponentialProfile`).
    max_extrapolation_lambdas : float
        Extrapolation allowed below the deepest measured row, in fitted e-folding lengths.
    """
    if profile not in PROFILES:
        raise ValueError(f"profile = {profile!r}; expected one of {', '.join(PROFILES)}")
    run = Path(run_dir)
    if not run.is_dir():
        raise FileNotFoundError(f"{run}: run directory not found")
    df, fit = read_velocity_profile(run)
    csv = run / "velocity_profile.csv"
    for col in ("z_mm", "depth_mm", "u_m_s"):
        if col not in df.columns:
            raise ValueError(f"{csv}: missing column {col!r}")
    z_bed = (df["z_mm"] + df["depth_mm"]).to_numpy(float)
    z_bed = z_bed[np.isfinite(z_bed)]
    if z_bed.size == 0 or np.ptp(z_bed) > 1e-6 * max(1.0, float(np.abs(z_bed).max())):
        raise ValueError(f"{csv}: z_mm + depth_mm is not one constant bed-line elevation")
    measured = MeasuredProfile.from_dataframe(
        df, fit=fit, max_extrapolation_lambdas=max_extrapolation_lambdas, source=str(csv)
    )
    intruder = None
    if need_intruder or (run / "intruder.csv").is_file():
        intruder = read_intruder(run)
    exp_file = _experiment_file(run, config)
    exp = load_experiment(exp_file)
    bed = measured if profile == "measured" else measured.fit
    return RunInputs(run, bed, float(z_bed[0]), intruder, exp, exp_file)


def _monotone_decreasing(
    d: np.ndarray, u: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted isotonic regression of ln u, decreasing with depth; each pooled block of rows
    becomes one node at its weighted mean depth, so the result is strictly decreasing."""
    res = isotonic_regression(np.log(u), weights=w, increasing=False)
    starts = np.asarray(res.blocks[:-1])
    sums = np.add.reduceat(w * d, starts)
    depth = sums / np.add.reduceat(w, starts)
    log_u = np.asarray(res.x)[starts]
    keep = np.concatenate([[True], np.diff(log_u) < 0])
    return depth[keep], np.exp(log_u[keep])
