"""Water and bed lines on hand-made frames and on the real BeadTracking frames; the lines stage."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from flume.lines.bedline import FrameMoments, bed_search_top, detect_bed_line, measure_bed_line
from flume.lines.waterline import (
    average_water_line,
    bridge_gaps,
    detect_water_line,
    detect_water_lines,
    estimate_surface_band,
    opaque_bead_mask,
    watershed_below,
)

H, W = 120, 400


def surface_rows(x: np.ndarray, phase: float = 0.0) -> np.ndarray:
    return 40.0 + 4.0 * np.sin(2 * np.pi * x / 150.0 + phase)


def make_frame(rng, eta, *, beads=(), bed_row=None):
    """Air (200) over water (215), a dark band darkest at ``eta`` (soft above, sharp below),
    opaque discs ``(x, y, r)``, optional dark bed below ``bed_row``, noise."""
    rows = np.arange(H, dtype=float)[:, None]
    dy = rows - eta[None, :]
    img = np.where(dy < 0, 200.0, 215.0)
    sig = np.where(dy < 0, 3.0, 1.2)
    img = img * (1 - 0.9 * np.exp(-((dy / sig) ** 2)))
    if bed_row is not None:
        img = np.where(rows > bed_row, 60.0, img)
    yy, xx = np.mgrid[:H, :W]
    for x, y, r in beads:
        img[(xx - x) ** 2 + (yy - y) ** 2 <= r**2] = 5.0
    img = cv2.GaussianBlur(img, (0, 0), 0.6) + rng.normal(0, 2.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_water_line_follows_the_darkest_row(rng):
    eta = surface_rows(np.arange(W))
    frame = make_frame(rng, eta, bed_row=100)
    rows = detect_water_line(frame, band=(10, 80), grey_level=110)
    assert np.isfinite(rows).all()
    # the parabola through the crest of an asymmetric band leans towards its soft side by up to
    # half a pixel: the tolerance of the synthetic-truth tests is 1 px
    assert np.max(np.abs(rows - eta)) < 0.8
    assert abs(np.mean(rows - eta)) < 0.6
    assert np.std(rows - eta) < 0.15


def test_water_line_default_grey_level_and_full_frame(rng):
    eta = surface_rows(np.arange(W), 1.0)
    rows = detect_water_line(make_frame(rng, eta))
    assert np.nanmax(np.abs(rows - eta)) < 0.8


def test_opaque_bead_touching_the_surface_is_masked_and_bridged(rng):
    eta = np.full(W, 40.0)
    # a 30 px bead whose top touches the surface band, one well below it
    frame = make_frame(rng, eta, beads=[(200, 40 + 14, 15), (320, 75, 15)])
    rows = detect_water_line(frame, band=(10, 95), grey_level=110, bead_diameter_px=30)
    gap = np.flatnonzero(~np.isfinite(rows))
    assert gap.size > 10
    assert gap.min() > 170 and gap.max() < 230  # only around the touching bead
    assert np.nanmax(np.abs(rows - 40.0)) < 0.8  # no column follows the bead outline
    bridged = bridge_gaps(rows)
    assert np.isfinite(bridged).all() and np.max(np.abs(bridged - 40.0)) < 0.8
    # without the bead mask the line is pulled onto the bead outline (jumps > 3 px are dropped,
    # the smaller deviations at its flanks stay): this is what the mask is for
    unmasked = detect_water_line(frame, band=(10, 95), grey_level=110)
    assert np.nanmax(np.abs(unmasked[170:230] - 40.0)) > 1.5


def test_column_step_gives_the_same_line(rng):
    eta = surface_rows(np.arange(W))
    frame = make_frame(rng, eta)
    full = detect_water_line(frame, band=(10, 80), grey_level=110)
    coarse = detect_water_line(frame, band=(10, 80), grey_level=110, column_step=3)
    assert coarse.shape == full.shape
    assert np.nanmax(np.abs(coarse - full)) < 0.5


def test_restricted_watershed_equals_the_full_one(rng):
    """``watershed_below`` floods only the ridge; the labels are those of the full watershed."""
    from skimage.segmentation import watershed

    eta = surface_rows(np.arange(W))
    frame = make_frame(rng, eta, beads=[(200, 54, 15), (320, 75, 15)])
    smooth = cv2.GaussianBlur(frame[10:95].astype(np.float32), (0, 0), 1.0)
    elev = np.maximum(np.float32(110) - smooth, 0.0)
    ignore = opaque_bead_mask(elev > 0, 30.0)
    top, bottom = (elev[0] == 0) & ~ignore[0], ~ignore[-1]
    markers = np.zeros(elev.shape, np.int32)
    markers[0, top], markers[-1, bottom] = 1, 2
    full = watershed(elev, markers, mask=~ignore) == 2
    assert np.array_equal(watershed_below(elev, top, bottom, ignore), full)
    # no mask, seeds on both sides of ridges and plateaus (the bed-line case), random blobs
    blobs = cv2.GaussianBlur(rng.random((H, W)).astype(np.float32), (0, 0), 4.0)
    elev = np.maximum(blobs - np.float32(np.median(blobs)), 0.0)
    top, bottom = rng.random(W) < 0.5, rng.random(W) < 0.5
    markers = np.zeros(elev.shape, np.int32)
    markers[0, top], markers[-1, bottom] = 1, 2
    full = watershed(elev, markers) == 2
    assert np.array_equal(watershed_below(elev, top, bottom), full)


def test_water_lines_of_a_stack_are_those_of_each_frame(rng):
    """``detect_water_lines`` (one call for many frames, as the lines stage runs it) gives each
    frame's line of ``detect_water_line`` to the last bit, and a frame that fails fails alone."""
    frames = [
        make_frame(rng, surface_rows(np.arange(W), ph), beads=beads, bed_row=100)
        for ph, beads in [(0.0, []), (1.0, [(200, 54, 15)]), (2.0, [(90, 52, 15), (320, 75, 15)])]
    ]
    flat = np.clip(rng.normal(210, 2, (H, W)), 0, 255).astype(np.uint8)
    stack = [frames[0], flat, *frames[1:]]
    labels = [f"frame {i}" for i in range(len(stack))]
    for step in (1, 3):
        kw = dict(grey_level=110, band=(10, 95), bead_diameter_px=30, column_step=step)
        rows, errors = detect_water_lines(stack, frame_labels=labels, **kw)
        for f, lab, r, err in zip(stack, labels, rows, errors, strict=True):
            if f is flat:
                assert err and err.startswith("frame 1: no water surface visible")
                assert np.isnan(r).all()
                with pytest.raises(ValueError, match="frame 1: no water surface visible"):
                    detect_water_line(f, frame_label=lab, **kw)
            else:
                assert err is None
                np.testing.assert_array_equal(r, detect_water_line(f, frame_label=lab, **kw))
        assert np.isfinite(rows[[0, 2, 3]]).mean() > 0.9


