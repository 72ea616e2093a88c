"""The granular velocity profile u^s(z) of a recording.

- :mod:`flume.velocity.opticalflow`: GFTT + pyramidal Lucas-Kanade with forward-backward check;
- :mod:`flume.velocity.flowfield`: pair planning, frame gaps, vector accumulation;
- :mod:`flume.velocity.interpolate`: Gaussian-kernel interpolation on a grid, row histograms;
- :mod:`flume.velocity.profile`: gap merge, exponential fit, derived profiles, ``measure_profile``;
- :mod:`flume.velocity.ptv`: the PTV profile of tracked opaque beads and its check against the flow.
"""

from flume._lazy import attach

# the public face, imported on first access (see flume._lazy)
__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "ExponentialFit": "profile",
        "FlowParams": "opticalflow",
        "PROFILE_COLUMNS": "profile",
        "ProfileMeasurement": "profile",
        "accumulate_vectors": "flowfield",
        "check_flow_profile": "ptv",
        "derived_profiles": "profile",
        "fit_velocity_profile": "profile",
        "flow_params": "flowfield",
        "gaussian_grid": "interpolate",
        "inertial_band": "profile",
        "measure_profile": "profile",
        "ptv_profile": "ptv",
        "velocity_profile": "profile",
    },
)
