"""The plant of paper 003 (runtime/simulation/dynamic_environment.py) on its own: a UR5 whose
tool0 holds the handle of a crank with inertia or slides on a spring-mounted plate.

Checked against what does not go through the plant's linear system: Pinocchio's M and RNEA
for (8a), the environments' own B_E, n_E and T for (8b) and T_K^T F = 0, finite differences of
Gamma for T and T_dot s_dot, the reduced dynamics in s (q_ddot eliminated by J^-1) for the
accelerations and F, and the total energy, conserved without friction and torque, whose drift
is asserted by the integrator's order (halving dt divides it by 2^4 for RK4)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.models import example_robot_urdf, load_urdf
from hybridgen.runtime.simulation import (
    CoupledPlant,
    Crank,
    DynamicEnvironment,
    RobotPlant,
    SpringPlate,
    State,
    simulate,
)

from conftest import record_error

FRAME = "tool0"
Q0 = np.array([0.0, -1.2, 1.5, -0.3, 1.57, 0.0])
THETA0 = 0.3  # the crank's angle at Q0


@pytest.fixture(scope="module")
def ur5() -> pin.Model:
    return load_urdf(example_robot_urdf("ur5"), FRAME).model


def _tool_pose(model: pin.Model, q: np.ndarray) -> pin.SE3:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(FRAME)].copy()


def _crank(model: pin.Model, **kwargs: float) -> Crank:
    """A crank (rho = 0.12 m, I_c = 0.05 kg m^2) whose handle is at the tool's pose at Q0
    for theta = THETA0, psi = 0: c = o - rho (cos theta0, sin theta0, 0)."""
    return Crank.at(_tool_pose(model, Q0), 0.12, 0.05, theta0=THETA0, **kwargs)


def _plate(model: pin.Model, normal=(0.0, 0.0, 1.0), **kwargs: float) -> SpringPlate:
    """A 1.5 kg plate on a 2000 N/m spring through the tool's pose at Q0 (s = 0)."""
    return SpringPlate.at(_tool_pose(model, Q0), normal, 1.5, 2000.0, **kwargs)


def _environments(model: pin.Model) -> dict[str, tuple[DynamicEnvironment, np.ndarray]]:
    """Each conservative environment with a start rate s_dot."""
    return {
        "crank": (_crank(model, stiffness=2.0, rest=THETA0 - 0.2), np.array([1.5, -0.8])),
        "plate": (_plate(model), np.array([0.05, 0.2, -0.15, 0.6])),
        "plate_tilted": (_plate(model, normal=(0.3, -0.4, 0.85), tangent=(0.0, 1.0, 0.0)),
                         np.array([-0.05, 0.1, 0.2, -0.5])),
    }


def _start(plant: CoupledPlant, s_dot: np.ndarray) -> State:
    """On the constraint at Q0 with the robot moving as the environment does."""
    _, J, _ = plant.kinematics(Q0, np.zeros(6))
    s0 = plant.place(Q0)
    return plant.consistent_state(Q0, np.linalg.solve(J, plant.T(s0) @ s_dot), s0)


def _energy(model: pin.Model, env: DynamicEnvironment, x: State) -> float:
    data = model.createData()
    d = env.d
    s_D, s_D_dot = x.y[:d], x.y_dot[:d]
    return float(pin.computeKineticEnergy(model, data, x.q, x.v)
                 + pin.computePotentialEnergy(model, data, x.q)
                 + 0.5 * s_D_dot @ env.B_E(s_D) @ s_D_dot
                 + env.potential(s_D))  # type: ignore[attr-defined]


def _order(drift_dt: float, drift_half: float) -> float:
    return float(np.log2(drift_dt / drift_half))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


# --- placement --------------------------------------------------------------------------------


