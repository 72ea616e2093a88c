"""Granular rheology of the bed: pressure, inertial number, mu(I) and granular viscosity.

All functions take and return SI quantities and broadcast over NumPy arrays.

References: thesis eq. II.8 / II.41 (granular pressure), III.11 (inertial number), IV.8 (mu(I), Jop
et al. 2005, coefficients of Maurin et al. 2016 for turbulent bedload), III.12 (viscosity).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "I_0_MAURIN",
    "MU_2_MAURIN",
    "MU_S_MAURIN",
    "friction_coefficient",
    "granular_pressure",
    "granular_viscosity",
    "inertial_number",
]

G = 9.81
#: mu(I) coefficients for turbulent bedload (Maurin et al. 2016), the thesis' defaults (IV.8)
MU_S_MAURIN = 0.35
MU_2_MAURIN = 0.97
I_0_MAURIN = 0.69


def granular_pressure(
    depth_m: ArrayLike, phi_max: float, rho_p: float, rho_f: float, g: float = G
) -> np.ndarray:
    """Hydrostatic granular pressure below the bed line, p = phi_max (rho_p - rho_f) g depth.

    Parameters
    ----------
    depth_m : array_like
        Depth below the bed line h_b - z [m]; negative depths (above the bed) give p = 0.
    phi_max : float
        Volume fraction of the bed [-].
    rho_p, rho_f : float
        Grain and fluid densities [kg/m^3].
    g : float
        Gravity [m/s^2].

    Returns
    -------
    ndarray
        Pressure [Pa].
    """
    depth = np.asarray(depth_m, dtype=float)
    return phi_max * (rho_p - rho_f) * g * np.clip(depth, 0.0, None)


def inertial_number(
    shear_rate_1_s: ArrayLike, pressure_pa: ArrayLike, d_m: float, rho_p: float
) -> np.ndarray:
    """Inertial number I = abs(gdot) d / sqrt(p / rho_p) (thesis III.11).

    Parameters
    ----------
    shear_rate_1_s : array_like
        Shear rate du/dz [1/s].
    pressure_pa : array_like
        Granular pressure [Pa]; where it is zero, I is NaN (undefined at the bed line and above).
    d_m : float
        Grain diameter [m] (d_s for the bed grains I_s, d_l for the intruder I_l).
    rho_p : float
        Grain density [kg/m^3].

    Returns
    -------
    ndarray
        Inertial number [-].
    """
    gdot = np.abs(np.asarray(shear_rate_1_s, dtype=float))
    p = np.asarray(pressure_pa, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = gdot * d_m / np.sqrt(p / rho_p)
    return np.where(p > 0, out, np.nan)


def friction_coefficient(
    inertial: ArrayLike,
    mu_s: float = MU_S_MAURIN,
    mu_2: float = MU_2_MAURIN,
    I_0: float = I_0_MAURIN,
) -> np.ndarray:
    """Friction coefficient mu(I) = mu_s + (mu_2 - mu_s) / (I_0 / I + 1) (thesis IV.8).

    Written as (mu_2 - mu_s) I / (I_0 + I) so that I = 0 gives mu_s without a division by zero.
    """
    i = np.asarray(inertial, dtype=float)
    return mu_s + (mu_2 - mu_s) * i / (I_0 + i)


def granular_viscosity(
    mu: ArrayLike, pressure_pa: ArrayLike, shear_rate_1_s: ArrayLike
) -> np.ndarray:
    """Granular viscosity eta = mu p / abs(gdot) [Pa s] (thesis III.12); NaN where gdot = 0."""
    gdot = np.abs(np.asarray(shear_rate_1_s, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.asarray(mu, dtype=float) * np.asarray(pressure_pa, dtype=float) / gdot
    return np.where(gdot > 0, out, np.nan)
