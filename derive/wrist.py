"""A compliant wrist (paper 004, Sec. 4, Fig. 3b): the end effector on a spring and damper.

The task's operational frame F (``[robot] frame``) is the end of the rigid arm (the flange, where
a wrist-mounted 6-axis force sensor sits); the end effector is one more rigid body B^r whose
frame E coincides with F when the spring is at rest. ``[robot.wrist]`` gives its inertia and
the spring and damper between F and E::

    [robot.wrist]
    mass = 0.6                                   # kg
    com = [0.0, 0.0, 0.03]                       # m, E coordinates
    inertia = [1e-3, 1e-3, 5e-4, 0.0, 0.0, 0.0]  # kg m^2 about the com, E axes
    stiffness = [8e3, 8e3, 8e3, 60.0, 60.0, 60.0]  # N/m (3), N m/rad (3): diagonal K
    damping = [20.0, 20.0, 20.0, 0.1, 0.1, 0.1]    # N s/m (3), N m s/rad (3): diagonal D

The generalized spring and damper act on the relative pose ^F M_E = exp(xi), xi = log6(^F M_E)
(linear first, E = F at xi = 0), and the relative twist nu (E's twist relative to F, E axes):
the wrench on E (E axes, about E's origin) is w = -Jlog6(^F M_E)^T K xi - D nu, which is
-grad of V = 1/2 xi^T K xi plus the dissipation -nu^T D nu (the wrench on F is -w, carried to
F). Contact vertices ([contact]) are then points of E. B^r must have 6 DMF (004 Sec. 5), so the
inertia about the com must be positive definite: Phi^r is the inverse of E's rigid-body inertia.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as cs
import numpy as np
import pinocchio as pin

from .schema import REQUIRED, Key
from .spatial import cross, skew


class WristError(ValueError):
    """A [robot.wrist] table hybridgen cannot use; the message names the field."""

KEYS = {
    "mass": Key("number > 0", "kg", REQUIRED, "the end effector's mass"),
    "com": Key("3 numbers", "m", REQUIRED, "its centre of mass, end-effector coordinates "
               "(= operational-frame coordinates at rest)"),
    "inertia": Key("6 numbers [ixx, iyy, izz, ixy, ixz, iyz]", "kg m^2", REQUIRED,
                   "about the com, end-effector axes; positive definite (6 DMF, 004 Sec. 5)"),
    "stiffness": Key("6 numbers > 0", "N/m (3), N m/rad (3)", REQUIRED,
                     "diagonal K of the spring on xi = log6(F^-1 E), linear first"),
    "damping": Key("6 numbers >= 0", "N s/m (3), N m s/rad (3)", REQUIRED,
                   "diagonal D of the damper on E's twist relative to F (E axes)"),
}


@dataclass(frozen=True)
class Wrist:
    """The end effector B^r of 004 Fig. 3(b): ``mass`` (kg), ``com`` (3, m) and ``inertia``
    (3 x 3, kg m^2, about the com) in end-effector coordinates; ``stiffness`` K and ``damping``
    D (6 each, diagonal, linear first: N/m, N m/rad; N s/m, N m s/rad) of the spring and damper
    between the operational frame F (flange) and the end-effector frame E."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]
    stiffness: tuple[float, ...]
    damping: tuple[float, ...]

    def spatial_inertia(self) -> pin.Inertia:
        """E's rigid-body inertia, E coordinates about E's origin."""
        return pin.Inertia(self.mass, np.asarray(self.com, dtype=float),
                           np.asarray(self.inertia, dtype=float))

    @property
    def K(self) -> np.ndarray:
        """Spring stiffness (6 x 6, diagonal)."""
        return np.diag(self.stiffness)

    @property
    def D(self) -> np.ndarray:
        """Damping (6 x 6, diagonal)."""
        return np.diag(self.damping)


def _numbers(table: dict[str, Any], key: str, n: int) -> list[float]:
    value = table[key]
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)):
        raise WristError(f"field 'robot.wrist.{key}' must be a list of {n} numbers")
    numbers = [float(x) for x in value]
    if not np.all(np.isfinite(numbers)):
        raise WristError(f"field 'robot.wrist.{key}' must be finite, got {value!r}")
    return numbers


