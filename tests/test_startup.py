"""Start-up and write paths: what each short command imports, the DSL parser's on-disk cache, the
device choice's short cut, and the PNG/TIFF conversion that overlaps the encoder (same bits, same
bytes). Nothing here asserts on seconds: scripts/startup.py measures those."""
from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from clbox.errors import DslError

ROOT = Path(__file__).resolve().parents[1]

HEAVY = ("numpy", "pyopencl", "distributed", "dask", "lark", "OpenImageIO")

# Run a clbox command in a fresh interpreter and write the top-level packages it imported to a file
# (an atexit hook, so it runs however click exits).
_PROBE = """
import atexit, json, sys
out = sys.argv[1]
full = sys.argv.pop(2) == "full"
atexit.register(lambda: open(out, "w").write(json.dumps(sorted({m if full else m.split(".")[0] for m in sys.modules}))))
sys.argv = ["clbox", *sys.argv[2:]]
from clbox.cli import main
main()
"""


def _env(tmp_path: Path, **extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")  # the parser cache of these processes stays here
    env.update(extra)
    return env


def _imported(tmp_path: Path, *args: str, full: bool = False) -> tuple[set[str], subprocess.CompletedProcess]:
    """The top-level packages (``full``: every module) a clbox command imported."""
    out = tmp_path / "modules.json"
    p = subprocess.run([sys.executable, "-c", _PROBE, str(out), "full" if full else "top", *args], cwd=tmp_path,
                       env=_env(tmp_path), capture_output=True, text=True, timeout=120)
    return set(json.loads(out.read_text())), p


def test_help_imports_nothing_heavy(tmp_path):
    mods, p = _imported(tmp_path, "--help")
    assert p.returncode == 0 and "Usage" in p.stdout
    assert not mods & set(HEAVY), sorted(mods & set(HEAVY))
    assert "clbox" in mods and "click" in mods


def test_shape_check_imports_no_opencl_images_or_dask(tmp_path):
    mods, p = _imported(tmp_path, "shape", "check", "cube(2)")
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "cube(h=2)"
    assert not mods & {"pyopencl", "distributed", "dask", "OpenImageIO"}, sorted(mods)


def test_devices_imports_no_dask_dsl_or_images(tmp_path):
    mods, p = _imported(tmp_path, "devices")
    assert p.returncode == 0, p.stderr  # this project always has PoCL (pyopencl[pocl])
    assert "pyopencl" in mods
    assert not mods & {"distributed", "dask", "lark", "OpenImageIO"}, sorted(mods)


def test_serial_still_imports_no_farm_machinery(tmp_path):
    """A still in this process (no --executor, --workers or scheduler) needs the tile grid only: not the
    driver, the executors or Dask; the farm package's names load on first use."""
    mods, p = _imported(tmp_path, "render", str(ROOT / "animations" / "paper" / "fig3c.toml"), "--size", "32x18",
                        "-q", "-o", str(tmp_path / "still.png"), full=True)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "still.png").is_file()
    assert "clbox.farm.tiles" in mods
    assert not mods & {"clbox.farm.driver", "clbox.farm.executors", "clbox.farm.tasks", "distributed", "dask"}, \
        sorted(m for m in mods if m.startswith(("clbox.farm", "dask", "distributed")))
    import clbox.farm

    assert clbox.farm.make_executor.__module__ == "clbox.farm.executors"  # the lazy names still resolve
    assert set(clbox.farm.__all__) <= set(dir(clbox.farm))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        clbox.farm.nope  # noqa: B018


# A __main__ module that calls main() (as the console script does); an object in its globals says,
# from its __del__, when Python's own shutdown tears the module down.
_ENTRY = """
import atexit, os, sys
class Finalised:
    def __del__(self):
        os.write(2, b"[finalised]")
if sys.argv[1] == "hooked":
    atexit.register(lambda: os.write(2, b"[hook]"))
marker = Finalised()
sys.argv = ["clbox", *sys.argv[2:]]
from clbox.cli import main
main()
"""


@pytest.mark.parametrize("args,status,out", [(["--version"], 0, "clbox, version"), (["shape", "check", "cube("], 1, ""),
                                             (["no-such-command"], 2, ""), (["shape", "check", "cube(2)"], 0, "cube(h=2)")])
