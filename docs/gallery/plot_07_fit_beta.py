"""
Fitting beta over repetitions
=============================

The drift beta of IV.10 sets how far the intruder lags behind the bed while it rises, hence the
slope of z(x); it is the model's one free parameter. :func:`model.fit_trajectories` finds it by
least squares on the z(x) of several repetitions, with a bootstrap over repetitions for its
uncertainty (``python -m model fit RUN1 RUN2 RUN3`` on run directories). So that the answer is
known, the three repetitions here are made by the model itself with beta = 0.9, in the bed of the
Sh2W2r2.5 preset (its exponential velocity profile and material), from three initial depths,
sampled at 20 frames/s with 0.05 mm of noise.
"""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import tomllib

from data_synthetic import preset
from data_synthetic.writer import experiment_toml
from flume.config import experiment_from_dict
from flume.material import Material
from model import ExponentialProfile, Start, TrajectoryData, fit_trajectories, predict
from model.intruder.plots import plot_trajectory_zx

BETA_TRUE = 0.9
params = preset("Sh2W2r2.5")
exp = experiment_from_dict(tomllib.loads(experiment_toml(params, "frames.tif")))
material = Material.from_experiment(exp)
profile = ExponentialProfile(u_b_m_s=params.u_b_m_s, lambda_m=params.lambda_mm * 1e-3)
rng = np.random.default_rng(0)


def repetition(depth0_mm: float, name: str) -> TrajectoryData:
    """A measured-like track: the model with BETA_TRUE, resampled at 20 frames/s, plus noise."""
    pred = predict(profile, material, Start(depth0_mm * 1e-3, x0_m=0.01), beta=BETA_TRUE)
    tr = pred.trajectory
    t = np.arange(0.0, tr["t_s"].iloc[-1], 0.05)
    z = np.interp(t, tr["t_s"], tr["z_mm"]) + 0.05 * rng.standard_normal(t.size)
    x = np.interp(t, tr["t_s"], tr["x_mm"]) + 0.05 * rng.standard_normal(t.size)
    track = pd.DataFrame({"t_s": t, "x_mm": x, "z_mm": z, "depth_mm": -z})
    return TrajectoryData(profile, track, z_bed_mm=0.0, material=material, name=name)


runs = [repetition(d, f"rep{i + 1} ({d:g} mm)") for i, d in enumerate((3.0, 4.0, 5.0))]
fit = fit_trajectories(runs, closure="rousseau", n_bootstrap=20, seed=0, progress=False)
beta, se = fit.estimates["beta"], fit.stderr["beta"]
print(f"fitted beta = {beta:.4f} ± {se:.2g} ({fit.uncertainty_method}); truth {BETA_TRUE}")
print(f"rms residual {fit.rms_residual_mm:.3f} mm over {fit.n_points} points, {fit.n_runs} runs")

# %%
# The repetitions (grey) and the model with the fitted beta for each start.

plot_trajectory_zx(
    [(f"{r.name}, beta = {beta:.2f}", p) for r, p in zip(runs, fit.predictions)],
    [(r.name, r.track) for r in runs],
    z_bed_mm=0.0,
)
plt.show()
