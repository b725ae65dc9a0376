"""The meshcat scene and animation: built from the URDF, at the episode's own timing,
self-contained, and without any server process."""

from __future__ import annotations

import base64
import os
import re
from pathlib import Path

import numpy as np
import pytest

from lesson_lib.core.scenarios import DEMO_THROW
from lesson_lib.core.urdf import read_urdf
from lesson_lib.viz import meshcat_scene as ms
from lesson_lib.viz.meshcat_scene import ArmScene, episode_frames, episode_html, link_frames, write_episode_html
from lesson_lib.world.catch_judge import CatchConfig

try:
    import umsgpack
except ImportError:  # pragma: no cover
    from meshcat import umsgpack  # type: ignore

from test_notebooks import meshcat_servers

DEMO = DEMO_THROW


@pytest.fixture(scope="module")
def episode(loop):
    return loop.run(DEMO, seed=0)


def commands(page: str) -> list[dict]:
    """The meshcat commands a page carries (msgpack, base64 in data: URLs)."""
    blobs = re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', page)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def widgets_by_type(root) -> dict[str, list]:
    """Every widget under ``root`` (ipywidgets boxes nest them in ``children``), by class name."""
    found: dict[str, list] = {}

    def walk(w):
        found.setdefault(type(w).__name__, []).append(w)
        for child in getattr(w, "children", ()):
            walk(child)

    walk(root)
    return found


def test_scene_chain_is_the_fk(arm, rng) -> None:
    """The link frames the scene draws, from the URDF's chain, put the end effector where
    ArmModel.fk_world does."""
    urdf = read_urdf(arm.urdf)
    for _ in range(100):
        q = rng.uniform(arm.q_lower, arm.q_upper)
        frames = link_frames(urdf, q)
        np.testing.assert_allclose(frames["end_effector"][:3, 3], arm.fk_world(q), rtol=0, atol=1e-12)
        elbow = arm.elbow_position(q)
        np.testing.assert_allclose(frames["forearm"][:3, 3], [elbow[0], arm.y_plane, elbow[1]], rtol=0, atol=1e-12)


def test_scene_has_the_urdf_visuals(arm) -> None:
    scene = read_urdf(arm.urdf)
    assert {"rails", "carriage", "upper_arm", "forearm", "end_effector"} <= set(scene.visuals)
    assert scene.visuals["upper_arm"][0].size[0] == pytest.approx(arm.l1)
    assert scene.visuals["forearm"][0].size[0] == pytest.approx(arm.l2)


def test_no_server_and_any_float_type(arm) -> None:
    """Building and rendering a scene starts no meshcat server; float32 and integer inputs are
    converted (meshcat's msgpack packing fails on them)."""
    this_test = os.environ["PYTEST_CURRENT_TEST"].split(" ")[0]  # what a server started here inherits
    before = meshcat_servers(started_with=this_test)
    scene = ArmScene(arm)
    scene.set_arm(np.array([0, 1, -1], dtype=np.int64))
    scene.set_arm(np.array([0.1, 1.2, -1.8], dtype=np.float32))
    scene.set_ball(np.array([1, 2, 3], dtype=np.float32))
    page = scene.html()
    assert meshcat_servers(started_with=this_test) == before
    assert page.startswith("<!DOCTYPE html>") and "MeshCat.Viewer" in page
    assert "127.0.0.1" not in page and "localhost" not in page
    # meshcat's bundle can open a websocket (Viewer.connect); the page's own script never asks it to
    own_script = page[page.index("new MeshCat.Viewer") :]
    assert ".connect(" not in own_script and "WebSocket" not in own_script


def test_frames_follow_the_episode_clock(episode) -> None:
    frames = episode_frames(episode, fps=60)
    assert np.allclose(np.diff(frames.t), 1 / 60)
    assert frames.t[-1] <= episode.t[-1] + 1e-12 and episode.t[-1] - frames.t[-1] < 1 / 60
    k = int(round(0.5 * 60))  # at t = 0.5 s the frame shows the recorded state of t = 0.5 s
    i = int(np.argmin(np.abs(np.asarray(episode.t) - 0.5)))
    np.testing.assert_allclose(frames.ball[k], episode.ball[i], rtol=0, atol=1e-9)
    np.testing.assert_allclose(frames.q[k], episode.q[i], rtol=0, atol=1e-9)
    # no prediction before the first estimate, the latest one afterwards
    first = episode.estimates[0].t
    assert np.all(frames.prediction[frames.t < first - 1e-9] == ms.HIDDEN)
    assert np.allclose(frames.prediction[-1], episode.estimates[-1].point)


