"""The layout holds: the controller cannot reach the truth, modules import without cycles
and only down the declared layers of sub-packages, no module takes another's private
names, no file is over 400 lines, the module map names every sub-package, the code is
clean under ruff, and no file leans on a document outside the repository."""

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
        controller.observe(k * PHYSICS_DT, p)
        controller.step(k * PHYSICS_DT, q, qdot)
        qdot = controller.velocity_command(k * PHYSICS_DT, q)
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


# ------------------------------------------------------------------ the layers
#: The sub-packages from the top down (one tuple a layer): a module may import only from
#: layers below its own (or from its own sub-package).
LAYERS = (
    ("cli",),
    ("course",),
    ("grading",),
    ("campaign",),
    ("viz",),
    ("loop",),
    ("world", "control"),
    ("mpc", "estimation"),
    ("sensing",),
    ("core",),
)

#: What each sub-package imports from the others, as declared (the package's front door
#: ``lesson_lib/__init__.py`` and ``__main__`` are "lesson_lib" and "__main__").  A new
#: arrow between sub-packages is a change of this table, which LAYERS bounds.
ALLOWED_IMPORTS = {
    "__main__": {"cli"},
    "lesson_lib": {"core"},
    "cli": {"course", "grading", "campaign", "viz", "loop", "world", "control", "mpc", "estimation", "sensing", "core"},
    "course": set(),
    "grading": {"viz", "loop", "world", "control", "mpc", "estimation", "core"},
    "campaign": {"loop", "world", "mpc", "estimation", "core"},
    "viz": {"loop", "mpc", "estimation", "core"},  # it reads records (of the loop: ``loop.episode`` only)
    "loop": {"world", "control", "mpc", "estimation", "sensing", "core"},
    "world": {"mpc", "core"},
    "control": {"mpc", "estimation", "core"},
    "mpc": {"core"},
    "estimation": {"core"},
    "sensing": {"core"},
    "core": set(),
}


def sub_package(module: str) -> str:
    """``lesson_lib.core.robot`` -> "core"; the top-level modules are themselves."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def layering_breaks(graph: dict[str, set[str]], allowed: dict[str, set[str]]) -> list[str]:
    """Every import from one sub-package into another that ``allowed`` does not declare,
    as "module -> module"."""
    return sorted(
        f"{a} -> {b}"
        for a, imported in graph.items()
        for b in imported
        if sub_package(a) != sub_package(b) and sub_package(b) not in allowed.get(sub_package(a), set())
    )


def test_every_sub_package_is_in_the_table_and_the_table_runs_down_the_layers():
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    layered = [name for layer in LAYERS for name in layer]
    assert sorted(layered) == sorted(packages), "LAYERS must name each sub-package once"
    assert set(ALLOWED_IMPORTS) == packages | {"lesson_lib", "__main__"}
    depth = {name: i for i, layer in enumerate(LAYERS) for name in layer}
    upward = {(a, b) for a, targets in ALLOWED_IMPORTS.items() if a in depth for b in targets if depth[b] <= depth[a]}
    assert not upward, f"the table lets these import sideways or up the layers: {sorted(upward)}"


def test_imports_between_sub_packages_follow_the_table():
    """Every module's imports (but those under ``if TYPE_CHECKING:``) against the table."""
    graph = import_graph()
    assert sub_package("lesson_lib.core.robot") == "core" and len(graph) > 50
    breaks = layering_breaks(graph, ALLOWED_IMPORTS)
    breaks += [
        f"{a} -> {b} (only {sorted(ONLY_THROUGH[sub_package(a), sub_package(b)])})"
        for a, imported in sorted(graph.items())
        for b in sorted(imported)
        if b not in ONLY_THROUGH.get((sub_package(a), sub_package(b)), {b})
    ]
    assert not breaks, "imports the table does not allow:\n" + "\n".join(breaks)


def test_the_layering_check_sees_a_wrong_import():
    graph = {"lesson_lib.core.robot": {"lesson_lib.world.sim"}, "lesson_lib.world.sim": {"lesson_lib.core.robot"}}
    assert layering_breaks(graph, ALLOWED_IMPORTS) == ["lesson_lib.core.robot -> lesson_lib.world.sim"]


def reaches(graph: dict[str, set[str]], module: str) -> set[str]:
    """Every lesson_lib module that importing ``module`` runs: its imports, and theirs, and
    the packages above each (importing ``a.b.c`` runs ``a.b``), but the top-level package,
    the library's front door, which every module runs."""

    def with_packages(name: str) -> set[str]:
        return {name.rsplit(".", k)[0] for k in range(name.count(".") + 1)} - {"lesson_lib"}

    seen: set[str] = set()
    todo = [module]
    while todo:
        for here in with_packages(todo.pop()):
            for nxt in graph.get(here, set()) | with_packages(here):
                if nxt not in seen and nxt != module:
                    seen.add(nxt)
                    todo.append(nxt)
    return seen


#: Sub-packages that no module of a sub-package may reach, even through others.
NEVER_REACHES = {
    "core": {name for layer in LAYERS[:-1] for name in layer},
    "estimation": {"mpc", "world", "control", "loop"},
    "control": {"world", "loop"},
    "mpc": {"world", "control", "loop", "estimation"},
    "viz": {"world", "control", "campaign", "grading"},
}

#: The only modules of these sub-packages that others may import (the records a reader reads).
ONLY_THROUGH = {("viz", "loop"): {"lesson_lib.loop.episode"}}


