"""Panda campaigns through a journal, as the planar arm's run (issue 26 for lesson 12's arm):
killed with SIGKILL and resumed, the final JSON is the uninterrupted run's; another
configuration's journal is refused in one line before any throw runs.

A Panda throw takes seconds, so the campaigns here are three throws long."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from lesson_lib.campaign.journal import CampaignKey, Journal
from lesson_lib.campaign.space_campaign import SPACE_RECORDS, space_campaign_key, summarise
from lesson_lib.cli.scale_check import kill_and_resume
from lesson_lib.core.scenarios import WRITE_UP_THROWS
from lesson_lib.loop import LoopConfig
from lesson_lib.loop.space_config import SpaceLoopConfig
from lesson_lib.loop.space_episode import SpaceRecord

CLI = [sys.executable, "-m", "lesson_lib"]


def test_a_panda_campaign_killed_with_sigkill_and_resumed_writes_the_uninterrupted_json(tmp_path):
    """Three throws on two worker processes run uninterrupted and, side by side, killed
    (SIGKILL to the process group, its workers too) once the journal holds one record, then
    ``--resume``d: the two JSONs equal field by field but for the measured wall times, the kept
    record as the journal had it, the summary the one of the records.  (One worker, in the
    campaign's own process: test_space_loop's command-line test.)"""
    check = kill_and_resume(3, 0, tmp_path, workers=2, extra=("--arm", "panda"), at=1 / 3)
    assert check.holds, check.report()
    assert 1 <= check.kept_at_kill < 3
    data = json.loads((tmp_path / "B.json").read_text())
    assert data["arm"] == "panda" and data["n"] == 3 and data["stopped_by"] is None
    assert [r["index"] for r in data["records"]] == [0, 1, 2]
    assert data["summary"] == summarise((SpaceRecord(**r) for r in data["records"]), 3).to_json()
    assert data["summary"]["partial"] is False


def test_a_panda_campaign_stopped_by_sigterm_saves_a_partial_json_that_resume_completes(tmp_path):
    """SIGTERM once the journal holds a record, while the second throw's first looks solve
    in the campaign's own process (one worker): exit 128 + 15; on stderr only the campaign's
    own lines (no "KeyboardInterrupt" from a CasADi solve the signal came in, no traceback);
    the journal holds the one whole record, the JSON is that (``stopped_by``, the summary
    partial); ``--resume`` runs the rest."""
    import signal
    import time

    out, journal = tmp_path / "c.json", tmp_path / "c.journal.jsonl"
    args = ["campaign", "--arm", "panda", "--n", "2", "--quiet"]
    proc = subprocess.Popen(CLI + args + ["--json", str(out)], cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while (not journal.exists() or len(journal.read_text().splitlines()) < 2) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    foreign = [line for line in stderr.splitlines() if not line.startswith("campaign: ")]
    assert foreign == [], stderr
    assert "stopped by SIGTERM: 1 of 2 throws done" in stderr.splitlines()[-1] and "--resume" in stderr
    lines = journal.read_text().splitlines()
    assert len(lines) == 2 and all(line.endswith("}") for line in lines), lines
    kept = SpaceRecord(**json.loads(lines[1])["record"])
    assert kept.index == 0 and kept.outcome != "error", kept
    partial = json.loads(out.read_text())
    assert (partial["n"], partial["stopped_by"], len(partial["records"])) == (1, "SIGTERM", 1)
    assert partial["summary"]["partial"] is True and journal.exists()
    resumed = run(args + ["--resume", str(out)], tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    whole = json.loads(out.read_text())
    assert [r["index"] for r in whole["records"]] == [0, 1] and whole["summary"]["partial"] is False
    assert whole["records"][0] == partial["records"][0] and not journal.exists()


def run(args: list[str], cwd) -> subprocess.CompletedProcess:
    return subprocess.run(CLI + args, capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.mark.parametrize(
    ("other", "field"),
    [
        (["--seed", "4"], "seed 3 (here 4)"),
        (["--seed", "3", "--policy", "write-up"], "policy 'early' (here 'window')"),
        (["--seed", "3", "--drag"], "world"),
    ],
)
def test_another_panda_campaigns_journal_is_refused_in_one_line(tmp_path, other, field):
    """A journal of the Panda's seed 3, early rule: resuming it as another seed, rule or world
    is refused in one line before any throw runs."""
    from lesson_lib.cli.main import build_parser
    from lesson_lib.cli.space_command import space_config

    args = build_parser().parse_args(["campaign", "--arm", "panda", "--seed", "3"])
    config, _ = space_config(args)
    Journal.create(tmp_path / "c.journal.jsonl", space_campaign_key(3, config), 3, SPACE_RECORDS).close()
    proc = run(["campaign", "--arm", "panda", "--n", "3", *other, "--resume", str(tmp_path / "c.json")], tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "another campaign" in lines[0] and field in lines[0], lines[0]


def test_a_planar_journal_is_not_continued_as_a_panda_campaign_nor_the_other_way(tmp_path):
    """The arm is part of a journal's key: a planar campaign's journal resumed with
    ``--arm panda`` is refused in one line naming the arm, and a Panda's with the planar arm."""
    planar = CampaignKey.of(0, LoopConfig(), WRITE_UP_THROWS)
    panda = space_campaign_key(0, SpaceLoopConfig())
    assert planar.arm == "prr" and panda.arm == "panda" and planar.digest != panda.digest
    for key, arm, said in ((planar, ["--arm", "panda"], "arm 'prr' (here 'panda')"), (panda, [], "arm 'panda'")):
        Journal.create(tmp_path / "c.journal.jsonl", key, 3).close()
        proc = run(["campaign", *arm, "--n", "3", "--resume", str(tmp_path / "c.json")], tmp_path)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert "another campaign" in lines[0] and said in lines[0], lines[0]


