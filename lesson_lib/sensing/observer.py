"""The sensor between the simulator's ball and the estimator.  Lessons 03 and 10.

An observer is called once per captured frame as ``observer(p_true, rng)`` and returns what
the sensor reports: a 3-vector, or anything else (NaN, the wrong shape) for a dropped frame.
A ``Camera`` decides when frames are captured (its rate), lost, and delivered (its delay).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lesson_lib.core.scenarios import OBSERVATION_SIGMA

Observer = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def gaussian_observer(sigma: float = OBSERVATION_SIGMA) -> Observer:
    """A sensor that reports the true position plus N(0, sigma^2) noise on each axis."""

    def observe(p_true: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return p_true + rng.normal(0.0, sigma, size=3)

    return observe


@dataclass(frozen=True)
class Frame:
    """One camera frame: when it was captured and when it reached the controller (s), and
    the position it reports (m; NaN for a frame the sensor lost)."""

    t_capture: float
    t_arrival: float
    p: np.ndarray


class Camera:
    """A camera between the simulator and the controller: a real sensor's rate, delay and
    lost frames (all off by default).

    It captures a frame ``rate_hz`` times a second (every physics step when None), each frame
    the ``observer``'s report of the true position; loses a frame with probability
    ``drop_rate``; and delivers each kept frame ``delay_s`` after its capture, at the first
    physics step at or after that time.  ``step(t, p_true, rng)`` is called once per physics
    step and returns the frames arriving then (in capture order).  With the defaults it is
    the write-up's sensor: a frame every step, delivered at once, no draw of ``rng`` beyond
    the observer's."""

    def __init__(
        self,
        observer: Observer,
        rate_hz: float | None = None,
        delay_s: float = 0.0,
        drop_rate: float = 0.0,
        dt: float = 1.0 / 240.0,
    ):
        if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"camera rate_hz must be a positive number or None, got {rate_hz!r}")
        if not (math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"camera delay_s must be a finite number >= 0, got {delay_s!r}")
        if not 0.0 <= drop_rate < 1.0:
            raise ValueError(f"camera drop_rate must be in [0, 1), got {drop_rate!r}")
        self.observer, self.rate_hz, self.delay_s, self.drop_rate, self.dt = observer, rate_hz, delay_s, drop_rate, dt
        self.reset()

    def reset(self) -> None:
        self._in_flight: deque[Frame] = deque()
        self._next_capture = 0.0
        self.n_captured = 0
        self.n_lost = 0

    def step(self, t: float, p_true: np.ndarray, rng: np.random.Generator) -> list[Frame]:
        """Capture at t if a frame is due, then deliver every frame that has arrived by t."""
        eps = 1e-9 * self.dt
        if self.rate_hz is None or t >= self._next_capture - eps:
            if self.rate_hz is not None:
                self._next_capture += 1.0 / self.rate_hz
            self.n_captured += 1
            if self.drop_rate > 0.0 and rng.random() < self.drop_rate:
                self.n_lost += 1
            else:
                p = np.asarray(self.observer(p_true, rng), dtype=float)
                self._in_flight.append(Frame(t, t + self.delay_s, p))
        arrived = []
        while self._in_flight and self._in_flight[0].t_arrival <= t + eps:
            arrived.append(self._in_flight.popleft())
        return arrived
