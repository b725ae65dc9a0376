"""The Panda's loop (lesson 12): a demo throw is intercepted, a throw out of reach is skipped
with the reason the truth gives too, and the record carries the all-knowing bound."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.core.ballistics import GRAVITY, BallState
from lesson_lib.core.outcomes import Outcome
from lesson_lib.core.panda import PANDA_DEMO_THROW, PANDA_LIMITS
from lesson_lib.loop.space_config import SpaceLoopConfig
from lesson_lib.loop.space_loop import SpaceLoop


def aimed_through(p0: np.ndarray, target: np.ndarray, flight_time: float) -> BallState:
    """The throw from p0 that passes through ``target`` after ``flight_time`` s."""
    return BallState(p0, (target - p0) / flight_time - GRAVITY * flight_time / 2.0)


@pytest.fixture(scope="module")
def space_loop():
    with SpaceLoop(SpaceLoopConfig()) as loop:
        yield loop


def test_the_demo_throw_is_intercepted_within_1_cm(space_loop):
    """The cup's opening is within 1 cm of the ball's true centre at the meeting time of the
    plan followed last, the truth agrees that the throw could be met, the plans kept the
    joints inside their limits, no link reached into the table before the meeting (the OCP
    keeps only the cup above it; braking after the meeting may take the wrist lower), and the
    record says so."""
    ep = space_loop.run(PANDA_DEMO_THROW, seed=0)
    assert ep.outcome is Outcome.INTERCEPTED, ep.verdict_message
    assert ep.meeting.miss < 0.01
    assert np.linalg.norm(ep.meeting.cup - ep.meeting.ball) == pytest.approx(ep.meeting.miss)
    assert ep.all_knowing_reason == "feasible" and not ep.truth_disagrees
    assert len(ep.plans) >= 5 and ep.frozen_at is not None
    q = np.array(ep.q)
    assert np.all(q >= np.array(PANDA_LIMITS.q_min) - 1e-3) and np.all(q <= np.array(PANDA_LIMITS.q_max) + 1e-3)
    assert ep.arm_in_table_at is None or ep.arm_in_table_at > ep.t_meet
    record = ep.to_record()
    assert record.outcome == "intercepted" and record.all_knowing_reason == "feasible" and record.miss_m < 0.01


@pytest.mark.parametrize("rule", ["window", "early"])
def test_a_throw_out_of_reach_is_skipped_and_the_truth_agrees(space_loop, rule):
    """A throw that passes 2 m to the arm's side: skipped, out_of_reach, no plan followed, the
    arm still in its start pose; the all-knowing check on the true flight says out_of_reach
    too.  Under both decision rules (the early one gives up on its sampled flights)."""
    from lesson_lib.control.space_interceptor import SpaceEarlyRule

    throw = aimed_through(np.array([4.0, 1.0, 1.5]), np.array([0.0, 2.2, 1.3]), 0.9)
    if rule == "early":
        with SpaceLoop(SpaceLoopConfig(decision=SpaceEarlyRule(), estimator="kalman")) as loop:
            ep = loop.run(throw, seed=1)
    else:
        ep = space_loop.run(throw, seed=1)
    assert ep.outcome is Outcome.SKIPPED and ep.verdict_reason == "out_of_reach", ep.verdict_message
    assert ep.all_knowing_reason == "out_of_reach" and not ep.truth_disagrees
    assert not ep.plans and np.allclose(ep.q[-1], ep.q[0], atol=1e-3)
    assert ep.to_record().reason == "out_of_reach"


def test_the_drag_flight_steps_as_pybullet_does():
    """DragFlight from a state matches the course's propagate_with_drag (PyBullet's integrator
    with drag) at every step to 1e-12 m, interpolates between steps, and a flight through
    twice the drag lands elsewhere (the check can fail)."""
    from lesson_lib.control.space_flight import DragFlight
    from lesson_lib.core.ballistics import DRAG_K, PHYSICS_DT, propagate_with_drag

    s0 = np.array([4.0, 1.0, 1.5, -4.0, -1.0, 5.0])
    flight = DragFlight(0.2, s0, DRAG_K, None)
    for n in (1, 60, 240):
        truth = propagate_with_drag(BallState(s0[:3], s0[3:]), n)
        assert np.abs(flight.position(0.2 + n * PHYSICS_DT) - truth.p).max() < 1e-12
        assert np.abs(flight.velocity(0.2 + n * PHYSICS_DT) - truth.v).max() < 1e-12
    halfway = flight.position(0.2 + 60.5 * PHYSICS_DT)
    ends = flight.position(np.array([0.2 + 60 * PHYSICS_DT, 0.2 + 61 * PHYSICS_DT]))
    assert np.allclose(halfway, ends.mean(axis=0), atol=1e-12)
    heavier = DragFlight(0.2, s0, 2 * DRAG_K, None)
    assert np.linalg.norm(heavier.position(1.2) - flight.position(1.2)) > 0.01


def test_the_summary_counts_against_the_bound():
    """Intercepted of those the truth can meet, caught of the attempts, the truth's
    contradictions: on hand-made records, and a record moved from hit to miss changes them."""
    import dataclasses

    from lesson_lib.campaign.space_campaign import summarise
    from lesson_lib.loop.space_episode import SpaceRecord

    base = dict.fromkeys(f.name for f in dataclasses.fields(SpaceRecord))
    base |= {"seed": 0, "p0": [0, 0, 0], "v0": [0, 0, 0], "message": "", "truth_disagrees": False}
    base |= {"n_plans": 1, "n_solves": 1, "n_cycles": 1, "cycle_ms": [10.0], "solve_ms_per_ocp": [10.0]}
    base |= {"arm_in_table_steps": 0, "n_saturated_steps": 0, "sim_s": 1.0, "wall_s": 2.0, "loop_wall_s": 2.0}

    def record(outcome, reason, decision, truth, catch=None, disagrees=False):
        fields = {"outcome": outcome, "reason": reason, "decision_reason": decision, "all_knowing_reason": truth}
        return SpaceRecord(**(base | fields | {"catch": catch, "truth_disagrees": disagrees}))

    records = [
        record("intercepted", "hit", "feasible", "feasible", "caught"),
        record("intercepted", "hit", "feasible", "feasible", "rim"),
        record("skipped", "not_in_time", "not_in_time", "feasible"),
        record("skipped", "out_of_reach", "out_of_reach", "out_of_reach"),
        record("skipped", "out_of_reach", "out_of_reach", "feasible", disagrees=True),
    ]
    s = summarise(records)
    assert (s.feasible_by_truth, s.intercepted_of_feasible, s.attempted, s.caught) == (4, 2, 2, 1)
    assert s.interception_share == 0.5 and s.catch_share == 0.5 and s.truth_disagrees == 1
    assert s.loop_realtime == 0.5 and s.solve_ms_median == 10.0
    records[0] = record("missed", "miss", "feasible", "feasible", "missed")
    assert summarise(records).interception_share == 0.25


def test_the_command_line_runs_a_panda_campaign(tmp_path):
    """``campaign --arm panda --n 1 --json``: one record with the all-knowing bound, and the summary."""
    import json

    from lesson_lib.cli.main import main

    out = tmp_path / "panda.json"
    assert main(["campaign", "--arm", "panda", "--n", "1", "--policy", "write-up", "--json", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written["arm"] == "panda" and len(written["records"]) == 1
    assert written["records"][0]["all_knowing_reason"] == "feasible"
    assert written["summary"]["feasible_by_truth"] == 1


def test_the_early_rule_decides_no_later_than_the_write_up():
    """Looks at 20 Hz from the 5th observation, and at the latest the write-up's window step
    (35, t = 0.146 s): a schedule that stepped past it (to 0.167 s) fails this."""
    from lesson_lib.control.space_interceptor import SpaceEarlyRule

    with SpaceLoop(SpaceLoopConfig(decision=SpaceEarlyRule(), estimator="kalman")) as loop:
        ep = loop.run(PANDA_DEMO_THROW, seed=0, bound=False)
    assert ep.decided_at is not None and ep.decided_at <= 35 / 240 + 1e-9
    assert ep.looks >= 2 and ep.decision_reason == "feasible" and ep.outcome is Outcome.INTERCEPTED


def test_the_stereo_cameras_are_refused_for_the_panda_as_a_usage_error(capsys):
    """``--arm panda --camera stereo`` is a usage error naming the option, not a traceback
    from deep inside the loop (the rig is placed for the planar arm's throws)."""
    from lesson_lib.cli.main import main

    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--arm", "panda", "--camera", "stereo"])
    assert exit_info.value.code == 2
    assert "argument --camera" in capsys.readouterr().err


@pytest.mark.parametrize("air", [False, True])
def test_the_all_knowing_bound_starts_from_the_loops_own_start_pose(air):
    """The bound is the check on the true flight from the start pose at rest at t = 0: the
    start pose the loop was given (here Franka's ready pose, not the default), in vacuum and
    through the drag model; a bound planned from any other pose fails this."""
    from lesson_lib.core.ballistics import AirDrag
    from lesson_lib.core.panda import PANDA_READY_POSE

    config = SpaceLoopConfig(q_start=PANDA_READY_POSE, drag=AirDrag() if air else None)
    with SpaceLoop(config) as loop:
        check = loop._all_knowing(PANDA_DEMO_THROW)
    assert check.feasible, check.message
    assert np.allclose(check.choice.plan.q[0], PANDA_READY_POSE, atol=1e-9)
    assert np.allclose(check.choice.plan.qdot[0], 0.0, atol=1e-9)
    assert check.choice.t_meet == pytest.approx(check.choice.T)  # planned from t = 0


def test_a_plan_acts_only_once_its_compute_latency_has_passed():
    """With 30 ms of compute latency (compensated, lesson 10's) the decision's plan is planned
    from t_d + 0.03 and the arm holds its start pose until then; each re-plan starts 30 ms after
    it was computed; the throw is still intercepted within 1 cm.  A plan followed at once (no
    latency charged) fails this."""
    from lesson_lib.control.latency import LatencyConfig
    from lesson_lib.core.ballistics import PHYSICS_DT

    with SpaceLoop(SpaceLoopConfig(latency=LatencyConfig(0.03))) as loop:
        ep = loop.run(PANDA_DEMO_THROW, seed=0, bound=False)
    assert ep.outcome is Outcome.INTERCEPTED and ep.meeting.miss < 0.01, ep.verdict_message
    assert ep.plans[0][0] == pytest.approx(ep.decided_at + 0.03, abs=1e-9)
    t, q = np.array(ep.t), np.array(ep.q)
    held = (t > ep.decided_at) & (t < ep.decided_at + 0.03 - PHYSICS_DT)
    assert held.sum() >= 6 and np.abs(q[held] - q[0]).max() < 1e-4
    replans = [s.t for s in ep.solves if s.kind != "decision" and s.success]
    assert len(replans) >= 3
    starts = [t0 for t0, _ in ep.plans[1:]]
    assert starts == pytest.approx([t_r + 0.03 for t_r in replans[: len(starts)]], abs=1e-9)
    for (t_prev, previous), t_r in zip(ep.plans[1:-1], replans[1 : len(starts)], strict=False):
        late = (t > t_r + PHYSICS_DT) & (t < t_r + 0.03 - PHYSICS_DT)  # the new plan is still being computed
        followed = np.array([previous.reference_at(s - t_prev)[0] for s in t[late]])
        assert np.abs(q[late] - followed).max() < 2e-3  # the arm goes on with the plan it has


def test_a_meeting_only_the_latency_rules_out_is_skipped_as_not_in_time():
    """With 1 s of compute latency the ball is gone before a plan could act: the throw is
    skipped, and the reason is ``not_in_time`` (the computer's), not ``out_of_reach``: the
    reach test from the decision's time passes, and the truth, which meets it, does not
    contradict the skip.  Calling it out_of_reach (the check from t + latency alone) fails."""
    from lesson_lib.control.latency import LatencyConfig

    with SpaceLoop(SpaceLoopConfig(latency=LatencyConfig(1.0))) as loop:
        ep = loop.run(PANDA_DEMO_THROW, seed=0)
    assert ep.outcome is Outcome.SKIPPED and ep.verdict_reason == "not_in_time", ep.verdict_message
    assert "1000 ms" in ep.decision_message and not ep.plans
    assert ep.all_knowing_reason == "feasible" and not ep.truth_disagrees


def test_with_latency_charged_a_look_after_a_feasible_one_solves_once_warm():
    """The early rule looks at 20 Hz; with compute latency charged, a look after a feasible
    one keeps its meeting time, one solve instead of a scan of several (each charged to the
    clock; a failed solve is charged too, then the scan), and the throw is still intercepted.
    Without latency every look scans, as before."""
    from lesson_lib.control.latency import LatencyConfig
    from lesson_lib.control.space_interceptor import SpaceEarlyRule

    looks = {}
    for latency in (None, LatencyConfig(0.03)):
        config = SpaceLoopConfig(decision=SpaceEarlyRule(), estimator="kalman", latency=latency)
        with SpaceLoop(config) as loop:
            ep = loop.run(PANDA_DEMO_THROW, seed=0, bound=False)
        assert ep.outcome is Outcome.INTERCEPTED, ep.verdict_message
        looks[latency is None] = [s for s in ep.solves if s.kind == "decision"]
    free, charged = looks[True], looks[False]
    # a scan (the loop's coarse one: up to 6 candidates, from the latest down to the first past
    # J's minimum, those the cup cannot face above the table not solved, then the refine)
    assert len(free) >= 3 and free[-1].success and free[-1].solves >= 3  # the deciding look scanned
    assert charged[0].success and charged[0].solves >= 3  # the first look has nothing to start from
    assert len(charged) >= 3 and charged[-1].success and charged[-1].solves == 1
