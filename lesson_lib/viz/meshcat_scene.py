"""The arm and the ball in meshcat, and an Episode animated at its true timing.

The scene is built from the arm's URDF (``core.urdf.read_urdf``: link frames, visual boxes
and spheres, colours), posed through the URDF's joint chain, so nothing about the arm is
restated here.  No meshcat server is needed: the scene is kept by a ``StaticWindow``
(``static_page``) and written as one self-contained page (three.js inlined).

meshcat-python 0.3.2 packs data with msgpack: positions and matrices must be float64
(float32 and integer arrays fail to pack), so every array is converted with ``_f64``.
"""

from __future__ import annotations

import html as html_lib
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated ioloop module
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
from meshcat.animation import Animation

from lesson_lib.core.robot import BALL_URDF, CATCHER_URDF, JOINT_NAMES, ArmModel, load_arm, urdf_path
from lesson_lib.core.scenarios import START_POSE
from lesson_lib.core.urdf import LinkVisual, URDFModel, read_urdf
from lesson_lib.viz.static_page import static_visualizer

ANIMATION_FPS = 60
HIDDEN = np.array([0.0, 0.0, -100.0])  # where objects wait while they are not shown
PREDICTION_RGB = (0.15, 0.35, 0.95)
PLAN_RGB = (0.55, 0.2, 0.75)


