"""Benchmark: ``--mode all`` (every opaque bead in every frame, then trackpy) against exact truth.

For each seed of the synthetic preset ``bimodal2d`` (a one-bead-wide flume like the real
BeadTracking frames: 0.2056 mm/px, 130 frames/s, black 6 mm beads among transparent 4 mm ones),
``--frames`` frames are rendered in memory, :func:`flume.tracking.every_bead.detect_all` and
:func:`flume.tracking.linking.link_detections` run with the settings of the ``track`` stage, and the
result is scored against ``Scene.truth_beads()``:

detection (per frame, optimal one-to-one matching within d/2, Hungarian on a KD-tree sparse cost)
    recall and precision for beads with ``visible_fraction >= 0.6`` whose disc is inside the frame
    ("full"), and separately for beads cut by the image border ("border"); false detections
    (matched to no truth bead at all); centre error median / p99 per class.
linking
    fraction of truth beads (seen in >= 2 frames, full class) whose matched detections all carry a
    single particle id that no other truth bead carries ("followed"), the number of identity
    switches (a bead changing id) and of ids shared by two beads.

Scoring exclusion (renderer limit): beads never move vertically in the renderer, so in the top
rows of the bed opaque beads can overlap each other, which is physically impossible. Truth beads
closer than 0.9 d to another truth bead in the same frame are excluded from scoring (they count
neither as missed nor, when detected, as false; detections matched to them are ignored).

Real frames (``--real DIR``, default the shared BeadTracking folder): prints detections per frame,
number of tracks and tracks spanning every frame (no truth there: the counts are for eyeballing).

Speed (``--speed``): frames/s and CPU ms per frame of the detection on the 20 real frames (every
candidate of a frame refined together; CPU also with the C allocator's default thresholds, before
:func:`flume.memory.keep_freed_memory`) against ``trackpy.locate`` on the same frames in the same
process, and on 3 of them the bead-by-bead refinement: its rate and the largest differences
between the two. ``--stages``: CPU ms per frame of each stage (distance map, peaks, ray sampling,
edges, circle fits, consensus fits, visible fraction, deduplication), under cProfile.

Run: ``python benchmarks/bench_track_all.py [--frames 20] [--seeds 0 1 2] [--no-real] [--speed]
[--stages]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

REAL_DIR = Path("/work/shared/real/beadtracking-2d-flume")


def render(params) -> tuple[np.ndarray, pd.DataFrame]:
    from data_synthetic import Scene

    scene = Scene(params)
    frames = np.stack([scene.frame(i) for i in range(params.n_frames)])
    return frames, scene.truth_beads()


def track_all(frames: np.ndarray, *, diameter_px, fps, mm_per_px, d_s_mm, max_row, max_speed=None):
    """Detections and links as the ``track`` stage makes them in ``--mode all``."""
    from flume.io import ArrayRecording
    from flume.tracking.every_bead import detect_all
    from flume.tracking.linking import link_detections, search_range_for

    det = detect_all(
        ArrayRecording(frames), diameter_px=diameter_px, max_row=max_row, progress=False
    )
    search = search_range_for(
        fps=fps, mm_per_px=mm_per_px, every=1, d_s_mm=d_s_mm, max_speed_m_s=max_speed
    )
    tracks = link_detections(
        det, search_range_px=search, memory=5, predict=search > 0.5 * diameter_px
    )
    return tracks, search


def _exclude_overlapping(truth: pd.DataFrame, d: float) -> pd.Series:
    """True for truth beads within 0.9 d of another truth bead in the same frame."""
    from scipy.spatial import cKDTree

    out = pd.Series(False, index=truth.index)
    for _, g in truth.groupby("frame"):
        xy = g[["x_px", "y_px"]].to_numpy()
        pairs = cKDTree(xy).query_pairs(0.9 * d, output_type="ndarray")
        if len(pairs):
            out.loc[g.index[np.unique(pairs.ravel())]] = True
    return out


def match_frame(t_xy: np.ndarray, d_xy: np.ndarray, radius: float):
    """Optimal one-to-one matching within ``radius``: (truth index, detection index) arrays."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    if len(t_xy) == 0 or len(d_xy) == 0:
        return np.array([], int), np.array([], int)
    sp = cKDTree(t_xy).sparse_distance_matrix(cKDTree(d_xy), radius).tocoo()
    big = 1e6
    cost = np.full((len(t_xy), len(d_xy)), big)
    cost[sp.row, sp.col] = sp.data
    # sparse_distance_matrix drops exact zeros; a coincident pair has distance 0 < radius
    ti, di = linear_sum_assignment(cost)
    ok = cost[ti, di] < radius
    return ti[ok], di[ok]


