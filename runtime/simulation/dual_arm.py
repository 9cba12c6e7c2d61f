"""Paper 000, Sec. 6: two SCARA arms hold one rod through hinges in their grippers.

Numeric Python on Pinocchio (no generated C). Two views of the same workcell:

* the **direct multi-body model** (``Workcell.solve``): one Pinocchio tree, left arm (4) ->
  left hinge (1) -> rod, and right arm (4) -> right hinge (1), q = [q_l, phi_l, q_r, phi_r]
  (10); the loop is closed by welding the right hinge's frame to the rod (6 rows of rank 5:
  with parallel hinge axes one row is redundant, kept out through an SVD) and the rod's ends
  touch two faces (000 Fig. 1, one row n_i^T J_i each). KKT system with Baumgarte terms:

      [ M   C^T ] [q_ddot]   [ tau - h                 ]
      [ C   0   ] [lambda] = [ -drift - 2 w c_dot - w^2 c ]

* the **operational-space model (13) of 000 Sec. 6** (``operational_space``) at the rod, from
  each arm's own URDF model and the rod's inertia, in Plücker coordinates at the workcell
  origin (world axes; the rod's twist theta (6) and its derivative, Pinocchio's WORLD frame).
  Arm i reaches the rod through G_i = [J_i  s_i] (6 x 5: flange Jacobian, hinge twist); its
  inertia at the rod is Lambda_0i = G_i^{+T} E^T M_i E G_i^+ (E = [1_4 0]), its bias
  mu_0i + p_0i = G_i^{+T} E^T h_i - Lambda_0i c_i (c_i = J_dot_i q_dot_i + s_dot_i phi_dot_i),
  its force f_i = G_i^{+T} E^T tau_i; with Lambda_0o the rod's spatial inertia,

      (Lambda_0l + Lambda_0r + Lambda_0o) theta_dot + mu_0 + p_0 + f_c + N_b alpha_b = f  (13)

  f = f_l + f_r the total force of both arms, f_c = f_c1 + f_c2 = N_c alpha. The SCARA arms
  cannot turn the rod about n_b = z x h (h the hinge axis): N_b = [0; n_b] is a structural
  constraint of the workcell with N_b^T theta_dot = N_b^T c_l, like a contact with Phi_e = 0,
  which is why the rod has 5 degrees of freedom.

Distribution of f (``distribute``): the minimum-norm tau = [tau_l; tau_r] (8) with
f_l + f_r = f up to N_b (which the structure carries) and a commanded squeeze along the rod,
u^T (F_l - F_r) / 2 = squeeze (F_i the force part of f_i, u the rod's axis; 0: no squeeze).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .integrator import State

if TYPE_CHECKING:  # the simulation layer reads a parsed task, it does not import derive
    from hybridgen.derive.dual_arm import WorkcellSpec

ROBOTS = Path(__file__).resolve().parents[2] / "tasks" / "robots"
GRAVITY = np.array([0.0, 0.0, -9.81, 0.0, 0.0, 0.0])
SIDES = ("left", "right")


@dataclass(frozen=True)
class RodSpec:
    """The held rod (000 Sec. 6, about 60 cm): ``length`` (m), ``mass`` (kg), ``radius`` (m);
    grips at rod y = +-``grip`` (m), the hinges ``hinge_drop`` (m) below the flanges, turning
    about the flange's x axis; the rod's axis is its y axis, its ends touch faces with world
    ``normals`` (the direction in which the rod pushes, 000 Fig. 1)."""

    length: float = 0.6
    mass: float = 0.5  # solid aluminium, 20 mm diameter
    radius: float = 0.01
    grip: float = 0.2
    hinge_drop: float = 0.05
    normals: tuple[tuple[float, float, float], ...] = ((0.0, 0.3, -1.0), (1.0, -0.2, 0.3))

    def __post_init__(self) -> None:
        for name in ("length", "mass", "radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RodSpec.{name} must be positive, got {getattr(self, name)}")
        if not 0 < self.grip < self.length / 2:
            raise ValueError(f"RodSpec.grip must lie in (0, length/2 = {self.length / 2}) m, "
                             f"got {self.grip}")
        if not self.hinge_drop >= 0:
            raise ValueError(f"RodSpec.hinge_drop must be >= 0 m, got {self.hinge_drop}")
        if len(self.normals) != 2 or any(
                np.shape(n) != (3,) or not np.linalg.norm(n) > 0 for n in self.normals):
            raise ValueError(f"RodSpec.normals must be two non-zero 3-vectors, got {self.normals}")

    @classmethod
    def from_workcell(cls, spec: WorkcellSpec) -> RodSpec:
        """The rod of a task's [[robots]] and [object] (derive/dual_arm.py), where they describe
        this plant's workcell (two hinges about the flanges' x axes, the same drop; grips and
        ends on the rod's y axis, symmetric; a solid cylinder's inertia); else a ValueError
        naming the field."""
        arms, g, p = spec.arms, spec.grips, spec.points
        for i, arm in enumerate(arms):
            if (arm.axis is None or not np.allclose(arm.axis, [1, 0, 0])
                    or not np.allclose(arm.offset[:2], 0) or arm.offset[2] != arms[0].offset[2]):
                raise ValueError(f"robots[{i}]: the plant builds hinges about the flange's x "
                                 "axis, the same drop below both flanges")
        if (len(arms) != 2 or not np.allclose(g[:, [0, 2]], 0) or g[0, 1] != -g[1, 1]
                or not np.allclose(p[:, [0, 2]], 0) or p[0, 1] != -p[1, 1] or p.shape[0] != 2):
            raise ValueError("object.grips, object.contact_points: the plant's rod is gripped "
                             "and touches at symmetric points of its y axis")
        m, I = spec.mass, spec.inertia
        radius = float(np.sqrt(2 * I[1, 1] / m))
        rod = cls(length=2 * abs(float(p[0, 1])), mass=m, radius=radius, grip=float(g[0, 1]),
                  hinge_drop=-float(arms[0].offset[2]),
                  normals=tuple((float(n[0]), float(n[1]), float(n[2])) for n in spec.normals))
        if not np.allclose(np.asarray(rod.inertia().inertia), I, rtol=1e-9, atol=1e-12):
            raise ValueError(f"object.inertia: not the solid cylinder of radius {radius} m "
                             f"the plant builds ({np.diag(rod.inertia().inertia)})")
        return rod

    def inertia(self) -> pin.Inertia:
        m, r, L = self.mass, self.radius, self.length
        ixx = m * (3 * r * r + L * L) / 12
        return pin.Inertia(m, np.zeros(3), np.diag([ixx, m * r * r / 2, ixx]))


def _motion_cross(v: np.ndarray, s: np.ndarray) -> np.ndarray:
    """v x s for motion vectors (linear; angular) (6)."""
    return np.concatenate([np.cross(v[3:], s[:3]) + np.cross(v[:3], s[3:]),
                           np.cross(v[3:], s[3:])])


def _force_cross(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """v x* f for a motion v and a force f (force; moment) (6)."""
    return np.concatenate([np.cross(v[3:], f[:3]),
                           np.cross(v[3:], f[3:]) + np.cross(v[:3], f[:3])])


@dataclass(frozen=True)
class OperationalSpace:
    """(13) of 000 at the rod (Plücker at the origin, world axes): Lambda (6 x 6) and
    mu + p (6) of each part, the arms' G_i (6 x 5), c_i (6), f_i = B_i tau_i (B_i 6 x 4),
    the structural N_b (6 x 1) with its rate term N_b^T c_l, the rod's twist theta (6) and
    axis u (3)."""

    Lambda: dict[str, np.ndarray]
    bias: dict[str, np.ndarray]
    G: dict[str, np.ndarray]
    c: dict[str, np.ndarray]
    B: dict[str, np.ndarray]
    N_b: np.ndarray
    b_rate: float
    theta: np.ndarray
    axis: np.ndarray

    @property
    def Lambda_0(self) -> np.ndarray:
        """Lambda_0 = Lambda_0l + Lambda_0r + Lambda_0o (6 x 6, kg / kg m / kg m^2)."""
        return self.Lambda["left"] + self.Lambda["right"] + self.Lambda["object"]

    @property
    def mu_p(self) -> np.ndarray:
        """mu_0 + p_0 (6, N and N m), summed likewise."""
        return self.bias["left"] + self.bias["right"] + self.bias["object"]

    def force(self, tau: np.ndarray) -> np.ndarray:
        """f = B_l tau_l + B_r tau_r (6) for the workcell torque tau (10, hinges 0)."""
        return self.B["left"] @ tau[:4] + self.B["right"] @ tau[5:9]


@dataclass(frozen=True)
class Dynamics:
    """Instantaneous closed-chain dynamics: q_ddot (10), the rod's spatial acceleration
    theta_dot (6), the contact magnitudes alpha (N, 0 when released) and the loop rows' rank."""

    q_ddot: np.ndarray
    theta_dot: np.ndarray
    alpha: np.ndarray
    loop_rank: int
    grip_wrench: np.ndarray  # 6: the right gripper's wrench on the rod, LWA at its grip point


