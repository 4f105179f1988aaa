"""Keyframe tracks and the interpolations between their keys.

Pure Python + numpy, no rendering. A :class:`Track` holds ``(frame, value)`` keys and answers
``value(frame)``; how it fills the gaps is an :class:`Interpolation`, named by a short spec string
(``"linear"``, ``"monotone"``, ``"cubic-bezier(0.25, 0.1, 0.25, 1)"``, ``"ease-in-out-sine"`` ...)
that :func:`parse_interpolation` turns into an object.

Evaluation is plain Python arithmetic on floats (per component), not numpy: a track is evaluated
one frame at a time for many parameters, and per-call numpy overhead would dominate.
"""
from __future__ import annotations

import bisect
import math
import re
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from clbox.errors import ClboxError, did_you_mean

__all__ = [
    "DEFAULT_SHAPE_INTERPOLATION",
    "EXTEND_MODES",
    "INTERPOLATION_NAMES",
    "CatmullRom",
    "CubicBezier",
    "Easing",
    "Interpolation",
    "LogLinear",
    "Monotone",
    "Track",
    "parse_interpolation",
]

#: Shape parameters default to monotone: smooth, yet never overshoots a key (an overshoot can push a
#: fold limit or scale past a value where the fractal falls apart).
DEFAULT_SHAPE_INTERPOLATION = "monotone"

#: What a track does outside its first..last key frames.
EXTEND_MODES = ("hold", "loop", "ping-pong")

Values = tuple  # one key's value as a tuple of floats (length 1 for scalar tracks)


# --------------------------------------------------------------------------------------------------
# Interpolations


class Interpolation:
    """How a track fills the gap between keys.

    ``prepare`` sees all keys at once (spline tangents need the neighbours) and returns a function
    ``segment(i, u)`` giving the value on segment ``i`` (between keys ``i`` and ``i+1``) at local
    parameter ``u`` in [0, 1). Instances compare equal by their canonical ``spec`` string.
    """

    spec: str = "?"

    def validate(self, xs: Sequence[float], ys: Sequence[Values]) -> None:
        """Reject keys this interpolation cannot use (called even for a one-key track)."""

    def prepare(
        self, xs: Sequence[float], ys: Sequence[Values], periodic: bool = False
    ) -> Callable[[int, float], Values]:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"parse_interpolation({self.spec!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Interpolation) and type(other) is type(self) and other.spec == self.spec

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.spec))


class Easing(Interpolation):
    """Per-segment easing: ``value = a + (b - a) * ease(u)`` between consecutive keys a and b.

    Eased tracks stop (or start) at every key by design: each segment is its own little tween.
    """

    def __init__(self, spec: str, ease: Callable[[float], float]):
        self.spec = spec
        self._ease = ease

    def ease(self, u: float) -> float:
        """The easing curve itself, u in [0, 1] -> progress (0 at 0, 1 at 1)."""
        if u <= 0.0:
            return 0.0
        if u >= 1.0:
            return 1.0
        return self._ease(u)

    def prepare(self, xs, ys, periodic=False):
        ease = self.ease

        def segment(i: int, u: float) -> Values:
            a, b = ys[i], ys[i + 1]
            e = ease(u)
            return tuple(p + (q - p) * e for p, q in zip(a, b))

        return segment


