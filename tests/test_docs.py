"""docs/ and the README stay true: the tables quoting the manifests are what
derive/docs_tables.py writes from generated/, figures quoted in prose match the manifests,
papers are cited (docs/references.md), not linked by paths outside the repository, every
relative link resolves and no markdown table is split by a blank line."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from hybridgen.derive import docs_tables

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
PAPERS = {"000": ("Featherstone", "Sonck Thiebaut", "Khatib"), "001": ("Cole",),
          "002": ("Siciliano",), "003": ("De Luca", "Manes"), "004": ("Featherstone",)}


@pytest.mark.parametrize("name", docs_tables.DOCS)
def test_manifest_tables_are_current(name):
    text = (ROOT / name).read_text(encoding="utf-8")
    assert docs_tables.MARKER.search(text), f"{name}: no manifest table"
    assert docs_tables.render(text, ROOT / "generated") == text, (
        f"{name} quotes stale manifest figures: run `python -m hybridgen.derive.docs_tables` "
        "(make codegen does)")


def test_a_stale_table_is_rewritten(tmp_path):
    """An edited count is put back from the manifest; a missing task is a KeyError naming it."""
    text = (ROOT / "docs" / "000-general-contact-model.md").read_text(encoding="utf-8")
    count = json.loads((ROOT / "generated" / "panda_rod" / "manifest.json").read_text())[
        "functions"]["decoupled_control"]["sx_operations"]
    row = f"| `decoupled_control` | {count} |"
    assert row in text
    stale = text.replace(row, "| `decoupled_control` | 4821 |")
    assert docs_tables.render(stale, ROOT / "generated") == text
    assert docs_tables.main(["--root", str(ROOT), "--check"]) == 0
    with pytest.raises(KeyError, match="no_such_task"):
        docs_tables.table(ROOT / "generated", "sx_operations", ["dynamics"], ["no_such_task"])


def test_foundation_quotes_the_manifest_stack_bound():
    """docs/foundation.md's example stack bound is the Panda manifest's, with its compiler."""
    text = (ROOT / "docs" / "foundation.md").read_text(encoding="utf-8")
    match = re.search(r"e\.g\. (\d+) bytes for the Panda's `dynamics` with gcc ([\d.]+) -O2",
                      text.replace("\n", " "))
    assert match, "docs/foundation.md: the stack-bound example moved; update this test"
    manifest = json.loads((ROOT / "generated" / "panda" / "manifest.json").read_text())
    assert int(match[1]) == manifest["functions"]["dynamics"]["stack_bytes"]
    assert manifest["stack_usage"]["compiler"].startswith(f"gcc {match[2]}")


def _sources() -> list[Path]:
    """Every page, task file and Python source a reader of the repository sees."""
    code = [p for folder in ("derive", "runtime", "tests", "bench", "examples")
            for p in (ROOT / folder).rglob("*.py")]
    return PAGES + code + sorted((ROOT / "tasks").glob("*.toml"))


def test_no_links_outside_the_repository():
    """The papers are cited through docs/references.md, not by paths that exist only beside
    this checkout (../shared/papers/*.txt)."""
    found = [f"{p.relative_to(ROOT)}:{n}" for p in _sources()
             for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if "shared/papers" in line and p.name != "test_docs.py"]
    assert not found, found


@pytest.mark.parametrize("key", sorted(PAPERS))
def test_references_cite_each_paper_and_each_page_links_it(key):
    """docs/references.md: the paper's row (anchor = key) names its authors and a year; its
    page in docs/ links to that row."""
    text = (ROOT / "docs" / "references.md").read_text(encoding="utf-8")
    row = next(ln for ln in text.splitlines() if f'<a id="{key}"></a>' in ln)
    assert all(author in row for author in PAPERS[key]), row
    assert re.search(r"\b(19|20)\d\d\b", row), row
    page = next((ROOT / "docs").glob(f"{key}-*.md"))
    assert f"references.md#{key}" in page.read_text(encoding="utf-8"), page.name


LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_relative_links_resolve():
    """Every relative markdown link of the README and docs/ names an existing file (and, into
    a page, an existing anchor)."""
    broken = []
    for page in PAGES:
        for target in LINK.findall(page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):
                continue  # http:, https:, mailto:
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            if not file.exists():
                broken.append(f"{page.relative_to(ROOT)}: {target}")
            elif anchor and file.suffix == ".md" and f'id="{anchor}"' not in file.read_text(
                    encoding="utf-8"):
                broken.append(f"{page.relative_to(ROOT)}: {target} (no anchor)")
    assert not broken, broken


def _split_tables(text: str) -> list[int]:
    """Line numbers of table rows that follow a blank line that follows a table row, without a
    header of their own: one table split in two (the second renders as text)."""
    lines = text.splitlines()
    return [n + 1 for n in range(2, len(lines))
            if lines[n].startswith("|") and not lines[n - 1].strip()
            and lines[n - 2].startswith("|")
            and not (n + 1 < len(lines) and re.match(r"\|\s*:?-", lines[n + 1]))]


def test_no_table_is_split_by_a_blank_line():
    assert _split_tables("| a | b |\n|---|---|\n| 1 | 2 |\n\n| 3 | 4 |\n") == [5]
    assert _split_tables("| a |\n|---|\n| 1 |\n\n| c |\n|---|\n| 2 |\n") == []
    split = {page.name: _split_tables(page.read_text(encoding="utf-8")) for page in PAGES}
    assert not any(split.values()), split
