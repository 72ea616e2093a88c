"""The water line and the bed line of a recording.

- :mod:`flume.lines.waterline`: the water line, per frame (watershed);
- :mod:`flume.lines.bedline`: the bed line, from the mean and variance images;
- :mod:`flume.lines.measure`: both lines in one pass over the frames (``measure_lines``, the
  content of ``lines.json``).
"""
