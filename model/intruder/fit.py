"""Least-squares estimation of the streamwise drift beta (and optionally S_r0) on measured
trajectories — beyond the thesis, which tuned beta = 0.9 by hand (IV.7.3).

Residuals
---------
For each repetition the model starts at the measured start (median of the first detections) and
the residuals are z_measured - z_model at the measured abscissae x, in mm, over the rise (centre
below the bed line). The model z(x) is held at the start depth before its first x and at the bed
line after its last one.

Identifiability: on the slow manifold of the ``rousseau`` closure dz/dx = S_r0 d_l /
(mu C_0 (1 - beta) lambda), so z(x) only fixes S_r0 / (1 - beta). Fitting S_r0 as well
(``fit_sr0=True``) therefore adds the residuals of z(t) (time from the start), which fix S_r0
(w is proportional to S_r0) and so separate both.

Uncertainty
-----------
- ``jacobian``: s^2 (J^T J)^-1 from the least-squares Jacobian, s^2 = SSR / (n - p). It assumes
  independent residuals, which the points of one trajectory are not.
- ``autocorrelation``: the same, inflated by sqrt(n / n_eff) with n_eff = n (1 - r1) / (1 + r1)
  from the lag-1 autocorrelation r1 of the residuals (AR(1) effective sample size).
- ``bootstrap``: with 3 or more repetitions, the standard deviation of the estimates refitted on
  repetitions resampled with replacement (the repetitions are the independent units). Reported
  as the primary uncertainty when available, else ``autocorrelation``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from scipy.optimize import least_squares
from tqdm import tqdm

from flume.material import Material
from model.closures import ModelParameters
from model.intruder.equations import SolverOptions
from model.intruder.inputs import ExponentialProfile, MeasuredProfile, RunInputs, initial_position
from model.intruder.prediction import Prediction, Start, predict

__all__ = [
    "FitResult",
    "TrajectoryData",
    "fit_trajectories",
    "predict_for",
    "trajectory_data_from_run",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrajectoryData:
    """One measured repetition with what the model needs to reproduce it.

    ``track`` holds t_s, x_mm, z_mm, depth_mm (e.g. ``intruder.csv``); ``z_bed_mm`` is the
    bed-line elevation in the same z coordinate; ``material`` the run's grains and fluid.
    """

    profile: ExponentialProfile | MeasuredProfile
    track: pd.DataFrame
    z_bed_mm: float
    material: Material
    name: str = "run"
    n_start: int = 5

    def start(self) -> dict[str, float]:
        """The measured start (t_s, x_mm, z_mm, depth_mm): median of the first detections."""
        return initial_position(self.track, self.n_start)

    def model_start(self) -> Start:
        """The measured start as the model's :class:`Start` (SI)."""
        s = self.start()
        return Start(s["depth_mm"] * 1e-3, x0_m=s["x_mm"] * 1e-3, z_bed_m=self.z_bed_mm * 1e-3)

    def rise(self) -> pd.DataFrame:
        """The measured points from the start until the centre reaches the bed line."""
        tr = self.track
        above = np.flatnonzero(tr["depth_mm"].to_numpy() <= 0)
        return tr.iloc[: above[0] + 1] if above.size else tr


def trajectory_data_from_run(inputs: RunInputs, n_start: int = 5) -> TrajectoryData:
    """Build a :class:`TrajectoryData` from :func:`model.inputs.load_run`'s result."""
    if inputs.intruder is None:
        raise ValueError(f"{inputs.run_dir}: no intruder.csv; a fit needs a measured trajectory")
    return TrajectoryData(
        inputs.profile,
        inputs.intruder,
        inputs.z_bed_mm,
        inputs.material,
        name=str(inputs.run_dir),
        n_start=n_start,
    )


