"""Water line and bed line against the exact truth of the synthetic recordings, every preset."""

from __future__ import annotations

import numpy as np
import pytest
import tomllib

from flume.io import ArrayRecording

ds = pytest.importorskip("data_synthetic")
from data_synthetic.writer import experiment_toml  # noqa: E402
from flume.config import experiment_from_dict  # noqa: E402
from flume.lines.measure import detect_lines  # noqa: E402

N_FRAMES = 16

#: bed-line tolerance [d_s] against the half-solid-fraction truth where 0.1 is not met (measured,
#: docs/validation.md): in the one-grain-wide mixture of 70 % black beads, clusters of transparent
#: beads at the surface are as bright as water in the log image, so the per-column line dips under
#: them (+0.12 d_s on 16 frames); the brightest bed (sweep3, transmission 0.8) has the smallest
#: contrast and a per-column line skewed deep (+0.13)
BED_TOLERANCE_DS = {"bimodal2d": 0.15, "sweep3": 0.15}


def scene_and_experiment(name: str, n: int = N_FRAMES, seed: int = 0, **overrides):
    p = ds.preset(name, n_frames=n, seed=seed, **overrides)
    scene = ds.Scene(p)
    exp = experiment_from_dict(tomllib.loads(experiment_toml(p, "frames")))
    return (
        scene,
        ArrayRecording([scene.frame(i) for i in range(n)], name=f"<scene {scene.params.name}>"),
        exp,
    )


@pytest.mark.parametrize("name", sorted(ds.list_presets()))
def test_lines_match_truth(name):
    scene, rec, exp = scene_and_experiment(name)
    res = detect_lines(rec, exp, n_frames=N_FRAMES)
    truth = scene.truth_lines()
    water_truth = np.mean([scene.water_line_rows(i).mean() for i in range(N_FRAMES)])
    d_s_px = scene.params.d_s_px
    half = scene.half_solid_fraction_row
    # shown with ``pytest -s``: the accuracy per preset
    print(
        f"{name}: water line {res['water_line']['row_mean'] - water_truth:+.3f} px, bed line "
        f"{(res['bed_line']['row_mean'] - half) / d_s_px:+.3f} d_s from the half-solid-fraction "
        f"truth ({(res['bed_line']['row_mean'] - truth['bed_row']) / d_s_px:+.3f} from the "
        "mean top of the packing)"
    )
    assert abs(res["water_line"]["row_mean"] - water_truth) < 1.0
    assert res["bed_line"]["definition"] == "half-solid-fraction"
    # the intruder is left out of the mean log image, unless the bed itself has opaque beads
    assert res["method"]["bed_opaque"]["opaque_bed_beads"] == (scene.params.opaque_fraction > 0)
    assert abs(res["bed_line"]["row_mean"] - half) < BED_TOLERANCE_DS.get(name, 0.1) * d_s_px
    assert 0 < res["bed_line"]["row_sem"] < 0.1 * d_s_px
    # per column too: the time-averaged water line follows the time-averaged truth
    per_col = np.mean([scene.water_line_rows(i) for i in range(N_FRAMES)], axis=0)
    assert np.percentile(np.abs(np.asarray(res["water_line"]["rows"]) - per_col), 95) < 1.5
    mm = scene.params.mm_per_px
    assert res["h_w_mm"] == pytest.approx(truth["h_w_mm"], abs=(1.0 + 0.25 * d_s_px) * mm)
    if truth["z_origin"] == "bottom":
        assert res["h_b_mm"] == pytest.approx(truth["h_b_mm"], abs=0.25 * d_s_px * mm)
    else:
        assert res["h_b_mm"] == 0.0
    assert res["water_line"]["n_frames"] == N_FRAMES
    assert res["water_undetermined_fraction"] < 0.05
    # 16 frames: the sample is said to be small
    assert res["frames"]["n"] == res["frames"]["n_requested"] == N_FRAMES
    assert len(res["warnings"]) == 1 and "averaged over 16 frames" in res["warnings"][0]


