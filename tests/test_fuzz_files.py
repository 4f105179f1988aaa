"""Fuzzing scene and animation files: bad files are answered with a located ClboxError, never a traceback.

* The corpus (tests/fuzz/corpus_files/, raw bytes; ``scene-*`` files are scenes, ``anim-*`` animations
  next to tests/fuzz/filefuzz.TINY_SCENE as scene.toml and a copy of animations/paper/): inputs that once
  escaped as RecursionError, ValueError, OverflowError or OSError, or hung, or took minutes and gigabytes. Each
  goes through the oracle of filefuzz.check (success or a ClboxError naming the file, at a line and
  column or a frame; nothing written), and those in MESSAGES must give that message.
* Random documents from the schema and mutants of the shipped files (animations/*.toml,
  animations/paper/*.toml), with Hypothesis at a small budget (tests/fuzz/fuzz_files.py and
  tests/fuzz/atheris_files.py are the long-budget targets; tests/fuzz/README.md).
* A few mutants through the CLI (animate --dry-run --no-estimate; render -o x.png --size 8x8 on
  scenes the loader rejects): non-zero exit, ``error:`` on stderr, no traceback, nothing written.
"""
from __future__ import annotations

import collections
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from fuzz import filefuzz  # noqa: E402

pytestmark = pytest.mark.fuzz

CORPUS = sorted((HERE / "fuzz" / "corpus_files").glob("*.toml"))

# The message each fixed crash now gives (the start of its first line, after the file name).
MESSAGES = {
    "scene-deep-array": "s.toml:3:109: TOML syntax error: values nested too deeply",
    "scene-deep-inline-table": "s.toml:4:505: TOML syntax error: values nested too deeply",
    "scene-integer-5000-digits": "s.toml:3:14: TOML syntax error: an integer with too many digits",
    "scene-huge-integer-number": "s.toml:3:1: fractal.scale must be a finite number, got an integer of 401 digits",
    "scene-huge-integer-in-vector": "s.toml:3:1: fractal.shape_center[2] must be a finite number, got an integer of 401",
    "scene-huge-integer-param": "s.toml:5:1: params.a must be a finite number, got an integer of 401 digits",
    "scene-huge-integer-vector-length-check": "s.toml:3:1: fractal.min_center must be an array of 4 numbers",
    "scene-huge-integer-slice-in-3d": "s.toml:4:1: [slice] is only for 4D scenes (fractal.dim is 3): remove slice.w",
    "scene-reference-nul": 's.toml:1:1: scene = "\\u0000": not a usable file name (embedded null byte)',
    "scene-reference-name-too-long": 's.toml:1:1: scene = "aaaa',
    "anim-deep-array": "anim.toml:7:108: TOML syntax error: values nested too deeply",
    "anim-integer-5000-digits": "anim.toml:4:10: TOML syntax error: an integer with too many digits",
    "anim-huge-integer-key-value": "anim.toml:5:1: track 1 ($r): values must be finite numbers, got 1000",
    "anim-huge-integer-key-time": "anim.toml:5:1: track 1 ($r): key frame 1000",
    "anim-huge-integer-camera-eye": "anim.toml:1:1: camera_path eye: values must be lists of 3 finite numbers",
    "anim-huge-integer-set": "anim.toml:6:1: [set] view.width: view.width must be a finite number, got an integer of 401",
    "anim-scene-reference-nul": 'anim.toml:2:1: scene = "\\u0000": not a usable file name (embedded null byte)',
    "anim-scene-reference-name-too-long": 'anim.toml:2:1: scene = "aaaa',
    "anim-duration-billion-frames": "anim.toml:4:1: duration must give at most 1000000 frames, got 999999.0 s at 1000 fps",
    "anim-output-frame-width-1e9": "anim.toml:5:1: output must be a usable file pattern (no NUL, a frame number at most 99",
    "anim-output-frame-width-21-digits": "anim.toml:5:1: output must be a usable file pattern",
    "anim-output-nul": "anim.toml:5:1: output must be a usable file pattern",
    # hangs: the key scanner (used to say where a duplicate is) looping on what follows the duplicate
    "scene-duplicate-table-then-unterminated-string": "s.toml:3:9: TOML syntax error: Cannot declare ('fractal',) twice",
    "anim-duplicate-key-then-brace-in-array": "anim.toml:5:9: TOML syntax error: Cannot overwrite a value",
}


def _case(path: Path) -> filefuzz.Case:
    return filefuzz.Case("scene" if path.name.startswith("scene-") else "animation", path.read_bytes(), path.stem)


def test_corpus_is_present():
    assert len(CORPUS) >= 20 and set(MESSAGES) <= {p.stem for p in CORPUS}
    assert all(p.name.startswith(("scene-", "anim-")) for p in CORPUS)


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_corpus_replay(tmp_path, path):
    filefuzz.check(_case(path), tmp_path)


@pytest.mark.parametrize("stem", sorted(MESSAGES))
def test_fixed_crash_message(tmp_path, monkeypatch, stem):
    from clbox.anim.animation import load_animation
    from clbox.errors import ClboxError
    from clbox.scene.loader import load_scene

    case = _case(HERE / "fuzz" / "corpus_files" / f"{stem}.toml")
    filefuzz.prepare(tmp_path, case)
    monkeypatch.chdir(tmp_path)  # relative names: the message starts with the file as given
    with pytest.raises(ClboxError) as info:
        (load_scene if case.kind == "scene" else load_animation)(case.name)
    assert str(info.value).startswith(MESSAGES[stem]), str(info.value)[:300]


# ---------------------------------------------------------------------------------------------
# random documents and mutants (a small budget here; the fuzz targets run long ones)

