"""The 1D three-phase model of size segregation solved with PISO (thesis II.2, appendix A).

Fluid, small grains and large grains in 1D vertical uniform flow, dimensionless with d_l and
sqrt(g d_l) (II.67: rho_p = 1, g = 1, R = rho_f/rho_p). The same configuration, rheology, grid,
initial layer, closures and outputs as the advection-diffusion model
(:mod:`model.continuum.advection_diffusion`), so the two compare with one switch:
``python -m model continuum --solver multiphase ...`` or
``run_continuum(config, solver="multiphase", ...)``.

Unknowns (staggered grid, figure II.3 / A.1)
--------------------------------------------
At the cell centres: Phi, Phi^s (Phi^l = Phi - Phi^s, epsilon = 1 - Phi), the mixture pressure
p^m(Phi) and the reduced fluid pressure p_f = p^f + R cos(theta) z. At the faces: w^m (the solids,
Phi w^m = Phi^s w^s + Phi^l w^l, II.47), w^f and w^s; w^l follows from II.47 (step 8).

Equations
---------
- Mass: dw/dz = 0 with w = epsilon w^f + Phi w^m (II.58); d Phi/dt + d(Phi w^m)/dz = 0 (II.59);
  d Phi^s/dt + d(Phi^s w^s)/dz = 0 (II.60); conservative upwind fluxes, the donor cell's face
  value reconstructed (minmod, departure 9) or its cell value (A.8, ``reconstruction``).
- Momentum (non-conservative form, per unit volume of each phase, II.35-II.37 with the closures):
  mixture  Phi Dw^m/Dt = -dp^m/dz - Phi (dp_f/dz + (1 - R) cos theta) + B (w^f - w^m) - E_d
  fluid    R eps Dw^f/Dt = -eps dp_f/dz - B (w^f - w^m) + E_d
  small    Phi^s Dw^s/Dt = -dp^s/dz - Phi^s (dp_f/dz + (1 - R) cos theta)
                           + (Phi^s/t_s)(w^f - w^s) - (Phi/t_ls)(w^s - w^m) + Phi^l F_l dp^m/dz
  with the fluid drag II.38, B = Phi^l/t_l + Phi^s/t_s, t_i = rho_p d_i^2 (1 - Phi)^3 / (18 eta^f)
  (Richardson-Zaki), E_d = Phi^s (1/t_s - 1/t_l)(w^s - w^m) (the drag difference of the two sizes
  on the small grains' drift); the solid interaction II.40, t_ls = rho_p d_l^2 / (6 c eta^p) with
  eta^p = |tau|/|gdot| from the rheology profiles (III.8), i.e. t_ls~ = St^p = gdot~/(6 c |tau~|);
  the mixture pressure of Johnson & Jackson II.42 (P_0 = 0.05 Pa, Phi_min^Fric = 0.57,
  Phi_max = 0.635) and its partition p^s = (Phi^s/Phi) p^m (II.44).
- Closures by name from :mod:`model.closures` (the continuum section): ``guillard``, ``constant``,
  ``rousseau`` give F_l and c (:func:`model.closures.lift_function_continuum`,
  :func:`model.closures.drag_coefficient_continuum`). ``chassagne`` prescribes S_r and D and has no
  force form: a ValueError says so. mu = |tau~|/p^m (III.7) uses the model's own p^m; guillard's
  mu_c is the bed fields' one (the minimum of mu over the bed, see model.closures).

One time step (II.2.4, steps 1-8, in the order used here)
---------------------------------------------------------
5. Predictor: the mixture and fluid momentum at every face with the old pressures, the fluid-solid
   drag B implicit (a 2 x 2 system per face), inertia and momentum advection (first-order upwind,
   lagged), gravity; no p_f gradient.
6. Pressure equation: continuity (II.58) with the corrected velocities, d/dz(lambda_p dp_f/dz +
   lambda_m d(delta p^m)/dz) = d w*/dz, with the mixture's compaction delta p^m =
   dp^m/dPhi (Phi^{n+1} - Phi^n), Phi^{n+1} from step 1 with the corrected w^m. In 1D the total
   flux vanishes at the bottom, so continuity holds face by face; eliminating dp_f/dz there
   leaves (6a) a tridiagonal system for delta p^m, then (6b) the Poisson equation of A.19-A.21
   for p_f with A.3's boundary conditions (the bottom gradient balances the predicted flux,
   p_f = 0 in the top cell), tridiagonal too; both with :func:`scipy.linalg.solve_banded`.
7. Corrector: w^m, w^f from the pressure gradients (exact: the off-diagonal terms are lagged).
1. Mixture mass: Phi^{n+1} with the upwind fluxes Phi w^m^{n+1} (the fluxes of step 6).
   Then the small grains' momentum, implicit in w^s (inertia, fluid drag and the stiff granular
   drag Phi/t_ls: t_ls~ = St^p falls to 1e-8 at the bottom of the bed, 8 orders of magnitude
   below the time step), with the new w^m, w^f, p_f and p^m.
2. Small-grain mass: Phi^{s,n+1} with the upwind fluxes Phi^s w^s (explicit).
3.-4., 8. Phi^l = Phi - Phi^s, epsilon = 1 - Phi, w^l from II.47.

Boundary conditions: no velocity through the bottom face (all phases); p_f = 0 in the top cell;
no flux of the solids through the top face (see the departures).

Initial state: the bed at mechanical equilibrium: Phi(z) such that the discrete mixture momentum
balances, dp^m(Phi)/dz = -Phi (1 - R) cos theta with p^m = 0 at the bed surface (II.41 with the
local Phi; :func:`model.continuum.multiphase_scheme.equilibrium_bed`), solved to round-off so
that the rest state is an exact fixed point; Phi^s = phi^s Phi with phi^s the Gaussian layer of
:func:`model.continuum.setup.initial_layer` (peak 1 at z~0, mass N_s/r); all velocities 0.

Time step: adaptive, dt~ <= cfl / (max|w^s|/dz~ + 2 k_max/dz~^2) with the small-phase velocities
and the diffusivity k of the p^s-gradient term (the explicit limits of step 2); ``dt_max``
otherwise. A fixed ``dt_tilde`` above that limit stops with an UnstableRunError naming it; with
``check_limits=False`` the run goes on and stops as soon as a field is not finite or a volume
fraction leaves [0, Phi_max) (also an UnstableRunError naming the limits). Nothing is written
by the solver; :func:`model.continuum.outputs.write_results` writes complete results atomically.

Departures from the thesis' appendix A, and why
-----------------------------------------------
1. The mixture pressure p^m is implicit. A.12 evaluates p^m at Phi^{n+1} computed with w^m^n
   (step 1 before step 5): that is explicit in the compaction waves of the bed, whose speed is
   c = sqrt(Phi dp^m/dPhi / (rho_p Phi + rho_f Phi^2/eps)) = 25 sqrt(g d_l) at the bottom of the
   equilibrium bed: measured with ``mixture_pressure="explicit"`` (that order, kept as an
   option), stable up to dt~ = 0.0052 at 80 cells (dz~/c = 0.0050), 1.2e7 steps to t~ = 60000.
   Here step 6 solves p^m's increment with p_f (a linearised backward-Euler step of the
   compaction), so the time step is set by the segregation only (about 20 000 steps).
2. The small grains' momentum is solved multiplied by Phi^s (per unit volume), not divided by it
   as II.62/A.14 print it: where Phi^s -> 0 (most of the bed) the divided form has 0/0 terms,
   while the multiplied form gives the drift of a vanishing phase (w^s - w^m = t_ls/Phi times
   the forces), as II.70 does. II.62 as printed also misses the 1/Phi^s of the interaction terms
   and writes w^f/t_ls for the fluid drag w^f/t_s; the appendix's [A^sf], [A^sm] (K_ls) agree with
   the form used here, derived from II.37, II.38, II.40 and II.44. II.62/A.14 also write the
   segregation function F(mu) = 1/Phi + F_l(mu) (II.17) where II.40 and II.64 have the lift F_l:
   the 1/Phi (buoyancy) part is already in -dp^s/dz through the partition II.44, so F_l is used.
3. The small grains' momentum is solved after the mixture's correction, with the new w^m, w^f
   and p_f, instead of being corrected with its own [A^s]^-1 (A.4): w^s does not enter the
   continuity equation, and its granular drag Phi/t_ls is too stiff to lag w^m.
4. The fluid momentum is R eps Dw^f/Dt (non-conservative, as the text asks) instead of II.63's
   d(eps w^f)/dt + w^f d(eps w^f)/dz, and the fluid-solid drag of both phases is implicit in the
   mixture/fluid pair (B (w^f - w^m)); only the drift term E_d is lagged.
5. Momentum advection is explicit (lagged upwind) instead of implicit in [A^m], so the corrector
   is exact with one pressure solve (PISO's second corrector would change nothing). Measured:
   max(|w^m|, |w^f|) dt/dz <= 3e-5 in the comparison runs (``courant_mixture_fluid``).
6. The top face is closed to the solids (w^m = w^s = 0, hence w^f = 0 since the total volume flux
   vanishes at every face) instead of a zero-gradient condition: a zero gradient lets grains
   leave or enter through the top of the bed, and the mass of each phase would not be conserved
   to round-off. The advection-diffusion model has the same no-flux top.
7. The face fraction of the large grains in the lift term is taken from the cell the large grains
   leave (upwind for the large phase) instead of the interpolation of A.15: with the upwind Phi^s
   of the small grains' flux this makes the segregation flux S phi^s_above (1 - phi^s_below), a
   monotone flux that keeps 0 <= phi^s <= 1 where the layer is pure (the initial peak is 1).
8. The total flux of the continuity equation uses the upwind mixture fraction of the mass flux
   (epsilon = 1 - Phi^up), so the fluid's volume is conserved exactly with the solids'.
9. The upwind mass fluxes take the donor cell's minmod-limited linear reconstruction at the face
   (MUSCL) instead of its cell value (A.8's first-order upwind, ``reconstruction="first-order"``).
   The first-order fluxes diffuse the layer: measured against a converged advection-diffusion
   solution (MUSCL, 320 cells), the final profile differs by 11 % of the layer's mass for
   rousseau at 80 cells (halving with each refinement), against 1 % with the reconstruction. The
   reconstruction stays between the neighbours' values, so the fluxes keep the fractions in their
   bounds under the same time-step limit (cfl = 0.5).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from model.closures import ContinuumParameters, check_continuum_closure
from model.continuum.multiphase_scheme import (
    MultiphaseSettings,
    Problem,
    State,
    StepLimits,
    UnstableRunError,
    compaction_wave_speed,
    equilibrium_bed,
    johnson_jackson,
    make_problem,
    piso_step,
)
from model.continuum.outputs import ContinuumResult, coefficient_table, output_times, summarize
from model.continuum.setup import ContinuumConfig, FieldsAt, initial_layer, make_grid

__all__ = [
    "MultiphaseOutput",
    "MultiphaseSettings",
    "State",
    "UnstableRunError",
    "compaction_wave_speed",
    "equilibrium_bed",
    "initial_state",
    "integrate",
    "johnson_jackson",
    "make_problem",
    "multiphase_options",
    "run_multiphase",
]

#: the II.3 assumptions measured at every stored time (ratios over the layer's faces)
ASSUMPTIONS = (
    "w_m_ratio",  # max |Phi^s w^m| / max |Phi^s (w^s - w^m)|: the mixture's share of the flux
    "inertia_ratio",  # max |Phi^s Dw^s/Dt| / max |granular drag|
    "fluid_drag_ratio",  # max |Phi^s/t_s (w^f - w^s)| / max |granular drag|
    "Phi_change",  # max |Phi(t) - Phi(0)| over the bed
)


def initial_state(pb: Problem, phi_s0: np.ndarray | None = None) -> State:
    """The bed at mechanical equilibrium (II.41) at rest with the small-grain share ``phi_s0``
    (default: the Gaussian layer of :func:`model.continuum.setup.initial_layer`)."""
    Phi, pm = equilibrium_bed(pb)
    if phi_s0 is None:
        grid = make_grid(pb.config, pb.n)
        phi_s0 = initial_layer(pb.config, grid)
    phi_s0 = np.asarray(phi_s0, dtype=float)
    if phi_s0.shape != (pb.n,):
        raise ValueError(f"phi_s0 has shape {phi_s0.shape}; the grid has {pb.n} cells")
    if np.any(phi_s0 < 0) or np.any(phi_s0 > 1):
        raise ValueError("phi_s0 (the small grains' share of the solids) must be in [0, 1]")
    z = np.zeros(pb.n + 1)
    return State(0.0, Phi, phi_s0 * Phi, z.copy(), z.copy(), z.copy(), np.zeros(pb.n), pm)


@dataclass
class MultiphaseOutput:
    """States at the requested times, the II.3 diagnostics and the run's statistics."""

    times: np.ndarray
    states: list[State]
    assumptions: pd.DataFrame  # t_tilde and the ASSUMPTIONS at every stored time after t = 0
    masses: pd.DataFrame  # t_tilde, small, large, solids, fluid (integrals of the fractions)
    n_steps: int
    n_retries: int
    dt_min: float
    dt_max: float
    courant_mixture_fluid: float  # max over the steps of max(|w^m|, |w^f|) dt/dz
    wall_s: float