def score(truth: pd.DataFrame, tracks: pd.DataFrame, shape, d: float) -> dict:
    H, W = shape
    R = 0.5 * d
    truth = truth.copy()
    truth["excluded"] = _exclude_overlapping(truth, d)
    inside = (
        (truth["x_px"] >= R - 0.5)
        & (truth["x_px"] <= W - 0.5 - R)
        & (truth["y_px"] >= R - 0.5)
        & (truth["y_px"] <= H - 0.5 - R)
    )
    centre_in = (
        (truth["x_px"] >= -0.5)
        & (truth["x_px"] <= W - 0.5)
        & (truth["y_px"] >= -0.5)
        & (truth["y_px"] <= H - 0.5)
    )
    # border: disc cut by the frame, centre inside it (a centre outside the frame is not reported
    # by design, ``keep_outside=False``); "outside" beads are counted apart, for information
    truth["cls"] = np.where(
        ~centre_in,
        "outside",
        np.where(~inside, "border", np.where(truth["visible_fraction"] >= 0.6, "full", "hidden")),
    )
    rows = []  # one per truth bead and frame: matched detection index or -1
    false_det = 0
    n_det = 0
    for f, g in truth.groupby("frame"):
        dets = tracks[tracks["frame"] == f]
        n_det += len(dets)
        ti, di = match_frame(g[["x_px", "y_px"]].to_numpy(), dets[["x_px", "y_px"]].to_numpy(), R)
        m = np.full(len(g), -1)
        m[ti] = dets.index.to_numpy()[di]
        rows.append(pd.DataFrame({"tidx": g.index, "det": m}))
        unmatched = np.setdiff1d(np.arange(len(dets)), di)
        # an unmatched detection overlapping an excluded (impossible) truth bead is not scored
        ex = g[g["excluded"]][["x_px", "y_px"]].to_numpy()
        if len(unmatched) and len(ex):
            u = dets[["x_px", "y_px"]].to_numpy()[unmatched]
            near = ((u[:, None, :] - ex[None, :, :]) ** 2).sum(-1).min(axis=1) < d * d
            n_det -= int(near.sum())
            unmatched = unmatched[~near]
        false_det += len(unmatched)
    mt = pd.concat(rows).set_index("tidx")
    truth["det"] = mt["det"]
    sc = truth[~truth["excluded"]]
    out = {"n_truth": len(sc), "n_excluded": int(truth["excluded"].sum()), "n_det": n_det}
    out["false"] = false_det
    out["false_per_frame"] = false_det / truth["frame"].nunique()
    # detections matched to excluded beads are neither true nor false: leave them out
    matched_excl = int((truth["excluded"] & (truth["det"] >= 0)).sum())
    for cls in ("full", "border", "hidden", "outside"):
        s = sc[sc["cls"] == cls]
        hit = s[s["det"] >= 0]
        out[f"{cls}_n"] = len(s)
        out[f"{cls}_recall"] = len(hit) / len(s) if len(s) else np.nan
        if len(hit):
            dd = tracks.loc[hit["det"].to_numpy()]
            err = np.hypot(
                dd["x_px"].to_numpy() - hit["x_px"].to_numpy(),
                dd["y_px"].to_numpy() - hit["y_px"].to_numpy(),
            )
            out[f"{cls}_err_med"] = float(np.median(err))
            out[f"{cls}_err_p99"] = float(np.percentile(err, 99))
    n_true = int((sc["det"] >= 0).sum())
    out["precision"] = n_true / max(n_det - matched_excl, 1)
    # linking: full-class beads seen in >= 2 frames
    hits = sc[(sc["det"] >= 0)].copy()
    hits["particle"] = tracks.loc[hits["det"].to_numpy(), "particle"].to_numpy()
    full_ids = sc.loc[sc["cls"] == "full", "bead_id"].unique()
    hits_f = hits[hits["bead_id"].isin(full_ids)]
    owners = hits.groupby("particle")["bead_id"].nunique()
    shared = set(owners[owners > 1].index)
    n_b = followed = switches = 0
    for _, g in hits_f.groupby("bead_id"):
        if len(g) < 2:
            continue
        n_b += 1
        ids = g.sort_values("frame")["particle"].to_numpy()
        switches += int((np.diff(ids) != 0).sum())
        if len(set(ids)) == 1 and ids[0] not in shared:
            followed += 1
    out["beads_linked"] = n_b
    out["followed"] = followed / n_b if n_b else np.nan
    out["id_switches"] = switches
    out["shared_ids"] = len(shared)
    out["n_tracks"] = int(tracks["particle"].nunique())
    return out


