"""Benchmark: one truncated frame in a 200-frame recording, ``bad_frames = "skip"`` against the
intact recording.

A recording of ``--frames`` frames (default 200) of the demo configuration (preset
``Sh2W2r2.5``, with the demo's statistics settings; its plateau shortened to ``--plateau-s``,
default 0.1 s, so that within 200 frames the intruder rises and tan(alpha) is fitted; it starts
``--start-depth-ds`` below the bed line, default 2 d_s, and does not reach it in 200 frames:
t_end is then the end of the recording, a lower bound, in both runs) is
rendered once into a temporary folder,
processed whole (``flume process``), then copied with frame ``--bad`` (default 100) truncated to
100 bytes, as a camera that damaged one frame leaves it, and processed again: first with the
default policy (it must fail, naming the frame), then with ``bad_frames = "skip"`` (it must
finish and list the frame in ``settings.json``, ``summary.json`` and the report). Printed: the
intruder positions of both runs (frames in common, the largest difference in z), tan(alpha)
with its standard error, t_end and the plateau end of both, the difference in units of the
statistic's own uncertainty, u(z) of both (largest difference, against the surface value), its
exponential fit (``u_b``, ``lambda``) and the velocity pairs per frame gap of both.

Run: ``python benchmarks/bench_bad_frames.py [--frames 200] [--bad 100] [--plateau-s 0.1]``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

#: the statistics compared (summary.json keys)
STATISTICS = ("tan_alpha", "tan_alpha_se", "t_end_s", "plateau_end_s", "end_reason")


def make_recording(
    root: Path, n_frames: int, seed: int, plateau_s: float, start_depth_ds: float
) -> Path:
    """The demo configuration on ``n_frames`` frames with the demo's statistics settings."""
    import data_synthetic
    from flume.pipeline import DEMO_PRESET, demo_stats_settings

    p = data_synthetic.preset(
        DEMO_PRESET,
        n_frames=n_frames,
        seed=seed,
        plateau_s=plateau_s,
        start_depth_ds=start_depth_ds,
    )
    toml = data_synthetic.write_recording(p, root / "rec", fmt="png", progress=False)
    with open(toml, "a", encoding="utf-8") as fh:
        fh.write(demo_stats_settings(p.fps))
    return Path(toml)


def damaged_copy(toml: Path, dest: Path, bad: int, policy: str | None) -> tuple[Path, str]:
    """A copy of the recording with frame ``bad`` truncated; ``policy`` set in the file."""
    if not dest.exists():
        shutil.copytree(toml.parent, dest)
        frame = sorted((dest / "frames").iterdir())[bad]
        frame.write_bytes(frame.read_bytes()[:100])
    frame = sorted((dest / "frames").iterdir())[bad]
    text = toml.read_text()
    if policy:
        text = text.replace("[recording]\n", f'[recording]\nbad_frames = "{policy}"\n')
    text = text.replace(str(toml.parent), str(dest))
    out = dest / f"experiment_{policy or 'default'}.toml"
    out.write_text(text)
    return out, frame.name


def compare(
    n_frames: int = 200,
    bad: int = 100,
    seed: int = 0,
    root: Path | None = None,
    plateau_s: float = 0.1,
    start_depth_ds: float = 2.0,
) -> dict:
    """Process the intact and the damaged recording; the differences (see the module)."""
    from flume import pipeline

    own = root is None
    root = Path(tempfile.mkdtemp(prefix="bench_bad_frames_")) if own else root
    try:
        toml = make_recording(root, n_frames, seed, plateau_s, start_depth_ds)
        intact = pipeline.process(toml, root / "intact", progress=False, figures=False)
        default_toml, name = damaged_copy(toml, root / "damaged", bad, None)
        failed = pipeline.process(default_toml, root / "fail", progress=False, figures=False)
        skip_toml, _ = damaged_copy(toml, root / "damaged", bad, "skip")
        skipped = pipeline.process(skip_toml, root / "skip", progress=False, figures=False)
        return _differences(root, intact, failed, skipped, name, bad)
    finally:
        if own:
            shutil.rmtree(root, ignore_errors=True)


def _differences(root: Path, intact, failed, skipped, name: str, bad: int) -> dict:
    ref = json.loads((root / "intact" / "summary.json").read_text())
    got = json.loads((root / "skip" / "summary.json").read_text())
    settings = json.loads((root / "skip" / "settings.json").read_text())
    report = (root / "skip" / "report.html").read_text()
    tr_ref = pd.read_csv(root / "intact" / "intruder.csv")
    tr_got = pd.read_csv(root / "skip" / "intruder.csv")
    both = tr_ref.merge(tr_got, on="frame", suffixes=("", "_skip"))
    u_ref = pd.read_csv(root / "intact" / "velocity_profile.csv")
    u_got = pd.read_csv(root / "skip" / "velocity_profile.csv")
    du = np.abs(u_ref["u_m_s"].to_numpy() - u_got["u_m_s"].to_numpy())
    out = {
        "intact_finished": intact["finished"],
        "default_policy_failed": not failed["finished"],
        "default_policy_error": "; ".join(f"{k}: {v}" for k, v in failed["stage_errors"].items()),
        "default_error_names_frame": name in json.dumps(failed["stage_errors"]),
        "skip_finished": skipped["finished"],
        "skip_errors": skipped.get("stage_errors", {}),
        "bad_frames_summary": got.get("bad_frames"),
        "named_in_settings": name in json.dumps(settings.get("bad_frames")),
        "named_in_report": name in report or f"frame {bad}" in report,
        "positions": f"{len(tr_ref)} intact, {len(tr_got)} skip, {len(both)} in common",
        "bad_frame_has_position": bool((tr_got["frame"] == bad).any()),
        "max_dz_mm": float(np.abs(both["z_mm"] - both["z_mm_skip"]).max()),
        "u_rows": f"{len(u_ref)} intact, {len(u_got)} skip",
        "max_du_m_s": float(np.nanmax(du)) if len(du) == len(u_got) else float("nan"),
        "u_surface_m_s": float(u_ref["u_m_s"].abs().max()),
    }
    for key in STATISTICS:
        out[f"{key}_intact"] = ref.get(key)
        out[f"{key}_skip"] = got.get(key)
    fit_ref, fit_got = ref.get("velocity_fit") or {}, got.get("velocity_fit") or {}
    for key in ("u_b_m_s", "lambda_mm"):
        out[f"{key}_intact"], out[f"{key}_skip"] = fit_ref.get(key), fit_got.get(key)
    out["velocity_pairs_intact"] = ref.get("velocity_n_pairs")
    out["velocity_pairs_skip"] = got.get("velocity_n_pairs")
    se = ref.get("tan_alpha_se")
    if se and ref.get("tan_alpha") is not None and got.get("tan_alpha") is not None:
        out["tan_alpha_diff_in_se"] = abs(got["tan_alpha"] - ref["tan_alpha"]) / se
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--bad", type=int, default=100, help="the frame truncated (default 100)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plateau-s", type=float, default=0.1, help="the intruder's plateau [s]")
    ap.add_argument(
        "--start-depth-ds",
        type=float,
        default=2.0,
        help="the intruder's initial depth [d_s] (default 2, the preset's)",
    )
    ap.add_argument("--keep", help="keep the runs in this folder")
    a = ap.parse_args(argv)
    root = Path(a.keep) if a.keep else None
    if root:
        root.mkdir(parents=True, exist_ok=True)
    res = compare(a.frames, a.bad, a.seed, root, a.plateau_s, a.start_depth_ds)
    width = max(map(len, res))
    for k, v in res.items():
        print(f"{k:<{width}}  {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