def _limits_message(lim: StepLimits, dt: float, pb: Problem, exceeded: bool = True) -> str:
    which = "CFL (advection)" if lim.dt_cfl <= lim.dt_diffusion else "diffusion"
    verb = "exceeds" if exceeded else "is set by"
    return (
        f"dt~ = {dt:.4g} {verb} the stability limit of the explicit small-grain transport "
        f"dt~ <= cfl / (max|w^s|/dz~ + 2 k_max/dz~^2) = {lim.dt_limit:.4g} (cfl = "
        f"{pb.settings.cfl:g}, dz~ = {pb.dz:.4g}; CFL alone {lim.dt_cfl:.4g} with max|w^s| = "
        f"{lim.w_s_max:.3g}, diffusion alone {lim.dt_diffusion:.4g} with k_max = "
        f"{lim.k_max:.3g}; the {which} limit dominates)"
        + (": lower dt_tilde or use fewer cells" if exceeded else "")
    )


def _compaction_message(pb: Problem, c: float, dt: float) -> str:
    return (
        f"with mixture_pressure='explicit' (the appendix's order) dt~ = {dt:.4g} must stay below "
        f"the compaction-wave limit dz~/max c = {pb.dz / c:.4g} (dz~ = {pb.dz:.4g}, max c = "
        f"{c:.3g} sqrt(g d_l)); use mixture_pressure='implicit' or a smaller dt_tilde"
    )


