"""`make bench`: the generated C against Pinocchio's C++, in one run, on this machine.

1. For every task folder in generated/: a pool of random inputs per function (seeded; q from
   pinocchio.randomConfiguration, SPD matrices where a port must be symmetric or (semi-)definite,
   positive values where it must be positive, dt = 1 ms, each draw kept only if the generated
   function returns OK), then
   bench/harness.c times every function's typed entry point <task>_<fn>_eval.
2. For every task with `dynamics` (and `decoupled_control`): bench/pinocchio_pipeline.cpp,
   built against the pin wheel's headers and library, computes the same quantities on the same
   pools; its outputs are compared with the generated ones before any time is reported.
3. The Python runtime: per-call cost above the C, and `.batch` throughput.
4. Codegen wall time per task (`python -m hybridgen codegen`, one process each).
5. Scaling: operations and codegen time of `dynamics` for serial chains of 2 to 30 DoF.

Writes bench/results.json and bench/scaling.png, prints a table and the targets of issue 5;
exits 1 if a target is missed. `--quick` (used by tests/test_bench.py) runs few calls on the
tasks named by `--tasks` and skips the targets, codegen timing and scaling.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hybridgen.derive.codegen import CodegenContext, robot_entry, sx_operation_count
from hybridgen.derive.models import build_robot
from hybridgen.derive.robot import build_dynamics
from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.core.build import CFLAGS, compiler
from hybridgen.runtime.core.module import GeneratedFunction, InputError, StatusError

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import fuzz  # noqa: E402  (tests/fuzz.py: the preconditions valid inputs must meet)

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "bench"
POOL_SIZE = 256
SEED = 5
# Issue 5 targets (this machine class, default flags).
TARGETS = {
    "decoupled_control_ns": 1000.0, "decoupled_control_ratio": 5.0,
    "tick_ratio": 6.0, "tick_cold_ratio": 3.0,  # issue 18: panda_rod tick_000 vs Pinocchio's
    "dynamics_ns": 700.0, "dynamics_ratio": 4.0,
    "special_ratio": 10.0,  # issue 18: panda_rod tick_000_special vs Pinocchio's whole tick
    "p99_over_median": 1.5, "python_overhead_ns": 2000.0,
    "batch_per_s": 2.5e6,  # issue 18 (issue 5: 1e6)
    "codegen_s": 15.0, "scaling_exponent": 2.0,
}
HEADLINE = {"dynamics": "panda", "decoupled_control": "panda_rod"}
CHAIN_DOFS = (2, 3, 4, 6, 8, 10, 12, 15, 20, 25, 30)
# Counted with cachegrind (host-independent): every tick's stages, the fused ticks, dynamics.
COUNTED = ("dynamics", "contact", "force_loop", "decoupled_control", "tick_000",
           "surface_coordinates", "cole_control", "tick_001", "tick_000_special",
           "environment_coordinates", "filter_measures", "force_control", "motion_control",
           "tick_003_force", "tick_003_motion", "unknown_env_control", "tick_004",
           "contact_dynamics", "tick_000_pd_lambda")
# tick_000_pd_lambda's stages: the rod scenes' former four calls (contact_dynamics for A =
# Lambda_0; their pose error, in numpy, is not counted); a task without one of the stages
# (panda_plane: no contact_dynamics) gets no comparison.
TICK_STAGES = {"tick_000": ("contact", "force_loop", "decoupled_control"),
               "tick_000_special": ("contact", "force_loop", "decoupled_control"),
               "tick_000_pd_lambda": ("contact", "contact_dynamics", "force_loop",
                                      "decoupled_control"),
               "tick_001": ("surface_coordinates", "cole_control"),
               "tick_003_force": ("environment_coordinates", "filter_measures", "force_control"),
               "tick_003_motion": ("environment_coordinates", "filter_measures",
                                   "motion_control"),
               "tick_004": ("contact", "dynamics", "unknown_env_control")}
# Timed cold as well (timing.h bench_time_cold: 1 ms sleeps, then sleeps and a cache sweep),
# on both sides: the ticks in every task, dynamics where the task has a tick or is panda's.
COLD = ("dynamics", "tick_000", "tick_001", "tick_003_force", "tick_003_motion", "tick_004")
COLD_CALLS = 1000
# The sweep reads 1.5 x the last-level cache, at most SWEEP_MAX_BYTES (a 480 MiB L3 would take
# 80 ms a sample: see docs/performance.md); results.json says whether it covers the LLC.
SWEEP_MAX_BYTES = 32 << 20
# Simulated caches (size, associativity, line; bytes), fixed so that the counts do not depend
# on the host: 32 KiB 8-way first-level caches and an 8 MiB last level, 64-byte lines.
COUNT_KEYS = ("instructions", "I1_misses", "D1_misses")
CACHES = {"I1": (32768, 8, 64), "D1": (32768, 8, 64), "LL": (8388608, 16, 64)}


# --- inputs ------------------------------------------------------------------------------------

def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    X = rng.standard_normal((n, n))
    return X @ X.T / n + np.eye(n)


def draw_inputs(fn: GeneratedFunction, model: pin.Model, rng: np.random.Generator
                ) -> dict[str, np.ndarray]:
    """One random input set for ``fn`` (see the module docstring)."""
    values = {}
    for port in fn.inputs:
        if port.name == "q":
            value = pin.randomConfiguration(model, -np.pi * np.ones(model.nq),
                                            np.pi * np.ones(model.nq))
        elif port.symmetric or port.spd or port.identity_plus_spd or "psd" in port.checks:
            value = _spd(rng, port.shape[0])
        elif port.positive:
            value = rng.uniform(0.5, 2.0, port.shape)
        elif port.bounds is not None:  # a sample time: the 1 kHz tick
            value = np.clip(np.full(port.shape, 1e-3), *port.bounds)
        elif port.nonnegative:
            value = rng.uniform(0.0, 1.0, port.shape)
        else:
            value = rng.standard_normal(port.shape)
        values[port.name] = np.asarray(value, dtype=float).reshape(port.shape)
    if "N" in values and "T" in values:  # N^T T = 0 (000 (3), the orthogonality check)
        N = values["N"]
        values["T"] = _complement(N)
        if "N_prime" in values:  # complements of N and of T (000 (3), (4))
            values["N_prime"] = values["T"] + N @ rng.standard_normal((N.shape[1], 6 - N.shape[1]))
            values["T_prime"] = N + values["T"] @ rng.standard_normal((6 - N.shape[1], N.shape[1]))
    return fuzz.satisfy_preconditions(fn.name, values, rng)  # gain regions, lambda_d >= 0


def _complement(N: np.ndarray) -> np.ndarray:
    """An orthonormal basis of null(N^T) (SVD): the T of a random N."""
    return np.linalg.svd(N)[0][:, N.shape[1]:]


def input_pool(fn: GeneratedFunction, model: pin.Model, rng: np.random.Generator,
               size: int) -> tuple[list[dict[str, np.ndarray]], int]:
    """``size`` input sets for which ``fn`` returns OK (draws that fail are redrawn, up to
    20 x size draws; then failing draws fill the pool) and the number of failed draws."""
    pool, failed = [], []
    for _ in range(20 * size):
        values = draw_inputs(fn, model, rng)
        try:
            fn(**values)
        except (StatusError, InputError):
            failed.append(values)
            continue
        pool.append(values)
        if len(pool) == size:
            break
    return (pool + failed)[:size], len(failed)


def write_pool(fn: GeneratedFunction, pool: list[dict[str, np.ndarray]], path: Path) -> None:
    """Records laid out as the C ``_in`` struct (ports in order, column-major)."""
    flat = np.concatenate([np.concatenate([p.to_flat(values[p.name]) for p in fn.inputs])
                           for values in pool])
    flat.astype(np.float64).tofile(path)


def stacked(fn: GeneratedFunction, pool: list[dict[str, np.ndarray]], count: int
            ) -> dict[str, np.ndarray]:
    """``count`` inputs cycling through the pool, stacked for ``.batch``."""
    reps = -(-count // len(pool))
    return {p.name: np.tile(np.stack([v[p.name] for v in pool]), (reps,) + (1,) * len(p.shape))
            [:count] for p in fn.inputs}


# --- building and running ------------------------------------------------------------------------

def _run_json(cmd: list[str], env: dict[str, str] | None = None) -> list[dict[str, Any]]:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False,
                          env={**os.environ, **(env or {})})
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return [json.loads(line) for line in proc.stdout.splitlines() if line.strip()]


def build_harness(task: str, functions: list[str], build: Path) -> tuple[Path, Path]:
    folder = ROOT / "generated" / task
    table = build / "table.h"
    entries = " ".join(f'X({task}_{fn}, "{fn}")' for fn in functions)
    table.write_text(f'#include "{task}.h"\n#define FUNCTIONS {entries}\n')
    exe = build / "harness"
    flags = [f for f in CFLAGS if f not in ("-fPIC", "-shared")]
    cmd = [compiler(), *flags, "-D_GNU_SOURCE", f"-I{folder}", f"-I{BENCH}", "-include",
           str(table), str(BENCH / "harness.c"), str(folder / f"{task}.c"), "-o", str(exe),
           "-lm"]
    subprocess.run(cmd, check=True)
    obj = build / f"{task}.o"
    subprocess.run([compiler(), *flags, "-c", str(folder / f"{task}.c"), "-o", str(obj)],
                   check=True)
    undefined = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True,
                               check=True).stdout.split()
    heap = sorted(set(undefined) & {"malloc", "calloc", "realloc", "free", "aligned_alloc"})
    if heap:
        raise RuntimeError(f"generated/{task}/{task}.c references {heap}")
    return exe, obj


def cmeel_prefix() -> Path:
    """The pin wheel's install prefix (site-packages/cmeel.prefix, above pinocchio's module)."""
    for parent in Path(pin.__file__).resolve().parents:
        if parent.name == "cmeel.prefix":
            return parent
    raise RuntimeError(f"pinocchio at {pin.__file__} is not the pin wheel (no cmeel.prefix)")


def build_pinocchio(build: Path) -> Path:
    """bench/pinocchio_pipeline.cpp against the wheel's headers and library (cached in
    ``build`` by the sources' hash, written under a temporary name and renamed, so that
    concurrent runs never see half an executable; about a minute to compile on an idle
    machine, 11 on a loaded one). Boost MPL limits as Pinocchio's CMake sets them; -O2 and no
    -march=native (Eigen's alignment ABI must match the wheel's)."""
    prefix = cmeel_prefix()
    eigen = prefix / "include" / "eigen3"
    if not (eigen / "Eigen").is_dir():
        raise RuntimeError(f"no Eigen headers in {eigen}: install the cmeel-eigen wheel "
                           "(pip install -e '.[bench]')")
    source = BENCH / "pinocchio_pipeline.cpp"
    digest = hashlib.sha256(source.read_bytes() + (BENCH / "timing.h").read_bytes())
    exe = build / f"pinocchio_pipeline-{digest.hexdigest()[:12]}"
    if exe.is_file():
        return exe
    defines = ["-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
               "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
               "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "-DNDEBUG"]
    build.mkdir(parents=True, exist_ok=True)
    partial = exe.with_name(f"{exe.name}.{os.getpid()}.partial")
    cmd = ["g++", "-O2", "-std=c++17", "-Wno-deprecated-declarations", *defines,
           f"-I{prefix / 'include'}", f"-I{eigen}", f"-I{BENCH}", str(source), "-o",
           str(partial), f"-L{prefix / 'lib'}", "-lpinocchio_default", "-lboost_serialization",
           f"-Wl,-rpath,{prefix / 'lib'}"]
    print("building the Pinocchio pipeline (about a minute) ...", flush=True)
    subprocess.run(cmd, check=True)
    os.replace(partial, exe)
    return exe


def cachegrind(cmd: list[str], env: dict[str, str], out: Path) -> dict[str, int]:
    """Totals of one run under ``valgrind --tool=cachegrind --cache-sim=yes`` with the caches
    of CACHES: instructions (Ir), I1 misses (I1mr), D1 misses (D1mr + D1mw)."""
    caches = [f"--{k}={','.join(map(str, v))}" for k, v in CACHES.items()]
    proc = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=yes", *caches,
                           f"--cachegrind-out-file={out}", *cmd],
                          capture_output=True, text=True, env={**os.environ, **env}, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"cachegrind {' '.join(cmd)} failed ({proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    text = out.read_text()
    events = re.search(r"^events:\s*(.*)$", text, re.M)
    summary = re.search(r"^summary:\s*(.*)$", text, re.M)
    if events is None or summary is None:
        raise RuntimeError(f"no cachegrind summary in {out}")
    totals = dict(zip(events.group(1).split(), map(int, summary.group(1).split()), strict=True))
    refused = [json.loads(line)["refused"] for line in proc.stdout.splitlines()
               if '"refused"' in line]
    return {"instructions": totals["Ir"], "I1_misses": totals["I1mr"],
            "D1_misses": totals["D1mr"] + totals["D1mw"], "refused": sum(refused)}


def count_per_call(cmd: list[str], name: str, calls: tuple[int, int], out: Path
                   ) -> dict[str, float]:
    """Per call of ``name``: the difference of two cachegrind runs of ``cmd`` in count mode
    (timing.h: BENCH_COUNT_ONLY, BENCH_COUNT_CALLS) with calls[0] and calls[1] calls cycling
    through the pool, over calls[1] - calls[0] (the start-up and pool reading cancel)."""
    runs = [cachegrind(cmd, {"BENCH_COUNT_ONLY": name, "BENCH_COUNT_CALLS": str(k)},
                       out / f"cachegrind.{name}.{k}") for k in calls]
    per_call = {key: (runs[1][key] - runs[0][key]) / (calls[1] - calls[0])
                for key in ("instructions", "I1_misses", "D1_misses")}
    return {**per_call, "refused_fraction": runs[1]["refused"] / calls[1]}


def text_sizes(task: str, functions: list[str], obj: Path) -> dict[str, dict[str, int]]:
    """.text bytes per function in the object file: ``kernel`` (the CasADi kernel the public
    ``<task>_<fn>`` calls) and ``wrapper`` (``<task>_<fn>_eval`` with its static helpers
    ``_refuse``, ``_zero`` and the safe kernel, where present)."""
    source = (ROOT / "generated" / task / f"{task}.c").read_text()
    sizes: dict[str, int] = {}
    for line in subprocess.run(["nm", "-S", str(obj)], capture_output=True, text=True,
                               check=True).stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tT":
            sizes[parts[3].split(".")[0]] = sizes.get(parts[3].split(".")[0], 0) + int(parts[1], 16)

    def kernel(c_name: str) -> int:
        m = re.search(rf"int {c_name}\(const casadi_real\*\* arg[^{{]*{{\s*return casadi_f(\d+)\(",
                      source)
        return sizes.get(f"{task}__f{m.group(1)}", 0) if m else 0

    return {fn: {"kernel": kernel(f"{task}_{fn}"),
                 "wrapper": sum(sizes.get(f"{task}_{fn}{suffix}", 0)
                                for suffix in ("_eval", "_refuse", "_zero", "_clip_safe"))
                 + kernel(f"{task}_{fn}_safe")} for fn in functions}


# --- the parts of the run ------------------------------------------------------------------------

def bench_task(task_name: str, build: Path, calls: int, reps: int, pinocchio_exe: Path | None,
               rng: np.random.Generator, python_calls: int, batch_count: int,
               count_calls: tuple[int, int], cold: dict[str, int]) -> dict[str, Any]:
    """C (and Pinocchio) timings of every function of the task; on the same pools, the Python
    single-call cost of `dynamics` and `decoupled_control` and, if ``batch_count``, the
    `.batch` throughput of `dynamics`; cachegrind counts per call (``count_calls``) of the
    COUNTED functions on both sides, .text per function, and per fused tick the counts of its
    separate stages together; the COLD functions also cold (``cold``: calls and sweep bytes;
    dynamics only in a task with a tick or panda)."""
    folder = ROOT / "generated" / task_name
    manifest = json.loads((folder / "manifest.json").read_text())
    task = load_task(ROOT / "tasks" / manifest["task"]["file"])
    module = load(folder)
    out = build / task_name
    out.mkdir(parents=True, exist_ok=True)
    functions = list(manifest["functions"])
    has_tick = any(f in functions for f in TICK_STAGES)
    cold_names = [f for f in COLD if f in functions
                  and (f != "dynamics" or has_tick or task_name == "panda")]
    cold_env = {"BENCH_COLD": ",".join(cold_names), "BENCH_COLD_CALLS": str(cold["calls"]),
                "BENCH_SWEEP_BYTES": str(cold["sweep_bytes"])}
    pools, redrawn = {}, {}
    for name in functions:
        pools[name], redrawn[name] = input_pool(module[name], task.robot.model, rng, POOL_SIZE)
        write_pool(module[name], pools[name], out / f"{name}.in")
    harness, obj = build_harness(task_name, functions, out)
    lines = _run_json([str(harness), str(out), str(calls), str(reps)], cold_env)
    header, stats = lines[0], {str(s["name"]): s for s in lines[1:]}
    result: dict[str, Any] = {"task": task_name, "harness": header, "functions": {}}
    for name in functions:
        entry = {"sx_operations": manifest["functions"][name]["sx_operations"],
                 "c": stats[name], "failed_draws": redrawn[name],
                 "stack_bytes": manifest["functions"][name]["stack_bytes"]}
        result["functions"][name] = entry
    for name, size in text_sizes(task_name, functions, obj).items():
        result["functions"][name]["text_bytes"] = size
    for name in functions:
        if name in COUNTED:
            result["functions"][name]["counts"] = count_per_call(
                [str(harness), str(out), "1", "1"], name, count_calls, out)
    if pinocchio_exe is not None and "dynamics" in functions:
        result["pinocchio"] = bench_pinocchio(task, module, pools, out, pinocchio_exe, calls,
                                              reps, cold_env)
        for name, pstats in result["pinocchio"]["timing"].items():
            entry = result["functions"][name]
            entry["pinocchio"] = pstats
            entry["ratio"] = pstats["median_ns"] / max(entry["c"]["median_ns"], 1e-9)
            if "cold" in pstats and "cold" in entry["c"]:
                entry["cold_ratio"] = {
                    f"{mode}_{stat}": pstats["cold"][mode][stat]
                    / max(entry["c"]["cold"][mode][stat], 1e-9)
                    for mode in ("sleep", "sweep") for stat in ("median_ns", "p99_ns")}
            entry["pinocchio_counts"] = count_per_call(
                result["pinocchio"]["command"], name, count_calls, out / "pinocchio")
            entry["count_ratio"] = count_ratio(entry["pinocchio_counts"], entry["counts"])
    result["ticks"] = {tick: tick_counts(result["functions"], tick) for tick in TICK_STAGES
                       if tick in functions and set(TICK_STAGES[tick]) <= set(functions)}
    result["python"] = {name: python_overhead(module[name], pools[name][:64],
                                              stats[name]["median_ns"], python_calls)
                        for name in ("dynamics", "decoupled_control") if name in functions}
    if batch_count and "dynamics" in functions:
        result["batch"] = batch_throughput(module["dynamics"], pools["dynamics"][:64],
                                           batch_count)
    return result


def bench_pinocchio(task, module, pools, out: Path, exe: Path, calls: int, reps: int,
                    cold_env: dict[str, str]) -> dict[str, Any]:
    """Run the C++ pipeline on the same pools; check its outputs against the generated C.
    tick_000 runs where the task has it and vertex contacts (the pipeline builds N from them)."""
    model_file = out / "model.bin"
    task.robot.model.saveToBinary(str(model_file))
    has_dec = "decoupled_control" in pools
    rank = task.contact.rank if has_dec else 0
    tick, contact = "-", out / "contact.in"
    if has_dec and "tick_000" in pools and task.contact.kind == "vertices":
        tick = str(out / "tick_000.in")
        np.hstack([task.contact.positions, task.contact.normals]).astype(np.float64).tofile(
            contact)
    command = [str(exe), str(model_file), str(task.robot.frame_id), str(rank),
               str(out / "dynamics.in"), str(out / "decoupled_control.in"), tick, str(contact)]
    (out / "pinocchio").mkdir(exist_ok=True)
    lines = _run_json([*command, str(calls), str(reps), str(out)], cold_env)
    timing = {str(s["name"]): s for s in lines[1:]}
    agreement = {}
    law = ["tau_unsaturated", "f", "theta_dot_prime_cmd", "f_c_cmd"]
    compared = {"dynamics": ["M", "h", "g", "oMf", "J", "J_dot_q_dot"],
                # the law before saturation: Pinocchio computes no effort limits
                "decoupled_control": law,
                # every output but T's basis-dependent ones, the saturation and the checks
                "tick_000": [*law, "z_next", "power", "power_projected", "N", "theta",
                             "T_dot_beta", "alpha_meas"]}
    for name, ports in compared.items():
        if name not in timing:
            continue
        fn = module[name]
        gen = fn.batch(**stacked(fn, pools[name], len(pools[name])))
        ref = np.fromfile(out / f"{name}.out").reshape(len(pools[name]), -1)
        offset, worst = 0, 0.0
        # Round-off grows like 1/pivot_ratio (the pool keeps near-singular draws, status +2):
        # a row's difference is read against 1e-8 max(1, 1e-3 / pivot_ratio), as on the
        # Cortex-M7 (bench/cortex_m7.py), i.e. exactly 1e-8 where pivot_ratio >= 1e-3.
        conditioning = (np.maximum(1.0, 1e-3 / np.maximum(gen["pivot_ratio"].reshape(-1), 1e-300))
                        if "pivot_ratio" in gen else np.ones(len(pools[name])))
        for port in fn.outputs:
            if port.name not in ports:
                continue
            ours = port.to_flat(gen[port.name])
            theirs = ref[:, offset:offset + port.size]
            if port.name == "tau_unsaturated" and not task.gravity_in_torque:
                theirs = theirs - gravity_torques(task.robot.model, pools[name])
            scale = np.maximum(1.0, np.abs(theirs)) * conditioning[:, None]
            worst = max(worst, float(np.max(np.abs(ours - theirs) / scale)))
            offset += port.size
        agreement[name] = worst
        if worst > 1e-8:
            raise RuntimeError(f"{task.name}.{name}: Pinocchio and the generated code disagree "
                               f"by {worst:.2e}: the pipelines do not compute the same thing")
    return {"timing": timing, "max_relative_difference": agreement, "harness": lines[0],
            "command": [*command, "1", "1", str(out / "pinocchio")]}


def gravity_torques(model: pin.Model, pool: list[dict[str, np.ndarray]]) -> np.ndarray:
    """g(q) of each record: what a ``gravity_in_torque = false`` task (libfranka's convention)
    leaves out of its torques, and Pinocchio's pipeline (tau from the full h) includes."""
    data = model.createData()
    return np.stack([pin.computeGeneralizedGravity(model, data, v["q"]).copy() for v in pool])


def count_ratio(a: dict[str, float], b: dict[str, float]) -> dict[str, float | None]:
    """a / b per count (None where b counted fewer than one event per call: no ratio)."""
    return {k: a[k] / b[k] if b[k] >= 1 else None for k in COUNT_KEYS}


def tick_counts(functions: dict[str, Any], tick: str) -> dict[str, Any]:
    """A fused tick's cachegrind counts and .text against its separate stages' together (each
    stage counted in its own loop), and Pinocchio's decoupled_control alone where measured
    (the tick's ratio to Pinocchio's whole tick is the tick's own ``count_ratio``)."""
    stages = TICK_STAGES[tick]
    separate = {k: sum(functions[f]["counts"][k] for f in stages) for k in COUNT_KEYS}
    entry: dict[str, Any] = {
        "stages": list(stages), "fused": functions[tick]["counts"], "separate": separate,
        "fused_text_bytes": sum(functions[tick]["text_bytes"].values()),
        "separate_text_bytes": sum(sum(functions[f]["text_bytes"].values()) for f in stages)}
    pin_dec = functions.get("decoupled_control", {}).get("pinocchio_counts")
    if tick == "tick_000" and pin_dec is not None:
        entry["pinocchio_decoupled_control"] = pin_dec
        entry["pinocchio_decoupled_control_over_fused"] = count_ratio(pin_dec, entry["fused"])
    if "pinocchio_counts" in functions[tick]:
        entry["pinocchio_tick"] = functions[tick]["pinocchio_counts"]
        entry["pinocchio_tick_over_fused"] = functions[tick]["count_ratio"]
    return entry


def python_overhead(fn: GeneratedFunction, pool: list[dict[str, np.ndarray]], c_ns: float,
                    calls: int) -> dict[str, float]:
    """Median wall time of one ``fn(**inputs)`` call (perf_counter_ns overhead removed) and
    the excess over the C median."""
    clock = time.perf_counter_ns
    gaps = np.array([-(clock() - clock()) for _ in range(10001)])
    timer = float(np.median(gaps))
    best = np.inf
    for _ in range(3):
        samples = np.empty(calls)
        for k in range(calls):
            values = pool[k % len(pool)]
            t0 = clock()
            fn(**values)
            samples[k] = clock() - t0
        best = min(best, float(np.median(samples)) - timer)
    return {"call_ns": best, "c_ns": c_ns, "overhead_ns": best - c_ns}


def batch_throughput(fn: GeneratedFunction, pool: list[dict[str, np.ndarray]],
                     count: int) -> dict[str, float]:
    """Evaluations per second of ``fn.batch`` on ``count`` stacked inputs (best of 3, after a
    warm-up batch), input validation and output reshaping included."""
    inputs = stacked(fn, pool, count)
    fn.batch(**inputs)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        fn.batch(**inputs)
        best = min(best, time.perf_counter() - t0)
    return {"count": count, "evals_per_s": count / best}


def codegen_times(tasks: list[str]) -> dict[str, float]:
    """Wall time of ``python -m hybridgen codegen tasks/<task>.toml`` per task, process start
    and imports included; the output must equal the committed folder."""
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for task in tasks:
            manifest = json.loads((ROOT / "generated" / task / "manifest.json").read_text())
            toml = ROOT / "tasks" / manifest["task"]["file"]
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "hybridgen", "codegen", str(toml), "--out", tmp],
                           check=True, capture_output=True, cwd=ROOT)
            times[task] = time.perf_counter() - t0
            for f in (ROOT / "generated" / task).iterdir():
                if f.read_bytes() != (Path(tmp) / task / f.name).read_bytes():
                    raise RuntimeError(f"codegen of {task} differs from generated/{task}/{f.name}")
    return times


