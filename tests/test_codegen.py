"""The C source of a compiled NLP (``mpc.space_solvers.write_dependencies``): what CasADi's
``generate_dependencies`` writes, to the byte, without changing the working directory."""

from __future__ import annotations

import os

import casadi as ca
import pytest

from lesson_lib.mpc.space_solvers import write_dependencies


@pytest.mark.parametrize("plugin", ["ipopt", "fatrop"])
def test_the_source_is_generate_dependencies_own_and_the_working_directory_stays(tmp_path, monkeypatch, plugin):
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    problem = {"x": x, "p": p, "f": ca.sumsqr(x - ca.vertcat(p, 1.0)), "g": ca.vertcat(x[0] * x[1], x[2] ** 2)}
    opts = {"expand": True, "print_time": False}
    if plugin == "fatrop":
        opts["equality"] = [False, False]
    solver = ca.nlpsol("tiny", plugin, problem, opts)
    (tmp_path / "casadi").mkdir()
    monkeypatch.chdir(tmp_path / "casadi")
    solver.generate_dependencies("tiny.c")  # CasADi's own: into the working directory
    theirs = (tmp_path / "casadi" / "tiny.c").read_bytes()

    (tmp_path / "elsewhere").mkdir()

    def no_chdir(path: object) -> None:  # it would move every other thread's relative paths
        raise AssertionError(f"os.chdir({path!r}) called")

    monkeypatch.setattr(os, "chdir", no_chdir)
    write_dependencies(solver, tmp_path / "elsewhere" / "tiny.c")
    assert (tmp_path / "elsewhere" / "tiny.c").read_bytes() == theirs
    assert len(theirs) > 1000
    assert sorted(path.name for path in (tmp_path / "casadi").iterdir()) == ["tiny.c"]
