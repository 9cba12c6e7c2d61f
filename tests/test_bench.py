"""bench/run.py (make bench) in its quick mode: the harness builds and times every function,
the Pinocchio C++ pipeline builds against the pin wheel and computes the same quantities as
the generated code (run.py compares them before reporting), nothing allocates in the timed
calls. Timings themselves are not asserted here: benchmarks are not tests."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_quick_bench_runs_and_agrees_with_pinocchio(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--tasks", "panda_rod",
         "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads((tmp_path / "results.json").read_text())
    (task,) = report["tasks"]
    manifest = json.loads((ROOT / "generated" / "panda_rod" / "manifest.json").read_text())
    assert set(task["functions"]) == set(manifest["functions"])
    for name, entry in task["functions"].items():
        c = entry["c"]
        assert c["calls"] == 2000 * 2, name
        assert c["allocations"] == 0, name
        assert c["status_not_ok"] == 0, name
        assert 0 < c["median_ns"] <= c["p99_ns"], name
    agreement = task["pinocchio"]["max_relative_difference"]
    assert set(agreement) == {"dynamics", "decoupled_control"}
    assert max(agreement.values()) < 1e-8
    for name in agreement:
        assert task["functions"][name]["pinocchio"]["allocations"] == 0
        assert task["functions"][name]["ratio"] > 0
    single = report["python"]["single"]["panda_rod.dynamics"]
    assert single["call_ns"] > single["c_ns"] > 0
    assert report["python"]["batch"]["evals_per_s"] > 0
