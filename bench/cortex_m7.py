"""The fused ticks on a Cortex-M7 (issue 18, deliverable 4).

For each task of TICKS: the bench's valid inputs of its fused tick (bench/run.py's draws, seed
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
  error of each output against the double build (norm-wise, as agreement), and its flash.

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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hybridgen.derive.stack_usage import bound
from hybridgen.runtime import load
from hybridgen.runtime.core.module import GeneratedFunction

ROOT = Path(__file__).resolve().parent.parent
HARNESS = ROOT / "examples" / "cortex_m7"
TICKS = {"panda_rod": "tick_000", "panda_plane": "tick_000",
         "ur5_figure8": "tick_001", "ur5_sphere": "tick_001"}
TOOLS = ("arm-none-eabi-gcc", "qemu-system-arm", "make")
TOLERANCE = 1e-12
WELL_CONDITIONED = 1e-3  # pivot ratio: measured |m7 - host| <= 1e-15 / pivot_ratio
SECTION = "## Cortex-M7 (issue 18, deliverable 4)"
QEMU = ("qemu-system-arm", "-machine", "mps2-an500", "-nographic", "-monitor", "none",
        "-serial", "none")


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


def draw(task: str, count: int, seed: int) -> tuple[GeneratedFunction, list[dict[str, Any]]]:
    """The task's fused tick and ``count`` valid input sets drawn as the bench draws them."""
    bench = _bench_run()
    folder = ROOT / "generated" / task
    manifest = json.loads((folder / "manifest.json").read_text())
    model = bench.load_task(ROOT / "tasks" / manifest["task"]["file"]).robot.model
    fn = load(folder)[TICKS[task]]
    pin.seed(seed)  # pin.randomConfiguration draws from Pinocchio's own generator
    pool, failed = bench.input_pool(fn, model, np.random.default_rng(seed), count)
    if failed >= len(pool) * 20:
        raise RuntimeError(f"{task}.{fn.name}: no valid input drawn in {failed} draws")
    return fn, pool[:count]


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