def test_the_program_ends_with_its_status_and_output_but_without_python_shutdown(tmp_path, args, status, out):
    runs = {how: subprocess.run([sys.executable, "-c", _ENTRY, how, *args], cwd=tmp_path, env=_env(tmp_path),
                                capture_output=True, text=True, timeout=120) for how in ("plain", "hooked")}
    for how, p in runs.items():
        assert p.returncode == status, (how, p.stderr)
        assert out in p.stdout and (status == 0 or "rror" in p.stderr), (how, p.stdout, p.stderr)
    assert "[finalised]" not in runs["plain"].stderr  # _end_process ended it after the atexit hooks
    # a hook registered before main() (coverage, a wrapper) runs, and Python shuts down as usual
    assert "[hook]" in runs["hooked"].stderr and "[finalised]" in runs["hooked"].stderr
    assert runs["plain"].stdout == runs["hooked"].stdout


def test_main_called_from_a_module_leaves_the_shutdown_alone(tmp_path):
    (tmp_path / "wrapper.py").write_text(
        "import atexit, sys\nfrom clbox.cli import main\n\n\ndef run():\n    try:\n        main()\n"
        "    except SystemExit as e:\n        print('status', e.code, 'hooks', atexit._ncallbacks())\n    sys.exit(3)\n")
    p = subprocess.run([sys.executable, "-c", "import sys, wrapper; sys.argv = ['clbox', '--version']; wrapper.run()"],
                       cwd=tmp_path, env=_env(tmp_path, PYTHONPATH=os.pathsep.join([str(ROOT), str(tmp_path)])),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 3, p.stderr
    assert "status 0 hooks 0" in p.stdout


# ------------------------------------------------------------------------------------- parser cache

GOOD = ["cube(2)", "rotate(cube(2.5), y=$spin) | sphere(2.8)", "let a = 2; blend(hypersphere(a), hypercube(2), 0.3)",
        "-1 ^ $a", "1.5e3deg + .5rad", "((sphere(1)))  # a comment", "sphere(2) & cube(2.5) | octahedron(3)"]
BAD = ["cube(", "cube(2))", "1 +* 2", "$", "let = 3", "cube(2) @", "", "# only a comment", "cube(2,,)",
       "cube(h=1, 2)", "1e999", "let a = 1 cube(a)", "sphere(2) |"]


def _outcomes() -> list[str]:
    from clbox.dsl.parser import parse  # lark's parser itself, not the syntax-tree cache in front of it

    got = []
    for text in GOOD + BAD:
        try:
            got.append(repr(parse(text)))
        except DslError as err:
            got.append(f"DslError {err.message!r} {err.span!r}")
    return got


@pytest.fixture
def parser_with_cache(tmp_path, monkeypatch):
    """clbox.dsl.parser with its cache folder under tmp_path; the process's parser is rebuilt after."""
    from clbox.dsl import parser

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    parser._lark.cache_clear()
    yield parser
    parser._lark.cache_clear()


@pytest.fixture(scope="module")
def fresh_outcomes(tmp_path_factory):
    """Parse results of a parser built from the grammar (the cache folder is a file: no cache)."""
    from clbox.dsl import parser

    blocker = tmp_path_factory.mktemp("nocache") / "a-file"
    blocker.write_text("not a folder")
    old = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(blocker)
    try:
        parser._lark.cache_clear()
        got = _outcomes()
        assert parser.parser_origin == "built"
    finally:
        parser._lark.cache_clear()
        if old is None:
            del os.environ["XDG_CACHE_HOME"]
        else:
            os.environ["XDG_CACHE_HOME"] = old
    assert not (blocker.parent / "a-file" / "clbox").exists()
    return got


def test_parser_is_built_once_then_loaded_with_the_same_results(parser_with_cache, fresh_outcomes, tmp_path):
    parser = parser_with_cache
    path = parser.cache_path()
    assert path is not None and path.parent == tmp_path / "cache" / "clbox"
    assert _outcomes() == fresh_outcomes
    assert parser.parser_origin == "built" and path.is_file()
    assert path.stat().st_mode & 0o077 == 0 and path.parent.stat().st_mode & 0o077 == 0
    parser._lark.cache_clear()
    assert _outcomes() == fresh_outcomes
    assert parser.parser_origin == "cache", parser.cache_note


def test_a_second_process_loads_the_cache(tmp_path):
    code = ("import json, sys; from clbox.dsl import parser; parser.parse('cube(1)');"
            "print(json.dumps([parser.parser_origin, str(parser.cache_path())]))")
    runs = [subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(tmp_path), capture_output=True,
                           text=True, timeout=120) for _ in range(2)]
    assert [r.returncode for r in runs] == [0, 0], runs[0].stderr + runs[1].stderr
    (first, path), (second, path2) = (json.loads(r.stdout) for r in runs)
    assert (first, second) == ("built", "cache") and path == path2
    assert Path(path).is_file() and Path(path).is_relative_to(tmp_path / "cache")
    assert runs[1].stderr == ""


