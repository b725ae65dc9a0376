"""The layout holds: the controller cannot reach the truth, modules import without cycles,
the code is clean under ruff, and no file leans on a document outside the repository."""

from __future__ import annotations

import ast
import inspect
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lesson_lib
from lesson_lib.control import Interceptor, Planners
from lesson_lib.core.ballistics import PHYSICS_DT, propagate_discrete
from lesson_lib.core.dynamics import double_integrator_step
from lesson_lib.core.scenarios import DEMO_THROW, START_POSE
from lesson_lib.estimation import BatchEstimator
from lesson_lib.loop.config import LoopConfig
from lesson_lib.mpc import FixedTimeMPC, shifted_guess
from lesson_lib.mpc.feasibility import check_interception

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "lesson_lib"


# ------------------------------------------------------------------ the controller and the truth
def test_the_interceptor_is_built_from_models_only():
    """Its constructor takes the arm's model, the configuration, the MPCs, the check, the
    warm start and the late plan's start: nothing through which a simulator or a ball could
    come in."""
    params = list(inspect.signature(Interceptor.__init__).parameters)
    assert params == ["self", "arm", "config", "planners", "check", "warm_start", "dt", "plan_start"]
    for path in (PACKAGE / "control").glob("*.py"):
        source = path.read_text()
        imported = _imports_of(path)
        assert not {m for m in imported if m.startswith(("lesson_lib.world", "lesson_lib.loop"))}, (path, imported)
        assert "pybullet" not in imported and "pybullet" not in source and "World" not in source, path


def test_the_interceptor_intercepts_without_any_simulator(arm, monkeypatch):
    """Driven by hand, with PyBullet made to raise on any connection or step while it runs:
    noisy observations of the discrete ballistic flight in, and its own commands integrated
    as the joints' velocities; the end effector meets the ball's crossing within 1 cm."""
    import lesson_lib.world.sim as sim

    def forbidden(*args, **kwargs):
        raise AssertionError("the controller reached for the simulator")

    for name in ("connect", "stepSimulation", "getBasePositionAndOrientation", "getJointStates", "getLinkState"):
        monkeypatch.setattr(sim.pb, name, forbidden)
    monkeypatch.setattr(sim.World, "__init__", forbidden)
    config = LoopConfig()
    planners = Planners(
        FixedTimeMPC(arm, config.mpc), None, FixedTimeMPC(arm, config.mpc, "ipopt", closest_approach=True)
    )
    controller = Interceptor(arm, config, planners, check_interception, shifted_guess)
    controller.reset(BatchEstimator(arm.y_plane, config.gravity_prior_std, config.noise_sigma))
    _no_world_inside(controller)
    rng = np.random.default_rng(0)
    q, qdot = np.array(START_POSE), np.zeros(3)
    n_cross = 240  # the demo throw crosses y = 0 after exactly 1 s
    for k in range(n_cross):
        p = propagate_discrete(DEMO_THROW, k) + rng.normal(0.0, config.noise_sigma, 3)
        qdot = controller.step(k * PHYSICS_DT, p, q, qdot)
        q, _ = double_integrator_step(q, qdot, 0.0, PHYSICS_DT)  # the motors reach the commanded velocity
    ball = propagate_discrete(DEMO_THROW, n_cross)
    assert abs(ball[1]) < 1e-9
    assert np.linalg.norm(arm.fk(q) - ball[[0, 2]]) < 0.01
    assert controller.log.decision is not None and controller.log.decision.feasible
    assert len(controller.log.plans) >= 8
    _no_world_inside(controller)


def _no_world_inside(obj, seen=None, depth=0):
    """No attribute reachable from obj (to a depth of 4) is a simulator or a PyBullet handle."""
    from lesson_lib.world.sim import World

    seen = set() if seen is None else seen
    if id(obj) in seen or depth > 4 or isinstance(obj, (str, bytes, int, float, np.ndarray)):
        return
    seen.add(id(obj))
    assert not isinstance(obj, World), "the controller holds a World"
    assert not hasattr(obj, "client") or not isinstance(obj.client, int), "a PyBullet client id"
    children = vars(obj).values() if hasattr(obj, "__dict__") else ()
    if isinstance(obj, dict):
        children = obj.values()
    elif isinstance(obj, (list, tuple)):
        children = obj
    for child in children:
        _no_world_inside(child, seen, depth + 1)


