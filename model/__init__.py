"""The intruder equations of motion (thesis II.1, IV.6-IV.11): prediction against experiments
and fit of the streamwise drift.

>>> from model import ExponentialProfile, predict
>>> pred = predict(ExponentialProfile(0.05, 1.5e-3), depth0_m=6e-3, d_s_m=2e-3, d_l_m=5e-3,
...                rho_p=2500.0, rho_f=1000.0, phi_max=0.61, closure="rousseau", beta=0.9)
>>> round(pred.slope, 1)
0.3
"""

from model.closures import CLOSURES, ModelParameters
from model.intruder import (
    BedFields,
    ConstantFields,
    ExponentialProfile,
    FitResult,
    MeasuredProfile,
    Prediction,
    TrajectoryData,
    fit_exponential,
    fit_trajectories,
    integrate,
    load_run,
    predict,
    trajectory_data_from_run,
)

__all__ = [
    "CLOSURES",
    "BedFields",
    "ConstantFields",
    "ExponentialProfile",
    "FitResult",
    "MeasuredProfile",
    "ModelParameters",
    "Prediction",
    "TrajectoryData",
    "fit_exponential",
    "fit_trajectories",
    "integrate",
    "load_run",
    "predict",
    "trajectory_data_from_run",
]
