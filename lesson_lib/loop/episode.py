"""The record of one throw: what the loop wrote down while it ran, and its summary.

The loop fills an ``Episode`` (time series, the controller's estimates, plans and solves,
the referee's true crossing and verdict); ``Episode.to_record()`` condenses it into an
``EpisodeRecord``, the row a campaign keeps and writes as JSON; ``format_episode`` is the
demo's short report.  The visualiser reads these and changes nothing.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from lesson_lib.control.log import ControlLog, EstimateRecord
from lesson_lib.core.ballistics import BallState
from lesson_lib.core.outcomes import Outcome, Reason
from lesson_lib.loop.config import describe_world, policy_name
from lesson_lib.mpc.feasibility import Feasibility
from lesson_lib.world.referee import TrueCrossing

if TYPE_CHECKING:
    from lesson_lib.loop.config import LoopConfig
    from lesson_lib.sensing.vision import SightLog
    from lesson_lib.world.catch_judge import CatchVerdict


@dataclass(frozen=True)
class EpisodeRecord:
    """One throw as a campaign keeps it (world coordinates, metres, seconds); the JSON
    schema is documented field by field in docs/reference.md."""

    seed: int
    p0: list[float]
    v0: list[float]
    predicted_feasible: bool
    outcome: str
    reason: str
    message: str
    miss_m: float | None
    t_cross_true: float | None
    ball_at_crossing: list[float] | None
    ee_at_crossing: list[float] | None
    q_at_crossing: list[float] | None
    t_cross_predicted: float | None
    crossing_predicted: list[float] | None
    decided_at: float | None
    abandoned_at: float | None
    best_effort_solves: int
    n_solves: int
    n_failed_solves: int
    solve_ms: list[float]
    solve_iterations: list[int]
    n_frames: int = 0
    n_frames_lost: int = 0
    all_knowing_reason: str | None = None
    truth_at_decision_reason: str | None = None
    n_saturated_steps: int = 0
    catch: str | None = None
    catch_contact_speed_mps: float | None = None
    catch_final_speed_mps: float | None = None
    index: int | None = None
    n_frames_rendered: int = 0  # the stereo cameras: frame pairs rendered (0: nothing rendered)
    n_frames_found: int = 0  # of those, the pairs in which the ball was found and triangulated
    n_frames_skipped: int = 0  # pairs not rendered: they fell due while one was being processed
    triangulation_error_mm: list[float] | None = None  # per found pair, against the truth
    triangulation_mahalanobis: list[float] | None = None  # per found pair, e' C^-1 e (chi-square, 3 dof)
    processing_ms: list[float] | None = None  # per rendered pair: rendering, detection, triangulation

    def to_json(self) -> dict[str, Any]:
        """The record as JSON (a copy); the stereo cameras' fields only when they rendered."""
        return asdict(self) if self.n_frames_rendered else _without_sight(asdict(self))

    def json_fields(self) -> dict[str, Any]:
        """``to_json``'s fields without the copy (the campaign's writers' fast path)."""
        return vars(self) if self.n_frames_rendered else _without_sight(vars(self))


# the fields only the stereo cameras fill: left out of the JSON of a throw that rendered nothing,
# so that the noisy-truth camera's records are written as they always were
SIGHT_FIELDS = (
    "n_frames_rendered",
    "n_frames_found",
    "n_frames_skipped",
    "triangulation_error_mm",
    "triangulation_mahalanobis",
    "processing_ms",
)


def _without_sight(fields: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in fields.items() if k not in SIGHT_FIELDS}


