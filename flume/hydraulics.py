"""Flow numbers of an experiment: sidewall-corrected hydraulic radius, Re, Fr, Rouse, Shields.

The formulas are those of the thesis, section IV.4 and appendix C:

- mean water velocity ``U_w = Q_w / (h_w W)``, hydraulic radius ``R_h = h_w W / (2 h_w + W)``;
- Reynolds number ``Re = 4 U_w R_h / nu`` (IV.1) and Froude number ``Fr = U_w / sqrt(g h_w)`` (IV.2);
- Vanoni–Brooks sidewall correction (C.2–C.8): global Darcy–Weisbach coefficient
  ``f = 8 g R_h S / U_w^2``; smooth-wall coefficient from the Blasius law in the thesis' form
  ``f_w = 0.24 Re_w^-1/4`` with ``Re_w / Re = f_w / f`` (C.6), hence
  ``f_w = 0.24^(4/5) (Re / f)^-1/5`` (C.7, printed with the rounded constant 0.320); the Reynolds
  number in (C.7) is the global one of (IV.1), built on ``R_h``; the bed hydraulic radius is
  ``R_hb = (R_h / f) (f + 2 h_w / W (f - f_w))`` (C.8);
- shear velocity ``u_* = sqrt(g R_hb S)``, Shields number ``R_hb S / ((s - 1) d_s)`` (IV.5);
- settling velocity of Ferguson & Church (2004),
  ``w_s = R g d_s^2 / (C1 nu + sqrt(0.75 C2 R g d_s^3))`` with ``R = s - 1``, C1 = 18, C2 = 0.4
  (the thesis prints ``0.3 (s-1) g d_s^3``, which is 0.75 C2, but drops the square of d_s in the
  numerator: that form is not a velocity);
- Rouse number ``w_s / (kappa u_*)`` with kappa = 0.41 (IV.3).

Two facts about table IV.2 of the thesis (pinned in ``tests/test_hydraulics.py``; do not "fix" the
formulas to match them):

- its "Ro" column is ``w_s / u_*``, the Rouse number *without* kappa (``Rouse * 0.41`` here);
- in row Sh1W2r2.5, U_w, R_hb, Re, Fr and Ro correspond to a water depth of 4.5 mm while its
  Shields number (0.15) corresponds to the printed h_w = 4.8 mm: the table mixes averages over
  repetitions.

And one about table IV.3: the sigma(Sh) of rows Sh1W1, Sh1W2 and Sh2W2 follow from linear
propagation of sigma(h) (``shields_sigma``), but row Sh1W1r3.2 (sigma(h) = 0.2 mm, sigma(Sh) = 0.03)
does not: 0.2 mm gives 0.003.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from typing import Any

from flume.material import Material

__all__ = [
    "BLASIUS_COEFF",
    "BLASIUS_RE_RANGE",
    "FERGUSON_CHURCH_C1",
    "FERGUSON_CHURCH_C2",
    "KAPPA",
    "LAMINAR_RE",
    "FlowNumbers",
    "flow_numbers",
    "shields_sigma",
]

log = logging.getLogger(__name__)

#: Blasius smooth-wall law in the thesis' form f_w = BLASIUS_COEFF * Re_w**-0.25 (appendix C).
BLASIUS_COEFF = 0.24
#: Reynolds range over which the thesis quotes the Blasius law (commonly used up to 1e5).
BLASIUS_RE_RANGE = (4000.0, 10_000.0)
#: below this Reynolds number (IV.1) the flow is laminar.
LAMINAR_RE = 2000.0
#: Ferguson & Church (2004) constants for smooth spheres.
FERGUSON_CHURCH_C1 = 18.0
FERGUSON_CHURCH_C2 = 0.4
#: von Kármán constant.
KAPPA = 0.41
#: below this Rouse number (with kappa) part of the load may travel in suspension.
_ROUSE_BEDLOAD = 2.5


@dataclass(frozen=True)
class FlowNumbers:
    """Hydraulic and granular numbers of one experiment, all in SI.

    Attributes
    ----------
    U_w : float
        Mean water velocity Q_w / (h_w W) [m/s].
    R_h : float
        Hydraulic radius h_w W / (2 h_w + W) [m].
    f, f_w : float
        Global and smooth-sidewall Darcy–Weisbach coefficients [1].
    R_hb : float
        Bed hydraulic radius after the Vanoni–Brooks sidewall correction [m].
    Re : float
        Reynolds number 4 U_w R_h / nu (IV.1) [1].
    Fr : float
        Froude number U_w / sqrt(g h_w) (IV.2) [1].
    u_star : float
        Shear velocity sqrt(g R_hb S) [m/s].
    w_s : float
        Ferguson & Church settling velocity of the bed beads [m/s].
    Rouse : float
        w_s / (kappa u_star) (IV.3) [1]. Table IV.2's "Ro" column is ``Rouse * KAPPA``.
    Shields : float
        R_hb S / ((s - 1) d_s) (IV.5) [1].
    Shields_std : float or None
        Standard deviation of the Shields number propagated from that of h_w [1].
    warnings : list of str
        Validity notes (Blasius range, laminar flow, suspension).
    inputs : dict
        The inputs used, in SI.
    """

    U_w: float
    R_h: float
    f: float
    f_w: float
    R_hb: float
    Re: float
    Fr: float
    u_star: float
    w_s: float
    Rouse: float
    Shields: float
    Shields_std: float | None = None
    warnings: list[str] = field(default_factory=list)
    inputs: dict[str, float | None] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict of every field."""
        return dataclasses.asdict(self)


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
            raise ValueError(
                f"flow_numbers: {name} = {v!r}; expected a finite number > 0 (SI units; a depth "
                "or width <= 0 gives a non-positive hydraulic radius)"
            )


