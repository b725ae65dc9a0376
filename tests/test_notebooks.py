"""The notebooks: committed without outputs, and every one runs under nbval.

Run the lessons as CI does (about a minute or two on a laptop):

    LESSON_LIB_TEST_MODE=1 python -m pytest tests/test_notebooks.py

How the printed results are checked.  nbval compares a cell's outputs only against outputs
stored in the notebook, and the notebooks are committed without outputs (so that diffs stay
readable and students start clean).  The expected text of every cell marked
``# NBVAL_CHECK_OUTPUT`` therefore lives in ``notebooks/nbval_expected.json``; the test copies
the notebooks to a temporary folder, puts those expected outputs into the marked cells and
runs ``pytest --nbval-lax`` on the copies, with ``notebooks/nbval_sanitize.cfg`` for what
varies (timings, addresses).  The set-up cell of each notebook is also required to print
nothing.  The kernels forward what C code writes to descriptors 1 and 2, as JupyterLab's do
(``watching_kernel``; under pytest ipykernel otherwise does not), so PyBullet's build banner
would be seen; a separate test shows that loading PyBullet through lesson_lib keeps it out.
After a deliberate change of a lesson's results, regenerate the expected outputs with

    LESSON_LIB_TEST_MODE=1 python tests/test_notebooks.py --update

and review the diff of ``nbval_expected.json``.  Both take a choice of lessons: the
environment variable ``LESSON_LIB_LESSONS`` (numbers, comma-separated) runs only those under
nbval, and ``--update 12 13`` regenerates only their entries:

    LESSON_LIB_LESSONS=12 LESSON_LIB_TEST_MODE=1 python -m pytest tests/test_notebooks.py -k nbval
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
EXPECTED = NOTEBOOKS / "nbval_expected.json"
SANITIZE = NOTEBOOKS / "nbval_sanitize.cfg"
MARKER = "# NBVAL_CHECK_OUTPUT"
BUDGET_S = 360  # all notebooks together, in test mode


def notebook_paths() -> list[Path]:
    return sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))


def chosen_paths(numbers: list[str] | None) -> list[Path]:
    """The lessons whose two-digit numbers are given (all of them for None or an empty list);
    a number that names no lesson is an error, not an empty run."""
    paths = notebook_paths()
    wanted = [n.strip().zfill(2) for n in numbers or [] if n.strip()]
    if not wanted:
        return paths
    by_number = {p.stem[:2]: p for p in paths}
    unknown = [n for n in wanted if n not in by_number]
    if unknown:
        raise SystemExit(f"no lesson numbered {', '.join(unknown)}; the lessons are {', '.join(by_number)}")
    return [by_number[n] for n in sorted(set(wanted))]


def lessons_from_environment() -> list[Path]:
    return chosen_paths(os.environ.get("LESSON_LIB_LESSONS", "").split(","))


def test_the_lesson_choice_is_every_lesson_unless_numbers_are_given(monkeypatch):
    """Unset or empty, LESSON_LIB_LESSONS means every lesson (what CI runs); "12, 3" means
    lessons 03 and 12; a number that names no lesson stops the run."""
    every = notebook_paths()
    assert len(every) >= 13
    for unset in (None, "", " , "):
        if unset is None:
            monkeypatch.delenv("LESSON_LIB_LESSONS", raising=False)
        else:
            monkeypatch.setenv("LESSON_LIB_LESSONS", unset)
        assert lessons_from_environment() == every
    monkeypatch.setenv("LESSON_LIB_LESSONS", "12, 3")
    assert [p.stem[:2] for p in lessons_from_environment()] == ["03", "12"]
    monkeypatch.setenv("LESSON_LIB_LESSONS", "99")
    with pytest.raises(SystemExit, match="no lesson numbered 99"):
        lessons_from_environment()


def checked_cells(nb: nbformat.NotebookNode) -> list[nbformat.NotebookNode]:
    return [c for c in nb.cells if c.cell_type == "code" and c.source.lstrip().startswith(MARKER)]


def meshcat_servers(started_with: str | None = None) -> set[int]:
    """PIDs of running meshcat servers (``meshcat-server`` or ``meshcat.servers.zmqserver``).

    ``started_with``: only the servers whose environment holds this text (a server inherits
    the environment of whatever started it), so that a server another job on the machine
    runs is not taken for one the code under test left behind."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            if not ("meshcat-server" in cmdline or "meshcat.servers.zmqserver" in cmdline):
                continue
            if started_with is not None and started_with.encode() not in (entry / "environ").read_bytes():
                continue
        except OSError:
            continue
        found.add(int(entry.name))
    return found


