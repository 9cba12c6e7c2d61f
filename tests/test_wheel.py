"""An installed wheel is self-sufficient (runtime/cli/shipped.py, pyproject's package data): the
wheel built from this checkout, installed with ``pip install --target`` and imported instead of
the checkout (``PYTHONPATH``; its dependencies come from this venv), lists and generates the
shipped tasks, compiles and loads the generated C with its own ``_fastcall.c``, and runs a
part of ``hybridgen demo`` from a folder outside the repository, generating what it needs into
a cache folder. What it generates is byte-identical to the committed generated/."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "derive", "runtime", "tasks")  # what the build reads

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("wheel") is None,
    reason="pip wheel --no-build-isolation needs the `wheel` package (the dev extra pins it)")


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None,
         ) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False,
                          timeout=300)
    assert proc.returncode == 0, f"{' '.join(cmd)}\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(site folder, working folder outside the repository, environment that imports the
    installed copy and builds into a fresh cache)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # a copy: building in the checkout would write build/ and egg-info there
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy(ROOT / name, src / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    _run([*pip, "wheel", str(src), "--no-deps", "--no-build-isolation", "--no-index",
          "-w", str(tmp / "dist")], cwd=tmp)
    (wheel,) = (tmp / "dist").glob("hybridgen-*.whl")
    site = tmp / "site"
    _run([*pip, "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)],
         cwd=tmp)
    work = tmp / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site), "HYBRIDGEN_CACHE": str(tmp / "cache"),
           "MPLBACKEND": "Agg"}
    return site, work, env


def hybridgen(installed, *args: str) -> subprocess.CompletedProcess[str]:
    _, work, env = installed
    return _run([sys.executable, "-m", "hybridgen", *args], cwd=work, env=env)


def same_files(a: Path, b: Path) -> None:
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
    for path in a.iterdir():
        assert path.read_bytes() == (b / path.name).read_bytes(), path.name


def test_the_installed_copy_is_imported_and_ships_the_tasks(installed):
    site, _, _ = installed
    proc = hybridgen(installed, "tasks", "--path")
    assert Path(proc.stdout.strip()) == site / "hybridgen" / "tasks"
    listed = [line.split()[0] for line in hybridgen(installed, "tasks").stdout.splitlines()]
    assert listed == sorted(p.stem for p in (ROOT / "tasks").glob("*.toml"))
    assert sorted(p.name for p in (site / "hybridgen" / "tasks" / "robots").iterdir()) == \
        sorted(p.name for p in (ROOT / "tasks" / "robots").iterdir())


def test_codegen_and_load_from_the_wheel(installed):
    """``codegen --task ur5`` writes the committed generated/ur5; ``load`` compiles it and the
    compiled call path from the wheel's own _fastcall.c, and gives Pinocchio's torque."""
    site, work, env = installed
    proc = hybridgen(installed, "codegen", "--task", "ur5", "--out", "gen")
    assert "ur5: dynamics" in proc.stdout
    same_files(work / "gen" / "ur5", ROOT / "generated" / "ur5")
    script = (
        "import warnings; warnings.simplefilter('error')\n"
        "import hybridgen, numpy as np, pinocchio as pin\n"
        "from hybridgen import shipped\n"
        "from hybridgen.runtime import load\n"
        "from hybridgen.runtime.core import fastcall\n"
        "from hybridgen.derive.task import load_task\n"
        "module = load('gen/ur5')\n"
        "assert fastcall.extension() is not None\n"
        "print(hybridgen.__file__, fastcall.SOURCE)\n"
        "model = load_task(shipped.task_file('ur5')).robot.model\n"
        "q, v, a = (np.linspace(-0.5, 0.5, model.nv) * s for s in (1.0, 2.0, 3.0))\n"
        "tau = module['inverse_dynamics'](q=q, q_dot=v, q_ddot=a)['tau']\n"
        "ref = pin.rnea(model, model.createData(), q, v, a)\n"
        "print(float(np.abs(np.ravel(tau) - ref).max() / np.abs(ref).max()))\n")
    out = _run([sys.executable, "-c", script], cwd=work, env=env).stdout.split()
    assert all(Path(path).is_relative_to(site / "hybridgen") for path in out[:2]), out
    assert float(out[2]) < 1e-12


def test_demo_outside_a_checkout(installed):
    """``demo --only computed_torque`` in a folder that is no checkout: the shipped panda and
    ur5 generated into the cache (equal to the committed ones), both plots written."""
    _, work, _ = installed
    proc = hybridgen(installed, "demo", "--only", "computed_torque", "--out", "plots",
                     "--cache", "cache")
    assert {p.name for p in (work / "plots").iterdir()} == {"panda_computed_torque.png",
                                                            "ur5_computed_torque.png"}
    assert all(p.stat().st_size > 10_000 for p in (work / "plots").iterdir())
    (root,) = (work / "cache" / "demo").iterdir()
    assert proc.stdout.splitlines()[0] == (f"hybridgen demo: shipped tasks, generated code in "
                                           f"{Path('cache') / 'demo' / root.name / 'generated'}")
    assert sorted(p.name for p in (root / "generated").iterdir()) == ["panda", "ur5"]
    for name in ("panda", "ur5"):
        same_files(root / "generated" / name, ROOT / "generated" / name)
        assert f"{name}: |e|/|e0| at 0.2 s" in proc.stdout
