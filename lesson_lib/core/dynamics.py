"""The joints' model: each is a double integrator driven by its acceleration.  Lessons 04-05.

State x = [q; qdot], control u = qddot.  Held constant over a step of length dt, u moves a
joint exactly as

    q+    = q + qdot dt + u dt^2 / 2
    qdot+ = qdot + u dt

``rollout`` applies this over a sequence of controls; ``reachable_interval`` asks how far one
joint can get in N such steps under its limits.  The MPC's equality constraints, the plan's
interpolation between nodes, the feasibility check and the exercises' checks all use these
functions, so there is one model of the dynamics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


def double_integrator_step(q: Any, qdot: Any, u: Any, dt: Any) -> tuple[Any, Any]:
    """q+ = q + qdot dt + u dt^2 / 2,  qdot+ = qdot + u dt  (NumPy or CasADi)."""
    return q + qdot * dt + 0.5 * u * dt**2, qdot + u * dt


def rollout(x0: np.ndarray, U: np.ndarray, dt: float) -> np.ndarray:
    """States X (N+1, 6) from x0 = [q; qdot] under controls U (N, 3), each held for dt."""
    x0 = np.asarray(x0, dtype=float).reshape(6)
    U = np.asarray(U, dtype=float)
    X = np.empty((U.shape[0] + 1, 6))
    X[0] = x0
    for k, u in enumerate(U):
        q_next, qdot_next = double_integrator_step(X[k, :3], X[k, 3:], u, dt)
        X[k + 1, :3], X[k + 1, 3:] = q_next, qdot_next
    return X


def reachable_interval(
    q: float, qdot: float, lower: float, upper: float, v_max: float, a_max: float, T: float, N: int
) -> tuple[float, float]:
    """[q^min, q^max] where one joint can be after N steps of T / N from (q, qdot).

    The extremes come from accelerating as hard as the limits allow as early as possible
    (the weight of u_k in q_N falls with k), on the MPC's grid:
    u_k = clip((v_max - v_k) / dt, -a_max, a_max), then clipped to [lower, upper]."""
    dt = T / N

    def furthest(sign: float) -> float:
        p, v = float(q) * sign, float(qdot) * sign
        for _ in range(N):
            u = min(max((v_max - v) / dt, -a_max), a_max)
            p, v = double_integrator_step(p, v, u, dt)
        return p * sign

    hi, lo = furthest(1.0), furthest(-1.0)
    return max(lo, lower), min(hi, upper)


def reachable_box(arm: Any, q: np.ndarray, qdot: np.ndarray, T: float, N: int) -> np.ndarray:
    """Per-joint reachable intervals at time T, shape (3, 2), for an ``ArmModel``: the
    ``reachable_interval`` of each joint (``reachable_boxes`` for one T)."""
    return reachable_boxes(arm, q, qdot, np.array([T]), N)[0]


def reachable_boxes(arm: Any, q: np.ndarray, qdot: np.ndarray, T: np.ndarray, N: int) -> np.ndarray:
    """``reachable_box`` for many horizons T (M,) at once, shape (M, 3, 2): every push (three
    joints, two directions, M horizons) stepped side by side as arrays, with the same
    arithmetic as ``reachable_interval``, so the same numbers."""
    limits = arm.limits
    n = len(limits)
    T = np.asarray(T, dtype=float).reshape(-1)
    if T.shape[0] <= FEW_HORIZONS and bool(np.all(T > 0.0)) and bool(np.all(np.isfinite(T))):
        return _reachable_boxes_in_floats(limits, q, qdot, T, N)
    lanes = (T.shape[0], 2 * n)  # per horizon: joints pushed up, then pushed down
    # every operand as a whole (M, 2n) array: NumPy's loops are fastest without broadcasting
    dt = np.repeat((T / N)[:, None], 2 * n, axis=1)
    sign = np.repeat([1.0, -1.0], n)
    v_max = np.broadcast_to(np.tile([lim.velocity for lim in limits], 2), lanes).copy()
    a_max = np.broadcast_to(np.tile([lim.acceleration for lim in limits], 2), lanes).copy()
    p = np.tile(np.asarray(q, dtype=float), 2) * sign + 0.0 * dt
    v = np.tile(np.asarray(qdot, dtype=float), 2) * sign + 0.0 * dt
    # double_integrator_step's operations in their order, in place (no array made per step)
    dt2, minus_a, u, push = dt**2, -a_max, np.empty_like(v), np.empty_like(v)
    for _ in range(N):
        np.divide(np.subtract(v_max, v, out=u), dt, out=u)  # u = clip((v_max - v) / dt, -a, a)
        np.minimum(np.maximum(u, minus_a, out=u), a_max, out=u)
        p += np.multiply(v, dt, out=push)  # p + v dt + (0.5 u) dt^2
        p += np.multiply(np.multiply(0.5, u, out=push), dt2, out=push)
        v += np.multiply(u, dt, out=push)  # v + u dt
    p = p * sign
    hi, lo = p[:, :n], p[:, n:]
    lower = np.array([lim.lower for lim in limits])
    upper = np.array([lim.upper for lim in limits])
    return np.stack([np.maximum(lo, lower), np.minimum(hi, upper)], axis=-1)


FEW_HORIZONS = 4  # up to this many horizons, reachable_boxes steps plain floats (NumPy costs more on so few)


def _reachable_boxes_in_floats(limits: Any, q: np.ndarray, qdot: np.ndarray, T: np.ndarray, N: int) -> np.ndarray:
    """``reachable_boxes``' pushes, one lane at a time in plain floats: the same operations on
    the same numbers as its arrays (``tests/test_dynamics.py`` holds the two equal to the bit)."""
    q_list = np.asarray(q, dtype=float).reshape(-1).tolist()
    qdot_list = np.asarray(qdot, dtype=float).reshape(-1).tolist()
    boxes = np.empty((T.shape[0], len(limits), 2))
    for m, horizon in enumerate(T.tolist()):
        dt = horizon / N
        dt2 = dt * dt  # NumPy's dt**2 is this product
        for j, lim in enumerate(limits):
            v_max, a_max, minus_a = lim.velocity, lim.acceleration, -lim.acceleration
            ends = []
            for sign in (1.0, -1.0):  # pushed up, then pushed down
                p, v = q_list[j] * sign + 0.0, qdot_list[j] * sign + 0.0
                for _ in range(N):  # u = min(max((v_max - v) / dt, -a_max), a_max), as builtins pick
                    u = (v_max - v) / dt
                    u = minus_a if minus_a > u else u
                    u = a_max if a_max < u else u
                    p, v = p + v * dt + 0.5 * u * dt2, v + u * dt
                ends.append(p * sign)
            hi, lo = ends
            boxes[m, j, 0], boxes[m, j, 1] = max(lo, lim.lower), min(hi, lim.upper)
    return boxes


@dataclass(frozen=True)
class Reference:
    """Where the plan wants the joints at one instant: q_r, qdot_r and qddot_r (each (3,))."""

    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
