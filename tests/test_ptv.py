"""PTV profile from tracks: exact steps on made-up tracks, and the optical-flow profile of the real
frames checked against the particle tracking of their opaque beads."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from flume.velocity.ptv import (
    PTV_COLUMNS,
    check_flow_profile,
    compare_profiles,
    ptv_profile,
    track_steps,
)


def _tracks(rng, n=40, frames=12, fps=100.0, u=lambda z: 0.01 * np.exp(z / 4.0)):
    """Beads at random heights moving at u(z) [m/s], with 0.01 mm position noise."""
    rows = []
    for p in range(n):
        z = rng.uniform(-12, 2)
        for f in range(frames):
            t = f / fps
            rows.append((p, f, t, 1000.0 * u(z) * t + rng.normal(0, 0.01), z, True))
    return pd.DataFrame(rows, columns=["particle", "frame", "t_s", "x_mm", "z_mm", "reliable"])


def test_steps_and_profile_recover_known_velocities(rng):
    u = lambda z: 0.01 * np.exp(z / 4.0)  # noqa: E731
    t = _tracks(rng, u=u)
    steps = track_steps(t, h_b_mm=0.0)
    assert len(steps) == 40 * 11 and (steps["depth_mm"] == -steps["z_mm"]).all()
    prof = ptv_profile(steps, bin_mm=2.0, h_b_mm=0.0)
    assert list(prof.columns) == PTV_COLUMNS and prof["z_mm"].is_monotonic_decreasing
    assert (prof["n_tracks"] >= 3).all()
    # a bin's mean is the mean of u over the beads in it, within a few noise standard errors
    for _, b in prof.iterrows():
        inside = t.groupby("particle")["z_mm"].first()
        zs = inside[(inside >= b.z_mm - 1) & (inside < b.z_mm + 1)]
        assert b.u_m_s == pytest.approx(np.mean(u(zs.to_numpy())), abs=4 * b.u_sem_m_s + 2e-4)


def test_gaps_and_unreliable_detections_are_not_bridged(rng):
    t = _tracks(rng, n=1, frames=6)
    t.loc[2, "reliable"] = False  # frame 2 unreliable: steps 0-1, 1-3 (over 2 frames), 3-4, 4-5
    steps = track_steps(t)
    assert len(steps) == 4
    assert steps["dt_s"].round(6).tolist() == [0.01, 0.02, 0.01, 0.01]


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="missing column"):
        track_steps(pd.DataFrame({"particle": [0]}))
    one = pd.DataFrame({"particle": [0, 1], "frame": [0, 0], "t_s": 0.0, "x_mm": 0.0, "z_mm": 0.0})
    with pytest.raises(ValueError, match="no track has two usable detections"):
        track_steps(one)
    with pytest.raises(ValueError, match="bin_mm"):
        ptv_profile(pd.DataFrame(), bin_mm=0)


def test_compare_keeps_only_significant_bins():
    flow = pd.DataFrame({"z_mm": [0.0, 10.0], "u_m_s": [0.1, 0.2]})
    ptv = pd.DataFrame(
        {"z_mm": [5.0, 2.0, 20.0], "u_m_s": [0.16, 0.001, 0.3], "u_sem_m_s": [0.01, 0.01, 0.01]}
    )
    c = compare_profiles(flow, ptv)
    assert c["z_mm"].tolist() == [5.0]  # 2 mm: not significant; 20 mm: outside the flow profile
    assert c["ratio"].iloc[0] == pytest.approx(0.15 / 0.16)


def test_check_of_a_flow_profile_against_the_beads(rng):
    u = lambda z: 0.01 * np.exp(z / 4.0)  # noqa: E731
    tracks = _tracks(rng, u=u)
    z = np.linspace(-12, 2, 50)
    ptv, check = check_flow_profile(
        tracks, pd.DataFrame({"z_mm": z, "u_m_s": u(z)}), h_b_mm=0.0, bin_mm=2.0
    )
    assert list(ptv.columns) == PTV_COLUMNS
    assert check["n_tracks"] == 40 and check["n_bins_compared"] >= 4
    assert check["median_ratio_flow_over_ptv"] == pytest.approx(1.0, abs=0.05)
    # a flow profile twice too fast is seen as such
    _, fast = check_flow_profile(
        tracks, pd.DataFrame({"z_mm": z, "u_m_s": 2 * u(z)}), h_b_mm=0.0, bin_mm=2.0
    )
    assert fast["median_ratio_flow_over_ptv"] == pytest.approx(2.0, abs=0.1)
    with pytest.raises(ValueError, match="no track has two usable detections"):
        check_flow_profile(tracks[tracks["frame"] == 0], ptv, h_b_mm=0.0, bin_mm=2.0)


REAL_TOML = """\
name = "real-bimodal"
[recording]
source = "{glob}"
fps = 130.0
mm_per_px = 0.2056
flow = "right-to-left"
bottom_row = 297
[flume]
width_mm = 6.5
slope = 0.1
[flow]
water_discharge_l_s = 0.1
[grains]
d_s_mm = 4.0
d_l_mm = 6.0
[processing.track]
mode = "all"
max_speed_m_s = 0.83
"""


@pytest.mark.slow
def test_real_frames_flow_profile_agrees_with_bead_tracking(tmp_path, real_frame_glob):
    """On the 20 real frames, the optical-flow profile of the bed and the PTV profile of the ~300
    tracked black beads are two independent measurements: they agree within a factor 2 in every
    bin where the beads move measurably, and within 30 % in the median."""
    from flume.cli import main
    from flume.rundir import RunDir

    toml = tmp_path / "exp.toml"
    toml.write_text(REAL_TOML.format(glob=real_frame_glob))
    out = tmp_path / "run"
    assert main(["track", str(toml), "--out", str(out), "--no-progress"]) == 0
    assert main(["velocity", str(toml), "--out", str(out), "--no-progress"]) == 0
    run = RunDir(out)
    check = run.read_json("summary.json")["ptv_check"]
    assert check["n_tracks"] > 250 and check["n_bins_compared"] >= 6
    assert 0.7 < check["median_ratio_flow_over_ptv"] < 1.3
    assert check["max_abs_log_ratio"] < np.log(2.0)
    ptv = run.read_csv("ptv_profile.csv")
    moving = ptv[ptv["u_m_s"] > 3 * ptv["u_sem_m_s"]].sort_values("depth_mm")
    assert (np.diff(moving["u_m_s"].to_numpy()) < 0).mean() > 0.7  # decreasing into the bed
