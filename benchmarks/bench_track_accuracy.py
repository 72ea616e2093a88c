"""Benchmark: intruder-mode centre accuracy against the synthetic truth, preset by preset.

Renders ``--frames`` frames (default 120) of each preset and seed once into memory (cached as
``.npz`` in ``data_synthetic.cache_dir()``), runs :func:`flume.tracking.intruder.track_intruder` and prints,
per preset and seed: the fraction of unoccluded frames where the intruder is found, false
detections (farther than d_l/2 from the truth), median / p99 centre error on unoccluded frames, and
for partly hidden frames the fraction whose centre is within 1 px or flagged ``reliable = False``,
the worst error among those reported reliable, and the error of the estimated visible fraction.

Run: ``python benchmarks/bench_track_accuracy.py [--frames N] [--seeds 0 1] [--presets ...]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout


# bimodal2d is left out: hundreds of opaque beads of the intruder's size, none singled out, so
# intruder mode has no right answer there (bench_track_all.py scores it in --mode all)
def default_presets() -> list[str]:
    """Every Table IV.1 configuration, the nuisance sweep and the occluded preset."""
    from data_synthetic import sweep_names
    from data_synthetic.presets import THESIS_TABLE_IV1

    return [row[0] for row in THESIS_TABLE_IV1] + sweep_names() + ["occluded"]


def load(name: str, seed: int, n: int):
    import hashlib
    import json

    from data_synthetic import Scene, cache_dir, preset

    p = preset(name, n_frames=n, seed=seed)
    # the cache key follows every scene parameter and the renderer's source, so a changed
    # renderer never serves stale frames
    src = "".join(
        (Path(__file__).resolve().parents[1] / "data_synthetic" / f).read_text()
        for f in ("scene.py", "render.py", "population.py", "params.py")
    )
    key = hashlib.sha1((json.dumps(p.to_dict(), sort_keys=True) + src).encode()).hexdigest()[:12]
    path = cache_dir() / f"acc_{name}_s{seed}_{n}_{key}.npz"
    if not path.exists():
        scene = Scene(p)
        frames = np.stack([scene.frame(i) for i in range(n)])
        truth = scene.truth_intruder()
        np.savez_compressed(path, frames=frames, truth=truth.to_records(index=False))
    z = np.load(path, allow_pickle=True)
    return z["frames"], pd.DataFrame.from_records(z["truth"]), p


def evaluate(name: str, seed: int, n: int) -> dict:
    from flume.io import ArrayRecording
    from flume.tracking.intruder import track_intruder

    frames, truth, p = load(name, seed, n)
    t0 = time.process_time()
    det = track_intruder(
        ArrayRecording(frames),
        diameter_px=p.d_l_px,
        progress=False,
        max_row=p.bottom_row_px if p.bottom_visible else None,
    )
    cpu = (time.process_time() - t0) / n
    m = truth.merge(det, on="frame", how="left", suffixes=("_t", ""))
    # a recording where nothing is found leaves object columns: compare as NaN floats
    for c in ("x_px", "y_px", "visible_fraction"):
        m[c] = m[c].astype(float)
    err = np.hypot(m["x_px"] - m["x_px_t"], m["y_px"] - m["y_px_t"])
    free = m["visible_fraction_t"] > 0.999
    hidden = ~free & (m["visible_fraction_t"] > 0)
    found = m["x_px"].notna()
    e_free = err[free & found]
    ok_hidden = (err[hidden & found] <= 1.0) | ~m.loc[hidden & found, "reliable"].astype(bool)
    rel_hidden = hidden & found & m["reliable"].fillna(False).astype(bool)
    vis_err = (m["visible_fraction"] - m["visible_fraction_t"])[hidden & found]
    return {
        "preset": name,
        "seed": seed,
        "d_px": round(p.d_l_px, 1),
        "found_free": f"{(free & found).sum()}/{free.sum()}",
        "found_pct": round(100 * float((free & found).sum()) / max(int(free.sum()), 1), 2),
        "max_gap": _longest_run((free & ~found).to_numpy()),
        "false": int((found & (err > 0.5 * p.d_l_px)).sum()),
        "med_px": round(float(np.median(e_free)), 3) if len(e_free) else np.nan,
        "p99_px": round(float(np.percentile(e_free, 99)), 3) if len(e_free) else np.nan,
        "hidden_ok": f"{int(ok_hidden.sum())}/{int((hidden & found).sum())}",
        "hidden_n": int(hidden.sum()),
        # worst centre error of a partly hidden frame reported reliable [px]
        "hidden_rel_max_px": round(float(err[rel_hidden].max()), 3) if rel_hidden.any() else np.nan,
        # estimated minus true visible fraction on partly hidden frames (median, worst)
        "vis_err_med": round(float(vis_err.median()), 3) if len(vis_err) else np.nan,
        "vis_err_max": round(float(vis_err.abs().max()), 3) if len(vis_err) else np.nan,
        "unreliable": int((found & ~m["reliable"].fillna(True).astype(bool)).sum()),
        "cpu_ms": round(1e3 * cpu, 3),
    }


def _longest_run(mask: np.ndarray) -> int:
    """Longest run of consecutive True values [frames]."""
    best = run = 0
    for v in mask:
        run = run + 1 if v else 0
        best = max(best, run)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--presets", nargs="+", default=None)
    args = ap.parse_args(argv)
    args.presets = args.presets or default_presets()
    rows = [evaluate(n, s, args.frames) for n in args.presets for s in args.seeds]
    print(pd.DataFrame(rows).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
