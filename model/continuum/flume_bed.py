"""The flume's own bed as a continuum configuration: material, slope, bed height and rheology
from run directories, averaged over repetitions with their spread.

A run directory written by ``flume`` holds everything the continuum models need:

- ``velocity_profile.csv``: the measured shear rate, granular pressure and mu(I) at every depth
  (``shear_rate_1_s``, ``pressure_pa``, ``mu``), and which rows are ``reliable``;
- ``summary.json``: the exponential fit of the profile (``velocity_fit``: ``u_b_m_s``,
  ``lambda_mm``) and the intruder's initial depth (``initial_depth_mm``, ``plateau_z_mm``);
- ``lines.json``: the bed line (``h_b_mm``) and its origin (``z_origin``: ``bottom`` when the flume
  bottom is known, else ``bed_line``);
- ``settings.json``: the experiment file (grains, fluid, slope, mu(I) constants).

:func:`read_run_bed` reads one run onto a uniform depth grid from the bed line (depth 0) to the
bed height H: a grid depth counts as **measured** when it lies between two reliable rows no
further apart than ``max_gap_rows`` row spacings, and is **filled** otherwise, by the fitted
exponential u = u_b exp(-depth/lambda) (gdot = u/lambda), with p the hydrostatic pressure
(thesis II.8) and mu = mu(I_s) of the experiment's constants (IV.8), exactly as the velocity stage
computes its columns. :func:`flume_bed` averages several runs depth by depth (arithmetic mean and
sample standard deviation over the runs) and keeps, per depth, how many runs measured it.

:meth:`FlumeBed.config` turns the (mean) bed into a :class:`model.continuum.setup.ContinuumConfig`
whose :class:`~model.continuum.setup.Rheology` holds the tables gdot~(z~), tau~(z~) = mu p~ and
p~(z~) (z~ = (H - depth)/d_l, 0 at the bottom of the modelled bed, h~ = H/d_l at the bed line).
:meth:`FlumeBed.intruder_profile` gives the same bed to the intruder model
(:func:`model.intruder.predict`), so that both models see one profile.

The bed height H: ``h_b_mm`` of ``lines.json`` when its origin is the flume bottom
(``recording.bottom_row`` set); otherwise, the flume bottom being unknown, the depth of the
deepest row of the velocity profile (the deepest bed the camera saw). The shear rate there is
orders of magnitude below the surface's, so the closed bottom of the model does not matter for
grains that start near the bed line. ``bed_height_mm`` overrides both.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from flume import rheology
from flume.config import Experiment, load_experiment
from flume.material import Material
from flume.rundir import read_json
from model.closures import ModelParameters
from model.continuum.setup import ContinuumConfig, Rheology
from model.intruder.inputs import ExponentialProfile, ProfileSample

__all__ = [
    "MIN_RELIABLE_ROWS",
    "PROFILE_COLUMNS",
    "FlumeBed",
    "RunBed",
    "TableProfile",
    "flume_bed",
    "read_run_bed",
]

#: a run's profile needs at least this many reliable rows below the bed line
MIN_RELIABLE_ROWS = 5
#: columns of velocity_profile.csv that the flume bed reads
PROFILE_COLUMNS = ("depth_mm", "u_m_s", "shear_rate_1_s", "pressure_pa", "mu", "reliable")


@dataclass(frozen=True)
class RunBed:
    """One run's bed on the uniform depth grid (SI inside the table's unit-named columns).

    Attributes
    ----------
    run_dir : Path
    experiment : Experiment
    material : Material
    slope : float
        tan(theta) of the flume [-].
    z_bed_mm : float
        Bed-line elevation in the run's z coordinate [mm].
    bed_height_mm : float
        Modelled bed height H below the bed line [mm].
    bed_height_source : str
        Where H comes from.
    fit : ExponentialProfile
        The profile's exponential fit (summary.json's ``velocity_fit``, else fitted here).
    table : DataFrame
        ``depth_mm, u_m_s, shear_rate_1_s, pressure_pa, mu, I_s, measured`` on the grid.
    initial_depth_mm, plateau_depth_mm : float
        The intruder's depth at release (median over the stats stage's initial window) and at
        the end of its plateau [mm]; NaN when the run has no statistics.
    start_width_mm : float
        Standard deviation of the intruder's depth over its plateau [mm] (NaN if unknown).
    bed_reach_tol_mm : float
        The stats stage's tolerance for "reached the bed line" [mm] (NaN if unknown).
    n_reliable : int
        Reliable rows of the profile below the bed line.
    rows : DataFrame
        Those rows (``depth_mm, u_m_s, shear_rate_1_s, pressure_pa, mu``), by depth.
    max_gap_mm : float
        Reliable rows further apart than this leave a gap filled by the fit [mm].
    """

    run_dir: Path
    experiment: Experiment
    material: Material
    slope: float
    z_bed_mm: float
    bed_height_mm: float
    bed_height_source: str
    fit: ExponentialProfile
    table: pd.DataFrame
    initial_depth_mm: float
    plateau_depth_mm: float
    start_width_mm: float
    bed_reach_tol_mm: float
    n_reliable: int
    rows: pd.DataFrame = field(repr=False)
    max_gap_mm: float = math.inf

    def table_on(self, depth_mm: np.ndarray) -> pd.DataFrame:
        """The run's bed at the depths ``depth_mm`` [mm] (measured or filled by the fit)."""
        return _bed_table(self.rows, self.fit, self.experiment, self.max_gap_mm, depth_mm)


