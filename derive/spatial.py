"""Spatial (6D) algebra on CasADi SX, in Pinocchio's conventions.

Motion vectors (elements of M6) and force vectors (elements of F6) are kept as pairs of 3-vectors,
linear part first, as Pinocchio's ``Motion`` and ``Force``:

- motion ``(v, w)``: linear velocity of the frame origin and angular velocity, both in frame axes;
- force ``(f, n)``: force and moment about the frame origin, both in frame axes.

A placement ``Placement(R, p)`` is Pinocchio's ``SE3`` ``aMb``: ``R`` (3x3) rotates
b-coordinates into a-coordinates and ``p`` (3) is b's origin in a. It maps motions and forces
from b to a (``act_*``) and back (``inv_act_*``); the force maps are the duals X_f = X_m^-T of
the motion maps (000, Sec. 2).

Rigid-body inertia ``Inertia(m, h, I)`` holds the ten standard parameters: mass m, first moment
h = m c (c the centre of mass, 3) and the rotational inertia I about the frame *origin* (3x3,
symmetric). Keeping h and I about the origin (not the centre of mass) makes every operation here
polynomial in the parameters, with no division by m, which keeps the expressions short.

Hand-written because CasADi has no spatial algebra and Pinocchio's templated C++ cannot be
instantiated on casadi.SX from its Python wheel; everything here is checked against Pinocchio in
tests/test_spatial.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as cs
import numpy as np

Vec3 = cs.SX
Motion = tuple[cs.SX, cs.SX]
Force = tuple[cs.SX, cs.SX]


def sx(value: object) -> cs.SX:
    """An SX column or matrix from a number, a numpy array or an SX (no copy of SX)."""
    if isinstance(value, cs.SX):
        return value
    arr = np.asarray(value, dtype=float)
    return cs.SX(cs.DM(arr if arr.ndim > 0 else arr.reshape(1, 1)))


SNAP_TOLERANCE = 1e-14


def snap_unit_entries(a: Any) -> np.ndarray:
    """``a`` with entries within ``SNAP_TOLERANCE`` of 0, 1 or -1 replaced by those values.

    URDF rotations such as rpy = (pi/2, 0, 0) reach Pinocchio as cos(pi/2) = 6e-17 and
    1 - 2e-16; exact zeros and ones let CasADi drop the products with them
    (docs/performance.md). The change to the model is below 1e-14.
    """
    out = np.array(a, dtype=np.float64)
    for target in (0.0, 1.0, -1.0):
        out[np.abs(out - target) < SNAP_TOLERANCE] = target
    return out


def skew(v: Vec3) -> cs.SX:
    """[v]x, the 3x3 matrix with [v]x u = v x u."""
    return cs.vertcat(
        cs.horzcat(0, -v[2], v[1]),
        cs.horzcat(v[2], 0, -v[0]),
        cs.horzcat(-v[1], v[0], 0),
    )


def cross(a: Vec3, b: Vec3) -> cs.SX:
    """a x b for 3-vectors."""
    return cs.vertcat(
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def rotation_about_axis(axis: np.ndarray, c: cs.SX, s: cs.SX) -> cs.SX:
    """Rotation by angle theta about a unit ``axis``, from c = cos(theta) and s = sin(theta).

    Rodrigues' formula R = c 1 + s [a]x + (1 - c) a a^T. For an axis along a coordinate direction
    the 1 - c terms cancel exactly, so that case is written out to keep the expression minimal.
    """
    a = np.asarray(axis, dtype=float)
    k = int(np.argmax(np.abs(a)))
    if np.count_nonzero(a) == 1 and abs(abs(a[k]) - 1.0) == 0.0:
        s = s if a[k] > 0 else -s
        i, j = (k + 1) % 3, (k + 2) % 3
        R = cs.SX.eye(3)
        R[i, i] = c
        R[j, j] = c
        R[j, i] = s
        R[i, j] = -s
        return R
    A = sx(a.reshape(3, 1))
    return c * cs.SX.eye(3) + s * skew(A) + (1 - c) * cs.mtimes(A, A.T)


@dataclass(frozen=True)
class Placement:
    """Rigid transform aMb = (R, p): x_a = R x_b + p (Pinocchio's SE3)."""

    R: cs.SX
    p: cs.SX

    @staticmethod
    def from_se3(M: Any) -> Placement:
        """A constant placement from a ``pinocchio.SE3``, rounding-noise entries snapped
        (``snap_unit_entries``) so that the joint placements' 0 and +-1 simplify away."""
        return Placement(sx(snap_unit_entries(M.rotation)),
                         sx(snap_unit_entries(np.asarray(M.translation).reshape(3, 1))))

    def __mul__(self, other: Placement) -> Placement:
        """aMc = aMb * bMc."""
        return Placement(cs.mtimes(self.R, other.R), self.p + cs.mtimes(self.R, other.p))

    def homogeneous(self) -> cs.SX:
        """The 4x4 homogeneous matrix [[R, p], [0, 1]]."""
        return cs.vertcat(cs.horzcat(self.R, self.p), cs.horzcat(cs.SX.zeros(1, 3), cs.SX(1)))

    def act_motion(self, m: Motion) -> Motion:
        """Motion in b-coordinates -> a-coordinates: (R v + p x R w, R w)."""
        w = cs.mtimes(self.R, m[1])
        return cs.mtimes(self.R, m[0]) + cross(self.p, w), w

    def inv_act_motion(self, m: Motion) -> Motion:
        """Motion in a-coordinates -> b-coordinates: (R^T (v - p x w), R^T w)."""
        Rt = self.R.T
        return cs.mtimes(Rt, m[0] - cross(self.p, m[1])), cs.mtimes(Rt, m[1])

    def act_force(self, f: Force) -> Force:
        """Force in b-coordinates -> a-coordinates: (R f, R n + p x R f)."""
        lin = cs.mtimes(self.R, f[0])
        return lin, cs.mtimes(self.R, f[1]) + cross(self.p, lin)

    def inv_act_force(self, f: Force) -> Force:
        """Force in a-coordinates -> b-coordinates: (R^T f, R^T (n - p x f))."""
        Rt = self.R.T
        return cs.mtimes(Rt, f[0]), cs.mtimes(Rt, f[1] - cross(self.p, f[0]))


def motion_cross_motion(a: Motion, b: Motion) -> Motion:
    """a x b in M6 (Featherstone's crm): (w_a x v_b + v_a x w_b, w_a x w_b)."""
    return cross(a[1], b[0]) + cross(a[0], b[1]), cross(a[1], b[1])


def motion_cross_force(a: Motion, f: Force) -> Force:
    """a x* f in F6 (Featherstone's crf): (w_a x f, w_a x n + v_a x f)."""
    return cross(a[1], f[0]), cross(a[1], f[1]) + cross(a[0], f[0])


@dataclass(frozen=True)
class Inertia:
    """Spatial inertia from mass m, first moment h = m c (3) and rotational inertia I (3x3) about
    the frame origin. As a 6x6 matrix (linear first): [[m 1, -[h]x], [[h]x, I]]."""

    m: cs.SX
    h: cs.SX
    I: cs.SX

    @staticmethod
    def from_pinocchio(inertia: Any) -> Inertia:
        """From a ``pinocchio.Inertia`` (mass, lever = c, inertia about c)."""
        m = float(inertia.mass)
        c = np.asarray(inertia.lever, dtype=np.float64)
        Ic = np.asarray(inertia.inertia, dtype=np.float64)
        S = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        return Inertia(sx(m), sx((m * c).reshape(3, 1)), sx(Ic - m * S @ S))

    @staticmethod
    def from_dynamic_parameters(pi: cs.SX) -> Inertia:
        """From Pinocchio's dynamic parameters (10): m, h_x, h_y, h_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz
        (I about the frame origin), the column order of the joint-torque regressor."""
        I = cs.vertcat(
            cs.horzcat(pi[4], pi[5], pi[7]),
            cs.horzcat(pi[5], pi[6], pi[8]),
            cs.horzcat(pi[7], pi[8], pi[9]),
        )
        return Inertia(pi[0], pi[1:4], I)

    def __add__(self, other: Inertia) -> Inertia:
        return Inertia(self.m + other.m, self.h + other.h, self.I + other.I)

    def times(self, m: Motion) -> Force:
        """I v for a motion v = (v, w): (m v - h x w, h x v + I w)."""
        v, w = m
        return self.m * v - cross(self.h, w), cross(self.h, v) + cs.mtimes(self.I, w)

    def newton_euler(self, v: Motion, a: Motion) -> Force:
        """I a + v x* (I v) (the RNEA's body force, Featherstone (5.9)) in the classical
        Newton-Euler form: with a_c = a_lin + w x v_lin (the origin's classical acceleration),
        (m a_c - h x alpha - w x (h x w), h x a_c + I alpha + w x (I w)), by the Jacobi
        identity; v_lin x (m v_lin) = 0 is not formed (18 operations fewer per body)."""
        (v_lin, w), (a_lin, alpha) = v, a
        a_c = a_lin + cross(w, v_lin)
        lin = self.m * a_c - cross(self.h, alpha) - cross(w, cross(self.h, w))
        ang = (cross(self.h, a_c) + cs.mtimes(self.I, alpha)
               + cross(w, cs.mtimes(self.I, w)))
        return lin, ang

    def transformed(self, aMb: Placement) -> Inertia:
        """The same body's inertia in a-coordinates, given it in b-coordinates.

        m' = m, h' = R h + m p, I' = R I R^T - ([Rh]x [p]x + [p]x [Rh]x) - m [p]x^2; the last two
        terms are the parallel-axis shift written without 1/m. I' is symmetric: its upper
        triangle is formed (R I R^T as rows of R times columns of I R^T; [p]x [Rh]x is the
        transpose of [Rh]x [p]x, both skew) and mirrored."""
        R, p = aMb.R, aMb.p
        Rh = cs.mtimes(R, self.h)
        HP = cs.mtimes(skew(Rh), skew(p))
        PP = cs.mtimes(skew(p), skew(p))
        Y = cs.mtimes(self.I, R.T)
        return Inertia(self.m, Rh + self.m * p, _symmetric(
            lambda i, j: cs.dot(R[i, :].T, Y[:, j]) - (HP[i, j] + HP[j, i]) - self.m * PP[i, j]))

    def rotated(self, axis: int, c: cs.SX, s: cs.SX) -> Inertia:
        """``transformed`` by a rotation about coordinate axis ``axis`` (0, 1, 2) with cosine c
        and sine s (``rotation_about_axis``: R = c, -s; s, c in the plane (i, j) =
        (axis + 1, axis + 2) mod 3), written out: I'_ii = c^2 I_ii + s^2 I_jj - 2cs I_ij,
        I'_jj = s^2 I_ii + c^2 I_jj + 2cs I_ij, I'_ij = cs (I_ii - I_jj) + (c^2 - s^2) I_ij,
        I'_ik = c I_ik - s I_jk, I'_jk = s I_ik + c I_jk, I'_kk = I_kk; h' likewise (no
        identity c^2 + s^2 = 1 is used: a continuous joint's (c, s) is taken as given)."""
        k, i, j = axis, (axis + 1) % 3, (axis + 2) % 3
        I, h = self.I, self.h
        cc, ss, cs2 = c * c, s * s, 2 * (c * s)
        t = cs2 * I[i, j]
        entries = {(i, i): cc * I[i, i] + ss * I[j, j] - t,
                   (j, j): ss * I[i, i] + cc * I[j, j] + t,
                   (i, j): (c * s) * (I[i, i] - I[j, j]) + (cc - ss) * I[i, j],
                   (i, k): c * I[i, k] - s * I[j, k],
                   (j, k): s * I[i, k] + c * I[j, k],
                   (k, k): I[k, k]}
        h2 = cs.SX.zeros(3, 1)
        h2[i], h2[j], h2[k] = c * h[i] - s * h[j], s * h[i] + c * h[j], h[k]
        return Inertia(self.m, h2, _symmetric(
            lambda a, b: entries[(a, b)] if (a, b) in entries else entries[(b, a)]))


def _symmetric(entry: Any) -> cs.SX:
    """The symmetric 3x3 matrix whose (a, b) entry, a <= b, is ``entry(a, b)``."""
    M = cs.SX.zeros(3, 3)
    for a in range(3):
        for b in range(a, 3):
            M[a, b] = entry(a, b)
            M[b, a] = M[a, b]
    return M
