"""Paper 000, Sec. 6: the dual-arm workcell (two SCARA arms holding a rod through hinges)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

ROBOTS = Path(__file__).resolve().parents[1] / "tasks" / "robots"
SIDES = ("left", "right")


@pytest.mark.parametrize("side", SIDES)
def test_scara_urdf_dynamics_are_those_of_a_scara(side: str) -> None:
    """M SPD; g only on the quill (m_quill + m_wrist) g; the flange Jacobian has rank 4, no
    rotation about horizontal axes, and equals a finite difference of the flange pose."""
    model = pin.buildModelFromUrdf(str(ROBOTS / f"scara_{side}.urdf"))
    data = model.createData()
    assert (model.nq, model.nv) == (4, 4)
    assert [model.names[i] for i in range(1, 5)] == [
        f"scara_{side}_{j}" for j in ("shoulder", "elbow", "quill", "wrist")]
    frame = model.getFrameId(f"scara_{side}_flange")
    rng = np.random.default_rng(16)
    for _ in range(50):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        M = pin.crba(model, data, q)
        assert np.allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 5e-4  # the wrist's own inertia, kg m^2
        g = pin.computeGeneralizedGravity(model, data, q)
        assert np.allclose(g, [0.0, 0.0, (1.5 + 0.8) * 9.81, 0.0], atol=1e-12)
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        assert np.allclose(J[3:5], 0.0, atol=1e-14)
        if abs(np.sin(q[1])) > 0.05:  # away from the stretched-out and folded elbow
            assert np.linalg.matrix_rank(J, tol=1e-6) == 4
        pin.framesForwardKinematics(model, data, q)
        p0 = data.oMf[frame].translation.copy()
        for k in range(4):
            dq = np.zeros(4)
            dq[k] = 1e-7
            pin.framesForwardKinematics(model, data, q + dq)
            assert np.allclose((data.oMf[frame].translation - p0) / 1e-7, J[:3, k], atol=1e-6)
    # reach: both links stretched out, 0.425 + 0.375 m from the shoulder axis
    pin.framesForwardKinematics(model, data, np.zeros(4))
    base = np.array([0.0, 0.35 if side == "left" else -0.35])
    assert np.isclose(np.linalg.norm(data.oMf[frame].translation[:2] - base), 0.8)
