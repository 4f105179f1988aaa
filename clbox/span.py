"""Source positions, so every user error can point at the text that caused it."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Span:
    """A 1-based line/column range inside one source text."""

    line: int
    col: int
    end_line: int
    end_col: int

    def to(self, other: "Span") -> "Span":
        """The span covering self through other."""
        return Span(self.line, self.col, other.end_line, other.end_col)


@dataclass(frozen=True)
class Source:
    """A piece of user text and the name to report it under (a file path or '<expr>')."""

    text: str
    name: str = "<expr>"
    line_offset: int = 0  # lines before this text in its file (a DSL string inside a TOML file)
    col_offset: int = 0  # columns before the text on its first line
    file_text: str | None = None  # the enclosing file, to quote its real line in messages

    def line_text(self, line: int) -> str:
        lines = self.text.split("\n")  # lark counts lines by \n only; so must we
        if 1 <= line <= len(lines):
            return lines[line - 1]
        return ""

    def file_position(self, span: Span) -> tuple[int, int]:
        """Line and column of span's start in the enclosing file."""
        col = span.col + (self.col_offset if span.line == 1 else 0)
        return span.line + self.line_offset, col
