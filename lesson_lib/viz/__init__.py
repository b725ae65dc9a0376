"""Pictures of the lessons: meshcat scenes and animations (``meshcat_scene``) and the
matplotlib figures the notebooks share (``plots``).  The visualiser only reads what the
rest of lesson_lib produces (the ArmModel, Episode records); it changes nothing.

Importing this package first also loads PyBullet, through ``lesson_lib.sim``, with its build
banner silenced (``sim`` redirects file descriptor 2 itself while PyBullet is imported, which
also works in a Jupyter kernel), so a notebook's first cell prints nothing.
"""
from __future__ import annotations

from .. import sim as _sim  # noqa: F401  (imports PyBullet quietly)
