"""Trajectory statistics on synthetic trajectories with known plateau, slope, t_end and MSD."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from flume import stats as S
from flume.config import experiment_from_dict
from flume.rundir import OutputExistsError, RunDir
from flume.stages import stats as stats_stage

FPS = 130.0
H_B = 30.0  # bed line elevation (mm)
D_S = 5.0


def make_exp(**stats_overrides):
    return experiment_from_dict(
        {
            "name": "Sh1W1r2.5-rep1",
            "recording": {
                "source": "frames",
                "fps": FPS,
                "mm_per_px": 0.2,
                "roi": [0, 0, 1000, 400],
            },
            "flume": {"width_mm": 15.0, "slope": 0.1},
            "flow": {"water_discharge_l_s": 0.075},
            "grains": {"d_s_mm": D_S, "d_l_mm": 12.7},
            "processing": {"stats": stats_overrides},
        }
    )


def rising_trajectory(
    seed,
    *,
    plateau_s=40.0,
    tan_alpha=0.34,
    depth0_mm=10.0,
    lam_mm=3.5,
    u_b_mm_s=20.0,
    noise_mm=0.02,
    after_s=40.0,
):
    """Intruder advected at u(depth) = u_b exp(-depth / lambda); waits, then rises with dz/dx = tan.

    Like the flume: z(x) is a plateau plus a straight line, z(t) is convex (thesis IV.6).
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / FPS
    n = int((plateau_s + after_s) * FPS)
    t = np.arange(n) * dt
    x = np.empty(n)
    d = np.empty(n)
    x[0], d[0] = 12.0, depth0_mm
    for i in range(1, n):
        u = u_b_mm_s * np.exp(-max(d[i - 1], -5.0) / lam_mm)
        x[i] = x[i - 1] + u * dt
        d[i] = d[i - 1] - (tan_alpha * u * dt if t[i] > plateau_s else 0.0)
    z = H_B - d
    df = pd.DataFrame(
        {
            "frame": np.arange(n),
            "t_s": t,
            "particle": 0,
            "x_px": 0.0,
            "y_px": 0.0,
            "x_mm": x + rng.normal(0, noise_mm, n),
            "z_mm": z + rng.normal(0, noise_mm, n),
            "sigma_px": 0.1,
            "diameter_px": 60.0,
            "visible_fraction": 1.0,
        }
    )
    df["depth_mm"] = H_B - df["z_mm"]
    return df


@pytest.mark.parametrize(
    "seed, plateau_s, tan_alpha",
    [(0, 40.0, 0.34), (1, 40.3, 0.25), (2, 12.7, 0.45), (3, 73.1, 0.34)],
)
def test_plateau_and_slope_recovered(seed, plateau_s, tan_alpha):
    df = rising_trajectory(seed, plateau_s=plateau_s, tan_alpha=tan_alpha)
    an = S.analyse_trajectory(df, {"h_b_mm": H_B}, {}, make_exp())
    s = an.summary
    assert s["plateau_found"]
    assert abs(s["plateau_end_s"] - plateau_s) < 0.2
    assert abs(s["tan_alpha"] / tan_alpha - 1) < 0.02
    assert s["tan_alpha_se"] < 0.01 * tan_alpha
    assert s["tan_alpha_r2"] > 0.99
    lo, hi = s["fit_range_s"]
    assert plateau_s - 0.2 < lo <= plateau_s + 0.6 and hi <= s["t_end_s"]
    assert abs(s["initial_depth_mm"] - 10.0) < 0.05
    assert abs(s["initial_depth_ds"] - 2.0) < 0.01


def test_no_plateau_when_flat():
    rng = np.random.default_rng(4)
    n = int(60 * FPS)
    df = pd.DataFrame(
        {
            "frame": np.arange(n),
            "t_s": np.arange(n) / FPS,
            "x_mm": np.linspace(10, 30, n) + rng.normal(0, 0.02, n),
            "z_mm": 20 + rng.normal(0, 0.02, n),
        }
    )
    s = S.analyse_trajectory(df, {"h_b_mm": H_B}, {}, make_exp()).summary
    assert not s["plateau_found"] and s["tan_alpha"] is None
    assert not s["reached_bed_line"]


