"""Results of the continuum solvers and their files (shared by advection-diffusion and multiphase).

A solver returns a :class:`ContinuumResult`; :func:`summarize` fills its ``summary`` (the log
descent fit of III.2, mass error, ...) and :func:`write_results` writes, atomically (each file
through a temporary file) and only with ``force`` over existing outputs:

``center_of_mass.csv``  t_tilde, t_s, z_c_tilde, z_c_mm, mass_tilde at t~ = 0 and every stored time
                        (>= 50 log-spaced)
``profiles.csv``        t_tilde, z_tilde, phi_s, long format: t~ = 0 and 25 log-spaced times
                        including the last
``coefficients.csv``    z_tilde, p_tilde, mu, I, S_r, D at the cell centres at the last time
``summary.json``        a1, b, fit_range, mass_error, phi_max_final, n_steps, wall_s, closure,
                        solver, Ns, r, ... plus the configuration, constants and solver settings;
                        written last, so its presence means a complete output folder
``figures/``            continuum_map (III.2), continuum_zc (III.3a), continuum_profiles (III.3b),
                        continuum_coefficients (III.5), PNG + PDF

Both solvers (``run_advection_diffusion``, ``run_multiphase``) build their ContinuumResult the same
way: phi (times x cells) at the times of :func:`output_times`, the coefficients of
:func:`coefficient_table` and ``solver_info``; then ``summarize``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from flume.rundir import RunDir, package_versions
from model.closures import ContinuumParameters, segregation_coefficients
from model.continuum.descent import fit_log_descent
from model.continuum.setup import ContinuumConfig, FieldsAt

__all__ = [
    "OUTPUT_FILES",
    "ContinuumResult",
    "coefficient_table",
    "fit_log_descent",
    "output_times",
    "summarize",
    "write_results",
]

FIGURES = ("continuum_map", "continuum_zc", "continuum_profiles", "continuum_coefficients")
OUTPUT_FILES = (
    "center_of_mass.csv",
    "profiles.csv",
    "coefficients.csv",
    "summary.json",
    *(f"figures/{f}.png" for f in FIGURES),
)


@dataclass
class ContinuumResult:
    """One continuum run: phi^s(t~, z~) at the stored times, and its coefficients and summary.

    Attributes
    ----------
    config, params : the configuration and the closure constants used
    closure : closure name
    solver : ``advection-diffusion`` or ``multiphase``
    z_tilde : cell centres z~ (n)
    dz_tilde : cell size
    times_tilde : stored times t~ (t~ = 0 first, then log-spaced)
    phi : phi^s at the stored times and cell centres, shape (len(times_tilde), n)
    profile_index : indices into times_tilde of the profiles written to profiles.csv
    coefficients : DataFrame z_tilde, p_tilde, mu, I, S_r, D at the last time
    solver_info : solver settings and statistics
    summary : filled by :func:`summarize`
    """

    config: ContinuumConfig
    params: ContinuumParameters
    closure: str
    solver: str
    z_tilde: np.ndarray
    dz_tilde: float
    times_tilde: np.ndarray
    phi: np.ndarray
    profile_index: np.ndarray
    coefficients: pd.DataFrame
    solver_info: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def mass_tilde(self) -> np.ndarray:
        """Integral of phi^s dz~ at each stored time [d_l]."""
        return self.phi.sum(axis=1) * self.dz_tilde

    @property
    def z_c_tilde(self) -> np.ndarray:
        """Centre of mass of the small grains at each stored time [d_l]."""
        return (self.phi @ self.z_tilde) / self.phi.sum(axis=1)

    @property
    def phi_final(self) -> np.ndarray:
        return self.phi[-1]

    def center_of_mass_table(self) -> pd.DataFrame:
        ts = self.config.time_scale_s
        zc = self.z_c_tilde
        return pd.DataFrame(
            {
                "t_tilde": self.times_tilde,
                "t_s": self.times_tilde * ts,
                "z_c_tilde": zc,
                "z_c_mm": zc * self.config.material.d_l_m * 1e3,
                "mass_tilde": self.mass_tilde,
            }
        )

    def profiles_table(self) -> pd.DataFrame:
        idx = np.asarray(self.profile_index, dtype=int)
        n = self.z_tilde.size
        return pd.DataFrame(
            {
                "t_tilde": np.repeat(self.times_tilde[idx], n),
                "z_tilde": np.tile(self.z_tilde, idx.size),
                "phi_s": self.phi[idx].ravel(),
            }
        )


def output_times(
    t_end: float, n_times: int = 100, n_profiles: int = 25, t_first: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """t~ = 0 and ``n_times`` log-spaced times from ``t_first`` to ``t_end``; profile indices.

    The profiles are t~ = 0 and ``n_profiles`` of the log-spaced times, always including the last.
    """
    if not (np.isfinite(t_end) and t_end > t_first > 0):
        raise ValueError(f"t_end = {t_end!r} must be finite and > t_first = {t_first!r} > 0")
    if n_times < 50:
        raise ValueError(f"n_times = {n_times} must be >= 50")
    if not 20 <= n_profiles <= n_times:
        raise ValueError(f"n_profiles = {n_profiles} must be between 20 and n_times = {n_times}")
    times = np.concatenate([[0.0], np.geomspace(t_first, t_end, n_times)])
    # the initial profile too, then n_profiles log-spaced ones
    idx = np.unique(np.concatenate([[0], np.round(np.linspace(1, n_times, n_profiles))]))
    return times, idx.astype(int)


def coefficient_table(
    closure: str,
    phi: np.ndarray,
    config: ContinuumConfig,
    params: ContinuumParameters,
    fields: FieldsAt,
) -> pd.DataFrame:
    """z_tilde, p_tilde, mu, I, S_r, D at the points of ``fields`` (the cell centres) for phi."""
    S_r, D = segregation_coefficients(closure, phi, fields, config, params)
    return pd.DataFrame(
        {
            "z_tilde": fields.z,
            "p_tilde": fields.p_tilde,
            "mu": fields.mu,
            "I": fields.I,
            "S_r": S_r,
            "D": D,
            "phi_s": phi,
        }
    )


def summarize(
    result: ContinuumResult, *, n_steps: int, wall_s: float, fit_t_min: float = 1000.0
) -> dict[str, Any]:
    """The summary.json keys, from a result."""
    mass = result.mass_tilde
    a1, b, fit_range = fit_log_descent(result.times_tilde, result.z_c_tilde, fit_t_min)
    phi_f = result.phi_final
    return {
        "a1": a1,
        "b": b,
        "fit_range": fit_range,
        "fit": "z_c_tilde = -a1 ln(t_tilde) + b, least squares over t_tilde >= fit_range[0]",
        "mass_error": float(np.max(np.abs(mass - mass[0])) / mass[0]),
        "mass_initial": float(mass[0]),
        "mass_target": result.config.layer_mass,
        "phi_max_final": float(phi_f.max()),
        "z_phi_max_final": float(result.z_tilde[int(np.argmax(phi_f))]),
        "phi_min": float(result.phi.min()),
        "z_c_initial": float(result.z_c_tilde[0]),
        "z_c_final": float(result.z_c_tilde[-1]),
        "t_end": float(result.times_tilde[-1]),
        "n_steps": int(n_steps),
        "wall_s": float(wall_s),
        "closure": result.closure,
        "solver": result.solver,
        "Ns": result.config.Ns,
        "r": result.config.r,
        "n_cells": int(result.z_tilde.size),
    }


def write_results(
    result: ContinuumResult, out_dir: str | Path, force: bool = False, figures: bool = True
) -> Path:
    """Write the CSVs, the figures and summary.json of ``result`` into ``out_dir``.

    Refuses (``OutputExistsError``) when any output exists and ``force`` is false. Each file is
    written atomically; summary.json last.
    """
    if not result.summary:
        raise ValueError("result.summary is empty: call summarize() first")
    out = RunDir(out_dir)
    out.check_writable(OUTPUT_FILES if figures else OUTPUT_FILES[:4], force=force)
    out.write_csv("center_of_mass.csv", result.center_of_mass_table())
    out.write_csv("profiles.csv", result.profiles_table())
    out.write_csv("coefficients.csv", result.coefficients)
    if figures:
        from model.continuum import plots  # lazy: matplotlib only when figures are drawn

        plots.plot_all(result, out.figures_dir)
    info = dict(result.summary)
    info["config"] = result.config.to_dict()
    info["constants"] = result.params.to_dict()
    info["solver_settings"] = result.solver_info
    info["versions"] = package_versions()
    out.write_json("summary.json", info)
    return out.path
