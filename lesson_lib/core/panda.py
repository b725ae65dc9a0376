"""The Franka Emika Panda of lesson 12: its published limits, where it stands, how it starts,
the table under it and the throws it meets.

Every limit is Franka's "Limits for Panda", the table of the Franka Control Interface
documentation's page "Robot and interface specifications"
(https://frankaemika.github.io/docs/control_parameters.html#limits-for-panda; the table's
source is the file source/control-parameters-joint-panda.csv of github.com/frankaemika/docs).
``urdf/panda_cup.urdf`` carries the same numbers in its joints' limits, and a test holds the
two equal.

The arm stands on a table (``PANDA_TABLE``) whose top carries its base at
``PANDA_BASE_POSITION``; the floor is z = 0.  Throws (``PANDA_THROWS``) come from 3 to 5 m
away, from anywhere in a 120 degree arc in front of the arm, and pass through a point inside
its reach at a chosen time of flight.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lesson_lib.core.ballistics import GRAVITY, BallState
from lesson_lib.core.chain import KinematicChain
from lesson_lib.core.robot import urdf_path

PANDA_CUP_URDF = "panda_cup.urdf"
PANDA_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
FLANGE_LINK = "panda_link8"
CUP_OPENING_LINK = "cup_opening"  # origin at the centre of the cup's opening, +z out of it
CUP_DEPTH = 0.15  # m, from the flange to the opening along the flange's z (urdf/panda_cup.urdf)
CUP_HALF_OPENING = 0.10  # m, half the lip's inner width
CUP_HALF_WIDTH = 0.12  # m, half the cup's outer width (its walls' outer faces, urdf/panda_cup.urdf)
#: The base's column, the links that never leave the vertical axis through the base (panda_link0
#: and panda_link1, which joint 1 turns about it): from the table's top to 0.392 m above the base
#: (link1's top), every point of their collision meshes within 0.16 m of the axis (PyBullet's
#: bounding boxes of the two links over joint 1's range: link0 reaches 0.158 m behind the axis,
#: link1 0.146 m from it)
PANDA_BASE_COLUMN_HEIGHT_M = 0.392
PANDA_BASE_COLUMN_RADIUS_M = 0.16


@dataclass(frozen=True)
class PandaLimits:
    """The Panda's joint limits, one number per joint (joints 1 to 7), each row of Franka's
    "Limits for Panda" table (FCI documentation, "Robot and interface specifications"):

    * ``q_min``, ``q_max`` (rad): the rows q_min and q_max;
    * ``qdot_max`` (rad/s): the row qdot_max;
    * ``qddot_max`` (rad/s^2): the row qddot_max;
    * ``tau_max`` (N m): the row tau_j_max (the joints' torque limits, which the FCI lists as
      a recommended condition for commanded torques).

    The same table gives jerk limits (qdddot_max, 7500 to 10000 rad/s^3) and torque rates
    (1000 N m/s); the course's double-integrator joints do not model them."""

    q_min: tuple[float, ...] = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
    q_max: tuple[float, ...] = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
    qdot_max: tuple[float, ...] = (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100)
    qddot_max: tuple[float, ...] = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
    tau_max: tuple[float, ...] = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    source: str = "Franka Control Interface documentation, Robot and interface specifications, Limits for Panda"

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Each row as a NumPy array, by its name."""
        names = ("q_min", "q_max", "qdot_max", "qddot_max", "tau_max")
        return {name: np.array(getattr(self, name)) for name in names}

    def within(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True when every joint of q lies inside [q_min, q_max]."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= np.array(self.q_min) - tol) and np.all(q <= np.array(self.q_max) + tol))


PANDA_LIMITS = PandaLimits()

#: The base frame (panda_link0) in the world, on the table's top; the base is not turned.
PANDA_BASE_POSITION: tuple[float, float, float] = (0.0, 0.0, 0.5)

#: Franka's "ready" pose (the start of libfranka's examples): the cup 0.31 m in front of the
#: base, its opening facing down.  From it the cup must turn over before it can face a ball
#: coming down at it, which the throws' 0.7-1.1 s leave no time for once the arm has watched.
PANDA_READY_POSE: tuple[float, ...] = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)

#: The arm at rest before every throw: the catching pose.  The cup's opening at the shoulder
#: plus (0.55, 0, 0.05) m, in the middle of where ``PANDA_THROWS`` arrive (0.45-0.70 m from
#: the shoulder, 10 degrees down to 40 up), its axis 45 degrees up towards +x, facing the
#: throws as they come down; of the joint vectors that hold the cup there, the one nearest to
#: the middle of joints 1-6's ranges (least sum of squared offsets, each over its half range;
#: joint 7 turns the cup about its own axis), with the wrist (panda_link5, 7 and 8) at least
#: 0.18 m above the table's top, found by IPOPT from 14 starts and rounded to 1 mrad.  No
#: joint is farther than 0.82 of its half range from the middle (joint 5; the ready pose's
#: worst is 0.52), and no link touches the table.
PANDA_START_POSE: tuple[float, ...] = (-1.411, 0.772, 1.172, -2.667, 2.39, 1.267, 0.0)


@dataclass(frozen=True)
class Table:
    """A box standing on the floor: its top at ``top_z`` over ``x_range`` x ``y_range``
    (world, m).  The arm's base stands on it; the cup and the links must stay above it."""

    x_range: tuple[float, float] = (-0.4, 0.4)
    y_range: tuple[float, float] = (-0.4, 0.4)
    top_z: float = PANDA_BASE_POSITION[2]

    @property
    def half_extents(self) -> tuple[float, float, float]:
        return ((self.x_range[1] - self.x_range[0]) / 2, (self.y_range[1] - self.y_range[0]) / 2, self.top_z / 2)

    @property
    def centre(self) -> tuple[float, float, float]:
        return ((self.x_range[0] + self.x_range[1]) / 2, (self.y_range[0] + self.y_range[1]) / 2, self.top_z / 2)

    def clearance(self, p: np.ndarray) -> float:
        """Height of point p above the table's top where it is over the table, and above the
        floor elsewhere (m; negative inside the table or under the floor)."""
        p = np.asarray(p, dtype=float)
        over = self.x_range[0] <= p[0] <= self.x_range[1] and self.y_range[0] <= p[1] <= self.y_range[1]
        return float(p[2] - (self.top_z if over else 0.0))


