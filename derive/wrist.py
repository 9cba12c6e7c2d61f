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

import numpy as np
import pinocchio as pin

from .schema import REQUIRED, Key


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


__all__ = ["KEYS", "Wrist", "WristError", "parse_wrist"]