class CubicBezier(Easing):
    """CSS ``cubic-bezier(x1, y1, x2, y2)``: the curve from (0,0) to (1,1) with those two handles.

    x1 and x2 must lie in [0, 1] so that x(s) is monotone and every t has one answer; x(s) = t is
    solved by Newton's method, falling back to bisection, to 1e-7 in x.
    """

    TOLERANCE = 1e-7

    def __init__(self, x1: float, y1: float, x2: float, y2: float, spec: str | None = None):
        for label, v in (("x1", x1), ("y1", y1), ("x2", x2), ("y2", y2)):
            if not math.isfinite(v):
                raise ClboxError(f"cubic-bezier {label} must be a finite number, got {v}")
        for label, v in (("x1", x1), ("x2", x2)):
            if not 0.0 <= v <= 1.0:
                raise ClboxError(f"cubic-bezier {label} must be in [0, 1], got {v:g}")
        self.x1, self.y1, self.x2, self.y2 = float(x1), float(y1), float(x2), float(y2)
        # Power-basis coefficients: B(s) = ((a s + b) s + c) s for each coordinate.
        self._cx = 3.0 * self.x1
        self._bx = 3.0 * (self.x2 - self.x1) - self._cx
        self._ax = 1.0 - self._cx - self._bx
        self._cy = 3.0 * self.y1
        self._by = 3.0 * (self.y2 - self.y1) - self._cy
        self._ay = 1.0 - self._cy - self._by
        super().__init__(spec or f"cubic-bezier({x1:g}, {y1:g}, {x2:g}, {y2:g})", self._value)

    def _x(self, s: float) -> float:
        return ((self._ax * s + self._bx) * s + self._cx) * s

    def _dx(self, s: float) -> float:
        return (3.0 * self._ax * s + 2.0 * self._bx) * s + self._cx

    def _y(self, s: float) -> float:
        return ((self._ay * s + self._by) * s + self._cy) * s

    def parameter(self, t: float) -> float:
        """The curve parameter s with x(s) = t (to 1e-7); exposed for tests."""
        if t <= 0.0:
            return 0.0
        if t >= 1.0:
            return 1.0
        tol = self.TOLERANCE
        s = t
        for _ in range(8):
            err = self._x(s) - t
            if abs(err) < tol:
                return s
            d = self._dx(s)
            if abs(d) < 1e-6:
                break
            s -= err / d
            if not 0.0 <= s <= 1.0:
                break
        lo, hi = 0.0, 1.0
        s = t
        for _ in range(100):
            x = self._x(s)
            if abs(x - t) < tol:
                return s
            if x < t:
                lo = s
            else:
                hi = s
            s = 0.5 * (lo + hi)
        return s

    def _value(self, t: float) -> float:
        return self._y(self.parameter(t))


class _Hermite(Interpolation):
    """Piecewise cubic Hermite: each key gets a tangent (value per frame) from its neighbours."""

    def tangents(self, xs: Sequence[float], d: list[list[float]], h: list[float], periodic: bool) -> list[list[float]]:
        """Per-key tangents, given segment slopes ``d[i][c]`` and lengths ``h[i]``."""
        raise NotImplementedError

    def prepare(self, xs, ys, periodic=False):
        n = len(xs)
        dim = len(ys[0])
        h = [xs[i + 1] - xs[i] for i in range(n - 1)]
        d = [[(ys[i + 1][c] - ys[i][c]) / h[i] for c in range(dim)] for i in range(n - 1)]
        m = self.tangents(xs, d, h, periodic and n >= 3)
        # Per segment: (y0, y1 - y0, h*m0, h*m1) per component, so evaluation is one basis + a dot.
        # Written as y0 + h01*(y1 - y0) + ... (h00 + h01 = 1) so that a flat segment with zero
        # tangents returns y0 bit-exactly instead of h00*y0 + h01*y0 with rounding.
        coef = [
            tuple((ys[i][c], ys[i + 1][c] - ys[i][c], h[i] * m[i][c], h[i] * m[i + 1][c]) for c in range(dim))
            for i in range(n - 1)
        ]

        def segment(i: int, u: float) -> Values:
            u2 = u * u
            u3 = u2 * u
            h10 = u3 - 2.0 * u2 + u
            h01 = -2.0 * u3 + 3.0 * u2
            h11 = u3 - u2
            return tuple(y0 + h01 * dy + h10 * t0 + h11 * t1 for y0, dy, t0, t1 in coef[i])

        return segment


