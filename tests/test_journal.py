"""A campaign's journal: records streamed as they finish, a campaign killed with SIGKILL and
resumed writes the JSON of an uninterrupted one, another campaign's journal is refused, a torn
last line is cut off, the summary's percentiles are np.percentile's, and memory does not grow
with the number of throws.

The memory figure of the README's claim comes from this file run as a script (a fresh process
per n, records made up so that 10^5 throws take seconds, not a day):

    python tests/test_journal.py --memory 1000 10000 100000
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from lesson_lib.campaign import (
    CampaignKey,
    Journal,
    JournalError,
    TenthsReport,
    campaign_json_chunks,
    run_campaign,
    run_journaled_campaign,
    summarize,
)
from lesson_lib.campaign.jobs import Job
from lesson_lib.campaign.quantiles import StreamingPercentiles, resolve
from lesson_lib.core.scenarios import WRITE_UP_THROWS
from lesson_lib.loop import LoopConfig
from lesson_lib.loop.episode import EpisodeRecord

CLI = [sys.executable, "-m", "lesson_lib"]
TIMING = "solve_ms"  # measured wall time: differs between any two runs, interrupted or not


def run(args: list[str], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(CLI + args, capture_output=True, text=True, cwd=cwd, timeout=timeout)


def without_timing(data: dict) -> dict:
    """A campaign's JSON with the measured solve times taken out of records and summary."""
    records = [{k: v for k, v in r.items() if k != TIMING} for r in data["records"]]
    summary = {k: v for k, v in data["summary"].items() if k != TIMING}
    return {**data, "records": records, "summary": summary, "solve_ms_n": data["summary"][TIMING]["n"]}


def journal_lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()[1:]]


# ------------------------------------------------------------------ killed and resumed
N_KILLED = 16