def serial_chain(n: int, rng: np.random.Generator) -> pin.Model:
    """An n-DoF serial chain: revolute joints about z, y, x in turn, links of 0.1-0.3 m along
    a random direction, random physical inertias; frame "tip" at the last link's end."""
    model = pin.Model()
    parent = 0
    axes = [pin.JointModelRZ, pin.JointModelRY, pin.JointModelRX]
    for i in range(n):
        offset = rng.uniform(0.1, 0.3) * rng.standard_normal(3) / np.sqrt(3)
        placement = pin.SE3(np.eye(3), offset) if i else pin.SE3.Identity()
        parent = model.addJoint(parent, axes[i % 3](), placement, f"joint{i + 1}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", parent, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])),
                             pin.FrameType.OP_FRAME))
    return model


def scaling(dofs: tuple[int, ...]) -> dict[str, Any]:
    """Operations and codegen time (derivation + C emission) of `dynamics` per chain length;
    the exponent is the least-squares slope of log(operations) over log(n) for n >= 10."""
    rng = np.random.default_rng(SEED)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in dofs:
            robot = build_robot(serial_chain(n, rng), "tip", source_digest=f"chain{n}")
            t0 = time.perf_counter()
            derived = build_dynamics(robot)
            fn = derived.fn
            ctx = CodegenContext(f"chain{n}", f"chain{n}",  # a task entry: finalize verifies
                                 {"task": {"name": f"chain{n}"},  # the folder as a task's
                                  "robot": robot_entry(robot, f"chain{n}")})
            ctx.add(fn, derived.ports, "hybridgen.derive.robot")
            ctx.finalize(Path(tmp) / f"chain{n}")
            rows.append({"dof": n, "sx_operations": sx_operation_count(fn),
                         "codegen_s": time.perf_counter() - t0})
    tail = [r for r in rows if r["dof"] >= 10]
    slope = float(np.polyfit(np.log([r["dof"] for r in tail]),
                             np.log([r["sx_operations"] for r in tail]), 1)[0])
    return {"chains": rows, "exponent": slope}


