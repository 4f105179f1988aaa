"""Scene files: TOML text -> a validated, fully resolved ``Scene``, with every error located.

    scene = load_scene("animations/paper/fig3d.toml", ["fractal.scale=2.1", "spin=30"])

The loader is generic over the dataclasses of ``clbox.scene.model``: a ``Scene`` field whose type is
a dataclass is a ``[section]``, a ``dict[str, float]`` field is a free-form table (``[params]``),
anything else is a top-level key. Each field is checked from its type hint (int, float, bool, str,
``tuple[float, ...]`` vectors, unions) and its metadata (``min``/``max``, ``choices``, ``len``: an int
or ``"dim"``, ``required``, ``number_ok``).

Every problem is a ``SceneError`` that names the file, the line and column of the offending key, and
the dotted key (``fractal.scale``); shape expressions are compiled with a ``Source`` offset to the
string's position inside the file, so DSL errors point into the scene file itself. Overrides
(``--set KEY=VALUE``) are validated the same way and reported as ``--set KEY=VALUE: message``; an
animation file's ``[set]`` entries as ``FILE:LINE:COL: [set] KEY: message`` (``scene_for_animation``).

Layering, lowest first: ``base`` (a raw nested dict from the caller), the files named by
``scene = "other.toml"`` (recursively, each relative to the file that names it), the file itself,
then the overrides. ``name`` is never inherited from a referenced file: a scene without its own
``name`` is named after its file (its stem).
"""
from __future__ import annotations

import bisect
import dataclasses
import difflib
import json
import math
import numbers
import os
import re
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import DslError, SceneError, SourceError
from ..span import Source, Span
from . import model
from .model import show_value, value_error

try:
    from numpy import bool_ as np_bool
except ImportError:  # pragma: no cover
    np_bool = bool  # type: ignore[assignment,misc]  # no NumPy: only Python's bool exists

__all__ = ["load_scene", "scene_from_text", "scene_from_dict", "scene_for_animation", "dump_scene_toml",
           "parse_override"]

# Keys whose string values are shape expressions / a scalar expression (compiled with the DSL).
SHAPE_KEYS = (("fractal", "shape"), ("fractal", "min_shape"))
SCALAR_EXPR_KEYS = (("fractal", "min_scale"),)
# Sections that exist only in some dimensions: using them elsewhere is an error.
DIM_ONLY_SECTIONS = {"slice": (4,)}
DIM_KEY = ("fractal", "dim")
INHERIT_KEY = "scene"

_PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+\Z")


# ---------------------------------------------------------------------------------------------
# schema: read from the model's dataclasses

@dataclass(frozen=True)
class _Field:
    name: str
    kind: tuple  # ("int",) ("float",) ("bool",) ("str",) ("vector", n|None) ("union", kinds...) ...
    meta: Mapping[str, Any]
    default: Any


def _kind(hint) -> tuple:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return ("union", *(_kind(a) for a in args if a is not type(None)))
    if hint is bool:
        return ("bool",)
    if hint is int:
        return ("int",)
    if hint is float:
        return ("float",)
    if hint is str:
        return ("str",)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return ("vector", None)
        return ("vector", len(args))
    if origin in (list, typing.Sequence) or hint in (list, tuple):
        return ("vector", None)
    if origin is dict or hint is dict:
        return ("table", _kind(args[1]) if len(args) == 2 else ("float",))
    if dataclasses.is_dataclass(hint):
        return ("section", hint)
    return ("any",)


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


_SCHEMA_CACHE: dict[type, dict[str, _Field]] = {}


def _schema(cls) -> dict[str, _Field]:
    if cls not in _SCHEMA_CACHE:
        hints = typing.get_type_hints(cls)
        _SCHEMA_CACHE[cls] = {f.name: _Field(f.name, _kind(hints.get(f.name, Any)), f.metadata, _default(f))
                              for f in dataclasses.fields(cls)}
    return _SCHEMA_CACHE[cls]


@dataclass(frozen=True)
class _Layout:
    """The scene's shape: sections (name -> dataclass), tables (name -> value kind), top-level keys."""

    cls: type
    sections: dict[str, type]
    tables: dict[str, tuple]
    top: dict[str, _Field]

    @classmethod
    def of(cls, scene_cls) -> "_Layout":
        sections, tables, top = {}, {}, {}
        for name, f in _schema(scene_cls).items():
            if f.kind[0] == "section":
                sections[name] = f.kind[1]
            elif f.kind[0] == "table":
                tables[name] = f.kind[1]
            else:
                top[name] = f
        return cls(scene_cls, sections, tables, top)

    def fields(self, section: str) -> dict[str, _Field]:
        return _schema(self.sections[section])


def _layout() -> _Layout:
    return _Layout.of(model.Scene)


# ---------------------------------------------------------------------------------------------
# locations

@dataclass(frozen=True)
class _Loc:
    """Where a value came from: a file (source + span), an override, or a caller's dict. An override is
    labelled ("--set k=v" on the command line, "[set] k" in an animation file, which also has a source)."""

    source: Source | None = None
    span: Span | None = None
    override: str | None = None  # the override's label
    content: tuple[int, int] | None = None  # (line, col) where a string value's characters start

    def error(self, message: str) -> SceneError:
        if self.override is None:
            return SceneError(message, self.source, self.span)
        if self.source is None:
            return SceneError(message, Source("", self.override), None)
        return SceneError(f"{self.override}: {message}", self.source, self.span)


@dataclass
class _Pos:
    line: int
    col: int
    end_line: int
    end_col: int
    content: tuple[int, int] | None = None


