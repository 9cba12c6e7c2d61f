"""bench/run.py (make bench) in its quick mode: the harness builds and times every function,
the Pinocchio C++ pipeline builds against the pin wheel and computes the same quantities as
the generated code (run.py compares them before reporting), nothing allocates in the timed
calls, and the report is consistent with itself (ratios, call counts, the cold timer's
JSON: finite, positive figures for the functions it names, on both sides). Timings themselves
are not asserted here: benchmarks are not tests."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_quick_bench_runs_and_agrees_with_pinocchio(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--tasks", "panda_rod",
         "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((tmp_path / "results.json").read_text())
    (task,) = report["tasks"]
    manifest = json.loads((ROOT / "generated" / "panda_rod" / "manifest.json").read_text())
    assert set(task["functions"]) == set(manifest["functions"])  # every function is timed
    reps, per_rep = report["reps"], report["calls_per_rep"]
    overhead = task["harness"]["timer_overhead_ns"]
    for name, entry in task["functions"].items():
        c = entry["c"]
        assert c["calls"] == per_rep * reps == 2000 * 2, name
        assert c["allocations"] == 0, name
        assert c["status_not_ok"] == 0, name  # the pool holds valid draws only
        assert len(c["rep_median_ns"]) == len(c["rep_p99_ns"]) == reps, name
        # A timed call costs more than the clock read it is bracketed by, or it measured nothing.
        assert overhead < c["median_ns"] <= c["p99_ns"], name
    agreement = task["pinocchio"]["max_relative_difference"]
    assert set(agreement) == {"dynamics", "decoupled_control", "tick_000"}
    # Generated C vs the Pinocchio C++ pipeline on the same pools (|a - b| / max(1, |b|)):
    # dynamics is the same exact algebra (1e-12; measured 1.4e-14); decoupled_control goes
    # through Cholesky factors of Lambda and N^T Lambda N (1e-8, bench/run.py's bound;
    # measured 3.8e-11).
    assert agreement["dynamics"] < 1e-12
    assert agreement["decoupled_control"] < 1e-8
    assert agreement["tick_000"] < 1e-8  # the same law after Pinocchio's contact and force loop
    for name in agreement:
        pinocchio = task["functions"][name]["pinocchio"]
        assert pinocchio["allocations"] == 0 and pinocchio["calls"] == per_rep * reps
        assert task["functions"][name]["ratio"] == pytest.approx(
            pinocchio["median_ns"] / task["functions"][name]["c"]["median_ns"], rel=1e-12)
    for key in ("dynamics", "decoupled_control"):
        single = report["python"]["single"][f"panda_rod.{key}"]
        # A Python call is the C call plus the wrapper's work; c_ns is the C harness's median.
        assert single["call_ns"] == pytest.approx(single["c_ns"] + single["overhead_ns"])
        assert single["c_ns"] == task["functions"][key]["c"]["median_ns"]
        assert single["overhead_ns"] > 0
    # Cachegrind counts per call: every tick stage, the fused tick and dynamics, on both sides.
    counted = {"dynamics", "contact", "force_loop", "decoupled_control", "tick_000"}
    for name in counted:
        counts = task["functions"][name]["counts"]
        assert counts["refused_fraction"] == 0, name
        # straight-line kernels of thousands of operations: > 1000 instructions a call
        assert counts["instructions"] > 1000 and counts["D1_misses"] >= 0, name
        assert counts["I1_misses"] >= 0 and task["functions"][name]["text_bytes"]["kernel"] > 0
    for name in ("dynamics", "decoupled_control", "tick_000"):
        entry = task["functions"][name]
        assert entry["pinocchio_counts"]["instructions"] > 1000, name
        assert entry["count_ratio"]["instructions"] == pytest.approx(
            entry["pinocchio_counts"]["instructions"] / entry["counts"]["instructions"])
    tick = task["ticks"]["tick_000"]
    assert tick["separate"]["instructions"] == pytest.approx(sum(
        task["functions"][f]["counts"]["instructions"] for f in tick["stages"]))
    # one evaluation of the robot model instead of three: fewer instructions than the stages
    assert tick["fused"]["instructions"] < tick["separate"]["instructions"]
    assert tick["pinocchio_tick_over_fused"] == task["functions"]["tick_000"]["count_ratio"]
    # Cold timing (1 ms sleeps; sleeps and a sweep): the tick and dynamics, on both sides.
    cold = report["cold"]
    assert cold["calls"] == 20 and cold["sweep_bytes"] > 0
    assert cold["sweep_covers_llc"] == (cold["sweep_bytes"] > cold["llc_bytes"] > 0)
    for name, entry in task["functions"].items():
        assert entry["stack_bytes"] > 0, name
        if name not in ("dynamics", "tick_000"):
            assert "cold" not in entry["c"], name
            continue
        for side in (entry["c"], entry["pinocchio"]):
            assert side["cold"]["calls"] == 20
            assert side["cold"]["sweep_bytes"] == cold["sweep_bytes"]
            for mode in ("sleep", "sweep"):
                stats = side["cold"][mode]
                assert np.isfinite(stats["median_ns"]) and 0 < stats["median_ns"] <= stats["p99_ns"]
                assert stats["period_ns"] >= 1e6  # at most one call per 1 ms sleep
        assert set(entry["cold_ratio"]) == {f"{m}_{s}" for m in ("sleep", "sweep")
                                            for s in ("median_ns", "p99_ns")}
        assert entry["cold_ratio"]["sweep_median_ns"] == pytest.approx(
            entry["pinocchio"]["cold"]["sweep"]["median_ns"]
            / entry["c"]["cold"]["sweep"]["median_ns"])
    # the task's constants folded (tasks/panda_rod.toml [codegen.structure]): fewer still
    special = task["ticks"]["tick_000_special"]
    assert special["fused"]["instructions"] < tick["fused"]["instructions"]
    machine = report["machine"]
    assert machine["cpu"] and machine["simulated_caches"]["I1"] == [32768, 8, 64]
    assert {c["level"] for c in machine["cpu0_caches"]} >= {1, 2}
    batch = report["python"]["batch"]
    assert batch["task"] == "panda_rod" and batch["count"] == 10_000
    assert np.isfinite(batch["evals_per_s"]) and batch["evals_per_s"] > 0


def test_a_missed_target_says_by_how_much():
    """bench/run.py's target lines: None where a target holds (at the limit too), else the
    factor the value must shrink or grow by and the shortfall in percent of the limit."""
    sys.path.insert(0, str(ROOT / "bench"))
    import run

    assert run.missed_by(6.0, 6.0, at_most=False) is None
    assert run.missed_by(900.0, 1000.0, at_most=True) is None
    miss = run.missed_by(3.0, 6.0, at_most=False)
    assert miss == {"factor": 2.0, "percent": 50.0}
    miss = run.missed_by(1500.0, 1000.0, at_most=True)
    assert miss == {"factor": 1.5, "percent": 50.0}
    assert run.missed_by(0.0, 2.5e6, at_most=False) == {"factor": float("inf"), "percent": 100.0}
