"""Statistics of one intruder trajectory.

- :mod:`flume.statistics.time_series`: the track as a time series (checks, display-step
  positions, position noise, gaps);
- :mod:`flume.statistics.windows`: the display step and the time windows;
- :mod:`flume.statistics.plateau`: the waiting plateau, the start of the rise, tan(alpha);
- :mod:`flume.statistics.msd`: the vertical mean-square displacement and its slopes;
- :mod:`flume.statistics.analysis`: t_end, initial state and regime, approach, trust rules,
  ``analyse_trajectory``.
"""

from flume._lazy import attach

# the public face, imported on first access (see flume._lazy)
__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "NoIntruderError": "analysis",
        "TrajectoryAnalysis": "analysis",
        "analyse_trajectory": "analysis",
        "check_trajectory": "time_series",
        "choose_display_step": "windows",
        "find_plateau": "plateau",
        "fit_rise_slope": "plateau",
        "msd": "msd",
        "msd_slopes": "msd",
    },
)
