"""flume: image analysis of backlit flume recordings of a large intruder segregating in bedload.

Three layers (``docs/architecture.md``):

- algorithms: four subject packages, each with one entry point returning a result object --
  :mod:`flume.tracking` (``measure_tracks``: the intruder or every opaque bead), :mod:`flume.lines`
  (``measure_lines``: water and bed lines), :mod:`flume.velocity` (``measure_profile``: the
  granular velocity profile), :mod:`flume.statistics` (``analyse_trajectory``) -- over the shared
  core: :mod:`flume.config` (``load_experiment``), :mod:`flume.material`, :mod:`flume.io`,
  :mod:`flume.calibration`, :mod:`flume.rheology`, :mod:`flume.hydraulics` (flow numbers),
  :mod:`flume.lines_json` (the typed ``lines.json``);
- the stages, :mod:`flume.stages` (one module per stage: run directory, sub-command, figures);
- the interfaces: :mod:`flume.cli`, :mod:`flume.pipeline`, :mod:`flume.campaign`, :mod:`flume.report`.

``import flume`` loads none of the heavy libraries (OpenCV, SciPy, scikit-image, trackpy,
Matplotlib); each subject loads them when it is used.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("flume-segregation")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
