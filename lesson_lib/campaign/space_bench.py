"""``bench --arm panda``: the Panda's loop against the planar arm's, in one run (lesson 12).

Both loops run the same number of throws (the planar arm's of ``WRITE_UP_THROWS`` on its
defaults, the Panda's of ``PANDA_THROWS``), in passes that take turns, so that the machine's
noise hits both alike.  Reported per arm: the median and p90 of one OCP solve (the planar
MPC's solves; the Panda's meeting OCP: the decision's scan, the loop's coarse one
(``SpaceLoopConfig.mpc.scan``), and the re-choices counted solve by solve, each re-plan one
solve, a real-time iteration step or the full solve where that is not accepted; the median
lies where the cheap re-plans and the dearer candidates meet, about half the solves each, so
the load's noise moves it more than the loop's speed), and the loop's speed, simulated
seconds per wall-clock second of ``run`` (the Panda's all-knowing bound, a thorough scan
outside the loop, left out), and per second of this process's processor time (which a loaded
machine inflates much less: the wall clock waits for a core); then each Panda figure as a
ratio to the planar one, and the 1-minute load average at the start and the end.  When the
Panda's back-end is not ``REFERENCE_BACKEND`` (the fatrop default of before the real-time
iteration), the Panda's loop runs with that one too, in the same passes, as "panda_reference".
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import numpy as np

from lesson_lib.core.panda import PANDA_THROWS
from lesson_lib.core.scenarios import WRITE_UP_THROWS
from lesson_lib.loop.config import LoopConfig
from lesson_lib.loop.interception import InterceptionLoop
from lesson_lib.loop.space_config import SpaceLoopConfig
from lesson_lib.loop.space_loop import SpaceLoop

REFERENCE_BACKEND = "fatrop-warm"


Pass = tuple[float, float, float, list[float]]  # simulated s, wall s, processor s, solve ms


def _planar_pass(loop: InterceptionLoop, n: int, seed: int) -> Pass:
    simulated = wall = cpu = 0.0
    ms: list[float] = []
    for i in range(n):
        start, cpu_start = time.perf_counter(), time.process_time()
        ep = loop.run(WRITE_UP_THROWS.throw(seed, i), seed * 100003 + i)
        wall, cpu = wall + time.perf_counter() - start, cpu + time.process_time() - cpu_start
        simulated += ep.t[-1]
        ms += [1e3 * s.solve_time_s for s in ep.solves]
    return simulated, wall, cpu, ms


def _panda_pass(loop: SpaceLoop, n: int, seed: int) -> Pass:
    simulated = wall = cpu = 0.0
    ms: list[float] = []
    for i in range(n):
        start, cpu_start = time.perf_counter(), time.process_time()
        ep = loop.run(PANDA_THROWS.throw(seed, i), seed * 100003 + i, bound=False)
        wall, cpu = wall + time.perf_counter() - start, cpu + time.process_time() - cpu_start
        simulated += ep.t[-1]
        ms += [1e3 * s.solve_s / s.solves for s in ep.solves for _ in range(s.solves)]
    return simulated, wall, cpu, ms


def space_bench(
    n_throws: int = 4,
    passes: int = 2,
    seed: int = 7,
    config: SpaceLoopConfig = SpaceLoopConfig(),
    reference: SpaceLoopConfig | None = None,
) -> dict:
    """The module's measurements: ``passes`` passes of ``n_throws`` throws per arm, taking
    turns; the Panda also with ``reference`` (default: ``config`` with ``REFERENCE_BACKEND``,
    left out when that is ``config`` itself)."""
    if reference is None:
        reference = dataclasses.replace(config, backend=REFERENCE_BACKEND)
    planar_loop = InterceptionLoop(config=LoopConfig())
    panda_loops = {"panda": SpaceLoop(config)}
    if reference != config:
        panda_loops["panda_reference"] = SpaceLoop(reference)
    runs: dict[str, list[Pass]] = {"planar": [], **{name: [] for name in panda_loops}}
    load_start = os.getloadavg()[0]
    try:
        for _ in range(passes):
            runs["planar"].append(_planar_pass(planar_loop, n_throws, seed))
            for name, loop in panda_loops.items():
                runs[name].append(_panda_pass(loop, n_throws, seed))
    finally:
        planar_loop.close()
        for loop in panda_loops.values():
            loop.close()
    out: dict[str, Any] = {"throws_per_pass": n_throws, "passes": passes, "panda_backend": _label(config, reference)}
    out["load_average"] = (load_start, os.getloadavg()[0])
    if "panda_reference" in panda_loops:
        out["panda_reference_backend"] = _label(reference, config)
    for arm, passes_of_arm in runs.items():
        ms = [m for *_, pass_ms in passes_of_arm for m in pass_ms]
        factors = [sim / wall for sim, wall, _, _ in passes_of_arm]
        out[arm] = {
            "solve_ms_median": float(np.median(ms)),
            "solve_ms_p90": float(np.percentile(ms, 90)),
            "solves": len(ms),
            "realtime_factor": float(np.median(factors)),
            "realtime_factor_range": (float(min(factors)), float(max(factors))),
            "realtime_factor_cpu": float(np.median([sim / cpu for sim, _, cpu, _ in passes_of_arm])),
        }
    out["ratio_solve_median"] = out["panda"]["solve_ms_median"] / out["planar"]["solve_ms_median"]
    out["ratio_realtime"] = out["panda"]["realtime_factor"] / out["planar"]["realtime_factor"]
    out["ratio_realtime_cpu"] = out["panda"]["realtime_factor_cpu"] / out["planar"]["realtime_factor_cpu"]
    if "panda_reference" in out:
        ref = out["panda_reference"]
        out["reference_ratio_realtime"] = ref["realtime_factor"] / out["planar"]["realtime_factor"]
    return out


def _label(config: SpaceLoopConfig, other: SpaceLoopConfig) -> str:
    """The back-end's name, and the scan's stop when the two configurations differ in it."""
    if config.mpc.scan_stop_after != other.mpc.scan_stop_after:
        return f"{config.backend}, scan_stop_after {config.mpc.scan_stop_after}"
    return config.backend


def format_space_bench(result: dict[str, Any]) -> str:
    load = result["load_average"]
    lines = [
        f"{result['passes']} passes of {result['throws_per_pass']} throws per arm, taking turns "
        f"(load average {load[0]:.2f} at the start, {load[1]:.2f} at the end):"
    ]
    labels = {"planar": "planar", "panda": f"panda ({result['panda_backend']})"}
    if "panda_reference" in result:
        labels["panda_reference"] = f"panda ({result['panda_reference_backend']})"
    width = max(len(label) for label in labels.values())
    for arm, label in labels.items():
        r = result[arm]
        lo, hi = r["realtime_factor_range"]
        lines.append(
            f"{label:<{width}} solve median {r['solve_ms_median']:.2f} ms "
            f"(p90 {r['solve_ms_p90']:.2f}, {r['solves']} solves); "
            f"loop {r['realtime_factor']:.2f}x real time ({lo:.2f}-{hi:.2f}x), "
            f"{r['realtime_factor_cpu']:.2f}x per processor second"
        )
    lines.append(
        f"panda / planar: solve median x{result['ratio_solve_median']:.1f}, "
        f"loop speed x{result['ratio_realtime']:.3f} (per processor second x{result['ratio_realtime_cpu']:.3f}; "
        f"Panda back-end {result['panda_backend']})"
    )
    if "panda_reference" in result:
        lines.append(f"the reference back-end's loop speed / planar: x{result['reference_ratio_realtime']:.3f}")
    return "\n".join(lines)