class _Scanner:
    """Positions of every key (and table header) in TOML text, for error messages only: the values
    themselves come from tomllib. Assumes the text is valid TOML (tomllib already accepted it)."""

    def __init__(self, text: str):
        self.t = text
        self.n = len(text)
        self.starts = [0] + [m.end() for m in re.finditer("\n", text)]
        self.pos: dict[tuple[str, ...], _Pos] = {}
        self.duplicate: tuple[tuple[str, ...], _Pos, _Pos] | None = None

    def lc(self, i: int) -> tuple[int, int]:
        line = bisect.bisect_right(self.starts, i)
        return line, i - self.starts[line - 1] + 1

    def record(self, path: tuple[str, ...], start: int, end: int, content: int | None = None,
               table: bool = False) -> None:
        line, col = self.lc(start)
        end_line, end_col = self.lc(end)
        p = _Pos(line, col, end_line, end_col, self.lc(content) if content is not None else None)
        if path in self.pos:
            if not table and self.duplicate is None:
                self.duplicate = (path, self.pos[path], p)
            return
        self.pos[path] = p

    # -- lexing helpers
    def ws(self, i: int, newlines: bool = False) -> int:
        while i < self.n:
            c = self.t[i]
            if c in " \t" or (newlines and c in "\r\n"):
                i += 1
            elif newlines and c == "#":
                while i < self.n and self.t[i] != "\n":
                    i += 1
            else:
                break
        return i

    def key(self, i: int) -> tuple[list[str], int]:
        parts = []
        while True:
            i = self.ws(i)
            c = self.t[i] if i < self.n else ""
            if c == '"':
                j = i + 1
                while self.t[j] != '"':
                    j += 2 if self.t[j] == "\\" else 1
                raw = self.t[i:j + 1]
                try:
                    parts.append(json.loads(raw))
                except ValueError:
                    parts.append(raw[1:-1])
                i = j + 1
            elif c == "'":
                j = self.t.index("'", i + 1)
                parts.append(self.t[i + 1:j])
                i = j + 1
            else:
                m = re.compile(r"[A-Za-z0-9_-]+").match(self.t, i)
                if not m:
                    raise ValueError("bad key")
                parts.append(m.group())
                i = m.end()
            i = self.ws(i)
            if i < self.n and self.t[i] == ".":
                i += 1
                continue
            return parts, i

    def value(self, i: int, path: tuple[str, ...] | None, key_start: int) -> int:
        t = self.t
        for quote in ('"""', "'''"):
            if t.startswith(quote, i):
                c = i + 3
                if t.startswith("\r\n", c):
                    c += 2
                elif t.startswith("\n", c):
                    c += 1
                j = c
                while not t.startswith(quote, j):
                    if j >= self.n:  # unterminated: the text is not valid TOML after all (a duplicate
                        raise ValueError("unterminated string")  # key stopped tomllib before it)
                    j += 2 if (quote == '"""' and t[j] == "\\") else 1
                run = 3
                while run < 5 and j + run < self.n and t[j + run] == quote[0]:
                    run += 1  # up to two quotes just before the delimiter belong to the content
                end = j + run
                if path is not None:
                    self.record(path, key_start, end, c)
                return end
        c0 = t[i] if i < self.n else ""
        if c0 == '"':
            j = i + 1
            while t[j] != '"':
                j += 2 if t[j] == "\\" else 1
            if path is not None:
                self.record(path, key_start, j + 1, i + 1)
            return j + 1
        if c0 == "'":
            j = t.index("'", i + 1)
            if path is not None:
                self.record(path, key_start, j + 1, i + 1)
            return j + 1
        if c0 == "[":
            j = i + 1
            while True:
                j = self.ws(j, newlines=True)
                if t[j] == "]":
                    break
                start, j = j, self.value(j, None, j)
                j = self.ws(j, newlines=True)
                if t[j] == ",":
                    j += 1
                elif j == start:  # no value and no comma (a "}"): not valid TOML after all
                    raise ValueError("bad array")
            if path is not None:
                self.record(path, key_start, j + 1)
            return j + 1
        if c0 == "{":
            if path is not None:
                self.record(path, key_start, i + 1, table=True)
            j = i + 1
            while True:
                j = self.ws(j)
                if t[j] == "}":
                    break
                ks = j
                parts, j = self.key(j)
                j = self.ws(j)
                j = self.ws(j + 1)  # '='
                sub = None if path is None else path + tuple(parts)
                if path is not None:
                    for k in range(1, len(parts)):
                        self.record(path + tuple(parts[:k]), ks, j, table=True)
                j = self.value(j, sub, ks)
                j = self.ws(j)
                if t[j] == ",":
                    j += 1
            if path is not None:
                p = self.pos[path]
                p.end_line, p.end_col = self.lc(j + 1)
            return j + 1
        m = re.compile(r"[^,\]}#\r\n]*").match(t, i)
        assert m is not None  # the pattern matches the empty string
        end = i + len(m.group().rstrip())
        if path is not None:
            self.record(path, key_start, end)
        return end

    def scan(self) -> "_Scanner":
        t = self.t
        i = 0
        current: tuple[str, ...] = ()
        while True:
            i = self.ws(i, newlines=True)
            if i >= self.n:
                return self
            if t[i] == "[":
                start = i
                array = t.startswith("[[", i)
                parts, i = self.key(i + (2 if array else 1))
                i += 2 if array else 1
                current = tuple(parts)
                self.record(current, start, i, table=True)
            else:
                start = i
                parts, i = self.key(i)
                i = self.ws(self.ws(i) + 1)  # past '='
                for k in range(1, len(parts)):
                    self.record(current + tuple(parts[:k]), start, i, table=True)
                i = self.value(i, current + tuple(parts), start)
            while i < self.n and t[i] != "\n":
                i += 1


