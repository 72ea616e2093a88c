"""Statistics of one intruder trajectory.

- :mod:`flume.statistics.time_series`: the track as a time series (checks, display-step
  positions, position noise, gaps);
- :mod:`flume.statistics.windows`: the display step and the time windows;
- :mod:`flume.statistics.plateau`: the waiting plateau, the start of the rise, tan(alpha);
- :mod:`flume.statistics.msd`: the vertical mean-square displacement and its slopes;
- :mod:`flume.statistics.analysis`: t_end, initial state and regime, approach, trust rules,
  ``analyse_trajectory``.
"""
