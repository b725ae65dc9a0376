"""A real browser plays the page that ``python -m lesson_lib demo --html`` writes.

Headless Chromium (software WebGL) loads the page, lets the animation run to its end and
takes a screenshot; the test then looks at the pixels where the arm's links, its end
effector and the ball must be in the last frame (projected through the page's camera) and
requires their colours there.  A blank or broken page fails.  Skipped only when no
Chromium is installed (CI: ``apt-get install -y chromium``)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lesson_lib.world.sim  # noqa: F401  (silences pybullet's banner before anything imports it)
from lesson_lib import load_arm
from lesson_lib.core.scenarios import DEMO_THROW
from lesson_lib.loop import run_episode
from lesson_lib.viz.meshcat_scene import episode_frames, project_to_screen

WIDTH, HEIGHT = 1024, 768


def chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot(page: Path, out: Path, profile: Path, budget_ms: int = 6000) -> None:
    """Render ``page`` in headless Chromium with software WebGL and save a PNG."""
    browser = chromium()
    args = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--use-gl=swiftshader",
        "--enable-unsafe-swiftshader",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        f"--window-size={WIDTH},{HEIGHT}",
        f"--virtual-time-budget={budget_ms}",
        f"--screenshot={out}",
        page.resolve().as_uri(),
    ]
    for _attempt in range(2):  # headless Chromium now and then hangs on exit, or before drawing: once more
        code, stderr = _run_until_written(args, out, timeout=90.0)
        if out.is_file():
            break
    assert out.is_file(), f"chromium wrote no screenshot (exit {code}):\n{stderr[-2000:]}"


def _run_until_written(args: list[str], out: Path, timeout: float) -> tuple[int | None, str]:
    """Run Chromium until it exits, or until ``out`` is written and stops growing (then it is
    stopped: the picture is what the test needs), or ``timeout`` seconds; (exit code, stderr)."""
    import tempfile
    import time

    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=err)
        deadline, size = time.monotonic() + timeout, -1
        while proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
            now = out.stat().st_size if out.is_file() else -1
            if now > 0 and now == size:
                break
            size = now
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        err.seek(0)
        return proc.returncode, err.read().decode(errors="replace")


def load_png(path: Path) -> np.ndarray:
    import matplotlib.image as mpimg

    img = mpimg.imread(str(path))
    return (255 * img[..., :3]).astype(int)


# colour classes, tolerant to shading: the arm is orange, the end effector red, the ball green
def is_orange(px: np.ndarray) -> np.ndarray:
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (r > 150) & (r - b > 90) & (g > 0.35 * r) & (g < 0.85 * r)


def is_red(px: np.ndarray) -> np.ndarray:
    """Red, or red seen through the translucent blue sphere of the predicted crossing."""
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (r > 90) & (r > 1.8 * g) & (r > b)


def is_green(px: np.ndarray) -> np.ndarray:
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (g > 100) & (g > r + 50) & (g > b + 30)


def count_near(img: np.ndarray, xy: np.ndarray, test, radius: int = 5) -> int:
    c, r = (int(round(v)) for v in xy)
    patch = img[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1]
    return int(test(patch).sum())


@pytest.fixture(scope="module")
def demo_page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "demo.html"
    done = subprocess.run(
        [sys.executable, "-m", "lesson_lib", "demo", "--html", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=out.parent,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert out.is_file() and out.stat().st_size > 100_000  # three.js is inlined
    return out


def test_demo_page_is_self_contained(demo_page: Path) -> None:
    text = demo_page.read_text()
    assert "MeshCat.Viewer" in text and "handle_command_bytearray" in text
    # three.js carries a few URLs in comments and strings; no tag may load one
    loads = re.findall(
        r"<(?:script|link|img|iframe|source|video|audio)\b[^>]*\b(?:src|href)\s*=\s*[\"']?([^\"' >]+)", text, re.I
    )
    remote = [u for u in loads if re.match(r"(?:[a-z]+:)?//|[a-z]+://", u, re.I)]
    assert not remote, remote
    assert not re.search(r"\bfetch\(\s*[\"'`](?:https?|wss?)://", text), "the page fetches from the network"
    own_script = text[text.index("new MeshCat.Viewer") :]
    assert ".connect(" not in own_script, "the page asks the viewer to open a websocket"


@pytest.mark.skipif(
    chromium() is None,
    reason="no Chromium found: apt-get install -y chromium (the browser test needs a headless browser)",
)
def test_chromium_shows_arm_and_ball(demo_page: Path, tmp_path: Path) -> None:
    png = tmp_path / "shot.png"
    screenshot(demo_page, png, tmp_path / "profile")
    img = load_png(png)
    assert img.shape == (HEIGHT, WIDTH, 3)
    check_last_frame(img)


def check_last_frame(img: np.ndarray) -> None:
    """The last frame of the demo: links, end effector and ball where the camera puts them."""
    arm = load_arm()
    episode = run_episode(DEMO_THROW, seed=0)
    frames = episode_frames(episode)
    q, ball = frames.q[-1], frames.ball[-1]
    shoulder, elbow, ee = arm.shoulder_position(q), arm.elbow_position(q), arm.fk(q)
    on_plane = lambda xz: np.array([xz[0], arm.y_plane, xz[1]])  # noqa: E731
    spots = {
        "upper arm": (on_plane((shoulder + elbow) / 2), is_orange, 4),
        "forearm": (on_plane(elbow + 0.6 * (ee - elbow)), is_orange, 4),
        "end effector": (on_plane(ee), is_red, 4),
        "ball": (ball, is_green, 3),
    }
    for name, (point, test, minimum) in spots.items():
        xy = project_to_screen(point[None, :], arm, "side", WIDTH, HEIGHT)[0]
        found = count_near(img, xy, test)
        assert found >= minimum, (
            f"the {name} should be drawn near pixel {np.round(xy)} but only {found} pixels of its colour are there"
        )
    # and the page is not one flat colour: the background is a gradient with a grid on it
    assert is_orange(img).sum() > 300, "too few orange (arm) pixels in the whole screenshot"


def test_check_fails_on_a_blank_page() -> None:
    """The check above must be able to fail: a blank screenshot does not pass it."""
    blank = np.full((HEIGHT, WIDTH, 3), 200)
    with pytest.raises(AssertionError):
        check_last_frame(blank)


@pytest.mark.skipif(chromium() is None, reason="no Chromium found: apt-get install -y chromium")
def test_notebook_embedding_renders(tmp_path: Path) -> None:
    """The notebooks show scenes in an iframe whose srcdoc holds the page: it renders too."""
    from lesson_lib.viz.meshcat_scene import show_arm

    page = tmp_path / "notebook_like.html"
    iframe = show_arm(np.array([0.0, 1.2, -1.8]), height=700).data
    page.write_text(f'<html><body style="margin:0">{iframe}</body></html>')
    png = tmp_path / "iframe.png"
    screenshot(page, png, tmp_path / "profile", budget_ms=4000)
    img = load_png(png)
    assert is_orange(img).sum() > 200, "the arm is not drawn inside the iframe"
    assert is_red(img).sum() > 5, "the end effector is not drawn inside the iframe"