class _Locator:
    """Makes _Locs for paths in one file (or one caller's dict); ``fixed`` is the one _Loc of an override."""

    def __init__(self, source: Source | None, positions: Mapping[tuple[str, ...], _Pos] | None = None,
                 fixed: _Loc | None = None):
        self.source = source
        self.positions = positions or {}
        self.fixed = fixed

    def __call__(self, path: tuple[str, ...]) -> _Loc:
        if self.fixed is not None:
            return self.fixed
        if self.source is None:
            return _Loc()
        if not self.source.text:
            return _Loc(self.source, None)
        p = None
        for k in range(len(path), 0, -1):  # the key, else its section header, else line 1
            p = self.positions.get(tuple(path[:k]))
            if p is not None:
                break
        if p is None:
            return _Loc(self.source, Span(1, 1, 1, 1))
        end_col = p.end_col if p.end_line == p.line and p.end_col > p.col else p.col + 1
        content = p.content if p is self.positions.get(tuple(path)) else None
        return _Loc(self.source, Span(p.line, p.col, p.line, end_col), content=content)


# ---------------------------------------------------------------------------------------------
# layers: the flattened, located raw values of one file / dict / override

@dataclass(frozen=True)
class _Entry:
    value: Any
    loc: _Loc


@dataclass
class _Layer:
    entries: dict[tuple[str, ...], _Entry] = dataclasses.field(default_factory=dict)
    sections: dict[str, _Loc] = dataclasses.field(default_factory=dict)  # sections written, where

    def update(self, other: "_Layer") -> None:
        self.entries.update(other.entries)
        for k, v in other.sections.items():
            self.sections[k] = v


def _close(name: str, candidates: Iterable[str]) -> str | None:
    found = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return found[0] if found else None


def _unknown_key(lay: _Layout, section: str | None, key: str, loc: _Loc) -> SceneError:
    if section is None:
        dotted = key
        cands = [*lay.top, INHERIT_KEY, *lay.sections, *lay.tables]
        close = _close(key, cands)
    else:
        dotted = f"{section}.{key}"
        fields = lay.fields(section)
        close = _close(key, fields)
        close = f"{section}.{close}" if close else None
        if close is None:  # the right key in the wrong section?
            others = [s for s in lay.sections if s != section and key in lay.fields(s)]
            close = f"{others[0]}.{key}" if others else None
    hint = f" (did you mean {close}?)" if close else ""
    if loc.override is not None:
        return loc.error(f"unknown key{hint}")
    return loc.error(f"unknown key {dotted}{hint}")


def _unknown_section(lay: _Layout, name: str, loc: _Loc) -> SceneError:
    close = _close(name, [*lay.sections, *lay.tables])
    if loc.override is not None:
        return loc.error(f"unknown section {name}" + (f" (did you mean {close}?)" if close else ""))
    return loc.error(f"unknown section [{name}]" + (f" (did you mean [{close}]?)" if close else ""))


def _flatten(lay: _Layout, data: Mapping[str, Any], where: _Locator, skip: Iterable[str] = ()) -> _Layer:
    layer = _Layer()
    for key, value in data.items():
        if key in skip:
            continue
        loc = where((key,))
        if key in lay.sections or key in lay.tables:
            if not isinstance(value, dict):
                raise loc.error(f"{key} must be a table: write [{key}] with its keys on the lines below")
            layer.sections[key] = loc
            fields = lay.fields(key) if key in lay.sections else None
            for sub, v in value.items():
                sloc = where((key, sub))
                if fields is not None and sub not in fields:
                    raise _unknown_key(lay, key, sub, sloc)
                if fields is None and not _PARAM_NAME.match(sub):
                    raise sloc.error(f"{key}.{sub}: not a valid parameter name (letters, digits and _, "
                                     f"not starting with a digit), so it cannot be used as ${sub}")
                if isinstance(v, dict):
                    raise sloc.error(f"{key}.{sub} must be a value, not a table")
                layer.entries[(key, sub)] = _Entry(v, sloc)
        elif key in lay.top:
            layer.entries[(key,)] = _Entry(value, loc)
        elif isinstance(value, dict):
            raise _unknown_section(lay, key, loc)
        else:
            raise _unknown_key(lay, None, key, loc)
    return layer


# ---------------------------------------------------------------------------------------------
# reading files

def parse_toml(text: str, source: Source) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = str(err)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", msg)
        if m:
            line, col = int(m.group(1)), int(m.group(2))
            msg = msg[:m.start()]
        else:
            msg = re.sub(r"\s*\(at end of document\)\s*$", "", msg)
            line, col = _end_position(text)
        if msg.startswith("Cannot overwrite") or msg.startswith("Cannot declare"):
            try:
                dup = _Scanner(text).scan().duplicate
            except Exception:  # noqa: BLE001 - positions are best effort
                dup = None
            if dup is not None:
                path, first, second = dup
                raise SceneError(f"TOML syntax error: {'.'.join(path)} is set twice (first on line {first.line})",
                                 source, Span(second.line, second.col, second.line, second.col + 1)) from None
        raise SceneError(f"TOML syntax error: {msg}", source, Span(line, col, line, col + 1)) from None
    except (RecursionError, ValueError) as err:  # tomllib's own limits, not TOMLDecodeErrors
        raise _toml_limit_error(text, source, err) from None


