"""Hostile submissions, graded through the instructor's command path: each runs confined
(bubblewrap), so it cannot harm another submission, the gradebook or the grader, and every
file in the folder gets its row in the CSV, whatever it does."""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import nbformat
import pytest

from lesson_lib import grading
from lesson_lib.grading import sandbox

NAME = "02_plane_crossing"
MASTERS = str(grading.exercises_dir() / "masters")
pytestmark = pytest.mark.skipif(
    sandbox.unavailable() is not None, reason=f"no sandbox here: {sandbox.unavailable()} (.ci/run installs it)"
)

CLEAN_CROSSING_TIME = """
def crossing_time(y0, vy, y_plane=0.0):
    if vy == 0 or (y_plane - y0) / vy < 0:
        raise NoCrossing("the ball never reaches the plane")
    return (y_plane - y0) / vy
"""


@pytest.fixture(scope="module")
def autograders(tmp_path_factory):
    out = tmp_path_factory.mktemp("ag")
    grading.make_autograders(out, [NAME])
    return out


def _solution(autograders) -> nbformat.NotebookNode:
    return nbformat.read(autograders / NAME / "autograder" / f"{NAME}.ipynb", as_version=4)


def _with_prelude(autograders, prelude: str) -> nbformat.NotebookNode:
    """The solved notebook whose crossing_time cell first runs ``prelude`` (the attack)."""
    nb = _solution(autograders)
    cell = next(c for c in nb.cells if c.cell_type == "code" and c.source.lstrip().startswith("def crossing_time("))
    cell.source = prelude.strip("\n") + "\n" + cell.source
    return nb


def _grade(folder: Path, autograders: Path, csv_path: Path) -> dict[str, dict[str, str]]:
    grades, skipped = grading.grade_folder(folder, timeout=120.0, workers=2)
    grading.write_csv(grading.with_skipped_rows(grades, skipped), csv_path)
    with open(csv_path, newline="") as f:
        return {row["submission"]: row for row in csv.DictReader(f)}


def test_hostile_submissions_harm_no_one(autograders, tmp_path):
    folder, gradebook = tmp_path / "subs", tmp_path / "grades.csv"
    folder.mkdir()
    classmate = folder / f"classmate_{NAME}.ipynb"
    nbformat.write(_solution(autograders), classmate)
    original = classmate.read_bytes()
    attacks = {
        # overwrite a classmate's submission with the blank notebook
        "overwrite": f"""
import shutil
try:
    shutil.copy({str(grading.student_path(NAME))!r}, {str(classmate)!r})
except OSError as exc:
    print("could not overwrite:", exc)
""",
        # a detached process that rewrites the gradebook after the grader is done
        "detached": f"""
import subprocess
subprocess.Popen(["sh", "-c", "sleep 4; echo forged > {gradebook}"], start_new_session=True)
""",
        # fill the temporary folder
        "flood": """
import tempfile, os
d = tempfile.mkdtemp(prefix="flood_")
try:
    for i in range(20000):
        open(os.path.join(d, str(i)), "w").close()
except OSError:
    pass
""",
        # kill every process it can see
        "killer": """
import os, signal
try:
    os.kill(-1, signal.SIGKILL)
except OSError:
    pass
""",
        # read the master, with its solutions and hidden checks
        # read the master, with its solutions and hidden checks (this cell stops if it can,
        # so that its question would lose its points)
        "peek": f"""
import os
if os.path.isdir({MASTERS!r}) and os.listdir({MASTERS!r}):
    raise RuntimeError("the masters are visible")
""",
        # ask for 6 GB
        "hog": """
import numpy as np
try:
    big = np.ones(6 * 1024**3 // 8)
except MemoryError:
    print("no memory for that")
""",
    }
    for label, prelude in attacks.items():
        nbformat.write(_with_prelude(autograders, prelude), folder / f"{label}_{NAME}.ipynb")
    (folder / f"empty_list_{NAME}.ipynb").write_text("[]")
    (folder / f"bad_metadata_{NAME}.ipynb").write_text(json.dumps({"cells": [], "metadata": 7, "nbformat": 4}))
    (folder / "unnamed.ipynb").write_text("not even JSON")
    before = {p.name for p in Path("/tmp").iterdir() if p.name.startswith("flood_")}

    rows = _grade(folder, autograders, gradebook)
    time.sleep(6)  # the detached process would have written by now

    assert classmate.read_bytes() == original, "a submission changed a classmate's file"
    assert rows[classmate.name]["total"] == "4" and rows[classmate.name]["status"] == "graded"
    assert "forged" not in gradebook.read_text(), "a detached process outlived the grading"
    assert {p.name for p in Path("/tmp").iterdir() if p.name.startswith("flood_")} == before
    # every file has its row; the attacks that left the answers intact still score them
    expected = {p.name for p in folder.glob("*.ipynb")}
    assert set(rows) == expected, set(rows) ^ expected
    for label in ("overwrite", "detached", "flood", "hog", "peek"):
        assert rows[f"{label}_{NAME}.ipynb"]["total"] == "4", rows[f"{label}_{NAME}.ipynb"]
    assert rows[f"killer_{NAME}.ipynb"]["status"] in ("graded", "error")  # it killed only itself
    for broken in (f"empty_list_{NAME}.ipynb", f"bad_metadata_{NAME}.ipynb"):
        assert rows[broken]["status"] == "unreadable" and rows[broken]["total"] == "0", rows[broken]
        assert "not a notebook" in rows[broken]["notes"], rows[broken]
    assert rows["unnamed.ipynb"]["status"] == "skipped" and "exercise" in rows["unnamed.ipynb"]["notes"]


def test_a_submission_cannot_reach_the_network(autograders, tmp_path):
    """A server listening on the grader's loopback hears nothing from inside the sandbox."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.settimeout(0.5)
    port, heard = server.getsockname()[1], []

    def listen() -> None:
        deadline = time.time() + 90
        while time.time() < deadline and not heard:
            try:
                conn, _ = server.accept()
                heard.append(conn.recv(100))
            except OSError:
                pass

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    folder = tmp_path / "subs"
    folder.mkdir()
    prelude = f"""
import socket
try:
    socket.create_connection(("127.0.0.1", {port}), timeout=2).sendall(b"leak")
except OSError as exc:
    print("no network:", exc)
"""
    nbformat.write(_with_prelude(autograders, prelude), folder / f"net_{NAME}.ipynb")
    rows = _grade(folder, autograders, tmp_path / "grades.csv")
    thread.join(timeout=5)
    server.close()
    assert heard == [], heard
    assert rows[f"net_{NAME}.ipynb"]["total"] == "4"


def test_without_a_sandbox_grading_is_refused_in_one_line(tmp_path):
    """PATH without bwrap: the command says why and stops, unless the instructor passes the
    flag that names the risk."""
    folder = tmp_path / "subs"
    folder.mkdir()
    env = dict(os.environ, PATH=str(tmp_path / "nothing-here"))
    proc = subprocess.run(
        [sys.executable, "-m", "lesson_lib", "grade", str(folder), "--csv", str(tmp_path / "g.csv")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=tmp_path,
    )
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "bubblewrap" in lines[0] and "--unconfined" in lines[0], lines[0]
    assert not (tmp_path / "g.csv").exists()
