"""The Panda's loop configuration (lesson 12): the planar schedule, the parts that apply in
space, and the meeting planners' settings.

The schedule is ``LoopConfig``'s (0.15 s of watching, 20 Hz re-planning inside the 240 Hz
simulation, no re-planning under 0.1 s to the meeting).  The parts:

* ``camera`` (``sensing.camera.CameraConfig``), ``latency`` (``control.latency.LatencyConfig``:
  a plan computed at t acts from t + the latency) and ``drag`` (``core.ballistics.AirDrag``) as
  in the plane; the estimators are the course's ``batch``, ``kalman`` and ``drag`` (its state
  stepped on through the drag model, ``control.space_flight.DragFlight``);
* ``motors``: ``VelocityMotors()`` (the ideal servos) or ``TorqueMotors(feedforward,
  effort_scale)``, within the Panda's published torques;
* ``catching``: the ball collides with the cup (and the arm, the table, the floor) and the
  judge says whether it stayed in;
* ``decision``: ``SpaceWindowRule()`` (the write-up's) or ``SpaceEarlyRule(commit)``;
* ``mpc``: ``SpaceMPCConfig`` (horizon, weights, the cone, the table's height, the meeting
  window, the scan), by default its own defaults but for the scan, stopped once
  ``LOOP_SCAN_STOP_RISING`` candidates in a row cost more than the one before
  (``scan_stop_rising``: a verdict of feasible or not never changes, as the scan stops only
  after plans; a choice does only when J(T) has a second, earlier minimum); ``backend``: the
  fixed-time OCP's solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from lesson_lib.control.latency import LatencyConfig
from lesson_lib.control.space_interceptor import SpaceEarlyRule, SpaceWindowRule
from lesson_lib.core.ballistics import AirDrag
from lesson_lib.core.panda import PANDA_START_POSE
from lesson_lib.core.scenarios import (
    FAILSAFE_TIME_S,
    GRAVITY_PRIOR_STD,
    OBSERVATION_SIGMA,
    OBSERVATION_WINDOW_S,
    SOLVE_RATE_HZ,
)
from lesson_lib.loop.config import LoopConfig
from lesson_lib.mpc.space_config import ScanMethod, SpaceMPCConfig
from lesson_lib.mpc.space_mpc import DEFAULT_SPACE_BACKEND
from lesson_lib.sensing.camera import CameraConfig
from lesson_lib.world.motors import TorqueMotors, VelocityMotors
from lesson_lib.world.space_referee import SPACE_HIT_TOLERANCE

SPACE_ESTIMATORS = ("batch", "kalman", "drag")
SPACE_DECISION_RULES = {"window": SpaceWindowRule, "early": SpaceEarlyRule}
# the loop's scan stops 3 candidates past a minimum of J(T): on campaign --arm panda --n 30 --seed 0
# --catch every record as with the whole scan but the solve counts; with 2, one bound's meeting
# moved from J's earlier, lower minimum to its later one
LOOP_SCAN_STOP_RISING = 3
# the loop's own scan and re-choice: the coarse scan (ScanMethod.COARSE: 6 candidates, not 12) and a
# re-choice of T every LOOP_RESCAN_EVERY re-plans, not 5 (docs/performance.md: together half the solves,
# and 100 throws of PANDA_THROWS met and caught as before); the all-knowing bound scans thoroughly
LOOP_RESCAN_EVERY = 10
LOOP_MPC = SpaceMPCConfig(
    scan_stop_rising=LOOP_SCAN_STOP_RISING, scan=ScanMethod.COARSE, rescan_every=LOOP_RESCAN_EVERY
)


@dataclass(frozen=True)
class SpaceLoopConfig:
    """The Panda's loop: the module's docstring says what each part does.  ``hit_tolerance``:
    the cup's opening this close (m) to the ball's centre at the meeting intercepts it;
    ``t_max_s``: the longest episode; ``hold_after_s``: simulate this long after the meeting
    (the catch judge needs 0.5 s)."""

    observation_window_s: float = OBSERVATION_WINDOW_S
    solve_rate_hz: float = SOLVE_RATE_HZ
    failsafe_time_s: float = FAILSAFE_TIME_S
    noise_sigma: float = OBSERVATION_SIGMA
    gravity_prior_std: float | None = GRAVITY_PRIOR_STD
    q_start: tuple[float, ...] = PANDA_START_POSE
    hit_tolerance: float = SPACE_HIT_TOLERANCE
    hold_after_s: float = 0.1
    t_max_s: float = 3.0
    camera: CameraConfig | None = None
    latency: LatencyConfig | None = None
    drag: AirDrag | None = None
    motors: VelocityMotors | TorqueMotors = VelocityMotors()
    catching: bool = False
    estimator: str = "batch"
    decision: SpaceWindowRule | SpaceEarlyRule = SpaceWindowRule()
    mpc: SpaceMPCConfig = field(default_factory=lambda: LOOP_MPC)
    backend: str = DEFAULT_SPACE_BACKEND

    def __post_init__(self) -> None:
        numbers = ("observation_window_s", "solve_rate_hz", "failsafe_time_s", "noise_sigma", "hit_tolerance")
        numbers += ("t_max_s",)
        for name in numbers:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"SpaceLoopConfig.{name} must be a finite number >= 0, got {value!r}")
        if self.estimator not in SPACE_ESTIMATORS:
            choices = ", ".join(SPACE_ESTIMATORS)
            raise ValueError(f"SpaceLoopConfig.estimator = {self.estimator!r}; in space choose one of {choices}")
        if not isinstance(self.decision, (SpaceWindowRule, SpaceEarlyRule)):
            rules = "SpaceWindowRule() or SpaceEarlyRule()"
            raise ValueError(f"SpaceLoopConfig.decision must be {rules}, got {self.decision!r}")
        if len(self.q_start) != 7:
            raise ValueError(f"SpaceLoopConfig.q_start must be 7 joint values, got {self.q_start!r}")

    # the planar schedule's step counts, from the same fields
    max_steps = LoopConfig.max_steps
    steps_per_solve = LoopConfig.steps_per_solve
    window_samples = LoopConfig.window_samples

    def effects(self) -> list[str]:
        """The world effects present, in words (empty: the ideal world)."""
        out = []
        for part in (self.camera, self.latency, self.drag, self.motors):
            described = part.describe(None) if part is not None else None
            if described:
                out.append(described)
        return out
