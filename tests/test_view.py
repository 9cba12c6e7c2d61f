"""``hybridgen view`` (runtime/cli/view.py): the page of a task renders in headless Chromium
(Debian's ``chromium``) offline, with no console message, and shows the robot and the markers.

The legend box is hidden before the screenshot so that the pixel counts see only the 3D
scene. meshcat's background is a vertical gradient (one colour per row), so a pixel is part
of the scene where it differs from its row's median colour."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hybridgen.derive.contact import rotation_twist, unit_force
from hybridgen.derive.task import load_task

meshcat = pytest.importorskip("meshcat", reason="meshcat not installed: pip install -e '.[view]'")
from hybridgen import view  # noqa: E402  (needs meshcat)

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
WIDTH, HEIGHT = 640, 480
ATTEMPTS, TRY_SECONDS = 3, 60
# Each task at a configuration that puts its contact geometry in view; robots with meshes
# drawn with their collision meshes (1.2 MB pages; the visual ones are 19-29 MB).
CASES = {
    "panda_rod": None,
    "ur5_sphere": None,  # its robot.q_reference: the tool on the sphere at u = 0
    "hand_pen": None,
}


def screenshot(page: Path, profile: Path) -> list[str]:
    """Render page (software WebGL, every host name unresolvable) into the same path with
    .png; returns the console messages it logged.

    Headless Chromium now and then writes the screenshot and then never exits, or never
    finishes its virtual time budget (a CI run hung 90 s on one of four pages that render in
    3 s here): each try is bounded (--timeout for the page, a wall-clock limit for the
    process), the file on disk decides whether a try succeeded, and a failed try is repeated."""
    assert CHROMIUM is not None
    png = page.with_suffix(".png")
    stderr = ""
    for attempt in range(ATTEMPTS):
        png.unlink(missing_ok=True)
        proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--host-resolver-rules=MAP * ~NOTFOUND",
             "--disable-dev-shm-usage", "--no-first-run", "--timeout=20000",
             f"--user-data-dir={profile / f'{page.stem}-{attempt}'}",
             f"--window-size={WIDTH},{HEIGHT}", "--virtual-time-budget=1000",
             "--enable-logging=stderr", "--v=0", f"--screenshot={png}", page.as_uri()],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            _, stderr = proc.communicate(timeout=TRY_SECONDS)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, stderr = proc.communicate()
        if complete_png(png):
            return [line for line in stderr.splitlines() if ":CONSOLE" in line]
    raise AssertionError(f"no screenshot of {page.name} in {ATTEMPTS} tries: {stderr[-2000:]}")


def complete_png(path: Path) -> bool:
    """Whether path is a PNG that decodes to the whole window."""
    from PIL import Image

    try:
        with Image.open(path) as img:
            img.load()
            return img.size == (WIDTH, HEIGHT)
    except (OSError, SyntaxError):
        return False


def pixel_counts(png: Path) -> dict[str, int]:
    """Pixels of the scene (off the background gradient), orange (contact markers) and red
    (the frame's x axis), below meshcat's "Open Controls" bar."""
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(int)[30:]
    off = np.abs(img - np.median(img, axis=1, keepdims=True)).sum(-1) > 60
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange = (r > 170) & (g > 70) & (g < 190) & (b < 90)
    red = (r > 150) & (g < 80) & (b < 80)
    return {"scene": int(off.sum()), "orange": int(orange.sum()), "red": int(red.sum())}


def hide_legend(page: str) -> str:
    return page.replace("</body>", "<style>#hybridgen-legend{display:none}</style></body>", 1)


def test_page_is_offline():
    """The page inlines meshcat's viewer and every mesh: no script, style or image from the
    network (the only URLs are XML namespaces inside three.js)."""
    task = load_task(ROOT / "tasks" / "panda_rod.toml")
    page = view.render(task, view.default_configuration(task.robot.model), "collision").html
    assert "MeshCat.Viewer" in page and len(page) > 500_000
    assert not re.findall(r"""(?:src|href)\s*=\s*["']?(?:https?:)?//""", page)
    assert set(re.findall(r"https?://[^\s\"'<>)]+", page)) <= {"http://www.w3.org/1999/xhtml"}


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> dict[str, tuple[list[str], dict[str, int]]]:
    """Console messages and pixel counts of each task of CASES and of "bad", an empty meshcat
    scene whose script throws."""
    if CHROMIUM is None:
        pytest.skip("headless Chromium not installed (Debian: apt-get install chromium)")
    folder = tmp_path_factory.mktemp("view")
    pages = {}
    for name, q in CASES.items():
        task = load_task(ROOT / "tasks" / f"{name}.toml")
        pages[name] = view.render(task, view.parse_configuration(
            q, task.robot.model, reference=task.q_reference), "collision").html
    empty = meshcat.Visualizer(window=view._SceneWindow()).static_html()
    pages["bad"] = empty.replace("</body>", "<script>no_such_function();</script></body>")
    paths = []
    for name, page in pages.items():
        paths.append(folder / f"{name}.html")
        paths[-1].write_text(hide_legend(page), encoding="utf-8")
    logs = [screenshot(path, folder) for path in paths]
    return {path.stem: (log, pixel_counts(path.with_suffix(".png")))
            for path, log in zip(paths, logs, strict=True)}


@pytest.mark.parametrize("name", CASES)
def test_screenshot_shows_robot_and_markers(shots, name):
    console, counts = shots[name]
    assert console == [], console
    # Measured (640 x 450 px): scene 12.6k-17.3k, orange 87-1011, red 44-71 px (the empty
    # scene: 863, 0, 1).
    assert counts["scene"] > 0.02 * WIDTH * HEIGHT, counts
    assert counts["orange"] > 40, counts
    assert counts["red"] > 15, counts


def test_screenshot_checks_can_fail(shots):
    """The empty scene whose script throws: the console check and the pixel counts see it."""
    console, counts = shots["bad"]
    assert any("no_such_function is not defined" in line for line in console), console
    assert counts["scene"] < 0.02 * WIDTH * HEIGHT and counts["orange"] == 0, counts


def test_wrench_and_twist_lines():
    """A column of N drawn through its central axis, of T along its screw axis (000 Sec. 3):
    back to the line the vectors were made from."""
    o = np.array([0.3, -0.2, 0.5])
    p, d = np.array([1.0, 2.0, -0.5]), np.array([0.0, 0.6, 0.8])
    w = unit_force(p - o, d)  # about o
    point, direction, couple = view._wrench_line(w, o)
    assert not couple and np.allclose(direction, d)
    assert np.allclose(np.cross(point - p, d), 0.0, atol=1e-12)
    point, direction, rotation = view._twist_line(rotation_twist(p - o, d), o)
    assert rotation and np.allclose(direction, d)
    assert np.allclose(np.cross(point - p, d), 0.0, atol=1e-12)
    assert view._wrench_line(np.array([0, 0, 0, 0, 0, 2.0]), o)[2]  # a pure couple


def test_robot_geometry():
    """example-robot-data's visual meshes carried onto the reduced model (the Panda's locked
    fingers keep theirs); capsules for a URDF without <visual>."""
    panda = load_task(ROOT / "tasks" / "panda_plane.toml")
    shapes, kind = view.robot_geometry(panda, "visual")
    assert kind == "the URDF's visual meshes" and shapes.ngeoms >= 10
    assert all(obj.meshPath.endswith(".dae") for obj in shapes.geometryObjects)
    assert any("finger" in obj.name for obj in shapes.geometryObjects)
    assert max(obj.parentJoint for obj in shapes.geometryObjects) < panda.robot.model.njoints
    hand = load_task(ROOT / "tasks" / "hand_pen.toml")
    shapes, kind = view.robot_geometry(hand)
    assert kind.startswith("capsules") and shapes.ngeoms > hand.robot.model.njoints


def hybridgen_view(capsys, *args: str | Path) -> tuple[int, str, str]:
    from hybridgen.__main__ import main

    status = main(["view", *map(str, args)])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


@pytest.mark.parametrize("args, expected", [
    (["tasks/none.toml"], "task file not found: tasks/none.toml"),
    (["tasks/panda_plane.toml", "--q", "0.1", "0.2"],
     "--q: expected 7 numbers (nq of the task's model, joints panda_joint1"),
    (["tasks/panda_plane.toml", "--q", "0", "0", "0", "-1", "0", "1", "nan"],
     "--q: every value must be finite"),
    (["tasks/panda_plane.toml", "--out", "tasks"], "--out tasks: a folder, not a file name"),
])
def test_cli_errors(capsys, monkeypatch, args, expected):
    """One line naming the field, exit status 2 (``main`` returns it: nothing raised)."""
    monkeypatch.chdir(ROOT)
    status, _, err = hybridgen_view(capsys, *args)
    assert status == 2 and err.startswith("hybridgen view: error: "), err
    assert expected in err and len(err.strip().splitlines()) == 1, err


def test_cli_writes_page(capsys, tmp_path):
    out = tmp_path / "scene.html"
    status, text, err = hybridgen_view(capsys, ROOT / "tasks" / "panda_plane.toml", "--geometry",
                                       "collision", "--out", out)
    assert status == 0, err
    assert f"panda_plane -> {out}" in text and "3 columns of N as wrenches" in text
    assert "<title>hybridgen view: panda_plane</title>" in out.read_text(encoding="utf-8")
