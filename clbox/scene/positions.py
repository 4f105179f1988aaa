"""Where each key of a TOML text is, for messages: the one position scanner of scene and animation files.

tomllib gives values without positions; ``Scanner`` walks the (already accepted) text once more and
records, for every key path, where its key starts, where its value ends and where a string value's
characters start (so a DSL error inside ``shape = "..."`` points into the file). ``Loc`` is where one
value came from (a file position, an override, a caller's dict) and makes its ``SceneError``;
``Locator`` makes the Locs of one file. ``Positions`` answers an animation file's questions (a key
where it is assigned, the line of the n-th ``[[track]]``).
"""
from __future__ import annotations

import bisect
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

from ..errors import SceneError
from ..span import Source, Span


@dataclass(frozen=True)
class Loc:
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
class Pos:
    line: int
    col: int
    end_line: int
    end_col: int
    content: tuple[int, int] | None = None
    assigned: bool = True  # written as KEY = VALUE (an inline table too), not a [header] or a dotted prefix


class Scanner:
    """Positions of every key (and table header) in TOML text, for error messages only: the values
    themselves come from tomllib. Assumes the text is valid TOML (tomllib already accepted it)."""

    def __init__(self, text: str):
        self.t = text
        self.n = len(text)
        self.starts = [0] + [m.end() for m in re.finditer("\n", text)]
        self.pos: dict[tuple[str, ...], Pos] = {}
        self.arrays: dict[tuple[str, ...], list[Pos]] = {}  # each [[header]] of an array of tables, in order
        self.duplicate: tuple[tuple[str, ...], Pos, Pos] | None = None

    def lc(self, i: int) -> tuple[int, int]:
        line = bisect.bisect_right(self.starts, i)
        return line, i - self.starts[line - 1] + 1

    def record(self, path: tuple[str, ...], start: int, end: int, content: int | None = None,
               table: bool = False, assigned: bool = True) -> None:
        line, col = self.lc(start)
        end_line, end_col = self.lc(end)
        p = Pos(line, col, end_line, end_col, self.lc(content) if content is not None else None, assigned)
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
                        self.record(path + tuple(parts[:k]), ks, j, table=True, assigned=False)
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

    def scan(self) -> "Scanner":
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
                if array:
                    line, col = self.lc(start)
                    self.arrays.setdefault(current, []).append(Pos(line, col, *self.lc(i), assigned=False))
                self.record(current, start, i, table=True, assigned=False)
            else:
                start = i
                parts, i = self.key(i)
                i = self.ws(self.ws(i) + 1)  # past '='
                for k in range(1, len(parts)):
                    self.record(current + tuple(parts[:k]), start, i, table=True, assigned=False)
                i = self.value(i, current + tuple(parts), start)
            while i < self.n and t[i] != "\n":
                i += 1


class Locator:
    """Makes Locs for paths in one file (or one caller's dict); ``fixed`` is the one Loc of an override."""

    def __init__(self, source: Source | None, positions: Mapping[tuple[str, ...], Pos] | None = None,
                 fixed: Loc | None = None):
        self.source = source
        self.positions = positions or {}
        self.fixed = fixed

    def __call__(self, path: tuple[str, ...]) -> Loc:
        if self.fixed is not None:
            return self.fixed
        if self.source is None:
            return Loc()
        if not self.source.text:
            return Loc(self.source, None)
        p = None
        for k in range(len(path), 0, -1):  # the key, else its section header, else line 1
            p = self.positions.get(tuple(path[:k]))
            if p is not None:
                break
        if p is None:
            return Loc(self.source, Span(1, 1, 1, 1))
        end_col = p.end_col if p.end_line == p.line and p.end_col > p.col else p.col + 1
        content = p.content if p is self.positions.get(tuple(path)) else None
        return Loc(self.source, Span(p.line, p.col, p.line, end_col), content=content)



def scan(text: str) -> Scanner | None:
    """The text's positions, or None where the scanner cannot follow it (positions only improve
    messages: a valid file never fails for want of them)."""
    try:
        return Scanner(text).scan()
    except Exception:  # noqa: BLE001 - best effort, see above
        return None


def positions(text: str) -> dict[tuple[str, ...], Pos]:
    """Every key path's position ({} where the scanner cannot follow the text)."""
    found = scan(text)
    return found.pos if found is not None else {}


@dataclass
class Positions:
    """An animation file's positions, for its own messages (its scene's keys use ``Locator``)."""

    text: str
    keys: dict[tuple[str, ...], Pos] = field(default_factory=dict)
    arrays: dict[tuple[str, ...], list[Pos]] = field(default_factory=dict)

    @classmethod
    def of(cls, text: str) -> "Positions":
        found = scan(text)
        return cls(text, found.pos, found.arrays) if found is not None else cls(text)

    def key_span(self, key: str) -> Span:
        """A top-level key where it is assigned (``key = ...``; the key's own characters), else line 1.
        A ``[key]`` header is not an assignment: messages about such a table point at line 1."""
        p = self.keys.get((key,))
        if p is None or not p.assigned:
            return Span(1, 1, 1, 2)
        return Span(p.line, p.col, p.line, p.col + len(key))

    def header_span(self, key: str, index: int) -> Span:
        """The whole line of the index-th ``[[key]]`` header (0-based), else line 1."""
        found = self.arrays.get((key,), [])
        if index >= len(found):
            return Span(1, 1, 1, 2)
        line = found[index].line
        shown = self.text.split("\n")[line - 1]
        return Span(line, 1, line, len(shown.rstrip()) + 1)