# Derandomised: the suite is deterministic, the long-budget targets explore.
_FUZZ = dict(deadline=None, suppress_health_check=list(HealthCheck), database=None, derandomize=True)
_rngs = st.randoms(use_true_random=False)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")  # reused: the oracle checks nothing new appears in it


@settings(max_examples=150, **_FUZZ)
@given(rng=_rngs, kind=st.sampled_from(["scene", "animation"]))
def test_mutants_of_the_shipped_files(work, rng, kind):
    filefuzz.check(filefuzz.mutant(rng, kind), work)


@settings(max_examples=150, **_FUZZ)
@given(rng=_rngs, kind=st.sampled_from(["scene", "animation"]))
def test_random_documents(work, rng, kind):
    filefuzz.check(filefuzz.random_case(rng, kind), work)


def test_the_generators_reach_both_answers(tmp_path):
    """The inputs are neither all accepted nor all rejected, and every shipped file is mutated."""
    rng = random.Random(1)
    out = collections.Counter(filefuzz.check(filefuzz.random_case(rng, ("scene", "animation")[i % 2]), tmp_path)
                              for i in range(80))
    assert out["accepted"] >= 2 and out["rejected"] >= 20, out
    seen = {filefuzz.mutant(rng, k).how.split(";")[0] for k in ("scene", "animation") for _ in range(150)}
    assert seen == set(filefuzz.scene_seeds()) | set(filefuzz.animation_seeds())


DAMAGE = ["'''", '"""', "[}", "{]", "[", "{", '"']


def test_a_duplicate_then_damage_never_hangs():
    """The duplicate-key message scans the whole text for positions, past where tomllib stopped: damage
    after a duplicate (an unterminated ''' string, a brace in an array) once made that scan loop forever."""
    import signal

    from clbox.errors import ClboxError
    from clbox.scene.loader import scene_from_text

    class Hang(BaseException):  # not an Exception: the scan's "best effort" except must not swallow it
        pass

    def hang(*_):
        raise Hang

    rng = random.Random(3)
    old = signal.signal(signal.SIGALRM, hang)
    try:
        for _ in range(150):
            lines = rng.choice(list(filefuzz.scene_seeds().values())).split("\n")
            i = rng.randrange(len(lines))
            lines.insert(i, lines[i])  # a duplicate key or table, then damage further down
            j = rng.randrange(i + 1, len(lines) + 1)
            lines.insert(j, rng.choice(["x = ", "", "[a]\nb = "]) + rng.choice(DAMAGE))
            text, how = "\n".join(lines), f"line {i + 1} repeated, damage on line {j + 1}"
            signal.setitimer(signal.ITIMER_REAL, 5.0)
            try:
                scene_from_text(text, "s.toml")
            except ClboxError:
                pass
            except Hang:
                pytest.fail(f"hangs ({how}): {text[-300:]!r}")
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
    finally:
        signal.signal(signal.SIGALRM, old)


def test_the_shipped_files_are_accepted(tmp_path):
    for kind, seeds in (("scene", filefuzz.scene_seeds()), ("animation", filefuzz.animation_seeds())):
        for name, text in seeds.items():
            assert filefuzz.check(filefuzz.Case(kind, text.encode(), name), tmp_path) == "accepted", name


# ---------------------------------------------------------------------------------------------
# through the CLI: a few mutants (renders only where the loader rejects the scene: nothing renders)

def _rejected(kind: str, seed: int, work: Path) -> filefuzz.Case:
    rng = random.Random(seed)
    while True:
        case = filefuzz.mutant(rng, kind)
        if filefuzz.check(case, work) == "rejected":
            return case


@pytest.mark.parametrize("kind,seed", [("animation", s) for s in range(4)] + [("scene", s) for s in range(3)])
def test_cli_answers_a_rejected_mutant(tmp_path, kind, seed):
    case = _rejected(kind, seed, tmp_path / "lib")
    assert filefuzz.check_cli(case, tmp_path / "cli") in (None, 1)  # None: only the size was wrong


@pytest.mark.parametrize("stem", ["anim-deep-array", "anim-output-nul", "anim-huge-integer-key-value",
                                  "scene-deep-array", "scene-reference-nul"])
def test_cli_answers_a_corpus_file(tmp_path, stem):
    case = _case(HERE / "fuzz" / "corpus_files" / f"{stem}.toml")
    assert filefuzz.check_cli(case, tmp_path) == 1


def test_cli_dry_run_of_a_random_animation(tmp_path):
    """Accepted or not, a dry run writes nothing and prints no traceback."""
    rng = random.Random(5)
    for _ in range(3):
        filefuzz.check_cli(filefuzz.random_case(rng, "animation"), tmp_path)


# ---------------------------------------------------------------------------------------------
# the long-budget targets still run (a few examples each)

def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def test_fuzz_script_runs():
    r = subprocess.run([sys.executable, str(HERE / "fuzz" / "fuzz_files.py"), "--examples", "20", "--seed", "3"],
                       capture_output=True, text=True, timeout=300, env=_env(), cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "clean: 20 inputs" in r.stderr


def test_atheris_target_runs(tmp_path):
    pytest.importorskip("atheris", reason="atheris is not installed (pip install atheris)")
    (tmp_path / "corpus").mkdir()
    r = subprocess.run([sys.executable, str(HERE / "fuzz" / "atheris_files.py"), "-atheris_runs=60", "-seed=1",
                        str(tmp_path / "corpus")], capture_output=True, text=True, timeout=300,
                       env={**_env(), "CLBOX_FUZZ_WORK": str(tmp_path / "work")}, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Done 60 in" in r.stderr or "Done 60 runs" in r.stderr, r.stderr[-2000:]