def test_scan_frames_gives_each_frames_water_line(rng):
    """The lines stage's loop (frames in batches of ``WATER_BATCH``): every frame's line as
    ``detect_water_line`` gives it, a frame without surface a NaN row and its error."""
    from flume.io import ArrayRecording
    from flume.lines.measure import WATER_BATCH, scan_frames
    from flume.lines.waterline import SurfaceBand

    n = WATER_BATCH + 9
    frames = [make_frame(rng, surface_rows(np.arange(W), 0.1 * i)) for i in range(n)]
    frames[WATER_BATCH - 1] = np.clip(rng.normal(210, 2, (H, W)), 0, 255).astype(np.uint8)
    band = SurfaceBand(10, 95, 110.0, 200.0, 215.0, 20.0, 6.0)
    scan = scan_frames(
        ArrayRecording(frames), range(n), band, bead_diameter_px=30.0, column_step=2, n_blocks=2
    )
    assert len(scan.failures) == 1 and scan.failures[0].startswith(f"frame {WATER_BATCH - 1}:")
    assert np.isnan(scan.water[WATER_BATCH - 1]).all()
    for i in (0, WATER_BATCH - 2, WATER_BATCH, n - 1):
        one = detect_water_line(
            frames[i], grey_level=110.0, band=(10, 95), bead_diameter_px=30.0, column_step=2
        )
        np.testing.assert_array_equal(scan.water[i], one.astype(np.float32))
    assert scan.moments.n_added == n