class CatmullRom(_Hermite):
    """Cardinal (Catmull-Rom) spline on a non-uniform frame grid.

    Tangent at key k: ``(1 - tension) * (y[k+1] - y[k-1]) / (x[k+1] - x[k-1])`` (value per frame),
    so unevenly spaced keys do not make the curve speed up or loop. At the ends the end key is
    duplicated one segment-length beyond the end (tangent = half the end segment's slope): on a
    uniform grid this is exactly the classic Catmull-Rom with P[-1] = P[0]. With a looping track whose
    last key equals the first, the ends take their neighbours across the loop instead, so the loop
    point is smooth too. tension 0 is standard Catmull-Rom; tension 1 gives zero tangents.
    """

    def __init__(self, tension: float = 0.0):
        if not (math.isfinite(tension) and 0.0 <= tension <= 1.0):
            raise ClboxError(f"catmull-rom tension must be in [0, 1], got {tension:g}")
        self.tension = float(tension)
        self.spec = "catmull-rom" if self.tension == 0.0 else f"catmull-rom({self.tension:g})"

    def tangents(self, xs, d, h, periodic):
        n = len(xs)
        dim = len(d[0]) if d else 0
        k = 1.0 - self.tension
        m = [[0.0] * dim for _ in range(n)]
        if n < 2:
            return m
        for i in range(1, n - 1):
            w0, w1 = h[i - 1], h[i]
            m[i] = [k * (d[i - 1][c] * w0 + d[i][c] * w1) / (w0 + w1) for c in range(dim)]
        if periodic:
            w0, w1 = h[-1], h[0]
            end = [k * (d[-1][c] * w0 + d[0][c] * w1) / (w0 + w1) for c in range(dim)]
            m[0] = end
            m[-1] = list(end)
        else:
            m[0] = [0.5 * k * d[0][c] for c in range(dim)]
            m[-1] = [0.5 * k * d[-1][c] for c in range(dim)]
        return m


class Monotone(_Hermite):
    """Monotone piecewise cubic (Fritsch-Carlson / PCHIP, as scipy's PchipInterpolator).

    Interior tangents are the weighted harmonic mean of the neighbouring slopes, or 0 where the
    slope changes sign or either side is flat; that keeps each segment monotone and inside its two
    keys (no overshoot) and holds perfectly flat between equal keys. Ends use PCHIP's shape-
    preserving three-point formula (two keys: a straight line).
    """

    spec = "monotone"

    @staticmethod
    def _interior(d0: float, d1: float, h0: float, h1: float) -> float:
        if d0 == 0.0 or d1 == 0.0 or (d0 > 0.0) != (d1 > 0.0):
            return 0.0
        w1 = 2.0 * h1 + h0
        w2 = h1 + 2.0 * h0
        return (w1 + w2) / (w1 / d0 + w2 / d1)

    @staticmethod
    def _end(d0: float, d1: float, h0: float, h1: float) -> float:
        m = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
        if m == 0.0 or d0 == 0.0 or (m > 0.0) != (d0 > 0.0):
            return 0.0
        if (d0 > 0.0) != (d1 > 0.0) and abs(m) > 3.0 * abs(d0):
            return 3.0 * d0
        return m

    def tangents(self, xs, d, h, periodic):
        n = len(xs)
        dim = len(d[0]) if d else 0
        m = [[0.0] * dim for _ in range(n)]
        if n < 2:
            return m
        if n == 2:
            return [list(d[0]), list(d[0])]
        for i in range(1, n - 1):
            m[i] = [self._interior(d[i - 1][c], d[i][c], h[i - 1], h[i]) for c in range(dim)]
        if periodic:
            end = [self._interior(d[-1][c], d[0][c], h[-1], h[0]) for c in range(dim)]
            m[0] = end
            m[-1] = list(end)
        else:
            m[0] = [self._end(d[0][c], d[1][c], h[0], h[1]) for c in range(dim)]
            m[-1] = [self._end(d[-1][c], d[-2][c], h[-1], h[-2]) for c in range(dim)]
        return m


