"""Building and running the autograders: the exercises and where their notebooks are
(``EXERCISES``, ``exercises_dir``, ``master_path``, ``student_path``), ``otter assign`` on the
masters (the student notebooks, the autograder zips), and one submission graded in a confined
child process (``grade_submission``, which gives its ``SubmissionGrade``)."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import sandbox

EXERCISES = (
    "01_forward_kinematics",
    "02_plane_crossing",
    "03_estimator",
    "04_ocp_dynamics_constraints",
    "05_fixed_horizon_feasibility",
    "06_receding_horizon",
    "09_kalman_filter",
    "10_real_robot",
    "11_catching",
)


def exercises_dir() -> Path:
    """The repository's exercises/ folder (``LESSON_LIB_EXERCISES`` overrides it)."""
    env = os.environ.get("LESSON_LIB_EXERCISES")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "exercises"


def master_path(name: str) -> Path:
    return exercises_dir() / "masters" / f"{name}.ipynb"


def student_path(name: str) -> Path:
    return exercises_dir() / "student" / f"{name}.ipynb"


# ============================================================ instructor: assign
def _normalise_notebook(nb: Any) -> Any:
    """Deterministic cell ids and no outputs/execution counts, so regenerating a student
    notebook from an unchanged master gives the same file."""
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"{i:03d}"
        if cell.cell_type == "code":
            cell["outputs"], cell["execution_count"] = [], None
    return nb


def otter_assign(master: Path, dist: Path) -> None:
    """``otter assign MASTER DIST`` (quietly); raises with otter's output if it fails."""
    dist.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        [sys.executable, "-m", "otter", "assign", str(master), str(dist)], capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise RuntimeError(f"otter assign {master.name} failed:\n{proc.stdout}\n{proc.stderr}")


def make_student_notebooks(
    out_dir: Path | None = None, names: Sequence[str] = EXERCISES, workers: int = 2
) -> list[Path]:
    """Student notebooks from the masters, into ``out_dir`` (default exercises/student/)."""
    import nbformat

    out_dir = Path(out_dir) if out_dir is not None else exercises_dir() / "student"
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            list(pool.map(lambda name: otter_assign(master_path(name), Path(tmp) / name), names))
        written = []
        for name in names:
            nb = nbformat.read(Path(tmp) / name / "student" / f"{name}.ipynb", as_version=4)
            target = out_dir / f"{name}.ipynb"
            nbformat.write(_normalise_notebook(nb), target)
            written.append(target)
    return written


def make_autograders(out_dir: Path, names: Sequence[str] = EXERCISES, workers: int = 2) -> dict[str, Path]:
    """One autograder zip (and the solution and student notebooks otter made) per exercise,
    in out_dir/NAME/."""

    def build(name: str) -> Path:
        dist = Path(out_dir) / name
        if dist.exists():
            shutil.rmtree(dist)
        otter_assign(master_path(name), dist)
        (zip_path,) = sorted((dist / "autograder").glob("*.zip"))
        final = dist / f"{name}-autograder.zip"
        shutil.move(str(zip_path), final)
        return final

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        return dict(zip(names, pool.map(build, names), strict=False))


# ============================================================ instructor: grade
@dataclass
class SubmissionGrade:
    """One graded notebook: points per question, total, and what went wrong."""

    submission: str
    exercise: str
    status: str  # graded | error | timeout | unreadable | skipped
    points: dict[str, float] = field(default_factory=dict)
    possible: dict[str, float] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def total(self) -> float:
        return float(sum(self.points.values()))

    @property
    def total_possible(self) -> float:
        return float(sum(self.possible.values()))


def question_points(name: str) -> dict[str, float]:
    """The automatically graded questions of an exercise and their points, read from its
    master (its written questions, ``manual: true``, are marked by hand: ``written``)."""
    import nbformat
    import yaml

    nb = nbformat.read(master_path(name), as_version=4)
    out = {}
    for cell in nb.cells:
        src = cell.source.lstrip()
        if cell.cell_type == "raw" and src.upper().startswith("# BEGIN QUESTION"):
            cfg = yaml.safe_load("\n".join(src.splitlines()[1:])) or {}
            if not cfg.get("manual"):
                out[str(cfg["name"])] = float(cfg.get("points", 1))
    return out