class _Boom:  # a pickle that would run code when loaded
    def __reduce__(self):
        return (os.mkdir, (_Boom.target,))


@pytest.mark.parametrize("damage", ["garbage", "truncated", "header only", "other key", "empty", "code",
                                    "shared mode", "folder"])
def test_a_bad_cache_file_is_rebuilt_silently(parser_with_cache, fresh_outcomes, tmp_path, damage, capfd):
    parser = parser_with_cache
    _outcomes()  # writes the cache
    path = parser.cache_path()
    good = path.read_bytes()
    header = good.split(b"\n", 1)[0]
    if damage == "garbage":
        path.write_bytes(os.urandom(4000))
    elif damage == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif damage == "header only":
        path.write_bytes(header + b"\n")
    elif damage == "other key":
        path.write_bytes(header[:-4] + b"beef\n" + good.split(b"\n", 1)[1])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "code":
        _Boom.target = str(tmp_path / "pwned")
        path.write_bytes(header + b"\n" + pickle.dumps(_Boom()))
    elif damage == "shared mode":
        path.chmod(0o666)
    elif damage == "folder":
        path.unlink()
        path.mkdir()
    parser._lark.cache_clear()
    assert _outcomes() == fresh_outcomes
    assert parser.parser_origin == "built" and parser.cache_note
    assert not (tmp_path / "pwned").exists()
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    if damage != "folder":  # rewritten whole, private again: the next process loads it
        assert path.read_bytes().split(b"\n", 1)[0] == header and path.stat().st_mode & 0o077 == 0
        parser._lark.cache_clear()
        assert _outcomes() == fresh_outcomes and parser.parser_origin == "cache"


def test_an_unwritable_cache_folder_is_left_out_silently(parser_with_cache, fresh_outcomes, tmp_path, monkeypatch,
                                                        capfd):
    parser = parser_with_cache
    blocker = tmp_path / "cache"
    blocker.write_text("a file where the cache folder would go")
    assert _outcomes() == fresh_outcomes and parser.parser_origin == "built"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # ignored (XDG), then ~/.cache: no HOME here
    monkeypatch.setenv("HOME", "")
    monkeypatch.setattr(os.path, "expanduser", lambda p: p)
    parser._lark.cache_clear()
    assert parser.cache_path() is None
    assert _outcomes() == fresh_outcomes and parser.parser_origin == "built"
    assert not (tmp_path / "relative").exists() and not Path("relative/path").exists()
    assert capfd.readouterr() == ("", "")


# ---------------------------------------------------------------------------------------- devices

class _FakeDevice(SimpleNamespace):
    pass


class _FakePlatform:
    def __init__(self, name, types):
        self.name = name
        self.devices = [_FakeDevice(name=f"{name}-{i}", type=t) for i, t in enumerate(types)]
        self.calls = 0

    def get_devices(self):
        self.calls += 1
        return list(self.devices)


CPU, GPU, ACC = 2, 4, 8


def _reference_choice(platforms):
    """choose_device's rule as it was written first: score every device, the first best wins."""
    candidates = []
    for p in platforms:
        for d in p.get_devices():
            score = (("portable computing language" in p.name.lower()) * 2
                     + bool(d.type & CPU) - ("oclgrind" in p.name.lower()) * 4)
            candidates.append((score, d))
    candidates.sort(key=lambda sd: -sd[0])
    return candidates[0][1] if candidates else None


