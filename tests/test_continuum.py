"""Advection-diffusion model II.71: closed forms, conservation, thesis comparisons."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from flume.rundir import OutputExistsError
from model.cli import main as model_main
from model.closures import CONTINUUM_CLOSURES, ContinuumParameters
from model.continuum import ContinuumConfig, run_continuum
from model.continuum.advection_diffusion import (
    constant_coefficients,
    godunov_flux,
    run_advection_diffusion,
    solve,
)
from model.continuum.outputs import OUTPUT_FILES, fit_log_descent, write_results
from model.continuum.setup import Grid, Rheology
from model.continuum.sweep import run_sweep


@pytest.fixture(scope="module")
def thesis_runs():
    """The four closures at N_s = 1.5, r = 1.5 to t~ = 60000 (0.2-0.5 s each)."""
    return {c: run_advection_diffusion(ContinuumConfig(), closure=c) for c in CONTINUUM_CLOSURES}


def test_godunov_flux_is_the_riemann_extremum():
    rng = np.random.default_rng(1)
    uL, uR = rng.uniform(0, 1, 400), rng.uniform(0, 1, 400)
    s = rng.choice([-1.3, 0.7], 400)
    F, dL, dR = godunov_flux(s, uL, uR)
    w = np.linspace(0, 1, 2001)[:, None]
    lo, hi = np.minimum(uL, uR), np.maximum(uL, uR)
    u = lo + w * (hi - lo)
    f = s * u * (1 - u)
    brute = np.where(uL <= uR, f.min(axis=0), f.max(axis=0))
    assert np.allclose(F, brute, atol=1e-6)
    h = 1e-7
    assert np.allclose(dL, (godunov_flux(s, uL + h, uR)[0] - F) / h, atol=1e-4)
    assert np.allclose(dR, (godunov_flux(s, uL, uR + h)[0] - F) / h, atol=1e-4)


@pytest.mark.parametrize("closure", CONTINUUM_CLOSURES)
def test_mass_conserved_to_round_off(thesis_runs, closure):
    res = thesis_runs[closure]
    assert res.summary["mass_error"] <= 1e-12
    assert res.summary["phi_min"] > -1e-10 and res.phi.max() <= 1.0 + 1e-10


def test_mass_conserved_explicit():
    res = run_advection_diffusion(closure="rousseau", t_end=5000.0, time_scheme="explicit")
    assert res.summary["mass_error"] <= 1e-12
    assert res.summary["phi_min"] >= 0.0


def _logistic(l_D: float, h: float, mass: float):
    """phi = 1 / (1 + exp((z - z_m)/l)) with l = D/|S_r| and the given mass on [0, h]."""

    def m(zm):
        return h - l_D * np.logaddexp(0, (h - zm) / l_D) + l_D * np.logaddexp(0, -zm / l_D)

    zm = brentq(lambda z: m(z) - mass, -50, 60)
    return lambda z: z - l_D * np.logaddexp(0, (z - zm) / l_D)  # primitive


@pytest.mark.parametrize("reconstruction, expected", [("first-order", 1.0), ("muscl", 2.0)])
def test_logistic_steady_state_at_the_scheme_order(reconstruction, expected):
    s, D, h, mass = -0.5, 0.5, 10.0, 3.0
    prim = _logistic(D / abs(s), h, mass)
    errors = []
    for n in (20, 40, 80, 160):
        g = Grid(n, h)
        out = solve(
            np.full(n, mass / h),
            g,
            constant_coefficients(s, D, n - 1),
            np.array([0.0, 3000.0, 4000.0]),
            reconstruction=reconstruction,
            rtol=1e-9,
            atol=1e-12,
        )
        assert np.abs(out.phi[-1] - out.phi[-2]).max() < 1e-10  # steady
        assert abs(out.phi[-1].sum() * g.dz - mass) < 1e-12
        exact = (prim(g.faces[1:]) - prim(g.faces[:-1])) / g.dz  # cell averages
        errors.append(np.abs(out.phi[-1] - exact).sum() * g.dz)
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 0.02 / expected**3
    assert np.all(np.abs(order - expected) < 0.12), order


def _riemann_exact(z, t):
    """s = -1: shock 1|0.3 from z = 2 (speed +0.3), fan 0.3|1 from z = 5 (u = (1 + xi)/2 for
    -0.4 < xi < 1), stationary shock 1|0 at z = 8."""
    u = np.where(z < 2 + 0.3 * t, 1.0, 0.3)
    xi = (z - 5) / t
    u = np.where((xi > -0.4) & (xi < 1), (1 + xi) / 2, u)
    u = np.where((xi >= 1) & (z < 8), 1.0, u)
    return np.where(z >= 8, 0.0, u)


@pytest.mark.parametrize("scheme", ["explicit", "implicit"])
@pytest.mark.parametrize("reconstruction", ["first-order", "muscl"])
def test_riemann_shock_and_rarefaction(scheme, reconstruction):
    t = 2.5
    errors = []
    for n in (100, 200, 400):
        g = Grid(n, 10.0)
        z = g.centres
        u0 = np.where(z < 2, 1.0, np.where(z < 5, 0.3, np.where(z < 8, 1.0, 0.0)))
        out = solve(u0, g, constant_coefficients(-1.0, 0.0, n - 1), np.array([0, t]),
                    time_scheme=scheme, reconstruction=reconstruction)  # fmt: skip
        fine = (np.arange(n * 40) + 0.5) * g.dz / 40
        exact = _riemann_exact(fine, t).reshape(n, 40).mean(axis=1)
        errors.append(np.abs(out.phi[-1] - exact).sum() * g.dz)
        assert out.phi.min() > -1e-12 and out.phi.max() < 1 + 1e-12
        assert abs(out.phi[-1].sum() - u0.sum()) * g.dz < 1e-12
    assert errors[-1] < (0.05 if reconstruction == "first-order" else 0.02)
    assert errors[0] > errors[1] > errors[2]


def test_implicit_matches_explicit():
    cfg = ContinuumConfig()
    a = run_advection_diffusion(cfg, closure="rousseau", t_end=20000.0)
    b = run_advection_diffusion(cfg, closure="rousseau", t_end=20000.0, time_scheme="explicit")
    assert np.abs(a.phi - b.phi).max() < 5e-3  # forward Euler's own time error
    assert np.abs(a.z_c_tilde - b.z_c_tilde).max() < 2e-3


def test_thesis_comparisons(thesis_runs):
    s = {c: r.summary for c, r in thesis_runs.items()}
    # III.4.1: F_l(mu) almost superimposed with F_l = 1
    assert abs(s["guillard"]["a1"] - s["constant"]["a1"]) < 0.02
    # III.3: the advection-diffusion model with F_l(mu) near the multi-phase model's 0.49
    assert 0.4 < s["guillard"]["a1"] < 0.6
    # III.4.3: the new parametrisation near the DEM's 0.68
    assert abs(s["rousseau"]["a1"] - 0.68) < 0.1
    assert abs(s["chassagne"]["a1"] - 0.68) < 0.1
    # III.3b / III.7: the max concentration of `constant` about 2x lower than `rousseau`
    ratio = s["rousseau"]["phi_max_final"] / s["constant"]["phi_max_final"]
    assert 1.5 < ratio < 2.5
    # z_c is close to a straight line in ln t after t~ = 1000 (0.13 d_l at most from the fit)
    r = thesis_runs["rousseau"]
    a1, b, _ = fit_log_descent(r.times_tilde, r.z_c_tilde)
    late = r.times_tilde >= 1000
    assert np.abs(r.z_c_tilde[late] - (-a1 * np.log(r.times_tilde[late]) + b)).max() < 0.2


def test_r_sweep_ordering():
    _, table = run_sweep("r", t_end=60000.0, workers=1, progress=False)
    # larger size ratio: faster descent (f(r) grows), so a lower final centre of mass (III.8)
    assert np.all(np.diff(table["z_c_final"]) < 0)
    assert list(table["r"]) == [1.25, 1.5, 1.75, 2.0, 2.25]


def test_sweep_with_unpicklable_rheology_is_refused():
    base = ContinuumConfig(rheology=Rheology(gdot=lambda z: 1.64e-7 * np.exp(z / 0.74)))
    with pytest.raises(ValueError, match="worker processes"):
        run_sweep("Ns", base=base, workers=2, t_end=100.0, progress=False)
    _, table = run_sweep("Ns", values=[1.0], base=base, workers=1, t_end=100.0, progress=False)
    assert table["mass_error"].iloc[0] < 1e-12


def test_write_results_files_and_refusal(tmp_path):
    res = run_advection_diffusion(closure="chassagne", t_end=5000.0)
    out = tmp_path / "run"
    write_results(res, out, figures=False)
    com = pd.read_csv(out / "center_of_mass.csv")
    assert list(com.columns[:4]) == ["t_tilde", "t_s", "z_c_tilde", "z_c_mm"]
    assert com["t_tilde"].iloc[0] == 0 and (com["t_tilde"] > 0).sum() >= 50
    assert np.allclose(com["t_s"], com["t_tilde"] * np.sqrt(6e-3 / 9.81))
    assert np.allclose(com["z_c_mm"], com["z_c_tilde"] * 6.0)
    prof = pd.read_csv(out / "profiles.csv")
    assert list(prof.columns) == ["t_tilde", "z_tilde", "phi_s"]
    assert prof.loc[prof["t_tilde"] > 0, "t_tilde"].nunique() >= 20
    assert prof["t_tilde"].max() == 5000.0 and prof["t_tilde"].min() == 0.0
    coef = pd.read_csv(out / "coefficients.csv")
    assert {"z_tilde", "p_tilde", "mu", "I", "S_r", "D"} <= set(coef.columns)
    summary = json.loads((out / "summary.json").read_text())
    for key in ("a1", "b", "fit_range", "mass_error", "phi_max_final", "n_steps", "wall_s",
                "closure", "solver", "Ns", "r"):  # fmt: skip
        assert key in summary
    assert summary["solver"] == "advection-diffusion" and summary["closure"] == "chassagne"
    with pytest.raises(OutputExistsError, match="--force"):
        write_results(res, out, figures=False)
    write_results(res, out, force=True, figures=False)
    assert not list(out.glob(".*.part"))


@pytest.mark.slow
def test_cli_continuum_with_figures(tmp_path, capsys):
    out = tmp_path / "cli"
    argv = ["continuum", "--solver", "advection-diffusion", "--closure", "constant", "--Ns", "1",
            "--r", "1.5", "--t-end", "3000", "--cells", "40", "--out", str(out), "--no-progress"]  # fmt: skip
    assert model_main(argv) == 0
    assert all((out / f).exists() for f in OUTPUT_FILES)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["Ns"] == 1.0 and summary["n_cells"] == 40
    assert model_main(argv) == 2  # refuses to overwrite
    assert "--force" in capsys.readouterr().err
    assert model_main([*argv, "--force", "--set", "F_l_constant=2"]) == 0
    assert json.loads((out / "summary.json").read_text())["constants"]["F_l_constant"] == 2.0


def test_cli_errors(tmp_path, capsys):
    base = ["continuum", "--out", str(tmp_path / "x"), "--no-progress", "--t-end", "100",
            "--no-figures"]  # fmt: skip
    assert model_main([*base, "--Ns", "0"]) == 2
    assert "Ns" in capsys.readouterr().err
    assert model_main([*base, "--r", "1"]) == 2
    assert "size ratio" in capsys.readouterr().err
    assert model_main([*base, "--set", "nope=1"]) == 2
    assert "unknown parameter" in capsys.readouterr().err


def test_library_errors():
    with pytest.raises(ValueError, match="unknown continuum closure"):
        run_advection_diffusion(closure="thornton")
    with pytest.raises(ValueError, match="t_end"):
        run_advection_diffusion(t_end=-1.0)
    with pytest.raises(ValueError, match="unknown solver"):
        run_continuum(solver="lbm")
    with pytest.raises(ValueError, match="time_scheme"):
        run_advection_diffusion(t_end=10.0, time_scheme="rk4")
    with pytest.raises(ValueError, match="mu_c"):
        ContinuumParameters(mu_c=float("nan"))


def test_cli_rheology_file_matches_the_default(tmp_path):
    z = np.linspace(0.0, 10.0, 201)
    pd.DataFrame(
        {"z_tilde": z, "gdot_tilde": 1.64e-7 * np.exp(z / 0.74), "tau_tilde": 0.91 - 0.078 * z}
    ).to_csv(tmp_path / "rheo.csv", index=False)
    common = ["continuum", "--closure", "constant", "--t-end", "5000", "--no-progress",
              "--no-figures"]  # fmt: skip
    assert model_main([*common, "--out", str(tmp_path / "a")]) == 0
    assert model_main([*common, "--rheology", str(tmp_path / "rheo.csv"),
                       "--out", str(tmp_path / "b")]) == 0  # fmt: skip
    a = pd.read_csv(tmp_path / "a" / "center_of_mass.csv")
    b = pd.read_csv(tmp_path / "b" / "center_of_mass.csv")
    # log-linear interpolation of an exponential is exact; tau is linear
    assert np.allclose(a["z_c_tilde"], b["z_c_tilde"], atol=1e-6)
    pd.DataFrame({"z": z}).to_csv(tmp_path / "bad.csv", index=False)
    assert model_main([*common, "--rheology", str(tmp_path / "bad.csv"),
                       "--out", str(tmp_path / "c")]) == 2  # fmt: skip