def run_synthetic(seeds, n_frames, max_speed=None) -> pd.DataFrame:
    from data_synthetic import preset

    res = []
    for s in seeds:
        p = preset("bimodal2d", n_frames=n_frames, seed=s)
        frames, truth = render(p)
        d = p.d_l_mm / p.mm_per_px
        t0 = time.perf_counter()
        tracks, search = track_all(
            frames,
            diameter_px=d,
            fps=p.fps,
            mm_per_px=p.mm_per_px,
            d_s_mm=p.d_s_mm,
            max_row=p.bottom_row_px,
            max_speed=max_speed,
        )
        dt = time.perf_counter() - t0
        r = {"seed": s, "search_px": search, "s_per_frame": dt / n_frames}
        r.update(score(truth, tracks, frames.shape[1:], d))
        res.append(r)
    return pd.DataFrame(res)


def run_real(folder: Path, max_speed=None) -> dict:
    import cv2

    files = sorted(folder.glob("BaumerBim*.tif"))
    frames = np.stack([cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files])
    mm_per_px, fps = 0.2056, 130.0
    d = 6.0 / mm_per_px
    base = cv2.imread(str(folder / "sequence_base_mask.tif"), cv2.IMREAD_GRAYSCALE)
    base_top = int(np.argmax((base > 0).any(axis=1))) if base is not None else None
    tracks, search = track_all(
        frames,
        diameter_px=d,
        fps=fps,
        mm_per_px=mm_per_px,
        d_s_mm=4.0,
        max_row=base_top,
        max_speed=max_speed,
    )
    per = tracks.groupby("frame").size()
    length = tracks.groupby("particle")["frame"].nunique()
    return {
        "frames": len(frames),
        "search_px": round(search, 1),
        "det_per_frame_min": int(per.min()),
        "det_per_frame_med": float(per.median()),
        "det_per_frame_max": int(per.max()),
        "unreliable": int((~tracks["reliable"]).sum()),
        "n_tracks": int(length.size),
        "tracks_all_frames": int((length == len(frames)).sum()),
        "tracks_1_frame": int((length == 1).sum()),
        "base_top_row": base_top,
    }


def speed_real(folder: Path, n_frames: int = 20, n_check: int = 3) -> dict:
    """frames/s and CPU ms per frame of ``--mode all`` detection on the real frames (every
    candidate of a frame refined together) against ``trackpy.locate`` (its default engine,
    diameter the nearest odd number of pixels) on the same frames in the same process; and,
    on the first ``n_check`` frames, the same detection bead by bead (the scalar
    :func:`flume.tracking.refine.refine_bead`): its rate, and the largest differences of the
    two (same rows, centres, sizes, flags)."""
    import cv2
    import trackpy

    from flume.io import ArrayRecording
    from flume.tracking.every_bead import detect_all

    files = sorted(folder.glob("BaumerBim*.tif"))[:n_frames]
    frames = np.stack([cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files])
    d = 6.0 / 0.2056
    base = cv2.imread(str(folder / "sequence_base_mask.tif"), cv2.IMREAD_GRAYSCALE)
    base_top = int(np.argmax((base > 0).any(axis=1))) if base is not None else None
    out: dict = {"frames": len(frames)}

    def detect(fr, batched=True):
        return detect_all(
            ArrayRecording(fr), diameter_px=d, max_row=base_top, progress=False, batched=batched
        )

    # first with the C allocator's default thresholds (flume.memory.keep_freed_memory is
    # process wide and cannot be undone), then as the package runs
    import flume.tracking.every_bead as eb

    keep = eb.keep_freed_memory
    eb.keep_freed_memory = lambda: False
    try:
        detect(frames[:1])  # imports, first-call costs
        c0 = time.process_time()
        detect(frames)
        out["default_malloc_cpu_ms_per_frame"] = 1e3 * (time.process_time() - c0) / len(frames)
    finally:
        eb.keep_freed_memory = keep
    detect(frames[:1])
    t0, c0 = time.perf_counter(), time.process_time()
    det = detect(frames)
    out["batched_fps"] = len(frames) / (time.perf_counter() - t0)
    out["batched_cpu_ms_per_frame"] = 1e3 * (time.process_time() - c0) / len(frames)
    out["detections_per_frame"] = len(det) / len(frames)
    trackpy.quiet()
    diam = round(d) | 1
    trackpy.locate(255 - frames[0], diam, engine="python")
    t0, c0 = time.perf_counter(), time.process_time()
    for f in frames:
        trackpy.locate(255 - f, diam, engine="python")
    out["trackpy_locate_fps"] = len(frames) / (time.perf_counter() - t0)
    out["trackpy_cpu_ms_per_frame"] = 1e3 * (time.process_time() - c0) / len(frames)
    out["batched/trackpy"] = out["batched_fps"] / out["trackpy_locate_fps"]
    out["default_malloc/kept_cpu"] = (
        out["default_malloc_cpu_ms_per_frame"] / out["batched_cpu_ms_per_frame"]
    )
    t0 = time.perf_counter()
    one = detect(frames[:n_check], batched=False)
    out["bead_by_bead_fps"] = n_check / (time.perf_counter() - t0)
    a = det[det["frame"] < n_check].reset_index(drop=True)
    out["check_frames"] = n_check
    out["same_rows"] = len(a) == len(one) and bool((a["frame"] == one["frame"]).all())
    if out["same_rows"]:
        out["max_centre_diff_px"] = float(
            np.hypot(a["x_px"] - one["x_px"], a["y_px"] - one["y_px"]).max()
        )
        out["max_diameter_diff_px"] = float((a["diameter_px"] - one["diameter_px"]).abs().max())
        out["same_flags"] = bool((a["reliable"] == one["reliable"]).all())
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


