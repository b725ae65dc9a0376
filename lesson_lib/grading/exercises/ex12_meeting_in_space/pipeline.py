"""Exercise 12's exploring cells: the student's FK of the Panda against PyBullet's own
(``fk_against_pybullet``), and the student's scan over meeting times on a throw, drawn
(``plot_scan``), on the costs of the Panda's own fixed-time OCP (``panda_scan_case``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [  # what the notebooks call, as grading.NAME
    "fk_against_pybullet",
    "plot_scan",
    "panda_scan_case",
]

SCAN_COLOURS = {
    "feasible": "tab:green",
    "not_in_time": "tab:orange",
    "out_of_reach": "tab:purple",
    "below_table": "tab:brown",
}


def fk_against_pybullet(chain_fk: Callable, n: int = 20, seed: int = 0) -> float:
    """The largest distance (m) between the flange (``panda_link8``) where the student's
    ``chain_fk`` puts it and where PyBullet does, over ``n`` random joint vectors (PyBullet
    poses a joint anywhere it is put, within its limits or not).  PyBullet's frame is read from
    ``getLinkState``'s centre-of-mass pose, which it keeps in double precision (panda_link8's
    centre of mass is its origin); a correct chain agrees to about 1e-15 m."""
    from lesson_lib.core.chain import KinematicChain
    from lesson_lib.grading.exercises.ex12_meeting_in_space.checks import panda_table, panda_urdf
    from lesson_lib.world.sim import pb

    table = panda_table()
    chain = KinematicChain.from_urdf(panda_urdf(), "panda_link8")
    rng = np.random.default_rng(seed)
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(panda_urdf()), useFixedBase=True, physicsClientId=client)
        links = range(pb.getNumJoints(body, physicsClientId=client))
        index = {pb.getJointInfo(body, i, physicsClientId=client)[12].decode(): i for i in links}
        moving = [index[j.child] for j in chain.moving]
        worst = 0.0
        for _ in range(n):
            q = rng.uniform(-2.8, 2.8, chain.dof)
            for i, value in zip(moving, q, strict=True):
                pb.resetJointState(body, i, float(value), physicsClientId=client)
            state = pb.getLinkState(body, index["panda_link8"], computeForwardKinematics=True, physicsClientId=client)
            mine = np.asarray(chain_fk(table, q), dtype=float)[:3, 3]
            worst = max(worst, float(np.linalg.norm(mine - np.array(state[0]))))
    finally:
        pb.disconnect(client)
    return worst


def plot_scan(case: dict[str, Any], T: float | None, reasons: list[str]) -> Any:
    """Each candidate's cost against its time, coloured by the reason the scan gave it (the
    candidates with no cost at the bottom), and the chosen meeting time."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.4))
    costs = np.asarray(case["costs"], dtype=float)
    floor = np.nanmin(costs) * 0.5 if np.isfinite(costs).any() else 1.0
    for reason, colour in SCAN_COLOURS.items():
        pick = [i for i, r in enumerate(reasons) if r == reason]
        if pick:
            shown = np.where(np.isfinite(costs[pick]), costs[pick], floor)
            ax.semilogy(np.asarray(case["candidates"])[pick], shown, "o", color=colour, label=reason)
    if T is not None:
        ax.axvline(T, color="k", lw=0.8)
        ax.text(T, ax.get_ylim()[1], f" T = {T:.3f} s", va="top", fontsize=8)
    ax.set_xlabel("candidate meeting time T (s from now)")
    ax.set_ylabel("the OCP's cost")
    if ax.get_legend_handles_labels()[0]:  # nothing to label while the scan gives no reasons
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def panda_scan_case(index: int = 0, seed: int = 0) -> tuple[dict[str, Any], float]:
    """A case for ``choose_meeting_time`` from the Panda's own scan (lesson 12): throw ``index``
    of ``PANDA_THROWS``, the arm at rest in its start pose at the release; the candidate times
    and the costs J(T) of the fixed-time OCP that ``mpc.space_meeting.choose_meeting`` solved
    (NaN where it found no plan), the shoulder, a reach of the wrist's plus the cup's length
    (the loosest sphere: the library's reach test is the wrist's) and the table's height.
    Returns the case and the meeting time the library's scan chose."""
    from lesson_lib.core.panda import PANDA_THROWS
    from lesson_lib.mpc.space_arm import panda_model
    from lesson_lib.mpc.space_meeting import BallisticFlight, choose_meeting
    from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC

    arm = panda_model()
    mpc = SpaceFixedTimeMPC(arm.chain, arm.boxes)
    throw = PANDA_THROWS.throw(seed, index)
    q0 = np.asarray(arm.q_start, dtype=float)
    choice = choose_meeting(mpc, arm, BallisticFlight(throw.p, throw.v), q0, np.zeros_like(q0), 0.0)
    case = {
        "p0": np.asarray(throw.p, dtype=float),
        "v0": np.asarray(throw.v, dtype=float),
        "candidates": np.array([c.T for c in choice.candidates]),
        "costs": np.array([c.J if np.isfinite(c.J) else np.nan for c in choice.candidates]),
        "shoulder": np.asarray(arm.shoulder, dtype=float),
        "reach": float(arm.wrist_reach + arm.cup_to_wrist),
        "z_min": float(mpc.config.cup_min_height_m),
    }
    return case, float(choice.T)
