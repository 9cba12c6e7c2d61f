"""What every scenario shares: the per-sample log, pose errors, the predicted decays and the
robot's reference configuration."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from ...derive.task import Task


@dataclass
class Log:
    """Per-sample records (lists of floats or arrays), keyed by name."""

    rows: dict[str, list] = field(default_factory=dict)

    def add(self, **values: object) -> None:
        for key, value in values.items():
            self.rows.setdefault(key, []).append(value)

    def __getitem__(self, key: str) -> np.ndarray:
        return np.asarray(self.rows[key])


def pose_error(p_d: np.ndarray, R_d: np.ndarray, oMf: np.ndarray) -> np.ndarray:
    """[p_d - p (m); log(R_d R^T) (rad)] (6, world axes) for the 4 x 4 placement oMf."""
    R, p = oMf[:3, :3], oMf[:3, 3]
    return np.concatenate([p_d - p, pin.log3(R_d @ R.T)])


def relative(a: np.ndarray, b: np.ndarray) -> float:
    """|a - b| / max(|a|, |b|): the relative residual, 1 where one of them is zero."""
    return float(np.linalg.norm(a - b)) / max(float(np.linalg.norm(a)),
                                              float(np.linalg.norm(b)), 1e-300)


def second_order_decay(t: np.ndarray, e0: float, de0: float, k_p: float, k_v: float
                       ) -> np.ndarray:
    """Solution of e'' + k_v e' + k_p e = 0 from (e0, de0) (001 Theorem 1, 000 with the
    decoupled PD, computed torque)."""
    roots = np.roots([1.0, k_v, k_p])
    if np.isclose(roots[0], roots[1]):
        s = roots[0].real
        return (e0 + (de0 - s * e0) * t) * np.exp(s * t)
    s1, s2 = roots
    c2 = (de0 - s1 * e0) / (s2 - s1)
    c1 = e0 - c2
    return np.real(c1 * np.exp(s1 * t) + c2 * np.exp(s2 * t))


def bounded_coordinates(model: pin.Model) -> np.ndarray:
    """Mask (nq) of the coordinates of joints with finite limits and nq = nv (not continuous
    joints, whose limits are on cos/sin)."""
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    mask = np.zeros(model.nq, dtype=bool)
    for joint in model.joints[1:]:
        s = slice(joint.idx_q, joint.idx_q + joint.nq)
        mask[s] = joint.nq == joint.nv and bool(np.all(np.isfinite(lo[s]) & np.isfinite(hi[s])))
    return mask


def joint_range_middle(model: pin.Model) -> np.ndarray:
    """The middle of each bounded joint's range, neutral for the others (nq)."""
    bounded = bounded_coordinates(model)
    middle = 0.5 * (model.lowerPositionLimit + model.upperPositionLimit)
    return np.where(bounded, middle, pin.neutral(model))


def reference_configuration(model: pin.Model, frame_id: int, sigma_min: float = 0.1,
                            step: float = 0.1, iterations: int = 100) -> np.ndarray:
    """A regular start configuration for any robot: ``joint_range_middle``, then steps of
    ``step`` rad up the gradient of sum_i log(sigma_i^2 + 1e-6) (sigma_i: singular values of
    the frame Jacobian, LWA, 6 x nv) until sigma_min (m/rad or rad/rad) is reached, staying
    0.1 rad inside the limits."""
    q = joint_range_middle(model)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    bounded = bounded_coordinates(model)
    data = model.createData()

    def singular_values(qk: np.ndarray) -> np.ndarray:
        J = pin.computeFrameJacobian(model, data, qk, frame_id, pin.LOCAL_WORLD_ALIGNED)
        return np.linalg.svd(J, compute_uv=False)

    def merit(qk: np.ndarray) -> float:
        return float(np.sum(np.log(singular_values(qk) ** 2 + 1e-6)))

    h = 1e-6
    for _ in range(iterations):
        if singular_values(q)[-1] >= sigma_min:
            break
        g = np.array([merit(pin.integrate(model, q, h * e)) - merit(pin.integrate(model, q, -h * e))
                      for e in np.eye(model.nv)]) / (2 * h)
        if np.linalg.norm(g) < 1e-9:  # a stationary point (an arm stretched out): leave it
            g = np.ones(model.nv)
        q = np.asarray(pin.integrate(model, q, step * g / np.linalg.norm(g)))
        q[bounded] = np.clip(q[bounded], lo[bounded] + 0.1, hi[bounded] - 0.1)
    return q


def start_configuration(task: Task) -> np.ndarray:
    """Where a task's scenario starts (nq): its ``robot.q_reference``, the configuration the
    task file declares its contact or surface to hold at (docs/tasks.md), else
    ``reference_configuration`` (a regular configuration of any robot)."""
    if task.q_reference is not None:
        return np.array(task.q_reference, dtype=float)
    return reference_configuration(task.robot.model, task.robot.frame_id)
