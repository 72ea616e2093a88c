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
