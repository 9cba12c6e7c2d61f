"""Files and the cache: atomic generation (derive/codegen.py finalize), the digests of a task
folder checked by load (runtime/core/integrity.py, module.load) and the build cache's ownership,
permission and library checks (runtime/core/build.py)."""

from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import importlib
import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest

from hybridgen.derive import codegen
from hybridgen.derive.codegen import generate
from hybridgen.derive.task import load_task
from hybridgen.runtime import load
from hybridgen.runtime.core import integrity
from hybridgen.runtime.core.build import UntrustedCacheError, compile_cached
from hybridgen.runtime.core.integrity import IntegrityError, verified_manifest

# the module (the package's attribute `build` is the function of that name)
build = importlib.import_module("hybridgen.runtime.core.build")
ROOT = Path(__file__).resolve().parents[1]
TASK = "double_pendulum"


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def task():
    return load_task(ROOT / "tasks" / f"{TASK}.toml")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    path = tmp_path / "cache"
    monkeypatch.setenv("HYBRIDGEN_CACHE", str(path))
    return path


# --- atomic generation ----------------------------------------------------------------------


def test_generated_folder_holds_the_digests(task, tmp_path):
    folder = generate(task, tmp_path / TASK)
    assert sorted(snapshot(folder)) == sorted(
        [f"{TASK}.c", f"{TASK}.h", f"{TASK}_casadi.h", "manifest.json", "manifest.sha256"]
        + [f"{TASK}_{fn}.casadi" for fn in task.functions])
    manifest = verified_manifest(folder)
    for entry in manifest["files"].values():
        data = (folder / entry["name"]).read_bytes()
        assert entry["sha256"] == hashlib.sha256(data).hexdigest()
    # `sha256sum -c manifest.sha256` checks the manifest
    digest, name = (folder / "manifest.sha256").read_text().split()
    assert name == "manifest.json"
    assert digest == hashlib.sha256((folder / "manifest.json").read_bytes()).hexdigest()
    assert list(tmp_path.iterdir()) == [folder]  # no temporary sibling left


def test_committed_folders_verify():
    for manifest in sorted((ROOT / "generated").glob("*/manifest.json")):
        verified_manifest(manifest.parent)


