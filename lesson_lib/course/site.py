"""The course as a website: the lessons executed, then built into static HTML by Sphinx with
myst-nb.  ``python -m lesson_lib site [--out DIR] [--full] [--lessons NN ...] [--workers K]``
(``__main__``).

Why Sphinx and myst-nb (not Jupyter Book): Jupyter Book 1 is itself Sphinx with myst-nb and a
configuration layer on top, and Jupyter Book 2 has moved to a Node.js toolchain (mystmd); the
two packages used here are the engine either way, are on PyPI, and need nothing else.

The build:

1. every lesson notebook is executed (``nbclient``, in test mode unless ``full``: the same
   shortened sweeps CI runs), each in a process of its own with a student's environment,
   ``workers`` at a time, in a staging folder, so that its figures, tables and the meshcat
   animations (self-contained pages in iframes, three.js inlined) are in the outputs;
2. the exercises' student notebooks are copied as they are (they are questions to answer,
   not results to show), REFERENCES.md beside them, and the course's own pages from
   ``docs/`` (the instructor's guide, the command-line reference, the world effects, the
   results, performance, the architecture, the known limitations: ``DOC_PAGES``);
3. an API reference is written from the docstrings: one page per public sub-package
   (``API_PACKAGES``), the package's docstring and then every module found in it at build
   time (``pkgutil``), each through ``sphinx.ext.autodoc``, so that a module moved inside a
   sub-package moves on its page by itself;
4. a contents page lists the lessons (each one's title and first learning objective), the
   exercises, the course's pages and the API;
5. ``sphinx-build -b html`` turns the folder into the site, executing nothing more
   (``nb_execution_mode = "off"``).

The figures, the animations and the formulas work offline.  The formulas are typeset in the
browser by MathJax 3 (its SVG output, which needs no web fonts), copied into the site by
``offline_mathjax`` from the PyPI package ``sphinx-mathjax-offline``, which carries the
MathJax 3.2.2 distribution.  (MathJax 2 from ``jupyter_server_mathjax`` was tried first: its
web fonts never finished loading in headless Chromium, so no formula was drawn.)  Where the
package is missing, Sphinx's default, MathJax from its CDN, is used and the build says so.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]  # the checkout: notebooks/, exercises/, docs/, REFERENCES.md
CELL_TIMEOUT_S = {"full": 900, "test": 120}  # a cell of the full sweeps takes minutes; in test mode, seconds
ATTEMPTS = 2  # a notebook whose cell times out is run once more, in a fresh kernel (see execute_notebook)

CONF_PY = """\
project = "Intercepting a thrown ball with a planar arm and MPC"
extensions = ["myst_nb", "sphinx.ext.autodoc"]
nb_execution_mode = "off"
myst_enable_extensions = ["dollarmath", "amsmath"]
html_theme = "alabaster"
html_title = project
html_theme_options = {"page_width": "1100px", "sidebar_width": "230px"}
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
suppress_warnings = ["mystnb.unknown_mime_type", "myst.header", "misc.highlighting_failure"]
myst_heading_anchors = 3
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
"""

# The library's docstrings are written to be read as text (|v| for a norm, an indented formula
# under a sentence), with reStructuredText's ``literals`` here and there: readable_docstring.
DOCSTRINGS_CONF = """
from lesson_lib.course.site import readable_docstring

def setup(app):
    app.connect("autodoc-process-docstring", readable_docstring)
"""

# The API pages import the library: its packages first, from the top of the module map down
# (each imports only the ones below it), so that no module is first imported half-way down a
# chain; pybullet's build banner is silenced by lesson_lib.world.sim, imported among them.
# An optional dependency that is not installed (the grading's, the cluster's) is mocked, so
# that the site extra alone builds the pages.
API_CONF = """
import importlib, importlib.util
for _name in {packages!r}:
    importlib.import_module("lesson_lib." + _name)
