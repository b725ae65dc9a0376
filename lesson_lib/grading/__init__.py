"""The student exercises: their checks, the adapters that plug a student's code into the real
pipeline, and the instructor's commands.  The notebooks are otter-grader 7's (``otter
assign``); the grading is this package's own, with the verdicts outside the student's process.

Where things live
-----------------
* ``exercises/masters/NN_name.ipynb``: the instructor's masters (otter-assign format: solutions,
  public and hidden checks).  The only place hidden checks are written down.
* ``exercises/student/NN_name.ipynb``: what a student opens, generated from the masters by
  ``python -m lesson_lib.grading assign`` (no solution, no hidden check).
* otter's autograder zips: only on request (``autograder DIR``); grading reads the checks from
  the masters itself.

How a submission is graded
--------------------------
The submission runs in a confined process of its own (``serve``, under ``..sandbox``): its
cells, then the grader's calls of its functions, answered as plain data (``wire``).  The
checks run in the grader (``harness``): each test function of the master gets, for each
function it asks for, a proxy (``harness.RemoteFunction``) that forwards the call.  So the
verdict, the points and every file written are the grader's; nothing of the grading is in
the submission's process.

A check (the test cells of the masters) calls one of the ``check_*`` functions of its
exercise's module.  Each raises ``AssertionError`` with a message in the lesson's terms (what
went in, what was expected, what came back, and, for the usual mistakes, what the mistake
probably is), and each calls the student's code under a time limit so that an endless loop
fails one check instead of the whole notebook.

Modules (each imports at its top only the ones listed before it)
-------
    feedback                  what every check uses to talk to the student and to call the student's
                              code safely: time limits, numbers in the lesson's terms, known mistakes,
                              the run's seed (``run_seed``, ``case_seed``)
    wire                      plain data both ways: what the grader sends and the submission returns
    serve                     the submission's side: its cells run, then its functions called on request
    symbolic                  the CasADi answers, built and evaluated beside the student's code
    ex01_forward_kinematics   one module per exercise: its checks, its typical mistakes, its hidden
    ex02_plane_crossing       cases and its reference helpers (a helper several exercises share
    ex03_estimator            lives in the first that needs it: ``DEMO_THROW`` in ex01, the
    ex04_ocp                  write-up's throws ``_throws`` in ex02, ``ballistic_observations`` in
    ex05_feasibility          ex03, ``reference_plan`` in ex06)
    ex06_receding_horizon
    ex09_kalman_filter
    ex10_real_robot
    ex11_catching
    pipelines                 the adapters that plug a student's function into the real loop or the
                              simulator (``run_interception``, ``student_*``), for the notebooks'
                              pipeline cells, and the simulator runs and plots those cells show
    harness                   the grader's side: the masters' checks, the submission's process
                              (``Session``), the proxies, each question scored
    runner                    the exercises' notebooks, ``otter assign`` (student notebooks,
                              autograder zips), one submission graded (``grade_submission``)
    delegation                answers that call the library's own implementation score zero (read
                              from the submission's code in the grader's process)
    written                   the written questions (otter's manual ones): each question's answers
                              collected into one file for marking, the marks checked and merged
    batch                     a folder of submissions into a gradebook, ``python -m lesson_lib grade``
                              (``cli``), the grading benchmark and this package's command line
                              (``main``, ``__main__``)

Every name the exercises, the notebooks and the tests use is re-exported here, so they write
``from lesson_lib import grading`` and ``grading.check_fk_numpy(...)``, ``grading.DEMO_THROW``.

Commands
--------
    python -m lesson_lib.grading assign            # regenerate exercises/student/ from the masters
    python -m lesson_lib.grading autograder DIR    # write otter's autograder zips into DIR
    python -m lesson_lib.grading bench [--n 60]    # time the grading of a batch
    python -m lesson_lib grade SUBMISSIONS [--exercise NAME] [--csv grades.csv] [--timeout 300]
                                   [--written DIR] [--marks marks.csv] [--seed N] [--pipelines]
"""

from __future__ import annotations

