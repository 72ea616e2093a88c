"""Lagrangian equations of the intruder (thesis II.26-II.27, IV.6-IV.7, IV.10-IV.11) and solver.

Dimensionless variables (tilde dropped): lengths d_l, velocities W = sqrt(g d_l), times
sqrt(d_l / g), pressures rho_p g d_l; z upward, measured from the bed line (z < 0 in the bed),
x streamwise::

    dx/dt = u,  dz/dt = w
    du/dt = k (u_s(z) - u) - beta k u_s(z)          (IV.6, IV.10; k = 1 / St)
    dw/dt = -k w + f,   f = F_l G,   G = phi_max (rho_p - rho_f) / rho_p = -dp/dz   (IV.7, IV.11)

with St = rho_p d_l W / (6 c eta) (II.23), eta = mu p / gdot from the measured shear rate and
mu = mu(I_s) (IV.8) evaluated with the bed grains' inertial number I_s (d_s).

Solver
------
Deep in the bed St is tiny (k ~ 1e3-1e6 and more): the velocities relax within St onto the slow
manifold u = (1 - beta) u_s, w = St F_l G, whose own variation time is ~ lambda / w. The
dimensionless ratio of both, eps = St |w| max(|d ln u_s/dz|, |d ln w_slow/dz|), measures the
error of the slow-manifold reduction (the O(eps) lag of the velocities). ``method="auto"``:

1. while eps < ``eps_switch`` (default 1e-2) the reduced ODE is used. Its velocities depend on z
   only, so t(z) and x(z) are quadratures, computed on a depth grid with a log-linear
   ("exponential") trapezoid rule that is exact for piecewise-exponential integrands; the grid
   is refined until t and x change by less than ``rtol``;
2. from there to the bed line (where the pressure, hence k, vanishes and inertia matters) the
   full equations are integrated with an implicit Radau IIA scheme and an analytic Jacobian,
   starting on the slow manifold. If the start itself is off the manifold (given initial
   velocities) or eps > eps_switch already, the whole path is integrated with the implicit
   scheme.

``method="full"`` integrates the full equations all the way (stiff, slower); ``method="slow"``
the reduced ODE all the way (fast, inexact in the last fraction of a diameter).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from flume import rheology
from flume.material import Material
from model.closures import (
    ModelParameters,
    check_closure,
    drag_coefficient,
    lift_function,
    lift_function_scalar,
)
from model.intruder.inputs import ExponentialProfile, MeasuredProfile

__all__ = [
    "ConstantFields",
    "Fields",
    "IntruderFields",
    "SolverOptions",
    "integrate",
]

log = logging.getLogger(__name__)

METHODS = ("auto", "full", "slow")
SOLVERS = ("Radau", "BDF", "LSODA")


@dataclass(frozen=True)
class SolverOptions:
    """Numerical options of :func:`integrate` (see the module docstring).

    Attributes
    ----------
    method : {"auto", "full", "slow"}
        Slow-manifold quadrature and/or the full equations.
    solver : {"Radau", "BDF", "LSODA"}
        Implicit scheme of SciPy's solve_ivp for the full equations.
    rtol : float
        Relative tolerance of both the quadrature refinement and the implicit solver [-].
    eps_switch : float
        Slow-manifold error indicator above which ``auto`` switches to the full equations [-].
    """

    method: str = "auto"
    solver: str = "LSODA"
    rtol: float = 1e-6
    eps_switch: float = 1e-2

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method = {self.method!r}; expected one of {', '.join(METHODS)}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver = {self.solver!r}; expected one of {', '.join(SOLVERS)}")
        if not 0 < self.rtol < 1e-2:
            raise ValueError(f"rtol = {self.rtol!r}; expected 0 < rtol < 1e-2")
        if not (np.isfinite(self.eps_switch) and self.eps_switch > 0):
            raise ValueError(f"eps_switch = {self.eps_switch!r}; expected a finite number > 0")


class Fields(NamedTuple):
    """Dimensionless fields seen by the intruder at elevation z (all of z's shape)."""

    u_s: np.ndarray  #: bed velocity u_s / W
    k: np.ndarray  #: 1 / St, the relaxation rate
    f: np.ndarray  #: F_l G, the upward lift acceleration
    du_s: np.ndarray  #: d u_s / dz
    dk: np.ndarray  #: d k / dz
    df: np.ndarray  #: d f / dz


@dataclass(frozen=True)
class ConstantFields:
    """Uniform fields (u_s, k, f): the equations then have a closed-form solution (tests)."""

    u_s: float
    k: float
    f: float

    def __call__(self, z: np.ndarray | float) -> Fields:
        z = np.asarray(z, dtype=float)
        one, zero = np.ones_like(z), np.zeros_like(z)
        return Fields(self.u_s * one, self.k * one, self.f * one, zero, zero, zero)


@dataclass(frozen=True)
class IntruderFields:
    """The fields the intruder sees along its path (the intruder model's), from a bed velocity
    profile, the material (:class:`flume.material.Material`) and a closure (SI inputs); the
    continuum models' fields on their grid are :class:`model.continuum.setup.GridFields`.

    Call it with dimensionless z (from the bed line, negative in the bed) for :class:`Fields`;
    :meth:`diagnostics` gives the physical quantities (St, F_l, mu, I_s, ...) at given depths.
    """

    profile: ExponentialProfile | MeasuredProfile
    material: Material
    closure: str = "rousseau"
    params: ModelParameters = field(default_factory=ModelParameters)

    def __post_init__(self) -> None:
        check_closure(self.closure)
        if not isinstance(self.material, Material):
            raise TypeError(
                f"IntruderFields: material = {self.material!r}; expected a flume.material.Material"
            )

    @property
    def W(self) -> float:
        """Velocity scale sqrt(g d_l) [m/s]."""
        return float(np.sqrt(self.params.g * self.material.d_l_m))

    @property
    def T(self) -> float:
        """Time scale sqrt(d_l / g) [s]."""
        return float(np.sqrt(self.material.d_l_m / self.params.g))

    @property
    def G(self) -> float:
        """-dp~/dz~ = phi_max (rho_p - rho_f) / rho_p [-]."""
        return self.material.pressure_gradient

    @property
    def c(self) -> float:
        return drag_coefficient(self.closure, self.params)

    def _local(self, depth_m: np.ndarray) -> dict[str, np.ndarray]:
        pr, m = self.params, self.material
        # p = 0 at the bed line makes I infinite; a floor of 1e-9 d_l keeps everything finite
        # (k -> 0 there, which is the physics: no granular drag without pressure).
        depth = np.maximum(np.asarray(depth_m, dtype=float), 1e-9 * m.d_l_m)
        s = self.profile.evaluate(depth)
        p = rheology.granular_pressure(depth, m.phi_max, m.rho_p, m.rho_f, pr.g)
        I_s = rheology.inertial_number(s.shear_rate_1_s, p, m.d_s_m, m.rho_p)
        mu = rheology.friction_coefficient(I_s, pr.mu_s, pr.mu_2, pr.I_0)
        eta = rheology.granular_viscosity(mu, p, s.shear_rate_1_s)
        # k = 1/St^p with St^p = rho_p d_l W / (6 c eta) (II.23); this equals
        # model.closures.stokes_number(I_l, mu, p~, c) (III.15) analytically, but not to the bit,
        # and the quadrature's refinement then changes the outputs at 1e-9: kept in this form.
        k = 6.0 * self.c * eta / (m.rho_p * m.d_l_m * self.W)
        p_nd = p / (m.rho_p * pr.g * m.d_l_m)
        I_l = I_s * m.d_l_m / m.d_s_m
        F, dF_dmu, (dlnF_dlnp, dlnF_dlnI) = lift_function(
            self.closure, pr, mu=mu, p_nd=p_nd, I_l=I_l, G=self.G
        )
        # depth derivatives [1/m] for the analytic Jacobian (chain rule through mu(I))
        dlnp = 1.0 / depth
        dlnI = s.dlngdot_ddepth - 0.5 * dlnp
        dmu = (pr.mu_2 - pr.mu_s) * pr.I_0 * I_s / (pr.I_0 + I_s) ** 2 * dlnI
        dlnk = dmu / mu + dlnp - s.dlngdot_ddepth
        dF = dF_dmu * dmu + F * (dlnF_dlnp * dlnp + dlnF_dlnI * dlnI)
        return {
            "depth": depth,
            "sample": s,
            "p": p,
            "I_s": I_s,
            "I_l": I_l,
            "mu": mu,
            "eta": eta,
            "k": k,
            "F_l": F,
            "dlnk": dlnk,
            "dF": dF,
        }

    def __call__(self, z: np.ndarray | float) -> Fields:
        dl = self.material.d_l_m
        loc = self._local(-np.asarray(z, dtype=float) * dl)
        s = loc["sample"]
        u_s = s.u_m_s / self.W
        # d/dz~ = -d_l d/d(depth)
        return Fields(
            u_s,
            loc["k"],
            loc["F_l"] * self.G,
            -dl * s.dlnu_ddepth * u_s,
            -dl * loc["dlnk"] * loc["k"],
            -dl * loc["dF"] * self.G,
        )

    def scalar(self, z: float) -> Fields:
        """:meth:`__call__` at one elevation, as Python floats.

        A hand-written :mod:`math` twin of the array path (which calls :mod:`flume.rheology`):
        the implicit solver evaluates single points thousands of times and NumPy's per-call
        overhead on 0-d arrays would be ~6 times the cost. Tests check both paths agree.
        """
        pr, m = self.params, self.material
        dl, rho_p = m.d_l_m, m.rho_p
        depth = max(-z * dl, 1e-9 * dl)
        u, gdot, su, sg = self.profile.evaluate_scalar(depth)
        p = m.phi_max * (rho_p - m.rho_f) * pr.g * depth  # II.8
        I_s = gdot * m.d_s_m / math.sqrt(p / rho_p)  # III.11
        mu = pr.mu_s + (pr.mu_2 - pr.mu_s) * I_s / (pr.I_0 + I_s)  # IV.8
        k = 6.0 * self.c * (mu * p / gdot) / (rho_p * dl * self.W)  # II.23, III.12
        p_nd = p / (rho_p * pr.g * dl)
        F, dF_dmu, a_p, a_I = lift_function_scalar(
            self.closure, pr, mu, p_nd, I_s * dl / m.d_s_m, self.G
        )
        dlnp = 1.0 / depth
        dlnI = sg - 0.5 * dlnp
        dmu = (pr.mu_2 - pr.mu_s) * pr.I_0 * I_s / (pr.I_0 + I_s) ** 2 * dlnI
        dlnk = dmu / mu + dlnp - sg
        dF = dF_dmu * dmu + F * (a_p * dlnp + a_I * dlnI)
        u_s = u / self.W
        G = self.G
        return Fields(u_s, k, F * G, -dl * su * u_s, -dl * dlnk * k, -dl * dF * G)

    def diagnostics(self, depth_m: np.ndarray | float) -> pd.DataFrame:
        """Physical quantities at depths [m]: u_s, gdot, p, I_s, I_l, mu, eta, St, F_l."""
        loc = self._local(depth_m)
        s = loc["sample"]
        return pd.DataFrame(
            {
                "depth_mm": np.asarray(depth_m, dtype=float).ravel() * 1e3,
                "u_s_m_s": s.u_m_s.ravel(),
                "shear_rate_1_s": s.shear_rate_1_s.ravel(),
                "pressure_pa": loc["p"].ravel(),
                "I_s": loc["I_s"].ravel(),
                "I_l": loc["I_l"].ravel(),
                "mu": loc["mu"].ravel(),
                "eta_pa_s": loc["eta"].ravel(),
                "St": (1.0 / loc["k"]).ravel(),
                "F_l": loc["F_l"].ravel(),
                "extrapolated": s.extrapolated.ravel(),
            }
        )


# ---------------------------------------------------------------------------------------------
# Integration of the dimensionless equations


def _slow_velocities(fl: Fields, beta: float, order: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Slow manifold to first order in eps: u = U - U' w / k, w = W / (1 + W' / k) with
    U = (1 - beta) u_s and W = f / k (' = d/dz along the path; the zeroth order is U, W). The
    first-order terms make the reduction's error O(eps^2) instead of O(eps)."""
    W = fl.f / fl.k
    if order == 0:
        return (1.0 - beta) * fl.u_s, W
    dW = (fl.df * fl.k - fl.f * fl.dk) / fl.k**2
    w = W / (1.0 + dW / fl.k)
    u = (1.0 - beta) * (fl.u_s - fl.du_s * w / fl.k)
    return u, w


def _epsilon(fl: Fields) -> np.ndarray:
    """Slow-manifold error indicator St |w| max(|d ln u_s/dz|, |d ln w_slow/dz|)."""
    w = fl.f / fl.k
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.maximum(np.abs(fl.du_s / fl.u_s), np.abs(fl.df / fl.f - fl.dk / fl.k))
    return np.where(np.isfinite(rate), np.abs(w) / fl.k * rate, np.inf)


def _logtrapz_cumulative(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Cumulative integral of a positive g sampled at spacings h, exact if g is piecewise
    exponential: the integral of each interval is h (g1 - g0) / ln(g1 / g0). Hand-written because
    SciPy's rules (trapezoid, Simpson) are polynomial and lose accuracy on the steep exponentials
    and the kinks of a log-linearly interpolated profile.
    """
    g0, g1 = g[:-1], g[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.log(g1 / g0)
        exact = (g1 - g0) / r
    # trapezoid where the exponential rule is ill-conditioned (nearly equal or zero ends)
    plain = ~np.isfinite(r) | (np.abs(r) < 1e-6)
    seg = h * np.where(plain, 0.5 * (g0 + g1), exact)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _slow_grid(z0: float, z1: float, scale: float, n_per_scale: int, breaks: np.ndarray):
    """Depth grid from z0 up to z1 (< 0): uniform with spacing scale / n_per_scale, plus a
    geometric part near the bed line (p ~ depth varies on the scale of the depth itself), plus the
    profile's nodes (kinks of the interpolation)."""
    n = max(int(np.ceil((z1 - z0) / scale * n_per_scale)), 2)
    parts = [np.linspace(z0, z1, n + 1)]
    if -z1 < scale:
        top = min(scale, -z0)
        m = max(int(np.ceil(np.log(top / -z1) * n_per_scale / 2)), 2)
        parts.append(-np.geomspace(top, -z1, m + 1))
    inside = breaks[(breaks > z0) & (breaks < z1)]
    parts.append(inside)
    return np.unique(np.concatenate(parts))


def _slow_quadrature(
    fields: Callable[[np.ndarray], Fields],
    z0: float,
    z1: float,
    beta: float,
    *,
    scale: float,
    breaks: np.ndarray,
    rtol: float,
    order: int = 1,
    max_refinements: int = 8,
) -> tuple[dict[str, np.ndarray], dict]:
    """t(z), x(z) on the slow manifold from z0 to z1 (dimensionless), refined to rtol."""
    n_per = 32
    prev = None
    for level in range(max_refinements + 1):
        z = _slow_grid(z0, z1, scale, n_per, breaks)
        fl = fields(z)
        u, w = _slow_velocities(fl, beta, order)
        if np.any(~np.isfinite(w)) or np.any(w <= 0):
            return {}, {"ok": False, "reason": "slow-manifold w <= 0 or not finite"}
        h = np.diff(z)
        t = _logtrapz_cumulative(h, 1.0 / w)
        # dx/dz = u / w = (1 - beta) (u_s / w - u_s' / k): integrate the positive terms, then
        # scale by (1 - beta), which may be <= 0
        x = (1.0 - beta) * _logtrapz_cumulative(h, fl.u_s / w)
        if order:
            x -= (1.0 - beta) * _logtrapz_cumulative(h, fl.du_s / fl.k)
        cur = np.array([t[-1], x[-1] if beta != 1 else 0.0])
        if prev is not None:
            err = float(np.max(np.abs(cur - prev) / np.maximum(np.abs(cur), 1e-300)))
            if err < rtol:
                stats = {
                    "ok": True,
                    "n_points": int(z.size),
                    "refinements": level,
                    "rel_change_last_refinement": err,
                }
                return {"t": t, "x": x, "z": z, "u": u, "w": w}, stats
        prev = cur
        n_per *= 2
    stats = {
        "ok": True,
        "n_points": int(z.size),
        "refinements": max_refinements,
        "rel_change_last_refinement": err,
        "converged": False,
    }
    log.warning("slow-manifold quadrature did not reach rtol=%g (last change %g)", rtol, err)
    return {"t": t, "x": x, "z": z, "u": u, "w": w}, stats


def _full_ode(
    fields: Callable[[np.ndarray], Fields],
    t0: float,
    y0: np.ndarray,
    beta: float,
    *,
    t_max: float,
    solver: str,
    rtol: float,
    atol: np.ndarray,
    n_dense: int = 200,
) -> tuple[dict[str, np.ndarray], dict]:
    """Integrate the full equations with an implicit scheme until z = 0 (bed line)."""

    scalar = getattr(fields, "scalar", None)
    if scalar is None:

        def scalar(z):
            return Fields(*(float(v) for v in fields(np.asarray(z))))

    def rhs(_t, y):
        fl = scalar(y[1])
        return np.array(
            [y[2], y[3], fl.k * ((1.0 - beta) * fl.u_s - y[2]), fl.f - fl.k * y[3]], dtype=float
        )

    def jac(_t, y):
        fl = scalar(y[1])
        return np.array(
            [
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [
                    0.0,
                    fl.dk * ((1.0 - beta) * fl.u_s - y[2]) + fl.k * (1 - beta) * fl.du_s,
                    -fl.k,
                    0.0,
                ],
                [0.0, fl.df - fl.dk * y[3], 0.0, -fl.k],
            ],
            dtype=float,
        )

    def bed_line(_t, y):
        return y[1]

    bed_line.terminal = True
    bed_line.direction = 1.0
    sol = solve_ivp(
        rhs,
        (t0, t_max),
        y0,
        method=solver,
        jac=jac,
        events=bed_line,
        rtol=rtol,
        atol=atol,
        dense_output=True,
    )
    if sol.status < 0:
        raise RuntimeError(f"intruder ODE solver ({solver}) failed: {sol.message}")
    t_end = sol.t_events[0][0] if sol.status == 1 and sol.t_events[0].size else sol.t[-1]
    # the solver's steps plus n_dense uniform times from its dense output, so that the table
    # resolves the trajectory wherever the steps are long
    t = np.union1d(sol.t[sol.t < t_end], np.linspace(t0, t_end, n_dense))
    y = sol.sol(t)
    if sol.status == 1:
        y[:, -1] = sol.y_events[0][0]
    stats = {
        "solver": solver,
        "nfev": int(sol.nfev),
        "njev": int(sol.njev),
        "nlu": int(sol.nlu),
        "n_steps": int(sol.t.size - 1),
        "message": sol.message,
        "reached_bed_line": bool(sol.status == 1),
    }
    return {"t": t, "x": y[0], "z": y[1], "u": y[2], "w": y[3]}, stats


def integrate(
    fields: Callable[[np.ndarray], Fields],
    z0: float,
    *,
    beta: float = 0.0,
    x0: float = 0.0,
    u0: float | None = None,
    w0: float | None = None,
    options: SolverOptions | None = None,
    t_max: float = 1e9,
    length_scale: float = 1.0,
    breaks: np.ndarray | None = None,
) -> tuple[pd.DataFrame, dict]:
    """Integrate the dimensionless equations from elevation z0 < 0 to the bed line z = 0.

    Parameters
    ----------
    fields : callable
        z -> :class:`Fields` (vectorised), e.g. :class:`IntruderFields` or :class:`ConstantFields`.
    z0 : float
        Start elevation relative to the bed line, in d_l (negative: in the bed).
    beta : float
        Streamwise drift parameter of IV.10 (0 gives IV.6).
    x0 : float
        Start abscissa [d_l].
    u0, w0 : float, optional
        Start velocities [W]; None (default) starts on the slow manifold.
    options : SolverOptions, optional
        Method, implicit scheme, tolerance and switch criterion (default ``SolverOptions()``).
    t_max : float
        Give up after this dimensionless time.
    length_scale : float
        Shortest length over which the fields vary [d_l] (grid spacing of the quadrature).
    breaks : ndarray, optional
        Elevations [d_l] where the fields have kinks (profile nodes), added to the grid.

    Returns
    -------
    trajectory : DataFrame
        Columns t, x, z, u, w (dimensionless), ``regime`` ("slow" or "full").
    stats : dict
        Solver statistics.
    """
    opts = SolverOptions() if options is None else options
    method, solver, rtol, eps_switch = opts.method, opts.solver, opts.rtol, opts.eps_switch
    if not (np.isfinite(z0) and z0 < 0):
        raise ValueError(f"z0 = {z0!r} d_l: the start must be below the bed line (z0 < 0)")
    breaks = np.asarray([] if breaks is None else breaks, dtype=float)
    tic = time.perf_counter()
    on_manifold = u0 is None and w0 is None
    fl0 = fields(np.asarray(z0))
    u_s0, w_s0 = _slow_velocities(fl0, beta)
    u0 = float(u_s0) if u0 is None else float(u0)
    w0 = float(w_s0) if w0 is None else float(w0)
    stats: dict = {"method_requested": method, "eps_switch": eps_switch, "rtol": rtol}

    z_switch = z0
    slow: dict[str, np.ndarray] | None = None
    finish_slow = method == "slow"
    use_slow = method == "slow" or (
        method == "auto" and on_manifold and float(_epsilon(fl0)) < eps_switch
    )
    if use_slow:
        z_top = -1e-9
        if method == "auto":
            # locate the first elevation where eps exceeds eps_switch (fine scan, vectorised)
            zs = _slow_grid(z0, z_top, length_scale, 64, breaks)
            above = np.flatnonzero(_epsilon(fields(zs)) >= eps_switch)
            if above.size:
                z_top = float(zs[above[0] - 1]) if above[0] > 0 else z0
            else:
                finish_slow = True  # the reduction holds up to the bed line
        if z_top > z0:
            sl, qstats = _slow_quadrature(
                fields,
                z0,
                z_top,
                beta,
                scale=length_scale,
                breaks=breaks,
                rtol=rtol,
                order=0 if method == "slow" else 1,
            )
            stats["slow"] = qstats
            if qstats.get("ok"):
                sl["x"] = sl["x"] + x0
                slow, z_switch = sl, z_top
            else:
                log.info("slow manifold unusable (%s); full equations", qstats.get("reason"))
                finish_slow = False
    stats["z_switch"] = z_switch
    keys = ("t", "x", "z", "u", "w")
    if slow is not None and finish_slow:
        # close the last 1e-9 d_l to the bed line with the last velocities
        dt = -slow["z"][-1] / slow["w"][-1]
        end = {
            "t": slow["t"][-1] + dt,
            "x": slow["x"][-1] + slow["u"][-1] * dt,
            "z": 0.0,
            "u": slow["u"][-1],
            "w": slow["w"][-1],
        }
        cols = {k: np.append(slow[k], end[k]) for k in keys}
        regime = np.full(cols["t"].size, "slow", dtype=object)
        stats["reached_bed_line"] = True
    else:
        if slow is not None:
            t0 = float(slow["t"][-1])
            y0 = np.array([slow[k][-1] for k in ("x", "z", "u", "w")], dtype=float)
        else:
            t0, y0 = 0.0, np.array([x0, z0, u0, w0], dtype=float)
        # absolute tolerances from the slowest (deepest) velocities of the path, so that the
        # relative accuracy holds where the intruder is slowest
        fl = fields(np.asarray(y0[1]))
        u_scale = float(max(abs(fl.u_s), 1e-12))
        w_scale = float(max(abs(fl.f / fl.k), 1e-12))
        atol = rtol * np.array([abs(z0), abs(z0), u_scale, w_scale])
        full, fstats = _full_ode(
            fields, t0, y0, beta, t_max=t_max, solver=solver, rtol=rtol, atol=atol
        )
        stats["full"] = fstats
        stats["reached_bed_line"] = fstats["reached_bed_line"]
        if slow is None:
            cols = full
            regime = np.full(full["t"].size, "full", dtype=object)
        else:
            cols = {k: np.concatenate([slow[k], full[k][1:]]) for k in keys}
            regime = np.array(
                ["slow"] * slow["t"].size + ["full"] * (full["t"].size - 1), dtype=object
            )
    traj = pd.DataFrame({k: np.asarray(cols[k], dtype=float) for k in keys})
    traj["regime"] = regime
    stats["method_used"] = "+".join(dict.fromkeys(regime))
    stats["wall_time_s"] = time.perf_counter() - tic
    return traj, stats