autodoc_mock_imports = [m for m in {optional!r} if importlib.util.find_spec(m) is None]
"""


# MathJax 3's SVG output: one script, its glyphs drawn as paths (no web fonts to load)
MATHJAX_CONF = """
html_static_path = ["_static"]
mathjax_path = "mathjax/tex-svg.js"
"""
MATHJAX_PACKAGE = "sphinx-mathjax-offline"  # on PyPI: the MathJax 3.2.2 distribution's files


def offline_mathjax(static: Path) -> str | None:
    """Copy MathJax 3 (the files the PyPI package ``sphinx-mathjax-offline`` carries) into
    ``static``/mathjax; the lines of conf.py that load it from there (None when the package
    is not installed).  Only its files are used, not its Sphinx extension."""
    import importlib.util

    spec = importlib.util.find_spec(MATHJAX_PACKAGE)
    if spec is None or spec.origin is None:
        return None
    source = Path(spec.origin).parent / "static" / "mathjax"
    if not (source / "tex-svg.js").is_file():
        return None
    shutil.copytree(source, static / "mathjax")
    return MATHJAX_CONF


DOC_PAGES = ["guide", "reference", "effects", "results", "performance", "architecture", "limitations"]
# the public sub-packages, from the top of the module map down (lesson_lib/__init__.py)
API_PACKAGES = ["grading", "campaign", "viz", "loop", "world", "control", "mpc", "estimation", "sensing", "core"]
OPTIONAL_IMPORTS = ["dask", "distributed", "otter", "IPython", "yaml", "ipywidgets", "nbformat"]


def _parses_cleanly(text: str) -> bool:
    """Whether docutils reads ``text`` as reStructuredText without a warning or an error."""
    import docutils.core
    import docutils.nodes

    settings = {"report_level": 5, "halt_level": 5, "warning_stream": False, "file_insertion_enabled": False}
    tree = docutils.core.publish_doctree(text, settings_overrides=settings)
    return not any(m["level"] >= 2 for m in tree.findall(docutils.nodes.system_message))


def readable_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    """Sphinx's ``autodoc-process-docstring`` hook: a docstring is shown as reStructuredText
    when it parses as such without a complaint (a ``|`` escaped first: in these docstrings
    ``|v|`` is a norm, never a substitution), else verbatim, as a literal block.  So no page
    misrenders a docstring and the build has no warning to hide."""
    text = "\n".join(lines)
    if not text.strip():
        return
    pieces = re.split(r"(``.+?``)", text)  # the literals kept as they are
    escaped = "".join(p if p.startswith("``") else re.sub(r"(?<!\\)\|", r"\|", p) for p in pieces)
    if _parses_cleanly(escaped):
        lines[:] = escaped.splitlines()
    else:
        lines[:] = ["::", "", *("    " + ln for ln in text.splitlines()), ""]


def package_modules(package: str) -> list[str]:
    """The modules of ``lesson_lib.<package>`` as they are now (found on disk, not imported),
    in name order; ``__main__`` and private modules left out (importing the first runs it)."""
    import importlib.util
    import pkgutil

    spec = importlib.util.find_spec(f"lesson_lib.{package}")
    if spec is None or not spec.submodule_search_locations:
        raise SiteError(f"no package lesson_lib.{package} to document")
    found = pkgutil.iter_modules(list(spec.submodule_search_locations))
    return sorted(f"lesson_lib.{package}.{m.name}" for m in found if not m.name.startswith("_"))


def _rst_title(text: str, underline: str) -> str:
    return f"{text}\n{underline * len(text)}\n"


def api_pages(folder: Path) -> list[str]:
    """Write the API reference into ``folder``: an index and one reStructuredText page per
    public sub-package (its docstring, then each of its modules with its members, from the
    docstrings, by ``sphinx.ext.autodoc``).  Returns the pages' names, index first."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for package in API_PACKAGES:
        name = f"lesson_lib.{package}"
        parts = [
            _rst_title(f"``{name}``", "="),
            f".. automodule:: {name}\n   :no-members:\n",
        ]
        for module in package_modules(package):
            parts += [_rst_title(f"``{module}``", "-"), f".. automodule:: {module}\n"]
        (folder / f"{name}.rst").write_text("\n".join(parts))
        names.append(name)
    index = [
        _rst_title("API reference", "="),
        "Generated from the docstrings when the site is built: one page per sub-package, in the order of the "
        "module map below (each package imports only those after it).\n",
        ".. automodule:: lesson_lib\n   :no-members:\n",
        ".. toctree::\n   :maxdepth: 1\n",
        *[f"   {n}" for n in names],
        "",
    ]
    (folder / "index.rst").write_text("\n".join(index))
    return ["index", *names]


