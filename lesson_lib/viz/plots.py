"""The matplotlib figures the notebooks share.  Each function draws one picture on axes it
is given (or makes its own figure) and returns what it drew on, so a notebook cell stays
one line of plotting."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from lesson_lib.core.robot import JOINT_NAMES, ArmModel

if TYPE_CHECKING:
    from lesson_lib.loop.episode import EpisodeRecord

JOINT_UNITS = ("m", "rad", "rad")


def _axes(ax: Any = None, figsize: tuple[float, float] = (6, 4)) -> Any:
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=figsize)
    return ax


def draw_arm(
    ax: Any, arm: ArmModel, q: np.ndarray, colour: str = "tab:orange", alpha: float = 1.0, label: str | None = None
) -> Any:
    """The arm at q in the XZ plane: rails, carriage, upper arm, forearm, end effector."""
    q = np.asarray(q, dtype=float)
    shoulder, elbow, ee = arm.shoulder_position(q), arm.elbow_position(q), arm.fk(q)
    xs = [shoulder[0], elbow[0], ee[0]]
    zs = [shoulder[1], elbow[1], ee[1]]
    ax.plot(xs, zs, "-", color=colour, lw=3, alpha=alpha, solid_capstyle="round", label=label)
    ax.plot(*shoulder, "s", color="tab:blue", ms=7, alpha=alpha)
    ax.plot(*elbow, "o", color="k", ms=4, alpha=alpha)
    ax.plot(*ee, "o", color="tab:red", ms=6, alpha=alpha)
    return ax


def draw_rails(ax: Any, arm: ArmModel) -> Any:
    lo, hi = arm.x_base + arm.q_lower[0], arm.x_base + arm.q_upper[0]
    ax.plot([lo, hi], [arm.z_base, arm.z_base], "-", color="0.5", lw=5, alpha=0.6, zorder=0)
    return ax


def plot_workspace(arm: ArmModel, n: int = 20000, seed: int = 0, ax: Any = None, q_slider: float | None = None) -> Any:
    """End-effector points for joint vectors drawn uniformly inside the limits; with
    ``q_slider`` the points reachable with the slider fixed there are drawn on top."""
    ax = _axes(ax, (7, 4))
    rng = np.random.default_rng(seed)
    pts = arm.sample_workspace(n, rng)
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1, color="tab:blue", alpha=0.25, label="any slider position")
    if q_slider is not None:
        q = rng.uniform(arm.q_lower, arm.q_upper, size=(n // 4, 3))
        q[:, 0] = q_slider
        fixed = arm.fk(q)
        ax.plot(
            fixed[:, 0],
            fixed[:, 1],
            ".",
            ms=1,
            color="tab:orange",
            alpha=0.5,
            label=f"slider at q0 = {q_slider:+.2f} m",
        )
    draw_rails(ax, arm)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world z (m)")
    ax.legend(loc="upper right", markerscale=8, fontsize=8)
    return ax


def plot_plan_against_limits(result: Any, arm: ArmModel, title: str = "") -> Any:
    """q, qdot and u of a plan for each joint, against the arm's limits (dashed)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 3, figsize=(10, 6.5), sharex=True)
    t_nodes = result.node_times
    rows = [
        ("q", result.X[:, :3], arm.q_lower, arm.q_upper),
        ("qdot", result.X[:, 3:], -arm.qdot_max, arm.qdot_max),
        ("u = qddot", result.U, -arm.qddot_max, arm.qddot_max),
    ]
    for r, (name, values, lo, hi) in enumerate(rows):
        for j in range(3):
            ax = axes[r, j]
            if r < 2:
                ax.plot(t_nodes, values[:, j], ".-", color="tab:blue")
            else:
                ax.step(t_nodes, np.append(values[:, j], values[-1, j]), where="post", color="tab:blue")
            for bound in (lo[j], hi[j]):
                ax.axhline(bound, ls="--", color="tab:red", lw=1)
            if r == 0:
                units = "m, m/s, m/s²" if j == 0 else "rad, rad/s, rad/s²"
                ax.set_title(f"{JOINT_NAMES[j]} ({units})")
            if j == 0:
                ax.set_ylabel(name)
            if r == 2:
                ax.set_xlabel("time into the plan (s)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_episode(episode: Any, arm: ArmModel) -> Any:
    """One episode over time: the joints (with the re-solve instants), and the end
    effector's and the ball's x and z, with the true crossing marked."""
    import matplotlib.pyplot as plt

    a = episode.arrays()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for j in range(3):
        axes[0].plot(a["t"], a["q"][:, j], label=f"{JOINT_NAMES[j]} ({JOINT_UNITS[j]})")
    for s in episode.solves:
        axes[0].axvline(s.t, color="0.85", lw=0.8, zorder=0)
    if episode.frozen_at is not None:
        axes[0].axvline(episode.frozen_at, color="k", ls=":", label="solver frozen")
    axes[0].set_xlabel("t (s)")
    axes[0].set_title("joints (grey lines: MPC re-solves)")
    axes[0].legend(fontsize=8)
    for k, name, style in ((0, "x", "-"), (2, "z", "--")):
        axes[1].plot(a["t"], a["ball"][:, k], style, color="tab:green", label=f"ball {name}")
        axes[1].plot(a["t"], a["ee"][:, k], style, color="tab:red", label=f"end effector {name}")
    if episode.crossing is not None:
        axes[1].axvline(episode.crossing.t, color="k", ls=":", label="true crossing")
    axes[1].set_xlabel("t (s)")
    axes[1].set_ylabel("m")
    axes[1].set_title("end effector and ball")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


OUTCOME_REASON_COLOURS = {
    "intercepted": "tab:green",
    "missed": "tab:red",
    "abandoned": "tab:purple",
    "skipped:below_ground": "0.6",
    "skipped:out_of_reach": "tab:blue",
    "skipped:not_in_time": "tab:orange",
    "skipped:too_soon": "tab:brown",
    "skipped:no_crossing": "tab:pink",
    "skipped:crossing_uncertain": "tab:olive",
    "skipped:vy_uncertain": "tab:cyan",
    "skipped:beyond_horizon": "tab:gray",
    "skipped:estimation_failed": "darkred",
    "error": "black",
    "other": "magenta",
}


def _category(record: EpisodeRecord) -> str:
    """The colour key of a record: its outcome (skips by reason); "other" if none fits, so
    that no throw is left out of a figure."""
    key = f"skipped:{record.reason}" if record.outcome == "skipped" else record.outcome
    return key if key in OUTCOME_REASON_COLOURS else "other"


def plot_success_map(records: Sequence[EpisodeRecord], ax: Any = None, horizontal: str = "x") -> Any:
    """Each throw at its true crossing height z against its crossing x (``horizontal="x"``)
    or its crossing time T_cross (``"t"``), coloured by outcome (skips by their reason)."""
    ax = _axes(ax, (7, 4.5))
    for category, colour in OUTCOME_REASON_COLOURS.items():
        rows = [r for r in records if _category(r) == category and r.ball_at_crossing is not None]
        if rows:
            h = [r.ball_at_crossing[0] if horizontal == "x" else r.t_cross_true for r in rows]
            ax.scatter(
                h, [r.ball_at_crossing[2] for r in rows], c=colour, s=18, label=f"{category} ({len(rows)})", alpha=0.8
            )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylim(bottom=max(ax.get_ylim()[0], -3.0))  # the simulator has no floor: far-below crossings are clipped
    ax.set_xlabel("true crossing x (m)" if horizontal == "x" else "true T_cross (s)")
    ax.set_ylabel("true crossing z (m)")
    ax.legend(fontsize=8)
    return ax


def plot_solve_times(records: Sequence[EpisodeRecord], ax: Any = None, bins: int = 40) -> Any:
    """Histogram of every solve's time, on a log axis, against the 50 ms of one 20 Hz cycle."""
    ax = _axes(ax, (6, 3.5))
    ms = np.array([t for r in records for t in r.solve_ms])
    edges = np.logspace(np.log10(max(ms.min(), 1e-3)), np.log10(max(ms.max(), 60.0)), bins)
    ax.hist(ms, bins=edges, color="tab:blue")
    ax.set_xscale("log")
    ax.axvline(np.median(ms), color="k", ls="--", label=f"median {np.median(ms):.2f} ms")
    ax.axvline(50.0, color="tab:red", ls=":", label="one 20 Hz cycle (50 ms)")
    ax.set_xlabel("MPC solve time (ms, log scale)")
    ax.set_ylabel("solves")
    ax.legend()
    return ax
