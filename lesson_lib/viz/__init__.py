"""Pictures of the lessons: meshcat scenes and animations (``meshcat_scene``) and the
matplotlib figures the notebooks share (``plots``).  The visualiser only reads what the
rest of lesson_lib produces (the ArmModel, Episode records); it changes nothing.

Importing this package first also loads PyBullet with its build banner silenced in a
Jupyter kernel.  PyBullet prints the banner from C on file descriptor 2; ``lesson_lib.sim``
redirects the descriptor that ``sys.stderr.fileno()`` names, which in ipykernel is a copy
of the terminal's stderr, not descriptor 2 (ipykernel pipes descriptor 2 into the notebook),
so the banner would still reach the notebook.  Here descriptor 2 itself is redirected.
"""
from __future__ import annotations

import os
import sys


def _import_sim_quietly() -> None:
    if "lesson_lib.sim" in sys.modules:
        return
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2 at all: nothing can be printed there
        import lesson_lib.sim  # noqa: F401
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            import lesson_lib.sim  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(saved)


_import_sim_quietly()
