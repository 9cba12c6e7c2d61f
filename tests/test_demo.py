"""`make demo` end to end: every demonstration runs on the generated code, writes its plot, and
the figures it prints agree with the decay each scheme predicts, to bounds derived here from
the 1 kHz zero-order hold (not tuned to a run); every plot explains itself (the paper, units,
legends), checked on its matplotlib Figure."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

ROOT = Path(__file__).resolve().parents[1]
PLOTS = {"panda_computed_torque.png", "ur5_computed_torque.png", "panda_rod_000.png",
         "panda_push_004.png", "panda_wrist_push_004.png", "cole_001.png", "hand_001.png",
         "crank_003.png", "plate_003.png", "plane_003.png", "tracking_002.png",
         "regulation_002.png", "adaptive_002.png", "gains_002.png", "contact_loss_002.png",
         "dual_arm_fig6_000.png", "dual_arm_fig7_000.png", "dual_arm_fig7_collisions_000.png",
         "dual_arm_fig8_000.png"}
if importlib.util.find_spec("mujoco") is not None:  # the dev extra: the MuJoCo scenes' plots
    PLOTS |= {f"mujoco_table_{k}_000.png" for k in range(7)} | {
        "mujoco_rod_000.png", "mujoco_push_004.png", "mujoco_sphere_001.png",
        "mujoco_figure8_001.png", "mujoco_parallel_circle_002.png",
        "mujoco_parallel_set_point_002.png", "mujoco_crank_003.png",
        "mujoco_spring_plate_003.png", "mujoco_hand_001.png"}
DT = 1e-3  # every demo's sample time (runtime/cli/__main__.py: the scenarios' default)
W = 10.0  # k_p = 100 = w^2, k_v = 20 = 2 w for every demo
NUMBER = r"([-+0-9.e]+)"


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """`hybridgen demo --out OUT --root ROOT` in this process: the folder, what it printed and
    the Figure of every plot it wrote (plots.recorded_figures), by file name."""
    from hybridgen.__main__ import main
    from hybridgen.runtime.scenarios.plots import recorded_figures

    out = tmp_path_factory.mktemp("demo")
    stdout = io.StringIO()
    with recorded_figures() as figs, contextlib.redirect_stdout(stdout):
        status = main(["demo", "--out", str(out), "--root", str(ROOT)])
    assert status == 0, stdout.getvalue()
    return out, stdout.getvalue(), {path.name: fig for path, fig in figs.items()}


@pytest.fixture(scope="module")
def demo(demo_run):
    out, stdout, _ = demo_run
    return out, stdout


def figures(stdout: str, prefix: str, pattern: str) -> list[float]:
    line = next(ln for ln in stdout.splitlines() if ln.startswith(prefix))
    match = re.search(pattern.replace("#", NUMBER), line)
    assert match, (pattern, line)
    return [float(x) for x in match.groups()]


def test_demo_writes_every_plot(demo):
    out, stdout = demo
    assert {p.name for p in out.iterdir()} == PLOTS
    assert all((out / name).stat().st_size > 10_000 for name in PLOTS)


# How a figure cites its paper (docs/references.md): "paper 000 (Featherstone, ... 1999)".
CITATION = re.compile(r"paper 00[0-4] \([A-Z][^()]* (19|20)\d\d\)")
UNIT = re.compile(r"\[[^\]]+\]")


def _host(ax, fig):
    """The axes ``ax`` is a twin of (same place, shared x), or ``ax`` itself."""
    for other in fig.axes:
        if other is not ax and other.get_position().bounds == ax.get_position().bounds:
            return other if other.get_title() or other.get_legend() else ax
    return ax


def _problems(name: str, fig) -> list[str]:
    """What a reader of ``fig`` would miss: the suptitle naming the paper (author, year) and
    a claim, x and y labels with a unit in brackets, a legend where there are several lines
    (on a twin axes: its host's legend, which lists both), the legend naming every line."""
    problems = []
    title = fig.get_suptitle()
    computed_torque = name.endswith("_computed_torque.png")
    if not (CITATION.search(title) or (computed_torque and "no paper" in title)):
        problems.append(f"suptitle {title!r} names no paper (author year)")
    if len(title.split(":", 1)[-1].split()) < 4:
        problems.append(f"suptitle {title!r} states no claim")
    insets = [child for parent in fig.axes for child in parent.child_axes]
    for ax in fig.axes + insets:
        host = _host(ax, fig)
        where = f"axes {ax.get_title()!r}" if ax.get_title() else f"axes in {host.get_title()!r}"
        twin, inset = host is not ax, ax in insets
        if not (ax.get_title() or twin or inset):
            problems.append(f"{where}: no title")
        if not (UNIT.search(ax.get_ylabel())):
            problems.append(f"{where}: y label {ax.get_ylabel()!r} has no [unit]")
        shared_x = any(UNIT.search(other.get_xlabel())
                       for other in ax.get_shared_x_axes().get_siblings(ax))
        if not (UNIT.search(ax.get_xlabel()) or shared_x):
            problems.append(f"{where}: x label {ax.get_xlabel()!r} has no [unit]")
        lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]
        legend = host.get_legend()
        if len(lines) >= 2 and not inset:
            if legend is None:
                problems.append(f"{where}: {len(lines)} lines and no legend")
            elif len(legend.get_texts()) < 2:
                problems.append(f"{where}: {len(lines)} lines, one legend entry")
    return problems


