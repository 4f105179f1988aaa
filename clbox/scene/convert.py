"""One raw TOML value -> the value its field holds, or the message that says why not.

Numbers (finite, integral where the field is an int, inside ``min``/``max``), booleans, strings
(``choices``; ``number_ok`` also takes a number), vectors (``len``: a count or ``"dim"``, where the
model's 3D default stands for any dimension) and unions, from a field's kind (``schema.kind_of``).
Every message names the dotted key and is raised at the value's ``Loc``.
"""
from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping
from typing import Any

from .model import show_value, value_error, vector_for_dim
from .positions import Loc
from .schema import Field, close

try:
    from numpy import bool_ as np_bool
except ImportError:  # pragma: no cover
    np_bool = bool  # type: ignore[assignment,misc]  # no NumPy: only Python's bool exists


def describe(v: Any) -> str:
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


def is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np_bool))


def _number(v: Any, key: str, loc: Loc, meta: Mapping, integer: bool = False) -> float | int:
    what = "an integer" if integer else "a number"
    if not is_number(v):
        raise loc.error(f"{key} must be {what}, got {describe(v)}")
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


def _check_range(v: float | int, key: str, loc: Loc, meta: Mapping) -> None:
    """The field's declared rules (the model's one wording of them), at the value's position."""
    message = value_error(key, v, meta)
    if message:
        raise loc.error(message)


def convert(kind: tuple, v: Any, key: str, loc: Loc, meta: Mapping, dim: int | None, default: Any = None) -> Any:
    k = kind[0]
    if k == "union":
        members = kind[1:]
        if meta.get("number_ok") and not any(m[0] in ("float", "int") for m in members):
            members = (*members, ("float",))
        for m in members:
            if _accepts(m, v):
                return convert(m, v, key, loc, meta, dim)
        names = " or ".join(_kind_name(m) if m[0] != "str" or not meta.get("words") else
                            " or ".join(json.dumps(w) for w in meta["words"]) for m in members)
        raise loc.error(f"{key} must be {names}, got {describe(v)}")
    if k == "float":
        return _number(v, key, loc, meta)
    if k == "int":
        return _number(v, key, loc, meta, integer=True)
    if k == "bool":
        if not isinstance(v, bool):
            raise loc.error(f"{key} must be true or false, got {describe(v)}")
        return v
    if k == "str":
        if meta.get("number_ok") and is_number(v):
            return _number(v, key, loc, {})
        if not isinstance(v, str):
            raise loc.error(f"{key} must be a string, got {describe(v)}")
        if meta.get("words") is not None:  # a number field's words (render.fudge = "auto")
            _check_range(v, key, loc, meta)  # type: ignore[arg-type]
            return v
        choices = meta.get("choices")
        if choices is not None and v not in choices:
            near = close(v, choices)
            hint = f" (did you mean {json.dumps(near)}?)" if near else ""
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
            raise loc.error(f"{key} must be {want}{note}, got {describe(v)}")
        if meta.get("optional") and len(v) == 0:
            return ()  # unset
        if n is not None and len(v) != n:
            if note and isinstance(default, tuple) and _same_vector(v, default):
                return vector_for_dim(default, n)  # the model's (3D) default, written back out by to_dict()
            raise loc.error(f"{key} must be {want}{note}, got {len(v)} value{'s' if len(v) != 1 else ''}")
        out = []
        for i, x in enumerate(v):
            out.append(_number(x, f"{key}[{i}]", loc, {kk: vv for kk, vv in meta.items() if kk in ("min", "max")}))
        return tuple(out)
    return v


def _same_vector(v, default: tuple) -> bool:
    # == rather than float(): no overflow on huge integers
    return len(v) == len(default) and all(is_number(x) and x == d for x, d in zip(v, default))


def _accepts(kind: tuple, v: Any) -> bool:
    k = kind[0]
    return ((k == "float" and is_number(v)) or (k == "int" and is_number(v) and float(v).is_integer())
            or (k == "bool" and isinstance(v, bool)) or (k == "str" and isinstance(v, str))
            or (k == "vector" and isinstance(v, (list, tuple))))


def _kind_name(kind: tuple) -> str:
    return {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
            "vector": "an array of numbers"}.get(kind[0], "a value")


def equals_default(v: Any, default: Any) -> bool:
    if isinstance(default, tuple):
        return isinstance(v, (list, tuple)) and _same_vector(list(v), default)
    if isinstance(default, bool) or isinstance(v, bool):
        return v is default
    if is_number(default) and is_number(v):
        return v == default  # exact, and no float() overflow of a huge integer
    return v == default


def default_for_dim(f: Field, dim: int) -> Any:
    if f.meta.get("len") == "dim" and isinstance(f.default, tuple):
        return vector_for_dim(f.default, dim)
    return f.default

