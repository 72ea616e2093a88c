"""Trajectory statistics on synthetic trajectories with known plateau, slope, t_end and MSD."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from data_synthetic.trajectory_cases import synthetic_case
from flume.config import ConfigError, experiment_from_dict
from flume.rundir import OutputExistsError, RunDir
from flume.stages import stats as stats_stage
from flume.statistics import analysis as S
from flume.statistics import msd as M
from flume.statistics import time_series as T
from flume.statistics import windows as W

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
    m = M.msd(_positions(z), 0.5, max_lag_s=60.0)
    (r,) = M.msd_slopes(m, [0.5, 10.0])
    assert abs(r["slope"] - 1.0) < 0.1
    # and the amplitude: MSD = sigma^2 tau / step
    assert m["msd_mm2"].iloc[0] == pytest.approx(0.01, rel=0.05)


def test_msd_ballistic_slope_two():
    z = 0.3 * np.arange(400) * 0.5  # 0.3 mm/s
    m = M.msd(_positions(z), 0.5)
    r = M.msd_slopes(m, [0.5, 5.0, 50.0])
    assert all(abs(x["slope"] - 2.0) < 0.1 for x in r)
    assert m["msd_mm2"].iloc[1] == pytest.approx((0.3 * 1.0) ** 2)


def test_msd_respects_gaps():
    rng = np.random.default_rng(7)
    z = np.cumsum(rng.normal(0, 0.1, 300))
    steps = np.arange(300)
    keep = (steps < 100) | (steps >= 140)  # a 40-step gap
    m = M.msd(_positions(z[keep], steps[keep]), 0.5, max_lag_s=30.0)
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
    pos = T.display_positions(gap, 0.5)
    assert np.allclose(np.diff(pos["t_s"])[:5], 0.5, atol=1 / FPS)
    assert {11, 12, 13}.isdisjoint(pos["step"]) and 14 in set(pos["step"])
    with pytest.raises(ValueError, match="positive display step"):
        T.display_positions(df, 0.0)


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
    settings = json.loads((run.path / "settings.json").read_text())["stages"]["stats"]
    assert settings["options"]["position_step_s"] is None  # auto, and what auto chose:
    assert settings["options"]["resolved"]["position_step_s"] == summary["position_step_s"]
    text = stats_stage.console_summary(out, run)
    assert "tan(alpha) 0.34" in text and "display step" in text
    with pytest.raises(OutputExistsError):
        stats_stage.run(exp, run)
    stats_stage.run(exp, run, force=True)


# --------------------------------------------------------------------------------------------------
# Windows that scale with the recording
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("duration_s", [2.0, 4.0])
def test_short_recordings_with_default_settings(duration_s):
    """The issue's 2-4 s recordings: right numbers with the defaults, and the step reported."""
    obs, lines, exp, truth = synthetic_case(duration_s, seed=1)
    s = S.analyse_trajectory(obs, lines, {"inertial_band": {}}, exp).summary
    step = s["position_step_s"]
    assert 1 / truth["fps"] <= step < 0.5
    assert s["window_rules"]["position_step_s"].startswith(("rise", "min("))
    assert abs(s["tan_alpha"] / truth["tan_alpha"] - 1) < 0.03
    assert abs(s["plateau_end_s"] - truth["plateau_end_s"]) <= 2 * step
    assert abs(s["t_end_s"] - truth["t_line_s"]) <= 2 * step
    assert s["end_reason"] == "bed_line" and not s["low_confidence"]
    assert s["fit_n_points"] >= s["rise_points_needed"] >= 23
    # the other windows scale too: the thesis' 2 s and 60 s would cover the whole recording
    assert s["initial_window_s"] < truth["plateau_end_s"]
    assert s["approach_window_s"] < duration_s
    assert s["msd_tau_edges_s"][0] == pytest.approx(step)
    assert s["msd_tau_edges_s"][-1] <= (s["t_end_s"] - s["t_start_s"]) / 10 + 1e-9


