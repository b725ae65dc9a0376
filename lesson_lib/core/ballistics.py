"""The ball in flight and where it crosses the arm's plane.  Lesson 02.

Continuous model (no drag):   p(t) = p0 + v0 t + g t^2 / 2,   g = (0, 0, -9.81)

PyBullet instead steps semi-implicit Euler with dt = 1/240 s:

    v_{k+1} = v_k + g dt,   p_{k+1} = p_k + v_{k+1} dt

so after n steps  p_n = p0 + n dt v0 + g dt^2 n (n + 1) / 2, which is the continuous
formula plus g dt t / 2 (20 mm after 1 s).

The ball crosses the plane y = y_plane at  T_cross = (y_plane - y0) / vy  (with y_plane = 0,
the write-up's T_cross = -y0 / vy), provided vy moves it towards the plane.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

STANDARD_GRAVITY = 9.81  # g, m/s^2: the one gravity constant of the course
GRAVITY = np.array([0.0, 0.0, -STANDARD_GRAVITY])  # the world's gravity vector (z up)
PHYSICS_DT = 1.0 / 240.0  # PyBullet's step, s

# Air drag on the course's ball, F = -1/2 rho C_d A |v| v, as an acceleration -k |v| v with
# k = rho C_d pi r^2 / (2 m).  The ball is the size and mass of a tennis ball (3 cm radius,
# 57 g, as urdf/ball.urdf); C_d = 0.55 is the drag coefficient measured for tennis balls in
# wind tunnels, 0.55-0.6 ([Mehta 2001] in REFERENCES.md); rho = 1.2 kg/m^3 is air at about
# 20 C at sea level.
AIR_DENSITY = 1.2  # kg/m^3
BALL_DRAG_COEFFICIENT = 0.55
BALL_MASS = 0.057  # kg
DRAG_K = AIR_DENSITY * BALL_DRAG_COEFFICIENT * math.pi * 0.03**2 / (2.0 * BALL_MASS)  # 1/m


class NoCrossing(ValueError):
    """The ball never reaches the arm's plane (it moves parallel to it, or away from it)."""


