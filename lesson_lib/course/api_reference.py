"""The site's API reference: one page per public sub-package, generated from the docstrings by
Sphinx's autodoc when the site is built (``site.build_site``), and the hook that shows each
docstring as it is meant to be read."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

# The library's docstrings are written to be read as text (|v| for a norm, an indented formula
# under a sentence), with reStructuredText's ``literals`` here and there: readable_docstring.
DOCSTRINGS_CONF = """
from lesson_lib.course.api_reference import readable_docstring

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
        raise LookupError(f"no package lesson_lib.{package} to document")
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