PANDA_TABLE = Table()


@dataclass(frozen=True)
class SpaceThrowDistribution:
    """Throws at the Panda from several directions, each passing through a point in its reach.

    Throw i: the thrower stands at horizontal distance ``distance`` from the base, at azimuth
    ``azimuth_deg`` (0 = the world's +x, in front of the arm), and lets go at height
    ``release_z``; the ball passes through the target ``p*`` after ``flight_time`` s, where
    ``p*`` is the shoulder (joint 2, 0.333 m above the base) plus ``reach`` m towards the
    thrower turned by ``side_deg`` in azimuth and ``elevation_deg`` up.  With g the gravity
    vector, the release velocity that gets there is

        v0 = (p* - p0) / t_f - g t_f / 2.

    Every component is uniform in its range; throw i depends only on (seed, i)."""

    distance: tuple[float, float] = (3.0, 5.0)
    azimuth_deg: tuple[float, float] = (-60.0, 60.0)
    release_z: tuple[float, float] = (0.8, 1.8)
    flight_time: tuple[float, float] = (0.7, 1.1)
    reach: tuple[float, float] = (0.45, 0.70)
    side_deg: tuple[float, float] = (-40.0, 40.0)
    elevation_deg: tuple[float, float] = (-10.0, 40.0)

    def sample(self, n: int, seed: int) -> list[BallState]:
        """n throws; a longer campaign extends a shorter one with the same seed."""
        return [self.throw(seed, i) for i in range(n)]

    def throw(self, seed: int, index: int) -> BallState:
        return self.throw_and_target(seed, index)[0]

    def throw_and_target(self, seed: int, index: int) -> tuple[BallState, np.ndarray]:
        """Throw i and the point p* it was aimed through."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, index, 0x9A4DA]))
        d, az, z0, tf, r, side, elev = (rng.uniform(*rng_range) for rng_range in self._ranges())
        az, side, elev = np.radians(az), np.radians(side), np.radians(elev)
        base = np.array(PANDA_BASE_POSITION)
        p0 = base + np.array([d * math.cos(az), d * math.sin(az), 0.0])
        p0[2] = z0
        shoulder = base + np.array([0.0, 0.0, 0.333])
        towards = az + side
        target = shoulder + r * np.array(
            [math.cos(elev) * math.cos(towards), math.cos(elev) * math.sin(towards), math.sin(elev)]
        )
        v0 = (target - p0) / tf - GRAVITY * tf / 2.0
        return BallState(p0, v0), target

    def _ranges(self) -> tuple[tuple[float, float], ...]:
        return (
            self.distance,
            self.azimuth_deg,
            self.release_z,
            self.flight_time,
            self.reach,
            self.side_deg,
            self.elevation_deg,
        )


PANDA_THROWS = SpaceThrowDistribution()
#: A throw of PANDA_THROWS for demonstrations and tests (seed 0, throw 0).
PANDA_DEMO_THROW = PANDA_THROWS.throw(0, 0)


def panda_chain(tip_link: str = CUP_OPENING_LINK) -> KinematicChain:
    """The Panda's chain from its base to ``tip_link`` (the cup's opening by default), read
    from ``urdf/panda_cup.urdf``, with the base at ``PANDA_BASE_POSITION`` in the world."""
    base = np.eye(4)
    base[:3, 3] = PANDA_BASE_POSITION
    return KinematicChain.from_urdf(urdf_path(PANDA_CUP_URDF), tip_link, base_pose=base)


def pybullet_panda_meshes() -> Path:
    """The folder of the Panda's meshes in the installed pybullet_data."""
    import pybullet_data

    folder = Path(pybullet_data.getDataPath()) / "franka_panda" / "meshes"
    if not folder.is_dir():
        raise FileNotFoundError(f"pybullet_data has no Panda meshes at {folder}; is pybullet installed?")
    return folder


