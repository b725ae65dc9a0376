"""The ball's trajectory from noisy observations, and the crossing it predicts.  Lessons 03, 09, 10.

batch    the least-squares fit, the predicted crossing and its uncertainty, the Estimator protocol, BatchEstimator
kalman   KalmanEstimator: the Kalman filter in information form (the batch fit's answers at a fixed cost)
drag     DragEstimator: the state fitted by Gauss-Newton through a model with air drag
"""

from lesson_lib.estimation.batch import (
    MIN_DISTINCT_TIMES,
    MIN_OBSERVATIONS,
    STATE_DRAWS,
    VY_SIGNIFICANCE,
    AlreadyCrossed,
    BatchEstimator,
    EstimationError,
    Estimator,
    Fit,
    IndistinctVelocity,
    PredictedCrossing,
    TrajectoryFit,
    approaching,
    crossing_covariance,
    crossing_of,
    fit_trajectory,
    flies_in_plane,
    predict_crossing,
    validate_observations,
)
from lesson_lib.estimation.drag import (
    CONVERGED,
    FD_STEP,
    HORIZON_S,
    ITERATIONS,
    RELINEARISE,
    SAMPLE_STRIDE,
    DragEstimator,
    DragStep,
    Linearisation,
)
from lesson_lib.estimation.kalman import (
    KalmanEstimator,
    transition,
)

__all__ = [
    "STATE_DRAWS",
    "MIN_OBSERVATIONS",
    "MIN_DISTINCT_TIMES",
    "VY_SIGNIFICANCE",
    "EstimationError",
    "AlreadyCrossed",
    "IndistinctVelocity",
    "TrajectoryFit",
    "PredictedCrossing",
    "validate_observations",
    "fit_trajectory",
    "predict_crossing",
    "crossing_covariance",
    "Fit",
    "Estimator",
    "BatchEstimator",
    "crossing_of",
    "approaching",
    "flies_in_plane",
    "transition",
    "KalmanEstimator",
    "DragStep",
    "FD_STEP",
    "ITERATIONS",
    "CONVERGED",
    "RELINEARISE",
    "HORIZON_S",
    "SAMPLE_STRIDE",
    "Linearisation",
    "DragEstimator",
]
