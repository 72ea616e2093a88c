"""Continuum models of size segregation in bedload (thesis II.2-II.3, chapter III).

Two solvers share one configuration, rheology, grid, initial layer, closures and outputs:

- :mod:`model.continuum.advection_diffusion`: eq. II.71, d phi/dt + d(S_r phi (1-phi))/dz =
  d(D d phi/dz)/dz, finite volumes with Godunov advective fluxes;
- :mod:`model.continuum.multiphase`: the 1D three-phase model solved with PISO.

:func:`run_continuum` runs either by name (``solver="advection-diffusion"`` or ``"multiphase"``)
and returns a :class:`model.continuum.outputs.ContinuumResult`;
:func:`model.continuum.outputs.write_results` writes it.

Shared pieces: :mod:`model.continuum.setup` (ContinuumConfig, Rheology, Grid, initial_layer,
bed_fields), :mod:`model.closures` (continuum section: segregation_coefficients, ...),
:mod:`model.continuum.outputs` (ContinuumResult, write_results), :mod:`model.continuum.plots`,
:mod:`model.continuum.sweep` and the command line :mod:`model.continuum.cli`.
"""

from model.continuum.setup import (
    ContinuumConfig,
    FieldsAt,
    Grid,
    GridFields,
    Rheology,
    bed_fields,
    fields_at,
    initial_layer,
    make_grid,
)
from model.continuum.solvers import SOLVERS, run_continuum

__all__ = [
    "SOLVERS",
    "ContinuumConfig",
    "FieldsAt",
    "Grid",
    "GridFields",
    "Rheology",
    "bed_fields",
    "fields_at",
    "initial_layer",
    "make_grid",
    "run_continuum",
]