def parse_wrist(table: Any) -> Wrist:
    """The [robot.wrist] table as a ``Wrist``; a ``WristError`` naming the field otherwise."""
    if not isinstance(table, dict):
        raise WristError("field 'robot.wrist' must be a table")
    for key in table:
        if key not in KEYS:
            raise WristError(f"unknown field 'robot.wrist.{key}' (allowed: {sorted(KEYS)})")
    missing = sorted(KEYS.keys() - set(table))
    if missing:
        raise WristError(f"missing field 'robot.wrist.{missing[0]}'")
    (mass,) = _numbers({"mass": [table["mass"]]}, "mass", 1)
    if not mass > 0:
        raise WristError(f"field 'robot.wrist.mass' must be > 0, got {table['mass']!r}")
    com = _numbers(table, "com", 3)
    ixx, iyy, izz, ixy, ixz, iyz = _numbers(table, "inertia", 6)
    inertia = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    ev = np.linalg.eigvalsh(np.array(inertia))
    if ev[0] <= 0 or ev[2] > ev[0] + ev[1] + 1e-12 * ev[2]:
        raise WristError(f"field 'robot.wrist.inertia' must be positive definite and physical "
                        f"(principal moments {ev}: B^r needs 6 DMF, 004 Sec. 5, and the "
                        "triangle inequality)")
    stiffness, damping = _numbers(table, "stiffness", 6), _numbers(table, "damping", 6)
    if min(stiffness) <= 0:
        raise WristError(f"field 'robot.wrist.stiffness' must be > 0 entrywise, got {stiffness}")
    if min(damping) < 0:
        raise WristError(f"field 'robot.wrist.damping' must be >= 0 entrywise, got {damping}")
    return Wrist(mass, (com[0], com[1], com[2]), inertia, tuple(stiffness), tuple(damping))


# --- the spring's kinematics on SX (the generated inner loop, ``wrist_tick``) ----------------

SERIES_ANGLE = 0.1
"""rad: below it the rotation coefficients are their Taylor series to theta^8 (truncation
< 3e-18 at 0.1 rad); above it the closed forms, whose cancellation costs eps / theta^4 at
worst ((theta^2/2 + cos theta - 1) / theta^4: 5e-11 relative at 0.1 rad, on a term of order
theta^2)."""


def _series_or(theta2: cs.SX, closed: cs.SX, coefficients: tuple[float, ...]) -> cs.SX:
    """sum_k coefficients[k] theta^(2k) below SERIES_ANGLE, else ``closed``."""
    series = cs.SX(0.0)
    for c in reversed(coefficients):
        series = series * theta2 + c
    return cs.if_else(theta2 < SERIES_ANGLE ** 2, series, closed)


@dataclass(frozen=True)
class RotationCoefficients:
    """Of a rotation vector w (theta = |w|): a = sin(theta)/theta, b = (1 - cos theta)/theta^2,
    c = (theta - sin theta)/theta^3, d = (theta^2/2 + cos theta - 1)/theta^4,
    e = (2 theta - 3 sin theta + theta cos theta)/(2 theta^5) (Barfoot, State Estimation for
    Robotics, (7.86))."""

    a: cs.SX
    b: cs.SX
    c: cs.SX
    d: cs.SX
    e: cs.SX


def rotation_coefficients(w: cs.SX) -> RotationCoefficients:
    """``RotationCoefficients`` of w (3), series below SERIES_ANGLE."""
    theta2 = cs.dot(w, w)
    t = cs.sqrt(cs.fmax(theta2, SERIES_ANGLE ** 2))  # the closed forms never see theta < 0.1
    s, co, t2 = cs.sin(t), cs.cos(t), t * t
    return RotationCoefficients(
        _series_or(theta2, s / t, (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880)),
        _series_or(theta2, (1 - co) / t2, (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800)),
        _series_or(theta2, (t - s) / (t2 * t),
                   (1 / 6, -1 / 120, 1 / 5040, -1 / 362880, 1 / 39916800)),
        _series_or(theta2, (t2 / 2 + co - 1) / (t2 * t2),
                   (1 / 24, -1 / 720, 1 / 40320, -1 / 3628800, 1 / 479001600)),
        _series_or(theta2, (2 * t - 3 * s + t * co) / (2 * t2 * t2 * t),
                   (1 / 120, -1 / 2520, 1 / 120960, -1 / 9979200, 1 / 1245404160)))


