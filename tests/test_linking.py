"""Linking (trackpy) and intruder selection."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
import pytest

from flume.tracking.every_bead import detect_opaque_beads
from flume.tracking.linking import link_detections, search_range_for, select_intruder


def test_search_range():
    # 0.83 m/s at 130 fps and 0.2056 mm/px: 31 px per frame
    assert search_range_for(fps=130, mm_per_px=0.2056, every=1, d_s_mm=4, max_speed_m_s=0.83) == (
        pytest.approx(0.83e3 / 130 / 0.2056)
    )
    # without a speed: one bed bead per frame (thesis design rule), times the stride
    assert search_range_for(fps=260, mm_per_px=0.1, every=5, d_s_mm=2) == pytest.approx(100)
    with pytest.raises(ValueError, match="every"):
        search_range_for(fps=260, mm_per_px=0.1, every=0, d_s_mm=2)


def _two_beads(gap_frames=()):
    rows = []
    for f in range(30):
        for pid, (x0, y0, u, d) in enumerate([(10, 50, 2.0, 40.0), (200, 60, 1.0, 20.0)]):
            if pid == 0 and f in gap_frames:
                continue
            rows.append({"frame": f, "x_px": x0 + u * f, "y_px": y0 + 0.1 * f, "diameter_px": d})
    return pd.DataFrame(rows)


def test_link_keeps_gaps_and_identity():
    df = _two_beads(gap_frames=(10, 11))
    tr = link_detections(df, search_range_px=8, memory=3)
    assert tr["particle"].nunique() == 2
    big = tr[tr["diameter_px"] == 40]
    assert big["particle"].nunique() == 1
    assert set(range(30)) - set(big["frame"]) == {10, 11}  # gaps stay gaps
    # a gap longer than the memory splits the track; select_intruder chains it back
    tr2 = link_detections(_two_beads(gap_frames=range(10, 16)), search_range_px=8, memory=2)
    assert tr2[tr2["diameter_px"] == 40]["particle"].nunique() == 2
    intr = select_intruder(tr2, 40.0, max_jump_px=8)
    assert len(intr) == 24 and intr["particle"].nunique() == 1
    assert (intr["diameter_px"] == 40).all()
    assert select_intruder(tr2, 80.0).empty  # nothing of that size


def test_strided_frames_link():
    df = _two_beads()
    df = df[df["frame"] % 3 == 0]
    tr = link_detections(df, search_range_px=8, memory=1)
    assert tr["particle"].nunique() == 2


def test_real_frames_links_follow_every_bead(real_dir):
    files = sorted(real_dir.glob("BaumerBim*.tif"))[:5]
    d = 6.0 / 0.2056
    parts = []
    for i, f in enumerate(files):
        det = detect_opaque_beads(
            cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), diameter_px=d, max_row=297
        )
        det["frame"] = i
        parts.append(det)
    det = pd.concat(parts, ignore_index=True)
    sr = search_range_for(fps=130, mm_per_px=0.2056, every=1, d_s_mm=4.0)
    tr = link_detections(det, search_range_px=sr, memory=2, predict=True)
    length = tr.groupby("particle").size()
    n0 = (det["frame"] == 0).sum()
    # every bead away from the borders is followed through all frames
    assert (length == len(files)).sum() >= n0 - 6
    # no link jumps further than the fastest (saltating) beads move: ~15 px per frame
    step = tr.sort_values("frame").groupby("particle")[["x_px", "y_px"]].diff().dropna()
    assert np.hypot(step["x_px"], step["y_px"]).max() < 17
    # flow right to left: the mean displacement is towards smaller columns
    assert step["x_px"].mean() < 0


def _crossing_beads(n_frames=40, n_beads=30, seed=3, drop=0.05):
    """Beads moving at their own speeds, some missing in some frames (memory bridges them)."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(0, 400, n_beads)
    y0 = rng.uniform(0, 200, n_beads)
    vx = rng.uniform(1, 6, n_beads)
    rows = []
    for f in range(n_frames):
        for b in range(n_beads):
            if rng.random() < drop:
                continue
            rows.append(
                {"frame": 2 * f, "x_px": x0[b] + vx[b] * f, "y_px": y0[b] + 0.5 * np.sin(f + b)}
            )
    return pd.DataFrame(rows)


@pytest.mark.parametrize("predict", [True, False])
def test_streamed_links_equal_in_memory_links(predict):
    """Frame by frame (link_df_iter) gives the same ids as linking the whole table, with a
    stride (frames 0, 2, 4, ...), memory and the velocity predictor."""
    from flume.tracking.linking import link_detections_iter

    det = _crossing_beads()
    whole = link_detections(det, search_range_px=9.0, memory=3, predict=predict)
    stream = link_detections_iter(
        (g for _, g in det.groupby("frame")),
        search_range_px=9.0,
        frame_step=2,
        memory=3,
        predict=predict,
    )
    got = pd.concat(list(stream), ignore_index=True).sort_values(["frame", "particle"])
    cols = ["frame", "particle", "x_px", "y_px"]
    pd.testing.assert_frame_equal(got[cols].reset_index(drop=True), whole[cols])
    assert len(whole) > 1000 and whole["particle"].nunique() >= 30


def test_real_frames_streamed_links_equal_in_memory(real_dir):
    """On the 20 real 2D frames (~300 beads each): the same links, streamed or in memory."""
    from flume.io import Recording
    from flume.tracking.every_bead import detect_all, iter_detect_all
    from flume.tracking.linking import link_detections_iter

    rec = Recording(real_dir / "BaumerBim*.tif", roi=(0, 0, 1280, 320))
    d = 6.0 / 0.2056
    frames = list(iter_detect_all(rec, diameter_px=d, stop=6, progress=False))
    whole = link_detections(
        detect_all(rec, diameter_px=d, stop=6, progress=False), search_range_px=19.5, memory=5
    )
    got = pd.concat(
        list(link_detections_iter(frames, search_range_px=19.5, memory=5)), ignore_index=True
    ).sort_values(["frame", "particle"])
    cols = ["frame", "particle", "x_px", "y_px"]
    pd.testing.assert_frame_equal(got[cols].reset_index(drop=True), whole[cols])
