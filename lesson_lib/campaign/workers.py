"""Worker processes for a campaign: a pool that survives the death of a worker, stops cleanly
on a signal, and leaves no process behind.  Lesson 07 uses it through ``campaign``.

Why not ``concurrent.futures.ProcessPoolExecutor``: when one of its workers dies (killed, out
of memory, a crash in C code) the whole pool is broken and every pending result is lost,
and it cannot tell which task the dead worker was running.  Here each worker runs one chunk
of throws at a time and the parent knows which, so:

* a worker that dies takes only its chunk with it: the parent starts a new worker and
  re-runs those throws one by one; a throw whose worker dies a second time is recorded
  as ``worker_died`` with the exit status, and the campaign goes on;
* every worker asks the kernel to kill it when the parent dies (Linux ``PR_SET_PDEATHSIG``),
  and exits when its pipe closes, so none is orphaned;
* workers ignore SIGINT (Ctrl-C reaches the whole process group): the parent decides, and
  ``stop_on_signals`` turns SIGINT, SIGTERM and SIGHUP in the parent into ``Stopped``, after
  which the pool's ``close`` terminates the workers.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

__all__ = ["Stopped", "StopFlag", "stop_on_signals", "WorkerPool", "WorkerLost", "WorkerSetupFailed", "exit_status"]

PR_SET_PDEATHSIG = 1  # from <sys/prctl.h>
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class Stopped(BaseException):
    """The campaign was asked to stop by a signal (a BaseException, like KeyboardInterrupt,
    so that no ``except Exception`` on the way swallows it)."""

    def __init__(self, signal_name: str):
        super().__init__(signal_name)
        self.signal_name = signal_name

    @property
    def exit_code(self) -> int:
        """The shell's convention for a process ended by a signal: 128 + its number."""
        return 128 + int(getattr(signal, self.signal_name))


@dataclass
class StopFlag:
    """Set by ``stop_on_signals`` when a stop signal arrives: its name, else None.  Within
    ``held()`` the signal only sets the flag (the code there, a journal's write, runs to its
    end; check the flag after it)."""

    signal_name: str | None = None
    holding: bool = False

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        self.holding = True
        try:
            yield
        finally:
            self.holding = False


@contextlib.contextmanager
def stop_on_signals(in_process: bool = False) -> Iterator[StopFlag]:
    """Within the block, SIGINT, SIGTERM and SIGHUP set the flag it yields and raise
    ``Stopped`` in the main thread; the previous handlers come back afterwards.

    ``in_process``: the work runs in this process, in native code that polls for signals.
    CasADi's solvers do (``PyErr_CheckSignals``), and an exception raised there cannot get
    out: CasADi prints "KeyboardInterrupt" on stderr and the solve's call fails with a
    SystemError, which the loop records as the throw's error.  So the handler only sets the
    flag and leaves a profile hook (``sys.setprofile``) that raises ``Stopped`` at the next
    call or return of Python code, once the native call is over.  Without it (the work is in
    other processes and this one waits for them) the handler raises at once, which also
    ends the wait.

    Check the flag too: an exception raised in code that swallows it (a ``__del__``) is
    lost, and the flag is then the only trace of the signal.  Outside the main thread it
    installs nothing."""
    import threading

    flag = StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def raise_in_python(frame: Any, event: str, arg: Any) -> None:
        """The profile hook: the first event that is not the handler's own return raises
        (a hook that raises is removed by Python); none while the flag is held."""
        if frame.f_code is handler.__code__ or flag.holding:
            return
        raise Stopped(flag.signal_name or "SIGTERM")

    def handler(signum: int, frame: Any) -> None:
        flag.signal_name = signal.Signals(signum).name
        if flag.holding:
            return
        if in_process:
            sys.setprofile(raise_in_python)
        else:
            raise Stopped(flag.signal_name)

    previous, profile = {}, sys.getprofile()
    for name in STOP_SIGNALS:
        if hasattr(signal, name):
            previous[name] = signal.signal(getattr(signal, name), handler)
    try:
        yield flag
    finally:
        for name, old in previous.items():
            signal.signal(getattr(signal, name), old)
        if sys.getprofile() is raise_in_python:  # a signal came and nothing was called since
            sys.setprofile(profile)


