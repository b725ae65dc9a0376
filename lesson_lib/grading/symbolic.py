"""The CasADi questions, evaluated where the student's code is: a student's function that
builds a CasADi expression (``fk_casadi``, ``dynamics_step`` on symbols, ``ocp_equalities``)
cannot send that expression to the grader as data, so it is built and evaluated beside the
student's code, at points the grader chose, and only the numbers go back.  The grader then
judges the numbers as it judges any other answer.  Each exercise's adapters live in its folder
(``exercises/ex01_forward_kinematics/symbolic.py``, say) and are named in its package's
``ADAPTERS``; this module gathers them.

``symbolic_values(fn, adapter, *args)`` is what a check calls: for a function of the
submission's confined process (``session.RemoteFunction``) it asks that process to run the
adapter; for a function in this process (the in-process unit tests) it runs it here."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lesson_lib.grading import exercises
from lesson_lib.grading.feedback import RemoteCall

# {adapter: function}, every exercise's (``exercises/exNN_name/__init__.py``'s ADAPTERS)
ADAPTERS: dict[str, Callable[..., Any]] = exercises.symbolic_adapters()


def symbolic_values(fn: Any, adapter: str, *args: Any, what: str, seconds: float = 10.0) -> Any:
    """``ADAPTERS[adapter](fn, *args)``, run where ``fn`` lives: in the submission's confined
    process for a remote function, here for a local one."""
    if not callable(fn):
        raise AssertionError(f"{what}: the function is not defined (run its cell first)")
    if isinstance(fn, RemoteCall):
        return fn.symbolic(adapter, args, what=what, seconds=seconds)
    return ADAPTERS[adapter](fn, *args)
