"""The kinematic chain from a URDF (core/chain.py) against PyBullet's own forward kinematics
and Jacobian, on the Panda of pybullet_data and on the course's planar arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data
import pytest

from lesson_lib.core.chain import KinematicChain
from lesson_lib.core.urdf import URDFError

PANDA = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
PRR = Path(__file__).resolve().parent.parent / "urdf" / "prr_arm.urdf"
BASE = np.array([0.3, -0.2, 0.5])


@pytest.fixture(scope="module")
def panda_in_pybullet():
    client = p.connect(p.DIRECT)
    body = p.loadURDF(str(PANDA), basePosition=BASE.tolist(), useFixedBase=True, physicsClientId=client)
    count = p.getNumJoints(body, physicsClientId=client)
    infos = [p.getJointInfo(body, j, physicsClientId=client) for j in range(count)]
    links = {info[12].decode(): info[0] for info in infos}
    movable = [info[0] for info in infos if info[2] != p.JOINT_FIXED]
    yield client, body, links, movable
    p.disconnect(client)


def _base_pose() -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = BASE
    return pose


def _pybullet_link_pose(client, body, link) -> np.ndarray:
    """PyBullet's world pose of a link whose centre of mass is at its frame's origin.

    getLinkState gives two frames: the centre of mass's (state[0], state[1]), which PyBullet
    keeps in double precision, and the URDF link frame (state[4], state[5]), which it
    recomputes in single precision.  For panda_link8 and the cup's opening the URDF puts the
    inertial origin at the link's origin, so the first is the link frame itself, to the last bit.
    """
    state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    assert np.allclose(state[2], 0.0) and np.allclose(state[3], (0.0, 0.0, 0.0, 1.0)), "inertial frame moved"
    pose = np.eye(4)
    pose[:3, :3] = np.array(p.getMatrixFromQuaternion(state[1])).reshape(3, 3)
    pose[:3, 3] = state[0]
    return pose


# Franka's published modified (Craig) DH table of the Panda, (a_{i-1}, d_i, alpha_{i-1}) per
# joint and the flange (FCI documentation, "Robot and interface specifications"): an
# independent description of the same arm, evaluated here in double precision.
PANDA_DH = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
FLANGE_D = 0.107


def _dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """The frames of joints 1-7 and the flange: T_i = RotX(alpha) TransX(a) RotZ(q_i) TransZ(d)."""

    def step(a, d, alpha, theta):
        ca_, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        rows = [[ct, -st, 0, a], [st * ca_, ct * ca_, -sa, -d * sa], [st * sa, ct * sa, ca_, d * ca_], [0, 0, 0, 1]]
        return np.array(rows)

    frames, pose = [], _base_pose()
    for (a, d, alpha), theta in zip(PANDA_DH, q, strict=True):
        pose = pose @ step(a, d, alpha, theta)
        frames.append(pose)
    frames.append(pose @ step(0.0, FLANGE_D, 0.0, 0.0))
    return frames


def _dh_jacobian(q: np.ndarray) -> np.ndarray:
    frames = _dh_frames(q)
    tip = frames[-1][:3, 3]
    columns = [np.concatenate([np.cross(f[:3, 2], tip - f[:3, 3]), f[:3, 2]]) for f in frames[:7]]
    return np.array(columns).T


RANDOM_Q = np.random.default_rng(12).uniform(
    [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
    [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
    size=(1000, 7),
)


def test_panda_pose_and_jacobian_equal_the_published_dh_table_to_1e_9():
    """FK of panda_link8 (the flange; position and orientation) and its geometric Jacobian,
    read from the URDF, equal Franka's DH table evaluated independently, to 1e-9 on 1000
    random joint vectors within the published limits."""
    chain = KinematicChain.from_urdf(PANDA, "panda_link8", base_pose=_base_pose())
    assert chain.dof == 7 and chain.names[0] == "panda_joint1"
    worst_pose = max(np.abs(chain.pose(q) - _dh_frames(q)[-1]).max() for q in RANDOM_Q)
    worst_jac = max(np.abs(chain.jacobian(q) - _dh_jacobian(q)).max() for q in RANDOM_Q)
    assert worst_pose < 1e-9, worst_pose
    assert worst_jac < 1e-9, worst_jac


def test_panda_pose_and_jacobian_equal_pinocchios_to_1e_9():
    """The same against Pinocchio's own URDF parser and kinematics (double precision), where
    it is installed (``pip install pin``; its PyPI wheel has no CasADi interface)."""
    pin = pytest.importorskip("pinocchio", reason="Pinocchio not installed: pip install pin")
    model = pin.buildModelFromUrdf(str(PANDA))
    data, frame = model.createData(), model.getFrameId("panda_link8")
    chain = KinematicChain.from_urdf(PANDA, "panda_link8")
    worst_pose = worst_jac = 0.0
    for q in RANDOM_Q:
        q_full = np.concatenate([q, [0.0, 0.0]])  # the two fingers
        pin.framesForwardKinematics(model, data, q_full)
        theirs = data.oMf[frame].homogeneous
        jac = pin.computeFrameJacobian(model, data, q_full, frame, pin.LOCAL_WORLD_ALIGNED)[:, :7]
        worst_pose = max(worst_pose, np.abs(chain.pose(q) - theirs).max())
        worst_jac = max(worst_jac, np.abs(chain.jacobian(q) - jac).max())
    assert worst_pose < 1e-9 and worst_jac < 1e-9, (worst_pose, worst_jac)


def test_panda_pose_and_jacobian_equal_pybullets_to_1e_9(panda_in_pybullet):
    """Against PyBullet's own forward kinematics and Jacobian of panda_link8 (the flange), to
    1e-9 on the same 1000 vectors: the pose from its double-precision centre-of-mass frame
    (the link's inertial origin is its frame origin), the Jacobian from calculateJacobian at
    that point (local position 0)."""
    client, body, links, movable = panda_in_pybullet
    chain = KinematicChain.from_urdf(PANDA, "panda_link8", base_pose=_base_pose())
    link = links["panda_link8"]
    zeros = [0.0] * len(movable)
    worst_pose = worst_jac = 0.0
    for q in RANDOM_Q:
        q_full = list(q) + [0.0, 0.0]  # the two fingers
        for j, value in zip(movable, q_full, strict=True):
            p.resetJointState(body, j, value, physicsClientId=client)
        worst_pose = max(worst_pose, np.abs(chain.pose(q) - _pybullet_link_pose(client, body, link)).max())
        linear, angular = p.calculateJacobian(body, link, [0.0, 0.0, 0.0], q_full, zeros, zeros, physicsClientId=client)
        theirs = np.vstack([np.array(linear)[:, :7], np.array(angular)[:, :7]])
        worst_jac = max(worst_jac, np.abs(chain.jacobian(q) - theirs).max())
    assert worst_pose < 1e-9, worst_pose
    assert worst_jac < 1e-9, worst_jac


def test_pybullets_link_frame_is_single_precision(panda_in_pybullet):
    """Why the comparison above reads the centre-of-mass frame: PyBullet's URDF link frame
    (state[4]) of the same link differs from its centre-of-mass frame by float32 rounding
    (about 1e-7 m), far above 1e-9 and far below anything a 1 cm interception can see."""
    client, body, links, movable = panda_in_pybullet
    link = links["panda_link8"]
    gaps = []
    for q in RANDOM_Q[:50]:
        for j, value in zip(movable, list(q) + [0.0, 0.0], strict=True):
            p.resetJointState(body, j, value, physicsClientId=client)
        state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
        gaps.append(np.abs(np.array(state[4]) - np.array(state[0])).max())
    assert 1e-9 < max(gaps) < 1e-5, max(gaps)


def test_link_origins_are_the_chains_partial_products(panda_in_pybullet):
    """``casadi_link_origins`` (what keeps lesson 12's links above the table) gives each
    link's frame origin: equal to the published DH table's joint frames to 1e-9 (the DH frame
    of joint i+1 sits at the URDF's panda_link{i+1} origin), within float32 rounding of
    PyBullet's URDF link frames, and the tip's column equal to the pose's translation."""
    client, body, links, movable = panda_in_pybullet
    chain = KinematicChain.from_urdf(PANDA, "panda_link8", base_pose=_base_pose())
    names = tuple(f"panda_link{i}" for i in range(1, 9))
    origins = chain.casadi_link_origins(names)
    worst_dh = worst_bullet = worst_tip = 0.0
    for q in RANDOM_Q[:100]:
        P = np.array(origins(q))
        dh = np.array([frame[:3, 3] for frame in _dh_frames(q)]).T
        worst_dh = max(worst_dh, np.abs(P - dh).max())
        worst_tip = max(worst_tip, np.abs(P[:, -1] - chain.position(q)).max())
        for j, value in zip(movable, list(q) + [0.0, 0.0], strict=True):
            p.resetJointState(body, j, value, physicsClientId=client)
        for column, name in enumerate(names):
            state = p.getLinkState(body, links[name], computeForwardKinematics=True, physicsClientId=client)
            worst_bullet = max(worst_bullet, np.abs(P[:, column] - np.array(state[4])).max())
    assert worst_dh < 1e-9, worst_dh
    assert worst_tip == 0.0, worst_tip
    assert worst_bullet < 1e-5, worst_bullet
    with pytest.raises(ValueError, match="does not pass through"):
        chain.casadi_link_origins(("panda_hand",))


def test_the_jacobian_is_the_derivative_of_the_pose():
    """Its linear rows equal CasADi's derivative of the position, and its angular rows
    give Rdot R^T by finite differences (to the differences' own error)."""
    import casadi as ca

    chain = KinematicChain.from_urdf(PANDA, "panda_link8", base_pose=_base_pose())
    q_sym = ca.SX.sym("q", 7)
    position = chain.casadi_pose()(q_sym)[:3, 3]
    dp_dq = ca.Function("dp", [q_sym], [ca.jacobian(position, q_sym)])
    q = np.array([0.1, -0.4, 0.3, -2.0, 0.2, 1.6, 0.7])
    jac = chain.jacobian(q)
    assert np.allclose(jac[:3], np.array(dp_dq(q)), atol=1e-12)
    h, qdot = 1e-6, np.array([0.3, -0.2, 0.5, 0.1, -0.4, 0.2, 0.6])
    r_dot = (chain.pose(q + h * qdot)[:3, :3] - chain.pose(q - h * qdot)[:3, :3]) / (2 * h)
    skew = r_dot @ chain.pose(q)[:3, :3].T
    omega = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    assert np.allclose(omega, jac[3:] @ qdot, atol=1e-8)


def test_the_planar_arm_chain_agrees_with_the_course_model(arm):
    """The same reader on the planar PRR arm (a prismatic joint, then two revolute; its URDF
    holds the rotation into the world's XZ plane) gives the end effector the course's own
    planar FK gives, in the world."""
    chain = KinematicChain.from_urdf(PRR, "end_effector")
    assert [j.kind for j in chain.moving] == ["prismatic", "revolute", "revolute"]
    for q in np.random.default_rng(3).uniform([-1.0, -2.0, -2.0], [1.0, 2.0, 2.0], size=(50, 3)):
        assert np.allclose(chain.position(q), arm.fk_world(q), atol=1e-12)


def test_bad_input_is_named():
    chain = KinematicChain.from_urdf(PANDA, "panda_link8")
    with pytest.raises(ValueError, match="has 7 joints"):
        chain.pose(np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        chain.pose(np.array([0.0] * 6 + [np.nan]))
    with pytest.raises(URDFError, match="no link named"):
        KinematicChain.from_urdf(PANDA, "gripper")


def test_a_moving_joint_about_a_zero_axis_is_refused(tmp_path):
    """A revolute joint whose axis is (0, 0, 0) is named, not turned into NaNs."""
    text = PANDA.read_text().replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', 1)
    broken = tmp_path / "panda.urdf"
    broken.write_text(text)
    with pytest.raises(URDFError, match="panda_joint1.*zero axis"):
        KinematicChain.from_urdf(broken, "panda_link8")
