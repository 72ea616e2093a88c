"""The advection-diffusion model of size segregation, thesis eq. II.71.

    d phi/dt~ + d(S_r phi (1 - phi))/dz~ = d(D d phi/dz~)/dz~,   0 < z~ < h~,

with phi = phi^s the small grains' share of the solids, S_r(z~) < 0 and D(z~, phi) from a named
closure (:func:`model.closures.segregation_coefficients`), and no flux through the bottom and the
top of the bed.

Discretisation (finite volumes on the cells of :class:`model.continuum.setup.Grid`)
----------------------------------------------------------------------------------------------
- Cell averages phi_j; fluxes at the n - 1 interior faces; both boundary fluxes are exactly zero,
  so the sum of phi_j dz~ (the mass) changes only by round-off.
- Advection: the exact Godunov flux of f(u) = s u (1 - u) with s = S_r at the face: the minimum
  of f over [u_L, u_R] if u_L <= u_R, the maximum over [u_R, u_L] otherwise (f is a parabola, so
  the extremum is at an end or at u = 1/2). Exact for either sign of s (a user's guillard mu_c can
  make S_r > 0). First order in space with the cell averages as face states (default, as the
  thesis); ``reconstruction="muscl"`` takes minmod-limited linear reconstructions instead (second
  order where smooth, measured 1.9-2.0 on the logistic steady state).
- Diffusion: central, D evaluated at the face with the closure's face fields and the arithmetic
  mean of the two neighbouring phi.
- Coefficients at the faces from the bed fields at the faces (S_r, D are pointwise functions of
  z~ and phi).

Time integration (``time_scheme``)
----------------------------------
``implicit`` (default): the semi-discrete system is stiff (D/dz~^2 and the advective rate
    |S_r|/dz~ are largest at the top of the bed, while the layer's time scale grows like t~), so
    it is integrated with SciPy's variable-order BDF and the analytic tridiagonal Jacobian.
    Measured (docs/continuum.md): 0.3-0.4 s to t~ = 60000 at 80 cells (500-800 steps), against
    0.5 s (rousseau) to 9 s (chassagne, 60000 steps) for the explicit scheme, with the same
    profiles to within the explicit scheme's own first-order time error (2e-3 in phi). Every BDF
    update is a combination of past states and of divergences of fluxes, so the mass is conserved
    to round-off (measured <= 1e-15 relative).
``explicit``: forward Euler under the combined CFL and diffusion limit
    dt~ <= cfl / (max|f'|/dz~ + 2 max D_eff/dz~^2), monotone and positivity preserving; kept as a
    check of the implicit scheme and for the pure-advection tests.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.integrate import BDF
from tqdm.auto import tqdm

from model.closures import (
    ContinuumParameters,
    check_continuum_closure,
    diffusion_derivative,
    segregation_coefficients,
)
from model.continuum.outputs import ContinuumResult, coefficient_table, output_times, summarize
from model.continuum.setup import (
    ContinuumConfig,
    Grid,
    GridFields,
    bed_fields,
    initial_layer,
    make_grid,
)

__all__ = [
    "RECONSTRUCTIONS",
    "TIME_SCHEMES",
    "Coefficients",
    "SolveOutput",
    "closure_coefficients",
    "constant_coefficients",
    "godunov_flux",
    "run_advection_diffusion",
    "solve",
]

TIME_SCHEMES = ("implicit", "explicit")
RECONSTRUCTIONS = ("first-order", "muscl")

#: coefficients(phi at the interior faces) -> (S_r, D, dD/dphi) at the interior faces
Coefficients = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def closure_coefficients(
    closure: str, config: ContinuumConfig, params: ContinuumParameters, fields: GridFields
) -> Coefficients:
    """The closure's S_r, D and dD/dphi at the interior faces, as a function of face phi."""
    check_continuum_closure(closure)
    ff = fields.faces

    def coefficients(phi_face: np.ndarray):
        S_r, D = segregation_coefficients(closure, phi_face, ff, config, params)
        return S_r, D, diffusion_derivative(closure, phi_face, ff, config, params)

    return coefficients


