"""The near-singular walk of docs/safety.md ("Near-singular commands beyond the limits"): every
torque function with a pivot output, its first three valid samples (tests/test_status.py)
walked to its singular recipe at t = 1 - 10^-k, k = 0 ... 16 in steps of 0.05, through the
generated C; per function the largest law |tau_unsaturated| returned with a status >= 0 (and
with status 0) below and above NEAR_SINGULAR_THRESHOLD.

    python tests/safety_probe.py [TASK ...]      # about 3 minutes for every task
    python tests/safety_probe.py --exponents     # p of |tau| ~ ratio^-p, the 1/ratio laws
"""

from __future__ import annotations

import sys

import numpy as np
import test_status as ts

STEPS = 1 - np.logspace(0, -16, 321)


def samples_toward_singular(task: str, fn_name: str, seed: int, steps: np.ndarray) -> list[dict]:
    """The valid sample ``seed`` of ``fn_name`` moved to its singular recipe, one input dict
    per t in ``steps`` ((1 - t) sample + t recipe; q's (cos, sin) pairs renormalised)."""
    fn = ts.function(task, fn_name)
    base = ts.valid_inputs(fn, seed)[0]
    target = ts.pivot_recipe(task, fn_name)(base)
    samples = []
    for t in steps:
        values = {k: (1 - t) * np.asarray(base[k], float) + t * np.asarray(target[k], float)
                  for k in base}
        if "q" in values:
            values["q"] = ts.unit_pairs(task, values["q"])
        samples.append(values)
    return samples


def walk(task: str, fn_name: str, seeds: int = 3) -> dict[str, float]:
    """The largest law |tau_unsaturated| (N m|N) at a status >= 0 ("accepted") and at status 0
    ("ok"), below ("band") and at or above ("above") the near-singular threshold."""
    fn = ts.function(task, fn_name)
    near = ts.near_threshold(task, fn_name)
    outs = {p.name: p for p in fn.outputs}
    law_port, pivot_port = outs["tau_unsaturated"], outs["pivot_ratio"]
    worst = dict.fromkeys(("band accepted", "band ok", "above accepted", "above ok"), 0.0)
    for seed in range(seeds):
        samples = samples_toward_singular(task, fn_name, seed, STEPS)
        status, out = ts.c_batch(task, fn, samples)
        pivot = out[:, pivot_port.offset]
        law = np.abs(out[:, law_port.offset:law_port.offset + law_port.size]).max(axis=1)
        for where, rows in (("band", pivot < near), ("above", pivot >= near)):
            for what, ok in (("accepted", status >= 0), ("ok", status == 0)):
                if (rows & ok).any():
                    worst[f"{where} {what}"] = max(worst[f"{where} {what}"],
                                                   float(law[rows & ok].max()))
    return worst


# (task, function) of the exponent fit: the laws said to divide by the pivot twice, and 1/sqrt
# references (docs/safety.md, "Not checked yet").
EXPONENT_CASES = [
    ("ur5_figure8", "cole_control"), ("ur5_figure8", "tick_001"), ("ur5_sphere", "cole_control"),
    ("ur5_parallel", "parallel_passivity"), ("panda_parallel", "parallel_passivity"),
    ("ur5_parallel", "parallel_passivity_adaptive"), ("ur5_crank", "force_control"),
    ("ur5_crank", "motion_control"), ("panda_rigid_plane", "force_control"),
    ("ur5_parallel", "parallel_inverse_dynamics"), ("panda_plane", "tick_000"),
    ("hand_pen", "hand_control")]


def exponent(task: str, fn_name: str, seed: int, steps: np.ndarray = STEPS
             ) -> tuple[float, float]:
    """(p of |tau_unsaturated| ~ ratio^-p, a least-squares fit in log-log over ratios in
    [1e-10, 1e-5] along the walk of valid sample ``seed``, on the kernel (no wrapper: refused
    rows are not zeroed); the largest law at ratios in [1e-6, 1e-4))."""
    kernel = ts._kernel(task, fn_name)
    ratio, law = [], []
    for values in samples_toward_singular(task, fn_name, seed, steps):
        out = kernel(**values)
        ratio.append(float(out["pivot_ratio"]))
        law.append(float(np.abs(np.asarray(out["tau_unsaturated"])).max()))
    r, tau = np.array(ratio), np.array(law)
    fit = (r > 1e-10) & (r < 1e-5) & (tau > 0)
    band = (r >= 1e-6) & (r < 1e-4)
    return (float(-np.polyfit(np.log10(r[fit]), np.log10(tau[fit]), 1)[0]),
            float(tau[band].max()) if band.any() else float("nan"))


def main(argv: list[str]) -> int:
    if argv == ["--exponents"]:
        for task, fn_name in EXPONENT_CASES:
            fits = [exponent(task, fn_name, seed) for seed in range(3)]
            print(f"{task}.{fn_name}: p " + ", ".join(f"{p:.2f}" for p, _ in fits)
                  + "; largest law at ratio in [1e-6, 1e-4): "
                  + ", ".join(f"{b:.2g}" for _, b in fits))
        return 0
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
