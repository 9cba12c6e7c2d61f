"""Every generated function is called by some test (issue 17): the gap cannot come back.

Runs last (tests/conftest.py orders it) and reads the (task, function) pairs the session looked
up through ``module[function]``. Skipped when the run did not collect the whole suite (a -k or
single-file run), since the pairs of the tests left out are then missing by design.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from conftest import LOOKED_UP

ROOT = Path(__file__).resolve().parents[1]
TEST_FILES = sorted(p.name for p in (ROOT / "tests").glob("test_*.py"))


def generated_pairs() -> set[tuple[str, str]]:
    pairs = set()
    for manifest in (ROOT / "generated").glob("*/manifest.json"):
        data = json.loads(manifest.read_text())
        pairs |= {(data["task"]["name"], fn) for fn in data["functions"]}
    return pairs


def test_every_generated_function_is_called_by_a_test(request):
    collected = {Path(item.fspath).name for item in request.session.items}
    if set(TEST_FILES) - collected or request.config.getoption("keyword"):
        pytest.skip("only meaningful when the whole suite runs")
    missing = sorted(generated_pairs() - LOOKED_UP)
    assert not missing, f"generated functions no test calls: {missing}"
