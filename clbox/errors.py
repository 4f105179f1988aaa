"""The error hierarchy: every user-facing failure is a ClboxError with a readable message.

The CLI turns any ClboxError into its message and a non-zero exit; anything else is a bug and keeps
its traceback. Errors tied to user text render as ``file:line:col: message`` with the line and a caret.
"""
from __future__ import annotations

import difflib
import unicodedata
from collections.abc import Iterable

from .span import Source, Span


class ClboxError(Exception):
    """Base of all errors a user can cause or fix."""

    exit_code = 1


class SourceError(ClboxError):
    """An error located in user text (a DSL expression, a scene or animation file)."""

    def __init__(self, message: str, source: Source | None = None, span: Span | None = None):
        self.message = message
        self.source = source
        self.span = span
        super().__init__(self.render())

    def render(self) -> str:
        if self.source is None or self.span is None:
            prefix = f"{self.source.name}: " if self.source is not None else ""
            return prefix + self.message
        src, span = self.source, self.span
        line, col = src.file_position(span)
        width = span.end_col - span.col if span.end_line == span.line and span.end_col > span.col else 1
        if src.file_text is not None:
            shown = (src.file_text.split("\n") + [""])[line - 1]
        else:
            shown = " " * (src.col_offset if span.line == 1 else 0) + src.line_text(span.line)
        caret = " " * max(col - 1, 0) + "^" + "~" * max(width - 1, 0)
        return f"{src.name}:{line}:{col}: {self.message}\n  {_printable(shown)}\n  {caret}"


def _printable(line: str) -> str:
    """The echoed line, safe for a terminal and one cell per column (as the caret counts): a tab
    becomes a space, any other control character (ESC, CR, NUL, ...) U+FFFD; a CRLF's CR is dropped."""
    line = line[:-1] if line.endswith("\r") else line
    return "".join(" " if c == "\t" else "\ufffd" if unicodedata.category(c) == "Cc" else c for c in line)


class DslError(SourceError, ValueError):
    """Anything wrong with a shape expression: syntax, names, arity, dimension, values."""


class SceneError(SourceError, ValueError):
    """A scene or animation file that cannot be used as written."""


class DeviceError(ClboxError):
    """No usable OpenCL device, or the one asked for does not exist."""


class KernelBuildError(ClboxError):
    """OpenCL refused to build generated code (a clbox bug if the checker accepted the input)."""


class RenderError(ClboxError):
    """A render that could not be carried out or written."""


class FramesFailed(ClboxError):
    """Some frames of a job failed; the others are intact."""

    exit_code = 3


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """' (did you mean X?)' for the closest candidate, or ''."""
    close = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""