def _grade_one_child(zip_path: str, submission: str, out_json: str, cell_timeout: float) -> int:
    """Runs in a child process: ``otter run`` on one notebook, each cell limited to
    ``cell_timeout`` seconds (then interrupted, and grading goes on), results to JSON."""
    import nbconvert.preprocessors as preprocessors

    base = preprocessors.ExecutePreprocessor

    class TimedExecutePreprocessor(base):  # type: ignore[misc, valid-type]
        def __init__(self, **kw: Any):
            super().__init__(**kw)
            self.timeout = int(max(1, cell_timeout))
            self.interrupt_on_timeout = True

    preprocessors.ExecutePreprocessor = TimedExecutePreprocessor
    from otter.run import main as otter_run

    with contextlib.redirect_stdout(sys.stderr):
        results = otter_run(submission, autograder=zip_path, output_dir=None, no_logo=True)
    out: dict[str, Any] = {"points": {}, "possible": {}, "failures": {}, "errors": []}
    if results.has_catastrophic_failure():
        out["errors"].append(f"grading failed: {results.catastrophic_error}")
    for name, tf in results.results.items():
        out["points"][name] = float(tf.score)
        out["possible"][name] = float(tf.possible)
        failed = [r.message for r in tf.test_case_results if not r.passed]
        if failed:
            out["failures"][name] = _first_failure(failed[0])
    nb = getattr(results, "notebook", None)
    for cell in nb.cells if nb is not None else []:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "error":
                out["errors"].append(f"{o.get('ename')}: {o.get('evalue')}"[:300])
    Path(out_json).write_text(json.dumps(out))
    return 0


def _first_failure(message: str) -> str:
    """The error line of an otter failure message (drops its 'Error at line N' preamble)."""
    lines = [ln.strip() for ln in message.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if "Error:" in ln or ln.startswith("AssertionError"):
            return ln.split("Error: ", 1)[-1] if ln.startswith("AssertionError") else ln
    return lines[-1] if lines else message


def notebook_problem(path: Path) -> str | None:
    """None when the file is a notebook the grader can run; else what is wrong with it."""
    try:
        nb = nbformat_reads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        return f"cannot read it: {exc}"
    except Exception as exc:  # nbformat raises many kinds for a malformed file
        return f"not a notebook: {type(exc).__name__}: {str(exc)[:200]}"
    if not isinstance(nb.get("metadata"), dict) or not isinstance(nb.get("cells"), list):
        return "not a notebook: it needs a 'cells' list and a 'metadata' object"
    return None


def nbformat_reads(text: str) -> Any:
    """The notebook in ``text``, validated (raises for anything that is not one)."""
    import nbformat

    data = json.loads(text)
    if not isinstance(data, dict) or not isinstance(data.get("metadata"), dict):
        raise ValueError("not a notebook: its JSON must be an object with a 'metadata' object")
    nb = nbformat.reads(text, as_version=4)
    nbformat.validate(nb)
    return nb


def grade_submission(
    path: Path, exercise: str, zip_path: Path, timeout: float, confined: bool = True
) -> SubmissionGrade:
    """Grade one notebook in a child process with a wall-clock limit; never raises.  With
    ``confined`` (the default) the child runs in the sandbox (``sandbox``): it sees the
    submission and the autograder read-only, writes only its result file, has no network,
    and dies with everything it started."""
    grade = SubmissionGrade(
        str(path),
        exercise,
        "graded",
        points={q: 0.0 for q in question_points(exercise)},
        possible=question_points(exercise),
    )
    problem = notebook_problem(path)
    if problem is not None:
        grade.status = "unreadable"
        grade.errors.append(problem)
        return grade
    cell_timeout = max(10.0, timeout / 4)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lesson_lib_grade_") as tmp:
        out_json, stdout, stderr = (Path(tmp) / n for n in ("result.json", "stdout.txt", "stderr.txt"))
        out_json.touch()
        # otter wants exactly one notebook per submission folder and reads it by its name
        sub_copy = Path(tmp) / f"{exercise}.ipynb"
        _copy_with_standard_kernel(path, sub_copy)
        if confined:
            where = "/tmp/submission"
            argv = [sys.executable, "-m", "lesson_lib.grading", "_grade-one"]
            argv += [f"{where}/autograder.zip", f"{where}/{sub_copy.name}", f"{where}/result.json", str(cell_timeout)]
            cmd = sandbox.command(
                argv,
                where,
                inputs={"autograder.zip": zip_path, sub_copy.name: sub_copy},
                outputs={"result.json": out_json},
                env=_sandbox_env(),
                hide=[exercises_dir() / "masters"],
                keep=[Path(__file__).resolve().parents[2], Path(sys.prefix), Path(sys.base_prefix)],
            )
            limits = sandbox.Limits(cpu_seconds=int(timeout) + 60)
            preexec = sandbox.apply_limits(limits)
            popen: dict[str, Any] = {"preexec_fn": preexec, "cwd": tmp}
        else:
            cmd = [sys.executable, "-m", "lesson_lib.grading", "_grade-one"]
            cmd += [str(zip_path), str(sub_copy), str(out_json), str(cell_timeout)]
            env = dict(os.environ, PYTHONWARNINGS="ignore")
            popen = {"start_new_session": True, "env": env, "cwd": tmp}
        with open(stdout, "wb") as out, open(stderr, "wb") as err:
            proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, **popen)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                _kill_group(proc)
                grade.status = "timeout"
                grade.errors.append(f"the submission ran past the {timeout:g} s limit and was stopped")
                grade.seconds = time.perf_counter() - start
                return grade
        _kill_group(proc)  # anything it left behind outside a sandbox goes with it
        grade.seconds = time.perf_counter() - start
        data = _read_result(out_json)
        if proc.returncode != 0 or data is None:
            grade.status = "error"
            text = stderr.read_bytes()[-20000:].decode(errors="replace")
            tail = [ln for ln in text.splitlines() if ln.strip()][-3:]
            grade.errors.append("the grader could not run this notebook: " + " | ".join(tail))
            return grade
    # the grader knows each question's points: a result file cannot add questions or points
    grade.points.update(
        {q: min(max(v, 0.0), grade.possible[q]) for q, v in data["points"].items() if q in grade.possible}
    )
    grade.failures, grade.errors = data["failures"], data["errors"]
    if any(e.startswith("grading failed") for e in grade.errors):
        grade.status = "error"
    return grade


