"""A robot in contact with an environment body (papers 000 and 004), frictionless unless a
vertex has friction.

The robot (a Pinocchio model, payload included) touches one environment body through
face-vertex contacts (``Vertex``: a vertex fixed to the operational frame on a face fixed to
the environment, 000 Fig. 1). The body is fixed or moves with its own dynamics
(``Environment``; ``TranslatingEnvironment``: a prismatic mass-spring-damper); its coordinates
s (ne) are the plant state's y. Each vertex is a Pinocchio frame: its constraint row
n^T J_c(q) and drift n^T a_c(q, q_dot, 0) come from ``getFrameJacobian`` and
``getFrameClassicalAcceleration``, and the constrained dynamics is the KKT system

    [ M     0      Jn^T ] [q_ddot]   [ tau - h                           ]
    [ 0     M_e   -W^T  ] [s_ddot] = [ F_e(t, s, s_dot)                  ]
    [ Jn   -W      0    ] [alpha ]   [ -drift - 2 w_b g_dot - w_b^2 g    ]

(Jn: rows n_i^T J_ci; W: rows n_i^T D with D (3 x ne) the faces' translation per unit s;
g: gaps; Baumgarte stabilisation with natural frequency w_b on the integrated trajectory only,
``solve(..., stabilize=False)`` gives the exact instantaneous dynamics for checks).
alpha_i >= 0 is the force the robot applies to face i along n_i. A vertex can be released at
``release_time`` (the face is withdrawn).

A vertex with friction (``Vertex.mu``, ``Vertex.viscous``) applies, besides alpha_i n_i, the
tangential force alpha_i mu_i t_i + c_i v_t,i along its slip v_t,i (the vertex's velocity
relative to the face, less its part along n_i; t_i = v_t,i / sqrt(|v_t,i|^2 + v_s^2), a
Coulomb law regularised below the slip speed v_s = ``Vertex.slip_speed``): linear in alpha
at a given state, so the KKT system keeps its form with n_i^T Jc_i replaced by
(n_i + mu_i t_i)^T Jc_i in the force columns (the constraint rows stay along n_i) and
c_i Jc_i^T v_t,i moved to the right-hand side; f_c then holds the friction too.

``FrameContactPlant`` is the contact of 000 given by its wrench basis N (6 x r) at the
operational frame, fixed in the tool or in the world: the velocity constraint N(q)^T theta = 0
(theta = J q_dot, LWA), differentiated, with the first-order stabilisation -w_b N^T theta:

    [ M      J^T N ] [q_ddot]   [ tau - h                                        ]
    [ N^T J  0     ] [alpha ] = [ -N^T J_dot q_dot - N_dot^T theta - w_b N^T theta ]

f_c = N alpha is the wrench the robot applies (N and N m).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin

from .integrator import State


@dataclass(frozen=True)
class Vertex:
    """A vertex at ``position`` (operational-frame coordinates, m) on a face with unit
    ``normal`` (world axes, the direction in which the robot pushes); released at
    ``release_time`` (s); friction along its slip (module docstring): Coulomb ``mu`` (-),
    regularised below ``slip_speed`` (m/s), and ``viscous`` (N s/m)."""

    position: Sequence[float] | np.ndarray
    normal: Sequence[float] | np.ndarray
    release_time: float = float("inf")
    mu: float = 0.0
    viscous: float = 0.0
    slip_speed: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("mu", "viscous"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"Vertex.{name} must be >= 0, got {getattr(self, name)}")
        if not self.slip_speed > 0.0:
            raise ValueError(f"Vertex.slip_speed must be > 0, got {self.slip_speed}")


class Environment(Protocol):
    """The faces' body, with coordinates s (``dim``): M_e s_ddot = F_e(t, s, s_dot) +
    D^T sum_i alpha_i n_i; the faces translate by D s (D: ``translation``, 3 x dim). In the
    coordinates of 000 Eq. (14): v_e (6), a_e = Phi_e f_c + b_e (6 x 6, 6)."""

    @property
    def dim(self) -> int: ...

    def mass_matrix(self) -> np.ndarray: ...

    def generalized_force(self, t: float, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray: ...

    def translation(self) -> np.ndarray: ...

    def v_e(self, s_dot: np.ndarray) -> np.ndarray: ...

    def a_e(self, s_ddot: np.ndarray) -> np.ndarray: ...

    def Phi_e(self) -> np.ndarray: ...

    def b_e(self, t: float, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class TranslatingEnvironment:
    """The faces' fixture: ``mass`` (kg) on a prismatic slide along the unit ``direction``
    (world), spring ``stiffness`` (N/m) and damper ``damping`` (N s/m) to the ground, external
    ``force(t)`` (N): m s'' + c s' + k s = sum_i alpha_i n_i . d + F(t) (s: 1).

    000 Eq. (14): v_e = w s', Phi_e = w w^T / m (rank 1), b_e = w (F - k s - c s') / m with
    w = [d; 0]."""

    mass: float
    stiffness: float
    damping: float
    direction: Sequence[float] | np.ndarray
    force: Callable[[float], float] = field(default=lambda t: 0.0)
    dim: int = 1

    @property
    def w(self) -> np.ndarray:
        d = np.asarray(self.direction, dtype=float)
        return np.concatenate([d / np.linalg.norm(d), np.zeros(3)])

    def mass_matrix(self) -> np.ndarray:
        return np.array([[self.mass]])

    def generalized_force(self, t: float, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray:
        return np.array([self.force(t) - self.stiffness * s[0] - self.damping * s_dot[0]])

    def translation(self) -> np.ndarray:
        return self.w[:3, None]

    def v_e(self, s_dot: np.ndarray) -> np.ndarray:
        return self.w * s_dot[0]

    def a_e(self, s_ddot: np.ndarray) -> np.ndarray:
        return self.w * s_ddot[0]

    def Phi_e(self) -> np.ndarray:
        return np.outer(self.w, self.w) / self.mass

    def b_e(self, t: float, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray:
        return self.w * self.generalized_force(t, s, s_dot)[0] / self.mass


@dataclass(frozen=True)
class ContactDynamics:
    """Instantaneous constrained dynamics: q_ddot (nv), s_ddot (ne), contact force magnitudes
    alpha (N, one per vertex, 0 when released), the contact wrench f_c (6, LWA at the
    operational frame; the vertices' friction included) and the frame's classical
    acceleration theta_dot = J q_ddot + J_dot q_dot (6)."""

    q_ddot: np.ndarray
    s_ddot: np.ndarray
    alpha: np.ndarray
    f_c: np.ndarray
    frame_acceleration: np.ndarray


class ContactPlant:
    """Robot ``model`` (operational frame ``frame``) touching ``vertices``; the environment is
    fixed (``environment=None``, y empty) or an ``Environment`` (y = s). The touch points are
    taken at ``reference``: gaps are measured from there."""

    y_model: pin.Model | None = None

    def __init__(self, model: pin.Model, frame: str, vertices: Sequence[Vertex],
                 reference: State, environment: Environment | None = None,
                 baumgarte: float = 50.0):
        self.model = model.copy()
        self.frame_id = self.model.getFrameId(frame)
        op = self.model.frames[self.frame_id]
        self.vertices = list(vertices)
        self.normals = [np.asarray(v.normal, float) / np.linalg.norm(v.normal)
                        for v in self.vertices]
        self.vertex_ids = []
        for i, vertex in enumerate(self.vertices):
            placement = op.placement * pin.SE3(np.eye(3), np.asarray(vertex.position, float))
            self.vertex_ids.append(self.model.addFrame(
                pin.Frame(f"hybridgen_vertex_{i}", op.parentJoint, placement,
                          pin.FrameType.OP_FRAME)))
        self.data = self.model.createData()
        self.environment = environment
        self.D = environment.translation() if environment else np.zeros((3, 0))
        self.baumgarte = baumgarte
        pin.framesForwardKinematics(self.model, self.data, reference.q)
        self._touch = [self.data.oMf[f].translation.copy() for f in self.vertex_ids]
        self._s0 = np.asarray(reference.y, dtype=float)

    def active(self, t: float) -> list[int]:
        return [i for i, v in enumerate(self.vertices) if t < v.release_time]

    def _separation(self, x: State, i: int) -> float:
        """n_i . (c_i - c_i0 - D (s - s0)) from the frame placements already in ``data``."""
        return float(self.normals[i] @ (self.data.oMf[self.vertex_ids[i]].translation
                                        - self._touch[i] - self.D @ (x.y - self._s0)))

    def gaps(self, t: float, x: State) -> np.ndarray:
        """n_i . (c_i - c_i0 - D (s - s0)) (m) for the active vertices (0 on the constraint)."""
        pin.framesForwardKinematics(self.model, self.data, x.q)
        return np.array([self._separation(x, i) for i in self.active(t)])

    def separation(self, x: State, i: int) -> float:
        """Signed distance (m) of vertex i from its face, released or not (negative: the
        vertex has moved off the face, against n_i)."""
        pin.framesForwardKinematics(self.model, self.data, x.q)
        return self._separation(x, i)

    def solve(self, t: float, x: State, tau: np.ndarray, stabilize: bool = True
              ) -> ContactDynamics:
        """The KKT system of the module docstring at (t, x) under tau (nv)."""
        model, data = self.model, self.data
        q, v = x.q, x.v
        nv = model.nv
        pin.computeAllTerms(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros(nv))
        pin.updateFramePlacements(model, data)
        active = self.active(t)
        r = len(active)
        env = self.environment
        ne = env.dim if env else 0
        Jn = np.zeros((r, nv))
        drift = np.zeros(r)
        W = np.zeros((r, ne))
        directions = np.zeros((r, 3))  # n_i + mu_i t_i: the force per unit alpha_i
        viscous = np.zeros((r, 3))  # c_i v_t,i
        Jf = np.zeros((r, nv))
        tau_viscous = np.zeros(nv)
        for row, i in enumerate(active):
            fid, n, vertex = self.vertex_ids[i], self.normals[i], self.vertices[i]
            Jc = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            ac = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            Jn[row] = n @ Jc
            drift[row] = n @ ac.linear
            W[row] = n @ self.D
            slip = Jc @ v - (self.D @ x.y_dot if env else 0.0)  # relative to the face
            slip = slip - n * (n @ slip)
            directions[row] = n + vertex.mu * slip / np.hypot(np.linalg.norm(slip),
                                                               vertex.slip_speed)
            viscous[row] = vertex.viscous * slip
            Jf[row] = directions[row] @ Jc
            tau_viscous += Jc.T @ viscous[row]
        size = nv + ne + r
        K = np.zeros((size, size))
        rhs = np.zeros(size)
        K[:nv, :nv] = data.M
        K[:nv, nv + ne:] = Jf.T
        K[nv + ne:, :nv] = Jn
        rhs[:nv] = tau - data.nle - tau_viscous
        if env:
            K[nv:nv + ne, nv:nv + ne] = env.mass_matrix()
            K[nv:nv + ne, nv + ne:] = -(directions @ self.D).T
            K[nv + ne:, nv:nv + ne] = -W
            rhs[nv:nv + ne] = (env.generalized_force(t, x.y, x.y_dot)
                               + self.D.T @ viscous.sum(axis=0))
        rhs[nv + ne:] = -drift
        if stabilize and r:
            g = np.array([self._separation(x, i) for i in active])
            g_dot = Jn @ v - W @ x.y_dot
            rhs[nv + ne:] -= 2.0 * self.baumgarte * g_dot + self.baumgarte ** 2 * g
        sol = np.linalg.solve(K, rhs)
        alpha = np.zeros(len(self.vertices))
        alpha[active] = sol[nv + ne:]
        o = data.oMf[self.frame_id].translation
        f_c = np.zeros(6)
        for row, i in enumerate(active):
            arm = data.oMf[self.vertex_ids[i]].translation - o
            force = alpha[i] * directions[row] + viscous[row]
            f_c += np.concatenate([force, np.cross(arm, force)])
        J = pin.getFrameJacobian(model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        a0 = pin.getFrameClassicalAcceleration(model, data, self.frame_id,
                                               pin.LOCAL_WORLD_ALIGNED).vector
        return ContactDynamics(sol[:nv], sol[nv:nv + ne], alpha, f_c, J @ sol[:nv] + a0)

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        dyn = self.solve(t, x, tau)
        return dyn.q_ddot, dyn.s_ddot

def measured_wrench(dyn: ContactDynamics, Lambda_0o: np.ndarray) -> np.ndarray:
    """What a wrist sensor between the arm and the held object reads once the object's gravity
    and velocity-product terms are compensated (000 Fig. 5): f_c + Lambda_0o theta_dot (6)."""
    return dyn.f_c + Lambda_0o @ dyn.frame_acceleration


def object_inertia(payload_inertia: pin.Inertia, R: np.ndarray) -> np.ndarray:
    """Lambda_0o (6 x 6): the held object's spatial inertia (given in operational-frame
    coordinates) expressed LWA at the operational frame with orientation R."""
    return np.asarray(payload_inertia.se3Action(pin.SE3(R, np.zeros(3))).matrix())


class FrameContactPlant:
    """Robot ``model`` whose operational ``frame`` is constrained by N^T theta = 0, N (6 x r):
    ``normals`` given in the frame's own axes (``in_frame``: N = diag(R, R) N_0) or at the
    world origin (N = [[1, 0], [-[o]x, 1]] N_0, o the frame's origin); fixed environment
    (y empty)."""

    y_model: pin.Model | None = None

    def __init__(self, model: pin.Model, frame: str, normals: np.ndarray, in_frame: bool,
                 baumgarte: float = 50.0):
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(frame)
        self.N0 = np.asarray(normals, dtype=float)
        self.in_frame = in_frame
        self.baumgarte = baumgarte

    def _basis(self, R: np.ndarray, o: np.ndarray, v: np.ndarray, w: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """N and N_dot (6 x r) for the frame's axes R, origin o, velocity v and rate w."""
        X, X_dot = np.zeros((6, 6)), np.zeros((6, 6))
        if self.in_frame:
            X[:3, :3] = X[3:, 3:] = R
            X_dot[:3, :3] = X_dot[3:, 3:] = pin.skew(w) @ R
        else:
            X[:3, :3] = X[3:, 3:] = np.eye(3)
            X[3:, :3] = -pin.skew(o)
            X_dot[3:, :3] = -pin.skew(v)
        return X @ self.N0, X_dot @ self.N0

    def solve(self, t: float, x: State, tau: np.ndarray, stabilize: bool = True
              ) -> ContactDynamics:
        """The KKT system of the module docstring at x under tau (nv)."""
        model, data, fid = self.model, self.data, self.frame_id
        nv, r = model.nv, self.N0.shape[1]
        pin.computeAllTerms(model, data, x.q, x.v)
        pin.forwardKinematics(model, data, x.q, x.v, np.zeros(nv))
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        a0 = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        theta = J @ x.v
        oMf = data.oMf[fid]
        N, N_dot = self._basis(oMf.rotation, oMf.translation, theta[:3], theta[3:])
        K = np.zeros((nv + r, nv + r))
        K[:nv, :nv] = data.M
        K[:nv, nv:] = J.T @ N
        K[nv:, :nv] = N.T @ J
        rhs = np.concatenate([tau - data.nle, -N.T @ a0 - N_dot.T @ theta])
        if stabilize:
            rhs[nv:] -= self.baumgarte * (N.T @ theta)
        sol = np.linalg.solve(K, rhs)
        alpha = sol[nv:]
        return ContactDynamics(sol[:nv], np.zeros(0), alpha, N @ alpha, J @ sol[:nv] + a0)

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        return self.solve(t, x, tau).q_ddot, x.y_dot

    def constraint_rate(self, x: State) -> np.ndarray:
        """N(q)^T theta (r): zero on the constraint."""
        pin.forwardKinematics(self.model, self.data, x.q, x.v)
        pin.updateFramePlacements(self.model, self.data)
        theta = pin.getFrameVelocity(self.model, self.data, self.frame_id,
                                     pin.LOCAL_WORLD_ALIGNED).vector
        oMf = self.data.oMf[self.frame_id]
        return self._basis(oMf.rotation, oMf.translation, theta[:3], theta[3:])[0].T @ theta
