"""hybridgen.runtime.simulation and scenarios.tracking: the Pinocchio plant, and generated code in
closed loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.scenarios.plots import plot_tracking
from hybridgen.runtime.scenarios.tracking import computed_torque
from hybridgen.runtime.simulation import RobotPlant, State, simulate

ROOT = Path(__file__).resolve().parents[1]


def test_passive_plant_conserves_energy():
    model = load_task(ROOT / "tasks/double_pendulum.toml").robot.model
    plant = RobotPlant(model)
    data = model.createData()

    def energy(q, v):
        return pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(
            model, data, q)

    res = simulate(plant, lambda t, x: np.zeros(2), State(np.array([1.0, -0.5]), np.zeros(2)),
                   1e-3, 2.0)
    e = np.array([energy(q, v) for q, v in zip(res.q, res.v, strict=True)])
    # RK4 at 1 kHz: measured drift 2.5e-6 over 2 s; explicit Euler would drift ~1e-2.
    assert np.ptp(e) / abs(e[0]) < 1e-5
    assert np.ptp(res.q[:, 0]) > 1.0  # it did swing


def test_simulate_rejects_bad_controller_output():
    plant = RobotPlant(load_task(ROOT / "tasks/double_pendulum.toml").robot.model)
    rest = State(np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="invalid torque at t = 0.0000"):
        simulate(plant, lambda t, x: np.full(2, np.nan), rest, 1e-3, 0.1)
    with pytest.raises(ValueError, match="must be positive"):
        simulate(plant, lambda t, x: np.zeros(2), rest, 0.0, 0.1)


@pytest.fixture(scope="module")
def panda():
    return load(ROOT / "generated/panda"), RobotPlant(
        load_task(ROOT / "tasks/panda.toml").robot.model)


def test_computed_torque_error_follows_the_predicted_decay(panda, tmp_path):
    """e'' + 2w e' + w^2 e = 0 with the generated inverse dynamics on the Pinocchio plant: the
    error ratio follows (1 + wt)e^{-wt} until the floor of the 1 kHz zero-order hold."""
    module, plant = panda
    demo = computed_torque(module, plant, omega=10.0, dt=1e-3, duration=1.5)
    ratio = np.abs(demo.error).max(axis=1) / np.abs(demo.error[0]).max()
    for t_check in (0.2, 0.4, 0.5):
        k = int(round(t_check / 1e-3))
        assert ratio[k] == pytest.approx(demo.predicted[k], rel=0.05), t_check
    # The residual floor is the sampling error: a 4x shorter sample time lowers it about 4x.
    fine = computed_torque(module, plant, omega=10.0, dt=2.5e-4, duration=1.5)
    floor_ratio = np.abs(demo.error[-1]).max() / np.abs(fine.error[-1]).max()
    assert 3.0 < floor_ratio < 5.0
    path = plot_tracking(demo, tmp_path / "ct.png", "panda")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
