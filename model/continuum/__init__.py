"""Continuum models of size segregation in bedload (thesis II.2-II.3, chapter III).

Two solvers share one configuration, rheology, grid, initial layer, closures and outputs:

- :mod:`model.continuum.advection_diffusion`: eq. II.71, d phi/dt + d(S_r phi (1-phi))/dz =
  d(D d phi/dz)/dz, finite volumes with Godunov advective fluxes (issue 14);
- :mod:`model.continuum.multiphase`: the 1D three-phase model solved with PISO (issue 15).

:func:`run_continuum` runs either by name (``solver="advection-diffusion"`` or ``"multiphase"``)
and returns a :class:`model.continuum.outputs.ContinuumResult`;
:func:`model.continuum.outputs.write_results` writes it.

Shared pieces: :mod:`model.continuum.setup` (ContinuumConfig, Rheology, Grid, initial_layer,
bed_fields), :mod:`model.closures` (continuum section: segregation_coefficients, ...),
:mod:`model.continuum.outputs` (ContinuumResult, write_results), :mod:`model.continuum.plots`,
:mod:`model.continuum.sweep` and the command line :mod:`model.continuum.cli`.
"""

import importlib

from model.continuum.setup import (
    BedFields,
    ContinuumConfig,
    FieldsAt,
    Grid,
    Rheology,
    bed_fields,
    fields_at,
    initial_layer,
    make_grid,
)

__all__ = [
    "SOLVERS",
    "BedFields",
    "ContinuumConfig",
    "FieldsAt",
    "Grid",
    "Rheology",
    "bed_fields",
    "fields_at",
    "initial_layer",
    "make_grid",
    "run_continuum",
]


SOLVERS = ("advection-diffusion", "multiphase")


def run_continuum(
    config: ContinuumConfig | None = None,
    *,
    solver: str = "advection-diffusion",
    closure: str = "rousseau",
    params=None,
    t_end: float = 60000.0,
    progress: bool = False,
    **options,
):
    """Run one continuum model by solver name; returns a ContinuumResult.

    ``advection-diffusion`` calls :func:`model.continuum.advection_diffusion.run_advection_diffusion`
    (``options``: time_scheme, rtol, atol, cfl, n_times, n_profiles, fit_t_min). ``multiphase``
    calls ``model.continuum.multiphase.run_multiphase(config, closure=, params=, t_end=,
    progress=, **options)`` (issue 15), with a clear error while that module does not exist.
    """
    if solver == "advection-diffusion":
        from model.continuum.advection_diffusion import (  # lazy: keeps setup importable alone
            run_advection_diffusion,
        )

        return run_advection_diffusion(
            config, closure=closure, params=params, t_end=t_end, progress=progress, **options
        )
    if solver == "multiphase":
        try:  # the optional module of issue 15, looked up only when asked for
            multiphase = importlib.import_module("model.continuum.multiphase")
        except ModuleNotFoundError as exc:
            if exc.name != "model.continuum.multiphase":
                raise
            raise RuntimeError(
                "the multi-phase solver is not available: model/continuum/multiphase.py (issue 15) "
                "does not exist yet; use --solver advection-diffusion"
            ) from exc
        return multiphase.run_multiphase(
            config, closure=closure, params=params, t_end=t_end, progress=progress, **options
        )
    raise ValueError(f"unknown solver {solver!r}; expected one of {', '.join(SOLVERS)}")
