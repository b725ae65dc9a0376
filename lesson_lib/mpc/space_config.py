"""Every constant of the 7-DOF meeting planners, with its unit and meaning.  Lesson 12.

The joints' limits come in as a ``JointBoxes`` (the Panda's published ones are in
``lesson_lib.core.panda``); everything the planners choose is in ``SpaceMPCConfig``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from lesson_lib.mpc.config import MPCConfig


@dataclass(frozen=True)
class JointBoxes:
    """Box limits of an n-joint arm, one entry a joint: q_min <= q <= q_max (rad),
    |qdot| <= qdot_max (rad/s), |qddot| <= qddot_max (rad/s^2)."""

    q_min: np.ndarray
    q_max: np.ndarray
    qdot_max: np.ndarray
    qddot_max: np.ndarray

    def __post_init__(self) -> None:
        n = None
        for name in ("q_min", "q_max", "qdot_max", "qddot_max"):
            value = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if n is not None and value.shape != (n,):
                raise ValueError(f"{name} has {value.size} entries, q_min has {n}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be finite, got {value.tolist()}")
            n = value.size
            object.__setattr__(self, name, value)
        if np.any(self.q_min >= self.q_max) or np.any(self.qdot_max <= 0) or np.any(self.qddot_max <= 0):
            raise ValueError("need q_min < q_max and positive velocity and acceleration limits")

    @property
    def dof(self) -> int:
        return int(self.q_min.size)

    @classmethod
    def from_limits(cls, limits: Any) -> JointBoxes:
        """From any object with q_min, q_max, qdot_max and qddot_max (``core.panda``'s
        ``PANDA_LIMITS``, say), or a JointBoxes itself."""
        if isinstance(limits, JointBoxes):
            return limits
        names = ("q_min", "q_max", "qdot_max", "qddot_max")
        return cls(*(np.asarray(getattr(limits, name), dtype=float) for name in names))


class ScanMethod(str, Enum):
    """How the scan over meeting times (``space_meeting.choose_meeting``) looks at its
    candidates.  The first (the latest) is solved in full from the arm held still, each next
    from its neighbour's plan stretched to its own horizon (``stretched``):

    * ``THOROUGH``: ``scan_points`` candidates, the full solve (fatrop) at each;
    * ``COARSE``: the same on ``coarse_points`` candidates, stopped once
      ``coarse_stop_rising`` candidates with plans in a row cost more than the one before
      (on the coarse grid one rise is already well past the minimum, and the earliest
      candidates are the ones not in time, whose solves fail slowly); the parabola's
      refine has farther neighbours, and a second minimum of J(T) is missed more often.
      Its re-choice (``rechoose_meeting``) takes the kept T as a re-plan and T -/+ h by
      ``continuation_steps`` QP steps alone (no plan where they do not land within
      ``continuation_tolerance``: the kept meeting stays);
    * ``CONTINUATION``: ``scan_points`` candidates, each after the first by
      ``continuation_steps`` Gauss-Newton QP steps of the real-time iteration
      (``space_rti``), its J(T) taken from their plan once it violates no constraint by
      more than ``continuation_tolerance``, the full solve where it does not; the chosen
      plan is then brought within ``rti_tolerance`` as a re-plan would be, and
      ``rechoose_meeting`` takes the same steps.  With a back-end other than "rti" it is
      the thorough scan.
    """

    THOROUGH = "thorough"
    COARSE = "coarse"
    CONTINUATION = "continuation"


def _solver_caps() -> MPCConfig:
    """200 iterations, 1 s, and fatrop's tolerance 1e-6 (1e-8 cost it a fifth more time for the
    same plans: the terminal equality is judged on its own, to ``terminal_tolerance_m``)."""
    return MPCConfig(max_iter=200, max_time_s=1.0, fatrop_tol=1e-6)


@dataclass(frozen=True)
class SpaceMPCConfig:
    """The 7-DOF fixed-time OCP and the meeting chooser.

    The fixed-time OCP (``space_mpc``), with dt = T / N:

    * ``N``: intervals of the horizon (N + 1 nodes);
    * effort  sum_k dt sum_i (u_ki / qddot_max_i)^2: each joint's acceleration as a fraction
      of its own limit, integrated over the horizon (s), so that plans of different T compare;
    * ``terminal_velocity_weight`` w_v: + w_v sum_i (qdot_Ni / qdot_max_i)^2, s: arrive
      slowing down (a joint at its top speed at T costs w_v);
    * ``cone_half_angle_deg``: the cup's +z axis within this angle of the ball's incoming
      direction -v_ball(T) / |v_ball(T)| (an inequality on their dot product);
    * ``match_fraction`` alpha and ``match_weight`` w_m (s^2/m^2): velocity matching,
      + w_m |J(q_N) qdot_N - alpha v_ball(T)|^2: the cup arrives moving with a fraction of the
      ball's velocity, which softens the impact from |v_ball| to |v_ball - v_cup|.  alpha = 0.3
      asks 1.5-2.1 m/s of the cup for the throws' 5-7 m/s, about what the joints' velocity
      limits give the cup along the ball's direction in the meeting poses (the cost asks, the
      boxes decide); w_m = 0.5 makes a cup 1 m/s off cost as much as a plan's typical effort;
    * ``brake_s`` s_b: after T the arm brakes to rest in s_b, every joint decelerating
      uniformly, qdot(T + s) = qdot_N (1 - s / s_b), so that the joints stop together and the
      cup keeps moving along the direction it met the ball with; the OCP keeps that stop
      feasible: |qdot_Ni| <= a_i s_b (the deceleration within the limits), and the stop pose
      q_N + qdot_N s_b / 2 inside the joints' boxes, its cup and links above the table;
    * ``upright_weight`` w_u: + w_u |a_cup(q_stop) - e_z|^2, the stopped cup's axis towards
      upright, so that its back plate is nearly level and the ball lies still on it;
    * ``cup_min_height_m``: the cup's opening at least this high (world z, m) at every node
      but the first: clear of the table the pedestal stands on and of the floor;
    * ``cup_back_min_height_m``: the four corners of the cup's back plate at least this high
      (m) at the same nodes and at the stop (the braking carries the cup back over the table);
    * ``link_min_height_m``: the origins of the elbow (panda_link4), the wrist (panda_link6,
      panda_link7) and the flange (panda_link8) at least this high at every node but the first and at the
      stop: the links' own radius (about 0.06-0.09 m) plus a margin above the table's top;
    * ``terminal_tolerance_m``: a solve whose |p_cup(q_N) - p(T)| exceeds this is no success.

    Choosing the meeting time (``space_meeting``):

    * ``time_weight`` w_T: the meeting's cost is J(T) = effort(T) + w_T T (per s): both
      choosers minimise the same J, the free-time OCP over T continuously, the scan over a grid;
    * ``T_bounds``: meeting times looked at, s from now;
    * ``scan_points``: candidate meeting times of the scan, evenly over the window in reach;
    * ``scan_stop_after``: once a candidate has a plan, the scan (latest first) stops after
      this many candidates in a row without one (0: it solves every candidate): the times
      before a run of "not in time" are rarely in time again, and each such solve costs a
      fatrop run to its failure;
    * ``scan_stop_rising``: the scan stops once this many candidates with plans in a row each
      cost more than the one before (0: never): past a minimum of J(T), towards the earlier
      times, which are dearer and then not in time; a second, earlier minimum is not seen;
    * ``rescan_every``: the receding horizon re-chooses T every this many re-plans (0: never), near the
      kept T: at it and ``rechoose_step_s`` (s) either side;
    * ``scan``: how many candidates, and how they are solved (``ScanMethod``: "thorough",
      "coarse" on ``coarse_points``, stopped after ``coarse_stop_rising`` rises (0:
      never), "continuation" by ``continuation_steps`` QP steps
      accepted within ``continuation_tolerance``, m, rad or rad/s).  The all-knowing
      bound always scans thoroughly (``space_feasibility.BOUND_SCAN``).

    The reach test (``space_reach``) takes the wrist's reach and the capsules of the base's
    column and of the cup (``self_collision``) from the arm (``space_arm``).

    ``solver``: caps and tolerances of the solvers, as the planar ``MPCConfig`` names them;
    ``fatrop_mu_init``: fatrop's initial barrier parameter (None: fatrop's default), which a
    warm start from a nearly optimal plan wants small (``lesson_lib bench``'s space section);
    ``warm_violation``: with the ``fatrop-warm`` back-end, a guess that violates no constraint
    by more than this (rad, rad/s or m; the shifted last plan of a re-plan, 0.007-0.021 on
    ``space_bench``'s re-plans, the scan's guesses from the next candidate mostly 0.06-0.6)
    is solved from fatrop's small barrier parameter (``space_solvers.WARM_MU_INIT``).

    With the ``rti`` back-end such a guess is first given the real-time iteration
    (``space_rti``): at most ``rti_max_steps`` Gauss-Newton QP steps, the plan used when it
    violates no constraint by more than ``rti_tolerance`` (m, rad or rad/s: the cup's distance
    from p(T) among them), else the full solve from the same guess.  1 mm, a tenth of the
    referee's 1 cm: one step landed 91 of 96 recorded re-plans within it (57 within 0.1 mm),
    and 30 throws of ``PANDA_THROWS`` (seed 0) ended as with the full solve every time, the
    misses' median 1.68 mm against 1.70 (``space_bench.rti_landing``, docs/performance.md).
    ``rti_qp_residual``: HPIPM stops a step's QP once its residuals are at most this (its
    "balance" mode's own 1e-8 took 8 interior-point iterations a QP; 1e-5, 6, a step's cost
    within 4e-5 of the tight one's, as many re-plans accepted: docs/performance.md).
    """

    N: int = 20
    terminal_velocity_weight: float = 0.1
    cone_half_angle_deg: float = 30.0
    match_fraction: float = 0.3
    match_weight: float = 0.5
    brake_s: float = 0.3
    upright_weight: float = 1.0
    cup_min_height_m: float = 0.55
    cup_back_min_height_m: float = 0.52
    link_min_height_m: float = 0.6
    terminal_tolerance_m: float = 1e-6
    time_weight: float = 0.2
    T_bounds: tuple[float, float] = (0.15, 1.5)
    scan_points: int = 12
    scan_stop_after: int = 0
    scan_stop_rising: int = 0
    rescan_every: int = 5
    rechoose_step_s: float = 0.03
    solver: MPCConfig = field(default_factory=_solver_caps)
    fatrop_mu_init: float | None = None
    warm_violation: float = 0.03
    rti_tolerance: float = 1e-3
    rti_max_steps: int = 2
    rti_qp_residual: float = 1e-5
    scan: ScanMethod = ScanMethod.THOROUGH
    coarse_points: int = 6
    coarse_stop_rising: int = 1
    continuation_steps: int = 2
    continuation_tolerance: float = 0.01

    def __post_init__(self) -> None:
        if self.N < 2 or self.scan_points < 2 or self.coarse_points < 2:
            got = (self.N, self.scan_points, self.coarse_points)
            raise ValueError(f"need N >= 2, scan_points >= 2 and coarse_points >= 2, got {got}")
        if not 0.0 < self.cone_half_angle_deg <= 180.0:
            raise ValueError(f"the cone's half angle must be in (0, 180] degrees, got {self.cone_half_angle_deg}")
        if not (0.0 <= self.match_fraction <= 1.0 and self.match_weight >= 0.0 and self.brake_s > 0.0):
            got = (self.match_fraction, self.match_weight, self.brake_s)
            raise ValueError(f"need 0 <= match_fraction <= 1, match_weight >= 0 and brake_s > 0, got {got}")
        lo, hi = self.T_bounds
        if not 0.0 < lo < hi:
            raise ValueError(f"T_bounds must be 0 < lo < hi, got {self.T_bounds}")
        methods = [m.value for m in ScanMethod]
        if self.scan not in methods:
            raise ValueError(f"SpaceMPCConfig.scan = {self.scan!r}; choose one of {methods}")
        object.__setattr__(self, "scan", ScanMethod(self.scan))
        if self.continuation_steps < 1 or not self.continuation_tolerance > 0:
            got = (self.continuation_steps, self.continuation_tolerance)
            raise ValueError(f"need continuation_steps >= 1 and continuation_tolerance > 0, got {got}")

    @property
    def cone_cos(self) -> float:
        """cos(half angle): the least allowed dot product of the cup's axis and -v_ball / |v_ball|."""
        return math.cos(math.radians(self.cone_half_angle_deg))
