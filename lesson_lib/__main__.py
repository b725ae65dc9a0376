"""``python -m lesson_lib``: the command line (``lesson_lib.cli.main``)."""

import sys

from lesson_lib.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
