"""flow_numbers against tables IV.1–IV.3 of the thesis, and its error and warning paths."""

from __future__ import annotations

import dataclasses
import math

import pytest

from flume.hydraulics import KAPPA, FlowNumbers, flow_numbers, shields_sigma
from flume.material import Material

W = 15e-3
S = 0.10

# Table IV.1 inputs (Q_w [L/s], d_s [mm]) and table IV.2 outputs with the printed digits:
# h_w [mm], R_hb [mm], U_w [m/s], Sh, Re, Fr, Ro
TABLE_IV2 = {
    "Sh1W1": dict(Q=0.075, d_s=5.0, h=11.0, R_hb=9.6, U=0.45, Sh=0.13, Re=8108, Fr=1.38, Ro=5.0),
    "Sh1W1r3.2": dict(Q=0.054, d_s=4.0, h=9.5, R_hb=8.5, U=0.38, Sh=0.14, Re=6353, Fr=1.24, Ro=4.7),
    "Sh2W2": dict(Q=0.065, d_s=2.0, h=8.9, R_hb=7.6, U=0.49, Sh=0.25, Re=7927, Fr=1.65, Ro=3.3),
}


def _glass(d_s_m: float) -> Material:
    """Glass beads in water (tables IV.1, IV.3); d_l does not enter the flow numbers."""
    return Material(d_s_m=d_s_m, d_l_m=2.5 * d_s_m, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)


def _numbers(Q_l_s, h_mm, d_s_mm, **kw) -> FlowNumbers:
    return flow_numbers(Q_l_s * 1e-3, h_mm * 1e-3, W, S, _glass(d_s_mm * 1e-3), **kw)


@pytest.mark.parametrize("row", sorted(TABLE_IV2))
def test_table_iv2_rows(row):
    t = TABLE_IV2[row]
    n = _numbers(t["Q"], t["h"], t["d_s"])
    assert round(n.U_w, 2) == t["U"]
    assert round(n.R_hb * 1e3, 1) == t["R_hb"]
    assert round(n.Re) == t["Re"]
    assert round(n.Fr, 2) == t["Fr"]
    assert round(n.Shields, 2) == t["Sh"]


@pytest.mark.parametrize("row", sorted(TABLE_IV2))
def test_table_ro_column_is_rouse_without_kappa(row):
    """Table IV.2's "Ro" is w_s / u_*; the Rouse number of (IV.3) has kappa and is 1/0.41 larger."""
    t = TABLE_IV2[row]
    n = _numbers(t["Q"], t["h"], t["d_s"])
    assert round(n.w_s / n.u_star, 1) == t["Ro"]
    assert math.isclose(n.Rouse * KAPPA, n.w_s / n.u_star)
    assert round(n.Rouse, 1) != t["Ro"]


def test_table_row_sh1w2_mixes_two_depths():
    """Row Sh1W2r2.5 (Q_w 0.023 L/s, d_s 2 mm, printed h_w 4.8 mm): U_w 0.34, R_hb 4.1, Re 3833,
    Fr 1.62, Ro 4.5 all belong to h_w = 4.5 mm, while Sh 0.15 belongs to the printed 4.8 mm."""
    at45 = _numbers(0.023, 4.5, 2.0)
    assert round(at45.U_w, 2) == 0.34
    assert round(at45.R_hb * 1e3, 1) == 4.1
    assert round(at45.Re) == 3833
    assert round(at45.Fr, 2) == 1.62
    assert round(at45.w_s / at45.u_star, 1) == 4.5
    assert round(at45.Shields, 2) != 0.15
    at48 = _numbers(0.023, 4.8, 2.0)
    assert round(at48.Shields, 2) == 0.15
    assert round(at48.Re) != 3833 and round(at48.Fr, 2) != 1.62