def _bed_table(
    rows: pd.DataFrame,
    fit: ExponentialProfile,
    exp: Experiment,
    max_gap_mm: float,
    depth_mm: np.ndarray,
) -> pd.DataFrame:
    """u, gdot, p, mu, I_s at ``depth_mm``: the reliable rows where measured, else the fit."""
    depth = np.asarray(depth_mm, dtype=float)
    rd = rows["depth_mm"].to_numpy(float)
    measured = _measured_mask(depth, rd, max_gap_mm)
    v, g, f = exp.processing.velocity, exp.grains, exp.fluid

    def interp(col: str) -> np.ndarray:
        return np.interp(depth, rd, rows[col].to_numpy(float))

    u_fit = fit.u_b_m_s * np.exp(-depth * 1e-3 / fit.lambda_m)
    log_gdot = np.interp(depth, rd, np.log(rows["shear_rate_1_s"].to_numpy(float)))
    gdot = np.where(measured, np.exp(log_gdot), u_fit / fit.lambda_m)
    u = np.where(measured & (interp("u_m_s") > 0), interp("u_m_s"), u_fit)
    p_hydro = rheology.granular_pressure(depth * 1e-3, g.phi_max, g.rho_p, f.rho_f)
    p = np.where(measured, interp("pressure_pa"), p_hydro)
    i_s = rheology.inertial_number(gdot, p, g.d_s_m, g.rho_p)
    mu = np.where(measured, interp("mu"), rheology.friction_coefficient(i_s, v.mu_s, v.mu_2, v.I_0))
    mu[depth == 0] = v.mu_2  # I -> infinity at the bed line, where p = 0
    return pd.DataFrame(
        {
            "depth_mm": depth,
            "u_m_s": u,
            "shear_rate_1_s": gdot,
            "pressure_pa": p,
            "mu": mu,
            "I_s": i_s,
            "measured": measured,
        }
    )


def _experiment_of(run: Path) -> tuple[Experiment, Path]:
    settings = run / "settings.json"
    if not settings.is_file():
        raise FileNotFoundError(
            f"{settings}: not found; a run directory written by `python -m flume process` records "
            "its experiment file there"
        )
    value = read_json(settings).get("experiment_file")
    if not value:
        raise ValueError(f"{settings}: no key 'experiment_file' (the experiment TOML)")
    return load_experiment(value), Path(value)


def _read_profile(run: Path) -> pd.DataFrame:
    path = run / "velocity_profile.csv"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: not found; the flume bed needs the measured profile of the velocity stage "
            f"(python -m flume velocity EXPERIMENT --out {run})"
        )
    df = pd.read_csv(path)
    missing = [c for c in PROFILE_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}")
    return df


