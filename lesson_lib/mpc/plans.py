"""Plans: what a solve returns, how it is followed between nodes, and the guesses that
start the next solve.  Lessons 05 and 06.

A plan holds the states X (N+1, 6) and controls U (N, 3) of the double integrator over a
horizon T.  Between nodes the joints move exactly as the model says (``dynamics``), so the
plan's state at any time is known, not interpolated linearly.  The decision vector of the
NLP is ordered stage by stage, w = [x_0, u_0, x_1, u_1, ..., x_N] (``pack``, ``unpack``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from lesson_lib.core.dynamics import double_integrator_step

NX, NU = 6, 3  # state [q; qdot] and control qddot sizes


@dataclass
class MPCResult:
    """One solve: whether it succeeded and why, the plan (states X (N+1, 6), controls
    U (N, 3)) over horizon T, iteration count and wall time, and what a warm start of the
    next solve needs (primal w, duals lam_g and lam_x).  ``after``: a plan that starts where
    this one ends, played once T has passed (the catching MPC's braking phase; None: hold
    the final pose)."""

    success: bool
    status: str
    X: np.ndarray
    U: np.ndarray
    T: float
    iterations: int
    solve_time_s: float
    backend: str
    w: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    cost: float = math.nan
    terminal_error: float = math.nan
    after: MPCResult | None = field(default=None, repr=False)  # what follows T (the catching MPC's braking)

    @property
    def N(self) -> int:
        return self.U.shape[0]

    @property
    def dt(self) -> float:
        return self.T / self.N

    @property
    def node_times(self) -> np.ndarray:
        return np.linspace(0.0, self.T, self.N + 1)

    def state_at(self, t: float | np.ndarray) -> np.ndarray:
        """The planned state at time(s) t after the plan's start, exactly as the model
        moves between nodes (quadratic in q, linear in qdot); held at the end."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.T)
        k = np.minimum((t / self.dt).astype(int), self.N - 1)
        tau = (t - k * self.dt)[..., None]
        q, qdot, u = self.X[k, :3], self.X[k, 3:], self.U[k]
        q_t, qdot_t = double_integrator_step(q, qdot, u, tau)
        return np.concatenate([q_t, qdot_t], axis=-1)

    def position_at(self, t: float) -> np.ndarray:
        """The planned q at one time t (the loop's per-step query of ``state_at``)."""
        return np.array(self.position_list(t))

    def position_list(self, t: float) -> list[float]:
        """``position_at`` as three plain floats: q_k + qdot_k tau + u_k tau^2 / 2 in node k,
        the same arithmetic element by element (the loop asks every physics step, and NumPy
        on a 3-vector costs more than the sums)."""
        x, u, tau = self._node(t)
        return [
            x[0] + x[3] * tau + 0.5 * u[0] * tau * tau,
            x[1] + x[4] * tau + 0.5 * u[1] * tau * tau,
            x[2] + x[5] * tau + 0.5 * u[2] * tau * tau,
        ]

    def reference_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qdot, qddot) planned at one time t (the same as ``state_at`` and
        ``control_at``, without their array handling)."""
        q, qdot, u = self.reference_floats(t)
        return np.array(q), np.array(qdot), np.array(u)

    def reference_floats(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """``reference_at`` as plain floats (the torque motors' per-step query): in node k,
        q_k + qdot_k tau + u_k tau^2 / 2, qdot_k + u_k tau and u_k."""
        x, u, tau = self._node(t)
        q = [x[i] + x[i + 3] * tau + 0.5 * u[i] * tau * tau for i in range(3)]
        qdot = [x[i + 3] + u[i] * tau for i in range(3)]
        return q, qdot, list(u)

    def _node(self, t: float) -> tuple[list[float], list[float], float]:
        """The node k that holds time t (clamped to [0, T]), as floats: its state x_k, its
        control u_k, and the time tau = t - k dt into it."""
        T, N = self.T, self.U.shape[0]
        t = 0.0 if 0.0 > t else t  # min(max(t, 0.0), T), as the builtins pick
        t = T if T < t else t
        dt = T / N
        k = int(t / dt)
        k = N - 1 if N - 1 < k else k
        return self._nodes[0][k], self._nodes[1][k], t - k * dt

    @functools.cached_property
    def _nodes(self) -> tuple[list[list[float]], list[list[float]]]:
        """X and U as nested lists of floats, made once per plan for the per-step queries."""
        return self.X.tolist(), self.U.tolist()

    def control_at(self, t: float | np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.T)
        k = np.minimum((t / self.dt).astype(int), self.N - 1)
        return self.U[k]


def failed_plan(status: str, T: float, N: int, backend: str) -> MPCResult:
    """A solve that could not be made (bad problem data): no plan, and the status says why."""
    nan = np.full(1, np.nan)
    return MPCResult(
        False, status, np.full((N + 1, NX), np.nan), np.full((N, NU), np.nan), float(T), 0, 0.0, backend, nan, nan, nan
    )


def pack(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Stage-wise decision vector [x_0, u_0, x_1, u_1, ..., x_N]."""
    return np.concatenate([np.hstack([X[:-1], U]).ravel(), X[-1]])


def unpack(w: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    w = np.asarray(w, dtype=float).reshape(-1)
    body = w[: N * (NX + NU)].reshape(N, NX + NU)
    X = np.vstack([body[:, :NX], w[N * (NX + NU) :][None, :]])
    return X, body[:, NX:].copy()


def straight_line_guess(x0: np.ndarray, q_goal: np.ndarray | None, T: float, N: int) -> np.ndarray:
    """A cold-start guess: joints move at constant speed from x0's q to q_goal in time T
    (or stay where they are when there is no usable q_goal)."""
    if q_goal is None or not np.all(np.isfinite(q_goal)):
        q_goal = x0[:3]
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    q = x0[:3] + s * (q_goal - x0[:3])
    qdot = np.repeat(((q_goal - x0[:3]) / max(T, 1e-6))[None, :], N + 1, axis=0)
    X = np.hstack([q, qdot])
    X[0] = x0
    return pack(X, np.zeros((N, NU)))


def shifted_guess(previous: MPCResult, elapsed: float, x0: np.ndarray, T: float) -> np.ndarray:
    """Warm start: the previous plan, re-sampled at the new nodes.

    The new horizon starts ``elapsed`` seconds into the previous plan and lasts T; node k
    falls at elapsed + k T / N on the previous plan's clock.  The first node is replaced by
    the measured state x0."""
    N = previous.N
    t_nodes = elapsed + np.linspace(0.0, T, N + 1)
    X = previous.state_at(t_nodes)
    X[0] = x0
    U = previous.control_at(t_nodes[:-1] + 0.5 * T / N)
    return pack(X, U)
