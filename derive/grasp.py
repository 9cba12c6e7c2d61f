"""A grasped object of paper 001 Sec. 5: fingertip point contacts with friction, the tool point.

A task's ``[grasp]`` table (object frame C_o at the object's centre of mass)::

    [grasp]
    fingertips = ["f0_finger_tip_link", ...]   # m frames of the hand model, one per finger
    contacts = [[x, y, z], ...]                # c_i: contact points, object frame
    normals = [[x, y, z], ...]                 # inward unit contact normals, object frame
    tool = [x, y, z]                           # c_o: the point p_o that follows the surface
    mass = 0.02                                # kg
    inertia = [ixx, iyy, izz, ixy, ixz, iyz]   # kg m^2 about the centre of mass, object axes

Checked at configuration time (``GraspError`` naming the field): every fingertip frame exists
and belongs to its own finger of 3 joints (so that the hand Jacobian is block diagonal and
square, 001 Sec. 5.1), the contacts are not collinear (G onto, needed for force closure), the
normals are unit and point into the object, the inertia is physical.

``grasp_matrix`` (numpy) gives G = [U_1^T ... U_m^T] of (30) with U_i = [1, -(R c_i)x]; the
generated code builds the same matrix on SX (``derive/schemes/multifinger.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .models import Robot
from .schema import REQUIRED, Key

# The [grasp] table (docs/tasks.md is generated from it, derive/schema.py); every key is needed.
KEYS = {
    "fingertips": Key("list of frame names", "", REQUIRED,
                      "one frame per finger (3 joints each) of the hand model"),
    "contacts": Key("list of 3-vectors", "m", REQUIRED,
                    "c_i: contact points, object frame (origin at the centre of mass)"),
    "normals": Key("list of 3-vectors", "", REQUIRED,
                   "inward unit contact normals, object frame"),
    "tool": Key("3 numbers", "m", REQUIRED, "c_o: the object point that follows [surface]"),
    "mass": Key("number > 0", "kg", REQUIRED, "the object's mass"),
    "inertia": Key("6 numbers [ixx, iyy, izz, ixy, ixz, iyz]", "kg m^2", REQUIRED,
                   "about the centre of mass, object axes"),
}


class GraspError(ValueError):
    """A grasp description that cannot be used; the message names the field."""


@dataclass(frozen=True)
class GraspSpec:
    fingertips: tuple[str, ...]
    frame_ids: tuple[int, ...]
    contacts: np.ndarray  # m x 3, object frame
    normals: np.ndarray   # m x 3, unit, inward
    tool: np.ndarray      # 3
    mass: float
    inertia: np.ndarray   # 3 x 3 about the COM

    @property
    def fingers(self) -> int:
        return len(self.fingertips)


def _vectors(value: Any, count: int | None, where: str) -> np.ndarray:
    try:
        A = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GraspError(f"{where}: lists of 3 numbers expected") from exc
    if A.ndim != 2 or A.shape[1] != 3 or (count is not None and A.shape[0] != count):
        raise GraspError(f"{where}: {count or 'a list of'} 3-vectors expected, got shape "
                         f"{A.shape}")
    if not np.all(np.isfinite(A)):
        raise GraspError(f"{where}: NaN or Inf")
    return A


def parse_grasp(table: Mapping[str, Any], robot: Robot, where: str = "grasp") -> GraspSpec:
    unknown = set(table) - KEYS.keys()
    if unknown:
        raise GraspError(f"unknown field '{where}.{sorted(unknown)[0]}' "
                         f"(allowed: {sorted(KEYS)})")
    missing = KEYS.keys() - set(table)
    if missing:
        raise GraspError(f"missing field '{where}.{sorted(missing)[0]}'")
    model = robot.model
    tips = table["fingertips"]
    if not isinstance(tips, list) or len(tips) < 2 or not all(isinstance(t, str) for t in tips):
        raise GraspError(f"{where}.fingertips: a list of at least two frame names expected")
    ids: list[int] = []
    joints_seen: set[int] = set()
    for k, name in enumerate(tips):
        if not model.existFrame(name):
            raise GraspError(f"{where}.fingertips[{k}]: no frame '{name}' in the hand model")
        fid = int(model.getFrameId(name))
        chain = []
        j = int(model.frames[fid].parentJoint)
        while j > 0:
            chain.append(j)
            j = int(model.parents[j])
        if len(chain) != 3 or joints_seen & set(chain):
            raise GraspError(f"{where}.fingertips[{k}]: '{name}' must end a finger of its own "
                             f"with 3 joints (found {len(chain)} joints, shared: "
                             f"{sorted(joints_seen & set(chain))})")
        joints_seen |= set(chain)
        ids.append(fid)
    if len(joints_seen) != robot.nv:
        raise GraspError(f"{where}.fingertips: the fingers use {len(joints_seen)} of the hand's "
                         f"{robot.nv} joints; every joint must belong to a finger")
    m = len(tips)
    contacts = _vectors(table["contacts"], m, f"{where}.contacts")
    normals = _vectors(table["normals"], m, f"{where}.normals")
    if np.linalg.matrix_rank(grasp_matrix(contacts, np.eye(3)), tol=1e-9) < 6:
        raise GraspError(f"{where}.contacts: G is not onto (collinear contacts): no force "
                         "closure")
    if np.abs(np.linalg.norm(normals, axis=1) - 1).max() > 1e-9:
        raise GraspError(f"{where}.normals: unit vectors expected")
    centre = contacts.mean(axis=0)
    for k in range(m):
        if normals[k] @ (centre - contacts[k]) <= 0:
            raise GraspError(f"{where}.normals[{k}]: must point into the object (towards the "
                             "contacts' centroid)")
    tool = _vectors([table["tool"]], 1, f"{where}.tool")[0]
    mass = table["mass"]
    if not isinstance(mass, int | float) or isinstance(mass, bool) or not mass > 0:
        raise GraspError(f"{where}.mass: a positive number expected")
    inertia_list = table["inertia"]
    if not isinstance(inertia_list, list) or len(inertia_list) != 6:
        raise GraspError(f"{where}.inertia: 6 numbers [ixx, iyy, izz, ixy, ixz, iyz] expected")
    ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in inertia_list)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    ev = np.linalg.eigvalsh(inertia)
    if ev[0] <= 0 or ev[2] > ev[0] + ev[1] + 1e-15:
        raise GraspError(f"{where}.inertia: not physical (principal moments {ev})")
    return GraspSpec(tuple(tips), tuple(ids), contacts, normals, tool, float(mass), inertia)


def grasp_matrix(contacts: np.ndarray, R: np.ndarray) -> np.ndarray:
    """G (6 x 3m), Eq. (30): the wrench at the centre of mass [sum f_i; sum (R c_i) x f_i]."""
    blocks = [np.vstack([np.eye(3), pin.skew(R @ c)]) for c in contacts]
    return np.hstack(blocks)


__all__ = ["GraspError", "GraspSpec", "grasp_matrix", "parse_grasp"]
