"""The sensor between the simulator's ball and the estimator.  Lessons 03 and 10.

An observer is called once per captured frame as ``observer(p_true, rng)`` and returns what
the sensor reports: a 3-vector, or anything else (NaN, the wrong shape) for a dropped frame.
``camera.Camera`` decides when frames are captured (its rate), lost, and delivered (its delay).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lesson_lib.core.scenarios import OBSERVATION_SIGMA

Observer = Callable[[np.ndarray, np.random.Generator], np.ndarray]


@dataclass(frozen=True)
class GaussianObserver:
    """A sensor that reports the true position plus N(0, sigma^2) noise on each axis:
    p_true + rng.normal(0, sigma, 3) per frame.  ``noise(rng, n)`` draws the noise of the
    next n frames at once: the numbers n frames would draw one after the other, in the same
    order (the camera draws ahead when nothing else draws from its generator)."""

    sigma: float = OBSERVATION_SIGMA

    def __call__(self, p_true: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return p_true + rng.normal(0.0, self.sigma, size=3)

    def noise(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """The noise of n frames, one row each."""
        return rng.normal(0.0, self.sigma, size=(n, 3))


def gaussian_observer(sigma: float = OBSERVATION_SIGMA) -> Observer:
    """A sensor that reports the true position plus N(0, sigma^2) noise on each axis."""
    return GaussianObserver(sigma)
