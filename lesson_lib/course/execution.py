"""The lessons executed for the site: each notebook in a Python process of its own, two at a
time, a hung cell given a second run in a fresh kernel (``site.build_site`` calls them)."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

CELL_TIMEOUT_S = {"full": 900, "test": 120}  # a cell of the full sweeps takes minutes; in test mode, seconds
ATTEMPTS = 2  # a notebook whose cell times out is run once more, in a fresh kernel (see execute_notebook)


class SiteError(RuntimeError):
    """The site could not be built; the message says which step and why."""


def execute_notebook(src: Path, dst: Path, full: bool) -> None:
    """Run ``src`` top to bottom in a fresh kernel (in its own folder, as a student would)
    and write it with its outputs to ``dst``; a cell that raises stops the build.  The
    kernel gets test mode (or not) in its own environment.

    A cell that outlives its time limit is a hang, not a result: the notebook is run once
    more in a fresh kernel, and a second hang stops the build.  (Executing lesson 01 has
    now and then stopped with its kernel idle and the client still waiting, a message
    lost between the two; a fresh kernel has always finished it.)"""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    env = dict(os.environ, LESSON_LIB_TEST_MODE="0" if full else "1")
    # a student's kernel: one that inherits pytest's marker stops forwarding C-level output
    # (ipykernel), and lesson 01 then never finished when the site was built from the tests
    env.pop("PYTEST_CURRENT_TEST", None)
    limit = CELL_TIMEOUT_S["full" if full else "test"]
    for attempt in range(1, ATTEMPTS + 1):
        nb = nbformat.read(src, as_version=4)
        client = NotebookClient(
            nb, timeout=limit, kernel_name="python3", resources={"metadata": {"path": str(src.parent)}}
        )
        try:
            client.execute(env=env)
            break
        except CellExecutionError as exc:
            last = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip().splitlines()[-1]  # without the terminal's colours
            raise SiteError(f"{src.name} failed while executing: {last}") from None
        except (CellTimeoutError, DeadKernelError) as exc:
            what = "its kernel died" if isinstance(exc, DeadKernelError) else f"a cell did not finish in {limit} s"
            if attempt == ATTEMPTS:
                raise SiteError(f"{src.name}: {what}, twice") from None
            print(f"site: {src.name}: {what}; running it again", file=sys.stderr, flush=True)
    nbformat.write(nb, dst)


def execute_all(paths: Sequence[Path], folder: Path, full: bool, workers: int) -> None:
    """``execute_notebook`` for each of ``paths`` into ``folder``, ``workers`` at a time, each
    in a Python process of its own (``python -m lesson_lib.course.execution NOTEBOOK OUT``) with a
    student's environment: nothing of the process that builds (a test runner, say) reaches
    the kernels.  What each prints goes to a file, so that none can block on a full pipe.

    A slot that frees is refilled at once.  The first failure stops the others and is
    reported, with its error or the end of what its process printed; an exception here (a
    signal, say) stops them too: no process is left running."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    pending = list(paths)
    running: dict[Path, tuple[subprocess.Popen, Any]] = {}
    failures: dict[Path, str] = {}
    try:
        while running or (pending and not failures):
            while pending and not failures and len(running) < max(1, workers):
                path = pending.pop(0)
                cmd = [sys.executable, "-m", "lesson_lib.course.execution", str(path), str(folder / path.name)]
                log = tempfile.TemporaryFile("w+")
                proc = subprocess.Popen(
                    cmd + (["--full"] if full else []),
                    env=env,
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=log,
                    start_new_session=True,  # a signal meant for the build reaches it only through _stop
                )
                running[path] = (proc, log)
            time.sleep(0.1)
            for path, (proc, log) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[path]
                with log:
                    log.seek(0)
                    printed = log.read()
                said = [ln.removeprefix("site: ") for ln in printed.splitlines() if ln.startswith("site: ")]
                if proc.returncode != 0:
                    tail = "\n".join(printed.strip().splitlines()[-15:])
                    failures[path] = said[-1] if said else f"{path.name}: exit code {proc.returncode}:\n{tail}"
                else:
                    for line in said:  # what went wrong on the way (a hang, run again)
                        print(f"site: {line}", file=sys.stderr)
            if failures:  # the others are stopped, not failed: they are not reported
                for proc, log in running.values():
                    _stop(proc)
                    log.close()
                running.clear()
    finally:
        for proc, log in running.values():
            _stop(proc)
            log.close()
    for path in paths:  # in the order given, if two ended failing in the same round
        if path in failures:
            raise SiteError(failures[path])


def _stop(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """End a notebook's process: SIGINT first (nbclient then shuts its kernel down), and
    SIGKILL for its whole process group if it is still there after ``grace_s``."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _execute_one(argv: Sequence[str]) -> int:
    """``python -m lesson_lib.course.execution NOTEBOOK OUT [--full]``: one notebook executed, for
    ``execute_all``; a failure is printed as its last line."""
    (*paths,) = [a for a in argv if a != "--full"]
    try:
        execute_notebook(Path(paths[0]), Path(paths[1]), "--full" in argv)
    except SiteError as exc:
        print(f"site: {exc}", flush=True)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(_execute_one(sys.argv[1:]))
