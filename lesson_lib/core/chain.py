"""A serial kinematic chain read from a URDF, for arms of any number of joints (lesson 12's
Panda): forward kinematics as a product of the joints' transforms, and the geometric Jacobian.

From the chain's base link to its tip link each joint contributes two transforms: its fixed
origin ``O_i`` (the URDF's ``xyz`` and ``rpy``) and its motion ``M_i(q_i)`` about (revolute) or
along (prismatic) its unit axis ``a_i``, so the tip's pose in the world is

    T(q) = B O_1 M_1(q_1) O_2 M_2(q_2) ... O_n M_n(q_n) E

with ``B`` the base's pose in the world and ``E`` a fixed offset from the tip link (fixed joints
contribute their origin only).  A revolute joint turns by Rodrigues' formula,
``R(a, q) = I + sin(q) [a]x + (1 - cos(q)) [a]x^2``; a prismatic one translates by ``q a``.

The product is built once with CasADi symbols; the same expression graph, compiled into a
``casadi.Function``, is what the MPC differentiates and what ``pose(q)`` evaluates with numbers
for the simulator's side, so the two can never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from lesson_lib.core.urdf import JointLimits, URDFError, URDFJoint, read_urdf

MOVING_KINDS = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class KinematicChain:
    """The joints from a base link to a tip link (fixed ones included, in order), the base's
    4x4 pose in the world ``base_pose`` and a fixed 4x4 ``tip_offset`` after the tip link."""

    joints: tuple[URDFJoint, ...]
    tip: str
    base_pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    tip_offset: np.ndarray = field(default_factory=lambda: np.eye(4))

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        tip_link: str,
        base_pose: np.ndarray | None = None,
        tip_offset: np.ndarray | None = None,
    ) -> KinematicChain:
        """The chain from the URDF's root link to ``tip_link`` (any link, e.g. a cup's opening)."""
        model = read_urdf(path)
        by_child = {joint.child: joint for joint in model.joints}
        if tip_link != model.root and tip_link not in by_child:
            raise URDFError(f"{path}: no link named {tip_link!r}")
        chain, link = [], tip_link
        while link != model.root:
            chain.append(by_child[link])
            link = by_child[link].parent
        for joint in chain:
            if joint.kind in MOVING_KINDS and not np.linalg.norm(joint.axis) > 0:
                raise URDFError(f"{path}: joint {joint.name!r} moves about a zero axis {joint.axis.tolist()}")
            if joint.kind not in (*MOVING_KINDS, "fixed"):
                kinds = "revolute, prismatic or fixed joints"
                raise URDFError(f"{path}: joint {joint.name!r} is {joint.kind!r}; a chain has {kinds}")
        base = np.eye(4) if base_pose is None else np.asarray(base_pose, dtype=float)
        offset = np.eye(4) if tip_offset is None else np.asarray(tip_offset, dtype=float)
        if base.shape != (4, 4) or offset.shape != (4, 4):
            raise ValueError("base_pose and tip_offset must be 4x4 homogeneous transforms")
        return cls(tuple(reversed(chain)), tip_link, base, offset)

    @property
    def moving(self) -> tuple[URDFJoint, ...]:
        """The joints that move, in the order of the joint vector q."""
        return tuple(joint for joint in self.joints if joint.kind in MOVING_KINDS)

    @property
    def dof(self) -> int:
        return len(self.moving)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(joint.name for joint in self.moving)

    @property
    def urdf_limits(self) -> tuple[JointLimits | None, ...]:
        """Each moving joint's limits as the URDF states them (None where it gives no
        acceleration limit: the arm's own module then names its published limits)."""
        return tuple(joint.limits for joint in self.moving)

    # ------------------------------------------------------------------ the symbolic product
    @cached_property
    def _graph(self) -> dict[str, Any]:
        """T(q), each moving joint's world axis and origin, and each link's frame (the pose
        after the joint whose child it is), as CasADi SX expressions."""
        import casadi as ca

        q = ca.SX.sym("q", self.dof)
        pose = ca.SX(ca.DM(self.base_pose))
        axes, origins, links, i = [], [], {}, 0
        for joint in self.joints:
            pose = ca.mtimes(pose, ca.DM(joint.origin))
            if joint.kind != "fixed":
                axis = np.asarray(joint.axis, dtype=float)
                axis = axis / np.linalg.norm(axis)
                axes.append(ca.mtimes(pose[:3, :3], ca.DM(axis)))
                origins.append(pose[:3, 3])
                pose = ca.mtimes(pose, joint_motion(joint.kind, axis, q[i]))
                i += 1
            links[joint.child] = pose
        pose = ca.mtimes(pose, ca.DM(self.tip_offset))
        return {"q": q, "pose": pose, "axes": axes, "origins": origins, "links": links}

    @property
    def links(self) -> tuple[str, ...]:
        """The links the chain passes through after its base, in order (the tip last)."""
        return tuple(joint.child for joint in self.joints)

    def casadi_link_origins(self, links: tuple[str, ...]) -> Any:
        """``casadi.Function`` "link_origins": q -> the world positions (3 x len(links)) of
        the named links' frames, the partial products B O_1 M_1(q_1) ... up to each link,
        read off the same graph as the tip's pose.  Raises for a link the chain does not
        pass through."""
        import casadi as ca

        g = self._graph
        missing = [link for link in links if link not in g["links"]]
        if missing:
            raise ValueError(f"the chain to {self.tip!r} does not pass through {missing}; it has {list(self.links)}")
        columns = [g["links"][link][:3, 3] for link in links]
        return ca.Function("link_origins", [g["q"]], [ca.horzcat(*columns)], ["q"], ["P"])

    def casadi_pose(self) -> Any:
        """``casadi.Function`` "pose": q (dof) -> the tip's 4x4 pose in the world."""
        return self._pose_function

    @cached_property
    def _pose_function(self) -> Any:
        import casadi as ca

        g = self._graph
        return ca.Function("pose", [g["q"]], [g["pose"]], ["q"], ["T"])

    def casadi_jacobian(self) -> Any:
        """``casadi.Function`` "jacobian": q -> the 6 x dof geometric Jacobian of the tip in
        the world frame, rows (v; omega): column i is ``(a_i x (p - o_i); a_i)`` for a revolute
        joint with world axis a_i through o_i, ``(a_i; 0)`` for a prismatic one."""
        return self._jacobian_function

    @cached_property
    def _jacobian_function(self) -> Any:
        import casadi as ca

        g = self._graph
        p = g["pose"][:3, 3]
        columns = []
        for joint, axis, origin in zip(self.moving, g["axes"], g["origins"], strict=True):
            if joint.kind == "prismatic":
                columns.append(ca.vertcat(axis, ca.SX.zeros(3)))
            else:
                columns.append(ca.vertcat(ca.cross(axis, p - origin), axis))
        return ca.Function("jacobian", [g["q"]], [ca.horzcat(*columns)], ["q"], ["J"])

    # ------------------------------------------------------------------ the same, with numbers
    def pose(self, q: np.ndarray) -> np.ndarray:
        """The tip's 4x4 pose in the world at joint vector q."""
        return np.array(self._pose_function(self._checked(q)))

    def position(self, q: np.ndarray) -> np.ndarray:
        """The tip's position in the world, p(q) = T(q)[:3, 3]."""
        return self.pose(q)[:3, 3]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The 6 x dof geometric Jacobian at q: (v; omega) = J(q) qdot."""
        return np.array(self._jacobian_function(self._checked(q)))

    def _checked(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.dof,):
            raise ValueError(f"the chain to {self.tip!r} has {self.dof} joints; got a joint vector of {q.size}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"the joint vector must be finite, got {q.tolist()}")
        return q


def joint_motion(kind: str, axis: np.ndarray, q: Any) -> Any:
    """The joint's motion M(q) as a 4x4 CasADi expression: a rotation by q about the unit
    ``axis`` (Rodrigues: I + sin q [a]x + (1 - cos q) [a]x^2) or a translation q * axis."""
    import casadi as ca

    motion = ca.SX.eye(4)
    if kind == "prismatic":
        motion[:3, 3] = q * ca.DM(axis)
        return motion
    ax, ay, az = (float(v) for v in axis)
    skew = ca.DM([[0.0, -az, ay], [az, 0.0, -ax], [-ay, ax, 0.0]])
    motion[:3, :3] = ca.DM.eye(3) + ca.sin(q) * skew + (1 - ca.cos(q)) * ca.mtimes(skew, skew)
    return motion