def test_a_campaign_killed_with_sigkill_and_resumed_writes_the_uninterrupted_json(tmp_path):
    """A real process, killed with SIGKILL (no handler runs) once its journal holds a few
    throws; ``--resume`` keeps those (their solve times too: they were not run again), runs the
    rest, and writes the JSON an uninterrupted run writes: records and summary the same (the
    measured solve times apart, which differ between any two runs), the summary exactly the
    one of its records, the text exactly ``CampaignResult``'s."""
    out, journal = tmp_path / "c.json", tmp_path / "c.journal.jsonl"
    args = ["campaign", "--n", str(N_KILLED), "--seed", "3", "--workers", "2", "--quiet"]
    proc = subprocess.Popen(CLI + args + ["--json", str(out)], cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while (not journal.exists() or len(journal.read_text().splitlines()) < 1 + 4) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists(), "a killed campaign wrote no JSON"
    kept = {e["record"]["index"]: e["record"] for e in journal_lines(journal)}
    assert 4 <= len(kept) < N_KILLED, len(kept)

    resumed = run(args + ["--resume", str(out)], tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert not journal.exists(), "the journal of a finished campaign is removed"
    text = out.read_text()
    data = json.loads(text)
    assert [r["index"] for r in data["records"]] == list(range(N_KILLED))
    for index, record in kept.items():  # kept as they were, not run again
        assert data["records"][index] == record

    records = [EpisodeRecord(**r) for r in data["records"]]
    assert data["summary"] == summarize(records).to_json()
    head = {k: data[k] for k in ("seed", "backend", "policy", "world", "n", "stopped_by")}
    assert text == "".join(campaign_json_chunks(head, records, summarize(records)))

    whole = run(args + ["--json", str(tmp_path / "whole.json")], tmp_path)
    assert whole.returncode == 0, whole.stderr
    assert without_timing(data) == without_timing(json.loads((tmp_path / "whole.json").read_text()))


def test_the_scale_check_holds_at_small_n_and_sees_a_wrong_record(tmp_path):
    """``python -m lesson_lib.cli.scale_check resume N`` (the 20000-throw figure's check) at
    60 throws, two workers (at 20 a fast machine, 22 throws a second, had written all 20 to the
    journal between two of the check's 0.2 s looks, so the kill came after the last): it holds;
    and its comparison, which leaves out only the measured
    solve times, sees a record run with another noise seed, a changed outcome, a solve more,
    a summary off by one, while new solve times of the same solves pass; a summary whose solve
    times are not those of its records fails too."""
    import copy

    from lesson_lib.cli.scale_check import compare, differences, kill_and_resume

    n = 60
    check = kill_and_resume(n, 1, tmp_path, workers=2)
    assert check.holds, check.report()
    assert n // 2 <= check.kept_at_kill < n and not check.byte_equal  # the solve times differ
    whole = json.loads((tmp_path / "A.json").read_text())
    attempted = next(i for i, r in enumerate(whole["records"]) if r["solve_ms"])

    def changed(edit) -> list[str]:
        other = copy.deepcopy(whole)
        edit(other)
        return differences(whole, other)

    n_solves = len(whole["records"][attempted]["solve_ms"])
    assert changed(lambda d: d["records"][attempted].update(solve_ms=[1.0] * n_solves)) == []
    assert changed(lambda d: d["summary"]["solve_ms"].update(median=123.0)) == []
    assert changed(lambda d: d["records"][3].update(seed=d["records"][3]["seed"] + 1)) == [
        f"record 3: seed: {whole['records'][3]['seed']} != {whole['records'][3]['seed'] + 1}"
    ]
    assert changed(lambda d: d["records"][0].update(outcome="missed"))
    assert changed(lambda d: d["records"][attempted]["solve_ms"].append(1.0))
    assert changed(lambda d: d["summary"].update(predicted_feasible=d["summary"]["predicted_feasible"] + 1))
    assert changed(lambda d: d["records"].pop())
    lying = copy.deepcopy(whole)
    lying["summary"]["solve_ms"]["median"] += 1.0  # a timing, but not the one of its records
    assert compare(whole, whole) == [] and compare(whole, lying) == ["B: its summary is not the one of its records"]


def test_another_campaigns_journal_is_refused_in_one_line(tmp_path):
    """A journal of seed 3 under the early policy: resuming it as seed 4, or under another
    policy or world, is refused before any throw runs; so is starting afresh over it."""
    from lesson_lib.cli.main import build_parser
    from lesson_lib.cli.world_options import world_config

    out = tmp_path / "c.json"
    config = world_config(build_parser().parse_args(["campaign", "--seed", "3"]))  # as the command line runs it
    Journal.create(tmp_path / "c.journal.jsonl", CampaignKey.of(3, config, WRITE_UP_THROWS), 10).close()
    for other, field in (
        (["--seed", "4"], "seed 3 (here 4)"),
        (["--seed", "3", "--policy", "write-up"], "policy 'early' (here 'write-up')"),
        (["--seed", "3", "--drag"], "world"),
    ):
        proc = run(["campaign", "--n", "10", *other, "--resume", str(out)], tmp_path, timeout=120)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert "another campaign" in lines[0] and field in lines[0], lines[0]
    proc = run(["campaign", "--n", "10", "--seed", "3", "--json", str(out)], tmp_path, timeout=120)
    assert proc.returncode == 2 and "unfinished campaign's journal" in proc.stderr and "--resume" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def three_records() -> list[EpisodeRecord]:
    return run_campaign(3, seed=5).records


def test_a_torn_last_line_is_cut_off_and_the_journal_goes_on(tmp_path, three_records):
    """Killed in the middle of a write: the last line is half there.  Resuming keeps the
    whole lines, cuts the torn one, and appends after it; a damaged line that is not the last
    is refused; a line of another campaign is refused wherever it is."""
    path, key = tmp_path / "c.journal.jsonl", CampaignKey.of(5, LoopConfig(), WRITE_UP_THROWS)
    journal = Journal.create(path, key, 3)
    journal.append(three_records)
    journal.close()
    whole = path.read_bytes()
    path.write_bytes(whole[: whole.rindex(b"\n", 0, len(whole) - 1) + 40])  # line 4 torn after 39 bytes
    seen: list[EpisodeRecord] = []
    journal = Journal.resume(path, key, 3, seen.append)
    assert [r.index for r in seen] == [0, 1] and journal.n_done == 2 and not journal.done(2)
    journal.append(three_records[2:])
    journal.close()
    assert path.read_bytes() == whole
    assert list(Journal.resume(path, key, 3, lambda r: None).records()) == three_records

    lines = whole.splitlines(keepends=True)
    path.write_bytes(lines[0] + lines[1][:30] + b"\n" + lines[2])
    with pytest.raises(JournalError, match="line 2 is not a journal entry"):
        Journal.resume(path, key, 3, lambda r: None)
    other = CampaignKey.of(6, LoopConfig(), WRITE_UP_THROWS)
    stranger = json.dumps({"campaign": other.digest, "record": three_records[2].to_json()}).encode() + b"\n"
    path.write_bytes(lines[0] + stranger + lines[1])
    with pytest.raises(JournalError, match="line 2 is from another campaign's journal"):
        Journal.resume(path, key, 3, lambda r: None)


# ------------------------------------------------------------------ the summary's percentiles
@pytest.mark.parametrize("cap", [1, 7, 1 << 16])
def test_streamed_percentiles_are_numpys_to_the_bit(cap):
    """Counts by bin, then as many passes as the bins need (``cap``: how many values one
    pass may sort; 1 forces the deepest search): the same float as np.percentile, for spread,
    tied, negative and constant values, to the last bit."""
    rng = np.random.default_rng(7)
    qs = (0, 50, 90, 95, 100)
    for values in (
        rng.lognormal(0.0, 1.0, 501),
        rng.integers(0, 4, 300).astype(float),
        rng.normal(0.0, 1e-3, 257),
        np.full(40, 2.5),
        np.array([3.0]),
        np.array([1.0, 1.0 + 2**-52]),
        # NumPy interpolates from the upper value when past half-way: here its p95 is 6.1125,
        # the textbook a + (h - lo)(b - a) gives 6.112500000000001
        np.array([2.76, 0.863, 0.225, 3.991, 2.954, 0.741, 8.234, 0.705, 0.321, 0.856, 2.938]),
    ):
        parts = [values[i : i + 9].tolist() for i in range(0, len(values), 9)]
        metric = StreamingPercentiles(qs)
        for part in parts:
            metric.add(part)
        [got] = resolve([metric], lambda parts=parts: ([p] for p in parts), cap=cap)
        assert got == [float(np.percentile(values, q)) for q in qs], (values[:5], cap)


def test_the_summary_of_no_values_has_none():
    [got] = resolve([StreamingPercentiles((50, 100))], lambda: iter(()))
    assert got == [None, None]


# ------------------------------------------------------------------ memory flat in n
def made_up_record(index: int) -> EpisodeRecord:
    """A record of the shape a real throw gives (about 1.4 KB of JSON, ten solves when it
    is attempted), its numbers made from the index (cheaply: no generator per record): what
    the journal and the summary see, without the physics."""

    def u(k: int, low: float = 0.0, high: float = 1.0) -> float:  # a number in [low, high) from (index, k)
        return low + (high - low) * ((index * 0.6180339887498949 + k * 0.7548776662466927) % 1.0)

    def three(k: int, low: float, high: float) -> list[float]:
        return [u(k + j, low, high) for j in range(3)]

    attempted = index % 3 != 0
    return EpisodeRecord(
        seed=index,
        p0=three(1, 3, 5),
        v0=three(4, -5, 5),
        predicted_feasible=attempted,
        outcome="intercepted" if attempted else "skipped",
        reason="feasible" if attempted else "out_of_reach",
        message="",
        miss_m=u(7, 0, 0.01) if attempted else None,
        t_cross_true=u(8, 0.5, 1.5),
        ball_at_crossing=three(9, 0, 2),
        ee_at_crossing=three(12, 0, 2) if attempted else None,
        q_at_crossing=three(15, -2, 2) if attempted else None,
        t_cross_predicted=u(18, 0.5, 1.5),
        crossing_predicted=three(19, 0, 2),
        decided_at=0.15,
        abandoned_at=None,
        best_effort_solves=0,
        n_solves=10 if attempted else 0,
        n_failed_solves=0,
        solve_ms=[u(22 + k, 1.0, 20.0) ** 1.5 for k in range(10)] if attempted else [],
        solve_iterations=[5] * 10 if attempted else [],
        all_knowing_reason="feasible" if attempted else "out_of_reach",
        truth_at_decision_reason="feasible" if attempted else "out_of_reach",
        index=index,
    )


class MadeUpExecutor:
    """Yields made-up records for the jobs, in chunks of 8 and out of order (as worker
    processes finish), in place of the throws' physics."""

    in_process: ClassVar[bool] = False

    def run(self, jobs: Iterable[Job], config: LoopConfig, n_jobs: int | None = None) -> Iterator[list[EpisodeRecord]]:
        chunk: list[EpisodeRecord] = []
        for job in jobs:
            chunk.append(made_up_record(job.index))
            if len(chunk) == 8:
                yield chunk[::-1]
                chunk = []
        if chunk:
            yield chunk


def journaled_run(n: int, folder: Path) -> dict:
    """A journaled campaign of n made-up throws, its JSON written from the journal as the
    command line writes it; the summary."""
    from lesson_lib.core.files import write_atomic

    result = run_journaled_campaign(n, 0, folder / f"c{n}.journal.jsonl", executor=MadeUpExecutor())
    write_atomic(folder / f"c{n}.json", result.json_chunks())
    result.journal.remove()
    return result.summary.to_json()


def peak_rss_mb(n: int) -> float:
    """Peak resident memory (MB) of a fresh process that runs ``journaled_run(n)``."""
    proc = subprocess.run(
        [sys.executable, __file__, "--one", str(n)], capture_output=True, text=True, timeout=600, check=True
    )
    return float(proc.stdout.split("peak RSS ")[1].split()[0])


def test_memory_does_not_grow_with_the_number_of_throws(tmp_path):
    """Ten times the throws (300 and 3000, made up), the same peak resident memory within
    2 MB: one file offset per throw (8 bytes) and the percentiles' bins (a few thousand) are
    all that grow.  Keeping the records would add about 8 MB (2700 records of 3 KB in
    memory), keeping only their solve times about 0.6 MB as floats in a list; the summary
    written is the batch one all the same."""
    small, large = peak_rss_mb(300), peak_rss_mb(3000)
    assert large - small < 2.0, (small, large)
    assert journaled_run(500, tmp_path) == summarize([made_up_record(i) for i in range(500)], 500).to_json()


# ------------------------------------------------------------------ alive
def test_quiet_progress_is_a_line_per_tenth_with_the_rate_and_the_time_left():
    import io

    out, now = io.StringIO(), [100.0]
    report = TenthsReport(200, initial=40, file=out, clock=lambda: now[0])  # resumed: 40 already done
    for _ in range(160):
        now[0] += 0.5
        report.update(1)
    lines = out.getvalue().splitlines()
    assert len(lines) == 8 and lines[0].startswith("campaign: 30 % (60 of 200 throws) after 10 s")
    assert "2.00 throws/s, about 1 min 10 s left" in lines[0]
    assert lines[-1] == "campaign: 100 % (200 of 200 throws) after 1 min 20 s, 2.00 throws/s, about 0 s left"


def test_the_progress_bar_shows_the_rate_and_the_time_left():
    import io

    from tqdm import tqdm

    from lesson_lib.campaign.run import _progress

    bar = _progress(100, "bar", initial=10)
    assert isinstance(bar, tqdm) and bar.n == 10 and bar.total == 100
    bar.close()
    out = io.StringIO()
    shown = tqdm(total=100, initial=10, unit="throw", file=out, mininterval=0)
    shown.update(5)
    shown.close()
    assert "throw/s" in out.getvalue() and "<" in out.getvalue()  # [elapsed<left, rate]


def main(argv: list[str]) -> None:
    """``--memory N ...``: each n in a fresh process, its peak resident memory (ru_maxrss)."""
    import resource
    import tempfile

    if argv[:1] == ["--one"]:
        n, start = int(argv[1]), time.perf_counter()
        with tempfile.TemporaryDirectory() as folder:
            journaled_run(n, Path(folder))
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"n = {n:>7}: peak RSS {rss:.1f} MB, {time.perf_counter() - start:.1f} s", flush=True)
        return
    for n in argv[1:]:
        subprocess.run([sys.executable, __file__, "--one", n], check=True)


if __name__ == "__main__":
    main(sys.argv[1:])