class LogLinear(Interpolation):
    """Piecewise linear in log(value): constant *ratio* per frame, the natural motion for zoom/scale.

    A zoom from 1 to 1000 then spends equal time on each factor of ten instead of rushing through
    the small scales. Every key must be positive.
    """

    spec = "log"

    def validate(self, xs, ys):
        for x, y in zip(xs, ys):
            for v in y:
                if not v > 0.0:
                    raise ClboxError(f"log interpolation needs positive keys, got {v:g} at frame {x:g}")

    def prepare(self, xs, ys, periodic=False):
        self.validate(xs, ys)
        logs = [tuple(math.log(v) for v in y) for y in ys]

        def segment(i: int, u: float) -> Values:
            a, b = logs[i], logs[i + 1]
            return tuple(math.exp(p + (q - p) * u) for p, q in zip(a, b))

        return segment


# --------------------------------------------------------------------------------------------------
# The named easings


def _poly_in(n: int) -> Callable[[float], float]:
    return lambda u: u**n


def _poly_out(n: int) -> Callable[[float], float]:
    return lambda u: 1.0 - (1.0 - u) ** n


def _poly_in_out(n: int) -> Callable[[float], float]:
    k = 2.0 ** (n - 1)
    return lambda u: k * u**n if u < 0.5 else 1.0 - (2.0 - 2.0 * u) ** n / 2.0


_C1 = 1.70158  # easings.net "back" overshoot constants
_C2 = _C1 * 1.525
_C3 = _C1 + 1.0
_C4 = 2.0 * math.pi / 3.0
_C5 = 2.0 * math.pi / 4.5


def _bounce_out(u: float) -> float:
    n1, d1 = 7.5625, 2.75
    if u < 1.0 / d1:
        return n1 * u * u
    if u < 2.0 / d1:
        u -= 1.5 / d1
        return n1 * u * u + 0.75
    if u < 2.5 / d1:
        u -= 2.25 / d1
        return n1 * u * u + 0.9375
    u -= 2.625 / d1
    return n1 * u * u + 0.984375


# easings.net formulas (https://easings.net); ends are clamped to exactly 0 and 1 by Easing.ease.
_EASINGS: dict[str, Callable[[float], float]] = {
    "ease-in-sine": lambda u: 1.0 - math.cos(u * math.pi / 2.0),
    "ease-out-sine": lambda u: math.sin(u * math.pi / 2.0),
    "ease-in-out-sine": lambda u: -(math.cos(math.pi * u) - 1.0) / 2.0,
    "ease-in-expo": lambda u: 2.0 ** (10.0 * u - 10.0),
    "ease-out-expo": lambda u: 1.0 - 2.0 ** (-10.0 * u),
    "ease-in-out-expo": lambda u: (2.0 ** (20.0 * u - 10.0) / 2.0 if u < 0.5
                                   else (2.0 - 2.0 ** (-20.0 * u + 10.0)) / 2.0),
    "ease-in-circ": lambda u: 1.0 - math.sqrt(1.0 - u * u),
    "ease-out-circ": lambda u: math.sqrt(1.0 - (u - 1.0) ** 2),
    "ease-in-out-circ": lambda u: (1.0 - math.sqrt(1.0 - (2.0 * u) ** 2)) / 2.0
    if u < 0.5
    else (math.sqrt(1.0 - (2.0 - 2.0 * u) ** 2) + 1.0) / 2.0,
    "ease-in-back": lambda u: _C3 * u**3 - _C1 * u**2,
    "ease-out-back": lambda u: 1.0 + _C3 * (u - 1.0) ** 3 + _C1 * (u - 1.0) ** 2,
    "ease-in-out-back": lambda u: ((2.0 * u) ** 2 * ((_C2 + 1.0) * 2.0 * u - _C2)) / 2.0
    if u < 0.5
    else ((2.0 * u - 2.0) ** 2 * ((_C2 + 1.0) * (2.0 * u - 2.0) + _C2) + 2.0) / 2.0,
    "ease-in-elastic": lambda u: -(2.0 ** (10.0 * u - 10.0)) * math.sin((10.0 * u - 10.75) * _C4),
    "ease-out-elastic": lambda u: 2.0 ** (-10.0 * u) * math.sin((10.0 * u - 0.75) * _C4) + 1.0,
    "ease-in-out-elastic": lambda u: -(2.0 ** (20.0 * u - 10.0) * math.sin((20.0 * u - 11.125) * _C5)) / 2.0
    if u < 0.5
    else (2.0 ** (-20.0 * u + 10.0) * math.sin((20.0 * u - 11.125) * _C5)) / 2.0 + 1.0,
    "ease-in-bounce": lambda u: 1.0 - _bounce_out(1.0 - u),
    "ease-out-bounce": _bounce_out,
    "ease-in-out-bounce": lambda u: (1.0 - _bounce_out(1.0 - 2.0 * u)) / 2.0
    if u < 0.5
    else (1.0 + _bounce_out(2.0 * u - 1.0)) / 2.0,
}
for _n, _name in ((2, "quad"), (3, "cubic"), (4, "quart"), (5, "quint")):
    _EASINGS[f"ease-in-{_name}"] = _poly_in(_n)
    _EASINGS[f"ease-out-{_name}"] = _poly_out(_n)
    _EASINGS[f"ease-in-out-{_name}"] = _poly_in_out(_n)

