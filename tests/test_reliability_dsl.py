"""Reliability, the shape language: bad input is answered with a located DslError, never a traceback.

* The corpus (tests/fuzz/corpus/*.txt, raw bytes, UTF-8): inputs that once broke the parser,
  resolver or error rendering, or that the fuzzers found. Every file goes through the oracle of
  tests/fuzz/dslfuzz.py in 2D, 3D and 4D: only DslError, with a span inside the text, that renders
  with the caret under its column; an accepted expression binds, round-trips through its canonical
  text, builds on PoCL and gives finite radii > 0 on the axes, diagonals, the zero vector and random
  directions (float and double). Files for bugs not fixed yet are listed in KNOWN_BUGS (strict
  xfail: when the fix lands the test turns red; move the file out of the list).
* Grammar-aware random expressions (Hypothesis, small budget here; tests/fuzz/fuzz_dsl.py and
  tests/fuzz/atheris_dsl.py are the long-budget targets): well-formed ones from the registry, and
  the same damaged by deleting / duplicating / swapping / inserting tokens.
* Bugs found and fixed (regression tests): deep nesting (now a DslError past MAX_DEPTH levels),
  the canonical text of a negative base of ^, control characters echoed by error rendering.
"""
from __future__ import annotations

import os
import random
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clbox.dsl import compile_shape
from clbox.errors import DslError

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from fuzz import dslfuzz  # noqa: E402

CORPUS = sorted((HERE / "fuzz" / "corpus").glob("*.txt"))

# Corpus files for bugs not fixed yet: stem -> reason (strict xfail). None at present.
KNOWN_BUGS: dict[str, str] = {}


def _read(path: Path) -> str:
    return path.read_bytes().decode("utf-8")  # exact: no newline translation


def _corpus_params():
    for p in CORPUS:
        marks = [pytest.mark.xfail(strict=True, reason=KNOWN_BUGS[p.stem])] if p.stem in KNOWN_BUGS else []
        yield pytest.param(p, id=p.stem, marks=marks)


def test_corpus_is_present_and_the_known_bugs_exist():
    assert len(CORPUS) >= 40
    assert set(KNOWN_BUGS) <= {p.stem for p in CORPUS}
    assert any(_read(p) == "\r\x1b" for p in CORPUS)  # the input that once broke error rendering


@pytest.mark.parametrize("path", list(_corpus_params()))
def test_corpus_replay(path):
    dslfuzz.check(_read(path), device=True)


# ---------------------------------------------------------------------------------------------
# grammar-aware random expressions (a small budget; the fuzz targets run long ones)

# Derandomised: the suite is deterministic, the long-budget targets explore. A bug already reported
# (dslfuzz.KnownBug) gets its own xfail test, so it does not fail these.
_FUZZ = dict(deadline=None, suppress_health_check=list(HealthCheck), database=None, derandomize=True)


def _oracle(text: str, **kw) -> None:
    try:
        dslfuzz.check(text, **kw)
    except dslfuzz.KnownBug:
        pass


@settings(max_examples=40, **_FUZZ)
@given(rng=st.randoms(use_true_random=False), dim=st.sampled_from(dslfuzz.DIMS))
def test_well_formed_random_expressions(rng, dim):
    _oracle(dslfuzz.well_formed(rng, dim, depth=rng.choice([1, 2, 3])), device=True)


@settings(max_examples=150, **_FUZZ)
@given(rng=st.randoms(use_true_random=False), dim=st.sampled_from(dslfuzz.DIMS))
def test_mutated_expressions(rng, dim):
    text = dslfuzz.mutate(dslfuzz.well_formed(rng, dim, depth=rng.choice([1, 2, 3])), rng)
    _oracle(text, device=rng.random() < 0.3)


def test_the_generator_reaches_every_name_and_is_mostly_accepted():
    rng = random.Random(1)
    seen, accepted, total = set(), 0, 0
    names = {d: set(dslfuzz.names_for(d)) for d in dslfuzz.DIMS}
    for i in range(600):
        dim = dslfuzz.DIMS[i % 3]
        text = dslfuzz.well_formed(rng, dim)
        seen |= {(t, dim) for t in dslfuzz.tokens(text) if t in names[dim]}
        total += 1
        try:
            out = dslfuzz.check(text, (dim,), device=False)
        except dslfuzz.KnownBug:
            continue
        accepted += out[dim] == "accepted"
    assert seen == {(n, d) for d in dslfuzz.DIMS for n in names[d]}
    assert accepted > 0.5 * total


def test_mutations_damage_the_text():
    rng = random.Random(2)
    base = "rotate(cube(1), y = $spin) | ball(1.2)"
    out = [dslfuzz.mutate(base, rng) for _ in range(200)]
    assert sum(o != base for o in out) > 180 and len(set(out)) > 150


# ---------------------------------------------------------------------------------------------
# bugs found (fixed)

@pytest.mark.parametrize("text", ["ball(2 ^ ((-1) ^ $a))", "ball(3 + (-2) ^ $a)", "ball(pow(2, (-1) ^ $a))",
                                  "ball(3 + 1 / ((-0) * $a))"])  # -0: 1 / (-0 * 2) is -inf, not inf
def test_canonical_text_keeps_the_meaning(text):
    from clbox.dsl import shape_to_text
    from clbox.ir.evaluate import evaluate

    c = compile_shape(text, 3)
    again = compile_shape(shape_to_text(c.shape, 3), 3)
    assert evaluate(again.shape.args[0], {"a": 2.0}) == evaluate(c.shape.args[0], {"a": 2.0}), \
        shape_to_text(c.shape, 3)


