"""`make demo` end to end: every demonstration runs on the generated code, writes its plot, and
the figures it prints agree with the decay each scheme predicts, to bounds derived here from
the 1 kHz zero-order hold (not tuned to a run)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

ROOT = Path(__file__).resolve().parents[1]
PLOTS = {"panda_computed_torque.png", "ur5_computed_torque.png", "panda_rod_000.png",
         "panda_push_004.png", "cole_001.png", "hand_001.png"}
DT = 1e-3  # every demo's sample time (runtime/cli/__main__.py: the scenarios' default)
W = 10.0  # k_p = 100 = w^2, k_v = 20 = 2 w for every demo
NUMBER = r"([-+0-9.e]+)"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run([sys.executable, "-m", "hybridgen", "demo", "--out", str(out),
                           "--root", str(ROOT)], capture_output=True, text=True, check=False,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def figures(stdout: str, prefix: str, pattern: str) -> list[float]:
    line = next(ln for ln in stdout.splitlines() if ln.startswith(prefix))
    match = re.search(pattern.replace("#", NUMBER), line)
    assert match, (pattern, line)
    return [float(x) for x in match.groups()]


def test_demo_writes_every_plot(demo):
    out, stdout = demo
    assert {p.name for p in out.iterdir()} == PLOTS
    assert all((out / name).stat().st_size > 10_000 for name in PLOTS)


def _held_command(steps: int) -> float:
    """e(k dt)/e(0) of e'' = -(k_p e + k_v e')(sample) held over each sample, from rest:
    the exact discrete solution of the ideal decay under a zero-order hold."""
    A = np.array([[1 - W**2 * DT**2 / 2, DT - 2 * W * DT**2 / 2], [-(W**2) * DT, 1 - 2 * W * DT]])
    return float((np.linalg.matrix_power(A, steps) @ [1.0, 0.0])[0])


@pytest.mark.parametrize("name", ["cartesian3_peg", "ur5_sphere", "ur5_figure8"])
def test_cole_decays_are_the_sampled_laws(demo, name):
    """001's Theorems 1-2 with the command held over 1 ms: e_r(0.3 s)/e_r(0) is the exact
    discrete solution of e'' + k_v e' + k_p e = 0 under the hold (0.19803; the continuous
    prediction 0.1991 is printed next to it and differs by 1.1e-3, the hold's first-order
    effect), and e_f(0.3 s)/e_f(dt) is the explicit integrator's (1 - k_f dt)^299 = 0.22341
    (continuous e^{-k_f t} = 0.2242). Bound 1e-4: the print's 4 decimals (5e-5) plus 5e-5 for
    what the hold leaves of the reference's own variation (u_d''' dt^2)."""
    _, stdout = demo
    e_r, e_r_pred, e_f, e_f_pred = figures(
        stdout, f"{name}:", r"e_r\(0.3 s\)/e_r\(0\) = # \(predicted #\); "
                           r"e_f\(0.3 s\)/e_f\(0\) = # \(predicted #\)")
    k_f = 5.0
    assert e_r_pred == pytest.approx((1 + 3.0) * np.exp(-3.0), abs=5e-5)
    assert e_f_pred == pytest.approx(np.exp(-k_f * 0.299), abs=5e-5)
    assert abs(e_r - _held_command(300)) <= 1e-4
    assert abs(e_f - (1 - k_f * DT) ** 299) <= 1e-4
    identities = figures(stdout, f"{name}:", r"identities \(19\) #, \(23\) #")
    assert max(identities) <= 1e-9  # exact algebra on the plant's own dynamics


def _gravity_stiffness_along_reference(name: str) -> float:
    """max over the first 0.5 s of the demo's reference (runtime/scenarios/tracking.py:
    q_mid (+) 0.3 sin(t + i)) of ||M^-1 dg/dq||_2 (s^-2)."""
    from hybridgen.derive.task import load_task
    from hybridgen.runtime.scenarios.common import joint_range_middle

    model = load_task(ROOT / "tasks" / f"{name}.toml").robot.model
    data = model.createData()
    q_mid = joint_range_middle(model)
    worst = 0.0
    for t in np.linspace(0.0, 0.5, 26):
        q = pin.integrate(model, q_mid, 0.3 * np.sin(t + np.arange(model.nv)))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        K = np.linalg.solve(M, pin.computeGeneralizedGravityDerivatives(model, data, q))
        worst = max(worst, float(np.linalg.norm(K, 2)))
    return worst


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_computed_torque_decay_matches_the_prediction(demo, name):
    """|e|/|e0| at the two printed times against (1 + wt)e^{-wt}: the torque held over dt
    perturbs the decay by at most (dt/2)(0.38 w + 0.224 sqrt(n) K / w) (the derivation in
    tests/test_closed_loop.py, K = ||M^-1 dg/dq|| along the reference), factor 1.2 for the
    velocity products; the reference's feedforward, held too, adds the printed residual at
    1.5 s (over e0 = 0.1 rad); 1e-3 for the print's three digits on each side."""
    _, stdout = demo
    t1, m1, p1, t2, m2, p2, residual = figures(
        stdout, f"{name}:", r"at # s = # \(predicted #\), \|e\|/\|e0\| at # s = # "
                            r"\(predicted #\); residual # rad")
    n = 7 if name == "panda" else 6
    K = _gravity_stiffness_along_reference(name)
    bound = 1.2 * DT / 2 * (0.38 * W + 0.224 * np.sqrt(n) * K / W) + residual / 0.1 + 1e-3
    for measured, predicted in ((m1, p1), (m2, p2)):
        assert abs(measured - predicted) <= bound, (measured, predicted, bound)
    assert (t1, t2) == (0.2, 0.4)


def test_contact_demos_keep_the_papers_identities(demo):
    """000's (24)-(25) on the rod and 004's (14)-(15) on the plate hold at every sample to
    1e-9 (exact algebra, conditioned by Lambda; as tests/test_closed_loop.py); the reciprocal
    projection removes the raw power (projected / raw < 1e-5)."""
    _, stdout = demo
    for case in ("fixed faces", "moving fixture", "second face withdrawn at 1 s"):
        r24, r25 = figures(stdout, f"panda_rod ({case})", r"residuals \(24\) #, \(25\) #")
        assert max(r24, r25) <= 1e-9, case
        projected, raw = figures(stdout, f"panda_rod ({case})",
                                 r"projected power\| # W \(raw # W\)")
        assert projected < 1e-5 * raw, case
    for case in ("light soft plate", "heavy stiff shaken plate"):
        r14, r15 = figures(stdout, f"panda_push ({case})", r"residuals \(14\) #, \(15\) #")
        assert max(r14, r15) <= 1e-9, case


def test_hand_keeps_its_friction_margin(demo):
    """hand_control enforces the 0.2 N friction margin: the printed minimum is at least the
    target (0.0005 for the print's three decimals)."""
    _, stdout = demo
    (margin,) = figures(stdout, "hand_pen:", r"friction margin min # N")
    assert margin >= 0.2 - 5e-4