def test_default_device_choice_is_unchanged_and_skips_hopeless_platforms(monkeypatch):
    from clbox.errors import DeviceError
    from clbox.runtime import device

    fake_cl = SimpleNamespace(device_type=SimpleNamespace(CPU=CPU, GPU=GPU, ACCELERATOR=ACC))
    monkeypatch.setattr(device, "_cl", lambda: fake_cl)
    rng = np.random.default_rng(5)
    names = ["Oclgrind", "Portable Computing Language", "NVIDIA CUDA", "Intel(R) OpenCL"]
    kinds = [CPU, GPU, ACC, CPU | GPU | ACC]
    for _ in range(400):
        spec = [(str(rng.choice(names)), [int(rng.choice(kinds)) for _ in range(rng.integers(0, 3))])
                for _ in range(rng.integers(1, 5))]
        platforms = [_FakePlatform(n, t) for n, t in spec]
        want = _reference_choice([_FakePlatform(n, t) for n, t in spec])
        monkeypatch.setattr(device, "_platforms", lambda ps=platforms: ps)
        if want is None:
            with pytest.raises(DeviceError):
                device.choose_device()
            continue
        got = device.choose_device()
        assert got.name == want.name, spec
    # PoCL listed after Oclgrind: the simulator's devices are never asked for
    platforms = [_FakePlatform("Oclgrind", [CPU | GPU | ACC]), _FakePlatform("Portable Computing Language", [CPU])]
    monkeypatch.setattr(device, "_platforms", lambda: platforms)
    assert device.choose_device().name == "Portable Computing Language-0"
    assert [p.calls for p in platforms] == [0, 1]
    assert device.choose_device("oclgrind").name == "Oclgrind-0"
    assert device.choose_device("1:0").name == "Portable Computing Language-0"


def test_a_pocl_built_for_a_named_cpu_beats_one_that_fell_back_to_generic(monkeypatch):
    """pip's PoCL 3.0 on AMD Zen 5 reports 'pthread-x86_64-unknown-linux-gnu-generic' and cannot compile;
    Debian's beside it ('...-skylake-avx512') can: among equals the named one wins, wherever it is listed."""
    from clbox.runtime import device

    fake_cl = SimpleNamespace(device_type=SimpleNamespace(CPU=CPU, GPU=GPU, ACCELERATOR=ACC))
    monkeypatch.setattr(device, "_cl", lambda: fake_cl)
    generic, named = (_FakePlatform("Portable Computing Language", [CPU]) for _ in range(2))
    generic.devices[0].version = "OpenCL 3.0 PoCL HSTR: pthread-x86_64-unknown-linux-gnu-generic"
    named.devices[0].version = "OpenCL 3.0 PoCL HSTR: pthread-x86_64-pc-linux-gnu-skylake-avx512"
    named.devices[0].name = "named"
    for order in ([generic, named], [named, generic]):
        monkeypatch.setattr(device, "_platforms", lambda o=order: o)
        assert device.choose_device().name == "named"


def test_an_unknown_target_cpu_is_a_device_error_that_says_what_to_install():
    from clbox.runtime.device import _unknown_cpu

    log = "Build on <pyopencl.Device 'pthread-AMD EPYC'>:\n\nerror: unknown target CPU 'generic'\nDevice failed"
    assert _unknown_cpu(log) == "generic"
    assert _unknown_cpu("error: use of undeclared identifier 'x'") is None


# --------------------------------------------------------------------------------- write paths

def _awkward(shape, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.2, 1.3, shape).astype(np.float32)
    flat = x.reshape(-1)
    flat[::997] = np.nan
    flat[5::1009] = np.inf
    flat[7::1013] = -np.inf
    flat[11::101] = np.float32(0.0031308)
    flat[13::103] = 1.0
    flat[17::107] = 0.0
    return x


def _quantised(v, dtype):
    v = np.clip(np.nan_to_num(v.astype(np.float64), nan=0.0), 0.0, 1.0)
    return np.rint(v * np.iinfo(dtype).max).astype(dtype)