@pytest.mark.parametrize("failing", ["manifest", "digest", "stack"])
def test_failed_generation_leaves_the_old_folder_untouched(task, tmp_path, monkeypatch,
                                                            failing):
    """A generation that fails (or is killed) at any step before the rename leaves the old
    folder byte for byte, and removes its temporary folder."""
    folder = generate(task, tmp_path / TASK)
    (folder / "manifest.json").chmod(0o444)  # read-only: never written in place any more
    before = snapshot(folder)

    def boom(*args, **kwargs):
        raise OSError("disk full (simulated)")

    if failing == "manifest":
        original = codegen._write_synced

        def write(path, text):
            if path.name == "manifest.json":
                path.write_text(text[: len(text) // 2])  # half written, then the failure
                boom()
            original(path, text)

        monkeypatch.setattr(codegen, "_write_synced", write)
    elif failing == "digest":
        monkeypatch.setattr(integrity, "digest_line", boom)
    else:
        monkeypatch.setattr(codegen.stack_usage, "measure", boom)
    with pytest.raises(OSError, match="simulated"):
        generate(task, folder)
    assert snapshot(folder) == before
    assert list(tmp_path.iterdir()) == [folder]
    verified_manifest(folder)


def test_a_folder_that_fails_its_check_is_not_put_in_place(task, tmp_path, monkeypatch):
    folder = generate(task, tmp_path / TASK)
    before = snapshot(folder)
    monkeypatch.setattr(integrity, "files_entry",
                        lambda name, out, functions: {"source": {"name": f"{name}.c",
                                                                 "sha256": "0" * 64}})
    with pytest.raises(IntegrityError):
        generate(task, folder)
    assert snapshot(folder) == before and list(tmp_path.iterdir()) == [folder]


def test_regeneration_replaces_the_folder(task, tmp_path, monkeypatch):
    """A changed task replaces the old folder wholesale (no file of the old generation is
    left beside the new manifest), with the atomic exchange and with the two-rename
    fallback; a failing second rename in the fallback moves the old folder back."""
    folder = generate(task, tmp_path / TASK)
    (folder / "stale.txt").write_text("from an earlier generation")
    smaller = dataclasses.replace(task, functions=("dynamics",))
    generate(smaller, folder)
    assert "stale.txt" not in snapshot(folder)
    assert list(verified_manifest(folder)["functions"]) == ["dynamics"]

    monkeypatch.setattr(codegen, "_exchange", lambda a, b: False)
    generate(task, folder)
    assert list(verified_manifest(folder)["functions"]) == list(task.functions)
    assert list(tmp_path.iterdir()) == [folder]

    before = snapshot(folder)
    real_rename = os.rename

    def rename(src, dst):
        if Path(src).name.startswith(f".{TASK}.tmp-"):
            raise OSError("rename failed (simulated)")
        real_rename(src, dst)

    monkeypatch.setattr(codegen.os, "rename", rename)
    with pytest.raises(OSError, match="simulated"):
        generate(smaller, folder)
    assert snapshot(folder) == before and list(tmp_path.iterdir()) == [folder]


def test_generate_refuses_to_replace_what_is_not_a_task_folder(task, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a task folder"):
        generate(task, work)
    assert (work / "notes.txt").read_text() == "mine"
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileExistsError, match="not a folder"):
        generate(task, tmp_path / "file")


def test_cli_codegen_writes_through_generate(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hybridgen", "codegen",
                           str(ROOT / "tasks" / f"{TASK}.toml"), "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    verified_manifest(tmp_path / TASK)
    assert snapshot(tmp_path / TASK) == snapshot(ROOT / "generated" / TASK)


# --- load checks the digests ----------------------------------------------------------------


@pytest.fixture
def copy(tmp_path):
    folder = tmp_path / TASK
    shutil.copytree(ROOT / "generated" / TASK, folder)
    return folder


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("suffix", [".c", ".h", "_casadi.h", "_dynamics.casadi"])
def test_load_refuses_an_edited_c_file(copy, cache, suffix):
    """An edited C file or CasADi export (``<task>_<fn>.casadi``) is refused."""
    path = copy / f"{TASK}{suffix}"
    if suffix == ".c":
        edit(path, "9.8100000000000005e+00", "9.7100000000000005e+00")  # gravity
    else:
        path.write_text(path.read_text() + "/* edited */\n")
    with pytest.raises(IntegrityError, match=rf"{TASK}{suffix} does not match its sha256"):
        load(copy)
    assert not cache.exists()  # refused before anything was compiled


def test_load_refuses_an_edited_manifest(copy, cache):
    """h and g swapped in the manifest: the manifest no longer matches manifest.sha256."""
    manifest = json.loads((copy / "manifest.json").read_text())
    outputs = manifest["functions"]["dynamics"]["outputs"]
    names = [p["name"] for p in outputs]
    i, j = names.index("h"), names.index("g")
    outputs[i]["name"], outputs[j]["name"] = "g", "h"
    (copy / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    with pytest.raises(IntegrityError, match=r"manifest\.json does not match its sha256"):
        load(copy)


def test_load_refuses_a_folder_without_its_digests(copy, cache):
    (copy / "manifest.sha256").write_text("not a digest\n")
    with pytest.raises(IntegrityError, match=r"manifest\.sha256 is not one line"):
        load(copy)
    (copy / "manifest.sha256").unlink()
    with pytest.raises(IntegrityError, match=r"manifest\.sha256 is missing"):
        load(copy)
    shutil.copy(ROOT / "generated" / TASK / "manifest.sha256", copy)
    for name in (f"{TASK}_casadi.h", f"{TASK}_dynamics.casadi"):
        (copy / name).unlink()
        with pytest.raises(IntegrityError, match=rf"{name.replace('.', '[.]')} is missing"):
            load(copy)
        shutil.copy(ROOT / "generated" / TASK / name, copy)


@pytest.mark.parametrize(("role", "name"), [("source", f"{TASK}.c"),
                                          ("casadi_dynamics", f"{TASK}_dynamics.casadi")])
def test_load_refuses_a_resealed_manifest_that_drops_a_digest(copy, cache, role, name):
    manifest = json.loads((copy / "manifest.json").read_text())
    del manifest["files"][role]["sha256"]
    text = json.dumps(manifest).encode()
    (copy / "manifest.json").write_bytes(text)
    (copy / "manifest.sha256").write_text(integrity.digest_line(text))
    with pytest.raises(IntegrityError, match=rf"no sha256 for {role} {name.replace('.', '[.]')}"):
        load(copy)


def test_a_file_changed_between_the_check_and_the_compile_is_refused(copy, cache,
                                                                     monkeypatch):
    """build compiles the bytes it checked against the manifest's digests."""
    original = build.compile_cached

    def late_edit(*args, **kwargs):
        edit(copy / f"{TASK}.c", "9.8100000000000005e+00", "9.7100000000000005e+00")
        return original(*args, **kwargs)

    monkeypatch.setattr(build, "compile_cached", late_edit)
    with pytest.raises(IntegrityError, match=rf"{TASK}\.c does not match its sha256"):
        load(copy)


# --- the build cache ------------------------------------------------------------------------

SOURCE = "int answer(void) { return %d; }\n"


def tiny(tmp_path: Path, value: int = 42) -> Path:
    src = tmp_path / f"answer{value}.c"
    src.write_text(SOURCE % value)
    return src


def test_cache_folders_are_private_and_libraries_have_a_digest(tmp_path, cache):
    lib = compile_cached([tiny(tmp_path)], build.CFLAGS, "libanswer.so")
    for folder in (cache, lib.parent):
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert sorted(p.name for p in lib.parent.iterdir()) == ["libanswer.so",
                                                            "libanswer.so.sha256"]
    digest = hashlib.sha256(lib.read_bytes()).hexdigest()
    assert (lib.parent / "libanswer.so.sha256").read_text() == f"{digest}  libanswer.so\n"
    assert sorted(p.name for p in cache.iterdir()) == [lib.parent.name]  # no temporaries
    assert compile_cached([tiny(tmp_path)], build.CFLAGS, "libanswer.so") == lib


def test_fallback_cache_is_per_user(tmp_path, monkeypatch):
    monkeypatch.delenv("HYBRIDGEN_CACHE", raising=False)

    def no_home():
        raise RuntimeError("no home directory")

    monkeypatch.setattr(Path, "home", staticmethod(no_home))
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path))
    assert build.cache_dir() == tmp_path / f"hybridgen-cache-{os.getuid()}"
    root = build.trusted_cache_dir()
    assert stat.S_IMODE(root.stat().st_mode) == 0o700
    monkeypatch.setattr(os, "getuid", lambda: 4242)
    assert build.cache_dir() == tmp_path / "hybridgen-cache-4242"


PROBE = textwrap.dedent("""\
    import ctypes, sys
    from pathlib import Path
    from hybridgen.runtime.core.build import CFLAGS, compile_cached
    lib = compile_cached([Path(sys.argv[1])], CFLAGS, "libanswer.so")
    print(lib, ctypes.CDLL(str(lib)).answer())
""")


@pytest.mark.parametrize("damage", ["truncated", "no digest", "other digest"])
def test_a_damaged_cached_library_is_rebuilt_not_mapped(tmp_path, cache, damage):
    """Mapping a truncated library kills the process (SIGBUS): the digest check rebuilds it;
    checked in a fresh process that then calls the library."""
    src = tiny(tmp_path)
    lib = compile_cached([src], build.CFLAGS, "libanswer.so")
    good = lib.read_bytes()
    if damage == "truncated":
        lib.write_bytes(good[: len(good) // 3])
    elif damage == "no digest":
        lib.write_bytes(good[: len(good) // 3])
        (lib.parent / "libanswer.so.sha256").unlink()
    else:
        (lib.parent / "libanswer.so.sha256").write_text(f"{'0' * 64}  libanswer.so\n")
    proc = subprocess.run([sys.executable, "-c", PROBE, str(src)], capture_output=True,
                          text=True, check=False, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [str(lib), "42"]
    assert lib.read_bytes() == good
    assert sorted(p.name for p in cache.iterdir()) == [lib.parent.name]


@pytest.mark.parametrize("where", ["root", "entry", "library"])
def test_a_group_or_world_writable_cache_is_refused(tmp_path, cache, where):
    src = tiny(tmp_path)
    lib = compile_cached([src], build.CFLAGS, "libanswer.so")
    path = {"root": cache, "entry": lib.parent, "library": lib}[where]
    path.chmod(0o777 if path.is_dir() else 0o666)
    with pytest.raises(UntrustedCacheError, match=rf"{path}: writable by group or others"):
        compile_cached([src], build.CFLAGS, "libanswer.so")


@pytest.mark.parametrize("where", ["root", "entry"])
def test_a_cache_owned_by_another_user_is_refused(tmp_path, cache, monkeypatch, where):
    """Run as root here: the owner check is tested with another current uid, for the cache
    folder and for an entry another user planted (the folder itself is ours)."""
    src = tiny(tmp_path)
    lib = compile_cached([src], build.CFLAGS, "libanswer.so")
    me = os.getuid()
    if where == "root":
        monkeypatch.setattr(os, "getuid", lambda: me + 4242)
        path, owner, current = cache, me, me + 4242
    else:
        path, owner, current = lib.parent, me + 4242, me
        real_lstat = os.lstat

        def lstat(p, *args, **kwargs):
            info = real_lstat(p, *args, **kwargs)
            if Path(p) == path:
                fields = list(info)
                fields[stat.ST_UID] = me + 4242
                return os.stat_result(fields)
            return info

        monkeypatch.setattr(os, "lstat", lstat)
    with pytest.raises(UntrustedCacheError,
                       match=rf"{path}: owned by uid {owner}, not by the current user "
                             rf"\(uid {current}\)"):
        compile_cached([src], build.CFLAGS, "libanswer.so")


def test_a_symlinked_cache_entry_is_refused(tmp_path, cache):
    src = tiny(tmp_path)
    lib = compile_cached([src], build.CFLAGS, "libanswer.so")
    elsewhere = tmp_path / "elsewhere"
    lib.parent.rename(elsewhere)
    lib.parent.symlink_to(elsewhere)
    with pytest.raises(UntrustedCacheError, match="symbolic link"):
        compile_cached([src], build.CFLAGS, "libanswer.so")


RACER = textwrap.dedent("""\
    import ctypes, sys, time
    from pathlib import Path
    from hybridgen.runtime.core.build import CFLAGS, compile_cached
    go = Path(sys.argv[2])
    print("ready", flush=True)
    while not go.exists():
        time.sleep(0.001)
    for src in sorted(Path(sys.argv[1]).glob("*.c")):
        lib = compile_cached([src], CFLAGS, "libanswer.so")
        print(lib, ctypes.CDLL(str(lib)).answer(), flush=True)
""")


def test_concurrent_builds_do_not_collide(tmp_path, cache):
    """Two processes build the same fresh sources at the same moment: both load a complete
    library, one entry per source, no temporary left."""
    sources = tmp_path / "sources"
    sources.mkdir()
    for value in range(4):
        tiny(sources, value)
    go = tmp_path / "go"
    racers = [subprocess.Popen([sys.executable, "-c", RACER, str(sources), str(go)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
              for _ in range(2)]
    for racer in racers:
        assert racer.stdout is not None and racer.stdout.readline().strip() == "ready"
    go.touch()
    results = []
    for racer in racers:
        out, err = racer.communicate(timeout=120)
        assert racer.returncode == 0, err
        results.append(out.split())
    assert results[0] == results[1]
    assert results[0][1::2] == ["0", "1", "2", "3"]
    entries = sorted(p.name for p in cache.iterdir())
    assert len(entries) == 4 and not any(name.startswith(".") for name in entries)
    for lib in map(Path, results[0][::2]):
        assert (lib.parent / "libanswer.so.sha256").read_text() == (
            f"{hashlib.sha256(lib.read_bytes()).hexdigest()}  libanswer.so\n")


def test_a_concurrent_build_that_wins_the_rename_is_kept(tmp_path, cache):
    src = tiny(tmp_path)
    lib = compile_cached([src], build.CFLAGS, "libanswer.so")
    winner = lib.stat().st_ino
    other = tmp_path / "other"
    other.mkdir()
    (other / "libanswer.so").write_bytes(b"would be a second build")
    build._install(other, lib.parent, "libanswer.so")
    assert lib.stat().st_ino == winner and ctypes.CDLL(str(lib)).answer() == 42


def _paths_in(message: str) -> list[Path]:
    return [Path(word.rstrip(":,")) for word in message.split() if word.startswith("/")]


def test_a_compile_failure_names_files_that_still_exist(tmp_path, cache):
    """The build compiles copies in a folder it removes: the message names the caller's
    source, with the compiler's line, not the removed copy (it named `.src-*/broken.c`)."""
    src = tmp_path / "broken.c"
    src.write_text("int broken(void) { return undeclared; }\n")
    with pytest.raises(build.BuildError) as err:
        compile_cached([src], build.CFLAGS, "libbroken.so")
    message = str(err.value)
    assert f"{src}:1:" in message  # the compiler's diagnostic, on the caller's file
    assert ".src-" not in message


def test_a_failed_stack_usage_build_keeps_the_sources(tmp_path, cache):
    """codegen measures the stack in its temporary task folder and removes the folder on a
    failure: the message names a kept copy of the C and its headers, which compiles to the
    same error (it named the removed folder's file)."""
    from hybridgen.derive import stack_usage

    folder = tmp_path / ".double_pendulum.tmp-1"
    folder.mkdir()
    (folder / "task.h").write_text("#define UNDECLARED undeclared\n")
    (folder / "task.c").write_text('#include "task.h"\nint f(void) { return UNDECLARED; }\n')
    with pytest.raises(build.BuildError) as err:
        stack_usage.measure(folder / "task.c", folder, {"f": "f"})
    shutil.rmtree(folder)
    message = str(err.value)
    assert str(folder) not in message
    kept = [p for p in _paths_in(message) if p.name == "task.c"]
    assert kept and all(p.is_file() for p in kept), message
    assert (kept[0].parent / "task.h").read_text() == "#define UNDECLARED undeclared\n"
    assert f"{kept[0]}:2:" in message
