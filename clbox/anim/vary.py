"""Exploration axes: ``--vary`` arguments -> the values along one axis of a parameter sheet, and the
validated scene of every cell.

    KEY=START:STOP:COUNT        COUNT values from START to STOP, evenly spaced (both ends included)
    KEY=START:STOP:COUNT:log    evenly spaced in log(|value|): START and STOP of one sign, neither 0
    KEY=a,b,c                   these values (any value the key takes: numbers, strings, shapes, [x, y, z])

KEY is any scene key (``fractal.scale``, ``render.aa``, ``fractal.shape``) or a ``$param`` (``$spin`` or
``spin``, as ``--set`` reads a bare name). A range needs a number key or a $param; a whole-number key
(``fractal.iterations``, ``render.aa``) takes a range's values rounded, and refuses one whose rounded
values repeat. Pure: nothing here renders or writes. Every mistake is a VaryError, a usage error (exit
code 2) that quotes the --vary argument and points at the part that is wrong.
"""
from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import ClboxError, SceneError, SourceError, did_you_mean

__all__ = ["Axis", "VaryError", "VarySpec", "MAX_AXES", "MAX_CELLS", "cell_scenes", "check_params", "grid_indices",
           "parse_vary", "resolve_axes", "value_label"]

MAX_AXES = 2       # columns, then rows
MAX_CELLS = 400    # a sheet of more is slow to render and unreadable; max_cells= / --max-cells raise it
FORMS = ("linear", "log", "list")
_PARAM_REF = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_SHAPE_TEXT_KEYS = (("fractal", "shape"), ("fractal", "min_shape"), ("fractal", "min_scale"))
_OPEN, _CLOSE = "([{", ")]}"


class VaryError(SceneError):
    """A --vary argument that cannot be used: the message, the argument and a caret under the part."""

    exit_code = 2  # a usage error, like click's

    def __init__(self, message: str, spec: str, start: int | None = None, end: int | None = None,
                 option: str = "--vary"):
        self.spec, self.start, self.end, self.option = spec, start, end, option
        super().__init__(message)

    def render(self) -> str:
        shown = "".join(c if c.isprintable() else "\ufffd" for c in self.spec)
        head = f"{self.option} {shown}: {self.message}"
        if self.start is None:
            return head
        end = self.end if self.end is not None and self.end > self.start else self.start + 1
        pad = " " * (len(self.option) + 1 + self.start)
        return f"{head}\n  {self.option} {shown}\n  {pad}^{'~' * (end - self.start - 1)}"


@dataclass(frozen=True)
class _Part:
    text: str    # stripped
    start: int   # where the stripped text starts in the argument
    end: int

    @property
    def span(self) -> tuple[int, int]:
        return self.start, max(self.end, self.start + 1)


@dataclass(frozen=True)
class VarySpec:
    """One --vary argument, read but not yet checked against a scene."""

    spec: str
    key: _Part
    form: str                    # "linear", "log" or "list"
    parts: tuple[_Part, ...]     # a range: START, STOP, COUNT (and the mode); a list: its items
    values: _Part                # everything after '='

    def fail(self, message: str, part: _Part | tuple[int, int] | None = None) -> VaryError:
        if part is None:
            return VaryError(message, self.spec)
        start, end = part.span if isinstance(part, _Part) else part
        return VaryError(message, self.spec, start, end)


@dataclass(frozen=True)
class Axis:
    """One axis of a sheet: the key it varies and the value of each of its cells."""

    spec: str                        # the --vary argument
    key: str                         # as written: "fractal.scale", "spin", "$spin"
    path: tuple[str, str]            # ("fractal", "scale"), ("params", "spin")
    kind: str                        # "float", "int", "bool", "str", "vector", "param"
    form: str                        # "linear", "log" or "list"
    values: tuple[Any, ...]
    labels: tuple[str, ...]          # each value as a cell's label prints it
    source: VarySpec | None = dataclasses.field(default=None, compare=False, repr=False)

    def __len__(self) -> int:
        return len(self.values)

    @property
    def name(self) -> str:
        """The key as labels print it: a $param without its $ (as --set writes it)."""
        return self.key.lstrip("$")

    def label(self, i: int) -> str:
        return f"{self.name}={self.labels[i]}"

    def to_dict(self) -> dict:
        vals = [list(v) if isinstance(v, tuple) else v for v in self.values]
        return {"spec": self.spec, "key": ".".join(self.path) if self.path[0] != "params" else "$" + self.path[1],
                "form": self.form, "values": vals, "labels": list(self.labels)}


