"""The simulated world and the truth: only these modules read the simulator.

sim          the PyBullet world (240 Hz): the arm, the ball, state reads, motor commands
motors       torque-limited motors: computed torque (inverse dynamics + PD) or plain PD
referee      the true crossing, the miss, the verdict, the all-knowing bound
catch_judge  whether the ball stayed in the catcher's cup (lesson 11)
"""
