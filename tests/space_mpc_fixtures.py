"""The 7-DOF OCP tests' shared fixtures (tests/test_space_mpc*.py), built once a session.

The OCP's tests mostly start from Franka's ready pose, because their meeting point (P_MEET,
met by a ball coming with V_BALL) was chosen for it; the real-time iteration's tests start
from ``core.panda``'s catching pose, where the loop starts.  Registered by tests/conftest.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lesson_lib.core.panda import PANDA_READY_POSE
from lesson_lib.mpc.space_arm import panda_model
from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC

P_MEET = np.array([0.5, 0.2, 1.0])  # in front of the Panda, above its shoulder
V_BALL = np.array([-4.0, 0.0, -3.0])  # coming from +x, falling at 37 degrees
# the meeting alone, for the ready pose's solvers: without velocity matching and the upright
# stop, whose squared residuals give these problems (the cup turning over) several local
# optima, so that two solvers or two cones need not land on the same one
# (tests/test_space_loop_catching.py holds those terms)
MEETING_ALONE = SpaceMPCConfig(match_weight=0.0, upright_weight=0.0)


@pytest.fixture(scope="session")
def ready_arm():
    """The Panda's model with Franka's ready pose as its start."""
    return dataclasses.replace(panda_model(), q_start=np.array(PANDA_READY_POSE))


@pytest.fixture(scope="session")
def catching_arm():
    """The Panda's model with the loop's catching start pose."""
    return panda_model()


def _fixed_time(arm, backend: str, config: SpaceMPCConfig = SpaceMPCConfig()) -> SpaceFixedTimeMPC:
    return SpaceFixedTimeMPC(arm.chain, arm.boxes, config, backend=backend)


@pytest.fixture(scope="session")
def ready_fatrop(ready_arm):
    return _fixed_time(ready_arm, "fatrop", MEETING_ALONE)


@pytest.fixture(scope="session")
def ready_fatrop_warm(ready_arm):
    return _fixed_time(ready_arm, "fatrop-warm", MEETING_ALONE)


@pytest.fixture(scope="session")
def catching_fatrop_warm(catching_arm):
    return _fixed_time(catching_arm, "fatrop-warm")


@pytest.fixture(scope="session")
def catching_rti(catching_arm):
    return _fixed_time(catching_arm, "rti")
