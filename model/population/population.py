"""A dilute population of large grains in the flume bed, run with either continuum solver.

The advection-diffusion model II.71 is written for phi = phi^s; a population of large grains is
its limit phi^l = 1 - phi^s -> 0. The large grains' flux is then -S_r phi^s phi^l + D dphi^s/dz,
so they rise at w_l = -S_r phi^s ~ -S_r = F_l St^p G, which is the intruder's terminal vertical
velocity w = St F_l G of IV.7 (slow manifold, inertia neglected) when the closure and the bed
are the same: the consistency that the tests check. Their spread grows by D = phi^s p~ St^p/Phi
(II.72), which in the dilute limit is p~ St^p/Phi.

Closures and constants
----------------------
``guillard`` and ``rousseau`` exist in both models (:data:`POPULATION_CLOSURES`). With
``constants="intruder"`` (default) the continuum closure takes the intruder model's constants
(:func:`continuum_constants`): guillard's mu_c = mu_s and c = 3; rousseau's c(phi^s) = 3 (1 + 28/3
phi^s), which is c = 31 for phi^s = 1, S_r0 = 0.005 and C_0 = 1.13 of IV.9, and no size-ratio
factor (f(r)/f(r_ref) = 1: the intruder equations have none, IV.7.3). ``constants="continuum"``
keeps the DEM-fitted constants of the continuum closures (:class:`model.closures.ContinuumParameters`:
S_r0 = 0.049, f(r)/f(1.5), mu_c = the bed's minimum of mu), which the flume never calibrated.

Initial condition
-----------------
:class:`PopulationStart`: Gaussians of standard deviation ``width_mm`` centred at the measured
depths (one run: its depth; a campaign: one per repetition, equally weighted), scaled so that the
largest share of large grains is ``phi_l_peak`` (default 1 %), as exact cell averages. The
default width: the intruders' own depth jitter on their plateau when it is wider, else a fifth of
the profile's e-folding length (a population narrower than the scale of the shear, resolved by
two cells of the default grid, lambda/10).

Where the solvers differ (see docs/continuum.md)
------------------------------------------------
- advection-diffusion: uses the flume bed's gdot, p (hydrostatic, as measured) and mu; D can be
  scaled (``diffusion_factor``, 0 for pure advection).
- multiphase: its mixture pressure is its own Johnson-Jackson p^m (II.42) at mechanical
  equilibrium, not the measured p (mu = tau/p^m with tau = mu p of the flume bed); its diffusion
  comes from the partial-pressure gradient and cannot be switched off; chassagne has no force
  form. The dilute population is otherwise accepted as it is (phi^s = 1 - phi^l).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy.special import ndtr

from model.closures import (
    CLOSURES,
    ContinuumParameters,
    ModelParameters,
    check_closure,
    segregation_coefficients,
)
from model.continuum import SOLVERS
from model.continuum.advection_diffusion import RECONSTRUCTIONS, closure_coefficients, solve
from model.continuum.flume_bed import FlumeBed
from model.continuum.multiphase import MultiphaseSettings, initial_state, integrate, make_problem
from model.continuum.setup import ContinuumConfig, Grid, bed_fields, make_grid
from model.intruder.equations import SolverOptions
from model.intruder.prediction import Prediction, Start, predict

__all__ = [
    "CONSTANTS",
    "POPULATION_CLOSURES",
    "PopulationResult",
    "PopulationStart",
    "continuum_constants",
    "default_cells",
    "initial_population",
    "intruder_curve",
    "population_statistics",
    "reach_time",
    "run_population",
]

#: closures of both the intruder and the continuum models
POPULATION_CLOSURES = CLOSURES
#: where the continuum closure takes its constants from
CONSTANTS = ("intruder", "continuum")


def continuum_constants(closure: str, params: ModelParameters, r: float) -> ContinuumParameters:
    """The continuum closure's constants equal to the intruder model's (see the module doc).

    Parameters
    ----------
    closure : {"guillard", "rousseau"}
    params : ModelParameters
        The intruder model's constants.
    r : float
        Size ratio d_l/d_s [-] (rousseau's size-ratio factor is referred to it, so it is 1).

    Raises
    ------
    ValueError
        An unknown closure, or rousseau with ``C_0_mode="local"`` (not a continuum closure).
    """
    check_closure(closure)
    if closure == "guillard":
        return ContinuumParameters(
            c_guillard=params.c_guillard,
            guillard_rate=params.guillard_rate,
            mu_c=params.mu_c_value,
        )
    if params.C_0_mode != "constant":
        raise ValueError(
            "rousseau with C_0_mode = 'local' has no continuum twin: the continuum closure uses "
            "a constant C_0 (III.23)"
        )
    k = ContinuumParameters().c_rousseau_slope
    # c(phi^s) = c0 (1 + k phi^s) equals the intruder's c at phi^s = 1 (III.25: 3 (1 + 28/3) = 31)
    return ContinuumParameters(
        c_rousseau_0=params.c_rousseau / (1.0 + k),
        c_rousseau_slope=k,
        S_r0=params.S_r0,
        C_0=params.C_0,
        r_ref=r,
    )


@dataclass(frozen=True)
class PopulationStart:
    """Where the population starts: Gaussians at measured depths below the bed line.

    Attributes
    ----------
    depths_mm : tuple of float
        Centre depths [mm] (> 0, inside the modelled bed), equally weighted.
    width_mm : float
        Standard deviation of each Gaussian [mm] (> 0).
    phi_l_peak : float
        Largest share of large grains among the solids at the start [-], in (0, 0.5].
    """

    depths_mm: tuple[float, ...]
    width_mm: float
    phi_l_peak: float = 0.01

    def __post_init__(self) -> None:
        d = tuple(float(x) for x in self.depths_mm)
        object.__setattr__(self, "depths_mm", d)
        if not d or not all(math.isfinite(x) and x > 0 for x in d):
            raise ValueError(
                f"PopulationStart: depths_mm = {d!r}; expected depths > 0 mm below the bed line"
            )
        if not (math.isfinite(self.width_mm) and self.width_mm > 0):
            raise ValueError(f"PopulationStart: width_mm = {self.width_mm!r}; expected > 0 mm")
        if not 0 < self.phi_l_peak <= 0.5:
            raise ValueError(
                f"PopulationStart: phi_l_peak = {self.phi_l_peak!r}; a dilute population needs "
                "0 < phi_l_peak <= 0.5"
            )

    @property
    def mean_depth_mm(self) -> float:
        return float(np.mean(self.depths_mm))

    @property
    def spread_mm(self) -> float:
        """Standard deviation of the mixture of Gaussians [mm]."""
        return float(math.sqrt(np.var(self.depths_mm) + self.width_mm**2))


def default_cells(bed: FlumeBed, start: PopulationStart, max_cells: int = 2000) -> int:
    """Cells of the population's grid: dz <= lambda/10 and dz <= width/2, 80 to ``max_cells``."""
    dz_mm = min(bed.fit.lambda_m * 1e3 / 10.0, start.width_mm / 2.0)
    return int(min(max(math.ceil(bed.bed_height_mm / dz_mm), 80), max_cells))


def initial_population(start: PopulationStart, bed: FlumeBed, grid: Grid) -> np.ndarray:
    """phi^l at t = 0 as exact cell averages of the Gaussians (see :class:`PopulationStart`).

    Raises
    ------
    ValueError
        A depth outside the modelled bed, or Gaussians with more than 0.1 % of their mass above
        the bed line or below the bottom of the modelled bed.
    """
    H = bed.bed_height_mm
    deep = [d for d in start.depths_mm if d >= H]
    if deep:
        raise ValueError(
            f"start depth(s) {deep} mm lie below the modelled bed (height {H:.4g} mm); raise "
            "bed_height_mm"
        )
    zk = bed.depth_to_z_tilde(np.asarray(start.depths_mm))
    s = start.width_mm / bed.d_l_mm
    cdf = ndtr((grid.faces[:, None] - zk[None, :]) / s)
    inside = float(np.mean(cdf[-1] - cdf[0]))
    if inside < 0.999:
        raise ValueError(
            f"the population (depths {list(start.depths_mm)} mm, width {start.width_mm:.3g} mm) "
            f"has {100 * (1 - inside):.2g} % of its grains outside the bed (above the bed line "
            f"or below {H:.4g} mm); start deeper or narrower"
        )
    density = np.diff(cdf, axis=0).mean(axis=1) / grid.dz
    return start.phi_l_peak * density / density.max()


def _dilute_velocity(
    closure: str, config: ContinuumConfig, params: ContinuumParameters, grid: Grid
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """w_l = -S_r and D at the interior faces for phi^s = 1 (the dilute limit) [-]."""
    ff = bed_fields(config, grid).faces
    S_r, D = segregation_coefficients(closure, np.ones(ff.z.size), ff, config, params)
    return ff.z, -S_r, D


def reach_time(t: np.ndarray, elevation: np.ndarray, tol: float) -> float:
    """First time the elevation (below the bed line < 0) reaches -tol, linearly interpolated;
    NaN if never."""
    t, e = np.asarray(t, dtype=float), np.asarray(elevation, dtype=float)
    above = np.flatnonzero(e >= -tol)
    if above.size == 0:
        return math.nan
    k = int(above[0])
    if k == 0:
        return float(t[0])
    e0, e1 = e[k - 1], e[k]
    return float(t[k - 1] + (t[k] - t[k - 1]) * (-tol - e0) / (e1 - e0))


def population_statistics(
    z_tilde: np.ndarray, dz: float, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, mean and standard deviation of z~ of a population per stored time.

    ``weights`` (times x cells) are the large grains' volume per cell (phi^l, or Phi^l for the
    multi-phase model); the moments are cell sums (midpoint rule).
    """
    w = np.asarray(weights, dtype=float)
    mass = w.sum(axis=1) * dz
    mean = (w @ z_tilde) / w.sum(axis=1)
    var = (w @ z_tilde**2) / w.sum(axis=1) - mean**2
    return mass, mean, np.sqrt(np.maximum(var, 0.0))


@dataclass
class PopulationResult:
    """One run of a population: phi^l(t, z), its statistics and what produced it.

    Attributes
    ----------
    bed : FlumeBed
    config : ContinuumConfig
    params : ContinuumParameters
    closure, solver, constants : str
    start : PopulationStart
    z_tilde : cell centres z~ (0 at the bottom of the modelled bed)
    dz_tilde : cell size
    times_tilde : stored times t~
    phi_l : the large grains' share of the solids (times x cells)
    weights : the large grains' volume per cell, for the statistics (times x cells)
    masses : DataFrame t_tilde, small, large (integrals over the bed, in d_l)
    solver_info : settings and statistics of the solver
    summary : key results (see :func:`run_population`)
    """

    bed: FlumeBed
    config: ContinuumConfig
    params: ContinuumParameters
    closure: str
    solver: str
    constants: str
    start: PopulationStart
    z_tilde: np.ndarray
    dz_tilde: float
    times_tilde: np.ndarray
    phi_l: np.ndarray
    weights: np.ndarray
    masses: pd.DataFrame
    solver_info: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def time_scale_s(self) -> float:
        return self.config.time_scale_s

    @property
    def t_s(self) -> np.ndarray:
        return self.times_tilde * self.time_scale_s

    def statistics_table(self) -> pd.DataFrame:
        """t_tilde, t_s, the mean and standard deviation of the elevation (z~; mm above the bed
        line, negative in the bed), the mean depth [mm] and the masses of both phases [d_l]."""
        _, mean, std = population_statistics(self.z_tilde, self.dz_tilde, self.weights)
        d_l = self.bed.d_l_mm
        return pd.DataFrame(
            {
                "t_tilde": self.times_tilde,
                "t_s": self.t_s,
                "z_mean_tilde": mean,
                "z_std_tilde": std,
                "elevation_mean_mm": (mean - self.config.h_tilde) * d_l,
                "elevation_std_mm": std * d_l,
                "depth_mean_mm": (self.config.h_tilde - mean) * d_l,
                "mass_large_tilde": self.masses["large"].to_numpy(),
                "mass_small_tilde": self.masses["small"].to_numpy(),
            }
        )

    def profiles_table(self, n_profiles: int = 21) -> pd.DataFrame:
        """phi^l(z) at ``n_profiles`` stored times (long format, z in z~, mm and depth mm)."""
        idx = np.unique(np.round(np.linspace(0, self.times_tilde.size - 1, n_profiles)).astype(int))
        n = self.z_tilde.size
        depth = self.bed.z_tilde_to_depth(self.z_tilde)
        return pd.DataFrame(
            {
                "t_tilde": np.repeat(self.times_tilde[idx], n),
                "t_s": np.repeat(self.t_s[idx], n),
                "z_tilde": np.tile(self.z_tilde, idx.size),
                "depth_mm": np.tile(depth, idx.size),
                "elevation_mm": np.tile(-depth, idx.size),
                "phi_l": self.phi_l[idx].ravel(),
            }
        )

    def coefficients_table(self) -> pd.DataFrame:
        """S_r, D of the closure at the interior faces in the dilute limit (phi^s = 1), with
        w_l = -S_r and D in SI (m/s, m^2/s)."""
        z, w, D = _dilute_velocity(self.closure, self.config, self.params, make_grid(self.config))
        d_l = self.config.material.d_l_m
        W = math.sqrt(self.config.g * d_l)
        depth = self.bed.z_tilde_to_depth(z)
        return pd.DataFrame(
            {
                "z_tilde": z,
                "depth_mm": depth,
                "S_r": -w,
                "D": D,
                "w_l_m_s": w * W,
                "D_m2_s": D * d_l * W,
                "diffusion_length_mm": np.where(w > 0, D / np.where(w > 0, w, 1.0), np.nan)
                * d_l
                * 1e3,
            }
        )


def _coefficients_scaled(coefficients, factor: float):
    """The closure's coefficients with D (and dD/dphi) multiplied by ``factor``."""
    if factor == 1.0:
        return coefficients

    def scaled(phi_face: np.ndarray):
        S_r, D, dD = coefficients(phi_face)
        return S_r, factor * D, factor * dD

    return scaled


def _t_end_tilde(
    closure: str,
    config: ContinuumConfig,
    params: ContinuumParameters,
    grid: Grid,
    start: PopulationStart,
    bed: FlumeBed,
) -> float:
    """Three times the dilute travel time from the deepest start to the bed line [t~]."""
    z, w, _ = _dilute_velocity(closure, config, params, grid)
    z0 = float(bed.depth_to_z_tilde(max(start.depths_mm)))
    path = z >= z0
    if not np.all(w[path] > 0):
        raise ValueError(
            f"{closure}: the large grains do not rise everywhere above the deepest start depth "
            f"{max(start.depths_mm):.4g} mm (w_l = -S_r <= 0 there); give the final time t_end_s"
        )
    return 3.0 * float(np.sum(grid.dz / w[path]))


def run_population(
    bed: FlumeBed,
    start: PopulationStart,
    *,
    closure: str = "rousseau",
    solver: str = "advection-diffusion",
    constants: str = "intruder",
    params: ContinuumParameters | None = None,
    model_params: ModelParameters | None = None,
    n_cells: int | None = None,
    t_end_s: float | None = None,
    n_times: int = 201,
    diffusion_factor: float = 1.0,
    reconstruction: str = "muscl",
    rtol: float = 1e-7,
    atol: float = 1e-12,
    reach_tol_mm: float | None = None,
    multiphase: dict[str, Any] | None = None,
    progress: bool = False,
) -> PopulationResult:
    """Run a dilute population of large grains on a flume bed.

    Parameters
    ----------
    bed : FlumeBed
        The flume bed (:func:`model.continuum.flume_bed.flume_bed`).
    start : PopulationStart
        Depths, width and dilution of the initial population.
    closure : {"guillard", "rousseau"}
    solver : {"advection-diffusion", "multiphase"}
    constants : {"intruder", "continuum"}
        The intruder model's constants (``model_params``, default ``bed.model_parameters()``) or
        the continuum closures' (``params``, default :class:`ContinuumParameters`).
    params : ContinuumParameters, optional
        Explicit continuum constants (override ``constants``).
    model_params : ModelParameters, optional
        The intruder model's constants.
    n_cells : int, optional
        Cells over the bed height (default :func:`default_cells`).
    t_end_s : float, optional
        Final time [s]; default three times the dilute travel time from the deepest start.
    n_times : int
        Stored times, evenly spaced from 0 to t_end.
    diffusion_factor : float
        Multiplies D (advection-diffusion only; 0: pure advection).
    reconstruction : {"muscl", "first-order"}
        Face states of the advection-diffusion solver (MUSCL keeps the numerical diffusion well
        below II.72's D).
    rtol, atol : float
        Tolerances of the implicit integrator (on phi^s ~ 1; atol is about phi^l itself).
    reach_tol_mm : float, optional
        The mean has reached the bed line when less than this below it [mm]; default d_s/2.
    multiphase : dict, optional
        :class:`model.continuum.multiphase.MultiphaseSettings` overrides.
    progress : bool

    Returns
    -------
    PopulationResult
        ``summary``: closure, solver, constants, the start, the grid, t_end, the mean and spread
        at the start and at the end [mm], ``t_reach_s`` (NaN if the mean does not reach the bed
        line), the mass error of each phase, the dilute diffusion length at the bed line, the
        wall time.
    """
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; expected one of {', '.join(SOLVERS)}")
    if constants not in CONSTANTS:
        raise ValueError(f"constants = {constants!r}; expected one of {', '.join(CONSTANTS)}")
    check_closure(closure)
    if reconstruction not in RECONSTRUCTIONS:
        raise ValueError(
            f"reconstruction {reconstruction!r}; expected one of {', '.join(RECONSTRUCTIONS)}"
        )
    if not (math.isfinite(diffusion_factor) and diffusion_factor >= 0):
        raise ValueError(f"diffusion_factor = {diffusion_factor!r}; expected a number >= 0")
    if solver == "multiphase" and diffusion_factor != 1.0:
        raise ValueError(
            "the multiphase model's diffusion comes from its partial-pressure gradient and "
            "cannot be scaled (diffusion_factor is for the advection-diffusion solver)"
        )
    mp = model_params if model_params is not None else bed.model_parameters()
    explicit = params is not None
    if params is None:
        params = (
            continuum_constants(closure, mp, bed.material.size_ratio)
            if constants == "intruder"
            else ContinuumParameters()
        )
    n = default_cells(bed, start) if n_cells is None else int(n_cells)
    s_tilde = start.width_mm / bed.d_l_mm
    z0 = float(np.mean(bed.depth_to_z_tilde(np.asarray(start.depths_mm))))
    r = bed.material.size_ratio
    # Ns and z0_tilde describe the small-grain layer of the chapter III problem; here they are
    # set to a layer of the population's width and centre, which keeps the config's checks true
    config = bed.config(n_cells=n, z0_tilde=z0, Ns=r * math.sqrt(2 * math.pi) * s_tilde)
    grid = make_grid(config)
    phi_l0 = initial_population(start, bed, grid)
    t_end = (
        _t_end_tilde(closure, config, params, grid, start, bed)
        if t_end_s is None
        else float(t_end_s) / config.time_scale_s
    )
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end_s = {t_end_s!r}: expected a final time > 0 s")
    if n_times < 3:
        raise ValueError(f"n_times = {n_times}: expected >= 3")
    times = np.linspace(0.0, t_end, n_times)
    tic = time.perf_counter()
    info: dict[str, Any] = {"n_cells": n, "dz_tilde": grid.dz}
    if solver == "advection-diffusion":
        coeffs = _coefficients_scaled(
            closure_coefficients(closure, config, params, bed_fields(config, grid)),
            diffusion_factor,
        )
        sol = solve(
            1.0 - phi_l0,
            grid,
            coeffs,
            times,
            reconstruction=reconstruction,
            rtol=rtol,
            atol=atol,
            progress=progress,
        )
        phi_s = sol.phi
        phi_l = 1.0 - phi_s
        weights = phi_l
        masses = pd.DataFrame(
            {
                "t_tilde": times,
                "small": phi_s.sum(axis=1) * grid.dz,
                "large": phi_l.sum(axis=1) * grid.dz,
            }
        )
        info.update(
            time_scheme="implicit (BDF)",
            reconstruction=reconstruction,
            rtol=rtol,
            atol=atol,
            diffusion_factor=diffusion_factor,
            n_steps=sol.n_steps,
            n_rhs=sol.n_rhs,
            n_jac=sol.n_jac,
        )
    else:
        # Phi^l of a dilute population falls to round-off (-5e-11 measured) where no large grain
        # is: the default bound of -1e-10 would stop the run on that noise
        settings = MultiphaseSettings(**{"negative_tolerance": 1e-8, **(multiphase or {})})
        pb = make_problem(config, closure, params, settings, grid)
        out = integrate(pb, initial_state(pb, 1.0 - phi_l0), times, progress=progress)
        phi_l = np.array([1.0 - s.phi_s for s in out.states])
        weights = np.array([s.Phi_l for s in out.states])
        masses = out.masses[["t_tilde", "small", "large"]].copy()
        masses["solids"], masses["fluid"] = out.masses["solids"], out.masses["fluid"]
        info.update(
            settings=settings.to_dict(),
            n_steps=out.n_steps,
            dt_min=out.dt_min,
            dt_max=out.dt_max,
            pressure="Johnson-Jackson p^m at equilibrium (II.42), not the measured p",
        )
    wall = time.perf_counter() - tic
    result = PopulationResult(
        bed=bed,
        config=config,
        params=params,
        closure=closure,
        solver=solver,
        constants="explicit" if explicit else constants,
        start=start,
        z_tilde=grid.centres,
        dz_tilde=grid.dz,
        times_tilde=times,
        phi_l=phi_l,
        weights=weights,
        masses=masses,
        solver_info=info,
    )
    tol = bed.material.d_s_m * 1e3 / 2.0 if reach_tol_mm is None else float(reach_tol_mm)
    result.summary = _summary(result, tol, wall)
    return result


def _mass_errors(masses: pd.DataFrame) -> dict[str, float]:
    out = {}
    for c in masses.columns:
        if c == "t_tilde":
            continue
        m = masses[c].to_numpy(float)
        out[c] = float(np.max(np.abs(m - m[0])) / abs(m[0])) if m[0] else 0.0
    return out


def _summary(res: PopulationResult, tol_mm: float, wall_s: float) -> dict[str, Any]:
    st = res.statistics_table()
    coef = res.coefficients_table()
    top = coef.iloc[-1]
    t_reach = reach_time(st["t_s"], st["elevation_mean_mm"], tol_mm)
    return {
        "closure": res.closure,
        "solver": res.solver,
        "constants": res.constants,
        "start": {
            "depths_mm": list(res.start.depths_mm),
            "mean_depth_mm": res.start.mean_depth_mm,
            "width_mm": res.start.width_mm,
            "spread_mm": res.start.spread_mm,
            "phi_l_peak": res.start.phi_l_peak,
            "mass_large_tilde": float(st["mass_large_tilde"].iloc[0]),
        },
        "n_cells": int(res.z_tilde.size),
        "dz_mm": res.dz_tilde * res.bed.d_l_mm,
        "t_end_s": float(st["t_s"].iloc[-1]),
        "time_scale_s": res.time_scale_s,
        "elevation_mean_initial_mm": float(st["elevation_mean_mm"].iloc[0]),
        "elevation_std_initial_mm": float(st["elevation_std_mm"].iloc[0]),
        "elevation_mean_final_mm": float(st["elevation_mean_mm"].iloc[-1]),
        "elevation_std_final_mm": float(st["elevation_std_mm"].iloc[-1]),
        "reach_tol_mm": tol_mm,
        "t_reach_s": t_reach,
        "t_reach_note": "first time the mean elevation is within reach_tol_mm of the bed line "
        "(null: not within t_end_s)",
        "mass_error_by_phase": _mass_errors(res.masses),
        "dilute_at_bed_line": {
            "depth_mm": float(top["depth_mm"]),
            "w_l_m_s": float(top["w_l_m_s"]),
            "D_m2_s": float(top["D_m2_s"]),
            "diffusion_length_mm": float(top["diffusion_length_mm"]),
        },
        "wall_s": wall_s,
        "solver_info": res.solver_info,
    }


def intruder_curve(
    bed: FlumeBed,
    depth0_mm: float,
    *,
    closure: str = "rousseau",
    params: ModelParameters | None = None,
    terminal: bool = False,
    t_max_s: float = 1e5,
) -> Prediction:
    """The intruder model (:func:`model.intruder.predict`, beta = 0) on the same flume bed.

    Parameters
    ----------
    bed : FlumeBed
    depth0_mm : float
        Start depth below the bed line [mm].
    closure : {"guillard", "rousseau"}
    params : ModelParameters, optional
        Default ``bed.model_parameters()`` (the bed's mu(I) constants).
    terminal : bool
        True: the terminal vertical velocity all the way (slow manifold, zeroth order, no
        inertia), the exact twin of the dilute population's advection; False: the model's own
        ``auto`` method (inertia near the bed line).
    t_max_s : float
        Give up after this time [s].
    """
    params = bed.model_parameters() if params is None else params
    options = SolverOptions(method="slow") if terminal else SolverOptions()
    return predict(
        bed.intruder_profile(),
        bed.material,
        Start(depth0_m=depth0_mm * 1e-3),
        closure=closure,
        beta=0.0,
        params=params,
        options=options,
        t_max_s=t_max_s,
    )
