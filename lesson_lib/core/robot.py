"""The PRR arm: its parameters (read from the URDF), forward kinematics, Jacobian, inverse
kinematics and reachable set.  Lesson 01.

The arm moves in the world XZ plane.  With slider position q0, shoulder angle q1 and elbow
angle q2 the end effector is at

    x = x_base + q0 + l1 cos(q1) + l2 cos(q1 + q2)
    z = z_base +      l1 sin(q1) + l2 sin(q1 + q2)

and y = y_plane (zero for the URDF of the course).  The same function ``planar_fk`` gives
this in NumPy and in CasADi, so the simulator check, the plots and the MPC constraint all
use one definition.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from lesson_lib.core.urdf import JointLimits, URDFError, URDFModel, read_urdf

ARM_URDF = "prr_arm.urdf"
CATCHER_URDF = "prr_arm_catcher.urdf"  # the same arm with a catcher cup on its flange (lesson 11)
BALL_URDF = "ball.urdf"
JOINT_NAMES = ("slider", "shoulder", "elbow")
END_EFFECTOR_LINK = "end_effector"


def urdf_path(name: str = ARM_URDF) -> Path:
    """Absolute path of a URDF shipped with lesson_lib (works from any working directory).

    Installed, the files are the package data ``lesson_lib.urdf``; run from a source tree
    (``python -m lesson_lib`` in the checkout imports the local folder), they are the
    repository's ``urdf/`` beside ``lesson_lib/``."""
    try:
        folder = Path(str(resources.files("lesson_lib.urdf")))
    except ModuleNotFoundError:
        folder = Path(__file__).resolve().parents[2] / "urdf"
    path = folder / name
    if not path.is_file():
        raise FileNotFoundError(f"lesson_lib ships no URDF named {name!r} (looked in {path.parent})")
    return path