def test_short_recording_uses_every_frame_and_warns(caplog):
    """A recording shorter than ``n_frames`` (default 1000) is averaged over all its frames, and
    lines.json says so; a long enough sample has no warning."""
    from flume.lines.measure import MIN_FRAMES_LINES, frame_count_warnings

    _, rec, exp = scene_and_experiment("Sh2W2r2.5", n=12)
    with caplog.at_level("WARNING", logger="flume.lines.measure"):
        res = detect_lines(rec, exp)
    assert res["frames"] == {
        "start": 0,
        "stop": 12,
        "step": 1,
        "n": 12,
        "n_requested": 1000,
        "n_recording": 12,
        "n_failed": 0,
    }
    assert "12 frames, all the recording has (n_frames = 1000)" in res["warnings"][0]
    assert "12 frames" in caplog.text
    assert frame_count_warnings(MIN_FRAMES_LINES, 1000, 5000) == []
    assert "n_frames = 50 of 5000" in frame_count_warnings(50, 50, 5000)[0]


def test_imposed_bed_grey_level_moves_the_line():
    _, rec, exp = scene_and_experiment("Sh2W2r2.5", n=8)
    auto = detect_lines(rec, exp, n_frames=8)
    g = auto["bed_line"]["grey_level"]
    darker = detect_lines(rec, exp, n_frames=8, bed_grey_level=g - 30)
    assert darker["bed_line"]["grey_level"] == g - 30
    assert darker["method"]["bed_grey_level_auto"] is False
    # a darker level means "more surely in contact": deeper in the image (larger row)
    assert darker["bed_line"]["row_mean"] > auto["bed_line"]["row_mean"]


def test_opaque_bead_is_left_out_of_the_mean_log_image():
    """A black disc crossing a bed of known transmission is left out of the mean log image; thin
    dark rims of the bed, as dark as the disc but narrower than half of it, stay in."""
    import cv2

    from flume.lines.bedline import FrameMoments, opaque_cover

    h, w, d, n = 120, 200, 32.0, 40
    back = np.full((h, w), 200, np.uint8)
    back[60:] = 90  # the bed: a darker lower half
    back[80:83, :] = 5  # a dark rim, 3 px thick, as dark as the disc
    moments = FrameMoments((h, w), n, n_blocks=4, opaque_grey=40.0, opaque_px=d)
    plain = FrameMoments((h, w), n)
    for j in range(n):
        f = back.copy()
        cv2.circle(f, (20 + 4 * j, 50), int(d / 2), 0, -1)
        moments.add(f)
        plain.add(f)
    assert opaque_cover(back, 40.0, d) is None  # the rim alone is no opaque bead
    seen = np.log(back.astype(np.float64) + 1)
    got, before = moments.mean_log_image(), plain.mean_log_image()
    on_path = (slice(40, 60), slice(40, 160))
    assert np.abs(got[on_path] - seen[on_path]).max() < 1e-5
    assert np.abs(before[on_path] - seen[on_path]).max() > 0.5  # the disc darkens a plain mean
    assert np.allclose(got[80:83], seen[80:83])  # the rim stays
    assert np.allclose(np.mean(moments.block_log_means(), axis=0), got, atol=0.1)
    frac = moments.opaque_time_fraction()
    assert 0 < frac[50, 100] < 0.5 and frac[100, 100] == 0


def test_intruder_streak_does_not_raise_the_bed_line():
    """A short recording (150 frames, 560 px) where the intruder rises through the field: before it
    was left out of the mean log image, its streak raised the line by 0.37 d_s; now 0.01."""
    scene, rec, exp = scene_and_experiment(
        "Sh2W2r2.5",
        n=150,
        seed=11,
        width_px=560,
        height_px=260,
        water_row_px=40.0,
        u_b_m_s=0.10,
        start_depth_ds=1.2,
        plateau_s=0.06,
        tan_alpha=0.34,
    )
    res = detect_lines(rec, exp)
    err_ds = (res["bed_line"]["row_mean"] - scene.half_solid_fraction_row) / scene.params.d_s_px
    assert res["method"]["bed_opaque"]["opaque_bed_beads"] is False
    assert abs(err_ds) < 0.1
