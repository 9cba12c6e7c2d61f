"""Registry of every function a task can generate (``[codegen] functions``).

A ``Derivation`` builds a ``casadi.Function`` from a validated task (pure: no I/O), documents
its ports and names the module it is derived in; ``needs_contact`` is None, "any" (a contact
model with its rank r), "geometry" (N computed from the task's contact geometry), "surface"
(a constraint surface of paper 001) or "grasp" (a surface and a grasped object, 001 Sec. 5).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as cs

from .. import robot
from ..ports import Port
from . import constraint_surface, general_contact, multifinger, unknown_environment

if TYPE_CHECKING:
    from ..task import Task


@dataclass(frozen=True)
class Derivation:
    build: Callable[[Task], cs.Function]
    ports: Mapping[str, Port]
    module: str
    needs_contact: str | None = None


def _robot_only(builder: Callable[..., cs.Function]) -> Callable[[Task], cs.Function]:
    return lambda task: builder(task.robot)


DERIVATIONS: dict[str, Derivation] = {
    name: Derivation(_robot_only(builder), robot.PORTS, robot.__name__)
    for name, builder in robot.DERIVATIONS.items()
}
for _module in (general_contact, unknown_environment, constraint_surface, multifinger):
    for _name, (_builder, _needs) in _module.DERIVATIONS.items():
        DERIVATIONS[_name] = Derivation(_builder, _module.PORTS, _module.__name__, _needs)

__all__ = ["DERIVATIONS", "Derivation"]