def _check_state(pb: Problem, s: State, dt: float, lim: StepLimits | None, c_max: float) -> None:
    arrays = {
        "Phi": s.Phi,
        "Phi^s": s.Phi_s,
        "w^m": s.w_m,
        "w^f": s.w_f,
        "w^s": s.w_s,
        "p_f": s.p_f,
        "p^m": s.p_m,
    }
    problem = None
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            problem = f"{name} is not finite (NaN or infinity)"
            break
    tol = pb.settings.negative_tolerance
    if problem is None:
        if np.any(s.Phi >= pb.settings.phi_max):
            problem = f"Phi reached the Johnson-Jackson Phi_max = {pb.settings.phi_max}"
        elif np.any(s.Phi_s < -tol):
            problem = f"Phi^s < 0 (min {s.Phi_s.min():.3g})"
        elif np.any(s.Phi - s.Phi_s < -tol):
            problem = f"Phi^l < 0 (min {(s.Phi - s.Phi_s).min():.3g})"
    if problem is None:
        return
    extra = _limits_message(lim, dt, pb) if lim is not None else f"dt~ = {dt:.4g}"
    if pb.settings.mixture_pressure == "explicit":
        extra = _compaction_message(pb, c_max, dt) + "; " + extra
    raise UnstableRunError(
        f"multiphase: the run became unstable at t~ = {s.t:.6g}: {problem}. {extra}. "
        "No results were written."
    )


