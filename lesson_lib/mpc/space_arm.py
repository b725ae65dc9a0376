"""The arm the 7-DOF planners are built for by default: the Franka Emika Panda with its cup.

``panda_model()`` gathers what the planners need from ``core.panda`` (the Panda's published
limits, its chain from ``urdf/panda_cup.urdf`` to the cup's opening, its base and start pose)
with the two numbers of the reach test (``space_reach``): how far the wrist sits behind the
cup's opening, and how far it can get from the shoulder.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from lesson_lib.core.panda import (
    CUP_DEPTH,
    CUP_HALF_WIDTH,
    PANDA_BASE_COLUMN_HEIGHT_M,
    PANDA_BASE_COLUMN_RADIUS_M,
    PANDA_BASE_POSITION,
    PANDA_LIMITS,
    PANDA_START_POSE,
    panda_chain,
)
from lesson_lib.mpc.space_config import JointBoxes

SHOULDER_HEIGHT_M = 0.333  # panda_joint2's axis above the base (the URDF's joint origins)
LINK7_TO_FLANGE_M = 0.107  # panda_link8 0.107 m along panda_link7's z (the URDF's panda_joint8)
# the farthest panda_link7's origin (on the cup's axis) gets from the shoulder inside the
# joints' boxes: 0.8074 m, maximised by IPOPT from the best of 200000 random joint vectors;
# rounded up, so that the reach test never calls a reachable point out of reach
WRIST_REACH_M = 0.81
# panda_link7 (the flange's disc and the wrist's housing) within 0.085 m of its axis: PyBullet's
# bounding box of its collision mesh
WRIST_RADIUS_M = 0.085


@dataclass(frozen=True)
class SpaceArm:
    """A chain to the cup's opening, its joints' boxes, where its shoulder is in the world
    (the centre of the reach test), a start pose, and for the reach test the distance from the
    cup's opening back along its axis to the wrist and the wrist's reach from the shoulder
    (by default the Panda's with its cup).  For the self-collision test: ``base_column``,
    the capsule around the links that stay on the vertical axis through the shoulder (from
    and to these heights relative to the shoulder, m, and its radius), and ``cup_radius``,
    the radius of the capsule around the cup (``cup_depth`` long), ``wrist_radius`` that of
    the wrist's behind it."""

    chain: Any
    boxes: JointBoxes
    shoulder: np.ndarray
    q_start: np.ndarray
    cup_to_wrist: float = LINK7_TO_FLANGE_M + CUP_DEPTH
    wrist_reach: float = WRIST_REACH_M
    base_column: tuple[float, float, float] = (
        -SHOULDER_HEIGHT_M,
        PANDA_BASE_COLUMN_HEIGHT_M - SHOULDER_HEIGHT_M,
        PANDA_BASE_COLUMN_RADIUS_M,
    )
    cup_radius: float = CUP_HALF_WIDTH
    cup_depth: float = CUP_DEPTH
    wrist_radius: float = WRIST_RADIUS_M


@lru_cache(maxsize=1)
def panda_model() -> SpaceArm:
    """The Panda on its table with the cup (``core.panda``)."""
    shoulder = np.array(PANDA_BASE_POSITION) + np.array([0.0, 0.0, SHOULDER_HEIGHT_M])
    return SpaceArm(
        panda_chain(),
        JointBoxes.from_limits(PANDA_LIMITS),
        shoulder,
        np.array(PANDA_START_POSE),
        LINK7_TO_FLANGE_M + CUP_DEPTH,
        WRIST_REACH_M,
    )