def _reliable_rows(df: pd.DataFrame, path: Path, min_rows: int) -> pd.DataFrame:
    rel = df["reliable"].astype(str).str.lower().isin(("true", "1"))
    ok = (
        rel
        & (df["depth_mm"] > 0)
        & np.isfinite(df["shear_rate_1_s"])
        & (df["shear_rate_1_s"] > 0)
        & np.isfinite(df["mu"])
        & (df["pressure_pa"] > 0)
    )
    rows = df[ok].sort_values("depth_mm").reset_index(drop=True)
    if len(rows) < min_rows:
        raise ValueError(
            f"{path}: {len(rows)} reliable row(s) below the bed line (reliable = True, depth_mm > 0, "
            f"finite shear_rate_1_s > 0 and mu, pressure_pa > 0); the flume bed needs at least "
            f"{min_rows}"
        )
    return rows


def _fit_of(run: Path, rows: pd.DataFrame) -> ExponentialProfile:
    vf = read_json(run / "summary.json", default={}).get("velocity_fit") or {}
    try:
        return ExponentialProfile(float(vf["u_b_m_s"]), float(vf["lambda_mm"]) * 1e-3)
    except (KeyError, TypeError, ValueError):
        # no usable fit recorded: fit the reliable rows (the model's own log-linear fit)
        return ExponentialProfile.from_arrays(rows["depth_mm"] * 1e-3, rows["u_m_s"])


def _bed_height(
    run: Path, lines: dict[str, Any], df: pd.DataFrame, override_mm: float | None
) -> tuple[float, str]:
    if override_mm is not None:
        if not (math.isfinite(override_mm) and override_mm > 0):
            raise ValueError(f"bed_height_mm = {override_mm!r}: expected a number > 0 mm")
        return float(override_mm), "given (bed_height_mm)"
    if lines.get("z_origin") == "bottom" and float(lines.get("h_b_mm", 0.0)) > 0:
        return float(lines["h_b_mm"]), f"{run / 'lines.json'}: h_b_mm above the flume bottom"
    deepest = float(df.loc[np.isfinite(df["u_m_s"]), "depth_mm"].max())
    if not (math.isfinite(deepest) and deepest > 0):
        raise ValueError(f"{run / 'velocity_profile.csv'}: no finite row below the bed line")
    return deepest, (
        f"{run / 'velocity_profile.csv'}: deepest profile row (the flume bottom is not in "
        "lines.json: recording.bottom_row unset)"
    )


def _start_of(run: Path, summary: dict[str, Any], z_bed_mm: float) -> tuple[float, float, float]:
    """(initial depth, depth at the plateau's end, plateau depth std) [mm] from the statistics."""
    init = summary.get("initial_depth_mm")
    init = float(init) if init is not None else math.nan
    pz = summary.get("plateau_z_mm")
    plateau = z_bed_mm - float(pz) if pz is not None and summary.get("plateau_found") else init
    width = math.nan
    traj = run / "trajectory.csv"
    if traj.is_file():
        t = pd.read_csv(traj)
        if "on_plateau" in t and "depth_mm" in t:
            on = t["on_plateau"].astype(str).str.lower().isin(("true", "1"))
            if on.sum() >= 3:
                width = float(t.loc[on, "depth_mm"].std(ddof=1))
    return init, plateau, width


def _measured_mask(depth: np.ndarray, rows_depth: np.ndarray, max_gap_mm: float) -> np.ndarray:
    """Grid depths between two reliable rows at most ``max_gap_mm`` apart (or on a row)."""
    j = np.searchsorted(rows_depth, depth)
    inside = (j > 0) & (j < rows_depth.size)
    jj = np.clip(j, 1, rows_depth.size - 1)
    gap = rows_depth[jj] - rows_depth[jj - 1]
    on_row = np.isclose(depth[:, None], rows_depth[None, :], rtol=0, atol=1e-9).any(axis=1)
    return (inside & (gap <= max_gap_mm + 1e-12)) | on_row


