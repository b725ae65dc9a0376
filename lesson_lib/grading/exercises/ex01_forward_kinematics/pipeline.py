"""Exercise 01's pipeline: the course's arm with the student's FK in it (``arm_with_student_fk``),
for ``run_interception``."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lesson_lib.core.robot import ArmModel, load_arm

__all__ = [  # what the notebooks call, as grading.NAME
    "StudentFKArm",
    "arm_with_student_fk",
]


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
