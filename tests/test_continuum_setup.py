"""Continuum setup (configuration, rheology, layer, bed fields) and closures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flume.material import Material
from model.closures import (
    CONTINUUM_CLOSURES,
    ContinuumParameters,
    check_continuum_closure,
    diffusion_derivative,
    segregation_coefficients,
    size_ratio_factor,
)
from model.continuum.setup import (
    ContinuumConfig,
    Rheology,
    bed_fields,
    fields_at,
    initial_layer,
    make_grid,
)


def test_defaults_are_thesis_iii1():
    cfg = ContinuumConfig()
    m = cfg.material
    assert (m.d_l_m, cfg.r, m.rho_p, m.rho_f, cfg.slope, m.phi_max) == (
        6e-3,
        1.5,
        2500.0,
        1000.0,
        0.10,
        0.61,
    )
    assert cfg.h_tilde == 10.0 and cfg.z0_tilde == 8.5 and cfg.n_cells == 80
    assert math.isclose(m.d_s_m, 4e-3)
    grid = make_grid(cfg)
    assert math.isclose(grid.dz, 10.0 / 80)
    assert grid.faces.size == 81 and grid.centres.size == 80


def test_initial_layer_mass_peak_and_width():
    cfg = ContinuumConfig(Ns=1.5).replace(r=1.5)
    grid = make_grid(cfg, 800)
    phi = initial_layer(cfg, grid)
    # the Gaussian's integral is Ns/r, less the 8.5e-5 beyond the top z~ = 10
    inside = cfg.layer_fraction_inside
    assert math.isclose(phi.sum() * grid.dz, 1.0 * inside, rel_tol=1e-5)
    assert phi.max() == pytest.approx(1.0, abs=1e-3)  # centres straddle z~0 = 8.5
    assert cfg.layer_sigma == pytest.approx(1.0 / math.sqrt(2 * math.pi))
    zc = (phi * grid.centres).sum() / phi.sum()
    assert zc == pytest.approx(8.5, abs=2e-3)


def test_bed_fields_follow_ii65_and_dem_fits():
    cfg = ContinuumConfig()
    f = bed_fields(cfg, make_grid(cfg)).centres
    G = 0.61 * 0.6 / math.sqrt(1.01)
    assert np.allclose(f.p_tilde, G * (10 - f.z))
    assert np.allclose(f.dp_dz, -G)
    assert np.allclose(f.gdot_tilde, 1.64e-7 * np.exp(f.z / 0.74))
    assert np.allclose(f.mu, np.abs(-0.078 * f.z + 0.91) / f.p_tilde)
    assert np.allclose(f.I, f.gdot_tilde / np.sqrt(f.p_tilde))
    # guillard's default mu_c: the bed's minimum of mu, at the bottom z~ = 0
    assert f.mu_bed_min == pytest.approx(0.91 / (G * 10))


def test_user_rheology_tables_and_callables_match_the_fits():
    cfg = ContinuumConfig()
    grid = make_grid(cfg)
    z = np.linspace(0, 10, 401)
    table = Rheology(gdot=(z, 1.64e-7 * np.exp(z / 0.74)), tau=(z, -0.078 * z + 0.91))
    call = Rheology(gdot=lambda x: 1.64e-7 * np.exp(x / 0.74), tau=lambda x: -0.078 * x + 0.91)
    ref = bed_fields(cfg, grid).faces
    for rh in (table, call):
        f = bed_fields(cfg.replace(rheology=rh), grid).faces
        assert np.allclose(f.I, ref.I, rtol=1e-9) and np.allclose(f.mu, ref.mu, rtol=1e-9)
    # SI conversion
    d, rho, g = 6e-3, 2500.0, 9.81
    si = Rheology.from_si(
        z * d,
        1.64e-7 * np.exp(z / 0.74) / math.sqrt(d / g),
        (-0.078 * z + 0.91) * rho * g * d,
        d_l_m=d,
        rho_p=rho,
        g=g,
    )
    f = bed_fields(cfg.replace(rheology=si), grid).faces
    assert np.allclose(f.I, ref.I, rtol=1e-9)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"Ns": 0.0}, "Ns"),
        ({"Ns": -1.0}, "Ns"),
        ({"r": 1.0}, "size ratio"),
        ({"r": 0.5}, "size ratio"),
        ({"Ns": 12.0}, "does not fit in the bed"),
        ({"z0_tilde": 9.9}, "does not fit in the bed"),
        ({"z0_tilde": 11.0}, "inside the bed"),
        ({"rho_f": 2500.0}, "must exceed rho_f"),
        ({"phi_max": 0.0}, "phi_max"),
        ({"phi_max": 1.0}, "phi_max"),
        ({"n_cells": 2}, "n_cells"),
    ],
)
def test_bad_configuration(kw, match):
    with pytest.raises(ValueError, match=match):
        ContinuumConfig().replace(**kw)


def test_layer_thinner_than_the_grid():
    cfg = ContinuumConfig(Ns=0.05).replace(r=2.0)
    with pytest.raises(ValueError, match="use more cells"):
        initial_layer(cfg, make_grid(cfg))
    assert initial_layer(cfg, make_grid(cfg, 2000)).sum() > 0


def test_bad_rheology_profiles():
    cfg = ContinuumConfig()
    grid = make_grid(cfg)
    with pytest.raises(ValueError, match=r"gdot~ .*z~ = "):
        bed_fields(cfg.replace(rheology=Rheology(gdot=lambda z: 0.01 * (z - 5.0))), grid)
    with pytest.raises(ValueError, match=r"p~ .*must be finite and > 0"):
        bed_fields(cfg.replace(rheology=Rheology(p=lambda z: 0.36 * (8.0 - z))), grid)
    with pytest.raises(ValueError, match="tau~"):
        bed_fields(cfg.replace(rheology=Rheology(tau=lambda z: 0.0 * z)), grid)
    z = np.linspace(2, 10, 9)
    with pytest.raises(ValueError, match="covers z~ in"):
        bed_fields(cfg.replace(rheology=Rheology(tau=(z, 0.9 - 0.078 * z))), grid)
    # a table with gdot <= 0 is refused where it is used, with the position
    zz = np.linspace(0, 12, 13)
    ok_above = Rheology(gdot=(zz, np.where(zz > 10.5, 0.0, 1e-3 * np.exp(zz))))
    assert np.all(bed_fields(cfg.replace(rheology=ok_above), grid).faces.gdot_tilde > 0)
    with pytest.raises(ValueError, match=r"gdot~ \(shear rate\) = -\d.* at z~ = 0"):
        bed_fields(cfg.replace(rheology=Rheology(gdot=(zz, zz - 3.0))), grid)
    with pytest.raises(ValueError, match="increase strictly"):
        Rheology(tau=(z[::-1], z))
    # the top face (p~ = 0) is never used: fields at the points in use are fine
    assert np.all(fields_at(cfg, grid.centres).p_tilde > 0)


def test_size_ratio_normalisation():
    p = ContinuumParameters()
    assert size_ratio_factor(1.5, p) == pytest.approx(1.0)
    f = lambda r: 0.45 * (math.exp((r - 1) / 1.59) - 1)  # noqa: E731
    assert size_ratio_factor(2.0, p) == pytest.approx(f(2.0) / f(1.5))
    assert np.all(np.diff(size_ratio_factor(np.array([1.25, 1.5, 1.75, 2.0, 2.25]), p)) > 0)
    with pytest.raises(ValueError, match="> 1"):
        size_ratio_factor(1.0, p)


def test_closures_formulas():
    cfg = ContinuumConfig()
    grid = make_grid(cfg)
    f = bed_fields(cfg, grid).faces
    p = ContinuumParameters()
    phi = np.linspace(0.0, 1.0, f.z.size)
    St3 = f.gdot_tilde / (6 * 3 * np.abs(f.tau_tilde))  # III.15 = gdot / (6 c |tau|)
    S, D = segregation_coefficients("constant", phi, f, cfg, p)
    assert np.allclose(S, St3 * f.dp_dz) and np.allclose(D, phi * f.p_tilde * St3 / 0.61)
    S, _ = segregation_coefficients("guillard", phi, f, cfg, p)
    Fl = 1 - np.exp(-70 * (f.mu - f.mu_bed_min))
    assert np.allclose(S, Fl * St3 * f.dp_dz) and np.all(S <= 0)
    S, D = segregation_coefficients("rousseau", phi, f, cfg, p)
    c = 3 * (1 + 28 / 3 * phi)
    F0 = 6 * 0.049 * 2500 / (1.13 * 0.61 * 1500)
    St = f.gdot_tilde / (6 * c * np.abs(f.tau_tilde))
    assert np.allclose(S, F0 * c * f.p_tilde * St * f.dp_dz)
    assert np.allclose(D, phi * f.p_tilde * St / 0.61)
    S, D = segregation_coefficients("chassagne", phi, f, cfg.replace(r=2.0), p)
    assert np.allclose(S, -0.049 * size_ratio_factor(2.0, p) * f.I**0.85)
    assert np.allclose(D, 0.01 * f.I**0.85)
    # dD/dphi against a finite difference
    for name in CONTINUUM_CLOSURES:
        h = 1e-6
        d1 = segregation_coefficients(name, phi + h, f, cfg, p)[1]
        d0 = segregation_coefficients(name, phi - h, f, cfg, p)[1]
        assert np.allclose(diffusion_derivative(name, phi, f, cfg, p), (d1 - d0) / (2 * h))


def test_closure_names():
    with pytest.raises(ValueError, match="unknown continuum closure"):
        check_continuum_closure("nope")
    with pytest.raises(ValueError, match="no force form"):
        check_continuum_closure("chassagne", force_form=True)
    with pytest.raises(ValueError, match="must be > 0"):
        ContinuumParameters(D_0=0.0)


def test_the_configuration_holds_a_material():
    """d_l, d_s, rho_p, rho_f and phi_max live in one flume.material.Material; replace() reaches
    them by name, the size ratio sets d_s, and d_l alone keeps the ratio."""
    cfg = ContinuumConfig()
    assert isinstance(cfg.material, Material)
    assert cfg.replace(r=2.0).material.d_s_m == pytest.approx(3e-3)
    big = cfg.replace(d_l_m=12e-3)
    assert big.r == pytest.approx(1.5) and big.material.d_s_m == pytest.approx(8e-3)
    assert cfg.replace(phi_max=0.58).normal_pressure_gradient == pytest.approx(
        0.58 * (1 - 1000 / 2500) / math.sqrt(1 + 0.1**2)
    )
    with pytest.raises(ValueError, match="not both"):
        cfg.replace(r=2.0, d_s_m=3e-3)