def _toml_limit_error(text: str, source: Source, err: Exception) -> SceneError:
    """Values nested deeper than tomllib's recursion allows, or an integer past Python's 4300 digits,
    located at the first bracket 100 deep / the long run of digits."""
    if isinstance(err, RecursionError):
        msg, depth, at = "values nested too deeply", 0, 0
        for i, c in enumerate(text):
            depth += (c in "[{") - (c in "]}")
            if depth > 100:
                at = i
                break
    else:
        m = re.search(r"\d{4000,}", text)
        msg, at = ("an integer with too many digits", m.start()) if m else (str(err), 0)
    line = text.count("\n", 0, at) + 1
    col = at - (text.rfind("\n", 0, at) + 1) + 1
    return SceneError(f"TOML syntax error: {msg}", source, Span(line, col, line, col + 1))


def _end_position(text: str) -> tuple[int, int]:
    lines = text.splitlines() or [""]
    while len(lines) > 1 and not lines[-1].strip():
        lines.pop()
    return len(lines), len(lines[-1]) + 1


def _positions(text: str) -> dict[tuple[str, ...], _Pos]:
    try:
        return _Scanner(text).scan().pos
    except Exception:  # noqa: BLE001 - positions only improve messages; never fail a valid file
        return {}


def _display_join(display: str, ref: str) -> str:
    base = os.path.dirname(display)
    return os.path.normpath(os.path.join(base, ref)) if base else os.path.normpath(ref)


def _text_layer(lay: _Layout, data: dict, source: Source | None, positions, path: Path | None,
                chain: tuple[tuple[Path, str], ...]) -> _Layer:
    """A file's (or text's) own layer, on top of the layers of the scene it references."""
    where = _Locator(source, positions)
    out = _Layer()
    ref = data.get(INHERIT_KEY)
    if ref is not None:
        out.update(_ref_layer(lay, ref, where((INHERIT_KEY,)), path, source, chain))
        out.entries.pop(("name",), None)  # a name is never inherited
    out.update(_flatten(lay, data, where, skip=(INHERIT_KEY,)))
    return out


def _ref_layer(lay: _Layout, ref: Any, loc: _Loc, path: Path | None, source: Source | None,
               chain: tuple[tuple[Path, str], ...]) -> _Layer:
    """The layer of the file a ``scene = "other.toml"`` (at ``loc``) names, relative to the naming file
    ``path``; a missing file, a folder or a cycle is reported at ``loc``."""
    if not isinstance(ref, str):
        raise loc.error(f'{INHERIT_KEY} must be a file name in quotes (scene = "other.toml"), got {_describe(ref)}')
    here_dir = path.parent if path is not None else Path.cwd()
    ref_display = _display_join(source.name if path is not None and source is not None else "", ref)
    ref_path = here_dir / ref
    try:
        resolved, is_file = ref_path.resolve(), ref_path.is_file()
    except (OSError, ValueError) as err:  # a NUL byte, a name too long for the file system
        raise loc.error(f"scene = {json.dumps(ref)}: not a usable file name "
                        f"({getattr(err, 'strerror', None) or err})") from None
    if resolved in [p for p, _ in chain]:
        cycle = " -> ".join([*(d for _, d in chain), ref_display])
        raise loc.error(f"circular scene reference: {cycle}")
    if not is_file:
        raise loc.error(f'scene = "{ref}": no such scene file {ref_display}')
    return _file_layer(lay, ref_path, ref_display, chain)


def _read(path: Path, display: str, loc: _Loc | None = None) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        msg = f"scene file not found: {display}"
    except UnicodeDecodeError as err:
        msg = f"cannot read scene file {display}: not UTF-8 text ({err.reason})"
    except OSError as err:
        msg = f"cannot read scene file {display}: {err.strerror}"
    raise (loc.error(msg) if loc is not None else SceneError(msg)) from None


def _file_layer(lay: _Layout, path: Path, display: str, chain: tuple[tuple[Path, str], ...] = ()) -> _Layer:
    text = _read(path, display)
    source = Source(text, display)
    data = parse_toml(text, source)
    return _text_layer(lay, data, source, _positions(text), path, chain + ((path.resolve(), display),))


# ---------------------------------------------------------------------------------------------
# overrides

def _field_at(lay: _Layout, parts: tuple[str, ...]) -> _Field | None:
    if len(parts) == 1:
        return lay.top.get(parts[0])
    if len(parts) == 2 and parts[0] in lay.sections:
        return lay.fields(parts[0]).get(parts[1])
    return None


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """'fractal.scale=2.1' -> (("fractal", "scale"), 2.1); the value is read as a TOML value, else a
    bare string ('render.precision=double'). A bare name is a [params] entry ('spin=30')."""
    key, eq, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not eq or not key:
        raise _Loc(override=f"--set {text}").error("expected KEY=VALUE, e.g. --set fractal.scale=2.1 or --set spin=30")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return _key_parts(key), value


def _key_parts(key: str) -> tuple[str, ...]:
    """'fractal.scale' -> ("fractal", "scale"); a bare name that is no top-level key is a [params] entry."""
    parts = tuple(p.strip() for p in key.split("."))
    lay = _layout()
    if len(parts) == 1 and parts[0] not in lay.top and parts[0] not in lay.sections:
        parts = ("params", parts[0]) if "params" in lay.tables else parts
    return parts


def _override_layer(lay: _Layout, text: str) -> _Layer:
    parts, value = parse_override(text)
    if not isinstance(value, str):  # a string key given a bare word that TOML reads otherwise: name=2021
        f = _field_at(lay, parts)
        if f is not None and f.kind == ("str",):
            value = text.partition("=")[2].strip()
    return _set_layer(lay, text.partition("=")[0], parts, value, _Loc(override=f"--set {text}"))


