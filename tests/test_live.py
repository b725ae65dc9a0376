"""Live 3D: a real meshcat server, started and stopped by ``LiveScene``; the joint sliders and
``play`` change the scene that server holds, and closing it leaves no process behind.

Every check asks the server itself: ``vis.static_html()`` sends it ``get_scene``, it answers
with the page of its current scene tree, and test_viz's ``commands`` decodes that page."""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from test_notebooks import meshcat_servers
from test_viz import commands, widgets_by_type

from lesson_lib.core.robot import JOINT_NAMES
from lesson_lib.core.scenarios import DEMO_P0, DEMO_THROW, DEMO_V0, START_POSE
from lesson_lib.viz.live import LiveScene
from lesson_lib.viz.meshcat_scene import HIDDEN, episode_frames


# ------------------------------------------------------------------ fixtures: no server outlives its test
@pytest.fixture
def start_live(arm) -> Iterator[Callable[..., LiveScene]]:
    """Start LiveScenes; whatever a test does (an assertion failing included), every
    server it started is stopped afterwards, by ``close()`` and, failing that, by a kill."""
    started: list[LiveScene] = []

    def start(**kwargs) -> LiveScene:
        live = LiveScene(arm, **kwargs)
        started.append(live)
        return live

    yield start
    for live in started:
        proc = live.vis.window.server_proc
        try:
            live.close()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert not {live.vis.window.server_proc.pid for live in started} & meshcat_servers()


@pytest.fixture
def live(start_live) -> LiveScene:
    return start_live(camera="front")


@pytest.fixture(scope="module")
def episode(loop):
    return loop.run(DEMO_THROW, seed=0)


# ------------------------------------------------------------------ what the server holds
def server_scene(live: LiveScene) -> list[dict]:
    """The commands of the scene the server holds now (it keeps the last one per path and kind)."""
    return commands(live.vis.static_html())


def server_transform(scene: list[dict], path: str) -> np.ndarray:
    """The 4x4 transform the server holds for a path (meshcat sends matrices column-major)."""
    found = [c for c in scene if c["type"] == "set_transform" and c["path"] == path]
    assert len(found) == 1, f"{len(found)} transforms for {path}"
    return np.array(found[0]["matrix"], dtype=float).reshape(4, 4).T


def assert_arm_at(live: LiveScene, q: np.ndarray) -> None:
    """Every link's transform on the server is the URDF chain's frame for q (to 1e-9)."""
    scene = server_scene(live)
    for link, frame in live.scene.link_frames(q).items():
        np.testing.assert_allclose(server_transform(scene, f"/meshcat/arm/{link}"), frame, rtol=0, atol=1e-9)


def assert_at(scene: list[dict], path: str, point: np.ndarray) -> None:
    np.testing.assert_allclose(server_transform(scene, path)[:3, 3], point, rtol=0, atol=1e-9)


def sliders_of(box) -> tuple[dict, object]:
    """The joint sliders by joint name, and the readout."""
    sliders = {c.description.split()[0]: c for c in box.children if hasattr(c, "min")}
    (readout,) = [c for c in box.children if not hasattr(c, "min")]
    return sliders, readout


def readout_xz(readout) -> np.ndarray:
    numbers = re.findall(r"[-+]?\d+\.\d+", readout.value)
    assert len(numbers) == 2, readout.value
    return np.array([float(n) for n in numbers])


# ------------------------------------------------------------------ the joint sliders
def test_the_sliders_span_the_joint_limits_from_the_start_pose(live, arm) -> None:
    sliders, readout = sliders_of(live.joint_sliders())
    assert list(sliders) == list(JOINT_NAMES)
    for i, name in enumerate(JOINT_NAMES):
        s = sliders[name]
        assert (s.min, s.max, s.value) == (arm.q_lower[i], arm.q_upper[i], START_POSE[i])
        assert s.continuous_update
    assert_arm_at(live, np.array(START_POSE))
    np.testing.assert_allclose(readout_xz(readout), arm.fk(START_POSE), rtol=0, atol=5e-4)


