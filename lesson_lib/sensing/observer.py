"""The sensor between the simulator's ball and the estimator.  Lessons 03 and 10.

An observer is called once per captured frame as ``observer(p_true, rng)`` and returns what
the sensor reports: a 3-vector, or anything else (NaN, the wrong shape) for a dropped frame.
``camera.Camera`` decides when frames are captured (its rate), lost, and delivered (its delay).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lesson_lib.core.scenarios import OBSERVATION_SIGMA

Observer = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def gaussian_observer(sigma: float = OBSERVATION_SIGMA) -> Observer:
    """A sensor that reports the true position plus N(0, sigma^2) noise on each axis."""

    def observe(p_true: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return p_true + rng.normal(0.0, sigma, size=3)

    return observe