def test_every_plot_explains_itself(demo_run):
    """Every Figure of the demo passes ``_problems`` (on the Figure objects, not pixels)."""
    _, _, figs = demo_run
    assert set(figs) == PLOTS
    problems = [f"{name}: {p}" for name, fig in sorted(figs.items()) for p in _problems(name, fig)]
    assert not problems, "\n".join(problems)


def test_the_figure_check_catches_an_unexplained_plot():
    """``_problems`` on a figure as the demo drew them before: no paper, no units, five joint
    curves without a legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot(np.arange(3), np.ones((3, 5)))
    ax.set_title("001 Example 1")
    ax.set_ylabel("e_r = u_d − u")
    problems = _problems("cole_001.png", fig)
    plt.close(fig)
    assert any("names no paper" in p for p in problems)
    assert any("y label" in p for p in problems) and any("x label" in p for p in problems)
    assert any("no legend" in p for p in problems)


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


def test_wrist_demo_keeps_14_15_and_the_controlled_force(demo):
    """004 Fig. 3(b): (14), (15) with the realised f^r at every sample to 1e-11, and the
    controlled force f2^c + (Phi22^r)^-1 a2^r within 1e-3 N of u_f after 0.6 s on both plates
    (tests/test_wrist.py measures the same runs)."""
    _, stdout = demo
    for case in ("light soft plate", "heavy stiff shaken plate"):
        prefix = f"004 Fig. 3b, panda_wrist_push ({case}"
        r14, r15 = figures(stdout, prefix, r"residuals \(14\) #, \(15\) #")
        assert max(r14, r15) <= 1e-11, case
        (gap,) = figures(stdout, prefix, r"u_f\| # N")
        assert gap < 1e-3, case


FLOAT = r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?"
# docs tables that quote the demo: page, run label -> printed line's prefix, the pattern of its
# figures (in the table's column order), which of them are round-off (checked to their decade).
QUOTED = {
    "000-general-contact-model.md": (
        {"fixed faces": "panda_rod (fixed faces)", "moving fixture": "panda_rod (moving fixture)"},
        r"residuals \(24\) #, \(25\) #; position error after 0.5 s # m; \|alpha - alpha_d\| # N; "
        r"\|projected power\| # W \(raw # W\)", {0, 1, 4}),
    "004-dynamic-contact-model.md": (
        {"light soft plate": "panda_push (light soft plate)",
         "heavy stiff shaken plate": "panda_push (heavy stiff shaken plate)"},
        r"residuals \(14\) #, \(15\) #; motion channel after 0.6 s #; \|alpha - 15 N\| # N",
        {0, 1}),
}


@pytest.mark.parametrize("page", sorted(QUOTED))
def test_docs_quote_the_demo(demo, page):
    """The docs' tables of the demo's runs are what the demo prints: what the plant measures
    (errors, raw power) to the quoted two digits (6 %), the round-off
    figures (residuals, projected power) to their decade (a factor 10: rounding varies with
    the machine and BLAS, the claim is its order)."""
    _, stdout = demo
    runs, pattern, round_off = QUOTED[page]
    doc = (ROOT / "docs" / page).read_text(encoding="utf-8")
    for label, prefix in runs.items():
        row = next(ln for ln in doc.splitlines() if ln.startswith(f"| {label}"))
        quoted = [float(x) for cell in row.strip("|").split("|")[1:]
                  for x in re.findall(FLOAT, cell)]
        printed = figures(stdout, prefix, pattern)
        assert len(quoted) == len(printed), (page, row)
        for k, (measured, doc_value) in enumerate(zip(printed, quoted, strict=True)):
            if k in round_off:
                assert 0.1 <= measured / doc_value <= 10.0, (page, label, k, row)
            else:
                assert measured == pytest.approx(doc_value, rel=0.06), (page, label, k, row)


def test_docs_001_quote_the_hand_demo(demo):
    """docs/001's hand table: |e_r| and |λ − 0.5 N| after 1 s (6 %), the smallest margin and
    the squeeze range as printed."""
    _, stdout = demo
    doc = (ROOT / "docs" / "001-constraint-surfaces.md").read_text(encoding="utf-8")
    e_r, lam, margin, s_min, s_max = figures(
        stdout, "hand_pen:", r"\|e_r\| after 1 s #; \|lambda - 0.5 N\| after 1 s # N; "
                             r"friction margin min # N \(target 0.2 N\), squeeze #-# N")

    def quoted(start: str) -> list[float]:
        row = next(ln for ln in doc.splitlines() if ln.startswith(f"| {start}"))
        return [float(x) for x in re.findall(FLOAT, row.split("|")[2])]

    assert quoted("max abs(e_r) after 1 s")[0] == pytest.approx(e_r, rel=0.06)
    assert quoted("max abs(λ − 0.5 N) after 1 s")[0] == pytest.approx(lam, rel=0.06)
    assert quoted("smallest friction margin") == [margin, s_min, s_max]


def test_hand_keeps_its_friction_margin(demo):
    """hand_control enforces the 0.2 N friction margin: the printed minimum is at least the
    target (0.0005 for the print's three decimals)."""
    _, stdout = demo
    (margin,) = figures(stdout, "hand_pen:", r"friction margin min # N")
    assert margin >= 0.2 - 5e-4


# --- paper 003 (De Luca-Manes): runtime/scenarios/dynamic_environment.py -----------------------

K_F = 0.5  # Gains(): every 003 force gain


def _zoh_quintic_ratio(steps: int, e0: float = -0.05) -> float:
    """e_D(steps dt)/e_D(0) of the crank's motion_control: the ZOH PD (``_held_command``'s
    matrix) from (e0, 0) forced by the Taylor remainders over each tick of the quintic
    θ_des = 1.5 (10 x^3 - 15 x^4 + 6 x^5), x = t / 2 s, that the held feedforward misses."""
    A = np.array([[1 - W**2 * DT**2 / 2, DT - 2 * W * DT**2 / 2], [-(W**2) * DT, 1 - 2 * W * DT]])

    def quintic(t: float) -> tuple[float, float, float]:
        x = t / 2.0
        return (1.5 * (10 * x**3 - 15 * x**4 + 6 * x**5),
                1.5 * (30 * x**2 - 60 * x**3 + 30 * x**4) / 2.0,
                1.5 * (60 * x - 180 * x**2 + 120 * x**3) / 4.0)

    e = np.array([e0, 0.0])
    for k in range(steps):
        (p, v, a), (p1, v1, _) = quintic(k * DT), quintic((k + 1) * DT)
        e = A @ e + [p1 - p - DT * v - DT**2 / 2 * a, v1 - v - DT * a]
    return float(e[0] / e0)


def test_crank_003_motion_control_decays_as_the_sampled_pd(demo):
    """motion_control on the crank: the printed predictions are the exact ZOH solutions of
    ë + K_V ė + K_P e = 0 (e_D forced by the quintic's remainder over each tick, computed
    here; e_K from rest), the continuous one is (1 + 3) e^-3 (0.6 % away: the hold is not
    negligible at this precision), and the measured ratios at 0.3 s are within 5 % of the ZOH
    predictions. 1e-5: the print's five decimals."""
    _, stdout = demo
    e_D, p_D, continuous, e_K, p_K, late = figures(
        stdout, "ur5_crank (motion_control)",
        r"e_D\(0.3 s\)/e_D\(0\) = # \(predicted #, ZOH; continuous #\); "
        r"e_K\(0.3 s\)/e_K\(0\) = # \(predicted #\); \|e_D\| after 1 s # rad")
    assert p_D == pytest.approx(_zoh_quintic_ratio(300), abs=1e-5)
    assert p_K == pytest.approx(_held_command(300), abs=1e-5)
    assert continuous == pytest.approx(4 * np.exp(-3.0), abs=1e-5)
    assert abs(e_D - p_D) <= 0.05 * p_D and abs(e_K - p_K) <= 0.05 * p_K
    assert late < 0.05 * 0.05  # tracking after 1 s: under 5 % of the 0.05 rad start
    (not_converged,) = figures(stdout, "ur5_crank (motion_control)", r"not converged # ticks")
    assert not_converged == 0


def test_crank_003_force_control_leaves_the_crank_its_own_dynamics(demo):
    """force_control on the crank: λ_A = λ_A,ref at every tick (21, exact algebra: 1e-9), and
    θ against I_c θ̈ + b_c θ̇ = λ_A,ref held: the held torque lets λ_A drift at the printed
    rate within each tick (mean (dt/2) rate), and the crank's l1 gain from force to angle over
    2 s is at most 2 s / b_c, so |θ − θ_own| ≤ 1.1 (2 s / b_c)(dt / 2) rate (10 % for the
    drift's curvature) and ≤ 5 % of the travel; with the drift added, under 1 % of that."""
    _, stdout = demo
    held, travel, drift, rate, lam = figures(
        stdout, "ur5_crank (force_control)",
        r"own dynamics\| # rad over # rad travelled \(lambda_A_ref held\), # rad with the "
        r"hold's drift \(held rate max # N m/s\); \|lambda_A - lambda_A_ref\| # N m")
    b_c = 0.2  # tasks/ur5_crank.toml
    bound = 1.1 * 2.0 / b_c * DT / 2 * rate
    assert travel > 1.0
    assert held <= bound and held <= 0.05 * travel
    assert drift <= 0.01 * bound
    assert lam <= 1e-9


@pytest.mark.parametrize("name, e_first", [("ur5_spring_plate", -2.0),
                                           ("panda_rigid_plane", 2.0)])
def test_003_force_errors_follow_the_derived_sampled_laws(demo, name, e_first):
    """force_control pressing 10 N from a 6 N start: with the wrench one tick late
    e[k] = −K_F e[k−1] (ratio −0.5; the law's algebra holds to ~1e-9 |λ| and the ratio is
    taken while |e| ≥ 2e-3 N: 5e-6, plus the print's 5e-7), e(0) = −K_F (λ_des − λ_start)
    (plate: λ_A = 10 − 6 N, e(0) = −2 N; plane: λ_R = −10 − (−6) N, e(0) = 2 N), after 20
    ticks |e| = 2 (1/2)^20 N; with the same-tick wrench (1 + K_F) e = 0: |e| ≤ 1e-9 |λ| from
    the first tick. e_K (the 0.02 rad turn, from rest) at 0.3 s within 5 % of the ZOH PD."""
    _, stdout = demo
    ratio, predicted, _, e0, e0_pred, after20, same, e_K, e_K_pred = figures(
        stdout, f"{name} (force_control)",
        r"e\[k\]/e\[k-1\] = # \(predicted #; spread # over \d+ ticks\); e\(0\) = # N "
        r"\(predicted # N\); \|e\| after 20 ticks # N; same-tick \|e\| from the first tick "
        r"# N \(predicted 0\); e_K\(0.3 s\)/e_K\(0\) = # \(predicted #\)")
    assert predicted == -K_F
    assert abs(ratio + K_F) <= 5e-6 + 5e-7
    assert e0_pred == e_first and abs(e0 - e_first) <= 1e-6
    assert after20 <= 2 * 0.5**20 * (1 + 1e-3) + 1e-8
    assert same <= 1e-9 * 10.0
    assert e_K_pred == pytest.approx(_held_command(300), abs=1e-5)
    assert abs(e_K - e_K_pred) <= 0.05 * e_K_pred


def test_003_the_plate_moves_by_its_own_dynamics(demo):
    """The plate against m_p ẅ + b_p ẇ + k_p w = λ_A,ref held: off by at most ||h||_1 (dt/2)
    (printed drift rate), h the plate's impulse response (10 % margin), and ≤ 5 % of the
    travel; with the drift added, under 5 % of that bound."""
    _, stdout = demo
    held, travel, drift, rate = figures(
        stdout, "ur5_spring_plate (own dynamics)",
        r"own dynamics\| # m over # m travelled \(lambda_A_ref held\), # m with the hold's "
        r"drift \(held rate max # N/s\)")
    m, b, k = 2.0, 40.0, 2000.0  # tasks/ur5_spring_plate.toml
    wn, zeta = np.sqrt(k / m), b / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 3.0, 300001)
    h_l1 = np.trapezoid(np.abs(np.exp(-zeta * wn * t) * np.sin(wd * t) / (m * wd)), t)
    bound = 1.1 * h_l1 * DT / 2 * rate
    assert held <= bound and held <= 0.05 * travel
    assert drift <= 0.05 * bound


