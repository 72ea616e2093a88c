"""
Statistics of a trajectory, short and long
==========================================

:func:`flume.statistics.analyse_trajectory` turns an intruder track into the numbers of
chapter IV: the initial depth, the waiting plateau, the rise slope tan(alpha), the time t_end at
which the centre reaches the bed line, the approach and the MSD. Positions are analysed at a
display step: the thesis' 0.5 s where the recording is long enough, shorter on a short one (so
that the rise keeps enough points for tan(alpha) to 1 %). Here on two tracks of the Sh2W2r2.5 scene
made by the renderer's exact trajectory plus 0.05 px of detection noise: a short recording
(1.7 s, the demo's) and a long one (30 s, a slow rise after a 15 s plateau). No frame is drawn.
"""

import matplotlib.pyplot as plt
import numpy as np
import tomllib

from data_synthetic import Scene, preset
from data_synthetic.writer import experiment_toml
from flume.config import experiment_from_dict
from flume.statistics import analyse_trajectory

rng = np.random.default_rng(0)
cases = {
    "short (450 frames)": preset("Sh2W2r2.5", n_frames=450, seed=0),
    "long (30 s)": preset(
        "Sh2W2r2.5", n_frames=30 * 260, plateau_s=15.0, intruder_u_m_s=0.002, seed=0
    ),
}
results = {}
for label, params in cases.items():
    scene = Scene(params)
    exp = experiment_from_dict(tomllib.loads(experiment_toml(params, "frames.tif")))
    track = scene.truth_intruder()
    noise_mm = 0.05 * params.mm_per_px
    track["x_mm"] += noise_mm * rng.standard_normal(len(track))
    track["z_mm"] += noise_mm * rng.standard_normal(len(track))
    lines = {"h_b_mm": scene.truth_lines()["h_b_mm"]}
    an = analyse_trajectory(track, lines, None, exp, last_frame=params.n_frames - 1)
    results[label] = (params, track, an)
    s = an.summary
    true_end = track.loc[track["depth_mm"] <= 0, "t_s"].min()
    print(
        f"{label}: display step {s['position_step_s']:.3g} s, initial depth "
        f"{s['initial_depth_mm']:.3f} mm (truth {track['depth_mm'].iloc[0]:.3f}), tan(alpha) "
        f"{s['tan_alpha']:.4f} ± {s['tan_alpha_se']:.4f} (truth {params.tan_alpha}), "
        f"t_end {s['t_end_s']:.3f} s (truth {true_end:.3f} s)"
    )

# %%
# z(x) of each track at its display step: the plateau (grey), the rise (black) and the fitted
# slope (red) over the fit range.

fig, axes = plt.subplots(1, 2, figsize=(10, 4))
for ax, (label, (_, track, an)) in zip(axes, results.items()):
    pos, s = an.positions, an.summary
    on = pos["on_plateau"].to_numpy(bool)
    ax.plot(track["x_mm"], track["z_mm"], "-", color="0.85", lw=0.8, label="every frame")
    ax.plot(pos["x_mm"][on], pos["z_mm"][on], ".", color="0.5", label="plateau")
    ax.plot(pos["x_mm"][~on], pos["z_mm"][~on], ".", color="k", label="rise")
    xr = np.array(s["fit_range_x_mm"])
    ax.plot(
        xr,
        s["fit_intercept_mm"] + s["tan_alpha"] * xr,
        "--",
        color="tab:red",
        label=f"tan(alpha) = {s['tan_alpha']:.3f}",
    )
    ax.axhline(0.0, color="0.3", ls=":", lw=0.8)
    ax.set_ylim(track["z_mm"].min() - 0.5, 1.0)
    ax.set_xlabel("x (mm, downstream)")
    ax.set_ylabel("z (mm, bed line at 0)")
    ax.set_title(f"{label}, step {s['position_step_s']:.3g} s")
    ax.legend(fontsize=8, loc="upper left")
fig.tight_layout()
