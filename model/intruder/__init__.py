"""The intruder model (thesis II.1, IV.6-IV.11): equations of motion and solver, inputs from a
run directory, fit of the streamwise drift beta, figures against the experiments.

- :mod:`model.intruder.equations`: the dimensionless equations, the fields they see
  (:class:`IntruderFields`) and the solver (:func:`integrate`);
- :mod:`model.intruder.prediction`: :class:`Start`, :class:`Prediction` and :func:`predict`;
- :mod:`model.intruder.inputs`: bed velocity profiles and run-directory readers;
- :mod:`model.intruder.fit`: least-squares fit of beta (and S_r0) on measured trajectories;
- :mod:`model.intruder.plots`: z(x) and z(t) figures;
- :mod:`model.intruder.run`: :func:`predict_run` and :func:`fit_runs`, the model on run
  directories (what ``python -m model predict|fit`` and ``flume demo`` call).

The closures (F_l, c, St) it uses live in :mod:`model.closures`, shared with the continuum models.
"""

from model.intruder.equations import ConstantFields, IntruderFields, SolverOptions, integrate
from model.intruder.fit import FitResult, TrajectoryData, fit_trajectories, trajectory_data_from_run
from model.intruder.inputs import ExponentialProfile, MeasuredProfile, load_run
from model.intruder.prediction import Prediction, Start, predict
from model.intruder.run import fit_runs, predict_run

__all__ = [
    "ConstantFields",
    "ExponentialProfile",
    "FitResult",
    "IntruderFields",
    "MeasuredProfile",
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
