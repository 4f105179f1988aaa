"""The scalar functions of the DSL, with their host (NumPy) and OpenCL C meanings side by side.

Trigonometry takes degrees, as every angle in clbox does (OpenSCAD's convention); a literal written
with ``rad`` is converted to degrees by the parser.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

_D2R = math.pi / 180.0


@dataclass(frozen=True)
class MathFunc:
    name: str
    arity: tuple[int, int]  # min, max arguments
    host: Callable[..., object]
    c: Callable[..., str]  # C expression from argument C expressions
    doc: str


def _c(template: str) -> Callable[..., str]:
    return lambda *a: template.format(*a)


def _cmax(*a: str) -> str:
    out = a[0]
    for x in a[1:]:
        out = f"fmax({out}, {x})"
    return out


def _cmin(*a: str) -> str:
    out = a[0]
    for x in a[1:]:
        out = f"fmin({out}, {x})"
    return out


def _hmax(*a):
    out = a[0]
    for x in a[1:]:
        out = np.maximum(out, x)
    return out


def _hmin(*a):
    out = a[0]
    for x in a[1:]:
        out = np.minimum(out, x)
    return out


R = "(real)0.017453292519943295"
FUNCS: dict[str, MathFunc] = {f.name: f for f in [
    MathFunc("sin", (1, 1), lambda a: np.sin(a * _D2R), _c("sin(({0})*" + R + ")"), "sine of an angle in degrees"),
    MathFunc("cos", (1, 1), lambda a: np.cos(a * _D2R), _c("cos(({0})*" + R + ")"), "cosine of an angle in degrees"),
    MathFunc("tan", (1, 1), lambda a: np.tan(a * _D2R), _c("tan(({0})*" + R + ")"), "tangent of an angle in degrees"),
    MathFunc("sqrt", (1, 1), np.sqrt, _c("sqrt({0})"), "square root"),
    MathFunc("abs", (1, 1), np.abs, _c("fabs({0})"), "absolute value"),
    MathFunc("exp", (1, 1), np.exp, _c("exp({0})"), "e to the power"),
    MathFunc("log", (1, 1), np.log, _c("log({0})"), "natural logarithm"),
    MathFunc("pow", (2, 2), np.power, _c("pow({0}, {1})"), "a to the power b"),
    MathFunc("min", (2, 16), _hmin, _cmin, "smallest argument"),
    MathFunc("max", (2, 16), _hmax, _cmax, "largest argument"),
    MathFunc("clamp", (3, 3), lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi),
             _c("fmin(fmax({0}, {1}), {2})"), "x limited to [lo, hi]"),
    MathFunc("mix", (3, 3), lambda a, b, t: a * (1 - t) + b * t, _c("mix({0}, {1}, {2})"), "a*(1-t) + b*t"),
]}

CONSTANTS: dict[str, float] = {"pi": math.pi}
COORDS = ("x", "y", "z", "w")
