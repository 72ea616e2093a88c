"""The intruder model's physical prediction: where it starts (:class:`Start`), what it predicts
(:class:`Prediction`) and :func:`predict`, the equations of :mod:`model.intruder.equations`
integrated on a bed profile for a material and a closure.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pandas as pd

from flume.material import Material
from model.closures import ModelParameters
from model.intruder.equations import IntruderFields, SolverOptions, integrate
from model.intruder.inputs import ExponentialProfile, MeasuredProfile

__all__ = ["Prediction", "Start", "predict", "trajectory_slope"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Start:
    """Where the intruder starts, in the output coordinates of :func:`predict`.

    Attributes
    ----------
    depth0_m : float
        Start depth of the intruder centre below the bed line [m], > 0.
    x0_m : float
        Start abscissa [m] (streamwise, positive downstream).
    z_bed_m : float
        Bed-line elevation in the output z coordinate [m].
    initial_velocity_m_s : (u0, w0), optional
        Start velocities [m/s]; default on the slow manifold (the intruder has been buried in the
        moving bed for much longer than St).
    """

    depth0_m: float
    x0_m: float = 0.0
    z_bed_m: float = 0.0
    initial_velocity_m_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.depth0_m) and self.depth0_m > 0):
            raise ValueError(
                f"depth0_m = {self.depth0_m!r} m; the start must be below the bed line (depth > 0)"
            )
        for name in ("x0_m", "z_bed_m"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)!r} m; expected a finite number")


@dataclass(frozen=True)
class Prediction:
    """A model trajectory and what produced it.

    Attributes
    ----------
    trajectory : DataFrame
        t_s, x_mm, z_mm, u_m_s, w_m_s, St, F_l, depth_mm, mu, I_s, extrapolated, regime.
    parameters : dict
        Every input (closure, beta, constants, grains, profile, start).
    solver : dict
        Solver statistics.
    slope : float
        Least-squares slope dz/dx of the trajectory sampled uniformly in time [-].
    chord_slope : float
        (z_end - z_0) / (x_end - x_0) [-].
    duration_s : float
        Time to reach the bed line [s] (NaN if not reached).
    reached_bed_line : bool
    extrapolated : bool
        Whether the trajectory used the profile beyond its measured depths.
    warnings : list of str
    """

    trajectory: pd.DataFrame
    parameters: dict
    solver: dict
    slope: float
    chord_slope: float
    duration_s: float
    reached_bed_line: bool
    extrapolated: bool
    warnings: list[str]

    def summary(self) -> dict:
        """JSON-ready summary (everything but the trajectory table)."""
        return {
            "parameters": self.parameters,
            "solver": self.solver,
            "slope_dz_dx": self.slope,
            "chord_slope_dz_dx": self.chord_slope,
            "duration_s": self.duration_s,
            "reached_bed_line": self.reached_bed_line,
            "extrapolated": self.extrapolated,
            "warnings": list(self.warnings),
        }


def trajectory_slope(t_s: np.ndarray, x: np.ndarray, z: np.ndarray, n: int = 1000) -> float:
    """Least-squares slope dz/dx of a trajectory resampled uniformly in time.

    Uniform time sampling weights the trajectory as a camera at a fixed frame rate does, so the
    number compares with the slope measured on a recorded trajectory.
    """
    t_s, x, z = (np.asarray(a, dtype=float) for a in (t_s, x, z))
    if t_s.size < 2 or not t_s[-1] > t_s[0]:
        return float("nan")
    tu = np.linspace(t_s[0], t_s[-1], n)
    xu, zu = np.interp(tu, t_s, x), np.interp(tu, t_s, z)
    if np.ptp(xu) == 0:
        return float("nan")
    return float(np.polyfit(xu, zu, 1)[0])


def predict(
    profile: ExponentialProfile | MeasuredProfile,
    material: Material,
    start: Start,
    *,
    closure: str = "rousseau",
    beta: float = 0.0,
    params: ModelParameters | None = None,
    options: SolverOptions | None = None,
    t_max_s: float = 1e5,
) -> Prediction:
    """Predict the intruder trajectory from a start depth to the bed line.

    Parameters
    ----------
    profile : ExponentialProfile or MeasuredProfile
        Bed velocity profile u_s(depth).
    material : flume.material.Material
        Bed grains, intruder and fluid (d_s, d_l, rho_p, rho_f, phi_max).
    start : Start
        Start depth below the bed line, abscissa, bed-line elevation and start velocities.
    closure : {"rousseau", "guillard"}
        Lift / drag closure (see :mod:`model.closures`).
    beta : float
        Streamwise drift of IV.10 [-]; 0 gives IV.6, the thesis tuned 0.9.
    params : ModelParameters, optional
        Rheology and closure constants.
    options : SolverOptions, optional
        Numerical method, scheme and tolerances (see :func:`integrate`).
    t_max_s : float
        Give up after this time [s] (a warning tells).

    Returns
    -------
    Prediction

    Examples
    --------
    >>> from flume.material import Material
    >>> m = Material(d_s_m=2e-3, d_l_m=5e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)
    >>> pred = predict(ExponentialProfile(0.05, 1.5e-3), m, Start(depth0_m=6e-3), beta=0.9)
    >>> round(pred.slope, 1)
    0.3
    """
    params = params or ModelParameters()
    fields = IntruderFields(profile, material, closure, params)
    d_l_m = material.d_l_m
    depth0_m, x0_m, z_bed_m = start.depth0_m, start.x0_m, start.z_bed_m
    initial_velocity = start.initial_velocity_m_s
    _, hi = profile.depth_limits_m()
    if depth0_m > hi:
        raise ValueError(
            f"depth0_m = {depth0_m * 1e3:.4g} mm is outside the profile: deepest usable depth is "
            f"{hi * 1e3:.4g} mm (measured range plus the allowed extrapolation)"
        )
    if not np.isfinite(beta):
        raise ValueError(f"beta = {beta!r}; expected a finite number")
    u0 = w0 = None
    if initial_velocity is not None:
        u0, w0 = (float(v) / fields.W for v in initial_velocity)
    breaks = None
    if isinstance(profile, MeasuredProfile):
        breaks = -profile.depth_m / d_l_m
    traj, stats = integrate(
        fields,
        -depth0_m / d_l_m,
        beta=beta,
        x0=0.0,
        u0=u0,
        w0=w0,
        options=options,
        t_max=t_max_s / fields.T,
        length_scale=profile.length_scale_m / d_l_m,
        breaks=breaks,
    )
    depth = np.clip(-traj["z"].to_numpy() * d_l_m, 0.0, None)
    loc = fields._local(depth)
    diag = {
        "St": 1.0 / loc["k"],
        "F_l": loc["F_l"],
        "mu": loc["mu"],
        "I_s": loc["I_s"],
        "extrapolated": loc["sample"].extrapolated,
    }
    out = pd.DataFrame(
        {
            "t_s": traj["t"].to_numpy() * fields.T,
            "x_mm": (x0_m + traj["x"].to_numpy() * d_l_m) * 1e3,
            "z_mm": (z_bed_m + traj["z"].to_numpy() * d_l_m) * 1e3,
            "u_m_s": traj["u"].to_numpy() * fields.W,
            "w_m_s": traj["w"].to_numpy() * fields.W,
            "St": diag["St"],
            "F_l": diag["F_l"],
            "depth_mm": depth * 1e3,
            "mu": diag["mu"],
            "I_s": diag["I_s"],
            "extrapolated": diag["extrapolated"],
            "regime": traj["regime"].to_numpy(),
        }
    )
    warnings: list[str] = []
    extrapolated = bool(out["extrapolated"].any())
    if extrapolated and isinstance(profile, MeasuredProfile):
        ext = out.loc[out["extrapolated"], "depth_mm"]
        msg = (
            f"the trajectory uses the profile outside its measured depths "
            f"({profile.depth_m[0] * 1e3:.3g}-{profile.depth_m[-1] * 1e3:.3g} mm) between "
            f"{ext.min():.3g} and {ext.max():.3g} mm, extrapolated with the fitted e-folding "
            f"length {profile.fit.lambda_m * 1e3:.3g} mm"
        )
        warnings.append(msg)
        log.warning(msg)
    reached = bool(stats.get("reached_bed_line", False))
    if not reached:
        msg = f"the intruder did not reach the bed line within t_max_s = {t_max_s:g} s"
        warnings.append(msg)
        log.warning(msg)
    t, x, z = out["t_s"].to_numpy(), out["x_mm"].to_numpy(), out["z_mm"].to_numpy()
    dx = x[-1] - x[0]
    parameters = {
        "closure": closure,
        "beta": float(beta),
        "constants": params.to_dict(),
        "drag_coefficient_c": fields.c,
        "grains": {
            "d_s_m": material.d_s_m,
            "d_l_m": d_l_m,
            "rho_p": material.rho_p,
            "phi_max": material.phi_max,
        },
        "fluid": {"rho_f": material.rho_f},
        "profile": profile.describe(),
        "start": {
            "depth0_m": float(depth0_m),
            "x0_m": float(x0_m),
            "z_bed_m": float(z_bed_m),
            "initial_velocity_m_s": None if initial_velocity is None else list(initial_velocity),
        },
        "scales": {"length_m": d_l_m, "velocity_m_s": fields.W, "time_s": fields.T},
    }
    return Prediction(
        trajectory=out,
        parameters=parameters,
        solver=stats,
        slope=trajectory_slope(t, x, z),
        chord_slope=float((z[-1] - z[0]) / dx) if dx != 0 else float("nan"),
        duration_s=float(t[-1] - t[0]) if reached else float("nan"),
        reached_bed_line=reached,
        extrapolated=extrapolated,
        warnings=warnings,
    )