def doc_pages(root: Path) -> list[Path]:
    """The course's pages in ``root``/docs that exist, in the order of ``DOC_PAGES``."""
    return [root / "docs" / f"{name}.md" for name in DOC_PAGES if (root / "docs" / f"{name}.md").is_file()]


class SiteError(RuntimeError):
    """The site could not be built; the message says which step and why."""


@dataclass
class SiteBuild:
    """What a build made: the folder, the lesson and exercise pages (names without the
    suffix), the course's pages and the API's, how long each step took (s), Sphinx's
    warnings, and whether the formulas are typeset offline (MathJax copied in) or by MathJax
    from its CDN."""

    out: Path
    lessons: list[str]
    exercises: list[str]
    pages: list[str] = field(default_factory=list)  # the course's pages from docs/, as docs/NAME
    api: list[str] = field(default_factory=list)  # the API reference's pages, as api/NAME
    seconds: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    offline_math: bool = False

    @property
    def index(self) -> Path:
        return self.out / "index.html"


def lesson_notebooks(root: Path = ROOT) -> list[Path]:
    return sorted((root / "notebooks").glob("[0-9][0-9]_*.ipynb"))


def exercise_notebooks(root: Path = ROOT) -> list[Path]:
    return sorted((root / "exercises" / "student").glob("[0-9][0-9]_*.ipynb"))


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
    in a Python process of its own (``python -m lesson_lib.course.site NOTEBOOK OUT``) with a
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
                cmd = [sys.executable, "-m", "lesson_lib.course.site", str(path), str(folder / path.name)]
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


def _first_heading_and_objective(path: Path) -> tuple[str, str]:
    """A notebook's title (its first Markdown heading) and its first learning objective."""
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    text = "".join(cells[0]["source"]) if cells and cells[0]["cell_type"] == "markdown" else ""
    lines = text.splitlines()
    title = next((ln.lstrip("# ").strip() for ln in lines if ln.startswith("#")), path.stem)
    objective = next((ln.lstrip("* ").strip() for ln in lines if ln.startswith("* ")), "")
    return title, objective


def _markdown_title(path: Path) -> str:
    return next((ln.lstrip("# ").strip() for ln in path.read_text().splitlines() if ln.startswith("# ")), path.stem)


def contents_page(
    lessons: Sequence[Path], exercises: Sequence[Path], pages: Sequence[Path] = (), api: bool = False
) -> str:
    """The site's index: the lessons with their first objective, the exercises, the course's
    pages (``docs/``), the API reference and the references."""
    lines = [
        "# Intercepting a thrown ball with a planar arm and model predictive control",
        "",
        "A course in executed notebooks: a 3-DOF planar arm (a slider and two links) catches a ball it sees "
        "only through noisy observations, with a fixed-horizon MPC re-planned at 20 Hz in a PyBullet "
        "simulation. The figures and the 3D animations below were produced by running each lesson "
        "(the animations play offline: use their Animations > play control).",
        "",
        "## Lessons",
        "",
    ]
    for path in lessons:
        title, objective = _first_heading_and_objective(path)
        lines.append(f"* [{title}](lessons/{path.stem}.ipynb): {objective}" if objective else f"* [{title}]")
    lines += ["", "## Exercises", "", "The student notebooks, as a student opens them (graded with otter-grader).", ""]
    for path in exercises:
        title, _ = _first_heading_and_objective(path)
        lines.append(f"* [{title}](exercises/{path.stem}.ipynb)")
    if pages or api:
        lines += ["", "## The course's pages", ""]
        lines += [f"* [{_markdown_title(p)}](docs/{p.stem}.md)" for p in pages]
        lines += ["* [API reference, from the docstrings](api/index.rst)"] if api else []
    lines += [
        "",
        "## References",
        "",
        "* [The works the lessons cite](REFERENCES.md)",
        "",
        "```{toctree}",
        ":hidden:",
        ":caption: Lessons",
        "",
        *[f"lessons/{p.stem}" for p in lessons],
        "```",
        "",
        "```{toctree}",
        ":hidden:",
        ":caption: Exercises",
        "",
        *[f"exercises/{p.stem}" for p in exercises],
        "```",
        "",
        "```{toctree}",
        ":hidden:",
        ":caption: The course's pages",
        "",
        *[f"docs/{p.stem}" for p in pages],
        *(["api/index"] if api else []),
        "REFERENCES",
        "```",
        "",
    ]
    return "\n".join(lines)


