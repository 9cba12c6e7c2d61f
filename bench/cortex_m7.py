"""The fused ticks on a Cortex-M7 (issue 18, deliverable 4).

For every fused tick of every generated task (fused_ticks: read from the manifests, so a new
tick is picked up): the bench's valid inputs of the tick (bench/run.py's draws, seed
SEED), written as a C header of exact hexadecimal literals; examples/cortex_m7 cross-compiles
the generated C with them (arm-none-eabi-gcc, -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard)
and runs the tick on every record under qemu-system-arm's mps2-an500 (a Cortex-M7), which
prints each output's bits; the same records go through the host's build of the same C
(hybridgen.runtime.load). Reported per tick:

- agreement: the largest |m7 - host| / max(1, |host|_inf) over the entries of each output
  port, and how many values are bit-identical (TOLERANCE is the bound the test asserts);
- flash: .text + .rodata the generated code keeps after --gc-sections (what the tick pulls in),
  and newlib's libm/libc with libgcc (from the linker map);
- RAM: the tick's _in, _out and _workspace structs (sizeof on the target), .data + .bss of the
  generated code (none: no static state), and the stack: measured (the stack painted at reset,
  the lowest word written by the calls) and the -fstack-usage bound of derive/stack_usage.py on
  the target's .su;
- with ``--single``, the casadi_real = float build: the same records, the largest relative
  error of each output against the double build (norm-wise, as agreement), its flash, and
  what it returns OK (status 0) with: a tau further than WRONG_TORQUE from double's is wrong.

``--docs`` rewrites the "Cortex-M7" section of docs/performance.md from the results.
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from collections.abc import Collection
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hybridgen.derive.stack_usage import LIBM_STACK_MARGIN, bound
from hybridgen.runtime import load
from hybridgen.runtime.core.module import GeneratedFunction, InputError, StatusError

ROOT = Path(__file__).resolve().parent.parent
HARNESS = ROOT / "examples" / "cortex_m7"
TOOLS = ("arm-none-eabi-gcc", "qemu-system-arm", "make")
TOLERANCE = 1e-12
WARM_CALLS = 3  # calls that warm-start a tick's own solve (warm_start)
GUESS_SPREAD = 0.05  # s_guess - s of a record on the environment (on_environment), units of s
WRONG_TORQUE = 1e-3  # float build: an OK tau further than this (relative) from double's is wrong
WELL_CONDITIONED = 1e-3  # pivot ratio of the records the table's first error column covers
GROWTH = 2e-14  # |m7 - host| <= GROWTH / pivot_ratio where that exceeds TOLERANCE (measured
#                 constant: up to 1.4e-14, ur5_parallel's passivity law, docs/performance.md)
SECTION = "## Cortex-M7 (issue 18, deliverable 4)"
QEMU = ("qemu-system-arm", "-machine", "mps2-an500", "-nographic", "-monitor", "none",
        "-serial", "none")


def fused_ticks(functions: dict[str, Any]) -> list[str]:
    """The functions of one manifest (its ``functions`` table) that run a whole control tick
    in one call: they output tau and tau_safe, none of their inputs is an output of a stage
    (a function of the task without a torque that reads q_dot, so runs earlier in the same
    tick: contact, surface_coordinates, environment_coordinates; a configuration-only helper
    such as payload(q) is a parameter, not a stage), and no other torque function computes
    more outputs from the same inputs (cole_control where tick_001 adds X to it)."""
    ins = {n: {p["name"] for p in f["inputs"]} for n, f in functions.items()}
    outs = {n: {p["name"] for p in f["outputs"]} for n, f in functions.items()}
    torque = [n for n in functions if {"tau", "tau_safe"} <= outs[n]]
    staged = set().union(*(outs[n] for n in functions
                           if n not in torque and "q_dot" in ins[n]))
    return [n for n in torque if not ins[n] & staged
            and not any(ins[g] == ins[n] and outs[g] > outs[n] for g in torque)]


def all_ticks() -> list[tuple[str, str]]:
    """(task, tick) for every fused tick of every generated task (fused_ticks of each
    generated/*/manifest.json), in folder and manifest order."""
    return [(folder.name, tick) for folder in sorted((ROOT / "generated").iterdir())
            if (folder / "manifest.json").is_file()
            for tick in fused_ticks(json.loads((folder / "manifest.json").read_text())
                                    ["functions"])]


@functools.cache
def _bench_run() -> Any:
    """bench/run.py as a module (its draws: the bench's inputs)."""
    spec = importlib.util.spec_from_file_location("hybridgen_bench_run", ROOT / "bench" / "run.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def missing_tools() -> list[str]:
    """The tools of TOOLS not on PATH, and newlib's libm for the target where the compiler has
    none (Debian: gcc-arm-none-eabi, libnewlib-arm-none-eabi, qemu-system-arm)."""
    missing = [tool for tool in TOOLS if shutil.which(tool) is None]
    if "arm-none-eabi-gcc" not in missing:
        libm = subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m7", "-mfpu=fpv5-d16",
                               "-mfloat-abi=hard", "-mthumb", "-print-file-name=libm.a"],
                              capture_output=True, text=True, check=False).stdout.strip()
        if not Path(libm).is_absolute():
            missing.append("newlib (libm.a for arm-none-eabi)")
    return missing


def draw(task: str, tick: str, count: int, seed: int
         ) -> tuple[GeneratedFunction, list[dict[str, Any]]]:
    """The task's fused tick and ``count`` valid input sets drawn as the bench draws them."""
    bench = _bench_run()
    folder = ROOT / "generated" / task
    manifest = json.loads((folder / "manifest.json").read_text())
    spec = bench.load_task(ROOT / "tasks" / manifest["task"]["file"])
    model = spec.robot.model
    fn = load(folder)[tick]
    pin.seed(seed)  # pin.randomConfiguration draws from Pinocchio's own generator
    rng = np.random.default_rng(seed)
    pool, failed = bench.input_pool(fn, model, rng, count)
    if failed >= len(pool) * 20:
        raise RuntimeError(f"{task}.{fn.name}: no valid input drawn in {failed} draws")
    if spec.environment is not None and any(p.name == "s_guess" for p in fn.inputs):
        pool = [on_environment(fn, spec, values, rng) for values in pool]
    return fn, [warm_start(fn, values) for values in pool[:count]]


def on_environment(fn: GeneratedFunction, task: Any, values: dict[str, Any],
                   rng: np.random.Generator, tries: int = 20) -> dict[str, Any]:
    """``values`` with q on the task's environment, the frame at Γ(s) (003 (1)), for s drawn
    uniformly on the environment's ``domain`` (Newton from the task's q_reference, else the
    drawn q), and s_guess = s + N(0, GUESS_SPREAD) (the loop's
    previous tick): a uniform q leaves the frame off Γ (ur5_crank: 245 of 256 records off the
    crank's circle, the fit NOT_CONVERGED). The first draw that ``fn`` does not refuse; the
    drawn values where none of ``tries`` is accepted."""
    from hybridgen.runtime.scenarios.environments import SpecEnvironment, robot_on_environment
    from hybridgen.runtime.simulation.dynamic_environment import CoupledPlant

    spec, params = task.environment, values.get("env_params")
    env = SpecEnvironment(spec, None if params is None or not spec.params else params)
    plant = CoupledPlant(task.robot.model, env, task.robot.frame)
    low, high = np.array(spec.domain).T
    start = np.array(values["q"] if task.q_reference is None else task.q_reference, float)
    for _ in range(tries):
        s = rng.uniform(low, high)
        try:
            q = robot_on_environment(plant, s, start)
        except ValueError:
            continue
        drawn = {**values, "q": q, "s_guess": s + rng.normal(0.0, GUESS_SPREAD, s.shape)}
        try:
            fn(**drawn)
        except (StatusError, InputError):
            continue
        return drawn
    return values


def warm_start(fn: GeneratedFunction, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` with each input ``<x>_guess`` that seeds the tick's own solve of its output
    ``<x>`` (003's s_guess: "e.g. the previous tick's s") set as the loop sets it: WARM_CALLS
    calls from the drawn guess, each fed the last one's x. A random guess left the
    fixed-iteration Gauss-Newton fit NOT_CONVERGED (255 of ur5_crank's 256 uniform-q records),
    whose outputs are an unfinished iteration's, not the tick's."""
    outputs = {p.name for p in fn.outputs}
    guesses = [p.name for p in fn.inputs
               if p.name.endswith("_guess") and p.name.removesuffix("_guess") in outputs]
    for _ in range(WARM_CALLS if guesses else 0):
        try:
            out = fn(**values)
        except (StatusError, InputError):
            break
        values = {**values, **{g: np.asarray(out[g.removesuffix("_guess")]) for g in guesses}}
    return values


def flat_inputs(fn: GeneratedFunction, pool: list[dict[str, Any]]) -> np.ndarray:
    """(records, in_len): each record laid out as the C _in struct (ports in order,
    column-major)."""
    return np.stack([np.concatenate([p.to_flat(np.asarray(v[p.name], dtype=float))
                                     for p in fn.inputs]) for v in pool])


def inputs_header(task: str, tick: str, records: np.ndarray) -> str:
    """C header of the records as hexadecimal floating literals (exact)."""
    rows = ",\n".join("  {" + ", ".join(float(x).hex() for x in row) + "}" for row in records)
    return (f"/* {records.shape[0]} input records of {task}_{tick}, written by "
            f"bench/cortex_m7.py. */\n#define HG_RECORDS {records.shape[0]}\n"
            f"#define HG_IN_LEN {records.shape[1]}\n"
            "static const casadi_real hg_inputs[HG_RECORDS][HG_IN_LEN] = {\n"
            f"{rows}\n}};\n")