#: the stages of ``--mode all`` detection timed by :func:`stages_real` (module, function)
STAGES = (
    ("cv2", "distanceTransform"),
    ("cv2", "remap"),
    ("flume.tracking.candidates", "disc_peaks"),
    ("flume.tracking.refine_frame", "_profiles"),
    ("flume.tracking.refine_frame", "_interior_levels"),
    ("flume.tracking.refine_batch", "_edge_points_batch"),
    ("flume.tracking.refine_batch", "_fit_circle_batch"),
    ("flume.tracking.refine_frame", "_consensus_fit_batch"),
    ("flume.tracking.refine_frame", "_visible_fraction_frame"),
    ("flume.tracking.every_bead", "_deduplicate"),
    ("flume.tracking.every_bead", "iter_detect_all"),
)


def stages_real(folder: Path, n_frames: int = 20) -> dict:
    """CPU ms per frame of each stage of the detection on the real frames, under cProfile
    (cumulative time per call site; the profiler adds a little to each call):
    ``_fit_circle_batch`` includes the fits inside the consensus fit, ``iter_detect_all``
    is the whole detection."""
    import cProfile
    import pstats

    import cv2

    from flume.io import ArrayRecording
    from flume.tracking.every_bead import detect_all

    files = sorted(folder.glob("BaumerBim*.tif"))[:n_frames]
    frames = np.stack([cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files])
    d = 6.0 / 0.2056
    detect_all(ArrayRecording(frames[:1]), diameter_px=d, progress=False)
    prof = cProfile.Profile(timer=time.process_time)
    prof.enable()
    detect_all(ArrayRecording(frames), diameter_px=d, progress=False)
    prof.disable()
    st = pstats.Stats(prof).stats
    out = {}
    for mod, name in STAGES:
        cum = sum(
            v[3]
            for (file, _, func), v in st.items()
            if func in (name, f"<{name}>") and (mod == "cv2" or mod.replace(".", "/") in file)
        )
        out[f"{name}_ms"] = round(1e3 * cum / len(frames), 2)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--max-speed", type=float, default=None, help="m/s (default: one d_s/frame)")
    ap.add_argument("--real", type=Path, default=REAL_DIR)
    ap.add_argument("--no-real", action="store_true")
    ap.add_argument("--speed", action="store_true", help="only the real-frame speed comparison")
    ap.add_argument(
        "--stages", action="store_true", help="only the CPU per stage of the real-frame detection"
    )
    a = ap.parse_args(argv)
    if a.speed:
        print("real frames, --mode all detection:", speed_real(a.real))
        return 0
    if a.stages:
        print("real frames, CPU ms per frame and stage:", stages_real(a.real))
        return 0
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 40)
    df = run_synthetic(a.seeds, a.frames, a.max_speed)
    cols = [
        "seed",
        "full_n",
        "full_recall",
        "precision",
        "false_per_frame",
        "full_err_med",
        "full_err_p99",
        "border_n",
        "border_recall",
        "border_err_med",
        "border_err_p99",
        "hidden_n",
        "hidden_recall",
        "outside_n",
        "outside_recall",
        "followed",
        "id_switches",
        "shared_ids",
        "n_excluded",
        "s_per_frame",
    ]
    print(df[[c for c in cols if c in df]].round(4).to_string(index=False))
    if not a.no_real and a.real.exists():
        print("real:", run_real(a.real, a.max_speed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
