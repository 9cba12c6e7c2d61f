"""Instruction counts per call of some generated functions of one task (issue 18, items 1-3;
docs/performance.md "Task-declared structure" and "The wrapper's checks"): bench/run.py's
pools, harness and cachegrind count mode (simulated 32 KiB I1/D1), per call, with the SX
operations and .text of each, and where the instructions go: per C function (cachegrind's
own attribution, so a static helper the compiler inlined counts in its caller; libm's entries
under their own names, e.g. ``__sincos_fma``).
`python bench/structure_counts.py [task [fn ...]]` (default panda_rod tick_000
tick_000_special) prints one JSON object."""

from __future__ import annotations

import json
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run  # noqa: E402  (bench/run.py)

from hybridgen.derive.task import load_task  # noqa: E402
from hybridgen.runtime import load  # noqa: E402

FUNCTIONS = ["tick_000", "tick_000_special"]
CALLS = (1000, 3000)


def per_function(path: Path) -> dict[str, int]:
    """Instructions (Ir) per C function of one cachegrind output file."""
    totals: dict[str, int] = {}
    name = "?"
    for line in path.read_text().splitlines():
        if line.startswith("fn="):
            name = line[3:]
        elif line and line[0].isdigit():
            totals[name] = totals.get(name, 0) + int(line.split()[1])
    return totals


def breakdown(out: Path, name: str) -> dict[str, float]:
    """Per call, by C function, from count_per_call's two runs (their difference over the
    difference of calls); functions below 1 instruction a call are left out."""
    runs = [per_function(out / f"cachegrind.{name}.{k}") for k in CALLS]
    keys = set(runs[0]) | set(runs[1])
    diff = {k: (runs[1].get(k, 0) - runs[0].get(k, 0)) / (CALLS[1] - CALLS[0]) for k in keys}
    return dict(sorted(((k, round(v, 1)) for k, v in diff.items() if v >= 1),
                       key=lambda kv: -kv[1]))


def main(task_name: str = "panda_rod", *functions: str) -> dict[str, dict[str, object]]:
    names = list(functions) or FUNCTIONS
    folder = run.ROOT / "generated" / task_name
    manifest = json.loads((folder / "manifest.json").read_text())
    task = load_task(run.ROOT / "tasks" / manifest["task"]["file"])
    module = load(folder)
    rng = np.random.default_rng(run.SEED)
    result: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name in names:
            pool, _ = run.input_pool(module[name], task.robot.model, rng, run.POOL_SIZE)
            run.write_pool(module[name], pool, out / f"{name}.in")
        harness, obj = run.build_harness(task_name, names, out)
        sizes = run.text_sizes(task_name, names, obj)
        for name in names:
            counts = run.count_per_call([str(harness), str(out), "1", "1"], name, CALLS, out)
            by_function = {re.sub(rf"^{task_name}_", "", k): v
                           for k, v in breakdown(out, name).items()}
            result[name] = {"sx_operations": manifest["functions"][name]["sx_operations"],
                            **counts, "text_kernel": sizes[name]["kernel"],
                            "text_wrapper": sizes[name]["wrapper"], "by_function": by_function}
    return result


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:]), indent=1))