def _make(task: str, tick: str, real: str, out: Path, *args: str) -> None:
    proc = subprocess.run(["make", "-s", "-C", str(HARNESS), f"TASK={task}", f"TICK={tick}",
                           f"REAL={real}", f"BUILD={out}", *args],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"cross-compiling {task}_{tick} ({real}) failed:\n"
                           f"{proc.stdout}{proc.stderr}")


def build_object(task: str, real: str, build_root: Path) -> Path:
    """examples/cortex_m7's object of the task's generated C (make; rebuilt only when the
    generated C is newer), shared by the task's ticks."""
    out = (build_root / f"{task}_{real}").resolve()
    _make(task, "-", real, out, "object")
    return out


def build(task: str, tick: str, real: str, header: str, build_root: Path) -> Path:
    """examples/cortex_m7's ELF of the tick on these inputs, linked against the task's object
    (build_object first)."""
    out = (build_root / f"{task}_{real}").resolve()
    elf = out / tick
    elf.mkdir(parents=True, exist_ok=True)
    inputs = elf / "inputs.h"
    if not inputs.is_file() or inputs.read_text() != header:
        inputs.write_text(header)
    _make(task, tick, real, out, f"TICK_BUILD={elf}", f"INPUTS={inputs}", "all")
    return elf


def run_qemu(elf: Path, real: str, timeout: float = 60.0) -> dict[str, Any]:
    """The tick's run under QEMU: statuses, outputs (records, out_len) and the header line's
    sizes (bytes on the target) and measured stack."""
    printed = elf.with_suffix(".out")
    printed.unlink(missing_ok=True)
    proc = subprocess.run([*QEMU, "-chardev", f"file,id=semihosting,path={printed}",
                           "-semihosting-config", "enable=on,target=native,chardev=semihosting",
                           "-kernel", str(elf)],
                          capture_output=True, text=True, timeout=timeout, check=False)
    text = printed.read_text() if printed.is_file() else ""
    lines = text.splitlines()
    if proc.returncode != 0 or not lines or not lines[0].startswith("hybridgen-m7 "):
        raise RuntimeError(f"qemu run of {elf} failed ({proc.returncode}):\n{text[-2000:]}"
                           f"{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    real_size, size_in, size_out, size_work, stack = (int(x) for x in lines[0].split()[1:])
    dtype = {"double": (np.uint64, np.float64), "float": (np.uint32, np.float32)}[real]
    if real_size != np.dtype(dtype[1]).itemsize:
        raise RuntimeError(f"{elf}: sizeof(casadi_real) = {real_size} in a {real} build")
    rows = [line.split() for line in lines[1:]]
    bits = np.array([[int(x, 16) for x in row[1:]] for row in rows], dtype=dtype[0])
    return {"status": [int(row[0]) for row in rows],
            "outputs": bits.view(dtype[1]).astype(np.float64),
            "bytes": {"in": size_in, "out": size_out, "workspace": size_work},
            "stack_measured": stack}


def host_outputs(fn: GeneratedFunction, pool: list[dict[str, Any]]
                 ) -> tuple[list[int], np.ndarray]:
    """The host build's statuses and outputs (records, out_len), laid out as the C _out
    struct."""
    rows, status = [], []
    for values in pool:
        out = fn(**values)
        status.append(int(fn.last_status))
        rows.append(np.concatenate([p.to_flat(np.asarray(out[p.name])) for p in fn.outputs]))
    return status, np.stack(rows)


def agreement(fn: GeneratedFunction, value: np.ndarray, status: list[int],
              reference: np.ndarray, ref_status: list[int]) -> dict[str, Any]:
    """``value`` against ``reference`` (records, out_len), on the records whose statuses agree.
    A record's error in a port is |value - reference|_inf / max(1, |reference|_inf) (relative
    for large outputs, absolute below 1: an output that is 0 while the contacts hold has no
    relative error; a clipped torque tau against the scale of tau_unsaturated). Rounding
    differences grow like 1 / pivot_ratio (the conditioning of the factorised matrices, an
    output of every tick), so the errors are also given over the well-conditioned records
    (pivot_ratio >= WELL_CONDITIONED) and times the pivot ratio; ``within`` is the test's
    criterion: every record within max(TOLERANCE, GROWTH / pivot_ratio) in every port, but
    those whose fit did not converge (a ``converged`` output 0: ``unconverged``)."""
    same = np.asarray(status) == np.asarray(ref_status)
    offsets, offset = {}, 0
    for port in fn.outputs:
        offsets[port.name] = (offset, offset + port.size)
        offset += port.size
    pivot = reference[:, offsets["pivot_ratio"][0]]
    # An unconverged fit's outputs are an unfinished iteration's (status NOT_CONVERGED, or a
    # larger code over it): compared, but outside the criterion.
    settled = (reference[:, offsets["converged"][0]] == 1 if "converged" in offsets
               else np.ones(len(status), dtype=bool))
    well = same & (pivot >= WELL_CONDITIONED)
    errors = {}
    for name, (a, b) in offsets.items():
        # A clipped torque's entries are the law's (tau_unsaturated) or the limits: its scale.
        ref = (f"{name}_unsaturated" if f"{name}_unsaturated" in offsets else name)
        ra, rb = offsets[ref]
        scale = np.maximum(1.0, np.abs(reference[:, ra:rb]).max(axis=1))
        errors[name] = np.abs(value[:, a:b] - reference[:, a:b]).max(axis=1) / scale
    worst = np.max(np.stack(list(errors.values())), axis=0)

    def at(mask: np.ndarray, reduce: Any) -> dict[str, float]:
        return {k: float(reduce(e[mask])) if mask.any() else 0.0 for k, e in errors.items()}

    return {"status_mismatches": int((~same).sum()), "well_conditioned": int(well.sum()),
            "max_error": at(same, np.max), "max_error_well": at(well, np.max),
            "median_error": at(same, np.median),
            "error_times_pivot": float((worst * pivot)[same].max()) if same.any() else 0.0,
            "unconverged": int((~settled).sum()),
            "within": bool(same.all() and np.all(
                (worst <= np.maximum(TOLERANCE, GROWTH / pivot))[settled])),
            **ok_torque(errors["tau"], status, ref_status, pivot)}


def output_offset(fn: GeneratedFunction, name: str) -> int:
    """Where the output port ``name`` starts in the flattened _out struct."""
    offset = 0
    for port in fn.outputs:
        if port.name == name:
            return offset
        offset += port.size
    raise KeyError(f"{fn.name} has no output {name}")


def ok_torque(tau_error: np.ndarray, status: list[int], ref_status: list[int],
              pivot: np.ndarray) -> dict[str, Any]:
    """What a build returns OK (status 0) with: the largest tau error (as ``agreement``) over
    its OK records and how many are wrong (tau beyond WRONG_TORQUE of the reference's, or the
    reference refused: status < 0); and the largest tau error x the reference's pivot_ratio
    over the records neither refuses (the constant of the error's 1 / pivot_ratio growth)."""
    ok = np.asarray(status) == 0
    refused = np.asarray(ref_status) < 0
    wrong = ok & (refused | (tau_error > WRONG_TORQUE))
    kept = ok & ~refused
    both = (np.asarray(status) >= 0) & ~refused
    return {"ok_records": int(ok.sum()),
            "ok_max_tau_error": float(tau_error[kept].max()) if kept.any() else 0.0,
            "ok_wrong": int(wrong.sum()),
            "tau_error_times_pivot": float((tau_error * pivot)[both].max()) if both.any()
            else 0.0}


MAP_LINE = re.compile(r"^ (\.(?:text|rodata|data|bss)\S*)\s*\n?\s+0x[0-9a-f]+\s+0x([0-9a-f]+)\s+"
                      r"(\S+)$", re.MULTILINE)


def map_sizes(map_file: Path) -> dict[str, dict[str, int]]:
    """Bytes per origin (``generated``: the task's object; ``lib``: newlib's libm and libc and
    libgcc; ``harness``: main.c with the input records, startup.c, semihost.c) and per kind
    (text, rodata, data, bss) that the linker kept (its map after --gc-sections)."""
    text = map_file.read_text()
    kept = text[text.index("Linker script and memory map"):]
    sizes: dict[str, dict[str, int]] = {origin: dict.fromkeys(("text", "rodata", "data", "bss"), 0)
                                        for origin in ("generated", "lib", "harness")}
    for section, size, obj in MAP_LINE.findall(kept):
        kind = section[1:].split(".")[0]
        origin = ("generated" if obj.endswith("task.o") else
                  "harness" if obj.endswith((".o",)) and "/lib" not in obj else "lib")
        sizes[origin][kind] += int(size, 16)
    return sizes


def undefined_soft_float(obj: Path) -> list[str]:
    """The soft-float helpers (__aeabi_d*: double arithmetic in software) the object calls."""
    nm = subprocess.run(["arm-none-eabi-nm", "-u", str(obj)], capture_output=True, text=True,
                        check=True).stdout.split()
    return sorted(name for name in nm if name.startswith(("__aeabi_d", "__aeabi_f2d")))


def check_ticks(ticks: list[tuple[str, str]], records: int, build_root: Path, seed: int,
                single: Collection[tuple[str, str]] = ()) -> list[dict[str, Any]]:
    """Everything the module docstring lists, for each (task, tick) (the float build too for
    those in ``single``); each task's object is cross-compiled once per precision, the objects
    and then the ticks' images in parallel, one per core."""
    prepared = {}
    for task, tick in ticks:
        fn, pool = draw(task, tick, records, seed)
        prepared[task, tick] = (fn, *host_outputs(fn, pool),
                                inputs_header(task, tick, flat_inputs(fn, pool)))
    jobs = [(task, tick, real) for task, tick in ticks
            for real in (("double", "float") if (task, tick) in single else ("double",))]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool_:
        list(pool_.map(lambda job: build_object(job[0], job[1], build_root),
                       dict.fromkeys((task, real) for task, _, real in jobs)))
        elfs = dict(zip(jobs, pool_.map(
            lambda job: build(job[0], job[1], job[2], prepared[job[0], job[1]][3], build_root),
            jobs), strict=True))
    results = []
    for task, tick in ticks:
        fn, host_status, host, _ = prepared[task, tick]
        elf = elfs[task, tick, "double"]
        m7 = run_qemu(elf / "tick.elf", "double")
        code = (ROOT / "generated" / task / f"{task}.c").read_text()
        eval_name = f"{task}_{tick}_eval"
        stack_bound = bound((elf.parent / "task.su").read_text(), code,
                            {f"{task}_{tick}": eval_name}, f"generated/{task}/{task}.c")
        manifest = json.loads((ROOT / "generated" / task / "manifest.json").read_text())
        result: dict[str, Any] = {
            "task": task, "tick": tick, "records": records, "status": m7["status"],
            "host_status": host_status,
            "pivot_ratio": host[:, output_offset(fn, "pivot_ratio")].tolist(),
            **agreement(fn, m7["outputs"], m7["status"], host, host_status),
            "bit_identical": int((m7["outputs"].view(np.uint64) == host.view(np.uint64)).sum()),
            "values": int(host.size), "build": str(elf.parent), "elf": str(elf),
            "sizes": map_sizes(elf / "tick.map"), "bytes": m7["bytes"],
            "stack_measured": m7["stack_measured"], "stack_bound": stack_bound[eval_name],
            "stack_bound_host": manifest["functions"][tick]["stack_bytes"],
        }
        if (task, tick) in single:
            f_elf = elfs[task, tick, "float"]
            f32 = run_qemu(f_elf / "tick.elf", "float")
            result["single"] = {
                "status": f32["status"],
                **agreement(fn, f32["outputs"], f32["status"], host, host_status),
                "sizes": map_sizes(f_elf / "tick.map"), "bytes": f32["bytes"],
                "stack_measured": f32["stack_measured"],
                "near_singular_added": int(sum(f == 2 and h in (0, 1) for f, h in
                                               zip(f32["status"], host_status, strict=True))),
                # 003's fit: converged (1) per record, float and host double (none: no fit)
                **({"converged": f32["outputs"][:, c].tolist(),
                    "host_converged": host[:, c].tolist()}
                   if any(p.name == "converged" for p in fn.outputs)
                   and (c := output_offset(fn, "converged")) >= 0 else {}),
                "soft_float_calls": undefined_soft_float(f_elf.parent / "task.o")}
        results.append(result)
    return results


def _flash(sizes: dict[str, int]) -> int:
    return sizes["text"] + sizes["rodata"]


def _worst(errors: dict[str, float]) -> str:
    name = max(errors, key=errors.__getitem__)
    return f"{errors[name]:.1e} ({name})"


def markdown(results: list[dict[str, Any]], records: int, seed: int) -> str:
    """The docs/performance.md section."""
    version = subprocess.run(["arm-none-eabi-gcc", "-dumpversion"], capture_output=True,
                             text=True, check=True).stdout.strip()
    qemu = subprocess.run(["qemu-system-arm", "--version"], capture_output=True, text=True,
                          check=True).stdout.split("\n")[0]
    lines = [
        SECTION, "",
        f"Written by `python bench/cortex_m7.py --single --docs` (arm-none-eabi-gcc {version}, "
        f"newlib; {qemu}; Debian packages gcc-arm-none-eabi, libnewlib-arm-none-eabi, "
        "qemu-system-arm). Each fused tick is cross-compiled by examples/cortex_m7 (its "
        "Makefile: `-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb -std=c99 -O2`, "
        "`-ffunction-sections -fdata-sections`, linked with `--gc-sections` against newlib's "
        "libm) into a bare-metal image for QEMU's `mps2-an500` (vector table, FPU enabled "
        "through CPACR, .data/.bss set up, semihosting for the output: each output's bits in "
        f"hex) and run on {records} input records drawn as the bench draws them (bench/run.py, "
        f"seed {seed}; a tick whose own Gauss-Newton fit takes a guess, 003's s_guess, has q "
        "on its environment, the frame at Γ(s) for s uniform on the task's domain, and "
        f"s_guess within {GUESS_SPREAD:g} of s, then the fit of {WARM_CALLS} calls before, "
        "as in the loop: bench/cortex_m7.py's on_environment and warm_start); the same "
        "records go through the host's build of the same C "
        "(x86-64, gcc -O2, glibc). The ticks are read from the manifests (`fused_ticks`: a "
        "function with tau and tau_safe that needs no other call of the same tick first, and "
        "that no other function extends with more outputs from the same inputs), so every "
        "fused tick and every one-call law is here: 000's four, 001's, 003's two, 004's and "
        "its law, 002's laws, the hand, the wrist and the workcell. `make cortex-m7` writes "
        "this section; tests/test_cortex_m7.py runs a slice (8 records of panda_rod tick_000, "
        "ur5_sphere tick_001, ur5_crank tick_003_motion, panda_push tick_004 and hand_pen "
        "hand_control, the float build of panda_rod tick_000, ur5_sphere tick_001 and panda_push "
        "tick_004). QEMU "
        "does not model cycles: no time is reported.", "",
        "Agreement, on every output port: a record's error is |m7 − host|∞ / max(1, ‖host‖∞) "
        "per port (relative where the port's entries exceed 1, absolute below; for the clipped "
        "tau, ‖host tau_unsaturated‖∞: its entries are the law's or the limits). Most values "
        "are bit-identical; the others differ in the last bits (the two libms' sin, cos and "
        "atan2, two compilers' -O2 code; no fused multiply-add on either: -std=c99 keeps "
        "-ffp-contract=off), and that rounding grows like 1 / pivot_ratio (the tick's "
        "conditioning output): the table gives the largest error over the records with "
        f"pivot_ratio ≥ {WELL_CONDITIONED:g}, over all, and the largest error × pivot_ratio "
        "(a constant if the growth is the conditioning's). The test asserts "
        f"error ≤ max({TOLERANCE:g}, {GROWTH:g} / pivot_ratio) on every record, and the same "
        "statuses, but on the records whose Gauss-Newton fit did not converge (the "
        "`converged` output 0: the outputs of an unfinished iteration move with the last "
        "bits of each step; counted in the first column).", "",
        f"| task · tick | records (pivot ≥ {WELL_CONDITIONED:g}) | max error, pivot ≥ "
        f"{WELL_CONDITIONED:g} | max error, all | max error × pivot | bit-identical values | "
        "within |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['task']} · {r['tick']} | {r['records']} ({r['well_conditioned']}"
            f"{f'; {u} not converged' if (u := r['unconverged']) else ''}) | "
            f"{_worst(r['max_error_well'])} | {_worst(r['max_error'])} | "
            f"{r['error_times_pivot']:.1e} | {r['bit_identical']} / {r['values']} | "
            f"{'yes' if r['within'] else '**no**'} |")
    lines += [
        "", "Flash: .text + .rodata the linker keeps of the generated code (the tick, its "
        "safe-torque kernel and the typed checks; every other function of the task is dropped) "
        "and of newlib's libm and libc with libgcc (sin, cos, atan2, sqrt's error path, memcpy, "
        "memset). RAM: the caller's `_in`, `_out` and `_workspace` structs (sizeof on the "
        "target; the generated code has no .data or .bss), and the stack of one call: measured "
        "(the stack painted at reset, its lowest word written) and the -fstack-usage bound of "
        "derive/stack_usage.py on the target's .su file (the host's bound, the manifest's "
        "stack_bytes, in brackets); neither counts libm's frames, for which the manifest gives "
        f"libm_margin_bytes ({LIBM_STACK_MARGIN} B): the measured stack exceeds the target's "
        f"bound by at most {max(r['stack_measured'] - r['stack_bound'] for r in results)} B "
        "and the host's by at most "
        f"{max(r['stack_measured'] - r['stack_bound_host'] for r in results)} B "
        "(tests/test_cortex_m7.py holds both within the margin).", "",
        "| task · tick | flash: generated (.text + .rodata) | flash: libm, libc | "
        "_in + _out + _workspace | stack: measured / bound [host] |",
        "|---|---|---|---|---|"]
    for r in results:
        gen, lib, b = r["sizes"]["generated"], r["sizes"]["lib"], r["bytes"]
        lines.append(
            f"| {r['task']} · {r['tick']} | {_flash(gen)} B ({gen['text']} + {gen['rodata']}) "
            f"| {_flash(lib)} B | {b['in']} + {b['out']} + {b['workspace']} = "
            f"{sum(b.values())} B | {r['stack_measured']} / {r['stack_bound']} "
            f"[{r['stack_bound_host']}] B |")
    data = sorted({r["sizes"]["generated"]["data"] + r["sizes"]["generated"]["bss"]
                   for r in results})
    lines += ["", f"(.data + .bss of the generated code: {', '.join(map(str, data))} B; "
              f"newlib adds {results[0]['sizes']['lib']['data']} B of .data, its reentrancy "
              "structure, for libm's errno.)", ""]
    if all("single" in r for r in results):
        soft = sorted({len(r["single"]["soft_float_calls"]) for r in results})
        settled = [r for r in results if not r["unconverged"]]
        worst_growth = max(settled, key=lambda r: r["single"]["tau_error_times_pivot"])
        max_tau_growth = worst_growth["single"]["tau_error_times_pivot"]
        max_ok = max(r["single"]["ok_max_tau_error"] for r in results)
        both = [(f == 1, h == 1 and code >= 0) for r in results if "converged" in r["single"]
                for f, h, code in zip(r["single"]["converged"], r["single"]["host_converged"],
                                      r["single"]["status"], strict=True)]
        fits = (sum(f and h for f, h in both), sum(h for _, h in both))
        unverified = [r for r in settled if not r["single"]["ok_records"]
                      and r["single"]["tau_error_times_pivot"] > WRONG_TORQUE * 1e-3]
        lines += [
            "Single precision, for parts with a single-precision FPU only (a Cortex-M7 with "
            "fpv5-sp-d16, a Cortex-M4F): `make REAL=float` in examples/cortex_m7 compiles with "
            "`-mfpu=fpv5-sp-d16 -DHYBRIDGEN_SINGLE_PRECISION -fsingle-precision-constant`: "
            "casadi_real is float, the C99 math calls their float forms (sinf, sqrtf) and the "
            "contract's constants in float (PIVOT_FLOOR 1e-30, TINY_INPUT 1e-12, "
            "ORTHOGONALITY_TOLERANCE 1e-5, NEAR_SINGULAR_THRESHOLD 1e-3; "
            "runtime/core/contract.py); soft-float calls left in "
            f"the generated code (`__aeabi_d*`, double arithmetic in software): "
            f"{', '.join(map(str, soft))}. The same records, against the host's double, "
            "measured as above (records whose status differs are counted, not compared). "
            "Float's rounding of the torque grows like 1 / pivot_ratio, up to "
            f"{max_tau_growth:.1e} / pivot_ratio here ({worst_growth['task']} "
            f"{worst_growth['tick']}; the largest tau error × pivot_ratio over the ticks' "
            "records that neither build refuses, the ticks with unconverged fits left out), so "
            "the float build's NEAR_SINGULAR threshold is 1e-3, not double's 1e-6: status 0 "
            "(OK) in float means pivot_ratio ≥ 1e-3, where the OK tau is within "
            f"{max_ok:.1e} of double's (the largest over the ticks' OK records); "
            + (f"the ticks whose constant exceeds {WRONG_TORQUE:g} × 1e-3 but have no OK "
               "record here ("
               + ", ".join(f"{r['task']} {r['tick']} {r['single']['tau_error_times_pivot']:.1e}"
                           for r in unverified)
               + ": OFF_MODEL on every bench record, the drawn q being off their surface) "
               "leave an OK float tau near pivot_ratio 1e-3 unmeasured: it may be "
               f"more than {WRONG_TORQUE:g} off: use the double build there, or refuse "
               "pivot_ratio below constant / 1e-3; " if unverified else "")
            + "below 1e-3, double's OK is float's NEAR_SINGULAR "
            "(degraded, outputs kept; "
            "'to NEAR_SINGULAR' below). With double's threshold the float build returned OK "
            f"with a tau more than {WRONG_TORQUE:g} off double's (runtime/core/contract.py, "
            "NEAR_SINGULAR_THRESHOLD_SINGLE); now 'wrong' counts them. The other thresholds "
            "(SINGULAR 1e-12, the symmetry and psd tolerances 1e-9) are double's. 003's "
            "Gauss-Newton fits stop at float's own step tolerance (the manifest's "
            "environment.gauss_newton_step_tolerance: 16 FLT_EPSILON times the task's scale, "
            "max over the domain of |s| + |Γ(s)| / σ_min(Γ_s); ur5_crank 5.4e-5, "
            "ur5_spring_plate 7.9e-6, panda_rigid_plane 8.9e-6): with double's 1e-10, which a "
            "step of a fitted coordinate of order 1 (rounding to ~1e-7) cannot meet, every "
            "float 003 fit returned NOT_CONVERGED; now the float fit converges on "
            f"{fits[0]} of the {fits[1]} records where double's converged and float did not "
            "refuse. The orthogonality output is the "
            "tolerance less the largest "
            "cosine: it differs by the two tolerances' difference, 1e-5, by construction.", "",
            "| task · tick | status differs (to NEAR_SINGULAR) | OK records: max tau error "
            "(wrong) | max error, pivot ≥ 1e-3 | median error | max error × pivot | "
            "flash: generated | _workspace | stack measured |",
            "|---|---|---|---|---|---|---|---|---|"]
        for r in results:
            s = r["single"]
            lines.append(
                f"| {r['task']} · {r['tick']} | {s['status_mismatches']} "
                f"({s['near_singular_added']}) / {r['records']} | "
                f"{s['ok_records']}: {s['ok_max_tau_error']:.1e} ({s['ok_wrong']}) | "
                f"{_worst(s['max_error_well'])} | {_worst(s['median_error'])} | "
                f"{s['error_times_pivot']:.1e} | {_flash(s['sizes']['generated'])} B | "
                f"{s['bytes']['workspace']} B | {s['stack_measured']} B |")
        lines += ["", "Per output, single against double (max over the records with "
                  f"pivot_ratio ≥ {WELL_CONDITIONED:g}):", ""]
        for r in results:
            errs = ", ".join(f"{k} {v:.1e}" for k, v in r["single"]["max_error_well"].items())
            lines.append(f"- {r['task']} · {r['tick']}: {errs}")
    wrapped = [line if line.startswith(("|", "#")) or not line else
               textwrap.fill(line, 100, subsequent_indent="  " if line.startswith("- ") else "",
                             break_on_hyphens=False, break_long_words=False)
               for line in lines]
    return "\n".join(wrapped) + "\n"


def write_docs(section: str, path: Path = ROOT / "docs" / "performance.md") -> None:
    """Replace (or append) the Cortex-M7 section of docs/performance.md."""
    text = path.read_text()
    if SECTION not in text:
        path.write_text(text.rstrip("\n") + "\n\n" + section)
        return
    start = text.index(SECTION)
    after = text.find("\n## ", start + len(SECTION))
    rest = "" if after < 0 else "\n" + text[after + 1:]
    path.write_text(text[:start] + section + rest)


def select(names: list[str]) -> list[tuple[str, str]]:
    """The (task, tick) pairs of all_ticks named ``task`` (all its ticks) or ``task.tick``."""
    ticks = all_ticks()
    unknown = [n for n in names if not any(n in (task, f"{task}.{tick}") for task, tick in ticks)]
    if unknown:
        raise SystemExit(f"no fused tick {', '.join(unknown)}; the fused ticks: "
                         + ", ".join(f"{task}.{tick}" for task, tick in ticks))
    return [(task, tick) for task, tick in ticks
            if not names or task in names or f"{task}.{tick}" in names]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", nargs="*", default=[], help="task (its fused ticks) or "
                        "task.tick (default: every fused tick of generated/)")
    parser.add_argument("--records", type=int, default=_bench_run().POOL_SIZE,
                        help="input records per tick (default: the bench's pool size)")
    parser.add_argument("--seed", type=int, default=_bench_run().SEED)
    parser.add_argument("--single", action="store_true", help="also the casadi_real = float "
                        "build, and its error against double")
    parser.add_argument("--build", default=str(HARNESS / "build"), help="build folder")
    parser.add_argument("--docs", action="store_true", help="rewrite the Cortex-M7 section "
                        "of docs/performance.md")
    args = parser.parse_args(argv)
    missing = missing_tools()
    if missing:
        print(f"missing: {', '.join(missing)} (Debian: gcc-arm-none-eabi "
              "libnewlib-arm-none-eabi qemu-system-arm)", file=sys.stderr)
        return 2
    ticks = select(args.ticks)
    results = check_ticks(ticks, args.records, Path(args.build), args.seed,
                          ticks if args.single else ())
    print(json.dumps(results, indent=1))
    section = markdown(results, args.records, args.seed)
    print(section)
    if args.docs:
        write_docs(section)
    return 0 if all(r["within"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