_CSS_BEZIERS = {
    "ease": (0.25, 0.1, 0.25, 1.0),
    "ease-in": (0.42, 0.0, 1.0, 1.0),
    "ease-out": (0.0, 0.0, 0.58, 1.0),
    "ease-in-out": (0.42, 0.0, 0.58, 1.0),
}


def _simple(name: str) -> Interpolation:
    if name == "step":
        return Easing("step", lambda u: 0.0)
    if name == "linear":
        return Easing("linear", lambda u: u)
    if name == "smoothstep":
        return Easing("smoothstep", lambda u: u * u * (3.0 - 2.0 * u))
    if name == "smootherstep":
        return Easing("smootherstep", lambda u: u * u * u * (u * (6.0 * u - 15.0) + 10.0))
    if name == "monotone":
        return Monotone()
    if name == "log":
        return LogLinear()
    if name == "catmull-rom":
        return CatmullRom(0.0)
    if name in _CSS_BEZIERS:
        return CubicBezier(*_CSS_BEZIERS[name], spec=name)
    return Easing(name, _EASINGS[name])


_SIMPLE_NAMES = ("step", "linear", "smoothstep", "smootherstep", "monotone", "log", "catmull-rom")
_PARAMETRIC = {"catmull-rom": 1, "cubic-bezier": 4}

#: Every interpolation name parse_interpolation knows (parametric ones without their arguments).
INTERPOLATION_NAMES: tuple[str, ...] = tuple(
    list(_SIMPLE_NAMES) + ["cubic-bezier"] + list(_CSS_BEZIERS) + sorted(_EASINGS)
)

_SPEC_RE = re.compile(r"^\s*([A-Za-z][A-Za-z0-9_-]*)\s*(?:\((.*)\))?\s*$", re.S)


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ClboxError(f"{what} argument '{text.strip()}' is not a number") from None
    if not math.isfinite(v):
        raise ClboxError(f"{what} argument '{text.strip()}' must be finite")
    return v


