"""Text -> syntax tree, with lark's LALR parser; syntax errors become DslError with a caret."""
from __future__ import annotations

import math
from functools import lru_cache
from importlib import resources

from lark import Lark, Token, Transformer_NonRecursive, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from ..errors import DslError
from ..span import Source, Span
from . import ast

_FRIENDLY = {
    "NUMBER": "a number", "PARAM": "a $parameter", "NAME": "a name", "LPAR": "'('", "RPAR": "')'",
    "COMMA": "','", "EQUAL": "'='", "VBAR": "'|'", "AMPERSAND": "'&'", "PLUS": "'+'", "MINUS": "'-'",
    "STAR": "'*'", "SLASH": "'/'", "CIRCUMFLEX": "'^'", "LET": "'let'", "SEMICOLON": "';'",
    "$END": "the end of the input",
}


@lru_cache(maxsize=1)
def _lark() -> Lark:
    grammar = resources.files(__package__).joinpath("grammar.lark").read_text()
    return Lark(grammar, parser="lalr", propagate_positions=True, maybe_placeholders=False)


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
