"""The logarithmic descent of the centre of mass of the small grains, z_c = -a1 ln t~ + b (III.2).

Apart from :mod:`model.continuum.outputs` (which summarises a result with it) so that the figures
(:mod:`model.continuum.plots`) fit it too without importing the outputs.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_log_descent"]


def fit_log_descent(
    t: np.ndarray, z_c: np.ndarray, t_min: float = 1000.0
) -> tuple[float | None, float | None, list[float] | None]:
    """Least-squares z_c = -a1 ln t~ + b (III.2) over t~ >= t_min: (a1, b, [t_min, t_max])."""
    t, z_c = np.asarray(t, dtype=float), np.asarray(z_c, dtype=float)
    sel = (t >= t_min) & np.isfinite(z_c)
    if np.count_nonzero(sel) < 3:
        return None, None, None
    slope, b = np.polyfit(np.log(t[sel]), z_c[sel], 1)
    return float(-slope), float(b), [float(t[sel].min()), float(t[sel].max())]
