"""Numerics of the 1D three-phase model: settings, the Johnson-Jackson pressure, the bed
at mechanical equilibrium and one PISO time step.

See :mod:`model.continuum.multiphase` for the equations, the algorithm and every departure from
the thesis' appendix A. Everything here is dimensionless (thesis II.67): lengths in d_l, times in
sqrt(d_l/g), velocities in sqrt(g d_l), pressures in rho_p g d_l, so rho_p = 1, g = 1 and the
fluid density is R = rho_f/rho_p.

Arrays: cell arrays have n entries (cell j spans faces j and j + 1); face arrays have n + 1
entries (face 0 the bottom, face n the top; both carry no flux, so their velocities stay 0).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import solve_banded
from scipy.optimize import brentq

from model.closures import (
    ContinuumParameters,
    DocumentedFields,
    check_continuum_closure,
    drag_coefficient_continuum,
    lift_function_continuum,
)
from model.continuum.setup import ContinuumConfig, Grid, bed_fields

__all__ = [
    "MIXTURE_PRESSURE",
    "RECONSTRUCTIONS",
    "MultiphaseSettings",
    "Problem",
    "State",
    "StepLimits",
    "UnstableRunError",
    "compaction_wave_speed",
    "equilibrium_bed",
    "face_values",
    "johnson_jackson",
    "make_problem",
    "piso_step",
]


#: treatments of the mixture pressure (MultiphaseSettings.mixture_pressure)
MIXTURE_PRESSURE = ("implicit", "explicit")
#: face values in the upwind fluxes (MultiphaseSettings.reconstruction)
RECONSTRUCTIONS = ("first-order", "muscl")


def _param(default: Any, doc: str, unit: str = "1") -> Any:
    return field(default=default, metadata={"unit": unit, "doc": doc})


class UnstableRunError(RuntimeError):
    """The run left the scheme's stability limits (it names them); nothing was written."""


