"""examples/embed builds from the generated files and libm alone, for any task, with sizes,
joint table and status codes from the generated header only; q is built with
<task>_q_from_angles (cos, sin for a continuous joint)."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EMBED = ROOT / "examples" / "embed"
ALLOWED_LIBS = ("linux-vdso", "libm.so", "libc.so", "/lib64/ld-linux", "ld-linux")


def _stage(tmp_path: Path, task: str, generated: Path | None = None) -> Path:
    """A copy of the example and of one task folder only: nothing else is reachable."""
    (tmp_path / "examples").mkdir()
    embed = tmp_path / "examples" / "embed"
    shutil.copytree(EMBED, embed, ignore=shutil.ignore_patterns("build"))
    if generated is None:
        generated = ROOT / "generated" / task
    shutil.copytree(generated, tmp_path / "generated" / task)
    return embed


def _make(embed: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-C", str(embed), *args], capture_output=True, text=True,
                          check=False)


def _assert_libc_libm_only(binary: Path) -> None:
    assert binary.is_file(), binary
    libs = subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    names = {line.split()[0] for line in libs.splitlines() if line.strip()}
    assert all(any(n.startswith(a) or a in n for a in ALLOWED_LIBS) for n in names), names


def _header_size(header: Path, task: str, name: str) -> int:
    match = re.search(rf"^#define {task.upper()}_{name} (\d+)", header.read_text(), re.M)
    assert match, f"{task.upper()}_{name} not in {header}"
    return int(match.group(1))


JOINT_LINE = re.compile(r"^joint (\d+) (\S+) (revolute|prismatic|continuous) idx_q (\d+) "
                        r"idx_v (\d+) lower (\S+) upper (\S+) ", re.M)


def _joint_table(stdout: str) -> list[dict]:
    return [{"name": m[2], "kind": m[3], "idx_q": int(m[4]), "idx_v": int(m[5]),
             "lower": float(m[6]), "upper": float(m[7])} for m in JOINT_LINE.finditer(stdout)]


def _first_q(stdout: str) -> list[float]:
    match = re.search(r"^q at tick 0:(.*)$", stdout, re.M)
    assert match, stdout
    return [float(x) for x in match.group(1).split()]


def _check_q_against_table(joints: list[dict], q: list[float], nq: int, nv: int) -> None:
    """q has nq entries in Pinocchio's layout: each joint owns one entry (two, cos and sin, for
    a continuous one) and one velocity index; bounded joints sit inside their limits."""
    assert len(q) == nq
    owned_q, owned_v = [], []
    for j in joints:
        owned_v.append(j["idx_v"])
        if j["kind"] == "continuous":
            c, s = q[j["idx_q"]], q[j["idx_q"] + 1]
            assert c * c + s * s == pytest.approx(1.0, abs=1e-12), (j, c, s)
            owned_q += [j["idx_q"], j["idx_q"] + 1]
        else:
            x = q[j["idx_q"]]
            if math.isfinite(j["lower"]) and math.isfinite(j["upper"]) and j["lower"] < j["upper"]:
                assert j["lower"] < x < j["upper"], (j, x)
            owned_q.append(j["idx_q"])
    assert sorted(owned_q) == list(range(nq))
    assert sorted(owned_v) == list(range(nv))


def _run_loop(embed: Path, task: str, gen: Path) -> tuple[str, list[dict], list[float]]:
    proc = _make(embed, "run", f"TASK={task}", "TICKS=50")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "50 ticks at 1000 Hz" in out
    assert "NaN input -> status -2" in out
    header = gen / f"{task}.h"
    nq, nv = _header_size(header, task, "NQ"), _header_size(header, task, "NV")
    njoints = _header_size(header, task, "NJOINTS")
    assert f"{task}: nq {nq}, nv {nv}, {njoints} joints" in out
    joints = _joint_table(out)
    assert len(joints) == njoints
    q = _first_q(out)
    _check_q_against_table(joints, q, nq, nv)
    _assert_libc_libm_only(embed / "build" / f"embed_{task}")
    return out, joints, q


@pytest.mark.parametrize("task, nq", [("panda", 7), ("double_pendulum", 2)])
def test_make_builds_and_runs_the_loop(task, nq, tmp_path):
    embed = _stage(tmp_path, task)
    _, joints, q = _run_loop(embed, task, tmp_path / "generated" / task)
    assert len(q) == nq
    assert all(j["kind"] == "revolute" for j in joints)


def test_continuous_joints_get_cos_sin(tmp_path):
    """Kinova Jaco (j2s6s200): joints 1, 4, 6 are continuous, nq 9, nv 6; main.c fills their
    two q entries with (cos, sin) of one angle via jaco_q_from_angles."""
    from hybridgen.derive.models import example_robot_urdf

    out_dir = tmp_path / "gen_out"
    gen = subprocess.run(
        [sys.executable, "-m", "hybridgen", "codegen",
         "--urdf", str(example_robot_urdf("kinova_description/robots/kinova.urdf")),
         "--frame", "j2s6s200_end_effector", "--name", "jaco", "--out", str(out_dir)],
        cwd=ROOT, capture_output=True, text=True, check=False)
    assert gen.returncode == 0, gen.stdout + gen.stderr
    embed = _stage(tmp_path, "jaco", out_dir / "jaco")
    out, joints, q = _run_loop(embed, "jaco", tmp_path / "generated" / "jaco")
    assert "jaco: nq 9, nv 6, 6 joints" in out
    continuous = [j for j in joints if j["kind"] == "continuous"]
    assert [j["name"] for j in continuous] == [f"j2s6s200_joint_{i}" for i in (1, 4, 6)]
    assert [j["idx_q"] for j in continuous] == [0, 4, 7]
    # The angle behind each (cos, sin) pair is one of the small angles around 0 main.c drives.
    for j in continuous:
        assert abs(math.atan2(q[j["idx_q"] + 1], q[j["idx_q"]])) <= 0.3 + 1e-12


@pytest.mark.parametrize("args, task, rank", [
    (("tick", "TASK=panda_rod"), "panda_rod", 2),
    (("rod",), "panda_rod", 2),  # the README's command, an alias of make tick TASK=panda_rod
    (("tick", "TASK=panda_plane"), "panda_plane", 3),
])
def test_paper_000_tick_builds_and_runs(args, task, rank, tmp_path):
    """examples/embed/rod_loop.c: contact + force_loop + decoupled_control in the 1 kHz loop
    for any task that generates them, from the task folder and libm alone; the force loop
    tracks alpha_d on every contact; an asymmetric metric gives -6."""
    embed = _stage(tmp_path, task)
    proc = _make(embed, *args, "TICKS=50")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert f"contacts: r = {rank}" in out
    assert "50 ticks at 1000 Hz: paper-000 tick" in out
    assert "asymmetric A -> status -6" in out
    match = re.search(r"^alpha_meas:(.*) \(alpha_d:(.*)\)$", out, re.M)
    assert match, out
    alpha_meas = [float(x) for x in match.group(1).split()]
    alpha_d = [float(x) for x in match.group(2).split()]
    assert len(alpha_meas) == len(alpha_d) == rank
    assert alpha_meas == pytest.approx(alpha_d, rel=1e-6)
    _assert_libc_libm_only(embed / "build" / f"tick_{task}")


@pytest.mark.parametrize("task, rank", [("panda_rod", 2), ("panda_plane", 3)])
def test_fused_tick_builds_and_runs(task, rank, tmp_path):
    """examples/embed/fused_loop.c: paper 000's tick as one tick_000_pd call in the 1 kHz loop
    (the damping on this tick's theta, T_dot_beta), the synthetic wrench N alpha_d on the
    previous tick's N (the file's header): the force loop still tracks alpha_d, to the change
    of N over one tick (measured 1.8e-5 relative)."""
    embed = _stage(tmp_path, task)
    proc = _make(embed, "fused", f"TASK={task}", "TICKS=50")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert f"contacts: r = {rank}" in out
    assert "50 ticks at 1000 Hz: fused tick_000_pd" in out
    match = re.search(r"^alpha_meas:(.*) \(alpha_d:(.*)\)$", out, re.M)
    assert match, out
    alpha_meas = [float(x) for x in match.group(1).split()]
    alpha_d = [float(x) for x in match.group(2).split()]
    assert len(alpha_meas) == len(alpha_d) == rank
    assert alpha_meas == pytest.approx(alpha_d, rel=1e-4)
    assert alpha_meas != pytest.approx(alpha_d, rel=1e-9)  # one tick late, as documented
    _assert_libc_libm_only(embed / "build" / f"fused_{task}")
    (tmp_path / "plain").mkdir()
    proc = _make(_stage(tmp_path / "plain", "panda"), "fused", "TASK=panda")
    assert proc.returncode != 0 and "fused_loop.c (make fused) needs the task's tick_000_pd" in (
        proc.stderr)


def test_tick_refuses_a_task_without_the_tick_functions(tmp_path):
    embed = _stage(tmp_path, "panda")
    proc = _make(embed, "tick", "TASK=panda")
    assert proc.returncode != 0
    assert "#error" in proc.stderr
    assert "rod_loop.c (make tick) needs the task's contact function" in proc.stderr
    assert "force_loop and decoupled_control" in proc.stderr
    assert not (embed / "build" / "tick_panda").exists()


def test_make_says_how_to_generate_a_missing_task(tmp_path):
    embed = _stage(tmp_path, "panda")
    proc = _make(embed, "run", "TASK=ur5")
    assert proc.returncode != 0
    assert "generated/ur5/ur5.c not found; generate the task first" in proc.stderr


def test_cmake_builds_every_program(tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    embed = _stage(tmp_path, "panda_rod")
    build = tmp_path / "build"
    configure = subprocess.run(["cmake", "-S", str(embed), "-B", str(build),
                                "-DTASK=panda_rod"], capture_output=True, text=True,
                               check=False)
    assert configure.returncode == 0, configure.stdout + configure.stderr
    proc = subprocess.run(["cmake", "--build", str(build), "-j", "2"], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    loop = subprocess.run([str(build / "embed_panda_rod"), "20"], capture_output=True,
                          text=True, check=False)
    assert loop.returncode == 0 and "20 ticks" in loop.stdout, loop.stdout + loop.stderr
    tick = subprocess.run([str(build / "tick_panda_rod"), "20"], capture_output=True,
                          text=True, check=False)
    assert tick.returncode == 0, tick.stdout + tick.stderr
    assert "20 ticks at 1000 Hz: paper-000 tick" in tick.stdout
    fused = subprocess.run([str(build / "fused_panda_rod"), "20"], capture_output=True,
                           text=True, check=False)
    assert fused.returncode == 0, fused.stdout + fused.stderr
    assert "20 ticks at 1000 Hz: fused tick_000_pd" in fused.stdout
    for binary in ("embed_panda_rod", "tick_panda_rod", "fused_panda_rod"):
        _assert_libc_libm_only(build / binary)


def test_cmake_leaves_the_tick_out_for_a_task_without_it(tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    embed = _stage(tmp_path, "double_pendulum")
    build = tmp_path / "build"
    configure = subprocess.run(["cmake", "-S", str(embed), "-B", str(build),
                                "-DTASK=double_pendulum"], capture_output=True, text=True,
                               check=False)
    assert configure.returncode == 0, configure.stdout + configure.stderr
    assert "double_pendulum lacks contact, force_loop or decoupled_control" in configure.stdout
    proc = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (build / "embed_double_pendulum").is_file()
    assert not (build / "tick_double_pendulum").exists()
    assert not (build / "fused_double_pendulum").exists()