def _set_layer(lay: _Layout, key: str, parts: tuple[str, ...], value: Any, loc: _Loc) -> _Layer:
    """One override (a --set, or an animation's [set] entry) as a layer; every error is reported at loc."""
    if parts == ("params", INHERIT_KEY) and "." not in key:
        raise loc.error(f"{INHERIT_KEY} (the file a scene inherits from) cannot be set with --set; "
                        f"use params.{INHERIT_KEY}=VALUE for a parameter of that name")
    if len(parts) > 2 or any(not p for p in parts):
        raise loc.error("unknown key")
    if len(parts) == 1 and parts[0] in lay.sections:
        raise loc.error(f"{parts[0]} is a section: write --set {parts[0]}.KEY=VALUE")
    data: dict[str, Any] = {parts[0]: value} if len(parts) == 1 else {parts[0]: {parts[1]: value}}
    if len(parts) == 2 and parts[0] not in lay.sections and parts[0] not in lay.tables:
        if parts[0] in lay.top:
            raise loc.error(f"{parts[0]} is a top-level key: write --set {parts[0]}=VALUE")
        raise _unknown_section(lay, parts[0], loc)
    return _flatten(lay, data, _Locator(None, fixed=loc))


# ---------------------------------------------------------------------------------------------
# values

def _describe(v: Any) -> str:
    if isinstance(v, bool):
        return f"a boolean ({'true' if v else 'false'})"
    if isinstance(v, int):
        return f"an integer ({v})"
    if isinstance(v, float):
        return f"a number ({show_value(v)})"
    if isinstance(v, str):
        return f"a string ({json.dumps(v, ensure_ascii=False)})"
    if isinstance(v, (list, tuple)):
        return f"an array of {len(v)} value{'s' if len(v) != 1 else ''}"
    if isinstance(v, dict):
        return "a table"
    return f"a date/time ({v})"


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np_bool))


def _number(v: Any, key: str, loc: _Loc, meta: Mapping, integer: bool = False) -> float | int:
    what = "an integer" if integer else "a number"
    if not _is_number(v):
        raise loc.error(f"{key} must be {what}, got {_describe(v)}")
    if isinstance(v, numbers.Integral):
        v = int(v)
    else:
        v = float(v)
        if not math.isfinite(v):
            raise loc.error(f"{key} must be a finite number, got {show_value(v)}")
    if integer:
        if isinstance(v, float):
            if not v.is_integer():
                raise loc.error(f"{key} must be an integer, got {show_value(v)}")
            v = int(v)
    else:
        try:
            v = float(v)
        except OverflowError:  # a TOML integer past 1.8e308
            raise loc.error(f"{key} must be a finite number, got an integer of {len(str(abs(v)))} digits") from None
    _check_range(v, key, loc, meta)
    return v


def _check_range(v: float | int, key: str, loc: _Loc, meta: Mapping) -> None:
    """The field's declared rules (the model's one wording of them), at the value's position."""
    message = value_error(key, v, meta)
    if message:
        raise loc.error(message)


def _convert(kind: tuple, v: Any, key: str, loc: _Loc, meta: Mapping, dim: int | None, default: Any = None) -> Any:
    k = kind[0]
    if k == "union":
        members = kind[1:]
        if meta.get("number_ok") and not any(m[0] in ("float", "int") for m in members):
            members = (*members, ("float",))
        for m in members:
            if _accepts(m, v):
                return _convert(m, v, key, loc, meta, dim)
        names = " or ".join(_kind_name(m) for m in members)
        raise loc.error(f"{key} must be {names}, got {_describe(v)}")
    if k == "float":
        return _number(v, key, loc, meta)
    if k == "int":
        return _number(v, key, loc, meta, integer=True)
    if k == "bool":
        if not isinstance(v, bool):
            raise loc.error(f"{key} must be true or false, got {_describe(v)}")
        return v
    if k == "str":
        if meta.get("number_ok") and _is_number(v):
            return _number(v, key, loc, {})
        if not isinstance(v, str):
            raise loc.error(f"{key} must be a string, got {_describe(v)}")
        choices = meta.get("choices")
        if choices is not None and v not in choices:
            close = _close(v, choices)
            hint = f" (did you mean {json.dumps(close)}?)" if close else ""
            raise loc.error(f"{key} must be one of {', '.join(json.dumps(c) for c in choices)}, "
                            f"got {json.dumps(v, ensure_ascii=False)}{hint}")
        return v
    if k == "vector":
        n = meta.get("len", kind[1])
        note = ""
        if n == "dim":
            n, note = dim, f" (fractal.dim is {dim})"
        want = f"an array of {n} numbers" if n is not None else "an array of numbers"
        if not isinstance(v, (list, tuple)):
            raise loc.error(f"{key} must be {want}{note}, got {_describe(v)}")
        if n is not None and len(v) != n:
            if note and isinstance(default, tuple) and _same_vector(v, default):
                return _resize(default, n)  # the model's (3D) default, written back out by to_dict()
            raise loc.error(f"{key} must be {want}{note}, got {len(v)} value{'s' if len(v) != 1 else ''}")
        out = []
        for i, x in enumerate(v):
            out.append(_number(x, f"{key}[{i}]", loc, {kk: vv for kk, vv in meta.items() if kk in ("min", "max")}))
        return tuple(out)
    return v


def _same_vector(v, default: tuple) -> bool:
    # == rather than float(): no overflow on huge integers
    return len(v) == len(default) and all(_is_number(x) and x == d for x, d in zip(v, default))


