"""The fused ticks on a Cortex-M7 (examples/cortex_m7, bench/cortex_m7.py): cross-compiled with
arm-none-eabi-gcc for -mcpu=cortex-m7 -mfpu=fpv5-d16, run bare-metal under qemu-system-arm's
mps2-an500 on the bench's valid inputs, and compared with the host's build of the same C; the
single-precision build (-DHYBRIDGEN_SINGLE_PRECISION) for the single-precision FPU. A bounded
slice (8 records of SLICE's ticks); `make cortex-m7` (bench/cortex_m7.py --single --docs) runs
every fused tick of generated/ on the bench's 256 records. Skipped without the toolchain
(Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm), except the tick
discovery."""

from __future__ import annotations

import importlib.util
import json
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

needs_tools = pytest.mark.skipif(bool(m7.missing_tools()),
                                 reason=f"not installed: {', '.join(m7.missing_tools())} "
                                        "(Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi "
                                        "qemu-system-arm)")
RECORDS = 8
# One tick per paper's family, on five tasks: 000 (Panda), 001 (UR5, also in float), 003 (the
# crank), 004 (the push), 001's hand (Theorem 4).
SLICE = [("panda_rod", "tick_000"), ("ur5_sphere", "tick_001"), ("ur5_crank", "tick_003_motion"),
         ("panda_push", "tick_004"), ("hand_pen", "hand_control")]
SINGLE = [("ur5_sphere", "tick_001"), ("panda_rod", "tick_000"), ("panda_push", "tick_004"),
          ("ur5_crank", "tick_003_motion")]
STACK_SIZE = 0x4000  # examples/cortex_m7/mps2_an500.ld


def _frames(su: Path) -> dict[str, int]:
    frames: dict[str, int] = {}
    for line in su.read_text().splitlines():
        name = line.split("\t")[0].rsplit(":", 1)[-1].split(".")[0]
        frames[name] = max(frames.get(name, 0), int(line.split("\t")[1]))
    return frames


def test_fused_ticks_come_from_the_manifests():
    """The ticks bench/cortex_m7.py runs are read from generated/*/manifest.json: every kind of
    fused tick (000's four, 001, 003's two, 004, 002's laws, the hand, the wrist, the workcell),
    no stage that needs another call first (decoupled_control after contact, 003's laws after
    environment_coordinates), no function that another computes with more outputs from the same
    inputs (cole_control beside tick_001); a function added to a manifest is picked up."""
    found = m7.all_ticks()
    names = {tick for _, tick in found}
    assert {"tick_000", "tick_000_special", "tick_000_real", "tick_000_pd", "tick_001",
            "tick_003_force", "tick_003_motion", "tick_004", "hand_control", "wrist_tick",
            "workcell_control", "parallel_pid", "parallel_passivity_adaptive",
            "parallel_output_feedback"} <= names
    assert not names & {"decoupled_control", "force_control", "motion_control", "contact",
                        "force_loop", "dynamics", "parallel_output_feedback_init"}
    assert ("ur5_sphere_numeric", "cole_control") in found  # its only law
    assert ("ur5_figure8", "cole_control") not in found
    assert ("panda_rod_franka", "tick_000_pd") in found  # Lambda_0o from payload(q): a parameter
    functions = json.loads((ROOT / "generated" / "panda_rod" / "manifest.json").read_text()
                           )["functions"]
    new = dict(functions["tick_000"], inputs=[*functions["tick_000"]["inputs"],
                                              {"name": "k_new"}])
    assert m7.fused_ticks({**functions, "tick_new": new}) == [
        *m7.fused_ticks(functions), "tick_new"]
    assert m7.fused_ticks({**functions, "tick_staged": dict(new, inputs=[
        *new["inputs"], {"name": "N"}])}) == m7.fused_ticks(functions)  # N: contact's


@pytest.mark.parametrize("tick", ["tick_003_force", "tick_003_motion"])
def test_crank_records_lie_on_the_crank(tick):
    """The crank's records put the hand on the crank's circle at the handle's yaw (003 (1):
    the task's constraint), so that its fit converges and the M7 check compares settled
    outputs: with uniform q 245 of 256 records (tick_003_force) were not converged, 8 of 8
    here."""
    fn, pool = m7.draw("ur5_crank", tick, RECORDS, 5)
    task = m7._bench_run().load_task(ROOT / "tasks" / "ur5_crank.toml")
    model, frame = task.robot.model, task.robot.model.getFrameId(task.robot.frame)
    data = model.createData()
    for values in pool:
        out = fn(**values)
        assert out["converged"][0] == 1 and out["residual"][0] < 1e-9
        m7.pin.framesForwardKinematics(model, data, values["q"])
        hand = data.oMf[frame].translation
        rho, cx, cy, cz = 0.12, 0.491033, 0.109216, 0.274708  # tasks/ur5_crank.toml
        assert abs(m7.np.hypot(hand[0] - cx, hand[1] - cy) - rho) < 1e-9 and abs(
            hand[2] - cz) < 1e-9


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[tuple[str, str], dict[str, Any]]:
    results = m7.check_ticks(SLICE, RECORDS, tmp_path_factory.mktemp("cortex_m7"), 5,
                             single=SINGLE)
    return {(r["task"], r["tick"]): r for r in results}


@needs_tools
@pytest.mark.parametrize("key", SLICE, ids=".".join)
def test_tick_on_cortex_m7_agrees_with_the_host(results, key):
    """Same statuses, every output within 1e-12 of the host's (relative above 1), or within
    GROWTH / pivot_ratio where the tick's conditioning grows the last-bit differences of the
    two libms and compilers; most values bit-identical (-std=c99 keeps fused multiply-adds off
    on both)."""
    r = results[key]
    assert len(r["status"]) == RECORDS
    assert r["status"] == r["host_status"]
    assert r["within"], (r["max_error"], r["error_times_pivot"])
    assert r["bit_identical"] >= 0.5 * r["values"]


