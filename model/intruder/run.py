"""The intruder model on run directories: predict from a run, fit beta on repetitions.

:func:`predict_run` and :func:`fit_runs` read a run directory written by ``flume`` (the velocity
profile, the intruder trajectory and the experiment file recorded in ``settings.json``), run the
model and write its outputs and figures into ``RUN/model/`` (or ``out_dir``). They are what
``python -m model predict|fit`` and ``flume demo`` call.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from flume.rundir import RunDir, read_json
from model.closures import ModelParameters, check_closure
from model.intruder.equations import SolverOptions
from model.intruder.fit import (
    FitResult,
    fit_trajectories,
    predict_for,
    trajectory_data_from_run,
)
from model.intruder.inputs import initial_position, load_run
from model.intruder.plots import plot_trajectory_zt, plot_trajectory_zx
from model.intruder.prediction import Prediction, Start, predict

__all__ = ["FIT_OUTPUTS", "PREDICTION_OUTPUTS", "fit_runs", "predict_run"]

log = logging.getLogger(__name__)

#: files :func:`predict_run` writes into its output folder
PREDICTION_OUTPUTS = (
    "prediction.csv",
    "prediction.json",
    "figures/model_z_x.png",
    "figures/model_z_t.png",
)
#: files :func:`fit_runs` writes into its output folder
FIT_OUTPUTS = ("fit.json", "figures/fit_z_x.png", "figures/fit_z_t.png")


def _measured_slope(run_dir: Path, track: pd.DataFrame | None) -> float | None:
    """tan_alpha of summary.json, else a least-squares slope of the rise (depth > 0)."""
    summary = run_dir / "summary.json"
    if summary.is_file():
        v = read_json(summary).get("tan_alpha")
        if v is not None and np.isfinite(v):
            return float(v)
    if track is None:
        return None
    from flume.statistics.plateau import fit_rise_slope  # lazy: imports scipy.stats, rarely needed

    above = np.flatnonzero(track["depth_mm"].to_numpy() <= 0)  # rise: until the bed line
    rise = track.iloc[: above[0]] if above.size else track
    try:
        return fit_rise_slope(rise["x_mm"], rise["z_mm"]).tan_alpha
    except ValueError:
        return None


def _default_out(out_dir: str | Path | None, run_dir: str | Path) -> RunDir:
    return RunDir(out_dir if out_dir else Path(run_dir) / "model")


def predict_run(
    run_dir: str | Path,
    *,
    closure: str = "rousseau",
    beta: float = 0.0,
    params: ModelParameters | None = None,
    out_dir: str | Path | None = None,
    force: bool = False,
    depth0_mm: float | None = None,
    profile: str = "measured",
    config: str | Path | None = None,
    n_start: int = 5,
    compare: Sequence[str | Path] = (),
    mean_slope: float | None = None,
    options: SolverOptions | None = None,
) -> Prediction:
    """Predict the intruder trajectory of a run directory and write the results.

    Writes ``prediction.csv`` (t_s, x_mm, z_mm, u_m_s, w_m_s, St, F_l, ...), ``prediction.json``
    (parameters, solver statistics, slope, duration, warnings, inputs) and the figures
    ``figures/model_z_x`` and ``figures/model_z_t`` (PNG + PDF), atomically, into ``out_dir``.

    Parameters
    ----------
    run_dir : path
        Run directory with ``velocity_profile.csv``, ``intruder.csv`` (unless ``depth0_mm``) and
        ``settings.json`` (unless ``config``).
    closure, beta, params :
        As in :func:`model.intruder.predict`.
    out_dir : path, optional
        Output folder; default ``RUN/model``.
    force : bool
        Overwrite existing outputs.
    depth0_mm : float, optional
        Start at this depth below the bed line [mm] instead of the measured start.
    profile : {"measured", "fit"}
        Bed velocity: the measured profile or its fitted exponential.
    config : path, optional
        Experiment TOML instead of the one recorded in ``settings.json``.
    n_start : int
        The measured start is the median of the first ``n_start`` detections.
    compare : sequence of paths
        Other repetitions drawn in the figures (their slopes enter the mean slope).
    mean_slope : float, optional
        Campaign mean slope tan(alpha) [-] to draw; default the mean of the runs' ``tan_alpha``
        (summary.json), else of their fitted rise slopes.
    options : SolverOptions, optional
        Numerical options.

    Returns
    -------
    Prediction

    Raises
    ------
    OutputExistsError
        If an output exists and ``force`` is not set.
    FileNotFoundError, ValueError
        Missing or bad inputs, naming the file.
    """
    check_closure(closure)
    params = params or ModelParameters()
    out = _default_out(out_dir, run_dir)
    out.check_writable(PREDICTION_OUTPUTS, force=force)
    inputs = load_run(run_dir, config=config, need_intruder=depth0_mm is None, profile=profile)
    tic = time.perf_counter()
    if depth0_mm is None:
        data = trajectory_data_from_run(inputs, n_start=n_start)
        pred = predict_for(data, closure=closure, beta=beta, params=params, options=options)
        start = {"source": "measured", **data.start(), "n_start": n_start}
    else:
        x0 = initial_position(inputs.intruder)["x_mm"] if inputs.intruder is not None else 0.0
        pred = predict(
            inputs.profile,
            inputs.material,
            Start(depth0_mm * 1e-3, x0_m=x0 * 1e-3, z_bed_m=inputs.z_bed_mm * 1e-3),
            closure=closure,
            beta=beta,
            params=params,
            options=options,
        )
        start = {"source": "--depth0-mm", "depth_mm": depth0_mm, "x_mm": x0}
    elapsed = time.perf_counter() - tic
    measured, slopes = [], []
    for run in [run_dir, *compare]:
        try:
            other = inputs if run == run_dir else load_run(run, config=config)
        except (FileNotFoundError, ValueError) as exc:
            log.warning("%s: not drawn (%s)", run, exc)
            continue
        if other.intruder is not None:
            t0 = initial_position(other.intruder, n_start)["t_s"]
            measured.append((Path(run).name, other.intruder[other.intruder["t_s"] >= t0]))
            s = _measured_slope(Path(run), other.intruder)
            if s is not None:
                slopes.append(s)
    if mean_slope is None and slopes:
        mean_slope = float(np.mean(slopes))
    x0, z0 = float(pred.trajectory["x_mm"].iloc[0]), float(pred.trajectory["z_mm"].iloc[0])
    label = f"{closure}, beta={beta:g}"
    plot_trajectory_zx(
        [(label, pred)],
        measured,
        z_bed_mm=inputs.z_bed_mm,
        mean_slope=mean_slope,
        slope_origin_mm=(x0, z0),
        path_without_suffix=out.figures_dir / "model_z_x",
    )
    plot_trajectory_zt(
        [(label, pred)],
        measured,
        z_bed_mm=inputs.z_bed_mm,
        path_without_suffix=out.figures_dir / "model_z_t",
    )
    out.write_csv("prediction.csv", pred.trajectory)
    info = pred.summary()
    info["inputs"] = {
        "run": str(Path(run_dir).resolve()),
        "experiment_file": str(inputs.experiment_file),
        "profile": profile,
        "start": start,
        "measured_slopes_dz_dx": slopes,
        "mean_measured_slope_dz_dx": mean_slope,
    }
    info["prediction_wall_time_s"] = elapsed
    out.write_json("prediction.json", info)
    return pred


def fit_runs(
    run_dirs: Sequence[str | Path],
    *,
    closure: str = "rousseau",
    fit_sr0: bool = False,
    beta0: float = 0.5,
    params: ModelParameters | None = None,
    out_dir: str | Path | None = None,
    force: bool = False,
    profile: str = "measured",
    config: str | Path | None = None,
    n_start: int = 5,
    n_bootstrap: int = 100,
    seed: int = 0,
    options: SolverOptions | None = None,
    progress: bool = True,
) -> FitResult:
    """Fit beta (and S_r0) on the measured trajectories of repetitions and write the results.

    Writes ``fit.json`` and the figures ``figures/fit_z_x`` and ``figures/fit_z_t`` into
    ``out_dir`` (default ``FIRST_RUN/model``). The arguments are those of
    :func:`predict_run` and :func:`model.intruder.fit_trajectories`.
    """
    if not run_dirs:
        raise ValueError("fit_runs: no run directory given")
    check_closure(closure)
    params = params or ModelParameters()
    out = _default_out(out_dir, run_dirs[0])
    out.check_writable(FIT_OUTPUTS, force=force)
    data = [
        trajectory_data_from_run(load_run(r, config=config, profile=profile), n_start=n_start)
        for r in run_dirs
    ]
    res = fit_trajectories(
        data,
        closure=closure,
        fit_sr0=fit_sr0,
        beta0=beta0,
        params=params,
        options=options,
        n_bootstrap=n_bootstrap,
        seed=seed,
        progress=progress,
    )
    info = res.summary()
    info["runs"] = [str(Path(r).resolve()) for r in run_dirs]
    info["constants"] = params.to_dict()
    out.write_json("fit.json", info)
    preds = [(f"model {Path(r).name}", p) for r, p in zip(run_dirs, res.predictions)]
    meas = [(Path(d.name).name, d.track) for d in data]
    plot_trajectory_zx(
        preds, meas, z_bed_mm=data[0].z_bed_mm, path_without_suffix=out.figures_dir / "fit_z_x"
    )
    plot_trajectory_zt(
        preds, meas, z_bed_mm=data[0].z_bed_mm, path_without_suffix=out.figures_dir / "fit_z_t"
    )
    return res
