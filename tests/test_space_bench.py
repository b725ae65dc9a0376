"""``bench --arm panda`` (campaign.space_bench): both arms' loops in one run, the Panda's figures
as ratios to the planar arm's, by the wall clock and by processor time, with the load average."""

from __future__ import annotations

import pytest

from lesson_lib.campaign.space_bench import format_space_bench, space_bench
from lesson_lib.loop.space_config import SpaceLoopConfig


@pytest.fixture(scope="module")
def bench():
    config = SpaceLoopConfig()
    return space_bench(n_throws=1, passes=1, config=config, reference=config)


def test_each_arm_reports_its_solves_and_both_speeds(bench):
    """One throw an arm: solves counted (the Panda's scan solve by solve: more than its dozen
    candidates), a median no larger than the p90, and the loop's speed by the wall clock and
    per processor second, the latter at least the former less a tenth (this process's
    processor time cannot much exceed the wall time of a loop that runs on one thread)."""
    assert bench["planar"]["solves"] > 0 and bench["panda"]["solves"] >= 12
    for arm in ("planar", "panda"):
        row = bench[arm]
        assert 0 < row["solve_ms_median"] <= row["solve_ms_p90"]
        assert row["realtime_factor_cpu"] >= 0.9 * row["realtime_factor"] > 0
    assert "panda_reference" not in bench  # the reference is the configuration itself here


def test_the_ratios_are_the_panda_over_the_planar_arm_in_the_same_run(bench):
    assert bench["ratio_realtime"] == bench["panda"]["realtime_factor"] / bench["planar"]["realtime_factor"]
    cpu = bench["panda"]["realtime_factor_cpu"] / bench["planar"]["realtime_factor_cpu"]
    assert bench["ratio_realtime_cpu"] == cpu
    low, high = bench["load_average"]
    assert low >= 0 and high >= 0
    text = format_space_bench(bench)
    assert f"x{bench['ratio_realtime_cpu']:.3f}" in text and "load average" in text
