"""Shared fixtures and the error report printed at the end of the run."""

from __future__ import annotations

from collections import defaultdict

import pytest

from reference import example_robots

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
