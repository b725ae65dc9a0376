"""Live 3D in a running kernel: a real meshcat server, joint sliders, and episodes streamed to it.

The static pages of ``meshcat_scene`` are for reading offline: the scene is written into the
page once.  Here the scene lives in a meshcat server (a subprocess of the kernel, serving
the viewer on a local port), and every ``set_transform`` reaches the browser at once, so a
slider can move the arm and an Episode can be played as it ran:

    with LiveScene(camera="front") as live:   # starts the server
        display(live.cell())                  # the viewer, in an iframe to the server's URL
        display(live.joint_sliders())         # move the joints, the arm follows
    # leaving the block (or live.close()) stops the server

This needs a kernel on the same machine as the browser (the iframe points at 127.0.0.1).
ipywidgets is needed only here and in ``panel`` (the ``course`` extra installs it).
"""

from __future__ import annotations

import contextlib
import io
import math
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated ioloop module
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat

from lesson_lib.core.robot import JOINT_NAMES, ArmModel, load_arm
from lesson_lib.core.scenarios import DEMO_P0, DEMO_V0, START_POSE
from lesson_lib.viz.meshcat_scene import ANIMATION_FPS, HIDDEN, ArmScene, episode_frames
from lesson_lib.viz.panel import throw_panel

#: Units of each joint's slider, in the order of q: the slider moves in m, the others turn in rad.
JOINT_UNITS = {"slider": "m", "shoulder": "rad", "elbow": "rad"}
SLIDER_STEP = 0.01  # m or rad

EpisodeRunner = Callable[[np.ndarray, np.ndarray, int], Any]


def start_server() -> meshcat.Visualizer:
    """A meshcat Visualizer on a new meshcat server (``meshcat.servers.zmqserver``, a
    subprocess).  meshcat prints the viewer's URL; that print is kept out of the notebook
    (the URL is ``LiveScene.url``) unless the server fails to start."""
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed):
            return meshcat.Visualizer()
    except Exception as error:
        raise RuntimeError(f"the meshcat server did not start: {error}\n{printed.getvalue()}") from error


def stop_server(vis: meshcat.Visualizer) -> None:
    """Close the connection to the server and end the server process (kill, then wait for
    it, so that nothing is left running).  Safe to call twice."""
    window = vis.window
    window.zmq_socket.close(linger=0)
    proc = window.server_proc
    if proc is None:
        return
    if proc.poll() is None:
        proc.kill()
    proc.wait()
    for pipe in (proc.stdout, proc.stderr):
        if pipe is not None:
            pipe.close()


def end_effector_text(arm: ArmModel, q: np.ndarray) -> str:
    """The readout under the sliders: the end effector's (x, z) in the world, from the FK."""
    x, z = arm.fk(q)
    return f"end effector (x, z) = ({x:.3f}, {z:.3f}) m"


class LiveScene:
    """The arm's ``ArmScene`` on a running meshcat server.

    ``url`` is where the server shows the viewer, ``cell()`` the viewer for a notebook cell,
    ``joint_sliders()`` a slider per joint, ``play(episode)`` streams an Episode at its own
    timing, ``throw_controls(run_throw)`` is the classroom demo's panel playing each throw
    here.  ``close()`` (or leaving a ``with`` block) stops the server."""

    def __init__(self, arm: ArmModel | None = None, camera: str = "side") -> None:
        self.arm = arm if arm is not None else load_arm()
        self.vis = start_server()
        self.closed = False
        try:
            self.scene = ArmScene(self.arm, self.vis, camera=camera)
            self.scene.set_ball(HIDDEN)  # no ball until an episode throws one
        except BaseException:
            self.close()
            raise

    # -------------------------------------------------------------- the server
    @property
    def url(self) -> str:
        """The viewer's address on the server (a local port)."""
        return self.vis.url()

    def cell(self, height: int = 420) -> Any:
        """The live viewer for a notebook cell: an iframe to the server's URL (as meshcat's
        ``Visualizer.jupyter_cell``), which follows every change while the server runs."""
        from IPython.display import HTML

        return HTML(
            f'<div style="height: {height}px; width: 100%; overflow-x: auto; overflow-y: hidden; resize: both">'
            f'<iframe src="{self.url}" style="width: 100%; height: 100%; border: none"></iframe></div>'
        )

    def close(self) -> None:
        """Stop the meshcat server; the viewer in the page stops following.  Idempotent."""
        if not self.closed:
            self.closed = True
            stop_server(self.vis)

    def __enter__(self) -> LiveScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -------------------------------------------------------------- posing by hand
    def joint_sliders(self, q: Sequence[float] = START_POSE) -> Any:
        """One slider per joint over its limits (``ArmModel.q_lower``, ``q_upper``), starting
        at ``q``, and the end effector's (x, z) below them.  Every move of a slider poses
        the live arm at once: q -> link frames (the URDF's chain) -> the server."""
        import ipywidgets as widgets

        sliders = [
            widgets.FloatSlider(
                value=float(value),
                min=float(lo),
                max=float(hi),
                step=SLIDER_STEP,
                description=f"{name} q{i} ({JOINT_UNITS[name]})",
                continuous_update=True,
                readout_format=".2f",
                style={"description_width": "9em"},
                layout=widgets.Layout(width="32em"),
            )
            for i, (name, value, lo, hi) in enumerate(
                zip(JOINT_NAMES, q, self.arm.q_lower, self.arm.q_upper, strict=True)
            )
        ]
        readout = widgets.Label()

        def pose(_: object = None) -> None:
            q_now = np.array([s.value for s in sliders])
            self.scene.set_arm(q_now)
            readout.value = end_effector_text(self.arm, q_now)

        for slider in sliders:
            slider.observe(pose, names="value")
        pose()
        return widgets.VBox([*sliders, readout])

    # -------------------------------------------------------------- an Episode, as it ran
    def show_frame(self, q: np.ndarray, ball: np.ndarray, prediction: np.ndarray) -> None:
        """One moment of an episode: the arm at q, the ball at ``ball``, the predicted crossing."""
        self.scene.set_arm(q)
        self.scene.set_ball(ball)
        self.scene.set_prediction(prediction)

    def play(
        self,
        episode: Any,
        speed: float = 1.0,
        fps: int = ANIMATION_FPS,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        """Stream an Episode to the viewer at its own timing: frame k (``episode_frames``,
        simulation time t_k) is shown at wall-clock time t_k / speed after the start, so
        ``speed=2`` plays twice as fast and ``speed=math.inf`` shows every frame without
        waiting.  The arm stays at the last frame."""
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        frames = episode_frames(episode, fps)
        start = clock()
        for t, q, ball, prediction in zip(frames.t, frames.q, frames.ball, frames.prediction, strict=True):
            wait = (t / speed if math.isfinite(speed) else 0.0) - (clock() - start)
            if wait > 0:
                sleep(wait)
            self.show_frame(q, ball, prediction)

    def throw_controls(
        self,
        run_throw: EpisodeRunner,
        initial: tuple[Sequence[float], Sequence[float]] = (DEMO_P0, DEMO_V0),
        speed: float = 1.0,
    ) -> Any:
        """The classroom demo's panel (``panel.throw_panel``): pressing Throw runs
        ``run_throw(p0, v0, seed)``, which returns an Episode, and plays it here."""

        def throw(p0: np.ndarray, v0: np.ndarray, seed: int) -> None:
            self.play(run_throw(p0, v0, seed), speed=speed)

        return throw_panel(throw, initial)
