"""Paper 001's hand (tasks/hand_pen.toml) on MuJoCo (runtime/scenarios/mujoco_hand.py): three
fingers hold the pen by friction and press its tip on the plane while it starts the figure 8;
the generated hand_control (fed the whole measured wrench at k_t = 1, and at k_t = 0), against
per-fingertip OSC and impedance baselines, at mu = 0 and 0.3 at the pen tip, 1.5 s runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from hybridgen.derive.task import load_task  # noqa: E402
from hybridgen.runtime import load  # noqa: E402
from hybridgen.runtime.scenarios import mujoco_hand as mh  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def hand_pen():
    return load(ROOT / "generated" / "hand_pen"), load_task(ROOT / "tasks" / "hand_pen.toml")


@pytest.fixture(scope="module")
def frictionless(hand_pen):
    module, task = hand_pen
    return {c: mh.hand(module, task, c, 0.0, 1.5).figures for c in mh.CONTROLLERS}


def test_generated_hand_holds_the_pen_and_its_force(frictionless):
    """hand_control on MuJoCo's frictional fingertips: the whole run, the pen in the three
    fingers (no fingertip contact lost, the fingertips within 0.2 mm of their contact points:
    the rigid grasp the law assumes, measured 0.06 mm) and on the plane (no tick without a
    contact point), the 20 ms-mean force within 5 mN of 0.5 N (measured 1.1 mN), the tip
    within 2 mm of u_d's point (0.47 mm) and the pen within 2 degrees of its angles (0.33); no
    refusal; the law's own grasp residual below its 1 mm tolerance."""
    f = frictionless["generated"]
    assert f["time"] == pytest.approx(1.5)
    assert f["refusals"] == 0 and f["fingertip_loss"] == 0 and f["contact_loss"] == 0
    assert f["slip_max"] < 2e-4 and f["grasp_residual_max"] < 1e-3
    assert f["force_error_mean"] < 5e-3
    assert f["path_error_mean"] < 2e-3
    assert f["orientation_error_max"] < 0.035


def test_generated_force_error_below_the_fingertip_baselines(frictionless):
    """Frictionless, the force error of hand_control is below both per-fingertip baselines'
    (measured 1.2 against 5.2 and 14 mN over 1.5 s), which hold the pen too (all three
    contacts kept, under 0.3 mm of slip); their path errors are 0.45 and 0.26 against the
    law's 0.47 mm: recorded as measured, within 2 mm."""
    f = frictionless
    for base in ("osc", "impedance"):
        assert f[base]["time"] == pytest.approx(1.5)
        assert f[base]["fingertip_loss"] == 0 and f[base]["slip_max"] < 3e-4
        assert f["generated"]["force_error_mean"] < f[base]["force_error_mean"]
        assert f[base]["path_error_mean"] < 2e-3


@pytest.fixture(scope="module")
def tip_friction(hand_pen):
    module, task = hand_pen
    return {c: mh.hand(module, task, c, 0.3, 1.5).figures for c in mh.CONTROLLERS}


def test_tip_friction_in_the_law_beats_the_fingertip_baselines(tip_friction):
    """mu = 0.3 at the pen tip: hand_control at k_t = 0 (f_T left out: Theorem 4's
    frictionless law) leaves the tip stuck (its mean tangential force 0.083 N, below
    mu lambda_d = 0.15 N: the law pushes the tip with its 20 g pen's inertia only) and the pen
    pivots on it (measured 14.6 mm, 12.1 degrees); fed the whole measured wrench, its (F1)
    term f_T puts the tip's friction into the object's wrench equation, the squeeze (F2) keeps
    the fingertip cones with it, the tip slides (0.149 N) and the force, path and tilt errors
    are below both baselines' (measured 4.2 mN, 0.57 mm, 0.41 degrees; OSC 96 mN, 2.51 mm,
    2.14 degrees; impedance 39 mN, 4.81 mm, 4.29 degrees), the tilt below issue 14's 1 degree,
    the grasp kept (0.10 mm)."""
    f = tip_friction
    mu_lambda = 0.3 * mh.PEN_FORCE
    assert f["generated_frictionless"]["friction_mean"] < 0.75 * mu_lambda
    assert f["generated_frictionless"]["path_error_mean"] > 5e-3
    law = f["generated"]
    assert law["time"] == pytest.approx(1.5) and law["refusals"] == 0
    assert law["fingertip_loss"] == 0 and law["contact_loss"] == 0
    assert law["slip_max"] < 3e-4 and law["friction_mean"] > 0.9 * mu_lambda
    assert law["orientation_error_max"] < np.radians(1.0)
    for base in ("osc", "impedance"):
        for key in ("force_error_mean", "path_error_mean", "orientation_error_max"):
            assert law[key] < f[base][key], (base, key, law, f[base])


def test_bad_input(hand_pen):
    module, task = hand_pen
    with pytest.raises(ValueError, match="controller"):
        mh.hand(module, task, "bogus")
    other = load_task(ROOT / "tasks" / "ur5_sphere.toml")
    with pytest.raises(ValueError, match="hand_pen"):
        mh.hand(module, other, "generated")
