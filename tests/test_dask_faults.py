"""Campaigns on a real Dask cluster under faults, with real processes and real signals: a
worker process killed mid-campaign is replaced and its throws run again, the records those of
a serial run; a scheduler killed mid-campaign leaves a journal that ``--resume`` finishes
without it, with the serial run's records again."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from lesson_lib.campaign import CampaignOptions, run_campaign, run_journaled_campaign
from lesson_lib.cli.arguments import usable_cores

N, SEED = 24, 0
CLI = [sys.executable, "-m", "lesson_lib"]

pytestmark = pytest.mark.skipif(usable_cores() < 2, reason="needs two usable cores for two workers")


@pytest.fixture(scope="module")
def config():
    """The configuration ``campaign`` runs on its defaults (the early policy)."""
    from lesson_lib.cli.main import build_parser
    from lesson_lib.cli.world_options import world_config

    return world_config(build_parser().parse_args(["campaign"]))


@pytest.fixture(scope="module")
def serial(config) -> list[dict]:
    return without_timing(run_campaign(N, SEED, config).records)


def without_timing(records) -> list[dict]:
    rows = [r if isinstance(r, dict) else r.to_json() for r in records]
    return [{k: v for k, v in r.items() if k != "solve_ms"} for r in rows]


def differing(records: list[dict], serial: list[dict]) -> list[tuple[int, list[str]]]:
    """Each throw whose record differs from the serial run's, with the fields that differ."""
    assert len(records) == len(serial)
    return [(b["index"], [k for k in b if a.get(k) != b[k]]) for a, b in zip(records, serial, strict=True) if a != b]


def records_in(journal: Path) -> int:
    return max(0, len(journal.read_text().splitlines()) - 1) if journal.exists() else 0


