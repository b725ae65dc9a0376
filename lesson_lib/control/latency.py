"""Compute latency (lesson 10): where a plan computed now starts when it acts only later."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lesson_lib.mpc.plans import MPCResult


def late_plan_start(
    plan: MPCResult | None, plan_t0: float, t_now: float, latency: float, q: np.ndarray
) -> tuple[float, np.ndarray]:
    """Where a plan computed now should start, when it will act only after ``latency``:

        t_plan = t_now + latency,   x0 = x_plan(t_plan - plan_t0),

    the state the plan being followed (started at ``plan_t0``) puts the arm in at t_plan,
    because that plan is what the arm does while the new one is being computed.  With no
    plan to follow the arm holds q, at rest.  Returns (t_plan, x0) with x0 = [q; qdot]."""
    t_plan = t_now + latency
    if plan is None:
        return t_plan, np.concatenate([q, np.zeros(3)])
    return t_plan, plan.state_at(t_plan - plan_t0)


PlanStart = Callable[[MPCResult | None, float, float, float, np.ndarray], tuple[float, np.ndarray]]


@dataclass(frozen=True)
class Handling:
    """How a controller handles its latency: plan from the state predicted for when the plan
    acts (``compensated``), play a late plan from its first node on arrival (``from_start``),
    and the words for it."""

    compensated: bool
    from_start: bool
    words: str


LATENCY_HANDLING: dict[str, Handling] = {  # lesson 10's three controllers
    "compensated": Handling(True, False, "compensated"),  # planned from where the arm will be, on its own clock
    "time-stamped": Handling(False, False, "uncompensated"),  # planned from the state at t, on the planned clock
    "from-start": Handling(False, True, "played from its start"),  # the naive controller
}


@dataclass(frozen=True)
class LatencyConfig:
    """The compute latency charged to the simulated clock (lesson 10): a plan computed at t
    acts from t + ``seconds`` (+ the solve's own measured time when ``measured``; not
    reproducible then), handled as ``handling`` says (a key of ``LATENCY_HANDLING``)."""

    seconds: float = 0.0
    measured: bool = False
    handling: str = "compensated"

    def __post_init__(self) -> None:
        if not isinstance(self.seconds, (int, float)) or not math.isfinite(self.seconds) or self.seconds < 0:
            raise ValueError(f"LatencyConfig.seconds must be a finite number >= 0, got {self.seconds!r}")
        if self.handling not in LATENCY_HANDLING:
            raise ValueError(f"LatencyConfig.handling = {self.handling!r}; choose one of {', '.join(LATENCY_HANDLING)}")

    @property
    def compensated(self) -> bool:
        """Plans start from the state predicted for when they act (``late_plan_start``)."""
        return LATENCY_HANDLING[self.handling].compensated

    @property
    def from_start(self) -> bool:
        """A late plan is played from its first node when it arrives (the naive controller)."""
        return LATENCY_HANDLING[self.handling].from_start

    def expected(self, last_solve_s: float) -> float:
        """The latency the next plan should expect (s): ``seconds``, plus the last cycle's
        measured solve time when ``measured``."""
        return self.seconds + (last_solve_s if self.measured else 0.0)

    def acts_at(self, t_now: float, solve_s: float) -> float:
        """When a plan computed at t_now from a solve of ``solve_s`` seconds starts to act."""
        return t_now + self.seconds + (solve_s if self.measured else 0.0)

    def clock_start(self, t_plan: float, acts_at: float) -> float:
        """Where a late plan's clock starts: where it was planned from, or on arrival."""
        return acts_at if self.from_start else t_plan

    def describe(self, config: object = None) -> str | None:
        """One line, or None for a latency of nothing."""
        if self.seconds == 0 and not self.measured:
            return None
        amount = " + ".join(
            ([f"{1e3 * self.seconds:g} ms"] if self.seconds > 0 else [])
            + (["the measured solve time"] if self.measured else [])
        )
        return f"latency {amount} ({LATENCY_HANDLING[self.handling].words})"

    @staticmethod
    def absent_json() -> dict[str, object]:
        return NO_LATENCY.to_json()

    def to_json(self) -> dict[str, object]:
        return {
            "latency_s": self.seconds,
            "latency_from_solve": self.measured,
            "latency_compensation": self.compensated,
            "late_plan_from_start": self.from_start,
        }


NO_LATENCY = LatencyConfig()  # the write-up's: a plan acts the moment it is computed


class PlanQueue:
    """The plan the arm follows (and the time its clock starts), and the one still being
    computed when there is latency: it takes over once the time it acts has come."""

    def __init__(self) -> None:
        self.plan: MPCResult | None = None
        self.t0 = 0.0
        self.pending: tuple[MPCResult, float, float] | None = None  # (plan, its clock's start, when it acts)

    @property
    def busy(self) -> bool:
        """A plan is still being computed: the solver starts no other."""
        return self.pending is not None

    def latest(self) -> tuple[MPCResult | None, float]:
        """The newest plan and its clock's start: the one being computed, else the one followed."""
        return (self.pending[0], self.pending[1]) if self.pending is not None else (self.plan, self.t0)

    def push(self, plan: MPCResult, t0: float, acts_at: float, t_now: float) -> None:
        """A plan computed at t_now, whose clock starts at t0: followed at once, or queued
        until ``acts_at`` when that is later."""
        if acts_at > t_now:
            self.pending = (plan, t0, acts_at)
        else:
            self.plan, self.t0 = plan, t0

    def take(self, t_now: float) -> None:
        """Switch to the plan being computed once its time has come."""
        if self.pending is not None and t_now >= self.pending[2] - 1e-12:
            self.plan, self.t0, _ = self.pending
            self.pending = None

    def clear(self) -> None:
        """No plan at all: the arm holds its pose."""
        self.plan, self.pending = None, None