# ------------------------------------------------------------------------------------------ syntax

def _strip(text: str, start: int) -> _Part:
    lead = len(text) - len(text.lstrip())
    body = text.strip()
    return _Part(body, start + lead, start + lead + len(body))


def _split_top(text: str, start: int, sep: str) -> list[_Part]:
    """``text`` (at ``start`` in the argument) split at ``sep`` outside brackets and quotes."""
    parts, depth, quote, last = [], 0, "", 0
    for i, c in enumerate(text):
        if quote:
            if c == quote:
                quote = ""
        elif c in "\"'":
            quote = c
        elif c in _OPEN:
            depth += 1
        elif c in _CLOSE:
            depth = max(0, depth - 1)
        elif c == sep and depth == 0:
            parts.append(_strip(text[last:i], start + last))
            last = i + 1
    parts.append(_strip(text[last:], start + last))
    return parts


_USAGE = "write KEY=START:STOP:COUNT, KEY=START:STOP:COUNT:log or KEY=a,b,c (e.g. --vary fractal.scale=-2.5:-1.5:5)"


def parse_vary(spec: str) -> VarySpec:
    """The syntax of one --vary argument (its key is checked by resolve_axes)."""
    eq = spec.find("=")
    if eq < 0:
        raise VaryError(f"no '=': {_USAGE}", spec, len(spec), len(spec) + 1)
    key = _strip(spec[:eq], 0)
    if not key.text:
        raise VaryError(f"no KEY before '=': {_USAGE}", spec, eq, eq + 1)
    values = _strip(spec[eq + 1:], eq + 1)
    vs = VarySpec(spec, key, "list", (), values)
    if not values.text:
        raise vs.fail(f"no values after '=': {_USAGE}", (len(spec), len(spec) + 1))
    colons = _split_top(spec[eq + 1:], eq + 1, ":")
    commas = _split_top(spec[eq + 1:], eq + 1, ",")
    if len(colons) > 1 and len(commas) > 1:
        raise vs.fail("give a list (a,b,c) or a range (START:STOP:COUNT), not both", values)
    if len(colons) == 1:
        for item in commas:
            if not item.text:
                raise vs.fail("an empty value in the list (two commas together, or one at an end)",
                              (item.start - 1 if item.start > eq + 1 else item.start, item.start + 1))
        return dataclasses.replace(vs, parts=tuple(commas))
    if len(colons) == 2:
        raise vs.fail("a range needs a COUNT: START:STOP:COUNT (e.g. 0:90:4), or START:STOP:COUNT:log",
                      (len(spec), len(spec) + 1))
    if len(colons) > 4:
        extra = colons[4]
        raise vs.fail("too many ':' parts: a range is START:STOP:COUNT or START:STOP:COUNT:log",
                      (extra.start - 1, len(spec)))
    form = "linear"
    if len(colons) == 4:
        mode = colons[3]
        if mode.text.lower() == "log":
            form = "log"
        elif mode.text.lower() in ("lin", "linear"):
            form = "linear"
        else:
            raise vs.fail(f"the 4th part of a range is log (or lin), got {mode.text!r}", mode)
    vs = dataclasses.replace(vs, form=form, parts=tuple(colons))
    start = _range_number(vs, colons[0], "START")
    stop = _range_number(vs, colons[1], "STOP")
    _count(vs)
    if form == "log":
        for value, part, name in ((start, colons[0], "START"), (stop, colons[1], "STOP")):
            if value == 0:
                raise vs.fail(f"a log range cannot reach 0: {name} must be nonzero", part)
        if (start < 0) != (stop < 0):
            raise vs.fail("a log range needs START and STOP of the same sign (it never crosses 0)",
                          (colons[0].start, colons[1].end))
    return vs


def _range_number(vs: VarySpec, part: _Part, name: str) -> float:
    if not part.text:
        raise vs.fail(f"{name} is empty: a range is START:STOP:COUNT", (part.start, part.start + 1))
    try:
        value = float(part.text)
    except ValueError:
        raise vs.fail(f"{name} {part.text!r} is not a number", part) from None
    if not math.isfinite(value):
        raise vs.fail(f"{name} must be a finite number, got {part.text!r}", part)
    return value


