"""The granular velocity profile u^s(z) of a recording.

- :mod:`flume.velocity.opticalflow`: GFTT + pyramidal Lucas-Kanade with forward-backward check;
- :mod:`flume.velocity.flowfield`: pair planning, frame gaps, vector accumulation;
- :mod:`flume.velocity.interpolate`: Gaussian-kernel interpolation on a grid, row histograms;
- :mod:`flume.velocity.profile`: gap merge, exponential fit, derived profiles, ``measure_profile``;
- :mod:`flume.velocity.ptv`: the PTV profile of tracked opaque beads and its check against the flow.
"""