def _assumptions(s: State, prev: State, terms: dict[str, np.ndarray], layer: float) -> list[float]:
    sel = terms["phi_face"] > layer
    if not np.any(sel):
        return [math.nan] * len(ASSUMPTIONS)
    Psw = terms["Phi_s_face"][sel]
    wm, ws = s.w_m[1:-1][sel], s.w_s[1:-1][sel]
    drift = np.max(np.abs(Psw * (ws - wm)))
    drag = np.max(np.abs(terms["granular_drag"][sel]))

    def ratio(a: np.ndarray, b: float) -> float:
        return float(np.max(np.abs(a)) / b) if b > 0 else math.nan

    return [
        ratio(Psw * wm, drift),
        ratio(terms["inertia"][sel], drag),
        ratio(terms["fluid_drag"][sel], drag),
        float(np.max(np.abs(s.Phi - prev.Phi))),
    ]


def integrate(
    pb: Problem,
    state0: State,
    times: np.ndarray,
    *,
    progress: bool = False,
    layer_threshold: float = 1e-3,
) -> MultiphaseOutput:
    """Run the PISO scheme from ``state0`` and return the states at ``times``.

    Parameters
    ----------
    pb : Problem
        From :func:`make_problem`.
    state0 : State
        Initial state at t~ = times[0] (e.g. :func:`initial_state`).
    times : ndarray
        Increasing output times t~; each is hit exactly.
    progress : bool
        A tqdm bar over t~.
    layer_threshold : float
        The II.3 diagnostics use the faces where phi^s exceeds this.
    """
    st = pb.settings
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 1 or np.any(np.diff(times) <= 0):
        raise ValueError("times must be a non-empty, strictly increasing 1-D array")
    if abs(times[0] - state0.t) > 1e-12 * max(1.0, abs(times[0])):
        raise ValueError(f"times[0] = {times[0]} differs from the state's t~ = {state0.t}")
    s = state0.copy()
    s0 = state0
    c_max = float(np.max(compaction_wave_speed(pb, s.Phi)))
    if st.mixture_pressure == "explicit" and st.check_limits:
        if st.dt_tilde is None or st.dt_tilde > pb.dz / c_max:
            raise UnstableRunError(
                "multiphase: " + _compaction_message(pb, c_max, st.dt_tilde or 0)
            )
    out_states = [s.copy()]
    diag_rows: list[list[float]] = []
    mass_rows = [_masses(s, pb.dz)]
    dt_adapt = st.dt_tilde if st.dt_tilde is not None else st.dt_first
    n_steps = n_retries = 0
    dt_lo, dt_hi = math.inf, 0.0
    courant = 0.0
    tic = time.perf_counter()
    bar = tqdm(
        total=float(times[-1] - times[0]),
        disable=not progress,
        unit="t~",
        desc=f"multiphase ({pb.closure})",
        leave=False,
        mininterval=0.5,
    )
    try:
        for k in range(1, times.size):
            while s.t < times[k]:
                remaining = times[k] - s.t
                dt = min(dt_adapt, remaining)
                last = dt >= remaining * (1 - 1e-12)
                if last:
                    dt = remaining
                new, lim, terms = piso_step(pb, s, dt)
                if st.dt_tilde is None:
                    tries = 0
                    while dt > lim.dt_limit and tries < 20:
                        dt = 0.9 * lim.dt_limit
                        last = False
                        new, lim, terms = piso_step(pb, s, dt)
                        tries += 1
                        n_retries += 1
                    dt_adapt = min(st.dt_max, 0.95 * lim.dt_limit, 2.0 * max(dt, dt_adapt))
                elif st.check_limits and dt > lim.dt_limit:
                    raise UnstableRunError(
                        f"multiphase at t~ = {s.t:.6g} (fixed dt_tilde = {st.dt_tilde:g}, "
                        "shortened only to land on the stored times): "
                        + _limits_message(lim, dt, pb)
                    )
                _check_state(pb, new, dt, lim, c_max)
                if last:
                    new.t = float(times[k])
                s = new
                n_steps += 1
                dt_lo, dt_hi = min(dt_lo, dt), max(dt_hi, dt)
                wmf = max(float(np.max(np.abs(s.w_m))), float(np.max(np.abs(s.w_f))))
                courant = max(courant, wmf * dt / pb.dz)
                bar.update(dt)
                step_dt = st.dt_tilde if st.dt_tilde is not None else min(lim.dt_limit, st.dt_max)
                projected = n_steps + (times[-1] - s.t) / step_dt
                if n_steps >= st.max_steps or projected > st.max_steps:
                    raise UnstableRunError(
                        f"multiphase at t~ = {s.t:.6g}: the run would need about "
                        f"{projected:.3g} steps at the current time step dt~ = {step_dt:.3g}, "
                        f"more than max_steps = {st.max_steps}. "
                        + _limits_message(lim, step_dt, pb, exceeded=False)
                        + ": use fewer cells, or raise max_steps if that is wanted"
                    )
            out_states.append(s.copy())
            diag_rows.append([s.t, *_assumptions(s, s0, terms, layer_threshold)])
            mass_rows.append(_masses(s, pb.dz))
    finally:
        bar.close()
    return MultiphaseOutput(
        times=times,
        states=out_states,
        assumptions=pd.DataFrame(diag_rows, columns=["t_tilde", *ASSUMPTIONS]),
        masses=pd.DataFrame(mass_rows, columns=["t_tilde", "small", "large", "solids", "fluid"]),
        n_steps=n_steps,
        n_retries=n_retries,
        dt_min=dt_lo,
        dt_max=dt_hi,
        courant_mixture_fluid=courant,
        wall_s=time.perf_counter() - tic,
    )


