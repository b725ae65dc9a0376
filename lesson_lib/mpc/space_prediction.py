"""The ball's predicted flight as the meeting planners see it (lesson 12): p(t) and v(t) at any
absolute time (``BallPrediction``; the course's estimators give one, ``control.space_flight``),
the drag-free flight of a known state (``BallisticFlight``: the truth of a throw in vacuum),
and the points and incoming directions along it (``flight_along``), which the reach test and
the scan over meeting times read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from lesson_lib.core.ballistics import GRAVITY


class BallPrediction(Protocol):
    """The ball's predicted flight: position and velocity at absolute times (the course's
    ``TrajectoryFit`` is one)."""

    def position(self, t: Any) -> np.ndarray: ...

    def velocity(self, t: float) -> np.ndarray: ...


@dataclass(frozen=True)
class BallisticFlight:
    """p(t) = p0 + v0 (t - t0) + g (t - t0)^2 / 2: a flight without drag (the truth of a throw,
    or any prediction given by its state at t0)."""

    p0: np.ndarray
    v0: np.ndarray
    t0: float = 0.0
    gravity: np.ndarray = field(default_factory=lambda: GRAVITY.copy())

    def position(self, t: Any) -> np.ndarray:
        s = np.asarray(t, dtype=float)[..., None] - self.t0
        return np.asarray(self.p0) + np.asarray(self.v0) * s + 0.5 * self.gravity * s * s

    def velocity(self, t: float) -> np.ndarray:
        return np.asarray(self.v0) + self.gravity * (float(t) - self.t0)


def flight_along(prediction: BallPrediction, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The predicted positions (M, 3) at times t (M,) and the ball's incoming directions there,
    -v / |v| (M, 3)."""
    v = np.array([prediction.velocity(float(s)) for s in t]).reshape(-1, 3)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(prediction.position(t)).reshape(-1, 3), -v / np.linalg.norm(v, axis=1)[:, None]