@dataclass(kw_only=True)
class Episode(ControlLog):
    """Everything one throw produced: what the controller decided and did (the fields of the
    ``ControlLog`` it is: estimates, plans, solves, the decision; the controller writes
    them here as it goes), the world's time series, and the outcome."""

    throw: BallState
    seed: int
    config: LoopConfig
    backend: str  # the solver of the MPC that met the ball (the loop's choice)
    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    qdot: list[np.ndarray] = field(default_factory=list)
    qdot_cmd: list[np.ndarray] = field(default_factory=list)  # torque motors: the reference's velocity
    tau: list[np.ndarray] = field(default_factory=list)  # torque motors only: one per step
    n_saturated_steps: int = 0  # steps before the true crossing with a motor at its effort limit
    ee: list[np.ndarray] = field(default_factory=list)
    ball: list[np.ndarray] = field(default_factory=list)
    obs_t: list[float] = field(default_factory=list)
    obs_p: list[np.ndarray] = field(default_factory=list)
    n_dropped_observations: int = 0
    n_frames: int = 0  # frames the camera captured
    n_frames_lost: int = 0  # of those, lost before they reached the controller
    outcome: Outcome = Outcome.ERROR
    reason: Reason = Reason.ERROR
    message: str = ""
    crossing: TrueCrossing | None = None
    all_knowing: Feasibility | None = None  # the check on the true crossing, at t = 0 from the start
    truth_at_decision: Feasibility | None = None  # the same, at the decision, from its state
    catch: CatchVerdict | None = None  # catching episodes only: did the ball stay in the cup
    sight: SightLog | None = None  # the stereo cameras only: what they saw

    # ------------------------------------------------------------- derived
    @property
    def miss_m(self) -> float:
        return self.crossing.miss if self.crossing is not None else math.nan

    @property
    def predicted(self) -> EstimateRecord | None:
        """The prediction the arm went for: that of the last successful solve (else the
        latest one made)."""
        if self.plans:
            t_plan = self.plans[-1][0]
            return next(e for e in reversed(self.estimates) if e.t == t_plan)
        return self.estimates[-1] if self.estimates else None

    @property
    def predicted_feasible(self) -> bool:
        """Whether the check at the end of the observation window decided to try."""
        return self.decision is not None and self.decision.feasible

    @property
    def solve_times_ms(self) -> list[float]:
        return [1e3 * s.solve_time_s for s in self.solves]

    def add_step(
        self, t: float, q: Sequence[float], qdot: Sequence[float], qdot_cmd: Sequence[float], ball: Sequence[float]
    ) -> None:
        """One step's time, joints, command and ball, as the loop has them (plain floats; the
        end effector's series is written beside, it may come one step late)."""
        self.t.append(t)
        self.q.append(q)
        self.qdot.append(qdot)
        self.qdot_cmd.append(qdot_cmd)
        self.ball.append(ball)

    def as_arrays(self) -> None:
        """Each step's joints, command, end effector and ball as an array (the loop writes
        them down as the simulator's plain floats while it runs), all made at once at the
        end of the throw."""
        for name in ("q", "qdot", "qdot_cmd", "tau", "ee", "ball"):
            series = getattr(self, name)
            if series:
                floats = np.fromiter(itertools.chain.from_iterable(series), dtype=float, count=3 * len(series))
                setattr(self, name, list(floats.reshape(-1, 3)))  # one array per step: rows of one block

    def arrays(self) -> dict[str, np.ndarray]:
        """The time series as arrays, for plotting."""
        return {
            name: np.asarray(getattr(self, name))
            for name in ("t", "q", "qdot", "qdot_cmd", "tau", "ee", "ball", "obs_t", "obs_p")
        }

    def to_record(self, index: int | None = None) -> EpisodeRecord:
        """The throw's summary row (``index``: its place in a campaign)."""
        c, pred, sight = self.crossing, self.predicted, self.sight
        return EpisodeRecord(
            seed=self.seed,
            p0=self.throw.p.tolist(),
            v0=self.throw.v.tolist(),
            predicted_feasible=self.predicted_feasible,
            outcome=self.outcome.value,
            reason=Reason(self.reason).value,
            message=self.message,
            miss_m=None if c is None else c.miss,
            t_cross_true=None if c is None else c.t,
            ball_at_crossing=None if c is None else c.ball.tolist(),
            ee_at_crossing=None if c is None else c.ee.tolist(),
            q_at_crossing=None if c is None else c.q.tolist(),
            t_cross_predicted=None if pred is None else pred.t_cross,
            crossing_predicted=None if pred is None else pred.point.tolist(),
            decided_at=self.decided_at,
            abandoned_at=self.abandoned_at,
            best_effort_solves=self.best_effort_solves,
            n_solves=len(self.solves),
            n_failed_solves=sum(not s.success for s in self.solves),
            solve_ms=self.solve_times_ms,
            solve_iterations=[s.iterations for s in self.solves],
            n_frames=self.n_frames,
            n_frames_lost=self.n_frames_lost,
            all_knowing_reason=None if self.all_knowing is None else self.all_knowing.reason.value,
            truth_at_decision_reason=None if self.truth_at_decision is None else self.truth_at_decision.reason.value,
            n_saturated_steps=self.n_saturated_steps,
            catch=None if self.catch is None else self.catch.catch,
            catch_contact_speed_mps=None if self.catch is None else self.catch.contact_speed_mps,
            catch_final_speed_mps=None if self.catch is None else self.catch.final_speed_mps,
            index=index,
            n_frames_rendered=0 if sight is None else sight.n_rendered,
            n_frames_found=0 if sight is None else sight.n_found,
            n_frames_skipped=0 if sight is None else sight.n_skipped,
            triangulation_error_mm=None if sight is None else [1e3 * e for e in sight.errors_m],
            triangulation_mahalanobis=None if sight is None else list(sight.mahalanobis),
            processing_ms=None if sight is None else [1e3 * s for s in sight.processing_s],
        )