# ------------------------------------------------------------------ committed state
def test_the_lessons_are_numbered_without_gaps() -> None:
    names = [p.stem for p in notebook_paths()]
    assert [n[:2] for n in names] == [f"{i:02d}" for i in range(len(names))], names


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_committed_without_outputs(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    dirty = [
        i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.outputs or c.execution_count is not None)
    ]
    assert not dirty, (
        f"{path.name}: cells {dirty} carry outputs or execution counts; clear them "
        f"(jupyter nbconvert --clear-output --inplace {path.name})"
    )


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_each_lesson_has_objectives_a_figure_checks_and_an_ending(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    assert nb.cells[0].cell_type == "markdown" and "Learning objectives" in nb.cells[0].source
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    assert "plt." in code or "plot_" in code, "no matplotlib figure"
    assert "assert " in code, "no assert cell"
    # an ending: the last text (past at most one closing code cell) points on: to an exercise
    # that exists, or says there is none
    ending = [c for c in nb.cells[-2:] if c.cell_type == "markdown"]
    assert ending, "the lesson ends without a closing text"
    text = ending[-1].source
    exercises = re.findall(r"exercises/student/(\w+)\.ipynb", text)
    assert exercises or "no exercise" in text.lower(), f"the ending points nowhere: {text[-200:]}"
    for name in exercises:
        assert (ROOT / "exercises" / "student" / f"{name}.ipynb").is_file(), f"the ending names a missing {name}"


def test_expected_outputs_match_the_marked_cells() -> None:
    expected = json.loads(EXPECTED.read_text())
    for path in notebook_paths():
        ids = {c.id for c in checked_cells(nbformat.read(path, as_version=4))}
        assert ids == set(expected.get(path.stem, {})), (
            f"{path.name}: marked cells {sorted(ids)} vs expected outputs {sorted(expected.get(path.stem, {}))}; "
            f"run `LESSON_LIB_TEST_MODE=1 python tests/test_notebooks.py --update`"
        )


# ------------------------------------------------------------------ running them
def run_cells(sources: list[str]) -> list[dict]:
    """Execute code cells in a fresh kernel of this environment; return all their outputs."""
    from nbclient import NotebookClient

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(src) for src in sources]
    under_pytest = os.environ.pop("PYTEST_CURRENT_TEST", None)  # see watching_kernel
    try:
        NotebookClient(nb, timeout=120, kernel_name="python3").execute()
    finally:
        if under_pytest is not None:
            os.environ["PYTEST_CURRENT_TEST"] = under_pytest
    return [o for c in nb.cells for o in c.outputs]


WATCHING_KERNEL = "lesson-lib-watchfd"


def watching_kernel(folder: Path) -> dict[str, str]:
    """A kernelspec (in ``folder``; returns the environment that finds it) whose kernel
    forwards what C code writes to descriptors 1 and 2, as a kernel in JupyterLab does.
    ipykernel stops watching those descriptors when PYTEST_CURRENT_TEST is in its
    environment, which a kernel started under pytest inherits: PyBullet's banner would
    then never reach the outputs these tests check."""
    launch = (
        "import os; os.environ.pop('PYTEST_CURRENT_TEST', None); "
        "from ipykernel.kernelapp import launch_new_instance; launch_new_instance()"
    )
    spec = folder / "kernels" / WATCHING_KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-c", launch, "-f", "{connection_file}"],
                "display_name": "lesson_lib tests",
                "language": "python",
            }
        )
    )
    return {"JUPYTER_PATH": str(folder)}


def setup_cell() -> str:
    nb = nbformat.read(notebook_paths()[1], as_version=4)
    return next(c.source for c in nb.cells if c.cell_type == "code")


@pytest.mark.timeout(300)
def test_pybullet_banner_stays_out_of_the_notebooks() -> None:
    """PyBullet prints "pybullet build time: ..." from C on descriptor 2, which ipykernel
    forwards to the notebook, late (hence the pause).  Loading it through lesson_lib, as the
    lessons do, keeps it out; a bare ``import pybullet`` in a fresh kernel shows it, which
    proves this check would see it."""
    banner, pause = "pybullet build time", "import time; time.sleep(1.0)"
    quiet = run_cells(
        [setup_cell(), "from lesson_lib.world.sim import World\nwith World(arm):\n    pass", pause, "print('done')"]
    )
    text = "".join(o.get("text", "") for o in quiet)
    assert banner not in text, text
    assert "done" in text  # the cells did run
    bare = run_cells(["import pybullet", pause, "print('done')"])
    assert banner in "".join(o.get("text", "") for o in bare)


