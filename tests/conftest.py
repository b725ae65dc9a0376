"""Shared fixtures: the arm model, one PyBullet world and one interception loop per session."""

from __future__ import annotations

import numpy as np
import pytest

import lesson_lib.world.sim  # noqa: F401  (imports pybullet quietly before anything else does)
from lesson_lib import load_arm
from lesson_lib.loop import InterceptionLoop

pytest_plugins = ("space_mpc_fixtures",)  # the 7-DOF OCP tests' arms and solvers (tests/space_mpc_fixtures.py)


@pytest.fixture(scope="session")
def arm():
    return load_arm()


@pytest.fixture(scope="session")
def world(arm):
    from lesson_lib.world.sim import World

    w = World(arm)
    yield w
    w.close()


@pytest.fixture(scope="session")
def loop(arm):
    with InterceptionLoop(arm) as lp:
        yield lp


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def campaign_200():
    """``campaign --n 200 --seed 0`` on the defaults, run once: the golden file's campaign."""
    from lesson_lib.campaign import run_campaign

    return run_campaign(200, seed=0)
