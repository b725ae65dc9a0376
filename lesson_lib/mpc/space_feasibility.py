"""Can this predicted flight be met, and if not, why not?  And the all-knowing bound.  Lesson 12.

``check_meeting`` answers in two steps, the cheap one first:

1. the reach test along the flight (``space_reach``): the predicted positions over the
   window of meeting times, each within reach of the shoulder, above the table, outside the
   arm's base?  If none is: ``out_of_reach``, ``below_table`` or ``self_collision``;
2. the timing: the scan over meeting times (``space_meeting.choose_meeting``), the fixed-time
   OCP at each candidate in reach.  If none has a plan: ``not_in_time`` (within reach, but
   not in the time the joints' velocity and acceleration limits need).

The all-knowing bound (``all_knowing_check``) is this check on the TRUE flight, from the
start: the arm at rest in its start pose at t = 0 and the throw's exact trajectory, as the
planar course computes it.  It says which throws any controller of this arm could meet; a
campaign's interception rate is measured against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lesson_lib.mpc.space_config import ScanMethod, SpaceMPCConfig
from lesson_lib.mpc.space_meeting import BallisticFlight, BallPrediction, MeetingChoice, choose_meeting
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC
from lesson_lib.mpc.space_reach import MeetingReason

__all__ = ["BOUND_SCAN", "MeetingCheck", "MeetingReason", "check_meeting", "all_knowing_check"]

BOUND_SCAN = ScanMethod.THOROUGH  # the all-knowing bound's scan, and the truth's checks (``loop.space_loop``)


@dataclass(frozen=True)
class MeetingCheck:
    """The verdict: ``reason`` (``feasible`` when a meeting was found), a ``message`` in
    words, and the scan's ``choice`` (its meeting time, plan and candidates)."""

    reason: str
    message: str
    choice: MeetingChoice

    @property
    def feasible(self) -> bool:
        return self.reason == MeetingReason.FEASIBLE.value


_MESSAGES = {
    MeetingReason.OUT_OF_REACH.value: "no point of the predicted flight in {window} is within the shoulder's reach",
    MeetingReason.BELOW_TABLE.value: "in {window} the ball is within reach only below the table (z < {height:.2f} m)",
    MeetingReason.SELF_COLLISION.value: "in {window} the ball is within reach only where the cup or the wrist would "
    "be in the arm's own base",
    MeetingReason.NOT_IN_TIME.value: "the ball comes within reach, but no meeting time in {window} leaves the joints "
    "time enough under their velocity and acceleration limits",
    MeetingReason.ESTIMATION_FAILED.value: "the predicted flight is not finite",
    MeetingReason.NO_MEETING.value: "no meeting time is left to look at",
}


def check_meeting(
    mpc: SpaceFixedTimeMPC,
    arm: Any,
    prediction: BallPrediction,
    q0: np.ndarray,
    qdot0: np.ndarray,
    t_now: float,
    config: SpaceMPCConfig | None = None,
    scan: ScanMethod | str | None = None,
) -> MeetingCheck:
    """The two steps of the module's docstring, from state (q0, qdot0) at time t_now; the
    scan's candidates solved as ``scan`` says (default ``config.scan``)."""
    config = mpc.config if config is None else config
    choice = choose_meeting(mpc, arm, prediction, q0, qdot0, t_now, config, scan=scan)
    if choice.feasible:
        return MeetingCheck(
            MeetingReason.FEASIBLE.value,
            f"met at t = {choice.t_meet:.3f} s ({choice.T:.3f} s from now), cost {choice.J:.3f}",
            choice,
        )
    lo, hi = config.T_bounds
    window = f"{t_now + lo:.2f}-{t_now + hi:.2f} s"
    message = _MESSAGES.get(choice.reason, choice.reason).format(window=window, height=config.cup_min_height_m)
    return MeetingCheck(choice.reason, message, choice)


def all_knowing_check(
    mpc: SpaceFixedTimeMPC, arm: Any, p0: np.ndarray, v0: np.ndarray, config: SpaceMPCConfig | None = None
) -> MeetingCheck:
    """The all-knowing bound of one throw: ``check_meeting`` on its true flight (thrown
    from p0 with velocity v0 at t = 0, no drag) with the arm at rest in ``arm.q_start``,
    by the thorough scan whatever ``config.scan`` (``BOUND_SCAN``: the bound is outside the
    loop, and does not move with the loop's cheaper choice)."""
    q_start = np.asarray(arm.q_start, dtype=float)
    truth = BallisticFlight(np.asarray(p0, dtype=float), np.asarray(v0, dtype=float))
    return check_meeting(mpc, arm, truth, q_start, np.zeros_like(q_start), 0.0, config, scan=BOUND_SCAN)
