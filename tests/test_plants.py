"""The simulation plants (runtime/simulation: contact, surface, grasp) on their own: with zero
torque and no damping the constrained systems are conservative, so their total
energy (Pinocchio's kinetic and potential energies, plus the environment's spring) must stay
constant, and the constraints must hold.

The energy drift is the integrator's error, so it is asserted by its order, not by a bound
taken from a run: halving dt must divide the drift by 2^p with p the order of the step (4 for
RK4 on the joints and Euclidean coordinates; 2 where a free-flyer's pose is integrated, see
the hand test)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.scenarios.surfaces import HAND_REFERENCE_Q, cole_scenario, numeric_surface
from hybridgen.runtime.simulation import (
    ContactPlant,
    HandPlant,
    State,
    SurfacePlant,
    TranslatingEnvironment,
    Vertex,
    simulate,
)

from conftest import q_reference, record_error
from reference import PANDA_READY

ROOT = Path(__file__).resolve().parents[1]


def _energy(model: pin.Model, q: np.ndarray, v: np.ndarray) -> float:
    data = model.createData()
    return float(pin.computeKineticEnergy(model, data, q, v)
                 + pin.computePotentialEnergy(model, data, q))


def _order(drift_dt: float, drift_half: float) -> float:
    """Observed order p of an error that scales as dt^p."""
    return float(np.log2(drift_dt / drift_half))


def test_contact_plant_conserves_energy_with_a_moving_fixture():
    task = load_task(ROOT / "tasks" / "panda_rod.toml")
    model = task.robot.model
    env = TranslatingEnvironment(2.0, 400.0, 0.0, [1.0, 0.0, 0.3])
    vertices = [Vertex(p, n) for p, n in zip(task.contact.positions, task.contact.normals,
                                             strict=True)]
    state0 = State(PANDA_READY.copy(), np.zeros(7), np.array([0.01]), np.zeros(1))

    def total(x: State) -> float:
        return (_energy(model, x.q, x.v) + 0.5 * env.stiffness * x.y[0]**2
                + 0.5 * env.mass * x.y_dot[0]**2)

    drifts, gaps, kinetic = [], 0.0, 0.0
    for dt in (1e-3, 5e-4):
        plant = ContactPlant(model, task.robot.frame, vertices, state0, env)
        traj = simulate(plant, lambda t, x: np.zeros(7), state0, dt, 0.3)
        energies = np.array([total(x) for x in traj.states])
        drifts.append(float(np.abs(energies - energies[0]).max()))
        gaps = max(gaps, max(np.abs(plant.gaps(t, x)).max()
                             for t, x in zip(traj.t, traj.states, strict=True)))
        kinetic = max(float(pin.computeKineticEnergy(model, model.createData(), x.q, x.v))
                      for x in traj.states)
    record_error("panda_rod", "plant energy drift / max KE", drifts[0] / kinetic, 300)
    assert kinetic > 0.05  # the arm does fall along the faces
    assert 3.5 < _order(*drifts) < 4.5  # RK4 (measured 3.99)
    # Baumgarte stabilisation holds the gaps at the integrator's error, far below a micrometre.
    assert gaps < 1e-8


def test_surface_plant_conserves_kinetic_energy_without_gravity():
    """Gravity off, tau = 0, a start moving along the frictionless surface: the constraint
    does no work, so the kinetic energy stays constant."""
    task = load_task(ROOT / "tasks" / "ur5_sphere.toml")
    model = task.robot.model.copy()
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    plant = SurfacePlant(model, task.robot.frame, numeric_surface(task.surface))
    u0, ud0 = np.zeros(3), np.array([0.4, -0.3, 0.5])
    q0 = plant.place(u0, q_reference("ur5_sphere"))
    _, J_A, _, _ = plant.kinematics(q0, np.zeros(6))
    v0 = np.linalg.solve(J_A, plant.J_r(u0) @ ud0)
    drifts = []
    for dt in (1e-3, 5e-4):
        states = simulate(plant, lambda t, x: np.zeros(6), State(q0, v0, u0, ud0), dt,
                          0.5).states
        kinetic = np.array([pin.computeKineticEnergy(model, data, x.q, x.v) for x in states])
        drifts.append(float(np.abs(kinetic - kinetic[0]).max() / kinetic[0]))
    record_error("ur5_sphere", "plant kinetic energy drift", drifts[0], 500)
    assert 3.5 < _order(*drifts) < 4.5  # RK4 (measured 4.04)
    assert np.abs(states[-1].y - u0).max() > 0.1  # it did move along the surface
    assert max(np.linalg.norm(plant.error(x)) for x in states) < 1e-8


def test_surface_plant_place_refuses_a_point_it_does_not_reach():
    """``place`` returns q only on the surface: a sphere point 2 m from the UR5's base (out of
    its 0.85 m reach) and a one-iteration Newton from a far guess are each a ValueError naming
    u and the residual, and cole_scenario (which used to start from the unconverged q) refuses
    theta = 3 rad (a pitch beyond the roll-pitch-yaw range: residual 4.6); the reachable u = 0
    is placed to < 1e-12."""
    task = load_task(ROOT / "tasks" / "ur5_sphere.toml")
    plant = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    q_ref = q_reference("ur5_sphere")
    q0 = plant.place(np.zeros(3), q_ref)
    assert np.linalg.norm(plant.error(State(q0, np.zeros(6), np.zeros(3)))) < 1e-12
    far = dataclasses.replace(numeric_surface(task.surface),
                              phi=lambda u: numeric_surface(task.surface).phi(u) + [2, 0, 0, 0,
                                                                                    0, 0])
    with pytest.raises(ValueError, match=r"u = \[0.0, 0.0, 0.0\]: residual \|X\(q\) - phi\(u\)\|"
                                         r" = [1-9]\.\d+e[+-]\d+ after 50 iterations"):
        SurfacePlant(task.robot.model, task.robot.frame, far).place(np.zeros(3), q_ref)
    with pytest.raises(ValueError, match="after 1 iterations"):
        plant.place(np.array([0.5, 0.5, 0.5]), q_ref, iterations=1)
    with pytest.raises(ValueError, match="SurfacePlant.place.*residual"):
        cole_scenario(load(ROOT / "generated" / "ur5_sphere"), task,
                      lambda t: (np.zeros(3), np.zeros(3), np.zeros(3), np.array([0, 0, 2.0])),
                      q_ref, np.array([0.0, 3.0, 0.0]), np.zeros(3), duration=0.01)


def test_hand_plant_place_refuses_a_grasp_the_fingers_do_not_reach():
    """``HandPlant.place`` returns q only with every fingertip on its contact point: the pen
    1 m above its reachable pose (residual 0.82 m: beyond the fingers' reach) and a
    one-iteration Newton are each a ValueError naming X_s and the residual (before: the
    unconverged q was returned silently); the reachable pose is placed to < 1e-12 m."""
    task = load_task(ROOT / "tasks" / "hand_pen.toml")
    shape = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    plant = HandPlant(task.robot.model, task.grasp, shape.B(np.zeros(5))[:3, 0],
                      shape.phi(np.zeros(5))[:3])
    X0 = shape.phi(np.zeros(5))
    q0, y0 = plant.place(X0, HAND_REFERENCE_Q)
    tips, _, _ = plant.points(plant.hand, plant.hd, q0, np.zeros(plant.hand.nv), plant.tips)
    R = pin.rpy.rpyToMatrix(X0[3:])
    targets = np.concatenate([y0[:3] + R @ c for c in task.grasp.contacts])
    assert np.abs(tips - targets).max() < 1e-12
    with pytest.raises(ValueError, match=r"HandPlant.place: .* X_s = \[.*residual [1-9]"):
        plant.place(X0 + np.r_[0, 0, 1.0, 0, 0, 0], HAND_REFERENCE_Q)
    with pytest.raises(ValueError, match="after 1 iterations"):
        plant.place(X0 + np.r_[0.01, 0, 0, 0, 0, 0.2], HAND_REFERENCE_Q, iterations=1)


def test_hand_plant_conserves_energy():
    task = load_task(ROOT / "tasks" / "hand_pen.toml")
    shape = SurfacePlant(task.robot.model, task.robot.frame, numeric_surface(task.surface))
    plant = HandPlant(task.robot.model, task.grasp, shape.B(np.zeros(5))[:3, 0],
                      shape.phi(np.zeros(5))[:3])
    q0, qo0 = plant.place(shape.phi(np.zeros(5)), HAND_REFERENCE_Q)

    def total(x: State) -> float:
        return _energy(plant.hand, x.q, x.v) + _energy(plant.obj, x.y, x.y_dot)

    drifts, kinetic = [], 0.0
    for dt in (5e-4, 2.5e-4):
        states = simulate(plant, lambda t, x: np.zeros(9),
                          State(q0, np.zeros(9), qo0, np.zeros(6)), dt, 0.1).states
        energies = np.array([total(x) for x in states])
        drifts.append(float(np.abs(energies - energies[0]).max()))
        kinetic = max(float(pin.computeKineticEnergy(plant.hand, plant.hand.createData(), x.q,
                                                     x.v)) for x in states)
    record_error("hand_pen", "plant energy drift / max KE", drifts[0] / kinetic, 200)
    assert kinetic > 1e-4
    # Second order, not four: the pen's free-flyer pose is advanced by pin.integrate of the RK4
    # mean of tangent increments taken at different poses, which is exact only to second order
    # on SE(3) (measured 2.00; RK4 on the joints alone gives 4, the tests above).
    assert 1.5 < _order(*drifts) < 2.5
