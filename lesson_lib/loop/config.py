"""The loop's schedule and set-up, ``LoopConfig``: one frozen dataclass that the loop, the
controller and the Episode record share.  Its defaults come from ``scenarios``."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from lesson_lib.core.ballistics import PHYSICS_DT
from lesson_lib.core.scenarios import (
    FAILSAFE_TIME_S,
    GRAVITY_PRIOR_STD,
    HIT_RADIUS,
    OBSERVATION_SIGMA,
    OBSERVATION_WINDOW_S,
    SOLVE_RATE_HZ,
    START_POSE,
)
from lesson_lib.mpc.backends import BACKENDS, DEFAULT_BACKEND
from lesson_lib.mpc.config import MPCConfig
from lesson_lib.world.motors import MOTOR_MODES

ESTIMATORS = ("batch", "kalman", "drag")
# how a catching arm meets the ball (lesson 11): the interception MPC (nearly at rest), or the
# catching MPC with the ball's in-plane velocity matched as a cost or as a constraint
CATCH_MATCHINGS = ("off", "cost", "constraint")
OBSERVATION_TIMES = ("capture", "arrival")
DECISIONS = ("window", "early")


@dataclass(frozen=True)
class LoopConfig:
    """The loop's schedule and set-up.

    * ``observation_window_s``: watch this long (s) before the first decision;
    * ``solve_rate_hz``: re-plan this often;  ``failsafe_time_s``: stop re-planning with
      less than this (s) to go and let the last plan play out;
    * ``noise_sigma``: the sensor's noise per axis (m), also the fit's weight;
      ``gravity_prior_std``: the estimator's prior on g (m/s^2; None for the plain fit);
    * ``q_start``: the arm's joint vector at the start, at rest;
    * ``hit_radius``: an end effector this close (m) to the ball at the crossing hits it;
    * ``hold_after_s``: keep simulating this long after the crossing;  ``t_max_s``: the
      longest episode (s);  ``crossing_slack_s``: a crossing predicted later than
      t_max_s - hold_after_s - crossing_slack_s is not attempted (``beyond_horizon``): the
      episode could end before it;
    * ``plausible_sigmas``: a "no" from the check stands only if it also holds for the
      crossings this many standard deviations away (else ``crossing_uncertain``);
    * ``camera_rate_hz``: frames per second (None: one every physics step);
      ``camera_delay_s``: each frame reaches the controller this long after its capture;
      ``camera_drop_rate``: the share of frames lost; ``observation_time``: the time the
      estimator is given for a frame, ``"capture"`` (right) or ``"arrival"`` (what a
      controller that ignores the delay does) -- all off by default (``observer.Camera``);
    * ``latency_s``: the compute latency charged to the simulated clock: a plan computed at t
      acts from t + latency_s (plus the solve's own measured time when ``latency_from_solve``;
      not reproducible then); ``latency_compensation``: plan from the state predicted for
      that moment (else from the state at t, which the arm has left by then);
      ``late_plan_from_start``: play a late plan from its first node when it arrives (the
      naive controller: the plan for t played from t + latency) instead of on the clock it
      was planned for;
    * ``ball_drag``: the ball flies through air (quadratic drag, ``ballistics.DRAG_K``), not
      vacuum; only ``estimator="drag"`` models it;
    * ``motors``: ``"velocity"`` (the write-up's ideal servos: the dead-beat velocity command,
      up to 500 N m) or ``"torque"`` (torques within the URDF's efforts times
      ``motor_effort_scale``, ``motors.TorqueController``); ``motor_feedforward``: with the
      arm's inverse dynamics (computed torque), else plain PD;
    * ``catching``: the arm carries the catcher (``robot.CATCHER_URDF``) and the ball
      collides with it; the episode runs on ``catching.CATCH_HOLD_S`` past the crossing and
      ``catching.CatchJudge`` says whether the ball stayed in;  ``catch_matching``: how the
      arm meets the ball, ``"cost"`` or ``"constraint"`` (the catching MPC,
      ``mpc.catching.CatchingMPC``: the cup moving with the ball at the crossing, as a
      weighted cost or a hard equality, then braking to rest) or ``"off"`` (the interception
      MPC, which arrives nearly at rest and holds the pose);  ``catch_backend``,
      ``catch_fallback_backend``: the catching MPC's solvers (the SQP that serves the
      interception reaches its iteration cap on a third of the catching problems; fatrop
      solves them, IPOPT when it does not);
    * ``estimator``: ``"batch"`` (the write-up's least-squares re-fit), ``"kalman"`` (the
      recursive filter, ``kalman.KalmanEstimator``: the same answers, a fixed cost per step)
      or ``"drag"`` (``drag_fit.DragEstimator``: nonlinear least squares through a model with
      air drag);
    * ``decision``: ``"window"`` (the write-up's: watch ``observation_window_s``, decide once)
      or ``"early"`` (look at 20 Hz from the 5th observation; commit when the crossing is
      feasible and so are at least ``commit_probability`` of its samples, give up when
      neither it nor any sample is, else keep looking, and meanwhile move towards it when
      at least ``shadow_probability`` are);  ``POLICIES`` names the useful pairs;
    * ``mpc``: the MPC's horizon, weights and caps;  ``backend``: its solver;
      ``fallback_backend``: the solver tried when the first fails on a possible problem;
      ``closest_approach_backend``: the solver of the closest-approach MPC (IPOPT: robust on
      the rare, hard problems it gets, where speed matters less)."""

    observation_window_s: float = OBSERVATION_WINDOW_S
    solve_rate_hz: float = SOLVE_RATE_HZ
    failsafe_time_s: float = FAILSAFE_TIME_S
    noise_sigma: float = OBSERVATION_SIGMA
    gravity_prior_std: float | None = GRAVITY_PRIOR_STD
    q_start: tuple[float, float, float] = START_POSE
    hit_radius: float = HIT_RADIUS
    hold_after_s: float = 0.1
    t_max_s: float = 4.0
    crossing_slack_s: float = 0.5
    plausible_sigmas: float = 2.0
    camera_rate_hz: float | None = None
    camera_delay_s: float = 0.0
    camera_drop_rate: float = 0.0
    observation_time: str = "capture"
    latency_s: float = 0.0
    latency_from_solve: bool = False
    latency_compensation: bool = True
    late_plan_from_start: bool = False
    ball_drag: bool = False
    motors: str = "velocity"
    motor_feedforward: bool = True
    motor_effort_scale: float = 1.0
    catching: bool = False
    catch_matching: str = "cost"
    catch_backend: str = "fatrop"
    catch_fallback_backend: str | None = "ipopt"
    estimator: str = "batch"
    decision: str = "window"
    commit_probability: float = 0.9
    shadow_probability: float = 0.15
    mpc: MPCConfig = MPCConfig()
    backend: str = DEFAULT_BACKEND
    fallback_backend: str | None = "fatrop"
    closest_approach_backend: str = "ipopt"

    def __post_init__(self) -> None:
        """Refuse values that would make the loop meaningless, naming the field."""
        positive = ("solve_rate_hz", "hit_radius", "t_max_s", "motor_effort_scale")
        at_least_zero = (
            "observation_window_s",
            "failsafe_time_s",
            "noise_sigma",
            "hold_after_s",
            "crossing_slack_s",
            "plausible_sigmas",
            "commit_probability",
            "shadow_probability",
            "camera_delay_s",
            "camera_drop_rate",
            "latency_s",
        )
        for name in positive + at_least_zero:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"LoopConfig.{name} must be a finite number, got {value!r}")
            if name in positive and not value > 0:
                raise ValueError(f"LoopConfig.{name} must be > 0, got {value!r}")
            if name in at_least_zero and not value >= 0:
                raise ValueError(f"LoopConfig.{name} must be >= 0, got {value!r}")
        rate = self.camera_rate_hz
        if rate is not None and not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise ValueError(f"LoopConfig.camera_rate_hz must be None or a finite number > 0, got {rate!r}")
        if not self.camera_drop_rate < 1.0:
            raise ValueError(f"LoopConfig.camera_drop_rate must be < 1, got {self.camera_drop_rate!r}")
        for name in ("commit_probability", "shadow_probability"):
            if getattr(self, name) > 1.0:
                raise ValueError(f"LoopConfig.{name} must be <= 1, got {getattr(self, name)!r}")
        g = self.gravity_prior_std
        if g is not None and not (isinstance(g, (int, float)) and math.isfinite(g) and g > 0):
            raise ValueError(f"LoopConfig.gravity_prior_std must be None or a finite number > 0, got {g!r}")
        if len(self.q_start) != 3 or not all(math.isfinite(float(v)) for v in self.q_start):
            raise ValueError(f"LoopConfig.q_start must be three finite joint values, got {self.q_start!r}")
        if self.observation_window_s + self.hold_after_s >= self.t_max_s:
            raise ValueError(
                f"LoopConfig.t_max_s = {self.t_max_s} s leaves no time for a throw after "
                f"LoopConfig.observation_window_s = {self.observation_window_s} s and "
                f"LoopConfig.hold_after_s = {self.hold_after_s} s"
            )
        for name, allowed in (
            ("estimator", ESTIMATORS),
            ("decision", DECISIONS),
            ("observation_time", OBSERVATION_TIMES),
            ("motors", MOTOR_MODES),
            ("catch_matching", CATCH_MATCHINGS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"LoopConfig.{name} = {getattr(self, name)!r}; choose one of {', '.join(allowed)}")
        optional = tuple(n for n in ("fallback_backend", "catch_fallback_backend") if getattr(self, n))
        for name in ("backend", "closest_approach_backend", "catch_backend") + optional:
            if getattr(self, name) not in BACKENDS:
                raise ValueError(
                    f"LoopConfig.{name} = {getattr(self, name)!r} is not a back-end; choose one of "
                    f"{', '.join(sorted(BACKENDS))}"
                )

    @property
    def max_steps(self) -> int:
        """Physics steps in the longest episode: 4 s x 240 Hz = 960."""
        return int(round(self.t_max_s / PHYSICS_DT))

    @property
    def steps_per_solve(self) -> int:
        """Physics steps between two re-plans: 240 Hz / 20 Hz = 12."""
        return max(1, round(1.0 / (self.solve_rate_hz * PHYSICS_DT)))

    @property
    def window_samples(self) -> int:
        """Physics steps in the observation window: 0.15 s x 240 Hz = 36."""
        return max(1, round(self.observation_window_s / PHYSICS_DT))


# named policies: (estimator, decision); "write-up" is the write-up's, unchanged
POLICIES: dict[str, tuple[str, str]] = {
    "write-up": ("batch", "window"),
    "kalman-window": ("kalman", "window"),
    "early": ("kalman", "early"),
}
DEFAULT_POLICY = "write-up"


def with_policy(config: LoopConfig, name: str) -> LoopConfig:
    """The configuration with the named policy's estimator and decision rule."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose one of {', '.join(POLICIES)}")
    estimator, decision = POLICIES[name]
    return replace(config, estimator=estimator, decision=decision)


def policy_name(config: LoopConfig) -> str:
    """The name of the configuration's policy (or "estimator+decision" if it has none)."""
    pair = (config.estimator, config.decision)
    return next((name for name, p in POLICIES.items() if p == pair), "+".join(pair))


# The real world of lesson 10: each effect as (what it changes, how it is compensated, how
# not).  All four together are ``real_world``; ``degradation_table`` takes them one at a time.
@dataclass(frozen=True)
class Effect:
    """One real-world effect: the configuration fields that switch it on, the fields of its
    compensation and of its absence, and every field whose leaving its default means the
    effect is on (``switches``; the latency is on when measured, too)."""

    name: str
    description: str
    on: dict[str, object]
    compensated: dict[str, object]
    uncompensated: dict[str, object]
    switches: tuple[str, ...] = ()


EFFECTS: tuple[Effect, ...] = (
    Effect(
        "camera",
        "60 Hz camera, 30 ms delay",
        {"camera_rate_hz": 60.0, "camera_delay_s": 0.03},
        {"observation_time": "capture"},
        {"observation_time": "arrival"},
        ("camera_rate_hz", "camera_delay_s", "camera_drop_rate"),
    ),
    Effect(
        "latency",
        "30 ms compute latency",
        {"latency_s": 0.03},
        {"latency_compensation": True, "late_plan_from_start": False},
        {"latency_compensation": False, "late_plan_from_start": True},
        ("latency_s", "latency_from_solve"),
    ),
    Effect(
        "drag",
        "air drag on the ball",
        {"ball_drag": True},
        {"estimator": "drag"},
        {"estimator": "kalman"},
        ("ball_drag",),
    ),
    Effect(
        "motors",
        "torque-limited motors",
        {"motors": "torque"},
        {"motor_feedforward": True},
        {"motor_feedforward": False},
        ("motors",),
    ),
)
EFFECT_NAMES = tuple(e.name for e in EFFECTS)


def with_effects(config: LoopConfig, names: tuple[str, ...] | list[str], compensated: bool) -> LoopConfig:
    """The configuration with the named effects on, each compensated or not."""
    fields: dict[str, object] = {}
    for effect in EFFECTS:
        if effect.name in names:
            fields.update(effect.on)
            fields.update(effect.compensated if compensated else effect.uncompensated)
    unknown = set(names) - set(EFFECT_NAMES)
    if unknown:
        raise ValueError(f"unknown effect(s) {', '.join(sorted(unknown))}; choose from {', '.join(EFFECT_NAMES)}")
    return replace(config, **fields)  # type: ignore[arg-type]


def active_effects(config: LoopConfig) -> list[str]:
    """The names of the effects a configuration has on (one of ``Effect.switches`` away from
    its default)."""
    ideal = LoopConfig()
    return [e.name for e in EFFECTS if any(getattr(config, k) != getattr(ideal, k) for k in e.switches)]


def without_compensation(config: LoopConfig) -> LoopConfig:
    """The configuration with the compensation of every effect it has on switched off (the
    effects themselves as they are)."""
    active = active_effects(config)
    fields: dict[str, object] = {}
    for effect in EFFECTS:
        if effect.name in active:
            fields.update(effect.uncompensated)
    return replace(config, **fields)  # type: ignore[arg-type]


def real_world(config: LoopConfig, compensated: bool = True, measured_latency: bool = True) -> LoopConfig:
    """Every effect at once: a 60 Hz camera 30 ms late, compute latency, air drag and
    torque-limited motors, each compensated (or none).  With ``measured_latency`` (the
    command line's ``--world real``) the latency is each solve's own measured time, as on
    the machine that runs it, instead of a fixed 30 ms (which reproduces run to run)."""
    config = with_effects(config, EFFECT_NAMES, compensated)
    if measured_latency:
        config = replace(config, latency_s=0.0, latency_from_solve=True)
    return config


def describe_world(config: LoopConfig) -> str:
    """One line naming the real-world effects a configuration has on and how each is
    handled ("ideal" when none is)."""
    parts = []
    if config.camera_rate_hz is not None or config.camera_delay_s > 0 or config.camera_drop_rate > 0:
        rate = "every step" if config.camera_rate_hz is None else f"{config.camera_rate_hz:g} Hz"
        parts.append(
            f"camera {rate}, {1e3 * config.camera_delay_s:g} ms late, {100 * config.camera_drop_rate:g} % lost "
            f"({config.observation_time} times)"
        )
    if config.latency_s > 0 or config.latency_from_solve:
        amount = " + ".join(
            ([f"{1e3 * config.latency_s:g} ms"] if config.latency_s > 0 else [])
            + (["the measured solve time"] if config.latency_from_solve else [])
        )
        how = (
            "compensated"
            if config.latency_compensation
            else ("played from its start" if config.late_plan_from_start else "uncompensated")
        )
        parts.append(f"latency {amount} ({how})")
    if config.ball_drag:
        parts.append(f"air drag (estimator {config.estimator})")
    if config.motors == "torque":
        scale = "" if config.motor_effort_scale == 1.0 else f" x {config.motor_effort_scale:g}"
        parts.append(f"torque motors{scale} ({'computed torque' if config.motor_feedforward else 'plain PD'})")
    return "; ".join(parts) if parts else "ideal"
