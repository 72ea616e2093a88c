"""
The velocity profile from several frame gaps
============================================

Deep in the bed the grains move a hundredth of a pixel per frame, below what optical flow resolves
between consecutive frames. Over a gap of k frames they move k times further, so the velocity
stage measures each depth with the frame gaps 1, 2, 4, ... that give it a trustworthy displacement
(``processing.velocity.gaps``, default: chosen per depth), and merges them into one profile, each
row from the smallest gap that resolves it. Here on 100 frames of Sh2W2r2.5.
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

params = preset("Sh2W2r2.5", n_frames=100, width_px=512, seed=0)  # half the width: faster
scene = Scene(params)
exp = experiment_from_dict(tomllib.loads(experiment_toml(params, "frames.tif")))
# Rendered once: the measurement reads most frames several times (one per frame gap).
frames = [scene.frame(i) for i in range(params.n_frames)]
recording = ArrayRecording(frames, name="Sh2W2r2.5 (memory)")
bed_row = scene.truth_lines()["bed_row"]

# At most 40 pairs per gap (processing.velocity.pairs, 2000 by default): the small gaps have
# plenty, and the deep rows need the large gaps, whose non-overlapping pairs are fewer anyway.
settings = dataclasses.replace(exp.processing.velocity, pairs=40)
measured = measure_profile(exp, recording, bed_row_px=bed_row, settings=settings)
prof = measured.profile
ok = prof[prof["reliable"]]
truth = scene.truth_material_profile(ok["z_mm"].to_numpy())
err = np.abs(ok["u_m_s"].to_numpy() / truth["u_m_s"].to_numpy() - 1)
for gap, rows in ok.groupby("gap_frames"):
    print(
        f"gap {gap:>2} frames: {len(rows):>2} rows, depth {rows['depth_mm'].min():5.2f}"
        f"-{rows['depth_mm'].max():5.2f} mm"
    )
print(
    f"reliable down to {ok['depth_mm'].max() / params.d_s_mm:.1f} d_s below the bed line; "
    f"median |u / u_material - 1| = {np.median(err):.3f}"
)
fit = measured.fit
print(f"exponential fit: lambda = {fit.lambda_mm:.3f} mm, u_b = {fit.u_b_m_s:.4f} m/s")

# %%
# Each row coloured by the frame gap it was measured with, the exponential fit (dashed) and the
# material truth.

fig, ax = plt.subplots(figsize=(6, 4.5))
for gap, rows in ok.groupby("gap_frames"):
    ax.semilogx(rows["u_m_s"], rows["depth_mm"], "o", ms=3, label=f"gap {gap}")
d = np.linspace(0, ok["depth_mm"].max(), 100)
ax.semilogx(fit.u_b_m_s * np.exp(-d / fit.lambda_mm), d, "--", color="k", lw=1, label="fit")
z = np.linspace(-ok["depth_mm"].max(), 0.5, 200)
ax.semilogx(scene.truth_material_profile(z)["u_m_s"], -z, "-", color="0.4", lw=1, label="truth")
ax.invert_yaxis()
ax.set_xlabel("u (m/s)")
ax.set_ylabel("depth below the bed line (mm)")
ax.legend(fontsize=8)
fig.tight_layout()
