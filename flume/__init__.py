"""flume: image analysis of backlit flume recordings of a large intruder segregating in bedload.

Three layers (``docs/architecture.md``):

- algorithm modules, plain functions over arrays, DataFrames and settings: :mod:`flume.io`
  (reading), :mod:`flume.tracking` (opaque beads,
  trajectories), water and bed lines, the granular velocity profile (:mod:`flume.velocity.profile`),
  :mod:`flume.hydraulics` (flow numbers), :mod:`flume.statistics.analysis` (segregation statistics);
  configuration: :func:`flume.config.load_experiment`;
- the stages, :mod:`flume.stages` (one module per stage: run directory, sub-command, figures);
- the interfaces: :mod:`flume.cli`, :mod:`flume.pipeline`, :mod:`flume.campaign`, :mod:`flume.report`.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("flume-segregation")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
