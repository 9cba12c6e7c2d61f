"""Symbolic rigid-body model of a fixed-base robot, on CasADi SX.

Recursive spatial algorithms in local (joint) frames, written after Featherstone's *Rigid Body
Dynamics Algorithms* and matching Pinocchio's conventions and results (tests/test_robot.py):

- ``SymbolicRobot.rnea``: inverse dynamics tau = M(q) q_ddot + C(q, q_dot) q_dot + g(q)
  (RNEA, Table 5.1);
- ``SymbolicRobot.crba``: joint-space inertia M(q) (CRBA, Table 6.2), armature on the diagonal;
- frame placement oMf, frame Jacobian J (LOCAL_WORLD_ALIGNED, linear rows first) and the
  Jacobian's time variation J'q_dot (classical acceleration of the frame at q_ddot = 0);
- ``coriolis_matrix``: C(q, q_dot) from the Christoffel symbols, so that M_dot - 2C is
  skew-symmetric;
- ``euler_pose``: X = [x; gamma] with roll-pitch-yaw gamma, P with Y = P Xdot, analytical J_A;
- ``torque_regressor``: Y(q, q_dot, q_ddot) with tau = Y pi over the 10 inertial parameters
  per body;
- ``torque_command``: every law's torque output with its saturation and tau_safe, with or
  without g(q) (``[robot] gravity_in_torque``; docs/integration.md);
- ``payload_inertia``: Lambda_0o, the held object's spatial inertia at the operational frame
  (the ``payload`` function, with gravity's wrench on it).

Configuration q has Pinocchio's layout (nq entries; a continuous joint contributes cos and sin),
velocities and torques have nv entries. Derivatives with respect to "q" are taken along the
tangent space: d/dt q = T(q) q_dot with T = ``tangent_map`` (nq x nv).

The ``build_*`` functions declare each generated function's signature once (``ports.Signature``:
every input symbol with its Port where it is created, every output with its Port where it is
computed) and return ``Derived(fn, ports)``; ``DERIVATIONS`` lists them for the registry
(hybridgen.derive.schemes). The Port constants (``PORT_Q``, ``PORT_Q_DOT``, ``PORT_TAU``,
...) are shared with the schemes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as cs
import numpy as np
import pinocchio as pin

from hybridgen.runtime.core.contract import (
    DT_RANGE,
    NEAR_SINGULAR_THRESHOLD,
    ROTATION_ERROR_MARGIN,
)

from .errors import TaskError
from .linalg import Cholesky, min_ratio
from .models import JointInfo, Payload, Robot
from .ports import Derivation, Derived, Port, Signature
from .spatial import (
    Force,
    Inertia,
    Motion,
    Placement,
    cross,
    motion_cross_motion,
    rotation_about_axis,
    sx,
)

if TYPE_CHECKING:
    from .task import Task

ZERO3 = cs.SX.zeros(3, 1)


def _joint_subspace(joint: JointInfo) -> Motion:
    """Motion subspace S of a 1-DoF joint in its own frame: (0, a) revolute, (a, 0) prismatic."""
    a = sx(np.reshape(joint.axis, (3, 1)))
    return (a, ZERO3) if joint.kind == "prismatic" else (ZERO3, a)


def _joint_transform(joint: JointInfo, q: cs.SX) -> Placement:
    """Joint motion M_J(q_i): rotation about or translation along the joint axis."""
    qi = q[joint.idx_q]
    if joint.kind == "prismatic":
        return Placement(cs.SX.eye(3), sx(np.reshape(joint.axis, (3, 1))) * qi)
    if joint.kind == "continuous":
        c, s = q[joint.idx_q], q[joint.idx_q + 1]
    else:
        c, s = cs.cos(qi), cs.sin(qi)
    return Placement(rotation_about_axis(np.asarray(joint.axis), c, s), ZERO3)


def _dot(a: Motion, b: Force) -> cs.SX:
    """Pairing <m, f> of a motion and a force (a scalar)."""
    return cs.dot(a[0], b[0]) + cs.dot(a[1], b[1])


def _scale(m: Motion, s: cs.SX) -> Motion:
    return m[0] * s, m[1] * s


def _add(a: Motion, b: Motion) -> Motion:
    return a[0] + b[0], a[1] + b[1]


class SymbolicRobot:
    """Kinematic tree of ``robot`` evaluated at a symbolic configuration ``q`` (nq).

    The joint placements are built once and shared by every quantity derived from this object,
    so that M, h, g, J, ... of one configuration form a single expression graph.
    """

    def __init__(self, robot: Robot, q: cs.SX):
        if q.shape != (robot.nq, 1):
            raise ValueError(f"q must be {robot.nq}x1, got {q.shape}")
        self.robot = robot
        self.q = q
        model = robot.model
        self.parents = [int(p) for p in model.parents]
        self.S: list[Motion] = [(ZERO3, ZERO3)]
        self.liMi: list[Placement] = [Placement(cs.SX.eye(3), ZERO3)]
        self.oMi: list[Placement] = [self.liMi[0]]
        self.inertia: list[Inertia] = [Inertia(sx(0.0), ZERO3, cs.SX.zeros(3, 3))]
        self.jointPlacement: list[Placement] = [self.liMi[0]]
        for i, joint in enumerate(robot.joints, start=1):
            self.S.append(_joint_subspace(joint))
            self.jointPlacement.append(Placement.from_se3(model.jointPlacements[i]))
            placement = self.jointPlacement[i] * _joint_transform(joint, q)
            self.liMi.append(placement)
            self.oMi.append(self.oMi[self.parents[i]] * placement)
            self.inertia.append(Inertia.from_pinocchio(model.inertias[i]))
        frame = model.frames[robot.frame_id]
        self.frame_joint = int(frame.parentJoint)
        self.iMf = Placement.from_se3(frame.placement)
        self.armature = np.asarray(model.armature, dtype=float)
        self._composite: list[Inertia] | None = None

    @property
    def n(self) -> int:
        """Number of joints (= nv: every supported joint has one degree of freedom)."""
        return len(self.S) - 1

    def _vidx(self, i: int) -> int:
        return self.robot.joints[i - 1].idx_v

    # --- kinematics -------------------------------------------------------------------------

    def velocities(self, q_dot: cs.SX) -> list[Motion]:
        """Body spatial velocities v_i in joint frames: v_i = iXl v_l + S_i qd_i."""
        v: list[Motion] = [(ZERO3, ZERO3)]
        for i in range(1, self.n + 1):
            vp = self.liMi[i].inv_act_motion(v[self.parents[i]])
            v.append(_add(vp, _scale(self.S[i], q_dot[self._vidx(i)])))
        return v

    def accelerations(
        self, v: list[Motion], q_dot: cs.SX, q_ddot: cs.SX | None, a0: Motion
    ) -> list[Motion]:
        """Body spatial accelerations a_i = iXl a_l + S_i qdd_i + v_i x S_i qd_i, from a_0."""
        a: list[Motion] = [a0]
        for i in range(1, self.n + 1):
            ai = self.liMi[i].inv_act_motion(a[self.parents[i]])
            vj = _scale(self.S[i], q_dot[self._vidx(i)])
            ai = _add(ai, motion_cross_motion(v[i], vj))
            if q_ddot is not None:
                ai = _add(ai, _scale(self.S[i], q_ddot[self._vidx(i)]))
            a.append(ai)
        return a

    def _frame(self, frame_id: int | None) -> tuple[int, Placement]:
        """(parent joint, placement in it) of a model frame; the operational frame if None."""
        if frame_id is None:
            return self.frame_joint, self.iMf
        frame = self.robot.model.frames[frame_id]
        return int(frame.parentJoint), Placement.from_se3(frame.placement)

    def frame_placement(self, frame_id: int | None = None) -> Placement:
        """oMf: pose in the world of the operational frame (or of model frame ``frame_id``)."""
        joint, iMf = self._frame(frame_id)
        return self.oMi[joint] * iMf

    def support(self, joint: int | None = None) -> list[int]:
        """Joints between the root and ``joint`` (default: the frame's parent), root first."""
        chain = []
        i = self.frame_joint if joint is None else joint
        while i > 0:
            chain.append(i)
            i = self.parents[i]
        return chain[::-1]

    def frame_jacobian(self, frame_id: int | None = None) -> cs.SX:
        """J (6 x nv), LOCAL_WORLD_ALIGNED: [v_f; w] = J q_dot with v_f the velocity of the frame
        origin and w the angular velocity, both in world axes (pinocchio.getFrameJacobian)."""
        joint, _ = self._frame(frame_id)
        p_f = self.frame_placement(frame_id).p
        J = cs.SX.zeros(6, self.n)
        for j in self.support(joint):
            vs, ws = self.S[j]
            oMj = self.oMi[j]
            w = cs.mtimes(oMj.R, ws)
            v = cs.mtimes(oMj.R, vs) + cs.cross(w, p_f - oMj.p)
            J[0:3, self._vidx(j)] = v
            J[3:6, self._vidx(j)] = w
        return J

    def frame_twist(self, v: list[Motion], frame_id: int | None = None) -> cs.SX:
        """J q_dot (6), LOCAL_WORLD_ALIGNED, from the body velocities ``v`` of ``velocities``:
        the frame's velocity in its own axes, rotated into the world's (the terms
        ``frame_jdot_qd`` forms too; about 30 operations instead of the 6 x nv product)."""
        joint, iMf = self._frame(frame_id)
        vf = iMf.inv_act_motion(v[joint])
        R = self.frame_placement(frame_id).R
        return cs.vertcat(cs.mtimes(R, vf[0]), cs.mtimes(R, vf[1]))

    def frame_jdot_qd(self, q_dot: cs.SX, v: list[Motion] | None = None,
                      frame_id: int | None = None) -> cs.SX:
        """J'q_dot (6): d/dt(J) q_dot in LOCAL_WORLD_ALIGNED, i.e. the frame origin's classical
        linear
        acceleration and the angular acceleration, world axes, at q_ddot = 0 and without gravity."""
        joint, iMf = self._frame(frame_id)
        v = v if v is not None else self.velocities(q_dot)
        a = self.accelerations(v, q_dot, None, (ZERO3, ZERO3))
        vf = iMf.inv_act_motion(v[joint])
        af = iMf.inv_act_motion(a[joint])
        lin = af[0] + cs.cross(vf[1], vf[0])
        R = self.frame_placement(frame_id).R
        return cs.vertcat(cs.mtimes(R, lin), cs.mtimes(R, af[1]))

    # --- dynamics ---------------------------------------------------------------------------

    def rnea(
        self,
        q_dot: cs.SX,
        q_ddot: cs.SX | None,
        gravity: bool = True,
        inertias: list[Inertia] | None = None,
        v: list[Motion] | None = None,
    ) -> cs.SX:
        """tau (nv) = M q_ddot + C q_dot + g (RNEA); ``q_ddot=None`` means zero (then tau = h, or
        the
        bias without gravity), ``inertias`` overrides the bodies' inertias (index 0 unused)."""
        inertias = inertias if inertias is not None else self.inertia
        g = np.asarray(self.robot.model.gravity.linear, dtype=float).reshape(3, 1)
        a0 = (sx(-g), ZERO3) if gravity else (ZERO3, ZERO3)
        v = v if v is not None else self.velocities(q_dot)
        a = self.accelerations(v, q_dot, q_ddot, a0)
        f: list[Force] = [(ZERO3, ZERO3)]
        for i in range(1, self.n + 1):
            f.append(inertias[i].newton_euler(v[i], a[i]))
        tau = cs.SX.zeros(self.n, 1)
        for i in range(self.n, 0, -1):
            k = self._vidx(i)
            tau[k] = _dot(self.S[i], f[i])
            if q_ddot is not None and self.armature[k] != 0.0:
                tau[k] += self.armature[k] * q_ddot[k]
            p = self.parents[i]
            if p > 0:
                f[p] = _add(f[p], self.liMi[i].act_force(f[i]))
        return tau

    def composite_inertias(self) -> list[Inertia]:
        """Ic_i: the spatial inertia of the subtree rooted at body i, in joint frame i
        (Featherstone Table 6.2: Ic_p += pXi* Ic_i iXp), index 0 unused. Built once per
        object, so that ``crba`` and ``gravity`` share one graph; of the two forms of the
        transform to the parent (``_inertia_to_parent``), the one with fewer SX
        instructions for this robot (a deterministic choice: every function of a task gets
        the same graph)."""
        if self._composite is None:
            candidates = []
            for split in (True, False):
                Ic = list(self.inertia)
                for i in range(self.n, 0, -1):
                    p = self.parents[i]
                    if p > 0:
                        Ic[p] = Ic[p] + (self._inertia_to_parent(Ic[i], i) if split
                                         else Ic[i].transformed(self.liMi[i]))
                entries = cs.vertcat(*[cs.vertcat(I.m, I.h, cs.vec(I.I)) for I in Ic[1:]])
                ops = cs.Function("Ic", [self.q], [entries], {"cse": True}).n_instructions()
                candidates.append((ops, not split, Ic))
            self._composite = min(candidates, key=lambda c: c[:2])[2]
        return self._composite

    def _inertia_to_parent(self, inertia: Inertia, i: int) -> Inertia:
        """``inertia`` (in joint frame i) in the parent's frame: ``Inertia.transformed`` by
        liMi = (joint placement) (joint motion M_J(q_i)), the joint's rotation about a
        coordinate axis written out (``Inertia.rotated``: about 30 operations instead of a
        general R I R^T), then the constant placement. ``composite_inertias`` keeps this
        form or ``transformed(liMi)`` in one step, whichever graph is smaller for the robot
        (CRBA SX operations, split / one step: panda 458 / 492, ur5 277 / 247, jaco 702 /
        758, 549, 260 and 810 before either)."""
        joint = self.robot.joints[i - 1]
        axis = np.asarray(joint.axis, dtype=float)
        k = int(np.argmax(np.abs(axis)))
        if (joint.kind != "prismatic" and np.count_nonzero(axis) == 1
                and abs(abs(axis[k]) - 1.0) == 0.0):
            R = _joint_transform(joint, self.q).R  # c on the diagonal, s below it in (i, j)
            j = (k + 2) % 3
            moved = inertia.rotated(k, R[(k + 1) % 3, (k + 1) % 3], R[j, (k + 1) % 3])
        else:
            moved = inertia.transformed(_joint_transform(joint, self.q))
        return moved.transformed(self.jointPlacement[i])

    def gravity(self) -> cs.SX:
        """g(q) (nv) from the composite inertias: the subtree of joint i carries the uniform
        acceleration a_g,i = (R_0i^T (-g), 0) in frame i, so g_i = S_i^T Ic_i a_g,i =
        S_i^T (m_i a, h_i x a) with a = R_0i^T (-g) (RNEA at q_dot = q_ddot = 0 with the base
        accelerated by -g, summed over the subtree in one step). Equals
        ``rnea(0, None, gravity=True)``; a few operations per joint once ``crba`` has
        formed Ic."""
        g = np.asarray(self.robot.model.gravity.linear, dtype=float).reshape(3, 1)
        Ic = self.composite_inertias()
        tau = cs.SX.zeros(self.n, 1)
        for i in range(1, self.n + 1):
            a = cs.mtimes(self.oMi[i].R.T, sx(-g))
            tau[self._vidx(i)] = _dot(self.S[i], (Ic[i].m * a, cross(Ic[i].h, a)))
        return tau

    def nonlinear_effects(self, q_dot: cs.SX, v: list[Motion] | None = None) -> cs.SX:
        """h (nv) = C q_dot + g: the RNEA without gravity plus ``gravity``, for a function that
        also forms M (``crba``) and J'q_dot: the RNEA's accelerations at a_0 = 0 are then
        ``frame_jdot_qd``'s (one graph) and g reuses CRBA's composite inertias (panda:
        2009 -> 1796 SX operations for ``dynamics``; folding -g into a_0 instead costs a
        second acceleration pass and, for g alone, a second RNEA)."""
        return self.rnea(q_dot, None, gravity=False, v=v) + self.gravity()

    def crba(self) -> cs.SX:
        """M (nv x nv), symmetric positive definite (CRBA; composite inertias in joint frames)."""
        Ic = self.composite_inertias()
        M = cs.SX.zeros(self.n, self.n)
        for i in range(self.n, 0, -1):
            F = Ic[i].times(self.S[i])
            ki = self._vidx(i)
            M[ki, ki] = _dot(self.S[i], F) + self.armature[ki]
            j = i
            while self.parents[j] > 0:
                F = self.liMi[j].act_force(F)
                j = self.parents[j]
                kj = self._vidx(j)
                M[ki, kj] = _dot(self.S[j], F)
                M[kj, ki] = M[ki, kj]
        return M

    def tangent_map(self) -> cs.SX:
        """T(q) (nq x nv) with d/dt q = T q_dot: identity rows, (-sin, cos) for a continuous
        joint."""
        T = cs.SX.zeros(self.robot.nq, self.n)
        for joint in self.robot.joints:
            if joint.kind == "continuous":
                T[joint.idx_q, joint.idx_v] = -self.q[joint.idx_q + 1]
                T[joint.idx_q + 1, joint.idx_v] = self.q[joint.idx_q]
            else:
                T[joint.idx_q, joint.idx_v] = 1
        return T


@dataclass(frozen=True)
class OperationalSpace:
    """Operational-space model of the operational frame (000 Eq. 13; Khatib 1987), LWA
    coordinates at the frame origin, for a robot with nv >= 6 and J of full row rank:

    M = L L^T (``M_chol``), W = L^-1 J^T (nv x 6), so that J M^-1 x = W^T (L^-1 x) costs one
    forward substitution; Lambda_inv = W^T W = J M^-1 J^T (= Phi^r of 004), Lambda_0 (Eq. 13) =
    Lambda_inv^-1 (6 x 6); bias = J M^-1 h - J'q_dot (6), the frame's acceleration at tau = 0
    with the sign flipped, so that mu_p = mu_0 + p_0 = Lambda_0 bias and Lambda_0 thetadot +
    mu_p + f_c = f when tau = J^T f. ``lambda_times(x)`` = Lambda_0 x by two triangular solves
    (no inverse is formed unless ``Lambda_0`` itself is used); ``pivot_ratio``: smallest
    relative Cholesky pivot of M and of Lambda_inv.
    """

    J: cs.SX
    M_chol: Cholesky
    W: cs.SX
    Lambda_inv: cs.SX
    Lambda_inv_chol: Cholesky
    bias: cs.SX
    pivot_ratio: cs.SX

    def lambda_times(self, x: cs.SX) -> cs.SX:
        """Lambda_0 x (6 x k)."""
        return self.Lambda_inv_chol.solve(x)

    @property
    def Lambda_0(self) -> cs.SX:
        return self.Lambda_inv_chol.inverse()

    @property
    def mu_p(self) -> cs.SX:
        return self.lambda_times(self.bias)

    def J_Minv(self, x: cs.SX) -> cs.SX:
        """J M^-1 x (6 x k) = W^T L^-1 x."""
        return cs.mtimes(self.W.T, self.M_chol.solve_lower(x))

    def torque(self, f: cs.SX, tau_0: cs.SX) -> cs.SX:
        """tau = J^T f + (1 - J^T Jbar^T) tau_0 (nv), Jbar = M^-1 J^T Lambda_0 the dynamically
        consistent inverse: tau_0 adds only torque that leaves the frame's acceleration
        unchanged (none for nv = 6). Evaluated as J^T (f - Lambda_0 J M^-1 tau_0) + tau_0."""
        return cs.mtimes(self.J.T, f - self.lambda_times(self.J_Minv(tau_0))) + tau_0


def operational_space(sym: SymbolicRobot, q_dot: cs.SX) -> OperationalSpace:
    """Build ``OperationalSpace`` from one expression graph: CRBA, RNEA, J and J'q_dot, then
    Cholesky solves (no explicit inverse of M)."""
    v = sym.velocities(q_dot)
    M = sym.crba()
    h = sym.nonlinear_effects(q_dot, v)
    J = sym.frame_jacobian()
    J_dot_q_dot = sym.frame_jdot_qd(q_dot, v=v)
    M_chol = Cholesky(M)
    W = M_chol.solve_lower(J.T)  # L^-1 J^T, nv x 6
    Lambda_inv = cs.mtimes(W.T, W)
    Lambda_inv_chol = Cholesky(Lambda_inv)
    bias = cs.mtimes(W.T, M_chol.solve_lower(h)) - J_dot_q_dot
    return OperationalSpace(J, M_chol, W, Lambda_inv, Lambda_inv_chol, bias,
                            min_ratio(M_chol.pivot_ratio, Lambda_inv_chol.pivot_ratio))


# --- quantities the derivations share ------------------------------------------------------


def coriolis_matrix(sym: SymbolicRobot, q_dot: cs.SX, M: cs.SX | None = None) -> cs.SX:
    """C(q, q_dot) (nv x nv) in the Christoffel form C_ij = sum_k Gamma_ijk qd_k,
    Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2.

    With K = d(M q_dot)/dq (q_dot held constant) this is C = (M_dot + K - K^T) / 2, hence
    M_dot - 2C = K^T - K is skew-symmetric and C q_dot = h - g.
    """
    M = M if M is not None else sym.crba()
    T = sym.tangent_map()
    M_dot = cs.reshape(cs.jtimes(cs.vec(M), sym.q, cs.mtimes(T, q_dot)), M.shape)
    K = cs.mtimes(cs.jacobian(cs.mtimes(M, q_dot), sym.q), T)
    return (M_dot + K - K.T) / 2


def rpy_from_rotation(R: cs.SX) -> cs.SX:
    """gamma = (roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll) (pinocchio.rpy), pitch in
    [-pi/2, pi/2]; singular (gimbal lock) at pitch = +-pi/2."""
    roll = cs.atan2(R[2, 1], R[2, 2])
    pitch = cs.atan2(-R[2, 0], cs.sqrt(R[2, 1] ** 2 + R[2, 2] ** 2))
    yaw = cs.atan2(R[1, 0], R[0, 0])
    return cs.vertcat(roll, pitch, yaw)


def rpy_rate_matrix(gamma: cs.SX) -> cs.SX:
    """E(gamma) (3x3) with w = E gamma_dot, w the angular velocity in world axes
    (pinocchio.rpy.computeRpyJacobian(gamma, WORLD)); det E = cos(pitch)."""
    cp, sp = cs.cos(gamma[1]), cs.sin(gamma[1])
    cy, sy = cs.cos(gamma[2]), cs.sin(gamma[2])
    return cs.vertcat(
        cs.horzcat(cp * cy, -sy, 0),
        cs.horzcat(cp * sy, cy, 0),
        cs.horzcat(-sp, 0, 1),
    )


def rpy_rate_matrix_inverse(gamma: cs.SX) -> cs.SX:
    """E(gamma)^-1 in closed form (divides by cos(pitch))."""
    cp, sp = cs.cos(gamma[1]), cs.sin(gamma[1])
    cy, sy = cs.cos(gamma[2]), cs.sin(gamma[2])
    return cs.vertcat(
        cs.horzcat(cy / cp, sy / cp, 0),
        cs.horzcat(-sy, cy, 0),
        cs.horzcat(cy * sp / cp, sy * sp / cp, 1),
    )


def wrap_angles(x: cs.SX, angles: tuple[bool, ...]) -> cs.SX:
    """x with the entries marked in ``angles`` wrapped to (-pi, pi] by atan2(sin, cos): the
    difference of two angles whatever turn each was measured in (a yaw of 3.15 is read as
    -3.133)."""
    return cs.vertcat(*[cs.atan2(cs.sin(x[i]), cs.cos(x[i])) if angles[i] else x[i]
                        for i in range(x.numel())])


def wrap_margin(x: cs.SX, angles: tuple[bool, ...]) -> cs.SX:
    """1 where every entry of the wrapped ``x`` marked in ``angles`` lies within
    pi - ROTATION_ERROR_MARGIN of 0, else 0 (a pivot term: SINGULAR). At pi the wrap turns an
    error of pi - e into -(pi - e), so a reference half a turn away flips the command between
    two ticks: ur5_figure8's cole_control, yaw error pi -+ 0.01, wrist torques 0.51 -> -0.49
    N m (docs/safety.md). 1 where no entry is an angle."""
    marked = [i for i, a in enumerate(angles) if a]
    if not marked:
        return cs.SX(1)
    return cs.if_else(cs.mmax(cs.fabs(x[marked])) <= cs.pi - ROTATION_ERROR_MARGIN, 1, 0)


def torque_regressor(sym: SymbolicRobot, q_dot: cs.SX, q_ddot: cs.SX) -> cs.SX:
    """Y (nv x 10 n) with tau = Y pi + armature * q_ddot, pi the stacked dynamic parameters of the
    bodies (pinocchio.Inertia.toDynamicParameters order).

    RNEA is linear in the parameters, so Y is the exact Jacobian of RNEA with symbolic inertias.
    """
    pi = cs.SX.sym("pi", 10 * sym.n)
    inertias = [sym.inertia[0]] + [
        Inertia.from_dynamic_parameters(pi[10 * (i - 1) : 10 * i]) for i in range(1, sym.n + 1)
    ]
    tau = sym.rnea(q_dot, q_ddot, inertias=inertias)
    arm = cs.mtimes(cs.diag(sx(sym.armature)), q_ddot)
    return cs.jacobian(tau - arm, pi)


# --- derived functions: each declares its signature once (ports.Signature) --------------------

LWA = "LOCAL_WORLD_ALIGNED at the operational frame, linear first"

PORT_Q = Port("rad|m", "q", "Pinocchio configuration layout: nq entries, (cos, sin) per "
              "continuous joint", "joint configuration, Pinocchio layout (nq; cos, sin per "
              "continuous joint)")
PORT_Q_DOT = Port("rad/s|m/s", "q̇", "d/dt q = T(q) q̇ (T: tangent map, nq x nv)",
                  "joint velocity (nv)")
PORT_Q_DDOT = Port("rad/s^2|m/s^2", "q̈", "q̈ = d/dt q̇", "joint acceleration (nv)")
PORT_TAU = Port("N m|N", "τ", "τ = M q̈ + h", "joint torque/force (nv)")
PORT_TAU_0 = Port("N m|N", "τ_0", "τ = Jᵀ f + (1 − Jᵀ J̄ᵀ) τ_0, J̄ = M⁻¹ Jᵀ Λ_0, (21), 000",
                  "joint torque projected into the dynamically consistent null space "
                  "(redundant arms)")
PORT_M = Port("kg m^2|kg", "M(q)", "τ = M q̈ + h (CRBA)",
              "joint-space inertia matrix, symmetric positive definite")
PORT_H = Port("N m|N", "h(q, q̇)", "h = C q̇ + g", "nonlinear effects (Coriolis, centrifugal, "
              "gravity), as pinocchio.nonLinearEffects")
PORT_G = Port("N m|N", "g(q)", "g = h(q, 0)", "generalized gravity torque")
PORT_OMF = Port("m (translation), 1 (rotation)", "⁰M_f", "p_world = R p_f + p",
                "homogeneous pose of the operational frame in the world, [[R, p], [0, 1]]",
                frame="world")
PORT_J = Port("m/rad|1, 1", "J(q)", "[v; ω] = J q̇", "frame Jacobian, LOCAL_WORLD_ALIGNED, "
              "rows: linear velocity of the frame origin, angular velocity (world axes)",
              frame=LWA)
PORT_J_DOT_Q_DOT = Port("m/s^2, rad/s^2", "J̇ q̇", "J̇ q̇ = [a; ω̇] at q̈ = 0 (classical "
                        "acceleration, no gravity)", "time variation of J times q_dot: "
                        "classical acceleration of the frame at q_ddot = 0, "
                        "LOCAL_WORLD_ALIGNED", frame=LWA)
PORT_C = Port("N m s|N s", "C(q, q̇)", "C_ij = Σ_k Γ_ijk q̇_k (Christoffel), Ṁ − 2C skew",
              "Coriolis matrix, Christoffel form")
PORT_M_DOT = Port("kg m^2/s|kg/s", "Ṁ", "Ṁ = C + Cᵀ", "time derivative of M along q_dot")
PORT_X = Port("m, rad", "X = [x; γ]", "R = Rz(γ3) Ry(γ2) Rx(γ1), 001 Sec. 2",
              "frame position (world) and roll-pitch-yaw angles gamma, "
              "R = Rz(gamma3) Ry(gamma2) Rx(gamma1)", frame="world")
PORT_P = Port("1", "P", "Y = P Ẋ", "maps Xdot to the frame twist [v; w] (world axes)",
              frame="from Xdot (world, roll-pitch-yaw rates) to " + LWA)
PORT_J_A = Port("m/rad|1, 1", "J_A", "Ẋ = J_A q̇", "analytical Jacobian P^-1 J",
                frame="rows: world position, roll-pitch-yaw angles")
PORT_Y = Port("(N m|N)/kg, (N m|N)/(kg m), (N m|N)/(kg m^2) for the columns m, m c, I of "
              "each body", "Y(q, q̇, q̈)", "τ = Y π", "joint-torque regressor over the 10 "
              "dynamic parameters per body (m, m c, I about the joint frame origin)",
              frame="parameters in each body's joint frame")


# --- torque commands: saturation and the safe torque (docs/safety.md) ------------------------

DEFAULT_DAMPING_RATE = 20.0
"""1/s: the default joint damping of tau_safe, D_i = 20/s * M_ii(q_neutral), a velocity time
constant of about 50 ms per joint (D_i / M_ii; M_ii varies by a factor of a few with q), far
from the sampled damper's stability limit D dt / M < 2 at 1 kHz (0.02)."""

PORT_TAU_PREV = Port("N m|N", "τ_prev", "|τ − τ_prev| ≤ r Δt (torque_rate_limit r)",
                     "the torque command of the previous tick (rate limit)")
PORT_DT_RATE = Port("s", "Δt", "|τ − τ_prev| ≤ r Δt", "sample time of the control loop",
                    checks=("range",), bounds=DT_RANGE)
PORT_TAU_UNSATURATED = Port("N m|N", "τ", "the law's torque before saturation",
                            "the torque command before the effort (and rate) limits")
PORT_TAU_SAFE = Port("N m|N", "τ_safe", "τ_safe = g(q) − D q̇",
                     "safe torque: gravity compensation and joint damping; kept (the only "
                     "output) when the call is refused and q, q_dot are valid",
                     checks=("safe",))


def effort_limits(task: Task) -> tuple[float, ...]:
    """Per velocity index, the effort limit of each joint: the task's [robot] effort_limits,
    else the URDF's (0 or missing: none, inf)."""
    robot = task.robot
    override = dict(task.effort_limits)
    limits = []
    for joint in robot.joints:
        urdf = float(robot.model.effortLimit[joint.idx_v])
        limits.append(override.get(joint.name, urdf if urdf > 0 else float("inf")))
    return tuple(limits)


def joint_damping(task: Task) -> tuple[float, ...]:
    """Per velocity index, D_i of tau_safe: the task's [robot] damping (one number, or per
    joint), else DEFAULT_DAMPING_RATE * M_ii at the neutral configuration."""
    robot = task.robot
    M = pin.crba(robot.model, robot.model.createData(), pin.neutral(robot.model))
    default = [DEFAULT_DAMPING_RATE * float(M[j.idx_v, j.idx_v]) for j in robot.joints]
    if isinstance(task.damping, float):
        return tuple(task.damping for _ in robot.joints)
    given = dict(task.damping or ())
    return tuple(given.get(j.name, d) for j, d in zip(robot.joints, default, strict=True))


PORT_TAU_SAFE_NO_GRAVITY = Port("N m|N", "τ_safe", "τ_safe = − D q̇ (the robot adds g(q)), "
                                "clipped to −L − g .. L − g",
                                "safe torque without gravity (gravity_in_torque = false): "
                                "joint damping only, the robot adds g(q), clipped so that "
                                "tau_safe + g is within the effort limits; kept (the only output) "
                                "when the call is refused and q, q_dot are valid",
                                checks=("safe",))
PORT_G_ADDED = Port("N m|N", "g(q)", "τ + g(q) = the total joint torque",
                    "gravity torque the robot adds to tau (gravity_in_torque = false, "
                    "libfranka's convention); the effort limits bound tau + g; zero on a "
                    "refusal (dynamics' g is always there)")


def gravity_torque(robot: Robot, q: cs.SX) -> cs.SX:
    """g(q) (nv) = h(q, 0), the generalized gravity torque (pinocchio.computeGeneralizedGravity),
    from the composite inertias (``SymbolicRobot.gravity``: shared with the CRBA of a function
    that forms M, and cheaper than an RNEA even alone, panda 111 against 214 SX operations)."""
    return SymbolicRobot(robot, q).gravity()


def safe_torque(robot: Robot, q: cs.SX, q_dot: cs.SX, damping: tuple[float, ...],
                limits: tuple[float, ...] | None = None) -> cs.SX:
    """tau_safe = g(q) - D q_dot (gravity compensation with joint damping); with ``limits``
    (nv effort limits L, gravity_in_torque = false, for a robot that adds g(q) itself:
    libfranka) - D q_dot clipped to -L - g(q) .. L - g(q) where L is finite, so that the total
    tau_safe + g the robot applies is within the limits, as tau's (the wrapper's later clip
    to +-L cannot do that: it has no g on a refusal)."""
    damper = cs.SX(np.array(damping)) * q_dot
    g = gravity_torque(robot, q)
    if limits is None:
        return g - damper
    safe = [-damper[k] if not np.isfinite(L) else cs.fmin(cs.fmax(-damper[k], -L - g[k]), L - g[k])
            for k, L in enumerate(limits)]
    return cs.vertcat(*safe)


def _without_gravity(port: Port) -> Port:
    """``port`` of a torque command that the robot completes with g(q) (libfranka: "desired
    torque without gravity"): the description and equation say so, manifest and header too."""
    return dataclasses.replace(
        port, equation=f"{port.equation}, minus g(q): the robot adds gravity",
        description=f"{port.description}, WITHOUT gravity (gravity_in_torque = false): the "
                    "robot adds g(q), output g")


def torque_command(sig: Signature, task: Task, q: cs.SX, q_dot: cs.SX, tau: cs.SX, port: Port
                   ) -> None:
    """Declare a joint torque command ``tau`` (checked ``saturate`` against the task's effort
    limits and, with a torque_rate_limit, the inputs ``tau_prev`` and ``dt``), then
    ``tau_unsaturated`` (the same expression: the wrapper clips ``tau`` only) and
    ``tau_safe`` = g(q) - D q_dot, the output a refusal keeps (docs/safety.md).

    With ``[robot] gravity_in_torque = false`` (libfranka's convention, docs/integration.md)
    every torque omits g(q): tau = tau_law - g(q), tau_unsaturated likewise, tau_safe = - D q_dot
    clipped to -L - g .. L - g (in the kernel: a refusal has no g), the extra output ``g`` =
    g(q), and the effort limits bound the total tau + g (the wrapper clips tau to -L - g ..
    L - g; the rate limit acts on tau, as libfranka's limitRate)."""
    nv = task.robot.nv
    if task.torque_rate_limit is not None:
        if not sig.has_input("tau_prev"):
            sig.input("tau_prev", nv, PORT_TAU_PREV)
        if not sig.has_input("dt"):
            sig.input("dt", 1, PORT_DT_RATE)
    damping = joint_damping(task)
    limited = dataclasses.replace(port, checks=port.checks + ("saturate",),
                                  limits=effort_limits(task), rate_limit=task.torque_rate_limit)
    if task.gravity_in_torque:
        sig.output("tau", tau, limited)
        sig.output("tau_unsaturated", tau, PORT_TAU_UNSATURATED)
        sig.output("tau_safe", safe_torque(task.robot, q, q_dot, damping), PORT_TAU_SAFE)
        return
    g = gravity_torque(task.robot, q)
    sig.output("tau", tau - g, _without_gravity(dataclasses.replace(limited, limit_offset="g")))
    sig.output("tau_unsaturated", tau - g, _without_gravity(PORT_TAU_UNSATURATED))
    sig.output("tau_safe", safe_torque(task.robot, q, q_dot, damping, effort_limits(task)),
               PORT_TAU_SAFE_NO_GRAVITY)
    sig.output("g", g, PORT_G_ADDED)


def applied_torque(sig: Signature, task: Task, q: cs.SX, tau: cs.SX) -> cs.SX:
    """The total joint torque (gravity included) the robot applies when the wrapper sends the
    command of the law's total torque ``tau`` (declared by ``torque_command`` on ``sig``): the
    wrapper's clip in the kernel, the same arithmetic (docs/safety.md, "Saturation"): the
    command (tau, or tau - g with gravity_in_torque = false) first to tau_prev +- r dt (a
    torque_rate_limit), then to +-L (-L - g .. L - g), plus g again where the robot adds it.
    Equal to ``tau`` (a select) where nothing clips."""
    limits = np.array(effort_limits(task))
    g = cs.SX.zeros(tau.numel()) if task.gravity_in_torque else gravity_torque(task.robot, q)
    command = tau - g
    clipped = command
    if task.torque_rate_limit is not None:
        window = task.torque_rate_limit * sig.symbol("dt")
        tau_prev = sig.symbol("tau_prev")
        clipped = cs.fmin(cs.fmax(clipped, tau_prev - window), tau_prev + window)
    rows = []
    for k in range(tau.numel()):
        v = clipped[k]
        if np.isfinite(limits[k]):
            v = cs.fmin(cs.fmax(v, -float(limits[k]) - g[k]), float(limits[k]) - g[k])
        rows.append(cs.if_else(v == command[k], tau[k], v + g[k]))
    return cs.vertcat(*rows)


TWICE_INVERTED = 1.0
"""p of |tau| ~ pivot_ratio^-p for a law that inverts its Jacobian twice (J^-1 and the J^-1 J_dot
J^-1 of q_ddot, or the pseudo-inverse's derivative of 002's passivity laws): measured 0.98-1.13
(tests/safety_probe.py --exponents: 001's cole_control and tick_001 on the UR5, 003's four on
the UR5, 002's passivity laws on the 3-joint UR5 and the 7-joint Panda), against 0.42-0.57 for
the laws that invert Lambda^-1 = J M^-1 J^T once."""


def inverted_twice_exponent(task: Task) -> float:
    """The pivot output's exponent of 001's and 003's laws: TWICE_INVERTED where the 6 x nv
    frame Jacobian is square (nv = 6: J^-1 itself), 1/2 on a redundant arm (the Panda's 003
    force_control: 0.50, its pseudo-inverse weighted by M^-1)."""
    return TWICE_INVERTED if task.robot.nv == 6 else 0.5


def adaptation_gate(task: Task, tau: cs.SX, pivot: cs.SX,
                    near: float = NEAR_SINGULAR_THRESHOLD) -> cs.SX:
    """1 where an adaptive law may update its estimate this tick, else 0: the pivot ratio is
    not below ``near`` (the law's near-singular threshold: contract.near_singular_threshold of
    its exponent) and the law's torque ``tau`` (gravity included) is within
    every finite effort limit (the wrapper's clip leaves it unchanged; the rate limit aside).

    The estimate's rate carries the same amplification as the torque near a singularity (J_A⁻ᵀ
    or Y ∝ 1/ratio, paper 002 (41), (66)), and the z_next of a degraded call is kept: one tick at
    ratio 3e-6 moved π̂ by 770 and, carried back to a regular state, the law then asked 4.4e3
    N m against 11 (docs/safety.md). Frozen adaptation on a saturated tick is also the usual
    anti-windup of an adaptive law (the estimate does not learn from a torque never applied)."""
    limits = np.array(effort_limits(task))
    finite = np.isfinite(limits)
    inside = pivot >= near
    if finite.any():
        excess = cs.fabs(tau[np.flatnonzero(finite).tolist()]) - sx(limits[finite])
        inside = cs.logic_and(inside, cs.mmax(excess) <= 0)
    return cs.if_else(inside, 1, 0)


def integral_hold(task: Task, z: cs.SX, z_plus: cs.SX, torque_per_z: cs.SX) -> cs.SX:
    """z_next of a force integrator with anti-windup (conditional integration, docs/safety.md
    "Anti-windup"): entry i takes the step z_plus_i where the integral term's own torque
    torque_per_z[:, i] z_plus_i (nv, e.g. J^T (N_i + Lambda_0 Phi_e N_i) k_i for 000's Fig. 5,
    ``general_contact.contact_force_torque``) is within every finite effort limit L_j, or where
    the step does not grow |z_i| (|z_plus_i| <= |z_i|); else it keeps z_i, or 0 where the step
    crosses zero (an impulsive error larger than |z_i| plus the bound: the held value then has
    the sign the integral is leaving). From inside, |z_i| never exceeds the bound

        |z_i| <= min_j L_j / |torque_per_z[j, i]|
        (000 on a rigid environment: |k_i z_i| <= min_j L_j / |(J^T N_i)_j|),

    the largest force along column i that the joints can produce on their own before one of
    them is at its limit: beyond it the integral asks for a force no joint can give (contact
    lost, an unreachable force reference) and would wind up (panda_rod's force_loop fed one
    measurement for 2000 ticks: |z| 0.82 -> 55 N s). Inside the bound z_next = z_plus exactly
    (a select, no arithmetic on z_plus). No division: an entry of torque_per_z may be 0."""
    limits = np.array(effort_limits(task))
    finite = np.flatnonzero(np.isfinite(limits)).tolist()
    if not finite:
        return z_plus
    return _held(z, z_plus, lambda i: cs.mmax(cs.fabs(torque_per_z[finite, i] * z_plus[i])
                                              - sx(limits[finite])) > 0)


def _held(z: cs.SX, z_plus: cs.SX, beyond: Callable[[int], cs.SX]) -> cs.SX:
    """Entry i: z_i (0 where the step crosses zero) where ``beyond(i)`` and the step grows
    |z_i|, else z_plus_i (a select)."""
    rows = []
    for i in range(z.numel()):
        outside = beyond(i)
        grows = cs.fabs(z_plus[i]) > cs.fabs(z[i])
        held = cs.if_else(z[i] * z_plus[i] < 0, 0, z[i])
        rows.append(cs.if_else(cs.logic_and(outside, grows), held, z_plus[i]))
    return cs.vertcat(*rows)


def saturation_hold(task: Task, tau: cs.SX, z: cs.SX, z_plus: cs.SX) -> cs.SX:
    """z_next of a force integrator whose torque map is not formed (002's passivity laws:
    lambda_2 int(Delta f) enters the reference velocity r (42), then C r, B r' and k_D e):
    conditional integration on the law's torque ``tau`` (gravity included) itself. On a tick
    where tau exceeds a finite effort limit L_j (the wrapper clips it: the integral does not
    act), entry i keeps z_i, or 0 where the step crosses zero, if the step grows |z_i|; else,
    and within the limits, z_next = z_plus exactly. No finite limit: z_plus (no bound)."""
    limits = np.array(effort_limits(task))
    finite = np.flatnonzero(np.isfinite(limits)).tolist()
    if not finite:
        return z_plus
    beyond = cs.mmax(cs.fabs(tau[finite]) - sx(limits[finite])) > 0
    return _held(z, z_plus, lambda i: beyond)


def build_dynamics(robot: Robot) -> Derived:
    """dynamics(q[nq], q_dot[nv]) -> (M[nv x nv], h[nv], g[nv], oMf[4x4], J[6 x nv],
    J_dot_q_dot[6]).

    M: joint-space inertia (CRBA); h = C(q, q_dot) q_dot + g(q) (pinocchio.nonLinearEffects);
    g: gravity torque; oMf: homogeneous pose of the operational frame; J: frame Jacobian,
    LOCAL_WORLD_ALIGNED, linear rows first; J_dot_q_dot = J' q_dot in the same frame.
    """
    sig = Signature("dynamics")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    sym = SymbolicRobot(robot, q)
    v = sym.velocities(q_dot)
    sig.output("M", sym.crba(), PORT_M)
    sig.output("h", sym.nonlinear_effects(q_dot, v), PORT_H)
    sig.output("g", sym.gravity(), PORT_G)
    sig.output("oMf", sym.frame_placement().homogeneous(), PORT_OMF)
    sig.output("J", sym.frame_jacobian(), PORT_J)
    sig.output("J_dot_q_dot", sym.frame_jdot_qd(q_dot, v=v), PORT_J_DOT_Q_DOT)
    return sig.function()


def build_inverse_dynamics(robot: Robot) -> Derived:
    """inverse_dynamics(q[nq], q_dot[nv], q_ddot[nv]) -> tau[nv] = M q_ddot + h (RNEA,
    pinocchio.rnea)."""
    sig = Signature("inverse_dynamics")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    q_ddot = sig.input("q_ddot", robot.nv, PORT_Q_DDOT)
    sig.output("tau", SymbolicRobot(robot, q).rnea(q_dot, q_ddot), PORT_TAU)
    return sig.function()


def build_coriolis(robot: Robot) -> Derived:
    """coriolis(q[nq], q_dot[nv]) -> (C[nv x nv], M_dot[nv x nv]): Christoffel-form Coriolis matrix
    and dM/dt along q_dot (M_dot = C + C^T)."""
    sig = Signature("coriolis")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    coriolis = coriolis_matrix(SymbolicRobot(robot, q), q_dot)
    sig.output("C", coriolis, PORT_C)
    sig.output("M_dot", coriolis + coriolis.T, PORT_M_DOT)
    return sig.function()


def build_euler_pose(robot: Robot) -> Derived:
    """euler_pose(q[nq]) -> (X[6], P[6x6], J_A[6 x nv]).

    X = [x; gamma]: frame origin in the world and roll-pitch-yaw angles (``rpy_from_rotation``);
    P = blockdiag(1, E(gamma)) maps Xdot to the LOCAL_WORLD_ALIGNED twist, Y = P Xdot (papers 001,
    003); J_A = P^-1 J the analytical Jacobian, Xdot = J_A q_dot. Singular at pitch = +-pi/2.
    """
    sig = Signature("euler_pose")
    q = sig.input("q", robot.nq, PORT_Q)
    sym = SymbolicRobot(robot, q)
    oMf = sym.frame_placement()
    gamma = rpy_from_rotation(oMf.R)
    Pinv = cs.diagcat(cs.SX.eye(3), rpy_rate_matrix_inverse(gamma))
    sig.output("X", cs.vertcat(oMf.p, gamma), PORT_X)
    sig.output("P", cs.diagcat(cs.SX.eye(3), rpy_rate_matrix(gamma)), PORT_P)
    sig.output("J_A", cs.mtimes(Pinv, sym.frame_jacobian()), PORT_J_A)
    return sig.function()


def build_regressor(robot: Robot) -> Derived:
    """regressor(q[nq], q_dot[nv], q_ddot[nv]) -> Y[nv x 10 nv]
    (pinocchio.computeJointTorqueRegressor)."""
    sig = Signature("regressor")
    q = sig.input("q", robot.nq, PORT_Q)
    q_dot = sig.input("q_dot", robot.nv, PORT_Q_DOT)
    q_ddot = sig.input("q_ddot", robot.nv, PORT_Q_DDOT)
    sig.output("Y", torque_regressor(SymbolicRobot(robot, q), q_dot, q_ddot), PORT_Y)
    return sig.function()


PORT_LAMBDA_0O = Port("kg, kg m, kg m^2", "Λ_0o", "Fig. 5, 000: Λ_0o = X I_o Xᵀ, "
                      "X = diag(R, R)", "spatial inertia of the held object (the task's "
                      "[robot.payload]) at the operational frame's origin, world axes: "
                      "[[m 1, -m [c]x], [m [c]x, I_c - m [c]x [c]x]], c = R com",
                      frame=LWA)
PORT_W_GRAVITY = Port("N, N m", "w_o", "w_o = [m g; (R com) x m g]", "wrench of gravity on "
                      "the held object about the operational frame's origin, world axes "
                      "(the arm holds the object at rest with -w_o)", frame=LWA)


def payload_inertia(payload: Payload, R: cs.SX) -> cs.SX:
    """Λ_0o (6 x 6): the payload's spatial inertia (mass m, com c_f and I_c about the com, in
    operational-frame coordinates) at the frame origin in world axes, linear first:
    X I_f Xᵀ with I_f = [[m 1, -m [c_f]x], [m [c_f]x, I_c - m [c_f]x [c_f]x]], X = diag(R, R)
    (Featherstone (2.63); pinocchio.Inertia.se3Action(SE3(R, 0)).matrix())."""
    c = cs.mtimes(R, sx(np.reshape(payload.com, (3, 1))))
    cx = cs.skew(c)
    I_c = cs.mtimes(cs.mtimes(R, sx(np.asarray(payload.inertia, dtype=float))), R.T)
    m = payload.mass
    return cs.vertcat(cs.horzcat(m * cs.SX.eye(3), -m * cx),
                      cs.horzcat(m * cx, I_c - m * cs.mtimes(cx, cx)))


def frame_dofs(robot: Robot) -> int:
    """The degrees of freedom that move the operational frame: the nv of the joints on its
    chain from the root (model.supports of its parent joint), the most J's rank can reach."""
    model = robot.model
    support = model.supports[model.frames[robot.frame_id].parentJoint]
    return sum(model.joints[j].nv for j in support if j > 0)


def requires_operational_space(task: Task, fn: str) -> None:
    """The precondition of every function that factorises Λ_0⁻¹ = J M⁻¹ Jᵀ (6 x 6, the
    operational-space inertia of (13), 000; (13), 004; (8), 003): nv >= 6 joints, else J has
    rank nv < 6 and Λ_0⁻¹ is singular at every configuration (the call would return
    STATUS_SINGULAR on every tick); ``TaskError`` naming 'codegen.functions' and ``fn``. The
    same where fewer than 6 of the nv degrees of freedom move the operational frame (a frame on
    the fixed base, J = 0, or on a branch: a finger, a torso), which J's rank cannot exceed."""
    robot = task.robot
    if robot.nv < 6:
        raise TaskError(f"{task.functions_field}: '{fn}' needs nv >= 6 joints (J M^-1 J^T, "
                        f"6 x 6, must be invertible); the robot has nv = {robot.nv}")
    moving = frame_dofs(robot)
    if moving < 6:
        raise TaskError(f"{task.functions_field}: '{fn}' needs 6 degrees of freedom moving the "
                        f"operational frame '{robot.frame}' (J M^-1 J^T, 6 x 6, must be "
                        f"invertible); {moving} of the robot's nv = {robot.nv} move it")


def requires_payload(task: Task) -> None:
    """The precondition of ``payload``: a [robot.payload] table."""
    if task.robot.payload is None:
        raise TaskError(f"{task.functions_field}: 'payload' needs a [robot.payload] table")


def build_payload(task: Task) -> Derived:
    """payload(q[nq]) -> (Lambda_0o[6x6], w_gravity[6]): the held object's spatial inertia at
    the operational frame, LWA (``payload_inertia``; the input Lambda_0o of force_loop, Fig. 5,
    000) and gravity's wrench on it, from the task's [robot.payload]; force_loop keeps
    Lambda_0o as an input for a payload that changes at run time."""
    robot = task.robot
    payload = robot.payload
    if payload is None:
        raise TaskError("payload needs a [robot.payload] table")
    sig = Signature("payload")
    q = sig.input("q", robot.nq, PORT_Q)
    R = SymbolicRobot(robot, q).frame_placement().R
    g = sx(np.asarray(robot.model.gravity.linear, dtype=float).reshape(3, 1)) * payload.mass
    c = cs.mtimes(R, sx(np.reshape(payload.com, (3, 1))))
    sig.output("Lambda_0o", payload_inertia(payload, R), PORT_LAMBDA_0O)
    sig.output("w_gravity", cs.vertcat(g, cs.cross(c, g)), PORT_W_GRAVITY)
    return sig.function()


def on_robot(builder: Callable[[Robot], Derived]) -> Callable[[Task], Derived]:
    """A robot-only builder as a task builder (these functions need only ``task.robot``)."""
    def build(task: Task) -> Derived:
        return builder(task.robot)
    return build


DERIVATIONS = (
    Derivation("dynamics", on_robot(build_dynamics), __name__),
    Derivation("inverse_dynamics", on_robot(build_inverse_dynamics), __name__),
    Derivation("coriolis", on_robot(build_coriolis), __name__),
    Derivation("euler_pose", on_robot(build_euler_pose), __name__),
    Derivation("regressor", on_robot(build_regressor), __name__),
    Derivation("payload", build_payload, __name__, requires_payload),
)
