"""Models of size segregation in bedload transport, the thesis' upscaling chain.

- :mod:`model.closures`: the particle-scale closures (lift F_l, drag c, Stokes-like St), shared;
- :mod:`model.intruder`: the Lagrangian model of one large intruder (thesis II.1, IV.6-IV.11):
  prediction against experiments and fit of the streamwise drift beta;
- :mod:`model.continuum`: the continuum models of a layer of small grains (thesis II.2-II.3, III);
- :mod:`model.cli`: ``python -m model ...``.

The material (grains, intruder, fluid) is :class:`flume.material.Material`, shared with ``flume``.
The intruder model's public API is re-exported here:

>>> from flume.material import Material
>>> from model import ExponentialProfile, Start, predict
>>> m = Material(d_s_m=2e-3, d_l_m=5e-3, rho_p=2500.0, rho_f=1000.0, phi_max=0.61)
>>> pred = predict(ExponentialProfile(0.05, 1.5e-3), m, Start(depth0_m=6e-3), beta=0.9)
>>> round(pred.slope, 1)
0.3
"""

from flume.material import Material
from model.closures import CLOSURES, ModelParameters
from model.intruder import (
    ConstantFields,
    ExponentialProfile,
    FitResult,
    IntruderFields,
    MeasuredProfile,
    Prediction,
    SolverOptions,
    Start,
    TrajectoryData,
    fit_runs,
    fit_trajectories,
    integrate,
    load_run,
    predict,
    predict_run,
    trajectory_data_from_run,
)

__all__ = [
    "CLOSURES",
    "ConstantFields",
    "ExponentialProfile",
    "FitResult",
    "IntruderFields",
    "Material",
    "MeasuredProfile",
    "ModelParameters",
    "Prediction",
    "SolverOptions",
    "Start",
    "TrajectoryData",
    "fit_runs",
    "fit_trajectories",
    "integrate",
    "load_run",
    "predict",
    "predict_run",
    "trajectory_data_from_run",
]