@dataclass(frozen=True)
class ArmModel:
    """Everything the lessons need to know about the arm, as read from its URDF.

    ``x_base``, ``z_base`` place the shoulder (at q0 = 0) in the world; ``y_plane`` is the
    world Y of the arm's plane.  ``limits`` holds one JointLimits per joint, in the order
    slider, shoulder, elbow.
    """

    l1: float
    l2: float
    x_base: float
    z_base: float
    y_plane: float
    limits: tuple[JointLimits, JointLimits, JointLimits]
    urdf: Path = field(compare=False)

    @cached_property
    def q_lower(self) -> np.ndarray:
        return np.array([lim.lower for lim in self.limits])

    @cached_property
    def q_upper(self) -> np.ndarray:
        return np.array([lim.upper for lim in self.limits])

    @cached_property
    def qdot_max(self) -> np.ndarray:
        return np.array([lim.velocity for lim in self.limits])

    @cached_property
    def qddot_max(self) -> np.ndarray:
        return np.array([lim.acceleration for lim in self.limits])

    @cached_property
    def effort_max(self) -> np.ndarray:
        return np.array([lim.effort for lim in self.limits])

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True when every joint of q lies inside its position limits."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.q_lower - tol) and np.all(q <= self.q_upper + tol))

    # ------------------------------------------------------------------ kinematics
    def fk(self, q: np.ndarray) -> np.ndarray:
        """End-effector (x, z) in the world for joint vector(s) q of shape (3,) or (n, 3)."""
        q = np.asarray(q, dtype=float)
        x, z = planar_fk(q[..., 0], q[..., 1], q[..., 2], self, np.cos, np.sin)
        return np.stack([x, z], axis=-1)

    def fk_world(self, q: np.ndarray) -> np.ndarray:
        """End-effector (x, y, z) in the world; y is the arm's plane."""
        xz = self.fk(q)
        y = np.full(xz.shape[:-1], self.y_plane)
        return np.stack([xz[..., 0], y, xz[..., 1]], axis=-1)

    def fk_casadi(self, q: Any) -> Any:
        """The same FK on a CasADi 3-vector: returns a 2x1 expression (x, z)."""
        import casadi as ca

        x, z = planar_fk(q[0], q[1], q[2], self, ca.cos, ca.sin)
        return ca.vertcat(x, z)

    def elbow_position(self, q: np.ndarray) -> np.ndarray:
        """World (x, z) of the elbow: the shoulder plus l1 along the upper arm."""
        q = np.asarray(q, dtype=float)
        x = self.x_base + q[..., 0] + self.l1 * np.cos(q[..., 1])
        z = self.z_base + self.l1 * np.sin(q[..., 1])
        return np.stack([x, z], axis=-1)

    def shoulder_position(self, q: np.ndarray) -> np.ndarray:
        """World (x, z) of the shoulder, which rides on the carriage."""
        q = np.asarray(q, dtype=float)
        return np.stack([self.x_base + q[..., 0], np.full(q.shape[:-1], self.z_base)], axis=-1)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """d(x, z)/dq, a 2x3 matrix:

        [[1, -l1 s1 - l2 s12, -l2 s12],
         [0,  l1 c1 + l2 c12,  l2 c12]]
        """
        _, q1, q2 = np.asarray(q, dtype=float)
        s1, c1 = math.sin(q1), math.cos(q1)
        s12, c12 = math.sin(q1 + q2), math.cos(q1 + q2)
        return np.array(
            [
                [1.0, -self.l1 * s1 - self.l2 * s12, -self.l2 * s12],
                [0.0, self.l1 * c1 + self.l2 * c12, self.l2 * c12],
            ]
        )

    def ik(self, target_xz: np.ndarray, q0: float) -> IKResult:
        """Shoulder and elbow angles that put the end effector on target_xz with the slider
        at q0, elbow up (q2 < 0).  Two-link IK: with (dx, dz) from the shoulder to the target,

            cos q2 = (dx^2 + dz^2 - l1^2 - l2^2) / (2 l1 l2),   q2 = -acos(cos q2)
            q1 = atan2(dz, dx) - atan2(l2 sin q2, l1 + l2 cos q2)
        """
        x, z = (float(v) for v in np.asarray(target_xz, dtype=float).reshape(2))
        q = np.array([q0, np.nan, np.nan])
        if not (math.isfinite(x) and math.isfinite(z) and math.isfinite(q0)):
            return IKResult(q, False, f"target ({x}, {z}) or slider {q0} is not finite")
        dx, dz = x - self.x_base - q0, z - self.z_base
        c2 = (dx * dx + dz * dz - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        if abs(c2) > 1.0:
            return IKResult(
                q,
                False,
                f"target is {math.hypot(dx, dz):.3f} m from the shoulder, "
                f"outside the annulus [{abs(self.l1 - self.l2):.3f}, {self.l1 + self.l2:.3f}] m",
            )
        q2 = -math.acos(c2)
        q1 = math.atan2(dz, dx) - math.atan2(self.l2 * math.sin(q2), self.l1 + self.l2 * math.cos(q2))
        q = np.array([q0, q1, q2])
        if not self.within_limits(q):
            return IKResult(q, False, _limit_violation(self, q))
        return IKResult(q, True, "")

    def ik_batch(self, target_xz: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``ik`` for many slider positions at once (``q0``, shape (n,)).  Returns ``(q, ok)``:
        the joint vectors, shape (n, 3), NaN where the target is out of the links' reach, and
        a boolean mask, shape (n,), True where that joint vector is within all joint limits."""
        x, z = np.asarray(target_xz, dtype=float).reshape(2)
        q, ok = self.ik_grid(np.array([[x, z]]), np.asarray(q0, dtype=float).reshape(1, -1))
        return q[0], ok[0]

    def ik_grid(self, targets_xz: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``ik_batch`` for M targets (M, 2), each with its own n slider positions q0 (M, n):
        joint vectors (M, n, 3) and the mask (M, n).  With (dx, dz) the target from the
        shoulder and c2 = (dx^2 + dz^2 - l1^2 - l2^2) / (2 l1 l2): q2 = -arccos(c2) and
        q1 = atan2(dz, dx) - atan2(l2 sin q2, l1 + l2 cos q2), computed only where |c2| <= 1
        (the angles cost most; elsewhere the target is out of the links' reach: NaN)."""
        targets = np.asarray(targets_xz, dtype=float).reshape(-1, 2)
        q0 = np.asarray(q0, dtype=float).reshape(targets.shape[0], -1)
        x, z = targets[:, :1], targets[:, 1:]
        dx, dz = x - self.x_base - q0, z - self.z_base
        c2 = (dx * dx + dz * dz - self.l1**2 - self.l2**2) / (2 * self.l1 * self.l2)
        in_reach = np.abs(c2) <= 1.0  # the links can span the distance
        q1, q2 = np.full(c2.shape, np.nan), np.full(c2.shape, np.nan)
        q2[in_reach] = q2_in = -np.arccos(c2[in_reach])
        shoulder_to_target = np.arctan2(np.broadcast_to(dz, c2.shape)[in_reach], dx[in_reach])
        q1[in_reach] = shoulder_to_target - np.arctan2(self.l2 * np.sin(q2_in), self.l1 + self.l2 * np.cos(q2_in))
        q = np.stack([q0, q1, q2], axis=-1)
        return q, within_bounds((q0, q1, q2), self.q_lower - 1e-9, self.q_upper + 1e-9)

    def ik_nearest(self, target_xz: np.ndarray, q_slider_preferred: float = 0.0, n_slider: int = 4001) -> IKResult:
        """IK with the slider chosen too: the reachable solution whose slider position is
        closest to ``q_slider_preferred`` (slider candidates on a grid over the rails,
        each solved exactly by two-link IK).  Returns an ``IKResult``: ``q`` that joint vector
        (NaN when there is none), ``reachable`` whether there is one, ``reason`` why not."""
        candidates = slider_candidates(self, q_slider_preferred, n_slider)
        q, ok = self.ik_batch(target_xz, candidates)
        if ok.any():
            return IKResult(q[int(np.argmax(ok))], True, "")
        x, z = np.asarray(target_xz, dtype=float).reshape(2)
        return IKResult(
            np.full(3, np.nan),
            False,
            f"no slider position in [{self.q_lower[0]}, {self.q_upper[0]}] m puts the end "
            f"effector on ({x:.3f}, {z:.3f}) m within the joint limits",
        )

    def is_reachable(self, target_xz: np.ndarray) -> bool:
        """True when some joint vector within the limits puts the end effector on target_xz."""
        return self.ik_nearest(target_xz).reachable

    def sample_workspace(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n end-effector points (x, z) for joint vectors drawn uniformly within the limits."""
        q = rng.uniform(self.q_lower, self.q_upper, size=(n, 3))
        return self.fk(q)


@dataclass(frozen=True)
class IKResult:
    """Joint vector q (NaN where undefined), whether it is reachable, and why not."""

    q: np.ndarray
    reachable: bool
    reason: str


def planar_fk(q0: Any, q1: Any, q2: Any, arm: ArmModel, cos: Any, sin: Any) -> tuple[Any, Any]:
    """x = x_base + q0 + l1 cos q1 + l2 cos(q1 + q2),  z = z_base + l1 sin q1 + l2 sin(q1 + q2).

    ``cos`` and ``sin`` come from the library the caller computes with (NumPy or CasADi)."""
    x = arm.x_base + q0 + arm.l1 * cos(q1) + arm.l2 * cos(q1 + q2)
    z = arm.z_base + arm.l1 * sin(q1) + arm.l2 * sin(q1 + q2)
    return x, z


def within_bounds(joints: Sequence[np.ndarray], lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """lower[i] <= joints[i] <= upper[i] for every joint i, element by element (False at NaN):
    ``np.all((q >= lower) & (q <= upper), axis=-1)`` for q = stack(joints, axis=-1), one
    joint's array at a time (a reduction over an axis of 3 costs more than the comparisons).
    ``lower`` and ``upper`` hold one bound per joint, or one array per joint that broadcasts."""
    with np.errstate(invalid="ignore"):
        inside = (joints[0] >= lower[0]) & (joints[0] <= upper[0])
        for joint, low, high in zip(joints[1:], lower[1:], upper[1:], strict=True):
            inside &= joint >= low
            inside &= joint <= high
    return inside


def slider_candidates(arm: ArmModel, preferred: float, n: int) -> np.ndarray:
    """Slider positions over the rails, nearest to ``preferred`` first."""
    grid = np.linspace(arm.q_lower[0], arm.q_upper[0], n)
    grid = np.append(grid, np.clip(preferred, arm.q_lower[0], arm.q_upper[0]))
    return grid[np.argsort(np.abs(grid - preferred), kind="stable")]


def _limit_violation(arm: ArmModel, q: np.ndarray) -> str:
    for name, value, lim in zip(JOINT_NAMES, q, arm.limits, strict=False):
        if not lim.lower - 1e-9 <= value <= lim.upper + 1e-9:
            return f"{name} would be at {value:.3f}, outside its limits [{lim.lower}, {lim.upper}]"
    return ""


def _check_planar(urdf: URDFModel) -> None:
    for name, axis in {"slider": (1, 0, 0), "shoulder": (0, 0, 1), "elbow": (0, 0, 1)}.items():
        if not np.allclose(urdf.joint(name).axis, axis):
            raise URDFError(f"joint {name!r} has axis {urdf.joint(name).axis}, the planar model needs {axis}")
        if urdf.joint(name).limits is None:
            raise URDFError(f"joint {name!r} needs <limit> and <acceleration limit=...>")
    for joint in map(urdf.joint, ("slider", "shoulder", "elbow", "end_effector_mount")):
        if abs(joint.xyz[2]) > 1e-12 or np.any(np.abs(joint.rpy) > 1e-12):
            raise URDFError(f"joint {joint.name!r} leaves the arm's plane (local z {joint.xyz[2]}, rpy {joint.rpy})")


@lru_cache(maxsize=8)
def load_arm(path: str | Path | None = None) -> ArmModel:
    """Read the arm's link lengths, joint limits and base pose from its URDF."""
    path = Path(path) if path is not None else urdf_path(ARM_URDF)
    urdf = read_urdf(path)
    _check_planar(urdf)
    slider = urdf.joint("slider")
    base = [j for j in urdf.joints if j.child == slider.parent]  # the root link -> the rails
    if not base or base[0].parent != urdf.root:
        raise URDFError("the rails link must hang from the root link by a fixed joint")
    rotation = base[0].origin[:3, :3]
    # the arm's local x must stay world x and its local y must become world z
    if not (np.allclose(rotation[:, 0], [1, 0, 0]) and np.allclose(rotation[:, 1], [0, 0, 1])):
        raise URDFError(f"the root joint's rpy {base[0].rpy} does not turn the arm's XY plane into world XZ")
    elbow_xyz, ee_xyz = urdf.joint("elbow").xyz, urdf.joint("end_effector_mount").xyz
    if abs(elbow_xyz[1]) > 1e-12 or abs(ee_xyz[1]) > 1e-12:
        raise URDFError("both links must lie along their local x axis")
    shoulder_world = base[0].xyz + rotation @ (slider.xyz + urdf.joint("shoulder").xyz)
    shoulder_world[np.abs(shoulder_world) < 1e-12] = 0.0  # cos(pi/2) in floating point
    return ArmModel(
        l1=float(elbow_xyz[0]),
        l2=float(ee_xyz[0]),
        x_base=float(shoulder_world[0]),
        z_base=float(shoulder_world[2]),
        y_plane=float(shoulder_world[1]),
        limits=tuple(urdf.joint(name).limits for name in JOINT_NAMES),
        urdf=path,
    )  # type: ignore[arg-type]
