"""A dilute population of large grains in the flume's own bed: the continuum models from one
intruder to many (thesis II.3 in the limit phi^l = 1 - phi^s -> 0), against a campaign.

- :mod:`model.population.population`: the initial condition (the measured initial depths), the
  run of either continuum solver on a :class:`model.continuum.flume_bed.FlumeBed`, the
  population's statistics (mean elevation, spread, time to reach the bed line, mass of each
  phase) and the intruder model on the same bed;
- :mod:`model.population.campaign`: the repetitions of a campaign, aligned at the end of their
  plateau (or at release), against the population and the intruder model;
- :mod:`model.population.outputs`, :mod:`model.population.plots`: files and figures;
- :mod:`model.population.cli`: ``python -m model population`` and the ``--from-run`` mode of
  ``python -m model continuum``.
"""

from model.population.population import (
    CONSTANTS,
    POPULATION_CLOSURES,
    PopulationResult,
    PopulationStart,
    continuum_constants,
    initial_population,
    intruder_curve,
    population_statistics,
    reach_time,
    run_population,
)

__all__ = [
    "CONSTANTS",
    "POPULATION_CLOSURES",
    "PopulationResult",
    "PopulationStart",
    "continuum_constants",
    "initial_population",
    "intruder_curve",
    "population_statistics",
    "reach_time",
    "run_population",
]