def format_episode(episode: Episode) -> str:
    """The demo's short report of one episode."""
    rec = episode.to_record()
    lines = [f"throw: p0 = {_vec(rec.p0)} m, v0 = {_vec(rec.v0)} m/s (noise seed {episode.seed})"]
    world = describe_world(episode.config)
    if world != "ideal":
        lines.append(f"world: {world}")
    if rec.t_cross_predicted is not None and rec.crossing_predicted is not None:
        lines.append(
            f"predicted crossing: t = {rec.t_cross_predicted:.4f} s at (x, z) = "
            f"({rec.crossing_predicted[0]:.4f}, {rec.crossing_predicted[2]:.4f}) m"
        )
    if rec.t_cross_true is not None and rec.ball_at_crossing is not None:
        b = rec.ball_at_crossing
        lines.append(f"true crossing:      t = {rec.t_cross_true:.4f} s at (x, z) = ({b[0]:.4f}, {b[2]:.4f}) m")
    if rec.outcome in (Outcome.INTERCEPTED.value, Outcome.MISSED.value) and rec.miss_m is not None:
        lines.append(f"outcome: {rec.outcome}")
        lines.append(f"miss: {1e3 * rec.miss_m:.2f} mm, end effector to ball at the true crossing")
    else:
        lines.append(f"outcome: {rec.outcome} ({rec.reason}): {rec.message}")
    if rec.catch is not None:
        speed = rec.catch_contact_speed_mps
        at_contact = "no contact" if speed is None else f"in-plane speed relative to the cup at contact {speed:.2f} m/s"
        catching = episode.config.catching
        matching = catching.matching if catching is not None else "off"
        lines.append(f"catch: {rec.catch} ({at_contact}; velocity matching {matching})")
    if rec.solve_ms:
        ms = np.array(rec.solve_ms)
        lines.append(
            f"MPC solves: {len(ms)} ({rec.n_failed_solves} failed), solve time median "
            f"{np.median(ms):.2f} ms, max {ms.max():.2f} ms [{episode.backend}, policy {policy_name(episode.config)}]"
        )
    return "\n".join(lines)


def _vec(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in v) + ")"
