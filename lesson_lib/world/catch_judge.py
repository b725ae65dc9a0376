"""Was the ball caught?  The catch judge, beside the referee (lesson 11).

With the catcher of ``robot.CATCHER_URDF`` on the flange and ``LoopConfig(catching=True)``,
the ball collides with the cup (the miss is still measured on a twin that does not: the
flight the ball would have had).  From the true crossing, or from the first contact if the
ball meets the cup's rim before its centre reaches the plane, the judge is shown every
physics step the ball, the cup's opening (the end effector) and its in-plane angle q1 + q2,
and whether the ball touches the cup.  Its verdict, never the controller's:

* ``caught``: the ball is inside the cup at every step of the ``CATCH_HOLD_S`` from then
  on, once it got in (inside: behind the opening, in front of the back plate, within the
  lip), and at the end of it at rest in the cup: its speed relative to the cup under
  ``REST_SPEED`` (the arm may still be braking; the ball moves with it);
* ``loose``: inside all along, but still moving in the cup at the end;
* ``bounced_out``: it was inside, and left through the opening moving mostly across the
  plane: it rebounded off the back plate;
* ``thrown_out_while_braking``: it was inside, and left moving mostly within the plane,
  relative to the cup: the cup's own motion (its braking) carried it out over the lip;
* ``rim``: it touched the cup but never got inside;
* ``missed``: it never touched the cup.

It also records the ball's in-plane speed relative to the cup at the first contact (the
impact that velocity matching is meant to soften) and its speed relative to the cup at the
end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CATCH_HOLD_S = 0.5  # s the ball must stay inside after the crossing
CUP_INNER_HALF_WIDTH = 0.10  # m: inside the lip (urdf/prr_arm_catcher.urdf)
CUP_DEPTH = 0.15  # m: the back plate behind the arm's plane
REST_SPEED = 0.1  # m/s relative to the cup: at rest in it
CATCHES = ("caught", "loose", "bounced_out", "thrown_out_while_braking", "rim", "missed")
# how a catching arm meets the ball: the interception MPC (nearly at rest, "off"), or the
# catching MPC with the ball's in-plane velocity matched as a cost or as a constraint
CATCH_MATCHINGS = ("off", "cost", "constraint")


@dataclass(frozen=True)
class CatchConfig:
    """The arm carries the catcher (``LoopConfig.catching``; None: the write-up's bare end
    effector, which the ball flies through): the ball collides with the cup, the episode runs
    on ``CATCH_HOLD_S`` past the crossing and the ``CatchJudge`` says whether it stayed in.
    ``matching``: how the arm meets the ball (a key of ``CATCH_MATCHINGS``: ``"cost"`` or
    ``"constraint"``, the catching MPC, ``mpc.catching.CatchingMPC``; ``"off"``, the
    interception MPC); ``backend``, ``fallback_backend``: the catching MPC's solvers (the SQP
    that serves the interception reaches its iteration cap on a third of the catching
    problems; fatrop solves them, IPOPT when it does not)."""

    matching: str = "cost"
    backend: str = "fatrop"
    fallback_backend: str | None = "ipopt"

    def __post_init__(self) -> None:
        if self.matching not in CATCH_MATCHINGS:
            raise ValueError(f"CatchConfig.matching = {self.matching!r}; choose one of {', '.join(CATCH_MATCHINGS)}")

    @property
    def meets_moving_ball(self) -> bool:
        """The catching MPC meets the ball moving with it (else the interception MPC does)."""
        return self.matching != "off"

    def describe(self, config: object = None) -> str | None:
        return None  # the catcher is the task, not a world effect: the demo's report has its own line

    @staticmethod
    def absent_json() -> dict[str, object]:
        return {"catching": False, "catch_matching": None}

    def to_json(self) -> dict[str, object]:
        return {"catching": True, "catch_matching": self.matching}


@dataclass(frozen=True)
class CatchVerdict:
    """The catch's outcome (one of ``CATCHES``), the ball's in-plane speed relative to the
    cup at the first contact (m/s; None without contact), and its speed relative to the cup
    at the end of the judging (m/s; None if it was never inside)."""

    catch: str
    contact_speed_mps: float | None
    final_speed_mps: float | None = None


def inside_cup(ball: np.ndarray, opening: np.ndarray, angle: float, y_plane: float = 0.0) -> bool:
    """Whether the ball's centre is inside the cup: with r = ball - opening, behind the
    plane and in front of the back plate (-depth < r_y < 0; the cup's axis is world -y),
    and within the lip in the cup's own in-plane axes (r_xz rotated by -angle)."""
    r = np.asarray(ball, dtype=float) - np.asarray(opening, dtype=float)
    if not -CUP_DEPTH < r[1] < 0.0:
        return False
    c, s = math.cos(angle), math.sin(angle)
    u, w = c * r[0] + s * r[2], -s * r[0] + c * r[2]
    return abs(u) < CUP_INNER_HALF_WIDTH and abs(w) < CUP_INNER_HALF_WIDTH


class CatchJudge:
    """Watches one throw from its true crossing on (``watch``) and gives the verdict (``judge``)."""

    def __init__(self, hold_s: float = CATCH_HOLD_S):
        self.hold_s = hold_s
        self.reset()

    def reset(self) -> None:
        self.t_start: float | None = None
        self.was_inside = False
        self.left_after_inside = False
        self.touched = False
        self.contact_speed: float | None = None
        self.final_speed: float | None = None
        self.exit_in_plane = False  # whether it left moving more within the plane than across it
        self._rel_before: np.ndarray | None = None  # the relative velocity one step back
        self._rel_now: np.ndarray | None = None

    def track(self, ball_velocity: np.ndarray, cup_velocity: np.ndarray) -> np.ndarray:
        """Every physics step, from the start of the throw: the ball's velocity relative to
        the cup after the step.  The contact speed is the one from the step before the
        first contact: after it, the simulator has already resolved the impact."""
        rel = np.asarray(ball_velocity, dtype=float) - np.asarray(cup_velocity, dtype=float)
        self._rel_before, self._rel_now = self._rel_now, rel
        return rel

    def start(self, t: float, t_cross: float | None, in_contact: bool) -> float | None:
        """When the judging started: at the true crossing, or at the first contact if the
        ball met the cup (its rim) before its centre reached the plane; None before."""
        if self.t_start is None and (in_contact or (t_cross is not None and t >= t_cross)):
            self.t_start = t if t_cross is None else min(t, t_cross)
        return self.t_start

    def watch(
        self,
        t: float,
        ball: np.ndarray,
        opening: np.ndarray,
        angle: float,
        in_contact: bool,
        rel: np.ndarray,
    ) -> None:
        """One physics step from the start, up to ``hold_s`` after it; ``rel`` is the
        ball's velocity relative to the cup (``track``'s)."""
        assert self.t_start is not None, "start() says when the judging begins"
        if t > self.t_start + self.hold_s:
            return
        inside = inside_cup(ball, opening, angle)
        if inside:
            self.was_inside = True
            if not self.left_after_inside:
                self.final_speed = float(np.linalg.norm(rel))
        elif self.was_inside and not self.left_after_inside:
            self.left_after_inside = True
            self.exit_in_plane = math.hypot(rel[0], rel[2]) > abs(rel[1])
        if in_contact and not self.touched:
            self.touched = True
            before = rel if self._rel_before is None else self._rel_before
            self.contact_speed = float(math.hypot(before[0], before[2]))

    def judge(self) -> CatchVerdict:
        if self.was_inside and not self.left_after_inside:
            at_rest = self.final_speed is not None and self.final_speed < REST_SPEED
            catch = "caught" if at_rest else "loose"
        elif self.was_inside:
            catch = "thrown_out_while_braking" if self.exit_in_plane else "bounced_out"
        elif self.touched:
            catch = "rim"
        else:
            catch = "missed"
        return CatchVerdict(catch, self.contact_speed, self.final_speed if self.was_inside else None)
