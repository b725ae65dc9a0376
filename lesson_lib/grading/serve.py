"""The submission's side of grading, run inside the sandbox: ``python -m lesson_lib.grading
_serve NOTEBOOK CELL_TIMEOUT [--pipelines]``.

It runs the notebook's code cells in order in one IPython shell (no kernel, no otter, no
check: the checks live in the grader), each cell stopped after CELL_TIMEOUT seconds, and
skips the otter cells and the pipeline cells (tagged ``otter_ignore``; ``--pipelines`` runs
them).  Then it answers the grader, one JSON line per request on its standard input
(``wire``): a call of one of the notebook's functions, or a symbolic evaluation
(``symbolic.ADAPTERS``), each under its own time limit, with the library's own answer to
that question sealed while it runs (``sealed_answers``).  What it answers is only ever data:
the grader decides what the data is worth.

The student's own output (print, plots, tracebacks) goes nowhere: standard output and error
are /dev/null while student code runs, and the protocol has its own descriptors.
"""

from __future__ import annotations

import contextlib
import inspect
import json
import os
import re
import signal
import sys
from collections.abc import Iterator
from typing import Any, BinaryIO

from lesson_lib.grading import wire

_SKIP = re.compile(r"otter\.Notebook\(|^\s*grader\.check(_all)?\(", re.M)


class CellTimeout(BaseException):
    """A cell or a call ran past its time limit (a BaseException: a student's ``except
    Exception`` cannot swallow it)."""


@contextlib.contextmanager
def _alarm(seconds: float) -> Iterator[None]:
    """CellTimeout after ``seconds``, and again every second after that (in case the code
    catches it and goes on)."""

    def expire(signum: int, frame: Any) -> None:
        raise CellTimeout()

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, max(0.01, seconds), 1.0)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class _NoGrader:
    """Stands for otter's ``grader`` in the notebook: its checks do nothing here."""

    def check(self, *args: Any, **kwargs: Any) -> None:
        return None

    def check_all(self, *args: Any, **kwargs: Any) -> None:
        return None


def code_cells(notebook: dict[str, Any], pipelines: bool) -> list[str]:
    """The sources of the code cells to run: all but otter's and (unless ``pipelines``) the
    pipeline cells."""
    out = []
    for cell in notebook.get("cells", []):
        if not isinstance(cell, dict) or cell.get("cell_type") != "code":
            continue
        src = cell.get("source", "")
        src = "".join(src) if isinstance(src, list) else str(src)
        meta = cell.get("metadata")
        tags = meta.get("tags", []) if isinstance(meta, dict) else []
        if _SKIP.search(src) or (not pipelines and isinstance(tags, list) and "otter_ignore" in tags):
            continue
        out.append(src)
    return out


def _shell() -> Any:
    from IPython.core.interactiveshell import InteractiveShell
    from traitlets.config import Config

    config = Config()
    config.HistoryManager.enabled = False
    shell = InteractiveShell.instance(config=config)
    shell.user_ns["grader"] = _NoGrader()
    return shell


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, CellTimeout):
        return "CellTimeout: the cell ran past its time limit and was stopped"
    try:
        return f"{type(exc).__name__}: {exc}"[:300]
    except Exception:  # a hostile __str__
        return type(exc).__name__[:80]


def run_cells(shell: Any, cells: list[str], cell_timeout: float) -> list[str]:
    """Run each cell; the errors they raised, in words."""
    errors = []
    for src in cells:
        try:
            with _alarm(cell_timeout):
                result = shell.run_cell(src, store_history=False)
            exc = result.error_before_exec or result.error_in_exec
        except BaseException as caught:  # a timeout between IPython's own handlers
            exc = caught
        if exc is not None:
            errors.append(_error_text(exc))
    return errors


def _functions(namespace: dict[str, Any]) -> list[str]:
    names = [n for n, v in list(namespace.items()) if isinstance(n, str) and not n.startswith("_") and callable(v)]
    return [n[:100] for n in names][:5000]


class SealedAnswer(Exception):
    """A library function that is the answer to the question being graded was called."""


def _sealed_stub(name: str, question: str) -> Any:
    def sealed(*args: Any, **kwargs: Any) -> Any:
        raise SealedAnswer(
            f"lesson_lib's {name} is sealed while {question} is graded: it is the library's answer to "
            "a question of this exercise, which asks you to write it yourself"
        )

    sealed.sealed = name  # type: ignore[attr-defined]  (a stub is never sealed again)
    return sealed


def _answer_names(exercise: str, question: str | None) -> frozenset[str]:
    """The library's names that answer ``question`` (all of the exercise's, for None or a
    name that is not a question)."""
    from lesson_lib.grading.delegation import LIBRARY_ANSWERS

    table = LIBRARY_ANSWERS.get(exercise, {})
    if question in table:
        return table[question][0]
    return frozenset().union(*(entry[0] for entry in table.values()))