@dataclass(frozen=True)
class BallState:
    """Position p and velocity v of the ball, in world coordinates (m, m/s)."""

    p: np.ndarray
    v: np.ndarray

    def __post_init__(self) -> None:
        for name in ("p", "v"):
            value = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if value.shape != (3,):
                raise ValueError(f"ball {name} must have 3 components, got {value.shape[0]}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"ball {name} must be finite, got {value}")
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class PlaneCrossing:
    """When (time after the state it was computed from, s) and where (world x, y, z) the
    ball crosses the arm's plane."""

    t: float
    point: np.ndarray

    @property
    def xz(self) -> np.ndarray:
        return self.point[[0, 2]]


def propagate(ball: BallState, t: float | np.ndarray) -> np.ndarray:
    """Continuous ballistic position p0 + v0 t + g t^2 / 2 at time(s) t; shape (..., 3)."""
    t = np.asarray(t, dtype=float)[..., None]
    return ball.p + ball.v * t + 0.5 * GRAVITY * t**2


def propagate_discrete(ball: BallState, n_steps: int | np.ndarray, dt: float = PHYSICS_DT) -> np.ndarray:
    """Position after n semi-implicit Euler steps: p0 + n dt v0 + g dt^2 n (n + 1) / 2."""
    n = np.asarray(n_steps, dtype=float)[..., None]
    return ball.p + n * dt * ball.v + GRAVITY * dt**2 * n * (n + 1) / 2


def drag_acceleration(v: np.ndarray, k: float = DRAG_K) -> np.ndarray:
    """The acceleration quadratic drag gives a ball moving at v: -k |v| v (m/s^2)."""
    return np.array(drag_acceleration_floats(v, k))


def drag_acceleration_floats(v: Sequence[float], k: float = DRAG_K) -> tuple[float, float, float]:
    """``drag_acceleration`` as three plain floats (the simulator's per-step call)."""
    vx, vy, vz = (float(c) for c in v)
    c = -k * math.sqrt(vx * vx + vy * vy + vz * vz)
    return c * vx, c * vy, c * vz


def step_with_drag(P: np.ndarray, V: np.ndarray, dt: float, k: float = DRAG_K) -> tuple[np.ndarray, np.ndarray]:
    """One PyBullet step of balls in air, one per row of P and V (m, m/s), the drag force from
    the velocity at the start of the step: v += (g - k |v| v) dt, p += v dt."""
    speed = np.sqrt(np.einsum("ij,ij->i", V, V))[:, None]
    V = V + (GRAVITY - k * speed * V) * dt
    return P + V * dt, V


def propagate_with_drag(ball: BallState, n_steps: int, dt: float = PHYSICS_DT, k: float = DRAG_K) -> BallState:
    """The ball after n steps of PyBullet's semi-implicit Euler with drag (``step_with_drag``)."""
    P, V = ball.p.astype(float)[None, :], ball.v.astype(float)[None, :]
    for _ in range(int(n_steps)):
        P, V = step_with_drag(P, V, dt, k)
    return BallState(P[0], V[0])


def crossing_time(y0: float, vy: float, y_plane: float = 0.0) -> float:
    """T_cross = (y_plane - y0) / vy, the time at which y0 + vy t reaches the plane.

    Raises NoCrossing when vy = 0 or when the ball moves away from the plane."""
    gap = y_plane - y0
    if not (math.isfinite(y0) and math.isfinite(vy)):
        raise NoCrossing(f"the ball's y = {y0} and vy = {vy} must be finite")
    if gap == 0.0:
        return 0.0
    if vy == 0.0:
        raise NoCrossing(f"vy = 0: the ball flies parallel to the arm's plane, {abs(gap):.3f} m from it")
    t = gap / vy
    if t < 0:
        raise NoCrossing(f"the ball moves away from the arm's plane (y = {y0:.3f} m, vy = {vy:.3f} m/s)")
    return t


def plane_crossing(ball: BallState, y_plane: float = 0.0) -> PlaneCrossing:
    """Continuous-model crossing of the plane y = y_plane."""
    t = crossing_time(ball.p[1], ball.v[1], y_plane)
    return PlaneCrossing(t, propagate(ball, t))


def discrete_plane_crossing(ball: BallState, y_plane: float = 0.0, dt: float = PHYSICS_DT) -> PlaneCrossing:
    """Crossing as the simulator produces it: y moves by vy dt each step exactly (gravity
    is along z), so the crossing falls at the same T_cross, while x and z follow the
    stepped trajectory, linearly interpolated between the two steps that bracket it."""
    t = crossing_time(ball.p[1], ball.v[1], y_plane)
    n = math.floor(t / dt)
    a, b = propagate_discrete(ball, n, dt), propagate_discrete(ball, n + 1, dt)
    s = t / dt - n
    return PlaneCrossing(t, a + s * (b - a))


def crossing_fraction(gap_before: float, gap_after: float) -> float | None:
    """Where in a step the ball crossed the plane, from its signed distance to the plane
    before (``gap_before``) and after (``gap_after``) the step: the fraction
    s = gap_before / (gap_before - gap_after) in (0, 1], or None when it did not cross.

    A ball already on the plane before the step (gap_before = 0) crossed in an earlier
    step.  Every interpolated crossing (the referee's, the exercises') uses this, then
    interpolates whatever it needs as (1 - s) a + s b."""
    if gap_before == 0.0 or gap_before * gap_after > 0.0:
        return None
    return gap_before / (gap_before - gap_after)


@dataclass(frozen=True)
class AirDrag:
    """The ball flies through air (``LoopConfig.drag``; None is the write-up's vacuum):
    quadratic drag, the acceleration -k |v| v (``DRAG_K`` for the course's ball)."""

    k: float = DRAG_K

    def __post_init__(self) -> None:
        if not isinstance(self.k, (int, float)) or not math.isfinite(self.k) or not self.k > 0:
            raise ValueError(f"AirDrag.k must be a finite number > 0 (1/m), got {self.k!r}")

    def acceleration(self, v: Sequence[float]) -> np.ndarray:
        """The drag's acceleration at velocity v: -k |v| v (m/s^2; ``BallForce``)."""
        return drag_acceleration(v, self.k)

    def acceleration_floats(self, v: Sequence[float]) -> tuple[float, float, float]:
        """``acceleration`` as three plain floats (what the world applies every step)."""
        return drag_acceleration_floats(v, self.k)

    def describe(self, config: object = None) -> str:
        what = "air drag" if self.k == DRAG_K else f"air drag (k = {self.k:g} 1/m)"
        estimator = getattr(config, "estimator", None)
        return what if estimator is None else f"{what} (estimator {estimator})"

    @staticmethod
    def absent_json() -> dict[str, object]:
        return {"ball_drag": False}

    def to_json(self) -> dict[str, object]:
        return {"ball_drag": True}


@runtime_checkable
class BallForce(Protocol):
    """A part that pushes the ball (``AirDrag``): its acceleration (m/s^2) at velocity v,
    which the world applies as the force m a before every step."""

    def acceleration(self, v: Sequence[float]) -> np.ndarray: ...
