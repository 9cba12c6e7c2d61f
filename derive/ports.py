"""Documentation of a generated function's inputs and outputs, for the manifest and the header."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Port:
    """What one input or output of a generated function means.

    ``unit``: SI unit (``a|b`` where it depends on the joint type: revolute | prismatic);
    ``symbol``: the paper's symbol; ``equation``: the paper equation or identity it satisfies
    (``"(17), 000"``), empty where none applies; ``description``: one line for the header, in
    ASCII (it becomes a C comment; symbol and equation may use Unicode, they stay in JSON);
    ``symmetric``: a square input that must be symmetric (an inertia, a metric): the generated
    wrapper refuses it otherwise (STATUS_INVALID_INPUT); ``positive``: every entry must be > 0
    (gains whose sign the stability conditions fix, a sample time), refused likewise.
    """

    unit: str
    symbol: str
    equation: str
    description: str
    symmetric: bool = False
    positive: bool = False

    def __post_init__(self) -> None:
        for field in ("unit", "description"):
            if not getattr(self, field).isascii():
                raise ValueError(f"Port {field} must be ASCII (it goes into C): "
                                 f"{getattr(self, field)!r}")