def plot_scaling(data: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = data["chains"]
    n = np.array([r["dof"] for r in rows], dtype=float)
    ops = np.array([r["sx_operations"] for r in rows], dtype=float)
    secs = np.array([r["codegen_s"] for r in rows], dtype=float)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.loglog(n, ops, "o-", label="dynamics (M, h, g, oMf, J, J'q_dot)")
    a.loglog(n, ops[-1] * (n / n[-1]) ** 2, "k--", lw=0.8, label="n$^2$ reference")
    a.set(xlabel="degrees of freedom n", ylabel="SX operations",
          title=f"operations, slope {data['exponent']:.2f} for n >= 10")
    a.minorticks_off()
    a.set_xticks(n, [str(int(v)) for v in n])
    a.legend()
    b.plot(n, secs, "o-")
    b.set(xlabel="degrees of freedom n", ylabel="seconds", title="derivation + C emission")
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- report --------------------------------------------------------------------------------------

def cpu0_caches() -> list[dict[str, Any]]:
    """CPU 0's caches as the kernel reports them (/sys/devices/system/cpu/cpu0/cache/index*:
    level, type, size in bytes, ways, line), or sysconf's where sysfs has none."""
    def read(index: Path, name: str) -> str:
        f = index / name
        return f.read_text().strip() if f.is_file() else ""

    rows: list[dict[str, Any]] = []
    for index in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*")):
        size = read(index, "size")
        scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(size[-1:], 1)
        rows.append({"level": int(read(index, "level") or 0), "type": read(index, "type"),
                     "bytes": int(size.rstrip("KMG") or 0) * scale,
                     "ways": int(read(index, "ways_of_associativity") or 0),
                     "line": int(read(index, "coherency_line_size") or 0)})
    if not rows:
        for level, name in ((1, "LEVEL1_DCACHE"), (2, "LEVEL2_CACHE"), (3, "LEVEL3_CACHE")):
            try:
                nbytes = os.sysconf(f"SC_{name}_SIZE")
            except (ValueError, OSError):
                continue
            if nbytes > 0:
                rows.append({"level": level, "type": "Data" if level == 1 else "Unified",
                             "bytes": nbytes, "ways": 0, "line": 64})
    return rows


def cold_setup(calls: int) -> dict[str, Any]:
    """The cold timing's parameters: calls per mode, and the sweep: 1.5 x the last-level
    cache, capped at SWEEP_MAX_BYTES (then it does not cover the LLC, and says so)."""
    llc = max((c["bytes"] for c in cpu0_caches()), default=0)
    sweep = min(llc * 3 // 2, SWEEP_MAX_BYTES) if llc else SWEEP_MAX_BYTES
    return {"calls": calls, "sweep_bytes": sweep, "llc_bytes": llc,
            "sweep_covers_llc": bool(llc) and sweep > llc, "period": "1 ms sleep (+ sweep)"}


def machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        cpu = re.findall(r"model name\s*:\s*(.*)", Path("/proc/cpuinfo").read_text())[0]
    except (OSError, IndexError):
        pass
    cc = subprocess.run([compiler(), "--version"], capture_output=True, text=True).stdout
    try:
        mhz = sorted({float(x) for x in re.findall(r"cpu MHz\s*:\s*([\d.]+)",
                                                  Path("/proc/cpuinfo").read_text())})
    except OSError:
        mhz = []
    lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    caches = {m.group(1): m.group(2).strip() for m in
              re.finditer(r"^(L1d|L1i|L2|L3) cache:\s*(.*)$", lscpu, re.M)}
    governor = Path("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor")
    valgrind = subprocess.run(["valgrind", "--version"], capture_output=True, text=True,
                              check=False).stdout.strip()
    return {"cpu": cpu, "cores": os.cpu_count(), "cpu_mhz": mhz, "caches": caches,
            "cpu0_caches": cpu0_caches(),
            "governor": governor.read_text().strip() if governor.is_file() else None,
            "load_average": list(os.getloadavg()),
            "compiler": cc.splitlines()[0],
            "cflags": " ".join(f for f in CFLAGS if f not in ("-fPIC", "-shared")),
            "python": platform.python_version(), "pin": pin.__version__,
            "valgrind": valgrind, "simulated_caches": {k: list(v) for k, v in CACHES.items()}}


def table(results: list[dict[str, Any]]) -> str:
    head = (f"{'task':16s} {'function':26s} {'ops':>6s} {'C med':>8s} {'C p99':>8s} "
            f"{'Pin med':>8s} {'ratio':>6s} {'allocs':>6s}")
    lines = [head, "-" * len(head)]
    for res in results:
        for name, e in res["functions"].items():
            c = e["c"]
            pmed = f"{e['pinocchio']['median_ns']:8.0f}" if "pinocchio" in e else f"{'':8s}"
            ratio = f"{e['ratio']:6.2f}" if "ratio" in e else f"{'':6s}"
            lines.append(f"{res['task']:16s} {name:26s} {e['sx_operations']:6d} "
                         f"{c['median_ns']:8.0f} {c['p99_ns']:8.0f} {pmed} {ratio} "
                         f"{c['allocations']:6d}")
    return "\n".join(lines) + "\n(ns per call; ratio = Pinocchio / generated)"


def count_table(results: list[dict[str, Any]]) -> str:
    """Per call, cachegrind: instructions, I1 and D1 misses of the generated C and of
    Pinocchio, their ratios, and the .text of each counted function."""
    head = (f"{'task':16s} {'function':20s} {'instr':>8s} {'I1 miss':>8s} {'D1 miss':>8s} "
            f"{'Pin instr':>9s} {'Pin I1':>7s} {'Pin D1':>7s} {'ratio I/I1/D1':>17s} "
            f"{'.text':>7s}")
    lines = [head, "-" * len(head)]
    for res in results:
        for name, e in res["functions"].items():
            if "counts" not in e:
                continue
            c, p = e["counts"], e.get("pinocchio_counts")
            pin_cols = (f"{p['instructions']:9.0f} {p['I1_misses']:7.1f} {p['D1_misses']:7.1f} "
                        + "/".join("-" if e["count_ratio"][k] is None else
                                   f"{e['count_ratio'][k]:.2f}" for k in COUNT_KEYS).rjust(17)
                        if p else f"{'':9s} {'':7s} {'':7s} {'':17s}")
            lines.append(f"{res['task']:16s} {name:20s} {c['instructions']:8.0f} "
                         f"{c['I1_misses']:8.1f} {c['D1_misses']:8.1f} {pin_cols} "
                         f"{sum(e['text_bytes'].values()):7d}")
        for tick, t in res["ticks"].items():
            lines.append(f"{res['task']:16s} {' + '.join(t['stages'])}: instr "
                         f"{t['separate']['instructions']:.0f}, I1 {t['separate']['I1_misses']:.1f}"
                         f", D1 {t['separate']['D1_misses']:.1f}, .text "
                         f"{t['separate_text_bytes']} (fused {tick}: "
                         f"{t['fused']['instructions']:.0f}, {t['fused']['I1_misses']:.1f}, "
                         f"{t['fused']['D1_misses']:.1f}, {t['fused_text_bytes']})")
    return "\n".join(lines) + "\n(cachegrind per call, simulated caches " + ", ".join(
        f"{k} {v[0] // 1024} KiB {v[1]}-way" for k, v in CACHES.items()) + ")"


def cold_table(results: list[dict[str, Any]]) -> str:
    """Back to back, after 1 ms sleeps, and after sleeps and a cache sweep: median / p99 of the
    generated C and of Pinocchio, the median ratios, .text and stack of each timed function."""
    head = (f"{'task':16s} {'function':12s} {'b2b':>11s} {'sleep':>11s} {'sweep':>11s} "
            f"{'Pin b2b':>11s} {'Pin sleep':>11s} {'Pin sweep':>11s} {'ratio b2b/sw':>12s} "
            f"{'.text':>7s} {'stack':>6s}")
    lines = [head, "-" * len(head)]

    def pair(stats: dict[str, Any] | None) -> str:
        return f"{stats['median_ns']:.0f}/{stats['p99_ns']:.0f}".rjust(11) if stats else " " * 11

    for res in results:
        for name, e in res["functions"].items():
            if "cold" not in e["c"]:
                continue
            c, p = e["c"], e.get("pinocchio")
            ratio = (f"{e['ratio']:.2f}/{e['cold_ratio']['sweep_median_ns']:.2f}"
                     if "cold_ratio" in e else "")
            lines.append(f"{res['task']:16s} {name:12s} {pair(c)} {pair(c['cold']['sleep'])} "
                         f"{pair(c['cold']['sweep'])} {pair(p)} "
                         f"{pair(p['cold']['sleep'] if p else None)} "
                         f"{pair(p['cold']['sweep'] if p else None)} {ratio:>12s} "
                         f"{sum(e['text_bytes'].values()):7d} {e['stack_bytes']:6d}")
    return "\n".join(lines) + ("\n(median/p99 ns; sleep: one call per 1 ms sleep; sweep: per "
                               "1 ms sleep and a read sweep, see results.json \"cold\")")


def missed_by(value: float, limit: float, at_most: bool) -> dict[str, float] | None:
    """How far ``value`` is from its target ``limit`` (None where it holds): ``factor``, by
    how many times the value must shrink (an upper limit) or grow (a lower one), and
    ``percent``, the shortfall as a share of the limit."""
    ok = value <= limit if at_most else value >= limit
    if ok:
        return None
    if value <= 0 or not np.isfinite(value):
        return {"factor": float("inf"), "percent": 100.0}
    factor = value / limit if at_most else limit / value
    return {"factor": factor, "percent": 100.0 * abs(value - limit) / limit}


def targets(results: list[dict[str, Any]], python: dict[str, Any],
            codegen: dict[str, float], scale: dict[str, Any]) -> list[dict[str, Any]]:
    by = {(r["task"], n): e for r in results for n, e in r["functions"].items()}  # type: ignore
    checks = []

    def check(name: str, value: float, limit: float, at_most: bool) -> None:
        miss = missed_by(value, limit, at_most)
        checks.append({"target": name, "value": value, "limit": limit,
                       "kind": "<=" if at_most else ">=", "pass": miss is None,
                       "missed_by": miss})

    dec, dyn = by[("panda_rod", "decoupled_control")], by[("panda", "dynamics")]
    check("panda_rod decoupled_control, C median [ns]", dec["c"]["median_ns"],
          TARGETS["decoupled_control_ns"], True)
    check("panda_rod decoupled_control, Pinocchio / C", dec["ratio"],
          TARGETS["decoupled_control_ratio"], False)
    check("panda dynamics, C median [ns]", dyn["c"]["median_ns"], TARGETS["dynamics_ns"], True)
    check("panda dynamics, Pinocchio / C", dyn["ratio"], TARGETS["dynamics_ratio"], False)
    tick = by[("panda_rod", "tick_000")]
    check("panda_rod tick_000, Pinocchio / C back to back", tick["ratio"],
          TARGETS["tick_ratio"], False)
    check("panda_rod tick_000, Pinocchio / C instructions", tick["count_ratio"]["instructions"],
          TARGETS["tick_ratio"], False)
    check("panda_rod tick_000, Pinocchio / C cold (1 ms sleep + sweep), median",
          tick["cold_ratio"]["sweep_median_ns"], TARGETS["tick_cold_ratio"], False)
    special = by.get(("panda_rod", "tick_000_special"))
    if special is not None:  # Pinocchio computes the general tick: no constants folded there
        check("panda_rod tick_000_special, Pinocchio's tick / C back to back",
              tick["pinocchio"]["median_ns"] / max(special["c"]["median_ns"], 1e-9),
              TARGETS["special_ratio"], False)
        check("panda_rod tick_000_special, Pinocchio's tick / C instructions",
              tick["pinocchio_counts"]["instructions"] / special["counts"]["instructions"],
              TARGETS["special_ratio"], False)
    for label, e in (("panda_rod decoupled_control", dec), ("panda dynamics", dyn)):
        check(f"{label}, p99 / median over {e['c']['calls_per_rep']} calls",
              e["c"]["p99_ns"] / e["c"]["median_ns"], TARGETS["p99_over_median"], True)
    check("heap allocations in timed calls (all functions)",
          float(sum(e["c"]["allocations"] for e in by.values())), 0.0, True)
    check("Python call above C, panda dynamics [ns]",
          python["single"]["panda.dynamics"]["overhead_ns"],
          TARGETS["python_overhead_ns"], True)
    check("Python .batch, panda dynamics [evals/s]",
          python["batch"]["evals_per_s"], TARGETS["batch_per_s"], False)
    check("codegen panda_rod [s]", codegen["panda_rod"], TARGETS["codegen_s"], True)
    check("dynamics operations ~ n^k, k", float(scale["exponent"]),
          TARGETS["scaling_exponent"], True)
    return checks


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="*", help="task folders below generated/ (default all)")
    parser.add_argument("--calls", type=int, default=1_000_000,
                        help="timed calls per repetition")
    parser.add_argument("--reps", type=int, default=3, help="repetitions (the middle one's "
                        "median and p99 are reported)")
    parser.add_argument("--quick", action="store_true", help="smoke run: 2000 calls x 2, "
                        "no targets, codegen timing or scaling")
    parser.add_argument("--out", default=str(BENCH), help="where results.json goes")
    args = parser.parse_args(argv)
    if args.quick:
        args.calls, args.reps = 2000, 2
    tasks = args.tasks or sorted(p.name for p in (ROOT / "generated").iterdir() if p.is_dir())
    out = Path(args.out)
    build = out / "build"
    build.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    pin.seed(SEED)  # pin.randomConfiguration draws q from Pinocchio's own generator
    pinocchio_exe = build_pinocchio(BENCH / "build")  # shared by every --out: one compile
    batch_task = "panda" if "panda" in tasks else tasks[0]
    cold = cold_setup(20 if args.quick else COLD_CALLS)
    results = []
    for task in tasks:
        print(f"timing {task} ...", flush=True)
        results.append(bench_task(task, build, args.calls, args.reps, pinocchio_exe, rng,
                                  2000 if args.quick else 20000,
                                  (10_000 if args.quick else 100_000) * (task == batch_task),
                                  (100, 300) if args.quick else (1000, 3000), cold))
    report: dict[str, Any] = {"machine": machine(), "calls_per_rep": args.calls,
                              "reps": args.reps, "cold": cold, "tasks": results}
    python: dict[str, Any] = {
        "single": {f"{res['task']}.{name}": cost for res in results
                   for name, cost in res.pop("python").items()},
        "batch": next(({"task": res["task"], **res.pop("batch")} for res in results
                       if "batch" in res), None),
    }
    report["python"] = python
    print(table(results))
    print(count_table(results))
    print(cold_table(results))
    print(json.dumps(python, indent=1))
    status = 0
    if not args.quick:
        report["codegen_s"] = codegen = codegen_times(tasks)
        print("codegen [s]:", json.dumps({k: round(v, 2) for k, v in codegen.items()}))
        report["scaling"] = scale = scaling(CHAIN_DOFS)
        plot_scaling(scale, out / "scaling.png")
        report["targets"] = checks = targets(results, python, codegen, scale)
        for c in checks:
            miss = c["missed_by"]
            print(f"{'PASS' if c['pass'] else 'FAIL'}  {c['target']}: {c['value']:.4g} "
                  f"({c['kind']} {c['limit']:g})" + (
                      "" if miss is None else f", missed by {miss['percent']:.0f} % (needs "
                      f"{miss['factor']:.2f}x {'less' if c['kind'] == '<=' else 'more'})"))
        status = 0 if all(c["pass"] for c in checks) else 1
    (out / "results.json").write_text(json.dumps(report, indent=1) + "\n")
    return status


if __name__ == "__main__":
    sys.exit(main())
