"""The velocity stage: pair planning, multi-gap merge, exponential fit, derived profiles, end to end."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from flume import rheology
from flume.calibration import Calibration
from flume.config import experiment_from_dict
from flume.io import ArrayRecording
from flume.velocity.flowfield import accumulate_vectors, default_gaps, plan_pairs, schedule_frames
from flume.velocity.interpolate import trimmed_row_mean
from flume.velocity.opticalflow import FlowParams
from flume.velocity.profile import (
    PROFILE_COLUMNS,
    default_fit_range,
    derived_profiles,
    fit_rows,
    fit_velocity_profile,
    inertial_band,
    merge_gaps,
    velocity_profile,
)

EXP = {
    "name": "t",
    "recording": {"source": "x", "fps": 260.0, "mm_per_px": 0.1},
    "flume": {"width_mm": 15.0, "slope": 0.1},
    "flow": {"water_discharge_l_s": 0.065},
    "grains": {"d_s_mm": 2.0, "d_l_mm": 5.0, "rho_p": 2500.0, "phi_max": 0.61},
}


def test_default_gaps_and_plan():
    assert default_gaps(20) == [1, 2, 4]
    assert default_gaps(1000, max_gap=64)[-1] == 64
    plan = plan_pairs(9, [1, 2, 4])
    assert (0, 1) in plan and (0, 4) in plan and (4, 8) in plan and (1, 3) not in plan
    assert [b for _, b in plan] == sorted(b for _, b in plan)
    sampled = plan_pairs(1000, [1, 8], pairs=10)
    assert len(sampled) == 20 and max(b for _, b in sampled) <= 999
    # a gap with fewer non-overlapping pairs than N keeps them all; 0 means every frame
    assert len(plan_pairs(100, [1, 32], pairs=50)) == 50 + 3
    assert plan_pairs(100, [1, 32], pairs=0) == plan_pairs(100, [1, 32])
    with pytest.raises(ValueError, match="gaps"):
        plan_pairs(5, [8])
    with pytest.raises(ValueError, match="at least 2"):
        default_gaps(1)


def test_schedule_frames_releases_each_frame_after_its_last_pair():
    plan = plan_pairs(9, [1, 4])
    schedule = schedule_frames(plan)
    assert schedule.needed == list(range(9))
    assert schedule.pairs_ending[4] == [0, 3]  # (0, 4) and (3, 4), first frames ascending
    assert schedule.last_use[0] == 4 and schedule.last_use[4] == 8 and schedule.last_use[8] == 8
    assert 8 not in schedule.starts and {0, 4, 7} <= schedule.starts
    sparse = schedule_frames(plan_pairs(100, [32]))
    assert sparse.needed == [0, 32, 64, 96]  # read only the frames of a pair


def _per_gap_truth(gaps, u_pf, y, shear_bias=True):
    """Per-gap profiles of a known exponential, with the failure modes of real measurements: noise
    below ~0.05 px of displacement and a bias growing with the window shear for large gaps."""
    rng = np.random.default_rng(3)
    rows = []
    lam_px = 14.0
    for g in gaps:
        disp = u_pf * g
        meas = disp.copy()
        small = disp < 0.05
        meas[small] = 0.05 * rng.uniform(0.2, 1.0, small.sum())  # noise floor
        shear = disp * 36.0 / lam_px
        if shear_bias:
            meas = meas * (1 + 0.5 * np.clip(shear - 0.5, 0, None))
        rows.append(
            pd.DataFrame(
                {
                    "gap_frames": g,
                    "y_px": y,
                    "z_mm": -y * 0.1,
                    "u_px_frame": meas / g,
                    "disp_px": meas,
                    "u_m_s": meas / g * 0.1e-3 * 260,
                    "u_std_m_s": 0.01,
                    "n_vectors": 500,
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


def test_merge_gaps_chooses_trackable_unsheared_gap():
    y = np.arange(0, 200, 2.0)
    u_pf = 3.0 * np.exp(-y / 14.0)
    gaps = [1, 2, 4, 8, 16, 32, 64]
    pg = _per_gap_truth(gaps, u_pf, y)
    m = merge_gaps(pg, min_displacement_px=0.1, max_shear_px=0.5, support_px=36.0)
    truth = u_pf * 0.1e-3 * 260
    ok = np.isfinite(m.u_m_s)
    rel = m.u_m_s[ok] / truth[ok] - 1
    # surface rows must stay on gap 1 (larger gaps are sheared), deep rows must use larger gaps
    assert (m.gap_frames[y < 20] == 1).all()
    assert m.gap_frames.iloc[-1] == 64
    unsheared = (u_pf * 36.0 / 14.0 <= 0.5)[ok]  # where gap 1 itself is not biased
    assert np.all(np.abs(rel[unsheared]) < 1e-9)
    # rows where even gap 64 moves less than min/2 are NaN, not noise
    assert not ok[u_pf * 64 < 0.05].any()
    # the gap-1 profile alone fails where the multi-gap one still follows the truth
    g1 = pg[pg.gap_frames == 1].u_m_s.to_numpy()
    deep = (u_pf < 0.005) & ok
    assert deep.sum() > 10
    assert np.all(np.abs(g1[deep] / truth[deep] - 1) > 0.2)


def test_fit_velocity_profile_exact_and_errors():
    d = np.linspace(-1, 10, 60)
    prof = pd.DataFrame({"depth_mm": d, "u_m_s": 0.08 * np.exp(-d / 1.4), "n_vectors": 100})
    fit = fit_velocity_profile(prof)
    assert fit.lambda_mm == pytest.approx(1.4, rel=1e-9)
    used = fit_rows(prof.assign(reliable=True), fit)
    assert used.sum() == fit.n_rows and (prof.depth_mm[used] >= 0).all()
    assert fit.u_b_m_s == pytest.approx(0.08, rel=1e-9)
    assert fit.depth_range_mm[0] >= 0 and fit.r2 == pytest.approx(1.0)
    with pytest.raises(ValueError, match="at least 3"):
        fit_velocity_profile(prof.assign(u_m_s=np.nan))
    with pytest.raises(ValueError, match="decreasing"):
        fit_velocity_profile(prof.assign(u_m_s=0.01 * np.exp(d)))


def test_derived_profiles_analytic():
    exp = experiment_from_dict(EXP)
    lam, ub = 1.4, 0.08
    d = np.arange(-2, 12, 0.2)
    prof = pd.DataFrame({"z_mm": -d, "depth_mm": d, "u_m_s": ub * np.exp(-np.maximum(d, 0) / lam)})
    prof.loc[d < 0, "u_m_s"] = ub * (1 - d[d < 0] / lam)
    der = derived_profiles(prof, exp)
    bed = der[(der.depth_mm > 1) & (der.depth_mm < 10)]
    gdot = bed.u_m_s / (lam * 1e-3)
    assert np.allclose(bed.shear_rate_1_s, gdot, rtol=1e-6)
    p = 0.61 * 1500 * 9.81 * bed.depth_mm * 1e-3
    assert np.allclose(bed.pressure_pa, p)
    assert np.allclose(bed.I_s, gdot * 2e-3 / np.sqrt(p / 2500))
    assert np.allclose(bed.I_l, 2.5 * bed.I_s)
    assert np.allclose(bed.mu, rheology.friction_coefficient(bed.I_s))
    assert np.allclose(bed.eta_pa_s, bed.mu * p / gdot)
    assert np.isnan(der.loc[der.depth_mm < 0, "I_s"]).all()
    band = inertial_band(der)
    for key, level in (("depth_I_s_0p01_mm", 0.01), ("depth_I_s_0p001_mm", 0.001)):
        dd = np.linspace(0.2, 11, 100000)
        i_s = (
            ub
            / (lam * 1e-3)
            * np.exp(-dd / lam)
            * 2e-3
            / np.sqrt(0.61 * 1500 * 9.81 * dd * 1e-3 / 2500)
        )
        expect = dd[np.argmax(i_s < level)]
        assert band[key] == pytest.approx(expect, abs=0.02)
    assert set(PROFILE_COLUMNS) - set(der.columns) == {
        "u_std_m_s",
        "n_vectors",
        "gap_frames",
        "reliable",
        "in_fit",
        "u_sem_m_s",
        "n_pairs",
        "n_columns",
    }


# -- end to end on a synthetic recording --------------------------------------------------------


@pytest.fixture(scope="module")
def synthetic():
    ds = pytest.importorskip("data_synthetic")
    p = ds.preset("Sh2W2r2.5", n_frames=65, seed=1, intruder=False)
    p = dataclasses.replace(p, width_px=512, height_px=320, water_row_px=30.0)
    scene = ds.Scene(p)
    fp = FlowParams(isolated_radius_px=p.d_s_px, max_displacement_px=p.d_s_px)
    rec = ArrayRecording(scene.frame, p.n_frames)
    acc = accumulate_vectors(rec, fp, gaps=default_gaps(p.n_frames))
    lines = scene.truth_lines()
    cal = Calibration(
        p.mm_per_px,
        p.fps,
        p.flow_sign,
        p.width_px,
        origin_row_px=lines["bottom_row"] if p.bottom_visible else lines["bed_row"],
        bed_row_px=lines["bed_row"],
    )
    prof = velocity_profile(
        acc,
        cal,
        sigma_px=p.d_s_px / 8,
        support_px=16 + p.d_s_px,
        min_pairs=8,
        smooth_rows=round(p.d_s_px / 2.0) | 1,
    )
    prof["truth"] = p.velocity_m_s(prof.depth_mm)
    return p, acc, prof


def test_synthetic_profile_and_lambda(synthetic):
    p, acc, prof = synthetic
    assert acc.gaps == [1, 2, 4, 8, 16]
    ds = p.d_s_mm
    band = prof[(prof.depth_mm >= 0.5 * ds) & (prof.depth_mm <= 3 * ds)]
    rel = band.u_m_s / band.truth - 1
    assert np.isfinite(rel).all() and band.reliable.mean() > 0.9
    # 10 % holds on 300-frame full-size recordings (benchmarks/bench_velocity.py); this cropped
    # 65-frame scene reads up to +12-14 % at 1.5-2.5 mm with the row mean and the median alike
    assert rel.abs().median() < 0.10
    assert (rel.abs() < 0.15).all(), rel.abs().max()
    # the default fit range: from fit_min_depth_ds (0.5 d_s) to the deepest reliable row
    lo, hi = default_fit_range(prof, ds, 0.5)
    assert lo == pytest.approx(0.5 * ds) and hi > 3 * ds
    fit = fit_velocity_profile(prof, depth_range_mm=(lo, hi), min_vectors_row=20)
    assert fit.lambda_mm == pytest.approx(p.lambda_mm, rel=0.05)
    # the surface rows (< 0.5 d_s) see the rims of deeper grains: reported as measured, slower
    top = prof[(prof.depth_mm >= 0) & (prof.depth_mm < 0.25 * ds)]
    assert (top.u_m_s < top.truth).all()


def test_synthetic_multigap_deeper_than_single_gap(synthetic):
    p, acc, prof = synthetic
    ds = p.d_s_mm
    deep = prof[(prof.depth_mm > 3 * ds) & np.isfinite(prof.u_m_s)]
    assert (deep.gap_frames > 1).all() and len(deep) > 5
    assert (deep[deep.reliable].u_m_s / deep[deep.reliable].truth - 1).abs().max() < 0.2
    # a gap with fewer than min_pairs (8) pairs never measures a row
    few = [g for g, n in acc.n_pairs.items() if n < 8 and g > 1]
    assert few and not prof.gap_frames[np.isfinite(prof.u_m_s)].isin(few).any()


def test_synthetic_no_isolated_gap_row(synthetic):
    """No row picks a gap that neither neighbour uses (the old merge let one row jump to gap 32
    between gap-4 rows), and no reliable row is an outlier against its neighbours."""
    p, _, prof = synthetic
    ok = prof[np.isfinite(prof.u_m_s)].sort_values("y_px")
    g = ok.gap_frames.to_numpy()
    isolated = (g[1:-1] != g[:-2]) & (g[1:-1] != g[2:])
    assert not isolated.any(), ok.iloc[1:-1][isolated]
    ok = ok[ok.reliable & (ok.depth_mm > 0.5 * p.d_s_mm)]
    lnu = np.log(ok.u_m_s.to_numpy())
    resid = lnu[1:-1] - 0.5 * (lnu[:-2] + lnu[2:])
    # the old merge's outlier row read 2.6 times its neighbours (ln 0.95); row noise is < 0.15
    assert np.abs(resid).max() < 0.25


def test_row_median_ignores_mismatches():
    """A few 12 px LK mismatches bias a row mean by ~100 %, not the row median."""
    from flume.velocity.interpolate import RowHistogram

    rng = np.random.default_rng(0)
    h = RowHistogram(np.arange(0.0, 6.0, 2.0), limit_px=40.0)
    true = np.array([1e-3, 0.05, 2.0])
    for k, t in enumerate(true):
        v = rng.normal(t, 0.1 * t, 1000)
        v[:80] = 12.0
        h.add(np.full(1000, 2.0 * k), v)
    med = h.quantile(0.5)
    assert np.allclose(med, true, rtol=0.03)
    assert h.row_counts().tolist() == [1000, 1000, 1000]


def test_no_motion_is_a_clear_error(rng):
    import cv2

    tex = cv2.GaussianBlur(rng.normal(size=(120, 160)).astype(np.float32), (0, 0), 1.5)
    frame = np.clip(128 + 40 * tex / tex.std(), 0, 255).astype(np.uint8)
    acc = accumulate_vectors([frame] * 6, FlowParams(max_displacement_px=10), gaps=[1, 2])
    cal = Calibration(0.1, 100.0, 1, 160, origin_row_px=60.0, bed_row_px=60.0)
    with pytest.raises(ValueError, match="no motion"):
        velocity_profile(acc, cal, sigma_px=2.0)


def test_blank_recording_is_a_clear_error():
    frames = [np.full((50, 60), 90, np.uint8)] * 4
    with pytest.raises(ValueError, match="fewer than 3 good features"):
        accumulate_vectors(frames, gaps=[1])


REAL_TOML = """\
name = "real-bimodal"
[recording]
source = "{glob}"
fps = 130.0
mm_per_px = 0.2056
flow = "right-to-left"
[flume]
width_mm = 6.5
slope = 0.1
[flow]
water_discharge_l_s = 0.02
[grains]
d_s_mm = 4.0
d_l_mm = 6.0
"""


@pytest.mark.slow
def test_real_frames_stage_end_to_end(tmp_path, real_frame_glob):
    """The velocity command on the 20 real frames: files, columns, a profile decreasing into the
    bed, the merge keys in summary.json, and --force protection."""
    from flume.cli import main
    from flume.rundir import RunDir

    toml = tmp_path / "exp.toml"
    toml.write_text(REAL_TOML.format(glob=real_frame_glob))
    out = tmp_path / "run"
    assert main(["velocity", str(toml), "--out", str(out), "--no-progress"]) == 0
    run = RunDir(out)
    prof = run.read_csv("velocity_profile.csv")
    assert list(prof.columns) == PROFILE_COLUMNS
    summary = run.read_json("summary.json")
    fit = summary["velocity_fit"]
    assert set(fit) == {"u_b_m_s", "lambda_mm", "depth_range_mm", "r2", "n_rows"}
    assert "depth_I_s_0p01_mm" in summary["inertial_band"]
    assert 0.01 < fit["u_b_m_s"] < 1.0 and fit["lambda_mm"] > 0 and fit["r2"] > 0.8
    assert prof["in_fit"].sum() == fit["n_rows"] and prof.loc[prof.in_fit, "reliable"].all()
    bed = prof[(prof.depth_mm > 0) & np.isfinite(prof.u_m_s)].sort_values("depth_mm")
    assert len(bed) > 20
    # decreasing into the bed: u one d_s down is well below u at the bed line, and so on
    u = [bed[(bed.depth_mm - k * 4.0).abs() < 0.5].u_m_s.mean() for k in (0, 1, 2, 3)]
    assert u[0] > 2 * u[1] > 4 * u[2] > 8 * u[3] > 0
    assert (run.figures_dir / "velocity_roi.png").exists()
    assert main(["velocity", str(toml), "--out", str(out), "--no-progress"]) == 2


def test_trimmed_row_mean_is_area_weighted_and_robust():
    rng = np.random.default_rng(3)
    # a row crossing two grain layers: 70 % of its area at 1.0 px/frame, 30 % at 2.0
    row = np.r_[np.full(70, 1.0), np.full(30, 2.0)]
    field = np.vstack([row, row.copy(), np.full(100, np.nan)])
    field[1, :3] = 40.0  # three cells holding a mismatched vector
    field[0] += rng.normal(0, 1e-3, 100)
    mean, _, n = trimmed_row_mean(field, trim=0.0)
    assert mean[0] == pytest.approx(1.3, abs=1e-3)  # the area mean, not the median (1.0)
    assert np.isnan(mean[2]) and n.tolist() == [100, 100, 0]
    robust, _, _ = trimmed_row_mean(field, trim=0.25)
    # the cells cut at each end are symmetric: the mismatches leave the estimate near 1.3
    assert abs(robust[1] - robust[0]) < 0.25
    assert mean[1] > 2.4  # the plain mean is dragged by the three mismatches
    _, se1, _ = trimmed_row_mean(field[:1], trim=0.0, correlation_cells=1.0)
    _, se10, _ = trimmed_row_mean(field[:1], trim=0.0, correlation_cells=10.0)
    assert se10[0] == pytest.approx(se1[0] * np.sqrt(10), rel=1e-9)
    assert se1[0] == pytest.approx(np.std(row, ddof=1) / 10, rel=0.05)
    with pytest.raises(ValueError, match="trim"):
        trimmed_row_mean(field, trim=0.5)
