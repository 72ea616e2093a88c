"""
Detect and track the intruder
=============================

The intruder is the one large opaque disc in the backlit bed. :func:`flume.tracking.track_intruder`
finds it in the first frame, then follows it in a window around its last position, fitting a
circle to the edge points where the image leaves the opaque level. Here it runs on 40 frames of
the thesis configuration Sh2W2r2.5, rendered in memory by :mod:`data_synthetic`, and the centres
are compared with the exact ones the renderer drew.
"""

import matplotlib.pyplot as plt
import numpy as np

from data_synthetic import Scene, preset
from flume.io import ArrayRecording
from flume.tracking import track_intruder

params = preset("Sh2W2r2.5", n_frames=40, width_px=512, seed=0)  # half the width: faster
scene = Scene(params)
# Rendered once: the measurement reads most frames several times (one per frame gap).
frames = [scene.frame(i) for i in range(params.n_frames)]
recording = ArrayRecording(frames, name="Sh2W2r2.5 (memory)")

detections = track_intruder(recording, diameter_px=params.d_l_px, progress=False)
truth = scene.truth_intruder()
both = detections.merge(truth, on="frame", suffixes=("", "_true"))
error_px = np.hypot(both.x_px - both.x_px_true, both.y_px - both.y_px_true)
print(f"intruder found in {len(detections)}/{params.n_frames} frames")
print(
    f"centre error against the truth: median {np.median(error_px):.3f} px, max {error_px.max():.3f} px"
)

# %%
# The last frame, cropped around the intruder, with the fitted circle (blue) and the true centre
# (red cross); beside it, the centre error in every frame.

last = both.iloc[-1]
img = recording[int(last.frame)]
half = int(1.5 * params.d_l_px)
x0, y0 = int(last.x_px) - half, int(last.y_px) - half
fig, (ax, ax_err) = plt.subplots(1, 2, figsize=(9, 4), width_ratios=(1, 1.3))
ax.imshow(
    img[y0 : y0 + 2 * half, x0 : x0 + 2 * half],
    cmap="gray",
    extent=(x0, x0 + 2 * half, y0 + 2 * half, y0),
)
ax.add_patch(
    plt.Circle((last.x_px, last.y_px), last.diameter_px / 2, fill=False, color="tab:blue", lw=1.5)
)
ax.plot(last.x_px_true, last.y_px_true, "+", color="tab:red", ms=12, mew=2)
ax.set_xlabel("x_px (column)")
ax.set_ylabel("y_px (row, downward)")
ax.set_title(f"frame {int(last.frame)}")
ax_err.plot(both.frame, error_px, ".-", color="k")
ax_err.set_xlabel("frame")
ax_err.set_ylabel("centre error (px)")
ax_err.set_title("against the rendered truth")
fig.tight_layout()