def parse_interpolation(spec: "str | Interpolation") -> Interpolation:
    """Turn a spec string such as ``"ease-in-out-sine"`` or ``"catmull-rom(0.5)"`` into an Interpolation.

    Names are case-insensitive. Unknown names get a did-you-mean suggestion; the message names only
    the interpolation so callers can prefix the file/key it came from.
    """
    if isinstance(spec, Interpolation):
        return spec
    if not isinstance(spec, str):
        raise ClboxError(f"interpolation must be a name, got {type(spec).__name__}")
    if not spec.strip():
        raise ClboxError("empty interpolation name")
    match = _SPEC_RE.match(spec)
    if not match:
        raise ClboxError(f"cannot read interpolation '{spec.strip()}'")
    name = match.group(1).lower()
    args_text = match.group(2)
    if name not in INTERPOLATION_NAMES:
        raise ClboxError(f"unknown interpolation '{name}'{did_you_mean(name, INTERPOLATION_NAMES)}")
    if args_text is None:
        if name == "cubic-bezier":
            raise ClboxError("cubic-bezier needs 4 numbers: cubic-bezier(x1, y1, x2, y2)")
        return _simple(name)
    if name not in _PARAMETRIC:
        raise ClboxError(f"interpolation '{name}' takes no arguments")
    parts = [] if not args_text.strip() else args_text.split(",")
    want = _PARAMETRIC[name]
    if name == "catmull-rom":
        if len(parts) != 1:
            raise ClboxError(f"catmull-rom takes 1 number (the tension), got {len(parts)}")
        return CatmullRom(_number(parts[0], "catmull-rom"))
    if len(parts) != want:
        raise ClboxError(f"cubic-bezier needs 4 numbers (x1, y1, x2, y2), got {len(parts)}")
    x1, y1, x2, y2 = (_number(p, "cubic-bezier") for p in parts)
    return CubicBezier(x1, y1, x2, y2)


# --------------------------------------------------------------------------------------------------
# Tracks