def wait_for(condition, timeout: float = 300.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def test_a_killed_dask_worker_is_replaced_and_its_throws_run_again(tmp_path, config, serial):
    import dask.distributed as distributed  # in the test extra: a missing install is a failure, not a skip

    journal = tmp_path / "c.journal.jsonl"
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        before = client.run(os.getpid)
        victim = next(iter(before.values()))
        killed = threading.Event()

        def kill_when_under_way() -> None:
            wait_for(lambda: records_in(journal) >= 2, what="the campaign's first records")
            os.kill(victim, signal.SIGKILL)  # mid-chunk: two chunks per worker are in flight
            killed.set()

        killer = threading.Thread(target=kill_when_under_way, daemon=True)
        killer.start()
        options = CampaignOptions(scheduler=cluster.scheduler_address)
        result = run_journaled_campaign(N, SEED, journal, config, options)
        killer.join(5)
        records = list(result.journal.records())
        result.journal.close()
        wait_for(lambda: len(client.scheduler_info()["workers"]) == 2, 300, "the nanny to restart the worker")
        after = client.run(os.getpid)
    assert killed.is_set() and victim not in after.values(), (before, after)
    assert result.lost is None and result.summary.n == N
    assert [r.index for r in records] == list(range(N))
    assert not [r.index for r in records if r.outcome == "error"], "the killed worker's throws were run again"
    assert differing(without_timing(records), serial) == []


def test_a_scheduler_that_goes_away_leaves_a_journal_that_resume_finishes(tmp_path, serial):
    """The scheduler and two workers as their own processes (``dask scheduler``, ``dask
    worker``), the campaign as the command line; SIGKILL to the scheduler once the journal
    holds some throws: the campaign says so in its last line and exits 1, the records done
    are in the journal and the partial JSON; ``--resume`` on this machine, with no cluster,
    runs the rest."""
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    address_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        dask
        + ["--host", "127.0.0.1", "--port", "0", "--dashboard-address", ":0"]
        + ["--scheduler-file", str(address_file)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    workers = None
    try:
        wait_for(address_file.exists, 120, "the scheduler's address")
        wait_for(lambda: "address" in address_file.read_text(), 10, "the scheduler's address")
        address = json.loads(address_file.read_text())["address"]
        workers = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "2", "--nthreads", "1"]
            + ["--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        out, journal = tmp_path / "c.json", tmp_path / "c.journal.jsonl"
        args = ["campaign", "--n", str(N), "--seed", str(SEED), "--quiet"]
        campaign = subprocess.Popen(
            CLI + args + ["--scheduler", address, "--json", str(out)],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        wait_for(lambda: records_in(journal) >= 2 or campaign.poll() is not None, what="the first records")
        scheduler.send_signal(signal.SIGKILL)
        stdout, stderr = campaign.communicate(timeout=300)
    finally:
        for process in (workers, scheduler):
            if process is not None and process.poll() is None:
                process.send_signal(signal.SIGTERM)
                try:
                    process.wait(30)
                except subprocess.TimeoutExpired:
                    process.kill()
    assert campaign.returncode == 1, (campaign.returncode, stderr[-2000:])
    last = stderr.strip().splitlines()[-1]
    assert last.startswith(f"campaign: the Dask scheduler at {address} went away"), stderr[-2000:]
    assert f"--resume {out}" in last and "Traceback" not in stderr
    done = records_in(journal)
    assert 2 <= done < N and json.loads(out.read_text())["summary"]["partial"]

    resumed = subprocess.run(
        CLI + args + ["--workers", "2", "--resume", str(out)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert resumed.returncode == 0, resumed.stderr
    data = json.loads(out.read_text())
    assert differing(without_timing(data["records"]), serial) == [] and not data["summary"]["partial"]
    assert not journal.exists()


# ------------------------------------------------------------------ the Panda's campaigns on Dask
PANDA_N = 4  # a Panda throw takes seconds: a few are enough for a worker to die in the middle of one


@pytest.fixture(scope="module")
def panda_config():
    """The configuration ``campaign --arm panda`` runs on its defaults."""
    from lesson_lib.cli.main import build_parser
    from lesson_lib.cli.space_command import space_config

    return space_config(build_parser().parse_args(["campaign", "--arm", "panda"]))[0]


def without_panda_timing(records) -> list[dict]:
    """Panda records as JSON, the measured wall times (``scale_check.TIMING_RECORD``) left out."""
    from lesson_lib.cli.scale_check import TIMING_RECORD

    rows = [r if isinstance(r, dict) else r.to_json() for r in records]
    return [{k: v for k, v in r.items() if k not in TIMING_RECORD} for r in rows]


def test_a_dask_worker_killed_during_a_panda_throw_is_replaced_and_the_records_are_the_serial_runs(
    tmp_path, panda_config
):
    """``campaign --arm panda --scheduler``'s driver on a real LocalCluster of two worker
    processes: once the journal holds a record, SIGKILL to a worker that is running a throw;
    its nanny starts another, the scheduler runs the throw again, and the records are a
    serial run's field by field (the measured times aside), none an error."""
    import dask.distributed as distributed

    from lesson_lib.campaign import CampaignOptions
    from lesson_lib.campaign.space_campaign import run_journaled_space_campaign, run_space_campaign

    serial = without_panda_timing(run_space_campaign(PANDA_N, SEED, panda_config))
    journal = tmp_path / "p.journal.jsonl"
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        before = client.run(os.getpid)  # worker address -> its process id
        killed: dict[str, object] = {}

        def kill_a_busy_worker() -> None:
            wait_for(lambda: records_in(journal) >= 1, what="the campaign's first record")
            wait_for(lambda: any(client.processing().values()), 60, "a worker running a throw")
            address, throws = next((a, keys) for a, keys in client.processing().items() if keys)
            os.kill(before[address], signal.SIGKILL)
            killed.update(pid=before[address], throws=len(throws))

        killer = threading.Thread(target=kill_a_busy_worker, daemon=True)
        killer.start()
        result = run_journaled_space_campaign(
            PANDA_N, SEED, journal, panda_config, CampaignOptions(scheduler=cluster.scheduler_address)
        )
        killer.join(5)
        records = list(result.journal.records())
        result.journal.close()
        wait_for(lambda: len(client.scheduler_info()["workers"]) == 2, 300, "the nanny to restart the worker")
        after = client.run(os.getpid)
    assert killed and killed["pid"] not in after.values(), (killed, before, after)
    assert killed["throws"] >= 1, "the worker killed had a throw to run"
    assert result.lost is None and result.summary.n == PANDA_N and not result.summary.partial
    assert [r.index for r in records] == list(range(PANDA_N))
    assert not [r.index for r in records if r.outcome == "error"], "the killed worker's throw was run again"
    assert differing(without_panda_timing(records), serial) == []