def test_stacked_watershed_equals_each_image(rng):
    """``watershed_below`` of a stack: each image's labels of the full watershed, the same as
    image by image."""
    from skimage.segmentation import watershed

    elevs, tops, bottoms = [], [], []
    for _ in range(4):
        blobs = cv2.GaussianBlur(rng.random((60, 90)).astype(np.float32), (0, 0), 3.0)
        elevs.append(np.maximum(blobs - np.float32(np.median(blobs)), 0.0))
        tops.append(rng.random(90) < 0.6)
        bottoms.append(rng.random(90) < 0.6)
    # an image with nothing to flood (one plateau, seeds of one side), between the others
    elevs.insert(2, np.zeros((60, 90), np.float32))
    tops.insert(2, np.ones(90, bool))
    bottoms.insert(2, np.zeros(90, bool))
    stack = watershed_below(np.stack(elevs), np.stack(tops), np.stack(bottoms))
    assert not stack[2].any()
    for e, t, b, got in zip(elevs, tops, bottoms, stack, strict=True):
        markers = np.zeros(e.shape, np.int32)
        markers[0, t], markers[-1, b] = 1, 2
        np.testing.assert_array_equal(got, watershed(e, markers) == 2)
        np.testing.assert_array_equal(got, watershed_below(e, t, b))


def test_percentiles_and_first_rows_are_numpys(rng):
    """The band estimate's fast percentiles and first-true rows give NumPy's numbers exactly."""
    from flume.lines.waterline import _first_true, _percentiles, _smooth, _smooth_stack

    for n, scale in [(500 * 1024, 255.0), (1, 1.0), (7, 1.0), (3000, 1e-3)]:
        x = (rng.random(n) * scale).astype(np.float32)
        for values in (x, np.round(x), np.sort(x), np.full(n, x[0])):
            for qs in [(1, 99), (0, 100), (50,), (25, 75, 99.9)]:
                np.testing.assert_array_equal(_percentiles(values, qs), np.percentile(values, qs))
    dark = rng.random((50, 40)) < 0.05
    dark[:, 3] = False
    np.testing.assert_array_equal(_first_true(dark), np.argmax(dark, axis=0))
    crops = rng.random((3, 20, 30)).astype(np.float32) * 255
    np.testing.assert_array_equal(_smooth_stack(crops), np.stack([_smooth(c) for c in crops]))


def test_average_water_line_over_frames():
    water = np.array([[10, 11, np.nan, 13], [12, 13, 14, np.nan], [np.nan] * 4], dtype=np.float32)
    mean = average_water_line(water)
    assert mean.rows.tolist() == [11.0, 12.0, 14.0, 13.0]
    # per frame the bridged line's mean: 11.5 and 13.25; the empty frame does not count
    assert mean.frame_means.tolist() == [11.5, 13.25]
    assert mean.frame_std == pytest.approx(0.875)
    assert mean.n_frames == 2 and mean.undetermined_fraction == 0.5
    assert mean.rows_std.tolist() == [1.0, 1.0, 0.0, 0.0]
    # the bed search starts below the lowest waves and the surface band
    assert bed_search_top(mean.rows, mean.rows_std, 2.0) == 18
    water[1, :2] = np.nan
    with pytest.raises(ValueError, match="<rec>: the water line is undetermined in 67 %"):
        average_water_line(water, source="<rec>")


