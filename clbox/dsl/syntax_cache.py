"""Syntax trees of expressions parsed before, kept on disk, so a process whose scene holds only known
expressions neither imports lark nor loads its parser (~30 ms of every `clbox render` start).

A tree is plain data (clbox.dsl.ast nodes and spans, as JSON: nothing is unpickled or executed) in
``$XDG_CACHE_HOME/clbox/dsl-ast/<key>.json``, the key a sha256 of the expression's text and of what
turns text into trees (the grammar, the parser's and the tree's own source files), so a change to any
of them misses. The file also holds the text itself, compared on load. Only trees that parsed are kept:
an expression with an error goes through the parser every time, for its located message. Read with
the same checks as the parser's cache (a regular file of this user, writable by nobody else); anything
missing, foreign or damaged is a miss, and an unwritable folder leaves the cache out, silently. At
most ~1000 trees are kept (the oldest go first).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from ..fsutil import read_private_file, trim_oldest, user_cache_dir, write_private_file
from ..span import Span
from . import ast

log = logging.getLogger(__name__)

_FORMAT = "clbox-dsl-ast 1"
_MAX_BYTES = 1 << 20
_MAX_FILES = 1024  # beyond this many trees, a save first removes the least recently written quarter
_NODES = {cls.__name__: cls for cls in (ast.Num, ast.ParamRef, ast.Name, ast.Kwarg, ast.Call, ast.BinOp, ast.Neg,
                                         ast.Let, ast.Program, Span)}


@lru_cache(maxsize=1)
def _base() -> str:
    """What the trees depend on besides the text: the grammar and the code that builds the trees."""
    h = hashlib.sha256(_FORMAT.encode())
    package = resources.files(__package__)
    for name in ("grammar.lark", "parser.py", "ast.py"):
        h.update(name.encode() + b"\0" + package.joinpath(name).read_bytes() + b"\0")
    return h.hexdigest()


def cache_file(text: str) -> Path | None:
    base = user_cache_dir()
    if base is None:
        return None
    key = hashlib.sha256((_base() + "\0" + text).encode()).hexdigest()
    return base / "dsl-ast" / f"{key[:40]}.json"


def load(text: str) -> ast.Program | None:
    """The tree of ``text`` parsed before, or None."""
    path = cache_file(text)
    if path is None:
        return None
    data, why = read_private_file(path, _MAX_BYTES)
    if data is None:
        log.debug("no cached tree for %r: %s", text[:40], why)
        return None
    try:
        record = json.loads(data)
        if record.get("format") != _FORMAT or record.get("text") != text:
            return None
        tree = _decode(record["tree"])
    except Exception as err:  # damaged, or written by something else: parse instead
        log.debug("cached tree for %r unusable: %s", text[:40], err)
        return None
    return tree if isinstance(tree, ast.Program) else None


def save(text: str, tree: ast.Program) -> None:
    """Keep the tree of ``text`` (which parsed); any failure only leaves the cache out."""
    path = cache_file(text)
    if path is None:
        return
    try:
        body = json.dumps({"format": _FORMAT, "text": text, "tree": _encode(tree)}, separators=(",", ":"))
    except (RecursionError, TypeError, ValueError) as err:  # a tree nested deeper than the encoder goes
        log.debug("tree of %r not cached: %s", text[:40], type(err).__name__)
        return
    trim_oldest(path.parent, ".json", _MAX_FILES)  # a fuzzer or a long exploration writes many
    failed = write_private_file(path, body.encode(), ".dsl-ast-")
    if failed:
        log.debug("tree of %r not cached at %s: %s", text[:40], path, failed)


def _encode(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: _encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"_": type(value).__name__, **fields}
    if isinstance(value, tuple):
        return [_encode(v) for v in value]
    if isinstance(value, (str, int, float)) or value is None:
        return value
    raise TypeError(f"not a syntax tree value: {type(value).__name__}")


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        cls = _NODES[value["_"]]  # only the tree's own classes
        names = {f.name for f in dataclasses.fields(cls)}
        if set(value) - {"_"} != names:
            raise ValueError(f"{cls.__name__} with other fields")
        return cls(**{k: _decode(v) for k, v in value.items() if k != "_"})
    if isinstance(value, list):
        return tuple(_decode(v) for v in value)
    return value