def _masses(s: State, dz: float) -> list[float]:
    small = float(np.sum(s.Phi_s) * dz)
    solids = float(np.sum(s.Phi) * dz)
    return [s.t, small, float(np.sum(s.Phi - s.Phi_s) * dz), solids, float(np.sum(1 - s.Phi) * dz)]


def mass_errors(masses: pd.DataFrame) -> dict[str, float]:
    """Largest relative change of each phase's integral over the run."""
    out = {}
    for col in ("small", "large", "solids", "fluid"):
        m = masses[col].to_numpy()
        out[col] = float(np.max(np.abs(m - m[0])) / abs(m[0])) if m[0] != 0 else 0.0
    return out


def live_fields(pb: Problem, s: State) -> FieldsAt:
    """p^m, dp^m/dz, mu, I of the multi-phase state at the cell centres (for the coefficients)."""
    p = s.p_m
    return FieldsAt(
        z=pb.z_centres,
        p_tilde=p,
        dp_dz=np.gradient(p, pb.dz),
        gdot_tilde=pb.gdot_c,
        tau_tilde=pb.tau_c,
        mu=pb.tau_c / p,
        I=pb.gdot_c / np.sqrt(p),
        mu_bed_min=pb.mu_bed_min,
    )


def multiphase_options(pairs: list[str] | None) -> dict[str, Any]:
    """``NAME=VALUE`` strings (the command line's ``--mp-set``) -> MultiphaseSettings overrides.

    Numbers, ``true``/``false`` for ``check_limits``, ``none`` for ``dt_tilde``, names for
    ``mixture_pressure`` and ``reconstruction``; validated by building the settings once.
    """
    fields = {f.name: f for f in dataclasses.fields(MultiphaseSettings)}
    out: dict[str, Any] = {}
    for item in pairs or []:
        name, sep, text = (x.strip() for x in item.partition("="))
        if not sep or name not in fields:
            raise ValueError(
                f"--mp-set {item!r}: expected NAME=VALUE with NAME one of {', '.join(fields)}"
            )
        default = fields[name].default
        if isinstance(default, bool):
            if text.lower() not in ("true", "false"):
                raise ValueError(f"--mp-set {name}={text}: expected true or false")
            out[name] = text.lower() == "true"
        elif isinstance(default, str):
            out[name] = text
        elif default is None and text.lower() == "none":
            out[name] = None
        else:
            try:
                out[name] = int(text) if isinstance(default, int) else float(text)
            except ValueError as exc:
                raise ValueError(f"--mp-set {name}={text}: expected a number") from exc
    MultiphaseSettings(**out)  # the settings' own validation, before any computing
    return out