def _as_number(v, frame: float) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ClboxError(f"key value at frame {frame:g} must be a number or a list of numbers, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise ClboxError(f"key value at frame {frame:g} must be finite, got {f}")
    return f


def _wrap180(d: float) -> float:
    """d reduced to (-180, 180]; an exact half-turn keeps the direction it was written in."""
    w = (d + 180.0) % 360.0 - 180.0
    if w == -180.0 and d > 0.0:
        w = 180.0
    return w


class Track:
    """One animated value (scalar or fixed-length vector) given by keys at frames.

    - ``keys``: ``(frame, value)`` pairs, frames strictly increasing; values all scalars or all
      vectors of one length (vectors are interpolated per component).
    - ``interpolation``: a spec string or an Interpolation (default linear).
    - ``angle``: values are degrees and each key is unwrapped relative to the previous one so the
      motion takes the short way round (350 -> 10 runs 350 -> 370). Results are returned *unwrapped*
      (e.g. 365 rather than 5): callers feed them to sin/cos or reduce them mod 360 themselves.
    - ``extend``: outside the keys, ``"hold"`` clamps to the end keys, ``"loop"`` repeats the span
      first..last (make the last key equal the first for a seamless loop; Hermite tangents then also
      wrap so the loop point is smooth), ``"ping-pong"`` runs it forward then backward.

    ``value(frame)`` returns a float for scalar tracks and a float64 numpy array for vector tracks.
    At a key frame it returns that key's value exactly.
    """

    def __init__(
        self,
        keys: Sequence[tuple[float, object]],
        interpolation: "str | Interpolation" = "linear",
        angle: bool = False,
        extend: str = "hold",
    ):
        keys = list(keys)
        if not keys:
            raise ClboxError("a track needs at least one key")
        if extend not in EXTEND_MODES:
            raise ClboxError(f"unknown extend mode '{extend}'{did_you_mean(str(extend), EXTEND_MODES)}")
        self.interpolation = parse_interpolation(interpolation)
        self.angle = bool(angle)
        self.extend = extend

        xs: list[float] = []
        ys: list[Values] = []
        vector: bool | None = None
        value: Any
        for item in keys:
            try:
                frame, value = item
            except (TypeError, ValueError):
                raise ClboxError(f"a key must be a (frame, value) pair, got {item!r}") from None
            if isinstance(frame, (bool, np.bool_)) or not isinstance(frame, (int, float, np.integer, np.floating)):
                raise ClboxError(f"key frame must be a number, got {frame!r}")
            frame = float(frame)
            if not math.isfinite(frame):
                raise ClboxError(f"key frame must be finite, got {frame}")
            if xs and not frame > xs[-1]:
                raise ClboxError(
                    f"key frames must be strictly increasing (frame {frame:g} comes after frame {xs[-1]:g})"
                )
            if isinstance(value, np.ndarray):
                if value.ndim > 1:
                    raise ClboxError(f"key value at frame {frame:g} must be a number or a list of numbers")
                value = value.item() if value.ndim == 0 else value.tolist()
            is_vec = isinstance(value, (list, tuple))
            if is_vec:
                comps = tuple(_as_number(v, frame) for v in value)
                if not comps:
                    raise ClboxError(f"key value at frame {frame:g} is an empty list")
            else:
                comps = (_as_number(value, frame),)
            if vector is None:
                vector = is_vec
            elif vector != is_vec:
                raise ClboxError(f"key at frame {frame:g} mixes a scalar and a vector value")
            if ys and len(comps) != len(ys[0]):
                raise ClboxError(
                    f"key value at frame {frame:g} has {len(comps)} components, the first key has {len(ys[0])}"
                )
            xs.append(frame)
            ys.append(comps)

        self.frames: tuple[float, ...] = tuple(xs)
        self.is_vector = bool(vector)
        self.dim = len(ys[0])
        if self.angle:
            unwrapped = [ys[0]]
            for y in ys[1:]:
                prev = unwrapped[-1]
                unwrapped.append(tuple(p + _wrap180(v - p) for p, v in zip(prev, y)))
            ys = unwrapped
        self._ys = ys
        self.first = xs[0]
        self.last = xs[-1]
        self._span = self.last - self.first
        self.interpolation.validate(xs, ys)
        periodic = extend == "loop" and len(xs) >= 3 and self._closes(ys[0], ys[-1])
        self._segment = self.interpolation.prepare(xs, ys, periodic) if len(xs) >= 2 else None

    def _closes(self, a: Values, b: Values) -> bool:
        """Whether the last key returns to the first (mod 360 for angles), making a loop seamless."""
        for p, q in zip(a, b):
            d = q - p
            if self.angle:
                d = _wrap180(d)
            if abs(d) > 1e-9 * max(1.0, abs(p), abs(q)):
                return False
        return True

    @property
    def keys(self) -> list[tuple[float, object]]:
        """The keys as (frame, value), values after angle unwrapping."""
        return [(x, self._out(y)) for x, y in zip(self.frames, self._ys)]

    def _out(self, y: Values):
        return np.array(y, dtype=np.float64) if self.is_vector else y[0]

    def _local_frame(self, frame: float) -> float:
        """Map a frame outside the key range into it according to ``extend``."""
        if self.first <= frame <= self.last or self._span == 0.0 or self.extend == "hold":
            return frame
        if self.extend == "loop":
            return self.first + (frame - self.first) % self._span
        p = (frame - self.first) % (2.0 * self._span)
        if p > self._span:
            p = 2.0 * self._span - p
        return self.first + p

    def value(self, frame: float):
        """The track's value at ``frame`` (fractional frames allowed)."""
        frame = float(frame)
        if not math.isfinite(frame):
            raise ClboxError(f"cannot evaluate a track at frame {frame}")
        xs = self.frames
        f = self._local_frame(frame)
        i = bisect.bisect_right(xs, f) - 1
        if i < 0:
            return self._out(self._ys[0])
        if i >= len(xs) - 1:
            return self._out(self._ys[-1])
        if f == xs[i]:
            return self._out(self._ys[i])
        u = (f - xs[i]) / (xs[i + 1] - xs[i])
        assert self._segment is not None  # a track of one key returned above
        return self._out(self._segment(i, u))

    __call__ = value

    def values(self, frames: Sequence[float]) -> np.ndarray:
        """``value`` at many frames as an array of shape (len(frames),) or (len(frames), dim)."""
        return np.array([self.value(f) for f in frames], dtype=np.float64)

    def __repr__(self) -> str:
        return (
            f"Track({len(self.frames)} keys, {self.interpolation.spec!r}, angle={self.angle}, "
            f"extend={self.extend!r})"
        )