def test_a_stop_signal_in_the_middle_of_a_casadi_solve_stops_after_it_and_prints_nothing(capfd):
    """The cause of the stray "KeyboardInterrupt": CasADi's solvers poll for signals, and the
    handler's exception raised in that poll cannot get out (CasADi prints a line and the
    solve returns as if nothing came, or fails).  A real IPOPT solve of 0.3 s or so, a real
    SIGTERM a third of the way in, under ``stop_on_signals(in_process=True)``, the campaign's
    guard when the throws run in its own process: ``Stopped`` comes out, after the solve,
    and nothing is written to stderr."""
    import os
    import signal
    import threading
    import time

    import casadi as ca
    import numpy as np
    import pytest

    from lesson_lib.campaign.workers import Stopped, stop_on_signals

    x = ca.MX.sym("x", 300)
    rosenbrock = ca.sumsqr(1 - x[:-1]) + 100 * ca.sumsqr(x[1:] - x[:-1] ** 2)
    ipopt = {"print_level": 0, "sb": "yes", "tol": 1e-12}
    solver = ca.nlpsol("chain", "ipopt", {"x": x, "f": rosenbrock}, {"print_time": False, "ipopt": ipopt})
    x0 = -1.2 * np.ones(300)
    times = []
    for _ in range(2):  # the shorter of two, so that the signal comes well inside the third
        start = time.perf_counter()
        solver(x0=x0)
        times.append(time.perf_counter() - start)
    solve_s = min(times)
    capfd.readouterr()
    handler_before = signal.getsignal(signal.SIGTERM)
    timer = threading.Timer(solve_s / 3, os.kill, (os.getpid(), signal.SIGTERM))
    with pytest.raises(Stopped) as stop:
        with stop_on_signals(in_process=True) as flag:
            timer.start()
            solver(x0=x0)
            timer.join()  # never leave the guard before the signal (its default would end pytest)
    assert stop.value.signal_name == "SIGTERM" and flag.signal_name == "SIGTERM"
    assert capfd.readouterr().err == ""
    assert signal.getsignal(signal.SIGTERM) is handler_before  # the guard's handler is gone


@pytest.mark.parametrize(
    ("flags", "said"),
    [
        (["--backend", "ipopt"], "argument --backend: ipopt is a back-end of the planar arm's MPC"),
        (["--scheduler", "127.0.0.1:9"], "argument --scheduler: no Dask scheduler answers at tcp://127.0.0.1:9"),
        (["--camera", "stereo"], "argument --camera: the stereo cameras are placed for the planar arm's throws"),
    ],
)
def test_a_bad_flag_for_a_panda_campaign_is_refused_in_one_line_before_any_throw(tmp_path, flags, said):
    """The planar MPC's ``--backend`` (the Panda's solver is ``--space-backend``), a Dask
    scheduler that does not answer, the planar arm's stereo rig: exit 2, one line naming the
    flag, no journal."""
    proc = run(["campaign", "--arm", "panda", "--n", "1", *flags, "--json", str(tmp_path / "c.json")], tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert said in lines[0], lines[0]
    assert not list(tmp_path.iterdir())


def test_a_stop_signal_during_a_table_commands_campaign_stops_the_table_and_is_not_swallowed():
    """``compare``, ``degrade`` and ``catches`` run their rows' campaigns (``run_campaign``,
    which installs no guard of its own) under their command's guard: a SIGTERM in the middle
    must come out of the rows as ``Stopped`` (the command then writes nothing and exits
    128 + 15).  It did not: the campaign took the stop for its own and returned the throws
    done so far, and ``compare`` printed a table of them as if whole and exited 0.  A real
    planar campaign of 10^5 throws in this process, a real SIGTERM after 1.5 s."""
    import os
    import signal
    import threading

    import pytest

    from lesson_lib.campaign import compare_policies
    from lesson_lib.campaign.workers import Stopped, stop_on_signals

    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGTERM))
    rows = None
    with pytest.raises(Stopped):
        with stop_on_signals(in_process=True):
            timer.start()
            rows = compare_policies(100_000, 0, ["early"])
    timer.join()
    assert rows is None