def test_t_end_exact_to_the_frame():
    df = rising_trajectory(5, plateau_s=10.0)
    z = df["z_mm"].to_numpy()
    first = int(np.flatnonzero(z >= H_B)[0])
    end = S.t_end(df, H_B)
    assert end.reached_bed_line and end.end_reason == "bed_line"
    assert end.frame == first - 1
    assert end.t_s == pytest.approx((first - 1) / FPS, abs=1e-12)
    # A gap just before the crossing: t_end is the last *tracked* frame.
    gap = df.drop(index=range(first - 4, first))
    end2 = S.t_end(gap, H_B)
    assert end2.frame == first - 5
    # Not reached: the last frame, and why.
    cut = df.iloc[: first - 50]
    assert S.t_end(cut, H_B).end_reason == "end_of_recording"
    assert S.t_end(cut, H_B, last_frame=len(df)).end_reason == "track_lost"
    x_last = cut["x_mm"].iloc[-1]
    left = S.t_end(cut, H_B, roi_x_mm=(0.0, x_last + 1.0), margin_mm=5.0)
    assert left.end_reason == "left_roi" and not left.reached_bed_line


def test_t_end_rejects_intruder_above_bed():
    df = pd.DataFrame({"frame": [0, 1], "t_s": [0, 0.1], "x_mm": [0, 1], "z_mm": [31.0, 31.0]})
    with pytest.raises(ValueError, match="starts at or above the bed line"):
        S.t_end(df, H_B)


def test_missing_columns_named():
    with pytest.raises(ValueError, match="z_mm"):
        S.t_end(pd.DataFrame({"frame": [0], "t_s": [0.0], "x_mm": [0.0]}), H_B)


def _positions(z, step=None):
    step = np.arange(len(z)) if step is None else step
    return pd.DataFrame({"step": step, "z_mm": z, "t_s": step * 0.5})


def test_msd_random_walk_slope_one():
    rng = np.random.default_rng(6)
    z = np.cumsum(rng.normal(0, 0.1, 20000))
    m = S.msd(_positions(z), 0.5, max_lag_s=60.0)
    (r,) = S.msd_slopes(m, [0.5, 10.0])
    assert abs(r["slope"] - 1.0) < 0.1
    # and the amplitude: MSD = sigma^2 tau / step
    assert m["msd_mm2"].iloc[0] == pytest.approx(0.01, rel=0.05)


def test_msd_ballistic_slope_two():
    z = 0.3 * np.arange(400) * 0.5  # 0.3 mm/s
    m = S.msd(_positions(z), 0.5)
    r = S.msd_slopes(m, [0.5, 5.0, 50.0])
    assert all(abs(x["slope"] - 2.0) < 0.1 for x in r)
    assert m["msd_mm2"].iloc[1] == pytest.approx((0.3 * 1.0) ** 2)


def test_msd_respects_gaps():
    rng = np.random.default_rng(7)
    z = np.cumsum(rng.normal(0, 0.1, 300))
    steps = np.arange(300)
    keep = (steps < 100) | (steps >= 140)  # a 40-step gap
    m = S.msd(_positions(z[keep], steps[keep]), 0.5, max_lag_s=30.0)
    # By hand: pairs only where both ends exist, never bridging the gap.
    zz = np.where(keep, z, np.nan)
    for lag in (1, 5, 30, 60):
        d = zz[lag:] - zz[:-lag]
        assert m["msd_mm2"].iloc[lag - 1] == pytest.approx(np.nanmean(d**2))
    # A naive calculation that closes the gap would differ.
    zc = z[keep]
    naive = np.mean((zc[30:] - zc[:-30]) ** 2)
    assert m["msd_mm2"].iloc[29] != pytest.approx(naive, rel=1e-3)


