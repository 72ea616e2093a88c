"""
The granular velocity profile from one frame gap
================================================

:func:`flume.velocity.measure_profile` tracks good features between frame pairs with
pyramidal Lucas-Kanade optical flow, filters the vectors, interpolates them on a grid with a
Gaussian kernel and averages each row: the material (slice-average) velocity u(z). With one frame
gap, the displacement over one frame is large near the bed line and below a tenth of a pixel a
few grains deeper, where the profile ends. Here on 60 frames of Sh2W2r2.5, against the renderer's
material velocity (the chord-weighted mean of the beads crossing each height).
"""

import dataclasses

import matplotlib.pyplot as plt
import numpy as np
import tomllib

from data_synthetic import Scene, preset
from data_synthetic.writer import experiment_toml
from flume.config import experiment_from_dict
from flume.io import ArrayRecording
from flume.velocity import measure_profile

params = preset("Sh2W2r2.5", n_frames=60, width_px=512, seed=0)  # half the width: faster
scene = Scene(params)
exp = experiment_from_dict(tomllib.loads(experiment_toml(params, "frames.tif")))
# Rendered once: the measurement reads most frames several times (one per frame gap).
frames = [scene.frame(i) for i in range(params.n_frames)]
recording = ArrayRecording(frames, name="Sh2W2r2.5 (memory)")
bed_row = scene.truth_lines()["bed_row"]  # the true bed line, to look at the velocity alone

settings = dataclasses.replace(exp.processing.velocity, gaps=(1,), pairs=None)
measured = measure_profile(exp, recording, bed_row_px=bed_row, settings=settings)
prof = measured.profile
ok = prof[prof["reliable"]]
truth = scene.truth_material_profile(ok["z_mm"].to_numpy())
err = ok["u_m_s"].to_numpy() / truth["u_m_s"].to_numpy() - 1
print(f"{len(ok)} reliable rows down to {ok['depth_mm'].max():.2f} mm below the bed line")
print(f"largest |u / u_material - 1| on them: {np.abs(err).max():.3f}")
fit = measured.fit
print(
    f"exponential fit: u_b = {fit.u_b_m_s:.4f} m/s, lambda = {fit.lambda_mm:.3f} mm "
    f"(renderer: lambda = {params.lambda_mm:.3f} mm at bead centres)"
)

# %%
# Measured rows (dots: reliable, crosses: left out) against the material truth, on a log axis
# where the exponential law is a straight line.

fig, ax = plt.subplots(figsize=(6, 4.5))
bad = prof[~prof["reliable"] & (prof["depth_mm"] < 1.5 * ok["depth_mm"].max())]
ax.semilogx(ok["u_m_s"], ok["depth_mm"], "o", ms=3, color="tab:blue", label="measured, gap 1")
ax.semilogx(
    bad["u_m_s"].clip(lower=1e-5), bad["depth_mm"], "x", ms=3, color="0.6", label="not reliable"
)
z = np.linspace(-1.5 * ok["depth_mm"].max(), prof["z_mm"].max(), 200)  # a little deeper
t = scene.truth_material_profile(z)
ax.semilogx(t["u_m_s"], -z, "k-", lw=1, label="material truth")
ax.invert_yaxis()
ax.set_xlabel("u (m/s)")
ax.set_ylabel("depth below the bed line (mm)")
ax.legend(fontsize=8)
fig.tight_layout()
