"""Shared fixtures: seeded generators, the real frames, small experiment files made on the fly,
the demo run (once per session).

Tests that render a recording end to end carry the ``slow`` marker (``pytest -m "not slow"`` for a
quick pass; ``python -m pytest`` runs everything).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REAL_DIR = Path(__file__).resolve().parents[2] / "shared" / "real" / "beadtracking-2d-flume"
if not REAL_DIR.is_dir():  # CI clones the repo next to a copy of shared/
    REAL_DIR = Path(os.environ.get("FLUME_REAL_DIR", REAL_DIR))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def real_dir() -> Path:
    if not REAL_DIR.is_dir():
        pytest.skip(f"real frames not found at {REAL_DIR}")
    return REAL_DIR


@pytest.fixture(scope="session")
def real_frame_glob(real_dir: Path) -> str:
    return str(real_dir / "BaumerBim*.tif")


EXPERIMENT_TOML = """\
name = "Sh2W2r2.5-rep1"
[recording]
source = "{source}"
fps = 260.0
mm_per_px = 0.0625
flow = "left-to-right"
{extra_recording}
[flume]
width_mm = 15.0
slope = 0.10
[flow]
water_discharge_l_s = 0.065
sediment_discharge_kg_h = 30.0
[grains]
d_s_mm = 2.0
d_l_mm = 5.0
rho_p = 2500.0
phi_max = 0.61
[fluid]
rho_f = 1000.0
nu = 1.0e-6
{extra}
"""


@pytest.fixture
def write_experiment(tmp_path: Path):
    """Write an experiment file whose frame folder exists; returns its path."""

    def _write(
        source: str = "frames/", extra: str = "", extra_recording: str = "", name="exp.toml"
    ):
        (tmp_path / "frames").mkdir(exist_ok=True)
        path = tmp_path / name
        path.write_text(
            EXPERIMENT_TOML.format(source=source, extra=extra, extra_recording=extra_recording)
        )
        return path

    return _write


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """``flume demo`` on 48 frames (seed 3), once per session: ``(out_dir, result)``."""
    from flume.pipeline import demo  # lazy: the fixture is only built when a test asks for it

    out = tmp_path_factory.mktemp("demo")
    return out, demo(out, n_frames=48, seed=3, progress=False)
