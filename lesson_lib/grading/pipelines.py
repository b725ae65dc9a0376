"""The adapters that plug a student's function into lesson_lib's real loop or simulator, for the
notebooks' pipeline cells (which are not graded): ``run_interception`` runs one throw through the
whole loop with any of the student's pieces in it; the ``student_*`` functions, ``StudentFKArm``
and ``StudentFixedTimeMPC`` give a student's function the shape the loop expects; and the
simulator runs the notebooks compare a student's answer with (``simulate_crossing``,
``open_loop_interception``, ``verdicts_over_throws``), with their plots."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lesson_lib.core import scenarios
from lesson_lib.core.ballistics import BallState, NoCrossing, crossing_fraction
from lesson_lib.core.robot import ArmModel, load_arm
from lesson_lib.grading.ex01_forward_kinematics import DEMO_THROW
from lesson_lib.grading.ex02_plane_crossing import _throws
from lesson_lib.grading.ex09_kalman_filter import _call_update
from lesson_lib.grading.feedback import as_array, as_pair, call_student, fmt


# ============================================================ plugging code into the loop
def run_interception(
    throw: BallState = DEMO_THROW,
    seed: int = 0,
    arm: ArmModel | None = None,
    mpc: Any = None,
    gravity_prior_std: float | None | str = "default",
    quiet: bool = False,
    plot: bool = False,
    decision: str = "window",
    world: dict[str, Any] | None = None,
    **plugs: Callable,
) -> Any:
    """One throw through the whole loop (PyBullet, estimator, feasibility, MPC), with any of
    the student's pieces plugged in: ``arm`` (e.g. with the student's FK), ``mpc`` (a
    FixedTimeMPC-like object, or a function of the arm that builds one), and ``plugs``
    naming the loop's replaceable pieces: ``fit_trajectory``, ``check_interception``,
    ``shifted_guess``, ``late_plan_start`` and ``estimator`` (``InterceptionLoop``'s ``fit``,
    ``check``, ``warm_start``, ``plan_start`` and ``estimator``).  ``decision`` is the loop's
    decision rule (``"window"``, the write-up's, or ``"early"``); ``world`` sets other
    ``LoopConfig`` fields (``{"latency_s": 0.03}``, say).
    Prints the demo's report unless ``quiet``, draws the episode in the arm's plane if
    ``plot``; returns the Episode."""
    from lesson_lib.loop.episode import format_episode
    from lesson_lib.loop.interception import InterceptionLoop, LoopConfig

    config = LoopConfig(decision=decision)
    if gravity_prior_std != "default":
        config = dataclasses.replace(config, gravity_prior_std=gravity_prior_std)
    if world:
        config = dataclasses.replace(config, **world)
    names = {
        "fit_trajectory": "fit",
        "check_interception": "check",
        "shifted_guess": "warm_start",
        "late_plan_start": "plan_start",
        "estimator": "estimator",
    }
    unknown = set(plugs) - set(names)
    if unknown:
        raise TypeError(f"run_interception cannot plug in {sorted(unknown)}; it takes {sorted(names)}")
    pieces = {names[k]: fn for k, fn in plugs.items() if fn is not None}
    with InterceptionLoop(arm, config, **pieces) as loop:
        if mpc is not None:
            try:
                loop.mpc = mpc(loop.arm) if callable(mpc) and not hasattr(mpc, "solve") else mpc
            except Exception as exc:
                print(f"the MPC could not be built from your code: {type(exc).__name__}: {exc}")
                return None
        episode = loop.run(throw, seed)
    if not quiet:
        print(format_episode(episode))
        failed = [s for s in episode.solves if not s.success and not s.status.startswith("closest approach")]
        if mpc is not None and episode.solves and len(failed) > len(episode.solves) / 2:
            print(
                f"note: {len(failed)} of {len(episode.solves)} solves of the MPC built from your code failed, "
                f"so the arm hardly moved: the outcome above says more about your code than about "
                f"the throw (first failure: {failed[0].status})"
            )
    if plot:
        plot_episode_xz(episode)
    return episode


def plot_episode_xz(episode: Any, ax: Any = None) -> Any:
    """The episode in the arm's plane: the ball's path, the end effector's path, the arm at
    the real crossing and the miss there."""
    import matplotlib.pyplot as plt

    arrays = episode.arrays()
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    ball, ee = arrays["ball"], arrays["ee"]
    ax.plot(ball[:, 0], ball[:, 2], color="tab:blue", lw=1, label="ball (x, z)")
    ax.plot(ee[:, 0], ee[:, 2], color="tab:red", lw=1.5, label="end effector")
    c = episode.crossing
    if c is not None:
        arm = load_arm()
        pts = np.vstack([arm.shoulder_position(c.q), arm.elbow_position(c.q), c.ee[[0, 2]]])
        ax.plot(pts[:, 0], pts[:, 1], "-o", color="tab:orange", ms=3, label="arm at the crossing")
        ax.plot(*c.ball[[0, 2]], "o", mfc="none", color="tab:blue", ms=8, label="ball at the crossing")
        ax.set_title(f"{episode.outcome.value}: miss {1e3 * c.miss:.1f} mm")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="best")
    return ax


# ============================================================ 01 forward kinematics
@dataclass(frozen=True)
class StudentFKArm(ArmModel):
    """The course's arm with the student's FK in place of lesson_lib's: the MPC's terminal
    constraint (``fk_casadi``) and its terminal-error check (``fk``) use the student's."""

    fk_numpy_fn: Callable | None = field(default=None, compare=False, repr=False)
    fk_casadi_fn: Callable | None = field(default=None, compare=False, repr=False)

    def fk(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if self.fk_numpy_fn is None:
            return super().fk(q)
        if q.ndim == 1:
            return np.asarray(self.fk_numpy_fn(q, self), dtype=float).reshape(2)
        flat = q.reshape(-1, 3)
        return np.array([np.asarray(self.fk_numpy_fn(qi, self), dtype=float).reshape(2) for qi in flat]).reshape(
            q.shape[:-1] + (2,)
        )

    def fk_casadi(self, q: Any) -> Any:
        import casadi as ca

        if self.fk_casadi_fn is None:
            return super().fk_casadi(q)
        expr = self.fk_casadi_fn(q, self)
        if isinstance(expr, (list, tuple, np.ndarray)):
            expr = ca.vertcat(*list(np.asarray(expr, dtype=object).reshape(-1)))
        return ca.reshape(expr, 2, 1)


def arm_with_student_fk(fk_numpy: Callable | None, fk_casadi: Callable | None) -> StudentFKArm:
    """lesson_lib's arm (from the URDF) whose FK is the student's."""
    arm = load_arm()
    fields = {f.name: getattr(arm, f.name) for f in dataclasses.fields(ArmModel)}
    return StudentFKArm(**fields, fk_numpy_fn=fk_numpy, fk_casadi_fn=fk_casadi)


# ============================================================ 02 plane crossing
@dataclass(frozen=True)
class SimulatedCrossing:
    """Where PyBullet's ball really crosses the plane (interpolated between two steps)."""

    t: float
    point: np.ndarray

    def __str__(self) -> str:
        return f"t = {self.t:.4f} s at (x, y, z) = {fmt(self.point)} m"


def simulate_crossing(throw: BallState) -> SimulatedCrossing:
    """Fly the ball in PyBullet (the arm standing still) and interpolate its crossing of y = 0."""
    from lesson_lib.world.sim import World

    arm = load_arm()
    with World(arm) as world:
        world.reset(np.array(scenarios.START_POSE), throw)
        prev = world.ball_state().p
        for _ in range(int(4.0 / world.dt)):
            world.step()
            p = world.ball_state().p
            s = crossing_fraction(prev[1] - arm.y_plane, p[1] - arm.y_plane)
            if s is not None:
                return SimulatedCrossing(float((world.steps - 1 + s) * world.dt), prev + s * (p - prev))
            prev = p
    raise NoCrossing("the simulated ball did not cross the plane within 4 s")


@dataclass(frozen=True)
class OpenLoopInterception:
    """One MPC plan towards a predicted crossing, played out in PyBullet: how close the end
    effector came to the real ball when it really crossed."""

    target_xz: np.ndarray
    T: float
    status: str
    true_crossing: SimulatedCrossing | None
    ee_at_crossing: np.ndarray | None
    miss_m: float

    def __str__(self) -> str:
        head = f"MPC towards (x, z) = {fmt(self.target_xz, 3)} m in T = {self.T:.3f} s: {self.status}"
        if self.true_crossing is None or self.ee_at_crossing is None:
            return head
        verdict = "HIT" if self.miss_m <= scenarios.HIT_RADIUS else "MISS"
        return (
            head + f"\nreal crossing at t = {self.true_crossing.t:.3f} s, (x, z) = "
            f"{fmt(self.true_crossing.point[[0, 2]], 3)} m; end effector at {fmt(self.ee_at_crossing[[0, 2]], 3)} m"
            f"\nmiss {1e3 * self.miss_m:.1f} mm ({verdict}, ball radius {1e3 * scenarios.BALL_RADIUS:.0f} mm)"
        )


def open_loop_interception(throw: BallState, target_xz: Any, T: float, t_start: float = 0.0) -> OpenLoopInterception:
    """Plan once with lesson_lib's fixed-time MPC from the start pose towards ``target_xz`` in
    ``T`` seconds (starting ``t_start`` seconds into the flight, the arm at rest until then),
    follow the plan in PyBullet and measure the miss at the ball's real crossing."""
    from lesson_lib.loop.interception import LoopConfig
    from lesson_lib.mpc import FixedTimeMPC
    from lesson_lib.mpc.feasibility import check_interception
    from lesson_lib.world.sim import World

    arm, cfg = load_arm(), LoopConfig()
    q_start = np.array(cfg.q_start, dtype=float)
    target = np.asarray(target_xz, dtype=float).reshape(-1)
    T = float(np.asarray(T, dtype=float).reshape(-1)[0])
    if target.shape != (2,) or not np.all(np.isfinite(target)) or not math.isfinite(T) or T <= 0:
        return OpenLoopInterception(
            target,
            T,
            f"no plan: the target {target} or T = {T} s is not usable (T must be positive)",
            None,
            None,
            math.nan,
        )
    verdict = check_interception(arm, q_start, np.zeros(3), target, T, cfg.mpc, cfg.failsafe_time_s)
    if not verdict.feasible:
        return OpenLoopInterception(target, T, f"not attempted: {verdict.message}", None, None, math.nan)
    plan = FixedTimeMPC(arm, cfg.mpc).solve(np.concatenate([q_start, np.zeros(3)]), target, T, q_goal=verdict.q_goal)
    if not plan.success:
        return OpenLoopInterception(target, T, f"the MPC failed: {plan.status}", None, None, math.nan)
    with World(arm) as world:
        world.reset(q_start, throw)
        prev_ball, prev_ee = world.ball_state().p, world.ee_position()
        for _ in range(int(4.0 / world.dt)):
            t_plan = world.time + world.dt - t_start
            q_next = plan.state_at(t_plan)[:3] if t_plan > 0 else q_start
            world.command(np.clip(world.deadbeat_velocity(q_next), -1.1 * arm.qdot_max, 1.1 * arm.qdot_max))
            world.step()
            ball, ee = world.ball_state().p, world.ee_position()
            s = crossing_fraction(prev_ball[1] - arm.y_plane, ball[1] - arm.y_plane)
            if s is not None:
                crossing = SimulatedCrossing(
                    float((world.steps - 1 + s) * world.dt), prev_ball + s * (ball - prev_ball)
                )
                ee_c = prev_ee + s * (ee - prev_ee)
                miss = float(np.linalg.norm(ee_c[[0, 2]] - crossing.point[[0, 2]]))
                return OpenLoopInterception(target, T, "planned", crossing, ee_c, miss)
            prev_ball, prev_ee = ball, ee
    return OpenLoopInterception(target, T, "planned, but the ball never crossed", None, None, math.nan)


# ============================================================ 03 estimator
def student_estimator(fit_ball: Callable) -> Callable:
    """The student's fit with estimation.fit_trajectory's signature, so the loop can use it."""
    from lesson_lib.estimation.fit import TrajectoryFit, validate_observations

    def fit(
        t: np.ndarray, p: np.ndarray, gravity_prior_std: float | None = None, sigma: float = 0.005
    ) -> TrajectoryFit:
        t, p = validate_observations(t, p)
        cx, cy, cz = (np.asarray(c, dtype=float).reshape(-1) for c in fit_ball(t, p))
        model = TrajectoryFit(cx, cy, cz, 0.0, int(len(t)), float(t[-1]))
        rms = float(np.sqrt(np.mean((model.position(t) - p) ** 2)))
        return dataclasses.replace(model, residual_rms=rms)

    return fit


# ============================================================ 04 dynamics and constraints
def StudentFixedTimeMPC(arm: ArmModel, ocp_equalities: Callable, node_bounds: Callable, config: Any = None) -> Any:
    """A fixed-time MPC built from the student's equalities and node bounds, with lesson 05's
    cost  sum_k u_k' W u_k + 10 |qdot_N|^2  and IPOPT: the course's own ``FixedTimeMPC``
    (one transcription), its equalities and bounds replaced by the student's, so it can
    replace the loop's MPC.  (A function, so that importing ``grading`` does not load CasADi.)"""
    from lesson_lib.mpc import FixedTimeMPC, MPCConfig, pack

    config = config or MPCConfig()
    X_lo, X_hi, U_lo, U_hi = (np.asarray(b, dtype=float) for b in node_bounds(arm, config.N))
    return FixedTimeMPC(
        arm,
        config,
        "ipopt",
        equalities=ocp_equalities,
        bounds=(pack(X_lo, U_lo), pack(X_hi, U_hi)),
        label="ipopt (your OCP)",
    )


def student_dynamics_in_mpc(dynamics_step: Callable) -> Callable:
    """Equalities of the OCP written with the student's dynamics step (for a pipeline run that
    isolates the dynamics)."""
    import casadi as ca

    def equalities(X: list, U: list, x0: Any, target: Any, T: Any, arm: ArmModel) -> list:
        dt = T / len(U)
        g = [X[0] - x0]
        for k in range(len(U)):
            q_next, qdot_next = dynamics_step(X[k][:3], X[k][3:], U[k], dt)
            g.append(X[k + 1] - ca.vertcat(q_next, qdot_next))
        g.append(arm.fk_casadi(X[-1][:3]) - target)
        return g

    return equalities


# ============================================================ 05 fixed horizon and feasibility
def student_feasibility(check_throw: Callable) -> Callable:
    """The student's verdict with feasibility.check_interception's signature, for the loop."""
    from lesson_lib.mpc.feasibility import Feasibility, Reason, SliderGrids, check_interception

    def check(
        arm: ArmModel,
        q: np.ndarray,
        qdot: np.ndarray,
        target_xz: np.ndarray,
        T: float,
        config: Any = None,
        failsafe_time: float = scenarios.FAILSAFE_TIME_S,
        ball_radius: float = scenarios.BALL_RADIUS,
        grids: SliderGrids = SliderGrids(),
        check_ground: bool = True,
    ) -> Feasibility:
        answer = check_throw(arm, q, qdot, np.asarray(target_xz, dtype=float), T, config.N)
        verdict = str(getattr(answer, "value", answer))
        if not check_ground and verdict == Reason.BELOW_GROUND.value:
            verdict = Reason.FEASIBLE.value  # the loop judges the ground once, when it decides to try
        verdicts = ("below_ground", "too_soon", "out_of_reach", "not_in_time", "feasible")
        if verdict not in verdicts:
            raise ValueError(
                f"your check_throw returned {verdict!r}, which is not one of lesson 05's verdicts "
                f"({', '.join(verdicts)}): finish check_throw (Question 3) first"
            )
        reason = Reason(verdict)
        if reason is not Reason.FEASIBLE:
            return Feasibility(reason, f"your check_throw said {verdict}")
        ours = check_interception(
            arm, q, qdot, target_xz, T, config, failsafe_time, ball_radius, grids, check_ground=False
        )
        q_goal = ours.q_goal if ours.feasible else arm.ik_nearest(target_xz, float(q[0])).q
        if q_goal is None or not np.all(np.isfinite(q_goal)):
            q_goal = np.asarray(q, dtype=float)
        return Feasibility(Reason.FEASIBLE, "your check_throw said feasible", q_goal)

    return check


def verdicts_over_throws(check_throw: Callable, n: int = 12, seed: int = 7, plot: bool = False) -> list[dict[str, Any]]:
    """For n throws of the write-up's distribution: the student's verdict at the end of the
    observation window (from the true crossing), lesson_lib's, and what really happened when
    lesson_lib's loop tried: ``episode`` (the outcome), ``reason`` (why it ended so: for a
    skipped throw the loop's verdict at its decision) and ``miss_mm``, the miss at the true
    crossing for an attempted throw (intercepted, missed, abandoned) and None for one the arm
    never tried.  With ``plot``, draws where the throws cross the arm's plane, coloured by the
    student's verdict, over the end effector's workspace."""
    from lesson_lib.core.ballistics import propagate
    from lesson_lib.core.outcomes import Outcome
    from lesson_lib.loop.interception import InterceptionLoop, LoopConfig
    from lesson_lib.mpc.feasibility import check_interception

    attempted = (Outcome.INTERCEPTED, Outcome.MISSED, Outcome.ABANDONED)
    arm, rows = load_arm(), []
    q = np.array(LoopConfig().q_start)
    with InterceptionLoop(arm) as loop:
        for i, throw in enumerate(_throws(n, seed)):
            t_now = scenarios.OBSERVATION_WINDOW_S
            y = propagate(throw, t_now)[1]
            T = max(0.0, (arm.y_plane - y) / throw.v[1]) if throw.v[1] != 0 else math.inf
            xz = propagate(throw, t_now + T)[[0, 2]]
            answer = check_throw(arm, q, np.zeros(3), xz, T, 20)
            mine = str(getattr(answer, "value", answer))
            ours = check_interception(arm, q, np.zeros(3), xz, T).reason.value
            ep = loop.run(throw, seed=i)
            tried = ep.outcome in attempted and ep.crossing is not None
            rows.append(
                {
                    "throw": i,
                    "crossing_xz": xz.round(3).tolist(),
                    "T": round(float(T), 3),
                    "yours": mine,
                    "lesson_lib": ours,
                    "episode": ep.outcome.value,
                    "reason": ep.reason.value,
                    "miss_mm": round(1e3 * ep.miss_m, 1) if tried else None,
                }
            )
    if plot:
        plot_verdicts(rows)
    return rows


def plot_verdicts(rows: list[dict[str, Any]]) -> Any:
    """Where the throws of ``verdicts_over_throws`` cross the arm's plane, over the end
    effector's workspace, coloured by the student's verdict (a red ring where it differs
    from lesson_lib's), numbered as the table's rows."""
    arm = load_arm()
    import matplotlib.pyplot as plt
    from matplotlib import patheffects
    from matplotlib.lines import Line2D

    from lesson_lib.viz.plots import draw_rails

    colours = {
        "feasible": "tab:green",
        "not_in_time": "tab:orange",
        "out_of_reach": "tab:purple",
        "too_soon": "tab:cyan",
        "below_ground": "tab:brown",
    }
    fig, ax = plt.subplots(figsize=(8.5, 6.5))
    pts = arm.sample_workspace(30000, np.random.default_rng(0))
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1, color="tab:blue", alpha=0.15, zorder=0)
    draw_rails(ax, arm)
    xz = np.array([r["crossing_xz"] for r in rows], dtype=float).reshape(-1, 2)
    differs = [r["yours"] != r["lesson_lib"] for r in rows]
    for r, (x, z), ring in zip(rows, xz, differs, strict=True):
        ax.plot(x, z, "o", ms=10, color=colours.get(r["yours"], "black"), mec="white", zorder=3)
        if ring:
            ax.plot(x, z, "o", ms=18, mfc="none", mec="red", mew=2, zorder=2)
    ax.set_aspect("equal")
    ax.margins(0.08)
    ax.autoscale_view()
    bottom, top = ax.get_ylim()
    ax.axhspan(min(bottom, 0.0), scenarios.BALL_RADIUS, color="tab:brown", alpha=0.1, lw=0, zorder=0)
    ax.axhline(scenarios.BALL_RADIUS, color="0.3", lw=1, zorder=1)
    ax.set_ylim(bottom, top)
    ax.set_title("Where the throws cross the arm's plane (numbers: the table's throws)", fontsize=11)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    fig.tight_layout()
    # each throw's number beside its point, on the side farthest from the other points and labels
    fig.canvas.draw()
    at = ax.transData.transform(xz) * 72 / fig.dpi if len(xz) else xz  # in points
    taken = list(at)
    for i, r in enumerate(rows):
        spots = [at[i] + np.array(o) for o in ((12, 10), (-12, 10), (12, -10), (-12, -10))]
        others = [p for j, p in enumerate(taken) if j != i]
        best = max(spots, key=lambda s: min((float(np.hypot(*(s - p))) for p in others), default=math.inf))
        label = ax.annotate(
            str(r["throw"]),
            tuple(xz[i]),
            xytext=tuple(best - at[i]),
            textcoords="offset points",
            ha="center",
            va="center",
            fontsize=11,
            zorder=4,
        )
        label.set_path_effects([patheffects.withStroke(linewidth=3, foreground="white")])
        taken.append(best)
    verdicts = list(colours) + sorted({r["yours"] for r in rows} - set(colours))
    handles = [
        Line2D([], [], ls="", marker="o", ms=10, color=colours.get(v, "black"), label=f"your verdict: {v}")
        for v in verdicts
        if any(r["yours"] == v for r in rows)
    ]
    if any(differs):
        handles.append(
            Line2D([], [], ls="", marker="o", ms=14, mfc="none", mec="red", mew=2, label="not lesson_lib's verdict")
        )
    handles += [
        Line2D([], [], ls="", marker="s", ms=9, color="tab:blue", alpha=0.3, label="where the end effector can be"),
        Line2D([], [], color="0.3", lw=1, label="ground (z = ball radius)"),
    ]
    ax.legend(handles=handles, loc="lower right", fontsize=9, framealpha=0.9)
    return fig


# ============================================================ 06 receding horizon
def student_receding_horizon(
    plan_state_at: Callable | None, shifted_warm_start: Callable | None, arm: ArmModel | None = None
) -> dict[str, Any]:
    """The pieces for ``run_interception``: an MPC whose plans are followed with the
    student's interpolation, and the student's warm start in place of lesson_lib's."""
    from lesson_lib.loop.interception import LoopConfig
    from lesson_lib.mpc import FixedTimeMPC, MPCResult, pack

    class StudentPlan(MPCResult):
        def state_at(self, t: Any) -> np.ndarray:
            t = np.asarray(t, dtype=float)
            if t.ndim == 0:
                return np.asarray(plan_state_at(self.X, self.U, self.T, float(t)), dtype=float).reshape(6)
            return np.array(
                [
                    np.asarray(plan_state_at(self.X, self.U, self.T, float(ti)), dtype=float).reshape(6)
                    for ti in t.reshape(-1)
                ]
            ).reshape(t.shape + (6,))

    class MPCWithStudentPlans(FixedTimeMPC):
        def solve(self, *args: Any, **kwargs: Any) -> MPCResult:
            result = super().solve(*args, **kwargs)
            if plan_state_at is None:
                return result
            return StudentPlan(**{f.name: getattr(result, f.name) for f in dataclasses.fields(MPCResult)})

    plugs: dict[str, Any] = {"mpc": lambda arm_: MPCWithStudentPlans(arm_, LoopConfig().mpc)}
    if shifted_warm_start is not None:

        def guess(previous: MPCResult, elapsed: float, x0: np.ndarray, T: float) -> np.ndarray:
            X, U = shifted_warm_start(previous.X, previous.U, previous.T, elapsed, x0, T)
            return pack(np.asarray(X, dtype=float), np.asarray(U, dtype=float))

        plugs["shifted_guess"] = guess
    return plugs


# ============================================================ 09 the Kalman filter
def student_filter_fit(information_update: Callable) -> Callable:
    """A fit with estimation.fit_trajectory's signature whose z axis is the student's filter:
    every observation of z added with ``information_update`` from the gravity prior, the
    estimate Y^-1 y and its covariance sigma^2 ... = Y^-1 moved from t0 to the newest time
    (x and y come from the library's fit).  So the loop can run on the student's filter."""
    from lesson_lib.estimation.fit import EstimationError, TrajectoryFit, fit_trajectory, validate_observations
    from lesson_lib.estimation.kalman import transition

    def fit(
        t: np.ndarray, p: np.ndarray, gravity_prior_std: float | None = None, sigma: float = 0.005
    ) -> TrajectoryFit:
        t, p = validate_observations(t, p)
        library = fit_trajectory(t, p, gravity_prior_std, sigma)
        Y, y = np.zeros((3, 3)), np.zeros(3)
        if gravity_prior_std is not None:
            Y[2, 2], y[2] = 1.0 / gravity_prior_std**2, -9.81 / gravity_prior_std**2
        t0 = float(t[0])
        for tk, zk in zip(t, p[:, 2], strict=True):
            Y, y = _call_update(information_update, Y, y, float(tk - t0), float(zk), sigma)
        try:
            P0 = np.linalg.inv(Y)
        except np.linalg.LinAlgError:
            raise EstimationError(
                "your information_update leaves Y singular after all the observations: it adds nothing yet"
            ) from None
        z0, vz0, a = P0 @ y
        F = transition(library.t_last - t0)
        cz = np.array([z0 - vz0 * t0 + 0.5 * a * t0 * t0, vz0 - a * t0, a])
        return dataclasses.replace(library, cz=cz, cov_z=F @ P0 @ F.T)

    return fit


# ============================================================ 10 towards a real robot
def student_drag_estimator(drag_step: Callable) -> Callable:
    """An estimator factory for the loop: the library's drag-model fit, stepping the ball with
    the student's ``drag_step`` (each call under the time limit)."""
    from lesson_lib.estimation.drag import DragEstimator

    def step(P: np.ndarray, V: np.ndarray, dt: float, k: float) -> tuple[np.ndarray, np.ndarray]:
        out = as_pair(call_student(drag_step, P, V, dt, k, what="drag_step"), "drag_step")
        return as_array(out[0], P.shape, "drag_step: P"), as_array(out[1], V.shape, "drag_step: V")

    return lambda: DragEstimator(step=step, capacity=2048)
