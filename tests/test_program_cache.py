"""The on-disk cache of built programs (clbox.runtime.program_cache): a new runtime makes its program
from the binary a source build left, renders the same bits, and never trusts a damaged, foreign or
shared file."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from clbox.engine import Renderer
from clbox.runtime import device as device_mod
from clbox.runtime import program_cache
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE = load_scene(ROOT / "animations" / "paper" / "fig3c.toml").replace(
    **{"render.width": 24, "render.height": 16, "render.aa": 1})


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    """An empty user cache, and runtimes made afresh (a new context) for every Renderer."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(device_mod, "_RUNTIMES", {})
    r = Renderer()
    if not r.runtime.caches_binaries:
        pytest.skip("the program cache is for PoCL devices")
    return tmp_path / "cache" / "clbox" / "programs"


def _fresh_render(monkeypatch):
    monkeypatch.setattr(device_mod, "_RUNTIMES", {})
    r = Renderer()
    frame = r.render(SCENE)
    return r.runtime, frame


def _cached_files(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.bin")) if folder.is_dir() else []


def test_a_new_process_builds_from_the_cached_binary_with_the_same_bits(cache_home, monkeypatch):
    first, a = _fresh_render(monkeypatch)
    assert first.builds == 1 and first.binary_hits == 0
    files = _cached_files(cache_home)
    assert len(files) == 1 and files[0].stat().st_mode & 0o077 == 0  # private to this user
    second, b = _fresh_render(monkeypatch)
    assert second is not first and second.binary_hits == 1
    assert a.kernel_hash == b.kernel_hash and set(a.passes) == set(b.passes)
    for name in a.passes:
        np.testing.assert_array_equal(a.passes[name], b.passes[name], err_msg=name)


@pytest.mark.parametrize("damage", ["flip a byte", "truncate", "another key", "writable by others"])
def test_a_damaged_or_foreign_file_is_a_miss_and_is_replaced(cache_home, monkeypatch, damage):
    _, a = _fresh_render(monkeypatch)
    (path,) = _cached_files(cache_home)
    data = path.read_bytes()
    if damage == "flip a byte":
        path.write_bytes(data[:-1] + bytes([data[-1] ^ 0xFF]))
    elif damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "another key":
        header, _, body = data.partition(b"\n")
        parts = header.split(b" ")
        parts[2] = b"0" * len(parts[2])
        path.write_bytes(b" ".join(parts) + b"\n" + body)
    else:
        os.chmod(path, 0o666)
    rt, b = _fresh_render(monkeypatch)
    assert rt.binary_hits == 0  # built from source again
    np.testing.assert_array_equal(a.passes["RGBA"], b.passes["RGBA"])
    if damage != "writable by others":  # the good binary was written back in place of the bad one
        rt2, _ = _fresh_render(monkeypatch)
        assert rt2.binary_hits == 1


def test_no_usable_cache_folder_only_leaves_the_cache_out(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder would go")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    rt, frame = _fresh_render(monkeypatch)
    assert frame.passes["RGBA"].shape == (16, 24, 4) and rt.binary_hits == 0
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # the XDG rule: ignored, then ~/.cache
    monkeypatch.setenv("HOME", "relative-home")
    assert program_cache.cache_file("ab" * 32) is None and program_cache.load("ab" * 32) is None


def test_load_checks_the_key_and_the_checksum(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    key, other = "1" * 64, "2" * 64
    program_cache.save(key, b"binary bytes")
    assert program_cache.load(key) == b"binary bytes"
    assert program_cache.load(other) is None  # no file
    program_cache.cache_file(key).rename(program_cache.cache_file(other))
    assert program_cache.load(other) is None  # the file's header names another program
    program_cache.save(key, b"")  # nothing to keep
    assert program_cache.load(key) is None


def test_a_binary_the_driver_refuses_is_built_from_source(cache_home, monkeypatch):
    """A file that is whole and names the program, but whose binary the driver cannot load (another
    driver build behind the same version strings, say): the source build takes over."""
    _, a = _fresh_render(monkeypatch)
    (path,) = _cached_files(cache_home)
    key = next(k for k in device_mod._RUNTIMES[None]._programs)
    program_cache.save(key, b"not a program binary" * 100)
    assert path.read_bytes().count(b"not a program binary") == 100
    rt, b = _fresh_render(monkeypatch)
    assert rt.binary_hits == 0
    np.testing.assert_array_equal(a.passes["RGBA"], b.passes["RGBA"])


def test_the_cache_keeps_a_bounded_number_of_programs(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(program_cache, "_MAX_FILES", 8)
    keys = [f"{k:02x}" * 32 for k in range(20)]
    for key in keys:
        program_cache.save(key, key.encode())
    kept = list((tmp_path / "clbox" / "programs").glob("*.bin"))
    assert 6 <= len(kept) <= 8
    assert program_cache.load(keys[-1]) == keys[-1].encode()  # the newest are kept
