"""Issue 14 item 3 on MuJoCo (runtime/scenarios/mujoco_scenes.py), short horizons: paper 004's
push, 1.2 s (figures over the last 0.7 s), the generated controller against the Khatib OSC and
Cartesian impedance baselines in the same scene. The full runs (3 s, the stiff contact too) are
``mujoco_scenes.main`` (docs/mujoco.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.scenarios import mujoco_scenes as ms

ROOT = Path(__file__).resolve().parents[1]
HORIZON = 1.2  # s


@pytest.fixture(scope="module")
def panda_push():
    return load_task(ROOT / "tasks" / "panda_push.toml"), load(ROOT / "generated" / "panda_push")


def _runs(panda_push, mu: float) -> dict[str, ms.SceneRun]:
    task, module = panda_push
    runs = {c: ms.push(module, task, c, mu, False, HORIZON) for c in ms.CONTROLLERS}
    for run in runs.values():
        f = run.figures
        assert f["time"] == pytest.approx(HORIZON) and f["refusals"] == 0, (run.controller, f)
    return runs


def test_frictionless_push_holds_the_force_on_the_sprung_plate(panda_push):
    """mu = 0: with u_m the S1 coordinates of the motion command the generated controller (13)
    holds 15 N on the plate it does not model to 0.1 N (20 ms means; measured 0.032 N, the OSC
    0.22 N, the impedance 0.32 N), no worse than the better baseline, and the slide to 0.5 mm
    (measured 0.02 mm); the plate rests at 15 N / 2000 N/m = 7.5 mm under every controller;
    contact never lost. As push_scenario runs it (u_m = T1^T a_cmd) the plate's deflection
    leaks into the motion channel: a 7.5 mm path error and 2.6 degrees of tilt (measured),
    the force still held."""
    runs = _runs(panda_push, 0.0)
    f = {c: r.figures for c, r in runs.items()}
    better = min(f["osc"]["force_error_mean"], f["impedance"]["force_error_mean"])
    assert f["generated_s1"]["force_error_mean"] < min(0.1, better), f
    assert f["generated_s1"]["path_error_max"] < 5e-4, f["generated_s1"]
    assert f["generated_s1"]["path_error_mean"] <= min(f["osc"]["path_error_mean"],
                                                       f["impedance"]["path_error_mean"]), f
    for c, run in runs.items():
        assert f[c]["contact_loss"] == 0.0, (c, f[c])
        assert run.log["plate"][-1] == pytest.approx(ms.F_PUSH / ms.PLATE[1], abs=5e-4), c
    leak = f["generated"]
    assert leak["force_error_mean"] < 0.1, leak
    assert 6e-3 < leak["path_error_mean"] < 9e-3, leak
    assert 2.0 < np.degrees(leak["orientation_error_max"]) < 3.5, leak


def test_push_with_friction_recorded(panda_push):
    """mu = 0.3 (documented failure): MuJoCo's soft contact drops the sliding sphere tip in
    5-20 % of the ticks under every controller (measured 9-11 %), and the generated controller
    misses 15 N by 2-5 N (measured 3.1-3.2 N) where the impedance baseline misses by 0.6 N and
    the OSC by 2.0 N: worse than the better baseline. Its path error (S1 coordinates) stays
    within 10 mm (measured 3.9 mean, 7.5 mm max; the impedance's 2.1 / 3.7 mm)."""
    f = {c: r.figures for c, r in _runs(panda_push, 0.3).items()}
    for c in ms.CONTROLLERS:
        assert 0.05 < f[c]["contact_loss"] < 0.2, (c, f[c])
    for c in ("generated", "generated_s1"):
        assert 2.0 < f[c]["force_error_mean"] < 5.0, (c, f[c])
        assert f[c]["force_error_mean"] > 2 * f["impedance"]["force_error_mean"], f
    assert f["impedance"]["force_error_mean"] < 1.0, f["impedance"]
    assert f["generated_s1"]["path_error_max"] < 1e-2, f["generated_s1"]


def test_bad_input(panda_push):
    task, module = panda_push
    with pytest.raises(ValueError, match="controller"):
        ms.push(module, task, "pid", duration=0.01)
    with pytest.raises(ValueError, match="face-vertex"):
        ms.push(module, load_task(ROOT / "tasks" / "panda_plane.toml"), "osc", duration=0.01)
