"""
The water line and the bed line
===============================

:func:`flume.lines.measure_lines` averages a sample of frames and finds, column by
column, the water line (where the bright air meets the darker water band) and the bed line (where
the time-averaged image crosses the grey level of a pixel covered by beads half of the time). Here
on 100 frames of Sh2W2r2.5 made in memory, against the lines the renderer drew.
"""

import matplotlib.pyplot as plt
import numpy as np
import tomllib

from data_synthetic import Scene, preset
from data_synthetic.writer import experiment_toml
from flume.config import experiment_from_dict
from flume.io import ArrayRecording
from flume.lines import measure_lines

params = preset("Sh2W2r2.5", n_frames=100, width_px=512, seed=0)  # half the width: faster
scene = Scene(params)
# The experiment description the renderer would write beside its frames, without the frames.
exp = experiment_from_dict(tomllib.loads(experiment_toml(params, "frames.tif")))
# Rendered once: the measurement reads most frames several times (one per frame gap).
frames = [scene.frame(i) for i in range(params.n_frames)]
recording = ArrayRecording(frames, name="Sh2W2r2.5 (memory)")

result = measure_lines(recording, exp)
lines = result.lines
truth = scene.truth_lines()
water = np.asarray(lines["water_line"]["rows"], float)
bed = np.asarray(lines["bed_line"]["rows"], float)
print(f"water depth h_w = {lines['h_w_mm']:.3f} mm (truth {truth['h_w_mm']:.3f} mm)")
print(
    f"mean water row {np.nanmean(water):.2f} px (truth {np.mean(truth['water_rows_time_mean']):.2f}),"
    f" mean bed row {np.nanmean(bed):.2f} px (truth {truth['bed_row']:.2f})"
)
print(f"bed line error: {abs(np.nanmean(bed) - truth['bed_row']) / params.d_s_px:.3f} d_s")

# %%
# The time-averaged image with the measured lines (solid) and the true ones (dashed), then the
# column medians of the mean and standard-deviation images from which the bed grey level is set:
# the saltating layer is where the standard deviation peaks.

cols = np.asarray(lines["columns"])
fig, (ax, ax_prof) = plt.subplots(1, 2, figsize=(10, 4), width_ratios=(2.2, 1))
ax.imshow(result.mean_image, cmap="gray", aspect="auto")
ax.plot(cols, water, color="tab:blue", lw=1, label="water line")
ax.plot(cols, bed, color="tab:green", lw=1, label="bed line")
ax.plot(cols, truth["water_rows_time_mean"], "--", color="w", lw=0.8, label="truth")
ax.axhline(truth["bed_row"], ls="--", color="w", lw=0.8)
ax.set_ylim(truth["bed_row"] + 4 * params.d_s_px, truth["water_row_mean"] - 3 * params.d_s_px)
ax.set_xlabel("x_px")
ax.set_ylabel("y_px (row, downward)")
ax.legend(loc="lower right", fontsize=8)
rows = np.arange(result.mean_image.shape[0])
ax_prof.plot(np.median(result.mean_image, axis=1), rows, color="k", label="mean")
ax_prof.plot(4 * np.median(result.std_image, axis=1), rows, color="tab:orange", label="4 x std")
ax_prof.axhline(np.nanmean(bed), color="tab:green", lw=1)
ax_prof.axvline(lines["bed_line"]["grey_level"], color="tab:green", ls=":", lw=1)
ax_prof.set_ylim(ax.get_ylim())
ax_prof.set_xlabel("grey level (column median)")
ax_prof.legend(fontsize=8)
fig.tight_layout()
