"""The track stage end to end on small synthetic recordings (data_synthetic), and its bad inputs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from flume.config import load_experiment
from flume.io import ArrayRecording
from flume.pipeline import run_stage
from flume.rundir import OutputExistsError, RunDir
from flume.stages.track import run
from flume.tracking.every_bead import TRACK_COLUMNS

data_synthetic = pytest.importorskip("data_synthetic")


def _recording(tmp_path, name="Sh1W1r1", **overrides):
    scene = data_synthetic.Scene(data_synthetic.preset(name, **overrides))
    toml = data_synthetic.write_recording(scene, tmp_path / "rec", fmt="png", progress=False)
    return load_experiment(toml), scene.truth_intruder()


@pytest.mark.slow
def test_track_intruder_recovers_truth(tmp_path):
    exp, truth = _recording(tmp_path, n_frames=20, seed=3)
    summary = run_stage(exp, RunDir(tmp_path / "run"), "track", progress=False)
    assert summary["status"] == "ok"
    out = pd.read_csv(tmp_path / "run" / "intruder.csv")
    assert list(out.columns[: len(TRACK_COLUMNS)]) == TRACK_COLUMNS
    assert "depth_mm" in out
    m = truth.merge(out, on="frame", suffixes=("_t", ""))
    assert len(m) >= 0.995 * len(truth)
    err = np.hypot(m["x_px"] - m["x_px_t"], m["y_px"] - m["y_px_t"])
    assert np.median(err) <= 0.15 and np.percentile(err, 99) <= 0.5
    # physical coordinates follow the same convention as the truth (Calibration)
    assert np.allclose(m["z_mm"], m["z_mm_t"], atol=0.5 * exp.recording.mm_per_px)
    assert np.allclose(m["x_mm"], m["x_mm_t"], atol=0.5 * exp.recording.mm_per_px)
    assert np.allclose(m["t_s"], m["t_s_t"])
    assert (tmp_path / "run" / "figures" / "trajectory.png").exists()
    with pytest.raises(OutputExistsError, match="--force"):
        run(exp, RunDir(tmp_path / "run"), progress=False)


@pytest.fixture
def no_lines(monkeypatch):
    """Skip the bed-line stage where a test does not need depth_mm (it is tested on its own)."""
    import flume.stages.track

    monkeypatch.setattr(flume.stages.track, "_bed_row", lambda run_dir: None)


@pytest.mark.slow
def test_every_nth_frame(tmp_path, no_lines):
    exp, _truth = _recording(tmp_path, n_frames=15, seed=1)
    run(exp, RunDir(tmp_path / "run"), every=5, progress=False)
    out = pd.read_csv(tmp_path / "run" / "intruder.csv")
    assert list(out["frame"]) == list(range(0, 15, 5))


def test_no_opaque_bead_is_partial_not_invented(tmp_path, no_lines):
    exp, _ = _recording(tmp_path, n_frames=8, seed=0, intruder=False)
    summary = run(exp, RunDir(tmp_path / "run"), progress=False)
    assert summary["status"] == "partial"
    assert "no opaque bead" in summary["message"]
    assert pd.read_csv(tmp_path / "run" / "intruder.csv").empty


@pytest.mark.slow
def test_intruder_leaving_the_roi(tmp_path, no_lines):
    exp, _truth = _recording(
        tmp_path, n_frames=25, seed=0, start_x_frac=0.97, intruder_u_m_s=0.3, plateau_s=10.0
    )
    summary = run(exp, RunDir(tmp_path / "run"), progress=False)
    out = pd.read_csv(tmp_path / "run" / "intruder.csv")
    assert summary["status"] == "partial"
    assert summary["lost_near_edge"] == "right"  # flow left to right: it left downstream
    assert out["frame"].max() < 24
    # no position beyond the frame was fabricated
    assert (out["x_px"] <= 1024).all()


def test_cli_exit_codes(tmp_path, no_lines):
    from flume.cli import main

    exp, _ = _recording(tmp_path, n_frames=6, seed=0, intruder=False)
    assert main(["track", str(exp.path), "--out", str(tmp_path / "r"), "--no-progress"]) == 1


def test_parquet_without_pyarrow_is_a_clear_error(tmp_path, no_lines, monkeypatch, capsys):
    """--table parquet without pyarrow: exit code 2 and a message naming the file and the extra,
    before any frame is read; no tracks file is left."""
    import sys

    from flume.cli import main

    exp, _ = _recording(tmp_path, n_frames=3, seed=0)
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    out = tmp_path / "r"
    args = ["track", str(exp.path), "--out", str(out), "--no-progress", "--mode", "all"]
    assert main([*args, "--table", "parquet"]) == 2
    err = capsys.readouterr().err
    assert "tracks.parquet" in err and "pyarrow" in err and "parquet' extra" in err
    assert not list(out.glob("tracks*"))


# -- intruder-mode tracker (flume.tracking.intruder) -------------------------------------------


def _rendered(name, n, seed, **overrides):
    p = data_synthetic.preset(name, n_frames=n, seed=seed, **overrides)
    scene = data_synthetic.Scene(p)
    return ArrayRecording([scene.frame(i) for i in range(n)]), scene.truth_intruder(), p.d_l_px


def _errors(truth, det):
    m = truth.merge(det, on="frame", suffixes=("_t", ""))
    return m, np.hypot(m["x_px"] - m["x_px_t"], m["y_px"] - m["y_px_t"])


def test_fast_path_matches_window_search():
    from flume.config import TrackSettings
    from flume.tracking.intruder import track_intruder

    rec, truth, d = _rendered("Sh2W2r2.5", 40, 5)
    fast = track_intruder(rec, diameter_px=d, progress=False)
    assert fast.attrs["searches"]["fast"] >= 0.6 * len(truth)  # the fast path is really taken
    # a zero shift tolerance sends every frame through the window search
    full = track_intruder(
        rec, diameter_px=d, settings=TrackSettings(fast_max_shift_d=0.0), progress=False
    )
    assert full.attrs["searches"]["fast"] == 0
    assert list(fast["frame"]) == list(full["frame"]) == list(truth["frame"])
    both = fast.merge(full, on="frame", suffixes=("", "_full"))
    diff = np.hypot(both["x_px"] - both["x_px_full"], both["y_px"] - both["y_px_full"])
    assert np.median(diff) < 0.05 and diff.max() < 0.3
    _m, err = _errors(truth, fast)
    assert np.median(err) <= 0.15 and np.percentile(err, 99) <= 0.5


def test_batched_fast_path_matches_frame_by_frame():
    from flume.tracking.intruder import track_intruder

    rec, truth, d = _rendered("Sh2W2r2.5", 40, 5)
    one = track_intruder(rec, diameter_px=d, progress=False, batch=1)
    many = track_intruder(rec, diameter_px=d, progress=False, batch=16)
    assert list(one["frame"]) == list(many["frame"]) == list(truth["frame"])
    assert many.attrs["searches"] == one.attrs["searches"]
    both = one.merge(many, on="frame", suffixes=("", "_b"))
    diff = np.hypot(both["x_px"] - both["x_px_b"], both["y_px"] - both["y_px_b"])
    # the batch starts at an extrapolation, not each frame's own prediction: equal within the
    # centre's scatter (0.02-0.05 px), not to the bit
    assert np.median(diff) < 0.02 and diff.max() < 0.1
    assert (both["reliable"] == both["reliable_b"]).all()


def test_partly_hidden_intruder_is_within_1px_or_flagged():
    from flume.tracking.intruder import track_intruder

    rec, truth, d = _rendered("occluded", 30, 2)
    det = track_intruder(rec, diameter_px=d, progress=False)
    m, err = _errors(truth, det)
    assert len(m) >= 0.9 * len(truth)
    assert ((err <= 1.0) | ~m["reliable"]).all()


def test_mostly_covered_intruder_is_kept_flagged_not_lost():
    # occluded seed 6: from frame 45 on, front beads leave 55-66 % of the intruder visible; the
    # fit keeps the visible arc (or is flagged) instead of a gap
    from flume.tracking.intruder import track_intruder

    rec, truth, d = _rendered("occluded", 60, 6)
    det = track_intruder(rec, diameter_px=d, progress=False)
    m, err = _errors(truth, det)
    assert len(m) >= 58
    assert ((err <= 1.0) | ~m["reliable"]).all()
    late = m[m["frame"] >= 45]
    assert len(late) >= 14 and not (late["reliable"] & (late["visible_fraction"] >= 0.6)).all()


def test_dense_bed_tracked_at_the_opaque_level():
    """W/d_s = 7.5, the darkest bed of the nuisance sweep (27 % of the backlight, dark rims):
    every frame found, no gap, no false intruder, sub-0.25 px centres, and most frames on the
    fast path (the window search is the exception, the full frame once)."""
    from flume.tracking.intruder import track_intruder

    rec, truth, d = _rendered("sweep0", 30, 3)
    det = track_intruder(rec, diameter_px=d, progress=False)
    m, err = _errors(truth, det)
    assert len(m) == len(truth) and m["reliable"].all()
    assert np.median(err) <= 0.25 and err.max() <= 0.6
    assert det.attrs["searches"]["full"] == 1
    assert det.attrs["searches"]["fast"] >= 0.8 * len(truth)


def test_failed_window_search_widens_before_the_full_frame():
    """A jump the first window cannot see (the intruder moved 3 D between two frames) is found
    by the widened windows, not by a full-frame search."""
    from flume.tracking.intruder import track_intruder

    rec, truth, d = _rendered("Sh2W2r2.5", 12, 0, intruder_u_m_s=0.0, plateau_s=10.0)
    frames = [rec[i].copy() for i in range(12)]
    shift = int(3 * d)
    for i in range(6, 12):  # the second half of the recording, shifted sideways
        frames[i] = np.roll(frames[i], shift, axis=1)
    det = track_intruder(ArrayRecording(frames), diameter_px=d, progress=False)
    assert list(det["frame"]) == list(range(12))
    assert det.attrs["searches"]["full"] == 1 and det.attrs["searches"]["window"] >= 1
    x_t = truth["x_px"].to_numpy() + np.where(np.arange(12) >= 6, shift, 0)
    assert np.abs(det["x_px"].to_numpy() - x_t).max() < 0.5


def test_no_false_intruder_in_a_dense_bed_without_one():
    from flume.tracking.intruder import track_intruder

    rec, _truth, d = _rendered("sweep0", 6, 1, intruder=False)
    assert track_intruder(rec, diameter_px=d, progress=False).empty


def test_opencv_thread_count_restored():
    import cv2

    from flume.tracking.intruder import track_intruder

    before = cv2.getNumThreads()
    rec, _truth, d = _rendered("Sh1W1r1", 3, 0)
    track_intruder(rec, diameter_px=d, progress=False)
    assert cv2.getNumThreads() == before


def _match(truth_xy: np.ndarray, det_xy: np.ndarray, radius: float):
    """Optimal one-to-one matching within ``radius``: (truth index, detection index)."""
    from scipy.optimize import linear_sum_assignment

    if len(truth_xy) == 0 or len(det_xy) == 0:
        return np.array([], int), np.array([], int)
    dist = np.hypot(*(truth_xy[:, None, :] - det_xy[None, :, :]).transpose(2, 0, 1))
    cost = np.where(dist < radius, dist, 1e6)
    ti, di = linear_sum_assignment(cost)
    ok = cost[ti, di] < radius
    return ti[ok], di[ok]


@pytest.mark.slow
def test_mode_all_bimodal2d_against_truth(tmp_path, no_lines):
    """--mode all on a cropped bimodal2d recording (the 2D real frames' look): every opaque bead
    found, no false detection, sub-0.15 px centres, and each bead keeps one track id.

    The renderer moves beads horizontally only, so opaque beads in the bed can overlap each other
    (physically impossible): truth beads closer than 0.9 d to another are not scored, nor
    detections overlapping them (benchmarks/bench_track_all.py documents the same rule)."""
    exp, _ = _recording(tmp_path, "bimodal2d", n_frames=6, seed=0, width_px=320)
    scene = data_synthetic.Scene(
        data_synthetic.preset("bimodal2d", n_frames=6, seed=0, width_px=320)
    )
    truth = scene.truth_beads()
    run(exp, RunDir(tmp_path / "run"), mode="all", progress=False)
    tracks = pd.read_csv(tmp_path / "run" / "tracks.csv")
    d = exp.d_l_px
    W = scene.params.width_px
    found, n_full, n_true, n_det, errs, owner = 0, 0, 0, 0, [], []
    for f, g in truth.groupby("frame"):
        xy = g[["x_px", "y_px"]].to_numpy()
        dd = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(dd, np.inf)
        excluded = dd.min(axis=1) < 0.9 * d
        dets = tracks[tracks["frame"] == f]
        dxy = dets[["x_px", "y_px"]].to_numpy()
        ti, di = _match(xy, dxy, 0.5 * d)
        full = (
            (g["visible_fraction"].to_numpy() >= 0.6)
            & (xy[:, 0] >= d / 2)
            & (xy[:, 0] <= W - 1 - d / 2)
            & ~excluded
        )
        n_full += int(full.sum())
        sel = full[ti]
        found += int(sel.sum())
        errs += list(np.hypot(*(xy[ti[sel]] - dxy[di[sel]]).T))
        owner += list(zip(g["bead_id"].to_numpy()[ti[sel]], dets["particle"].to_numpy()[di[sel]]))
        # precision: detections not overlapping an excluded bead, true if matched to a scored one
        near_ex = np.zeros(len(dets), bool)
        if excluded.any():
            de = np.hypot(*(dxy[:, None, :] - xy[excluded][None, :, :]).transpose(2, 0, 1))
            near_ex = de.min(axis=1) < d
        matched_ok = np.zeros(len(dets), bool)
        matched_ok[di[~excluded[ti]]] = True
        matched_ex = np.zeros(len(dets), bool)
        matched_ex[di[excluded[ti]]] = True
        counted = ~matched_ex & (matched_ok | ~near_ex)
        n_det += int(counted.sum())
        n_true += int((counted & matched_ok).sum())
    assert n_full > 150
    assert found / n_full >= 0.99
    assert n_true / n_det >= 0.99
    assert np.median(errs) <= 0.15
    links = pd.DataFrame(owner, columns=["bead", "particle"])
    per_bead = links.groupby("bead")["particle"].nunique()
    per_id = links.groupby("particle")["bead"].nunique()
    shared = set(per_id[per_id > 1].index)
    ok = [
        b
        for b, g in links.groupby("bead")
        if per_bead[b] == 1 and g["particle"].iloc[0] not in shared
    ]
    assert len(ok) / len(per_bead) >= 0.98


def test_mode_all_stage_streams_the_same_links_as_in_memory(tmp_path, no_lines):
    """The track stage in mode all detects, links and writes frame by frame: the same tracks.csv
    (links, centres, physical columns) and intruder.csv as linking the whole recording in memory;
    with --table parquet the same table as tracks.parquet, read wherever tracks are read."""
    import io

    from flume.io import open_recording
    from flume.pipeline import _done
    from flume.tracking.tracks import measure_tracks

    exp, _ = _recording(tmp_path, "bimodal2d", n_frames=8, seed=0, width_px=320)
    summary = run(exp, RunDir(tmp_path / "run"), mode="all", progress=False, figures=False)
    streamed = pd.read_csv(tmp_path / "run" / "tracks.csv")
    with open_recording(exp) as rec:
        whole = measure_tracks(rec, exp, bed_row_px=None, mode="all")
    expected = pd.read_csv(io.StringIO(whole.tracks.to_csv(index=False)))
    pd.testing.assert_frame_equal(streamed, expected)
    assert len(streamed) > 100 and streamed["particle"].nunique() > 10
    assert summary["n_tracks"] == whole.summary["n_tracks"]
    assert summary["frames_detected"] == whole.summary["frames_detected"] == 8
    intruder = pd.read_csv(tmp_path / "run" / "intruder.csv")
    assert len(intruder) and list(intruder["frame"]) == list(whole.intruder["frame"])
    np.testing.assert_allclose(intruder["x_px"], whole.intruder["x_px"])

    pytest.importorskip("pyarrow")
    run_pq = RunDir(tmp_path / "run_pq")
    run(exp, run_pq, mode="all", table="parquet", progress=False, figures=False)
    assert not (run_pq.path / "tracks.csv").exists()
    got = run_pq.read_csv("tracks.csv")  # how the later stages read tracks
    pd.testing.assert_frame_equal(got, whole.tracks.reset_index(drop=True), check_dtype=False)
    assert _done(run_pq, "track")
    with pytest.raises(OutputExistsError, match=r"tracks\.parquet"):
        run(exp, run_pq, mode="all", progress=False, figures=False)


def test_one_per_frame_linking_is_trackpys():
    """The intruder's linking without trackpy (one detection per frame at most): the same
    table and ids as trackpy's Crocker-Grier linking, over random walks with jumps, gaps,
    strides and memories (a jump beyond the search range starts a track, a gap longer than
    the memory too, and a track seen within the memory is continued)."""
    from flume.tracking.linking import link_detections
    from flume.tracking.tracks import link_one_per_frame

    rng = np.random.default_rng(1)
    new_tracks = 0
    for _ in range(60):
        n = int(rng.integers(1, 60))
        step = int(rng.integers(1, 4))
        frames = np.sort(rng.choice(np.arange(0, 150 * step, step), size=n, replace=False))
        pos = np.cumsum(rng.normal(0, 3, size=(n, 2)), axis=0) + 100
        jumps = rng.random(n) < 0.15
        pos[jumps] += rng.normal(0, 40, size=(int(jumps.sum()), 2))
        det = pd.DataFrame(
            {"frame": frames, "x_px": pos[:, 0], "y_px": pos[:, 1], "diameter_px": 20.0}
        )
        sr, mem = float(rng.uniform(3, 30)), int(rng.integers(0, 4))
        got = link_one_per_frame(det, search_range_px=sr, memory=mem)
        want = link_detections(det, search_range_px=sr, memory=mem, predict=False)
        pd.testing.assert_frame_equal(got, want)
        new_tracks += int(got["particle"].max())
    assert new_tracks > 100  # the cases did split tracks
    empty = pd.DataFrame({"frame": [], "x_px": [], "y_px": []})
    assert link_one_per_frame(empty, search_range_px=5.0)["particle"].dtype == np.int64
    with pytest.raises(ValueError, match="at most one detection per frame"):
        link_one_per_frame(pd.concat([det, det]), search_range_px=5.0)


def test_intruder_mode_imports_neither_trackpy_nor_matplotlib_without_figures(tmp_path):
    """The track stage in intruder mode links without trackpy (its import is a third of a
    short run's fixed cost) and, with --no-figures, draws nothing (no matplotlib): the whole
    measurement of a recording, in a fresh interpreter."""
    import subprocess
    import sys
    from pathlib import Path

    scene = data_synthetic.Scene(data_synthetic.preset("Sh1W1r1", n_frames=6, width_px=320))
    toml = data_synthetic.write_recording(scene, tmp_path / "rec", progress=False)
    code = (
        "import sys\n"
        "from flume.config import load_experiment\n"
        "from flume.io import open_recording\n"
        "from flume.tracking.tracks import measure_tracks\n"
        f"exp = load_experiment({str(toml)!r})\n"
        "with open_recording(exp) as rec:\n"
        "    res = measure_tracks(rec, exp, bed_row_px=None, mode='intruder')\n"
        "assert len(res.intruder) == 6 and res.tracks['particle'].nunique() == 1, res.tracks\n"
        "print(sorted(m for m in ('trackpy', 'matplotlib') if m in sys.modules))\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def test_overlay_is_drawn_on_the_frame_pixels_and_the_trajectory_decimated(tmp_path):
    """The overlay crop is the frame's own pixels (enlarged, nearest) with the intruder's circle
    in blue where the fit is; a long trajectory is drawn from at most MAX_POINTS positions per
    curve, the first and the last among them."""
    import cv2

    from flume.plots.tracking import MAX_POINTS, _decimated, plot_overlay, plot_trajectory

    rng = np.random.default_rng(0)
    frame = rng.integers(100, 200, size=(300, 500)).astype(np.uint8)
    det = pd.DataFrame(
        {
            "x_px": [250.0, 40.0],
            "y_px": [150.0, 30.0],
            "diameter_px": [20.0, 10.0],
            "reliable": [True, False],
            "particle": [0, 1],
        }
    )
    (path,) = plot_overlay(frame, det, tmp_path / "ov", intruder=det.iloc[:1], crop_px=40.0)
    img = cv2.imread(str(path))
    band = img.shape[0] - img.shape[1]  # the crop is square (81 px), the title band above it
    scale = min(4, 600 // 81)
    assert img.shape[1] == 81 * scale and band > 0
    crop = img[band:]
    # the crop's pixels are the frame's, where nothing is drawn (a corner)
    np.testing.assert_array_equal(crop[0, 0], [frame[110, 210]] * 3)
    # the intruder's circle passes 10 px right of its centre (column 250 -> crop column 40)
    ring = crop[40 * scale + scale // 2, (50 * scale) - 2 : (50 * scale) + scale + 2]
    assert (np.abs(ring.astype(int) - [255, 191, 0]).sum(axis=1) < 60).any()

    n = 3 * MAX_POINTS + 7
    keep = _decimated(np.arange(n), n, MAX_POINTS)
    assert len(keep) <= MAX_POINTS + 1 and keep[0] == 0 and keep[-1] == n - 1
    frames = np.r_[np.arange(n // 2), np.arange(n // 2, n) + 50]  # a gap of 50 frames
    traj = pd.DataFrame(
        {
            "frame": frames,
            "t_s": frames / 260.0,
            "x_mm": frames * 0.01,
            "z_mm": -3.0,
            "y_px": 100.0,
            "sigma_px": 0.05,
            "reliable": True,
        }
    )
    (png,) = plot_trajectory(traj, tmp_path / "traj", mm_per_px=0.1)
    assert png.suffix == ".png" and png.stat().st_size > 1000


@pytest.mark.slow
def test_mode_all_streamed_links_equal_in_memory_on_40_frames(tmp_path, no_lines):
    """The streamed ``--mode all`` on 40 frames of ``bimodal2d`` (chunks of 50 frames, so the
    end of the stream flushes a partial chunk; beads entering and leaving, new ids throughout):
    the same tracks.csv as linking the whole recording in memory
    (``benchmarks/bench_long.py --mode-all`` checks 2,000 cycled frames the same way), and the
    same intruder.csv as select_intruder on the whole table."""
    import io

    from flume.io import open_recording
    from flume.tracking.tracks import measure_tracks

    exp, _ = _recording(tmp_path, "bimodal2d", n_frames=40, seed=1, width_px=320)
    run(exp, RunDir(tmp_path / "run"), mode="all", progress=False, figures=False)
    streamed = pd.read_csv(tmp_path / "run" / "tracks.csv")
    with open_recording(exp) as rec:
        whole = measure_tracks(rec, exp, bed_row_px=None, mode="all")
    expected = pd.read_csv(io.StringIO(whole.tracks.to_csv(index=False)))
    pd.testing.assert_frame_equal(streamed, expected)
    assert streamed["frame"].nunique() == 40 and streamed["particle"].nunique() > 20
    intruder = pd.read_csv(tmp_path / "run" / "intruder.csv")
    want = pd.read_csv(io.StringIO(whole.intruder.to_csv(index=False)))
    pd.testing.assert_frame_equal(intruder, want)
    assert len(intruder) >= 30


def test_streamed_intruder_selection_is_select_intruders():
    """StreamedIntruder (summaries of finished tracks, rows on disk) chooses what
    select_intruder chooses on the whole table: random segments of several sizes, lengths and
    gaps, chained or not, fed in chunks of frames."""
    from flume.tracking.linking import select_intruder
    from flume.tracking.tracks import StreamedIntruder

    rng = np.random.default_rng(4)
    D = 20.0
    for trial in range(40):
        rows, pid = [], 0
        for _ in range(int(rng.integers(1, 12))):
            f0 = int(rng.integers(0, 300))
            n = int(rng.integers(1, 80))
            d = D * float(rng.choice([0.7, 0.97, 1.0, 1.03, 1.4]))
            x0, y0 = rng.uniform(0, 200, size=2)
            for k in range(n):
                rows.append((f0 + k, x0 + 2 * k, y0, d + rng.normal(0, 0.3), pid))
            pid += 1
        df = pd.DataFrame(rows, columns=["frame", "x_px", "y_px", "diameter_px", "particle"])
        df = df.sort_values(["frame", "particle"]).reset_index(drop=True)
        jump = None if trial % 4 == 0 else float(rng.uniform(1, 30))
        want = select_intruder(df, D, max_jump_px=jump)
        picker = StreamedIntruder(D, 0.1, close_after=3)
        for a in range(0, int(df["frame"].max()) + 1, 37):
            picker.add(df[(df["frame"] >= a) & (df["frame"] < a + 37)].reset_index(drop=True))
        got = picker.select(max_jump_px=jump)
        pd.testing.assert_frame_equal(got, want.reset_index(drop=True), check_dtype=False)