def test_long_recording_keeps_the_thesis_step():
    """60 s, rise of 27 s: 0.5 s leaves 54 positions on the rise, more than the 23 needed."""
    obs, lines, exp, truth = synthetic_case(60.0)
    s = S.analyse_trajectory(obs, lines, {}, exp).summary
    assert s["position_step_s"] == pytest.approx(0.5, abs=0.5 / 260)
    assert s["initial_window_s"] == pytest.approx(2.0)
    rise, span = s["t_end_s"] - s["plateau_end_s"], s["t_end_s"] - s["t_start_s"]
    assert s["approach_window_s"] == pytest.approx(min(60.0, 2 * rise, span))
    assert abs(s["tan_alpha"] / truth["tan_alpha"] - 1) < 0.03
    # a faster rise in a recording as long: the step shrinks to keep 23 positions on it
    df = rising_trajectory(0)  # 8 s rise
    s = S.analyse_trajectory(df, {"h_b_mm": H_B}, {}, make_exp()).summary
    assert s["position_step_s"] < 0.5 and s["fit_n_points"] >= s["rise_points_needed"]


def test_a_set_step_is_used_as_it_is():
    obs, lines, exp, _ = synthetic_case(2.0)
    exp = dataclasses.replace(
        exp,
        processing=dataclasses.replace(
            exp.processing,
            stats=dataclasses.replace(exp.processing.stats, position_step_s=0.5),
        ),
    )
    s = S.analyse_trajectory(obs, lines, {}, exp).summary
    assert s["position_step_s"] == pytest.approx(0.5, abs=1 / 260)
    assert "set in" in s["window_rules"]["position_step_s"]
    # 4 positions: the silent failure is now an explicit one
    assert s["tan_alpha"] is None
    assert any("too few positions" in w for w in s["stats_warnings"])


@pytest.mark.parametrize("tol", [0.03, 0.01, 0.003])
def test_rise_points_needed_bounds_the_foot_bias(tol):
    """One plateau position at the foot of n rise positions lowers the slope by 6/((n+1)(n+2))."""
    n = W.rise_points_needed(tol, 3)

    def bias(n):
        x = np.arange(-1, n, dtype=float)
        return 1 - np.polyfit(x, np.maximum(x, 0), 1)[0]

    assert bias(n) <= tol * (1 + 1e-9) < bias(n - 1)
    # noise adds its own need: sigma sqrt(12 / n) / rise <= tol
    assert W.rise_points_needed(tol, 3, noise_mm=0.1, rise_mm=1.0) >= 12 * (0.1 / tol) ** 2
    with pytest.raises(ValueError, match="rel_tol"):
        W.rise_points_needed(0.0)


def test_too_few_positions_are_not_reported_as_sound():
    """A rise of a few frames: tan(alpha) goes to low_confidence with a warning, not to the summary."""
    obs, lines, exp, _ = synthetic_case(2.0)
    sparse = obs[obs["frame"] % 40 == 0]  # 6.5 frames/s: the rise holds ~6 positions
    an = S.analyse_trajectory(sparse, lines, {}, exp)
    s = an.summary
    assert s["tan_alpha"] is None and s["alpha_deg"] is None
    low = s["low_confidence"]["tan_alpha"]
    assert low["n_points"] < low["needed"] and abs(low["value"] / 0.34 - 1) < 0.3
    assert any("tan_alpha" in w and "not reported" in w for w in s["stats_warnings"])


def test_position_noise_from_second_differences():
    rng = np.random.default_rng(3)
    t = np.arange(5000) / FPS
    df = pd.DataFrame({"frame": np.arange(5000), "z_mm": 3 * t**2 + rng.normal(0, 0.05, 5000)})
    assert T.position_noise_mm(df) == pytest.approx(0.05, rel=0.08)


def test_auto_msd_edges():
    assert M.auto_msd_tau_edges(0.5, 600.0, 10) == pytest.approx([0.5, 5.0, 60.0])
    assert M.auto_msd_tau_edges(0.5, 3000.0, 10) == pytest.approx([0.5, 5.0, 50.0, 300.0])
    assert M.auto_msd_tau_edges(0.01, 1.0, 10) == pytest.approx([0.01, 0.1])
    assert M.auto_msd_tau_edges(0.5, 10.0, 10) == []


# --------------------------------------------------------------------------------------------------
# Degrading clearly
# --------------------------------------------------------------------------------------------------


def test_no_intruder_is_a_clear_error():
    empty = pd.DataFrame(columns=["frame", "t_s", "x_mm", "z_mm"])
    with pytest.raises(S.NoIntruderError, match="no intruder position"):
        S.analyse_trajectory(empty, {"h_b_mm": H_B}, {}, make_exp())


