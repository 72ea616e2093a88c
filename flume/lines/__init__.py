"""The water line and the bed line of a recording.

- :mod:`flume.lines.waterline`: the water line, per frame (watershed);
- :mod:`flume.lines.bedline`: the bed line, from the mean and variance images;
- :mod:`flume.lines.measure`: both lines in one pass over the frames (``measure_lines``, the
  content of ``lines.json``).

The typed reader of ``lines.json`` that every stage uses is :mod:`flume.lines_json`, in the shared
core (the statistics read the bed line without importing this package).
"""

from flume._lazy import attach

# the public face, imported on first access (see flume._lazy)
__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "LinesMeasurement": "measure",
        "detect_bed_line": "bedline",
        "detect_lines": "measure",
        "detect_water_line": "waterline",
        "measure_bed_line": "bedline",
        "measure_lines": "measure",
    },
)
