"""Parallel speed-up of ``flume campaign``: -j 2 against -j 1 on the same synthetic campaign.

Renders a small campaign (3 configurations x 2 repetitions by default), processes it with every
stage once with one worker and once with two (``force=True``, separate output folders), and prints
the wall times and their ratio. The ratio is bounded by the number of free cores and by the
slowest recording.

    python benchmarks/bench_campaign.py [--frames 200] [--reps 2] [--jobs 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import data_synthetic
from flume.campaign import process_campaign

CONFIGS = {"Sh2W2r2.5": 0.34, "Sh2W2r3": 0.40, "Sh1W2r2.5": 0.30}
STATS_TOML = """
[processing.velocity]
pairs = 6

[processing.stats]
position_step_s = 0.0115
approach_window_s = 1.0
initial_window_s = 0.03
msd_tau_edges_s = [0.0115, 0.05, 0.2]
bed_reach_tol_ds = 0.25
"""


def render(root: Path, frames: int, reps: int) -> None:
    for conf, tan in CONFIGS.items():
        for rep in range(1, reps + 1):
            p = data_synthetic.preset(
                conf,
                n_frames=frames,
                seed=rep,
                width_px=560,
                height_px=260,
                water_row_px=40.0,
                u_b_m_s=0.10,
                start_depth_ds=1.45,
                plateau_s=0.1,
                tan_alpha=tan,
            )
            p = dataclasses.replace(p, name=f"{conf}-rep{rep}")
            toml = data_synthetic.write_recording(p, root / p.name, fmt="png", progress=False)
            toml.write_text(toml.read_text() + STATS_TOML)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=170)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the outputs in")
    args = ap.parse_args()
    base = args.keep or Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    root = base / "campaign"
    t0 = time.perf_counter()
    render(root, args.frames, args.reps)
    print(
        f"rendered {len(CONFIGS) * args.reps} recordings of {args.frames} frames in "
        f"{time.perf_counter() - t0:.1f} s (cores: {os.cpu_count()}, load: {os.getloadavg()[0]:.1f})"
    )
    times = {}
    for jobs in (1, args.jobs):
        t0 = time.perf_counter()
        res = process_campaign(root, base / f"out_j{jobs}", jobs=jobs, force=True, progress=False)
        times[jobs] = time.perf_counter() - t0
        print(
            f"-j {jobs}: {times[jobs]:.1f} s for {len(res.table)} recordings "
            f"({len(res.failed)} failed)"
        )
    print(
        f"speed-up -j {args.jobs} / -j 1: {times[1] / times[args.jobs]:.2f}x "
        f"(ideal {min(args.jobs, os.cpu_count() or 1)}x)"
    )
    print(f"outputs in {base}")


if __name__ == "__main__":
    main()
