"""flume: image analysis of backlit flume recordings of a large intruder segregating in bedload.

Stages (one module each, plain functions over arrays and DataFrames): :mod:`flume.io` (reading),
:mod:`flume.detection` and :mod:`flume.linking` (opaque beads, trajectories), :mod:`flume.lines`
(water and bed lines), :mod:`flume.profile` (granular velocity profile by optical flow),
:mod:`flume.hydraulics` (flow numbers), :mod:`flume.stats` and :mod:`flume.campaign` (segregation
statistics). Configuration: :func:`flume.config.load_experiment`.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("flume-segregation")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
