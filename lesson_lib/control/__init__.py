"""The controller: decide, re-plan, command.  Lesson 06.  It is built from the arm's model,
an estimator and the MPCs; it never sees a simulator (``tests/test_structure.py``).

interceptor  Interceptor: observations and joint states in, commands out
replan       the re-planning policy, one cycle: replan, its Branch, the Planners it calls
latency      late_plan_start: where a plan computed now starts when it acts later
log          ControlLog and its records (estimates, solves)
"""

from lesson_lib.control.interceptor import COMMAND_MARGIN, SURE_REASONS, Check, Interceptor, WarmStart
from lesson_lib.control.latency import PlanStart, late_plan_start
from lesson_lib.control.log import ControlLog, EstimateRecord, SolveRecord
from lesson_lib.control.replan import Branch, Planners, Replan, replan

__all__ = [
    "COMMAND_MARGIN",
    "SURE_REASONS",
    "Branch",
    "Check",
    "ControlLog",
    "EstimateRecord",
    "Interceptor",
    "PlanStart",
    "Planners",
    "Replan",
    "SolveRecord",
    "WarmStart",
    "late_plan_start",
    "replan",
]
