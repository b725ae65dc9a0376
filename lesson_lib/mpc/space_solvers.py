"""How the 7-DOF OCPs get solved: the planar course's back-ends (``mpc.backends``: IPOPT,
fatrop, the SQP with qrqp), each either interpreted by CasADi's virtual machine or compiled.

Compiled ("code generation"): CasADi writes the NLP's functions (cost, constraints, their
derivatives and the Lagrangian's Hessian) as C (``generate_dependencies``), gcc compiles them
into a shared library, and the solver calls that library instead of evaluating the expression
graph.  The library is kept in a cache folder under the hash of its C source, so a problem
is compiled once per machine (about half a minute) and loaded in milliseconds afterwards.

``fatrop-warm`` is fatrop started at a small barrier parameter (``WARM_MU_INIT``) for a guess
that is already nearly feasible, the shifted last plan of a re-plan: an interior-point method
started at fatrop's default mu = 0.1 first walks away from such a guess towards the centre of
the inequalities and then back, which cost a warm solve 11-12 iterations (median over the
recorded re-plans of ``space_bench``), 6 from mu = 1e-6.  From a cold guess the small mu made
the scan lose a throw (``SpaceFixedTimeMPC`` keeps fatrop's default for those).

``rti`` is no nlpsol plugin: ``SpaceFixedTimeMPC`` takes Gauss-Newton QP steps itself
(``space_rti``) and solves with ``fatrop-warm`` whatever they do not finish.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from lesson_lib.mpc.backends import BACKENDS, Backend, ParametricNLP
from lesson_lib.mpc.config import MPCConfig

WARM_MU_INIT = 1e-6  # fatrop's first barrier parameter from a nearly feasible guess (space_bench)


def _warm_fatrop_options(caps: MPCConfig) -> dict:
    """fatrop's options (``mpc.backends``) with mu_init = ``WARM_MU_INIT``."""
    opts = BACKENDS["fatrop"].options(caps)
    return {**opts, "fatrop": {**opts["fatrop"], "mu_init": WARM_MU_INIT}}


SPACE_SOLVERS: dict[str, Backend] = {
    **{name: BACKENDS[name] for name in ("ipopt", "fatrop", "sqp-qrqp")},
    "fatrop-warm": Backend(
        "fatrop-warm", "fatrop", _warm_fatrop_options, description="fatrop from a small barrier parameter"
    ),
}
RTI_BACKEND = "rti"  # the real-time iteration (``space_rti``), the full solve by "fatrop-warm" when it is not accepted
SPACE_BACKENDS = (*SPACE_SOLVERS, RTI_BACKEND)
COMPILED_SUFFIX = "-c"  # "fatrop-c": fatrop on the compiled NLP
CACHE_ENV = "LESSON_LIB_CODEGEN_CACHE"  # the folder of compiled problems (default ~/.cache/lesson_lib/codegen)
COMPILER_FLAGS = ("-O2", "-fPIC", "-shared")


def split_backend(name: str) -> tuple[str, bool]:
    """ "fatrop-c" -> ("fatrop", True): the back-end and whether the NLP is compiled."""
    compiled = name.endswith(COMPILED_SUFFIX) and name[: -len(COMPILED_SUFFIX)] in SPACE_BACKENDS
    base = name[: -len(COMPILED_SUFFIX)] if compiled else name
    if base not in SPACE_BACKENDS:
        choices = [*SPACE_BACKENDS, *(b + COMPILED_SUFFIX for b in SPACE_BACKENDS)]
        raise ValueError(f"unknown 7-DOF back-end {name!r}; choose one of {choices}")
    return base, compiled


def codegen_cache() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "lesson_lib" / "codegen")


def compiler_available() -> bool:
    return shutil.which("gcc") is not None


