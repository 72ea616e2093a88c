"""The flume bed, the dilute population of large grains, and their commands.

Run directories are written by the tests (an exponential velocity profile with its derived
columns, as the velocity stage writes them), so the truth is known exactly.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import EXPERIMENT_TOML  # the suite's experiment file (name replaced per run)

from flume import rheology
from model.cli import main
from model.closures import segregation_coefficients
from model.continuum.advection_diffusion import constant_coefficients, solve
from model.continuum.flume_bed import flume_bed, read_run_bed
from model.continuum.setup import bed_fields, make_grid
from model.population import (
    PopulationStart,
    continuum_constants,
    initial_population,
    intruder_curve,
    population_statistics,
    run_population,
)
from model.population.campaign import finished_runs, mean_curve, read_repetition


def write_run(
    root: Path,
    name: str = "Sh2W2r2.5-rep1",
    *,
    u_b: float = 0.08,
    lam_mm: float = 1.4,
    depth0_mm: float = 4.0,
    unreliable_mm: tuple[float, float] | None = None,
    n_reliable: int | None = None,
    plateau_end_s: float | None = 0.3,
    rise_s: float = 0.8,
    finished: bool = True,
) -> Path:
    """A run directory with an exponential profile u = u_b exp(-depth/lambda) (derived columns
    as the velocity stage computes them), lines, summary, settings and a rise."""
    run = root / name
    run.mkdir(parents=True)
    (run / "frames").mkdir()
    toml = EXPERIMENT_TOML.format(source="frames/", extra="", extra_recording="")
    (run / "experiment.toml").write_text(toml.replace('"Sh2W2r2.5-rep1"', f'"{name}"', 1))
    depth = np.round(np.arange(-2.0, 12.0 + 1e-9, 0.2), 10)
    d_m = np.clip(depth, 0, None) * 1e-3
    u = u_b * np.exp(-d_m / (lam_mm * 1e-3))
    gdot = u / (lam_mm * 1e-3)
    p = rheology.granular_pressure(d_m, 0.61, 2500.0, 1000.0)
    i_s = rheology.inertial_number(gdot, p, 2e-3, 2500.0)
    mu = rheology.friction_coefficient(i_s)
    reliable = (depth > 0) & (depth <= 10.0)
    if unreliable_mm is not None:
        reliable &= ~((depth >= unreliable_mm[0]) & (depth <= unreliable_mm[1]))
    if n_reliable is not None:
        reliable &= depth <= 0.2 * n_reliable + 1e-9
    prof = pd.DataFrame(
        {
            "z_mm": -depth,
            "depth_mm": depth,
            "u_m_s": u,
            "u_std_m_s": 0.01 * u,
            "n_vectors": 100,
            "gap_frames": 1,
            "shear_rate_1_s": gdot,
            "pressure_pa": p,
            "I_s": i_s,
            "I_l": i_s * 2.5,
            "mu": mu,
            "eta_pa_s": mu * p / gdot,
            "reliable": reliable,
            "in_fit": reliable,
        }
    )
    prof.to_csv(run / "velocity_profile.csv", index=False)
    (run / "lines.json").write_text(json.dumps({"h_b_mm": 0.0, "z_origin": "bed_line"}))
    t = np.arange(0.0, (plateau_end_s or 0.0) + rise_s + 1e-9, 0.02)
    rise = np.clip((t - (plateau_end_s or 0.0)) / rise_s, 0.0, 1.0)
    d = depth0_mm * (1.0 - rise)
    pd.DataFrame({"t_s": t, "depth_mm": d, "on_plateau": t < (plateau_end_s or 0.0)}).to_csv(
        run / "trajectory.csv", index=False
    )
    summary = {
        "velocity_fit": {"u_b_m_s": u_b, "lambda_mm": lam_mm},
        "initial_depth_mm": depth0_mm,
        "t_start_s": 0.0,
        "t_end_s": float(t[-1]),
        "reached_bed_line": True,
        "plateau_found": plateau_end_s is not None,
        "plateau_end_s": plateau_end_s,
        "plateau_z_mm": -depth0_mm,
        "bed_reach_tol_mm": 0.01,
        "finished": finished,
    }
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "settings.json").write_text(
        json.dumps({"experiment_file": str(run / "experiment.toml")})
    )
    return run


# --- the flume bed -------------------------------------------------------------------------------


def test_flume_bed_reads_measured_rows_and_fills_the_gaps_with_the_fit(tmp_path):
    run = write_run(tmp_path, unreliable_mm=(4.0, 6.0))
    rb = read_run_bed(run)
    t = rb.table
    assert rb.bed_height_mm == pytest.approx(12.0)  # deepest profile row (no bottom in lines)
    gap = (t["depth_mm"] > 4.5) & (t["depth_mm"] < 5.5)
    assert not t.loc[gap, "measured"].any()
    assert t.loc[(t["depth_mm"] > 1) & (t["depth_mm"] < 3.5), "measured"].all()
    assert not t.loc[t["depth_mm"] > 10.3, "measured"].any()  # below the deepest reliable row
    # measured and filled depths alike follow the exponential truth (data and fit agree)
    d = t["depth_mm"].to_numpy() * 1e-3
    truth = 0.08 * np.exp(-d / 1.4e-3) / 1.4e-3
    np.testing.assert_allclose(t["shear_rate_1_s"], truth, rtol=1e-9)
    bed = flume_bed([run])
    desc = bed.describe()
    assert any(lo <= 5.0 <= hi for lo, hi in desc["depths_filled_by_fit_mm"])
    assert set(bed.table["source"]) == {"measured", "fit"}
    assert {"depth_mm", "z_mm", "z_tilde", "shear_rate_std_1_s", "pressure_std_pa"} <= set(
        bed.table.columns
    )


def test_flume_bed_averages_runs_with_their_spread(tmp_path):
    a = write_run(tmp_path, "Sh2W2r2.5-rep1", u_b=0.07)
    b = write_run(tmp_path, "Sh2W2r2.5-rep2", u_b=0.09)
    bed = flume_bed([a, b])
    t = bed.table
    g1 = 0.07 * np.exp(-t["depth_mm"] / 1.4) / 1.4e-3
    g2 = 0.09 * np.exp(-t["depth_mm"] / 1.4) / 1.4e-3
    np.testing.assert_allclose(t["shear_rate_1_s"], 0.5 * (g1 + g2), rtol=1e-9)
    np.testing.assert_allclose(t["shear_rate_std_1_s"], np.abs(g2 - g1) / math.sqrt(2), rtol=1e-9)
    assert (t["n_runs"] == 2).all()
    cfg = bed.config()
    assert cfg.r == pytest.approx(2.5) and cfg.h_tilde == pytest.approx(12.0 / 5.0)
    # the continuum rheology is the table: gdot~ at the model's bottom is the deepest row's
    assert cfg.rheology.gdot_tilde(np.array([0.0]))[0] == pytest.approx(
        t["gdot_tilde"].iloc[-1], rel=1e-9
    )


# --- the closures of both models ----------------------------------------------------------------


@pytest.mark.parametrize("closure", ["rousseau", "guillard"])
def test_dilute_velocity_is_the_intruders_terminal_velocity(tmp_path, closure):
    from model.intruder.equations import IntruderFields  # the intruder model's own fields

    bed = flume_bed([write_run(tmp_path)])
    fields = IntruderFields(bed.intruder_profile(), bed.material, closure, bed.model_parameters())
    # 60 cells put the faces on the table's nodes (0.2 mm): the two models' closures then agree
    # to round-off; with 120 cells half the faces lie between nodes, where the continuum model
    # interpolates tau and p linearly and the intruder model recomputes mu(I) (0.5 %)
    for n_cells, rtol in ((60, 1e-9), (120, 5e-3)):
        cfg = bed.config(n_cells=n_cells)
        params = continuum_constants(closure, bed.model_parameters(), cfg.r)
        ff = bed_fields(cfg, make_grid(cfg)).faces
        S_r, _ = segregation_coefficients(closure, np.ones(ff.z.size), ff, cfg, params)
        depth_m = bed.z_tilde_to_depth(ff.z) * 1e-3
        sel = (depth_m > 0.5e-3) & (depth_m < 8e-3)
        fl = fields(-depth_m[sel] / bed.material.d_l_m)
        np.testing.assert_allclose(-S_r[sel], fl.f / fl.k, rtol=rtol)


# --- consistency of the population --------------------------------------------------------------


@pytest.mark.parametrize("closure", ["rousseau", "guillard"])
def test_without_diffusion_the_mean_follows_the_intruders_terminal_velocity(tmp_path, closure):
    # a gentle profile (lambda = 4 mm) and a narrow population: the mean of the population is the
    # path of its centre to within the width's curvature term (sigma^2 w''/2, 0.1 % here)
    bed = flume_bed([write_run(tmp_path, lam_mm=4.0)], bed_height_mm=6.0)
    pred = intruder_curve(bed, 4.0, closure=closure, terminal=True)
    start = PopulationStart((4.0,), width_mm=0.1)
    res = run_population(
        bed, start, closure=closure, diffusion_factor=0.0, n_cells=150,
        t_end_s=0.8 * pred.duration_s, n_times=41,
    )  # fmt: skip
    st = res.statistics_table()
    z_int = np.interp(st["t_s"], pred.trajectory["t_s"], -pred.trajectory["depth_mm"])
    err = np.max(np.abs(st["elevation_mean_mm"] - z_int)) / 4.0
    assert err < 0.01, f"{closure}: largest error {100 * err:.3g} % of the rise"
    assert z_int[-1] > -2.0  # the comparison covers most of the rise


def test_with_constant_coefficients_the_spread_grows_as_sqrt_2Dt(tmp_path):
    bed = flume_bed([write_run(tmp_path)], bed_height_mm=10.0)
    cfg = bed.config(n_cells=400)
    grid = make_grid(cfg)
    start = PopulationStart((7.0,), width_mm=0.3, phi_l_peak=1e-3)
    phi_l0 = initial_population(start, bed, grid)
    # dimensionless: the population rises by -S_r t and spreads by D, far from both ends
    S_r, D = -1e-3, 2e-4
    times = np.linspace(0.0, 60.0, 7)
    sol = solve(
        1 - phi_l0, grid, constant_coefficients(S_r, D, grid.n - 1), times,
        reconstruction="muscl", rtol=1e-8, atol=1e-13,
    )  # fmt: skip
    mass, mean, std = population_statistics(grid.centres, grid.dz, 1 - sol.phi)
    growth = np.sqrt(std[1:] ** 2 - std[0] ** 2)
    np.testing.assert_allclose(growth, np.sqrt(2 * D * times[1:]), rtol=0.01)
    # the dilute flux -S_r phi^l (1 - phi^l) slows the peak by phi^l: 0.1 %
    np.testing.assert_allclose(mean[1:] - mean[0], -S_r * times[1:], rtol=2e-3)
    assert np.max(np.abs(mass / mass[0] - 1)) < 1e-12


def test_each_phase_is_conserved_to_round_off_by_both_solvers(tmp_path):
    bed = flume_bed([write_run(tmp_path)])
    start = PopulationStart((4.0,), width_mm=0.3)
    ad = run_population(bed, start, closure="rousseau", t_end_s=1.0, n_times=11)
    mp = run_population(
        bed, start, closure="rousseau", solver="multiphase", t_end_s=0.05, n_times=3, n_cells=60
    )
    for res in (ad, mp):
        errors = res.summary["mass_error_by_phase"]
        assert {"small", "large"} <= set(errors)
        # the large grains are 1e-3 of the bed: their round-off is relative to the whole
        assert max(errors.values()) < 1e-11, (res.solver, errors)
    assert set(mp.summary["mass_error_by_phase"]) >= {"solids", "fluid"}


# --- the campaign ----------------------------------------------------------------------------------


def test_repetitions_align_at_the_end_of_the_plateau_and_at_release(tmp_path):
    a = write_run(tmp_path, "Sh2W2r2.5-rep1", plateau_end_s=0.2, depth0_mm=4.0)
    b = write_run(tmp_path, "Sh2W2r2.5-rep2", plateau_end_s=0.6, depth0_mm=5.0)
    ra, rb = read_repetition(a), read_repetition(b)
    assert ra.t_s[0] == 0.0 and ra.elevation_mm[0] == pytest.approx(-4.0)
    assert rb.t_end_s == pytest.approx(0.8, abs=0.02)  # the rise lasts 0.8 s after the plateau
    curve = mean_curve([ra, rb], np.array([0.0, 0.4, 2.0]))
    np.testing.assert_allclose(curve["elevation_mean_mm"], [-4.5, -2.25, 0.0], atol=1e-9)
    assert curve["elevation_std_mm"].iloc[0] == pytest.approx(math.sqrt(0.5))
    rel = read_repetition(b, "release")
    assert rel.origin_s == 0.0 and rel.t_end_s == pytest.approx(1.4, abs=0.02)


# --- commands and bad input ----------------------------------------------------------------------


def test_from_run_writes_the_population_with_units(tmp_path, capsys):
    run = write_run(tmp_path / "runs")
    out = tmp_path / "out"
    assert main(["continuum", "--from-run", str(run), "--out", str(out), "--no-progress"]) == 0
    for name in ("flume_bed.csv", "population.csv", "coefficients.csv", "intruder.csv"):
        assert (out / name).is_file(), name
    pop = pd.read_csv(out / "population.csv")
    assert {"t_s", "t_tilde", "elevation_mean_mm", "elevation_std_mm", "z_mean_tilde"} <= set(
        pop.columns
    )
    assert pop["elevation_mean_mm"].iloc[0] == pytest.approx(-4.0, abs=1e-3)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["population"]["start"]["depths_mm"] == [4.0]
    assert (out / "figures" / "population_z_t.png").is_file()
    assert "wrote" in capsys.readouterr().out
    # outputs are not overwritten without --force
    assert main(["continuum", "--from-run", str(run), "--out", str(out), "--no-progress"]) == 2


def test_population_against_a_campaign(tmp_path):
    camp = tmp_path / "campaign"
    for i, d in enumerate((3.6, 4.0, 4.4), start=1):
        write_run(camp / "runs", f"Sh2W2r2.5-rep{i}", depth0_mm=d, plateau_end_s=0.1 * i)
    write_run(camp / "runs", "Sh2W2r2.5-rep4", finished=False)
    out = tmp_path / "out"
    argv = ["population", str(camp), "--closure", "rousseau", "--out", str(out)]
    assert main([*argv, "--no-figures", "--no-progress"]) == 0
    curves = pd.read_csv(out / "curves.csv")
    assert {"repetitions_mean_mm", "population_mean_mm", "intruder_model_mm"} <= set(curves)
    assert curves["repetitions_mean_mm"].iloc[0] == pytest.approx(-4.0)
    assert curves["population_mean_mm"].iloc[0] == pytest.approx(-4.0, abs=1e-3)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["repetitions"]["used"] == [f"Sh2W2r2.5-rep{i}" for i in (1, 2, 3)]
    assert summary["repetitions"]["start_depth_std_mm"] == pytest.approx(0.4)


def test_run_without_velocity_profile_names_the_file(tmp_path, capsys):
    run = write_run(tmp_path)
    (run / "velocity_profile.csv").unlink()
    with pytest.raises(FileNotFoundError, match=r"velocity_profile\.csv"):
        read_run_bed(run)
    assert main(["continuum", "--from-run", str(run), "--out", str(tmp_path / "o")]) == 2
    assert "velocity_profile.csv" in capsys.readouterr().err


def test_profile_with_too_few_reliable_rows_names_the_file(tmp_path):
    run = write_run(tmp_path, n_reliable=4)
    with pytest.raises(ValueError, match=r"velocity_profile\.csv: 4 reliable row"):
        read_run_bed(run)


def test_campaign_without_a_finished_repetition_names_the_folder(tmp_path, capsys):
    camp = tmp_path / "campaign"
    write_run(camp / "runs", "Sh2W2r2.5-rep1", finished=False)
    with pytest.raises(ValueError, match=r"runs: no finished repetition"):
        finished_runs(camp)
    with pytest.raises(FileNotFoundError, match=r"runs: not found"):
        finished_runs(tmp_path)
    argv = ["population", str(camp), "--closure", "rousseau", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    assert "no finished repetition" in capsys.readouterr().err


def test_a_campaign_of_several_configurations_needs_one_chosen(tmp_path):
    from model.population.cli import select_configuration  # the selection alone, no solve

    camp = tmp_path / "campaign"
    write_run(camp / "runs", "Sh2W2r2.5-rep1")
    write_run(camp / "runs", "Sh1W2r2.5-rep1")
    runs = finished_runs(camp)
    with pytest.raises(ValueError, match=r"2 configurations \(Sh1W2r2\.5, Sh2W2r2\.5\)"):
        select_configuration(runs, None)
    assert [r.name for r in select_configuration(runs, "Sh1W2r2.5")] == ["Sh1W2r2.5-rep1"]
    with pytest.raises(ValueError, match="no finished repetition of configuration 'Sh3'"):
        select_configuration(runs, "Sh3")


def test_from_run_refuses_the_dem_configuration_options(tmp_path, capsys):
    run = write_run(tmp_path / "runs")
    argv = ["continuum", "--from-run", str(run), "--Ns", "1.0", "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    assert "--Ns: not used with --from-run" in capsys.readouterr().err
