"""How the controller sees the ball.  Lessons 02 and 10.

observer  the sensor's noisy observations of the ball
camera    the camera's rate, delay and lost frames, and CameraConfig, its part of LoopConfig
"""