def run_multiphase(
    config: ContinuumConfig | None = None,
    *,
    closure: str = "rousseau",
    params: ContinuumParameters | None = None,
    t_end: float = 60000.0,
    settings: MultiphaseSettings | None = None,
    n_times: int = 100,
    n_profiles: int = 25,
    t_first: float = 1.0,
    fit_t_min: float = 1000.0,
    progress: bool = False,
    **setting_overrides: Any,
) -> ContinuumResult:
    """Run the three-phase model for a configuration and a named closure (library twin of
    ``python -m model continuum --solver multiphase``).

    Parameters
    ----------
    config : ContinuumConfig, optional
        Thesis III.1 by default.
    closure : {"guillard", "constant", "rousseau"}
        ``chassagne`` has no force form and is refused.
    params : ContinuumParameters, optional
        Closure constants.
    t_end : float
        Final time t~.
    settings : MultiphaseSettings, optional
        Fluid viscosity, Johnson-Jackson constants, time-step control; keyword arguments named
        like its fields (e.g. ``dt_tilde=0.5``) override single fields.
    n_times, n_profiles, t_first, fit_t_min : see :func:`model.continuum.outputs.output_times`
        and :func:`model.continuum.outputs.summarize`.
    progress : bool
        A tqdm bar over t~.

    Returns
    -------
    ContinuumResult
        ``solver="multiphase"``; ``phi`` is phi^s = Phi^s/Phi. ``summary`` adds the mass error of
        each phase (``mass_error`` is their maximum), the II.3 assumptions measured after
        ``fit_t_min`` and over the whole run, and the time-step statistics.
    """
    config = ContinuumConfig() if config is None else config
    params = ContinuumParameters() if params is None else params
    check_continuum_closure(closure, force_form=True)
    settings = MultiphaseSettings() if settings is None else settings
    if setting_overrides:
        try:
            settings = settings.replace(**setting_overrides)
        except TypeError as exc:
            raise TypeError(f"run_multiphase: unknown option ({exc})") from exc
    grid = make_grid(config)
    pb = make_problem(config, closure, params, settings, grid)
    s0 = initial_state(pb)
    times, profile_index = output_times(t_end, n_times, n_profiles, t_first)
    out = integrate(pb, s0, times, progress=progress)
    phi = np.array([s.phi_s for s in out.states])
    final = out.states[-1]
    coeffs = coefficient_table(closure, final.phi_s, config, params, live_fields(pb, final))
    errors = mass_errors(out.masses)
    a = out.assumptions
    late = a[a["t_tilde"] >= fit_t_min]
    solver_info: dict[str, Any] = {
        "settings": settings.to_dict(),
        "scheme": "PISO (II.2.4, appendix A) with the mixture pressure implicit; see "
        "model/continuum/multiphase.py for the departures",
        "n_retries": out.n_retries,
        "dt_min": out.dt_min,
        "dt_max": out.dt_max,
        "courant_mixture_fluid": out.courant_mixture_fluid,
        "t_l_tilde": pb.t_l0 * (1 - s0.Phi.mean()) ** settings.hindrance_exponent,
        "t_s_tilde": pb.t_s0 * (1 - s0.Phi.mean()) ** settings.hindrance_exponent,
        "Phi_bed_mean": float(s0.Phi.mean()),
        "Phi_bed_range": [float(s0.Phi.min()), float(s0.Phi.max())],
        "notes": [
            "Phi(z) of the bed is the Johnson-Jackson equilibrium (II.41, II.42), not "
            "config.material.phi_max (which enters rousseau's F_0 only)",
            "p^m is the model's own mixture pressure; a rheology p~ profile is not used"
            if config.rheology.p is not None
            else "p^m is the model's own mixture pressure (II.42), not II.65",
        ],
        "final_fields": {
            "centres": {
                "z_tilde": grid.centres.tolist(),
                "Phi": final.Phi.tolist(),
                "Phi_s": final.Phi_s.tolist(),
                "p_m_tilde": final.p_m.tolist(),
                "p_f_tilde": final.p_f.tolist(),
            },
            "faces": {
                "z_tilde": grid.faces.tolist(),
                "w_m": final.w_m.tolist(),
                "w_f": final.w_f.tolist(),
                "w_s": final.w_s.tolist(),
                "w_l": final.w_l().tolist(),
            },
        },
        "assumptions": a.to_dict(orient="list"),
        "masses": out.masses.to_dict(orient="list"),
    }
    result = ContinuumResult(
        config=config,
        params=params,
        closure=closure,
        solver="multiphase",
        z_tilde=grid.centres,
        dz_tilde=grid.dz,
        times_tilde=times,
        phi=phi,
        profile_index=profile_index,
        coefficients=coeffs,
        solver_info=solver_info,
    )
    summary = summarize(result, n_steps=out.n_steps, wall_s=out.wall_s, fit_t_min=fit_t_min)
    summary["mass_error_phi_s_share"] = summary["mass_error"]
    summary["mass_error_by_phase"] = errors
    summary["mass_error"] = max(errors.values())
    summary["assumptions_II3_after_fit_t_min"] = {
        c: float(late[c].max()) if len(late) else None for c in ASSUMPTIONS
    }
    summary["assumptions_II3_whole_run"] = {c: float(a[c].max()) for c in ASSUMPTIONS}
    result.summary = summary
    return result