def _count(vs: VarySpec) -> int:
    part = vs.parts[2]
    if not part.text:
        raise vs.fail("COUNT is empty: a range is START:STOP:COUNT", (part.start, part.start + 1))
    try:
        n = int(part.text)
    except ValueError:
        raise vs.fail(f"COUNT {part.text!r} is not a whole number", part) from None
    if n < 1:
        raise vs.fail(f"COUNT must be at least 1, got {n}", part)
    return n


def _size(vs: VarySpec) -> int:
    return _count(vs) if vs.form != "list" else len(vs.parts)


def _size_part(vs: VarySpec) -> _Part:
    """The part that says how many values an axis has (for a 'too many cells' error)."""
    return vs.parts[2] if vs.form != "list" else vs.values


# ------------------------------------------------------------------------------------------- keys

def _scene_keys() -> dict[str, str]:
    """Every dotted scene key -> its kind (float, int, bool, str, vector)."""
    from ..scene.model import SECTIONS

    out = {}
    for section, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            out[f"{section}.{f.name}"] = _kind_of(hints[f.name])
    return out


def _kind_of(hint) -> str:
    if hint is bool:
        return "bool"
    if hint is int:
        return "int"
    if hint is float:
        return "float"
    if typing.get_origin(hint) is tuple:
        return "vector"
    if float in typing.get_args(hint):  # str | float (fractal.min_scale): a number works
        return "float"
    if hint is str:
        return "str"
    return "vector"


def _target(vs: VarySpec) -> tuple[tuple[str, str], str]:
    """The scene path a key sets and the kind of its values."""
    from ..scene.model import SECTIONS

    key = vs.key.text
    keys = _scene_keys()
    if key.startswith("$") or key.startswith("params."):
        name = key[1:] if key.startswith("$") else key[len("params."):]
        if not name.isidentifier():
            raise vs.fail(f"{key!r} is not a $param name (letters, digits and _, not starting with a digit)", vs.key)
        return ("params", name), "param"
    if "." in key:
        if key in keys:
            section, _, name = key.partition(".")
            return (section, name), keys[key]
        name = key.partition(".")[2]
        elsewhere = [k for k in keys if k.endswith("." + name)]  # the right key in another section
        hint = f" (did you mean {elsewhere[0]}?)" if elsewhere else did_you_mean(key, keys)
        raise vs.fail(f"unknown key {key}{hint}", vs.key)
    if key in SECTIONS:
        raise vs.fail(f"{key} is a section: vary one of its keys, {key}.KEY", vs.key)
    if key == "name":
        raise vs.fail("name is what the scene is called; it changes nothing in the picture", vs.key)
    if not key.isidentifier():
        raise vs.fail(f"unknown key {key!r}: a scene key (fractal.scale) or a $param (spin)"
                      f"{did_you_mean(key, keys)}", vs.key)
    return ("params", key), "param"


_WHAT = {"bool": "true or false", "str": "a string", "vector": "an array of numbers"}
_EXAMPLE = {"bool": "true,false", "str": "a,b,c", "vector": "[1,2,3],[1,2,4]"}


def _values(vs: VarySpec, kind: str) -> tuple[tuple[Any, ...], tuple[str, ...]]:
    key = vs.key.text
    if vs.form == "list":
        vals, labels = [], []
        for item in vs.parts:
            v = _read_value(item.text)
            if kind in ("float", "int", "param"):
                v = _list_number(vs, item, v, kind)
            vals.append(v)
            labels.append(v if isinstance(v, str) else _show(v, item.text))
        return tuple(vals), tuple(labels)
    if kind not in ("float", "int", "param"):
        raise vs.fail(f"{key} is {_WHAT[kind]}: a range needs a number key; list the values instead "
                      f"({key}={_EXAMPLE[kind]})" + (", or vary a $param it uses" if kind == "str" else ""),
                      vs.values)
    start, stop, n = float(vs.parts[0].text), float(vs.parts[1].text), _count(vs)
    floats = _steps(start, stop, n, vs.form == "log")
    if kind == "int":
        ints = [int(round(v)) for v in floats]
        if len(set(ints)) < len(ints):
            shown = ", ".join(map(str, ints[:12])) + (", ..." if len(ints) > 12 else "")
            raise vs.fail(f"{key} is a whole number, and these {n} steps round to repeated values ({shown}): "
                          f"use a smaller COUNT, or list the values ({key}=a,b,c)", vs.parts[2])
        return tuple(ints), tuple(map(str, ints))
    return tuple(floats), tuple(_labels(floats))


