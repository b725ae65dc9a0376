"""The benchmark command runs and reports every back-end (speed is measured by it, not here)."""
from __future__ import annotations

import json
import subprocess
import sys

from lesson_lib.mpc import BACKENDS


def test_bench_reports_every_backend(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "lesson_lib", "bench", "--episodes", "2", "--throws", "8",
                           "--json", str(out)], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert set(data["backends"]) == set(BACKENDS)
    assert data["backends"]["opti-ipopt"]["speedup_vs_baseline"] == 1.0
    for name, row in data["backends"].items():
        assert row["n"] == data["problems"] > 0
        assert row["median"] <= row["p90"] <= row["p99"] <= row["max"]
        assert row["success_rate"] > 0.5, name
    assert [c["workers"] for c in data["campaign"]] == [1, 2]
    assert data["loop"]["realtime_factor"] > 0 and data["near_end_problems"] > 0
    assert "speed-up" in proc.stdout and "throws/min" in proc.stdout
