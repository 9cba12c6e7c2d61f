"""A hand holding an object whose tool point slides on a frictionless plane (paper 001
Sec. 5-6).

Two Pinocchio models: the hand (the robot) and the object (a free-flyer body with the grasp's
mass and inertia, frames at the contact points and at the tool point; its pose is the state's
y, integrated on its own configuration space). Fingertips stick to their contact points
(3 constraints each, the contact forces f_c are free: the friction cones are checked, not
imposed) and the tool point stays on the plane n . (p - p0) = 0; optionally (a face of the
object on the plane, 001 Sec. 5.1's r = 3 or 2) the object cannot turn about k world axes A
(k x 3), A omega = 0, its orientation held at R0 about them (A log(R R0^T) = 0):

    [ M_h    0       J_h^T    0       0     ] [q_ddot ]   [ tau - h_h                  ]
    [ 0      M_o    -J_oc^T   J_sn^T  J_sA^T] [v_dot_o]   [ -h_o                       ]
    [ J_h   -J_oc    0        0       0     ] [f_c    ] = [ a_oc - a_h - stabilisation ]
    [ 0      J_sn    0        0       0     ] [f_s    ]   [ -n . a_s - stabilisation   ]
    [ 0      J_sA    0        0       0     ] [m_s    ]   [ -stabilisation             ]

f_c: forces (N) of the fingertips on the object; f_s: force (N) of the tool on the plane along
the unit n; m_s: couples (N m) of the object on the plane about the axes A (J_sA = A J_omega;
a free flyer's world angular acceleration has no drift). Jacobians and drifts (classical
accelerations at zero joint acceleration) of every point come from ``getFrameJacobian`` and
``getFrameClassicalAcceleration``; M and h from ``crba`` and ``nonLinearEffects``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin

from .integrator import State


class Grasp(Protocol):
    """The grasped object: ``mass`` (kg), ``inertia`` (3 x 3 about the centre of mass, kg m^2),
    contact points ``contacts`` and their inward ``normals`` and the ``tool`` point (object
    coordinates, m), the hand's fingertip frame ids ``frame_ids``, ``fingers`` of them."""

    @property
    def mass(self) -> float: ...

    @property
    def inertia(self) -> np.ndarray: ...

    @property
    def contacts(self) -> np.ndarray: ...

    @property
    def normals(self) -> np.ndarray: ...

    @property
    def tool(self) -> np.ndarray: ...

    @property
    def frame_ids(self) -> tuple[int, ...]: ...

    @property
    def fingers(self) -> int: ...


@dataclass(frozen=True)
class HandDynamics:
    q_ddot: np.ndarray   # hand (nv)
    v_dot_o: np.ndarray  # object (6, local frame)
    f_c: np.ndarray      # 3 fingers, fingertips on the object (world axes, N)
    f_s: float           # tool on the plane along n (N)
    m_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # couples about A (N m)


