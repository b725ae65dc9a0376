"""The coarse scan's rejection of candidates before their solve (``space_reach.cup_clears_table``):
where the cup cannot face the ball inside the cone with its back plate and the links on its
axis above the table, the OCP has no plan, so the loop's scan does not solve there.  The test
is a necessary condition (it never rejects a pose the arm can take), it rejects what it should,
and the coarse scan with it chooses what it chose without it, in fewer fatrop iterations."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lesson_lib.core.panda import PANDA_THROWS
from lesson_lib.mpc import space_meeting
from lesson_lib.mpc.space_config import ScanMethod, SpaceMPCConfig
from lesson_lib.mpc.space_meeting import BallisticFlight, choose_meeting
from lesson_lib.mpc.space_reach import cup_clears_table

LINKS_ON_AXIS = ("panda_link7", "panda_link8")  # the wrist's and the flange's origins, on the cup's axis


def _random_direction_in_cone(rng: np.random.Generator, axis: np.ndarray, cone_deg: float) -> np.ndarray:
    """A unit vector at most ``cone_deg`` from ``axis``."""
    other = rng.normal(size=3)
    other -= (other @ axis) * axis
    other /= np.linalg.norm(other)
    angle = np.radians(cone_deg) * rng.uniform(0.0, 0.999)
    return np.cos(angle) * axis + np.sin(angle) * other


def test_no_pose_the_arm_can_take_is_rejected(catching_arm):
    """Random joint vectors whose cup plate and on-axis links clear the OCP's least heights,
    each met from a random direction inside the cone around the cup's axis: every one
    passes the test (it is a necessary condition), and a hundred of them are within 5 cm
    of a least height (the test sees the boundary, not only easy poses)."""
    arm, config = catching_arm, SpaceMPCConfig()
    rng = np.random.default_rng(27)
    origins = arm.chain.casadi_link_origins(LINKS_ON_AXIS)
    corners = np.array([(sx * arm.cup_radius, sy * arm.cup_radius, -arm.cup_depth) for sx in (-1, 1) for sy in (-1, 1)])
    points, directions, room = [], [], []
    for _ in range(3000):
        q = rng.uniform(arm.boxes.q_min, arm.boxes.q_max)
        pose = arm.chain.pose(q)
        plate = (pose[:3, :3] @ corners.T)[2] + pose[2, 3]
        links = np.array(origins(q))[2]
        if plate.min() >= config.cup_back_min_height_m and links.min() >= config.link_min_height_m:
            points.append(pose[:3, 3])
            directions.append(_random_direction_in_cone(rng, pose[:3, 2], config.cone_half_angle_deg))
            room.append(min(plate.min() - config.cup_back_min_height_m, links.min() - config.link_min_height_m))
    assert len(points) >= 300
    assert np.count_nonzero(np.array(room) < 0.05) >= 100  # within 5 cm of a least height
    clear = cup_clears_table(arm, np.array(points), np.array(directions), config)
    assert clear.all(), f"{np.count_nonzero(~clear)} of {len(points)} reachable poses rejected"


def test_a_ball_falling_onto_a_low_point_is_rejected_and_one_coming_level_is_not(catching_arm):
    """At 0.62 m a ball falling straight down needs the axis within 30 degrees of up: the
    wrist 0.257 m behind the opening would be at most 0.62 - 0.257 cos 30 = 0.40 m high, under
    the links' 0.6 m.  Coming level, the cup may tilt its opening 30 degrees down: the
    plate's lowest corner is then 0.62 + 0.15 sin 30 - 0.12 cos 30 = 0.59 m, above 0.52."""
    arm, config = catching_arm, SpaceMPCConfig()
    p = np.array([[0.5, 0.0, 0.62], [0.5, 0.0, 0.62]])
    d = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])
    assert cup_clears_table(arm, p, d, config).tolist() == [False, True]
    # without the links (an arm whose OCP keeps only the cup up) the plate alone: tilted back 30 degrees
    # from up its lowest corner is 0.62 - 0.15 cos 30 - 0.12 sin 30 = 0.43 m: still rejected
    assert cup_clears_table(arm, p, d, config, links=False).tolist() == [False, True]
    assert cup_clears_table(arm, p + [0.0, 0.0, 0.3], d, config, links=False).tolist() == [True, True]


@pytest.mark.parametrize("index", [0, 1])
def test_the_coarse_scan_chooses_the_same_meeting_in_fewer_iterations(catching_arm, catching_rti, monkeypatch, index):
    """Throws 0 and 1 of PANDA_THROWS (seed 0), from the start pose: their latest coarse
    candidate is a failing solve (48 and 71 fatrop iterations, the ball too low for the cup to
    face it above the table).  With the rejection the scan does not solve it, records it as
    ``below_table``, and chooses the same T with the same J as the scan that solves it."""
    mpc, arm = catching_rti, catching_arm
    config = replace(mpc.config, scan_stop_rising=3, scan=ScanMethod.COARSE)
    ball = PANDA_THROWS.throw(0, index)
    flight, zero = BallisticFlight(ball.p, ball.v), np.zeros(7)
    iterations: list[int] = []
    solve = mpc.solve

    def counted(*args, **kwargs):
        plan = solve(*args, **kwargs)
        iterations.append(plan.iterations)
        return plan

    monkeypatch.setattr(mpc, "solve", counted)
    with_test = choose_meeting(mpc, arm, flight, arm.q_start, zero, 0.0, config)
    its_with = sum(iterations)
    iterations.clear()
    monkeypatch.setattr(space_meeting, "cup_clears_table", lambda _arm, p, *_: np.ones(len(p), dtype=bool))
    without = choose_meeting(mpc, arm, flight, arm.q_start, zero, 0.0, config)
    assert with_test.feasible and without.feasible
    assert with_test.T == without.T and with_test.J == without.J
    assert [c.reason for c in with_test.candidates].count("below_table") >= 1
    assert its_with + 30 <= sum(iterations)


def test_the_plates_boundary_is_where_its_best_tilt_puts_it(catching_arm):
    """A level ball, the links left out: the opening may tilt 30 degrees down (a_z = -1/2),
    the plate turned with one edge level, its lowest corner at z + 0.15/2 - 0.12 cos 30 =
    z - 0.0289 m; so the test passes from z = 0.52 + 0.0289 (less its 1 mm margin) up, and
    not 2 mm below that."""
    arm, config = catching_arm, SpaceMPCConfig()
    edge = config.cup_back_min_height_m - arm.cup_depth * 0.5 + arm.cup_radius * np.cos(np.radians(30.0)) - 1e-3
    p = np.array([[0.5, 0.0, edge + 0.002], [0.5, 0.0, edge - 0.002]])
    d = np.array([[-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    assert cup_clears_table(arm, p, d, config, links=False).tolist() == [True, False]
