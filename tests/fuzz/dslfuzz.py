"""The shape language's fuzzing kit: grammar-aware generators, token mutations and the oracle.

Shared by the long-budget targets (``fuzz_dsl.py`` with Hypothesis, ``atheris_dsl.py`` with libFuzzer)
and by the pytest replay of ``corpus/`` (``tests/test_reliability_dsl.py``).

The oracle (``check``), for one input text in every dimension 2, 3 and 4:

* ``compile_shape`` either accepts the text or raises ``clbox.errors.DslError``, never anything else
  (no lark exception, RecursionError, ZeroDivisionError, OverflowError, ...);
* a DslError has a span whose line and column are inside the text (a column may sit one past the
  end of its line: that is where an unexpected end of input is reported), and it renders
  (``str(err)``) as ``name:line:col: message`` with the caret under that column;
* an accepted expression binds its ``$params`` (any that the checker then rejects must again be a
  located DslError), re-parses from its canonical text (``shape_to_text``) to the same IR, and,
  with ``device=True``, builds on the OpenCL device (PoCL) in float and double and gives finite radii
  > 0 in every direction: the axes (both signs), every {-1, 0, 1}^dim diagonal, the zero vector,
  negative zeros and random directions.
"""
from __future__ import annotations

import itertools
import math
import random
import re
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from clbox.errors import DslError

DIMS = (2, 3, 4)

# One token of the shape language (or one stray character): used to mutate well-formed text.
TOKEN_RE = re.compile(
    r"[ \t\f\r\n]+|#[^\n]*|(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?(?:deg|rad)?|\$[A-Za-z_][A-Za-z0-9_]*"
    r"|[A-Za-z_][A-Za-z0-9_]*|.", re.S)

# Tokens a mutation may insert or substitute: the grammar's own, plus characters it must reject.
GRAMMAR_TOKENS = ["(", ")", ",", "=", "|", "&", "+", "-", "*", "/", "^", ";", "let", "$p", "$", "x", "y", "z",
                  "w", "pi", "1", "0", "2.5", ".5", "1e3", "1e999", "1e-999", "90deg", "1rad", "0x1", " ",
                  "\n", "\t", "\r", "#c\n", "sin", "max", "gauge", "rotate", "union", "ball", "cube", "a", "k"]
STRAY = ["\x00", "\x1b", "\r", "\x0b", "\x0c", "\u00a0", "\u2028", "\ufeff", "\u0301", "\U0001F600", "@", "!",
         "?", "{", "}", "[", "]", "\\", "\"", "'", "`", "~", "%", ":", ".", "$$", "e", "E", "1e", "deg", "rad"]


def tokens(text: str) -> list[str]:
    return TOKEN_RE.findall(text)


# ---------------------------------------------------------------------------------------------
# well-formed expressions, from the registry (a new shape is picked up automatically)

@cache
def names_for(dim: int) -> tuple[str, ...]:
    from clbox.shapes import all_names, lookup

    return tuple(n for n in all_names() if dim in lookup(n)[1])


@cache
def _leaf_names(dim: int) -> tuple[str, ...]:
    from clbox.shapes import lookup

    out = []
    for n in names_for(dim):
        prim, _ = lookup(n)
        if all(p.kind == "scalar" for p in prim.params_for(dim)):
            out.append(n)
    return tuple(out)


@cache
def _composite_names(dim: int) -> tuple[str, ...]:
    return tuple(n for n in names_for(dim) if n not in _leaf_names(dim))


_FUNCS1 = ("sin", "cos", "tan", "sqrt", "abs", "exp", "log")
_COORDS = "xyzw"