def test_place_finds_the_coordinates_of_the_tool_pose(ur5):
    plant = CoupledPlant(RobotPlant(ur5), _crank(ur5), FRAME)
    s0 = plant.place(Q0)
    assert np.abs(s0 - [THETA0, 0.0]).max() < 1e-12
    assert np.linalg.norm(plant.pose_error(State(Q0, np.zeros(6), s0, np.zeros(2)))) < 1e-12
    # From a guess away from it too (Gauss-Newton on the SE(3) error).
    assert np.abs(plant.place(Q0, np.array([THETA0 + 0.4, -0.5])) - [THETA0, 0.0]).max() < 1e-12
    plate = CoupledPlant(ur5, _plate(ur5), FRAME)
    assert np.abs(plate.place(Q0, np.array([0.01, -0.02, 0.03, 0.2]))).max() < 1e-12
    x = _start(plant, np.array([1.0, 0.5]))
    assert np.abs(x.y_dot - [1.0, 0.5]).max() < 1e-12
    assert np.abs(plant.velocity_error(x)).max() < 1e-13
    # consistent_state projects an arbitrary joint velocity onto J v = T s_dot.
    y = plant.consistent_state(Q0, np.array([0.3, -0.2, 0.1, 0.4, -0.5, 0.2]))
    assert np.abs(plant.velocity_error(y)).max() < 1e-12


# --- T and T_dot s_dot against finite differences of Gamma -------------------------------------


@pytest.mark.parametrize("case", ["crank", "plate_z", "plate_tilted"])
def test_T_is_the_derivative_of_Gamma(ur5, case):
    """v = G(Gamma(s)) dGamma/dt (central differences of Gamma along s_dot, E from
    pin.rpy.computeRpyJacobian) and omega from the rotations themselves (log3 of R(s + h s_dot)
    R(s - h s_dot)^T / 2h) both equal T(s) s_dot; (T(s + h s_dot) - T(s - h s_dot)) s_dot / 2h
    equals T_dot s_dot."""
    env: DynamicEnvironment = {
        "crank": _crank(ur5),
        "plate_z": _plate(ur5, tangent=(1.0, 2.0, 0.5)),
        "plate_tilted": _plate(ur5, normal=(0.3, -0.4, 0.85), tangent=(0.0, 1.0, 0.0)),
    }[case]
    rng = np.random.default_rng(3)
    h = 1e-6
    e = env.d + env.k
    for _ in range(20):
        s, s_dot = rng.uniform(-1.0, 1.0, e), rng.uniform(-1.0, 1.0, e)
        p, p_plus, p_minus = env.pose(s), env.pose(s + h * s_dot), env.pose(s - h * s_dot)
        p_dot = np.concatenate([(p_plus[:3] - p_minus[:3]) / (2 * h),
                                _wrap(p_plus[3:] - p_minus[3:]) / (2 * h)])
        G = np.eye(6)
        G[3:, 3:] = pin.rpy.computeRpyJacobian(p[3:], pin.WORLD)
        v = env.T(s) @ s_dot
        assert np.abs(G @ p_dot - v).max() < 1e-8
        R_plus, R_minus = (pin.rpy.rpyToMatrix(p_plus[3:]), pin.rpy.rpyToMatrix(p_minus[3:]))
        assert np.abs(pin.log3(R_plus @ R_minus.T) / (2 * h) - v[3:]).max() < 1e-8
        T_dot_fd = (env.T(s + h * s_dot) - env.T(s - h * s_dot)) @ s_dot / (2 * h)
        assert np.abs(T_dot_fd - env.T_dot_s_dot(s, s_dot)).max() < 1e-8


def test_plate_along_world_z_turns_by_yaw(ur5):
    """For n = e_z, Gamma's rpy is (g1, g2, g3 + phi) and equals rpy(Rot(z, phi) R0)."""
    plate = _plate(ur5)
    g = np.asarray(plate.rpy)
    for phi in (-0.7, 0.0, 0.4):
        rpy = plate.pose(np.array([0.0, 0.0, 0.0, phi]))[3:]
        assert np.abs(rpy - (g + [0.0, 0.0, phi])).max() < 1e-15
        R = pin.exp3(np.array([0.0, 0.0, phi])) @ pin.rpy.rpyToMatrix(g)
        assert np.abs(pin.rpy.rpyToMatrix(rpy) - R).max() < 1e-14


# --- the linear system against an independent reduction ---------------------------------------


