"""Random bad input, for the command line and the API (property-based, with Hypothesis).

For every command and argument, a value drawn from what that argument does not accept must
give a non-zero exit, one line on stderr naming the argument, no traceback, and leave an
output file already present unchanged.  The API's entry points must raise ValueError (or
the module's own subclass) naming the parameter.  Hypothesis is derandomized here, so CI
sees the same cases every run.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lesson_lib.cli.main as cli
from lesson_lib.cli.arguments import usable_cores
from lesson_lib.core.ballistics import BallState

FUZZ = settings(
    max_examples=60,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
CORES = usable_cores()


def _is_int_in(text: str, low: int, high: int | None) -> bool:
    try:
        value = int(text, 10)
    except ValueError:
        return False
    return value >= low and (high is None or value <= high)


def _is_finite_float(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def bad_int(low: int, high: int | None):
    """Text that is not an integer in [low, high]."""
    outside = st.integers(max_value=low - 1)
    if high is not None:
        outside = outside | st.integers(min_value=high + 1)
    return (
        outside.map(str)
        | st.floats(allow_nan=True, allow_infinity=True).map(repr)
        | st.text(min_size=0, max_size=8)
        | st.sampled_from(["1e3", "nan", "-0.5", "2.0", "", " ", "0x10", "ten"])
    ).filter(lambda s: not _is_int_in(s, low, high) and not s.startswith("-"))


def bad_int_negative(low: int, high: int | None):
    """Negative integers, written as argparse sees them (a leading minus)."""
    return st.integers(max_value=min(low - 1, -1)).map(str)


def bad_float():
    """Text that is not a finite number."""
    return (
        st.sampled_from(["nan", "inf", "-inf", "NaN", "Infinity", "1e999", "three", "", "1,5"]) | st.text(max_size=6)
    ).filter(lambda s: not _is_finite_float(s))


def bad_real(low: float, high: float):
    """Text that is not a number in (low, high]."""
    return (
        bad_float() | st.floats(max_value=low).map(repr) | st.floats(min_value=high, exclude_min=True).map(repr)
    ).filter(lambda s: not (_is_finite_float(s) and low < float(s) <= high))


# (command, argument, strategy of bad values, values for the other arguments)
CASES = [
    ("demo", "--seed", bad_int(0, None)),
    ("demo", "--seed", bad_int_negative(0, None)),
    ("campaign", "--seed", bad_int(0, None)),
    ("campaign", "--n", bad_int(1, 10**9)),
    ("campaign", "--n", bad_int_negative(1, 10**9)),
    ("campaign", "--workers", bad_int(1, CORES)),
    ("campaign", "--workers", bad_int_negative(1, CORES)),
    ("bench", "--episodes", bad_int(1, 10_000)),
    ("bench", "--throws", bad_int(1, 10**7)),
    ("grade", "--timeout", bad_real(0.0, 86400.0)),
    ("grade", "--workers", bad_int(1, CORES)),
    ("campaign", "--camera-rate", bad_real(0.0, 10_000.0)),
    (
        "demo",
        "--camera-delay",
        bad_real(0.0, 1.0).filter(lambda s: s != "0" and not (_is_finite_float(s) and float(s) == 0.0)),
    ),
    ("campaign", "--latency", bad_real(0.0, 1.0).filter(lambda s: not (_is_finite_float(s) and float(s) == 0.0))),
    ("campaign", "--camera-drop", bad_real(0.0, 0.99).filter(lambda s: not (_is_finite_float(s) and float(s) == 0.0))),
]
VECTOR_CASES = [("demo", "--p0"), ("demo", "--v0")]
OUTPUTS = {"demo": "--html", "campaign": "--json", "bench": "--json", "grade": "--csv"}


def _run_cli(argv: list[str], capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as stop:
        cli.main(argv)
    err = capsys.readouterr().err
    return int(stop.value.code or 0), err


def _assert_refused(code: int, err: str, argument: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1 and argument in lines[0], err
    assert "Traceback" not in err


def _command_line(command: str, argument: str, value: str, out: Path) -> list[str]:
    argv = [command]
    if command == "grade":
        argv.append(str(out.parent))
    # the value glued with "=" so that text starting with "-" stays a value of this argument
    argv += [f"{argument}={value}", OUTPUTS[command], str(out)]
    return argv


@pytest.mark.parametrize("command, argument, values", CASES, ids=[f"{c} {a}" for c, a, _ in CASES])
def test_random_bad_values_are_refused_and_outputs_kept(tmp_path_factory, capsys, command, argument, values):
    folder = tmp_path_factory.mktemp("fuzz")
    out = folder / "existing.out"
    out.write_text("the previous result\n")

    @FUZZ
    @given(value=values)
    def check(value: str) -> None:
        code, err = _run_cli(_command_line(command, argument, value, out), capsys)
        _assert_refused(code, err, argument)
        assert out.read_text() == "the previous result\n"

    check()


@pytest.mark.parametrize("command, argument", VECTOR_CASES)
def test_random_non_finite_throws_are_refused(tmp_path_factory, capsys, command, argument):
    folder = tmp_path_factory.mktemp("fuzz")
    out = folder / "existing.html"
    out.write_text("<html>previous</html>")

    @FUZZ
    @given(
        position=st.integers(0, 2),
        bad=bad_float().filter(lambda s: not s.startswith("-") or s.lower() in ("-inf", "-nan")),
        good=st.floats(-10, 10),
    )
    def check(position: int, bad: str, good: float) -> None:
        values = [repr(good)] * 3
        values[position] = bad
        argv = [command, argument, *values, OUTPUTS[command], str(out)]
        code, err = _run_cli(argv, capsys)
        assert code == 2 and argument in err and len(err.strip().splitlines()) == 1, (argv, err)
        assert out.read_text() == "<html>previous</html>"

    check()


@FUZZ
@given(name=st.sampled_from(["folder", "missing", "empty", "file-in-file"]), command=st.sampled_from(sorted(OUTPUTS)))
def test_random_unwritable_outputs_are_refused(tmp_path_factory, capsys, name, command):
    folder = tmp_path_factory.mktemp("out")
    blocker = folder / "a-file"
    blocker.write_text("x")
    path = {
        "folder": str(folder),
        "missing": str(folder / "no" / "such" / "x.out"),
        "empty": "",
        "file-in-file": str(blocker / "x.out"),
    }[name]
    argv = [command] + ([str(folder)] if command == "grade" else []) + [f"{OUTPUTS[command]}={path}"]
    code, err = _run_cli(argv, capsys)
    _assert_refused(code, err, OUTPUTS[command])
    assert blocker.read_text() == "x"


# ------------------------------------------------------------------ the API
LOOP_FIELDS = {
    "noise_sigma": st.floats(max_value=-1e-12) | st.just(math.nan) | st.just(math.inf),
    "solve_rate_hz": st.floats(max_value=0.0) | st.just(math.nan),
    "hit_radius": st.floats(max_value=0.0) | st.just(-math.inf),
    "t_max_s": st.floats(max_value=0.25) | st.just(math.nan),
    "observation_window_s": st.floats(max_value=-1e-9) | st.floats(min_value=4.0, max_value=1e9),
    "gravity_prior_std": st.floats(max_value=0.0) | st.just(math.nan),
    "plausible_sigmas": st.floats(max_value=-1e-9) | st.just(math.nan),
    "camera": st.integers() | st.text(max_size=4) | st.just(True),
    "motors": st.none() | st.text(max_size=8) | st.just(1.0),
    "decision": st.none() | st.sampled_from(["window", "early"]),
    "estimator": st.text(max_size=8).filter(lambda s: s not in ("batch", "kalman", "drag")),
    "backend": st.text(max_size=10).filter(lambda s: s not in ("ipopt", "fatrop", "sqp-qrqp", "sqp-osqp", "osqp")),
}


@FUZZ
@given(data=st.data(), field=st.sampled_from(sorted(LOOP_FIELDS)))
def test_random_bad_loop_configs_are_refused_naming_the_field(data, field):
    from lesson_lib.loop.config import LoopConfig
    from lesson_lib.mpc.backends import BACKENDS

    value = data.draw(LOOP_FIELDS[field])
    if field == "backend" and value in BACKENDS:
        return
    with pytest.raises(ValueError, match=f"LoopConfig.{field}"):
        LoopConfig(**{field: value})


PART_FIELDS = {
    ("CameraConfig", "rate_hz"): st.floats(max_value=0.0) | st.just(math.nan) | st.just(math.inf),
    ("CameraConfig", "delay_s"): st.floats(max_value=-1e-9) | st.just(math.nan),
    ("CameraConfig", "drop_rate"): st.floats(min_value=1.0, max_value=1e9) | st.floats(max_value=-1e-9),
    ("CameraConfig", "frame_time"): st.text(max_size=8).filter(lambda s: s not in ("capture", "arrival")),
    ("LatencyConfig", "seconds"): st.floats(max_value=-1e-9) | st.just(math.nan) | st.just(math.inf),
    ("LatencyConfig", "handling"): st.text(max_size=8).filter(lambda s: s not in ("compensated", "time-stamped")),
    ("TorqueMotors", "effort_scale"): st.floats(max_value=0.0) | st.just(math.nan),
    ("EarlyRule", "commit"): st.floats(min_value=1.0 + 1e-9, max_value=1e9) | st.floats(max_value=-1e-9),
    ("CatchConfig", "matching"): st.text(max_size=8).filter(lambda s: s not in ("off", "cost", "constraint")),
}


@FUZZ
@given(data=st.data(), key=st.sampled_from(sorted(PART_FIELDS)))
def test_random_bad_parts_are_refused_naming_the_part_and_field(data, key):
    from lesson_lib.control import EarlyRule, LatencyConfig
    from lesson_lib.sensing.camera import CameraConfig
    from lesson_lib.world.catch_judge import CatchConfig
    from lesson_lib.world.motors import TorqueMotors

    parts = {c.__name__: c for c in (CameraConfig, LatencyConfig, TorqueMotors, EarlyRule, CatchConfig)}
    part, field = key
    with pytest.raises(ValueError, match=f"{part}.{field}"):
        parts[part](**{field: data.draw(PART_FIELDS[key])})


@FUZZ
@given(
    sigma=st.floats(max_value=-1e-300) | st.just(math.nan) | st.just(math.inf),
    n=st.integers(5, 40),
)
def test_random_bad_sigmas_are_an_estimation_error(sigma, n):
    from lesson_lib.estimation import EstimationError, fit_trajectory

    t = np.arange(n) / 240.0
    with pytest.raises(EstimationError, match="sigma"):
        fit_trajectory(t, np.zeros((n, 3)), 0.05, sigma)


@FUZZ
@given(
    times=st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=3), min_size=0, max_size=12),
)
def test_random_observation_times_never_escape_as_another_error(times):
    """Whatever the times, the fit succeeds or raises EstimationError: never a bare
    ValueError, a LinAlgError or a warning turned result of nan."""
    from lesson_lib.estimation import EstimationError, fit_trajectory

    p = np.zeros((len(times), 3))
    try:
        fit = fit_trajectory(times, p)
    except EstimationError:
        return
    assert np.all(np.isfinite(fit.cz)) and np.all(np.isfinite(fit.cx)), fit


@FUZZ
@given(
    name=st.sampled_from(["n", "seed", "workers"]),
    value=st.one_of(st.integers(max_value=-1), st.floats(allow_nan=True), st.text(max_size=3), st.just(True)),
)
def test_random_bad_campaign_arguments_are_refused_naming_them(name, value):
    from lesson_lib.campaign import run_campaign

    if name == "workers" and isinstance(value, int) and not isinstance(value, bool) and value >= 1:
        return
    kwargs = {"n": 1, "seed": 0, "workers": 1, name: value}
    with pytest.raises(ValueError, match=f"^{name} must be an integer"):
        run_campaign(kwargs["n"], kwargs["seed"], workers=kwargs["workers"])


# ------------------------------------------------------------------ a worker that dies
class _PoisonThrow(BallState):
    """A throw that kills the process that unpickles it: its worker always dies."""

    def __reduce__(self):
        return (os._exit, (3,))


@pytest.mark.skipif(CORES < 2, reason="needs two usable cores")
def test_a_throw_whose_worker_dies_twice_is_recorded_and_the_rest_go_on():
    from lesson_lib.campaign import Job, iter_campaign, make_jobs

    jobs = make_jobs(6, seed=0)
    jobs[2] = Job(2, _PoisonThrow(jobs[2].throw.p, jobs[2].throw.v), jobs[2].seed)
    records = sorted((r for batch in iter_campaign(jobs, workers=2) for r in batch), key=lambda r: r.index)
    assert [r.index for r in records] == list(range(6))
    poisoned = records[2]
    assert (poisoned.outcome, poisoned.reason) == ("error", "worker_died")
    assert "died twice (exit code 3)" in poisoned.message
    assert all(r.outcome != "error" for i, r in enumerate(records) if i != 2)
