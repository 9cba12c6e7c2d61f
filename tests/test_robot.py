"""hybridgen.derive.robot against Pinocchio on seeded random states of several robots.

Each quantity is evaluated with CasADi's own evaluator (``Function.map`` over the states) and
compared with Pinocchio, relative error (Frobenius) below 1e-10 on every state; identities of
exact algebra (M_dot = C + C^T against Pinocchio's analytical derivatives) to 1e-12.
"""

from __future__ import annotations

import casadi as cs
import numpy as np
import pytest

from hybridgen.derive import robot as R

from conftest import record_error
from reference import (
    frame_jacobian,
    integrate,
    pinocchio_reference,
    random_states,
    rel_err,
)

N_STATES = 500
TOL = 1e-10
ROBOTS = ["panda", "ur5", "double_pendulum", "double_pendulum_continuous", "finger_edu",
          "cartesian3", "random_tree", "urdf_chain"]


def evaluate(fn: cs.Function, *stacked: np.ndarray) -> list[np.ndarray]:
    """fn on K stacked inputs -> one (K, rows, cols) array per output (CasADi evaluator)."""
    K = stacked[0].shape[0]
    outs = fn.map(K)(*[x.T for x in stacked])
    outs = outs if isinstance(outs, tuple) else (outs,)
    result = []
    for k, out in enumerate(outs):
        rows, cols = fn.size_out(k)
        arr = np.asarray(out).reshape(rows, K, cols)  # [X_0 X_1 ...] side by side
        result.append(np.moveaxis(arr, 1, 0))
    return result


@pytest.fixture(scope="module")
def states(robots):
    return {name: random_states(robots[name], N_STATES, seed=2024) for name in ROBOTS}


@pytest.fixture(scope="module")
def references(robots, states):
    return {name: [pinocchio_reference(robots[name], *(x[k] for x in states[name]))
                   for k in range(N_STATES)] for name in ROBOTS}


def check(robot: str, quantity: str, ours: np.ndarray, refs: list[np.ndarray],
          tol: float = TOL) -> None:
    errors = [rel_err(np.squeeze(o), np.squeeze(r)) for o, r in zip(ours, refs, strict=True)]
    worst = max(errors)
    record_error(robot, quantity, worst, len(errors))
    assert worst < tol, f"{robot} {quantity}: worst relative error {worst:.2e} (state " \
                        f"{int(np.argmax(errors))})"


@pytest.mark.parametrize("name", ROBOTS)
def test_dynamics_matches_pinocchio(name, robots, states, references):
    Q, V, _ = states[name]
    fn = R.build_dynamics(robots[name]).fn
    out = dict(zip(fn.name_out(), evaluate(fn, Q, V), strict=True))
    for key in ("M", "h", "g", "oMf", "J", "J_dot_q_dot"):
        check(name, key, out[key], [r[key] for r in references[name]])


@pytest.mark.parametrize("name", ROBOTS)
def test_rnea_matches_pinocchio(name, robots, states, references):
    (tau,) = evaluate(R.build_inverse_dynamics(robots[name]).fn, *states[name])
    check(name, "tau (rnea)", tau, [r["tau"] for r in references[name]])


@pytest.mark.parametrize("name", ROBOTS)
def test_regressor_matches_pinocchio(name, robots, states, references):
    (Y,) = evaluate(R.build_regressor(robots[name]).fn, *states[name])
    check(name, "Y (regressor)", Y, [r["Y"] for r in references[name]])


@pytest.mark.parametrize("name", ROBOTS)
def test_regressor_times_parameters_is_rnea_with_random_parameters(name, robots, states):
    """tau = Y pi + armature q_ddot for random parameters: RNEA with those inertias (Pinocchio)."""
    import pinocchio as pin

    robot = robots[name]
    model = robot.model.copy()
    pin.seed(5)
    for i in range(1, model.njoints):
        model.inertias[i] = pin.Inertia.Random()
    pi = np.concatenate([model.inertias[i].toDynamicParameters()
                         for i in range(1, model.njoints)])
    Q, V, A = (x[:50] for x in states[name])
    (Y,) = evaluate(R.build_regressor(robot).fn, Q, V, A)
    data = model.createData()
    ours = [Y[k] @ pi + model.armature * A[k] for k in range(len(Q))]
    refs = [pin.rnea(model, data, Q[k], V[k], A[k]) for k in range(len(Q))]
    check(name, "Y pi (random params)", np.array(ours), refs)


