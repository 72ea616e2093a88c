"""Velocity-profile accuracy on a second, independent renderer: a sheared random texture.

    python benchmarks/bench_velocity_texture.py [--frames 300] [--seeds 0 1] [--lambda-ds 0.7 1.4]

The bead renderer of ``data_synthetic`` moves rigid beads, so the velocity an image shows at a
height (the material's) differs from the exponential law of the bead centres within a grain of the
bed line (see ``bench_velocity_accuracy.py``). Here every pixel row of a blurred random texture
(correlation length a quarter of d_s, grey levels like a backlit bed) is shifted by exactly
``u(z) t`` (``cv2.remap`` with periodic wrap), so the material and the law coincide at every height,
with a flat bright "water" above the bed line. It checks the optical-flow method itself, with an image
model the toolkit was not developed on: relative error of every reliable row per depth band, and the
fitted lambda, with the true bed row.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from bench_velocity_accuracy import band_maxima  # the same bands and error measure

TOML = """\
name = "texture-lambda{lam}"
[recording]
source = "frames/"
fps = 260.0
mm_per_px = 0.1
flow = "left-to-right"
[flume]
width_mm = 15.0
slope = 0.1
[flow]
water_discharge_l_s = 0.065
[grains]
d_s_mm = 2.0
d_l_mm = 5.0
"""


class ShearedTexture:
    """Frames of a texture sheared by ``u(depth) = u_b exp(-depth / lambda)`` below ``bed_row``."""

    def __init__(self, *, seed, n_frames, lambda_px, u_b_px_frame, d_s_px, shape=(500, 1024)):
        rng = np.random.default_rng(seed)
        self.h, self.w = shape
        self.period = 2 * self.w
        tex = ndimage.gaussian_filter(
            rng.normal(size=(self.h, self.period)), d_s_px / 8, mode="wrap"
        )
        tex = (tex - tex.mean()) / tex.std()
        self.texture = np.clip(110 + 40 * tex, 5, 250).astype(np.float32)
        self.bed_row = 0.4 * self.h
        depth = np.arange(self.h) - self.bed_row
        self.u_px_frame = np.where(depth >= 0, u_b_px_frame * np.exp(-depth / lambda_px), 0.0)
        self.water = depth < 0
        self.n_frames = n_frames
        self.noise = rng.integers(0, 2**31)

    def frame(self, i: int) -> np.ndarray:
        xs = np.arange(self.w, dtype=np.float32)[None, :] - (self.u_px_frame[:, None] * i)
        map_x = np.mod(xs, self.period).astype(np.float32)
        map_y = np.repeat(np.arange(self.h, dtype=np.float32)[:, None], self.w, axis=1)
        img = cv2.remap(self.texture, map_x, map_y, cv2.INTER_CUBIC, borderMode=cv2.BORDER_WRAP)
        img[self.water] = 215.0
        rng = np.random.default_rng(self.noise + i)
        img = img + rng.normal(0, 2.0, img.shape)
        return np.clip(img, 0, 255).astype(np.uint8)


def one(seed: int, n_frames: int, lambda_ds: float, position: str = "feature") -> dict:
    from flume.config import load_experiment
    from flume.io import ArrayRecording
    from flume.velocity.profile import measure_profile

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "frames").mkdir()
        (Path(tmp) / "experiment.toml").write_text(TOML.format(lam=lambda_ds))
        exp = load_experiment(Path(tmp) / "experiment.toml")
    d_s_px = exp.d_s_px
    u_b_m_s = 0.08
    u_b_px = u_b_m_s * 1000 / exp.recording.mm_per_px / exp.recording.fps
    tex = ShearedTexture(
        seed=seed,
        n_frames=n_frames,
        lambda_px=lambda_ds * d_s_px,
        u_b_px_frame=u_b_px,
        d_s_px=d_s_px,
    )
    rec = ArrayRecording(tex.frame, n_frames=n_frames)
    s = dataclasses.replace(exp.processing.velocity, pairs=0, vector_position=position)
    m = measure_profile(exp, rec, bed_row_px=tex.bed_row, settings=s)
    prof = m.profile[np.isfinite(m.profile["u_m_s"]) & m.profile["reliable"]]
    y = m.calibration.row_of_z(prof["z_mm"].to_numpy())
    depth_px = y - tex.bed_row
    truth = u_b_m_s * np.exp(-depth_px / (lambda_ds * d_s_px))
    rel = np.abs(prof["u_m_s"].to_numpy() / truth - 1)
    dds = depth_px / d_s_px
    lam_true = lambda_ds * exp.grains.d_s_mm
    row = {"seed": seed, "lambda_ds": lambda_ds, "lambda_err": m.fit.lambda_mm / lam_true - 1}
    return row | band_maxima(rel, dds)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--lambda-ds", type=float, nargs="+", default=[0.7, 1.4])
    ap.add_argument("--vector-position", default="feature", choices=["feature", "window-centroid"])
    a = ap.parse_args(argv)
    rows = [one(s, a.frames, lam, a.vector_position) for lam in a.lambda_ds for s in a.seeds]
    df = pd.DataFrame(rows).set_index(["lambda_ds", "seed"])
    print(
        f"largest |u / u_truth - 1| per depth band [d_s below the bed line], {a.frames} frames, "
        f"vectors at the {a.vector_position}"
    )
    print(df.round(3).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
