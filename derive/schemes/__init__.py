"""Registry of every function a task can generate (``[codegen] functions``).

``DERIVATIONS`` maps each name to its ``Derivation`` (derive/ports.py): the builder, the module
it is derived in and its precondition ``requires(task)``. ``check_task(task)`` is the one check
of a task's function list against the registry (known names, each once, each precondition); the
CLI calls it right after loading a task, and ``codegen.generate`` calls the preconditions again.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

from .. import dual_arm, robot
from ..errors import TaskError
from ..ports import Derivation
from . import (
    constraint_surface,
    dynamic_environment,
    general_contact,
    motion_tick,
    multifinger,
    parallel_regulation,
    parallel_tracking,
    real_contact,
    tick_003,
    tick_004,
    ticks,
    unknown_environment,
)

if TYPE_CHECKING:
    from ..task import Task


class Registry(dict[str, Derivation]):
    """Name -> Derivation; looking up an unknown name raises ``TaskError`` naming the task key
    (so that ``generate`` on an unchecked task fails before deriving anything)."""

    def __missing__(self, name: str) -> Derivation:
        raise TaskError(f"field 'codegen.functions': unknown function '{name}' "
                        f"(known: {sorted(self)})")


def _registry(*groups: Iterable[Derivation]) -> Registry:
    registry = Registry()
    for group in groups:
        for d in group:
            if d.name in registry:
                raise ValueError(f"two derivations are named '{d.name}' "
                                 f"({registry[d.name].module}, {d.module})")
            registry[d.name] = d
    return registry


DERIVATIONS: dict[str, Derivation] = _registry(
    robot.DERIVATIONS, general_contact.DERIVATIONS, unknown_environment.DERIVATIONS,
    constraint_surface.DERIVATIONS, multifinger.DERIVATIONS, dynamic_environment.DERIVATIONS,
    parallel_regulation.DERIVATIONS, parallel_tracking.DERIVATIONS, ticks.DERIVATIONS,
    real_contact.DERIVATIONS, dual_arm.DERIVATIONS, motion_tick.DERIVATIONS,
    tick_003.DERIVATIONS, tick_004.DERIVATIONS)


def check_task(task: Task) -> tuple[Derivation, ...]:
    """The derivations of ``task.functions``, in order, once each name is known, listed once
    (at least one) and each precondition holds; otherwise ``TaskError`` naming the task file
    and 'codegen.functions' (or "--functions" for a command-line task)."""
    what = task.functions_field
    for fn in task.functions:
        if fn not in DERIVATIONS:
            raise TaskError(f"{what}: unknown function '{fn}' (known: {sorted(DERIVATIONS)})")
        DERIVATIONS[fn].requires(task)
    if len(set(task.functions)) != len(task.functions) or not task.functions:
        raise TaskError(f"{what}: list each function once, at least one")
    return tuple(DERIVATIONS[fn] for fn in task.functions)


__all__ = ["DERIVATIONS", "Derivation", "Registry", "check_task"]
