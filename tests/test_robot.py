"""hybridgen.derive.robot against Pinocchio on seeded random states of several robots.

Each quantity is evaluated with CasADi's own evaluator (``Function.map`` over the states) and
compared with Pinocchio, relative error (Frobenius) below 1e-10 on every state.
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
    mass_matrix,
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
    """J'q_dot = d/dt J(q(t)) q_dot, by a central difference of Pinocchio's J along q_dot."""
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


@pytest.mark.parametrize("name", ROBOTS)
def test_coriolis_christoffel_properties(name, robots, states, references):
    """C q_dot = Pinocchio's C q_dot; M_dot - 2C skew-symmetric with M_dot by a central
    difference of
    Pinocchio's M; M_dot = C + C^T."""
    robot = robots[name]
    Q, V, _ = states[name]
    C, M_dot = evaluate(R.build_coriolis(robot).fn, Q, V)
    check(name, "C q_dot", np.einsum("kij,kj->ki", C, V), [r["Cqd"] for r in references[name]])
    eps = 1e-6
    skew, mdot_fd = [], []
    for k in range(100):
        q, v = Q[k], V[k]
        Md = (mass_matrix(robot, integrate(robot, q, eps * v))
              - mass_matrix(robot, integrate(robot, q, -eps * v))) / (2 * eps)
        mdot_fd.append(Md)
        N = Md - 2 * C[k]
        skew.append(rel_err(N + N.T, 0 * N) / max(float(np.linalg.norm(N)), 1.0))
    check(name, "M_dot (finite diff.)", M_dot[:100], mdot_fd, tol=1e-7)
    worst = max(skew)
    record_error(name, "M_dot-2C skew", worst, len(skew))
    assert worst < 1e-7


@pytest.mark.parametrize("name", ["panda", "ur5", "finger_edu", "random_tree", "urdf_chain"])
def test_euler_pose_matches_pinocchio_rpy(name, robots, states, references):
    robot = robots[name]
    Q, V, _ = states[name]
    X, P, J_A = evaluate(R.build_euler_pose(robot).fn, Q)
    refs = references[name]
    check(name, "X (pose, rpy)", X, [r["X"] for r in refs])
    check(name, "P (rpy rates)", P[:, 3:, 3:], [r["E"] for r in refs])
    assert np.allclose(P[:, :3, :3], np.eye(3)) and not P[:, :3, 3:].any()
    # Xdot = J_A q_dot is the time derivative of X: central difference along q_dot.
    eps = 1e-6
    fd = []
    for q, v in zip(Q[:100], V[:100], strict=True):
        Xp = evaluate(R.build_euler_pose(robot).fn, integrate(robot, q, eps * v)[None])[0][0]
        Xm = evaluate(R.build_euler_pose(robot).fn, integrate(robot, q, -eps * v)[None])[0][0]
        fd.append((Xp - Xm) / (2 * eps))
    check(name, "J_A q_dot (finite diff.)", np.einsum("kij,kj->ki", J_A[:100], V[:100]), fd,
          tol=1e-6)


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