class Gen:
    """Random DSL text driven by a ``random.Random`` (so Hypothesis, atheris and plain seeds can all
    drive it). ``valid`` biases numbers into each parameter's documented range."""

    def __init__(self, rng: random.Random, dim: int, valid: float = 0.9):
        self.r = rng
        self.dim = dim
        self.valid = valid
        self.params: list[str] = []
        self.scalar_lets: list[str] = []
        self.shape_lets: list[str] = []

    # -- numbers and scalar expressions
    def literal(self, lo: float | None = None, hi: float | None = None, integer: bool = False) -> str:
        r = self.r
        if r.random() < self.valid and (lo is not None or hi is not None):
            a = lo if lo is not None else (hi - 10 if hi is not None else -10)
            b = hi if hi is not None else a + 10
            b = min(b, a + 1e3)
            v = r.uniform(a, b) if not integer else r.randint(int(math.ceil(a)), int(math.floor(b)))
            if lo is not None and v <= lo and not integer:
                v = lo + (b - lo) * 0.5
        else:
            v = r.choice([0, 1, -1, 0.5, 2, 1e-7, 1e-300, 1e6, 1e30, 1e39, 1e300, 3, 7, 64, 1000, 1001,
                          r.uniform(-5, 5), r.uniform(0, 1e4)])
        if integer:
            return str(int(v))
        style = r.random()
        if style < 0.15 and v >= 0:
            return f"{v:.3e}"
        if style < 0.2 and v >= 0:
            return f"{v:g}deg"
        text = f"{v:.6g}"
        if "e" in text and v >= 0 and r.random() < 0.5:
            text = text.replace("e+", "e")
        return text if v >= 0 else f"({text})" if r.random() < 0.5 else text

    def scalar(self, depth: int = 2, lo=None, hi=None, integer=False, coords: bool = False) -> str:
        r = self.r
        if depth <= 0 or r.random() < 0.55:
            c = r.random()
            if coords and c < 0.35:
                return r.choice(_COORDS[:self.dim])
            if c < 0.12:
                name = r.choice(["a", "b", "spin", "t", "h"])
                if name not in self.params:
                    self.params.append(name)
                return f"${name}"
            if c < 0.18 and self.scalar_lets:
                return r.choice(self.scalar_lets)
            if c < 0.21:
                return "pi"
            return self.literal(lo, hi, integer)
        k = r.random()
        if k < 0.45:
            op = r.choice(["+", "-", "*", "/", "^"])
            return f"{self.scalar(depth - 1, coords=coords)} {op} {self.scalar(depth - 1, coords=coords)}"
        if k < 0.6:
            return f"({self.scalar(depth - 1, lo, hi, integer, coords)})"
        if k < 0.7:
            return f"-{self.scalar(depth - 1, coords=coords)}"
        if k < 0.85:
            return f"{r.choice(_FUNCS1)}({self.scalar(depth - 1, coords=coords)})"
        f = r.choice(["min", "max", "pow", "clamp", "mix"])
        n = {"pow": 2, "clamp": 3, "mix": 3}.get(f, r.randint(2, 4))
        return f"{f}({', '.join(self.scalar(depth - 1, coords=coords) for _ in range(n))})"

    def gauge_formula(self) -> str:
        r = self.r
        comps = _COORDS[:self.dim]
        k = r.random()
        scale = self.literal(0.2, 5.0)
        if k < 0.3:
            return "sqrt(" + " + ".join(f"{c}^2" for c in comps) + f") / {scale}"
        if k < 0.5:
            return "max(" + ", ".join(f"abs({c})" for c in comps) + f") * {scale}"
        if k < 0.7:
            return "(" + " + ".join(f"abs({c})" for c in comps) + f") / {scale}"
        if k < 0.8:
            return "pow(" + " + ".join(f"abs({c})^3" for c in comps) + ", 1/3)"
        return self.scalar(3, coords=True)  # usually not a gauge: the checker must say so

    # -- shapes
    def call(self, name: str, depth: int) -> str:
        from clbox.shapes import lookup

        r = self.r
        prim, _ = lookup(name)
        specs = prim.params_for(self.dim)
        if not specs or (r.random() < 0.1 and all(s.default is not None for s in specs if s.kind == "scalar")
                         and all(s.kind == "scalar" for s in specs)):
            return name if r.random() < 0.5 else f"{name}()"
        parts = []
        kw = False
        for s in specs:
            if s.kind == "shape":
                v = self.shape(depth - 1)
            elif s.kind == "shapes":
                v = ", ".join(self.shape(depth - 1) for _ in range(r.choice([1, 2, 2, 2, 3])))
            elif s.kind == "formula":
                v = self.gauge_formula()
            else:
                if s.default is not None and r.random() < 0.3:
                    kw = True  # skip it: later ones must be keywords
                    continue
                v = self.scalar(1, s.lo, s.hi, s.integer)
            if kw or (s.kind == "scalar" and r.random() < 0.25):
                kw = True
                if s.kind == "shapes":
                    v = v.split(", ")[0] if r.random() < 0.7 else v
                parts.append(f"{s.name}={v}" if s.kind != "shapes" else f"{s.name}={v}")
            else:
                parts.append(v)
        if r.random() < 0.05:
            parts.append("")  # a trailing comma
        return f"{name}({', '.join(parts)})"

    def shape(self, depth: int = 3) -> str:
        r = self.r
        if self.shape_lets and r.random() < 0.1:
            return r.choice(self.shape_lets)
        if depth <= 0 or r.random() < 0.4:
            return self.call(r.choice(_leaf_names(self.dim)), depth)
        k = r.random()
        if k < 0.25:
            op = r.choice([" | ", " & ", "|", "&"])
            return f"({self.shape(depth - 1)}{op}{self.shape(depth - 1)})"
        return self.call(r.choice(_composite_names(self.dim)), depth)

    def program(self, depth: int = 3) -> str:
        r = self.r
        lines = []
        head = "# a shape file\n" if r.random() < 0.1 else ""
        for i in range(r.choice([0, 0, 0, 1, 2])):
            name = f"v{i}"
            if r.random() < 0.5:
                lines.append(f"let {name} = {self.scalar(2)}" + (";" if r.random() < 0.5 else ""))
                self.scalar_lets.append(name)
            else:
                lines.append(f"let {name} = {self.shape(depth - 1)}" + (";" if r.random() < 0.5 else ""))
                self.shape_lets.append(name)
        body = self.shape(depth)
        lines.append(body + (" # end" if r.random() < 0.05 else ""))
        sep = r.choice(["\n", "\n", " ", "\r\n", "\n\n", "\t"])
        return head + sep.join(lines)