def test_end_reasons_and_partial_results():
    obs, lines, exp, truth = synthetic_case(4.0)
    # rose, then the recording ends below the bed line: plateau and slope kept
    s = S.analyse_trajectory(obs[obs["t_s"] < 3.0], lines, {}, exp).summary
    assert s["end_reason"] == "end_of_recording" and not s["reached_bed_line"]
    assert abs(s["tan_alpha"] / 0.34 - 1) < 0.03
    assert abs(s["plateau_end_s"] - truth["plateau_end_s"]) <= 2 * s["position_step_s"]
    # never rose
    flat = obs[obs["t_s"] < 1.3]
    s = S.analyse_trajectory(flat, lines, {}, exp).summary
    assert s["end_reason"] == "never_rose" and s["tan_alpha"] is None
    assert s["initial_depth_mm"] == pytest.approx(4.0, abs=0.02)
    # lost inside the field of view, or left it
    s = S.analyse_trajectory(flat, lines, {}, exp, last_frame=int(obs["frame"].max())).summary
    assert s["end_reason"] == "track_lost"
    x_last = float(flat["x_mm"].iloc[-1])
    s = S.analyse_trajectory(flat, lines, {}, exp, roi_x=(0.0, x_last + 2.0)).summary
    assert s["end_reason"] == "left_roi"
    assert set(S.END_REASONS) == {
        "bed_line",
        "left_roi",
        "track_lost",
        "end_of_recording",
        "never_rose",
    }
    # found only from the middle of the plateau: said so, the rest still sound
    s = S.analyse_trajectory(obs[obs["t_s"] > 0.8], lines, {}, exp, first_frame=0).summary
    assert any("found only from frame" in w for w in s["stats_warnings"])
    assert abs(s["tan_alpha"] / 0.34 - 1) < 0.03


def test_long_gaps_are_named_where_they_matter():
    obs, lines, exp, _ = synthetic_case(4.0)
    # a gap over the start of the rise: the plateau end is not reported, the slope is
    g = obs[(obs["t_s"] < 1.3) | (obs["t_s"] > 1.6)]
    s = S.analyse_trajectory(g, lines, {}, exp).summary
    assert s["plateau_end_s"] is None and "plateau_end_s" in s["low_confidence"]
    assert s["gaps"]["n_gaps"] == 1 and s["gaps"]["longest_s"] == pytest.approx(0.31, abs=0.01)
    assert abs(s["tan_alpha"] / 0.34 - 1) < 0.03
    # a gap over the bed-line crossing: t_end kept, with its uncertainty and a warning
    g = obs[(obs["t_s"] < 2.8) | (obs["t_s"] > 3.3)]
    s = S.analyse_trajectory(g, lines, {}, exp).summary
    assert s["t_end_s"] < 2.8 and s["t_end_uncertainty_s"] > 0.5
    assert any("crossed during a" in w for w in s["stats_warnings"])
    # frames missing at random: the step shrinks so the rise keeps its positions
    keep = np.random.default_rng(1).random(len(obs)) > 0.7
    s = S.analyse_trajectory(obs[keep], lines, {}, exp).summary
    assert abs(s["tan_alpha"] / 0.34 - 1) < 0.03


def test_stage_without_intruder_says_where_it_looked(tmp_path):
    exp = make_exp()
    run = RunDir(tmp_path / "run")
    run.write_csv("intruder.csv", pd.DataFrame(columns=["frame", "t_s", "x_mm", "z_mm"]))
    run.write_json("lines.json", {"h_b_mm": H_B, "h_w_mm": 11.0})
    with pytest.raises(S.NoIntruderError) as err:
        stats_stage.run(exp, run)
    msg = str(err.value)
    assert "no intruder found" in msg and "ROI [0, 0, 1000, 400] px" in msg, msg
    assert not (run.path / "trajectory.csv").exists()


def test_settings_validated():
    with pytest.raises(ConfigError, match="msd_tau_edges_s"):
        make_exp(msd_tau_edges_s=[5.0, 0.5])
    with pytest.raises(ConfigError, match="position_step_s"):
        make_exp(position_step_s=0.0)
    assert make_exp().processing.stats.position_step_s is None
