"""A robot with a compliance between the arm and the end effector (paper 004, Sec. 4, Fig. 3b).

The end effector is one more rigid body on a free-flyer joint whose parent is the arm's flange
frame F (a wrist-mounted 6-axis force sensor): its configuration is the relative pose
^F M_E = exp(xi) (E = F at xi = 0), its velocity nu the twist of E relative to F in E axes
(Pinocchio's free-flyer convention). The joint is passive: a generalized spring and damper
act on it,

    tau_w = -Jlog6(^F M_E)^T K xi - D nu,        xi = log6(^F M_E) (linear first)      (W)

which is the wrench (E axes, about E's origin) the arm transmits to the end effector through
the sensor, and minus it carried to F is what the sensor pushes on the arm. (W) is -grad of
V = 1/2 xi^T K xi (d xi/dt = Jlog6 nu) plus the damper, so with D = 0 the energy
T + V_gravity + V is conserved. The plant is ``ContactPlant`` on the arm-plus-end-effector
model with its operational frame E (vertices are points of E) and the torques of the wrist
joint set by (W): the arm's torque (nv_arm) is the only input.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .contact import ContactDynamics, ContactPlant, Environment, Vertex
from .integrator import State

END_EFFECTOR_FRAME = "hybridgen_end_effector"
WRIST_JOINT = "hybridgen_wrist"


def wrist_model(arm: pin.Model, flange: str, inertia: pin.Inertia) -> pin.Model:
    """The arm's model with the end effector (``inertia``, E coordinates about E's origin) on a
    free-flyer joint at frame ``flange``, and the frame ``END_EFFECTOR_FRAME`` = E. The wrist
    joint comes last: q = [q_arm; p; quaternion (x, y, z, w)], v = [v_arm; nu] (nq + 7,
    nv + 6)."""
    model = arm.copy()
    if not model.existFrame(flange):
        raise ValueError(f"wrist_model: no frame '{flange}' in the arm's model")
    fr = model.frames[model.getFrameId(flange)]
    joint = model.addJoint(fr.parentJoint, pin.JointModelFreeFlyer(), fr.placement, WRIST_JOINT)
    model.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
    model.addFrame(pin.Frame(END_EFFECTOR_FRAME, joint, pin.SE3.Identity(),
                             pin.FrameType.OP_FRAME))
    return model


def rest_state(arm: pin.Model, q_arm: np.ndarray, ne: int = 0) -> State:
    """At rest with the arm (model ``arm``) at ``q_arm``, the wrist at xi = 0 and the
    environment's ``ne`` coordinates at 0: the state layout of ``WristPlant``."""
    q = np.concatenate([np.asarray(q_arm, dtype=float), pin.SE3ToXYZQUAT(pin.SE3.Identity())])
    return State(q, np.zeros(arm.nv + 6), np.zeros(ne), np.zeros(ne))


@dataclass(frozen=True)
class EndEffector:
    """What the wrist's sensor and the arm's encoders give at a state: E's placement ``oMe``,
    its twist ``v`` (6, LWA at E), the flange's placement ``oMf`` and twist ``v_flange`` (6,
    LWA at F), the wrench ``f_r`` (6, LWA at E) the spring and damper transmit to E (f^r of
    004 Eq. (1)) and ``f_flange`` (6, LWA at F) the one they exert on the arm (-f_r carried)."""

    oMe: pin.SE3
    v: np.ndarray
    oMf: pin.SE3
    v_flange: np.ndarray
    f_r: np.ndarray
    f_flange: np.ndarray


