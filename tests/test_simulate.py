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


def _energy_drift(model, dt: float) -> float:
    """max - min of the total energy over 2 s of the passive double pendulum, over E(0)."""
    plant = RobotPlant(model)
    data = model.createData()
    res = simulate(plant, lambda t, x: np.zeros(2), State(np.array([1.0, -0.5]), np.zeros(2)),
                   dt, 2.0)
    e = np.array([pin.computeKineticEnergy(model, data, q, v)
                  + pin.computePotentialEnergy(model, data, q)
                  for q, v in zip(res.q, res.v, strict=True)])
    assert np.ptp(res.q[:, 0]) > 1.0  # it did swing
    return float(np.ptp(e) / abs(e[0]))


def test_passive_plant_energy_drift_is_fourth_order():
    """The unforced plant conserves energy up to RK4's error: halving dt divides the drift by
    2^4, so the observed order log2(drift(2 dt) / drift(dt)) is 4; asserted in [3.5, 4.5]
    (measured 4.13 at 2 -> 1 ms; explicit Euler, order 1, or a plant that loses energy would
    give ~1 or ~0)."""
    model = load_task(ROOT / "tasks/double_pendulum.toml").robot.model
    order = np.log2(_energy_drift(model, 2e-3) / _energy_drift(model, 1e-3))
    assert 3.5 <= order <= 4.5, order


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
    error ratio follows (1 + wt)e^{-wt} except for the 1 kHz zero-order hold, a first-order
    effect. So the largest gap to the prediction, and the residual error at t = 1.5 s, shrink
    like dt: their observed order over dt -> dt/4 is asserted in [0.8, 1.2] (measured 1.05 and
    1.00). A wrong model (M, h off by a fixed amount) leaves a gap that does not vanish with dt
    (order ~0)."""
    module, plant = panda
    runs = [computed_torque(module, plant, omega=10.0, dt=dt, duration=1.5)
            for dt in (1e-3, 2.5e-4)]
    gaps, floors = [], []
    for demo in runs:
        ratio = np.abs(demo.error).max(axis=1) / np.abs(demo.error[0]).max()
        gaps.append(np.abs(ratio - demo.predicted).max())
        floors.append(np.abs(demo.error[-1]).max())
    for label, (coarse, fine) in (("gap", gaps), ("floor", floors)):
        order = np.log(coarse / fine) / np.log(4.0)
        assert 0.8 <= order <= 1.2, (label, order, coarse, fine)
    path = plot_tracking(runs[0], tmp_path / "ct.png", "panda")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
