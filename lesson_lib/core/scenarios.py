"""The course's scenario: one source for every constant that describes the set-up.

Notebooks, the loop, the visualiser, the grader, the benchmark and the tests import these
names rather than typing the numbers.  The arm itself (link lengths, limits, base pose) is
described by its URDF (``robot.load_arm``), and the physics (gravity, the 240 Hz step) by
``ballistics``.

* ``START_POSE``: the arm's joint vector (slider m, shoulder rad, elbow rad) at the start of
  every throw, at rest: elbow up, out of the ball's way.
* ``DEMO_THROW``: the write-up's example throw, p0 = (4, 3, 1.5) m, v0 = (-4, -3, 5) m/s.
* ``WRITE_UP_THROWS``: the write-up's distribution of throws, uniform in
  p0 in [3.5, 5] x [2, 4] x [1, 2] m and v0 in [-5, -3] x [-4, -2] x [3, 6] m/s.
* ``BALL_RADIUS``: 0.03 m.  It is also the hit radius (an end effector within one radius of
  the ball's centre touches it) and the height of the lowest catchable crossing (the ball's
  centre one radius above the ground).
* ``OBSERVATION_SIGMA``: 0.005 m, the sensor's noise per axis.
* ``OBSERVATION_WINDOW_S``: 0.15 s of watching before the first decision.
* ``GRAVITY_PRIOR_STD``: 0.05 m/s^2, how well the estimator knows g in advance (g's spread
  over the Earth's surface).
* ``FAILSAFE_TIME_S``: 0.1 s; with less time to go the loop stops re-planning.
* ``SOLVE_RATE_HZ``: 20 Hz re-planning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lesson_lib.core.ballistics import BallState

START_POSE: tuple[float, float, float] = (0.0, 1.2, -1.8)
DEMO_P0: tuple[float, float, float] = (4.0, 3.0, 1.5)
DEMO_V0: tuple[float, float, float] = (-4.0, -3.0, 5.0)
DEMO_THROW = BallState(np.array(DEMO_P0), np.array(DEMO_V0))

BALL_RADIUS = 0.03
HIT_RADIUS = BALL_RADIUS
OBSERVATION_SIGMA = 0.005
OBSERVATION_WINDOW_S = 0.15
GRAVITY_PRIOR_STD = 0.05
FAILSAFE_TIME_S = 0.1
SOLVE_RATE_HZ = 20.0


@dataclass(frozen=True)
class ThrowDistribution:
    """Uniform ranges for the spawn point p0 and the velocity v0 (world, m and m/s)."""

    p_low: tuple[float, float, float] = (3.5, 2.0, 1.0)
    p_high: tuple[float, float, float] = (5.0, 4.0, 2.0)
    v_low: tuple[float, float, float] = (-5.0, -4.0, 3.0)
    v_high: tuple[float, float, float] = (-3.0, -2.0, 6.0)

    def sample(self, n: int, seed: int) -> list[BallState]:
        """n throws; throw i depends only on (seed, i), so a longer campaign extends a
        shorter one with the same seed."""
        return [self.throw(seed, i) for i in range(n)]

    def throw(self, seed: int, index: int) -> BallState:
        rng = np.random.default_rng(np.random.SeedSequence([seed, index, 0xB411]))
        return BallState(rng.uniform(self.p_low, self.p_high), rng.uniform(self.v_low, self.v_high))

    def ranges(self) -> dict[str, tuple[float, float]]:
        """Each component's (low, high): x0, y0, z0, vx, vy, vz."""
        names = ("x0", "y0", "z0", "vx", "vy", "vz")
        lows, highs = self.p_low + self.v_low, self.p_high + self.v_high
        return {name: (lo, hi) for name, lo, hi in zip(names, lows, highs, strict=False)}


WRITE_UP_THROWS = ThrowDistribution()
