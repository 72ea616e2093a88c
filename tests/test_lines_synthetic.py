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
#: docs/validation.md): a one-layer bed of mostly black beads, whose blurred edges the log image
#: under-weights, puts the half-absorbance line about 0.2 d_s deep
BED_TOLERANCE_DS = {"bimodal2d": 0.3}


def scene_and_experiment(name: str, n: int = N_FRAMES, **overrides):
    p = ds.preset(name, n_frames=n, seed=0, **overrides)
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
