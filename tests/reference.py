"""Independent references for the tests: Pinocchio numerics, robots built in code, random states.

Nothing here uses hybridgen's derivations; it only builds ``Robot`` objects for them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hybridgen.derive.models import Robot, build_robot, example_robot_urdf, load_urdf

PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
# A regular Panda configuration (away from singularities and limits) to sample around.
PANDA_READY = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """||a - b||_F / ||b||_F (Eigen's isApprox measure); the absolute error where b = 0."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    nb = float(np.linalg.norm(b))
    diff = float(np.linalg.norm(a - b))
    return diff / nb if nb > 0 else diff


def cartesian3() -> Robot:
    """3-DoF Cartesian (PPP) robot: prismatic x, y, z axes, a 1 kg end-effector block."""
    model = pin.Model()
    parent = 0
    placement = pin.SE3.Identity()
    for name, joint in (("x", pin.JointModelPX()), ("y", pin.JointModelPY()),
                        ("z", pin.JointModelPZ())):
        parent = model.addJoint(parent, joint, placement, f"joint_{name}")
        inertia = pin.Inertia(2.0 - 0.5 * parent, np.array([0.01, -0.02, 0.03]),
                              np.diag([0.02, 0.03, 0.04]))
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
        placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))
    model.addFrame(pin.Frame("tool", parent, 0, pin.SE3(np.eye(3), np.array([0, 0, 0.15])),
                             pin.FrameType.OP_FRAME))
    return build_robot(model, "tool", source_digest="cartesian3")


SUPPORTED_JOINTS = (
    lambda rng: pin.JointModelRX(),
    lambda rng: pin.JointModelRY(),
    lambda rng: pin.JointModelRZ(),
    lambda rng: pin.JointModelPX(),
    lambda rng: pin.JointModelPY(),
    lambda rng: pin.JointModelPZ(),
    lambda rng: pin.JointModelRUBX(),
    lambda rng: pin.JointModelRUBY(),
    lambda rng: pin.JointModelRUBZ(),
    lambda rng: pin.JointModelRevoluteUnaligned(*_unit(rng)),
    lambda rng: pin.JointModelPrismaticUnaligned(*_unit(rng)),
)


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def random_tree(n: int, seed: int, armature: bool = True) -> Robot:
    """A branched tree of ``n`` joints of every supported type, random placements and inertias,
    random armature; operational frame "tool" on the last joint. Joints are numbered depth
    first, as Pinocchio's algorithms require (its CRBA assumes contiguous subtrees)."""
    rng = np.random.default_rng(seed)
    pin.seed(seed)
    model = pin.Model()
    path = [0]  # root .. last added joint: attaching there keeps Pinocchio's depth-first order
    for i in range(n):
        parent = path[int(rng.integers(max(0, len(path) - 3), len(path)))]
        path = path[: path.index(parent) + 1]
        joint = SUPPORTED_JOINTS[i % len(SUPPORTED_JOINTS)](rng)
        jid = model.addJoint(parent, joint, pin.SE3.Random(), f"j{i}")
        model.appendBodyToJoint(jid, pin.Inertia.Random(), pin.SE3.Identity())
        path.append(jid)
    if armature:
        model.armature = rng.uniform(0.0, 0.5, model.nv)
    model.addFrame(pin.Frame("tool", model.njoints - 1, 0, pin.SE3.Random(),
                             pin.FrameType.OP_FRAME))
    return build_robot(model, "tool", source_digest=f"random_tree({n},{seed})")


URDF_CHAIN = """<?xml version="1.0"?>
<robot name="urdf_chain">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0.02 -0.03" rpy="0.1 0.2 0.3"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.03" iyz="0.003" izz="0.04"/>
    </inertial></link>
  <link name="l2"><inertial><origin xyz="0.0 0.1 0.05"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.009"/></inertial></link>
  <link name="l2b"><inertial><origin xyz="0.05 0 0"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.02 -0.03 0.2" rpy="-0.4 0 0.7"/><mass value="0.6"/>
    <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.005" iyz="0" izz="0.003"/></inertial></link>
  <link name="tip"/>
  <joint name="continuous_unaligned" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0.2 -0.1 0.4"/><axis xyz="0.6 0 0.8"/></joint>
  <joint name="revolute_unaligned" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0.1 0" rpy="0 0.5 0"/><axis xyz="0 0.8 -0.6"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="fixed_offset" type="fixed"><parent link="l2"/><child link="l2b"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 0.2 0.1"/></joint>
  <joint name="prismatic_unaligned" type="prismatic"><parent link="l2b"/><child link="l3"/>
    <origin xyz="0 0 0.2" rpy="0.1 0 0"/><axis xyz="0.48 0.6 0.64"/>
    <limit lower="-1" upper="1" effort="10" velocity="5"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.05 0.0 0.25" rpy="0.0 1.2 0.0"/></joint>
</robot>
"""


def urdf_chain() -> Robot:
    """Unaligned continuous, revolute and prismatic joints with fixed joints between them."""
    return build_robot(pin.buildModelFromXML(URDF_CHAIN), "tip", source_digest="urdf_chain")


