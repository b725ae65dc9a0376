"""The real world of lesson 10 put together: the effects and their compensations as
configurations, the command line's --world real and --uncompensated, the degradation table,
the naive late-plan player and the real-time iteration."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from lesson_lib.campaign import degradation_configs, format_degradation, run_campaign
from lesson_lib.control.latency import LatencyConfig
from lesson_lib.control.rules import EarlyRule, WindowRule
from lesson_lib.core.ballistics import AirDrag
from lesson_lib.core.scenarios import DEMO_THROW
from lesson_lib.loop import InterceptionLoop
from lesson_lib.loop.config import (
    EFFECT_NAMES,
    LoopConfig,
    active_effects,
    describe_world,
    policy_name,
    real_world,
    with_effects,
    with_policy,
    without_compensation,
)
from lesson_lib.mpc import FixedTimeMPC, MPCConfig
from lesson_lib.mpc.fixed_time import RTI_TOLERANCE_M
from lesson_lib.sensing.camera import CameraConfig
from lesson_lib.world.motors import TorqueMotors

EARLY = with_policy(LoopConfig(), "early")


def test_the_ideal_world_has_no_effect_on():
    assert active_effects(LoopConfig()) == [] and describe_world(LoopConfig()) == "ideal"


def test_each_effect_alone_switches_only_its_own_fields():
    ideal = LoopConfig()
    for name in EFFECT_NAMES:
        for compensated in (False, True):
            config = with_effects(ideal, [name], compensated)
            assert active_effects(config) == [name]
            changed = {f for f in ideal.__dataclass_fields__ if getattr(config, f) != getattr(ideal, f)}
            assert changed, name
            assert ";" not in describe_world(config), describe_world(config)  # one effect described
    assert describe_world(with_effects(ideal, list(EFFECT_NAMES), True)).count(";") == len(EFFECT_NAMES) - 1


def test_the_real_world_compensated_and_not():
    on = real_world(EARLY)
    assert active_effects(on) == list(EFFECT_NAMES)
    assert on.camera == CameraConfig(60.0, 0.03, frame_time="capture")
    assert on.latency == LatencyConfig(0.0, measured=True, handling="compensated")
    assert on.drag == AirDrag() and on.estimator == "drag" and on.motors == TorqueMotors(feedforward=True)
    off = without_compensation(on)
    assert active_effects(off) == list(EFFECT_NAMES)  # the effects stay, their compensations go
    assert off.camera is not None and off.camera.frame_time == "arrival"
    assert off.latency == LatencyConfig(0.0, measured=True, handling="from-start")  # still measured, not 30 ms
    assert off.estimator == "kalman" and off.motors == TorqueMotors(feedforward=False)
    assert real_world(EARLY, compensated=False) == off


def test_the_degradation_table_has_each_effect_alone_and_all_together():
    rows = degradation_configs(EARLY)
    labels = [label for label, _ in rows]
    assert labels[0] == "ideal world" and len(rows) == 1 + 2 * len(EFFECT_NAMES) + 2
    for label, config in rows[1:-2]:
        assert len(active_effects(config)) == 1, label
        assert ("uncompensated" in label) == (without_compensation(config) == config), label
    for label, config in rows[-2:]:
        assert active_effects(config) == list(EFFECT_NAMES) and config.latency == LatencyConfig(
            0.03, handling=config.latency.handling
        ), label


def test_played_from_its_start_a_late_plan_arrives_late():
    """The naive player starts each plan from its first node when it arrives, so the arm's
    first move comes a latency later and every plan runs that much behind the clock: with
    30 ms the demo throw is lost, where the compensated controller intercepts it."""
    with InterceptionLoop(config=replace(EARLY, latency=LatencyConfig(0.03))) as loop:
        compensated = loop.run(DEMO_THROW, seed=0)
    naive_config = replace(EARLY, latency=LatencyConfig(0.03, handling="from-start"))
    with InterceptionLoop(config=naive_config) as loop:
        naive = loop.run(DEMO_THROW, seed=0)
    assert compensated.outcome.value == "intercepted"
    assert naive.outcome.value != "intercepted"


def test_a_real_time_iteration_takes_one_step_and_is_used_when_close(arm):
    """From a warm start (the converged plan for a target 2 cm away) one SQP iteration lands
    within RTI_TOLERANCE_M, and its plan is used; from a cold start far away it is not, and
    says how far off it is."""
    x0 = np.array([0.0, 1.2, -1.8, 0.0, 0.0, 0.0])
    target = np.array([0.5, 1.5])
    full = FixedTimeMPC(arm, MPCConfig(), "sqp-qrqp").solve(x0, target, 0.8, q_goal=arm.ik_nearest(target).q)
    assert full.success
    rti = FixedTimeMPC(arm, MPCConfig(), "sqp-rti")
    near = rti.solve(x0, target + [0.02, 0.0], 0.8, warm_start=full.w, previous=full)
    assert near.iterations == 1 and near.success and near.terminal_error <= RTI_TOLERANCE_M, near.status
    cold = rti.solve(x0, target, 0.8, q_goal=arm.ik_nearest(target).q)
    assert cold.iterations == 1 and not cold.success and "off the target" in cold.status


def test_the_real_time_iteration_intercepts_what_full_solves_do():
    full = run_campaign(40, 0, EARLY, workers=2).summary
    rti = run_campaign(40, 0, replace(EARLY, backend="sqp-rti"), workers=2).summary
    assert rti.predicted_feasible == full.predicted_feasible >= 10
    assert rti.intercepted_of_feasible == full.intercepted_of_feasible
    assert rti.miss_mm_intercepted.max == pytest.approx(full.miss_mm_intercepted.max, abs=0.5)


def test_all_four_effects_compensated_keep_the_attempts_uncompensated_lose_them():
    """40 throws with every effect on (30 ms fixed latency): compensated, nearly every attempt
    is intercepted; uncompensated, almost none."""
    on = real_world(EARLY, measured_latency=False)
    compensated = run_campaign(40, 0, on, workers=2).summary
    uncompensated = run_campaign(40, 0, without_compensation(on), workers=2).summary
    assert compensated.predicted_feasible >= 10
    assert compensated.intercepted_of_feasible >= 0.9 * compensated.predicted_feasible
    assert compensated.miss_mm_intercepted.median < 6.0
    assert uncompensated.intercepted_of_feasible <= 0.2 * uncompensated.predicted_feasible


def test_the_command_line_runs_the_real_world_and_the_degradation_table(tmp_path):
    demo = subprocess.run(
        [sys.executable, "-m", "lesson_lib", "demo", "--world", "real", "--uncompensated"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert demo.returncode == 0, demo.stderr
    assert "world: camera 60 Hz, 30 ms late, 0 % lost (arrival times); latency the measured solve time" in demo.stdout
    assert "played from its start" in demo.stdout and "plain PD" in demo.stdout
    out = tmp_path / "degrade.json"
    deg = subprocess.run(
        [sys.executable, "-m", "lesson_lib", "degrade", "--n", "6", "--workers", "2", "--quiet", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert deg.returncode == 0, deg.stderr
    rows = json.loads(out.read_text())
    assert [r["policy"] for r in rows][0] == "ideal world" and len(rows) == 11
    assert "| all four, compensated |" in deg.stdout


def test_the_table_prints_a_dash_where_nothing_was_intercepted():
    from lesson_lib.campaign import MissStats, PolicyRow

    row = PolicyRow("x", 3, 1, 0, 0, 2, 0, 0, 2, MissStats(None, None, None), None, None, None, 0.0, None)
    assert "| x | 2 | 0 (0.0 %) | 0 | 2 | - | - | - |" in format_degradation([row])


def test_switching_an_effect_on_keeps_what_the_part_already_said():
    """An effect sets its own fields of a part and keeps the others: a camera that loses
    frames still loses them in the real world, torque motors keep their effort scale, a
    measured latency stays measured, the air keeps its drag coefficient."""
    mine = replace(
        EARLY,
        camera=CameraConfig(drop_rate=0.2),
        motors=TorqueMotors(effort_scale=0.5),
        latency=LatencyConfig(measured=True),
        drag=AirDrag(0.03),
    )
    for compensated in (True, False):
        config = with_effects(mine, list(EFFECT_NAMES), compensated)
        assert config.camera.drop_rate == 0.2 and config.camera.rate_hz == 60.0
        assert config.motors.effort_scale == 0.5 and config.motors.feedforward is compensated
        assert config.latency.measured and config.latency.seconds == 0.03
        assert config.drag == AirDrag(0.03)
    assert real_world(mine, measured_latency=False).camera.drop_rate == 0.2
    assert "20 % lost" in describe_world(real_world(mine)) and "x 0.5" in describe_world(real_world(mine))


def test_a_policy_keeps_the_thresholds_of_a_rule_of_its_kind():
    tuned = LoopConfig(decision=EarlyRule(commit=0.7, shadow=1.0))
    assert with_policy(tuned, "early").decision == EarlyRule(0.7, 1.0)
    assert policy_name(with_policy(tuned, "early")) == "early"
    assert with_policy(tuned, "write-up").decision == WindowRule()  # another kind of rule: the policy's


def test_the_drag_estimator_models_the_air_of_the_world(arm):
    with InterceptionLoop(arm, LoopConfig(drag=AirDrag(0.03), estimator="drag")) as loop:
        assert loop.new_estimator().k == 0.03
