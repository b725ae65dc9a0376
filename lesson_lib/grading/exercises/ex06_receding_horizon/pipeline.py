"""Exercise 06's pipeline: an MPC whose plans are followed with the student's interpolation, and
the student's warm start, for ``run_interception``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from lesson_lib.core.robot import ArmModel

__all__ = [  # what the notebooks call, as grading.NAME
    "student_receding_horizon",
]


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
