"""Behaviour is unchanged unless it is changed on purpose.

``tests/golden/campaign_n200_seed0.json`` holds the records of ``campaign --n 200 --seed 0``
(timing fields dropped).  This test runs the same campaign on the code as it is and requires,
throw by throw, the same outcome, reason, decision, solve counts and abandonment, and the same
miss within 1e-6 m.  After a deliberate change of behaviour, regenerate the file with

    python tests/test_golden.py --update

and say in the commit why the behaviour changed.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).parent / "golden" / "campaign_n200_seed0.json"
N_THROWS, SEED = 200, 0
TIMING_FIELDS = ("solve_ms",)
MISS_TOLERANCE_M = 1e-6
EXACT_FIELDS = (
    "index",
    "seed",
    "predicted_feasible",
    "outcome",
    "reason",
    "n_solves",
    "n_failed_solves",
    "best_effort_solves",
    "all_knowing_reason",
    "truth_at_decision_reason",
)


def _records(result) -> list[dict]:
    return [{k: v for k, v in r.to_json().items() if k not in TIMING_FIELDS} for r in result.records]


def _campaign_records() -> list[dict]:
    from lesson_lib.campaign import run_campaign
    from lesson_lib.loop import LoopConfig

    return _records(run_campaign(N_THROWS, SEED, LoopConfig()))


def differences(golden: list[dict], now: list[dict]) -> list[str]:
    """Every way in which ``now`` departs from ``golden``, in words (empty: the same)."""
    found = []
    if len(golden) != len(now):
        found.append(f"{len(now)} records, the golden file has {len(golden)}")
    for g, r in zip(golden, now, strict=False):
        for key in EXACT_FIELDS:
            if g[key] != r[key]:
                found.append(f"throw {g['index']}: {key} {r[key]!r}, golden {g[key]!r}")
        if (g["miss_m"] is None) != (r["miss_m"] is None):
            found.append(f"throw {g['index']}: miss {r['miss_m']}, golden {g['miss_m']}")
        elif g["miss_m"] is not None and not math.isclose(
            g["miss_m"], r["miss_m"], rel_tol=0.0, abs_tol=MISS_TOLERANCE_M
        ):
            found.append(f"throw {g['index']}: miss {r['miss_m']:.9f} m, golden {g['miss_m']:.9f} m")
        for key, tol in (("t_cross_predicted", 1e-9), ("crossing_predicted", 1e-9), ("q_at_crossing", 1e-6)):
            if (g[key] is None) != (r[key] is None) or (
                g[key] is not None and not np.allclose(g[key], r[key], rtol=0.0, atol=tol)
            ):
                found.append(f"throw {g['index']}: {key} {r[key]}, golden {g[key]}")
        if (g["abandoned_at"] is None) != (r["abandoned_at"] is None) or (
            g["abandoned_at"] is not None and abs(g["abandoned_at"] - r["abandoned_at"]) > 1e-9
        ):
            found.append(f"throw {g['index']}: abandoned_at {r['abandoned_at']}, golden {g['abandoned_at']}")
    return found


def test_campaign_matches_the_golden_file(campaign_200) -> None:
    golden = json.loads(GOLDEN.read_text())["records"]
    found = differences(golden, _records(campaign_200))
    assert not found, f"{len(found)} difference(s) from {GOLDEN.name}:\n" + "\n".join(found[:20])


def test_the_comparison_sees_a_changed_miss_and_a_changed_reason() -> None:
    """The comparison itself can fail: a miss moved by 2e-6 m and one changed reason."""
    golden = json.loads(GOLDEN.read_text())["records"]
    hit = next(i for i, r in enumerate(golden) if r["miss_m"] is not None)
    skipped = next(i for i, r in enumerate(golden) if r["outcome"] == "skipped")
    changed = [dict(r) for r in golden]
    changed[hit]["miss_m"] += 2e-6
    changed[skipped]["reason"] = "not_in_time" if changed[skipped]["reason"] != "not_in_time" else "out_of_reach"
    assert len(differences(golden, changed)) == 2
    assert differences(golden, golden) == []


def _update() -> None:
    records = _campaign_records()
    GOLDEN.write_text(
        json.dumps(
            {
                "about": (
                    "campaign --n 200 --seed 0 on the default configuration, timing fields dropped; "
                    "tests/test_golden.py compares every run against it. Regenerate only for a deliberate "
                    "change of behaviour (python tests/test_golden.py --update) and say why in the commit."
                ),
                "command": "python -m lesson_lib campaign --n 200 --seed 0 --json PATH",
                "n": len(records),
                "seed": SEED,
                "records": records,
            },
            indent=0,
        )
    )
    print(f"wrote {GOLDEN}")


if __name__ == "__main__":
    if sys.argv[1:] == ["--update"]:
        _update()
    else:
        sys.exit(pytest.main([__file__, "-q"]))
