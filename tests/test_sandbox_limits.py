"""The sandbox's limits on a whole run, measured on real processes under bubblewrap: the
memory of all its processes together (a memory control group, where the grader is root and
the machine has the controller), beside the per-process address-space limit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from lesson_lib.grading import sandbox

pytestmark = pytest.mark.skipif(
    sandbox.unavailable() is not None, reason=f"no sandbox here: {sandbox.unavailable()} (.ci/run installs it)"
)

# three processes, each holding 200 MB (well under the 4 GB address space each may have)
THREE_HOLDERS = """
import os, time
pids = []
for _ in range(3):
    pid = os.fork()
    if pid == 0:
        block = bytearray(200 * 1024**2)
        for i in range(0, len(block), 4096):
            block[i] = 1
        time.sleep(3)
        os._exit(0)
    pids.append(pid)
codes = [os.waitpid(p, 0)[1] for p in pids]
print("children", codes)
raise SystemExit(0 if all(c == 0 for c in codes) else 9)
"""


def _run(limits: sandbox.Limits) -> int:
    argv = [sys.executable, "-c", THREE_HOLDERS]
    keep = [Path(sys.executable).parent.parent, Path(sys.prefix), Path(sys.base_prefix)]
    cmd = sandbox.command(argv, limits=limits, env={"PATH": "/usr/bin:/bin"}, keep=keep)
    with sandbox.control_groups(limits) as groups:
        if not groups:
            pytest.skip("no writable memory control group here (the grader is not root, or no controller)")
        done = subprocess.run(cmd, preexec_fn=sandbox.apply_limits(limits, groups), capture_output=True, timeout=120)
    return done.returncode


def test_the_memory_of_all_a_runs_processes_is_limited_together():
    """600 MB in three processes: within a 1.5 GB limit they all finish; under a 400 MB limit
    for the run as a whole, some are killed, though each alone is far below its own limit."""
    assert _run(sandbox.Limits(total_memory_bytes=1536 * 1024**2)) == 0
    assert _run(sandbox.Limits(total_memory_bytes=400 * 1024**2)) != 0
