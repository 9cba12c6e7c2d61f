"""Paper 000, Sec. 6: the dual-arm workcell (two SCARA arms holding a rod through hinges)."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as cs
import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.c_text import inline_min_max, void_unused_parameters
from hybridgen.runtime.scenarios.dual_arm import dual_arm_scenario, plot_powers
from hybridgen.runtime.scenarios.plots import recorded_figures
from hybridgen.runtime.simulation.dual_arm import (
    SIDES,
    RodSpec,
    Workcell,
    distribute,
    solve_13,
)
from hybridgen.runtime.simulation.integrator import State

ROBOTS = Path(__file__).resolve().parents[1] / "tasks" / "robots"


@pytest.mark.parametrize("side", SIDES)
def test_scara_urdf_dynamics_are_those_of_a_scara(side: str) -> None:
    """M SPD; g only on the quill (m_quill + m_wrist) g; the flange Jacobian has rank 4, no
    rotation about horizontal axes, and equals a finite difference of the flange pose."""
    model = pin.buildModelFromUrdf(str(ROBOTS / f"scara_{side}.urdf"))
    data = model.createData()
    assert (model.nq, model.nv) == (4, 4)
    assert [model.names[i] for i in range(1, 5)] == [
        f"scara_{side}_{j}" for j in ("shoulder", "elbow", "quill", "wrist")]
    frame = model.getFrameId(f"scara_{side}_flange")
    rng = np.random.default_rng(16)
    for _ in range(50):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        M = pin.crba(model, data, q)
        assert np.allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 5e-4  # the wrist's own inertia, kg m^2
        g = pin.computeGeneralizedGravity(model, data, q)
        assert np.allclose(g, [0.0, 0.0, (1.5 + 0.8) * 9.81, 0.0], atol=1e-12)
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        assert np.allclose(J[3:5], 0.0, atol=1e-14)
        if abs(np.sin(q[1])) > 0.05:  # away from the stretched-out and folded elbow
            assert np.linalg.matrix_rank(J, tol=1e-6) == 4
        pin.framesForwardKinematics(model, data, q)
        p0 = data.oMf[frame].translation.copy()
        for k in range(4):
            dq = np.zeros(4)
            dq[k] = 1e-7
            pin.framesForwardKinematics(model, data, q + dq)
            assert np.allclose((data.oMf[frame].translation - p0) / 1e-7, J[:3, k], atol=1e-6)
    # reach: both links stretched out, 0.425 + 0.375 m from the shoulder axis
    pin.framesForwardKinematics(model, data, np.zeros(4))
    base = np.array([0.0, 0.35 if side == "left" else -0.35])
    assert np.isclose(np.linalg.norm(data.oMf[frame].translation[:2] - base), 0.8)


def _seeded_states(cell: Workcell, count: int) -> list[State]:
    """Rod centres in a 10 cm box, velocities drawn in the null space of every constraint."""
    rng = np.random.default_rng(6)
    states = []
    for _ in range(count):
        x0 = cell.initial_state(tuple(np.array([0.5, 0.0, 0.0]) + rng.uniform(-0.05, 0.05, 3)))
        C = cell.constraint_rows(x0)
        _, S, Vt = np.linalg.svd(C)
        Z = Vt[int((S > 1e-9 * S[0]).sum()):].T
        states.append(State(x0.q, Z @ rng.normal(size=Z.shape[1])))
    return states


def test_combined_operational_space_model_matches_the_closed_chain() -> None:
    """(13) with Lambda_0 = Lambda_0l + Lambda_0r + Lambda_0o, mu_0 + p_0 likewise and f the
    arms' total force (from each arm's own URDF model) gives the rod's acceleration and the
    contact forces of the direct KKT solve of the closed chain (one Pinocchio tree, the right
    hinge welded to the rod); the distribution of f to the joints realises f with no squeeze."""
    cell = Workcell()
    rng = np.random.default_rng(13)
    for x in _seeded_states(cell, 20):
        osp = cell.operational_space(x)
        assert np.linalg.eigvalsh(osp.Lambda_0).min() > 1e-4
        for side in SIDES:  # the arms carry nothing along the structural direction N_b
            assert np.allclose(osp.Lambda[side] @ osp.N_b, 0.0, atol=1e-10)
            assert np.allclose(osp.N_b.T @ osp.G[side], 0.0, atol=1e-12)
        # the rate term of N_b is the same through either arm
        assert np.isclose(osp.N_b[:, 0] @ osp.c["left"], osp.N_b[:, 0] @ osp.c["right"],
                          rtol=1e-9, atol=1e-12)
        N_c = cell.contact_normals(x)
        rates = cell.contact_rates(x, osp)
        tau = rng.normal(scale=5.0, size=10)
        tau[[4, 9]] = 0.0
        direct = cell.solve(0.0, x, tau, stabilize=False)
        assert direct.loop_rank == 5
        theta_dot, alpha = solve_13(osp, osp.force(tau), N_c, rates)
        scale = np.abs(direct.theta_dot).max()
        assert np.abs(theta_dot - direct.theta_dot).max() < 1e-10 * scale
        assert np.allclose(alpha[:2], direct.alpha, rtol=1e-9, atol=1e-9)
        f = rng.normal(scale=10.0, size=6)
        tau_f = distribute(osp, f)
        assert tau_f[4] == tau_f[9] == 0.0
        f_l, f_r = osp.B["left"] @ tau_f[:4], osp.B["right"] @ tau_f[5:9]
        residual = f - f_l - f_r
        assert np.allclose(residual - osp.N_b[:, 0] * (osp.N_b[:, 0] @ residual), 0.0,
                           atol=1e-9)
        assert abs(osp.axis @ (f_l[:3] - f_r[:3])) < 1e-9
        expected, _ = solve_13(osp, f, N_c, rates)
        realised = cell.solve(0.0, x, tau_f, stabilize=False).theta_dot
        assert np.abs(realised - expected).max() < 1e-10 * np.abs(expected).max()
        squeezed = distribute(osp, f, squeeze=7.5)
        f_l, f_r = osp.B["left"] @ squeezed[:4], osp.B["right"] @ squeezed[5:9]
        assert np.isclose(osp.axis @ (f_l[:3] - f_r[:3]) / 2, 7.5)


def test_decoupled_law_on_the_workcell_and_the_power_monitor(tmp_path: Path) -> None:
    """Law (21) with the filters of (24)-(25) on the closed-chain plant: the contact forces are
    the commanded ones and the rod's relative acceleration is Omega_m theta'_u while both faces
    hold, the projected power theta^T Omega_f(Lambda_0o) f'_meas stays at the constraint
    drift's level, far below the total power (000 Fig. 6); when face 1 is withdrawn the
    projected power jumps past the monitor's 1e-3 W within one sample (Fig. 7). Both
    figures name the paper, label their axes with units and carry legends."""
    held = dual_arm_scenario(duration=0.3)
    assert np.abs(held["alpha"] - held["alpha_cmd"]).max() < 1e-8
    assert np.abs(held["alpha"] - 10.0).max() < 1e-3
    assert held["motion_residual"].max() < 1e-7
    assert held["constraint_rate"].max() < 1e-8
    total, projected = np.abs(held["power_total"]), np.abs(held["power_projected"])
    assert total.max() > 1e-4
    assert projected.max() < 1e-6 * total.max()
    lost = dual_arm_scenario(duration=0.3, release_time=0.15)
    before = lost["t"] < 0.15
    assert np.abs(lost["power_projected"][before]).max() < 1e-9
    trip = lost["t"][np.argmax(lost["tripped"] > 0)]
    assert 0.15 <= trip <= 0.15 + 2.5e-3
    assert np.abs(lost["power_projected"]).max() > 1e-3
    assert np.all(lost["alpha_cmd"][lost["t"] > trip] == 0.0)
    assert lost["separation"][-1] > 1e-4  # rod end 1 has moved through where its face was
    with recorded_figures() as figs:
        plot_powers(held, tmp_path / "fig6.png", 6, None)
        plot_powers(lost, tmp_path / "fig7.png", 7, 0.15)
    assert {p.name for p in figs} == {"fig6.png", "fig7.png"}
    for fig in figs.values():
        assert fig._suptitle.get_text().startswith("paper 000 (Featherstone")
        for ax in fig.axes:
            assert "[W]" in ax.get_ylabel() and ax.get_legend() is not None


def _symbolic_model():
    from hybridgen.derive.dual_arm import build_dual_arm_model
    from hybridgen.derive.models import load_urdf

    rod = RodSpec()
    robots = [load_urdf(ROBOTS / f"scara_{s}.urdf", f"scara_{s}_flange") for s in SIDES]
    return build_dual_arm_model(*robots, rod.mass, np.asarray(rod.inertia().inertia),
                                rod.grip, rod.hinge_drop)


def _reference_outputs(osp) -> list[np.ndarray]:
    return [osp.Lambda_0, osp.mu_p, osp.B["left"], osp.B["right"], osp.N_b[:, 0],
            np.array([osp.b_rate]), osp.theta]


def _inputs(x: State) -> list[np.ndarray]:
    q, v = x.q, x.v
    return [q[:4], v[:4], q[4:5], v[4:5], q[5:9], v[5:9], v[9:10]]


def test_symbolic_dual_arm_model_matches_pinocchio_and_compiles() -> None:
    """derive/dual_arm.py's CasADi function equals the Pinocchio reference (< 1e-12 relative,
    matrix max-norm) on seeded states; its C (CasADi's generator) compiles with -std=c99
    -pedantic -Wall -Wextra -Werror (after derive/c_text.py's passes, as make codegen does) and
    agrees with the evaluator to 1e-13."""
    fn = _symbolic_model()
    cell = Workcell()
    states = _seeded_states(cell, 20)
    for x in states:
        out = fn(*_inputs(x))
        for name, got, ref in zip(fn.name_out(), out, _reference_outputs(
                cell.operational_space(x)), strict=False):
            got = np.asarray(got).reshape(ref.shape)
            assert np.abs(got - ref).max() <= 1e-12 * max(np.abs(ref).max(), 1.0), name
        assert float(out[-1]) > 1e-3  # the Cholesky of G^T G, both arms away from singularity
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    with tempfile.TemporaryDirectory() as tmp:
        gen = cs.CodeGenerator("dual_arm_model.c", {"with_header": False, "verbose": False})
        gen.add(fn)
        source = Path(gen.generate(tmp + "/"))
        source.write_text(inline_min_max(void_unused_parameters(source.read_text(),
                                                                ["dual_arm_model"])))
        lib = Path(tmp) / "dual_arm_model.so"
        subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O1",
                        "-fPIC", "-shared", str(source), "-o", str(lib), "-lm"], check=True)
        compiled = cs.external("dual_arm_model", str(lib))
        for x in states[:5]:
            for a, b in zip(compiled(*_inputs(x)), fn(*_inputs(x)), strict=True):
                a, b = np.asarray(a), np.asarray(b)
                assert np.abs(a - b).max() <= 1e-13 * max(np.abs(b).max(), 1.0)


@pytest.mark.parametrize(("field", "value", "match"), [
    ("grip", 0.35, "RodSpec.grip"), ("mass", 0.0, "RodSpec.mass"),
    ("hinge_drop", -0.01, "RodSpec.hinge_drop"),
    ("normals", ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0)), "RodSpec.normals")])
def test_bad_rod_is_refused_naming_the_field(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RodSpec(**{field: value})  # type: ignore[arg-type]


def test_a_rod_out_of_reach_is_refused() -> None:
    with pytest.raises(ValueError, match="out of the left arm's reach"):
        Workcell().initial_state((1.2, 0.0, 0.0))
