"""A robot in contact with a dynamic environment (paper 003, De Luca and Manes, Eqs. (1)-(9)).

The environment has coordinates s = (s_D, s_K) (e = d + k <= 6, dynamic first; the paper
writes them K first) that give the operational frame's pose p = (position, rpy gamma,
R = Rz(gamma_3) Ry(gamma_2) Rx(gamma_1), ``pin.rpy``) from the environment's side,
p = Gamma(s) (9), and its twist v = [v_lin; omega] (LWA, world axes) as v = T(s) s_dot with
T = G(Gamma) dGamma/ds, G = diag(I_3, E(gamma)), omega = E gamma_dot (5). s_D carry the
environment's inertia B_E(s_D) and forces n_E(s_D, s_D_dot); s_K are massless and frictionless
(no work is done on them: T_K^T F = 0). F (6) is the wrench [force; moment] the robot's frame
exerts ON the environment, LWA at the frame's origin, so the robot feels -F:

    B(q) q_ddot + n(q, q_dot) = u - J^T F                      (8a)
    B_E(s_D) s_D_ddot + n_E(s_D, s_D_dot) = T_D^T F            (8b)
    0 = T_K^T F
    J q_ddot + J_dot q_dot = T s_ddot + T_dot s_dot - 2 w_b (J q_dot - T s_dot) - w_b^2 e

the last being (9) differentiated twice with Baumgarte stabilisation (``baumgarte`` w_b, on
the integrated trajectory only; ``solve(..., stabilize=False)`` is the exact instantaneous
dynamics) of the pose error e = [o_f - o_Gamma; log3(R_f R_Gamma^T)] (an SO(3) log in world
axes, so angles never wrap). One linear system in (q_ddot, s_ddot, F), with B_bar =
blkdiag(B_E, 0_k):

    [ B    0       J^T  ] [q_ddot]   [ u - n                                        ]
    [ 0    B_bar  -T^T  ] [s_ddot] = [ -n_E ; 0_k                                   ]
    [ J   -T       0    ] [F     ]   [ T_dot s_dot - J_dot q_dot - 2 w_b e' - w_b^2 e ]

It is nonsingular when B and B_E are positive definite, T (6 x e) has full column rank e and
J (6 x nv) full row rank 6: from K x = 0, F^T J B^-1 J^T F = -b_D^T B_E b_D forces J^T F = 0,
so F = 0, q_ddot = 0 and T s_ddot = 0, so s_ddot = 0. (Rank 6 of [J T] with rank e of T is the
exact condition; this plant asks for rank 6 of J, a robot that reaches every twist of its
frame, and raises a ValueError naming the rank otherwise.)

J is Pinocchio's frame Jacobian (LOCAL_WORLD_ALIGNED, linear rows first) and J_dot q_dot the
frame's classical acceleration at q_ddot = 0; B and n come from ``computeAllTerms``. The
environment is any ``DynamicEnvironment`` (numbers only); ``Crank`` and ``SpringPlate`` are
two concrete ones. The plant state is ``State(q, v, y=s, y_dot=s_dot)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

from .integrator import State
from .robot import RobotPlant


class DynamicEnvironment(Protocol):
    """Paper 003's environment in numbers: ``d`` dynamic and ``k`` kinematic coordinates
    (s = (s_D, s_K), e = d + k <= 6); the frame's pose Gamma(s) = (position, rpy) (6), T(s)
    (6 x e, [v_lin; omega_world] = T s_dot), T_dot s_dot (6), the inertia B_E(s_D) (d x d,
    symmetric positive definite) and the generalized forces n_E(s_D, s_D_dot) (d) of (8b)."""

    @property
    def d(self) -> int: ...

    @property
    def k(self) -> int: ...

    def pose(self, s: np.ndarray) -> np.ndarray: ...

    def T(self, s: np.ndarray) -> np.ndarray: ...

    def T_dot_s_dot(self, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray: ...

    def B_E(self, s_D: np.ndarray) -> np.ndarray: ...

    def n_E(self, s_D: np.ndarray, s_D_dot: np.ndarray) -> np.ndarray: ...


# --- two concrete environments ----------------------------------------------------------------


@dataclass(frozen=True)
class Crank:
    """A crank of inertia ``inertia`` I_c (kg m^2) about the fixed vertical world axis through
    ``centre`` c, viscous friction ``friction`` b_c (N m s/rad), a torsion spring ``stiffness``
    k_c (N m/rad) towards ``rest`` (rad); the handle at radius ``radius`` rho, free to turn in
    the gripper about the world vertical. s_D = theta (crank angle), s_K = psi (handle turn):

        Gamma(theta, psi) = (c_x + rho cos theta, c_y + rho sin theta, c_z, g1, g2, g3 + psi)

    with (g1, g2, g3) = ``rpy`` (the gripper's fixed roll, pitch, yaw offsets), so
    R = Rz(psi) R0: T_D = [rho (-sin theta, cos theta, 0); 0], T_K = [0; e_z];
    B_E = I_c, n_E = b_c theta_dot + k_c (theta - rest)."""

    centre: Sequence[float] | np.ndarray
    radius: float
    inertia: float
    rpy: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    friction: float = 0.0
    stiffness: float = 0.0
    rest: float = 0.0

    @property
    def d(self) -> int:
        return 1

    @property
    def k(self) -> int:
        return 1

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.inertia <= 0:
            raise ValueError(f"Crank: radius and inertia must be positive, got "
                             f"{self.radius}, {self.inertia}")
        if np.shape(self.centre) != (3,) or np.shape(self.rpy) != (3,):
            raise ValueError("Crank: centre and rpy must have 3 entries each")

    @classmethod
    def at(cls, pose: pin.SE3, radius: float, inertia: float, theta0: float = 0.0,
           **kwargs: float) -> Crank:
        """The crank whose handle is at ``pose`` for s = (theta0, 0):
        c = o - rho (cos theta0, sin theta0, 0), rpy = rpy(R)."""
        o = np.asarray(pose.translation, dtype=float)
        centre = o - radius * np.array([np.cos(theta0), np.sin(theta0), 0.0])
        return cls(centre, radius, inertia, np.asarray(pin.rpy.matrixToRpy(pose.rotation)),
                   **kwargs)

    def pose(self, s: np.ndarray) -> np.ndarray:
        theta, psi = s
        c, g = np.asarray(self.centre, float), np.asarray(self.rpy, float)
        return np.array([c[0] + self.radius * np.cos(theta), c[1] + self.radius * np.sin(theta),
                         c[2], g[0], g[1], g[2] + psi])

    def T(self, s: np.ndarray) -> np.ndarray:
        theta = s[0]
        T = np.zeros((6, 2))
        T[:3, 0] = self.radius * np.array([-np.sin(theta), np.cos(theta), 0.0])
        T[5, 1] = 1.0
        return T

    def T_dot_s_dot(self, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray:
        theta, theta_dot = s[0], s_dot[0]
        a = np.zeros(6)
        a[:3] = -self.radius * theta_dot**2 * np.array([np.cos(theta), np.sin(theta), 0.0])
        return a

    def B_E(self, s_D: np.ndarray) -> np.ndarray:
        return np.array([[self.inertia]])

    def n_E(self, s_D: np.ndarray, s_D_dot: np.ndarray) -> np.ndarray:
        return np.array([self.friction * s_D_dot[0] + self.stiffness * (s_D[0] - self.rest)])

    def potential(self, s_D: np.ndarray) -> float:
        """The spring's energy 1/2 k_c (theta - rest)^2 (J)."""
        return 0.5 * self.stiffness * float(s_D[0] - self.rest) ** 2


def _axis_angle(n: np.ndarray, angle: float) -> np.ndarray:
    return np.asarray(pin.exp3(n * angle))


@dataclass(frozen=True)
class SpringPlate:
    """A plate of mass ``mass`` m_p on a spring ``stiffness`` k_p (N/m) and damper ``damping``
    b_p (N s/m) along the fixed world unit ``normal`` n, at rest (gravity included in the
    spring's preload) at ``origin`` x0; the tool face slides and turns on it without friction.
    s_D = plate displacement along n, s_K = (a1, a2, phi): the in-plane coordinates along
    e1, e2 (e1 = the unit of ``tangent`` - its n part, e2 = n x e1) and the turn about n:

        position = x0 + s_D n + a1 e1 + a2 e2,   R = Rot(n, phi) R0,   gamma = rpy(R)

    (R0 from ``rpy``). Then omega = n phi_dot whatever n, so T = [[n e1 e2 0]; [0 0 0 n]] is
    constant and T_dot s_dot = 0. For n = e_z the rotation about n is a change of yaw:
    gamma = (g1, g2, g3 + phi) exactly; for any other n, gamma is Pinocchio's
    ``matrixToRpy`` of R (wrapped to (-pi, pi], which only the pose's R is built from).
    B_E = m_p, n_E = b_p s_D_dot + k_p s_D."""

    origin: Sequence[float] | np.ndarray
    normal: Sequence[float] | np.ndarray
    mass: float
    stiffness: float
    damping: float = 0.0
    rpy: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    tangent: Sequence[float] | np.ndarray = (1.0, 0.0, 0.0)

    @property
    def d(self) -> int:
        return 1

    @property
    def k(self) -> int:
        return 3

    def __post_init__(self) -> None:
        if self.mass <= 0:
            raise ValueError(f"SpringPlate: mass must be positive, got {self.mass}")
        if np.shape(self.origin) != (3,) or np.shape(self.normal) != (3,) \
                or np.shape(self.rpy) != (3,) or np.shape(self.tangent) != (3,):
            raise ValueError("SpringPlate: origin, normal, rpy and tangent need 3 entries each")
        if np.linalg.norm(self.normal) < 1e-12:
            raise ValueError("SpringPlate: the normal is zero")
        n = self.n
        t = np.asarray(self.tangent, float)
        if np.linalg.norm(t - (t @ n) * n) < 1e-9:
            raise ValueError("SpringPlate: the tangent is parallel to the normal")

    @classmethod
    def at(cls, pose: pin.SE3, normal: Sequence[float] | np.ndarray, mass: float,
           stiffness: float, **kwargs: object) -> SpringPlate:
        """The plate through ``pose`` at s = 0: x0 = o, rpy = rpy(R)."""
        return cls(np.asarray(pose.translation, dtype=float), normal, mass, stiffness,
                   rpy=np.asarray(pin.rpy.matrixToRpy(pose.rotation)),
                   **kwargs)  # type: ignore[arg-type]

    @property
    def n(self) -> np.ndarray:
        n = np.asarray(self.normal, dtype=float)
        return n / np.linalg.norm(n)

    @property
    def e1(self) -> np.ndarray:
        n, t = self.n, np.asarray(self.tangent, dtype=float)
        t = t - (t @ n) * n
        return t / np.linalg.norm(t)

    @property
    def e2(self) -> np.ndarray:
        return np.cross(self.n, self.e1)

    def pose(self, s: np.ndarray) -> np.ndarray:
        n = self.n
        position = (np.asarray(self.origin, float) + s[0] * n + s[1] * self.e1
                    + s[2] * self.e2)
        if np.allclose(n, [0.0, 0.0, 1.0], rtol=0.0, atol=1e-15):
            rpy = np.asarray(self.rpy, float) + np.array([0.0, 0.0, s[3]])
        else:
            R0 = pin.rpy.rpyToMatrix(np.asarray(self.rpy, float))
            rpy = np.asarray(pin.rpy.matrixToRpy(_axis_angle(n, s[3]) @ R0))
        return np.concatenate([position, rpy])

    def T(self, s: np.ndarray) -> np.ndarray:
        T = np.zeros((6, 4))
        T[:3, 0], T[:3, 1], T[:3, 2], T[3:, 3] = self.n, self.e1, self.e2, self.n
        return T

    def T_dot_s_dot(self, s: np.ndarray, s_dot: np.ndarray) -> np.ndarray:
        return np.zeros(6)

    def B_E(self, s_D: np.ndarray) -> np.ndarray:
        return np.array([[self.mass]])

    def n_E(self, s_D: np.ndarray, s_D_dot: np.ndarray) -> np.ndarray:
        return np.array([self.damping * s_D_dot[0] + self.stiffness * s_D[0]])

    def potential(self, s_D: np.ndarray) -> float:
        """The spring's energy 1/2 k_p s_D^2 (J)."""
        return 0.5 * self.stiffness * float(s_D[0]) ** 2


# --- the coupled plant ------------------------------------------------------------------------


@dataclass(frozen=True)
class CoupledDynamics:
    """The solution of the module's linear system: q_ddot (nv), s_ddot (e), the wrench F (6,
    the robot on the environment, LWA at the frame) and the frame's classical acceleration
    J q_ddot + J_dot q_dot (6)."""

    q_ddot: np.ndarray
    s_ddot: np.ndarray
    F: np.ndarray
    frame_acceleration: np.ndarray


def _check(name: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise ValueError(f"{name} has shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} is not finite: {array}")
    return array


class CoupledPlant:
    """Robot (``robot``: a ``RobotPlant`` or a Pinocchio model) whose operational ``frame`` is
    held at Gamma(s) of the dynamic environment ``env`` (paper 003 (8), (9)); the state is
    ``State(q, v, y=s, y_dot=s_dot)`` (s = (s_D, s_K)), the input the joint torques u (nv).
    ``rank_tolerance``: the smallest admissible ratio of J's (and T's) smallest to largest
    singular value."""

    y_model: pin.Model | None = None

    def __init__(self, robot: RobotPlant | pin.Model, env: DynamicEnvironment, frame: str,
                 baumgarte: float = 50.0, rank_tolerance: float = 1e-8):
        self.model = robot.model if isinstance(robot, RobotPlant) else robot
        if not self.model.existFrame(frame):
            raise ValueError(f"the robot has no frame '{frame}'")
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(frame)
        d, k = int(env.d), int(env.k)
        if d < 0 or k < 0 or d + k > 6:
            raise ValueError(f"the environment needs d, k >= 0 and e = d + k <= 6, got d = {d}, "
                             f"k = {k}")
        self.env, self.d, self.k, self.e = env, d, k, d + k
        self.baumgarte = baumgarte
        self.rank_tolerance = rank_tolerance

    # --- the environment, checked ------------------------------------------------------------

    def Gamma(self, s: np.ndarray) -> pin.SE3:
        """Gamma(s) as a placement (R from the rpy, pin.rpy convention)."""
        p = _check("Gamma(s)", self.env.pose(s), (6,))
        return pin.SE3(pin.rpy.rpyToMatrix(p[3:]), p[:3])

    def T(self, s: np.ndarray) -> np.ndarray:
        """T(s) (6 x e); a ValueError if it has not full column rank."""
        T = _check("T(s)", self.env.T(s), (6, self.e))
        if self.e:
            sv = np.linalg.svd(T, compute_uv=False)
            if sv[-1] <= self.rank_tolerance * max(sv[0], 1.0):
                raise ValueError(f"T(s) has not full column rank {self.e} at s = {s} "
                                 f"(singular values {sv})")
        return T

    def _environment(self, s: np.ndarray, s_dot: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """T, T_dot s_dot, B_E, n_E at (s, s_dot), shapes checked, B_E SPD."""
        d = self.d
        T = self.T(s)
        Tds = _check("T_dot_s_dot", self.env.T_dot_s_dot(s, s_dot), (6,))
        B_E = _check("B_E(s_D)", self.env.B_E(s[:d]), (d, d))
        n_E = _check("n_E(s_D, s_D_dot)", self.env.n_E(s[:d], s_dot[:d]), (d,))
        if d:
            if not np.allclose(B_E, B_E.T, rtol=1e-12, atol=1e-14):
                raise ValueError(f"B_E(s_D) is not symmetric: {B_E}")
            try:
                np.linalg.cholesky(B_E)
            except np.linalg.LinAlgError:
                raise ValueError(f"B_E(s_D) is not positive definite: {B_E}") from None
        return T, Tds, B_E, n_E

    def _state(self, x: State) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        m = self.model
        return (_check("q", x.q, (m.nq,)), _check("v", x.v, (m.nv,)),
                _check("s (the state's y)", x.y, (self.e,)),
                _check("s_dot (the state's y_dot)", x.y_dot, (self.e,)))

    # --- the robot (Pinocchio) ---------------------------------------------------------------

    def kinematics(self, q: np.ndarray, v: np.ndarray
                   ) -> tuple[pin.SE3, np.ndarray, np.ndarray]:
        """The frame's placement, J (6 x nv, LWA) and J_dot q_dot (6, the classical frame
        acceleration at q_ddot = 0); also leaves B and n in ``data`` (computeAllTerms)."""
        model, data, fid = self.model, self.data, self.frame_id
        pin.computeAllTerms(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        a0 = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        return data.oMf[fid].copy(), np.array(J), np.array(a0)

    def _check_rank(self, J: np.ndarray, q: np.ndarray) -> None:
        sv = np.linalg.svd(J, compute_uv=False)
        if sv.size < 6 or sv[5] <= self.rank_tolerance * sv[0]:
            raise ValueError(
                f"the robot's frame Jacobian has rank < 6 at q = {q} (singular values {sv}): "
                "the coupled system (8)-(9) needs J of full row rank 6")

    def pose_error(self, x: State) -> np.ndarray:
        """[o_f - o_Gamma; log3(R_f R_Gamma^T)] (6: m, rad): zero on the constraint (9)."""
        q, v, s, _ = self._state(x)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self._pose_error(self.data.oMf[self.frame_id], self.Gamma(s))

    @staticmethod
    def _pose_error(oMf: pin.SE3, target: pin.SE3) -> np.ndarray:
        return np.concatenate([oMf.translation - target.translation,
                               pin.log3(oMf.rotation @ target.rotation.T)])

    def velocity_error(self, x: State) -> np.ndarray:
        """J q_dot - T s_dot (6): zero on the constraint (9)."""
        q, v, s, s_dot = self._state(x)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        return J @ v - self.T(s) @ s_dot

    # --- the dynamics -------------------------------------------------------------------------

    def solve(self, x: State, tau: np.ndarray, stabilize: bool = True) -> CoupledDynamics:
        """The linear system of the module docstring at x under the joint torques tau (nv)."""
        q, v, s, s_dot = self._state(x)
        nv, d, e = self.model.nv, self.d, self.e
        u = _check("tau", tau, (nv,))
        oMf, J, Jdqd = self.kinematics(q, v)
        self._check_rank(J, q)
        T, Tds, B_E, n_E = self._environment(s, s_dot)
        K = np.zeros((nv + e + 6, nv + e + 6))
        K[:nv, :nv] = self.data.M
        K[:nv, nv + e:] = J.T
        K[nv:nv + d, nv:nv + d] = B_E
        K[nv:nv + e, nv + e:] = -T.T
        K[nv + e:, :nv] = J
        K[nv + e:, nv:nv + e] = -T
        rhs = np.zeros(nv + e + 6)
        rhs[:nv] = u - self.data.nle
        rhs[nv:nv + d] = -n_E
        rhs[nv + e:] = Tds - Jdqd
        if stabilize:
            w = self.baumgarte
            rhs[nv + e:] -= (2.0 * w * (J @ v - T @ s_dot)
                             + w**2 * self._pose_error(oMf, self.Gamma(s)))
        sol = np.linalg.solve(K, rhs)
        q_ddot = sol[:nv]
        return CoupledDynamics(q_ddot, sol[nv:nv + e], sol[nv + e:], J @ q_ddot + Jdqd)

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(q_ddot, s_ddot): the ``System`` that ``simulate`` integrates."""
        dyn = self.solve(x, tau)
        return dyn.q_ddot, dyn.s_ddot

    def wrench(self, x: State, tau: np.ndarray, stabilize: bool = True) -> np.ndarray:
        """F (6): the wrench the robot's frame exerts on the environment, LWA at the frame."""
        return self.solve(x, tau, stabilize).F

    # --- initial conditions -------------------------------------------------------------------

    def place(self, q: np.ndarray, s_guess: np.ndarray | None = None, iterations: int = 50,
              tolerance: float = 1e-12) -> np.ndarray:
        """s (e) with Gamma(s) = the frame's placement at q: Gauss-Newton on the SE(3) error
        (s += T^+ e) from ``s_guess`` (zeros by default); a ValueError if the pose is not
        reached (the environment's Gamma does not pass through it)."""
        q = _check("q", q, (self.model.nq,))
        s = (np.zeros(self.e) if s_guess is None
             else _check("s_guess", s_guess, (self.e,)).copy())
        pin.framesForwardKinematics(self.model, self.data, q)
        oMf = self.data.oMf[self.frame_id].copy()
        error = self._pose_error(oMf, self.Gamma(s))
        for _ in range(iterations):
            if np.linalg.norm(error) < tolerance:
                return s
            s = s + np.linalg.lstsq(self.T(s), error, rcond=None)[0]
            error = self._pose_error(oMf, self.Gamma(s))
        if np.linalg.norm(error) < 1e3 * tolerance:
            return s
        raise ValueError(f"the frame's pose at q = {q} is not on the environment's Gamma(s): "
                         f"residual {np.linalg.norm(error):.3e} after {iterations} iterations "
                         f"(s = {s})")

    def consistent_state(self, q: np.ndarray, v: np.ndarray,
                         s_guess: np.ndarray | None = None) -> State:
        """State(q, v', s, s_dot) on the constraint (9): s from ``place``, s_dot = T^+ J v
        (least squares) and v' = v - J^+ (J v - T s_dot), so that J v' = T s_dot."""
        q = _check("q", q, (self.model.nq,))
        v = _check("v", v, (self.model.nv,))
        s = self.place(q, s_guess)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        self._check_rank(J, q)
        T = self.T(s)
        s_dot = np.linalg.lstsq(T, J @ v, rcond=None)[0]
        v = v - np.linalg.pinv(J) @ (J @ v - T @ s_dot)
        return State(q.copy(), v, s, s_dot)