def predict_for(
    data: TrajectoryData,
    *,
    closure: str,
    beta: float,
    params: ModelParameters,
    options: SolverOptions | None = None,
) -> Prediction:
    """Model trajectory started at the measured start of ``data``."""
    return predict(
        data.profile,
        data.material,
        data.model_start(),
        closure=closure,
        beta=beta,
        params=params,
        options=options,
    )


def _residuals_one(data: TrajectoryData, pred: Prediction, with_time: bool) -> np.ndarray:
    rise = data.rise()
    tr = pred.trajectory
    xm, zm = tr["x_mm"].to_numpy(), tr["z_mm"].to_numpy()
    order = np.argsort(xm, kind="stable")
    xm, zm = xm[order], zm[order]
    r = rise["z_mm"].to_numpy() - np.interp(rise["x_mm"].to_numpy(), xm, zm)
    if not with_time:
        return r
    t_rel = rise["t_s"].to_numpy() - data.start()["t_s"]
    rt = rise["z_mm"].to_numpy() - np.interp(t_rel, tr["t_s"].to_numpy(), tr["z_mm"].to_numpy())
    return np.concatenate([r, rt])


@dataclass(frozen=True)
class FitResult:
    """Estimates, uncertainties and diagnostics of :func:`fit_trajectories`."""

    closure: str
    names: tuple[str, ...]  #: fitted parameter names ("beta"[, "S_r0"])
    estimates: dict[str, float]
    stderr: dict[str, float]  #: the primary uncertainty (see ``uncertainty_method``)
    uncertainty_method: str
    stderr_jacobian: dict[str, float]
    stderr_autocorrelation: dict[str, float]
    stderr_bootstrap: dict[str, float] | None
    covariance: list[list[float]]
    rms_residual_mm: float
    n_points: int
    n_runs: int
    success: bool
    message: str
    lag1_autocorrelation: float
    predictions: list[Prediction] = field(repr=False, default_factory=list)

    def summary(self) -> dict:
        return {
            "closure": self.closure,
            "fitted": list(self.names),
            "estimates": self.estimates,
            "stderr": self.stderr,
            "uncertainty_method": self.uncertainty_method,
            "stderr_jacobian": self.stderr_jacobian,
            "stderr_autocorrelation": self.stderr_autocorrelation,
            "stderr_bootstrap": self.stderr_bootstrap,
            "covariance": self.covariance,
            "rms_residual_mm": self.rms_residual_mm,
            "lag1_autocorrelation": self.lag1_autocorrelation,
            "n_points": self.n_points,
            "n_runs": self.n_runs,
            "success": self.success,
            "message": self.message,
            "model_slopes_dz_dx": [p.slope for p in self.predictions],
            "model_durations_s": [p.duration_s for p in self.predictions],
        }


def _solve(
    runs: Sequence[TrajectoryData],
    closure: str,
    params: ModelParameters,
    fit_sr0: bool,
    x0: np.ndarray,
    options: SolverOptions | None,
):
    def unpack(theta):
        beta = float(theta[0])
        pr = replace(params, S_r0=float(np.exp(theta[1]))) if fit_sr0 else params
        return beta, pr

    def residuals(theta):
        beta, pr = unpack(theta)
        return np.concatenate(
            [
                _residuals_one(
                    d,
                    predict_for(d, closure=closure, beta=beta, params=pr, options=options),
                    fit_sr0,
                )
                for d in runs
            ]
        )

    # beta < 1 keeps x increasing in time (z(x) single-valued); S_r0 fitted as ln S_r0 > 0.
    lower = [-5.0] + ([-np.inf] if fit_sr0 else [])
    upper = [0.999] + ([np.inf] if fit_sr0 else [])
    res = least_squares(residuals, x0, bounds=(lower, upper), x_scale="jac", diff_step=1e-4)
    return res, unpack