def test_003_off_model_measurements_do_not_reach_the_control(demo):
    """A twist W-orthogonal to span T and a wrench W⁻¹-orthogonal to span Y added to the
    measurements: the residual outputs show them (at rest at t = 0 the measured twist is all
    off-model: residual_v = 1 exactly; residual_F between 0 and 1), without them the residuals
    are rounding, and the torques and the motion do not change (rounding); τ is the same for
    three metrics W on model measurements (W plays no role)."""
    _, stdout = demo
    rv, rv_clean, rF, rF_clean, dtau, ds, w_ind = figures(
        stdout, "ur5_spring_plate (off-model measurements)",
        r"residual_v max # \(clean #\), residual_F max # \(clean #\); \|dtau\|/\|tau\| #, "
        r"\|ds\| #; W-independence #")
    assert rv == pytest.approx(1.0, abs=5e-4)
    assert 1e-3 < rF < 1.0
    assert max(rv_clean, rF_clean) <= 1e-9
    assert dtau <= 1e-9 and ds <= 1e-12 and w_ind <= 1e-9


def test_003_the_rigid_plane_law_is_000s_decoupled_control(demo):
    """d = 0: force_control's τ equals paper 000's decoupled_control of panda_plane on the same
    states (N = Y_R, T = T_K, Φ_e = 0, A = B = 1, ...) to 1e-9 relative."""
    _, stdout = demo
    (worst,) = figures(stdout, "panda_rigid_plane (000)", r"/ \|tau\| max #")
    assert worst <= 1e-9