def well_formed(rng: random.Random, dim: int, depth: int = 3) -> str:
    return Gen(rng, dim).program(depth)


def mutate(text: str, rng: random.Random, rounds: int | None = None) -> str:
    """Token-level damage: delete, duplicate, swap, insert or replace tokens; truncate; stray chars."""
    toks = tokens(text) or [""]
    for _ in range(rounds if rounds is not None else rng.choice([1, 1, 1, 2, 3])):
        op = rng.random()
        i = rng.randrange(len(toks))
        if op < 0.25 and len(toks) > 1:
            del toks[i]
        elif op < 0.4:
            toks.insert(i, toks[i])
        elif op < 0.55 and len(toks) > 1:
            j = rng.randrange(len(toks))
            toks[i], toks[j] = toks[j], toks[i]
        elif op < 0.7:
            toks.insert(i, rng.choice(GRAMMAR_TOKENS))
        elif op < 0.8:
            toks[i] = rng.choice(GRAMMAR_TOKENS + STRAY)
        elif op < 0.9:
            toks.insert(i, rng.choice(STRAY))
        else:
            toks = toks[:max(1, i)]
    return "".join(toks)


def random_input(rng: random.Random) -> str:
    """One fuzz input: well-formed (about 1/3), mutated, or raw noise."""
    dim = rng.choice(DIMS)
    text = well_formed(rng, dim, depth=rng.choice([1, 2, 3, 4]))
    k = rng.random()
    if k < 0.35:
        return text
    if k < 0.9:
        return mutate(text, rng)
    alphabet = GRAMMAR_TOKENS + STRAY
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 30)))