def test_moving_a_slider_moves_the_arm_on_the_server(live, arm) -> None:
    box = live.joint_sliders()
    sliders, readout = sliders_of(box)
    q = np.array(START_POSE)
    for name, value in (("elbow", -1.0), ("slider", 0.7), ("shoulder", 0.5)):
        sliders[name].value = value  # what dragging the slider does
        q[JOINT_NAMES.index(name)] = value
        assert_arm_at(live, q)  # at once: no other call in between
        np.testing.assert_allclose(readout_xz(readout), arm.fk(q), rtol=0, atol=5e-4)
    # the check can tell poses apart: the server no longer has the start pose
    with pytest.raises(AssertionError):
        assert_arm_at(live, np.array(START_POSE))


# ------------------------------------------------------------------ an Episode, streamed
def test_play_leaves_the_arm_at_the_last_frame(live, episode) -> None:
    frames = episode_frames(episode)
    assert not np.allclose(frames.q[-1], START_POSE)  # the episode moves the arm
    live.play(episode, speed=math.inf)
    assert_arm_at(live, frames.q[-1])
    scene = server_scene(live)
    assert_at(scene, "/meshcat/ball", frames.ball[-1])
    assert_at(scene, "/meshcat/prediction", episode.estimates[-1].point)
    assert not np.allclose(frames.prediction[-1], HIDDEN)


def test_play_keeps_the_episode_clock(live, episode) -> None:
    """Frame k goes out at t_k / speed: with a clock that advances only by the waits, they
    add up to the episode's last frame time over the speed."""
    now = [0.0]
    waits: list[float] = []

    def sleep(s: float) -> None:
        waits.append(s)
        now[0] += s

    frames = episode_frames(episode)
    live.play(episode, speed=2.0, sleep=sleep, clock=lambda: now[0])
    assert len(waits) == len(frames.t) - 1 and min(waits) > 0
    assert sum(waits) == pytest.approx(frames.t[-1] / 2.0, abs=1e-9)
    np.testing.assert_allclose(waits, np.diff(frames.t) / 2.0, rtol=0, atol=1e-9)  # one frame period each


def test_play_in_real_time(live, episode) -> None:
    frames = episode_frames(episode)
    speed = 4.0
    start = time.perf_counter()
    live.play(episode, speed=speed)
    elapsed = time.perf_counter() - start
    assert frames.t[-1] / speed <= elapsed < frames.t[-1] / speed + 5.0  # generous: a shared machine
    assert_arm_at(live, frames.q[-1])


def test_throw_controls_play_the_throw_live(live, episode) -> None:
    calls = []

    def run_throw(p0, v0, seed):
        calls.append((p0, v0, seed))
        return episode

    panel = live.throw_controls(run_throw, speed=math.inf)
    found = widgets_by_type(panel)
    found["IntText"][0].value = 5
    assert_arm_at(live, np.array(START_POSE))
    found["Button"][0].click()
    (p0, v0, seed), *more = calls
    assert not more and seed == 5
    np.testing.assert_allclose(p0, DEMO_P0)
    np.testing.assert_allclose(v0, DEMO_V0)
    assert_arm_at(live, episode_frames(episode).q[-1])


# ------------------------------------------------------------------ the server's life
def gone(pid: int) -> bool:
    """The process has exited and been waited for (no zombie left in /proc)."""
    return not Path(f"/proc/{pid}").exists()


def test_close_stops_the_server(start_live) -> None:
    live = start_live()
    proc = live.vis.window.server_proc
    assert proc.poll() is None and proc.pid in meshcat_servers()
    assert re.fullmatch(r"http://127\.0\.0\.1:\d+/static/", live.url)
    assert f'src="{live.url}"' in live.cell(300).data
    live.close()
    assert proc.returncode is not None  # close() waited for it
    assert gone(proc.pid) and proc.pid not in meshcat_servers()
    live.close()  # again: nothing to do, no error


def test_leaving_the_with_block_stops_the_server(start_live) -> None:
    with start_live() as live:
        proc = live.vis.window.server_proc
        assert proc.pid in meshcat_servers()
    assert proc.returncode is not None and gone(proc.pid) and proc.pid not in meshcat_servers()
    # and when the block ends in an error
    with pytest.raises(RuntimeError, match="a cell failed"), start_live() as live:
        proc = live.vis.window.server_proc
        assert proc.pid in meshcat_servers()
        raise RuntimeError("a cell failed")
    assert proc.returncode is not None and gone(proc.pid) and proc.pid not in meshcat_servers()


def test_starting_prints_nothing(start_live, capsys) -> None:
    """meshcat's "You can open the visualizer..." stays out of the notebook."""
    start_live()
    assert capsys.readouterr().out == ""