def test_003_a_wrench_sampled_at_the_tick_leaves_the_drift(demo):
    """The sensor read at the tick under the previous torque: λ_m[k] = λ[k−1] + δ_k (δ_k the
    wrench's drift over the held tick), so e[k] = −K_F (e[k−1] − δ_k) and
    |e[k]/e[k−1] + K_F| = K_F |δ_k| / |e[k−1]| ≤ K_F δ / L_{k−1} with the lower bound
    L_0 = |e(0)| = K_F (10 − 6) N, L_k = K_F (L_{k−1} − δ) (δ: the printed largest drift;
    5e-5 for the print's four decimals); after 20 ticks |e| ≤ K_F / (1 − K_F) δ (the
    recursion's geometric series) plus what is left of the start, 2 (1/2)^20 N."""
    _, stdout = demo
    r1, r2, r3, drift, after20 = figures(
        stdout, "ur5_spring_plate (sensor sampled",
        r"e\[k\]/e\[k-1\] = #, #, # \(first ticks.*max # N; \|e\| after 20 ticks # N")
    lower = K_F * (10.0 - 6.0)
    for ratio in (r1, r2, r3):
        assert abs(ratio + K_F) <= K_F * drift * (1 + 1e-3) / lower + 5e-5
        lower = K_F * (lower - drift)
    assert after20 <= K_F / (1 - K_F) * drift * (1 + 1e-3) + 2 * 0.5**20