def prepared_copies(folder: Path, paths: list[Path]) -> list[Path]:
    """Copies of the notebooks with the expected outputs in the marked cells, and the first
    code cell marked too (expected to print nothing)."""
    expected = json.loads(EXPECTED.read_text())
    copies = []
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        first = next(c for c in nb.cells if c.cell_type == "code")
        # What C code writes to a descriptor reaches the notebook a moment later; nbval drops
        # what arrives after its cell has finished, so the copy's set-up cell waits for it.
        first.source = (
            MARKER
            + "\n# (the set-up cell must print nothing; nbval reads the marker only alone on its line)\n"
            + first.source
            + "\nimport time as _time; _time.sleep(0.5)  # (test copy only)"
        )
        first.execution_count, first.outputs = 1, []
        for cell in checked_cells(nb):
            if cell is first:
                continue
            text = expected[path.stem][cell.id]
            cell.execution_count = 1
            cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text=text)] if text else []
        copy = folder / path.name
        nbformat.write(nb, copy)
        copies.append(copy)
    return copies


@pytest.mark.timeout(900)
def test_notebooks_run_under_nbval(tmp_path: Path) -> None:
    kernel_env = watching_kernel(tmp_path / "jupyter")  # the lessons' servers inherit it
    before = meshcat_servers(started_with=kernel_env["JUPYTER_PATH"])
    copies = prepared_copies(tmp_path, lessons_from_environment())
    env = dict(os.environ, LESSON_LIB_TEST_MODE="1", MPLBACKEND="agg", **kernel_env)
    start = time.perf_counter()
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "--nbval-lax",
            "--nbval-kernel-name",
            WATCHING_KERNEL,
            "--nbval-sanitize-with",
            str(SANITIZE),
            "-p",
            "no:cacheprovider",
            "-q",
            "-o",
            "addopts=",
            "-o",
            "testpaths=",
            "--rootdir",
            str(tmp_path),
            *map(str, copies),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    elapsed = time.perf_counter() - start
    assert done.returncode == 0, done.stdout[-20000:] + done.stderr[-5000:]
    print(f"{len(copies)} notebooks under nbval: {elapsed:.0f} s")
    assert elapsed < BUDGET_S, f"the notebooks took {elapsed:.0f} s, over the {BUDGET_S} s budget"
    left = meshcat_servers(started_with=kernel_env["JUPYTER_PATH"]) - before
    assert not left, f"meshcat server processes left running after the notebooks: {sorted(left)}"


@pytest.mark.timeout(600)
def test_campaign_lesson_in_default_mode(tmp_path: Path) -> None:
    """Lesson 07 quotes the full 200-throw campaign (stored in data/); run it once as a student
    does, in its default mode, in a real kernel."""
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOKS / "07_campaign.ipynb", as_version=4)
    env_before = os.environ.get("LESSON_LIB_TEST_MODE")
    os.environ["LESSON_LIB_TEST_MODE"] = "0"
    try:
        NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
        ).execute()
    finally:
        if env_before is None:
            os.environ.pop("LESSON_LIB_TEST_MODE", None)
        else:
            os.environ["LESSON_LIB_TEST_MODE"] = env_before
    printed = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    # the full campaign ran (test mode would print "throws: 16"), and gave the figures the text quotes
    assert "throws: 200\n" in printed, printed[:500]
    assert "63 of 200 throws predicted feasible (32%), 63 of those intercepted" in printed, printed[:2000]


# ------------------------------------------------------------------ regenerating the expected outputs
def update_expected(paths: list[Path]) -> None:
    """Run the given notebooks (test mode) and store the stdout of their marked cells, keeping
    the other lessons' entries as they are."""
    from nbclient import NotebookClient

    os.environ["LESSON_LIB_TEST_MODE"] = "1"
    expected = json.loads(EXPECTED.read_text()) if EXPECTED.exists() else {}
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
        ).execute()
        cells = {}
        for cell in checked_cells(nb):
            streams = [o for o in cell.outputs if o.output_type == "stream" and o.name == "stdout"]
            others = [o for o in cell.outputs if o.output_type != "stream" or o.name != "stdout"]
            if others:
                raise SystemExit(f"{path.name} cell {cell.id}: a checked cell may only print to stdout, got {others}")
            cells[cell.id] = "".join(o.text for o in streams)
        expected[path.stem] = cells
        print(f"{path.name}: {len(cells)} checked cells")
    EXPECTED.write_text(json.dumps(expected, indent=1, sort_keys=True, ensure_ascii=False) + "\n")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--update"]:
        update_expected(chosen_paths(sys.argv[2:]))
    else:
        print(__doc__)