def exp6(xi: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(R, p) = exp(xi) (pinocchio.exp6, xi = [v; w] linear first): R = 1 + a W + b W^2,
    p = (1 + b W + c W^2) v, W = [w]x."""
    v, w = xi[:3], xi[3:]
    k = rotation_coefficients(w)
    W = skew(w)
    W2 = cs.mtimes(W, W)
    eye = cs.SX.eye(3)
    return eye + k.a * W + k.b * W2, cs.mtimes(eye + k.b * W + k.c * W2, v)


def jexp6(xi: cs.SX) -> cs.SX:
    """pinocchio.Jexp6 (6 x 6): the right Jacobian of exp, exp(xi + d) = exp(xi) exp(J d + o(d)),
    J = J_l(-xi) with J_l = [[J3, Q], [0, J3]], J3 = 1 + b W + c W^2 and Barfoot's
    Q = V/2 + c (W V + V W + W V W) + d (W^2 V + V W^2 - 3 W V W) + e (W V W^2 + W^2 V W),
    V = [v]x, W = [w]x (Barfoot, (7.86b))."""
    V, W = skew(-xi[:3]), skew(-xi[3:])
    k = rotation_coefficients(xi[3:])
    W2 = cs.mtimes(W, W)
    WV, VW = cs.mtimes(W, V), cs.mtimes(V, W)
    WVW = cs.mtimes(WV, W)
    Q = (V / 2 + k.c * (WV + VW + WVW) + k.d * (cs.mtimes(W, WV) + cs.mtimes(VW, W) - 3 * WVW)
         + k.e * (cs.mtimes(WVW, W) + cs.mtimes(W, WVW)))
    J3 = cs.SX.eye(3) + k.b * W + k.c * W2
    return cs.vertcat(cs.horzcat(J3, Q), cs.horzcat(cs.SX.zeros(3, 3), J3))


LOG3_SINE_FLOOR = 1e-12
"""log3's sin(theta) floor: at theta = pi exactly the axis is lost and log3 returns 0 there
(Pinocchio's log3 finds the axis from R + R^T; a flange servo error of pi rad is not one a
1 kHz servo recovers from either way)."""


def log3_angle(R: cs.SX) -> tuple[cs.SX, cs.SX]:
    """(pinocchio.log3 (3), theta (rad, in [0, pi])): theta = atan2(|u|, (tr R - 1)/2),
    u = vee(R - R^T)/2 = sin(theta) axis, log3 = theta / sin(theta) u (series of theta / sin theta
    below SERIES_ANGLE; accurate to rounding for theta < pi - 1e-6, LOG3_SINE_FLOOR at pi, where
    callers that need the axis refuse: tick_000_pd's ROTATION_ERROR_MARGIN)."""
    u = cs.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]) / 2
    s = cs.norm_2(u)
    theta = cs.atan2(s, (R[0, 0] + R[1, 1] + R[2, 2] - 1) / 2)
    ratio = _series_or(theta * theta, theta / cs.fmax(s, LOG3_SINE_FLOOR),
                       (1.0, 1 / 6, 7 / 360, 31 / 15120, 127 / 604800))
    return ratio * u, theta


def log3(R: cs.SX) -> cs.SX:
    """pinocchio.log3 (3) of a rotation R (``log3_angle`` without the angle)."""
    return log3_angle(R)[0]


def static_deflection(w: cs.SX, K: np.ndarray, steps: int = 3) -> cs.SX:
    """xi (6, E axes) with -Jlog6(exp xi)^T K xi = w: the spring's deflection that transmits the
    wrench w (6, E axes) to E at rest; from xi = -K^-1 w, ``steps`` fixed-point steps
    xi = -K^-1 Jexp6(xi)^T w (Jlog6(exp xi) = Jexp6(xi)^-1; runtime.scenarios.wrist's
    ``deflection_for``)."""
    K_inv = cs.SX(np.linalg.inv(K))
    xi = -cs.mtimes(K_inv, w)
    for _ in range(steps):
        xi = -cs.mtimes(K_inv, cs.mtimes(jexp6(xi).T, w))
    return xi


def carry_to(point: cs.SX, origin: cs.SX, twist: cs.SX) -> cs.SX:
    """A rigid body's twist [v; w] at ``origin`` (LWA) carried to ``point``: [v + w x r; w],
    r = point - origin."""
    return cs.vertcat(twist[:3] + cross(twist[3:], point - origin), twist[3:])


__all__ = ["KEYS", "LOG3_SINE_FLOOR", "SERIES_ANGLE", "RotationCoefficients", "Wrist",
           "WristError", "carry_to", "exp6", "jexp6", "log3", "parse_wrist",
           "rotation_coefficients", "static_deflection"]
