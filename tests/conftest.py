"""Shared fixtures and the error report printed at the end of the run."""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path

import pytest

from reference import example_robots

# (task, function) looked up as module[function] during the session: tests/test_coverage.py
# fails for a generated function no test looks up (a lookup is how a test calls one; the C
# vs CasADi sweep of test_runtime iterates module.functions and does not count).
LOOKED_UP: set[tuple[str, str]] = set()
# (task, function) -> the test files that looked it up; written as JSON to the file named by
# $HYBRIDGEN_LOOKUPS at the end of the session, to see which test covers what.
LOOKED_UP_BY: dict[tuple[str, str], set[str]] = defaultdict(set)


@pytest.fixture(scope="session", autouse=True)
def _record_lookups():
    from hybridgen.runtime import GeneratedModule

    original = GeneratedModule.__getitem__

    def getitem(self, name):
        LOOKED_UP.add((self.name, name))
        current = os.environ.get("PYTEST_CURRENT_TEST", "?")
        LOOKED_UP_BY[(self.name, name)].add(current.split("::")[0])
        return original(self, name)

    GeneratedModule.__getitem__ = getitem
    yield
    GeneratedModule.__getitem__ = original
    target = os.environ.get("HYBRIDGEN_LOOKUPS")
    if target:
        Path(target).write_text(json.dumps(
            {f"{task}.{fn}": sorted(files) for (task, fn), files in sorted(LOOKED_UP_BY.items())},
            indent=1))


def pytest_collection_modifyitems(session, config, items):
    """tests/test_coverage.py runs last: it reads what every other test looked up."""
    items.sort(key=lambda item: item.nodeid.startswith("tests/test_coverage.py"))


# (robot, quantity) -> [worst relative error, number of states]; printed in the summary.
ERROR_REPORT: dict[tuple[str, str], list[float]] = defaultdict(lambda: [0.0, 0])


def record_error(robot: str, quantity: str, error: float, states: int) -> None:
    entry = ERROR_REPORT[(robot, quantity)]
    entry[0] = max(entry[0], error)
    entry[1] += states


@pytest.fixture(scope="session")
def robots():
    return example_robots()


def pytest_terminal_summary(terminalreporter):
    if not ERROR_REPORT:
        return
    terminalreporter.section("worst relative errors against references")
    for (robot, quantity), (err, states) in sorted(ERROR_REPORT.items()):
        terminalreporter.write_line(f"{robot:28s} {quantity:22s} {err:9.2e}  ({states} states)")


RANK_FUNCTIONS = ("complement", "projections", "projections_general", "contact_dynamics",
                  "decoupled_control", "special_basis", "unknown_env_contact",
                  "unknown_env_control")


@pytest.fixture(scope="session")
def rank_modules(tmp_path_factory):
    """{r: (task, module)} for r = 1..5: the UR5 (6 DoF, tool0) with a run-time contact of
    rank r, every contact function generated and compiled."""
    import dataclasses

    from hybridgen.derive.codegen import generate
    from hybridgen.derive.contact import ContactSpec
    from hybridgen.derive.task import load_task
    from hybridgen.runtime import load

    base = load_task(Path(__file__).resolve().parents[1] / "tasks" / "ur5.toml")
    out = {}
    root = tmp_path_factory.mktemp("ranks")
    for r in range(1, 6):
        task = dataclasses.replace(base, name=f"ur5_rank{r}", contact=ContactSpec("runtime", r),
                                   functions=RANK_FUNCTIONS)
        out[r] = (task, load(generate(task, root / task.name)))
    return out