# --- paper 002 (Siciliano): runtime/scenarios/parallel.py -------------------------------------


def test_002_force_dominance_in_every_printed_run(demo):
    """Tracking and regulation: the force error after 4 s is under 0.1 N and the position
    along n is at (44) to |Delta f_n| / k (the force error is k times the normal position
    error: the figures agree to the print's three digits); the gain-region runs all verdict
    as predicted; every law brings the contact back after x_d is pulled off the plane."""
    _, stdout = demo
    lines = [ln for ln in stdout.splitlines() if ln.startswith("002 ")]
    for ln in lines:
        if ln.startswith(("002 tracking (", "002 regulation (", "002 normals (")):
            k = float(re.search(r"k = ([0-9e.+]+) N/m", ln).group(1)) if "k = " in ln else 1e4
            delta_f, normal = (float(x) for x in re.search(
                r"\|Delta f_n\| " + NUMBER + r" N, \|n\^T \(x - x_e\)\| " + NUMBER,
                ln).groups())
            assert delta_f <= 0.1, ln
            assert normal == pytest.approx(delta_f / k, rel=1e-2), ln
        if ln.startswith("002 gain region ("):
            predicted = "predicted stable" in ln
            assert ("measured converged" in ln) == predicted, ln
        if ln.startswith("002 contact loss ("):
            (t_back,) = figures(ln, "002 contact loss", r"back at # s")
            assert t_back < 6.0, ln
    assert sum(ln.startswith("002 gain region (") for ln in lines) == 12