@dataclass(frozen=True)
class MultiphaseSettings(DocumentedFields):
    """Physical constants of the three-phase model that the advection-diffusion model does not
    need, and the solver's settings (every one documented and overridable).

    Defaults: water at 20 C; II.38 (Richardson-Zaki exponent 3); II.42 with the constants of
    Chauchat et al. (2017) quoted in II.2.3.
    """

    eta_f_Pa_s: float = _param(1.0e-3, "fluid dynamic viscosity eta^f (II.38)", "Pa s")
    hindrance_exponent: float = _param(3.0, "Richardson-Zaki exponent n in t_i ~ (1 - Phi)^n")
    P0_Pa: float = _param(0.05, "Johnson-Jackson P_0 (II.42)", "Pa")
    phi_min_fric: float = _param(0.57, "Johnson-Jackson Phi_min^Fric (II.42)")
    phi_max: float = _param(0.635, "Johnson-Jackson Phi_max, where p^m diverges (II.42)")
    cfl: float = _param(
        0.5,
        "safety factor of the explicit small-phase transport: dt~ <= cfl / (max|w^s|/dz~ + "
        "2 max k/dz~^2)",
    )
    dt_max: float = _param(20.0, "largest time step dt~ of the adaptive control")
    dt_first: float = _param(1e-2, "first time step dt~ of the adaptive control")
    dt_tilde: float | None = _param(
        None, "fixed time step dt~ (None: adaptive under the limits of `cfl`)"
    )
    check_limits: bool = _param(
        True,
        "with a fixed dt~, stop with an error as soon as it exceeds the stability limit "
        "(False: run on; the run then stops when its fields leave their bounds)",
    )
    mixture_pressure: str = _param(
        "implicit",
        "`implicit`: p^m's increment solved with p_f (departure 1); `explicit`: the appendix's "
        "order, p^m at Phi^{n+1} advanced with w^m^n (stable only below the compaction-wave "
        "limit dt~ < dz~/c, kept to measure that limit)",
    )
    reconstruction: str = _param(
        "muscl",
        "face values of Phi, Phi^s, Phi^l in the upwind fluxes: `muscl` (minmod-limited linear "
        "reconstruction in the donor cell, departure 9) or `first-order` (the donor cell's "
        "value, A.8)",
    )
    max_steps: int = _param(5_000_000, "the run stops with an error beyond this many steps")
    negative_tolerance: float = _param(
        1e-10, "volume fractions below -tolerance count as an unstable run"
    )

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in (
                "dt_tilde",
                "check_limits",
                "mixture_pressure",
                "reconstruction",
            ):
                continue
            if not isinstance(v, float | int) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f"MultiphaseSettings.{f.name} = {v!r} is not a finite number")
        for name in ("eta_f_Pa_s", "P0_Pa", "dt_max", "dt_first", "max_steps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"MultiphaseSettings.{name} = {getattr(self, name)!r} must be > 0")
        if not 0 < self.cfl <= 1:
            raise ValueError(f"MultiphaseSettings.cfl = {self.cfl!r} must be in (0, 1]")
        if not 0 < self.phi_min_fric < self.phi_max < 1:
            raise ValueError(
                f"MultiphaseSettings: need 0 < phi_min_fric = {self.phi_min_fric!r} < phi_max = "
                f"{self.phi_max!r} < 1"
            )
        if self.dt_tilde is not None and not (
            isinstance(self.dt_tilde, float | int)
            and math.isfinite(self.dt_tilde)
            and self.dt_tilde > 0
        ):
            raise ValueError(f"MultiphaseSettings.dt_tilde = {self.dt_tilde!r} must be > 0")
        if self.mixture_pressure not in MIXTURE_PRESSURE:
            raise ValueError(
                f"MultiphaseSettings.mixture_pressure = {self.mixture_pressure!r}; expected one "
                f"of {', '.join(MIXTURE_PRESSURE)}"
            )
        if self.reconstruction not in RECONSTRUCTIONS:
            raise ValueError(
                f"MultiphaseSettings.reconstruction = {self.reconstruction!r}; expected one of "
                f"{', '.join(RECONSTRUCTIONS)}"
            )
        if self.hindrance_exponent < 0:
            raise ValueError("MultiphaseSettings.hindrance_exponent must be >= 0")
        if self.negative_tolerance < 0:
            raise ValueError("MultiphaseSettings.negative_tolerance must be >= 0")

    def replace(self, **changes: Any) -> MultiphaseSettings:
        return dataclasses.replace(self, **changes)


def johnson_jackson(
    Phi: np.ndarray, P0: float, phi_min: float, phi_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """Mixture pressure p^m(Phi) of Johnson & Jackson (II.42) and dp^m/dPhi.

    p^m = P0 (Phi - Phi_min)^3 / (Phi_max - Phi)^5 for Phi >= Phi_min, 0 below; in the units of
    ``P0`` (the solver passes P0~ = P0 / (rho_p g d_l)). Phi >= Phi_max gives +inf: the caller
    checks the bounds.
    """
    Phi = np.asarray(Phi, dtype=float)
    x = np.maximum(Phi - phi_min, 0.0)
    y = phi_max - Phi
    with np.errstate(divide="ignore", invalid="ignore"):
        p = P0 * x**3 / y**5
        dp = P0 * (3.0 * x**2 / y**5 + 5.0 * x**3 / y**6)
    bad = y <= 0
    if np.any(bad):
        p = np.where(bad, np.inf, p)
        dp = np.where(bad, np.inf, dp)
    return p, dp


@dataclass(frozen=True)
class Problem:
    """Everything constant during a run (dimensionless; face arrays hold the n - 1 interior faces).

    ``t_l0``, ``t_s0`` are the fluid response times of the large and small grains without the
    hindrance factor, rho_p d_i^2 / (18 eta^f) in sqrt(d_l/g); the hindered times at a face are
    t_i0 (1 - Phi)^n (II.38).
    """

    config: ContinuumConfig
    params: ContinuumParameters
    settings: MultiphaseSettings
    closure: str
    n: int
    dz: float
    z_centres: np.ndarray
    R: float  # rho_f / rho_p
    Gb: float  # (1 - rho_f/rho_p) cos(theta): buoyant weight per unit solid volume
    P0: float  # P0 / (rho_p g d_l)
    t_l0: float
    t_s0: float
    gdot_f: np.ndarray  # gdot~ at the interior faces
    tau_f: np.ndarray  # |tau~| at the interior faces
    gdot_c: np.ndarray  # at the cell centres (outputs)
    tau_c: np.ndarray
    mu_bed_min: float  # guillard's default mu_c (the bed fields' minimum of mu)

    def jj(self, Phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.settings
        return johnson_jackson(Phi, self.P0, s.phi_min_fric, s.phi_max)


def make_problem(
    config: ContinuumConfig,
    closure: str,
    params: ContinuumParameters,
    settings: MultiphaseSettings,
    grid: Grid,
) -> Problem:
    """Validate the inputs and precompute the constant arrays of a run."""
    check_continuum_closure(closure, force_form=True)
    fields = bed_fields(config, grid)  # validates the rheology where it is used
    scale_p = config.material.rho_p * config.g * config.material.d_l_m
    t_scale = math.sqrt(config.material.d_l_m / config.g)

    def t_resp(d: float) -> float:
        return config.material.rho_p * d**2 / (18.0 * settings.eta_f_Pa_s) / t_scale

    return Problem(
        config=config,
        params=params,
        settings=settings,
        closure=closure,
        n=grid.n,
        dz=grid.dz,
        z_centres=grid.centres,
        R=config.density_ratio,
        Gb=(1.0 - config.density_ratio) * config.cos_theta,
        P0=settings.P0_Pa / scale_p,
        t_l0=t_resp(config.material.d_l_m),
        t_s0=t_resp(config.material.d_s_m),
        gdot_f=fields.faces.gdot_tilde,
        tau_f=np.abs(fields.faces.tau_tilde),
        gdot_c=fields.centres.gdot_tilde,
        tau_c=np.abs(fields.centres.tau_tilde),
        mu_bed_min=fields.mu_bed_min,
    )


def equilibrium_bed(pb: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Phi and p^m at the cell centres of the bed at rest: the discrete II.41.

    The discrete mixture momentum at rest, (p_j - p_{j-1})/dz = -Gb (Phi_{j-1} + Phi_j)/2, with
    p_j = p^m(Phi_j) (II.42) and p = 0 at the bed surface (the top cell carries half its own
    weight), solved cell by cell from the top with Brent's method to round-off. So the rest state
    is an exact fixed point of the scheme, not only close to one.
    """
    n, dz, Gb = pb.n, pb.dz, pb.Gb
    s = pb.settings
    lo, hi = s.phi_min_fric, s.phi_max * (1 - 1e-15)
    Phi = np.empty(n)
    p = np.empty(n)

    def jj1(x: float) -> float:
        return float(pb.jj(np.array(x))[0])

    target = 0.0  # pressure at the surface, and half-cell weight terms added below
    for j in range(n - 1, -1, -1):
        # p(Phi_j) - Gb dz Phi_j / 2 = p_{j+1} + Gb dz Phi_{j+1} / 2 (top: 0 + 0)
        def f(x: float, t=target) -> float:
            return jj1(x) - 0.5 * Gb * dz * x - t

        if f(hi) <= 0:
            raise ValueError(
                f"the bed's weight at z~ = {pb.z_centres[j]:.3g} exceeds what the Johnson-Jackson "
                f"pressure can carry below Phi_max = {s.phi_max}: check P0_Pa, phi_max, h_tilde"
            )
        Phi[j] = brentq(f, lo, hi, xtol=1e-16, rtol=8.9e-16, maxiter=200)
        p[j] = jj1(Phi[j])
        target = p[j] + 0.5 * Gb * dz * Phi[j]
    return Phi, p


def compaction_wave_speed(pb: Problem, Phi: np.ndarray) -> np.ndarray:
    """Speed of the bed's compaction waves at the cell centres [sqrt(g d_l)].

    Linearising the mixture and fluid momentum with eps w^f + Phi w^m = 0 gives
    (Phi + R Phi^2/eps) dw^m/dt = -dp^m/dz, d Phi/dt = -Phi dw^m/dz, so
    c^2 = Phi (dp^m/dPhi) / (Phi + R Phi^2 / eps). The appendix's order (p^m explicit) is stable
    only for dt~ < dz~ / max c.
    """
    dp = pb.jj(Phi)[1]
    eps = 1.0 - Phi
    return np.sqrt(dp / (1.0 + pb.R * Phi / eps))


@dataclass
class State:
    """Fields at one time (cell arrays: n; face arrays: n + 1 with zero boundary entries)."""

    t: float
    Phi: np.ndarray  # total solid volume fraction at the centres
    Phi_s: np.ndarray  # small-grain volume fraction at the centres
    w_m: np.ndarray  # mixture (solids) velocity at the faces
    w_f: np.ndarray  # fluid velocity at the faces
    w_s: np.ndarray  # small-grain velocity at the faces
    p_f: np.ndarray  # reduced fluid pressure p^f + rho_f g cos(theta) z (+ const) at the centres
    p_m: np.ndarray  # mixture pressure p^m(Phi) at the centres

    def copy(self) -> State:
        return State(
            self.t,
            *(a.copy() for a in (self.Phi, self.Phi_s, self.w_m, self.w_f, self.w_s, self.p_f)),
            self.p_m.copy(),
        )

    @property
    def Phi_l(self) -> np.ndarray:
        return self.Phi - self.Phi_s

    @property
    def phi_s(self) -> np.ndarray:
        """Small grains' share of the solids Phi^s / Phi [-]."""
        return self.Phi_s / self.Phi

    def w_l(self) -> np.ndarray:
        """Large-grain velocity at the faces from Phi w^m = Phi^s w^s + Phi^l w^l (step 8);
        w^m where the face holds no large grains."""
        Pw = _face(self.Phi)
        Plw = Pw - _face(self.Phi_s)
        out = np.zeros_like(self.w_m)
        wm, ws = self.w_m[1:-1], self.w_s[1:-1]
        ok = Plw > 1e-12 * Pw
        inner = np.where(ok, (Pw * wm - (Pw - Plw) * ws) / np.where(ok, Plw, 1.0), wm)
        out[1:-1] = inner
        return out


@dataclass(frozen=True)
class StepLimits:
    """Stability limits of the explicit small-phase transport after a step (dimensionless)."""

    dt_limit: float  # cfl / (max|w^s|/dz + 2 k_max/dz^2)
    dt_cfl: float  # cfl dz / max|w^s| (advection alone)
    dt_diffusion: float  # cfl dz^2 / (2 k_max) (the p^s gradient's diffusion alone)
    w_s_max: float
    k_max: float


def _face(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a[:-1] + a[1:])


def face_values(a: np.ndarray, reconstruction: str) -> tuple[np.ndarray, np.ndarray]:
    """Values of the cell array ``a`` at the interior faces seen from the cell below and from
    the cell above: the cells' own values (``first-order``) or a minmod-limited linear
    reconstruction (``muscl``, flat in the two end cells; it stays between the neighbours'
    values, so it keeps fractions in their bounds)."""
    if reconstruction == "first-order":
        return a[:-1], a[1:]
    d = np.diff(a)
    slope = np.zeros_like(a)
    slope[1:-1] = np.where(
        d[:-1] * d[1:] > 0, np.sign(d[1:]) * np.minimum(abs(d[:-1]), abs(d[1:])), 0
    )
    return a[:-1] + 0.5 * slope[:-1], a[1:] - 0.5 * slope[1:]


def _advection(w: np.ndarray, dz: float) -> np.ndarray:
    """w dw/dz at the interior faces, first-order upwind, from face velocities (n + 1)."""
    wi = w[1:-1]
    back = (wi - w[:-2]) / dz
    fwd = (w[2:] - wi) / dz
    return wi * np.where(wi > 0, back, fwd)


def _pad(F: np.ndarray) -> np.ndarray:
    """Interior-face fluxes -> all faces with zero flux through the bottom and the top."""
    out = np.zeros(F.size + 2)
    out[1:-1] = F
    return out


def piso_step(pb: Problem, s: State, dt: float) -> tuple[State, StepLimits, dict[str, np.ndarray]]:
    """Advance ``s`` by ``dt`` (one PISO step; see :mod:`model.continuum.multiphase`).

    Returns the new state, the stability limits of the explicit small-phase transport evaluated
    with the new velocities, and the face terms of the small grains' momentum balance (for the
    diagnostics of the II.3 assumptions).
    """
    n, dz, R, Gb = pb.n, pb.dz, pb.R, pb.Gb
    hexp = pb.settings.hindrance_exponent
    Phi, Phs = s.Phi, s.Phi_s
    Phl = Phi - Phs
    Pw, Psw = _face(Phi), _face(Phs)
    Plw = Pw - Psw
    ew = 1.0 - Pw
    hind = ew**hexp
    tl, ts = pb.t_l0 * hind, pb.t_s0 * hind
    B = Plw / tl + Psw / ts  # fluid-solid drag coefficient per unit volume (II.38)
    wm_n, wf_n, ws_n = s.w_m[1:-1], s.w_f[1:-1], s.w_s[1:-1]
    # the small grains' drift is lagged in the fluid drag (tiny); their bulk motion is implicit
    Ed = Psw * (1.0 / ts - 1.0 / tl) * (ws_n - wm_n)
    pm, dpm = s.p_m, pb.jj(Phi)[1]
    Gpm = np.diff(pm) / dz

    # --- 5. predictor: mixture and fluid momentum without the pressure increments -------------
    am = Pw / dt + B
    af = R * ew / dt + B
    rm = Pw * wm_n / dt - Pw * _advection(s.w_m, dz) - Gpm - Pw * Gb - Ed
    rf = R * ew * wf_n / dt - R * ew * _advection(s.w_f, dz) + Ed
    det = am * af - B * B
    wm_star = (af * rm + B * rf) / det
    wf_star = (B * rm + am * rf) / det
    # corrections: w^m = w^m* - mu_mm g_m - mu_mp g_p, w^f = w^f* - mu_fm g_m - mu_fp g_p with
    # g_m = d(delta p^m)/dz, g_p = d(p_f)/dz at the face (K^-1 applied to the pressure forces)
    mu_mm = af / det
    mu_mp = (af * Pw + B * ew) / det
    mu_fm = B / det
    mu_fp = (B * Pw + am * ew) / det
    rec = pb.settings.reconstruction
    Phi_lo, Phi_hi = face_values(Phi, rec)
    Pup = np.where(wm_n > 0, Phi_lo, np.where(wm_n < 0, Phi_hi, Pw))  # upwind mixture fraction
    eup = 1.0 - Pup
    lam_m = Pup * mu_mm + eup * mu_fm
    lam_p = Pup * mu_mp + eup * mu_fp
    Fm_star = _pad(Pup * wm_star)
    Ft_star = _pad(Pup * wm_star + eup * wf_star)

    # --- 6. pressure equation ----------------------------------------------------------------
    # continuity (II.58): the total flux F^t = F^t* - lam_m g_m - lam_p g_p vanishes at the
    # bottom face, so d F^t/dz = 0 in every cell is F^t = 0 at every face; with it the mass
    # equation linearised in p^m, delta p^m_i + alpha_i (F^m_{i+1} - F^m_i) = 0, is a
    # tridiagonal system for delta p^m (6a); then the Poisson equation of A.21 for p_f,
    # d/dz(lam_p dp_f/dz) = d/dz(F^t* - lam_m g_m), bottom gradient balancing the flux, p_f = 0
    # in the top cell (A.3), another tridiagonal system (6b). Both with solve_banded.
    explicit = pb.settings.mixture_pressure == "explicit"
    if explicit:  # appendix A's order: Phi^{n+1} with w^m^n first, then p^m(Phi^{n+1}) (A.12)
        Phi_expl = Phi - dt / dz * np.diff(_pad(Pup * wm_n))
        dpm_new = pb.jj(Phi_expl)[0] - pm
    else:
        # 6a. with g_p eliminated (F^t = 0), F^m = A - beta g_m at every interior face
        alpha = dpm * dt / dz
        A = Fm_star[1:-1] - Pup * mu_mp * Ft_star[1:-1] / lam_p
        beta = Pup * (mu_mm - mu_mp * lam_m / lam_p) / dz
        bp = _pad(beta)  # beta at every face, 0 on the boundary faces
        ab = np.zeros((3, n))
        ab[1] = 1.0 + alpha * (bp[1:] + bp[:-1])
        ab[0, 1:] = -alpha[:-1] * beta
        ab[2, :-1] = -alpha[1:] * beta
        dpm_new = solve_banded(
            (1, 1), ab, -alpha * np.diff(_pad(A)), overwrite_ab=True, check_finite=False
        )
    g_m = np.diff(dpm_new) / dz
    # 6b. Poisson equation for p_f
    lp = _pad(lam_p / dz)
    ab = np.zeros((3, n))
    ab[1] = -(lp[1:] + lp[:-1])
    ab[0, 1:] = lam_p / dz
    ab[2, :-1] = lam_p / dz
    rhs = np.diff(_pad(Ft_star[1:-1] - lam_m * g_m))
    ab[1, -1], ab[2, -2], rhs[-1] = 1.0, 0.0, 0.0  # p_f = 0 in the top cell
    pf = solve_banded((1, 1), ab, rhs, overwrite_ab=True, overwrite_b=True, check_finite=False)

    # --- 7. corrector ----------------------------------------------------------------------------
    g_p = np.diff(pf) / dz
    wm = wm_star - mu_mm * g_m - mu_mp * g_p
    wf = wf_star - mu_fm * g_m - mu_fp * g_p
    Fm = _pad(Pup * wm)
    # 1. mixture mass (II.59), conservative upwind
    Phi_new = Phi_expl if explicit else Phi - dt / dz * np.diff(Fm)
    pm_lin = pm + dpm_new  # = p^m(Phi^n) + dp^m/dPhi (Phi^{n+1} - Phi^n)

    # --- small grains: momentum (II.37 with II.38, II.40, II.44) with the new w^m, w^f, p_f ------
    phis = Phs / Phi
    ps = phis * pm_lin  # II.44
    Gpm_lin = np.diff(pm_lin) / dz
    Gps = np.diff(ps) / dz
    phi_face = _face(phis)
    pm_face = np.maximum(_face(pm), 1e-300)
    mu = pb.tau_f / pm_face
    c = drag_coefficient_continuum(pb.closure, phi_face, pb.params)
    St = pb.gdot_f / (6.0 * c * pb.tau_f)  # t_ls in sqrt(d_l/g): St^p (II.23, III.8)
    F_l = lift_function_continuum(
        pb.closure,
        phi=phi_face,
        mu=mu,
        p_tilde=pm_face,
        r=pb.config.r,
        phi_max=pb.config.material.phi_max,
        density_ratio=R,
        params=pb.params,
        mu_c=pb.mu_bed_min,
    )
    push = F_l * Gpm_lin
    # the lift moves small grains one way and large grains the other: the large grains' fraction
    # in it is taken from the cell they leave (upwind for the large phase)
    Phl_lo, Phl_hi = face_values(Phl, rec)
    Pl_donor = np.where(push < 0, Phl_lo, Phl_hi)
    lift = Pl_donor * push
    drag_ls = Pw / St
    drag_fs = Psw / ts
    inert = Psw / dt
    adv_s = Psw * _advection(s.w_s, dz)
    den = inert + drag_fs + drag_ls
    pressure_force = -Gps - Psw * (g_p + Gb)
    ws = (inert * ws_n - adv_s + drag_fs * wf + drag_ls * wm + pressure_force + lift) / den
    Phs_lo, Phs_hi = face_values(Phs, rec)
    Psup = np.where(ws > 0, Phs_lo, Phs_hi)
    Fs = _pad(Psup * ws)
    kdiff = Psup * pm_face / (Pw * den)  # diffusivity of the p^s gradient term [d_l^2/t]
    Phs_new = Phs - dt / dz * np.diff(Fs)  # 2. small-grain mass (II.60), conservative upwind

    # stability of the explicit small-phase transport, with the velocities just computed
    wmax = float(np.max(np.abs(ws))) if ws.size else 0.0
    kmax = float(np.max(kdiff)) if kdiff.size else 0.0
    cfl = pb.settings.cfl
    rate = wmax / dz + 2.0 * kmax / dz**2
    limits = StepLimits(
        dt_limit=cfl / rate if rate > 0 else math.inf,
        dt_cfl=cfl * dz / wmax if wmax > 0 else math.inf,
        dt_diffusion=cfl * dz**2 / (2.0 * kmax) if kmax > 0 else math.inf,
        w_s_max=wmax,
        k_max=kmax,
    )
    new = State(
        t=s.t + dt,
        Phi=Phi_new,
        Phi_s=Phs_new,
        w_m=_pad(wm),
        w_f=_pad(wf),
        w_s=_pad(ws),
        p_f=pf,
        p_m=pb.jj(Phi_new)[0],
    )
    terms = {
        "inertia": Psw * (ws - ws_n) / dt + adv_s,
        "granular_drag": -drag_ls * (ws - wm),
        "fluid_drag": drag_fs * (wf - ws),
        "lift": lift,
        "pressure": pressure_force,
        "phi_face": phi_face,
        "Phi_s_face": Psw,
        "S_r": F_l * St * Gpm_lin,
    }
    return new, limits, terms