def _resize(values, dim: int) -> tuple[float, ...]:
    if hasattr(model, "vector_for_dim"):
        return tuple(model.vector_for_dim(values, dim))
    return (tuple(float(x) for x in values) + (0.0,) * dim)[:dim]


def _accepts(kind: tuple, v: Any) -> bool:
    k = kind[0]
    return ((k == "float" and _is_number(v)) or (k == "int" and _is_number(v) and float(v).is_integer())
            or (k == "bool" and isinstance(v, bool)) or (k == "str" and isinstance(v, str))
            or (k == "vector" and isinstance(v, (list, tuple))))


def _kind_name(kind: tuple) -> str:
    return {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
            "vector": "an array of numbers"}.get(kind[0], "a value")


def _equals_default(v: Any, default: Any) -> bool:
    if isinstance(default, tuple):
        return isinstance(v, (list, tuple)) and _same_vector(list(v), default)
    if isinstance(default, bool) or isinstance(v, bool):
        return v is default
    if _is_number(default) and _is_number(v):
        return v == default  # exact, and no float() overflow of a huge integer
    return v == default


def _default_for_dim(f: _Field, dim: int) -> Any:
    if f.meta.get("len") == "dim" and isinstance(f.default, tuple):
        return _resize(f.default, dim)
    return f.default


# ---------------------------------------------------------------------------------------------
# building the scene

def _resolve(lay: _Layout, layer: _Layer, top_loc: _Loc, default_name: str | None):
    entries = layer.entries
    # 1. the dimension first: vector lengths depend on it
    dim = None
    if DIM_KEY[0] in lay.sections and DIM_KEY[1] in lay.fields(DIM_KEY[0]):
        f = lay.fields(DIM_KEY[0])[DIM_KEY[1]]
        e = entries.get(DIM_KEY)
        if e is None:
            if f.meta.get("required"):
                loc = layer.sections.get(DIM_KEY[0], top_loc)
                choices = f.meta.get("choices", (2, 3, 4))
                raise loc.error(f"{'.'.join(DIM_KEY)} is required: add dim = "
                                f"{', '.join(map(str, choices[:-1]))} or {choices[-1]} under [{DIM_KEY[0]}]")
            dim = f.default
        else:
            dim = _convert(f.kind, e.value, ".".join(DIM_KEY), e.loc, f.meta, None)
    for section, cls in lay.sections.items():
        for fname, f in _schema(cls).items():
            if f.meta.get("required") and (section, fname) not in entries and (section, fname) != DIM_KEY:
                raise layer.sections.get(section, top_loc).error(f"{section}.{fname} is required: add {fname} = "
                                                                  f"VALUE under [{section}]")
    # 2. dimension-only sections: any value other than the default is an error (a default-valued
    #    section is what Scene.to_dict() writes for every scene, so it is accepted)
    for section, dims in DIM_ONLY_SECTIONS.items():
        if dim is None or dim in dims or section not in lay.sections:
            continue
        fields = lay.fields(section)
        for path, e in entries.items():
            if path[0] == section and len(path) == 2 and not _equals_default(e.value, fields[path[1]].default):
                where = " or ".join(f"{d}D" for d in dims)
                raise e.loc.error(f"[{section}] is only for {where} scenes (fractal.dim is {dim}): "
                                  f"remove {section}.{path[1]}")
    # 3. every value, in file order
    values: dict[tuple[str, ...], Any] = {}
    for path, e in entries.items():
        key = ".".join(path)
        if len(path) == 1:
            f = lay.top[path[0]]
            values[path] = _convert(f.kind, e.value, key, e.loc, f.meta, dim, f.default)
        elif path[0] in lay.tables:
            values[path] = _convert(lay.tables[path[0]], e.value, key, e.loc, {}, dim)
        else:
            f = lay.fields(path[0])[path[1]]
            values[path] = _convert(f.kind, e.value, key, e.loc, f.meta, dim, f.default)
    # 4. assemble the dataclasses
    top: dict[str, Any] = {}
    for name, cls in lay.sections.items():
        kw = {}
        for fname, f in _schema(cls).items():
            kw[fname] = values.get((name, fname), _default_for_dim(f, dim) if dim is not None else f.default)
        top[name] = cls(**kw)
    for name in lay.tables:
        top[name] = {p[1]: v for p, v in values.items() if p[0] == name}
    for name in lay.top:
        if (name,) in values:
            top[name] = values[(name,)]
        elif name == "name" and default_name:
            top[name] = default_name
    return lay.cls(**top), dim, values


def _get(scene, path: tuple[str, ...]):
    obj = scene
    for p in path:
        if not hasattr(obj, p):
            return None
        obj = getattr(obj, p)
    return obj


def _expr_source(path: tuple[str, ...], text: str, layer: _Layer) -> Source:
    """The Source to compile a string value with, offset to where its characters are in the file."""
    e = layer.entries.get(path)
    key = ".".join(path)
    if e is None:
        return Source(text, f"<default {key}>")
    loc = e.loc
    if loc.override is not None and loc.source is None:
        return Source(text, f"--set {key}")
    if loc.source is None:
        return Source(text, f"<{key}>")
    if loc.content is not None:
        line, col = loc.content
        return Source(text, loc.source.name, line_offset=line - 1, col_offset=col - 1, file_text=loc.source.text)
    return Source(text, loc.source.name, line_offset=(loc.span.line - 1) if loc.span else 0,
                  file_text=loc.source.text)


