"""Shared fixtures and the error report printed at the end of the run."""

from __future__ import annotations

import functools
import json
import os
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from reference import example_robots

ROOT = Path(__file__).resolve().parents[1]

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


@functools.cache
def _q_reference(name: str) -> tuple[float, ...]:
    from hybridgen.derive.task import load_task

    q = load_task(ROOT / "tasks" / f"{name}.toml").q_reference
    assert q is not None, f"tasks/{name}.toml declares no robot.q_reference"
    return q


def q_reference(name: str) -> np.ndarray:
    """tasks/<name>.toml's robot.q_reference (nq, rad or m; a fresh array each call): the
    tests start where the task says its contact is met, not from a copy of it."""
    return np.array(_q_reference(name))


@pytest.fixture(scope="module")
def tasks(request):
    """{name: Task} of tasks/<name>.toml for each name in the test module's TASKS."""
    from hybridgen.derive.task import load_task

    return {name: load_task(ROOT / "tasks" / f"{name}.toml") for name in request.module.TASKS}


@pytest.fixture(scope="module")
def modules(request):
    """{name: GeneratedModule} of generated/<name>/ for each name in the test module's TASKS."""
    from hybridgen.runtime import load

    return {name: load(ROOT / "generated" / name) for name in request.module.TASKS}


def status_call(fn, values: dict) -> tuple[int, dict]:
    """(status, outputs) of ``fn(**values)``: a refused call's outputs are the ones it kept
    (tau_safe, or none) instead of an exception."""
    from hybridgen.runtime import InputError, StatusError

    try:
        out = fn(**values)
    except (StatusError, InputError) as err:
        return fn.last_status, dict(err.kept)
    return fn.last_status, out



def orthogonality_accepted(fn, values: dict, margin: float) -> bool:
    """The ``orthogonality`` condition of ``fn`` at ``values`` against numpy's ``margin``
    (ORTHOGONALITY_TOLERANCE less the largest cosine between the two bases): where it is
    positive the call is accepted (OK, or NEAR_SINGULAR/SATURATED at a random q) with that
    output to 1e-15, else refused (INVALID_INPUT, -6). True where accepted."""
    status, out = status_call(fn, values)
    if margin > 0:
        assert status in (0, 2, 3), status
        assert abs(out["orthogonality"].item() - margin) < 1e-15
        return True
    assert status == -6, (status, margin)
    return False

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

    base = load_task(ROOT / "tasks" / "ur5.toml")
    out = {}
    root = tmp_path_factory.mktemp("ranks")
    for r in range(1, 6):
        task = dataclasses.replace(base, name=f"ur5_rank{r}", contact=ContactSpec("runtime", r),
                                   functions=RANK_FUNCTIONS)
        out[r] = (task, load(generate(task, root / task.name)))
    return out


@pytest.fixture(scope="session")
def probe_folder(tmp_path_factory):
    """The test-only contract_probe folder (tests/contract_probe.py): an spd and an
    identity_plus_spd input and a converged output, generated by derive/codegen.py."""
    from contract_probe import generate_probe

    return generate_probe(tmp_path_factory.mktemp("probe"))


@pytest.fixture(scope="session")
def probe_module(probe_folder):
    from hybridgen.runtime import load

    return load(probe_folder)