from lesson_lib.grading.batch import (
    cli,
    csv_text,
    format_summary,
    grade_folder,
    infer_exercise,
    main,
    with_skipped_rows,
    write_csv,
)
from lesson_lib.grading.ex01_forward_kinematics import (
    DEMO_THROW,
    ArmParameters,
    arm_parameters,
    check_arms,
    check_fk_against_simulator,
    check_fk_casadi,
    check_fk_numpy,
    random_joints,
)
from lesson_lib.grading.ex02_plane_crossing import check_crossing_time, check_crossing_time_never, check_plane_crossing
from lesson_lib.grading.ex03_estimator import (
    ballistic_observations,
    check_fit_exact,
    check_fit_least_squares,
    check_predicted_crossing,
)
from lesson_lib.grading.ex04_ocp import (
    check_dynamics_step,
    check_node_bounds,
    check_ocp_equalities,
    true_model_terminal_error,
)
from lesson_lib.grading.ex05_feasibility import (
    _INTERVAL_CASES,
    check_feasibility,
    check_fixed_horizon,
    check_reachable_interval,
    feasibility_cases,
)
from lesson_lib.grading.ex06_receding_horizon import check_plan_state_at, check_shifted_warm_start, reference_plan
from lesson_lib.grading.ex09_kalman_filter import (
    check_crossing_time_std,
    check_information_update,
    reference_crossing_time_std,
    reference_information_update,
)
from lesson_lib.grading.ex10_real_robot import check_drag_step, check_late_plan_start
from lesson_lib.grading.ex11_catching import check_cup_velocity, check_passage, reference_passage
from lesson_lib.grading.feedback import (
    CALL_LIMIT_S,
    StudentTimeout,
    as_array,
    as_pair,
    call_student,
    fmt,
    fmt_q,
    time_limit,
)
from lesson_lib.grading.pipelines import (
    OpenLoopInterception,
    SimulatedCrossing,
    StudentFixedTimeMPC,
    StudentFKArm,
    arm_with_student_fk,
    open_loop_interception,
    plot_episode_xz,
    plot_verdicts,
    run_interception,
    simulate_crossing,
    student_drag_estimator,
    student_dynamics_in_mpc,
    student_estimator,
    student_feasibility,
    student_filter_fit,
    student_receding_horizon,
    verdicts_over_throws,
)
from lesson_lib.grading.runner import (
    EXERCISES,
    SubmissionGrade,
    exercises_dir,
    grade_submission,
    make_autograders,
    make_student_notebooks,
    master_path,
    nbformat_reads,
    notebook_problem,
    otter_assign,
    question_points,
    student_path,
)

__all__ = [
    # feedback
    "CALL_LIMIT_S",
    "StudentTimeout",
    "time_limit",
    "call_student",
    "fmt",
    "fmt_q",
    "as_array",
    "as_pair",
    # the exercises (_INTERVAL_CASES: exercise 05's hidden check reads it)
    "DEMO_THROW",
    "random_joints",
    "check_arms",
    "ArmParameters",
    "arm_parameters",
    "check_fk_numpy",
    "check_fk_casadi",
    "check_fk_against_simulator",
    "check_crossing_time",
    "check_crossing_time_never",
    "check_plane_crossing",
    "ballistic_observations",
    "check_fit_exact",
    "check_fit_least_squares",
    "check_predicted_crossing",
    "check_dynamics_step",
    "check_ocp_equalities",
    "check_node_bounds",
    "true_model_terminal_error",
    "check_fixed_horizon",
    "_INTERVAL_CASES",
    "check_reachable_interval",
    "feasibility_cases",
    "check_feasibility",
    "reference_plan",
    "check_plan_state_at",
    "check_shifted_warm_start",
    "reference_information_update",
    "check_information_update",
    "reference_crossing_time_std",
    "check_crossing_time_std",
    "check_late_plan_start",
    "check_passage",
    "check_cup_velocity",
    "reference_passage",
    "check_drag_step",
    # pipelines
    "run_interception",
    "plot_episode_xz",
    "StudentFKArm",
    "arm_with_student_fk",
    "SimulatedCrossing",
    "simulate_crossing",
    "OpenLoopInterception",
    "open_loop_interception",
    "student_estimator",
    "StudentFixedTimeMPC",
    "student_dynamics_in_mpc",
    "student_feasibility",
    "verdicts_over_throws",
    "plot_verdicts",
    "student_receding_horizon",
    "student_filter_fit",
    "student_drag_estimator",
    # runner
    "EXERCISES",
    "exercises_dir",
    "master_path",
    "student_path",
    "otter_assign",
    "make_student_notebooks",
    "make_autograders",
    "SubmissionGrade",
    "question_points",
    "notebook_problem",
    "nbformat_reads",
    "grade_submission",
    # batch
    "infer_exercise",
    "grade_folder",
    "with_skipped_rows",
    "csv_text",
    "write_csv",
    "format_summary",
    "cli",
    "main",
]