class Workcell:
    """The two arms (``tasks/robots/scara_{left,right}.urdf``), the hinges and the rod
    (``RodSpec``); ``release_times`` (s) withdraw the faces (contact loss, 000 Fig. 7);
    with ``recontact`` = (gap m, stiffness N/m, damping N s/m) a withdrawn face stops ``gap``
    behind where it was and is hit again (the collisions of Fig. 7): a unilateral, frictionless
    spring-damper face, force k delta + c delta_dot >= 0 for a penetration delta > 0;
    ``flange_mass`` (kg) at each flange, above the sensor, is in the plant's tree only (an
    unmodelled mounting plate: the controllers' models do not have it)."""

    y_model: pin.Model | None = None

    def __init__(self, rod: RodSpec = RodSpec(), release_times: tuple[float, float] = (
            float("inf"), float("inf")), baumgarte: float = 40.0, flange_mass: float = 0.0,
            recontact: tuple[float, float, float] | None = None):
        self.recontact = recontact
        self.rod = rod
        self.release_times = release_times
        self.baumgarte = baumgarte
        self.arms = {s: pin.buildModelFromUrdf(str(ROBOTS / f"scara_{s}.urdf")) for s in SIDES}
        self.arm_data = {s: m.createData() for s, m in self.arms.items()}
        hinge = pin.SE3(np.eye(3), np.array([0.0, 0.0, -rod.hinge_drop]))
        left = self.arms["left"].copy()
        flange = left.frames[left.getFrameId("scara_left_flange")]
        jl = left.addJoint(flange.parentJoint, pin.JointModelRX(), flange.placement * hinge,
                           "hinge_left")
        to_centre = pin.SE3(np.eye(3), np.array([0.0, -rod.grip, 0.0]))
        left.appendBodyToJoint(jl, rod.inertia(), to_centre)
        self.rod_frame = left.addFrame(pin.Frame("rod", jl, to_centre, pin.FrameType.OP_FRAME))
        right_grip = pin.SE3(np.eye(3), np.array([0.0, -2 * rod.grip, 0.0]))
        left.addFrame(pin.Frame("rod_grip_right", jl, right_grip, pin.FrameType.OP_FRAME))
        for i, y in enumerate((rod.length / 2, -rod.length / 2)):
            left.addFrame(pin.Frame(f"rod_end_{i}", jl, to_centre * pin.SE3(
                np.eye(3), np.array([0.0, y, 0.0])), pin.FrameType.OP_FRAME))
        model = pin.appendModel(left, self.arms["right"], 0, pin.SE3.Identity())
        flange = model.frames[model.getFrameId("scara_right_flange")]
        jr = model.addJoint(flange.parentJoint, pin.JointModelRX(), flange.placement * hinge,
                            "hinge_right")
        model.addFrame(pin.Frame("hinge_right_grip", jr, pin.SE3.Identity(),
                                 pin.FrameType.OP_FRAME))
        for s in SIDES:
            fr = model.frames[model.getFrameId(f"scara_{s}_flange")]
            model.inertias[fr.parentJoint] += fr.placement.act(
                pin.Inertia(flange_mass, np.zeros(3), np.eye(3) * 1e-4 * flange_mass))
        self.model = model
        self.data = model.createData()
        self.rod_frame = model.getFrameId("rod")
        self.loop = (model.getFrameId("rod_grip_right"), model.getFrameId("hinge_right_grip"))
        self.ends = [model.getFrameId(f"rod_end_{i}") for i in range(2)]
        self.normals = [np.asarray(n, float) / np.linalg.norm(n) for n in rod.normals]
        self.flanges = {s: self.arms[s].getFrameId(f"scara_{s}_flange") for s in SIDES}
        self._touch: list[np.ndarray] | None = None

    # -- configuration -------------------------------------------------------------------
    def initial_state(self, centre: tuple[float, float, float] = (0.5, 0.0, 0.0)) -> State:
        """Rod horizontal along world y, centre at ``centre`` (m), both elbows outward; the
        faces are placed where the rod's ends touch them."""
        c = np.asarray(centre, float)
        q = np.zeros(10)
        for k, sign in enumerate((1.0, -1.0)):
            base = np.array([0.0, 0.35 * sign])
            target = c[:2] + np.array([0.0, sign * self.rod.grip])
            d = target - base
            a1, a2 = 0.425, 0.375
            c2 = (d @ d - a1 * a1 - a2 * a2) / (2 * a1 * a2)
            if not -1.0 < c2 < 1.0:
                raise ValueError(f"initial_state: centre {tuple(c)} puts the grip "
                                 f"{tuple(target)} out of the {('left', 'right')[k]} arm's reach"
                                 f" ({a1 - a2:.3f} to {a1 + a2:.3f} m from its shoulder)")
            q2 = sign * np.arccos(c2)
            q1 = np.arctan2(d[1], d[0]) - np.arctan2(a2 * np.sin(q2), a1 + a2 * np.cos(q2))
            q3 = c[2] - (0.387 - 0.26 - self.rod.hinge_drop)
            q[5 * k:5 * k + 4] = [q1, q2, q3, -q1 - q2]
        pin.framesForwardKinematics(self.model, self.data, q)
        self._touch = [self.data.oMf[f].translation.copy() for f in self.ends]
        return State(q, np.zeros(10))

    def constraint_rows(self, x: State) -> np.ndarray:
        """The loop's 6 rows and both contacts' rows (8 x 10) at x, for drawing velocities."""
        pin.computeJointJacobians(self.model, self.data, x.q)
        pin.updateFramePlacements(self.model, self.data)
        lwa = pin.LOCAL_WORLD_ALIGNED
        a, b = self.loop
        rows = [pin.getFrameJacobian(self.model, self.data, a, lwa)
                - pin.getFrameJacobian(self.model, self.data, b, lwa)]
        rows += [n @ pin.getFrameJacobian(self.model, self.data, f, lwa)[:3][None]
                 for f, n in zip(self.ends, self.normals, strict=True)]
        return np.vstack(rows)

    def separation(self, x: State, i: int) -> float:
        """n_i . (p_i - p_i0) (m): how far rod end i has moved along its face's normal from
        where it touched (positive: through where a withdrawn face was)."""
        assert self._touch is not None, "call initial_state first"
        pin.framesForwardKinematics(self.model, self.data, x.q)
        return float(self.normals[i] @ (self.data.oMf[self.ends[i]].translation - self._touch[i]))

    def active(self, t: float) -> list[int]:
        return [i for i in range(2) if t < self.release_times[i]]

    # -- the direct multi-body solve ------------------------------------------------------
    def solve(self, t: float, x: State, tau: np.ndarray, stabilize: bool = True) -> Dynamics:
        """The KKT system of the module docstring at (t, x) under tau (10, hinges passive)."""
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, x.q, x.v)
        pin.forwardKinematics(model, data, x.q, x.v, np.zeros(10))
        pin.updateFramePlacements(model, data)
        lwa = pin.LOCAL_WORLD_ALIGNED
        a, b = self.loop
        C_loop = (pin.getFrameJacobian(model, data, a, lwa)
                  - pin.getFrameJacobian(model, data, b, lwa))
        drift_loop = (pin.getFrameClassicalAcceleration(model, data, a, lwa).vector
                      - pin.getFrameClassicalAcceleration(model, data, b, lwa).vector)
        Ma, Mb = data.oMf[a], data.oMf[b]
        err_loop = np.concatenate([Ma.translation - Mb.translation,
                                   Mb.rotation @ pin.log3(Mb.rotation.T @ Ma.rotation)])
        U, S, _ = np.linalg.svd(C_loop)
        rank = int((S > 1e-9 * S[0]).sum())
        P = U[:, :rank].T
        rows, drift, err = [P @ C_loop], [P @ drift_loop], [P @ err_loop]
        active = self.active(t)
        for i in active:
            fid, n = self.ends[i], self.normals[i]
            rows.append(n @ pin.getFrameJacobian(model, data, fid, lwa)[:3][None])
            drift.append(np.array([n @ pin.getFrameClassicalAcceleration(
                model, data, fid, lwa).linear]))
            assert self._touch is not None, "call initial_state first"
            err.append(np.array([n @ (data.oMf[fid].translation - self._touch[i])]))
        tau_c, alpha_c = self._compliant_faces(t, x)
        C = np.vstack(rows)
        rhs_c = -np.concatenate(drift)
        if stabilize:
            rhs_c -= 2 * self.baumgarte * (C @ x.v) + self.baumgarte ** 2 * np.concatenate(err)
        m = C.shape[0]
        K = np.block([[data.M, C.T], [C, np.zeros((m, m))]])
        sol = np.linalg.solve(K, np.concatenate([tau + tau_c - data.nle, rhs_c]))
        q_ddot, lam = sol[:10], sol[10:]
        alpha = alpha_c
        alpha[active] = lam[rank:]
        pin.forwardKinematics(model, data, x.q, x.v, q_ddot)
        theta_dot = pin.getFrameAcceleration(model, data, self.rod_frame, pin.WORLD).vector
        # M q_ddot + h = tau - C^T lambda: the rod (frame a) receives -P^T lambda_loop
        return Dynamics(q_ddot, theta_dot, alpha, rank, -P.T @ lam[:rank])

    def _compliant_faces(self, t: float, x: State) -> tuple[np.ndarray, np.ndarray]:
        """The generalized force (10) of the withdrawn faces hit again (``recontact``) and
        their forces alpha (2, the rod pushes with alpha on face i), at the kinematics that
        ``solve`` has just computed."""
        tau, alpha = np.zeros(10), np.zeros(2)
        if self.recontact is None:
            return tau, alpha
        gap, k, c = self.recontact
        assert self._touch is not None, "call initial_state first"
        lwa = pin.LOCAL_WORLD_ALIGNED
        for i in range(2):
            if t < self.release_times[i]:
                continue
            fid, n = self.ends[i], self.normals[i]
            J = pin.getFrameJacobian(self.model, self.data, fid, lwa)[:3]
            delta = n @ (self.data.oMf[fid].translation - self._touch[i]) - gap
            if delta > 0:
                alpha[i] = max(0.0, k * delta + c * (n @ (J @ x.v)))
                tau -= J.T @ n * alpha[i]
        return tau, alpha

    def accelerations(self, t: float, x: State, tau: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        return self.solve(t, x, tau).q_ddot, x.y_dot

    # -- the operational-space model of 000 Sec. 6 -------------------------------------------
    def operational_space(self, x: State) -> OperationalSpace:
        """(13) at the rod from the arms' own models (module docstring)."""
        Lam, bias, G, c, B = {}, {}, {}, {}, {}
        E = np.eye(5)[:4]
        for k, side in enumerate(SIDES):
            model, data = self.arms[side], self.arm_data[side]
            q, v = x.q[5 * k:5 * k + 4], x.v[5 * k:5 * k + 4]
            phi_dot = x.v[5 * k + 4]
            M = pin.crba(model, data, q)
            h = pin.nonLinearEffects(model, data, q, v)
            pin.computeJointJacobiansTimeVariation(model, data, q, v)
            pin.updateFramePlacements(model, data)
            fid = self.flanges[side]
            J = pin.getFrameJacobian(model, data, fid, pin.WORLD)
            Jd = pin.getFrameJacobianTimeVariation(model, data, fid, pin.WORLD)
            oMf = data.oMf[fid]
            axis = oMf.rotation[:, 0]
            p = oMf.translation - self.rod.hinge_drop * oMf.rotation[:, 2]
            s = np.concatenate([np.cross(p, axis), axis])
            flange_twist = J @ v
            Gi = np.column_stack([J, s])
            Gp = np.linalg.pinv(Gi)
            Lam[side] = Gp.T @ E.T @ M @ E @ Gp
            c[side] = Jd @ v + _motion_cross(flange_twist, s) * phi_dot
            bias[side] = Gp.T @ E.T @ h - Lam[side] @ c[side]
            G[side], B[side] = Gi, Gp.T @ E.T
        pin.forwardKinematics(self.model, self.data, x.q, x.v)
        pin.updateFramePlacements(self.model, self.data)
        oMr = self.data.oMf[self.rod_frame]
        I_o = oMr.act(self.rod.inertia()).matrix()
        theta = pin.getFrameVelocity(self.model, self.data, self.rod_frame, pin.WORLD).vector
        Lam["object"] = I_o
        bias["object"] = _force_cross(theta, I_o @ theta) - I_o @ GRAVITY
        h_axis = oMr.rotation[:, 0]
        n_b = np.cross([0.0, 0.0, 1.0], h_axis)
        n_b /= np.linalg.norm(n_b)
        N_b = np.concatenate([np.zeros(3), n_b])[:, None]
        return OperationalSpace(Lam, bias, G, c, B, N_b, float(N_b[:, 0] @ c["left"]), theta,
                                oMr.rotation[:, 1])

    def sensor_wrenches(self, x: State, dyn: Dynamics) -> dict[str, np.ndarray]:
        """What the 6-axis sensors between the flanges and the (massless) grippers read: the
        wrench each arm applies to the rod (6, force first, flange frame, at the flange). The
        right one is the loop's reaction; the left one the rest of the rod's Newton-Euler
        balance Lambda_0o theta_dot + mu_0o + p_0o + N_c alpha (the rod pushes on the faces)."""
        osp = self.operational_space(x)
        total = (osp.Lambda["object"] @ dyn.theta_dot + osp.bias["object"]
                 + self.contact_normals(x) @ dyn.alpha)
        pin.framesForwardKinematics(self.model, self.data, x.q)
        p_grip = self.data.oMf[self.loop[0]].translation
        w = dyn.grip_wrench
        at_origin = {"right": np.concatenate([w[:3], w[3:] + np.cross(p_grip, w[:3])])}
        at_origin["left"] = total - at_origin["right"]
        readings = {}
        for s in SIDES:
            oMf = self.data.oMf[self.model.getFrameId(f"scara_{s}_flange")]
            F, n = at_origin[s][:3], at_origin[s][3:] - np.cross(oMf.translation, at_origin[s][:3])
            readings[s] = np.concatenate([oMf.rotation.T @ F, oMf.rotation.T @ n])
        return readings

    def contact_normals(self, x: State) -> np.ndarray:
        """N_c = [n_i; p_i x n_i] (6 x 2, Plücker at the origin) of the two rod ends."""
        pin.framesForwardKinematics(self.model, self.data, x.q)
        return np.column_stack([np.concatenate([n, np.cross(self.data.oMf[f].translation, n)])
                                for f, n in zip(self.ends, self.normals, strict=True)])

    def contact_rates(self, x: State, osp: OperationalSpace) -> np.ndarray:
        """N_dot_c^T theta (2): (v_i x n_i) . omega with v_i the rod end's velocity."""
        pin.framesForwardKinematics(self.model, self.data, x.q)
        v, w = osp.theta[:3], osp.theta[3:]
        return np.array([np.cross(v + np.cross(w, self.data.oMf[f].translation), n) @ w
                         for f, n in zip(self.ends, self.normals, strict=True)])


def solve_13(osp: OperationalSpace, f: np.ndarray, N_c: np.ndarray, rates: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """theta_dot (6) and [alpha; alpha_b] (r + 1) from (13) with the contacts N_c (6 x r,
    N_c^T theta_dot = -rates) and the structural N_b (N_b^T theta_dot = N_b^T c_l)."""
    N = np.column_stack([N_c, osp.N_b])
    r = N.shape[1]
    K = np.block([[osp.Lambda_0, N], [N.T, np.zeros((r, r))]])
    sol = np.linalg.solve(K, np.concatenate([f - osp.mu_p, -rates, [osp.b_rate]]))
    return sol[:6], sol[6:]


def distribute(osp: OperationalSpace, f: np.ndarray, squeeze: float = 0.0) -> np.ndarray:
    """tau (10, hinges 0): the minimum-norm [tau_l; tau_r] with B_l tau_l + B_r tau_r = f up to
    N_b and u^T (F_l - F_r) / 2 = ``squeeze`` (N, along the rod's axis u; module docstring)."""
    Bl, Br = osp.B["left"], osp.B["right"]
    u = osp.axis
    A = np.zeros((7, 8))
    A[:6, :4], A[:6, 4:] = Bl, Br
    A[6, :4], A[6, 4:] = u @ Bl[:3] / 2, -u @ Br[:3] / 2
    # the component along the unit N_b is the structure's: project it out of both sides
    nb = np.concatenate([osp.N_b[:, 0], [0.0]])
    P = np.eye(7) - np.outer(nb, nb)
    sol = np.linalg.lstsq(P @ A, P @ np.concatenate([f, [squeeze]]), rcond=None)[0]
    tau = np.zeros(10)
    tau[:4], tau[5:9] = sol[:4], sol[4:]
    return tau
