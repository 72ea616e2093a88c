"""Intruder equations: analytic limits, closures, solver choice, profiles, bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flume import rheology
from flume.config import load_experiment
from flume.material import Material
from model import (
    ConstantFields,
    ExponentialProfile,
    IntruderFields,
    MeasuredProfile,
    ModelParameters,
    SolverOptions,
    Start,
    integrate,
    predict,
)
from model.closures import drag_coefficient, stokes_number

MATERIAL = Material(d_s_m=2e-3, d_l_m=5e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)
START = Start(depth0_m=6e-3)
PROFILE = ExponentialProfile(u_b_m_s=0.05, lambda_m=0.75 * 2e-3)


def closed_form(t, *, u_s, k, f, beta, x0, z0, u0, w0):
    U, W = (1 - beta) * u_s, f / k
    e = np.exp(-k * t)
    return (
        x0 + U * t + (u0 - U) * (1 - e) / k,
        z0 + W * t + (w0 - W) * (1 - e) / k,
        U + (u0 - U) * e,
        W + (w0 - W) * e,
    )


@pytest.mark.parametrize("solver", ["Radau", "BDF", "LSODA"])
def test_constant_fields_match_closed_form(solver):
    cst = {"u_s": 0.3, "k": 5.0, "f": 0.02}
    traj, stats = integrate(
        ConstantFields(**cst),
        -1.5,
        beta=0.4,
        x0=0.2,
        u0=0.0,
        w0=0.01,
        options=SolverOptions(method="full", solver=solver, rtol=1e-10),
    )
    assert stats["reached_bed_line"]
    x, z, u, w = closed_form(
        traj["t"].to_numpy(), beta=0.4, x0=0.2, z0=-1.5, u0=0.0, w0=0.01, **cst
    )
    for name, ref in zip("xzuw", (x, z, u, w)):
        np.testing.assert_allclose(traj[name], ref, atol=1e-6, rtol=0, err_msg=name)
    assert traj["z"].iloc[-1] == pytest.approx(0.0, abs=1e-9)


def test_constant_fields_on_manifold_uses_exact_quadrature():
    cst = ConstantFields(u_s=0.3, k=500.0, f=0.5)  # W = 1e-3, U = 0.06
    traj, stats = integrate(cst, -1.0, beta=0.8, options=SolverOptions(method="auto"))
    assert stats["method_used"] == "slow"
    t_end = 1.0 / 1e-3
    assert traj["t"].iloc[-1] == pytest.approx(t_end, rel=1e-9)
    assert traj["x"].iloc[-1] == pytest.approx(0.06 * t_end, rel=1e-9)


def test_rousseau_slow_manifold_slope_formula():
    """dz/dx = w/u = S_r0 d_l / (mu C_0 (1 - beta) lambda) on the slow manifold.

    Derivation: w = St F_l G with St = gdot~ / (6 c mu p~) (II.23 with eta = mu p / gdot) and
    F_l G = 6 S_r0 c p~ / C_0 (IV.9), so w~ = S_r0 gdot~ / (mu C_0); u~ = (1 - beta) u_s~ and
    gdot = u_s / lambda give dz/dx = S_r0 d_l / (mu C_0 (1 - beta) lambda), dimensionless with
    d_l and lambda in the same unit.
    """
    pr = ModelParameters()
    # zeroth-order reduction (method="slow"): exact; auto (first-order manifold): O(eps) < 1e-3
    for beta, method, rtol in ((0.0, "slow", 1e-10), (0.9, "slow", 1e-10), (0.9, "auto", 1e-3)):
        pred = predict(
            PROFILE,
            MATERIAL,
            START,
            closure="rousseau",
            beta=beta,
            options=SolverOptions(method=method),
        )
        tr = pred.trajectory
        tr = tr[(tr["regime"] == "slow") & (tr["depth_mm"] > 1.0)]
        depth = tr["depth_mm"].to_numpy() * 1e-3
        gdot = PROFILE.u_b_m_s * np.exp(-depth / PROFILE.lambda_m) / PROFILE.lambda_m
        p = rheology.granular_pressure(depth, 0.61, 2500.0, 1000.0)
        mu = rheology.friction_coefficient(rheology.inertial_number(gdot, p, 2e-3, 2500.0))
        expected = pr.S_r0 * 5e-3 / (mu * pr.C_0 * (1 - beta) * PROFILE.lambda_m)
        np.testing.assert_allclose(tr["w_m_s"] / tr["u_m_s"], expected, rtol=rtol)


def test_beta_09_makes_slope_ten_times_beta_0():
    s0 = predict(PROFILE, MATERIAL, START, beta=0.0)
    s9 = predict(PROFILE, MATERIAL, START, beta=0.9)
    assert s9.slope / s0.slope == pytest.approx(10.0, rel=1e-4)
    assert s9.chord_slope / s0.chord_slope == pytest.approx(10.0, rel=1e-4)
    assert s9.duration_s == pytest.approx(s0.duration_s, rel=1e-6)  # z(t) does not see beta


def test_guillard_rises_faster_than_rousseau():
    g = predict(PROFILE, MATERIAL, START, closure="guillard")
    r = predict(PROFILE, MATERIAL, START, closure="rousseau")
    assert g.reached_bed_line and r.reached_bed_line
    assert g.duration_s < 0.5 * r.duration_s
    t = np.linspace(0, g.duration_s, 50)[1:-1]
    zg = np.interp(t, g.trajectory["t_s"], g.trajectory["z_mm"])
    zr = np.interp(t, r.trajectory["t_s"], r.trajectory["z_mm"])
    assert np.all(zg > zr)


def test_thesis_synthetic_case_slope_near_034():
    """u_b = 0.05 m/s, lambda = 0.75 d_s, d_s = 2 mm, d_l = 5 mm, start 6 mm deep, beta = 0.9."""
    pred = predict(PROFILE, MATERIAL, START, closure="rousseau", beta=0.9)
    tr = pred.trajectory
    t = np.linspace(0, pred.duration_s, 500)
    x, z = np.interp(t, tr["t_s"], tr["x_mm"]), np.interp(t, tr["t_s"], tr["z_mm"])
    r2 = np.corrcoef(x, z)[0, 1] ** 2
    print(f"rousseau beta=0.9: slope {pred.slope:.4f}, r^2 {r2:.4f}, {pred.duration_s:.2f} s")
    assert 0.25 < pred.slope < 0.45
    assert r2 > 0.97  # near-linear z(x)
    assert pred.reached_bed_line and not pred.extrapolated


@pytest.mark.parametrize("closure", ["rousseau", "guillard"])
def test_result_independent_of_tolerances_and_method(closure):
    ref = predict(
        PROFILE,
        MATERIAL,
        START,
        closure=closure,
        beta=0.9,
        options=SolverOptions(method="full", solver="Radau", rtol=1e-10),
    )
    variants = ({}, {"rtol": 1e-8}, {"solver": "Radau"}, {"solver": "BDF"}, {"eps_switch": 1e-3})
    for kw in variants:
        opts = SolverOptions(**kw)
        p = predict(PROFILE, MATERIAL, START, closure=closure, beta=0.9, options=opts)
        assert p.duration_s == pytest.approx(ref.duration_s, rel=2e-5), kw
        assert p.chord_slope == pytest.approx(ref.chord_slope, rel=5e-5), kw
        assert p.slope == pytest.approx(ref.slope, rel=2e-5), kw
    assert ref.solver["method_used"] == "full"


def test_auto_chooses_slow_manifold_deep_and_full_near_bed_line():
    p = predict(PROFILE, MATERIAL, START, closure="rousseau")
    assert p.solver["method_used"] == "slow+full"
    assert -p.solver["z_switch"] * 5.0 < 1.0  # switch within 1 mm of the bed line
    assert p.solver["full"]["nfev"] < 400
    assert p.solver["slow"]["rel_change_last_refinement"] < 1e-6
    # a given start velocity off the manifold: the full equations from the start
    q = predict(PROFILE, MATERIAL, Start(6e-3, initial_velocity_m_s=(0.0, 0.0)))
    assert q.solver["method_used"] == "full"
    assert q.duration_s == pytest.approx(p.duration_s, rel=1e-4)


@pytest.mark.parametrize(
    ("closure", "mode"), [("rousseau", "constant"), ("rousseau", "local"), ("guillard", "constant")]
)
def test_scalar_fast_path_matches_array_path(closure, mode):
    depth = np.array([0.05, 0.6, 2.0, 4.4, 7.0]) * 1e-3
    prof = MeasuredProfile.from_arrays(
        np.linspace(0, 5e-3, 11),
        0.05 * np.exp(-np.linspace(0, 5e-3, 11) / 1.4e-3) * (1 + 0.02 * np.sin(np.arange(11))),
    )
    for profile in (PROFILE, prof):
        f = IntruderFields(
            profile, MATERIAL, closure=closure, params=ModelParameters(C_0_mode=mode)
        )
        z = -depth / 5e-3
        arr = f(z)
        for i, zi in enumerate(z):
            sc = f.scalar(float(zi))
            for name, a, s in zip(arr._fields, arr, sc):
                assert s == pytest.approx(a[i], rel=1e-12, abs=1e-300), name


def test_jacobian_matches_finite_differences():
    f = IntruderFields(PROFILE, MATERIAL, closure="guillard")
    z, h = -0.7, 1e-6
    up, dn = f.scalar(z + h), f.scalar(z - h)
    c = f.scalar(z)
    for name, dname in (("u_s", "du_s"), ("k", "dk"), ("f", "df")):
        fd = (getattr(up, name) - getattr(dn, name)) / (2 * h)
        assert getattr(c, dname) == pytest.approx(fd, rel=1e-5), dname


def test_local_C0_gives_S_r0_I_l_085():
    """With C_0 = sqrt(p~) I_l^0.15 / mu (IV.9), w~ = S_r0 I_l^0.85 on the slow manifold."""
    pr = ModelParameters(C_0_mode="local")
    pred = predict(PROFILE, MATERIAL, START, params=pr, options=SolverOptions(method="slow"))
    tr = pred.trajectory
    tr = tr[(tr["regime"] == "slow") & (tr["depth_mm"] > 1.0)]
    I_l = tr["I_s"] * 2.5
    w_nd = tr["w_m_s"] / np.sqrt(9.81 * 5e-3)
    np.testing.assert_allclose(w_nd, pr.S_r0 * I_l**0.85, rtol=1e-10)


def test_measured_profile_matches_exponential_and_flags_extrapolation():
    depth = np.linspace(-0.5e-3, 4e-3, 23)
    u = PROFILE.evaluate(depth).u_m_s
    prof = MeasuredProfile.from_arrays(depth, u)
    assert prof.fit.lambda_m == pytest.approx(PROFILE.lambda_m, rel=1e-9)
    ref = predict(PROFILE, MATERIAL, START, beta=0.9)
    p = predict(prof, MATERIAL, START, beta=0.9)
    assert p.extrapolated and p.trajectory["extrapolated"].any()
    assert any("extrapolated" in w for w in p.warnings)
    assert p.duration_s == pytest.approx(ref.duration_s, rel=1e-5)
    assert p.slope == pytest.approx(ref.slope, rel=1e-4)
    inside = predict(prof, MATERIAL, Start(3.5e-3), beta=0.9)
    assert not inside.extrapolated and inside.warnings == []


def test_measured_profile_skips_nan_rows():
    depth = np.linspace(0, 4e-3, 9)
    u = PROFILE.evaluate(depth).u_m_s.copy()
    u[[2, 5]] = np.nan
    prof = MeasuredProfile.from_arrays(depth, u)
    assert prof.depth_m.size == 7


# ---------------------------------------------------------------------------------------------
# bad input


def test_profile_not_decreasing_is_an_error():
    depth = np.linspace(0, 4e-3, 9)
    u = PROFILE.evaluate(depth).u_m_s.copy()
    u[4:] = u[4:][::-1]  # the deep half increases into the bed: bad data, not noise
    with pytest.raises(ValueError, match=r"does not decrease into the bed.*2 mm"):
        MeasuredProfile.from_arrays(depth, u)


def test_noisy_profile_is_made_monotone_with_weights(caplog):
    depth = np.linspace(0, 6e-3, 31)
    u = PROFILE.evaluate(depth).u_m_s.copy()
    u[20] = u[15]  # one noisy, poorly measured row
    weights = np.ones_like(u)
    weights[20] = 1e-6
    prof = MeasuredProfile.from_arrays(depth, u, weights=weights)
    assert np.all(np.diff(prof.u_m_s) < 0) and np.all(prof.shear_rate_1_s > 0)
    # the low-weight outlier barely moves the pooled node: the profile stays on the truth
    true = PROFILE.evaluate(prof.depth_m).u_m_s
    np.testing.assert_allclose(prof.u_m_s, true, rtol=0.02)
    assert "isotonic" in caplog.text
    with pytest.raises(ValueError, match="lambda_m"):
        ExponentialProfile(0.05, -1e-3)


def test_initial_depth_outside_profile_is_an_error():
    depth = np.linspace(0, 4e-3, 9)
    prof = MeasuredProfile.from_arrays(depth, PROFILE.evaluate(depth).u_m_s)
    with pytest.raises(ValueError, match=r"outside the profile.*deepest usable depth"):
        predict(prof, MATERIAL, Start(30e-3))
    with pytest.raises(ValueError, match="below the bed line"):
        Start(depth0_m=-1e-3)


def test_unknown_closure_is_an_error():
    with pytest.raises(ValueError, match=r"unknown closure 'savage'.*guillard, rousseau"):
        predict(PROFILE, MATERIAL, START, closure="savage")


def test_bad_parameters_are_errors():
    with pytest.raises(ValueError, match="C_0_mode"):
        ModelParameters(C_0_mode="fitted")
    with pytest.raises(ValueError, match="S_r0"):
        ModelParameters(S_r0=-1.0)
    with pytest.raises(ValueError, match="method"):
        SolverOptions(method="euler")
    with pytest.raises(ValueError, match="rtol"):
        SolverOptions(rtol=0.5)
    with pytest.raises(ValueError, match="rho_p"):
        dataclasses.replace(MATERIAL, rho_f=3000.0)
    with pytest.raises(ValueError, match=r"phi_max = 1\.2"):
        dataclasses.replace(MATERIAL, phi_max=1.2)
    with pytest.raises(ValueError, match=r"d_l_m = nan"):
        dataclasses.replace(MATERIAL, d_l_m=float("nan"))
    with pytest.raises(TypeError, match="Material"):
        IntruderFields(PROFILE, {"d_s_m": 2e-3})
    with pytest.raises(ValueError, match="x0_m"):
        Start(6e-3, x0_m=float("inf"))


def test_parameters_are_documented():
    for f in dataclasses.fields(ModelParameters):
        assert f.metadata["doc"] and "unit" in f.metadata


# ---------------------------------------------------------------------------------------------
# the shared material


def test_material_from_experiment_is_si(write_experiment):
    exp = load_experiment(write_experiment(extra_recording="", extra=""))
    m = Material.from_experiment(exp)
    assert m == Material(d_s_m=2e-3, d_l_m=5e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)
    assert m.size_ratio == pytest.approx(2.5)
    assert m.pressure_gradient == pytest.approx(0.61 * 1500.0 / 2500.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.d_l_m = 6e-3  # type: ignore[misc]
    assert {n for n, _, _ in Material.describe()} == set(m.to_dict())


def test_exponential_profile_from_arrays_recovers_the_exponential():
    depth = np.linspace(0, 4e-3, 9)
    fit = ExponentialProfile.from_arrays(depth, PROFILE.evaluate(depth).u_m_s)
    assert fit.lambda_m == pytest.approx(PROFILE.lambda_m, rel=1e-12)
    assert fit.u_b_m_s == pytest.approx(PROFILE.u_b_m_s, rel=1e-12)
    with pytest.raises(ValueError, match="does not decrease"):
        ExponentialProfile.from_arrays(depth, np.exp(depth))
    with pytest.raises(ValueError, match="need at least 2"):
        ExponentialProfile.from_arrays(depth[:1], [0.05])


@pytest.mark.parametrize("closure", ["rousseau", "guillard"])
def test_intruder_stokes_number_is_the_shared_closure(closure):
    """St^p of the intruder (II.23, from the granular viscosity) is the shared St of
    model.closures (III.15) evaluated with the intruder's inertial number."""
    depth = np.linspace(0.1e-3, 6e-3, 25)
    diag = IntruderFields(PROFILE, MATERIAL, closure=closure).diagnostics(depth)
    p_nd = diag["pressure_pa"] / (MATERIAL.rho_p * rheology.G * MATERIAL.d_l_m)
    c = drag_coefficient(closure, ModelParameters())
    shared = stokes_number(diag["I_l"], diag["mu"], p_nd, c)
    np.testing.assert_allclose(diag["St"], shared, rtol=1e-12)
