"""The studio's controls, generated from the scene model: one per declared key, one per $param.

Nothing here names a key: a field added to ``clbox.scene.model`` (with its type, range and choices)
gets its control in the page with no studio code, in its section of docs/scenes.md. A control's change
is sent back as the ``--set KEY=VALUE`` the CLI takes, and checked by the scene loader.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

from ..scene import model
from ..scene.schema import SHAPE_KEYS, kind_of

# Which sections a scene of each dimension reads (the others are ignored or refused there).
SECTIONS_FOR_DIM = {
    2: ("fractal", "view", "render", "shading2d"),
    3: ("fractal", "camera", "render", "shading", "output"),
    4: ("fractal", "slice", "camera", "render", "shading", "output"),
}
# Keys a 2D scene does not use (it has no camera, lens, ray march or distance estimate).
_NOT_2D = {"render.precision", "render.max_steps", "render.detail", "render.fudge", "render.step", "render.de",
           "render.max_distance", "render.shutter", "render.shutter_offset", "render.time_samples", "render.noise",
           "render.min_samples", "render.max_samples", "render.denoise", "fractal.formula_de"}
# A lower bound this small means "strictly positive": such a value spans decades (detail, bailout).
_POSITIVE = 1e-9


def _number_control(meta, kind: str, value) -> dict[str, Any]:
    lo, hi = meta.get("min"), meta.get("max")
    out: dict[str, Any] = {"type": kind}
    if lo is not None:
        out["min"] = lo
    if hi is not None:
        out["max"] = hi
    positive = lo is not None and 0 < lo <= _POSITIVE
    if kind == "float" and positive:
        out["log"] = True  # a multiplicative slider: detail 1e-5..1e-2 is one gesture
    # a slider's range: the declared one, else around the value (the page re-centres it after a change)
    v = float(value) if isinstance(value, (int, float)) and math.isfinite(value) else 0.0
    if out.get("log"):
        out["slider"] = [max(v / 10.0, lo) if v > 0 else 1e-6, (v * 10.0) if v > 0 else 1.0]
    elif lo is not None and hi is not None and hi - lo <= 100 * max(1.0, abs(v)):
        out["slider"] = [lo, hi]
    elif lo is not None and hi is not None:  # a wide declared range (iterations 1..100000): around the value
        out["slider"] = [lo, min(hi, max(4 * v, lo + 10))]
    else:
        span = max(abs(v), 1.0 if kind == "int" else 0.1)
        low = lo if lo is not None else v - span
        out["slider"] = [low, hi if hi is not None else max(v + span, low + span)]
    return out


def field_control(section: str, f: dataclasses.Field, value, hint=None) -> dict[str, Any]:
    """The control of one model field, as the page builds it (JSON); ``hint``: the field's type where
    ``f.type`` is a string annotation of a class other than the model's section."""
    key = f"{section}.{f.name}"
    kind = kind_of(hint if hint is not None else f.type if not isinstance(f.type, str) else _hint(section, f.name))
    meta = f.metadata
    c: dict[str, Any] = {"key": key, "section": section, "name": f.name}
    if (section, f.name) in SHAPE_KEYS:
        c["type"] = "shape"
    elif "choices" in meta:
        c.update(type="choice", choices=list(meta["choices"]))
    elif kind[0] == "bool":
        c["type"] = "bool"
    elif kind[0] in ("int", "float"):
        c.update(_number_control(meta, kind[0], value))
    elif kind[0] == "vector":
        n = meta.get("len")
        if not isinstance(n, int):
            n = len(value) if isinstance(value, (list, tuple)) else None
        c.update(type="vector", len=n, optional=bool(meta.get("optional")))
        if meta.get("min") is not None:
            c["min"] = meta["min"]
    else:  # str, or a str that may be a number (min_scale): text, checked by the loader
        c["type"] = "text"
    c["value"] = list(value) if isinstance(value, tuple) else value
    return c


def _hint(section: str, name: str):
    return _hints(section)[name]


@functools.cache
def _hints(section: str) -> dict[str, Any]:
    """A model section's resolved type hints (its annotations are strings): once per section."""
    import typing

    return typing.get_type_hints(model.SECTIONS[section])


def controls(scene: model.Scene) -> list[dict[str, Any]]:
    """Every control for this scene, section by section as docs/scenes.md orders them, then its $params."""
    dim = scene.fractal.dim
    out: list[dict[str, Any]] = []
    for section in SECTIONS_FOR_DIM[dim]:
        cls = model.SECTIONS[section]
        obj = getattr(scene, section)
        for f in dataclasses.fields(cls):
            key = f"{section}.{f.name}"
            if key == "fractal.dim" or (dim == 2 and key in _NOT_2D):
                continue  # the dimension decides the program's kind: not a live control
            out.append(field_control(section, f, getattr(obj, f.name)))
    for name, value in sorted(scene.params.items()):
        c: dict[str, Any] = {"key": f"${name}", "set_key": name, "section": "params", "name": f"${name}"}
        c.update(_number_control({}, "float", value))
        c["value"] = value
        out.append(c)
    return out


def toml_value(value) -> str:
    """A control's value as the TOML text of ``--set KEY=VALUE`` (exact floats, quoted strings)."""
    import json

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return json.dumps(str(value))
