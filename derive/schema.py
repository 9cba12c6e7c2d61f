"""The task-file schema as a reference: every key of every table, from the parsers' own tables.

Each parser holds its table's keys as ``{key: Key(type, unit, default, doc)}`` (derive/task.py
for the top level, [robot], [robot.payload], [safety] and [codegen]; contact.py, surfaces.py,
grasp.py, environment.py, wrist.py and structure.py for theirs), checks the keys of a task
file against it (an unknown key is a ``TaskError``) and documents it here, so the reference
cannot drift from the parser.

``text()`` is ``hybridgen schema``; ``markdown()`` is ``hybridgen schema --markdown``, the
whole of docs/tasks.md (tables and the "your own robot" guide of
derive/templates/tasks.md.j2); tests/test_schema.py checks that docs/tasks.md is current.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

REQUIRED = "required"


@dataclass(frozen=True)
class Key:
    """One key of a task table: its TOML ``type`` ("string", "list of 3 numbers", ...), its
    ``unit`` ("" where it has none), its ``default`` (``REQUIRED`` where it must be given, or
    the value or rule used when it is absent) and ``doc``, one line on its meaning."""

    type: str
    unit: str
    default: str
    doc: str


def tables() -> list[tuple[str, Mapping[str, Key]]]:
    """(table name, keys) in the order of a task file; "" is the top level."""
    from . import contact, dual_arm, environment, grasp, structure, surfaces, task, wrist

    return [("", task.TOP_KEYS), ("robot", task.ROBOT_KEYS),
            ("robot.payload", task.PAYLOAD_KEYS), ("robot.wrist", wrist.KEYS),
            ("contact", contact.KEYS),
            ("surface", surfaces.KEYS), ("grasp", grasp.KEYS),
            ("environment", environment.KEYS), ("robots", dual_arm.ROBOT_KEYS),
            ("object", dual_arm.OBJECT_KEYS), ("safety", task.SAFETY_KEYS),
            ("codegen", task.CODEGEN_KEYS), ("codegen.structure", structure.KEYS)]


def _heading(table: str) -> str:
    return "top level" if not table else f"[{table}]"


def text() -> str:
    """One line per key: table, key, type, unit, default, meaning (``hybridgen schema``)."""
    rows = [("table", "key", "type", "unit", "default", "meaning")]
    for table, keys in tables():
        rows += [(table or "-", name, k.type, k.unit or "-", k.default, k.doc)
                 for name, k in keys.items()]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    return "".join("  ".join(c.ljust(w) for c, w in zip(r[:5], widths, strict=True)) + "  "
                   + r[5] + "\n" for r in rows)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown_tables() -> str:
    """One markdown table per task table."""
    parts = []
    for table, keys in tables():
        lines = [f"### {_heading(table)}", "", "| key | type | unit | default | meaning |",
                 "|---|---|---|---|---|"]
        lines += [f"| `{name}` | {_cell(k.type)} | {_cell(k.unit) or '–'} | "
                  f"{_cell(k.default)} | {_cell(k.doc)} |" for name, k in keys.items()]
        parts.append("\n".join(lines) + "\n")
    return "\n".join(parts).rstrip("\n")


def markdown() -> str:
    """docs/tasks.md: the reference tables inside the guide (derive/templates/tasks.md.j2)."""
    from .codegen import TEMPLATES

    return TEMPLATES.get_template("tasks.md.j2").render(tables=markdown_tables())


__all__ = ["REQUIRED", "Key", "markdown", "markdown_tables", "tables", "text"]
