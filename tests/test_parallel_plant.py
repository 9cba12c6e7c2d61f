"""Paper 002's plant (runtime/simulation/compliant_plane.py): a robot touching a frictionless
elastic plane, (14)-(16).

Checked against what does not go through the plant: the force from K = R diag(0, 0, k) R^T of
(16) with R = (t1 t2 n) of (15), the unilateral switch, the accelerations against Pinocchio's
ABA with the contact force as an external force on the frame's joint (not J^T f), and the
energy of robot + spring, conserved with zero torque through contact and release."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.runtime.scenarios import parallel as P
from hybridgen.runtime.simulation import CompliantPlane, PlanePlant, State, rk4_step

from conftest import record_error


@pytest.fixture(scope="module")
def arms():
    return {"ur5": P.arm("ur5"), "panda": P.arm("panda")}


def _R(n: np.ndarray) -> np.ndarray:
    """(15): R = (t1 t2 n), any in-plane t1."""
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return np.column_stack([t1, np.cross(n, t1), n])


def test_force_is_the_rank_one_stiffness_of_16_while_pressed():
    """f_env = -K (x - x0) with K = R diag(0, 0, k) R^T while n^T (x - x0) > 0, zero otherwise
    (unilateral); bilateral keeps -K (x - x0) on both sides; K has rank 1 and f_env is along n."""
    rng = np.random.default_rng(20)
    for _ in range(200):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        x0, k = rng.uniform(-1, 1, 3), 10.0 ** rng.uniform(3, 5)
        plane = CompliantPlane(x0, 3.0 * n, k)  # any length: normalised
        bilateral = CompliantPlane(x0, n, k, bilateral=True)
        K = _R(n) @ np.diag([0.0, 0.0, k]) @ _R(n).T
        assert np.abs(plane.K - K).max() <= 1e-12 * k
        assert np.linalg.matrix_rank(plane.K, tol=1e-9 * k) == 1
        x = x0 + rng.uniform(-0.01, 0.01, 3)
        pressed = n @ (x - x0) > 0
        expected = -K @ (x - x0) if pressed else np.zeros(3)
        assert np.abs(plane.force_on_robot(x) - expected).max() <= 1e-12 * k
        assert np.abs(bilateral.force_on_robot(x) + K @ (x - x0)).max() <= 1e-12 * k
        assert np.linalg.norm(np.cross(plane.force_on_robot(x), n)) <= 1e-12 * k
        assert plane.potential(x) == pytest.approx(
            0.5 * (x - x0) @ K @ (x - x0) if pressed else 0.0, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("bad", [dict(normal=(0.0, 0.0, 0.0)), dict(stiffness=0.0),
                                 dict(stiffness=-1.0), dict(point=(0.0, 1.0)),
                                 dict(normal=(np.nan, 0.0, 1.0))])
def test_bad_plane_is_refused(bad):
    args = {"point": (0.0, 0.0, 0.0), "normal": (0.0, 0.0, 1.0), "stiffness": 1e4, **bad}
    with pytest.raises(ValueError, match="CompliantPlane"):
        CompliantPlane(**args)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_accelerations_are_aba_with_the_contact_force_external(arms, name):
    """q_ddot of the plant = ABA with the force f_env applied at the frame origin as a
    Pinocchio external force on the frame's parent joint (its local frame); the measured force
    is the plant's f_env at x(q)."""
    a = arms[name]
    model = a.plant_robot.model
    data = model.createData()
    fid = model.getFrameId(a.frame)
    joint = model.frames[fid].parentJoint
    plane = P.plane_at(a, P.TILTED, 1e4)
    plant = PlanePlant(model, a.frame, plane)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(50):
        q = a.q0 + rng.uniform(-0.05, 0.05, model.nq)
        v, tau = rng.uniform(-1, 1, model.nv), rng.uniform(-5, 5, model.nv)
        pin.framesForwardKinematics(model, data, q)
        x = data.oMf[fid].translation
        f = plane.force_on_robot(x)
        oMi = data.oMi[joint]
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        # the force at x in world axes, as a wrench about the joint's origin in its frame
        fext[joint] = pin.Force(oMi.rotation.T @ f, oMi.rotation.T @ np.cross(x - oMi.translation,
                                                                              f))
        expected = pin.aba(model, data, q, v, tau, fext)
        got = plant.accelerations(0.0, State(q, v), tau)[0]
        worst = max(worst, float(np.abs(got - expected).max() / np.abs(expected).max()))
        assert np.abs(plant.measured_force(State(q, v)) - f).max() == 0.0
    record_error(name, "002 plane plant q_ddot vs ABA(fext)", worst, 50)
    assert worst <= 1e-10


def test_pressed_and_released_samples_both_occur(arms):
    """The checks above ran on both sides of the plane: some of the perturbed states press
    it and some do not (the random range is wide enough)."""
    a = arms["ur5"]
    plane = P.plane_at(a, P.TILTED, 1e4)
    kin = P.laws.Kinematics(a.plant_robot.model, a.frame)
    rng = np.random.default_rng(7)
    pressed = [plane.penetration(kin.position(a.q0 + rng.uniform(-0.05, 0.05, 3))) > 0
               for _ in range(50)]
    assert 5 < sum(pressed) < 45


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_robot_and_spring_conserve_energy_through_contact(arms, name):
    """tau = 0, no damping, starting 5 mm into a 1e4 N/m plane at rest: the spring throws
    the robot off and gravity brings it back (contact is left and made again); kinetic +
    gravity + spring energy stays constant to 1e-6 of the largest kinetic energy over 1 s
    (RK4 at 0.1 ms)."""
    a = arms[name]
    model = a.plant_robot.model
    kin = P.laws.Kinematics(model, a.frame)
    n = P.TILTED
    plane = CompliantPlane(kin.position(a.q0) - 0.005 * n, n, 1e4)
    plant = PlanePlant(model, a.frame, plane)
    x = State(a.q0.copy(), np.zeros(model.nv))
    E0 = plant.energy(x)
    h = 1e-4
    drift, kinetic, contact = 0.0, 0.0, []
    for k in range(int(1.0 / h)):
        x = rk4_step(plant, k * h, x, np.zeros(model.nv), h)
        drift = max(drift, abs(plant.energy(x) - E0))
        kinetic = max(kinetic, float(pin.computeKineticEnergy(model, plant.data, x.q, x.v)))
        contact.append(plane.penetration(kin.position(x.q)) > 0)
    changes = int(np.count_nonzero(np.diff(np.array(contact, dtype=int))))
    record_error(name, "002 plane plant energy drift / max kinetic", drift / kinetic, 1)
    assert changes >= 1  # the contact was left (and possibly made again)
    assert kinetic > 1e-3
    assert drift <= 1e-6 * kinetic
