"""lesson_lib: the library of the course "Intercepting a thrown ball with a planar arm and
model predictive control".

The pipeline, one module a stage:

    robot        the arm from its URDF: FK (NumPy and CasADi), Jacobian, IK, reachable set
    ballistics   the ball in flight, PyBullet's integrator, the plane crossing
    estimation   least-squares fit of noisy observations, the predicted crossing
    feasibility  can this throw be intercepted from this state, and why not
    mpc          fixed-time and free-time MPC, solver back-ends, warm starts
    sim          the PyBullet world: arm, ball, stepping, state, motors
    controller   the receding-horizon loop and its Episode record
    campaign     many throws, outcomes, summary tables
"""
from .robot import ArmModel, IKResult, JointLimits, load_arm, urdf_path

__version__ = "0.1.0"
__all__ = ["ArmModel", "IKResult", "JointLimits", "load_arm", "urdf_path", "__version__"]
