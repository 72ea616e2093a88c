"""Configuration, rheology, grid, initial layer and bed fields of the continuum models.

Shared by the advection-diffusion solver (:mod:`model.continuum.advection_diffusion`) and the
multi-phase solver (:mod:`model.continuum.multiphase`). Everything is dimensionless with the large
grain diameter d_l and sqrt(g d_l) (thesis II.67): z~ = z/d_l, t~ = t sqrt(g/d_l),
p~ = p/(rho_p g d_l), tau~ = tau/(rho_p g d_l), gdot~ = gdot sqrt(d_l/g).

The interface
-------------
>>> from model.continuum.setup import ContinuumConfig, make_grid, initial_layer, bed_fields
>>> cfg = ContinuumConfig(Ns=1.5).replace(r=1.5)  # thesis III.1 defaults, every field overridable
>>> grid = make_grid(cfg)                           # n_cells = 80: dz~ = h~/80
>>> phi0 = initial_layer(cfg, grid)                 # phi^s at the cell centres, mass Ns/r
>>> fields = bed_fields(cfg, grid)                  # p~, dp~/dz~, gdot~, tau~, mu, I
>>> round(float(phi0.sum() * grid.dz), 4), fields.faces.z.size
(0.9999, 79)

- :class:`ContinuumConfig` (frozen): the physical configuration of III.1 and the grid size;
  ``cfg.replace(**kw)`` gives a modified copy; validation in ``__post_init__`` (N_s > 0, r > 1,
  the layer fits in the bed, ...); the grains and the fluid are one :class:`flume.material.Material`
  (``cfg.material``: d_l, d_s, rho_p, rho_f, phi_max), which checks itself.
- :class:`Rheology` (frozen): gdot~(z~) and tau~(z~), by default the DEM fits of III.1
  (gdot~ = 1.64e-7 exp(z~/0.74), tau~ = -0.078 z~ + 0.91); or a user's callables or tables
  ``(z_tilde, values)``; optionally a pressure profile p~(z~) instead of II.65.
  :meth:`Rheology.from_si` converts measured SI profiles.
- :class:`Grid`: ``n`` cells on [0, h~]: ``centres`` (n), ``faces`` (n + 1), ``dz``.
- :func:`initial_layer`: the Gaussian layer centred at z~0 = 8.5, peak 1, integral N_s/r.
- :func:`bed_fields` -> :class:`GridFields` with ``.centres`` and ``.faces`` (the n - 1 INTERIOR
  faces; the boundary faces carry no flux, and p~ = 0 at the top face), each a :class:`FieldsAt`
  with ``z, p_tilde, dp_dz, gdot_tilde, tau_tilde, mu, I`` and ``mu_bed_min``.
  :func:`fields_at` evaluates the same at any points (with the same validation).
- The closures: :func:`model.closures.segregation_coefficients` (closure, phi, fields, cfg,
  params) -> (S_r, D) at the points of ``fields``.

Validation of the rheology: wherever a profile is used (cell centres, interior faces and the
bottom face) p~ > 0, gdot~ > 0 and tau~ != 0 are required, else a ValueError names the profile,
the position and the value.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import erf

from flume.material import Material
from model.closures import DocumentedFields

__all__ = [
    "ContinuumConfig",
    "FieldsAt",
    "Grid",
    "GridFields",
    "Rheology",
    "bed_fields",
    "fields_at",
    "initial_layer",
    "make_grid",
]

#: the large grain diameter of the DEM configuration (III.1) [m]
_D_L_M = 6e-3

#: the names :meth:`ContinuumConfig.replace` passes on to the material
MATERIAL_KEYS = tuple(f.name for f in dataclasses.fields(Material))

#: a profile: a callable z~ -> value, or a table (z~ values, values) interpolated in between
Profile = Callable[[np.ndarray], np.ndarray] | tuple[Any, Any]


def _param(default: Any, doc: str, unit: str = "1") -> Any:
    return field(default=default, metadata={"unit": unit, "doc": doc})


def _table(spec: tuple[Any, Any], name: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        z, v = (np.asarray(a, dtype=float) for a in spec)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"Rheology.{name}: expected a callable or (z_tilde, values): {exc}"
        ) from exc
    if z.ndim != 1 or z.shape != v.shape or z.size < 2:
        raise ValueError(
            f"Rheology.{name}: the table needs two 1-D arrays of equal length >= 2, got shapes "
            f"{z.shape} and {v.shape}"
        )
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(v))):
        raise ValueError(f"Rheology.{name}: the table holds NaN or infinite values")
    if np.any(np.diff(z) <= 0):
        raise ValueError(f"Rheology.{name}: z_tilde of the table must increase strictly")
    return z, v


@dataclass(frozen=True)
class Rheology:
    """Shear rate gdot~(z~) and shear stress tau~(z~) of the bed (and optionally p~(z~)).

    By default the DEM fits of Chassagne et al. (2020b), thesis III.1:
    gdot~ = gamma_0 exp(z~/s_0), tau~ = a_0 z~ + tau_0. A profile given as a callable is called
    with an array of z~; a table ``(z_tilde, values)`` is interpolated linearly (gdot~ and p~ in
    log when all their table values are > 0, since they vary exponentially) and must cover
    every point used ([0, h~]).

    Parameters
    ----------
    gdot, tau : callable or (z_tilde, values), optional
        User profiles, dimensionless (gdot~ = gdot sqrt(d_l/g), tau~ = tau/(rho_p g d_l)).
    p : callable or (z_tilde, values), optional
        p~(z~); None: the hydrostatic II.65, p~ = Phi (1 - rho_f/rho_p) cos(theta) (h~ - z~).
        dp~/dz~ of a user profile is taken by central differences (step ``dz_derivative``).
    gamma_0, s_0, a_0, tau_0 : float
        Parameters of the DEM fits (used when ``gdot``/``tau`` are None).
    """

    gdot: Profile | None = _param(None, "gdot~(z~): callable or table; None: DEM fit")
    tau: Profile | None = _param(None, "tau~(z~): callable or table; None: DEM fit")
    p: Profile | None = _param(None, "p~(z~): callable or table; None: II.65")
    gamma_0: float = _param(1.64e-7, "gdot~ = gamma_0 exp(z~/s_0): gamma_0 (III.1)")
    s_0: float = _param(0.74, "gdot~ = gamma_0 exp(z~/s_0): s_0 (III.1)")
    a_0: float = _param(-0.078, "tau~ = a_0 z~ + tau_0: a_0 (III.1)")
    tau_0: float = _param(0.91, "tau~ = a_0 z~ + tau_0: tau_0 (III.1)")
    dz_derivative: float = _param(1e-4, "central-difference step of dp~/dz~ for a user p~")

    def __post_init__(self) -> None:
        for name in ("gdot", "tau", "p"):
            spec = getattr(self, name)
            if spec is not None and not callable(spec):
                _table(spec, name)
        for name in ("gamma_0", "s_0", "dz_derivative"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Rheology.{name} = {v!r} must be a finite number > 0")
        for name in ("a_0", "tau_0"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"Rheology.{name} is not finite")

    @property
    def is_default(self) -> bool:
        """True when both gdot and tau are the DEM fits (not user profiles)."""
        return self.gdot is None and self.tau is None and self.p is None

    def _eval(self, name: str, z: np.ndarray, log: bool) -> np.ndarray:
        spec = getattr(self, name)
        if callable(spec):
            out = np.asarray(spec(z), dtype=float)
            if out.shape != z.shape:
                out = np.broadcast_to(out, z.shape).astype(float)
            return out
        zt, v = _table(spec, name)
        if z.min() < zt[0] - 1e-12 or z.max() > zt[-1] + 1e-12:
            raise ValueError(
                f"Rheology.{name}: the table covers z~ in [{zt[0]:g}, {zt[-1]:g}] but the model "
                f"needs [{z.min():g}, {z.max():g}]; extend the table"
            )
        if log and np.all(v > 0):  # exponential profiles: exact for an exponential
            return np.exp(np.interp(z, zt, np.log(v)))
        return np.interp(z, zt, v)

    def gdot_tilde(self, z: np.ndarray) -> np.ndarray:
        """Dimensionless shear rate gdot~ at z~ [-]."""
        z = np.asarray(z, dtype=float)
        if self.gdot is None:
            return self.gamma_0 * np.exp(z / self.s_0)
        return self._eval("gdot", z, log=True)

    def tau_tilde(self, z: np.ndarray) -> np.ndarray:
        """Dimensionless shear stress tau~ at z~ [-] (its magnitude enters mu)."""
        z = np.asarray(z, dtype=float)
        if self.tau is None:
            return self.a_0 * z + self.tau_0
        return self._eval("tau", z, log=False)

    def p_tilde(self, z: np.ndarray, config: ContinuumConfig) -> tuple[np.ndarray, np.ndarray]:
        """p~ and dp~/dz~ at z~: II.65 unless a profile ``p`` was given."""
        z = np.asarray(z, dtype=float)
        if self.p is None:
            G = config.normal_pressure_gradient
            return G * (config.h_tilde - z), np.full_like(z, -G)
        if callable(self.p):
            p = self._eval("p", z, log=False)
            d = self.dz_derivative
            dp = (self._eval("p", z + d, log=False) - self._eval("p", z - d, log=False)) / (2 * d)
            return p, dp
        zt, v = _table(self.p, "p")
        p = self._eval("p", z, log=True)
        dp = np.interp(z, 0.5 * (zt[1:] + zt[:-1]), np.diff(v) / np.diff(zt))
        return p, dp

    @classmethod
    def from_si(
        cls,
        z_m: Any,
        gdot_1_s: Any,
        tau_Pa: Any,
        *,
        d_l_m: float,
        rho_p: float,
        g: float = 9.81,
        z_bottom_m: float = 0.0,
    ) -> Rheology:
        """Tables from measured SI profiles (z in m above the bottom of the model's bed)."""
        z = (np.asarray(z_m, dtype=float) - z_bottom_m) / d_l_m
        gd = np.asarray(gdot_1_s, dtype=float) * math.sqrt(d_l_m / g)
        ta = np.asarray(tau_Pa, dtype=float) / (rho_p * g * d_l_m)
        return cls(gdot=(z, gd), tau=(z, ta))

    def to_dict(self) -> dict[str, Any]:
        def spec(s):
            if s is None:
                return None
            if callable(s):
                return f"callable {getattr(s, '__name__', type(s).__name__)}"
            z, v = (np.asarray(a, dtype=float) for a in s)
            return {"z_tilde": z.tolist(), "values": v.tolist()}

        out = {k: spec(getattr(self, k)) for k in ("gdot", "tau", "p")}
        for k in ("gamma_0", "s_0", "a_0", "tau_0", "dz_derivative"):
            out[k] = getattr(self, k)
        return out


@dataclass(frozen=True)
class ContinuumConfig(DocumentedFields):
    """Physical configuration and grid of the continuum models; defaults: thesis III.1.

    Every field is documented with its unit (``ContinuumConfig.describe()``) and overridable
    (``cfg.replace(Ns=1.0)``). Times and lengths of the models are dimensionless; SI values (d_l, g)
    only convert them (t_s = t~ sqrt(d_l/g), z_mm = 1000 d_l z~).
    """

    material: Material = field(
        default_factory=lambda: Material(
            d_s_m=_D_L_M / 1.5, d_l_m=_D_L_M, rho_p=2500.0, rho_f=1000.0, phi_max=0.61
        ),
        metadata={
            "unit": "1",
            "doc": "the grains and the fluid (flume.material.Material): d_l, d_s = d_l / r, "
            "rho_p, rho_f and phi_max, the total solid volume fraction, constant (II.65); "
            "default DEM III.1 (d_l = 6 mm, r = 1.5)",
        },
    )
    slope: float = _param(0.10, "bed slope tan(theta)")
    h_tilde: float = _param(10.0, "bed height h/d_l: the domain is 0 <= z~ <= h~")
    Ns: float = _param(1.5, "small-grain layers N_s; the layer's mass is N_s/r (in d_l)")
    z0_tilde: float = _param(8.5, "centre of the initial Gaussian layer z~_0")
    g: float = _param(9.81, "gravity", "m/s^2")
    n_cells: int = _param(80, "number of cells (dz~ = h~/n_cells)")
    layer_tolerance: float = _param(
        0.01,
        "largest relative mass error of the discrete initial layer (outside [0, h~] or lost "
        "to sampling) before it counts as not fitting",
    )
    rheology: Rheology = field(
        default_factory=Rheology,
        metadata={"unit": "1", "doc": "gdot~(z~), tau~(z~) [, p~(z~)]; default DEM fits III.1"},
    )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name in ("rheology", "material"):
                continue
            v = getattr(self, f.name)
            if not isinstance(v, float | int) or isinstance(v, bool) or not np.isfinite(v):
                raise ValueError(f"ContinuumConfig.{f.name} = {v!r} is not a finite number")
        if not isinstance(self.rheology, Rheology):
            raise ValueError("ContinuumConfig.rheology must be a model.continuum.setup.Rheology")
        if not isinstance(self.material, Material):
            raise ValueError("ContinuumConfig.material must be a flume.material.Material")
        if not self.Ns > 0:
            raise ValueError(
                f"ContinuumConfig.Ns = {self.Ns!r}: the number of small-grain layers must be > 0"
            )
        if not self.r > 1:
            raise ValueError(
                f"ContinuumConfig.r = {self.r!r}: the size ratio d_l/d_s must be > 1 "
                "(small grains smaller than the large ones)"
            )
        for name in ("h_tilde", "g"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ContinuumConfig.{name} = {getattr(self, name)!r} must be > 0")
        if self.slope < 0:
            raise ValueError(f"ContinuumConfig.slope = {self.slope!r} must be >= 0 (tan theta)")
        if not isinstance(self.n_cells, int) or isinstance(self.n_cells, bool) or self.n_cells < 4:
            raise ValueError(f"ContinuumConfig.n_cells = {self.n_cells!r} must be an integer >= 4")
        if not 0 < self.layer_tolerance < 1:
            raise ValueError(
                f"ContinuumConfig.layer_tolerance = {self.layer_tolerance!r} must be in (0, 1)"
            )
        if not 0 < self.z0_tilde < self.h_tilde:
            raise ValueError(
                f"ContinuumConfig.z0_tilde = {self.z0_tilde!r}: the layer's centre must lie inside "
                f"the bed, 0 < z~0 < h~ = {self.h_tilde!r}"
            )
        outside = 1.0 - self.layer_fraction_inside
        if outside > self.layer_tolerance:
            raise ValueError(
                f"the initial layer does not fit in the bed: a Gaussian of mass N_s/r = "
                f"{self.layer_mass:.4g} (sigma = {self.layer_sigma:.4g} d_l) centred at z~0 = "
                f"{self.z0_tilde:g} has {100 * outside:.2g} % of its mass outside 0 <= z~ <= "
                f"h~ = {self.h_tilde:g} (tolerance {100 * self.layer_tolerance:g} %); lower Ns, "
                "move z0_tilde or raise h_tilde"
            )

    # derived quantities -------------------------------------------------------------------------
    @property
    def r(self) -> float:
        """Size ratio d_l / d_s of the material [-]."""
        return self.material.size_ratio

    @property
    def cos_theta(self) -> float:
        return 1.0 / math.sqrt(1.0 + self.slope**2)

    @property
    def density_ratio(self) -> float:
        """rho_f / rho_p [-]."""
        return self.material.rho_f / self.material.rho_p

    @property
    def normal_pressure_gradient(self) -> float:
        """G cos(theta) = Phi (1 - rho_f/rho_p) cos(theta) = -dp~/dz~ of II.65 [-]: the
        bed-normal gradient on the slope (:attr:`flume.material.Material.pressure_gradient` is G,
        without the cos(theta) of the slope)."""
        return self.material.phi_max * (1.0 - self.density_ratio) * self.cos_theta

    @property
    def layer_mass(self) -> float:
        """Integral of phi^s dz~ of the initial layer: N_s / r [d_l]."""
        return self.Ns / self.r

    @property
    def layer_sigma(self) -> float:
        """Standard deviation of the initial Gaussian: N_s / (r sqrt(2 pi)) [d_l]."""
        return self.layer_mass / math.sqrt(2.0 * math.pi)

    @property
    def layer_fraction_inside(self) -> float:
        """Fraction of the Gaussian's mass inside 0 <= z~ <= h~ [-]."""
        s = self.layer_sigma * math.sqrt(2.0)
        return 0.5 * float(erf((self.h_tilde - self.z0_tilde) / s) + erf(self.z0_tilde / s))

    @property
    def time_scale_s(self) -> float:
        """sqrt(d_l / g): t_s = t~ * time_scale_s [s]."""
        return math.sqrt(self.material.d_l_m / self.g)

    def replace(self, **changes: Any) -> ContinuumConfig:
        """A copy with some fields changed (validated again).

        Besides the fields, the material's fields (``d_l_m``, ``d_s_m``, ``rho_p``, ``rho_f``,
        ``phi_max``, ``nu``) and the size ratio ``r`` (d_s = d_l / r) may be given; ``d_l_m``
        alone keeps the size ratio.
        """
        mat = {k: changes.pop(k) for k in MATERIAL_KEYS if k in changes}
        r = changes.pop("r", None)
        if mat or r is not None:
            base = changes.get("material", self.material)
            if r is not None:
                if "d_s_m" in mat:
                    raise ValueError("ContinuumConfig.replace: give r or d_s_m, not both")
                if not (isinstance(r, int | float) and math.isfinite(r) and r > 1):
                    raise ValueError(
                        f"ContinuumConfig.r = {r!r}: the size ratio d_l/d_s must be > 1 "
                        "(small grains smaller than the large ones)"
                    )
            else:
                r = base.size_ratio
            if "d_s_m" not in mat:
                mat["d_s_m"] = mat.get("d_l_m", base.d_l_m) / r
            changes["material"] = dataclasses.replace(base, **mat)
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["material"] = self.material.to_dict()
        out["rheology"] = self.rheology.to_dict()
        out["derived"] = {
            "r": self.r,
            "cos_theta": self.cos_theta,
            "normal_pressure_gradient": self.normal_pressure_gradient,
            "layer_mass": self.layer_mass,
            "layer_sigma": self.layer_sigma,
            "time_scale_s": self.time_scale_s,
        }
        return out


@dataclass(frozen=True)
class Grid:
    """Uniform finite-volume grid on [0, h~]: ``n`` cells of size ``dz``."""

    n: int
    h_tilde: float

    @property
    def dz(self) -> float:
        return self.h_tilde / self.n

    @property
    def faces(self) -> np.ndarray:
        """The n + 1 face positions z~, from 0 (bottom) to h~ (top)."""
        return np.linspace(0.0, self.h_tilde, self.n + 1)

    @property
    def centres(self) -> np.ndarray:
        """The n cell centres z~."""
        return (np.arange(self.n) + 0.5) * self.dz

    @property
    def interior_faces(self) -> np.ndarray:
        """The n - 1 faces between cells (the boundary faces carry no flux)."""
        return self.faces[1:-1]


def make_grid(config: ContinuumConfig, n_cells: int | None = None) -> Grid:
    """The grid of ``config`` (``n_cells`` overrides ``config.n_cells``)."""
    n = config.n_cells if n_cells is None else int(n_cells)
    if n < 4:
        raise ValueError(f"n_cells = {n} must be >= 4")
    return Grid(n=n, h_tilde=config.h_tilde)


def initial_layer(config: ContinuumConfig, grid: Grid) -> np.ndarray:
    """phi^s at the cell centres at t~ = 0: exp(-(z~ - z~0)^2 / (2 sigma^2)).

    Peak 1 at z~0, sigma = N_s/(r sqrt(2 pi)) so that the integral is N_s/r (thesis III.1, figure
    III.1e). Sampled at the cell centres (the midpoint rule is spectrally accurate for a Gaussian
    a cell wide or wider). Raises ValueError if the discrete mass differs from N_s/r by more than
    ``config.layer_tolerance`` (a layer thinner than a cell, or cut by the bed's ends).
    """
    z = grid.centres
    phi = np.exp(-0.5 * ((z - config.z0_tilde) / config.layer_sigma) ** 2)
    mass = float(phi.sum() * grid.dz)
    err = abs(mass - config.layer_mass) / config.layer_mass
    if err > config.layer_tolerance:
        raise ValueError(
            f"the initial layer does not fit the grid: its discrete mass {mass:.4g} differs from "
            f"N_s/r = {config.layer_mass:.4g} by {100 * err:.2g} % (tolerance "
            f"{100 * config.layer_tolerance:g} %); sigma = {config.layer_sigma:.3g} d_l vs cell "
            f"dz~ = {grid.dz:.3g}: use more cells"
        )
    return phi


@dataclass(frozen=True)
class FieldsAt:
    """Bed fields at positions ``z`` (all dimensionless).

    Attributes
    ----------
    z : positions z~ [-]
    p_tilde : mixture pressure p~ [-] (II.65 unless a profile was given)
    dp_dz : dp~/dz~ [-] (-Phi (1 - rho_f/rho_p) cos theta for II.65)
    gdot_tilde, tau_tilde : shear rate and shear stress [-]
    mu : friction coefficient |tau~| / p~ (III.7) [-]
    I : inertial number gdot~ / sqrt(p~) (III.11) [-]
    mu_bed_min : minimum of mu over the bed (centres, interior and bottom faces), guillard's
        default mu_c [-]
    """

    z: np.ndarray
    p_tilde: np.ndarray
    dp_dz: np.ndarray
    gdot_tilde: np.ndarray
    tau_tilde: np.ndarray
    mu: np.ndarray
    I: np.ndarray  # noqa: E741 (the thesis' inertial number)
    mu_bed_min: float

    def to_columns(self) -> dict[str, np.ndarray]:
        return {
            "z_tilde": self.z,
            "p_tilde": self.p_tilde,
            "mu": self.mu,
            "I": self.I,
            "gdot_tilde": self.gdot_tilde,
            "tau_tilde": self.tau_tilde,
        }


@dataclass(frozen=True)
class GridFields:
    """The bed fields of the continuum models on their grid: at the cell centres and at the n - 1
    interior faces (the intruder model's fields along a path are
    :class:`model.intruder.equations.IntruderFields`)."""

    centres: FieldsAt
    faces: FieldsAt

    @property
    def mu_bed_min(self) -> float:
        return self.centres.mu_bed_min


def _raw_fields(config: ContinuumConfig, z: np.ndarray):
    rh = config.rheology
    p, dp = rh.p_tilde(z, config)
    gd = rh.gdot_tilde(z)
    tau = rh.tau_tilde(z)
    for name, arr, ok in (
        ("p~ (pressure)", p, p > 0),
        ("gdot~ (shear rate)", gd, gd > 0),
        ("tau~ (shear stress)", tau, tau != 0),
    ):
        bad = ~(ok & np.isfinite(arr))
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            rule = "!= 0" if name.startswith("tau") else "> 0"
            raise ValueError(
                f"rheology profile {name} = {arr[k]:g} at z~ = {z[k]:g}: it must be finite and "
                f"{rule} wherever the model uses it (0 <= z~ < h~ = {config.h_tilde:g})"
            )
    mu = np.abs(tau) / p
    return p, dp, gd, tau, mu, gd / np.sqrt(p)


def fields_at(config: ContinuumConfig, z: np.ndarray, mu_bed_min: float | None = None) -> FieldsAt:
    """Bed fields at the positions ``z`` (validated: p~ > 0, gdot~ > 0, tau~ != 0 there)."""
    z = np.atleast_1d(np.asarray(z, dtype=float))
    p, dp, gd, tau, mu, inertial = _raw_fields(config, z)
    m = float(np.min(mu)) if mu_bed_min is None else float(mu_bed_min)
    return FieldsAt(z, p, dp, gd, tau, mu, inertial, m)


def bed_fields(config: ContinuumConfig, grid: Grid) -> GridFields:
    """p~, dp~/dz~, gdot~, tau~, mu and I at the cell centres and interior faces of ``grid``."""
    zc, zf = grid.centres, grid.interior_faces
    # mu's bed minimum includes the bottom face z~ = 0 so that it does not depend on the grid
    mu_all = np.concatenate([_raw_fields(config, np.array([0.0]))[4], _raw_fields(config, zf)[4]])
    c = fields_at(config, zc)
    m = float(min(mu_all.min(), c.mu.min()))
    return GridFields(centres=dataclasses.replace(c, mu_bed_min=m), faces=fields_at(config, zf, m))