def constant_coefficients(S_r: float, D: float, n_faces: int) -> Coefficients:
    """Constant S_r and D at every face (the closed-form tests)."""
    s, d, z = np.full(n_faces, float(S_r)), np.full(n_faces, float(D)), np.zeros(n_faces)
    return lambda phi_face: (s, d, z)


def godunov_flux(
    s: np.ndarray, uL: np.ndarray, uR: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Godunov flux of f(u) = s u (1 - u) and its derivatives with respect to u_L and u_R.

    The exact solution of the Riemann problem at the face: min of f on [u_L, u_R] when
    u_L <= u_R, max of f on [u_R, u_L] otherwise. Ties go to the end states, so the derivative is
    f'(u_L), f'(u_R), or 0 when the transonic state u = 1/2 is taken.
    """
    uc = np.clip(0.5, np.minimum(uL, uR), np.maximum(uL, uR))
    cand = np.stack([s * uL * (1.0 - uL), s * uR * (1.0 - uR), s * uc * (1.0 - uc)])
    pick = np.where(uL <= uR, np.argmin(cand, axis=0), np.argmax(cand, axis=0))
    F = np.take_along_axis(cand, pick[None], axis=0)[0]
    dL = np.where(pick == 0, s * (1.0 - 2.0 * uL), 0.0)
    dR = np.where(pick == 1, s * (1.0 - 2.0 * uR), 0.0)
    return F, dL, dR


@dataclass
class _System:
    coefficients: Coefficients
    dz: float
    reconstruction: str = "first-order"
    n_rhs: int = 0
    n_jac: int = 0

    def face_states(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States either side of the interior faces: the cell values, or MUSCL's minmod-limited
        linear reconstruction (flat in the two end cells)."""
        if self.reconstruction == "first-order":
            return phi[:-1], phi[1:]
        d = np.diff(phi)
        slope = np.zeros_like(phi)
        a, b = d[:-1], d[1:]
        slope[1:-1] = np.where(a * b > 0, np.sign(a) * np.minimum(np.abs(a), np.abs(b)), 0.0)
        return phi[:-1] + 0.5 * slope[:-1], phi[1:] - 0.5 * slope[1:]

    def fluxes(self, phi: np.ndarray, jac: bool = False):
        uL, uR = phi[:-1], phi[1:]
        s, D, dD = self.coefficients(0.5 * (uL + uR))
        # the Jacobian is that of the first-order flux also under MUSCL: an approximation that
        # BDF's Newton iteration tolerates (it only sets the convergence rate)
        F, aL, aR = godunov_flux(s, *self.face_states(phi))
        grad = (uR - uL) / self.dz
        total = F - D * grad
        if not jac:
            return total, s, D, dD
        # d(total)/du_L and d(total)/du_R (the face mean enters D with weight 1/2)
        bL = aL - 0.5 * dD * grad + D / self.dz
        bR = aR - 0.5 * dD * grad - D / self.dz
        return total, bL, bR

    def rhs(self, t: float, phi: np.ndarray) -> np.ndarray:
        return self.divergence(self.fluxes(phi)[0])

    def divergence(self, total: np.ndarray) -> np.ndarray:
        """-d(flux)/dz~ per cell from the interior-face fluxes (one right-hand side evaluation)."""
        self.n_rhs += 1
        out = np.empty(total.size + 1)
        # no flux at both ends: the boundary faces carry exactly 0
        out[0] = -total[0]
        out[1:-1] = -(total[1:] - total[:-1])
        out[-1] = total[-1]
        return out / self.dz

    def jacobian(self, t: float, phi: np.ndarray) -> sp.csc_matrix:
        self.n_jac += 1
        _, bL, bR = self.fluxes(phi, jac=True)
        n = phi.size
        diag = np.zeros(n)
        diag[:-1] -= bL
        diag[1:] += bR
        return sp.diags(
            [bL / self.dz, diag / self.dz, -bR / self.dz], [-1, 0, 1], shape=(n, n), format="csc"
        )


@dataclass
class SolveOutput:
    """States at the requested times and the integrator's statistics."""

    times: np.ndarray
    phi: np.ndarray  # (len(times), n_cells)
    n_steps: int
    n_rhs: int
    n_jac: int
    wall_s: float
    time_scheme: str


def solve(
    phi0: np.ndarray,
    grid: Grid,
    coefficients: Coefficients,
    times: np.ndarray,
    *,
    time_scheme: str = "implicit",
    reconstruction: str = "first-order",
    rtol: float = 1e-6,
    atol: float = 1e-10,
    cfl: float = 0.9,
    max_steps: int = 10_000_000,
    progress: bool = False,
) -> SolveOutput:
    """Integrate II.71 from ``phi0`` at t~ = times[0] and return phi at every time of ``times``.

    Parameters
    ----------
    phi0 : ndarray
        Initial cell averages (n_cells) [-].
    grid : Grid
    coefficients : callable
        Face phi -> (S_r, D, dD/dphi) at the interior faces; see :func:`closure_coefficients`.
    times : ndarray
        Increasing output times t~, the first is the start.
    time_scheme : {"implicit", "explicit"}
    reconstruction : {"first-order", "muscl"}
        Face states of the Godunov flux: the cell averages (first order, default), or MUSCL's
        minmod-limited slopes (second order where smooth; the explicit scheme then takes Heun's
        SSP Runge-Kutta 2 at half the time step).
    rtol, atol : float
        Tolerances of the implicit BDF integrator (on phi, which is O(1)).
    cfl : float
        Safety factor (< 1) of the explicit scheme's combined CFL and diffusion limit.
    max_steps : int
        The explicit scheme stops with a RuntimeError beyond this.
    progress : bool
        A tqdm bar over t~.
    """
    if time_scheme not in TIME_SCHEMES:
        raise ValueError(f"time_scheme {time_scheme!r}: expected one of {', '.join(TIME_SCHEMES)}")
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 1 or np.any(np.diff(times) <= 0):
        raise ValueError("times must be a non-empty, strictly increasing 1-D array")
    phi = np.array(phi0, dtype=float)
    if phi.shape != (grid.n,):
        raise ValueError(f"phi0 has shape {phi.shape}; the grid has {grid.n} cells")
    if not (0 < cfl < 1):
        raise ValueError(f"cfl = {cfl} must be in (0, 1)")
    if reconstruction not in RECONSTRUCTIONS:
        raise ValueError(
            f"reconstruction {reconstruction!r}: expected one of {', '.join(RECONSTRUCTIONS)}"
        )
    system = _System(coefficients, grid.dz, reconstruction)
    muscl = reconstruction == "muscl"
    out = np.empty((times.size, grid.n))
    out[0] = phi
    tic = time.perf_counter()
    bar = tqdm(
        total=float(times[-1] - times[0]),
        disable=not progress,
        unit="t~",
        desc=f"advection-diffusion ({time_scheme})",
        leave=False,
    )
    n_steps = 0
    t = float(times[0])
    if times.size > 1 and time_scheme == "implicit":
        solver = BDF(
            system.rhs, t, phi, float(times[-1]), rtol=rtol, atol=atol, jac=system.jacobian
        )
        k = 1
        while k < times.size:
            msg = solver.step()
            if solver.status == "failed":
                raise RuntimeError(f"the implicit integrator failed at t~ = {solver.t:.6g}: {msg}")
            n_steps += 1
            bar.update(solver.t - t)
            t = solver.t
            if times[k] <= t:
                dense = solver.dense_output()
                while k < times.size and times[k] <= t:
                    out[k] = dense(times[k]) if times[k] < t else solver.y
                    k += 1
    elif times.size > 1:
        for k in range(1, times.size):
            while t < times[k]:
                total, s, D, dD = system.fluxes(phi)  # for dt, and the update at phi
                uL, uR = phi[:-1], phi[1:]
                speed = np.abs(s) * np.maximum(np.abs(1 - 2 * uL), np.abs(1 - 2 * uR))
                if muscl:  # reconstructed states reach further: bound |1 - 2u| by 1
                    speed = np.abs(s)
                d_eff = np.abs(D) + 0.5 * np.abs(dD * (uR - uL))
                rate = np.max(speed) / grid.dz + 2.0 * np.max(d_eff) / grid.dz**2
                dt = (0.5 if muscl else 1.0) * cfl / rate if rate > 0 else np.inf
                dt = min(dt, times[k] - t)
                if muscl:  # Heun / SSP-RK2 keeps MUSCL's limiter effective in time
                    stage = phi + dt * system.divergence(total)
                    phi = 0.5 * (phi + stage + dt * system.rhs(t + dt, stage))
                else:
                    phi = phi + dt * system.divergence(total)
                t = times[k] if dt == times[k] - t else t + dt
                n_steps += 1
                bar.update(dt)
                if n_steps > max_steps:
                    raise RuntimeError(
                        f"explicit scheme: more than {max_steps} steps before t~ = {t:.6g} "
                        "(use time_scheme='implicit')"
                    )
            out[k] = phi
    bar.close()
    if not np.all(np.isfinite(out)):
        raise RuntimeError("the solution is not finite (NaN or infinity); results not written")
    return SolveOutput(
        times=times,
        phi=out,
        n_steps=n_steps,
        n_rhs=system.n_rhs,
        n_jac=system.n_jac,
        wall_s=time.perf_counter() - tic,
        time_scheme=time_scheme,
    )


def run_advection_diffusion(
    config: ContinuumConfig | None = None,
    *,
    closure: str = "rousseau",
    params: ContinuumParameters | None = None,
    t_end: float = 60000.0,
    time_scheme: str = "implicit",
    reconstruction: str = "first-order",
    rtol: float = 1e-6,
    atol: float = 1e-10,
    cfl: float = 0.9,
    n_times: int = 100,
    n_profiles: int = 25,
    t_first: float = 1.0,
    fit_t_min: float = 1000.0,
    progress: bool = False,
) -> ContinuumResult:
    """Run II.71 for a configuration and a named closure; the library twin of the CLI.

    Parameters
    ----------
    config : ContinuumConfig, optional
        Thesis III.1 by default.
    closure : {"guillard", "constant", "rousseau", "chassagne"}
    params : ContinuumParameters, optional
        Closure constants (defaults of :class:`model.closures.ContinuumParameters`).
    t_end : float
        Final dimensionless time t~ (60000 in III.3).
    time_scheme : {"implicit", "explicit"}
        See the module docstring.
    reconstruction : {"first-order", "muscl"}
        Godunov with cell averages (the thesis' scheme, default) or MUSCL (second order).
    rtol, atol, cfl : float
        Tolerances of the implicit scheme; safety factor of the explicit one.
    n_times, n_profiles : int
        Log-spaced output times between ``t_first`` and ``t_end`` (plus t~ = 0) for z_c, and the
        number of them written as profiles (including the last).
    fit_t_min : float
        The log fit z_c = -a1 ln t~ + b (III.2) uses t~ >= fit_t_min.
    progress : bool
        A tqdm bar.

    Returns
    -------
    ContinuumResult
    """
    config = ContinuumConfig() if config is None else config
    params = ContinuumParameters() if params is None else params
    check_continuum_closure(closure)
    grid = make_grid(config)
    fields = bed_fields(config, grid)
    phi0 = initial_layer(config, grid)
    times, profile_index = output_times(t_end, n_times, n_profiles, t_first)
    sol = solve(
        phi0,
        grid,
        closure_coefficients(closure, config, params, fields),
        times,
        time_scheme=time_scheme,
        reconstruction=reconstruction,
        rtol=rtol,
        atol=atol,
        cfl=cfl,
        progress=progress,
    )
    coeffs = coefficient_table(closure, sol.phi[-1], config, params, fields.centres)
    solver_info: dict[str, Any] = {
        "time_scheme": time_scheme,
        "rtol": rtol,
        "atol": atol,
        "cfl": cfl,
        "n_rhs": sol.n_rhs,
        "n_jac": sol.n_jac,
        "reconstruction": reconstruction,
        "flux": "Godunov (exact Riemann solver) on "
        + ("cell averages, first order" if reconstruction == "first-order" else "MUSCL minmod")
        + "; central diffusion",
    }
    result = ContinuumResult(
        config=config,
        params=params,
        closure=closure,
        solver="advection-diffusion",
        z_tilde=grid.centres,
        dz_tilde=grid.dz,
        times_tilde=sol.times,
        phi=sol.phi,
        profile_index=profile_index,
        coefficients=coeffs,
        solver_info=solver_info,
    )
    result.summary = summarize(result, n_steps=sol.n_steps, wall_s=sol.wall_s, fit_t_min=fit_t_min)
    return result
