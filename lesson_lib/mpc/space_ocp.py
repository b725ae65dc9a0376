"""The 7-DOF meeting OCP, transcribed once.  Lesson 12.

Direct multiple shooting on N intervals of dt = T / N, as for the planar arm (``mpc.ocp``),
with n joints: the states x_k = [q_k; qdot_k] (2n) at the nodes and the accelerations u_k (n)
on the intervals, ordered stage by stage, w = [x_0, u_0, x_1, u_1, ..., x_N].

    minimise    sum_k dt sum_i (u_ki / a_i)^2  +  w_v sum_i (qdot_Ni / v_i)^2
                + w_m |J(q_N) qdot_N - alpha v_ball(T)|^2                 (velocity matching)
                + w_u |a_cup(q_stop) - e_z|^2                  (the cup upright when stopped)
    subject to  x_0 = measured state,  x_{k+1} = f(x_k, u_k, dt)   (double integrators)
                z_cup(q_k) >= cup_min_height,  z_l(q_k) >= link_min_height,
                z_c(q_k) >= cup_back_min_height                      k = 1 .. N
                p_cup(q_N) = p_meet                                (the cup's opening on the ball)
                a_cup(q_N) . d >= cos(cone half angle)             (its axis facing the ball)
                |qdot_Ni| <= a_i s_b                               (braking in s_b is within a_i)
                q_stop = q_N + qdot_N s_b / 2 inside the joint box, z_cup(q_stop) and
                z_l(q_stop) above their heights                     (the braking's end)
                q, qdot, u inside their boxes at every node but x_0,

with p_cup and a_cup the position and +z axis of the cup's opening from the chain's pose
T(q) (``core.chain``: a product of the joints' transforms), J(q) = dp_cup/dq so that J(q)
qdot is the cup's velocity, z_l the heights of the elbow, wrist and flange origins
(``LINK_HEIGHT_LINKS``), z_c those of the corners of the cup's back plate
(``CUP_BACK_CORNERS``), a_i and v_i each joint's acceleration and velocity limits, and d =
-v_ball(T) / |v_ball(T)| the ball's incoming direction.

Velocity matching: the cup meets the ball moving with alpha of its velocity, so the ball
hits the cup at (1 - alpha) |v_ball| instead of |v_ball|.  Braking: after T every joint
decelerates uniformly to rest in s_b, qdot(T + s) = qdot_N (1 - s / s_b), the joints
stopping together on the straight line from q_N to q_stop in joint space (the cup goes on
along the direction it met the ball with, bending only as J(q) does); the OCP keeps that
line's ends within the limits, so the meeting plan carries its own stop
(``control.space_follow.braking_reference`` plays it).  Once stopped, the ball lies on the
cup's back plate, which is tilted as the axis a_cup(q_stop) is: on a tilted plate it rolls
(Bullet's rolling friction is tiny), so the cost also asks the stopped cup to be upright,
|a - e_z|^2 = 2 (1 - a_z) for a unit axis a.

The constraints are listed stage by stage too (each node's heights after the gap that leads
to it, the terminal ones last), which is the order a structure-exploiting solver (fatrop)
reads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from lesson_lib.core.dynamics import double_integrator_step
from lesson_lib.core.panda import CUP_DEPTH
from lesson_lib.mpc.space_config import JointBoxes, SpaceMPCConfig


@dataclass(frozen=True)
class MeetingOCP:
    """One transcription: decision vector ``w``, cost ``f`` (``effort`` its effort part),
    constraints ``g`` with bounds ``lbg <= g <= ubg`` and ``lbw <= w <= ubw``.
    ``terminal_rows`` index the three rows p_cup(q_N) - p_meet in g; ``gap_starts`` the
    first row of each of the N gaps x_{k+1} - f(x_k, u_k), ``stage_rows`` how many rows
    constrain stage k alone (N + 1 counts; they follow gap k, the last stage's the last gap
    and stage N-1's: the layout a structure-exploiting QP solver reads, ``space_rti``)."""

    w: ca.MX
    f: ca.MX
    effort: ca.MX
    g: ca.MX
    lbg: np.ndarray
    ubg: np.ndarray
    lbw: np.ndarray
    ubw: np.ndarray
    terminal_rows: np.ndarray
    gap_starts: np.ndarray
    stage_rows: tuple[int, ...]
    residuals: tuple[tuple[float, ca.MX], ...] = ()  # (w, r): f holds w |r|^2 for each (Gauss-Newton: 2 w J_r' J_r)


def stage_variables(n: int, N: int) -> tuple[list[ca.MX], list[ca.MX]]:
    """Symbols X = [x_0 .. x_N] (2n each) and U = [u_0 .. u_{N-1}] (n each)."""
    return [ca.MX.sym(f"x{k}", 2 * n) for k in range(N + 1)], [ca.MX.sym(f"u{k}", n) for k in range(N)]


def decision_vector(X: list[ca.MX], U: list[ca.MX]) -> ca.MX:
    """w = [x_0, u_0, x_1, u_1, ..., x_N]."""
    return ca.vertcat(*[v for k in range(len(U)) for v in (X[k], U[k])], X[-1])


def cup_position_and_axis(pose: ca.Function, q: Any) -> tuple[Any, Any]:
    """p_cup(q) = T(q)[:3, 3] and a_cup(q) = T(q)[:3, 2] (the opening's +z axis)."""
    T = pose(q)
    return T[:3, 3], T[:3, 2]


#: the links whose origins the OCP keeps above ``link_min_height_m``: the elbow, the wrist
#: (panda_link5's and panda_link6's origins coincide), panda_link7's (0.088 m along link6's
#: housing, which reaches 0.136 m that way: with only link6's origin kept at 0.6 m the housing
#: touched the table at the braking's end) and the flange with the cup's back plate
LINK_HEIGHT_LINKS = ("panda_link4", "panda_link6", "panda_link7", "panda_link8")


#: the corners of the cup's back plate in the frame of its opening (m): 0.12 m either side of
#: the axis (the plate is 0.24 m square, urdf/panda_cup.urdf), CUP_DEPTH behind the opening
CUP_BACK_CORNERS = tuple((sx * 0.12, sy * 0.12, -CUP_DEPTH) for sx in (-1, 1) for sy in (-1, 1))


def cup_corner_heights(pose: ca.Function, q: Any) -> Any:
    """The world heights of the cup's back-plate corners, z of T(q) (c; 1) for each c."""
    T = pose(q)
    return ca.vertcat(*[T[2, 3] + ca.mtimes(T[2, :3], ca.DM(c)) for c in CUP_BACK_CORNERS])


def clearance_function(
    pose: ca.Function, n: int, link_heights: ca.Function | None, config: SpaceMPCConfig
) -> tuple[ca.Function, np.ndarray]:
    """q -> [z_cup, the back plate's corners' z, the links' z] as one function (one product of
    transforms a node, not one a kind of height), and each row's least height."""
    q = ca.SX.sym("q", n)
    rows = [pose(q)[2, 3], cup_corner_heights(pose, q)]
    least = [config.cup_min_height_m] + [config.cup_back_min_height_m] * len(CUP_BACK_CORNERS)
    if link_heights is not None:
        rows.append(link_heights(q))
        least += [config.link_min_height_m] * link_heights.numel_out()
    return ca.Function("heights", [q], [ca.vertcat(*rows)]), np.array(least)


def link_height_function(chain: Any, links: tuple[str, ...] = LINK_HEIGHT_LINKS) -> ca.Function | None:
    """q -> the world heights z of the origins of ``links`` along a ``core.chain`` chain (the
    chain's own partial products of the joints' transforms, ``casadi_link_origins``, row z);
    None when the chain passes through none of them (another arm: only the cup is kept up)."""
    present = tuple(link for link in getattr(chain, "links", ()) if link in links)
    if not present:
        return None
    q = ca.SX.sym("q", chain.dof)
    return ca.Function("link_heights", [q], [chain.casadi_link_origins(present)(q)[2, :].T])


def cup_velocity_function(pose: ca.Function, n: int) -> ca.Function:
    """(q, qdot) -> J(q) qdot, the velocity of the cup's opening (J = dp_cup/dq)."""
    q, qdot = ca.SX.sym("q", n), ca.SX.sym("qdot", n)
    return ca.Function("cup_velocity", [q, qdot], [ca.jtimes(pose(q)[:3, 3], q, qdot)])


def stop_pose(x_N: Any, n: int, brake_s: float) -> Any:
    """q_stop = q_N + qdot_N s_b / 2: where uniform braking from qdot_N to rest in s_b ends."""
    return x_N[:n] + 0.5 * brake_s * x_N[n:]


def effort(U: list[ca.MX], boxes: JointBoxes, dt: Any) -> Any:
    """sum_k dt sum_i (u_ki / a_i)^2: each joint's acceleration as a fraction of its limit."""
    scale = ca.DM(1.0 / boxes.qddot_max)
    return sum(dt * ca.sumsqr(u * scale) for u in U)


def terminal_velocity_cost(x_N: Any, boxes: JointBoxes, weight: float) -> Any:
    """w_v sum_i (qdot_Ni / v_i)^2."""
    n = boxes.dof
    return weight * ca.sumsqr(x_N[n:] * ca.DM(1.0 / boxes.qdot_max))


def meeting_ocp(
    pose: ca.Function,
    boxes: JointBoxes,
    config: SpaceMPCConfig,
    x0: Any,
    p_meet: Any,
    direction: Any,
    T: Any,
    extra_cost: Any = 0,
    v_ball: Any = None,
    link_heights: ca.Function | None = None,
) -> tuple[MeetingOCP, list[ca.MX], list[ca.MX]]:
    """The OCP of the module's docstring for data (x0, p_meet, direction, T, v_ball), symbols
    or numbers (T a decision variable for the free-time OCP, which appends it to w); without
    ``v_ball`` no velocity matching (the cup is only asked to arrive slowing down), without
    ``link_heights`` (``link_height_function``) only the cup is kept above the table.  Returns
    the transcription and the stage symbols X, U."""
    n, N = boxes.dof, config.N
    X, U = stage_variables(n, N)
    dt = T / N
    g: list = []
    lbg: list = []
    ubg: list = []
    gap_starts: list[int] = []

    def constrain(expr: Any, lower: Any, upper: Any) -> None:
        rows = expr.numel()
        g.append(expr)
        lbg.append(np.broadcast_to(np.asarray(lower, dtype=float), (rows,)).copy())
        ubg.append(np.broadcast_to(np.asarray(upper, dtype=float), (rows,)).copy())

    heights_of, least = clearance_function(pose, n, link_heights, config)

    def clear_of_table(q: ca.MX) -> None:
        constrain(heights_of(q), least, np.inf)

    for k in range(N):  # [gap_0, stage 0's constraints, gap_1, stage 1's, ...], as fatrop reads them
        q_next, qdot_next = double_integrator_step(X[k][:n], X[k][n:], U[k], dt)
        gap_starts.append(sum(len(b) for b in lbg))
        constrain(X[k + 1] - ca.vertcat(q_next, qdot_next), np.zeros(2 * n), np.zeros(2 * n))
        if k == 0:
            constrain(X[0] - x0, np.zeros(2 * n), np.zeros(2 * n))
        else:
            clear_of_table(X[k][:n])
    clear_of_table(X[N][:n])
    heights = least.size
    p_cup, axis = cup_position_and_axis(pose, X[-1][:n])
    n_rows = sum(len(b) for b in lbg)
    constrain(p_cup - p_meet, np.zeros(3), np.zeros(3))
    constrain(ca.dot(axis, direction), config.cone_cos, np.inf)
    q_stop = stop_pose(X[-1], n, config.brake_s)  # the braking's end, inside the box and above the table
    constrain(q_stop, boxes.q_min, boxes.q_max)
    clear_of_table(q_stop)
    # x_0 fixed; the heights; the heights, the cup on p, the cone, the stop's joints and heights
    stage_rows = (2 * n, *[heights] * (N - 1), heights + 3 + 1 + n + heights)
    e = effort(U, boxes, dt)
    f = e + terminal_velocity_cost(X[-1], boxes, config.terminal_velocity_weight) + extra_cost
    residuals = [(config.upright_weight, cup_position_and_axis(pose, q_stop)[1] - ca.DM([0.0, 0.0, 1.0]))]
    if v_ball is not None:
        velocity = cup_velocity_function(pose, n)(X[-1][:n], X[-1][n:])
        residuals.append((config.match_weight, velocity - config.match_fraction * v_ball))
    f = f + sum(weight * ca.sumsqr(r) for weight, r in residuals)
    lbw, ubw = node_bounds(boxes, N, config.brake_s)
    ocp = MeetingOCP(
        decision_vector(X, U),
        f,
        e,
        ca.vertcat(*g),
        np.concatenate([np.asarray(b, dtype=float) for b in lbg]),
        np.concatenate([np.asarray(b, dtype=float) for b in ubg]),
        lbw,
        ubw,
        np.arange(n_rows, n_rows + 3),
        np.array(gap_starts),
        stage_rows,
        tuple(residuals),
    )
    return ocp, X, U


def node_bounds(boxes: JointBoxes, N: int, brake_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Box limits on w: q, qdot and u inside their limits at every node, none on x_0 (the
    initial constraint fixes it to the measured state, which may sit just outside a limit);
    with ``brake_s``, x_N's velocities also within a_i s_b (uniform braking to rest in s_b)."""
    x_lo = np.concatenate([boxes.q_min, -boxes.qdot_max])
    x_hi = np.concatenate([boxes.q_max, boxes.qdot_max])
    free = np.full(2 * boxes.dof, np.inf)
    a = boxes.qddot_max
    v_N = boxes.qdot_max if brake_s is None else np.minimum(boxes.qdot_max, a * brake_s)
    lo = [np.concatenate([-free, -a])] + [np.concatenate([x_lo, -a])] * (N - 1) + [np.concatenate([boxes.q_min, -v_N])]
    hi = [np.concatenate([free, a])] + [np.concatenate([x_hi, a])] * (N - 1) + [np.concatenate([boxes.q_max, v_N])]
    return np.concatenate(lo), np.concatenate(hi)


def pack(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Stage-wise decision vector [x_0, u_0, x_1, u_1, ..., x_N] from X (N+1, 2n), U (N, n)."""
    return np.concatenate([np.hstack([X[:-1], U]).ravel(), X[-1]])


def unpack(w: np.ndarray, n: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    """X (N+1, 2n) and U (N, n) from the stage-wise decision vector."""
    w = np.asarray(w, dtype=float).reshape(-1)
    body = w[: N * 3 * n].reshape(N, 3 * n)
    return np.vstack([body[:, : 2 * n], w[N * 3 * n :][None, :]]), body[:, 2 * n :].copy()


def held_still_guess(x0: np.ndarray, q_goal: np.ndarray | None, T: float, N: int) -> np.ndarray:
    """A cold start: the joints at constant speed from x0's q to q_goal in T (held still
    without a usable q_goal), zero accelerations."""
    n = x0.size // 2
    q_start = x0[:n]
    if q_goal is None or not np.all(np.isfinite(q_goal)):
        q_goal = q_start
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    X = np.hstack([q_start + s * (q_goal - q_start), np.repeat(((q_goal - q_start) / T)[None, :], N + 1, axis=0)])
    X[0] = x0
    return pack(X, np.zeros((N, n)))
