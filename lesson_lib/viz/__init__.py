"""Pictures of the lessons: meshcat scenes and animations (``meshcat_scene``) and the
matplotlib figures the notebooks share (``plots``).  The visualiser only reads what the
rest of lesson_lib produces (the ArmModel, Episode records); it changes nothing.
``live`` shows the scene live in a running kernel instead: a meshcat server, joint sliders.

Importing this package loads PyBullet through ``lesson_lib.world.sim``, which silences PyBullet's
build banner (it redirects file descriptor 2 while PyBullet is imported, which also works in
a Jupyter kernel).
"""

from __future__ import annotations

from lesson_lib.world import sim as _sim  # noqa: F401  (imports PyBullet quietly)