def panda_cup_urdf(cache: str | Path | None = None) -> Path:
    """A copy of ``urdf/panda_cup.urdf`` whose meshes point into the installed pybullet_data.

    PyBullet resolves a mesh's file name relative to the URDF it loads, so the repository's
    file (``package://meshes/...``, as pybullet_data's own panda.urdf names them) cannot load
    from a checkout.  The copy, with every ``package://meshes/`` replaced by the absolute path
    of pybullet_data's ``franka_panda/meshes/``, is written once into ``cache`` (by default a
    folder of the system's temporary directory), named by a hash of its text, so that worker
    processes share it and an edit of the URDF writes a new one."""
    text = urdf_path(PANDA_CUP_URDF).read_text()
    resolved = text.replace("package://meshes/", pybullet_panda_meshes().as_posix() + "/")
    folder = Path(cache) if cache is not None else Path(tempfile.gettempdir()) / f"lesson_lib-{_user()}"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"panda_cup-{hashlib.sha256(resolved.encode()).hexdigest()[:16]}.urdf"
    if not path.is_file() or path.read_text() != resolved:
        partial = path.with_suffix(f".{os.getpid()}.part")
        partial.write_text(resolved)
        os.replace(partial, path)  # atomic: a parallel reader sees the old file or the whole new one
    return path


def _user() -> str:
    try:
        return str(os.getuid())
    except AttributeError:  # Windows
        return os.environ.get("USERNAME", "user")