def test_frame_moments_are_the_sample_statistics(rng):
    # more than 256 frames: the squares go through the float64 flush
    frames = rng.integers(0, 256, (300, 6, 5), dtype=np.uint8)
    moments = FrameMoments((6, 5), 300, n_blocks=4)
    for f in frames:
        moments.add(f)
    f64 = frames.astype(float)
    np.testing.assert_allclose(moments.mean_image(), f64.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(moments.std_image(), f64.std(axis=0), rtol=1e-9)
    np.testing.assert_allclose(moments.std_image(), f64.std(axis=0), rtol=1e-9)  # idempotent
    for block, mean in zip(np.split(f64, 4), moments.block_means(), strict=True):
        np.testing.assert_allclose(mean, block.mean(axis=0), rtol=1e-6)
    with pytest.raises(ValueError, match="more than the 300 frames"):
        moments.add(frames[0])


def test_bridge_gaps():
    r = np.array([np.nan, 1.0, np.nan, 3.0, np.nan])
    assert bridge_gaps(r).tolist() == [1.0, 1.0, 2.0, 3.0, 3.0]
    assert np.isnan(bridge_gaps(np.full(3, np.nan))).all()


def test_frame_without_surface_is_an_error(rng):
    flat = np.clip(rng.normal(210, 2, (H, W)), 0, 255).astype(np.uint8)
    with pytest.raises(ValueError, match="frame 7: no water surface visible"):
        detect_water_line(flat, grey_level=110, frame_label="frame 7")
    with pytest.raises(ValueError, match=r"no contrast.*darker water surface"):
        estimate_surface_band([flat])
    bed_left = flat.copy()
    bed_left[60:, :100] = 40  # a dark bed in a quarter of the columns, no surface anywhere
    with pytest.raises(ValueError, match="ROI without water surface: 75 % of the columns"):
        estimate_surface_band([bed_left])


def test_roi_without_air_is_an_error(rng):
    bed = np.clip(rng.normal(50, 2, (H, W)), 0, 255).astype(np.uint8)
    bed[:, :5] = 220
    with pytest.raises(ValueError, match="expected air above the water surface"):
        detect_water_line(bed, grey_level=110)
    dark_top = make_frame(rng, np.full(W, 40.0))
    dark_top[:3] = 10
    with pytest.raises(ValueError, match="top rows of the ROI are dark"):
        estimate_surface_band([dark_top])


def test_bed_line_on_a_mean_image():
    rows = np.arange(H, dtype=float)[:, None]
    bed = 80.0 + 3.0 * np.sin(np.arange(W) / 40.0)
    mean = 215 - 150 / (1 + np.exp(-(rows - bed[None, :]) / 2.0))  # half-way at ``bed``
    found = detect_bed_line(mean, grey_level=140.0, top_row=50, d_s_px=4)
    assert np.nanmax(np.abs(found - bed)) < 0.6
    with pytest.raises(ValueError, match="no bed line"):
        detect_bed_line(np.full((H, W), 215.0), grey_level=140.0, top_row=50, d_s_px=4)


def test_half_solid_fraction_line_is_the_half_absorbance_of_the_layers():
    """Beads attenuate the light layer by layer: the mean log image is linear in the solid
    fraction, so its half level is the half-solid-fraction row; the mean grey image is not."""
    rng = np.random.default_rng(5)
    h, w, n_layers, n = 160, 120, 4, 64
    rows = np.arange(h, dtype=float)
    # solid fraction per layer: 0 above row 60, ramping to 0.8 at row 100, 0.8 below
    phi = 0.8 * np.clip((rows - 60.0) / 40.0, 0.0, 1.0)
    true_half = 60.0 + 40.0 * 0.5  # phi = 0.4
    moments = FrameMoments((h, w), n, n_blocks=4)
    for _ in range(n):
        k = rng.binomial(n_layers, phi[:, None], size=(h, w))  # covered layers per pixel
        moments.add(np.clip(200.0 * 0.45**k, 0, 255).astype(np.uint8))
    args = (moments.mean_image(), moments.std_image(), moments.block_means())
    kw = {"top_row": 20, "d_s_px": 4.0, "water_row": 5.0}
    half = measure_bed_line(
        *args,
        **kw,
        definition="half-solid-fraction",
        mean_log_img=moments.mean_log_image(),
        block_log_means=moments.block_log_means(),
    )
    grey = measure_bed_line(*args, **kw, definition="enduring-contact")
    assert half.definition == "half-solid-fraction" and grey.definition == "enduring-contact"
    assert abs(np.nanmean(half.rows) - true_half) < 1.0
    # the grey level half-way between water and bed is reached where fewer layers cover
    assert np.nanmean(grey.rows) < true_half - 3.0
    assert 0 < half.row_sem < 1.0 and half.row_std_columns >= 0
    with pytest.raises(ValueError, match="bed_definition"):
        measure_bed_line(*args, **kw, definition="by-eye")
    with pytest.raises(ValueError, match="mean log image"):
        measure_bed_line(*args, **kw, definition="half-solid-fraction")


def test_lines_json_says_which_bed_line():
    from flume.lines_json import Lines

    assert Lines.from_dict({"bed_line": {"row_mean": 3.0}}).bed_definition == "enduring-contact"
    new = {"bed_line": {"row_mean": 3.0, "definition": "half-solid-fraction"}}
    assert Lines.from_dict(new).bed_definition == "half-solid-fraction"


# ---------------------------------------------------------------------------- real frames
@pytest.fixture(scope="module")
def real_frames(real_dir):
    files = sorted(real_dir.glob("BaumerBim*.tif"))
    return [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]


def test_real_frames_water_line_on_the_visible_surface(real_frames):
    band = estimate_surface_band(real_frames, bead_diameter_px=6.0 / 0.2056)
    for f in real_frames[:5]:
        rows = detect_water_line(
            f, grey_level=band.grey_level, band=(band.row0, band.row1), bead_diameter_px=29.2
        )
        ok = np.isfinite(rows)
        assert ok.mean() > 0.95
        cols = np.flatnonzero(ok)
        r = np.rint(rows[cols]).astype(int)
        # on the dark meniscus, which is the first dark thing from the top in every column
        assert np.mean(f[r, cols] < band.grey_level) > 0.95
        first_dark = np.argmax(cv2.GaussianBlur(f, (0, 0), 1.0) < band.grey_level, axis=0)
        assert np.all(r[cols >= 0] >= first_dark[cols])
        assert np.all(r - first_dark[cols] < 15)  # within the ~10 px band, not at a bead
        assert 8 < np.mean(rows[cols]) < 35


@pytest.mark.slow
def test_real_frames_lines_stage(real_frame_glob, tmp_path):
    from flume.config import experiment_from_dict
    from flume.rundir import OutputExistsError, RunDir
    from flume.stages.lines import console_summary, run

    exp = experiment_from_dict(
        {
            "name": "BaumerBimAmont20",
            "recording": {"source": real_frame_glob, "fps": 130.0, "mm_per_px": 0.2056,
                          "flow": "right-to-left", "bottom_row": 297.0},
            "flume": {"width_mm": 6.5, "slope": 0.1},
            "flow": {"water_discharge_l_s": 0.06},
            "grains": {"d_s_mm": 4.0, "d_l_mm": 6.0},
        }
    )  # fmt: skip
    run_dir = RunDir(tmp_path / "run")
    res = run(exp, run_dir, progress=False)
    data = json.loads((run_dir.path / "lines.json").read_text())
    for key in ("water_line", "bed_line"):
        line = data[key]
        assert {"row_mean", "row_std", "rows", "z_mm_mean", "grey_level", "n_frames"} <= set(line)
        assert len(line["rows"]) == 1280
        assert line["n_frames"] == 20
    assert 8 < data["water_line"]["row_mean"] < 35
    # the bed line sits on the top of the packed black beads (rows ~90-125 on these frames)
    assert 85 < data["bed_line"]["row_mean"] < 130
    assert data["h_w_mm"] == pytest.approx(
        (data["bed_line"]["row_mean"] - data["water_line"]["row_mean"]) * 0.2056
    )
    assert data["h_b_mm"] == pytest.approx((297 - data["bed_line"]["row_mean"]) * 0.2056)
    assert data["h_w_std_mm"] > 0
    assert (run_dir.figures_dir / "lines_overlay.png").stat().st_size > 10_000
    # 20 frames: averaged over all of them, with a warning in lines.json and on the console
    assert data["frames"]["n"] == data["frames"]["n_recording"] == 20
    assert data["warnings"] and "averaged over 20 frames" in data["warnings"][0]
    assert "\nwarning: the water line and the bed line" in console_summary(res, run_dir)
    with pytest.raises(OutputExistsError):
        run(exp, run_dir, progress=False)
    assert run_dir.read_json("lines.json")["h_w_mm"] == pytest.approx(res["h_w_mm"])
    # the numbers stage takes h_w from lines.json
    from flume.stages.numbers import run as numbers_run

    nums = numbers_run(exp, run_dir)
    assert nums["inputs"]["water_depth_m"] == pytest.approx(res["h_w_mm"] * 1e-3)
    assert nums["Shields_std"] is not None
    assert (run_dir.path / "numbers.json").exists()


def test_numbers_cli_prints_json(real_frame_glob, tmp_path, capsys):
    from flume.cli import main

    toml = tmp_path / "exp.toml"
    toml.write_text(
        f'name = "x"\n[recording]\nsource = "{real_frame_glob}"\nfps = 130.0\nmm_per_px = 0.2\n'
        "[flume]\nwidth_mm = 15.0\nslope = 0.1\n[flow]\nwater_discharge_l_s = 0.075\n"
        "[grains]\nd_s_mm = 5.0\nd_l_mm = 6.0\n"
    )
    assert (
        main(["numbers", str(toml), "--out", str(tmp_path / "run"), "--water-depth-mm", "11"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert round(out["Re"]) == 8108 and round(out["Shields"], 2) == 0.13
    assert json.loads((tmp_path / "run" / "numbers.json").read_text())["Re"] == out["Re"]
    # a depth that makes the sidewall correction meaningless is a clear error, exit status 2
    assert main(["numbers", str(toml), "--out", str(tmp_path / "r2"), "--water-depth-mm", "1"]) == 2
    assert "R_hb" in capsys.readouterr().err
