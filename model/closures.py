"""Closures of the intruder equations: lift function F_l and granular drag coefficient c.

Two closures are available by name (:data:`CLOSURES`):

``guillard``
    F_l(mu) = 1 - exp(-a (mu - mu_c)) with a = 70 and mu_c = mu_s (thesis II.17, Guillard et al.
    2016) and the drag coefficient c = 3 of Tripathi & Khakhar (2013) (II.13).
``rousseau``
    F_l = F_0 c p~ with F_0 = 6 S_r0 rho_p / (C_0 phi_max (rho_p - rho_f)) and c = 31 (thesis IV.9,
    III.24-III.27). C_0 = 1.13 as fitted on DEM (III.23), or, as IV.9 writes it, computed locally as
    C_0 = sqrt(p~) I_l^0.15 / mu (option ``C_0_mode="local"``).

Every constant lives in the frozen :class:`ModelParameters`; nothing is hidden in the code.
All functions broadcast over NumPy arrays and are dimensionless (pressure p~ = p / (rho_p g d_l)).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flume import rheology

__all__ = [
    "CLOSURES",
    "ModelParameters",
    "check_closure",
    "drag_coefficient",
    "lift_function",
    "lift_function_scalar",
]

#: closure names understood by :func:`model.predict`
CLOSURES = ("guillard", "rousseau")


def _param(default: Any, doc: str, unit: str = "1") -> Any:
    return field(default=default, metadata={"unit": unit, "doc": doc})


@dataclass(frozen=True)
class ModelParameters:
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

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def describe(cls) -> list[tuple[str, str, str, str]]:
        """(name, default, unit, doc) of every field, for --help texts."""
        return [
            (f.name, repr(f.default), f.metadata["unit"], f.metadata["doc"])
            for f in dataclasses.fields(cls)
        ]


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