def _walk_params(node, out: list) -> None:
    from .. import ir

    if isinstance(node, ir.Param):
        out.append(node)
        return
    if isinstance(node, ir.Shape):
        for a in node.args:
            _walk_params(a, out)
        for c in node.children:
            _walk_params(c, out)
    elif isinstance(node, ir.Unary):
        _walk_params(node.arg, out)
    elif isinstance(node, ir.Binary):
        _walk_params(node.left, out)
        _walk_params(node.right, out)
    elif isinstance(node, ir.Func):
        for a in node.args:
            _walk_params(a, out)


def _check_bound(node, source: Source, params: Mapping[str, float]) -> None:
    found: list = []
    _walk_params(node, found)
    found.sort(key=lambda p: (p.span.line, p.span.col) if p.span else (0, 0))
    for p in found:
        if p.name not in params:
            raise SceneError(f"unbound ${p.name}: add it under [params] or pass --set {p.name}=VALUE",
                             source, p.span)


def _as_scene_error(err: SourceError, key: str) -> SceneError:
    return SceneError(f"{key}: {err.message}", err.source, err.span)


def _check_expressions(scene, dim: int, layer: _Layer) -> None:
    from ..dsl import compile_shape

    params = getattr(scene, "params", {}) or {}
    checked = {}
    for path in SHAPE_KEYS:
        text = _get(scene, path)
        if not isinstance(text, str):
            continue
        key = ".".join(path)
        src = _expr_source(path, text, layer)
        try:
            c = compile_shape(src, dim)
        except DslError as err:
            if path not in layer.entries:  # the model's default does not fit this scene (e.g. 2D)
                where = layer.sections.get(path[0]) or _Loc(Source("", "<scene>"))
                raise where.error(f"{key} is not set, and its default {json.dumps(text)} does not work here "
                                  f"({err.message}): set {path[-1]} under [{path[0]}]") from None
            raise _as_scene_error(err, key) from None
        _check_bound(c.shape, c.source, params)
        checked[key] = c
    for path in SCALAR_EXPR_KEYS:
        value = _get(scene, path)
        key = ".".join(path)
        e = layer.entries.get(path)
        loc = e.loc if e is not None else _Loc()
        if _is_number(value):
            if not (math.isfinite(value) and value > 0):
                raise loc.error(f"{key} must be a finite positive number, got {show_value(value)}")
            continue
        if not isinstance(value, str) or value == "ratio":
            continue
        _check_scalar_expr(value, key, dim, params, _expr_source(path, value, layer), loc)
    if checked:
        _check_values(checked, dim, params)


def _check_scalar_expr(text: str, key: str, dim: int, params, src: Source, loc: _Loc) -> None:
    from ..dsl.parser import parse
    from ..dsl.resolve import Resolver
    from ..ir.evaluate import evaluate
    from ..ir.funcs import CONSTANTS

    word = text.strip()
    if _PARAM_NAME.match(word) and word not in CONSTANTS:
        hint = ' (did you mean "ratio"?)' if _close(word, ["ratio"]) else ""
        raise loc.error(f'{key} must be "ratio", a number or a number expression such as "2.528^2/1.502137^2", '
                        f"got {json.dumps(text)}{hint}")
    try:
        prog = parse(src)
        res = Resolver(src, dim)
        for let in prog.lets:
            res.lets[let.name] = res.node(let.value)
        val = res.node(prog.body)
    except DslError as err:
        raise _as_scene_error(err, key) from None
    if val.scalar is None:
        raise SceneError(f'{key} must be "ratio" or a number expression, but this is a shape', src, val.span)
    _check_bound(val.scalar, src, params)
    with_params = {k: float(v) for k, v in params.items()}
    number = float(evaluate(val.scalar, with_params))
    if not (math.isfinite(number) and number > 0):
        raise loc.error(f"{key} must be a finite positive number, but {json.dumps(text)} gives {show_value(number)}")


def _check_values(checked: Mapping[str, Any], dim: int, params) -> None:
    """Shape arguments that depend on $params: check them with the scene's [params] values."""
    try:
        from ..codegen import emit_shapes
    except ImportError:  # pragma: no cover - codegen is part of clbox
        return
    for key, c in checked.items():
        try:
            emit_shapes({key.replace(".", "_"): c}, dim).layout.values({k: float(v) for k, v in params.items()})
        except DslError as err:
            raise _as_scene_error(err, key) from None


def _check_camera(scene, dim: int, layer: _Layer) -> None:
    cam = getattr(scene, "camera", None)
    if dim not in (3, 4) or cam is None or not all(hasattr(cam, k) for k in ("eye", "target", "up")):
        return
    d = [t - e for t, e in zip(cam.target, cam.eye)]
    dl = math.sqrt(sum(x * x for x in d))

    def loc(k):
        e = layer.entries.get(("camera", k))
        return e.loc if e is not None else layer.sections.get("camera", _Loc())
    if dl == 0:
        raise loc("target").error("camera.target must differ from camera.eye")
    up = cam.up
    ul = math.sqrt(sum(x * x for x in up))
    cross = (d[1] * up[2] - d[2] * up[1], d[2] * up[0] - d[0] * up[2], d[0] * up[1] - d[1] * up[0])
    if ul == 0 or math.sqrt(sum(x * x for x in cross)) <= 1e-9 * dl * ul:
        raise loc("up").error("camera.up must not be zero or parallel to the view direction (target - eye)")


def _check_combinations(scene, layer: _Layer, top_loc: _Loc) -> None:
    """The model's rules between values (clbox.scene.model.combination_error), at the key they name."""
    from .model import combination_error

    found = combination_error(scene)
    if found:
        section, _, key = found[0].partition(".")
        e = layer.entries.get((section, key))
        raise (e.loc if e is not None else layer.sections.get(section, top_loc)).error(found[1])


