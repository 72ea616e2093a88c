"""Tests of the synthetic recording renderer (data_synthetic): truth against rendered pixels."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from data_synthetic import Scene, SceneParams, cache_dir, list_presets, preset, write_recording
from data_synthetic.cli import main as cli_main
from data_synthetic.presets import THESIS_TABLE_IV1

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib


def small(name: str = "Sh2W2r2.5", **kw) -> SceneParams:
    """A preset shrunk to a small frame with the water line, bed line and intruder inside."""
    base = dict(n_frames=12, width_px=320, height_px=200, water_row_px=30.0, start_x_frac=0.3)
    base.update(kw)
    return preset(name, **base)


def isolated(**kw) -> SceneParams:
    """Only the intruder (no beads) on a flat backlight, water line far above it."""
    base = dict(
        bed_area_fraction=0.0,
        saltating_beads_per_m=0.0,
        illumination_gradient=0.0,
        noise_sigma_grey=0.0,
        n_waves=0,
        plateau_s=0.0,
        start_depth_ds=3.0,
        n_frames=40,
        u_b_m_s=0.05,
        height_px=260,
    )
    base.update(kw)
    return small(**base)


# ------------------------------------------------------------------ determinism, API


def test_deterministic_by_seed_and_random_access():
    p = small(n_frames=8)
    a, b = Scene(p), Scene(p)
    seq = [a.frame(i) for i in range(8)]
    for i in (7, 2, 5, 0, 3):  # random order on a fresh scene
        assert np.array_equal(b.frame(i), seq[i])
    assert seq[0].dtype == np.uint8 and seq[0].shape == (200, 320)
    other = Scene(dataclasses.replace(p, seed=1)).frame(0)
    assert not np.array_equal(other, seq[0])
    with pytest.raises(ValueError, match="out of range"):
        a.frame(8)


def test_bit_depth_16():
    p = small(n_frames=2, bit_depth=16)
    img = Scene(p).frame(1)
    assert img.dtype == np.uint16 and img.max() > 255 * 40


def test_params_validation():
    with pytest.raises(ValueError, match="flow"):
        small(flow="up")
    with pytest.raises(ValueError, match="unknown SceneParams field"):
        preset("Sh2W2r2.5", not_a_field=1)
    with pytest.raises(ValueError, match="unknown preset"):
        preset("nope")


# ------------------------------------------------------------------ presets


def test_presets_cover_table_iv1():
    names = list_presets()
    for name, d_s, w_ratio, d_l, q_s, q_w in THESIS_TABLE_IV1:
        assert name in names
        p = preset(name)
        assert p.d_s_mm == d_s and p.d_l_mm == d_l
        assert p.flume_width_mm / p.d_s_mm == pytest.approx(w_ratio)
        assert p.sediment_discharge_kg_h == q_s and p.water_discharge_l_s == q_w
        assert p.fps == (130.0 if d_s >= 4 else 260.0)
        assert 16 <= p.d_s_px <= 40
        assert 0 < p.water_row_px < p.bed_row_px < p.height_px - p.d_l_px
        assert (p.bed_row_px - p.water_row_px) * p.mm_per_px == pytest.approx(p.h_w_mm)
    assert preset("Sh2W2r3").h_w_mm == 8.9 and preset("Sh1W1r1").h_w_mm == 11.0
    assert preset("Sh1W1r3.2").h_w_mm == 9.5 and preset("Sh1W2r2.5").h_w_mm == 4.8
    assert "occluded" in names and "bimodal2d" in names
    assert preset("bimodal2d").layers == 1 and preset("bimodal2d").opaque_fraction > 0
    assert preset("occluded").intruder_wall_gap_mm >= preset("occluded").d_s_mm


# ------------------------------------------------------------------ intruder: sub-pixel accuracy


@pytest.mark.parametrize("noise", [0.0, 2.0])
def test_isolated_intruder_centroid_and_area(noise):
    p = isolated(noise_sigma_grey=noise)
    scene = Scene(p)
    truth = scene.truth_intruder()
    r = p.d_l_px / 2
    errs, areas = [], []
    for i in range(0, p.n_frames, 3):  # the rise gives many sub-pixel phases
        img = scene.frame(i).astype(float)
        tx, ty = truth.loc[i, ["x_px", "y_px"]]
        cx, cy, h = round(tx), round(ty), int(r + 6)
        win = img[cy - h : cy + h + 1, cx - h : cx + h + 1]
        w = 1.0 - win / p.background_grey  # dark-pixel weight
        yy, xx = np.mgrid[cy - h : cy + h + 1, cx - h : cx + h + 1]
        errs.append(np.hypot((w * xx).sum() / w.sum() - tx, (w * yy).sum() / w.sum() - ty))
        areas.append(w.sum())
    assert max(errs) < 0.05
    np.testing.assert_allclose(areas, np.pi * r**2, rtol=0.01)
    assert truth["x_px"].diff().iloc[1:].gt(0).all()  # advected downstream
    assert (truth["visible_fraction"] == 1.0).all()


def test_intruder_trajectory_prescribed():
    p = small(n_frames=400, plateau_s=0.3, tan_alpha=0.34, start_depth_ds=1.5)
    t = Scene(p).truth_intruder()
    d0 = 1.5 * p.d_s_mm
    plateau = t[t.t_s <= p.plateau_s]
    assert np.allclose(plateau.depth_mm, d0)
    rise = t[t.stage == "rise"]
    assert len(rise) > 10
    # dz/dx = tan(alpha) during the rise, in physical units
    slope = -np.diff(rise.depth_mm) / np.diff(rise.x_mm)
    np.testing.assert_allclose(slope, p.tan_alpha, rtol=1e-6)
    # x advances at the bed velocity at the intruder's depth
    dxdt = np.gradient(rise.x_mm.to_numpy(), rise.t_s.to_numpy()) / 1000
    np.testing.assert_allclose(dxdt[1:-1], p.velocity_m_s(rise.depth_mm)[1:-1], rtol=2e-2)
    assert t.depth_mm.min() == pytest.approx(0.0, abs=1e-9) and (t.depth_mm >= 0).all()
    assert np.allclose(t.depth_mm, t.z_mm.iloc[0] + d0 - t.z_mm)  # depth = h_b - z
    cols = {"frame", "t_s", "x_px", "y_px", "x_mm", "z_mm", "depth_mm", "visible_fraction"}
    assert cols <= set(t.columns)


def test_flow_right_to_left():
    p = isolated(flow="right-to-left")
    t = Scene(p).truth_intruder()
    assert (np.diff(t.x_px) < 0).all() and (np.diff(t.x_mm) > 0).all()
    np.testing.assert_allclose(t.x_mm, (p.width_px - 1 - t.x_px) * p.mm_per_px)


# ------------------------------------------------------------------ beads and velocity profile


def test_beads_advected_exactly_by_profile():
    p = small(n_frames=300)
    scene = Scene(p)
    p0, pi = scene.positions(0), scene.positions(299)
    depth_mm = (p0.y_px - scene.bed_row) * p.mm_per_px
    v = p.velocity_m_s(depth_mm) * 1000 / (p.mm_per_px * p.fps)  # px/frame
    np.testing.assert_allclose(p0.u_px_frame, v, rtol=1e-12)
    dx = np.mod(pi.x_px - p0.x_px - v * 299 + scene.period / 2, scene.period) - scene.period / 2
    assert np.abs(dx).max() < 1e-6
    assert (pi.y_px == p0.y_px).all()
    # deep beads move, exponentially slowly (two decades below the bed line velocity)
    deep = depth_mm > 4.6 * p.lambda_mm
    assert deep.any() and (v[deep] > 0).all() and (v[deep] < 0.01 * v.max()).all()
    prof = scene.truth_profile(np.array([scene.truth_lines()["h_b_mm"]]))
    assert prof.u_m_s.iloc[0] == pytest.approx(p.u_b_m_s)
    full = scene.truth_profile()
    assert {"z_mm", "depth_mm", "u_m_s"} <= set(full.columns)
    assert np.all(np.diff(full.u_m_s) > 0)


def test_material_profile_is_the_chord_average_of_bead_centres():
    """Below the top grain layer the chord average of a convex exponential reads above the centre
    law by about 2 I_1(a) / a (a = d_s / (2 lambda)); within a quarter grain of the bed line, where
    no bead centre lies, it reads well below it."""
    from scipy.special import i1

    p = preset("Sh2W2r2.5", n_frames=2, seed=0, intruder=False)
    scene = Scene(p)
    h_b = scene.truth_lines()["h_b_mm"]
    z = h_b - np.linspace(1.5, 4.0, 26) * p.d_s_mm
    ratio = scene.truth_material_profile(z).u_m_s / scene.truth_profile(z).u_m_s
    a = p.d_s_mm / (2 * p.lambda_mm)
    assert ratio.mean() == pytest.approx(2 * i1(a) / a, abs=0.04)
    top = h_b - 0.1 * p.d_s_mm
    top_ratio = scene.truth_material_profile([top]).u_m_s / scene.truth_profile([top]).u_m_s
    assert top_ratio.iloc[0] < 0.85
    above_water = scene.truth_material_profile([scene._z_mm(0.0)])
    assert np.isnan(above_water.u_m_s.iloc[0]) and above_water.chord_px.iloc[0] == 0


def test_rendered_beads_move_with_profile():
    """Image check: a band just below the bed line shifts by u(z) dt (phase correlation)."""
    p = small(
        n_frames=3,
        noise_sigma_grey=0.0,
        saltating_beads_per_m=0.0,
        intruder=False,
        n_layers=1,
        d_s_spread=0.0,
        u_b_m_s=0.02,
    )
    scene = Scene(p)
    row = int(scene.bed_row + p.d_s_px * 1.5)
    centre = scene.positions(0)
    on_row = centre[(centre.y_px - row).abs() < p.d_s_px * 0.1]
    assert len(on_row) > 0
    a = scene.frame(0)[row - 2 : row + 3].astype(np.float32)
    b = scene.frame(2)[row - 2 : row + 3].astype(np.float32)
    (shift, _), _ = cv2.phaseCorrelate(a, b)
    v = scene.positions(0).u_px_frame
    depth_v = v[(centre.y_px - row).abs() < p.d_s_px / 2]
    assert depth_v.min() - 0.3 < shift / 2 < depth_v.max() + 0.3


# ------------------------------------------------------------------ lines


def test_water_line_truth_is_darkest_row():
    p = small(n_frames=20, n_waves=3, wave_amplitude_mm=0.8)
    scene = Scene(p)
    lines = scene.truth_lines()
    for i in (0, 19):
        # a 7-column running mean tames the sensor noise on the flat bottom of the band
        img = cv2.blur(scene.frame(i).astype(np.float32), (7, 1))
        eta = lines["water_line_rows"](i)
        assert eta.shape == (p.width_px,)
        cols = np.arange(p.width_px)
        lo = np.floor(eta).astype(int) - 8
        rows = lo[None, :] + np.arange(17)[:, None]
        darkest = lo + np.argmin(img[rows, cols[None, :]], axis=0)
        assert np.abs(darkest - eta).max() <= 1.0
    assert lines["bed_row"] == pytest.approx(p.bed_row_px)
    assert lines["water_row_mean"] == pytest.approx(p.water_row_px)
    assert not np.allclose(lines["water_line_rows"](0), lines["water_line_rows"](19))


def test_bottom_visible_and_dark():
    p = small("Sh1W1r1.2", width_px=256, height_px=400, water_row_px=50.0, h_b_mm=60.0, n_frames=2)
    assert p.bottom_visible
    img = Scene(p).frame(0)
    b = round(p.bottom_row_px)
    assert img[b + 3 :].mean() < 0.15 * p.background_grey


# ------------------------------------------------------------------ occlusion, bimodal 2D


def test_occluded_visible_fraction_matches_pixels():
    p = preset(
        "occluded",
        n_frames=220,
        width_px=512,
        height_px=320,
        water_row_px=60.0,
        start_x_frac=0.2,
        noise_sigma_grey=0.0,
    )
    scene = Scene(p)
    t = scene.truth_intruder()
    vis = t.visible_fraction
    assert vis.min() < 0.9 and vis.max() > vis.min() + 0.1
    r = p.d_l_px / 2 - 1.5
    for i in np.linspace(0, p.n_frames - 1, 6).astype(int):
        if vis[i] == 0 or t.x_px[i] > p.width_px - r:
            continue
        img = scene.frame(i).astype(float)
        yy, xx = np.mgrid[: p.height_px, : p.width_px]
        disc = (xx - t.x_px[i]) ** 2 + (yy - t.y_px[i]) ** 2 < r**2
        dark = np.mean(img[disc] < 0.15 * p.background_grey)
        assert dark == pytest.approx(vis[i], abs=0.1)


def test_bimodal2d_every_opaque_bead():
    p = preset(
        "bimodal2d",
        n_frames=30,
        width_px=400,
        height_px=300,
        water_row_px=40.0,
        h_b_mm=30.0,
        noise_sigma_grey=0.0,
    )
    scene = Scene(p)
    tb = scene.truth_beads()
    assert {"frame", "bead_id", "x_px", "y_px", "diameter_px", "visible_fraction"} <= set(tb)
    per_frame = tb.groupby("frame").bead_id.nunique()
    assert per_frame.min() >= 30 and (tb.groupby("frame").bead_id.count() == per_frame).all()
    assert (tb[tb.bead_id == 0].is_intruder).all()
    # every (inside, visible) bead centre is black in the image
    img = scene.frame(29)
    f = tb[(tb.frame == 29) & (tb.visible_fraction == 1.0)]
    assert (img[np.rint(f.y_px).astype(int), np.rint(f.x_px).astype(int)] < 20).all()
    # each bead is advected by the profile at its depth (right-to-left flow)
    b = tb[tb.bead_id > 0]
    both = b[b.frame == 0].merge(b[b.frame == 10], on="bead_id", suffixes=("0", "1"))
    depth = (both.y_px0 - scene.bed_row) * p.mm_per_px
    v = -p.velocity_m_s(depth) * 1000 / (p.mm_per_px * p.fps)
    wrapped = np.abs(both.x_px1 - both.x_px0 - 10 * v) > 1
    assert wrapped.mean() < 0.1
    np.testing.assert_allclose((both.x_px1 - both.x_px0)[~wrapped], 10 * v[~wrapped], atol=1e-9)
    # several opaque beads touch another one
    f0 = tb[tb.frame == 0][["x_px", "y_px"]].to_numpy()
    dist = np.hypot(*(f0[:, None, :] - f0[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(dist, np.inf)
    assert (dist.min(axis=1) < p.d_l_px * 1.05).sum() >= 10


# ------------------------------------------------------------------ writing recordings


def _load(toml: Path):
    try:
        from flume.config import load_experiment
    except ImportError:
        load_experiment = None
    data = tomllib.loads(toml.read_text())
    assert set(data) == {"name", "recording", "flume", "flow", "grains", "fluid"}
    if load_experiment is not None:
        exp = load_experiment(toml)
        assert exp.recording.fps == data["recording"]["fps"]
    return data


@pytest.mark.parametrize("fmt", ["png", "tiff", "avi"])
def test_write_recording_formats(tmp_path, fmt):
    p = small("bimodal2d", n_frames=4, width_px=240, height_px=180, water_row_px=30.0, h_b_mm=15.0)
    scene = Scene(p)
    toml = write_recording(scene, tmp_path / "rec", fmt=fmt, progress=False)
    data = _load(toml)
    rec = data["recording"]
    assert rec["fps"] == p.fps and rec["mm_per_px"] == p.mm_per_px
    assert rec["flow"] == "right-to-left" and rec["roi"] == [0, 0, 240, 180]
    assert rec["bottom_row"] == pytest.approx(p.bottom_row_px)
    src = toml.parent / rec["source"]
    if fmt == "png":
        frames = [cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in sorted(src.glob("*.png"))]
    elif fmt == "tiff":
        assert cv2.imcount(str(src)) == 4
        frames = cv2.imreadmulti(str(src), flags=cv2.IMREAD_UNCHANGED)[1]
    else:
        cap = cv2.VideoCapture(str(src))
        frames = []
        while True:
            ok, im = cap.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) if im.ndim == 3 else im)
    assert len(frames) == 4
    truth = toml.parent / "truth"
    params = json.loads((truth / "params.json").read_text())
    # the bed line by its definition, beside the mean top of the packing
    assert params["half_solid_fraction_row_px"] == pytest.approx(scene.half_solid_fraction_row)
    assert abs(params["half_solid_fraction_row_px"] - params["bed_row_px"]) < p.d_s_px
    for i, im in enumerate(frames):
        if params.get("codec") == "MJPG":  # lossy fallback when OpenCV lacks FFV1
            assert np.abs(im.astype(int) - scene.frame(i)).mean() < 2.0
        else:
            assert np.array_equal(im, scene.frame(i))
    intr = pd.read_csv(truth / "intruder.csv")
    assert list(intr.columns[:8]) == [
        "frame",
        "t_s",
        "x_px",
        "y_px",
        "x_mm",
        "z_mm",
        "depth_mm",
        "diameter_px",
    ]
    assert "visible_fraction" in intr and len(intr) == 4
    beads = pd.read_csv(truth / "beads.csv")
    assert {"frame", "bead_id", "x_px", "y_px", "diameter_px", "visible_fraction"} <= set(beads)
    prof = pd.read_csv(truth / "velocity_profile.csv")
    assert list(prof.columns) == ["z_mm", "depth_mm", "u_m_s"]
    lines = json.loads((truth / "lines.json").read_text())
    assert lines["bed_line"]["row_mean"] == pytest.approx(p.bed_row_px)
    assert len(lines["water_line"]["rows"]) == 240
    rows = np.load(truth / lines["water_line"]["rows_per_frame_file"])
    assert rows.shape == (4, 240)
    np.testing.assert_allclose(rows[3], scene.water_line_rows(3), atol=1e-3)
    assert params["seed"] == p.seed and params["bed_row_px"] == pytest.approx(p.bed_row_px)
    with pytest.raises(FileExistsError):
        write_recording(scene, tmp_path / "rec", fmt=fmt, progress=False)


def test_write_16bit_png_and_no_bottom(tmp_path):
    p = small(n_frames=2, bit_depth=16)
    assert not p.bottom_visible
    toml = write_recording(p, tmp_path / "r16", fmt="png", progress=False)
    data = _load(toml)
    assert "bottom_row" not in data["recording"]
    im = cv2.imread(str(tmp_path / "r16/frames/frame_000001.png"), cv2.IMREAD_UNCHANGED)
    assert im.dtype == np.uint16
    assert not (tmp_path / "r16/truth/beads.csv").exists()
    with pytest.raises(ValueError, match="bit_depth"):
        write_recording(p, tmp_path / "avi16", fmt="avi", progress=False)


def test_cli(tmp_path, capsys):
    assert cli_main(["list"]) == 0
    assert "Sh2W2r5.3" in capsys.readouterr().out
    out = tmp_path / "cli"
    args = [
        "render",
        "--preset",
        "Sh1W1r1.7",
        "--frames",
        "3",
        "--seed",
        "4",
        "--out",
        str(out),
        "--flow",
        "right-to-left",
        "--quiet",
        "--set",
        "width_px=200",
        "--set",
        "height_px=160",
        "--set",
        "water_row_px=20",
        "--set",
        "h_b_mm=25",
    ]
    assert cli_main(args) == 0
    assert len(list((out / "frames").glob("*.png"))) == 3
    data = tomllib.loads((out / "experiment.toml").read_text())
    assert data["recording"]["flow"] == "right-to-left"
    assert cli_main(args) == 2  # refuses a non-empty folder
    assert cli_main([*args, "--force"]) == 0


def test_cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("FLUME_SYNTHETIC_CACHE", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c" and (tmp_path / "c").is_dir()


REAL = Path("/work/shared/real/beadtracking-2d-flume")


@pytest.mark.skipif(not REAL.is_dir(), reason="real BeadTracking frames not available")
def test_bimodal2d_grey_levels_like_real_frames():
    """Same image physics as the real 2D frames: backlight, black beads, dark water line."""
    real = cv2.imread(str(sorted(REAL.glob("*.tif"))[0]), cv2.IMREAD_GRAYSCALE)
    p = preset("bimodal2d", n_frames=2)
    syn = Scene(p).frame(1)

    def stats(img, water_row, bed_row):
        band = np.median(img[max(int(water_row) - 15, 0) : int(water_row) + 15].min(axis=0))
        water = img[int(water_row) + 8 : int(bed_row) - 40]
        bed = img[int(bed_row) :]
        return np.percentile(water, 50), band, np.percentile(bed, 5), np.mean(bed < 60)

    # real: water line near row 20, bed surface near row 100 (README / by eye on the frame)
    bg_r, line_r, black_r, frac_r = stats(real, 20, 100)
    bg_s, line_s, black_s, frac_s = stats(syn, p.water_row_px, p.bed_row_px)
    assert bg_s == pytest.approx(bg_r, rel=0.08)
    assert line_s / bg_s == pytest.approx(line_r / bg_r, abs=0.1)  # darkest point of the line
    assert black_s <= 5 and black_r <= 5
    assert frac_s == pytest.approx(frac_r, abs=0.2)  # share of the bed covered by black beads


# ------------------------------------------------------------------ light through the flume width


def test_bed_transmission_multiplies_across_the_width():
    """Light crosses W/d_s layers of beads: a W/d_s = 7.5 bed passes about T_layer^8, much less
    than a W/d_s = 3 one (T_layer^3); a prescribed bed mean transmission is met."""
    means = {}
    for name in ("Sh1W1r2.5", "Sh2W2r2.5"):
        p = small(name, intruder=False, n_frames=2, height_px=320, noise_sigma_grey=0.0)
        img = Scene(p).frame(0).astype(float)
        bed = img[int(p.bed_row_px) + 2 * int(p.d_s_px) : min(p.height_px, int(p.bottom_row_px))]
        means[name] = bed.mean() / p.background_grey
        expected = p.layer_transmission**p.layers
        assert means[name] == pytest.approx(expected, rel=0.15)
    assert means["Sh2W2r2.5"] < 0.6 * means["Sh1W1r2.5"]
    assert 0.3 <= means["Sh2W2r2.5"] <= 0.6
    for target in (0.3, 0.8):
        p = small(intruder=False, n_frames=2, height_px=320, bed_mean_transmission=target)
        img = Scene(p).frame(0).astype(float)
        bed = img[int(p.bed_row_px) + 40 : int(p.bed_row_px) + 140]
        assert bed.mean() / p.background_grey == pytest.approx(target, rel=0.15)


def test_neighbours_touch_the_intruder_and_front_beads_cover_its_edge():
    p = small("Sh2W2r2.5", n_frames=6, front_overlap=True)
    scene = Scene(p)
    t = scene.truth_intruder()
    for i in range(p.n_frames):
        x, y, front, gone = scene.contacts(i)
        cx, cy = t.loc[i, ["x_px", "y_px"]]
        dt = scene._dt_px
        d3 = np.sqrt((x - cx) ** 2 + (y - cy) ** 2 + dt**2)
        drawn = ~gone & ~scene.bopaque
        # no drawn bead overlaps the intruder in 3D; some touch it
        assert (d3[drawn] >= 0.5 * (p.d_l_px + scene.bd[drawn]) - 1e-6).all()
        touching = drawn & (d3 < 0.5 * (p.d_l_px + scene.bd) + 0.5)
        assert touching.sum() >= 3
        # the beads in front of the intruder's edge are between it and the front wall
        assert (dt[front] < 0).all() and front.any()
    assert (t["visible_fraction"] < 1).all() and (t["visible_fraction"] > 0.6).all()
    hidden = Scene(dataclasses.replace(p, front_overlap=False)).truth_intruder()
    assert (hidden["visible_fraction"] == 1).all()


def test_nuisance_sweep_presets():
    from data_synthetic import sweep_names

    names = sweep_names()
    assert len(names) >= 6
    ps = [preset(n) for n in names]
    t_bed = [q.bed_mean_transmission for q in ps]
    assert min(t_bed) <= 0.3 and max(t_bed) >= 0.8
    assert len({q.blur_sigma_px for q in ps}) >= 4 and len({q.noise_sigma_grey for q in ps}) >= 4
    assert any(q.front_overlap for q in ps) and any(q.mm_per_px != ps[0].mm_per_px for q in ps)


def test_half_solid_fraction_truth_from_the_packing():
    """The truth bed line is where the packing's own solid fraction (chords of every bead over
    the period and the layers) reaches half its bulk value."""
    p = small("Sh1W1r1", n_frames=2)
    scene = Scene(p)
    prof = scene.solid_fraction_profile(step_px=0.5)
    half = scene.half_solid_fraction
    y, phi = prof["y_px"].to_numpy(), prof["solid_fraction"].to_numpy()
    assert 0.5 < half["bulk"] < 0.91  # discs cannot fill more than the hexagonal packing
    above = y < half["row_px"] - 1
    assert phi[above].max() < 0.5 * half["bulk"]  # nothing above reaches the half level
    assert np.interp(half["row_px"], y, phi) == pytest.approx(0.5 * half["bulk"], rel=0.05)
    # the mean top of the packing scatters by the bed roughness about bed_row
    assert abs(half["offset_ds"]) < p.bed_roughness_ds + 0.5
    assert half["h_b_mm"] == pytest.approx(scene._z_mm(half["row_px"]))
