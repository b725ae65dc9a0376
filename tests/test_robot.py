"""The arm model: read from the URDF, FK against PyBullet, Jacobian, IK, reachable set."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from lesson_lib.core.ballistics import BallState
from lesson_lib.core.robot import URDFError, load_arm, urdf_path

PARKED_BALL = BallState(np.array([0.0, 5.0, 1.0]), np.zeros(3))


def test_parameters_come_from_the_urdf(arm):
    assert (arm.l1, arm.l2) == (1.0, 1.0)
    assert arm.z_base == pytest.approx(0.06) and arm.x_base == 0.0
    assert arm.y_plane == 0.0, "the arm's plane must be world Y = 0 exactly"
    np.testing.assert_allclose(arm.q_lower, [-2.0, 0.05, -3.09])
    np.testing.assert_allclose(arm.q_upper, [2.0, 2.0, -0.05])
    np.testing.assert_allclose(arm.qdot_max, [2.0, 5.0, 5.0])
    np.testing.assert_allclose(arm.qddot_max, [4.0, 10.0, 10.0])


def test_an_edited_urdf_changes_the_model(tmp_path):
    text = (
        urdf_path()
        .read_text()
        .replace(
            '<origin xyz="1.0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n    <limit lower="-3.09"',
            '<origin xyz="0.8 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n    <limit lower="-3.09"',
        )
    )
    assert text != urdf_path().read_text()
    edited = tmp_path / "short.urdf"
    edited.write_text(text)
    short = load_arm(edited)
    assert short.l1 == pytest.approx(0.8) and short.l2 == pytest.approx(1.0)


def test_a_urdf_that_leaves_the_plane_is_refused(tmp_path):
    text = (
        urdf_path()
        .read_text()
        .replace(
            '<origin xyz="1.0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
            '<origin xyz="1.0 0 0.1" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
            1,
        )
    )
    bad = tmp_path / "off_plane.urdf"
    bad.write_text(text)
    with pytest.raises(URDFError, match="leaves the arm's plane"):
        load_arm(bad)


def test_urdf_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert urdf_path().is_file() and urdf_path("ball.urdf").is_file()


def test_fk_matches_pybullet_end_effector(arm, world, rng):
    """The rotated URDF (pi/2 about X): FK agrees with getLinkState to 1e-6 m over 200 random joint vectors."""
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(arm.q_lower, arm.q_upper)
        world.reset(q, PARKED_BALL)
        worst = max(worst, float(np.abs(world.ee_position() - arm.fk_world(q)).max()))
    assert worst < 1e-6, f"FK differs from PyBullet by {worst:.2e} m"


def test_fk_would_fail_without_the_base_offset(arm, world):
    q = np.array([0.3, 1.0, -1.2])
    world.reset(q, PARKED_BALL)
    wrong = arm.fk_world(q) - np.array([0.0, 0.0, arm.z_base])
    assert np.abs(world.ee_position() - wrong).max() > 0.05


def test_casadi_fk_is_the_numpy_fk(arm, rng):
    q_sym = ca.SX.sym("q", 3)
    fk = ca.Function("fk", [q_sym], [arm.fk_casadi(q_sym)])
    for q in rng.uniform(arm.q_lower, arm.q_upper, size=(50, 3)):
        np.testing.assert_allclose(np.asarray(fk(q)).ravel(), arm.fk(q), atol=1e-12)


def test_jacobian_matches_finite_differences(arm, rng):
    for q in rng.uniform(arm.q_lower, arm.q_upper, size=(20, 3)):
        h = 1e-6
        numeric = np.column_stack([(arm.fk(q + h * e) - arm.fk(q - h * e)) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(arm.jacobian(q), numeric, atol=1e-7)


def test_ik_then_fk_returns_the_target(arm, rng):
    """Every joint vector inside the limits is elbow-up (q2 < 0), so the IK given its slider
    position must return that very joint vector; with another preferred slider it must
    still reach the target."""
    for q in rng.uniform(arm.q_lower, arm.q_upper, size=(300, 3)):
        target = arm.fk(q)
        sol = arm.ik(target, q[0])
        assert sol.reachable, sol.reason
        np.testing.assert_allclose(sol.q, q, atol=1e-7)
        nearest = arm.ik_nearest(target, q_slider_preferred=0.0)
        assert nearest.reachable and arm.within_limits(nearest.q) and nearest.q[2] < 0
        np.testing.assert_allclose(arm.fk(nearest.q), target, atol=1e-9)


@pytest.mark.parametrize(
    "target, words",
    [
        ((0.0, 3.0), "no slider position"),  # above the reach of a 2 m arm on a 0.06 m base
        ((5.5, 0.5), "no slider position"),  # beyond the end of the rails
    ],
)
def test_ik_reports_unreachable(arm, target, words):
    sol = arm.ik_nearest(np.array(target))
    assert not sol.reachable and words in sol.reason
    assert np.all(np.isnan(sol.q))


def test_ik_with_fixed_slider_says_why(arm):
    sol = arm.ik(np.array([3.5, 0.06]), 0.0)
    assert not sol.reachable and "outside the annulus" in sol.reason
    sol = arm.ik(np.array([0.1, 1.2]), 0.0)  # nearly above the shoulder: the shoulder would pass its 2.0 rad limit
    assert not sol.reachable and "shoulder would be at 2.445, outside its limits [0.05, 2.0]" in sol.reason
    assert arm.ik(np.array([0.5, 1.5]), 0.0).reachable  # a little further out it is fine


def test_workspace_samples_are_reachable(arm, rng):
    for p in arm.sample_workspace(100, rng):
        assert arm.is_reachable(p)


def test_the_urdf_reader_gives_the_chain_the_axes_and_the_visuals(arm):
    """``read_urdf`` (the course's one URDF reader, which ``load_arm`` and the meshcat scene
    both read through): joints in chain order from the root, each with its origin, axis and
    limits; each link's visuals with their sizes and the colours of their named materials."""
    from lesson_lib.core.urdf import read_urdf

    urdf = read_urdf(arm.urdf)
    assert urdf.root == "world"
    names = [j.name for j in urdf.joints]
    assert names[:4] == ["world_to_rails", "slider", "shoulder", "elbow"] and "end_effector_mount" in names
    seen = {urdf.root}
    for joint in urdf.joints:  # every parent comes before its children
        assert joint.parent in seen, joint.name
        seen.add(joint.child)
    assert [urdf.joint(n).kind for n in ("slider", "shoulder", "elbow")] == ["prismatic", "revolute", "revolute"]
    np.testing.assert_allclose(urdf.joint("slider").axis, [1, 0, 0])
    np.testing.assert_allclose(urdf.joint("elbow").axis, [0, 0, 1])
    np.testing.assert_allclose(urdf.joint("elbow").origin[:3, 3], [arm.l1, 0, 0])
    assert tuple(urdf.joint(n).limits for n in ("slider", "shoulder", "elbow")) == arm.limits
    base = urdf.joint("world_to_rails")
    assert base.limits is None
    np.testing.assert_allclose(base.origin[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # local y is world z
    upper = urdf.visuals["upper_arm"][0]
    assert upper.kind == "box" and upper.size == (1.0, 0.05, 0.05)
    np.testing.assert_allclose(upper.origin[:3, 3], [0.5, 0, 0])
    assert upper.rgba == (0.95, 0.55, 0.15, 1.0)  # the material "link_orange", named at the top
    assert urdf.visuals["world"] == ()
    with pytest.raises(URDFError, match="no joint named 'wrist'"):
        urdf.joint("wrist")
    ball = read_urdf(urdf_path("ball.urdf"))
    (sphere,) = [v for items in ball.visuals.values() for v in items]
    assert sphere.kind == "sphere" and ball.joints == ()