class SpaceNLP(ParametricNLP):
    """``ParametricNLP`` (the planar course's warm starts, buffers and time caps) for an NLP
    given as expressions, solved by back-end ``name`` (one of ``SPACE_BACKENDS``, with
    ``COMPILED_SUFFIX`` for its compiled form)."""

    def __init__(
        self,
        label: str,
        w: ca.MX,
        p: ca.MX,
        f: ca.MX,
        g: ca.MX,
        bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        caps: MPCConfig,
        name: str,
        plugin_options: dict | None = None,
    ):
        base, compiled = split_backend(name)
        self.config, self.backend, self.compiled = caps, SPACE_SOLVERS[base], compiled
        self.lbg, self.ubg, self.lbw, self.ubw = bounds
        self.n_w, self.n_g, self.n_p = w.numel(), g.numel(), p.numel()
        self.name = name
        opts = self.backend.options(caps)
        if plugin_options and self.backend.plugin in opts:
            opts[self.backend.plugin] = {**opts[self.backend.plugin], **plugin_options}
        if self.backend.plugin == "fatrop":
            opts["equality"] = [bool(lo == hi) for lo, hi in zip(self.lbg, self.ubg, strict=True)]
        problem = {"x": w, "p": p, "f": f, "g": g}
        if compiled:
            opts.pop("expand", None)  # a compiled library is already flat
            library = compiled_problem(label, self.backend.plugin, problem, opts)
            self.solver = ca.nlpsol(label, self.backend.plugin, str(library), opts)
        else:
            self.solver = ca.nlpsol(label, self.backend.plugin, problem, opts)
        self._bind_buffers()


def write_dependencies(solver: ca.Function, source: Path) -> None:
    """The C source of what ``solver.generate_dependencies`` writes (the NLP's oracle and every
    function the solver derived from it: cost, constraints, gradients, Jacobian, Hessian),
    written to ``source`` in any folder.  generate_dependencies itself takes a bare file name
    and writes into the working directory; changing that directory would move every other
    thread's relative paths with it."""
    write_functions([solver.oracle(), *(solver.get_function(name) for name in solver.get_function())], source)


def write_functions(functions: list[ca.Function], source: Path) -> None:
    """The C source of ``functions`` (one CodeGenerator, as ``Function.generate`` writes one)
    written to ``source`` in any folder, the working directory left as it is."""
    generator = ca.CodeGenerator(source.name)
    for function in functions:
        generator.add(function)
    generator.generate(f"{source.parent}{os.sep}")


def compiled_problem(label: str, plugin: str, problem: dict, opts: dict) -> Path:
    """The shared library of the NLP's functions for ``plugin``: generated as C by CasADi,
    compiled by gcc, cached under the hash of the source (compiled only when not yet there)."""
    if not compiler_available():
        raise RuntimeError("code generation needs a C compiler (gcc) on PATH")
    interpreted = ca.nlpsol(label, plugin, problem, {**opts, "expand": True})
    return _compiled(label, lambda source: write_dependencies(interpreted, source))


def compiled_function(function: ca.Function) -> ca.Function:
    """``function`` as C compiled by gcc into the same cache, loaded back as an external
    Function of the same name, inputs and outputs (the real-time iteration's linearisation,
    ``space_rti``)."""
    library = _compiled(function.name(), lambda source: write_functions([function], source))
    return ca.external(function.name(), str(library))


def _compiled(label: str, write: Callable[[Path], None]) -> Path:
    """The cached shared library of the C that ``write(source)`` writes."""
    if not compiler_available():
        raise RuntimeError("code generation needs a C compiler (gcc) on PATH")
    with tempfile.TemporaryDirectory(prefix="space-codegen-") as folder:
        source = Path(folder) / f"{label}.c"
        write(source)
        text = source.read_bytes()
        key = hashlib.sha256(text + " ".join(COMPILER_FLAGS).encode()).hexdigest()[:16]
        library = codegen_cache() / f"{label}_{key}.so"
        if library.is_file():
            return library
        library.parent.mkdir(parents=True, exist_ok=True)
        partial = library.with_suffix(f".{os.getpid()}.tmp")
        done = subprocess.run(
            ["gcc", *COMPILER_FLAGS, str(source), "-o", str(partial), "-lm"], capture_output=True, text=True
        )
        if done.returncode != 0:
            raise RuntimeError(f"gcc could not compile the NLP: {done.stderr.strip()[-500:]}")
        partial.replace(library)  # atomic: a parallel process sees the whole library or none
    return library