def _f64(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _rgb_int(rgba: Sequence[float]) -> int:
    r, gr, b = (int(round(255 * float(c))) for c in rgba[:3])
    return (r << 16) | (gr << 8) | b


# ------------------------------------------------------------------ posing the URDF's links
def link_frames(urdf: URDFModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """World 4x4 pose of every link of ``urdf`` for the joint vector q (slider, shoulder,
    elbow): T_child = T_parent @ origin @ motion, the motion a translation along the joint's
    axis (prismatic) or a rotation about it (revolute, continuous); fixed joints do not move."""
    values = dict(zip(JOINT_NAMES, np.asarray(q, dtype=float), strict=False))
    frames = {urdf.root: np.eye(4)}
    for joint in urdf.joints:
        motion = np.eye(4)
        if joint.kind == "prismatic":
            motion = tf.translation_matrix(values[joint.name] * joint.axis)
        elif joint.kind in ("revolute", "continuous"):
            motion = tf.rotation_matrix(values[joint.name], joint.axis)
        frames[joint.child] = frames[joint.parent] @ joint.origin @ motion
    return frames


def ball_visual() -> LinkVisual:
    """The ball's sphere and colour, from its URDF."""
    return next(v for items in read_urdf(urdf_path(BALL_URDF)).visuals.values() for v in items)


# ------------------------------------------------------------------ the scene
CAMERA_FOV_DEG = 75.0  # meshcat's default perspective camera (vertical field of view)


def camera_pose(arm: ArmModel, view: str = "side") -> tuple[np.ndarray, np.ndarray]:
    """World points the camera looks at and sits at: from the side the arm faces away from
    the thrower ("side": in front of the plane, to the right and a little above), or square
    on to the plane ("front")."""
    target = np.array([0.4, arm.y_plane, 1.0])
    offsets = {"side": np.array([1.4, -3.7, 1.1]), "front": np.array([0.0, -3.6, 0.5])}
    if view not in offsets:
        raise ValueError(f"unknown camera view {view!r}; choose one of {sorted(offsets)}")
    return target, target + offsets[view]


def _geometry(visual: LinkVisual) -> Any:
    if visual.kind == "box":
        return g.Box(list(map(float, visual.size)))
    return g.Sphere(float(visual.size[0]))


def _material(rgba: Sequence[float], opacity: float | None = None) -> g.MeshLambertMaterial:
    opacity = float(rgba[3]) if opacity is None else opacity
    return g.MeshLambertMaterial(color=_rgb_int(rgba), opacity=opacity, transparent=opacity < 1.0)


def ground_grid(half_width: float = 5.0, spacing: float = 0.5) -> g.LineSegments:
    """Grid lines on the ground z = 0, ``spacing`` apart, over [-half_width, half_width]^2."""
    ticks = np.arange(-half_width, half_width + 1e-9, spacing)
    segments = []
    for c in ticks:
        segments += [[c, -half_width, 0.0], [c, half_width, 0.0], [-half_width, c, 0.0], [half_width, c, 0.0]]
    return g.LineSegments(g.PointsGeometry(_f64(segments).T.copy()), g.LineBasicMaterial(color=0x9AA0A6, linewidth=1.0))


class ArmScene:
    """The arm (from its URDF), the ball, the arm's plane and markers, in one meshcat
    visualiser.  ``set_arm(q)`` and ``set_ball(p)`` pose them; ``animate(episode)``
    records an Episode as a meshcat animation; ``html()`` gives the page."""

    def __init__(self, arm: ArmModel | None = None, vis: meshcat.Visualizer | None = None, camera: str = "side"):
        self.arm = arm if arm is not None else load_arm()
        self.urdf = read_urdf(self.arm.urdf)
        self.vis = vis if vis is not None else static_visualizer()
        self.ball_look = ball_visual()
        self._build()
        self.set_camera(camera)

    # -------------------------------------------------------------- building
    def _build(self) -> None:
        vis = self.vis
        for link, visuals in self.urdf.visuals.items():
            for i, visual in enumerate(visuals):
                node = vis["arm"][link][f"visual{i}"]
                node.set_object(_geometry(visual), _material(visual.rgba))
                node.set_transform(_f64(visual.origin))
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["ground"].set_object(ground_grid())
        vis["ball"].set_object(_geometry(self.ball_look), _material(self.ball_look.rgba))
        vis["prediction"].set_object(g.Sphere(0.06), _material((*PREDICTION_RGB, 1.0), 0.45))
        vis["prediction"].set_transform(tf.translation_matrix(HIDDEN))
        # the arm's plane, faint, so that the crossing can be seen
        reach = self.arm.l1 + self.arm.l2
        x_lo = self.arm.x_base + self.arm.q_lower[0] - reach
        x_hi = self.arm.x_base + self.arm.q_upper[0] + reach
        plane = vis["arm_plane"]
        plane.set_object(
            g.Box([x_hi - x_lo, 0.002, reach + self.arm.z_base + 0.5]),
            g.MeshLambertMaterial(color=0x8899AA, opacity=0.12, transparent=True),
        )
        plane.set_transform(
            tf.translation_matrix([(x_lo + x_hi) / 2, self.arm.y_plane, (reach + self.arm.z_base + 0.5) / 2])
        )
        self.set_arm(np.array(START_POSE))

    def set_camera(self, view: str = "side") -> None:
        """Look at the arm's plane from the thrower's side and a little above ("side"),
        or square on to the plane ("front").

        meshcat's camera always looks at the origin of its scene, so the scene (everything
        under /meshcat) is shifted by -target and the camera placed at eye - target.  The
        camera sits in a Y-up frame turned into the Z-up world: a world offset (x, y, z)
        is (x, z, -y) there."""
        target, eye = camera_pose(self.arm, view)
        self.vis.set_transform(tf.translation_matrix(_f64(-target)))
        dx, dy, dz = eye - target
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [float(dx), float(dz), float(-dy)])

    # -------------------------------------------------------------- posing
    def link_frames(self, q: np.ndarray) -> dict[str, np.ndarray]:
        return link_frames(self.urdf, q)

    def set_arm(self, q: np.ndarray) -> None:
        for link, frame in self.link_frames(q).items():
            self.vis["arm"][link].set_transform(_f64(frame))

    def set_ball(self, p: np.ndarray) -> None:
        self.vis["ball"].set_transform(tf.translation_matrix(_f64(p)))

    def set_prediction(self, point: np.ndarray | None) -> None:
        self.vis["prediction"].set_transform(tf.translation_matrix(HIDDEN if point is None else _f64(point)))

    def add_path(self, name: str, points: np.ndarray, rgb: Sequence[float], width: float = 2.0) -> None:
        """A polyline through points (n, 3), for the ball's path or a plan."""
        pts = _f64(points).T.copy()
        self.vis["paths"][name].set_object(
            g.Line(g.PointsGeometry(pts), g.LineBasicMaterial(color=_rgb_int(rgb), linewidth=width))
        )

    def html(self) -> str:
        return self.vis.static_html()

    # -------------------------------------------------------------- an Episode
    def animate(self, episode: Any, fps: int = ANIMATION_FPS, show_plans: bool = True) -> EpisodeFrames:
        """Record an Episode as an animation that plays at the episode's own timing: frame
        k shows simulation time k / fps.  The arm moves by its measured joint values (posed
        through the URDF chain), the ball by the simulator's positions, the blue sphere is
        the crossing predicted at that time, and the purple line the end-effector path of
        the plan being followed.  The static pose (seen before playing) is the true crossing."""
        frames = episode_frames(episode, fps)
        anim = Animation(default_framerate=fps)
        for k, (q, p, pred) in enumerate(zip(frames.q, frames.ball, frames.prediction, strict=False)):
            with anim.at_frame(self.vis, k) as frame:
                for link, pose in self.link_frames(q).items():
                    frame["arm"][link].set_transform(_f64(pose))
                frame["ball"].set_transform(tf.translation_matrix(_f64(p)))
                frame["prediction"].set_transform(tf.translation_matrix(_f64(pred)))
        self.add_path("ball", np.asarray(episode.ball), self.ball_look.rgba[:3], 1.0)
        if show_plans:
            self._animate_plans(episode, frames, anim)
        self.vis.set_animation(anim, play=True, repetitions=1)
        # the still picture (before and without playing): the moment of the true crossing
        if episode.crossing is not None:
            self.set_arm(episode.crossing.q)
            self.set_ball(episode.crossing.ball)
        else:
            self.set_arm(frames.q[-1])
            self.set_ball(frames.ball[-1])
        self.set_prediction(frames.prediction[-1])
        return frames

    def _animate_plans(self, episode: Any, frames: EpisodeFrames, anim: Animation) -> None:
        """One line per plan; a plan is in place while it is the one being followed and
        parked out of sight otherwise (position keys on neighbouring frames, so it jumps)."""
        starts = [t for t, _ in episode.plans] + [math.inf]
        for i, (t0, plan) in enumerate(episode.plans):
            ts = np.linspace(0.0, plan.T, 60)
            ee = self.arm.fk_world(plan.state_at(ts)[:, :3])
            self.add_path(f"plan{i:03d}", ee, PLAN_RGB, 2.0)
            k_on = int(math.ceil(t0 * frames.fps - 1e-9))
            k_off = int(math.ceil(starts[i + 1] * frames.fps - 1e-9)) if i + 1 < len(episode.plans) else None
            keys = [(0, HIDDEN), (max(k_on - 1, 0), HIDDEN), (k_on, np.zeros(3))]
            if k_off is not None:
                keys += [(k_off - 1, np.zeros(3)), (k_off, HIDDEN)]
            keys.append((len(frames.q) - 1, keys[-1][1]))
            seen = set()
            for k, offset in keys:
                if k in seen or k < 0:
                    continue
                seen.add(k)
                with anim.at_frame(self.vis, k) as frame:
                    frame["paths"][f"plan{i:03d}"].set_transform(tf.translation_matrix(_f64(offset)))


@dataclass(frozen=True)
class EpisodeFrames:
    """An Episode resampled at ``fps``: time, joints, ball and current prediction per frame."""

    fps: int
    t: np.ndarray
    q: np.ndarray
    ball: np.ndarray
    prediction: np.ndarray


def episode_frames(episode: Any, fps: int = ANIMATION_FPS) -> EpisodeFrames:
    """Resample the episode's 240 Hz record at fps by linear interpolation in time; the
    prediction shown at frame time t is the latest estimate made at or before t."""
    t = np.asarray(episode.t, dtype=float)
    q, ball = np.asarray(episode.q, dtype=float), np.asarray(episode.ball, dtype=float)
    n = int(math.floor(t[-1] * fps + 1e-9)) + 1
    tf_ = np.arange(n) / fps
    q_f = np.stack([np.interp(tf_, t, q[:, j]) for j in range(3)], axis=-1)
    b_f = np.stack([np.interp(tf_, t, ball[:, j]) for j in range(3)], axis=-1)
    pred = np.repeat(HIDDEN[None, :], n, axis=0)
    for est in episode.estimates:
        pred[tf_ >= est.t - 1e-12] = est.point
    return EpisodeFrames(fps, tf_, q_f, b_f, pred)


# ------------------------------------------------------------------ pages
def episode_arm(episode: Any) -> ArmModel:
    """The arm an Episode ran with: a catching episode's carries its catcher
    (``robot.CATCHER_URDF``; the ball drawn is the one that met it), else the course's arm."""
    catching = bool(getattr(getattr(episode, "config", None), "catching", False))
    return load_arm(urdf_path(CATCHER_URDF) if catching else None)


def episode_html(episode: Any, arm: ArmModel | None = None, camera: str = "side") -> str:
    """The self-contained page (three.js inlined, no server) that plays an Episode (drawn
    on ``arm``, by default ``episode_arm``'s)."""
    scene = ArmScene(arm if arm is not None else episode_arm(episode), camera=camera)
    scene.animate(episode)
    return scene.html()


def write_episode_html(episode: Any, path: Path) -> Path:
    """Write the Episode's animation as one self-contained HTML file; returns its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(episode_html(episode), encoding="utf-8")
    return path


def iframe(page: str, height: int = 420) -> Any:
    """A page shown inside a notebook: an iframe whose ``srcdoc`` holds the whole page, so
    the notebook needs no server and the output names no port or path."""
    from IPython.display import HTML

    with warnings.catch_warnings():  # IPython suggests IFrame, which needs a URL: srcdoc is the point here
        warnings.simplefilter("ignore", UserWarning)
        return HTML(
            f'<iframe srcdoc="{html_lib.escape(page, quote=True)}" '
            f'style="width: 100%; height: {height}px; border: none"></iframe>'
        )


def show_episode(episode: Any, height: int = 420, camera: str = "side") -> Any:
    """The Episode's animation for a notebook cell (replay it from meshcat's controls:
    Animations > play)."""
    return iframe(episode_html(episode, camera=camera), height)


def show_arm(
    q: np.ndarray, arm: ArmModel | None = None, ball: np.ndarray | None = None, height: int = 380, camera: str = "front"
) -> Any:
    """A still scene of the arm at q (and the ball at ``ball``) for a notebook cell."""
    scene = ArmScene(arm, camera=camera)
    scene.set_arm(q)
    scene.set_ball(HIDDEN if ball is None else ball)
    return iframe(scene.html(), height)


def project_to_screen(
    points: np.ndarray, arm: ArmModel, view: str = "side", width: int = 1024, height: int = 768
) -> np.ndarray:
    """Pixel (column, row) of world points (n, 3) in a width x height screenshot of a page
    of this module: a pinhole camera at ``camera_pose`` looking at its target, world z up,
    meshcat's vertical field of view."""
    target, eye = camera_pose(arm, view)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = np.atleast_2d(np.asarray(points, dtype=float)) - eye
    depth = rel @ forward
    f = 0.5 * height / math.tan(math.radians(CAMERA_FOV_DEG) / 2)
    col = width / 2 + f * (rel @ right) / depth
    row = height / 2 - f * (rel @ up) / depth
    return np.stack([col, row], axis=-1)