def object_model(grasp: Grasp) -> pin.Model:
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
    """Hand ``hand`` holding ``grasp``'s object, its tool on the plane through ``point`` with
    unit ``normal`` (world), not turning about the world axes ``blocked`` (k x 3, default none)
    from the orientation ``reference`` (3 x 3, default 1); the state's y is the object's pose
    (7), y_dot its velocity (6)."""

    def __init__(self, hand: pin.Model, grasp: Grasp, normal: np.ndarray,
                 point: np.ndarray, baumgarte: float = 50.0,
                 blocked: np.ndarray | None = None, reference: np.ndarray | None = None):
        self.hand, self.grasp = hand, grasp
        self.obj = object_model(grasp)
        self.model, self.y_model = hand, self.obj
        self.hd, self.od = hand.createData(), self.obj.createData()
        self.tips = list(grasp.frame_ids)
        self.contacts = [self.obj.getFrameId(f"contact_{k}") for k in range(grasp.fingers)]
        self.tool = self.obj.getFrameId("tool")
        self.n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
        self.p0 = np.asarray(point, dtype=float)
        self.baumgarte = baumgarte
        self.A = np.zeros((0, 3)) if blocked is None else np.asarray(blocked, float).reshape(-1, 3)
        self.R0 = np.eye(3) if reference is None else np.asarray(reference, dtype=float)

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

    def solve(self, x: State, tau: np.ndarray, stabilize: bool = True) -> HandDynamics:
        """The KKT system of the module docstring at x under tau (nv)."""
        n_h, n_o = self.hand.nv, self.obj.nv
        k = 3 * self.grasp.fingers
        M_h = pin.crba(self.hand, self.hd, x.q)
        M_h = np.triu(M_h) + np.triu(M_h, 1).T
        h_h = pin.nonLinearEffects(self.hand, self.hd, x.q, x.v)
        M_o = pin.crba(self.obj, self.od, x.y)
        M_o = np.triu(M_o) + np.triu(M_o, 1).T
        h_o = pin.nonLinearEffects(self.obj, self.od, x.y, x.y_dot)
        p_h, J_h, a_h = self.points(self.hand, self.hd, x.q, x.v, self.tips)
        p_c, J_oc, a_c = self.points(self.obj, self.od, x.y, x.y_dot,
                                     self.contacts + [self.tool])
        p_s, J_s, a_s = p_c[k:], J_oc[k:], a_c[k:]
        p_c, J_oc, a_c = p_c[:k], J_oc[:k], a_c[:k]
        J_sn = self.n @ J_s
        na = self.A.shape[0]
        J_sA = self.A @ pin.getFrameJacobian(self.obj, self.od, self.tool,
                                             pin.LOCAL_WORLD_ALIGNED)[3:]
        size = n_h + n_o + k + 1 + na
        K, rhs = np.zeros((size, size)), np.zeros(size)
        o, c, s, a = n_h, n_h + n_o, n_h + n_o + k, n_h + n_o + k + 1
        K[:o, :o], K[:o, c:s] = M_h, J_h.T
        K[o:c, o:c], K[o:c, c:s], K[o:c, s], K[o:c, a:] = M_o, -J_oc.T, J_sn, J_sA.T
        K[c:s, :o], K[c:s, o:c] = J_h, -J_oc
        K[s, o:c] = J_sn
        K[a:, o:c] = J_sA
        rhs[:o] = tau - h_h
        rhs[o:c] = -h_o
        rhs[c:s] = a_c - a_h
        rhs[s] = -self.n @ a_s
        if stabilize:
            w = self.baumgarte
            rhs[c:s] -= 2 * w * (J_h @ x.v - J_oc @ x.y_dot) + w * w * (p_h - p_c)
            rhs[s] -= 2 * w * (J_sn @ x.y_dot) + w * w * (self.n @ (p_s - self.p0))
            if na:
                R = self.od.oMf[self.tool].rotation
                rhs[a:] -= 2 * w * (J_sA @ x.y_dot) + w * w * (self.A @ pin.log3(R @ self.R0.T))
        sol = np.linalg.solve(K, rhs)
        return HandDynamics(sol[:o], sol[o:c], sol[c:s], float(sol[s]), sol[a:])

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        dyn = self.solve(x, tau)
        return dyn.q_ddot, dyn.v_dot_o

    def friction_margins(self, x: State, f_c: np.ndarray, mu: float) -> np.ndarray:
        """mu f_n - |f_t| (N) per contact for the forces f_c, normals from the object's pose."""
        pin.framesForwardKinematics(self.obj, self.od, x.y)
        R = self.od.oMi[1].rotation
        out = []
        for i, n_obj in enumerate(self.grasp.normals):
            n = R @ n_obj
            f = f_c[3 * i:3 * i + 3]
            fn = f @ n
            out.append(mu * fn - np.linalg.norm(f - fn * n))
        return np.array(out)

    def place(self, X_s: np.ndarray, q_guess: np.ndarray, iterations: int = 100,
              tolerance: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Hand and object configurations with the tool frame at X_s = [p; rpy] and every
        fingertip on its contact point (Newton on Pinocchio's fingertip Jacobians); a
        ValueError naming X_s and the largest fingertip-to-contact-point distance (m) if
        Newton ends above ``tolerance`` (a grasp the fingers cannot reach, or a guess in
        another basin)."""
        R = pin.rpy.rpyToMatrix(X_s[3:])
        com = X_s[:3] - R @ self.grasp.tool
        y = np.concatenate([com, pin.Quaternion(R).coeffs()])
        targets = np.concatenate([com + R @ c for c in self.grasp.contacts])
        q = np.asarray(q_guess, dtype=float).copy()
        residual = np.inf
        for _ in range(iterations):
            p, J, _ = self.points(self.hand, self.hd, q, np.zeros(self.hand.nv), self.tips)
            e = targets - p
            residual = float(np.abs(e).max())
            if not np.isfinite(residual) or residual < 1e-14:
                break
            q = pin.integrate(self.hand, q, np.linalg.lstsq(J, e, rcond=None)[0])
        else:
            p, _, _ = self.points(self.hand, self.hd, q, np.zeros(self.hand.nv), self.tips)
            residual = float(np.abs(targets - p).max())
        if not residual <= tolerance:
            raise ValueError(
                f"HandPlant.place: the fingertips do not reach their contact points at X_s = "
                f"{np.round(np.asarray(X_s, dtype=float), 6).tolist()}: residual {residual:.3e} m "
                f"after {iterations} iterations")
        return q, y
