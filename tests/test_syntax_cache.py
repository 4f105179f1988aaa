"""The syntax-tree cache in front of the DSL parser (clbox.dsl.syntax_cache): a tree read back equals
the parser's, a process with only known expressions never imports lark, errors are never cached, and a
damaged, foreign or shared file is a miss."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from clbox.dsl import parse, syntax_cache
from clbox.dsl import parser as lark_parser
from clbox.errors import DslError

ROOT = Path(__file__).resolve().parents[1]
TEXTS = ["cube(2)", "rotate(cube(2.5), y=$spin) | sphere(2.8)", "let a = 2; blend(hypersphere(a), hypercube(2), 0.3)",
         "-1 ^ $a", "1.5e3deg + .5rad", "((sphere(1)))  # a comment", "sphere(2) & cube(2.5) | octahedron(3)",
         "2.528^2/1.502137^2", "supershape3(m=6, n1=1, n2=1.7, n3=1.7, scale=2.2)\n"]


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "clbox" / "dsl-ast"


@pytest.mark.parametrize("text", TEXTS)
def test_a_cached_tree_is_the_parsers_tree(cache_home, text):
    expected = lark_parser.parse(text)
    assert syntax_cache.load(text) is None
    assert parse(text) == expected  # parsed, then kept
    path = syntax_cache.cache_file(text)
    assert path.is_file() and path.stat().st_mode & 0o077 == 0
    assert syntax_cache.load(text) == expected and parse(text) == expected


def test_errors_are_never_cached(cache_home):
    for _ in range(2):
        with pytest.raises(DslError) as err:
            parse("cube(2,,)")
        assert err.value.span is not None
    assert not cache_home.exists() or not list(cache_home.iterdir())


def test_a_known_expression_needs_no_lark(tmp_path):
    """A second process compiles the same shapes from the cache alone: lark is never imported."""
    code = ("import json, sys; from clbox.dsl import compile_shape; compile_shape(sys.argv[1], 3);"
            "print(json.dumps('lark' in sys.modules))")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    runs = [subprocess.run([sys.executable, "-c", code, "rotate(cube(2.5), y=30) | sphere(2.8)"], env=env,
                           capture_output=True, text=True, timeout=120) for _ in range(2)]
    assert [r.returncode for r in runs] == [0, 0], runs[0].stderr + runs[1].stderr
    assert [json.loads(r.stdout) for r in runs] == [True, False]


@pytest.mark.parametrize("damage", ["garbage", "other text", "other format", "foreign class", "extra field",
                                    "shared mode", "folder"])
def test_a_bad_cache_file_is_a_miss(cache_home, damage):
    text = "rotate(cube(2.5), y=$spin) | sphere(2.8)"
    expected = parse(text)
    path = syntax_cache.cache_file(text)
    record = json.loads(path.read_text())
    if damage == "garbage":
        path.write_bytes(os.urandom(300))
    elif damage == "other text":
        path.write_text(json.dumps({**record, "text": "cube(1)"}))
    elif damage == "other format":
        path.write_text(json.dumps({**record, "format": "something else"}))
    elif damage == "foreign class":
        record["tree"]["body"]["_"] = "Popen"
        path.write_text(json.dumps(record))
    elif damage == "extra field":
        record["tree"]["body"]["evil"] = 1
        path.write_text(json.dumps(record))
    elif damage == "shared mode":
        path.chmod(0o666)
    else:
        path.unlink()
        path.mkdir()
    assert syntax_cache.load(text) is None
    assert parse(text) == expected
    if damage not in ("shared mode", "folder"):  # the good tree is written back in its place
        assert syntax_cache.load(text) == expected


def test_a_tree_too_deep_to_encode_is_parsed_every_time(cache_home):
    text = " | ".join(["cube(1)"] * 600)
    tree = parse(text)  # (trees this deep are compared by their spans: == itself would recurse too deep)
    assert syntax_cache.load(text) is None and parse(text).body.span == tree.body.span


def test_no_usable_cache_folder_leaves_the_cache_out(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    assert parse("cube(3)") == lark_parser.parse("cube(3)")
    assert syntax_cache.load("cube(3)") is None


def test_the_cache_keeps_a_bounded_number_of_trees(cache_home, monkeypatch):
    monkeypatch.setattr(syntax_cache, "_MAX_FILES", 8)
    for k in range(20):
        parse(f"cube({k + 1})")
    kept = list(cache_home.glob("*.json"))
    assert 6 <= len(kept) <= 8
    assert syntax_cache.load("cube(20)") is not None  # the newest are kept