def test_compare_with_the_panda_runs_the_same_throws_under_each_policy_one_row_each(tmp_path):
    """``compare --arm panda``: each of ``--policies`` carried over to the Panda as
    ``campaign --arm panda --policy`` does (write-up: the batch fit and the window rule;
    early: the Kalman filter and the early rule), the same throws for each, one row a policy
    in the table and in ``--json``, each row a whole campaign's summary."""
    from lesson_lib.cli.main import build_parser
    from lesson_lib.cli.space_command import space_config, space_policy_configs

    argv = ["compare", "--arm", "panda", "--n", "2", "--policies", "write-up", "early"]
    configs = space_policy_configs(build_parser().parse_args(argv))
    for (name, config), estimator, rule in zip(configs, ("batch", "kalman"), ("Window", "Early"), strict=True):
        policy = build_parser().parse_args(["campaign", "--arm", "panda", "--policy", name])
        assert config == space_config(policy)[0], name
        assert config.estimator == estimator and type(config.decision).__name__ == f"Space{rule}Rule", config

    out = tmp_path / "rows.json"
    proc = run([*argv, "--json", str(out)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = [line for line in proc.stdout.splitlines() if line.startswith("| ") and "policy" not in line]
    assert [line.split(" | ")[0] for line in table] == ["| write-up", "| early"], proc.stdout
    rows = json.loads(out.read_text())
    assert [r["policy"] for r in rows] == ["write-up", "early"]
    assert all(r["n"] == 2 and r["partial"] is False and r["errors"] == 0 for r in rows), rows
    assert all(r["feasible_by_truth"] == rows[0]["feasible_by_truth"] for r in rows), "the same throws"


def test_the_pandas_solver_given_with_the_planar_arm_is_refused_in_one_line(tmp_path):
    """``--space-backend`` without ``--arm panda`` would be ignored: exit 2, one line that
    says to add ``--arm panda``, nothing run."""
    proc = run(["campaign", "--n", "1", "--space-backend", "ipopt", "--json", str(tmp_path / "c.json")], tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "argument --space-backend: ipopt is the Panda's solver; add --arm panda" in lines[0]
    assert not list(tmp_path.iterdir())


def test_degrade_with_the_panda_runs_lesson_10s_worlds_on_the_same_throws(tmp_path):
    """``degrade --arm panda``: the ideal world, each of lesson 10's effects alone without and
    with its compensation, then all four, as the planar table has them, on the Panda's
    configuration of ``--policy``: each row's part on (a 60 Hz camera 30 ms late, 30 ms of
    latency, drag with the drag estimator when compensated, torque motors with feed-forward
    when compensated), the compensated "all four" the ``--world real`` world but for its
    measured latency; one row a world in the table and in ``--json``."""
    from lesson_lib.campaign.tables import degradation_configs
    from lesson_lib.cli.main import build_parser
    from lesson_lib.cli.space_command import space_config, space_degradation
    from lesson_lib.loop.space_config import SpaceLoopConfig

    argv = ["degrade", "--arm", "panda", "--n", "1"]
    assert "policy early" in space_degradation(build_parser().parse_args(argv))[1]
    base = space_config(build_parser().parse_args(["campaign", "--arm", "panda"]))[0]
    rows = dict(degradation_configs(base))
    assert isinstance(base, SpaceLoopConfig) and rows["ideal world"] == base
    camera = rows["60 Hz camera, 30 ms delay, compensated"].camera
    assert camera.rate_hz == 60.0 and camera.delay_s == 0.03 and camera.frame_time == "capture"
    assert rows["30 ms compute latency, uncompensated"].latency.handling == "from-start"
    drag_on = rows["air drag on the ball, compensated"]
    assert drag_on.drag is not None and drag_on.estimator == "drag"
    assert rows["air drag on the ball, uncompensated"].estimator == "kalman"
    assert rows["torque-limited motors, compensated"].motors.feedforward is True
    assert rows["torque-limited motors, uncompensated"].motors.feedforward is False
    real = space_config(build_parser().parse_args(["campaign", "--arm", "panda", "--world", "real"]))[0]
    everything = rows["all four, compensated"]
    assert dataclasses.replace(everything, latency=real.latency) == real
    assert everything.latency.seconds == 0.03 and not everything.latency.measured

    out = tmp_path / "rows.json"
    proc = run([*argv, "--quiet", "--json", str(out)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = [line.split(" | ")[0][2:] for line in proc.stdout.splitlines() if line.startswith("| ")]
    assert table == ["world", *rows], proc.stdout
    assert [r["policy"] for r in json.loads(out.read_text())] == list(rows)