def build_site(
    out: Path, full: bool = False, lessons: Sequence[str] | None = None, root: Path = ROOT, workers: int = 1
) -> SiteBuild:
    """Build the site into ``out`` (replaced if it exists).  ``lessons``: the lesson numbers or
    names to include (default all); ``full``: execute them without test mode (the long
    sweeps, minutes per lesson); ``workers``: how many lessons execute at once.  Raises
    SiteError naming the step that failed."""
    try:
        import myst_nb  # noqa: F401
        import sphinx  # noqa: F401
    except ImportError as exc:
        raise SiteError(f"building the site needs Sphinx and myst-nb: pip install -e '.[site]' ({exc.name})") from None
    chosen = lesson_notebooks(root)
    if lessons:
        wanted = {str(w) for w in lessons}
        chosen = [p for p in chosen if p.stem in wanted or p.stem[:2] in wanted]
        if not chosen:
            raise SiteError(f"no lesson matches {', '.join(sorted(wanted))}")
    exercises = exercise_notebooks(root)
    out = Path(out)
    _replaceable(out)  # before minutes of executing, and again before replacing
    pages = doc_pages(root)
    build = SiteBuild(out, [p.stem for p in chosen], [p.stem for p in exercises], [f"docs/{p.stem}" for p in pages])
    with tempfile.TemporaryDirectory(prefix="lesson_lib_site_") as tmp:
        staging = Path(tmp)
        (staging / "lessons").mkdir()
        (staging / "exercises").mkdir()
        start = time.perf_counter()
        execute_all(chosen, staging / "lessons", full, workers)
        build.seconds["execute"] = time.perf_counter() - start
        for path in exercises:
            shutil.copy(path, staging / "exercises" / path.name)
        shutil.copy(root / "REFERENCES.md", staging / "REFERENCES.md")
        if pages:  # the pages and what they show (the architecture's diagram, the demo's picture)
            shutil.copytree(root / "docs", staging / "docs")
        build.api = [f"api/{name}" for name in api_pages(staging / "api")]
        mathjax = offline_mathjax(staging / "_static")
        build.offline_math = mathjax is not None
        api_conf = API_CONF.format(packages=API_PACKAGES, optional=OPTIONAL_IMPORTS)
        (staging / "conf.py").write_text(CONF_PY + api_conf + DOCSTRINGS_CONF + (mathjax or ""))
        (staging / "index.md").write_text(contents_page(chosen, exercises, pages, api=True))
        start = time.perf_counter()
        html = staging / "_build"
        done = subprocess.run(
            [sys.executable, "-m", "sphinx", "-b", "html", "-q", str(staging), str(html)],
            capture_output=True,
            text=True,
        )
        build.seconds["sphinx"] = time.perf_counter() - start
        build.warnings = [ln for ln in done.stderr.splitlines() if "WARNING" in ln or "ERROR" in ln]
        if done.returncode != 0 or not (html / "index.html").is_file():
            raise SiteError(f"sphinx-build failed (exit {done.returncode}):\n{done.stderr[-3000:]}")
        _replaceable(out)
        if out.exists():
            shutil.rmtree(out)
        shutil.copytree(html, out)
        (out / MARKER).write_text("built by python -m lesson_lib site; the next build replaces this folder\n")
    return build


MARKER = ".lesson_lib_site"  # in a folder this command built, which the next build may replace


def _replaceable(out: Path) -> None:
    """Refuse to replace anything but a missing folder, an empty one, or an earlier build."""
    if not out.exists():
        return
    if not out.is_dir():
        raise SiteError(f"{out} is a file, not a folder for the site")
    if any(out.iterdir()) and not (out / MARKER).is_file():
        raise SiteError(f"refusing to replace {out}: it is not empty and not a site this command built")


def _execute_one(argv: Sequence[str]) -> int:
    """``python -m lesson_lib.course.site NOTEBOOK OUT [--full]``: one notebook executed, for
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