DEEP = {
    "max": "ball(" + "max(1, " * 250 + "1" + ")" * 250 + ")",
    "rotate": "rotate(" * 300 + "cube(1)" + ")" * 300,
    "negation": "ball(" + "-" * 400 + "1)",
    "sum": "ball(" + " + ".join(["1"] * 400) + ")",
    "union": " | ".join(["cube(1)"] * 600),
}


@pytest.mark.parametrize("form", sorted(DEEP))
def test_deep_nesting_is_a_dsl_error_or_accepted(form):
    # the oracle: a located DslError, or accepted with working canonical text and codegen
    assert dslfuzz.check(DEEP[form], (3,), device=False)[3] == ("accepted" if form == "union" else "rejected")


def _nested(form: str, levels: int) -> str:
    """An expression exactly `levels` deep, as the resolver counts (a call, an operator, a leaf: one each)."""
    k = levels
    return {
        "rotate": "rotate(" * (k - 2) + "cube($a)" + ")" * (k - 2),
        "negation": "ball(" + "-" * (k - 2) + "$a)",
        "sum": "ball(" + " + ".join(["$a"] * (k - 1)) + ")",
        "max": "ball(" + "max(1, " * (k - 2) + "$a" + ")" * (k - 2) + ")",
        "gauge": "gauge(" + "abs(" * (k - 6) + "sqrt(x^2 + y^2 + z^2)" + ")" * (k - 6) + ")",
        "lets": "let a0 = $a\n" + "".join(f"let a{i} = -a{i - 1}\n" for i in range(1, k - 1)) + f"ball(a{k - 2})",
    }[form]


def _on_a_deep_stack(frames: int, fn):
    """fn() called `frames` frames deeper than here, as from inside click or atheris."""
    return fn() if frames == 0 else _on_a_deep_stack(frames - 1, fn)


@pytest.mark.parametrize("form", ["rotate", "negation", "sum", "max", "gauge", "lets"])
def test_the_nesting_limit_leaves_room_on_the_stack(form):
    from clbox.dsl.resolve import MAX_DEPTH

    at, past = _nested(form, MAX_DEPTH), _nested(form, MAX_DEPTH + 1)
    assert _on_a_deep_stack(300, lambda: dslfuzz.check(at, (3,), device=False)) == {3: "accepted"}
    assert _on_a_deep_stack(300, lambda: dslfuzz.check(past, (3,), device=False)) == {3: "rejected"}
    with pytest.raises(DslError, match=f"nested deeper than {MAX_DEPTH} levels") as info:
        compile_shape(past, 3)
    if form == "negation":  # the error points at level MAX_DEPTH + 1: the $a after ball( and 99 minus signs
        assert info.value.span.col == len("ball(") + MAX_DEPTH


def test_cli_answers_a_deep_expression_without_a_traceback():
    from click.testing import CliRunner

    from clbox.cli import cli

    result = CliRunner().invoke(cli, ["shape", "check", DEEP["sum"], "--dim", "3"])
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output


@pytest.mark.parametrize("text", ["\r\x1b", "cube(1)\r\x1b[2J@", "\tcube(1) @", "cube(\x00)", "ball(1)\x0b@"])
def test_rendered_errors_carry_no_control_characters(text):
    with pytest.raises(DslError) as info:
        compile_shape(text, 3)
    rendered = str(info.value)
    bad = [c for c in rendered if unicodedata.category(c) == "Cc" and c != "\n"]
    assert not bad, f"{rendered!r} carries {bad!r}"


# ---------------------------------------------------------------------------------------------
# the long-budget targets still run (a few examples each)

def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def test_fuzz_script_runs():
    r = subprocess.run([sys.executable, str(HERE / "fuzz" / "fuzz_dsl.py"), "--examples", "60", "--seed", "3",
                        "--no-device"], capture_output=True, text=True, timeout=300, env=_env(), cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "clean: 60 inputs" in r.stderr


def test_atheris_target_runs(tmp_path):
    pytest.importorskip("atheris", reason="atheris is not installed (pip install atheris)")
    r = subprocess.run([sys.executable, str(HERE / "fuzz" / "atheris_dsl.py"), "-atheris_runs=300", "-seed=1",
                        str(tmp_path)], capture_output=True, text=True, timeout=300, env=_env(), cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Done 300 in" in r.stderr or "Done 300 runs" in r.stderr, r.stderr[-2000:]


@pytest.mark.parametrize("depth", [11, 12, 40, 95])
def test_deep_gauge_formulas_build(depth):
    """A gauge formula near the nesting limit builds (clang allows 256 nested brackets; the
    generated C hoists deep subtrees into temporaries) and gives the formula's value."""
    import numpy as np

    from clbox.sampling import device_rho

    text = "gauge(" + "max(0.5, " * depth + "abs(x) + abs(y)" + ")" * depth + ")"
    u = np.array([[1.0, 0.0], [0.6, 0.8], [-0.28, 0.96]])
    rho = device_rho(compile_shape(text, 2), u, double=True)
    want = 1.0 / np.maximum(0.5, np.abs(u[:, 0]) + np.abs(u[:, 1]))
    np.testing.assert_allclose(rho, want, rtol=1e-12)