def read_run_bed(
    run_dir: str | Path,
    *,
    step_mm: float | None = None,
    bed_height_mm: float | None = None,
    min_reliable_rows: int = MIN_RELIABLE_ROWS,
    max_gap_rows: float = 2.0,
) -> RunBed:
    """One run's flume bed on a uniform depth grid (see the module docstring).

    Parameters
    ----------
    run_dir : path
        Run directory (``velocity_profile.csv``, ``settings.json``; ``lines.json``,
        ``summary.json``, ``trajectory.csv`` when present).
    step_mm : float, optional
        Grid step [mm]; default the median row spacing of the profile.
    bed_height_mm : float, optional
        Modelled bed height below the bed line [mm]; default from the lines or the profile.
    min_reliable_rows : int
        Fewer reliable rows below the bed line is an error naming the file.
    max_gap_rows : float
        Reliable rows further apart than this many row spacings leave a gap that is filled by the
        fit.

    Raises
    ------
    FileNotFoundError
        No run directory, no ``velocity_profile.csv`` or no ``settings.json``, naming the file.
    ValueError
        A profile without the needed columns or with too few reliable rows, naming the file.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise FileNotFoundError(f"{run}: run directory not found")
    df = _read_profile(run)
    path = run / "velocity_profile.csv"
    rows = _reliable_rows(df, path, min_reliable_rows)
    exp, _ = _experiment_of(run)
    material = Material.from_experiment(exp)
    lines = read_json(run / "lines.json", default={})
    summary = read_json(run / "summary.json", default={})
    fit = _fit_of(run, rows)
    z_bed = df["z_mm"] + df["depth_mm"] if "z_mm" in df else pd.Series([0.0])
    z_bed_mm = float(np.nanmedian(z_bed.to_numpy(float)))
    H, source = _bed_height(run, lines, df, bed_height_mm)
    spacing = float(np.median(np.diff(rows["depth_mm"].to_numpy(float))))
    step = spacing if step_mm is None else float(step_mm)
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"{path}: depth step {step!r} mm; expected rows at distinct depths")
    n = max(math.ceil(H / step), 4)
    init, plateau, width = _start_of(run, summary, z_bed_mm)
    tol = summary.get("bed_reach_tol_mm")
    used = rows[["depth_mm", "u_m_s", "shear_rate_1_s", "pressure_pa", "mu"]]
    max_gap = max_gap_rows * spacing
    return RunBed(
        run_dir=run,
        experiment=exp,
        material=material,
        slope=float(exp.flume.slope),
        z_bed_mm=z_bed_mm,
        bed_height_mm=H,
        bed_height_source=source,
        fit=fit,
        table=_bed_table(used, fit, exp, max_gap, np.linspace(0.0, H, n + 1)),
        initial_depth_mm=init,
        plateau_depth_mm=plateau,
        start_width_mm=width,
        bed_reach_tol_mm=float(tol) if tol is not None else math.nan,
        n_reliable=len(rows),
        rows=used,
        max_gap_mm=max_gap,
    )


# ---------------------------------------------------------------------------------------------
# The bed averaged over runs


@dataclass(frozen=True)
class TableProfile:
    """A bed-velocity profile for the intruder model from the flume bed's table.

    u_s and gdot are interpolated log-linearly between the nodes (depth increasing), as
    :class:`model.intruder.inputs.MeasuredProfile` does, with the fitted exponential beyond the
    deepest node. It has the interface :func:`model.intruder.predict` uses (``evaluate``,
    ``evaluate_scalar``, ``length_scale_m``, ``depth_limits_m``, ``describe``).
    """

    depth_m: np.ndarray
    u_m_s: np.ndarray
    shear_rate_1_s: np.ndarray
    lambda_m: float
    source: str = "flume bed"
    _lists: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        d = np.asarray(self.depth_m, dtype=float)
        if d.ndim != 1 or d.size < 2 or np.any(np.diff(d) <= 0):
            raise ValueError(f"{self.source}: depths must increase strictly (>= 2 nodes)")
        for name in ("u_m_s", "shear_rate_1_s"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != d.shape or not np.all(np.isfinite(a) & (a > 0)):
                raise ValueError(f"{self.source}: {name} must be finite and > 0 at every node")
        # beyond the deepest node: the fit's e-folding length, one more node far below
        far = d[-1] + 50.0 * self.lambda_m
        kd = np.append(d, far)
        ku = np.append(np.log(self.u_m_s), np.log(self.u_m_s[-1]) - (far - d[-1]) / self.lambda_m)
        kg = np.append(
            np.log(self.shear_rate_1_s),
            np.log(self.shear_rate_1_s[-1]) - (far - d[-1]) / self.lambda_m,
        )
        object.__setattr__(self, "_lists", (kd, ku, kg))

    @property
    def length_scale_m(self) -> float:
        """Shortest local e-folding length of gdot over the nodes and the fit [m]."""
        kd, _, kg = self._lists
        rate = np.max(np.abs(np.diff(kg) / np.diff(kd)))
        return float(min(1.0 / rate, self.lambda_m)) if rate > 0 else self.lambda_m

    def depth_limits_m(self) -> tuple[float, float]:
        return 0.0, float(self._lists[0][-1])

    def evaluate(self, depth_m: np.ndarray | float) -> ProfileSample:
        d = np.asarray(depth_m, dtype=float)
        kd, ku, kg = self._lists
        i = np.clip(np.searchsorted(kd, d) - 1, 0, kd.size - 2)
        h = kd[i + 1] - kd[i]
        su, sg = (ku[i + 1] - ku[i]) / h, (kg[i + 1] - kg[i]) / h
        u = np.exp(ku[i] + su * (d - kd[i]))
        g = np.exp(kg[i] + sg * (d - kd[i]))
        return ProfileSample(u, g, su, sg, d > self.depth_m[-1])

    def evaluate_scalar(self, depth_m: float) -> tuple[float, float, float, float]:
        s = self.evaluate(np.array([depth_m]))
        return float(s.u_m_s[0]), float(s.shear_rate_1_s[0]), float(s[2][0]), float(s[3][0])

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "flume bed table",
            "source": self.source,
            "n_nodes": int(np.size(self.depth_m)),
            "depth_range_mm": [float(self.depth_m[0] * 1e3), float(self.depth_m[-1] * 1e3)],
            "lambda_m_below": self.lambda_m,
        }


@dataclass(frozen=True)
class FlumeBed:
    """The flume bed of one or several runs: their mean and spread (see the module docstring).

    Attributes
    ----------
    runs : tuple of RunBed
    material : Material
        Shared by every run (checked).
    slope : float
        Mean tan(theta) [-].
    bed_height_mm : float
        Modelled bed height H [mm] (the smallest of the runs', so every run covers it).
    table : DataFrame
        Per depth: ``depth_mm, z_mm`` (above the bottom of the modelled bed), ``z_tilde``, the
        means ``u_m_s, shear_rate_1_s, pressure_pa, mu, I_s`` and their standard deviations over
        the runs (``*_std``), ``n_measured`` (runs measured there), ``source`` (``measured``,
        ``fit`` or ``mixed``), and the dimensionless ``gdot_tilde, p_tilde, tau_tilde``.
    mu_constants : dict
        mu_s, mu_2, I_0 of mu(I) (the experiments' ``[processing.velocity]``).
    run_tables : tuple of DataFrame
        Each run's bed on the common depth grid (:meth:`RunBed.table_on`).
    """

    runs: tuple[RunBed, ...]
    material: Material
    slope: float
    bed_height_mm: float
    table: pd.DataFrame
    mu_constants: dict[str, float]
    run_tables: tuple[pd.DataFrame, ...] = ()

    @property
    def d_l_mm(self) -> float:
        return self.material.d_l_m * 1e3

    @property
    def h_tilde(self) -> float:
        """Bed height in large-grain diameters H/d_l [-]."""
        return self.bed_height_mm / self.d_l_mm

    @property
    def fit(self) -> ExponentialProfile:
        """Mean exponential fit over the runs (u_b and lambda averaged)."""
        return ExponentialProfile(
            float(np.mean([r.fit.u_b_m_s for r in self.runs])),
            float(np.mean([r.fit.lambda_m for r in self.runs])),
        )

    def depth_to_z_tilde(self, depth_mm: np.ndarray | float) -> np.ndarray:
        """z~ of the model (0 at the bottom of the modelled bed) at depths below the bed line."""
        return (self.bed_height_mm - np.asarray(depth_mm, dtype=float)) / self.d_l_mm

    def z_tilde_to_depth(self, z_tilde: np.ndarray | float) -> np.ndarray:
        """Depth below the bed line [mm] of model positions z~."""
        return self.bed_height_mm - np.asarray(z_tilde, dtype=float) * self.d_l_mm

    def model_parameters(self, **changes: Any) -> ModelParameters:
        """The intruder model's constants with the bed's mu(I) constants (one mu(I) for both)."""
        return ModelParameters(**{**self.mu_constants, **changes})

    def rheology(self) -> Rheology:
        """gdot~(z~), tau~(z~) = mu p~ and p~(z~) tables of the mean bed (z~ increasing)."""
        t = self.table.iloc[::-1]
        z = t["z_tilde"].to_numpy(float)
        return Rheology(
            gdot=(z, t["gdot_tilde"].to_numpy(float)),
            tau=(z, t["tau_tilde"].to_numpy(float)),
            p=(z, t["p_tilde"].to_numpy(float)),
        )

    def config(self, **changes: Any) -> ContinuumConfig:
        """The continuum configuration of the mean bed; ``changes`` override fields (n_cells,
        z0_tilde, Ns, ...). Raises ValueError when the flume cannot be a continuum configuration
        (e.g. r = d_l/d_s <= 1)."""
        m = self.material
        base = {
            "material": m,  # d_l, d_s, rho_p, rho_f and Phi = phi_max of the experiment
            "slope": self.slope,
            "h_tilde": self.h_tilde,
            "z0_tilde": 0.5 * self.h_tilde,
            "Ns": min(1.5, 0.1 * self.h_tilde * m.size_ratio),
            "rheology": self.rheology(),
        }
        base.update(changes)
        return ContinuumConfig(**base)

    def intruder_profile(self) -> TableProfile:
        """The mean bed as a bed-velocity profile of the intruder model."""
        t = self.table[self.table["depth_mm"] > 0]
        return TableProfile(
            t["depth_mm"].to_numpy(float) * 1e-3,
            t["u_m_s"].to_numpy(float),
            t["shear_rate_1_s"].to_numpy(float),
            self.fit.lambda_m,
            source=f"flume bed of {len(self.runs)} run(s)",
        )

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (units in the names)."""
        src = self.table["source"].to_numpy()
        d = self.table["depth_mm"].to_numpy(float)

        def spans(kind: str) -> list[list[float]]:
            out, start = [], None
            for i, s in enumerate(src):
                if s == kind and start is None:
                    start = i
                if start is not None and (s != kind or i == len(src) - 1):
                    end = i if s == kind else i - 1
                    out.append([float(d[start]), float(d[end])])
                    start = None
            return out

        fit = self.fit
        return {
            "runs": [str(r.run_dir) for r in self.runs],
            "material": self.material.to_dict(),
            "slope": self.slope,
            "slope_runs": [r.slope for r in self.runs],
            "bed_height_mm": self.bed_height_mm,
            "bed_height_sources": [r.bed_height_source for r in self.runs],
            "h_tilde": self.h_tilde,
            "d_l_mm": self.d_l_mm,
            "time_scale_s": math.sqrt(self.material.d_l_m / 9.81),
            "mu_constants": self.mu_constants,
            "fit_mean": {"u_b_m_s": fit.u_b_m_s, "lambda_mm": fit.lambda_m * 1e3},
            "fit_runs": [
                {"u_b_m_s": r.fit.u_b_m_s, "lambda_mm": r.fit.lambda_m * 1e3} for r in self.runs
            ],
            "reliable_rows_runs": [r.n_reliable for r in self.runs],
            "depths_measured_mm": spans("measured"),
            "depths_filled_by_fit_mm": spans("fit"),
            "depths_mixed_mm": spans("mixed"),
            "filling": "depths without a reliable measurement: u = u_b exp(-depth/lambda) of the "
            "run's fit, gdot = u/lambda, p hydrostatic (II.8), mu = mu(I_s) (IV.8)",
            "spread": "sample standard deviation over the runs at each depth (0 for one run)",
        }


#: the spread column of each averaged quantity (units stay last in the name)
_STD_NAMES = {
    "u_m_s": "u_std_m_s",
    "shear_rate_1_s": "shear_rate_std_1_s",
    "pressure_pa": "pressure_std_pa",
    "mu": "mu_std",
    "I_s": "I_s_std",
}


def _same_material(runs: list[RunBed]) -> Material:
    first = runs[0]
    for r in runs[1:]:
        a, b = first.material.to_dict(), r.material.to_dict()
        for k, v in a.items():
            if not math.isclose(v, b[k], rel_tol=1e-9, abs_tol=0.0):
                raise ValueError(
                    f"{r.run_dir}: {k} = {b[k]!r} differs from {first.run_dir}'s {v!r}; the runs "
                    "averaged into one flume bed must share grains and fluid"
                )
    return first.material


def flume_bed(
    run_dirs: list[str | Path] | tuple[str | Path, ...],
    *,
    bed_height_mm: float | None = None,
    min_reliable_rows: int = MIN_RELIABLE_ROWS,
) -> FlumeBed:
    """The flume bed of one or several runs, averaged depth by depth with its spread.

    Parameters
    ----------
    run_dirs : sequence of paths
        Run directories (repetitions of one configuration).
    bed_height_mm : float, optional
        Modelled bed height below the bed line [mm]; default: the smallest of the runs'.
    min_reliable_rows : int
        Reliable profile rows each run needs.

    Raises
    ------
    FileNotFoundError, ValueError
        A run without the needed files, too few reliable rows, runs of different materials.
    """
    if not run_dirs:
        raise ValueError("flume_bed: no run directory given")
    runs = [
        read_run_bed(r, bed_height_mm=bed_height_mm, min_reliable_rows=min_reliable_rows)
        for r in run_dirs
    ]
    H = float(min(rb.bed_height_mm for rb in runs))
    # one grid for every run: the first run's step over the common (smallest) height
    step = float(np.diff(runs[0].table["depth_mm"])[0])
    depth = np.linspace(0.0, H, max(math.ceil(H / step), 4) + 1)
    tables = tuple(rb.table_on(depth) for rb in runs)
    material = _same_material(runs)
    v = runs[0].experiment.processing.velocity
    mu_constants = {"mu_s": v.mu_s, "mu_2": v.mu_2, "I_0": v.I_0}
    for rb in runs[1:]:
        w = rb.experiment.processing.velocity
        if (w.mu_s, w.mu_2, w.I_0) != (v.mu_s, v.mu_2, v.I_0):
            raise ValueError(
                f"{rb.run_dir}: mu(I) constants of [processing.velocity] differ from those of "
                f"{runs[0].run_dir}; one flume bed needs one mu(I)"
            )
    stack = {
        c: np.vstack([t[c].to_numpy(float) for t in tables])
        for c in ("u_m_s", "shear_rate_1_s", "pressure_pa", "mu", "I_s")
    }
    measured = np.vstack([t["measured"].to_numpy(bool) for t in tables])
    ddof = 1 if len(runs) > 1 else 0
    out = pd.DataFrame(
        {"depth_mm": depth, "z_mm": H - depth, "z_tilde": (H - depth) / (material.d_l_m * 1e3)}
    )
    for c, a in stack.items():
        with warnings.catch_warnings():  # I_s is NaN at the bed line (p = 0) in every run
            warnings.simplefilter("ignore", RuntimeWarning)
            out[c] = np.nanmean(a, axis=0) if c == "I_s" else a.mean(axis=0)
        out[_STD_NAMES[c]] = a.std(axis=0, ddof=ddof) if len(runs) > 1 else 0.0
    n_meas = measured.sum(axis=0)
    out["n_measured"] = n_meas
    out["n_runs"] = len(runs)
    out["source"] = np.where(n_meas == len(runs), "measured", np.where(n_meas == 0, "fit", "mixed"))
    rho_p, g, d_l = material.rho_p, 9.81, material.d_l_m
    out["gdot_tilde"] = out["shear_rate_1_s"] * math.sqrt(d_l / g)
    out["p_tilde"] = out["pressure_pa"] / (rho_p * g * d_l)
    out["tau_tilde"] = out["mu"] * out["p_tilde"]
    return FlumeBed(
        runs=tuple(runs),
        material=material,
        slope=float(np.mean([rb.slope for rb in runs])),
        bed_height_mm=H,
        table=out,
        mu_constants=mu_constants,
        run_tables=tables,
    )