def fit_trajectories(
    runs: Sequence[TrajectoryData],
    *,
    closure: str = "rousseau",
    fit_sr0: bool = False,
    beta0: float = 0.5,
    params: ModelParameters | None = None,
    options: SolverOptions | None = None,
    n_bootstrap: int = 100,
    seed: int = 0,
    progress: bool = False,
) -> FitResult:
    """Fit beta (and S_r0) by least squares on one or several measured trajectories.

    Parameters
    ----------
    runs : sequence of TrajectoryData
        The repetitions (each with its own profile and start).
    closure : str
        Model closure.
    fit_sr0 : bool
        Also fit S_r0 (then z(t) residuals are added, see the module docstring).
    beta0 : float
        Starting value of beta.
    params : ModelParameters, optional
        Constants (S_r0 is the starting value when fitted).
    options : SolverOptions, optional
        Numerical options of every prediction (see :func:`model.intruder.integrate`).
    n_bootstrap : int
        Bootstrap resamples over repetitions (used when there are 3 or more; 0 disables).
    seed : int
        Seed of the bootstrap resampling.
    progress : bool
        tqdm progress bar over the bootstrap resamples.

    Returns
    -------
    FitResult
    """
    if not runs:
        raise ValueError("fit_trajectories: no run given")
    params = params or ModelParameters()
    x0 = np.array([beta0] + ([np.log(params.S_r0)] if fit_sr0 else []), dtype=float)
    names = ("beta", "S_r0") if fit_sr0 else ("beta",)
    res, unpack = _solve(runs, closure, params, fit_sr0, x0, options)
    beta, pr = unpack(res.x)
    est = {"beta": beta}
    if fit_sr0:
        est["S_r0"] = pr.S_r0
    n, p = res.fun.size, res.x.size
    dof = max(n - p, 1)
    s2 = float(res.fun @ res.fun) / dof
    J = res.jac
    try:
        cov_theta = np.linalg.inv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        cov_theta = np.full((p, p), np.nan)
    # back to (beta, S_r0): d S_r0 = S_r0 d ln S_r0
    scale = np.array([1.0] + ([pr.S_r0] if fit_sr0 else []))
    cov = cov_theta * np.outer(scale, scale)
    se_j = dict(zip(names, np.sqrt(np.diag(cov)).tolist()))
    r = res.fun
    r1 = float(np.corrcoef(r[:-1], r[1:])[0, 1]) if r.size > 3 and np.std(r) > 0 else 0.0
    r1 = min(max(r1, 0.0), 0.99)
    inflate = np.sqrt((1 + r1) / (1 - r1))
    se_a = {k: v * inflate for k, v in se_j.items()}
    se_b = None
    if len(runs) >= 3 and n_bootstrap > 0:
        rng = np.random.default_rng(seed)
        draws = []
        it = range(n_bootstrap)
        if progress:
            it = tqdm(it, desc="bootstrap", unit="fit")
        for _ in it:
            pick = rng.integers(0, len(runs), len(runs))
            rb, unb = _solve([runs[i] for i in pick], closure, params, fit_sr0, res.x, options)
            b, prb = unb(rb.x)
            draws.append([b] + ([prb.S_r0] if fit_sr0 else []))
        se_b = dict(zip(names, np.std(np.asarray(draws), axis=0, ddof=1).tolist()))
    primary, method = (se_b, "bootstrap") if se_b else (se_a, "autocorrelation")
    preds = [predict_for(d, closure=closure, beta=beta, params=pr, options=options) for d in runs]
    return FitResult(
        closure=closure,
        names=names,
        estimates=est,
        stderr=primary,
        uncertainty_method=method,
        stderr_jacobian=se_j,
        stderr_autocorrelation=se_a,
        stderr_bootstrap=se_b,
        covariance=cov.tolist(),
        rms_residual_mm=float(np.sqrt(np.mean(r**2))),
        n_points=int(n),
        n_runs=len(runs),
        success=bool(res.success),
        message=str(res.message),
        lag1_autocorrelation=r1,
        predictions=preds,
    )