def _steps(start: float, stop: float, n: int, log: bool) -> list[float]:
    if n == 1:
        return [start]
    if log:
        sign = -1.0 if start < 0 else 1.0
        a, b = math.log(abs(start)), math.log(abs(stop))
        out = [sign * math.exp(a + (b - a) * k / (n - 1)) for k in range(n)]
    else:
        out = [start + (stop - start) * k / (n - 1) for k in range(n)]
    out = [float(f"{v:.12g}") for v in out]  # 0.1 rather than 0.09999999999999998
    out[0], out[-1] = start, stop  # the ends exactly as written
    return out


def value_label(v: float, digits: int = 4) -> str:
    """A number as a label prints it: ``digits`` significant digits, no trailing zeros, no '-0'."""
    text = f"{v:.{digits}g}"
    if "e" in text:
        mant, _, exp = text.partition("e")
        text = f"{mant}e{int(exp)}"
    return "0" if text in ("-0", "0") else text


def _labels(values: Sequence[float]) -> list[str]:
    """The shortest labels (at least 3 significant digits, enough for the integer part) that tell
    the values apart."""
    big = max((abs(v) for v in values), default=0.0)
    digits = max(3, len(str(int(big))) if big < 1e15 else 3)
    for d in range(digits, 13):
        labels = [value_label(v, d) for v in values]
        if len(set(labels)) == len(set(values)):
            return labels
    return [repr(v) for v in values]


def _read_value(text: str) -> Any:
    """A list item as --set reads a value: TOML (2.5, true, "text", [1, 2, 3]), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _show(v: Any, text: str) -> str:
    """A listed value's label: as written (1.913828 stays 1.913828), a boolean as TOML spells it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return text


def _list_number(vs: VarySpec, item: _Part, v: Any, kind: str) -> float | int:
    key = vs.key.text
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise vs.fail(f"{item.text!r} is not a number ({key} takes numbers)", item)
    if isinstance(v, float) and not math.isfinite(v):
        raise vs.fail(f"{item.text!r}: {key} takes finite numbers", item)
    if kind == "int":
        if isinstance(v, float) and not v.is_integer():
            raise vs.fail(f"{key} is a whole number, got {item.text}", item)
        return int(v)
    return float(v)


# ------------------------------------------------------------------------------------------ axes

def resolve_axes(specs: Sequence[str | VarySpec] | str, *, max_cells: int = MAX_CELLS) -> list[Axis]:
    """The axes of a sheet from its --vary arguments: syntax, keys, values and size, in that order,
    each error pointing into its argument. Keys are checked against the scene model; a $param's use
    by a scene is checked by check_params, once the scene is known."""
    specs = [specs] if isinstance(specs, str) else list(specs)
    if not specs:
        raise ClboxError("nothing to vary: give one or two --vary KEY=START:STOP:COUNT (or KEY=a,b,c)")
    parsed = [s if isinstance(s, VarySpec) else parse_vary(s) for s in specs]
    if len(parsed) > MAX_AXES:
        third = parsed[MAX_AXES]
        raise third.fail(f"at most {MAX_AXES} --vary axes (the first makes the columns, the second the rows); "
                         f"this is axis {MAX_AXES + 1}", (0, len(third.spec)))
    total = 1
    for vs in parsed:
        total *= _size(vs)
        if total > max_cells:
            sizes = " x ".join(str(_size(p)) for p in parsed[:parsed.index(vs) + 1])
            raise vs.fail(f"{sizes} = {total} cells, more than {max_cells}: use a smaller COUNT"
                          f" (or raise the limit: --max-cells)", _size_part(vs))
    axes: list[Axis] = []
    for vs in parsed:
        path, kind = _target(vs)
        for other in axes:
            if other.path == path:
                raise vs.fail(f"{vs.key.text} is already varied by --vary {other.spec}", vs.key)
        values, labels = _values(vs, kind)
        axes.append(Axis(vs.spec, vs.key.text, path, kind, vs.form, values, labels, vs))
    return axes


def first_values(axes: Sequence[Axis]) -> list[str]:
    """--set strings giving every varied $param its first value: a scene whose shape uses $spin only
    through the --vary loads with it bound."""
    return [f"params.{a.path[1]}={a.values[0]!r}" for a in axes if a.path[0] == "params"]


def _used_params(texts: Sequence[Any]) -> set[str]:
    out: set[str] = set()
    for t in texts:
        if isinstance(t, str):
            out |= set(_PARAM_REF.findall(t))
    return out


