"""``python -m lesson_lib.grading``: the instructor's commands (``batch.main``); a submission's
confined process comes in here too (``_serve``, ``serve.main``)."""

from __future__ import annotations

import sys

if __name__ == "__main__":
    if sys.argv[1:2] == ["_serve"]:
        from lesson_lib.grading.serve import main as serve

        sys.exit(serve(sys.argv[2:]))
    from lesson_lib.grading.batch import main

    sys.exit(main())
