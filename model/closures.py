"""Closures of the intruder equations: lift function F_l and granular drag coefficient c.

Two closures are available by name (:data:`CLOSURES`):

``guillard``
    F_l(mu) = 1 - exp(-a (mu - mu_c)) with a = 70 and mu_c = mu_s (thesis II.17, Guillard et al.
    2016) and the drag coefficient c = 3 of Tripathi & Khakhar (2013) (II.13).
``rousseau``
    F_l = F_0 c p~ with F_0 = 6 S_r0 rho_p / (C_0 phi_max (rho_p - rho_f)) and c = 31 (thesis IV.9,
    III.24-III.27). C_0 = 1.13 as fitted on DEM (III.23), or, as IV.9 writes it, computed locally as
    C_0 = sqrt(p~) I_l^0.15 / mu (option ``C_0_mode="local"``).

The continuum closures of the advection-diffusion and multi-phase models (``constant``,
``guillard``, ``rousseau``, ``chassagne``; :data:`CONTINUUM_CLOSURES`,
:func:`segregation_coefficients`, constants in :class:`ContinuumParameters`) live in their own
section at the end of this module.

Every constant lives in the frozen :class:`ModelParameters`; nothing is hidden in the code.
All functions broadcast over NumPy arrays and are dimensionless (pressure p~ = p / (rho_p g d_l)).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flume import rheology

__all__ = [
    "CLOSURES",
    "CONTINUUM_CLOSURES",
    "CONTINUUM_FORCE_CLOSURES",
    "ContinuumParameters",
    "DocumentedFields",
    "ModelParameters",
    "check_closure",
    "check_continuum_closure",
    "diffusion_derivative",
    "drag_coefficient",
    "drag_coefficient_continuum",
    "lift_function",
    "lift_function_continuum",
    "lift_function_scalar",
    "segregation_coefficients",
    "size_ratio_factor",
    "stokes_number",
]

#: closure names understood by :func:`model.predict`
CLOSURES = ("guillard", "rousseau")


def _param(default: Any, doc: str, unit: str = "1") -> Any:
    return field(default=default, metadata={"unit": unit, "doc": doc})


class DocumentedFields:
    """Mixin of the frozen settings dataclasses (intruder and continuum): ``to_dict`` and ``describe``.

    Fields carry ``metadata={"unit": ..., "doc": ...}`` (see ``_param``); ``describe`` lists the
    fields with a plain default (not those built by a default factory).
    """

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def describe(cls) -> list[tuple[str, str, str, str]]:
        """(name, default, unit, doc) of every plain field, for --help texts and docs."""
        return [
            (f.name, repr(f.default), f.metadata["unit"], f.metadata["doc"])
            for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING
        ]


@dataclass(frozen=True)
class ModelParameters(DocumentedFields):
    """Constants of the rheology and of the closures (all overridable, all documented).

    Defaults are the values the thesis uses (IV.8: Maurin et al. 2016; II.17: Guillard et al. 2016;
    II.13: Tripathi & Khakhar 2013; III.23-III.27 and IV.9: the DEM-fitted closure).
    """

    mu_s: float = _param(rheology.MU_S_MAURIN, "static friction coefficient of mu(I) (IV.8)")
    mu_2: float = _param(rheology.MU_2_MAURIN, "limiting friction coefficient of mu(I) (IV.8)")
    I_0: float = _param(rheology.I_0_MAURIN, "inertial-number scale of mu(I) (IV.8)")
    g: float = _param(rheology.G, "gravity", "m/s^2")
    c_guillard: float = _param(3.0, "granular drag coefficient c of `guillard` (II.13)")
    guillard_rate: float = _param(70.0, "rate a in F_l = 1 - exp(-a (mu - mu_c)) (II.17)")
    mu_c: float | None = _param(None, "mu_c of `guillard`'s F_l; None means mu_s (II.17)")
    c_rousseau: float = _param(31.0, "granular drag coefficient c of `rousseau` (III.24)")
    S_r0: float = _param(0.005, "advection prefactor S_r0 of `rousseau` (IV.9, III.26)")
    C_0: float = _param(1.13, "constant C_0 = sqrt(p~) I^0.15 / mu of `rousseau` (III.23)")
    C_0_mode: str = _param("constant", "`constant` (C_0 above) or `local` (computed, IV.9)")
    C_0_exponent: float = _param(0.15, "exponent of I_l in the local C_0 (1 - 0.85, III.18)")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float | int) and not isinstance(v, bool) and not np.isfinite(v):
                raise ValueError(f"ModelParameters.{f.name} = {v!r} is not a finite number")
        if self.C_0_mode not in ("constant", "local"):
            raise ValueError(
                f"ModelParameters.C_0_mode = {self.C_0_mode!r}; expected 'constant' or 'local'"
            )
        for name in ("c_guillard", "c_rousseau", "S_r0", "C_0", "I_0", "g"):
            if getattr(self, name) <= 0:
                raise ValueError(f"ModelParameters.{name} = {getattr(self, name)!r} must be > 0")
        if not self.mu_2 > self.mu_s:
            raise ValueError(f"ModelParameters: mu_2 = {self.mu_2} must exceed mu_s = {self.mu_s}")

    @property
    def mu_c_value(self) -> float:
        """mu_c of the `guillard` lift function (mu_s unless set)."""
        return self.mu_s if self.mu_c is None else float(self.mu_c)


def check_closure(name: str) -> str:
    """Return ``name`` if it is a known closure, else raise a ValueError listing the known ones."""
    if name not in CLOSURES:
        raise ValueError(f"unknown closure {name!r}; expected one of {', '.join(CLOSURES)}")
    return name


def drag_coefficient(closure: str, params: ModelParameters) -> float:
    """Granular drag coefficient c of the closure (II.13 / III.24) [-]."""
    check_closure(closure)
    return params.c_guillard if closure == "guillard" else params.c_rousseau


def lift_function(
    closure: str,
    params: ModelParameters,
    *,
    mu: np.ndarray,
    p_nd: np.ndarray,
    I_l: np.ndarray,
    G: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """F_l and its logarithmic sensitivities to mu, p~ and I_l.

    Parameters
    ----------
    closure : str
        ``guillard`` or ``rousseau``.
    params : ModelParameters
        Constants.
    mu, p_nd, I_l : ndarray
        Friction coefficient [-], dimensionless pressure p / (rho_p g d_l) [-], inertial number of
        the intruder I_l = gdot d_l / sqrt(p / rho_p) [-].
    G : float
        phi_max (rho_p - rho_f) / rho_p = -dp~/dz~, the dimensionless pressure gradient [-].

    Returns
    -------
    F_l, dF_dmu, dlnF_rest : ndarray
        F_l [-]; dF_l/dmu (at fixed p~, I_l); and d ln F_l / d ln p~ and d ln F_l / d ln I_l packed
        as ``(dlnF_dlnp, dlnF_dlnI)`` in the third item. They give the analytic Jacobian.
    """
    check_closure(closure)
    mu = np.asarray(mu, dtype=float)
    if closure == "guillard":
        e = np.exp(-params.guillard_rate * (mu - params.mu_c_value))
        zero = np.zeros_like(mu)
        return 1.0 - e, params.guillard_rate * e, (zero, zero)
    c = params.c_rousseau
    if params.C_0_mode == "constant":
        # F_0 = 6 S_r0 rho_p / (C_0 phi_max (rho_p - rho_f)) = 6 S_r0 / (C_0 G)
        F = 6.0 * params.S_r0 / (params.C_0 * G) * c * np.asarray(p_nd, dtype=float)
        return F, np.zeros_like(mu), (np.ones_like(mu), np.zeros_like(mu))
    # IV.9 as written: C_0 = sqrt(p~) I_l^0.15 / mu, so F_l = 6 S_r0 c sqrt(p~) mu I_l^-0.15 / G
    a = params.C_0_exponent
    F = 6.0 * params.S_r0 * c / G * np.sqrt(p_nd) * mu * np.asarray(I_l, dtype=float) ** (-a)
    return F, F / mu, (np.full_like(mu, 0.5), np.full_like(mu, -a))


def lift_function_scalar(
    closure: str, params: ModelParameters, mu: float, p_nd: float, I_l: float, G: float
) -> tuple[float, float, float, float]:
    """Scalar twin of :func:`lift_function` (F_l, dF_l/dmu, dlnF_l/dln p~, dlnF_l/dln I_l).

    Written with :mod:`math` because the implicit solver calls it thousands of times on single
    numbers, where NumPy's per-call overhead would dominate; tests check it against the array
    version.
    """
    if closure == "guillard":
        e = math.exp(-params.guillard_rate * (mu - params.mu_c_value))
        return 1.0 - e, params.guillard_rate * e, 0.0, 0.0
    c = params.c_rousseau
    if params.C_0_mode == "constant":
        return 6.0 * params.S_r0 / (params.C_0 * G) * c * p_nd, 0.0, 1.0, 0.0
    a = params.C_0_exponent
    F = 6.0 * params.S_r0 * c / G * math.sqrt(p_nd) * mu * I_l ** (-a)
    return F, F / mu, 0.5, -a


# ==================================================================================================
# Continuum closures (thesis II.3, III.4). Owned by the continuum models
# (model/continuum/). They reuse the intruder's lift function and drag coefficient above
# (lift_function, drag_coefficient): the same particle-scale forces, volume-averaged (II.40).
# ==================================================================================================
#
# The advection-diffusion model II.71, d phi/dt + d(S_r phi (1 - phi))/dz = d(D d phi/dz)/dz, with
# phi = phi^s the small grains' fraction of the solid volume, takes its coefficients from the same
# particle-scale forces as the intruder: the lift function F_l and the granular drag coefficient c
# enter through the granular Stokes number St^p = I / (6 c mu sqrt(p~)) (III.15) in
#
#     S_r = F_l St^p dp~/dz~          D = phi p~ St^p / Phi            (II.72)
#
# Everything is dimensionless (II.67): lengths in d_l, times in sqrt(d_l/g), pressures and stresses
# in rho_p g d_l. The closures by name (CONTINUUM_CLOSURES):
#
# ``guillard``   F_l(mu) = 1 - exp(-70 (mu - mu_c)) (II.17), c = 3 (II.13). mu_c: see below.
# ``constant``   F_l = F_l_constant (default 1), c = 3 (III.4.1).
# ``rousseau``   c(phi) = 3 (1 + 28/3 phi) (III.25), F_l = F_0 f_n(r) c(phi) p~ (III.27-III.28),
#                F_0 = 6 S_r0 rho_p / (C_0 Phi (rho_p - rho_f)), S_r0 = 0.049, C_0 = 1.13.
# ``chassagne``  S_r = -S_r0 f_n(r) I^0.85, D = D_0 I^0.85, S_r0 = 0.049, D_0 = 0.01 (III.4, III.6);
#                no force form (the multi-phase model cannot use it).
#
# f(r) = 0.45 (exp((r - 1)/1.59) - 1) is Chassagne et al.'s (2020b) fit of the size-ratio
# dependence of S_r. S_r0 = 0.049 was fitted at r = 1.5, so the closures use the NORMALISED factor
# f_n(r) = f(r) / f(1.5): f_n(1.5) = 1 keeps S_r0 as fitted, and f_n scales it to other ratios
# (f_n(1.25) = 0.461, f_n(2) = 2.370, f_n(2.25) = 3.234). Set ``r_ref`` to change the reference.
#
# mu_c of ``guillard``: the DEM fits of III.1 give mu = |tau~|/p~ from 0.45 at z~ = 8.5 down to
# 0.250 at the bottom (z~ = 0), everywhere below mu_s = 0.35 for z~ < 7.4. With mu_c = mu_s, F_l
# would be strongly negative (-1000 at z~ = 5) and push the small grains UP, which contradicts
# III.4.1 (F_l(mu) "almost superimposed" with F_l = 1). II.15 defines mu_c as the friction of the
# bed at rest; the most static point of the DEM bed is its bottom, so by default (mu_c = None) mu_c
# is the minimum of mu over the bed, which for the DEM fits is mu(z~ = 0) = 0.2499. Then
# F_l in [0, 1): 0.92 at z~ = 5, 1.00 above z~ = 6.5, hence close to F_l = 1 where the layer travels.
# Set ``mu_c`` to impose another value; F_l is not clipped (mu < mu_c gives F_l < 0, upward drift).

#: closure names of the continuum models (advection-diffusion; multiphase takes the first three)
CONTINUUM_CLOSURES = ("guillard", "constant", "rousseau", "chassagne")
#: closures that are forces (F_l, c) and so also serve the multi-phase model
CONTINUUM_FORCE_CLOSURES = ("guillard", "constant", "rousseau")


@dataclass(frozen=True)
class ContinuumParameters(DocumentedFields):
    """Constants of the continuum closures (every one overridable and documented).

    Defaults: II.13, II.17 (Tripathi & Khakhar 2013; Guillard et al. 2016), III.4.1, III.4, III.6
    (Chassagne et al. 2020b), III.23-III.28. See the section comment of :mod:`model.closures`.
    """

    c_guillard: float = _param(3.0, "granular drag coefficient c of guillard and constant (II.13)")
    guillard_rate: float = _param(70.0, "rate a in F_l = 1 - exp(-a (mu - mu_c)) (II.17)")
    mu_c: float | None = _param(
        None, "mu_c of guillard's F_l; None: the minimum of mu over the bed (0.2499 for III.1)"
    )
    F_l_constant: float = _param(1.0, "F_l of the constant closure (III.4.1)")
    c_rousseau_0: float = _param(3.0, "c(phi) = c0 (1 + k phi) of rousseau: c0 (III.25)")
    c_rousseau_slope: float = _param(28.0 / 3.0, "c(phi) = c0 (1 + k phi) of rousseau: k (III.25)")
    S_r0: float = _param(0.049, "advection prefactor S_r0 of rousseau and chassagne (III.4)")
    C_0: float = _param(1.13, "C_0 = sqrt(p~) I / (mu I^0.85) of rousseau's F_0 (III.23)")
    D_0: float = _param(0.01, "diffusion prefactor D_0 of chassagne (III.6)")
    I_exponent: float = _param(0.85, "exponent of I in chassagne's S_r and D (III.4, III.6)")
    f_r_amplitude: float = _param(0.45, "f(r) = A (exp((r - 1)/s) - 1): A (III.4.4)")
    f_r_scale: float = _param(1.59, "f(r) = A (exp((r - 1)/s) - 1): s (III.4.4)")
    r_ref: float = _param(1.5, "size ratio where S_r0 was fitted; f is used as f(r)/f(r_ref)")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if not isinstance(v, float | int) or isinstance(v, bool) or not np.isfinite(v):
                raise ValueError(f"ContinuumParameters.{f.name} = {v!r} is not a finite number")
        positive = ("c_guillard", "c_rousseau_0", "S_r0", "C_0", "D_0", "f_r_amplitude")
        for name in (*positive, "f_r_scale", "I_exponent"):
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"ContinuumParameters.{name} = {getattr(self, name)!r} must be > 0"
                )
        if self.c_rousseau_slope < 0:
            raise ValueError(
                f"ContinuumParameters.c_rousseau_slope = {self.c_rousseau_slope!r} must be >= 0"
            )
        if not self.r_ref > 1:
            raise ValueError(f"ContinuumParameters.r_ref = {self.r_ref!r} must be > 1")


def check_continuum_closure(name: str, *, force_form: bool = False) -> str:
    """Return ``name`` if it is a continuum closure (with a force form if asked), else raise."""
    known = CONTINUUM_FORCE_CLOSURES if force_form else CONTINUUM_CLOSURES
    if name == "chassagne" and force_form:
        raise ValueError(
            "closure 'chassagne' prescribes S_r and D directly (III.4, III.6) and has no force form "
            f"(F_l, c); the multi-phase model needs one of {', '.join(known)}"
        )
    if name not in known:
        raise ValueError(f"unknown continuum closure {name!r}; expected one of {', '.join(known)}")
    return name


def size_ratio_factor(r: float | np.ndarray, params: ContinuumParameters) -> np.ndarray:
    """f(r)/f(r_ref) with f(r) = 0.45 (exp((r - 1)/1.59) - 1) (III.4.4); 1 at r = r_ref [-]."""
    r = np.asarray(r, dtype=float)
    if np.any(r <= 1):
        raise ValueError(f"size ratio r = d_l/d_s must be > 1, got {r}")

    def f(x):
        return params.f_r_amplitude * np.expm1((x - 1.0) / params.f_r_scale)

    return f(r) / f(params.r_ref)


def drag_coefficient_continuum(
    closure: str, phi: np.ndarray, params: ContinuumParameters
) -> np.ndarray:
    """Granular drag coefficient c [-]: 3 (II.13) or c(phi) = 3 (1 + 28/3 phi) for rousseau."""
    check_continuum_closure(closure, force_form=True)
    phi = np.asarray(phi, dtype=float)
    if closure == "rousseau":
        return params.c_rousseau_0 * (1.0 + params.c_rousseau_slope * phi)
    # the intruder's Tripathi & Khakhar drag coefficient (II.13), for one grain as for many
    return np.full_like(phi, drag_coefficient("guillard", _intruder_parameters(params, None)))


@functools.lru_cache(maxsize=64)
def _intruder_parameters(params: ContinuumParameters, mu_c: float | None) -> ModelParameters:
    """The intruder closures' constants that the continuum closures share (cached: the solver
    evaluates the closures thousands of times with the same constants)."""
    return ModelParameters(
        c_guillard=params.c_guillard,
        guillard_rate=params.guillard_rate,
        mu_c=mu_c,
        S_r0=params.S_r0,
        C_0=params.C_0,
        C_0_mode="constant",
        c_rousseau=1.0,  # the continuum's c(phi) multiplies below (III.25)
    )


def lift_function_continuum(
    closure: str,
    *,
    phi: np.ndarray,
    mu: np.ndarray,
    p_tilde: np.ndarray,
    r: float,
    phi_max: float,
    density_ratio: float,
    params: ContinuumParameters,
    mu_c: float | None = None,
) -> np.ndarray:
    """Lift function F_l [-] of the force closures.

    Parameters
    ----------
    closure : {"guillard", "constant", "rousseau"}
    phi : ndarray
        Small-grain fraction phi^s of the solids [-] (used by rousseau).
    mu, p_tilde : ndarray
        Friction coefficient |tau~|/p~ [-] and dimensionless pressure p~ = p/(rho_p g d_l) [-].
    r : float
        Size ratio d_l/d_s [-] (rousseau, through f(r)/f(r_ref)).
    phi_max : float
        Total solid volume fraction Phi_max of the bed [-].
    density_ratio : float
        rho_f / rho_p [-].
    params : ContinuumParameters
    mu_c : float, optional
        guillard's mu_c when ``params.mu_c`` is None (the minimum of mu over the bed).
    """
    check_continuum_closure(closure, force_form=True)
    mu = np.asarray(mu, dtype=float)
    if closure == "constant":
        return np.full_like(mu, params.F_l_constant)
    p_tilde = np.asarray(p_tilde, dtype=float)
    # The upscaling chain (II.39-II.40): the ensemble's lift is the intruder's lift function of
    # the section above, evaluated with the bed's local mu and p~.
    if closure == "guillard":
        mc = params.mu_c if params.mu_c is not None else mu_c
        if mc is None:
            raise ValueError("guillard: mu_c is not set and no bed minimum of mu was given")
        intruder = _intruder_parameters(params, float(mc))
        return lift_function("guillard", intruder, mu=mu, p_nd=p_tilde, I_l=mu, G=1.0)[0]
    # rousseau: the intruder's F_l = F_0 c p~ with F_0 = 6 S_r0 rho_p / (C_0 Phi (rho_p - rho_f))
    # (III.27, IV.9), its constant c replaced by c(phi) (III.25) and scaled by f(r)/f(r_ref) (III.28)
    G = phi_max * (1.0 - density_ratio)
    intruder = _intruder_parameters(params, None)
    F_0_p = lift_function("rousseau", intruder, mu=mu, p_nd=p_tilde, I_l=mu, G=G)[0]
    c = drag_coefficient_continuum("rousseau", phi, params)
    return F_0_p * size_ratio_factor(r, params) * c


def stokes_number(
    I: np.ndarray,  # noqa: E741 (the thesis' inertial number)
    mu: np.ndarray,
    p_tilde: np.ndarray,
    c: np.ndarray | float,
) -> np.ndarray:
    """Granular Stokes number St^p = I / (6 c mu sqrt(p~)) (III.15) [-] (= gdot~ / (6 c |tau~|))."""
    return np.asarray(I, dtype=float) / (6.0 * c * np.asarray(mu) * np.sqrt(p_tilde))


def segregation_coefficients(
    closure: str, phi: np.ndarray, fields: Any, config: Any, params: ContinuumParameters
) -> tuple[np.ndarray, np.ndarray]:
    """Advection coefficient S_r and diffusion coefficient D of II.71 [-], pointwise.

    Parameters
    ----------
    closure : str
        One of :data:`CONTINUUM_CLOSURES`.
    phi : ndarray
        phi^s at the points of ``fields`` (the solver passes face values) [-].
    fields : object
        Bed fields at the same points, with attributes ``p_tilde``, ``dp_dz`` (dp~/dz~), ``mu``,
        ``I`` and ``mu_bed_min`` (see :class:`model.continuum.setup.FieldsAt`).
    config : object
        With attributes ``r``, ``material.phi_max`` and ``density_ratio`` (rho_f/rho_p), e.g.
        :class:`model.continuum.setup.ContinuumConfig`.
    params : ContinuumParameters

    Returns
    -------
    S_r, D : ndarray
        S_r < 0 drives the small grains down; D >= 0 for phi >= 0. Units of d_l sqrt(g d_l)
        (D) and sqrt(g d_l) (S_r).
    """
    check_continuum_closure(closure)
    phi = np.asarray(phi, dtype=float)
    if closure == "chassagne":
        Ie = np.asarray(fields.I, dtype=float) ** params.I_exponent
        S_r = -params.S_r0 * size_ratio_factor(config.r, params) * Ie
        return S_r * np.ones_like(phi), params.D_0 * Ie * np.ones_like(phi)
    c = drag_coefficient_continuum(closure, phi, params)
    St = stokes_number(fields.I, fields.mu, fields.p_tilde, c)
    F_l = lift_function_continuum(
        closure,
        phi=phi,
        mu=fields.mu,
        p_tilde=fields.p_tilde,
        r=config.r,
        phi_max=config.material.phi_max,
        density_ratio=config.density_ratio,
        params=params,
        mu_c=getattr(fields, "mu_bed_min", None),
    )
    S_r = F_l * St * fields.dp_dz
    D = phi * fields.p_tilde * St / config.material.phi_max
    return S_r, D


def diffusion_derivative(
    closure: str, phi: np.ndarray, fields: Any, config: Any, params: ContinuumParameters
) -> np.ndarray:
    """dD/dphi [-] at fixed position (for the implicit solver's Jacobian)."""
    check_continuum_closure(closure)
    phi = np.asarray(phi, dtype=float)
    if closure == "chassagne":
        return np.zeros_like(phi)
    # D = phi p St(c) / Phi with St proportional to 1/c: D = A phi / c(phi)
    A = (
        fields.p_tilde
        * stokes_number(fields.I, fields.mu, fields.p_tilde, 1.0)
        / config.material.phi_max
    )
    if closure == "rousseau":
        c0, k = params.c_rousseau_0, params.c_rousseau_slope
        return A / (c0 * (1.0 + k * phi) ** 2)
    return A / params.c_guillard * np.ones_like(phi)