def check_params(axes: Sequence[Axis], base) -> None:
    """A varied $param must be used ($name) by the scene's fractal.shape, min_shape or min_scale, or
    by a value another axis gives them: else varying it would change nothing."""
    texts = [getattr(base.fractal, k) for _, k in _SHAPE_TEXT_KEYS]
    for a in axes:
        if a.path in _SHAPE_TEXT_KEYS:
            texts += list(a.values)
    used = _used_params(texts)
    for a in axes:
        if a.path[0] != "params" or a.path[1] in used:
            continue
        vs = a.source
        name = a.path[1]
        uses = f" (it uses {', '.join('$' + u for u in sorted(used))})" if used else ""
        numeric = [k for k, kind in _scene_keys().items() if kind in ("float", "int")]
        same = [k for k in numeric if k.endswith("." + name)]  # "scale" for fractal.scale
        hint = f" (did you mean {same[0]}?)" if same else did_you_mean(name, [*used, *numeric])
        if not used and not hint:
            hint = f"; use it in a shape, e.g. --set 'fractal.shape=rotate(cube(2.528), y=${name})'"
        message = (f"${name} is not used by the scene's fractal.shape, min_shape or min_scale{uses}, so varying it "
                   f"changes nothing{hint}")
        raise vs.fail(message, vs.key) if vs is not None else VaryError(message, a.spec)


def grid_indices(axes: Sequence[Axis]) -> list[tuple[int, ...]]:
    """Every cell's indices along the axes, row by row (the first axis runs along a row)."""
    if len(axes) == 1:
        return [(i,) for i in range(len(axes[0]))]
    return [(c, r) for r in range(len(axes[1])) for c in range(len(axes[0]))]


def _apply(data: dict, axis: Axis, i: int) -> None:
    section, name = axis.path
    v = axis.values[i]
    if section == "params":
        data.setdefault("params", {})[name] = float(v)
    else:
        data[section][name] = list(v) if isinstance(v, tuple) else v


def _build(base, picks: Sequence[tuple[Axis, int]]):
    from ..scene.loader import scene_from_dict

    data = base.to_dict()
    for axis, i in picks:
        _apply(data, axis, i)
    return scene_from_dict(data)


def _blame(axis: Axis, i: int, err: ClboxError, others: str = "") -> VaryError:
    """The error of a cell's scene, pointed at the value of ``axis`` that made it."""
    why = err.message if isinstance(err, SourceError) else str(err)
    dotted = ".".join(axis.path)
    if why.startswith(f"{dotted}: "):  # the loader's "fractal.shape: unknown shape ...": the label says it
        why = why[len(dotted) + 2:]
    vs = axis.source
    if vs is None:
        return VaryError(f"{axis.label(i)}{others}: {why}", axis.spec)
    if vs.form == "list":
        part = vs.parts[i]
        span = part.span
        v = axis.values[i]
        if (isinstance(err, SourceError) and err.span is not None and err.source is not None and isinstance(v, str)
                and err.source.text == v and err.span.line == 1 and err.span.end_line == 1):
            skip = 1 if part.text[:1] in "\"'" else 0  # a TOML-quoted string: its characters start after the quote
            at = part.start + skip - 1
            span = (at + err.span.col, at + max(err.span.end_col, err.span.col + 1))
        return vs.fail(f"{axis.label(i)}{others}: {why}", span)
    part = vs.parts[0] if i == 0 else vs.parts[1] if i == len(axis) - 1 else vs.values
    return vs.fail(f"{axis.label(i)}{others}: {why}", part)


def cell_scenes(base, axes: Sequence[Axis]) -> list:
    """The validated scene of every cell (grid_indices' order). A value that makes an invalid scene is
    reported at that value in its --vary; with two axes, each value is tried alone first, so a
    pair that fails only together names both."""
    alone: list[list] = [[], []]
    for k, axis in enumerate(axes):
        for i in range(len(axis)):
            try:
                alone[k].append(_build(base, [(axis, i)]))
            except ClboxError as err:
                raise _blame(axis, i, err) from None
    if len(axes) == 1:
        return alone[0]
    out = []
    for idx in grid_indices(axes):
        try:
            out.append(_build(base, list(zip(axes, idx))))
        except ClboxError as err:
            raise _blame(axes[1], idx[1], err, f" with {axes[0].label(idx[0])}") from None
    return out
