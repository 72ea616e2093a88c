"""The shape of z(x) before t_end: the waiting plateau, the start of the rise and tan(alpha).

Rules (thesis IV.6)
-------------------
plateau
    The waiting plateau is the horizontal part of z(x) before the linear rise (thesis IV.6). It is
    found by a continuous two-segment ("hinge") least-squares fit of the display-step positions
    up to t_end, ``z = z_p + tan_alpha * max(0, x - x_b)``, the break ``x_b`` chosen to minimise
    the residual sum of squares. The plateau ends at the time the intruder last crosses ``x_b``
    moving downstream, read on a straight line x(t) fitted to the last ``4 * fit_min_points``
    plateau positions (on a slow plateau x advances less than the tracking noise per step). A
    flat part of z(t) with no streamwise motion ends the same way, since the rise starts when x
    starts to grow. A rise is accepted only if the fitted rise is at least ``plateau_min_rise_ds * d_s`` and has at least
    ``fit_min_points`` positions; otherwise ``plateau_found`` is False and no slope is fitted.
tan(alpha)
    Ordinary least squares of z against x over the display-step positions from the plateau end to
    t_end (``scipy.stats.linregress``), with its standard error, r^2 and the fit range in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

__all__ = ["Plateau", "RiseFit", "find_plateau", "fit_rise_slope"]


@dataclass(frozen=True)
class Plateau:
    """The waiting plateau before the linear rise of z(x)."""

    found: bool
    end_s: float  # time the rise starts (s); nan if no rise was found
    start_s: float
    z_mm: float  # plateau elevation from the hinge fit (mm)
    x_break_mm: float  # streamwise position where the rise starts (mm)
    hinge_slope: float  # slope of the rising branch of the hinge fit (mm/mm)
    rise_mm: float  # fitted rise from the break to the last position (mm)

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True)
class RiseFit:
    """Least-squares line z = z0 + tan_alpha * x over the rise."""

    tan_alpha: float
    tan_alpha_se: float
    r2: float
    intercept_mm: float
    n_points: int
    t_range_s: tuple[float, float]
    x_range_mm: tuple[float, float]


def _hinge_sse(x: np.ndarray, z: np.ndarray, breaks: np.ndarray) -> tuple[np.ndarray, ...]:
    """Residual sum of squares of z = a + b * max(0, x - x_b) for each break (closed form)."""
    h = np.maximum(0.0, x[None, :] - breaks[:, None])
    hm = h.mean(axis=1, keepdims=True)
    zm = z.mean()
    dh = h - hm
    var_h = (dh**2).sum(axis=1)
    cov = (dh * (z - zm)[None, :]).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.where(var_h > 0, cov / var_h, 0.0)
    sse = ((z - zm) ** 2).sum() - b * cov
    a = zm - b * hm[:, 0]
    return sse, a, b


def find_plateau(
    t_s: np.ndarray,
    x_mm: np.ndarray,
    z_mm: np.ndarray,
    *,
    min_rise_mm: float = 0.0,
    min_points: int = 5,
) -> Plateau:
    """The waiting plateau of z(x) and the start of the rise, by a hinge least-squares fit.

    Parameters
    ----------
    t_s, x_mm, z_mm : array_like
        Display-step positions in time order (s, mm, mm), up to t_end.
    min_rise_mm : float
        Smallest fitted rise (mm) accepted as a rise.
    min_points : int
        Fewest positions required on the rising branch.

    Returns
    -------
    Plateau
        ``found`` False (and ``end_s`` nan) if no rise passes the criteria.
    """
    t = np.asarray(t_s, float)
    x = np.asarray(x_mm, float)
    z = np.asarray(z_mm, float)
    if not (t.shape == x.shape == z.shape) or t.ndim != 1:
        raise ValueError(
            f"t_s, x_mm, z_mm must be 1-D of one length, got {t.shape}, {x.shape}, {z.shape}"
        )
    nan_plateau = Plateau(
        False, math.nan, float(t[0]) if t.size else math.nan, math.nan, math.nan, math.nan, math.nan
    )
    if t.size < max(3, min_points):
        return nan_plateau
    # Candidate breaks: the streamwise positions themselves (sorted, thinned) cover every way of
    # splitting the samples; the best one is then refined continuously between its neighbours.
    xs = np.unique(x)
    cand = xs if xs.size <= 400 else np.quantile(xs, np.linspace(0, 1, 400))
    sse, _, _ = _hinge_sse(x, z, cand)
    j = int(np.nanargmin(sse))
    lo, hi = cand[max(j - 1, 0)], cand[min(j + 1, cand.size - 1)]
    if hi > lo:
        res = optimize.minimize_scalar(
            lambda xb: float(_hinge_sse(x, z, np.array([xb]))[0][0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-6 * max(1.0, float(np.ptp(x)))},
        )
        xb = float(res.x) if res.fun <= sse[j] else float(cand[j])
    else:
        xb = float(cand[j])
    _, a, b = _hinge_sse(x, z, np.array([xb]))
    a, b = float(a[0]), float(b[0])
    rise = b * (float(x.max()) - xb)
    # The rise starts when the intruder last passes x_b downstream.
    below = np.flatnonzero(x <= xb)
    if below.size == 0:
        end = float(t[0])
        n_rise = t.size
    else:
        i = int(below[-1])
        if i == t.size - 1:
            return nan_plateau
        # Tracking noise on x makes single samples cross x_b early or late: solve x(t) = x_b on a
        # straight line fitted to the plateau's last positions instead. On a slow plateau (x
        # advances less than the noise per step) the line needs many positions: as many as the
        # rise fit (min_points x 4, i.e. ~20 by default), fewer where the plateau is shorter.
        m = min(i + 1, max(3, 4 * min_points))
        w = slice(i + 1 - m, i + 1)
        fit_x = stats.linregress(t[w], x[w]) if np.ptp(t[w]) > 0 else None
        if fit_x is not None and fit_x.slope > 0:
            end = float(np.clip((xb - fit_x.intercept) / fit_x.slope, t[i + 1 - m], t[i + 1]))
        else:
            dx = x[i + 1] - x[i]
            frac = (xb - x[i]) / dx if dx > 0 else 0.0
            end = float(t[i] + np.clip(frac, 0.0, 1.0) * (t[i + 1] - t[i]))
        n_rise = t.size - (i + 1)
    found = bool(b > 0 and rise >= min_rise_mm and n_rise >= min_points)
    return Plateau(found, end if found else math.nan, float(t[0]), a, xb, b, rise)


def fit_rise_slope(x_mm: np.ndarray, z_mm: np.ndarray, t_s: np.ndarray | None = None) -> RiseFit:
    """tan(alpha): least-squares slope of z against x with its standard error and r^2.

    Parameters
    ----------
    x_mm, z_mm : array_like
        Positions over the rise (mm).
    t_s : array_like, optional
        Their times (s), only to report the fit range.

    Returns
    -------
    RiseFit
    """
    x = np.asarray(x_mm, float)
    z = np.asarray(z_mm, float)
    if x.shape != z.shape or x.size < 3:
        raise ValueError(
            f"need >= 3 positions of equal length for a slope, got {x.shape}, {z.shape}"
        )
    if np.ptp(x) == 0:
        raise ValueError("x_mm does not vary over the rise; the slope z(x) is undefined")
    res = stats.linregress(x, z)
    t = np.asarray(t_s, float) if t_s is not None else np.full(x.shape, np.nan)
    return RiseFit(
        tan_alpha=float(res.slope),
        tan_alpha_se=float(res.stderr),
        r2=float(res.rvalue**2),
        intercept_mm=float(res.intercept),
        n_points=int(x.size),
        t_range_s=(float(np.nanmin(t)), float(np.nanmax(t)))
        if t_s is not None
        else (math.nan,) * 2,
        x_range_mm=(float(x.min()), float(x.max())),
    )
