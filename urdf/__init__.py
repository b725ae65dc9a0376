"""URDF models of the course, shipped inside lesson_lib as package data.

The files live in the top-level ``urdf/`` folder of the repository; pyproject.toml maps
that folder to the package ``lesson_lib.urdf`` so that an installed lesson_lib finds them
from any working directory (see ``lesson_lib.robot.urdf_path``).
"""