def test_page_animates_the_episode_in_real_time(episode) -> None:
    page = episode_html(episode)
    cmds = commands(page)
    animations = [c for c in cmds if c["type"] == "set_animation"]
    assert len(animations) == 1
    clips = {a["path"]: a["clip"] for a in animations[0]["animations"]}
    ball = clips["/meshcat/ball"]
    times = [key["time"] for key in ball["tracks"][0]["keys"]]
    # key k at frame k, played at fps frames a second: the last key is the episode's end
    assert times[-1] / ball["fps"] == pytest.approx(episode.t[-1], abs=1 / ball["fps"])
    assert "/meshcat/arm/upper_arm" in clips and "/meshcat/prediction" in clips
    plans = [p for p in clips if p.startswith("/meshcat/paths/plan")]
    assert len(plans) == len(episode.plans)
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert {"/meshcat/ball", "/meshcat/ground", "/meshcat/arm/forearm/visual0"} <= objects


def test_write_episode_html(episode, tmp_path: Path) -> None:
    path = write_episode_html(episode, tmp_path / "sub" / "episode.html")
    assert path == tmp_path / "sub" / "episode.html" and path.stat().st_size > 100_000


def test_notebook_iframe_names_no_port_or_path(episode) -> None:
    html = ms.show_episode(episode).data
    assert html.startswith("<iframe srcdoc=")
    assert not re.search(r"(localhost|127\.0\.0\.1):\d+", html)
    assert "/tmp/" not in html


def test_the_demo_panel_throws_what_the_sliders_say():
    """Lesson 08's panel: pressing Throw calls the handler with the sliders' throw and seed."""
    import ipywidgets as widgets

    from lesson_lib.viz.panel import throw_panel

    calls = []
    panel = throw_panel(lambda p0, v0, seed: calls.append((p0, v0, seed)), initial=([4.0, 3.0, 1.5], [-4.0, -3.0, 5.0]))
    found = widgets_by_type(panel)
    sliders = {s.description.split()[0]: s for s in found["FloatSlider"]}
    assert set(sliders) == {"x0", "y0", "z0", "vx", "vy", "vz"}
    sliders["vy"].value = -2.5
    found["IntText"][0].value = 3
    found["Button"][0].click()
    assert len(calls) == 1
    p0, v0, seed = calls[0]
    np.testing.assert_allclose(p0, [4.0, 3.0, 1.5])
    np.testing.assert_allclose(v0, [-4.0, -2.5, 5.0])
    assert seed == 3 and isinstance(found["Output"][0], widgets.Output)


def test_the_success_map_leaves_no_throw_out(campaign_200) -> None:
    """Every record with a crossing is a point of the map, whatever its reason (a reason
    without a colour of its own falls under "other"; it used to vanish)."""
    import matplotlib

    matplotlib.use("Agg")
    import dataclasses

    import matplotlib.pyplot as plt

    from lesson_lib.viz.plots import plot_success_map

    records = list(campaign_200.records)
    records.append(dataclasses.replace(records[0], outcome="skipped", reason="a_reason_not_yet_invented"))
    fig, ax = plt.subplots()
    plot_success_map(records, ax)
    plotted = sum(len(c.get_offsets()) for c in ax.collections)
    plt.close(fig)
    assert plotted == sum(r.ball_at_crossing is not None for r in records)


def test_a_catching_episode_is_drawn_with_its_catcher(episode) -> None:
    """The page of a catching episode draws the cup (its five visual boxes), and carries
    the commands that put them on the end effector; an interception's page has no cup."""
    from dataclasses import replace

    from lesson_lib.loop import InterceptionLoop
    from lesson_lib.loop.config import LoopConfig, with_policy

    with InterceptionLoop(config=replace(with_policy(LoopConfig(), "early"), catching=CatchConfig())) as loop:
        caught = loop.run(DEMO, seed=0)
    arm = ms.episode_arm(caught)
    assert len(read_urdf(arm.urdf).visuals["catcher"]) == 5
    assert "catcher" not in read_urdf(ms.episode_arm(episode).urdf).visuals
    paths = {c.get("path", "") for c in commands(episode_html(caught))}
    assert any("/arm/catcher/visual4" in p for p in paths)
    assert not any("catcher" in p for p in {c.get("path", "") for c in commands(episode_html(episode))})


def test_the_visualiser_loads_no_simulator() -> None:
    """Importing every viz module, in a fresh interpreter, loads neither lesson_lib.world
    nor PyBullet, and so prints no PyBullet banner."""
    import subprocess
    import sys

    modules = sorted(p.stem for p in Path(ms.__file__).parent.glob("*.py") if p.stem != "__init__")
    assert {"meshcat_scene", "static_page", "plots", "live", "panel"} <= set(modules)
    code = "import sys\n" + "".join(f"import lesson_lib.viz.{m}\n" for m in modules)
    code += "print(sorted(m for m in sys.modules if m.startswith(('pybullet', 'lesson_lib.world', 'lesson_lib.loop'))))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", proc.stdout
    assert "pybullet build time" not in proc.stdout + proc.stderr
