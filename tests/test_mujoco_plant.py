"""MuJoCo as an independent plant (issue 14): the task's URDF through MuJoCo's importer agrees
with the generated ``dynamics`` (M, h = C q_dot + g, J, the frame's pose) on seeded random
states, locked joints sit at their lock positions, the tick is two 0.5 ms steps, and the
measured wrench is the one the robot applies to the table, LWA at the frame's origin (at rest,
tau - g = J^T f_c)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.models import load_urdf
from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.scenarios import mujoco_contact as mc
from hybridgen.runtime.simulation import State
from hybridgen.runtime.simulation.mujoco_plant import MujocoPlant, Table, cross3, robot_urdf

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def panda_plane():
    return load_task(ROOT / "tasks" / "panda_plane.toml"), load(ROOT / "generated" / "panda_plane")


def test_mass_matrix_bias_and_jacobian_equal_the_generated_dynamics(panda_plane):
    """20 seeded states (q within the joint limits, |q_dot| <= 2 rad/s): M, h, J (LWA) and
    the frame's origin from MuJoCo equal the generated dynamics to 1e-12 relative (measured
    ~1e-15: numpy's principal axes replace MuJoCo's compile-time iteration, which left 3e-8)."""
    task, module = panda_plane
    model = task.robot.model
    plant = mc.plant_for(task, None)
    rng = np.random.default_rng(14)
    worst = {"M": 0.0, "h": 0.0, "J": 0.0, "p": 0.0, "R": 0.0}
    for _ in range(20):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        v = rng.uniform(-2.0, 2.0, model.nv)
        plant.set_state(State(q, v))
        d = module["dynamics"](q=q, q_dot=v)
        R, p = plant.placement()
        for name, ours, ref in (("M", plant.mass_matrix(), d["M"]), ("h", plant.bias(), d["h"]),
                                ("J", plant.jacobian(), d["J"]), ("p", p, d["oMf"][:3, 3]),
                                ("R", R, d["oMf"][:3, :3])):
            worst[name] = max(worst[name], float(np.abs(ours - ref).max() / np.abs(ref).max()))
        back = plant.state()
        assert np.allclose(back.q, q, atol=1e-15) and np.allclose(back.v, v, atol=1e-15)
    assert max(worst.values()) < 1e-12, worst


def test_after_a_step_pose_jacobian_and_dynamics_are_of_the_current_q(panda_plane):
    """mj_step leaves the poses of its forward pass, one 0.5 ms substep behind qpos (2.3e-4 m
    here before the fix): after 50 ticks from a moving start, the frame's pose, J, M and h
    equal the generated dynamics at the plant's current (q, v) to 1e-12 relative; the
    sensed J (the contacts' instant) is the one of the state before the last substep."""
    task, module = panda_plane
    plant = mc.plant_for(task, None)
    plant.set_state(State(mc.Q0, np.full(7, 0.3)))
    for _ in range(50):
        plant.step(np.zeros(7))
    x = plant.state()
    d = module["dynamics"](q=x.q, q_dot=x.v)
    R, p = plant.placement()
    for name, ours, ref in (("p", p, d["oMf"][:3, 3]), ("R", R, d["oMf"][:3, :3]),
                            ("J", plant.jacobian(), d["J"]), ("M", plant.mass_matrix(), d["M"]),
                            ("h", plant.bias(), d["h"])):
        assert np.abs(ours - ref).max() < 1e-12 * np.abs(ref).max(), name
    assert np.abs(plant.sensed_jacobian() - d["J"]).max() > 1e-6


def test_locked_joint_sits_at_its_lock_position():
    """The Panda with its fingers locked at 3 cm: M from MuJoCo (the fixed joint's origin
    moved along its axis) equals Pinocchio's reduced model at that lock to 1e-12 relative, and
    differs from the lock at 0 (the fingers' 15 g each move): the lock is not ignored."""
    task = load_task(ROOT / "tasks" / "panda_plane.toml")
    urdf = mc.task_urdf(task)
    locks = {"panda_finger_joint1": [0.03], "panda_finger_joint2": [0.03]}
    robot = load_urdf(urdf, "panda_hand_tcp", list(locks), locks)
    plant = MujocoPlant(urdf, robot.model, robot.frame, locks, None, mc.Q0)
    zero = MujocoPlant(urdf, robot.model, robot.frame, {k: [0.0] for k in locks}, None, mc.Q0)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, 7)
    M = pin.crba(robot.model, robot.model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    for p in (plant, zero):
        p.set_state(State(q, np.zeros(7)))
    assert np.abs(plant.mass_matrix() - M).max() < 1e-12 * np.abs(M).max()
    assert np.abs(zero.mass_matrix() - M).max() > 1e-6


def test_tick_is_two_half_millisecond_steps_with_the_torque_held(panda_plane):
    """One tick advances 1 ms in two 0.5 ms steps; qfrc_applied holds tau; a torque of the
    wrong shape or not finite is refused."""
    task, _ = panda_plane
    plant = mc.plant_for(task, Table())
    assert plant.mj.opt.timestep == pytest.approx(5e-4)
    tau = np.linspace(-1.0, 1.0, 7)
    plant.step(tau)
    assert plant.time == pytest.approx(1e-3)
    assert np.array_equal(plant.data.qfrc_applied, tau)
    with pytest.raises(ValueError, match="invalid torque"):
        plant.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match="invalid torque"):
        plant.step(np.zeros(6))