def test_display_positions_step_and_gaps():
    n = int(20 * FPS)
    df = pd.DataFrame(
        {
            "frame": np.arange(n),
            "t_s": np.arange(n) / FPS,
            "x_mm": np.arange(n) * 0.01,
            "z_mm": np.zeros(n),
        }
    )
    gap = df[(df["t_s"] < 5.2) | (df["t_s"] > 6.8)]
    pos = S.display_positions(gap, 0.5)
    assert np.allclose(np.diff(pos["t_s"])[:5], 0.5, atol=1 / FPS)
    assert {11, 12, 13}.isdisjoint(pos["step"]) and 14 in set(pos["step"])
    with pytest.raises(ValueError, match="positive display step"):
        S.display_positions(df, 0.0)


def test_rescaled_approach_window():
    df = rising_trajectory(8, plateau_s=30.0)
    an = S.analyse_trajectory(df, {"h_b_mm": H_B}, {}, make_exp(approach_window_s=5.0))
    ap = an.approach
    assert ap["t_minus_t_end_s"].min() >= -5.0 and ap["t_minus_t_end_s"].iloc[-1] == 0.0
    assert (ap["dz_mm"].iloc[:-1] < 0.1).all() and ap["dz_mm"].iloc[-1] == 0.0


def test_regime_at_depth():
    band = {"depth_I_s_0p01_mm": 3.0, "depth_I_s_0p001_mm": 7.0}
    assert S.regime_at_depth(1.0, band) == "liquid"
    assert S.regime_at_depth(5.0, band) == "transition"
    assert S.regime_at_depth(9.0, band) == "quasi-static"
    assert S.regime_at_depth(5.0, None) is None


def test_run_merges_summary_and_writes_outputs(tmp_path):
    exp = make_exp()
    run = RunDir(tmp_path / "run")
    df = rising_trajectory(9, plateau_s=20.0)
    run.write_csv("intruder.csv", df)
    run.write_json("lines.json", {"h_b_mm": H_B, "h_w_mm": 11.0})
    velocity = {
        "velocity_fit": {"u_b_m_s": 0.02, "lambda_mm": 3.5, "depth_range_mm": [0, 8], "r2": 0.99},
        "inertial_band": {"depth_I_s_0p01_mm": 4.0, "depth_I_s_0p001_mm": 8.0},
    }
    run.write_json("summary.json", velocity)
    prof = pd.DataFrame({"depth_mm": np.linspace(0, 20, 41)})
    prof["I_s"] = 0.1 * np.exp(-prof["depth_mm"] / 3.5)
    run.write_csv("velocity_profile.csv", prof)
    out = stats_stage.run(exp, run)
    summary = json.loads((run.path / "summary.json").read_text())
    for key in (
        "t_end_s",
        "reached_bed_line",
        "plateau_end_s",
        "tan_alpha",
        "tan_alpha_se",
        "tan_alpha_r2",
        "fit_range_s",
        "initial_depth_mm",
        "initial_depth_ds",
        "initial_regime",
        "msd",
        "velocity_fit",
        "inertial_band",
    ):
        assert key in summary, key
    assert summary["initial_regime"] == "quasi-static"  # 10 mm deeper than the I=0.001 depth
    assert summary["initial_I_s"] == pytest.approx(0.1 * np.exp(-10 / 3.5), rel=0.01)
    assert out["tan_alpha"] == pytest.approx(0.34, rel=0.02)
    for name in ("trajectory.csv", "msd.csv", "approach.csv"):
        assert (run.path / name).is_file()
    for fig in ("stats_z_t", "stats_z_x", "stats_approach", "stats_msd"):
        assert (run.path / "figures" / f"{fig}.png").is_file()
        assert (run.path / "figures" / f"{fig}.pdf").is_file()
    with pytest.raises(OutputExistsError):
        stats_stage.run(exp, run)
    stats_stage.run(exp, run, force=True)
