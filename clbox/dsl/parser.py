"""Text -> syntax tree, with lark's LALR parser; syntax errors become DslError with a caret.

Building the LALR tables from grammar.lark takes tens of milliseconds, every process, so the built
parser is kept in the user's cache folder ($XDG_CACHE_HOME/clbox, else ~/.cache/clbox) under a key of
the grammar, the parser options, lark's version and Python's: a later process loads it instead of
building it. The file holds plain data only (no objects) and is read with an unpickler that refuses
every class; one that is missing, foreign, stale, corrupt or unreadable is rebuilt, and an unwritable
folder leaves the cache out, silently: the cache only ever changes how fast the parser starts.
"""
from __future__ import annotations

import hashlib
import io
import logging
import math
import pickle
import sys
from functools import lru_cache
from importlib import resources
from pathlib import Path

import lark
from lark import Lark, Token, Transformer_NonRecursive, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from ..errors import DslError
from ..fsutil import read_private_file, user_cache_dir, write_private_file
from ..span import Source, Span
from . import ast

_FRIENDLY = {
    "NUMBER": "a number", "PARAM": "a $parameter", "NAME": "a name", "LPAR": "'('", "RPAR": "')'",
    "COMMA": "','", "EQUAL": "'='", "VBAR": "'|'", "AMPERSAND": "'&'", "PLUS": "'+'", "MINUS": "'-'",
    "STAR": "'*'", "SLASH": "'/'", "CIRCUMFLEX": "'^'", "LET": "'let'", "SEMICOLON": "';'",
    "$END": "the end of the input",
}


log = logging.getLogger(__name__)

_OPTIONS = {"parser": "lalr", "propagate_positions": True, "maybe_placeholders": False}
_CACHE_FORMAT = b"clbox-dsl-parser 1"
_CACHE_MAX_BYTES = 1 << 22  # a real one is ~16 KB; anything far larger is not ours

# How this process got its parser ("built" or "cache"), and why no cache was used: for tests and debugging.
parser_origin: str | None = None
cache_note: str | None = None


@lru_cache(maxsize=1)
def _lark() -> Lark:
    global parser_origin, cache_note
    grammar = resources.files(__package__).joinpath("grammar.lark").read_text()
    path = cache_path(grammar)
    cached, cache_note = _load_cached(path, _cache_key(grammar)) if path is not None else (None, "no cache folder")
    if cached is not None:
        parser_origin = "cache"
        return cached
    parser = Lark(grammar, **_OPTIONS)
    parser_origin = "built"
    if path is not None:
        _save_cached(parser, path, _cache_key(grammar))
    return parser


def _cache_key(grammar: str) -> bytes:
    python = f"{sys.version_info[0]}.{sys.version_info[1]}"
    ident = "\0".join([grammar, repr(sorted(_OPTIONS.items())), lark.__version__, python])
    return hashlib.sha256(ident.encode()).hexdigest().encode()


def cache_path(grammar: str | None = None) -> Path | None:
    """The parser cache file for this grammar (the shipped one by default), or None without a usable
    home for it."""
    if grammar is None:
        grammar = resources.files(__package__).joinpath("grammar.lark").read_text()
    base = user_cache_dir()
    return None if base is None else base / f"dsl-parser-{_cache_key(grammar)[:24].decode()}.pickle"


class _DataOnly(pickle.Unpickler):
    """Plain data (dicts, lists, tuples, strings, numbers) and nothing else: no class, no callable."""

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"refused {module}.{name}")


def _load_cached(path: Path, key: bytes) -> tuple[Lark | None, str | None]:
    """(the cached parser, None), or (None, why not)."""
    data, why = read_private_file(path, _CACHE_MAX_BYTES)
    if data is None:
        return None, why
    header, _, body = data.partition(b"\n")
    if header != _CACHE_FORMAT + b" " + key:
        return None, "the cache file is for another grammar, lark or Python"
    try:
        saved = _DataOnly(io.BytesIO(body)).load()
        parser = Lark.load(saved)  # lark's own deserialisation of what Lark.save wrote
        if parser.options.parser != "lalr" or not parser.options.propagate_positions:
            return None, "the cache file holds another parser"
        return parser, None
    except Exception as err:  # corrupt or from an incompatible lark: build instead
        return None, f"the cache file is unusable ({type(err).__name__})"


def _save_cached(parser: Lark, path: Path, key: bytes) -> None:
    """Write the cache file atomically (a private temporary file renamed over it); any failure only
    leaves the cache out."""
    try:
        body = io.BytesIO()
        parser.save(body)
    except Exception as err:  # pragma: no cover - lark could not serialise its own parser
        log.debug("DSL parser cache not written to %s: %s", path, err)
        return
    failed = write_private_file(path, _CACHE_FORMAT + b" " + key + b"\n" + body.getvalue(), ".dsl-parser-")
    if failed:
        log.debug("DSL parser cache not written to %s: %s", path, failed)


