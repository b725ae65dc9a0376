"""Model predictive control of the arm towards the predicted crossing.  Lessons 04-06.

config       MPCConfig: horizon, weights, tolerances, solver caps (every constant, with its unit)
ocp          the one transcription of the OCP: stage variables, dynamics, terminal gap, cost, bounds
backends     the solver back-ends (opti-ipopt, ipopt, fatrop, sqp-qrqp), warm starts, time caps
plans        MPCResult (a plan and how to follow it between nodes), pack/unpack, warm-start guesses
fixed_time   FixedTimeMPC: reach the crossing in exactly T (and its closest-approach variant)
free_time    FreeTimeMPC: the write-up's first attempt, T a decision variable
catching     CatchingMPC: meet the ball moving with it, then brake to rest (lesson 11)
feasibility  the check before solving: can this crossing be met from this state in this time, and why not

The 7-DOF arm in space (lesson 12):
space_config       SpaceMPCConfig (horizon, weights, cone, table height, scan) and JointBoxes (limits)
space_arm          the Panda with its cup: chain, limits, shoulder, start pose (panda_model)
space_ocp          the meeting OCP transcribed once: cup on p(T), facing the ball, above the table
space_solvers      the back-ends on the 7-DOF NLP, interpreted or compiled to C (code generation)
space_mpc          SpaceFixedTimeMPC and SpacePlan: the fixed-time meeting OCP
space_rti          the real-time iteration: Gauss-Newton QP steps by HPIPM from the shifted last plan
space_free_time    SpaceFreeTimeMPC: T a decision variable (way (a))
space_prediction   the ball's predicted flight as the planners read it: BallPrediction, BallisticFlight
space_meeting      the scan over meeting times (way (b)), choose_meeting, the receding horizon
space_reach        the reach test along a flight, MeetingReason
space_feasibility  check_meeting with reasons, and the all-knowing bound
space_bench        the 7-DOF solve's speed by back-end (IPOPT, fatrop, each compiled or not, the RTI), for bench
space_table        lesson 12's table: (a) the free-time OCP against (b) the scan, on the same throws
"""

from lesson_lib.core.dynamics import double_integrator_step
from lesson_lib.mpc.backends import BACKENDS, DEFAULT_BACKEND, Backend, ParametricNLP, solver_status
from lesson_lib.mpc.config import MPCConfig
from lesson_lib.mpc.fixed_time import FixedTimeMPC
from lesson_lib.mpc.free_time import FreeTimeMPC, FreeTimeResult, fit_coefficients_from_now
from lesson_lib.mpc.ocp import node_bounds, ocp_equalities
from lesson_lib.mpc.plans import NU, NX, MPCResult, pack, shifted_guess, straight_line_guess, unpack

__all__ = [
    "BACKENDS",
    "DEFAULT_BACKEND",
    "Backend",
    "ParametricNLP",
    "solver_status",
    "MPCConfig",
    "FixedTimeMPC",
    "FreeTimeMPC",
    "FreeTimeResult",
    "fit_coefficients_from_now",
    "node_bounds",
    "ocp_equalities",
    "NU",
    "NX",
    "MPCResult",
    "pack",
    "shifted_guess",
    "straight_line_guess",
    "unpack",
    "double_integrator_step",
]
