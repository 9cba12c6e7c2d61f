"""Instruction counts of panda_rod's specialised tick against its general one (issue 18 item 3,
docs/performance.md "Task-declared structure"): bench/run.py's pools, harness and cachegrind
count mode (simulated 32 KiB I1/D1), per call, and the SX operations and .text of each.
`python bench/structure_counts.py [task]` prints one JSON object."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run  # noqa: E402  (bench/run.py)

from hybridgen.derive.task import load_task  # noqa: E402
from hybridgen.runtime import load  # noqa: E402

FUNCTIONS = ["tick_000", "tick_000_special"]


def main(task_name: str = "panda_rod") -> dict[str, dict[str, float]]:
    folder = run.ROOT / "generated" / task_name
    manifest = json.loads((folder / "manifest.json").read_text())
    task = load_task(run.ROOT / "tasks" / manifest["task"]["file"])
    module = load(folder)
    rng = np.random.default_rng(run.SEED)
    result: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name in FUNCTIONS:
            pool, _ = run.input_pool(module[name], task.robot.model, rng, run.POOL_SIZE)
            run.write_pool(module[name], pool, out / f"{name}.in")
        harness, obj = run.build_harness(task_name, FUNCTIONS, out)
        sizes = run.text_sizes(task_name, FUNCTIONS, obj)
        for name in FUNCTIONS:
            counts = run.count_per_call([str(harness), str(out), "1", "1"], name, (1000, 3000),
                                        out)
            result[name] = {"sx_operations": manifest["functions"][name]["sx_operations"],
                            **counts, "text_kernel": sizes[name]["kernel"],
                            "text_wrapper": sizes[name]["wrapper"]}
    return result


if __name__ == "__main__":
    print(json.dumps(main(*sys.argv[1:]), indent=1))
