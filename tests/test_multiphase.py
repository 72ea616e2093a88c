"""The three-phase PISO model: rest state, relaxation, conservation, consistency with
advection-diffusion, bad input and interrupted runs. Short runs on coarse grids; the long
comparisons are in benchmarks/bench_multiphase.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from model.closures import ContinuumParameters, segregation_coefficients
from model.continuum import multiphase as mp
from model.continuum import run_continuum
from model.continuum.advection_diffusion import run_advection_diffusion
from model.continuum.multiphase import (
    MultiphaseSettings,
    UnstableRunError,
    compaction_wave_speed,
    initial_state,
    integrate,
    make_problem,
    run_multiphase,
)
from model.continuum.multiphase_scheme import face_values, piso_step
from model.continuum.outputs import OUTPUT_FILES, write_results
from model.continuum.setup import ContinuumConfig, FieldsAt, make_grid

NO_LIFT = ContinuumParameters(F_l_constant=0.0)


def _problem(config=None, closure="constant", params=NO_LIFT, **settings):
    config = ContinuumConfig() if config is None else config
    grid = make_grid(config)
    return make_problem(config, closure, params, MultiphaseSettings(**settings), grid), grid


def _weight_above(pb, Phi):
    """Buoyant weight of the solids above each cell centre (II.41 with the local Phi)."""
    w = Phi * pb.Gb * pb.dz
    return np.cumsum(w[::-1])[::-1] - 0.5 * w


def test_rest_state_one_grain_size_stays_at_rest():
    pb, grid = _problem()
    s0 = initial_state(pb, np.zeros(grid.n))  # one grain size: no small grains
    # p^m carries the buoyant weight of the grains above (II.41 with the local Phi)
    np.testing.assert_allclose(s0.p_m, _weight_above(pb, s0.Phi), rtol=1e-10)
    # with Phi = config.Phi = 0.61 constant, II.41 is within 1 % below z~ = 6.5 (the JJ bed is
    # looser near its surface, where p^m -> 0 needs Phi -> Phi_min^Fric)
    p41 = pb.config.normal_pressure_gradient * (pb.config.h_tilde - grid.centres)
    dev = np.abs(s0.p_m / p41 - 1)
    assert dev[grid.centres < 6.5].max() < 0.01
    assert 0.57 < s0.Phi.min() < s0.Phi.max() < 0.635
    out = integrate(pb, s0, np.array([0.0, 10.0, 1000.0]))
    s = out.states[-1]
    for w in (s.w_m, s.w_f, s.w_s):
        assert np.abs(w).max() < 1e-15
    np.testing.assert_allclose(s.p_m, _weight_above(pb, s.Phi), rtol=1e-10)
    assert np.abs(s.Phi - s0.Phi).max() < 1e-13


def test_rest_state_with_uniformly_mixed_labels():
    """Small and large grains mixed uniformly and no lift: the p^s gradient vanishes, nothing
    moves (the pressure partition II.44 balances each phase's weight)."""
    pb, grid = _problem()
    s0 = initial_state(pb, np.full(grid.n, 0.3))
    s = integrate(pb, s0, np.array([0.0, 500.0])).states[-1]
    assert max(np.abs(w).max() for w in (s.w_m, s.w_f, s.w_s)) < 1e-15
    np.testing.assert_allclose(s.phi_s, 0.3, rtol=1e-13)


def test_off_equilibrium_relaxes_without_growth():
    pb, grid = _problem()
    eq = initial_state(pb, np.zeros(grid.n))
    s0 = eq.copy()
    s0.Phi = eq.Phi + 2e-4 * np.sin(2 * np.pi * grid.centres / pb.config.h_tilde)  # zero mass
    s0.p_m = pb.jj(s0.Phi)[0]
    times = np.concatenate([[0.0], np.geomspace(0.01, 300.0, 40)])
    out = integrate(pb, s0, times)
    wmax = np.array([np.abs(s.w_m).max() for s in out.states])
    dev = np.array([np.abs(s.Phi - eq.Phi).max() for s in out.states])
    # after the initial compaction transient the velocities decay, never grow again
    peak = int(np.argmax(wmax))
    assert times[peak] < 5.0
    later = wmax[peak:]
    assert np.all(later[1:] <= np.maximum.accumulate(later[::-1])[::-1][1:] * (1 + 1e-9))
    assert wmax[-1] < 1e-14 and dev[-1] < 1e-12
    np.testing.assert_allclose(out.states[-1].p_m, eq.p_m, rtol=1e-10)


def test_mass_of_each_phase_conserved_to_round_off():
    cfg = ContinuumConfig(n_cells=40)
    res = run_multiphase(cfg, closure="constant", t_end=3000.0)
    errors = res.summary["mass_error_by_phase"]
    assert set(errors) == {"small", "large", "solids", "fluid"}
    assert max(errors.values()) < 1e-13
    assert res.summary["mass_error"] == max(errors.values())
    # the layer moved: this is not a rest state
    assert res.z_c_tilde[-1] < res.z_c_tilde[0] - 0.5


def test_corrected_velocities_satisfy_continuity_at_every_face():
    """After the pressure step the total volume flux eps w^f + Phi w^m (with the upwind Phi of
    the mass fluxes) vanishes at every face: the Poisson equation with A.3's bottom condition."""
    pb, _ = _problem(closure="constant", params=ContinuumParameters())
    s = integrate(pb, initial_state(pb), np.array([0.0, 50.0])).states[-1]
    new, _, _ = piso_step(pb, s, 2.0)
    wm_n = s.w_m[1:-1]
    Pw = 0.5 * (s.Phi[:-1] + s.Phi[1:])
    lo, hi = face_values(s.Phi, pb.settings.reconstruction)
    Pup = np.where(wm_n > 0, lo, np.where(wm_n < 0, hi, Pw))
    total = Pup * new.w_m[1:-1] + (1 - Pup) * new.w_f[1:-1]
    assert np.abs(new.w_m).max() > 1e-9  # the mixture does move (compaction by segregation)
    # round-off of dp_f/dz taken as differences of p_f (1e-10 relative measured)
    assert np.abs(total).max() < 1e-9 * np.abs(new.w_m).max()


def test_vanishing_small_phase_drifts_at_the_advection_coefficient():
    """Where Phi^s -> 0 the small grains' momentum gives w^s - w^m = S_r of II.72 (the flux II.70
    with phi^s -> 0), the upscaling step of II.3."""
    params = ContinuumParameters()
    pb, grid = _problem(closure="constant", params=params)
    s0 = initial_state(pb, np.full(grid.n, 1e-9))
    s1, _, _ = piso_step(pb, s0, 1.0)
    drift = (s1.w_s - s1.w_m)[1:-1]
    Pw = 0.5 * (s0.Phi[:-1] + s0.Phi[1:])
    p = 0.5 * (s0.p_m[:-1] + s0.p_m[1:])
    zf = grid.interior_faces
    tau = np.abs(pb.config.rheology.tau_tilde(zf))
    gdot = pb.config.rheology.gdot_tilde(zf)
    fields = FieldsAt(zf, p, -Pw * pb.Gb, gdot, tau, tau / p, gdot / np.sqrt(p), pb.mu_bed_min)
    S_r, _ = segregation_coefficients("constant", np.zeros(zf.size), fields, pb.config, params)
    # the inertia (Phi^s/dt) and fluid drag (Phi^s/t_s) vanish with Phi^s (relative 1e-9); the
    # lift takes Phi^l from the cell the large grains leave, not the face mean: <= 0.4 % where
    # Phi varies fastest, near the bed surface
    np.testing.assert_allclose(drift, S_r, rtol=5e-3)
    np.testing.assert_allclose(drift[: zf.size // 2], S_r[: zf.size // 2], rtol=5e-4)


@pytest.mark.parametrize(
    ("closure", "reconstruction"),
    [
        ("rousseau", "muscl"),
        ("rousseau", "first-order"),
        pytest.param("constant", "muscl", marks=pytest.mark.slow),  # 21 000 steps: 8-30 s
        pytest.param("guillard", "muscl", marks=pytest.mark.slow),
    ],
)
def test_consistent_with_advection_diffusion(closure, reconstruction):
    """III.3: both models give nearly the same z_c(t) and final profile (rousseau runs to
    t~ = 60000 in a few seconds, constant and guillard take 21 000 steps). Compared with the
    advection-diffusion model's default (first-order Godunov) and with the same reconstruction."""
    mp_res = run_multiphase(closure=closure, t_end=60000.0, reconstruction=reconstruction)
    mass = ContinuumConfig().layer_mass
    for ad_rec in {"first-order", reconstruction}:
        ad_res = run_advection_diffusion(closure=closure, t_end=60000.0, reconstruction=ad_rec)
        np.testing.assert_allclose(mp_res.times_tilde, ad_res.times_tilde)
        late = mp_res.times_tilde >= 1000.0
        dzc = np.abs(mp_res.z_c_tilde - ad_res.z_c_tilde)[late].max()
        l1 = np.abs(mp_res.phi[-1] - ad_res.phi[-1]).sum() * mp_res.dz_tilde / mass
        assert dzc < 0.2 and l1 <= 0.10
        assert abs(mp_res.summary["a1"] - ad_res.summary["a1"]) < 0.05
        if ad_rec == reconstruction == "muscl":  # second order on both sides: 1 % apart
            assert dzc < 0.03 and l1 <= 0.03
    # the II.3 assumptions hold: w^m, the acceleration and the fluid drag are small
    for v in mp_res.summary["assumptions_II3_after_fit_t_min"].values():
        assert v < 1e-3


def test_chassagne_has_no_force_form():
    with pytest.raises(ValueError, match="no force form"):
        run_multiphase(closure="chassagne", t_end=10.0)


def test_fixed_time_step_above_the_limit_names_it():
    cfg = ContinuumConfig(n_cells=40)
    with pytest.raises(UnstableRunError, match=r"stability limit.*CFL alone.*diffusion alone"):
        run_multiphase(cfg, closure="constant", t_end=100.0, dt_tilde=30.0)


def test_finer_grid_with_the_same_time_step_is_refused():
    # dt~ = 1 is stable at 40 cells, but 320 cells bring the diffusion limit below it
    run_multiphase(ContinuumConfig(n_cells=40), closure="constant", t_end=20.0, dt_tilde=1.0)
    with pytest.raises(UnstableRunError, match=r"dz~ = 0\.03125.*diffusion limit dominates"):
        run_multiphase(ContinuumConfig(n_cells=320), closure="constant", t_end=20.0, dt_tilde=1.0)


def test_too_many_steps_are_refused_early():
    with pytest.raises(
        UnstableRunError, match=r"would need about .* max_steps = 2000.*dz~ = 0\.05"
    ):
        run_multiphase(ContinuumConfig(n_cells=200), closure="constant", max_steps=2000)


def test_unstable_run_stops_before_nan_and_writes_nothing(tmp_path):
    cfg = ContinuumConfig(n_cells=40)
    with pytest.raises(UnstableRunError, match=r"became unstable.*No results were written"):
        res = run_multiphase(
            cfg, closure="constant", t_end=5000.0, dt_tilde=30.0, check_limits=False
        )
        write_results(res, tmp_path / "out", figures=False)
    assert not (tmp_path / "out").exists()


def test_appendix_order_is_limited_by_the_compaction_waves():
    pb, grid = _problem(dt_tilde=0.05, mixture_pressure="explicit")
    s0 = initial_state(pb, np.zeros(grid.n))
    c = compaction_wave_speed(pb, s0.Phi).max()
    assert 15 < c < 40  # sqrt(g d_l): dt~ < dz~/c ~ 0.005 at 80 cells
    with pytest.raises(UnstableRunError, match="compaction-wave limit"):
        integrate(pb, s0, np.array([0.0, 1.0]))


def test_interrupted_run_leaves_no_output(tmp_path, monkeypatch):
    from model import cli

    calls = {"n": 0}
    real = mp.piso_step

    def interrupted(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 50:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(mp, "piso_step", interrupted)
    out = tmp_path / "run"
    argv = ["continuum", "--solver", "multiphase", "--closure", "constant", "--cells", "40"]
    with pytest.raises(KeyboardInterrupt):
        cli.main([*argv, "--t-end", "3000", "--out", str(out), "--no-progress"])
    assert calls["n"] > 50
    assert not any((out / f).exists() for f in OUTPUT_FILES)


def test_command_line_settings_and_unstable_time_step(tmp_path, capsys):
    from model import cli

    base = ["continuum", "--solver", "multiphase", "--closure", "constant", "--cells", "40"]
    out = tmp_path / "bad"
    rc = cli.main([*base, "--t-end", "2000", "--mp-set", "dt_tilde=30", "--out", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "stability limit" in err and "dt_tilde = 30" in err
    assert not any((out / f).exists() for f in OUTPUT_FILES)
    assert cli.main([*base, "--t-end", "10", "--mp-set", "nope=1", "--out", str(out)]) == 2
    assert "--mp-set 'nope=1'" in capsys.readouterr().err
    good = tmp_path / "good"
    argv = [*base, "--t-end", "50", "--mp-set", "reconstruction=first-order", "--no-figures"]
    assert cli.main([*argv, "--no-progress", "--out", str(good)]) == 0
    summary = json.loads((good / "summary.json").read_text())
    assert summary["solver"] == "multiphase"
    assert summary["solver_settings"]["settings"]["reconstruction"] == "first-order"


def test_solver_switch_and_outputs(tmp_path):
    cfg = ContinuumConfig(n_cells=40)
    res = run_continuum(cfg, solver="multiphase", closure="guillard", t_end=2000.0)
    assert res.solver == "multiphase" and res.closure == "guillard"
    assert res.phi.shape == (res.times_tilde.size, 40)
    assert np.all(res.phi >= 0) and np.all(res.phi <= 1 + 1e-12)
    assert list(res.coefficients.columns[:6]) == ["z_tilde", "p_tilde", "mu", "I", "S_r", "D"]
    path = write_results(res, tmp_path / "mp", figures=False)
    assert (path / "summary.json").is_file() and (path / "profiles.csv").is_file()
    with pytest.raises(TypeError, match="unknown option"):
        run_multiphase(cfg, t_end=10.0, no_such_setting=1)
