"""The camera between the simulator and the controller (lesson 10): its rate, its delay and
its lost frames, and the part of ``LoopConfig`` that sets them (``CameraConfig``)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lesson_lib.sensing.observer import Observer


class Frame(NamedTuple):
    """One camera frame: when it was captured and when it reached the controller (s), and
    the position it reports (m; NaN for a frame the sensor lost), and its covariance (m^2)
    when the sensor says how well it saw it (the stereo cameras, ``vision``).  A named tuple:
    the loop makes one every physics step, and a tuple is the cheapest record to make."""

    t_capture: float
    t_arrival: float
    p: np.ndarray
    cov: np.ndarray | None = None


NOISE_AHEAD = 128  # frames whose noise the camera draws at once (about half a second at 240 Hz)
NO_NOISE = np.empty((0, 3))


class Camera:
    """A camera between the simulator and the controller: a real sensor's rate, delay and
    lost frames (all off by default).

    It captures a frame ``rate_hz`` times a second (every physics step when None), each frame
    the ``observer``'s report of the true position; loses a frame with probability
    ``drop_rate``; and delivers each kept frame ``delay_s`` after its capture, at the first
    physics step at or after that time.  ``step(t, p_true, rng)`` is called once per physics
    step and returns the frames arriving then (in capture order).  With the defaults it is
    the write-up's sensor: a frame every step, delivered at once, no draw of ``rng`` beyond
    the observer's.  The camera is the only user of the generator it is given (the loop makes
    one per throw): when it loses no frames and its observer can draw ahead (``noise``, the
    Gaussian observer's), it draws the noise of ``NOISE_AHEAD`` frames at once, the same
    numbers in the same order as one draw per frame."""

    sight = None  # it renders nothing (the stereo cameras keep a ``vision.SightLog`` here)

    def __init__(
        self,
        observer: Observer,
        rate_hz: float | None = None,
        delay_s: float = 0.0,
        drop_rate: float = 0.0,
        dt: float = 1.0 / 240.0,
    ):
        CameraConfig(rate_hz, delay_s, drop_rate)  # the one validation of the camera's numbers
        self.observer, self.rate_hz, self.delay_s, self.drop_rate, self.dt = observer, rate_hz, delay_s, drop_rate, dt
        self._at_once = rate_hz is None and delay_s == 0.0 and drop_rate == 0.0  # the write-up's sensor
        self._noise_ahead = getattr(observer, "noise", None) if drop_rate == 0.0 else None  # no other draws
        self.reset()

    def reset(self) -> None:
        self._in_flight: deque[Frame] = deque()
        self._next_capture = 0.0
        self.n_captured = 0
        self.n_lost = 0
        self._noise, self._noise_rng, self._next_noise = NO_NOISE, None, 0

    def _observe(self, p_true: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The observer's report of p_true (its noise drawn ahead where it can be)."""
        if self._noise_ahead is None:
            return np.asarray(self.observer(p_true, rng), dtype=float)
        k = self._next_noise
        if k == len(self._noise) or rng is not self._noise_rng:  # the next frames' noise, from this generator
            self._noise, self._noise_rng, k = self._noise_ahead(rng, NOISE_AHEAD), rng, 0
        self._next_noise = k + 1
        return p_true + self._noise[k]

    def step(self, t: float, p_true: np.ndarray, rng: np.random.Generator) -> list[Frame]:
        """Capture at t if a frame is due, then deliver every frame that has arrived by t."""
        if self._at_once:  # a frame every step, delivered at once, none lost: nothing waits in flight
            self.n_captured += 1
            return [Frame(t, t, self._observe(p_true, rng))]
        eps = 1e-9 * self.dt
        if self.rate_hz is None or t >= self._next_capture - eps:
            if self.rate_hz is not None:
                self._next_capture += 1.0 / self.rate_hz
            self.n_captured += 1
            if self.drop_rate > 0.0 and rng.random() < self.drop_rate:
                self.n_lost += 1
            else:
                p = self._observe(p_true, rng)
                self._in_flight.append(Frame(t, t + self.delay_s, p))
        arrived = []
        while self._in_flight and self._in_flight[0].t_arrival <= t + eps:
            arrived.append(self._in_flight.popleft())
        return arrived


# the time the estimator is given for a frame: when it was captured (right), or when it
# arrived (what a controller that ignores the camera's delay does)
FRAME_TIMES: dict[str, Callable[[Frame], float]] = {
    "capture": lambda frame: frame.t_capture,
    "arrival": lambda frame: frame.t_arrival,
}


@dataclass(frozen=True)
class CameraConfig:
    """A real camera (``LoopConfig.camera``; None is the write-up's sensor, a frame every
    physics step, at once): ``rate_hz`` frames a second (None: every step), each reaching the
    controller ``delay_s`` after its capture, a share ``drop_rate`` of them lost, and stamped
    with the time ``frame_time`` names (a key of ``FRAME_TIMES``)."""

    rate_hz: float | None = None
    delay_s: float = 0.0
    drop_rate: float = 0.0
    frame_time: str = "capture"

    def __post_init__(self) -> None:
        rate = self.rate_hz
        if rate is not None and not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise ValueError(f"CameraConfig.rate_hz must be None or a finite number > 0, got {rate!r}")
        if not isinstance(self.delay_s, (int, float)) or not math.isfinite(self.delay_s) or self.delay_s < 0:
            raise ValueError(f"CameraConfig.delay_s must be a finite number >= 0, got {self.delay_s!r}")
        drop = self.drop_rate
        if not isinstance(drop, (int, float)) or not math.isfinite(drop) or not 0.0 <= drop < 1.0:
            raise ValueError(f"CameraConfig.drop_rate must be a number in [0, 1), got {drop!r}")
        if self.frame_time not in FRAME_TIMES:
            raise ValueError(f"CameraConfig.frame_time = {self.frame_time!r}; choose one of {', '.join(FRAME_TIMES)}")

    def build(self, observer: Observer, dt: float, scene: object = None) -> Camera:
        """The camera itself, around the sensor ``observer`` (it needs nothing of the scene)."""
        return Camera(observer, self.rate_hz, self.delay_s, self.drop_rate, dt)

    def stamp(self, frame: Frame) -> float:
        """The time the estimator is given for ``frame``."""
        return FRAME_TIMES[self.frame_time](frame)

    def describe(self, config: object = None) -> str | None:
        """One line, or None for a camera that changes nothing (every step, at once, none lost)."""
        if self.rate_hz is None and self.delay_s == 0 and self.drop_rate == 0:
            return None
        rate = "every step" if self.rate_hz is None else f"{self.rate_hz:g} Hz"
        return (
            f"camera {rate}, {1e3 * self.delay_s:g} ms late, {100 * self.drop_rate:g} % lost ({self.frame_time} times)"
        )

    @staticmethod
    def absent_json() -> dict[str, object]:
        return IDEAL_CAMERA.to_json()

    def to_json(self) -> dict[str, object]:
        return {
            "camera_rate_hz": self.rate_hz,
            "camera_delay_s": self.delay_s,
            "camera_drop_rate": self.drop_rate,
            "observation_time": self.frame_time,
        }


IDEAL_CAMERA = CameraConfig()  # the write-up's sensor: every physics step, at once, nothing lost
