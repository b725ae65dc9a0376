"""lesson_lib: the library of the course "Intercepting a thrown ball with a planar arm and
model predictive control".

Each sub-package is one role; imports run one way, from the top of this list down
(``tests/test_structure.py`` holds it):

    cli/         the command line: sub-commands, their options, the argument checks
    course/      the course's website and the switch that shortens long sweeps under the tests
    grading/     the exercises' checks, the confined process a submission runs in, the gradebook
    campaign/    many throws (serial, worker processes, Dask), their summary and tables, the benchmark
    viz/         plots, meshcat scenes and animations, the classroom panel (read records only)
    loop/        the configuration, the loop that wires world, controller and referee, the episode record
    world/       the PyBullet world, the motors, the referee and the catch judge (the modules that read the truth)
    control/     the interceptor: decide, re-plan, command; it never sees the simulator
    mpc/         one OCP transcription; fixed-time, closest-approach, free-time and catching MPC;
                 solver back-ends; the feasibility check
    estimation/  the ball's trajectory from observations: batch fit, Kalman filter, drag model
    sensing/     the sensor: noisy observations, the camera's rate, delay and lost frames
    core/        the vocabulary: scenarios, outcomes, the URDF reader and the arm from its URDF,
                 dynamics, ballistics, files
"""

from lesson_lib.core.robot import ArmModel, IKResult, JointLimits, load_arm, urdf_path

__version__ = "0.1.0"
__all__ = ["ArmModel", "IKResult", "JointLimits", "load_arm", "urdf_path", "__version__"]