@pytest.mark.parametrize("mu", [0.0, 1.0])
def test_measured_wrench_is_what_the_robot_applies_at_the_frame(panda_plane, mu):
    """The pad on the table (gap 0), tau = g(q) + J^T f_push - 5 q_dot with f_push = 10 N into
    the table plus 0.05 N m about the tool's x (the generated g and J, recomputed every
    tick), 0.6 s: at rest the wrench read from MuJoCo's contacts satisfies tau - g = J^T f_c,
    i.e. f_c = f_push, to 2 % (the pad's reference point and sign: the robot on the table,
    the convention of simulation/contact.py's f_c)."""
    task, module = panda_plane
    plant = mc.plant_for(task, Table(mu=mu))
    R0, _ = plant.placement()
    f_push = np.concatenate([10.0 * R0[:, 2], 0.05 * R0[:, 0]])
    for _ in range(600):
        x = plant.state()
        d = module["dynamics"](q=x.q, q_dot=x.v)
        plant.step(d["g"] + d["J"].T @ f_push - 5.0 * x.v)
    f_c, count = plant.wrench()
    assert count >= 3
    assert np.abs(plant.state().v).max() < 1e-3
    assert np.abs(f_c - f_push).max() < 0.02 * 10.0, (f_c, f_push)
    assert abs(f_c[3:] @ R0[:, 0] - 0.05) < 0.01


def test_bad_scene_input_names_the_field(panda_plane):
    task, _ = panda_plane
    with pytest.raises(ValueError, match="Table.mu"):
        Table(mu=-0.1)
    with pytest.raises(ValueError, match="Table.pad_half"):
        Table(pad_half=0.0)
    with pytest.raises(ValueError, match="locked joint 'nope'"):
        robot_urdf(mc.task_urdf(task), {"nope": [0.0]})
    with pytest.raises(ValueError, match="frame 'nope'"):
        MujocoPlant(mc.task_urdf(task), task.robot.model, "nope", mc.locked_joints(task), None,
                    mc.Q0)


def test_cross3_is_numpys_cross_bit_for_bit():
    """The wrench's cross product gives np.cross's bits (the same products and differences),
    so the plant's measurements did not change with it: 1000 seeded pairs, magnitudes 1e-6 to
    1e3."""
    rng = np.random.default_rng(14)
    a = rng.standard_normal((1000, 3)) * 10.0 ** rng.uniform(-6, 3, (1000, 1))
    b = rng.standard_normal((1000, 3)) * 10.0 ** rng.uniform(-6, 3, (1000, 1))
    assert all(np.array_equal(cross3(x, y), np.cross(x, y)) for x, y in zip(a, b, strict=True))
