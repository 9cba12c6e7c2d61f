"""A hand holding an object whose tool point slides on a frictionless plane (paper 001 Sec. 5-6),
simulated from Pinocchio numerics.

Two Pinocchio models: the hand (the task's model) and the object (a free-flyer body with the
grasp's mass and inertia, frames at the contact points and at the tool point). Fingertips stick
to their contact points (3 constraints each, the contact forces f_c are free: the friction
cones are checked, not imposed) and the tool point stays on the plane n . (p - p0) = 0:

    [ M_h    0       J_h^T    0     ] [q_ddot ]   [ tau - h_h                  ]
    [ 0      M_o    -J_oc^T   J_sn^T] [vdo ] = [ -h_o                       ]
    [ J_h   -J_oc    0        0     ] [f_c ]   [ a_oc - a_h - stabilisation ]
    [ 0      J_sn    0        0     ] [f_s ]   [ -n . a_s - stabilisation   ]

f_c: forces of the fingertips on the object; f_s: force of the tool on the plane along the unit
n (the direction the tool presses). Jacobians and drifts (classical accelerations at zero joint
acceleration) of every point come from ``getFrameJacobian`` and
``getFrameClassicalAcceleration``; M and h from ``crba`` and ``nonLinearEffects``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..derive.grasp import GraspSpec
from .simulate import zero_order_hold


@dataclass
class HandState:
    q: np.ndarray   # hand (nq)
    v: np.ndarray   # hand (nv)
    qo: np.ndarray  # object (7: position, quaternion)
    vo: np.ndarray  # object (6, local frame: Pinocchio's free-flyer velocity)


@dataclass(frozen=True)
class HandDynamics:
    q_ddot: np.ndarray
    vdo: np.ndarray
    f_c: np.ndarray   # 3m, fingertips on the object (world axes)
    f_s: float        # tool on the plane along n


def object_model(grasp: GraspSpec) -> pin.Model:
    """A free-flyer Pinocchio model of the grasped object with frames contact_k and tool."""
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "object")
    model.appendBodyToJoint(jid, pin.Inertia(grasp.mass, np.zeros(3), grasp.inertia),
                            pin.SE3.Identity())
    for k, c in enumerate(grasp.contacts):
        model.addFrame(pin.Frame(f"contact_{k}", jid, pin.SE3(np.eye(3), c),
                                 pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("tool", jid, pin.SE3(np.eye(3), grasp.tool),
                             pin.FrameType.OP_FRAME))
    return model


class HandPlant:
    def __init__(self, hand: pin.Model, grasp: GraspSpec, normal: np.ndarray,
                 point: np.ndarray, baumgarte: float = 50.0):
        self.hand, self.grasp = hand, grasp
        self.obj = object_model(grasp)
        self.hd, self.od = hand.createData(), self.obj.createData()
        self.tips = list(grasp.frame_ids)
        self.contacts = [self.obj.getFrameId(f"contact_{k}") for k in range(grasp.fingers)]
        self.tool = self.obj.getFrameId("tool")
        self.n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
        self.p0 = np.asarray(point, dtype=float)
        self.baumgarte = baumgarte

    def points(self, model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
               frames: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stacked world positions, linear Jacobians (LWA) and drifts (classical accelerations
        at zero joint acceleration) of ``frames``."""
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        P, J, A = [], [], []
        for f in frames:
            P.append(data.oMf[f].translation.copy())
            J.append(pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3])
            A.append(pin.getFrameClassicalAcceleration(model, data, f,
                                                       pin.LOCAL_WORLD_ALIGNED).linear)
        return np.concatenate(P), np.vstack(J), np.concatenate(A)

    def solve(self, state: HandState, tau: np.ndarray, stabilize: bool = True) -> HandDynamics:
        n_h, n_o = self.hand.nv, self.obj.nv
        k = 3 * self.grasp.fingers
        M_h = pin.crba(self.hand, self.hd, state.q)
        M_h = np.triu(M_h) + np.triu(M_h, 1).T
        h_h = pin.nonLinearEffects(self.hand, self.hd, state.q, state.v)
        M_o = pin.crba(self.obj, self.od, state.qo)
        M_o = np.triu(M_o) + np.triu(M_o, 1).T
        h_o = pin.nonLinearEffects(self.obj, self.od, state.qo, state.vo)
        p_h, J_h, a_h = self.points(self.hand, self.hd, state.q, state.v, self.tips)
        p_c, J_oc, a_c = self.points(self.obj, self.od, state.qo, state.vo,
                                      self.contacts + [self.tool])
        p_s, J_s, a_s = p_c[k:], J_oc[k:], a_c[k:]
        p_c, J_oc, a_c = p_c[:k], J_oc[:k], a_c[:k]
        J_sn = self.n @ J_s
        size = n_h + n_o + k + 1
        K, rhs = np.zeros((size, size)), np.zeros(size)
        o, c, s = n_h, n_h + n_o, n_h + n_o + k
        K[:o, :o], K[:o, c:s] = M_h, J_h.T
        K[o:c, o:c], K[o:c, c:s], K[o:c, s] = M_o, -J_oc.T, J_sn
        K[c:s, :o], K[c:s, o:c] = J_h, -J_oc
        K[s, o:c] = J_sn
        rhs[:o] = tau - h_h
        rhs[o:c] = -h_o
        rhs[c:s] = a_c - a_h
        rhs[s] = -self.n @ a_s
        if stabilize:
            w = self.baumgarte
            rhs[c:s] -= 2 * w * (J_h @ state.v - J_oc @ state.vo) + w * w * (p_h - p_c)
            rhs[s] -= 2 * w * (J_sn @ state.vo) + w * w * (self.n @ (p_s - self.p0))
        x = np.linalg.solve(K, rhs)
        return HandDynamics(x[:o], x[o:c], x[c:s], float(x[s]))

    def step(self, state: HandState, tau: np.ndarray, dt: float) -> HandState:
        n_h, n_o = self.hand.nv, self.obj.nv

        def deriv(x: HandState) -> np.ndarray:
            dyn = self.solve(x, tau)
            return np.concatenate([x.v, dyn.q_ddot, x.vo, dyn.vdo])

        def advance(kk: np.ndarray, h: float) -> HandState:
            a, b = 2 * n_h, 2 * n_h + n_o
            return HandState(
                np.asarray(pin.integrate(self.hand, state.q, h * kk[:n_h])),
                state.v + h * kk[n_h:a],
                np.asarray(pin.integrate(self.obj, state.qo, h * kk[a:b])),
                state.vo + h * kk[b:])

        k1 = deriv(state)
        k2 = deriv(advance(k1, dt / 2))
        k3 = deriv(advance(k2, dt / 2))
        k4 = deriv(advance(k3, dt))
        return advance((k1 + 2 * k2 + 2 * k3 + k4) / 6, dt)

    def friction_margins(self, state: HandState, f_c: np.ndarray, mu: float) -> np.ndarray:
        """mu f_n - |f_t| per contact for the forces f_c, normals from the object's pose."""
        pin.framesForwardKinematics(self.obj, self.od, state.qo)
        R = self.od.oMi[1].rotation
        out = []
        for i, n_obj in enumerate(self.grasp.normals):
            n = R @ n_obj
            f = f_c[3 * i:3 * i + 3]
            fn = f @ n
            out.append(mu * fn - np.linalg.norm(f - fn * n))
        return np.array(out)

    def place(self, X_s: np.ndarray, q_guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hand and object configurations with the tool frame at X_s = [p; rpy] and every
        fingertip on its contact point (Newton on Pinocchio's fingertip Jacobians)."""
        R = pin.rpy.rpyToMatrix(X_s[3:])
        com = X_s[:3] - R @ self.grasp.tool
        qo = np.concatenate([com, pin.Quaternion(R).coeffs()])
        targets = np.concatenate([com + R @ c for c in self.grasp.contacts])
        q = np.asarray(q_guess, dtype=float).copy()
        for _ in range(100):
            p, J, _ = self.points(self.hand, self.hd, q, np.zeros(self.hand.nv), self.tips)
            e = targets - p
            if np.abs(e).max() < 1e-14:
                break
            q = pin.integrate(self.hand, q, np.linalg.lstsq(J, e, rcond=None)[0])
        return q, qo


def simulate(plant: HandPlant, controller: Callable[[float, HandState], np.ndarray],
             state0: HandState, dt: float, duration: float) -> list[HandState]:
    """``zero_order_hold`` on the hand plant."""
    return zero_order_hold(lambda t, x, tau: plant.step(x, tau, dt), controller, state0,
                           plant.hand.nv, dt, duration)