def _seal(names: frozenset[str], question: str, namespace: dict[str, Any]) -> list[tuple[dict[str, Any], str, Any]]:
    """Replace every function of lesson_lib named in ``names`` by a stub that raises
    ``SealedAnswer``, in each loaded lesson_lib module and in ``namespace``; what was
    replaced (scope, key, original)."""
    modules = [m for n, m in list(sys.modules.items()) if n == "lesson_lib" or n.startswith("lesson_lib.")]
    originals: dict[int, Any] = {}
    for module in modules:
        for name in names:
            obj = getattr(module, "__dict__", {}).get(name)
            if inspect.isfunction(obj) and obj.__module__.startswith("lesson_lib") and not hasattr(obj, "sealed"):
                originals[id(obj)] = obj
    stubs = {i: _sealed_stub(obj.__name__, question) for i, obj in originals.items()}
    patched: list[tuple[dict[str, Any], str, Any]] = []
    for scope in [getattr(m, "__dict__", {}) for m in modules] + [namespace]:
        for key, value in list(scope.items()):
            if id(value) in originals and value is originals[id(value)]:
                patched.append((scope, key, value))
                scope[key] = stubs[id(value)]
    return patched


def seal_for_session(exercise: str, namespace: dict[str, Any]) -> int:
    """Before the notebook's cells run (and for good): every library function that answers
    one of the exercise's questions raises ``SealedAnswer``, so that no cell can keep a
    reference to the real one for later.  Not when the pipeline cells run, which drive the
    real library.  Returns how many bindings were sealed."""
    import lesson_lib.grading  # noqa: F401  (loads the modules that hold the answers)

    return len(_seal(_answer_names(exercise, None), "this exercise", namespace))


@contextlib.contextmanager
def sealed_answers(exercise: str, question: str, namespace: dict[str, Any]) -> Iterator[int]:
    """While ``question`` is called: every function of lesson_lib that is its answer
    (``delegation.LIBRARY_ANSWERS``), wherever it is bound (the library's modules and the
    notebook's own names), raises ``SealedAnswer`` instead.  Yields how many were sealed."""
    patched = _seal(_answer_names(exercise, question), question, namespace)
    try:
        yield len(patched)
    finally:
        for scope, key, value in patched:
            scope[key] = value


def answer(namespace: dict[str, Any], request: dict[str, Any], exercise: str = "") -> dict[str, Any]:
    """The reply to one request: ``ok`` with the result, ``raised`` with the exception's type
    and message, or ``timeout``.  The library's answers to the question are sealed meanwhile
    (``sealed_answers``)."""
    from lesson_lib.grading.symbolic import ADAPTERS

    fn = namespace.get(str(request.get("name")))
    args = wire.decode(request.get("args", []), trusted=True)
    kwargs = wire.decode(request.get("kwargs", {"dict": []}), trusted=True)
    seconds = float(request.get("seconds", 3.0))
    try:
        with _alarm(seconds), sealed_answers(exercise, str(request.get("name")), namespace):
            if request.get("op") == "symbolic":
                result = ADAPTERS[str(request["adapter"])](fn, *args, **kwargs)
            else:
                result = fn(*args, **kwargs)  # type: ignore[misc]
            try:
                encoded = wire.encode(result)
            except Exception as exc:
                encoded = {"other": type(result).__name__[:80], "repr": f"(could not be read: {_error_text(exc)})"}
    except CellTimeout:
        return {"timeout": True}
    except BaseException as exc:
        try:
            message = str(exc)[:1000]
        except Exception:
            message = "(its message could not be read)"
        return {"raised": {"type": type(exc).__name__[:80], "message": message}}
    return {"ok": encoded}


def _read_line(stream: BinaryIO) -> bytes:
    return stream.readline(wire.MAX_LINE_BYTES + 1)


def serve(notebook_path: str, cell_timeout: float, pipelines: bool = False, exercise: str = "") -> int:
    """Run the notebook, then answer requests until the grader closes standard input."""
    requests = os.fdopen(os.dup(0), "rb")
    replies = os.fdopen(os.dup(1), "wb", buffering=0)
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.environ.setdefault("MPLBACKEND", "Agg")
    with open(notebook_path, encoding="utf-8") as f:
        notebook = json.load(f)
    shell = _shell()
    if exercise and not pipelines:
        seal_for_session(exercise, shell.user_ns)
    errors = run_cells(shell, code_cells(notebook, pipelines), cell_timeout)
    namespace = shell.user_ns
    replies.write(wire.dumps({"ready": True, "functions": _functions(namespace), "errors": errors[:50]}))
    while True:
        line = _read_line(requests)
        if not line:
            return 0
        try:
            request = wire.loads(line)
            reply = answer(namespace, request, exercise)
        except (wire.WireError, KeyError, TypeError, ValueError) as exc:
            request, reply = {}, {"raised": {"type": "WireError", "message": str(exc)[:300]}}
        reply["id"] = request.get("id") if isinstance(request, dict) else None
        try:
            replies.write(wire.dumps(reply))
        except (ValueError, TypeError):  # not JSON after all (a hostile float subclass, say)
            replies.write(wire.dumps({"id": reply["id"], "raised": {"type": "WireError", "message": "unreadable"}}))


def main(argv: list[str]) -> int:
    """``NOTEBOOK CELL_TIMEOUT [--pipelines] [--exercise NAME]``."""
    notebook, cell_timeout, *rest = argv
    exercise = rest[rest.index("--exercise") + 1] if "--exercise" in rest[:-1] else ""
    return serve(notebook, float(cell_timeout), pipelines="--pipelines" in rest, exercise=exercise)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