def example_robots() -> dict[str, Robot]:
    """The robots every derived quantity is verified on."""
    return {
        "panda": load_urdf(example_robot_urdf("panda"), "panda_hand_tcp", PANDA_FINGERS),
        "ur5": load_urdf(example_robot_urdf("ur5"), "tool0"),
        "double_pendulum": load_urdf(example_robot_urdf("double_pendulum"), "link2"),
        "double_pendulum_continuous": load_urdf(
            example_robot_urdf("double_pendulum_continuous"), "link2"),
        "finger_edu": load_urdf(example_robot_urdf("finger_edu"), "finger_tip_link"),
        "cartesian3": cartesian3(),
        "random_tree": random_tree(11, seed=7),
        "urdf_chain": urdf_chain(),
    }


def random_configuration(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    """q in Pinocchio's layout: angles in [-pi, pi], prismatic in [-1, 1] m, (cos, sin)."""
    q = np.zeros(robot.nq)
    for joint in robot.joints:
        if joint.kind == "prismatic":
            q[joint.idx_q] = rng.uniform(-1.0, 1.0)
        else:
            angle = rng.uniform(-np.pi, np.pi)
            if joint.kind == "continuous":
                q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
            else:
                q[joint.idx_q] = angle
    return q


def random_states(robot: Robot, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n seeded random (q, q_dot, q_ddot), stacked along axis 0."""
    rng = np.random.default_rng(seed)
    Q = np.array([random_configuration(robot, rng) for _ in range(n)])
    V = rng.standard_normal((n, robot.nv))
    A = rng.standard_normal((n, robot.nv))
    return Q, V, A


def pinocchio_reference(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict:
    """Every quantity of hybridgen.derive.robot, computed by Pinocchio."""
    model = robot.model
    data = model.createData()
    fid = robot.frame_id
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    ref = {
        "M": M,
        "h": pin.nonLinearEffects(model, data, q, v),
        "g": pin.computeGeneralizedGravity(model, data, q),
        "tau": pin.rnea(model, data, q, v, a),
        "Y": pin.computeJointTorqueRegressor(model, data, q, v, a),
        "Cqd": pin.computeCoriolisMatrix(model, data, q, v) @ v,
    }
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    ref["oMf"] = data.oMf[fid].homogeneous
    ref["J"] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    pin.computeJointJacobiansTimeVariation(model, data, q, v)
    ref["J_dot_q_dot"] = pin.getFrameJacobianTimeVariation(model, data, fid,
                                                       pin.LOCAL_WORLD_ALIGNED) @ v
    rpy = pin.rpy.matrixToRpy(data.oMf[fid].rotation)
    ref["X"] = np.concatenate([data.oMf[fid].translation, rpy])
    ref["E"] = pin.rpy.computeRpyJacobian(rpy, pin.WORLD)
    return ref


def frame_jacobian(robot: Robot, q: np.ndarray) -> np.ndarray:
    model = robot.model
    data = model.createData()
    return pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)


def mass_matrix(robot: Robot, q: np.ndarray) -> np.ndarray:
    model = robot.model
    M = pin.crba(model, model.createData(), q)
    return np.triu(M) + np.triu(M, 1).T


def integrate(robot: Robot, q: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """q (+) dv on the configuration manifold (continuous joints stay on the circle)."""
    return pin.integrate(robot.model, q, dv)


# --- contact-model references (papers 000 and 004) ------------------------------------------


def random_spd(rng: np.random.Generator, n: int = 6, cond: float = 1e3) -> np.ndarray:
    """A symmetric positive definite n x n matrix with condition number ``cond``."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * np.geomspace(1.0, 1.0 / cond, n)) @ Q.T * rng.uniform(0.5, 5.0)


def random_spsd(rng: np.random.Generator, rank: int, n: int = 6) -> np.ndarray:
    """A symmetric positive semi-definite n x n matrix of the given rank (0..n)."""
    W = rng.standard_normal((n, rank))
    return W @ W.T


def null_space(X: np.ndarray) -> np.ndarray:
    """Orthonormal basis of null(X^T) by SVD (numpy's reference for reciprocal complements)."""
    _, _, Vt = np.linalg.svd(X.T)
    return Vt[X.shape[1]:].T


def _mixing(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random n x n matrix with singular values spread over [0.1, 3] (condition <= 30)."""
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (U * rng.uniform(0.1, 3.0, n)) @ V


def random_contact(rng: np.random.Generator, r: int) -> tuple[np.ndarray, np.ndarray]:
    """Random N (6 x r) and T (6 x (6 - r)) with N^T T = 0, neither normalised nor orthogonal
    (the paper allows any bases, 000 Sec. 3), each with condition number <= 30."""
    Q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    return Q[:, :r] @ _mixing(rng, r), Q[:, r:] @ _mixing(rng, 6 - r)


RECIPROCAL_CHANGES = ("reference point", "rotation", "length unit", "general")


def reciprocal_change(rng: np.random.Generator, kind: str) -> np.ndarray:
    """A random change of reciprocal coordinates X_m (X_f = X_m^-T) of one ``kind``: moving
    the reference point, rotating the axes, metres -> millimetres, or a general invertible
    matrix (004 Sec. 3.1: n^2 freedoms)."""
    X = np.eye(6)
    if kind == "reference point":
        X[:3, 3:] = -pin.skew(rng.standard_normal(3))
    elif kind == "rotation":
        R = pin.exp3(rng.standard_normal(3))
        X[:3, :3] = X[3:, 3:] = R.T
    elif kind == "length unit":
        X[:3, :3] *= 1000.0
    else:
        X = _mixing(rng, 6)
    return X


# --- closed loops: the zero-order-hold solution of the PD error dynamics ---------------------


def zoh_pd_matrices(k_p: float, k_v: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_cl, B_d) of e'' + k_v e' + k_p e = d sampled with the PD (and d) held over each
    sample: the double integrator's exact ZOH discretisation, exp([[0, 1, 0], [0, 0, 1],
    [0, 0, 0]] dt) = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]] (the augmented matrix is
    nilpotent, so the series ends), gives x+ = A_d x + B_d u with A_d = [[1, dt], [0, 1]],
    B_d = [dt^2/2, dt]; u = -k_p e - k_v e' + d, so A_cl = A_d - B_d [k_p, k_v]."""
    A_d = np.array([[1.0, dt], [0.0, 1.0]])
    B_d = np.array([[dt * dt / 2.0], [dt]])
    return A_d - B_d @ np.array([[k_p, k_v]]), B_d


def zoh_pd_response(e0: np.ndarray, de0: np.ndarray, k_p: float, k_v: float, dt: float,
                    steps: int, d: np.ndarray | None = None,
                    d_rate: np.ndarray | None = None) -> np.ndarray:
    """e_k (steps x n) of the sampled loop from (e0, e0'), each of the n components through
    the same scalar dynamics, with optional forcings (steps x n) held over each sample: d on
    the rate's equation (an acceleration, through B_d) and d_rate on the error's (e' = rate +
    d_rate, adding dt d_rate to e each sample)."""
    A_cl, B_d = zoh_pd_matrices(k_p, k_v, dt)
    x = np.stack([np.asarray(e0, float), np.asarray(de0, float)])
    out = np.zeros((steps, x.shape[1]))
    for k in range(steps):
        out[k] = x[0]
        x = A_cl @ x
        if d is not None:
            x = x + B_d @ d[k][None]
        if d_rate is not None:
            x[0] = x[0] + dt * d_rate[k]
    return out


def zoh_pd_gains(k_p: float, k_v: float, dt: float, horizon: int = 20000) -> tuple[float, float]:
    """(G_e, G_v) = sum_k |[1 0] A_cl^k e_i|: the l1 gains from a per-sample disturbance of the
    error (G_e) and of its rate (G_v) to the error; |e_k - e_pred_k| <= G_e sup|dE| + G_v
    sup|dV| for disturbances dE, dV added each sample (componentwise, and in the 2-norm for
    vectors whose components share the dynamics). ``horizon`` samples: A_cl's spectral radius
    at the gains used (1 - sqrt(k_p) dt) makes the remainder negligible."""
    A_cl, _ = zoh_pd_matrices(k_p, k_v, dt)
    g = np.zeros(2)
    power = np.eye(2)
    for _ in range(horizon):
        g += np.abs(power[0])
        power = A_cl @ power
    return float(g[0]), float(g[1])


def held_torque_rates(plant, log, observe, h: float = 1e-6) -> np.ndarray:
    """d/dt observe(k, dyn) under each sample's held torque, at each logged plant state (q, v,
    y, y_dot, tau): a forward difference (step h s; truncation ~h |d^2/dt^2| and rounding
    ~1e-16 |observe| / h, both < 1e-3 of the rates here) along the plant's own flow
    (``plant.solve``, Pinocchio's KKT, with the integrator's stabilisation)."""
    from hybridgen.runtime.simulation import State

    rows = []
    for k, t in enumerate(log["t"]):
        x = State(log["q"][k], log["v"][k], log["y"][k], log["y_dot"][k])
        tau = log["tau"][k]
        dyn = plant.solve(t, x, tau)
        moved = State(pin.integrate(plant.model, x.q, h * x.v), x.v + h * dyn.q_ddot,
                      x.y + h * x.y_dot, x.y_dot + h * dyn.s_ddot)
        later = plant.solve(t + h, moved, tau)
        rows.append((np.asarray(observe(k, later)) - np.asarray(observe(k, dyn))) / h)
    return np.array(rows)


def held_torque_jerk(plant, log, environment=None) -> np.ndarray:
    """d/dt of the frame's acceleration relative to the environment (theta_dot - a_e, LWA:
    rows samples, columns linear, angular) under each sample's held torque
    (``held_torque_rates``)."""

    def relative_acceleration(k: int, dyn) -> np.ndarray:
        a_e = environment.a_e(dyn.s_ddot) if environment is not None else 0.0
        return dyn.frame_acceleration - a_e

    return held_torque_rates(plant, log, relative_acceleration)