# ------------------------------------------------------------------ imports
def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports_of(path: Path) -> set[str]:
    """Every module this file imports (anywhere in it, also inside functions), except under
    ``if TYPE_CHECKING:``; relative imports resolved, ``from pkg import mod`` counted as the module."""
    tree = ast.parse(path.read_text())
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    type_only = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and getattr(node.test, "id", getattr(node.test, "attr", "")) == "TYPE_CHECKING"
        for n in ast.walk(node)
    }
    found = set()
    for node in ast.walk(tree):
        if id(node) in type_only:
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            found.add(base)
            for alias in node.names:
                candidate = f"{base}.{alias.name}"
                if (ROOT / Path(*candidate.split("."))).with_suffix(".py").exists() or (
                    ROOT / Path(*candidate.split(".")) / "__init__.py"
                ).exists():
                    found.add(candidate)
    return found


def import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        parents = {
            name.rsplit(".", k)[0] for k in range(1, name.count(".") + 1)
        }  # importing a module runs its packages
        graph[name] = {m for m in _imports_of(path) if m in modules and m not in parents and m != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of imports, as the list of modules around it, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_no_import_cycles():
    graph = import_graph()
    assert "lesson_lib.loop.interception" in graph
    assert "lesson_lib.control.interceptor" in graph["lesson_lib.loop.interception"]
    cycle = find_cycle(graph)
    assert cycle is None, " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_data_flows_one_way():
    """The estimator knows nothing of the arm or the MPC; the MPC nothing of the simulator;
    the visualiser only reads records (it never imports the loop's moving parts)."""
    graph = import_graph()

    def with_packages(name: str) -> set[str]:
        """What importing ``name`` runs: the module and every package above it (but the
        top-level package, the library's front door, which every module runs)."""
        return {name.rsplit(".", k)[0] for k in range(name.count(".") + 1)} - {"lesson_lib"}

    def reaches(a: str) -> set[str]:
        seen, todo = set(), [a]
        while todo:
            here = todo.pop()
            for nxt in set().union(*(graph.get(m, set()) for m in with_packages(here))):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    assert not reaches("lesson_lib.estimation") & {"lesson_lib.core.robot", "lesson_lib.mpc", "lesson_lib.world.sim"}
    assert "lesson_lib.world.sim" not in reaches("lesson_lib.mpc") and "lesson_lib.world.sim" not in reaches(
        "lesson_lib.control"
    )
    for viz in ("lesson_lib.viz", "lesson_lib.viz.plots", "lesson_lib.viz.meshcat_scene", "lesson_lib.viz.panel"):
        assert not reaches(viz) & {"lesson_lib.loop", "lesson_lib.control", "lesson_lib.campaign"}, viz


# ------------------------------------------------------------------ style and self-containment
@pytest.mark.parametrize("command", [["check"], ["format", "--check"]])
def test_ruff_is_clean(command):
    proc = subprocess.run(
        [sys.executable, "-m", "ruff", *command, "."], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert proc.returncode == 0, proc.stdout[-5000:] + proc.stderr[-2000:]


def test_no_file_cites_the_design_notes_outside_the_repository():
    tracked = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=ROOT).stdout.split()
    texts = [p for p in tracked if p.endswith((".py", ".ipynb", ".md", ".toml", ".urdf", ".cfg"))]
    assert texts, "git ls-files found nothing"
    leaning = [
        p for p in texts if "DESIGN.md" in (ROOT / p).read_text(errors="replace") and p != "tests/test_structure.py"
    ]
    assert not leaning, leaning


def test_the_package_docstring_names_every_module():
    doc = lesson_lib.__doc__ or ""
    modules = {p.stem for p in PACKAGE.glob("*.py") if not p.stem.startswith("_")}
    modules |= {p.name + "/" for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    missing = {m for m in modules if f"    {m}" not in doc}
    assert not missing, missing


CITATION = re.compile(r"\[([A-Z][\w\-]+(?: and [A-Z]\w+)? (?:19|20)\d\d[a-z]?)\]")


def test_every_cited_work_is_in_the_bibliography():
    """A tag such as [Bäuml 2010] in a lesson, the README, the site's pages or the library names an entry of
    REFERENCES.md, and every entry is cited somewhere."""
    root = Path(__file__).resolve().parents[1]
    entries = set(re.findall(r"^\*\*\[([^\]]+)\]\*\*", (root / "REFERENCES.md").read_text(), flags=re.MULTILINE))
    sources = [
        *root.glob("notebooks/*.ipynb"),
        root / "README.md",
        *root.glob("docs/*.md"),
        *root.glob("lesson_lib/**/*.py"),
    ]
    cited = {tag for path in sources for tag in CITATION.findall(path.read_text(encoding="utf-8"))}
    assert cited - entries == set(), f"cited but not in REFERENCES.md: {sorted(cited - entries)}"
    assert entries - cited - {"Write-up"} == set(), f"listed but cited nowhere: {sorted(entries - cited)}"