# ---------------------------------------------------------------------------------------------
# the oracle

class OracleFailure(AssertionError):
    """The input broke a promise of the shape language (see the module docstring)."""


class KnownBug(OracleFailure):
    """A failure with the signature of a bug already reported (see KNOWN_BUGS in
    tests/test_reliability_dsl.py): the fuzz targets count these and go on looking for new ones."""


def _failure(message: str, exc: BaseException | None = None, canonical: str | None = None) -> OracleFailure:
    """The failure to raise; a KnownBug where it has the signature of a bug reported but not fixed yet
    (none at present: deep nesting and the canonical text of a negative base are fixed)."""
    return OracleFailure(message)


@dataclass
class Stats:
    inputs: int = 0
    rejected: int = 0  # DslError at compile time (per dimension)
    bind_rejected: int = 0  # DslError when binding $param values
    accepted: int = 0
    device_checked: int = 0
    directions: int = 0
    known: int = 0  # inputs that hit an already reported bug (KnownBug)
    messages: dict = field(default_factory=dict)  # first line of each distinct error kind -> count

    def line(self) -> str:
        return (f"{self.inputs} inputs; per dimension: {self.rejected} rejected, {self.bind_rejected} rejected at "
                f"bind time, {self.accepted} accepted ({self.device_checked} run on the device, "
                f"{self.directions} radii checked); {self.known} hit known bugs")


@cache
def directions(dim: int) -> np.ndarray:
    """Axes (both signs), every {-1,0,1}^dim diagonal, the zero vector, negative zeros, tiny and huge
    components, and random directions (unnormalised too: the kernels must not rely on |u| = 1)."""
    grid = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=dim)))  # includes the zero vector
    rng = np.random.default_rng(dim)
    rand = rng.normal(size=(64, dim))
    rand /= np.linalg.norm(rand, axis=1, keepdims=True)
    odd = [np.full(dim, -0.0), np.full(dim, 1e-30), np.full(dim, 1e30), np.r_[1e-38, np.zeros(dim - 1)],
           np.r_[-0.0, np.ones(dim - 1)], 3.0 * rand[0]]
    return np.concatenate([grid, -grid, np.array(odd), rand])


def _span_problem(err: DslError, text: str) -> str | None:
    s = err.span
    if s is None:
        return "the error has no span"
    lines = text.split("\n")
    if not 1 <= s.line <= len(lines):
        return f"line {s.line} is outside the text's {len(lines)} line(s)"
    if not 1 <= s.col <= len(lines[s.line - 1]) + 1:
        return f"column {s.col} is outside line {s.line} ({len(lines[s.line - 1])} characters)"
    if (s.end_line, s.end_col) < (s.line, s.col) or s.end_line > len(lines):
        return f"the span ends before it starts or past the text: {s}"
    return None


def check_error(err: DslError, text: str, where: str) -> None:
    problem = _span_problem(err, text)
    if problem:
        raise OracleFailure(f"{where}: DslError {err.message!r} with a bad span: {problem} ({err.span})")
    try:
        rendered = str(err)
    except Exception as exc:  # noqa: BLE001 - any failure to render is the bug
        raise OracleFailure(f"{where}: rendering the DslError raised {type(exc).__name__}: {exc}") from exc
    first, *rest = rendered.split("\n")
    prefix = f"{err.source.name}:{err.span.line}:{err.span.col}: "
    if not first.startswith(prefix):
        raise OracleFailure(f"{where}: rendered error {first!r} does not start with {prefix!r}")
    if len(rest) < 2 or "^" not in rest[1] or rest[1].index("^") - 2 != err.span.col - 1:
        raise OracleFailure(f"{where}: the caret is not under column {err.span.col}: {rendered!r}")