@needs_tools
@pytest.mark.parametrize("key", SLICE, ids=".".join)
def test_tick_fits_a_microcontroller(results, key):
    """The generated code keeps no static state (.data + .bss = 0) and only the tick after
    --gc-sections (less flash than the whole task's object); the stack the calls used covers at
    least the tick's own frames (_eval and its CasADi kernel, from the target's .su) and stays
    in the painted stack; the workspace is the manifest's size on a 32-bit target."""
    task, tick = key
    r = results[key]
    gen = r["sizes"]["generated"]
    assert gen["data"] == gen["bss"] == 0
    assert 0 < gen["text"] + gen["rodata"]
    out = Path(r["build"])
    size = subprocess.run(["arm-none-eabi-size", str(out / "task.o")], capture_output=True,
                          text=True, check=True).stdout.splitlines()[1].split()
    assert gen["text"] + gen["rodata"] < int(size[0])  # the task's other functions dropped
    frames = _frames(out / "task.su")
    code = (ROOT / "generated" / task / f"{task}.c").read_text()
    kernel = re.search(rf"int {task}_{tick}\(const casadi_real\*\* arg.*?\n  return "
                       r"casadi_(f\d+)\(", code, re.S)
    assert kernel
    own = frames[f"{task}_{tick}_eval"] + frames[f"{task}__{kernel.group(1)}"]
    assert own <= r["stack_measured"] < STACK_SIZE
    assert own <= r["stack_bound"]
    work = m7.load(ROOT / "generated" / task)[tick]
    assert r["bytes"]["in"] == 8 * sum(p.size for p in work.inputs)
    assert r["bytes"]["out"] == 8 * sum(p.size for p in work.outputs)


@needs_tools
def test_single_precision_fit_converges_where_double_does(results):
    """003's Gauss-Newton fit in float: its step tolerance is float's own (the manifest's
    environment.gauss_newton_step_tolerance, from FLT_EPSILON and the crank's scale, 5.4e-5),
    so a float fit converges on every record where double's does; with double's 1e-10 it
    never did (NOT_CONVERGED on every record of the float 003 ticks)."""
    r = results["ur5_crank", "tick_003_motion"]
    s = r["single"]
    settled = [k for k, (h, f_code) in enumerate(zip(s["host_converged"], s["status"],
                                                       strict=True)) if h == 1 and f_code >= 0]
    assert len(settled) >= RECORDS // 2
    assert all(s["converged"][k] == 1 for k in settled), s["converged"]
    assert all(s["status"][k] != 1 for k in settled), s["status"]


@needs_tools
@pytest.mark.parametrize("key", SLICE, ids=".".join)
def test_measured_stack_is_within_the_bound_plus_the_libm_margin(results, key):
    """The stack one call used on the M7 (newlib's libm frames included) is within the
    target's -fstack-usage bound and the manifest's host stack_bytes, each plus the manifest's
    libm_margin_bytes: the frames the bounds leave out (before, the M7 exceeded stack_bytes by
    up to 64 B with nothing saying so)."""
    r = results[key]
    margin = m7.json.loads((ROOT / "generated" / key[0] / "manifest.json").read_text())[
        "stack_usage"]["libm_margin_bytes"]
    assert r["stack_measured"] <= r["stack_bound"] + margin
    assert r["stack_measured"] <= r["stack_bound_host"] + margin


@needs_tools
@pytest.mark.parametrize("key", SINGLE, ids=".".join)
def test_single_precision_build(results, key):
    """casadi_real = float for the single-precision FPU (fpv5-sp-d16): no software double
    arithmetic left in the generated code, outputs within float's reach of the double build
    and not equal to them (it is a float build), in less RAM. Float's unit roundoff is 6e-8:
    the median error of every output (but orthogonality) stays below 1e-5; the largest grows
    like 1 / pivot_ratio (below 1e-3 / pivot_ratio). Status 0 only where pivot_ratio reaches
    the float build's NEAR_SINGULAR_THRESHOLD (1e-3), so an OK float tau is within
    WRONG_TORQUE of double's; below it, double's OK is float's NEAR_SINGULAR (degraded,
    outputs kept)."""
    r = results[key]
    s = r["single"]
    assert s["soft_float_calls"] == []
    near = m7.json.loads((ROOT / "generated" / key[0] / "manifest.json").read_text())[
        "contract"]["tolerances"]["single_precision"]["near_singular_threshold"]
    assert near == 1e-3
    below = 0
    for code, f_code, pivot in zip(r["host_status"], s["status"], r["pivot_ratio"],
                                   strict=True):
        if pivot >= near or code < 0 or code > 2:
            assert f_code == code, (code, f_code, pivot)
        else:
            assert f_code == 2, (code, f_code, pivot)  # NEAR_SINGULAR
            below += 1
    if key == ("panda_push", "tick_004"):  # 256 records: 145 below 1e-3
        assert below > 0
    assert s["ok_wrong"] == 0 and s["ok_max_tau_error"] <= m7.WRONG_TORQUE / 2  # 256: 3.3e-4
    # orthogonality: the float build's tolerance less the cosine, 1e-5 apart by construction
    median = {k: v for k, v in s["median_error"].items() if k != "orthogonality"}
    assert 0 < max(median.values()) <= 1e-5, median
    assert 0 < s["error_times_pivot"] <= 1e-3
    assert s["bytes"]["workspace"] < r["bytes"]["workspace"]
    assert s["bytes"]["in"] * 2 == r["bytes"]["in"]
