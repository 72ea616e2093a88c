"""The continuum solvers by name: :data:`SOLVERS` and :func:`run_continuum`."""

from __future__ import annotations

from model.closures import ContinuumParameters
from model.continuum.advection_diffusion import run_advection_diffusion
from model.continuum.multiphase import run_multiphase
from model.continuum.outputs import ContinuumResult
from model.continuum.setup import ContinuumConfig

__all__ = ["SOLVERS", "run_continuum"]

#: the solvers, by the name ``--solver`` takes
SOLVERS = ("advection-diffusion", "multiphase")


def run_continuum(
    config: ContinuumConfig | None = None,
    *,
    solver: str = "advection-diffusion",
    closure: str = "rousseau",
    params: ContinuumParameters | None = None,
    t_end: float = 60000.0,
    progress: bool = False,
    **options,
) -> ContinuumResult:
    """Run one continuum model by solver name.

    ``advection-diffusion`` calls :func:`model.continuum.advection_diffusion.run_advection_diffusion`
    (``options``: time_scheme, rtol, atol, cfl, n_times, n_profiles, fit_t_min); ``multiphase``
    calls :func:`model.continuum.multiphase.run_multiphase` (``options``: its settings).

    Parameters
    ----------
    config : ContinuumConfig, optional
        Default: the DEM configuration of thesis III.1.
    solver : {"advection-diffusion", "multiphase"}
    closure : str
        A name of :data:`model.closures.CONTINUUM_CLOSURES`.
    params : ContinuumParameters, optional
        The closures' constants.
    t_end : float
        Final dimensionless time t~ = t sqrt(g/d_l).
    progress : bool
        Show a progress bar.

    Returns
    -------
    ContinuumResult

    Raises
    ------
    ValueError
        For an unknown solver name.
    """
    run = {"advection-diffusion": run_advection_diffusion, "multiphase": run_multiphase}.get(solver)
    if run is None:
        raise ValueError(f"unknown solver {solver!r}; expected one of {', '.join(SOLVERS)}")
    return run(config, closure=closure, params=params, t_end=t_end, progress=progress, **options)
