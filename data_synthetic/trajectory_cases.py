"""Tracked-looking intruder trajectories of a given duration, from the synthetic truth (no
rendering): the cases of ``benchmarks/bench_stats.py`` and of the statistics tests.

A preset is played so that its plateau fills ``PLATEAU_FRACTION`` and its rise ``RISE_FRACTION`` of
the duration; the truth positions seen by more than half get Gaussian centre noise.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from data_synthetic.presets import preset
from data_synthetic.scene import Scene
from data_synthetic.writer import experiment_toml
from flume.config import experiment_from_dict

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["PRESET", "scene_params", "synthetic_case"]

PRESET = "Sh2W2r2.5"
PLATEAU_FRACTION = 0.35
RISE_FRACTION = 0.45


def scene_params(duration_s: float, seed: int = 0, preset_name: str = PRESET):
    """The preset played so that its plateau and rise fill ``duration_s`` (module docstring)."""
    p0 = preset(preset_name)
    lam = p0.lambda_ds * p0.d_s_mm
    z0 = p0.start_depth_ds * p0.d_s_mm
    u_b_mm_s = lam * (math.exp(z0 / lam) - 1.0) / (p0.tan_alpha * RISE_FRACTION * duration_s)
    return dataclasses.replace(
        p0,
        n_frames=round(duration_s * p0.fps),
        plateau_s=PLATEAU_FRACTION * duration_s,
        u_b_m_s=u_b_mm_s / 1000.0,
        seed=seed,
    )


def synthetic_case(
    duration_s: float, seed: int = 0, noise_px: float = 0.1, preset_name: str = PRESET
):
    """A tracked-looking trajectory of ``duration_s`` from the synthetic truth.

    Returns
    -------
    (DataFrame, dict, Experiment, dict)
        ``intruder.csv``-like positions (frame, t_s, x_mm, z_mm, depth_mm, visible_fraction),
        the ``lines.json`` content (``h_b_mm``), the experiment with default settings, and the
        truth (``plateau_end_s``, ``tan_alpha``, ``t_line_s`` = last frame before the centre
        reaches the bed line, ``fps``).
    """
    p = scene_params(duration_s, seed, preset_name)
    # The intruder's path does not depend on the bed beads (none lies in front of it without a
    # wall gap): leave them out of the scene, which only packs them (8x faster, same truth).
    scene = Scene(dataclasses.replace(p, bed_area_fraction=0.0, saltating_beads_per_m=0.0))
    truth = scene.truth_intruder()
    exp = experiment_from_dict(tomllib.loads(experiment_toml(p, "frames/")))
    h_b = float((truth["z_mm"] + truth["depth_mm"]).iloc[0])
    first_at_line = int(truth.loc[truth["depth_mm"] <= 1e-9, "frame"].iloc[0])
    rng = np.random.default_rng([seed, 13])
    obs = truth[truth["visible_fraction"] > 0.5].drop(columns=["stage"]).copy()
    sigma = noise_px * p.mm_per_px
    obs["x_mm"] += rng.normal(0.0, sigma, len(obs))
    obs["z_mm"] += rng.normal(0.0, sigma, len(obs))
    obs["depth_mm"] = h_b - obs["z_mm"]
    return (
        obs.reset_index(drop=True),
        {"h_b_mm": h_b},
        exp,
        {
            "plateau_end_s": p.plateau_s,
            "tan_alpha": p.tan_alpha,
            "t_line_s": (first_at_line - 1) / p.fps,
            "fps": p.fps,
        },
    )
