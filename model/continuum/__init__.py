"""Continuum models of size segregation in bedload (thesis II.2-II.3, chapter III).

Two solvers share one configuration, rheology, grid, initial layer, closures and outputs:

- :mod:`model.continuum.advection_diffusion`: eq. II.71, d phi/dt + d(S_r phi (1-phi))/dz =
  d(D d phi/dz)/dz, finite volumes with Godunov advective fluxes (issue 14);
- :mod:`model.continuum.multiphase`: the 1D three-phase model solved with PISO (issue 15).

Shared pieces: :mod:`model.continuum.setup` (ContinuumConfig, Rheology, Grid, initial_layer,
bed_fields), :mod:`model.closures` (continuum section: segregation_coefficients, ...),
:mod:`model.continuum.outputs` (ContinuumResult, write_results), :mod:`model.continuum.plots`,
:mod:`model.continuum.sweep` and the command line :mod:`model.continuum.cli`.
"""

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
    "BedFields",
    "ContinuumConfig",
    "FieldsAt",
    "Grid",
    "Rheology",
    "bed_fields",
    "fields_at",
    "initial_layer",
    "make_grid",
]