def test_data_flows_one_way():
    """The estimator knows nothing of the MPC, the controller nothing of the world nor the
    loop, the MPC nothing of the simulator, the visualiser only reads records (it reaches
    no simulator), and core reaches nothing above it."""
    graph = import_graph()
    assert "lesson_lib.world.sim" in reaches(graph, "lesson_lib.loop.interception")  # the check sees through packages
    found = []
    for module in sorted(graph):
        forbidden = NEVER_REACHES.get(sub_package(module), set())
        found += [f"{module} reaches {m}" for m in sorted(reaches(graph, module)) if sub_package(m) in forbidden]
    estimation = [m for m in graph if sub_package(m) == "estimation"]
    found += [f"{m} reaches the arm" for m in estimation if "lesson_lib.core.robot" in reaches(graph, m)]
    assert not found, "\n".join(found)


def test_the_reach_check_sees_through_a_package():
    graph = {
        "lesson_lib.viz.plots": {"lesson_lib.loop.episode"},
        "lesson_lib.loop": {"lesson_lib.loop.interception"},
        "lesson_lib.loop.interception": {"lesson_lib.world.sim"},
    }
    assert {"lesson_lib.loop", "lesson_lib.world.sim", "lesson_lib.world"} <= reaches(graph, "lesson_lib.viz.plots")


# ------------------------------------------------------------------ private names, file sizes
def private_uses(path: Path) -> list[str]:
    """Private names (``_x``, not dunders) this file takes from another lesson_lib module:
    ``from lesson_lib.m import _x``, or ``m._x`` on a name an import bound to a lesson_lib module."""
    tree = ast.parse(path.read_text())
    is_private = lambda name: name.startswith("_") and not name.startswith("__")  # noqa: E731
    modules: set[str] = set()
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("lesson_lib"):
            for alias in node.names:
                if is_private(alias.name):
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} from {node.module} import {alias.name}")
                elif (ROOT / Path(*f"{node.module}.{alias.name}".split("."))).with_suffix(".py").exists() or (
                    ROOT / Path(*f"{node.module}.{alias.name}".split(".")) / "__init__.py"
                ).exists():
                    modules.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            modules |= {a.asname or a.name.split(".")[0] for a in node.names if a.name.startswith("lesson_lib")}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and is_private(node.attr):
            root = node.value
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id in modules:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {ast.unparse(node)}")
    return found


def test_no_module_takes_a_private_name_from_another():
    found = [use for path in sorted(PACKAGE.rglob("*.py")) for use in private_uses(path)]
    assert not found, "\n".join(found)


def test_the_private_name_check_sees_both_ways_of_taking_one(tmp_path, monkeypatch):
    """On a scratch lesson_lib: a private name imported, and taken as an attribute of an
    imported lesson_lib module; ``os._exit`` (not lesson_lib's) and dunders are not flagged."""
    source = (
        "import lesson_lib.core.robot\n"
        "from lesson_lib.core import robot as r\n"
        "from lesson_lib.core.robot import _limit_violation, load_arm\n"
        "import os\n"
        "lesson_lib.core.robot._limit_violation, r._limit_violation, os._exit, r.__name__, load_arm\n"
    )
    path = tmp_path / "lesson_lib" / "scratch.py"
    path.parent.mkdir()
    path.write_text(source)
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "lesson_lib" / "core").mkdir()
    (tmp_path / "lesson_lib" / "core" / "__init__.py").write_text("")
    (tmp_path / "lesson_lib" / "core" / "robot.py").write_text("")
    assert private_uses(path) == [
        "lesson_lib/scratch.py:3 from lesson_lib.core.robot import _limit_violation",
        "lesson_lib/scratch.py:5 lesson_lib.core.robot._limit_violation",
        "lesson_lib/scratch.py:5 r._limit_violation",
    ]


MAX_LINES = 400


def test_no_file_is_over_400_lines():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in PACKAGE.rglob("*.py")}
    assert len(sizes) > 50
    long = {p: n for p, n in sorted(sizes.items()) if n > MAX_LINES}
    assert not long, f"split these by role (over {MAX_LINES} lines): {long}"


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


def module_map(doc: str) -> set[str]:
    """The sub-packages the docstring's module map names: its lines "    name/   what it is"."""
    return set(re.findall(r"^    (\w+)/\s", doc, flags=re.MULTILINE))


def test_the_module_map_names_every_sub_package_and_no_other():
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    named = module_map(lesson_lib.__doc__ or "")
    assert not packages - named, f"sub-packages the module map in lesson_lib/__init__.py leaves out: {packages - named}"
    assert not named - packages, f"the module map names sub-packages that are gone: {named - packages}"
    assert module_map("    core/    the vocabulary\n    gone/ x\n  notindented/ x\n") == {"core", "gone"}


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


def test_each_sub_package_names_its_modules():
    """A sub-package's docstring is its map: it names every module in it (a module added or
    renamed without its line fails here)."""
    unnamed = []
    for init in sorted(PACKAGE.glob("*/__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        for module in sorted(init.parent.glob("*.py")):
            if module.stem.startswith("_"):
                continue
            if not re.search(rf"(^|\s|``){re.escape(module.stem)}(\s|``|$)", doc, re.MULTILINE):
                unnamed.append(f"{init.parent.name}/{module.name}")
    assert not unnamed, f"not named in their package's docstring: {unnamed}"