@pytest.mark.parametrize("name", ROBOTS)
def test_jdot_qd_matches_finite_difference_of_J(name, robots, states):
    """J'q_dot = d/dt J(q(t)) q_dot, by a central difference of Pinocchio's J along q_dot (a
    second reference next to getFrameJacobianTimeVariation in test_dynamics_matches_pinocchio):
    1e-7 relative, the step 1e-6 leaving truncation ~1e-12 and roundoff ~1e-10 relative."""
    robot = robots[name]
    Q, V, _ = (x[:100] for x in states[name])
    fn = R.build_dynamics(robot).fn
    jdot = evaluate(fn, Q, V)[fn.name_out().index("J_dot_q_dot")]
    eps = 1e-6
    refs = []
    for q, v in zip(Q, V, strict=True):
        Jp = frame_jacobian(robot, integrate(robot, q, eps * v))
        Jm = frame_jacobian(robot, integrate(robot, q, -eps * v))
        refs.append((Jp - Jm) / (2 * eps) @ v)
    check(name, "J_dot_q_dot (finite diff.)", jdot, refs, tol=1e-7)


def exact_mass_matrix_derivative(robot, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """M_dot = dM/dq [v] from Pinocchio's analytical RNEA derivatives (no finite difference):
    RNEA(q, 0, e_i) = M(q) e_i + g(q), so column i of M_dot is (dtau/dq(q, 0, e_i) - dg/dq) v,
    with derivatives along the tangent space (continuous joints included). Armature is
    constant and drops out."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    dg = pin.computeGeneralizedGravityDerivatives(model, data, q).copy()
    zero = np.zeros(model.nv)
    columns = []
    for i in range(model.nv):
        dtau_dq, _, _ = pin.computeRNEADerivatives(model, data, q, zero, np.eye(model.nv)[i])
        columns.append((dtau_dq - dg) @ v)
    return np.array(columns).T


N_MDOT = 100


@pytest.mark.parametrize("name", ROBOTS)
def test_coriolis_satisfies_mdot_identities_against_exact_pinocchio_mdot(name, robots, states,
                                                                        references):
    """C q_dot = Pinocchio's C q_dot (1e-10, as every quantity here); with M_dot exact from
    Pinocchio's RNEA derivatives: the derived M_dot = M_dot, M_dot = C + C^T and M_dot - 2C
    skew-symmetric (assert_mdot_identities: 1e-12 relative, exact algebra on both sides)."""
    robot = robots[name]
    Q, V, _ = states[name]
    C, M_dot = evaluate(R.build_coriolis(robot).fn, Q, V)
    check(name, "C q_dot", np.einsum("kij,kj->ki", C, V), [r["Cqd"] for r in references[name]])
    exact = [exact_mass_matrix_derivative(robot, Q[k], V[k]) for k in range(N_MDOT)]
    assert_mdot_identities(name, C[:N_MDOT], M_dot[:N_MDOT], exact)


def assert_mdot_identities(name: str, C: np.ndarray, M_dot: np.ndarray,
                           exact: list[np.ndarray]) -> None:
    """M_dot (derived) = M_dot (exact), C + C^T = M_dot, (M_dot - 2C) + (M_dot - 2C)^T = 0,
    each error over ||M_dot|| + 2 ||C||, the size of the terms summed (M_dot alone can be
    small by cancellation: the double pendulum's is proportional to sin q2), below 1e-12."""
    worst = {"M_dot (exact, RNEA derivs)": 0.0, "C + C^T = M_dot": 0.0, "M_dot-2C skew": 0.0}
    for Ck, Mk, Ek in zip(C, M_dot, exact, strict=True):
        scale = float(np.linalg.norm(Ek)) + 2 * float(np.linalg.norm(Ck))
        if scale == 0.0:  # a Cartesian robot: M constant, C = 0
            assert not Mk.any() and not Ck.any()
            continue
        S = Ek - 2 * Ck
        for key, gap in (("M_dot (exact, RNEA derivs)", Mk - Ek),
                         ("C + C^T = M_dot", Ck + Ck.T - Ek), ("M_dot-2C skew", S + S.T)):
            worst[key] = max(worst[key], float(np.linalg.norm(gap)) / scale)
    for key, err in worst.items():
        record_error(name, key, err, len(exact))
    assert max(worst.values()) < 1e-12, worst


@pytest.mark.parametrize("name", ["panda", "ur5", "double_pendulum"])
def test_generated_coriolis_satisfies_mdot_identities(name):
    """The same identities on the generated C (generated/<name>, coriolis), 1e-12 relative."""
    from pathlib import Path

    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load

    root = Path(__file__).resolve().parents[1]
    robot = load_task(root / "tasks" / f"{name}.toml").robot
    Q, V, _ = random_states(robot, 50, seed=17)
    out = load(root / "generated" / name)["coriolis"].batch(q=Q, q_dot=V)
    exact = [exact_mass_matrix_derivative(robot, q, v) for q, v in zip(Q, V, strict=True)]
    assert_mdot_identities(f"{name} (C)", out["C"], out["M_dot"], exact)


def pinocchio_pose_rates(robot, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X_dot, J_A) from Pinocchio alone: the frame's LOCAL_WORLD_ALIGNED velocity (v, omega)
    and omega = E(gamma) gamma_dot with E = pin.rpy.computeRpyJacobian(gamma, WORLD), gamma =
    pin.rpy.matrixToRpy(R); J_A = blockdiag(1, E^-1) J."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    fid = robot.frame_id
    twist = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    E_inv = pin.rpy.computeRpyJacobianInverse(pin.rpy.matrixToRpy(data.oMf[fid].rotation),
                                             pin.WORLD)
    J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
    J_A = np.vstack([J[:3], E_inv @ J[3:]])
    return np.concatenate([twist.linear, E_inv @ twist.angular]), J_A


@pytest.mark.parametrize("name", ["panda", "ur5", "finger_edu", "random_tree", "urdf_chain"])
def test_euler_pose_matches_pinocchio_rpy(name, robots, states, references):
    """X, E against pin.rpy (1e-10); J_A and X_dot = J_A q_dot against Pinocchio's frame
    velocity mapped by pin.rpy.computeRpyJacobianInverse, relative 1e-10 scaled by 1/cos(p)
    (E^-1 has condition ~ 1/cos p near gimbal lock)."""
    robot = robots[name]
    Q, V, _ = states[name]
    X, P, J_A = evaluate(R.build_euler_pose(robot).fn, Q)
    refs = references[name]
    check(name, "X (pose, rpy)", X, [r["X"] for r in refs])
    check(name, "P (rpy rates)", P[:, 3:, 3:], [r["E"] for r in refs])
    assert np.array_equal(P[:, :3, :3], np.broadcast_to(np.eye(3), (len(Q), 3, 3)))
    assert not P[:, :3, 3:].any() and not P[:, 3:, :3].any()
    worst_rate, worst_ja = 0.0, 0.0
    for k in range(len(Q)):
        rate, ja = pinocchio_pose_rates(robot, Q[k], V[k])
        scale = abs(np.cos(refs[k]["X"][4]))
        worst_rate = max(worst_rate, rel_err(J_A[k] @ V[k], rate) * scale)
        worst_ja = max(worst_ja, rel_err(J_A[k], ja) * scale)
    record_error(name, "J_A q_dot (pin frame vel)", worst_rate, len(Q))
    record_error(name, "J_A (pin rpy)", worst_ja, len(Q))
    assert worst_rate < 1e-10 and worst_ja < 1e-10, (worst_rate, worst_ja)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_generated_euler_pose_matches_pinocchio_rpy(name):
    """The generated C (generated/<name>, euler_pose): X against pin.rpy.matrixToRpy of
    Pinocchio's frame placement, P's angular block against computeRpyJacobian(WORLD), J_A q_dot
    against the frame velocity mapped by computeRpyJacobianInverse (1e-10 relative, J_A scaled
    by cos p as in test_euler_pose_matches_pinocchio_rpy)."""
    from pathlib import Path

    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load

    root = Path(__file__).resolve().parents[1]
    robot = load_task(root / "tasks" / f"{name}.toml").robot
    Q, V, _ = random_states(robot, 100, seed=23)
    out = load(root / "generated" / name)["euler_pose"].batch(q=Q)
    worst = 0.0
    for k in range(len(Q)):
        ref = pinocchio_reference(robot, Q[k], V[k], 0 * V[k])
        rate, ja = pinocchio_pose_rates(robot, Q[k], V[k])
        scale = abs(np.cos(ref["X"][4]))
        worst = max(worst, rel_err(out["X"][k], ref["X"]), rel_err(out["P"][k][3:, 3:], ref["E"]),
                    rel_err(out["J_A"][k] @ V[k], rate) * scale, rel_err(out["J_A"][k], ja) * scale)
    record_error(f"{name} (C)", "euler_pose (pin rpy)", worst, len(Q))
    assert worst < 1e-10, worst


def test_mass_matrix_is_symmetric_positive_definite(robots, states):
    for name in ROBOTS:
        Q, V, _ = states[name]
        M = evaluate(R.build_dynamics(robots[name]).fn, Q, V)[0]
        assert np.allclose(M, np.swapaxes(M, 1, 2), rtol=0, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 0


def special_configurations(robot) -> np.ndarray:
    """Zero, quarter-turn and near-singular configurations (aligned axes, stretched arms,
    wrist singularities), in Pinocchio's layout."""
    rows = []
    for values in ([0.0], [np.pi / 2], [-np.pi / 2], [np.pi], [1e-9], [np.pi / 2 - 1e-9]):
        q = np.zeros(robot.nq)
        for joint in robot.joints:
            angle = values[0]
            if joint.kind == "continuous":
                q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
            else:
                q[joint.idx_q] = angle
        rows.append(q)
    return np.array(rows)


@pytest.mark.parametrize("name", ROBOTS)
def test_dynamics_at_special_configurations(name, robots):
    robot = robots[name]
    Q = special_configurations(robot)
    V = np.random.default_rng(3).standard_normal((len(Q), robot.nv))
    fn = R.build_dynamics(robot).fn
    out = dict(zip(fn.name_out(), evaluate(fn, Q, V), strict=True))
    refs = [pinocchio_reference(robot, q, v, 0 * v) for q, v in zip(Q, V, strict=True)]
    for key in ("M", "h", "g", "oMf", "J", "J_dot_q_dot"):
        check(name, f"{key} (special q)", out[key], [r[key] for r in refs])


@pytest.mark.parametrize("name", ["double_pendulum", "cartesian3", "finger_edu"])
def test_dynamics_matches_lagrange_equations_in_sympy(name, robots, states):
    """A third, independent reference (tests/lagrangian.py): Lagrange's equations in sympy."""
    from lagrangian import lagrangian_model

    robot = robots[name]
    M_fn, h_fn, g_fn = lagrangian_model(robot)
    Q, V, _ = (x[:50] for x in states[name])
    fn = R.build_dynamics(robot).fn
    out = dict(zip(fn.name_out(), evaluate(fn, Q, V), strict=True))
    for key, ref_fn in (("M", M_fn), ("h", h_fn), ("g", g_fn)):
        refs = [np.asarray(ref_fn(list(q), list(v)), dtype=float) for q, v in zip(Q, V,
                                                                                  strict=True)]
        check(name, f"{key} (sympy Lagrange)", out[key], refs)