def test_blasius_uses_global_reynolds_on_hydraulic_radius():
    """(C.7) with Re of (IV.1) built on R_h; f_w obeys Blasius on Re_w = Re f_w / f (C.6)."""
    n = _numbers(0.075, 11.0, 5.0)
    Re_w = n.Re * n.f_w / n.f
    assert math.isclose(n.f_w, 0.24 * Re_w**-0.25, rel_tol=1e-12)
    # (C.3): the slope is recovered from f, U and R_h
    assert math.isclose(n.f * n.U_w**2 / (8 * n.R_h * 9.81), S, rel_tol=1e-12)
    assert math.isclose(n.u_star, math.sqrt(9.81 * n.R_hb * S))


def test_ferguson_church_settling_velocity():
    d, R, nu, g = 2e-3, 1.5, 1e-6, 9.81
    n = _numbers(0.065, 8.9, 2.0)
    expected = R * g * d**2 / (18 * nu + math.sqrt(0.75 * 0.4 * R * g * d**3))
    assert math.isclose(n.w_s, expected)
    # Stokes limit for a tiny grain: w_s -> R g d^2 / (18 nu)
    tiny = flow_numbers(0.065e-3, 8.9e-3, W, S, _glass(1e-6))
    assert math.isclose(tiny.w_s, R * g * 1e-12 / (18 * nu), rel_tol=1e-2)


@pytest.mark.parametrize(
    ("Q", "h", "d_s", "sigma_h", "sigma_sh"),
    [(0.075, 11.0, 5.0, 1.3, 0.02), (0.023, 4.8, 2.0, 0.5, 0.02), (0.065, 8.9, 2.0, 0.3, 0.01)],
)
def test_table_iv3_shields_sigma(Q, h, d_s, sigma_h, sigma_sh):
    s = shields_sigma(Q * 1e-3, h * 1e-3, sigma_h * 1e-3, W, S, _glass(d_s * 1e-3))
    assert round(s, 2) == sigma_sh
    n = _numbers(Q, h, d_s, water_depth_std_m=sigma_h * 1e-3)
    assert n.Shields_std == pytest.approx(s)


def test_table_iv3_row_sh1w1r32_is_not_linear_propagation():
    """Table IV.3 prints sigma(h) = 0.2 mm and sigma(Sh) = 0.03 for Sh1W1r3.2: 0.2 mm gives 0.003."""
    s = shields_sigma(0.054e-3, 9.5e-3, 0.2e-3, W, S, _glass(4e-3))
    assert round(s, 3) == 0.003


def test_warnings_reynolds_ranges():
    assert _numbers(0.075, 11.0, 5.0).warnings == []
    low = _numbers(0.023, 4.5, 2.0)  # Re 3833, the thesis' Sh1W2r2.5 case
    assert any("4000" in w for w in low.warnings)
    laminar = _numbers(0.005, 4.0, 2.0)
    assert laminar.Re < 2000
    assert any("laminar" in w for w in laminar.warnings)


def test_errors_name_the_bad_input():
    with pytest.raises(ValueError, match=r"water_depth_m = -0\.01"):
        flow_numbers(0.075e-3, -0.01, W, S, _glass(5e-3))
    with pytest.raises(ValueError, match="discharge_m3_s"):
        flow_numbers(float("nan"), 0.01, W, S, _glass(5e-3))
    with pytest.raises(ValueError, match="rho_p"):
        dataclasses.replace(_glass(5e-3), rho_p=900.0)
    with pytest.raises(TypeError, match="Material"):
        flow_numbers(0.075e-3, 0.011, W, S, 5e-3)
    # a depth far too small for the discharge (5 m/s): smooth-wall friction exceeds the global one
    with pytest.raises(ValueError, match=r"bed hydraulic radius R_hb = -2.73 mm <= 0"):
        flow_numbers(0.075e-3, 1e-3, W, S, _glass(5e-3))


def test_to_dict_is_json_ready():
    import json

    d = _numbers(0.075, 11.0, 5.0, water_depth_std_m=1.3e-3).to_dict()
    names = {f.name for f in dataclasses.fields(FlowNumbers)}
    assert names <= set(d)
    json.dumps(d)
    assert d["inputs"]["water_depth_m"] == 11e-3