@pytest.mark.parametrize("pipe", [None, 7 * 5, 1])
def test_integer_conversion_is_the_whole_array_formula(monkeypatch, pipe):
    from clbox.output import colour, images

    if pipe is not None:
        monkeypatch.setattr(images, "_PIPE_PIXELS", pipe)
    rgba = _awkward((53, 7, 4))
    for dtype in (np.uint8, np.uint16):
        x = np.clip(np.nan_to_num(rgba[..., :3].astype(np.float64), nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
        enc = np.where(x <= 0.0031308, x * 12.92, 1.055 * np.power(x, 1 / 2.4) - 0.055).astype(np.float32)
        want = np.concatenate([_quantised(enc, dtype), _quantised(rgba[..., 3:4], dtype)], axis=2)
        got = images._encode_integer(rgba, dtype)
        assert got.dtype == dtype and np.array_equal(got, want)
        out = np.full(rgba.shape, 3, dtype)
        colour.quantise_rgba(rgba, out, 10, 20)  # rows 10..19 only
        assert np.array_equal(out[10:20], want[10:20]) and (out[:10] == 3).all() and (out[20:] == 3).all()
    assert colour.quantise(np.float32(np.nan), np.uint8) == 0 and colour.quantise(2.0, np.uint16) == 65535
    assert colour.quantise(0.5, np.uint8).dtype == np.uint8 and colour.quantise([0.25, 1.0], np.uint8).tolist() == [
        64, 255]
    assert colour._encode_curve(0.5).shape == () and float(colour._encode_curve(0.5)) == 1.055 * 0.5 ** (1 / 2.4) - 0.055


@pytest.mark.parametrize("ext,bits", [(".png", 8), (".png", 16), (".tif", 16), (".tif", 8)])
def test_strip_encoding_writes_the_bytes_of_one_write(tmp_path, monkeypatch, ext, bits):
    """The converter hands strips to OIIO while it converts the next ones; the file must be the one
    a single write of the finished integer image gives."""
    from clbox.output import images

    monkeypatch.setattr(images, "_PIPE_PIXELS", 37 * 3)  # 3-row strips, the last one shorter
    rgba = _awkward((41, 37, 4), seed=bits)
    rgba[..., 3] = np.clip(np.nan_to_num(rgba[..., 3]), 0, 1)
    meta = {"clbox_version": "test", "scene": {"name": "x"}}
    striped = images.write_image(tmp_path / f"striped{ext}", {"RGBA": rgba}, meta, bits=bits)
    spec, pixels = images._build(tmp_path / f"one{ext}", images._format_of(striped), {"RGBA": rgba}, meta, bits, None)
    assert isinstance(pixels, images._IntegerPixels)
    whole = images._encode_integer(rgba, pixels.dtype)
    one = tmp_path / f"one{ext}"
    images._encode(one, str(one), spec, np.ascontiguousarray(whole))
    assert striped.read_bytes() == one.read_bytes()
    from clbox.output.colour import dequantise

    np.testing.assert_array_equal(images.read_image(striped)["RGBA"][..., 3], dequantise(whole[..., 3]))


@pytest.mark.parametrize("bits", [8, 16])
def test_png_level_trades_a_little_size_for_write_time_and_keeps_pixels(tmp_path, bits):
    """Level 2 with the none/up row filters (not OIIO's default level 6 with all five): the pixels of a
    default file, and the settings reach the encoder (the file differs from the default one)."""
    import OpenImageIO as oiio

    from clbox.output import images

    assert (images._PNG_LEVEL, images._PNG_FILTERS) == (2, 0x28)
    rgba = _awkward((30, 40, 4), seed=9)
    ours = images.write_image(tmp_path / "ours.png", {"RGBA": rgba}, {"clbox_version": "t"}, bits=bits)
    spec, pixels = images._build(ours, "png", {"RGBA": rgba}, {"clbox_version": "t"}, bits, None)
    plain = oiio.ImageSpec(spec)
    plain.erase_attribute("png:compressionLevel")
    plain.erase_attribute("png:filter")
    default = tmp_path / "default.png"
    images._encode(default, str(default), plain, images._encode_integer(rgba, pixels.dtype))
    np.testing.assert_array_equal(images.read_image(ours)["RGBA"], images.read_image(default)["RGBA"])
    assert ours.read_bytes() != default.read_bytes()


@pytest.mark.parametrize("bits", [8, 16])
def test_png_colour_space_left_unnamed_writes_the_same_bytes(tmp_path, bits):
    """write_image leaves a PNG's colour space unnamed (naming it makes OIIO load its colour
    configuration, ~33 ms): OIIO's PNG writer must take that as sRGB, the same file byte for byte."""
    import OpenImageIO as oiio

    from clbox.output import images

    rgba = _awkward((30, 40, 4), seed=bits)
    ours = images.write_image(tmp_path / "ours.png", {"RGBA": rgba}, {"clbox_version": "t"}, bits=bits)
    spec, pixels = images._build(ours, "png", {"RGBA": rgba}, {"clbox_version": "t"}, bits, None)
    assert spec.getattribute("oiio:ColorSpace") is None
    named = oiio.ImageSpec(spec)
    named.attribute("oiio:ColorSpace", images._SRGB_CS)
    other = tmp_path / "named.png"
    images._encode(other, str(other), named, images._encode_integer(rgba, pixels.dtype))
    assert ours.read_bytes() == other.read_bytes()
    assert b"sRGB" in ours.read_bytes()[:200]  # the sRGB chunk, right after IHDR
