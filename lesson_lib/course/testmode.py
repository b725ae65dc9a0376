"""The one switch that shortens long sweeps when the notebooks run under the test runner.

Set the environment variable ``LESSON_LIB_TEST_MODE=1`` (CI does) and notebooks that sweep
many throws use fewer; the point of each lesson stays.  Nothing else reads this flag.
"""

from __future__ import annotations

import os

TEST_MODE: bool = os.environ.get("LESSON_LIB_TEST_MODE", "") not in ("", "0", "false", "False")


def sweep_size(full: int, test: int) -> int:
    """``full`` normally, ``test`` when running under the test runner."""
    return test if TEST_MODE else full
