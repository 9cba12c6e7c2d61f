"""The tables of docs/ that quote the generated manifests (SX operation counts, stack bounds),
written from ``generated/<task>/manifest.json`` so that they cannot go stale.

A table sits between two markers in the markdown::

    <!-- manifest sx_operations functions=dynamics,contact tasks=panda_rod,ur5_edge -->
    | function | panda_rod | ur5_edge |
    ...
    <!-- end manifest -->

one row per function, one column per task, each cell the function's manifest entry ``field``
(``sx_operations``, ``stack_bytes``) or – where the task does not generate it.
``python -m hybridgen.derive.docs_tables`` rewrites every marked table of ``DOCS`` (``make
codegen`` runs it after generating); ``--check`` only reports the stale ones (exit 1), as
tests/test_docs.py does.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

# The pages holding marked tables (paths relative to the repository root).
DOCS = ("docs/000-general-contact-model.md", "docs/001-constraint-surfaces.md")

MARKER = re.compile(
    r"(?P<open><!-- manifest (?P<field>\w+) functions=(?P<functions>[\w,]+) "
    r"tasks=(?P<tasks>[\w,]+) -->\n)(?P<table>.*?)(?P<close><!-- end manifest -->)", re.S)


def table(generated: Path, field: str, functions: list[str], tasks: list[str]) -> str:
    """The markdown table of manifest entry ``field`` for ``functions`` (rows) of ``tasks``
    (columns) under ``generated``; a ``KeyError`` names a missing task or field."""
    entries = {}
    for task in tasks:
        path = generated / task / "manifest.json"
        if not path.is_file():
            raise KeyError(f"no {path}: run `make codegen`")
        entries[task] = json.loads(path.read_text())["functions"]
    lines = ["| function | " + " | ".join(tasks) + " |", "|---" * (len(tasks) + 1) + "|"]
    for fn in functions:
        cells = []
        for task in tasks:
            entry = entries[task].get(fn)
            if entry is not None and field not in entry:
                raise KeyError(f"{task}'s manifest: {fn} has no field {field!r}")
            cells.append("–" if entry is None else str(entry[field]))
        lines.append(f"| `{fn}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def render(text: str, generated: Path) -> str:
    """``text`` with every marked table rewritten from the manifests under ``generated``."""
    def rewrite(match: re.Match[str]) -> str:
        body = table(generated, match["field"], match["functions"].split(","),
                     match["tasks"].split(","))
        return match["open"] + body + match["close"]

    return MARKER.sub(rewrite, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hybridgen.derive.docs_tables",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=".", help="repository root (docs/, generated/)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 naming each page whose tables are stale")
    args = parser.parse_args(argv)
    root = Path(args.root)
    stale = []
    for name in DOCS:
        page = root / name
        text = page.read_text(encoding="utf-8")
        new = render(text, root / "generated")
        if new != text:
            stale.append(name)
            if not args.check:
                page.write_text(new, encoding="utf-8")
    if args.check and stale:
        print("stale manifest tables in " + ", ".join(stale) + ": run "
              "`python -m hybridgen.derive.docs_tables`", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
