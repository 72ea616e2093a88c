"""Synthetic backlit flume recordings with exact ground truth.

A :class:`Scene` renders, frame by frame, what the camera of the thesis set-up (chapter IV) sees:
a bed of transparent glass beads (bright interiors, dark rims, overlapping in depth when
W/d_s > 1) moving with the exponential profile ``u(z) = u_b exp((z - h_b) / lambda)``, a sparse
faster saltating layer, an opaque intruder on a prescribed trajectory (plateau, then a rise of
slope ``tan_alpha`` while advected), a wavy water line, an illumination gradient and sensor noise.
Everything drawn is known exactly: see :mod:`data_synthetic.scene` for what each truth column
means and :mod:`data_synthetic.render` for the image model.

Example::

    from data_synthetic import preset, Scene, write_recording
    p = preset("Sh2W2r2.5", n_frames=200, seed=0)   # SceneParams; dataclasses.replace to edit
    scene = Scene(p)
    img = scene.frame(10)                # (500, 1024) uint8, random access, deterministic
    truth = scene.truth_intruder()       # frame, t_s, x_px, y_px, x_mm, z_mm, depth_mm, ...
    write_recording(p, "out/", fmt="png")  # frames/ + experiment.toml + truth/

Generated data is not committed: use :func:`cache_dir` (``$FLUME_SYNTHETIC_CACHE`` or
``~/.cache/flume-synthetic``).
"""

from __future__ import annotations

import os
from pathlib import Path

from .params import SceneParams
from .presets import list_presets, preset, sweep_names
from .scene import Scene
from .writer import write_recording

__all__ = [
    "Scene",
    "SceneParams",
    "cache_dir",
    "list_presets",
    "preset",
    "sweep_names",
    "write_recording",
]


def cache_dir() -> Path:
    """Folder for generated recordings: ``$FLUME_SYNTHETIC_CACHE`` or ``~/.cache/flume-synthetic``.

    The folder is created if needed. It lives outside the repository by default; never commit it.
    """
    env = os.environ.get("FLUME_SYNTHETIC_CACHE")
    path = Path(env).expanduser() if env else Path.home() / ".cache" / "flume-synthetic"
    path.mkdir(parents=True, exist_ok=True)
    return path
