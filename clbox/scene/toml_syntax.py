"""TOML text -> a dict, with a syntax error located at its line and column (tomllib says where in
its own words; a key set twice is pointed at its second occurrence, and tomllib's recursion and
integer-size limits at the bracket or the digits that reached them)."""
from __future__ import annotations

import re
import tomllib

from ..errors import SceneError
from ..span import Source, Span
from .positions import Scanner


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
                dup = Scanner(text).scan().duplicate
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

