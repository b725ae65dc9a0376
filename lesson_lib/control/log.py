"""What the interceptor writes down during a throw: its estimates, plans and solves, and
when it decided, froze or gave up (an ``Episode`` is a ``ControlLog``: the controller writes
straight into the throw's record)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lesson_lib.mpc.feasibility import Feasibility
from lesson_lib.mpc.plans import MPCResult


@dataclass(frozen=True)
class SolveRecord:
    """One MPC cycle: when, with what horizon and target, and how the solve went."""

    t: float
    T_remain: float
    t_cross: float
    target_xz: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    warm: bool


@dataclass(frozen=True)
class EstimateRecord:
    """One prediction of the crossing: when it was made, from how many observations, and
    the predicted time (absolute, s) and point (world, m)."""

    t: float
    n_observations: int
    t_cross: float
    point: np.ndarray


@dataclass
class ControlLog:
    """What the interceptor decided and did during one throw (an ``Episode`` is one, so the
    controller writes straight into the throw's record)."""

    estimates: list[EstimateRecord] = field(default_factory=list)
    plans: list[tuple[float, MPCResult]] = field(default_factory=list)
    solves: list[SolveRecord] = field(default_factory=list)
    decision: Feasibility | None = None  # the decision rule's verdict: to try, or why not
    decided_at: float | None = None  # when it was made (s)
    decision_state: np.ndarray | None = None  # the joint state (q, qdot) it was made from
    feasibility: Feasibility | None = None  # the latest verdict (it changes when abandoning)
    frozen_at: float | None = None
    abandoned_at: float | None = None
    best_effort_solves: int = 0
