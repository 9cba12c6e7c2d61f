"""Registry of every function a task can generate (``[codegen] functions``).

Interim adapter (the redesign's step 4 replaces it): each module's (builder, needs) pairs and
its PORTS table become ``Derivation`` objects; ``NEEDS`` keeps the old precondition tags that
derive/task.py still interprets.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import casadi as cs

from .. import robot
from ..ports import Derivation, Derived, Port
from . import constraint_surface, general_contact, multifinger, unknown_environment

if TYPE_CHECKING:
    from ..task import Task


def _documented(builder: Callable[[Task], cs.Function], ports: Mapping[str, Port]
                ) -> Callable[[Task], Derived]:
    def build(task: Task) -> Derived:
        fn = builder(task)
        names = list(fn.name_in()) + list(fn.name_out())
        missing = [n for n in names if n not in ports]
        if missing:
            raise KeyError(f"{fn.name()}: ports {missing} have no documentation")
        outputs = set(fn.name_out())
        return Derived(fn, {n: _for_output(ports[n]) if n in outputs else ports[n]
                            for n in names})
    return build


def _for_output(port: Port) -> Port:
    """An input's Port reused for an output keeps only the output checks."""
    return dataclasses.replace(port, checks=tuple(c for c in port.checks if c == "pivot"))


DERIVATIONS: dict[str, Derivation] = {}
NEEDS: dict[str, str | None] = {}
def _robot_only(builder: Callable[..., cs.Function]) -> Callable[[Task], cs.Function]:
    return lambda task: builder(task.robot)


for _name, _builder in robot.DERIVATIONS.items():
    DERIVATIONS[_name] = Derivation(
        _name, _documented(_robot_only(_builder), robot.PORTS), robot.__name__)
    NEEDS[_name] = None
for _module in (general_contact, unknown_environment, constraint_surface, multifinger):
    for _name, (_builder, _needs) in _module.DERIVATIONS.items():
        DERIVATIONS[_name] = Derivation(_name, _documented(_builder, _module.PORTS),
                                        _module.__name__)
        NEEDS[_name] = _needs

__all__ = ["DERIVATIONS", "NEEDS", "Derivation"]