def build(task: str, tick: str, real: str, header: str, build_root: Path) -> Path:
    """examples/cortex_m7's ELF of the tick on these inputs (make; the task object is rebuilt
    only when the generated C is newer)."""
    out = (build_root / f"{task}_{real}").resolve()
    out.mkdir(parents=True, exist_ok=True)
    inputs = out / "inputs.h"
    if not inputs.is_file() or inputs.read_text() != header:
        inputs.write_text(header)
    proc = subprocess.run(["make", "-s", "-C", str(HARNESS), f"TASK={task}", f"TICK={tick}",
                           f"REAL={real}", f"BUILD={out}", f"INPUTS={inputs}", "all"],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"cross-compiling {task}_{tick} ({real}) failed:\n"
                           f"{proc.stdout}{proc.stderr}")
    return out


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
    criterion: every record within TOLERANCE max(1, WELL_CONDITIONED / pivot_ratio) in every
    port."""
    same = np.asarray(status) == np.asarray(ref_status)
    offsets, offset = {}, 0
    for port in fn.outputs:
        offsets[port.name] = (offset, offset + port.size)
        offset += port.size
    pivot = reference[:, offsets["pivot_ratio"][0]]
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
            "within": bool(same.all() and np.all(
                worst <= TOLERANCE * np.maximum(1.0, WELL_CONDITIONED / pivot)))}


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


def check_tasks(tasks: list[str], records: int, build_root: Path, seed: int,
                single: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """Everything the module docstring lists, for each task's fused tick (the float build too
    for the tasks in ``single``); the cross-compiles run in parallel, one per core."""
    prepared = {}
    for task in tasks:
        fn, pool = draw(task, records, seed)
        prepared[task] = (fn, *host_outputs(fn, pool),
                          inputs_header(task, TICKS[task], flat_inputs(fn, pool)))
    jobs = [(task, real) for task in tasks
            for real in (("double", "float") if task in single else ("double",))]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool_:
        outs = dict(zip(jobs, pool_.map(
            lambda job: build(job[0], TICKS[job[0]], job[1], prepared[job[0]][3], build_root),
            jobs), strict=True))
    results = []
    for task in tasks:
        fn, host_status, host, _ = prepared[task]
        tick, out = TICKS[task], outs[task, "double"]
        m7 = run_qemu(out / "tick.elf", "double")
        code = (ROOT / "generated" / task / f"{task}.c").read_text()
        eval_name = f"{task}_{tick}_eval"
        stack_bound = bound((out / "task.su").read_text(), code,
                            {f"{task}_{tick}": eval_name}, f"generated/{task}/{task}.c")
        manifest = json.loads((ROOT / "generated" / task / "manifest.json").read_text())
        result: dict[str, Any] = {
            "task": task, "tick": tick, "records": records, "status": m7["status"],
            "host_status": host_status,
            **agreement(fn, m7["outputs"], m7["status"], host, host_status),
            "bit_identical": int((m7["outputs"].view(np.uint64) == host.view(np.uint64)).sum()),
            "values": int(host.size), "build": str(out),
            "sizes": map_sizes(out / "tick.map"), "bytes": m7["bytes"],
            "stack_measured": m7["stack_measured"], "stack_bound": stack_bound[eval_name],
            "stack_bound_host": manifest["functions"][tick]["stack_bytes"],
        }
        if task in single:
            f_out = outs[task, "float"]
            f32 = run_qemu(f_out / "tick.elf", "float")
            result["single"] = {
                "status": f32["status"],
                **agreement(fn, f32["outputs"], f32["status"], host, host_status),
                "sizes": map_sizes(f_out / "tick.map"), "bytes": f32["bytes"],
                "stack_measured": f32["stack_measured"],
                "soft_float_calls": undefined_soft_float(f_out / "task.o")}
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
        f"seed {seed}); the same records go through the host's build of the same C "
        "(x86-64, gcc -O2, glibc). tests/test_cortex_m7.py runs a slice (8 records of "
        "panda_rod and ur5_sphere, the float build of ur5_sphere). QEMU does not model "
        "cycles: no time is reported.", "",
        "Agreement, on every output port: a record's error is |m7 − host|∞ / max(1, ‖host‖∞) "
        "per port (for the clipped tau, ‖host tau_unsaturated‖∞: its entries are the law's or "
        "the limits). Most values are bit-identical; the others differ in the last bits (the two "
        "libms' sin, cos and atan2, two compilers' -O2 code; no fused multiply-add on either: "
        "-std=c99 keeps -ffp-contract=off), and that rounding grows like 1 / pivot_ratio "
        "(the tick's conditioning output): the table gives the largest error over the records "
        f"with pivot_ratio ≥ {WELL_CONDITIONED:g}, over all, and the largest error × pivot_ratio "
        "(a constant, ≈ 1e-15, if the growth is the conditioning's). The test asserts "
        f"error ≤ {TOLERANCE:g} · max(1, {WELL_CONDITIONED:g} / pivot_ratio) on every record, "
        "and the same statuses.", "",
        "| task · tick | records (pivot ≥ 1e-3) | max error, pivot ≥ 1e-3 | max error, all | "
        "max error × pivot | bit-identical values |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['task']} · {r['tick']} | {r['records']} ({r['well_conditioned']}) | "
            f"{_worst(r['max_error_well'])} | {_worst(r['max_error'])} | "
            f"{r['error_times_pivot']:.1e} | {r['bit_identical']} / {r['values']} |")
    lines += [
        "", "Flash: .text + .rodata the linker keeps of the generated code (the tick, its "
        "safe-torque kernel and the typed checks; every other function of the task is dropped) "
        "and of newlib's libm and libc with libgcc (sin, cos, atan2, sqrt's error path, memcpy, "
        "memset). RAM: the caller's `_in`, `_out` and `_workspace` structs (sizeof on the "
        "target; the generated code has no .data or .bss), and the stack of one call: measured "
        "(the stack painted at reset, its lowest word written) and the -fstack-usage bound of "
        "derive/stack_usage.py on the target's .su file, which does not count libm's frames "
        "(the host's bound, from the manifest, in brackets).", "",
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
        lines += [
            "Single precision, for parts with a single-precision FPU only (a Cortex-M7 with "
            "fpv5-sp-d16, a Cortex-M4F): `make REAL=float` in examples/cortex_m7 compiles with "
            "`-mfpu=fpv5-sp-d16 -DHYBRIDGEN_SINGLE_PRECISION -fsingle-precision-constant`: "
            "casadi_real is float, the C99 math calls their float forms (sinf, sqrtf) and the "
            "contract's constants in float (PIVOT_FLOOR 1e-30, TINY_INPUT 1e-12, "
            "ORTHOGONALITY_TOLERANCE 1e-5; runtime/core/contract.py); soft-float calls left in "
            f"the generated code (`__aeabi_d*`, double arithmetic in software): "
            f"{', '.join(map(str, soft))}. The same records, against the host's double, "
            "measured as above (records whose status differs are counted, not compared); "
            "the other thresholds (SINGULAR 1e-12, NEAR_SINGULAR 1e-6, the symmetry and psd "
            "tolerances 1e-9) are double's: near-singular records are refused sooner. The "
            "orthogonality output is the tolerance less the largest cosine: it differs by the "
            "two tolerances' difference, 1e-5, by construction.", "",
            "| task · tick | status differs | max error, pivot ≥ 1e-3 | median error | "
            "max error × pivot | flash: generated | _workspace | stack measured |",
            "|---|---|---|---|---|---|---|---|"]
        for r in results:
            s = r["single"]
            lines.append(
                f"| {r['task']} · {r['tick']} | {s['status_mismatches']} / {r['records']} | "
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="*", default=list(TICKS), choices=list(TICKS))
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
    results = check_tasks(args.tasks, args.records, Path(args.build), args.seed,
                          tuple(args.tasks) if args.single else ())
    print(json.dumps(results, indent=1))
    section = markdown(results, args.records, args.seed)
    print(section)
    if args.docs:
        write_docs(section)
    return 0 if all(r["within"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