def _core(Q: float, h: float, W: float, S: float, d_s: float, rho_p, rho_f, nu, g) -> dict:
    """The formulas of IV.1–IV.5 and C.2–C.8 (no validation, no warnings)."""
    U = Q / (h * W)
    R_h = h * W / (2.0 * h + W)
    Re = 4.0 * U * R_h / nu
    Fr = U / math.sqrt(g * h)
    f = 8.0 * g * R_h * S / U**2
    # C.6 + Blasius: f_w = c (Re f_w / f)^-1/4  =>  f_w = c^(4/5) (Re / f)^-1/5   (C.7)
    f_w = BLASIUS_COEFF**0.8 * (Re / f) ** -0.2
    R_hb = R_h / f * (f + 2.0 * h / W * (f - f_w))
    R = rho_p / rho_f - 1.0
    shields = R_hb * S / (R * d_s)
    w_s = (
        R
        * g
        * d_s**2
        / (FERGUSON_CHURCH_C1 * nu + math.sqrt(0.75 * FERGUSON_CHURCH_C2 * R * g * d_s**3))
    )
    return {
        "U_w": U,
        "R_h": R_h,
        "f": f,
        "f_w": f_w,
        "R_hb": R_hb,
        "Re": Re,
        "Fr": Fr,
        "Shields": shields,
        "w_s": w_s,
    }


def shields_sigma(
    discharge_m3_s: float,
    water_depth_m: float,
    water_depth_std_m: float,
    width_m: float,
    slope: float,
    material: Material,
    *,
    g: float = 9.81,
) -> float:
    """Standard deviation of the Shields number from that of the water depth (table IV.3).

    Linear propagation, ``sigma(Sh) = |d Sh / d h_w| sigma(h_w)``, with the derivative taken by a
    central difference of the full chain (U_w, R_h, f, f_w, R_hb all depend on h_w).

    Parameters
    ----------
    discharge_m3_s, water_depth_m, width_m, slope, material, g
        As in :func:`flow_numbers` (of ``material``: d_s, rho_p, rho_f and nu enter).
    water_depth_std_m : float
        Standard deviation of the water depth [m], >= 0.

    Returns
    -------
    float
        sigma(Shields) [1].
    """
    if not math.isfinite(water_depth_std_m) or water_depth_std_m < 0:
        raise ValueError(
            f"shields_sigma: water_depth_std_m = {water_depth_std_m!r}; expected a finite number >= 0"
        )
    m = material
    args = (discharge_m3_s, width_m, slope, m.d_s_m, m.rho_p, m.rho_f, m.nu, g)
    dh = 1e-4 * water_depth_m

    def sh(h: float) -> float:
        Q, W, S, d, *rest = args
        return _core(Q, h, W, S, d, *rest)["Shields"]

    deriv = (sh(water_depth_m + dh) - sh(water_depth_m - dh)) / (2.0 * dh)
    return abs(deriv) * water_depth_std_m


