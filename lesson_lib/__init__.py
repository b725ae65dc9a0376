"""lesson_lib: the library of the course "Intercepting a thrown ball with a planar arm and
model predictive control".

Each file is one role; data flows one way (the README's "Architecture" section):

    scenarios    the set-up's constants: start pose, demo throw, throw distribution, radii, window
    outcomes     the vocabulary of results: Outcome and Reason
    robot        the arm from its URDF: FK (NumPy and CasADi), Jacobian, IK, reachable set
    dynamics     the joints' double integrator: one step, rollouts, the reachable interval
    ballistics   the ball in flight, PyBullet's integrator, the plane crossing (and its interpolation)
    observer     the sensor: noisy observations of the ball
    estimation   least-squares fit, the predicted crossing and its uncertainty, the Estimator protocol
    kalman       the recursive estimator: the Kalman filter in information form (equals the batch fit)
    drag_fit     an estimator whose model has air drag: nonlinear least squares on the ball's state
    feasibility  can this throw be intercepted from this state, and why not
    mpc/         one OCP transcription; fixed-time, closest-approach and free-time MPC; solver back-ends
    control      the interceptor: decide (the write-up's window, or early under uncertainty), re-plan,
                 command; it never sees the simulator
    referee      the truth: the true crossing, the miss, the verdict
    catching     the catch judge: did the ball stay in the catcher's cup (judged from the simulator)
    episode      the record of a throw, its JSON row and its report
    config       LoopConfig, the loop's schedule, and the named policies
    loop         wires world, observer, controller and referee for one throw after another
    sim          the PyBullet world: arm, ball, stepping, state, motors (velocity or torque)
    motors       torque-limited motors: computed torque (inverse dynamics + PD) or plain PD
    campaign     many throws, serial or parallel; the summary (and the all-knowing bound)
    workers      worker processes that survive a worker's death and stop cleanly on a signal
    bench        speed of the back-ends, the loop and campaigns
    site         the course as a static website: the lessons executed, then built by Sphinx with myst-nb
    viz/         plots, meshcat scenes and animations, the classroom panel (read records only)
    grading/     the exercises' checks (one module each), adapters, grading runs and the instructor's commands
    sandbox      the confined process a submission runs in (bubblewrap: no network, read-only files)
    arguments    the command line's argument checks (one-line errors, exit code 2)
    files        output files checked before the work and written atomically
    testmode     the one switch that shortens long sweeps when notebooks run under the tests
"""

from .robot import ArmModel, IKResult, JointLimits, load_arm, urdf_path

__version__ = "0.1.0"
__all__ = ["ArmModel", "IKResult", "JointLimits", "load_arm", "urdf_path", "__version__"]