def check(text: str, dims=DIMS, *, device: bool = True, stats: Stats | None = None,
          param_value: float = 1.0) -> dict[int, str]:
    """Run the oracle on one input; returns {dim: 'rejected' | 'bind-rejected' | 'accepted'}.
    Raises OracleFailure (KnownBug for the signature of a bug already reported)."""
    stats = stats if stats is not None else Stats()
    stats.inputs += 1
    try:
        return _check(text, dims, device, stats, param_value)
    except KnownBug:
        stats.known += 1
        raise


def _check(text, dims, device, stats, param_value):
    from clbox.codegen import emit_shapes
    from clbox.dsl import compile_shape, shape_to_text

    out = {}
    for dim in dims:
        where = f"{text!r} in {dim}D"
        try:
            c = compile_shape(text, dim)
        except DslError as err:
            check_error(err, text, where)
            stats.rejected += 1
            key = re.sub(r"'[^']*'|\d+(\.\d+)?(e[+-]?\d+)?", "_", err.message)[:60]
            stats.messages[key] = stats.messages.get(key, 0) + 1
            out[dim] = "rejected"
            continue
        except BaseException as exc:  # noqa: BLE001 - anything but DslError is the bug
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise _failure(f"{where}: compile_shape raised {type(exc).__name__} instead of DslError: "
                           f"{str(exc)[:300]}", exc) from exc
        params = {p: param_value for p in sorted(c.params)}
        try:
            layout = emit_shapes({"main": c}, dim).layout
            layout.values(params)
        except DslError as err:
            check_error(err, text, where + f" bound with {params}")
            stats.bind_rejected += 1
            out[dim] = "bind-rejected"
            continue
        except BaseException as exc:  # noqa: BLE001
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise _failure(f"{where}: binding {params} raised {type(exc).__name__}: {str(exc)[:300]}", exc) from exc
        canonical = None
        try:
            canonical = shape_to_text(c.shape, dim)
            again = compile_shape(canonical, dim)
        except BaseException as exc:  # noqa: BLE001
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise _failure(f"{where}: its canonical text does not compile: {type(exc).__name__}: "
                           f"{str(exc)[:300]}", exc) from exc
        if _flat(again.shape) != _flat(c.shape):
            raise _failure(f"{where}: canonical text {canonical!r} parses to a different shape",
                           canonical=canonical)
        stats.accepted += 1
        out[dim] = "accepted"
        if device:
            check_device(c, params, where)
            stats.device_checked += 1
            stats.directions += 2 * len(directions(dim))
    return out


def _flat(shape):
    """The shape with nested unions / intersections flattened (a | (b | c) is a | b | c): the
    canonical text writes every union as ( .. | .. ), which the parser flattens."""
    from clbox import ir

    kids = []
    for k in (_flat(ch) for ch in shape.children):
        if shape.kind in ("union", "intersect") and k.kind == shape.kind and not k.args:
            kids.extend(k.children)
        else:
            kids.append(k)
    return ir.Shape(shape.kind, shape.args, tuple(kids))


def check_device(c, params, where: str) -> None:
    import warnings

    from clbox.sampling import device_rho

    u = directions(c.dim)
    for double in (False, True):
        try:
            with warnings.catch_warnings():  # a value past FLT_MAX: 'overflow encountered in cast' (a known bug)
                warnings.simplefilter("ignore", RuntimeWarning)
                rho = device_rho(c, u, params, double=double)
        except DslError as err:  # a value past FLT_MAX is refused, located, in a float build
            check_error(err, c.source.text, where + f" ({'double' if double else 'float'} build)")
            continue
        except BaseException as exc:  # noqa: BLE001 - a KernelBuildError here is a clbox bug too
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise _failure(f"{where}: the device run failed ({'double' if double else 'float'}): "
                           f"{type(exc).__name__}: {str(exc)[:400]}", exc) from exc
        bad = ~(np.isfinite(rho) & (rho > 0))
        if bad.any():
            i = int(np.argmax(bad))
            raise OracleFailure(f"{where}: radius {rho[i]!r} ({'double' if double else 'float'}) in direction "
                                f"{u[i].tolist()} with {params}")