def _sandbox_env() -> dict[str, str]:
    """The whole environment of a confined grading run: its own home and temporary folder,
    the interpreter's folder on PATH, and lesson_lib importable from where it is."""
    package_root = str(Path(__file__).resolve().parents[2])
    bin_dir = str(Path(sys.executable).parent)
    return {
        "HOME": "/tmp",
        "TMPDIR": "/tmp",
        "PATH": f"{bin_dir}:/usr/local/bin:/usr/bin:/bin",
        "PYTHONPATH": package_root,
        "PYTHONWARNINGS": "ignore",
        "LANG": "C.UTF-8",
    }


def _read_result(path: Path) -> dict[str, Any] | None:
    """The child's result file, if it is one: points and possible as numbers, failures as
    strings, errors as a list of strings (anything else: None)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8")[:1_000_000])
        points = {str(q): float(v) for q, v in data["points"].items()}
        failures = {str(q): str(m)[:1000] for q, m in data["failures"].items()}
        errors = [str(e)[:1000] for e in data["errors"]][:50]
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    return {"points": points, "failures": failures, "errors": errors}


def _copy_with_standard_kernel(src: Path, dst: Path) -> None:
    """Copy a submission, pointing it at the grader's own "python3" kernel (a student's
    Jupyter may have saved the name of a kernel this machine does not have)."""
    try:
        nb = json.loads(Path(src).read_text(encoding="utf-8"))
        nb.setdefault("metadata", {})["kernelspec"] = {
            "name": "python3",
            "display_name": "Python 3",
            "language": "python",
        }
        Path(dst).write_text(json.dumps(nb), encoding="utf-8")
    except (OSError, ValueError, AttributeError):
        shutil.copy(src, dst)  # not JSON: let otter report what is wrong with it


def _kill_group(proc: subprocess.Popen) -> None:
    """Stop the grading child and the kernel it started (its own process group)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()