def _finish(lay: _Layout, layer: _Layer, top_loc: _Loc, default_name: str | None):
    scene, dim, _ = _resolve(lay, layer, top_loc, default_name)
    if dim is not None:
        _check_expressions(scene, dim, layer)
        _check_camera(scene, dim, layer)
        _check_combinations(scene, layer, top_loc)
    return scene


def _base_layer(lay: _Layout, base: Mapping[str, Any] | None) -> _Layer:
    if not base:
        return _Layer()
    return _flatten(lay, base, _Locator(Source("", "<base>")), skip=(INHERIT_KEY,))


def _stem(name: str) -> str | None:
    if not name or name.startswith("<"):
        return None
    return Path(name).stem or None


# ---------------------------------------------------------------------------------------------
# public API

def load_scene(path, overrides: Iterable[str] = (), *, base: dict | None = None):
    """Read, validate and resolve a scene file. ``overrides`` are ``--set`` strings ("fractal.scale=2.1",
    "spin=30"); ``base`` is a raw nested dict of defaults below the file (and below its ``scene =``)."""
    lay = _layout()
    overrides = [overrides] if isinstance(overrides, str) else list(overrides)
    display = str(path)
    path = Path(path)
    text = _read(path, display)
    source = Source(text, display)
    data = parse_toml(text, source)
    layer = _base_layer(lay, base)
    layer.update(_text_layer(lay, data, source, _positions(text), path, ((path.resolve(), display),)))
    for o in overrides:
        layer.update(_override_layer(lay, o))
    return _finish(lay, layer, _Loc(source, Span(1, 1, 1, 1)), path.stem)


def scene_from_text(text: str, name: str = "<scene>", overrides: Iterable[str] = ()):
    """A scene from TOML text; ``name`` is what errors call it (a path makes ``scene =`` relative to it)."""
    lay = _layout()
    overrides = [overrides] if isinstance(overrides, str) else list(overrides)
    source = Source(text, name)
    data = parse_toml(text, source)
    path = None if name.startswith("<") else Path(name)
    chain = ((path.resolve(), name),) if path is not None else ()
    layer = _text_layer(lay, data, source, _positions(text), path, chain)
    for o in overrides:
        layer.update(_override_layer(lay, o))
    return _finish(lay, layer, _Loc(source, Span(1, 1, 1, 1)), _stem(name))


def scene_for_animation(source: Source, spec: str | Mapping[str, Any], sets: Mapping[str, Any] | None = None,
                        overrides: Iterable[str] = ()):
    """The scene an animation file (``source``, named by its path) starts from: its ``scene`` (a file name
    relative to it, or an inline table), then its [set] table, then ``--set`` strings. Errors in the
    first two point into the animation file, like a scene file's own, so a bad animation names itself."""
    lay = _layout()
    path = Path(source.name)
    positions = _positions(source.text)
    where = _Locator(source, positions)
    top_loc = where((INHERIT_KEY,))
    chain = ((path.resolve(), source.name),)
    if isinstance(spec, str):
        layer = _ref_layer(lay, spec, top_loc, path, source, chain)
        name = Path(spec).stem
    else:
        inner = {p[1:]: v for p, v in positions.items() if p[0] == INHERIT_KEY and len(p) > 1}
        layer = _text_layer(lay, dict(spec), source, inner, path, chain)
        name = path.stem
    for key, value in (sets or {}).items():
        loc = dataclasses.replace(where(("set", key)), override=f"[set] {key}")
        layer.update(_set_layer(lay, key, _key_parts(key), value, loc))
    for o in overrides:
        layer.update(_override_layer(lay, o))
    return _finish(lay, layer, top_loc, name)


def scene_from_dict(data: Mapping[str, Any], source: Source | None = None):
    """A scene from an already-parsed nested dict (e.g. a table inside an animation file). With the
    ``source`` the dict was parsed from, errors point into that text."""
    lay = _layout()
    positions = _positions(source.text) if source is not None and source.text else {}
    path = None if source is None or source.name.startswith("<") else Path(source.name)
    chain = ((path.resolve(), source.name),) if source is not None and path is not None and path.exists() else ()
    layer = _text_layer(lay, dict(data), source, positions, path, chain)
    top_loc = _Loc(source, Span(1, 1, 1, 1)) if source is not None else _Loc(Source("", "<scene>"))
    return _finish(lay, layer, top_loc, _stem(source.name) if source is not None else None)


# ---------------------------------------------------------------------------------------------
# writing

def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return show_value(v)  # nan, inf, -inf spelt as TOML does
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k, ensure_ascii=False)


def dump_scene_toml(scene) -> str:
    """The fully resolved scene as TOML (for provenance): loading it gives back an equal Scene."""
    lay = _Layout.of(type(scene))
    dim = _get(scene, DIM_KEY)
    out = ["# clbox scene, fully resolved (every key written out)", ""]
    for name in lay.top:
        out.append(f"{_toml_key(name)} = {_toml_value(getattr(scene, name))}")
    for f in dataclasses.fields(scene):
        value = getattr(scene, f.name)
        if f.name in lay.sections:
            dims = DIM_ONLY_SECTIONS.get(f.name)
            if dims is not None and dim not in dims and value == lay.sections[f.name]():
                continue
            out += ["", f"[{f.name}]"]
            for sf in dataclasses.fields(value):
                out.append(f"{_toml_key(sf.name)} = {_toml_value(getattr(value, sf.name))}")
        elif f.name in lay.tables:
            out += ["", f"[{f.name}]"]
            for k, v in value.items():
                out.append(f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(out) + "\n"
