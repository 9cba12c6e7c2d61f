"""A robot in frictionless contact with its environment, simulated from Pinocchio numerics.

The plant of papers 000 and 004: the robot (a Pinocchio model, payload included) touches one
environment body through face-vertex contacts (``Vertex``: a vertex fixed to the operational
frame on a face fixed to the environment, 000 Fig. 1). The environment body is either fixed or
a rigid fixture on a prismatic mass-spring-damper (``TranslatingEnvironment``). Nothing here
uses the derived model: each vertex is a Pinocchio frame, its constraint row n^T J_c(q) and
drift n^T a_c(q, q_dot, 0) come from ``getFrameJacobian`` and ``getFrameClassicalAcceleration``,
and the constrained dynamics is the KKT system

    [ M     0      Jn^T ] [q_ddot  ]   [ tau - h                     ]
    [ 0     m_e   -w^T  ] [sdd  ] = [ F(t) - k s - c sd           ]
    [ Jn   -w      0    ] [alpha]   [ -drift - 2 zeta w_b gd - w_b^2 g ]

(Jn: rows n_i^T J_ci, w_i = n_i . d_e, g: gaps, Baumgarte stabilisation with natural frequency
w_b on the integrated trajectory only; ``solve(..., stabilize=False)`` gives the exact
instantaneous dynamics for checks). alpha_i >= 0 is the force the robot applies to face i along
n_i. A vertex can be released at ``release_time`` (the face is withdrawn). Integration: RK4 with
the torque held over the sample (zero-order hold).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .simulate import zero_order_hold


@dataclass(frozen=True)
class Vertex:
    """A vertex at ``position`` (operational-frame coordinates) on a face with unit ``normal``
    (world axes, the direction in which the robot pushes); released at ``release_time``."""

    position: Sequence[float]
    normal: Sequence[float]
    release_time: float = float("inf")


@dataclass(frozen=True)
class TranslatingEnvironment:
    """The faces' fixture: mass ``mass`` on a prismatic slide along the unit ``direction``
    (world), spring ``stiffness`` and damper ``damping`` to the ground, external ``force(t)``:
    m sdd + c sd + k s = sum_i alpha_i n_i . d + F(t).

    In the coordinates of 000 Eq. (14): v_e = w sd, a_e = Phi_e f_c + b_e with w = [d; 0],
    Phi_e = w w^T / m (rank 1) and b_e = w (F - k s - c sd) / m."""

    mass: float
    stiffness: float
    damping: float
    direction: Sequence[float]
    force: Callable[[float], float] = field(default=lambda t: 0.0)

    @property
    def w(self) -> np.ndarray:
        d = np.asarray(self.direction, dtype=float)
        return np.concatenate([d / np.linalg.norm(d), np.zeros(3)])

    def Phi_e(self) -> np.ndarray:
        return np.outer(self.w, self.w) / self.mass

    def b_e(self, t: float, s: float, sd: float) -> np.ndarray:
        return self.w * (self.force(t) - self.stiffness * s - self.damping * sd) / self.mass

    def v_e(self, sd: float) -> np.ndarray:
        return self.w * sd


@dataclass
class PlantState:
    """Robot configuration q (nq) and velocity v (nv); environment position s and velocity sd
    (zero for a fixed environment)."""

    q: np.ndarray
    v: np.ndarray
    s: float = 0.0
    sd: float = 0.0


@dataclass(frozen=True)
class Dynamics:
    """Instantaneous constrained dynamics: q_ddot, sdd, contact force magnitudes alpha (one per
    vertex, 0 when released), the contact wrench f_c (6, LWA at the operational frame) and the
    operational frame's classical acceleration thetadot = J q_ddot + J'q_dot."""

    q_ddot: np.ndarray
    sdd: float
    alpha: np.ndarray
    f_c: np.ndarray
    frame_acceleration: np.ndarray


class ContactPlant:
    """Robot ``model`` (operational frame ``frame``) touching ``vertices``; the environment is
    fixed (``environment=None``) or a ``TranslatingEnvironment``. The vertex touch points are
    taken at ``reference`` (the initial state): gaps are measured from there."""

    def __init__(self, model: pin.Model, frame: str, vertices: Sequence[Vertex],
                 reference: PlantState, environment: TranslatingEnvironment | None = None,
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
        self.baumgarte = baumgarte
        self._touch = [self._vertex_position(reference.q, i) for i in range(len(self.vertices))]
        self._s0 = reference.s

    def _vertex_position(self, q: np.ndarray, i: int) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.vertex_ids[i]].translation.copy()

    def active(self, t: float) -> list[int]:
        return [i for i, v in enumerate(self.vertices) if t < v.release_time]

    def gaps(self, t: float, state: PlantState) -> np.ndarray:
        """n_i . (c_i - c_i0 - d s) for the active vertices (0 on the constraint)."""
        pin.framesForwardKinematics(self.model, self.data, state.q)
        return self._gaps(t, state)

    def separation(self, state: PlantState, i: int) -> float:
        """Signed distance n_i . (c_i - c_i0 - d s) of vertex i from its face, released or
        not (negative: the vertex has moved off the face, against n_i)."""
        pin.framesForwardKinematics(self.model, self.data, state.q)
        d = self.environment.w[:3] if self.environment else np.zeros(3)
        return float(self.normals[i] @ (self.data.oMf[self.vertex_ids[i]].translation
                                        - self._touch[i] - d * (state.s - self._s0)))

    def _gaps(self, t: float, state: PlantState) -> np.ndarray:
        """``gaps`` from the frame placements already in ``self.data``."""
        d = self.environment.w[:3] if self.environment else np.zeros(3)
        return np.array([self.normals[i] @ (self.data.oMf[self.vertex_ids[i]].translation
                                            - self._touch[i] - d * (state.s - self._s0))
                         for i in self.active(t)])

    def solve(self, t: float, state: PlantState, tau: np.ndarray,
              stabilize: bool = True) -> Dynamics:
        model, data = self.model, self.data
        q, v = state.q, state.v
        nv = model.nv
        pin.computeAllTerms(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros(nv))
        pin.updateFramePlacements(model, data)
        M, h = data.M, data.nle
        active = self.active(t)
        r = len(active)
        env = self.environment
        ne = 1 if env else 0
        d = env.w[:3] if env else np.zeros(3)
        Jn = np.zeros((r, nv))
        drift = np.zeros(r)
        w = np.zeros(r)
        for row, i in enumerate(active):
            fid, n = self.vertex_ids[i], self.normals[i]
            Jc = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            ac = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            Jn[row] = n @ Jc
            drift[row] = n @ ac.linear
            w[row] = n @ d
        size = nv + ne + r
        K = np.zeros((size, size))
        rhs = np.zeros(size)
        K[:nv, :nv] = M
        K[:nv, nv + ne:] = Jn.T
        K[nv + ne:, :nv] = Jn
        rhs[:nv] = tau - h
        if env:
            K[nv, nv] = env.mass
            K[nv, nv + 1:] = -w
            K[nv + 1:, nv] = -w
            rhs[nv] = env.force(t) - env.stiffness * state.s - env.damping * state.sd
        rhs[nv + ne:] = -drift
        if stabilize and r:
            gd = Jn @ v - w * state.sd
            rhs[nv + ne:] -= 2.0 * self.baumgarte * gd + self.baumgarte ** 2 * self._gaps(t, state)
        x = np.linalg.solve(K, rhs)
        q_ddot, sdd = x[:nv], (float(x[nv]) if env else 0.0)
        alpha = np.zeros(len(self.vertices))
        alpha[active] = x[nv + ne:]
        o = data.oMf[self.frame_id].translation
        f_c = np.zeros(6)
        for i in active:
            arm = data.oMf[self.vertex_ids[i]].translation - o
            f_c += alpha[i] * np.concatenate([self.normals[i], np.cross(arm, self.normals[i])])
        J = pin.getFrameJacobian(model, data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        a0 = pin.getFrameClassicalAcceleration(model, data, self.frame_id,
                                               pin.LOCAL_WORLD_ALIGNED).vector
        return Dynamics(q_ddot, sdd, alpha, f_c, J @ q_ddot + a0)

    def step(self, t: float, state: PlantState, tau: np.ndarray, dt: float) -> PlantState:
        """One RK4 step of length dt with tau held constant."""
        def deriv(tk: float, x: PlantState) -> np.ndarray:
            """(q_dot, q_ddot, sd, sdd) stacked: 2 nv + 2 entries."""
            dyn = self.solve(tk, x, tau)
            return np.concatenate([x.v, dyn.q_ddot, [x.sd, dyn.sdd]])

        nv = self.model.nv

        def advance(k: np.ndarray, h: float) -> PlantState:
            return PlantState(np.asarray(pin.integrate(self.model, state.q, h * k[:nv])),
                              state.v + h * k[nv:2 * nv], state.s + h * float(k[-2]),
                              state.sd + h * float(k[-1]))

        k1 = deriv(t, state)
        k2 = deriv(t + dt / 2, advance(k1, dt / 2))
        k3 = deriv(t + dt / 2, advance(k2, dt / 2))
        k4 = deriv(t + dt, advance(k3, dt))
        return advance((k1 + 2 * k2 + 2 * k3 + k4) / 6, dt)

    def measured_wrench(self, dyn: Dynamics, Lambda_0o: np.ndarray) -> np.ndarray:
        """What a wrist sensor between the arm and the held object reads once the object's
        gravity and velocity-product terms are compensated (000 Fig. 5): f_c + Lambda_0o
        thetadot."""
        return dyn.f_c + Lambda_0o @ dyn.frame_acceleration


def object_inertia(payload_inertia: pin.Inertia, R: np.ndarray) -> np.ndarray:
    """Lambda_0o (6 x 6): the held object's spatial inertia (given in operational-frame
    coordinates) expressed LWA at the operational frame with orientation R."""
    return np.asarray(payload_inertia.se3Action(pin.SE3(R, np.zeros(3))).matrix())


def simulate(plant: ContactPlant, controller: Callable[[float, PlantState], np.ndarray],
             state0: PlantState, dt: float, duration: float) -> list[tuple[float, PlantState]]:
    """``zero_order_hold`` on the contact plant; returns the sampled (t, state) pairs."""
    states = zero_order_hold(lambda t, x, tau: plant.step(t, x, tau, dt), controller, state0,
                             plant.model.nv, dt, duration)
    return [(k * dt, x) for k, x in enumerate(states)]
