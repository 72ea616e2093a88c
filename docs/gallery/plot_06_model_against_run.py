"""
The intruder model against a run
================================

The Lagrangian model of the thesis (IV.6-IV.11) moves the intruder with the bed's velocity
profile: lift and drag set its rise, the drift beta its streamwise lag. Here the profile is
measured on 60 frames of Sh2W2r2.5 (:func:`flume.velocity.measure_profile`, as the
velocity stage does), the model starts where the intruder of that recording starts, and its
trajectory is drawn against the one the renderer prescribes (a plateau, then a straight rise of
slope 0.34: a kinematic stand-in, not a physical trajectory, so the two need not agree). On a
run directory, ``python -m model predict RUN --beta 0.9`` does the same from the files and writes
the figures that ``report.html`` shows.
"""

import matplotlib.pyplot as plt
import tomllib

from data_synthetic import Scene, preset
from data_synthetic.writer import experiment_toml
from flume.config import experiment_from_dict
from flume.io import ArrayRecording
from flume.material import Material
from flume.velocity import measure_profile
from model import MeasuredProfile, Start, predict
from model.intruder.plots import plot_trajectory_zt, plot_trajectory_zx

params = preset("Sh2W2r2.5", n_frames=60, width_px=512, seed=0)  # half the width: faster
scene = Scene(params)
exp = experiment_from_dict(tomllib.loads(experiment_toml(params, "frames.tif")))
# Rendered once: the measurement reads most frames several times (one per frame gap).
frames = [scene.frame(i) for i in range(params.n_frames)]
recording = ArrayRecording(frames, name="Sh2W2r2.5 (memory)")
measured = measure_profile(exp, recording, bed_row_px=scene.truth_lines()["bed_row"])
rows = measured.profile[measured.profile["reliable"]]
profile = MeasuredProfile.from_dataframe(rows, source="60 frames of Sh2W2r2.5")

track = preset("Sh2W2r2.5", n_frames=450, seed=0)  # the demo's length: the whole rise
truth = Scene(track).truth_intruder()
first = truth.iloc[0]
start = Start(depth0_m=first.depth_mm * 1e-3, x0_m=first.x_mm * 1e-3, z_bed_m=0.0)
material = Material.from_experiment(exp)
predictions = [
    (f"rousseau, beta={beta:g}", predict(profile, material, start, closure="rousseau", beta=beta))
    for beta in (0.0, 0.9)
]
for label, pred in predictions:
    print(f"{label}: slope dz/dx {pred.slope:.3f}, {pred.duration_s:.2f} s to the bed line")
rise = truth[truth["stage"] != "surface"]
print(
    f"synthetic run: slope {params.tan_alpha}, {rise['t_s'].iloc[-1] - rise['t_s'].iloc[0]:.2f} s"
)

# %%
# z(x) and z(t), drawn by the functions that write ``model_z_x`` and ``model_z_t`` into a run's
# ``model/figures/``.

plot_trajectory_zx(predictions, [("synthetic run", truth)], z_bed_mm=0.0)
plot_trajectory_zt(predictions, [("synthetic run", rise)], z_bed_mm=0.0)
plt.show()
