"""``python -m lesson_lib.grading``: the instructor's commands (``batch.main``); the grader's
child process comes in here too (``_grade-one``)."""

from __future__ import annotations

import sys

from .batch import main

if __name__ == "__main__":
    sys.exit(main())
