"""A bounded slice of the fuzz campaign (tests/fuzz.py; `make fuzz` runs every task with 20000
rows per function and input class): one task per paper, every function, 400 rows of each
class under ASan/UBSan, and the embedding loop under valgrind."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import fuzz
import numpy as np
import pytest

from hybridgen.runtime.core.contract import NEAR_SINGULAR_THRESHOLD, STATUS_BY_LABEL

ROOT = Path(__file__).resolve().parents[1]
SLICE = ("panda_rod", "panda_push", "ur5_sphere", "hand_pen", "ur5_crank",
         "panda_rod_franka")  # gravity_in_torque = false: the total tau + g is bounded
ROWS = 400


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.parametrize("task", SLICE)
def test_fuzzed_functions_keep_the_contract(task, build_dir):
    """No sanitizer report, no accepted call with a non-finite output, every refused call's
    outputs zero, no status outside the contract; and the campaign is not vacuous: the valid
    class is accepted, but for SINGULAR on at most a tenth of a torque law's rows (a random
    state near a singularity whose law exceeds the limits, or an angle reference within
    ROTATION_ERROR_MARGIN of half a turn away: docs/safety.md; 30 of 400 on hand_control, 18 on
    ur5_sphere's cole_control, 1 on ur5_crank's motion_control), a fifth for a law refused from
    its own near-singular threshold 1e-3 (its torque ~ 1 / pivot_ratio: 42 of 400 on
    ur5_crank's tick_003_motion, whose uniform q reach ratio 1e-3 far more often than 1e-6),
    and every other class reaches refusals."""
    functions = json.loads((ROOT / "generated" / task / "manifest.json").read_text())[
        "functions"]
    results = fuzz.campaign([task], ROWS, build_dir)
    failures = [f"{r.function} [{r.kind}]: {f}" for r in results for f in r.failures]
    assert not failures, "\n".join(failures)
    singular = STATUS_BY_LABEL["SINGULAR"].code
    for r in results:
        if r.kind == "valid":
            refused = {s: c for s, c in r.statuses.items() if s < 0}
            near = max((p["near_singular_threshold"] for p in functions[r.function]["outputs"]
                        if "pivot" in p["checks"]), default=0.0)
            share = 5 if near > NEAR_SINGULAR_THRESHOLD else 10
            assert set(refused) <= {singular} and sum(refused.values()) <= r.calls // share, r
        if r.kind == "extreme":
            assert any(s < 0 for s in r.statuses), r


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_the_embedding_loop_is_clean_under_valgrind(tmp_path):
    """examples/embed's dynamics loop (50 ticks at 1 kHz) with memcheck: no invalid access, no
    uninitialised value used, nothing leaked."""
    binary = tmp_path / "embed_panda"
    gen = ROOT / "generated" / "panda"
    subprocess.run(["cc", "-std=c99", "-O1", "-g", f"-I{gen}", "-DTASK=panda",
                    "-DTASK_UPPER=PANDA", str(ROOT / "examples" / "embed" / "main.c"),
                    str(gen / "panda.c"), "-o", str(binary), "-lm"], check=True)
    proc = subprocess.run(["valgrind", "--error-exitcode=9", "--leak-check=full",
                           "--errors-for-leak-kinds=all", str(binary), "50"],
                          capture_output=True, text=True, check=False, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


def test_pose_reference_is_on_the_fuzzed_tasks_robot():
    """tick_000_pd's recipe draws p_d, R_d near the operational frame's pose at q: on the
    Panda's model for every task, so a UR10 (or any robot but the Panda) task's campaign
    stopped at Pinocchio's 'wrong argument size'. With the task named (``run`` names it from
    the manifest) the pose is that task's robot's: here ur5_edge's tool0 at a UR5 q."""
    import pinocchio as pin

    from hybridgen.derive.task import load_task

    robot = load_task(ROOT / "tasks" / "ur5_edge.toml").robot
    q = np.array([0.3, -1.0, 1.2, 0.4, 0.5, 0.7])
    values = {"q": q, "p_d": np.zeros(3), "R_d": np.eye(3), "k_p": np.zeros(2),
              "k_i": np.zeros(2), "dt": np.array([1e-3])}
    out = fuzz.satisfy_preconditions("tick_000_pd", values, np.random.default_rng(0),
                                     task="ur5_edge")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    oMf = data.oMf[robot.frame_id]
    assert np.abs(out["p_d"] - oMf.translation).max() <= 0.1
    angle = np.linalg.norm(pin.log3(out["R_d"] @ oMf.rotation.T))
    assert 0.0 < angle <= 1.0