class WristPlant:
    """The arm (``arm``, flange frame ``flange``) carrying the end effector (``inertia``) through
    the spring and damper ``K``, ``D`` (6 x 6 SPD and SPSD, on xi and nu of (W)), the end
    effector touching ``vertices`` (points of E) on a fixed or moving ``environment`` body
    (``ContactPlant``); ``reference``: the state (``rest_state``) whose vertex positions are
    the faces' touch points. The controller returns the torque of the whole model
    (nv_arm + 6) with zeros on the passive wrist joint, whose entries (W) sets."""

    y_model: pin.Model | None = None

    def __init__(self, arm: pin.Model, flange: str, inertia: pin.Inertia, K: np.ndarray,
                 D: np.ndarray, vertices: Sequence[Vertex], reference: State,
                 environment: Environment | None = None, baumgarte: float = 50.0):
        K, D = np.asarray(K, dtype=float), np.asarray(D, dtype=float)
        if K.shape != (6, 6) or not np.allclose(K, K.T) or np.linalg.eigvalsh(K)[0] <= 0:
            raise ValueError("WristPlant: K must be a symmetric positive definite 6 x 6 matrix")
        if D.shape != (6, 6) or not np.allclose(D, D.T) or np.linalg.eigvalsh(D)[0] < 0:
            raise ValueError("WristPlant: D must be a symmetric positive semidefinite 6 x 6 "
                             "matrix")
        self.model = wrist_model(arm, flange, inertia)
        self.K, self.D = K, D
        self.nv_arm, self.nq_arm = arm.nv, arm.nq
        self.contact = ContactPlant(self.model, END_EFFECTOR_FRAME, vertices, reference,
                                    environment, baumgarte)
        self.data = self.model.createData()
        self.flange_id = self.model.getFrameId(flange)
        self.frame_id = self.model.getFrameId(END_EFFECTOR_FRAME)

    def relative_pose(self, x: State) -> pin.SE3:
        """^F M_E from the wrist joint's configuration."""
        return pin.XYZQUATToSE3(x.q[self.nq_arm:])

    def deflection(self, x: State) -> np.ndarray:
        """xi = log6(^F M_E) (6: m, rad; linear first)."""
        return np.asarray(pin.log6(self.relative_pose(x)).vector)

    def wrist_torque(self, x: State) -> np.ndarray:
        """(W): the spring's and damper's wrench on E (6, E axes, about E's origin)."""
        M = self.relative_pose(x)
        xi = np.asarray(pin.log6(M).vector)
        return -pin.Jlog6(M).T @ self.K @ xi - self.D @ x.v[self.nv_arm:]

    def spring_energy(self, x: State) -> float:
        """V = 1/2 xi^T K xi (J)."""
        xi = self.deflection(x)
        return 0.5 * float(xi @ self.K @ xi)

    def energy(self, x: State) -> float:
        """Kinetic and gravitational energy of arm and end effector plus V (J); the
        environment's own energy is not included."""
        pin.computeMechanicalEnergy(self.model, self.data, x.q, x.v)
        return float(self.data.kinetic_energy + self.data.potential_energy) \
            + self.spring_energy(x)

    def _full_torque(self, x: State, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.model.nv,):
            raise ValueError(f"WristPlant: tau must have {self.model.nv} entries, got "
                             f"{tau.shape}")
        if np.any(tau[self.nv_arm:] != 0.0):
            raise ValueError("WristPlant: the wrist joint is passive, its torques "
                             f"tau[{self.nv_arm}:] must be 0 (the spring and damper set them)")
        return np.concatenate([tau[:self.nv_arm], self.wrist_torque(x)])

    def solve(self, t: float, x: State, tau: np.ndarray, stabilize: bool = True
              ) -> ContactDynamics:
        """``ContactPlant.solve`` with the wrist's torques (W); frame_acceleration and f_c are
        E's (a^r and f^c of 004 Eq. (1))."""
        return self.contact.solve(t, x, self._full_torque(x, tau), stabilize)

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        dyn = self.solve(t, x, tau)
        return dyn.q_ddot, dyn.s_ddot

    def end_effector(self, x: State) -> EndEffector:
        """E's and F's placements and twists and the wrist's wrenches at x (``EndEffector``)."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, x.q, x.v)
        pin.updateFramePlacements(model, data)
        oMe, oMf = data.oMf[self.frame_id], data.oMf[self.flange_id]
        v = pin.getFrameVelocity(model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED).vector
        v_f = pin.getFrameVelocity(model, data, self.flange_id, pin.LOCAL_WORLD_ALIGNED).vector
        w = self.wrist_torque(x)
        R = oMe.rotation
        f_r = np.concatenate([R @ w[:3], R @ w[3:]])
        arm = oMe.translation - oMf.translation
        f_flange = -np.concatenate([f_r[:3], f_r[3:] + np.cross(arm, f_r[:3])])
        return EndEffector(oMe.copy(), np.asarray(v).copy(), oMf.copy(), np.asarray(v_f).copy(),
                           f_r, f_flange)



__all__ = ["END_EFFECTOR_FRAME", "WRIST_JOINT", "EndEffector", "WristPlant", "rest_state",
           "wrist_model"]