def exit_status(code: int | None) -> str:
    """A process's exit code in words: "killed by SIGKILL", "exit code 3"."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to SIGKILL this process when its parent dies; exit now if it already has."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the closed pipe still ends the worker
        pass
    if os.getppid() != parent_pid:
        os._exit(1)


def _worker_main(conn: Connection, parent_pid: int, setup: Callable[[], Any], run: Callable[[Any, Any], Any]) -> None:
    """A worker: build its state once with ``setup()``, then answer each task with
    ``run(state, task)`` until the pipe closes or None arrives."""
    _die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_DFL)
    try:
        state = setup()
    except Exception:
        conn.send(("setup_failed", traceback.format_exc(limit=5)))
        return
    conn.send(("ready", None))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        conn.send(("done", run(state, task)))


class WorkerSetupFailed(RuntimeError):
    """A worker could not build its state (the same would fail in every worker)."""


@dataclass
class WorkerLost:
    """An item whose worker died twice while running it, and how the worker ended."""

    item: Any
    status: str


@dataclass
class _Worker:
    process: Any
    conn: Connection
    task: list[Any] | None = None
    retry: bool = False


class WorkerPool:
    """``n`` processes, each with its own state from ``setup()``, running
    ``run(state, items)`` on lists of items.  ``imap(items, chunk)`` yields
    ``(item_results, lost)`` as chunks finish: the results of ``run`` for a chunk, and a
    ``WorkerLost`` for an item whose worker died twice."""

    def __init__(self, n: int, setup: Callable[[], Any], run: Callable[[Any, list[Any]], list[Any]]):
        if n < 1:
            raise ValueError(f"a pool needs at least one worker, got {n}")
        self.n, self.setup, self.run = n, setup, run
        self.context = multiprocessing.get_context()
        self.workers: list[_Worker] = []

    # ------------------------------------------------------------ processes
    def _start(self, k: int) -> None:
        """Start k workers side by side, and wait until each has built its state."""
        new = []
        for _ in range(k):
            parent, child = self.context.Pipe(duplex=True)
            process = self.context.Process(
                target=_worker_main, args=(child, os.getpid(), self.setup, self.run), daemon=True
            )
            process.start()
            child.close()
            new.append(_Worker(process, parent))
            self.workers.append(new[-1])  # so that close() stops it, whatever happens next
        for worker in new:
            try:
                kind, detail = worker.conn.recv()
            except (EOFError, OSError):
                worker.process.join(5)
                status = exit_status(worker.process.exitcode)
                raise WorkerSetupFailed(f"a worker process ended while starting ({status})") from None
            if kind != "ready":
                raise WorkerSetupFailed(f"a worker could not start:\n{detail}")

    def close(self) -> None:
        """Stop every worker (terminate, then kill what is left) and wait for them."""
        for w in self.workers:
            with contextlib.suppress(OSError):
                w.conn.close()
            if w.process.is_alive():
                w.process.terminate()
        for w in self.workers:
            w.process.join(2.0)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(2.0)
        self.workers = []

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ work
    def imap(self, items: Iterable[Any], chunk: int) -> Iterator[tuple[list[Any], list[WorkerLost]]]:
        """Run every item; yield each finished chunk's results (and lost items) as they come."""
        source = iter(items)
        retries: deque[Any] = deque()  # items of a chunk whose worker died: re-run one by one

        def next_task() -> tuple[list[Any], bool] | None:
            if retries:
                return [retries.popleft()], True
            part = [item for _, item in zip(range(chunk), source, strict=False)]
            return (part, False) if part else None

        exhausted = False
        first = next_task()
        if first is None:
            return
        pending: deque[tuple[list[Any], bool]] = deque([first])
        while True:
            idle = [w for w in self.workers if w.task is None]
            while not exhausted and len(pending) < len(idle) + self.n - len(self.workers):
                task = next_task()
                if task is None:
                    exhausted = True
                    break
                pending.append(task)
            if pending and len(self.workers) < self.n:
                self._start(min(self.n - len(self.workers), len(pending) - len(idle)))
                idle = [w for w in self.workers if w.task is None]
            while pending and idle:
                worker = idle.pop()
                worker.task, worker.retry = pending.popleft()
                worker.conn.send(worker.task)
            busy = [w for w in self.workers if w.task is not None]
            if not busy:  # nothing left to run, nothing to retry
                return
            ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
            for w in busy:
                if w.conn not in ready and w.process.sentinel not in ready:
                    continue
                try:
                    if w.conn.poll():
                        _, results = w.conn.recv()
                        w.task = None
                        yield results, []
                        continue
                except (EOFError, OSError):
                    pass
                yield [], self._bury(w, retries)
                if retries:
                    exhausted = False

    def _bury(self, w: _Worker, retries: deque[Any]) -> list[WorkerLost]:
        """A worker died: forget it, queue its chunk's items for a retry each, and report
        the items that were already a retry."""
        w.process.join(5)
        status = exit_status(w.process.exitcode)
        with contextlib.suppress(OSError):
            w.conn.close()
        self.workers.remove(w)
        task = w.task or []
        if w.retry:
            return [WorkerLost(item, status) for item in task]
        retries.extend(task)
        return []


def chunk_size(n_items: int, n_workers: int, largest: int = 8) -> int:
    """Chunks small enough to spread the work (four per worker) and to lose little when a
    worker dies; at most ``largest`` items."""
    return max(1, min(largest, -(-n_items // (4 * n_workers))))
