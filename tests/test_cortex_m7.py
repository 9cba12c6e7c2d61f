"""The fused ticks on a Cortex-M7 (examples/cortex_m7, bench/cortex_m7.py): cross-compiled with
arm-none-eabi-gcc for -mcpu=cortex-m7 -mfpu=fpv5-d16, run bare-metal under qemu-system-arm's
mps2-an500 on the bench's valid inputs, and compared with the host's build of the same C; the
single-precision build (-DHYBRIDGEN_SINGLE_PRECISION) for the single-precision FPU. A bounded
slice (8 records, one task per tick kind); `python bench/cortex_m7.py --single --docs` runs
every task on the bench's 256 records. Skipped without the toolchain (Debian:
gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)."""

from __future__ import annotations

import importlib.util
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("hybridgen_bench_cortex_m7",
                                               ROOT / "bench" / "cortex_m7.py")
assert _spec is not None and _spec.loader is not None
m7: Any = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(m7)

pytestmark = pytest.mark.skipif(bool(m7.missing_tools()),
                                reason=f"not installed: {', '.join(m7.missing_tools())} "
                                       "(Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi "
                                       "qemu-system-arm)")
RECORDS = 8
STACK_SIZE = 0x4000  # examples/cortex_m7/mps2_an500.ld


def _frames(su: Path) -> dict[str, int]:
    frames: dict[str, int] = {}
    for line in su.read_text().splitlines():
        name = line.split("\t")[0].rsplit(":", 1)[-1].split(".")[0]
        frames[name] = max(frames.get(name, 0), int(line.split("\t")[1]))
    return frames


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[str, dict[str, Any]]:
    results = m7.check_tasks(["panda_rod", "ur5_sphere"], RECORDS,
                             tmp_path_factory.mktemp("cortex_m7"), 5, single=("ur5_sphere",))
    return {r["task"]: r for r in results}


@pytest.mark.parametrize("task", ["panda_rod", "ur5_sphere"])
def test_tick_on_cortex_m7_agrees_with_the_host(results, task):
    """Same statuses, every output within 1e-12 of the host's (relative above 1; loosened by
    1e-3 / pivot_ratio on the ill-conditioned records, where last-bit differences of the two
    libms grow), most values bit-identical (-std=c99 keeps fused multiply-adds off on
    both)."""
    r = results[task]
    assert len(r["status"]) == RECORDS
    assert r["status"] == r["host_status"]
    assert r["within"], r["max_error"]
    assert r["well_conditioned"] >= RECORDS // 2
    assert max(r["max_error_well"].values()) <= m7.TOLERANCE, r["max_error_well"]
    assert r["bit_identical"] >= 0.5 * r["values"]


@pytest.mark.parametrize("task", ["panda_rod", "ur5_sphere"])
def test_tick_fits_a_microcontroller(results, task):
    """The generated code keeps no static state (.data + .bss = 0) and only the tick after
    --gc-sections (less flash than the whole task's object); the stack the calls used covers at
    least the tick's own frames (_eval and its CasADi kernel, from the target's .su) and stays
    in the painted stack; the workspace is the manifest's size on a 32-bit target."""
    r = results[task]
    gen = r["sizes"]["generated"]
    assert gen["data"] == gen["bss"] == 0
    assert 0 < gen["text"] + gen["rodata"]
    out = Path(r["build"])
    size = subprocess.run(["arm-none-eabi-size", str(out / "task.o")], capture_output=True,
                          text=True, check=True).stdout.splitlines()[1].split()
    assert gen["text"] + gen["rodata"] < int(size[0])  # the task's other functions dropped
    frames = _frames(out / "task.su")
    code = (ROOT / "generated" / task / f"{task}.c").read_text()
    kernel = re.search(rf"int {task}_{r['tick']}\(const casadi_real\*\* arg.*?\n  return "
                       r"casadi_(f\d+)\(", code, re.S)
    assert kernel
    own = frames[f"{task}_{r['tick']}_eval"] + frames[f"{task}__{kernel.group(1)}"]
    assert own <= r["stack_measured"] < STACK_SIZE
    assert own <= r["stack_bound"]
    work = m7.load(ROOT / "generated" / task)[r["tick"]]
    assert r["bytes"]["in"] == 8 * sum(p.size for p in work.inputs)
    assert r["bytes"]["out"] == 8 * sum(p.size for p in work.outputs)


def test_single_precision_build(results):
    """casadi_real = float for the single-precision FPU (fpv5-sp-d16): no software double
    arithmetic left in the generated code, the same statuses, outputs within float's reach of
    the double build and not equal to them (it is a float build), in less RAM. Float's unit
    roundoff is 6e-8: the median error of every output stays below 1e-5; the largest, grown
    like 1 / pivot_ratio, below 1e-3 / pivot_ratio (256 records: 9.5e-5, docs/performance.md)."""
    r = results["ur5_sphere"]
    s = r["single"]
    assert s["soft_float_calls"] == []
    assert s["status"] == r["status"]
    assert 0 < max(s["median_error"].values()) <= 1e-5, s["median_error"]
    assert 0 < s["error_times_pivot"] <= 1e-3
    assert s["bytes"]["workspace"] < r["bytes"]["workspace"]
    assert s["bytes"]["in"] * 2 == r["bytes"]["in"]