def flow_numbers(
    discharge_m3_s: float,
    water_depth_m: float,
    width_m: float,
    slope: float,
    material: Material,
    *,
    g: float = 9.81,
    water_depth_std_m: float | None = None,
) -> FlowNumbers:
    """Hydraulic and granular numbers of a steady uniform flume flow (thesis IV.4, appendix C).

    Parameters
    ----------
    discharge_m3_s : float
        Water discharge Q_w [m^3/s].
    water_depth_m : float
        Water depth h_w above the bed line [m].
    width_m : float
        Flume width W [m].
    slope : float
        Bed slope S = tan(theta) [1].
    material : flume.material.Material
        Grains and fluid: the bed bead diameter d_s [m], the densities rho_p, rho_f [kg/m^3] and
        the kinematic viscosity nu [m^2/s] enter (``Material.from_experiment(exp)``).
    g : float
        Gravity [m/s^2].
    water_depth_std_m : float, optional
        Standard deviation of h_w [m]; when given, ``Shields_std`` is propagated from it.

    Returns
    -------
    FlowNumbers
        The numbers; ``warnings`` lists where the formulas are used outside their validity range
        (the values are still computed).

    Raises
    ------
    ValueError
        If an input is not a positive finite number, or the sidewall correction gives a
        non-positive bed hydraulic radius (depth too large for the discharge: the smooth-wall
        friction exceeds the global one). :class:`~flume.material.Material` itself checks that the
        grains are denser than the fluid.

    Examples
    --------
    Row Sh1W1 of table IV.2 (Q_w = 0.075 L/s, h_w = 11 mm, W = 15 mm, S = 0.1, d_s = 5 mm; d_l
    does not enter):

    >>> m = Material(d_s_m=5e-3, d_l_m=12.7e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)
    >>> n = flow_numbers(0.075e-3, 11e-3, 15e-3, 0.10, m)
    >>> round(n.U_w, 2), round(n.R_hb * 1e3, 1), round(n.Re), round(n.Fr, 2), round(n.Shields, 2)
    (0.45, 9.6, 8108, 1.38, 0.13)
    """
    if not isinstance(material, Material):
        raise TypeError(
            f"flow_numbers: material = {material!r}; expected a flume.material.Material"
        )
    _check_positive(
        discharge_m3_s=discharge_m3_s,
        water_depth_m=water_depth_m,
        width_m=width_m,
        slope=slope,
        g=g,
    )
    d_s_m, rho_p, rho_f, nu = material.d_s_m, material.rho_p, material.rho_f, material.nu
    c = _core(discharge_m3_s, water_depth_m, width_m, slope, d_s_m, rho_p, rho_f, nu, g)
    if c["R_hb"] <= 0:
        raise ValueError(
            f"flow_numbers: water depth {water_depth_m * 1e3:.3g} mm with discharge "
            f"{discharge_m3_s * 1e3:.3g} L/s and width {width_m * 1e3:.3g} mm gives a bed hydraulic "
            f"radius R_hb = {c['R_hb'] * 1e3:.3g} mm <= 0 (f = {c['f']:.3g} < smooth-wall f_w = "
            f"{c['f_w']:.3g}); the depth is too small for this discharge (velocity "
            f"{c['U_w']:.3g} m/s); check h_w (lines.json or --water-depth-mm) and Q_w"
        )
    u_star = math.sqrt(g * c["R_hb"] * slope)
    rouse = c["w_s"] / (KAPPA * u_star)
    notes = []
    Re = c["Re"]
    lo, hi = BLASIUS_RE_RANGE
    if Re < LAMINAR_RE:
        notes.append(
            f"Re = {Re:.0f} < {LAMINAR_RE:.0f}: laminar flow; the turbulent Blasius smooth-wall law "
            "and the sidewall correction do not apply, R_hb and Shields are indicative only"
        )
    elif not lo < Re < hi:
        notes.append(
            f"Re = {Re:.0f} outside {lo:.0f} < Re < {hi:.0f}, the range over which the thesis quotes "
            "the Blasius smooth-wall law (C.7); it is commonly used up to 1e5"
        )
    if rouse < _ROUSE_BEDLOAD:
        notes.append(f"Rouse = {rouse:.2f} < {_ROUSE_BEDLOAD}: part of the load may be suspended")
    for n in notes:
        log.warning("flow_numbers: %s", n)
    std = None
    if water_depth_std_m is not None:
        std = shields_sigma(
            discharge_m3_s,
            water_depth_m,
            water_depth_std_m,
            width_m,
            slope,
            material,
            g=g,
        )
    inputs = {
        "discharge_m3_s": discharge_m3_s,
        "water_depth_m": water_depth_m,
        "water_depth_std_m": water_depth_std_m,
        "width_m": width_m,
        "slope": slope,
        "d_s_m": d_s_m,
        "rho_p": rho_p,
        "rho_f": rho_f,
        "nu": nu,
        "g": g,
    }
    return FlowNumbers(
        U_w=c["U_w"],
        R_h=c["R_h"],
        f=c["f"],
        f_w=c["f_w"],
        R_hb=c["R_hb"],
        Re=Re,
        Fr=c["Fr"],
        u_star=u_star,
        w_s=c["w_s"],
        Rouse=rouse,
        Shields=c["Shields"],
        Shields_std=std,
        warnings=notes,
        inputs=inputs,
    )