def _reduced(plant: CoupledPlant, x: State, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """s_ddot and F without the plant's linear system: on the constraint, q_ddot =
    J^-1 (T s_ddot + T_dot s_dot - J_dot q_dot); premultiplying (8a) by T^T J^-T and adding
    (8b), T_K^T F = 0 gives (T^T Lambda T + B_bar) s_ddot = T^T J^-T (u - n)
    - T^T Lambda (T_dot s_dot - J_dot q_dot) - [n_E; 0], Lambda = J^-T B J^-1; then F =
    J^-T (u - n - B q_ddot). B from crba, n from rnea at zero acceleration."""
    model, env = plant.model, plant.env
    data = model.createData()
    fid = model.getFrameId(FRAME)
    B = pin.crba(model, data, x.q)
    B = np.triu(B) + np.triu(B, 1).T
    n = pin.rnea(model, data, x.q, x.v, np.zeros(model.nv))
    pin.forwardKinematics(model, data, x.q, x.v, np.zeros(model.nv))
    J = pin.computeFrameJacobian(model, data, x.q, fid, pin.LOCAL_WORLD_ALIGNED)
    Jdqd = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
    s, s_dot, d = x.y, x.y_dot, env.d
    T = env.T(s)
    drift = env.T_dot_s_dot(s, s_dot) - Jdqd
    J_inv = np.linalg.inv(J)
    Lam = J_inv.T @ B @ J_inv
    B_bar = np.zeros((T.shape[1], T.shape[1]))
    B_bar[:d, :d] = env.B_E(s[:d])
    n_bar = np.zeros(T.shape[1])
    n_bar[:d] = env.n_E(s[:d], s_dot[:d])
    s_ddot = np.linalg.solve(T.T @ Lam @ T + B_bar,
                             T.T @ J_inv.T @ (tau - n) - T.T @ Lam @ drift - n_bar)
    q_ddot = J_inv @ (T @ s_ddot + drift)
    return s_ddot, J_inv.T @ (tau - n - B @ q_ddot)


def test_tangential_push_on_the_crank_at_rest(ur5):
    """The crank at rest (off its spring's rest angle), the robot gravity-compensated and
    pushing with u = g(q) + J^T F_0, F_0 = 10 N along the crank's tangent: the crank's
    acceleration is (T_D^T F - n_E) / I_c with F from the reduced dynamics, positive, and less
    than rho |F_0| / I_c (part of the push accelerates the arm)."""
    crank = _crank(ur5, stiffness=3.0, rest=THETA0 - 0.1, friction=0.4)
    plant = CoupledPlant(ur5, crank, FRAME)
    x = plant.consistent_state(Q0, np.zeros(6))
    s = x.y
    T = crank.T(s)
    tangent = T[:3, 0] / np.linalg.norm(T[:3, 0])
    F0 = np.concatenate([10.0 * tangent, np.zeros(3)])
    _, J, _ = plant.kinematics(Q0, np.zeros(6))
    g = pin.computeGeneralizedGravity(ur5, ur5.createData(), Q0)
    tau = g + J.T @ F0
    dyn = plant.solve(x, tau)
    s_ddot, F = _reduced(plant, x, tau)
    assert np.abs(dyn.s_ddot - s_ddot).max() < 1e-10 * (1 + np.abs(s_ddot).max())
    assert np.abs(dyn.F - F).max() < 1e-10 * (1 + np.abs(F).max())
    n_E = crank.n_E(s[:1], x.y_dot[:1])
    theta_ddot = float((T[:, 0] @ F - n_E[0]) / crank.inertia)
    assert abs(dyn.s_ddot[0] - theta_ddot) < 1e-10 * (1 + abs(theta_ddot))
    assert 0.0 < theta_ddot < (crank.radius * 10.0 - n_E[0]) / crank.inertia
    # No moment about the handle's free turn (T_K^T F = 0).
    assert abs(T[:, 1] @ dyn.F) < 1e-10 * np.abs(dyn.F).max()


@pytest.mark.parametrize("name", ["crank", "plate"])
def test_solution_matches_the_reduced_dynamics_while_moving(ur5, name):
    env, s_dot = _environments(ur5)[name]
    env = replace(env, **({"friction": 0.7} if name == "crank" else {"damping": 5.0}))
    plant = CoupledPlant(ur5, env, FRAME)
    x = _start(plant, s_dot)
    tau = np.array([3.0, -20.0, 5.0, 1.0, -0.5, 0.2])
    dyn = plant.solve(x, tau, stabilize=False)
    s_ddot, F = _reduced(plant, x, tau)
    assert np.abs(dyn.s_ddot - s_ddot).max() < 1e-10 * (1 + np.abs(s_ddot).max())
    assert np.abs(dyn.F - F).max() < 1e-10 * (1 + np.abs(F).max())
    assert np.abs(plant.wrench(x, tau, stabilize=False) - F).max() < 1e-10 * (1 + np.abs(F).max())


# --- a controlled run: constraints and equations at every step ---------------------------------


@pytest.mark.parametrize("name", ["crank", "plate", "plate_tilted"])
def test_constraints_and_equations_hold_over_a_controlled_run(ur5, name):
    """1 s at 1 kHz under a joint PD with gravity compensation around Q0 plus a constant push:
    (9) holds (J q_dot - T s_dot and the SE(3) pose error < 1e-8) and, at every sample, the
    solution satisfies (8a) with Pinocchio's crba/rnea, (8b) and T_K^T F = 0 to 1e-10."""
    env, s_dot = _environments(ur5)[name]
    env = replace(env, **({"friction": 0.2} if name == "crank" else {"damping": 20.0}))
    plant = CoupledPlant(ur5, env, FRAME)
    data = ur5.createData()
    push = np.array([2.0, -3.0, -5.0, 0.1, 0.2, -0.1])

    def controller(t: float, x: State) -> np.ndarray:
        J = pin.computeFrameJacobian(ur5, data, x.q, plant.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return (pin.computeGeneralizedGravity(ur5, data, x.q) + 30.0 * (Q0 - x.q) - 5.0 * x.v
                + J.T @ push)

    traj = simulate(plant, controller, _start(plant, s_dot), 1e-3, 1.0)
    d = env.d
    worst = {"constraint": 0.0, "8a": 0.0, "8b": 0.0, "T_K^T F": 0.0}
    for x, tau in zip(traj.states, traj.tau, strict=True):
        worst["constraint"] = max(worst["constraint"], np.abs(plant.velocity_error(x)).max(),
                                  np.abs(plant.pose_error(x)).max())
        dyn = plant.solve(x, tau)
        B = pin.crba(ur5, data, x.q)
        B = np.triu(B) + np.triu(B, 1).T
        n = pin.rnea(ur5, data, x.q, x.v, np.zeros(6))
        J = pin.computeFrameJacobian(ur5, data, x.q, plant.frame_id, pin.LOCAL_WORLD_ALIGNED)
        T = env.T(x.y)
        scale = 1.0 + np.abs(dyn.F).max()
        worst["8a"] = max(worst["8a"], np.abs(B @ dyn.q_ddot + n - tau + J.T @ dyn.F).max()
                          / (scale + np.abs(tau).max()))
        lhs = env.B_E(x.y[:d]) @ dyn.s_ddot[:d] + env.n_E(x.y[:d], x.y_dot[:d])
        worst["8b"] = max(worst["8b"], np.abs(lhs - T[:, :d].T @ dyn.F).max() / scale)
        worst["T_K^T F"] = max(worst["T_K^T F"], np.abs(T[:, d:].T @ dyn.F).max() / scale)
    record_error(f"ur5_{name}", "coupled plant constraint residual (m, rad)",
                 worst["constraint"], len(traj.states))
    assert np.abs(traj.states[-1].y - traj.states[0].y).max() > 0.01  # it did move
    assert worst["constraint"] < 1e-8
    assert worst["8a"] < 1e-10 and worst["8b"] < 1e-10 and worst["T_K^T F"] < 1e-10, worst


# --- energy -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["crank", "plate", "plate_tilted"])
def test_energy_is_conserved_to_the_integrators_order(ur5, name):
    """Zero torque, no friction, gravity on: robot kinetic + potential (Pinocchio) +
    1/2 s_D_dot^T B_E s_D_dot + the spring's energy is constant; halving dt divides the drift
    by 2^4 (RK4)."""
    env, s_dot = _environments(ur5)[name]
    plant = CoupledPlant(ur5, env, FRAME)
    x0 = _start(plant, s_dot)
    drifts = []
    for dt in (1e-3, 5e-4):
        states = simulate(plant, lambda t, x: np.zeros(6), x0, dt, 0.5).states
        energies = np.array([_energy(ur5, env, x) for x in states])
        drifts.append(float(np.abs(energies - energies[0]).max()))
    kinetic = float(pin.computeKineticEnergy(ur5, ur5.createData(), x0.q, x0.v))
    record_error(f"ur5_{name}", "coupled plant energy drift / KE0", drifts[0] / kinetic, 500)
    assert kinetic > 0.01
    assert abs(_order(*drifts) - 4.0) < 0.3, drifts  # RK4 (measured: crank 4.0, plate 4.0)


# --- bad input --------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Broken:
    """A crank whose T, B_E or dimensions are wrong on purpose."""

    base: Crank
    what: str
    d: int = 1
    k: int = 1

    def pose(self, s: np.ndarray) -> np.ndarray:
        return self.base.pose(s)

    def T(self, s: np.ndarray) -> np.ndarray:
        T = self.base.T(s)
        if self.what == "T shape":
            return T[:, :1]
        if self.what == "T rank":
            T[:, 1] = T[:, 0]
        return T

    def T_dot_s_dot(self, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray:
        return self.base.T_dot_s_dot(s, s_dot)

    def B_E(self, s_D: np.ndarray) -> np.ndarray:
        return -self.base.B_E(s_D) if self.what == "B_E" else self.base.B_E(s_D)

    def n_E(self, s_D: np.ndarray, s_D_dot: np.ndarray) -> np.ndarray:
        return self.base.n_E(s_D, s_D_dot)


def test_bad_input_is_a_clear_error(ur5):
    crank = _crank(ur5)
    plant = CoupledPlant(ur5, crank, FRAME)
    x = plant.consistent_state(Q0, np.zeros(6))
    zero = np.zeros(6)
    with pytest.raises(ValueError, match="no frame"):
        CoupledPlant(ur5, crank, "no_such_frame")
    with pytest.raises(ValueError, match="e = d \\+ k <= 6"):
        CoupledPlant(ur5, _Broken(crank, "", d=4, k=3), FRAME)
    with pytest.raises(ValueError, match="q has shape"):
        plant.solve(State(Q0[:5], zero, x.y, x.y_dot), zero)
    with pytest.raises(ValueError, match="s \\(the state's y\\) has shape"):
        plant.solve(State(Q0, zero, np.zeros(3), x.y_dot), zero)
    with pytest.raises(ValueError, match="s_dot"):
        plant.accelerations(0.0, State(Q0, zero, x.y, np.zeros(1)), zero)
    with pytest.raises(ValueError, match="tau has shape"):
        plant.solve(x, np.zeros(5))
    with pytest.raises(ValueError, match="tau is not finite"):
        plant.solve(x, np.full(6, np.nan))
    for what, message in (("T shape", "T\\(s\\) has shape"), ("T rank", "full column rank"),
                          ("B_E", "not positive definite")):
        with pytest.raises(ValueError, match=message):
            CoupledPlant(ur5, _Broken(crank, what), FRAME).solve(x, zero)
    # The wrist singularity of the UR5 (q5 = 0: joints 4 and 6 aligned), J of rank 5.
    q_singular = Q0.copy()
    q_singular[4] = 0.0
    singular = CoupledPlant(ur5, Crank.at(_tool_pose(ur5, q_singular), 0.12, 0.05), FRAME)
    with pytest.raises(ValueError, match="rank < 6"):
        singular.solve(State(q_singular, zero, np.zeros(2), np.zeros(2)), zero)
    with pytest.raises(ValueError, match="rank < 6"):
        singular.consistent_state(q_singular, zero)
    # A pose the crank's handle cannot reach.
    with pytest.raises(ValueError, match="not on the environment's Gamma"):
        plant.place(np.array([0.5, -1.0, 1.2, -0.5, 1.2, 0.3]))
