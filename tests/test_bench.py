"""The benchmark command runs and reports every back-end (speed is measured by it, not here)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from lesson_lib.mpc import BACKENDS


def test_bench_reports_every_backend(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "lesson_lib", "bench", "--episodes", "2", "--throws", "8", "--json", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert set(data["backends"]) == set(BACKENDS)
    baseline = data["backends"]["opti-ipopt"]["median"]
    for name, row in data["backends"].items():
        assert row["speedup_vs_baseline"] == pytest.approx(baseline / row["median"], rel=1e-12), name
        assert row["n"] == data["problems"] > 0
        assert row["median"] <= row["p90"] <= row["p99"] <= row["max"]
        assert row["success_rate"] > 0.5, name
    assert [c["workers"] for c in data["campaign"]] == [1, 2]
    assert data["near_end_problems"] > 0
    loop = data["loop"]
    assert loop["realtime_factor_min"] <= loop["realtime_factor"] <= loop["realtime_factor_max"]
    for c in data["campaign"]:
        assert c["throws"] == 8 and c["throws_per_min"] == pytest.approx(60.0 * 8 / c["wall_s"])
        peaks = c["peak_rss_mb_per_worker"]  # one worker may run every chunk of so few throws
        assert 1 <= len(peaks) <= c["workers"] and all(mb > 50 for mb in peaks), peaks
    assert "speed-up" in proc.stdout and "throws/min" in proc.stdout
