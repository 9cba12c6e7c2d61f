"""The near-singular walk of docs/safety.md ("Near-singular commands beyond the limits"): every
torque function with a pivot output, its first three valid samples (tests/test_status.py)
walked to its singular recipe at t = 1 - 10^-k, k = 0 ... 16 in steps of 0.05, through the
generated C; per function the largest law |tau_unsaturated| returned with a status >= 0 (and
with status 0) below and above NEAR_SINGULAR_THRESHOLD.

    python tests/safety_probe.py [TASK ...]      # about 3 minutes for every task
"""

from __future__ import annotations

import sys

import numpy as np
import test_status as ts

STEPS = 1 - np.logspace(0, -16, 321)


def walk(task: str, fn_name: str, seeds: int = 3) -> dict[str, float]:
    """The largest law |tau_unsaturated| (N m|N) at a status >= 0 ("accepted") and at status 0
    ("ok"), below ("band") and at or above ("above") the near-singular threshold."""
    fn = ts.function(task, fn_name)
    near = ts.MANIFESTS[task]["contract"]["tolerances"]["near_singular_threshold"]
    outs = {p.name: p for p in fn.outputs}
    law_port, pivot_port = outs["tau_unsaturated"], outs["pivot_ratio"]
    worst = dict.fromkeys(("band accepted", "band ok", "above accepted", "above ok"), 0.0)
    for seed in range(seeds):
        base = ts.valid_inputs(fn, seed)[0]
        target = ts.pivot_recipe(task, fn_name)(base)
        samples = []
        for t in STEPS:
            values = {k: (1 - t) * np.asarray(base[k], float) + t * np.asarray(target[k], float)
                      for k in base}
            if "q" in values:
                values["q"] = ts.unit_pairs(task, values["q"])
            samples.append(values)
        status, out = ts.c_batch(task, fn, samples)
        pivot = out[:, pivot_port.offset]
        law = np.abs(out[:, law_port.offset:law_port.offset + law_port.size]).max(axis=1)
        for where, rows in (("band", pivot < near), ("above", pivot >= near)):
            for what, ok in (("accepted", status >= 0), ("ok", status == 0)):
                if (rows & ok).any():
                    worst[f"{where} {what}"] = max(worst[f"{where} {what}"],
                                                   float(law[rows & ok].max()))
    return worst


def main(argv: list[str]) -> int:
    for task, fn_name in ts._functions(ts._has_saturate):
        if (argv and task not in argv) or (
                fn_name not in ts.PIVOT_RECIPES and fn_name not in ts.SINGULAR_BY_CONFIGURATION
        ) or ts._constant_pivot(task, fn_name):
            continue
        worst = walk(task, fn_name)
        print(f"{task}.{fn_name}: " + ", ".join(f"{k} {v:.2g}" for k, v in worst.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