def _span(meta_or_token) -> Span:
    m = meta_or_token
    return Span(m.line, m.column, m.end_line, m.end_column)


def _number(token: Token) -> float:
    text = str(token)
    if text.endswith("deg"):
        return float(text[:-3])
    if text.endswith("rad"):  # angles are degrees inside clbox; a rad literal is converted once, here
        return math.degrees(float(text[:-3]))
    return float(text)


def _bin(op: str):
    """A small factory for _ToAst's binary rules."""
    def rule(self, meta, children):
        left, right = children
        return ast.BinOp(op, left, right, _span(meta))
    return rule


@v_args(meta=True)
class _ToAst(Transformer_NonRecursive):
    """Lark tree -> AST without recursion, so deep input reaches the resolver's nesting limit."""

    def start(self, meta, children):
        *lets, body = children
        return ast.Program(tuple(lets), body)

    def let(self, meta, children):
        name, value = children
        return ast.Let(str(name), value, _span(name))

    def number(self, meta, children):
        (tok,) = children
        value = _number(tok)
        if not math.isfinite(value):
            raise DslError(f"number {tok} is too large", None, _span(tok))
        return ast.Num(value, _span(tok))

    def param(self, meta, children):
        (tok,) = children
        return ast.ParamRef(str(tok)[1:], _span(tok))

    def name(self, meta, children):
        (tok,) = children
        return ast.Name(str(tok), _span(tok))

    def call(self, meta, children):
        name, *rest = children
        items = rest[0] if rest else []
        args, kwargs = [], []
        for item in items:
            if isinstance(item, ast.Kwarg):
                kwargs.append(item)
            else:
                if kwargs:
                    raise DslError("positional argument after a keyword argument", None, _node_span(item))
                args.append(item)
        return ast.Call(str(name), tuple(args), tuple(kwargs), _span(meta), _span(name))

    def arglist(self, meta, children):
        return list(children)

    def kwarg(self, meta, children):
        name, value = children
        return ast.Kwarg(str(name), value, _span(name))

    union, intersect = _bin("|"), _bin("&")
    add, sub, mul, div, pow = _bin("+"), _bin("-"), _bin("*"), _bin("/"), _bin("^")

    def neg(self, meta, children):
        return ast.Neg(children[0], _span(meta))

    def pos(self, meta, children):
        return children[0]


def _node_span(node) -> Span:
    return node.span


def _describe(token: Token) -> str:
    if token.type == "$END":
        return "end of input"
    return f"'{token}'"


def parse(source: Source | str) -> ast.Program:
    """Parse a .shape file or an expression. Raises DslError (never a lark exception)."""
    if isinstance(source, str):
        source = Source(source)
    text = source.text
    if not text.strip() or all(not line.strip() or line.strip().startswith("#") for line in text.splitlines()):
        raise DslError("empty shape expression: write a shape such as cube(1)", source, Span(1, 1, 1, 1))
    try:
        tree = _lark().parse(text)
        return _ToAst().transform(tree)
    except VisitError as err:
        inner = err.orig_exc
        if isinstance(inner, DslError):
            raise DslError(inner.message, source, inner.span) from None
        raise
    except UnexpectedInput as err:
        raise _syntax_error(err, source) from None


def _syntax_error(err: UnexpectedInput, source: Source) -> DslError:
    line, col = getattr(err, "line", 1) or 1, getattr(err, "column", 1) or 1
    if isinstance(err, UnexpectedCharacters):
        ch = err.char
        shown = ch if ch.isprintable() else repr(ch)[1:-1]
        hint = " ($ starts a parameter name, e.g. $spin)" if ch == "$" else ""
        return DslError(f"unexpected character '{shown}'{hint}", source, Span(line, col, line, col + 1))
    if isinstance(err, (UnexpectedToken, UnexpectedEOF)):
        token = getattr(err, "token", None)
        expected = sorted({_FRIENDLY.get(t, t) for t in (err.expected or ())
                           if not t.startswith("__")})
        if token is None or token.type == "$END":
            lines = source.text.rstrip().split("\n") or [""]
            line = len(lines)
            col = len(lines[-1]) + 1
            what = "unexpected end of input"
        else:
            what = f"unexpected {_describe(token)}"
        exp = ""
        if expected:
            exp = "; expected " + (", ".join(expected[:-1]) + " or " + expected[-1] if len(expected) > 1
                                   else expected[0])
        width = len(str(token)) if token is not None and token.type != "$END" else 1
        return DslError(what + exp, source, Span(line, col, line, col + width))
    return DslError("syntax error", source, Span(line, col, line, col + 1))
