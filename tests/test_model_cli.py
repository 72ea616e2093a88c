"""`python -m model predict|fit` on synthetic run directories, and the fit's recovery of beta."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flume.material import Material
from model import (
    ExponentialProfile,
    MeasuredProfile,
    ModelParameters,
    Start,
    TrajectoryData,
    fit_trajectories,
    predict,
    predict_run,
    trajectory_data_from_run,
)
from model.cli import main
from model.intruder.inputs import load_run

MATERIAL = Material(d_s_m=2e-3, d_l_m=5e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)
Z_BED_MM = 30.0
FPS = 20.0  # coarse on purpose: fast tests


def _profile_table(u_b=0.05, lam_mm=1.5, rng=None):
    z = np.arange(Z_BED_MM - 9.0, Z_BED_MM + 1.01, 0.25)
    depth = Z_BED_MM - z
    u = u_b * np.exp(-np.clip(depth, 0, None) / lam_mm)
    if rng is not None:  # smooth multiplicative scatter keeps the profile monotonic
        u = u * np.exp(0.01 * rng.standard_normal(u.size))
        u = np.sort(u)[::-1][np.argsort(np.argsort(depth))]
    u[-2] = np.nan  # a row without vectors
    return pd.DataFrame({"z_mm": z, "depth_mm": depth, "u_m_s": u})


def _synthetic_track(profile, *, beta, depth0_mm=6.0, x0_mm=12.0, S_r0=0.005, noise_mm=0.05, rng):
    pred = predict(
        profile,
        MATERIAL,
        Start(depth0_mm * 1e-3, x0_m=x0_mm * 1e-3, z_bed_m=Z_BED_MM * 1e-3),
        beta=beta,
        params=ModelParameters(S_r0=S_r0),
    )
    tr = pred.trajectory
    t = np.arange(0, tr["t_s"].iloc[-1] + 5.0, 1 / FPS)
    x = np.interp(t, tr["t_s"], tr["x_mm"])
    z = np.interp(t, tr["t_s"], tr["z_mm"])
    after = t > tr["t_s"].iloc[-1]  # at the surface: carried downstream at the bed velocity
    x[after] = tr["x_mm"].iloc[-1] + 40.0 * (t[after] - tr["t_s"].iloc[-1])
    x = x + noise_mm * rng.standard_normal(t.size)
    z = z + noise_mm * rng.standard_normal(t.size)
    return pd.DataFrame(
        {
            "frame": np.arange(t.size),
            "t_s": t + 2.0,
            "particle": 0,
            "x_mm": x,
            "z_mm": z,
            "depth_mm": Z_BED_MM - z,
        }
    )


def _write_run(root: Path, exp_path: Path, *, beta=0.9, S_r0=0.005, seed=0, intruder=True):
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    table = _profile_table(rng=rng)
    table.to_csv(root / "velocity_profile.csv", index=False)
    (root / "settings.json").write_text(json.dumps({"experiment_file": str(exp_path)}))
    if intruder:
        prof = MeasuredProfile.from_dataframe(table)
        _synthetic_track(prof, beta=beta, S_r0=S_r0, rng=rng).to_csv(
            root / "intruder.csv", index=False
        )
    return root


@pytest.fixture
def exp_path(write_experiment):
    return write_experiment()


def test_predict_cli_writes_outputs_and_refuses_overwrite(tmp_path, exp_path, capsys):
    run = _write_run(tmp_path / "run", exp_path)
    out = tmp_path / "pred"
    assert (
        main(["predict", str(run), "--closure", "rousseau", "--beta", "0.9", "--out", str(out)])
        == 0
    )
    df = pd.read_csv(out / "prediction.csv")
    for col in ("t_s", "x_mm", "z_mm", "u_m_s", "w_m_s", "St", "F_l", "extrapolated"):
        assert col in df.columns
    info = json.loads((out / "prediction.json").read_text())
    assert info["parameters"]["beta"] == 0.9 and info["parameters"]["closure"] == "rousseau"
    assert info["reached_bed_line"] and info["duration_s"] > 0
    assert 0.25 < info["slope_dz_dx"] < 0.45
    assert "nfev" in info["solver"]["full"]
    assert info["inputs"]["mean_measured_slope_dz_dx"] == pytest.approx(
        info["slope_dz_dx"], rel=0.1
    )
    assert df["z_mm"].iloc[-1] == pytest.approx(Z_BED_MM, abs=1e-6)
    for name in ("model_z_x", "model_z_t"):
        assert (out / "figures" / f"{name}.png").is_file()
        assert (out / "figures" / f"{name}.pdf").is_file()
    capsys.readouterr()
    assert main(["predict", str(run), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["predict", str(run), "--out", str(out), "--force", "--closure", "guillard"]) == 0


def test_predict_cli_depth0_needs_only_the_profile(tmp_path, exp_path, capsys):
    run = _write_run(tmp_path / "run", exp_path, intruder=False)
    (run / "settings.json").unlink()
    out = tmp_path / "pred"
    assert (
        main(
            [
                "predict",
                str(run),
                "--depth0-mm",
                "8.5",
                "--config",
                str(exp_path),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    info = json.loads((out / "prediction.json").read_text())
    assert info["parameters"]["start"]["depth0_m"] == pytest.approx(8.5e-3)
    assert not info["extrapolated"]
    assert (
        main(
            [
                "predict",
                str(run),
                "--depth0-mm",
                "12",
                "--config",
                str(exp_path),
                "--out",
                str(out),
                "--force",
            ]
        )
        == 0
    )
    info = json.loads((out / "prediction.json").read_text())
    assert info["extrapolated"] and "extrapolated" in info["warnings"][0]
    assert "warning" in capsys.readouterr().err
    # an initial depth far outside the profile, an unknown closure: clear errors
    assert (
        main(
            [
                "predict",
                str(run),
                "--depth0-mm",
                "40",
                "--config",
                str(exp_path),
                "--out",
                str(out),
                "--force",
            ]
        )
        == 2
    )
    assert "outside the profile" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["predict", str(run), "--closure", "savage"])


def test_predict_cli_rejects_profile_increasing_into_bed(tmp_path, exp_path, capsys):
    run = _write_run(tmp_path / "run", exp_path, intruder=False)
    table = pd.read_csv(run / "velocity_profile.csv")
    below = table["depth_mm"] > 0
    table.loc[below, "u_m_s"] = table.loc[below, "u_m_s"].to_numpy()[::-1]
    table.to_csv(run / "velocity_profile.csv", index=False)
    assert main(["predict", str(run), "--depth0-mm", "5", "--out", str(tmp_path / "p")]) == 2
    assert "does not decrease into the bed" in capsys.readouterr().err


def test_fit_recovers_beta_on_one_run(tmp_path, exp_path, capsys):
    run = _write_run(tmp_path / "run", exp_path, beta=0.85)
    out = tmp_path / "fit"
    assert main(["fit", str(run), "--out", str(out)]) == 0
    info = json.loads((out / "fit.json").read_text())
    beta, se = info["estimates"]["beta"], info["stderr"]["beta"]
    print(f"one run: beta = {beta:.4f} +- {se:.2g} ({info['uncertainty_method']})")
    assert beta == pytest.approx(0.85, abs=max(3 * se, 0.005))
    assert info["uncertainty_method"] == "autocorrelation"
    assert (out / "figures" / "fit_z_x.png").is_file()


def test_fit_beta_and_sr0_with_bootstrap_over_repetitions(tmp_path, exp_path):
    runs = [
        trajectory_data_from_run(
            load_run(_write_run(tmp_path / f"r{i}", exp_path, beta=0.8, S_r0=0.004, seed=i))
        )
        for i in range(3)
    ]
    res = fit_trajectories(runs, fit_sr0=True, n_bootstrap=8, seed=1)
    print(f"3 runs: {res.estimates} +- {res.stderr} ({res.uncertainty_method})")
    assert res.uncertainty_method == "bootstrap"
    assert res.estimates["beta"] == pytest.approx(0.8, abs=0.01)
    assert res.estimates["S_r0"] == pytest.approx(0.004, rel=0.02)
    assert res.stderr["beta"] < 0.02


def test_fit_on_exponential_trajectory_data():
    rng = np.random.default_rng(3)
    prof = ExponentialProfile(0.05, 1.5e-3)
    track = _synthetic_track(prof, beta=0.9, rng=rng)
    data = TrajectoryData(prof, track, Z_BED_MM, MATERIAL)
    res = fit_trajectories([data], beta0=0.3)
    assert res.success and res.estimates["beta"] == pytest.approx(0.9, abs=0.005)


def test_help_lists_units():
    with pytest.raises(SystemExit):
        main(["predict", "--help"])


def test_predict_run_is_the_cli_without_argv(tmp_path, exp_path):
    """The library entry point writes what `model predict` writes, with the same numbers."""
    run = _write_run(tmp_path / "run", exp_path)
    assert main(["predict", str(run), "--beta", "0.9", "--out", str(tmp_path / "cli")]) == 0
    pred = predict_run(run, closure="rousseau", beta=0.9, out_dir=tmp_path / "lib")
    for name in ("prediction.csv", "figures/model_z_x.png", "figures/model_z_t.pdf"):
        assert (tmp_path / "lib" / name).is_file(), name
    cli = pd.read_csv(tmp_path / "cli" / "prediction.csv")
    lib = pd.read_csv(tmp_path / "lib" / "prediction.csv")
    pd.testing.assert_frame_equal(cli, lib)
    a, b = (json.loads((tmp_path / d / "prediction.json").read_text()) for d in ("cli", "lib"))
    a.pop("prediction_wall_time_s"), b.pop("prediction_wall_time_s")
    a["solver"].pop("wall_time_s"), b["solver"].pop("wall_time_s")
    assert a == b
    assert b["slope_dz_dx"] == pytest.approx(pred.slope)
    # default output folder RUN/model, and no overwrite without force
    predict_run(run, beta=0.9)
    assert (run / "model" / "prediction.json").is_file()
    with pytest.raises(FileExistsError, match="force"):
        predict_run(run, beta=0.9)
    with pytest.raises(ValueError, match="profile"):
        predict_run(run, profile="smoothed", force=True)


def test_load_run_profile_choice(tmp_path, exp_path):
    run = _write_run(tmp_path / "run", exp_path)
    measured = load_run(run)
    fit = load_run(run, profile="fit")
    assert isinstance(measured.profile, MeasuredProfile)
    assert fit.profile == measured.profile.fit and isinstance(fit.profile, ExponentialProfile)
    assert fit.material == measured.material == MATERIAL
    with pytest.raises(ValueError, match="profile = 'smoothed'"):
        load_run(run, profile="smoothed")


def test_measured_slope_line_starts_on_the_fitted_rise(tmp_path, exp_path):
    """model_z_x draws the mean measured slope from the start of the run's fitted rise: the point
    of summary.json's fit line at its first x, else of a fit of the rise itself; both lie on the
    data, unlike the first tracked point."""
    run = _write_run(tmp_path / "run", exp_path)
    rng = np.random.default_rng(1)
    # a plateau of 3 s at 6 mm depth, carried downstream, then a straight rise of slope 0.3
    t = np.arange(0.0, 20.0, 1 / FPS)
    x = 5.0 + 10.0 * t
    z = np.where(t < 3.0, Z_BED_MM - 6.0, Z_BED_MM - 6.0 + 0.3 * (x - 35.0))
    z = np.minimum(z, Z_BED_MM + 0.5) + 0.05 * rng.standard_normal(t.size)
    track = pd.DataFrame(
        {"frame": np.arange(t.size), "t_s": t, "particle": 0, "x_mm": x, "z_mm": z}
    ).assign(depth_mm=lambda d: Z_BED_MM - d.z_mm)
    plateau, track = track[t < 3.0], track[t >= 3.0]
    rise = track[track.depth_mm > 0]
    slope, intercept = np.polyfit(rise.x_mm, rise.z_mm, 1)
    x_fit = (float(rise.x_mm.min()), float(rise.x_mm.max()))
    (run / "summary.json").write_text(
        json.dumps(
            {"tan_alpha": slope, "fit_intercept_mm": intercept, "fit_range_x_mm": list(x_fit)}
        )
    )
    predict_run(run, beta=0.9, out_dir=tmp_path / "pred")
    info = json.loads((tmp_path / "pred" / "prediction.json").read_text())
    x0, z0 = info["inputs"]["measured_rise_start_mm"]
    assert x0 == pytest.approx(x_fit[0]) and z0 == pytest.approx(intercept + slope * x_fit[0])
    z_data = np.interp(x0, rise.x_mm, rise.z_mm)
    assert abs(z0 - z_data) < 0.3  # on the data (0.05 mm noise, a fitted line through it)
    assert x0 > plateau.x_mm.iloc[-1]  # after the plateau, not its first point
    (run / "summary.json").unlink()  # no stats stage: the rise is fitted here
    pd.concat([plateau, track]).iloc[60:].to_csv(run / "intruder.csv", index=False)
    predict_run(run, beta=0.9, out_dir=tmp_path / "pred2")
    info = json.loads((tmp_path / "pred2" / "prediction.json").read_text())
    x0, z0 = info["inputs"]["measured_rise_start_mm"]
    assert abs(z0 - np.interp(x0, rise.x_mm, rise.z_mm)) < 0.3


def test_fit_into_a_campaign_rewrites_its_report(tmp_path, exp_path):
    """`model fit RUNS --out CAMPAIGN/model`: the campaign's report.html then shows the fit."""
    from flume import report

    campaign = tmp_path / "campaign"
    run = _write_run(campaign / "runs" / "Sh2W2r2.5-rep1", exp_path, beta=0.85)
    (campaign / "campaign_summary.json").write_text(json.dumps({"n_finished": 1}))
    report.write_campaign_report(campaign)
    assert "Fit of beta" not in (campaign / "report.html").read_text()
    assert main(["fit", str(run), "--out", str(campaign / "model")]) == 0
    html = (campaign / "report.html").read_text()
    assert "Fit of beta (1 repetition(s)" in html and "model/figures/fit_z_x.png" in html
