"""The 7-DOF OCP's back-ends (mpc.space_solvers): the compiled NLP solves to the same plan as
the interpreted one, fatrop to the same plan as IPOPT, and the compiled library is reused."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from space_mpc_fixtures import P_MEET, V_BALL

from lesson_lib.core.panda import PANDA_READY_POSE
from lesson_lib.mpc.space_arm import panda_model
from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC
from lesson_lib.mpc.space_solvers import CACHE_ENV, WARM_MU_INIT, compiler_available, split_backend

# a short horizon: the same problem, compiled in seconds; the meeting alone (space_mpc_fixtures.MEETING_ALONE)
CONFIG = SpaceMPCConfig(N=4, match_weight=0.0, upright_weight=0.0)
T = 0.8


def _solve(backend: str):
    arm = panda_model()  # from Franka's ready pose: the meeting point above was chosen for it
    return SpaceFixedTimeMPC(arm.chain, arm.boxes, CONFIG, backend=backend).solve(
        np.array(PANDA_READY_POSE), np.zeros(7), P_MEET, V_BALL, T
    )


def test_fatrop_and_ipopt_find_the_same_plan():
    a, b = _solve("ipopt"), _solve("fatrop")
    assert a.success and b.success
    assert np.abs(a.q - b.q).max() < 1e-5 and a.cost == pytest.approx(b.cost, rel=1e-6)


@pytest.mark.skipif(not compiler_available(), reason="code generation needs gcc")
def test_the_compiled_problem_solves_to_the_interpreted_plan(tmp_path, monkeypatch):
    """fatrop on the library gcc built from CasADi's C: the same iterations and plan as on
    the expression graph, to 1e-9; a second solver finds the library in the cache."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    interpreted, compiled = _solve("fatrop"), _solve("fatrop-c")
    libraries = list(tmp_path.glob("*.so"))
    assert compiled.success and len(libraries) == 1
    assert compiled.iterations == interpreted.iterations
    assert np.abs(compiled.q - interpreted.q).max() < 1e-9 and np.abs(compiled.qddot - interpreted.qddot).max() < 1e-9
    again = _solve("fatrop-c")
    assert list(tmp_path.glob("*.so")) == libraries and np.array_equal(again.q, compiled.q)


def test_an_unknown_back_end_is_refused_with_the_choices():
    assert split_backend("ipopt-c") == ("ipopt", True) and split_backend("fatrop") == ("fatrop", False)
    with pytest.raises(ValueError, match="fatrop-c"):
        split_backend("snopt")


@pytest.mark.skipif(not compiler_available(), reason="code generation needs gcc")
def test_fatrop_warm_compiled_re_plans_as_interpreted(tmp_path, monkeypatch):
    """A re-plan 50 ms on from the shifted plan, solved from fatrop-warm's small barrier
    parameter (on 4 intervals the shifted plan is 0.35 off the dynamics: the threshold is
    raised to 1 for the test), takes the same iterations to the same plan, to 1e-9, compiled
    or not, and not fatrop's iterations (the warm solver did run)."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    arm, config = panda_model(), replace(CONFIG, warm_violation=1.0)
    plan = _solve("fatrop")
    q, qdot, _ = plan.reference_at(0.05)
    shifted = plan.shifted(0.05, q, qdot, T - 0.05)
    interpreted, compiled, fatrop = (
        SpaceFixedTimeMPC(arm.chain, arm.boxes, config, backend=b).solve(
            q, qdot, P_MEET, V_BALL, T - 0.05, warm=shifted
        )
        for b in ("fatrop-warm", "fatrop-warm-c", "fatrop")
    )
    assert compiled.success and compiled.iterations == interpreted.iterations != fatrop.iterations
    assert np.abs(compiled.q - interpreted.q).max() < 1e-9 and np.abs(compiled.qddot - interpreted.qddot).max() < 1e-9


def test_fatrop_warm_hands_a_guess_it_finds_no_plan_from_to_fatrop():
    """0.1 s is too short to reach the meeting from the shifted plan (the accelerations'
    limits): the small barrier parameter finds no plan (the guess is let through to it by a
    threshold of 100), and fatrop-warm then solves the same guess as fatrop does.  The plan
    counts both solves' iterations, each equal to that of the solver it stands for (fatrop
    from mu_init = WARM_MU_INIT, and fatrop)."""
    arm = panda_model()
    config = replace(CONFIG, warm_violation=100.0)
    plan = _solve("fatrop")
    q, qdot, _ = plan.reference_at(0.05)
    shifted = plan.shifted(0.05, q, qdot, 0.1)
    small_mu = replace(config, fatrop_mu_init=WARM_MU_INIT)
    solvers = [
        SpaceFixedTimeMPC(arm.chain, arm.boxes, c, backend=b)
        for c, b in ((config, "fatrop-warm"), (small_mu, "fatrop"), (config, "fatrop"))
    ]
    both, warm, fatrop = (m.solve(q, qdot, P_MEET, V_BALL, 0.1, warm=shifted) for m in solvers)
    assert not warm.success and not fatrop.success and not both.success
    assert both.reason == "solver_failed" and both.iterations == warm.iterations + fatrop.iterations


@pytest.mark.skipif(not compiler_available(), reason="code generation needs gcc")
def test_the_compiled_real_time_iteration_steps_as_the_interpreted_one(tmp_path, monkeypatch):
    """ "rti-c" evaluates the QP step's linearisation and constraints from gcc's library: from
    the same shifted plan, the same step, to 1e-9, and both libraries in the cache."""
    from lesson_lib.mpc.space_mpc import ocp_parameters

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    arm, plan = panda_model(), _solve("fatrop")
    q, qdot, _ = plan.reference_at(0.05)
    shifted, moved = plan.shifted(0.05, q, qdot, T - 0.05), P_MEET + np.array([0.0, 0.004, 0.0])
    p = ocp_parameters(np.concatenate([q, qdot]), moved, V_BALL, T - 0.05)
    steps = [
        SpaceFixedTimeMPC(arm.chain, arm.boxes, CONFIG, backend=b).rti.iterate(shifted, p, 1) for b in ("rti", "rti-c")
    ]
    assert all(np.all(np.isfinite(step.w)) for step in steps) and np.abs(steps[0].w - shifted).max() > 1e-3
    assert np.abs(steps[1].w - steps[0].w).max() < 1e-9 and steps[1].cost == pytest.approx(steps[0].cost, rel=1e-12)
    libraries = [path.name for path in tmp_path.glob("rti_*.so")]
    assert sorted(name.rsplit("_", 1)[0] for name in libraries) == ["rti_g", "rti_lin"]
