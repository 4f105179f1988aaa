"""Formulas: the fractal's iteration as a pipeline of transforms, written in the shape DSL's call syntax
(docs/formulas.md). parse (the DSL's parser, a transform a call) -> resolve (``Formula``: transforms
with their scalar IR and checked shapes, located errors) -> the float64 reference (``reference``);
kernels are generated from the same ``Formula`` (issue 23).

    boxfold(1); shapefold(cube(2.528), sphere(1.502137), inner=2.528^2/1.502137^2); scale(1.913828); addc()

A stage is a list of transforms separated by ';' run for ``iterations`` consecutive iterations; stages
follow one another as Mandelbulber2's hybrid slots do (``Formula.sequence``): each within its
[start, stop) range of iterations, the walk wrapping to ``repeat_from`` after the last stage.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from .. import ir
from ..dsl import CheckedShape, parse
from ..dsl import ast as dsl_ast
from ..dsl.resolve import Resolver
from ..errors import DslError, did_you_mean
from ..ir.evaluate import evaluate
from ..span import Source, Span
from .transforms import FINALS, TRANSFORMS, Final, Transform

__all__ = ["AppliedTransform", "FinalDeError", "Formula", "Stage", "compile_formula", "compile_stage", "parse_final",
           "FINALS",
           "TRANSFORMS"]


@dataclass(frozen=True)
class AppliedTransform:
    """One transform of a stage as written: its scalar arguments (IR, symbolic in $params), its shapes,
    the names of its choice arguments, and where it is in the text."""

    transform: Transform
    scalars: Mapping[str, ir.Scalar]
    shapes: tuple[CheckedShape, ...]
    names: Mapping[str, str]
    span: Span
    source: Source  # the formula's whole text, where its errors are located

    def values(self, params: Mapping[str, float]) -> dict[str, float | None]:
        """The scalar arguments' values for a frame's $params (checked against their ranges), defaults
        filled; a choice argument given as a name (inner=ratio) reads None."""
        out: dict[str, float | None] = {}
        for p in self.transform.params:
            if p.name in self.names:
                out[p.name] = None
            elif p.name in self.scalars:
                value = float(evaluate(self.scalars[p.name], params))
                problem = p.problem(value)
                if problem:
                    raise DslError(f"{self.transform.name}: {problem}", self.source, self.span)
                out[p.name] = value
            else:
                out[p.name] = p.default
        for name, expr in self.scalars.items():
            if name not in out:  # per-axis keywords
                out[name] = float(evaluate(expr, params))
        return out

    def text(self) -> str:
        from ..dsl import scalar_to_text, shape_to_text

        parts = [shape_to_text(s.shape, s.dim) for s in self.shapes]
        parts += [f"{k}={scalar_to_text(v)}" for k, v in self.scalars.items()]
        parts += [f"{k}={v}" for k, v in self.names.items()]
        return f"{self.transform.name}({', '.join(parts)})"


@dataclass(frozen=True)
class Stage:
    """Transforms run in order each iteration, ``iterations`` iterations at a time, in [start, stop)."""

    transforms: tuple[AppliedTransform, ...]
    iterations: int = 1
    start: int = 0
    stop: int | None = None
    weight: float = 1.0  # < 1: z and dr blended with the stage's input (Mandelbulber2's formula weight)


@dataclass(frozen=True)
class Formula:
    stages: tuple[Stage, ...]
    final: Final
    final_values: Mapping[str, float] = field(default_factory=dict)
    repeat_from: int = 0  # the stage the walk returns to after the last (0-based)
    dim: int = 3
    cycle: float = 0.0  # > 0: a point stops once |z - z two iterations before|^2 < cycle (Jos Leys' 2-cycle test)

    def sequence(self, n: int) -> list[int]:
        """The stage each of n iterations runs (Mandelbulber2's hybrid walk); shorter where no stage is
        in range any more."""
        out: list[int] = []
        k, used = 0, 0
        while len(out) < n:
            for _ in range(len(self.stages) + 1):  # find the next stage in range, skipping the others
                st = self.stages[k]
                i = len(out)
                if st.start <= i and (st.stop is None or i < st.stop):
                    break
                k, used = self._next(k), 0
            else:
                return out
            out.append(k)
            used += 1
            if used >= self.stages[k].iterations:
                k, used = self._next(k), 0
        return out

    def _next(self, k: int) -> int:
        return k + 1 if k + 1 < len(self.stages) else self.repeat_from

    def params(self) -> set[str]:
        names: set[str] = set()
        for st in self.stages:
            for t in st.transforms:
                for e in t.scalars.values():
                    names |= ir.scalar_params(e)
                for s in t.shapes:
                    names |= s.params
        return names

    def describe(self) -> list[str]:
        """The stages and each transform's dr rule, as ``clbox formula check`` prints them."""
        lines = []
        for i, st in enumerate(self.stages):
            rng = f", iterations {st.start} to {'the last' if st.stop is None else st.stop - 1}" if (
                st.start or st.stop is not None) else ""
            weight = f", weight {st.weight:g}" if st.weight != 1 else ""
            lines.append(f"stage {i + 1}: {st.iterations} iteration{'s' if st.iterations != 1 else ''} at a "
                         f"time{rng}{weight}")
            for t in st.transforms:
                lines.append(f"  {t.text()}")
                lines.append(f"      dr: {t.transform.dr}")
        if len(self.stages) > 1:
            lines.append(f"after the last stage: stage {self.repeat_from + 1} again")
        if self.cycle:
            lines.append(f"a point stops where z comes back within sqrt({self.cycle:g}) of itself two iterations "
                         f"before (a 2-cycle)")
        if self.dim == 2:  # kernels/render2d.cl: the orbit's escape time, coloured by [shading2d]
            lines.append("2D: an escape-time picture, no distance estimate (the dr rules and a final DE are not used)")
            return lines
        lines.append(f"final DE: {self.final.name}: {self.final.doc}")
        unbounded = [t.transform.name for st in self.stages for t in st.transforms if t.transform.bound == "scalar"
                     and not all(_is_sphere(s) for s in t.shapes)]
        for i, st in enumerate(self.stages):
            if st.weight < 1:
                lines.append(f"warning: stage {i + 1}'s weight {st.weight:g} < 1 blends its map with its input: a "
                             f"blend of maps is not bounded by the blend of their dr rules (the DE is not guaranteed)")
        if unbounded:
            lines.append(f"warning: {', '.join(dict.fromkeys(unbounded))} with a shape other than a sphere: the "
                         f"scalar dr rule is not a bound (docs/distance-estimate.md): set render.step by "
                         f"clbox check-de")
        return lines


def _is_sphere(shape: CheckedShape) -> bool:
    return shape.shape.kind == "ball"


def _pieces(text: str) -> list[tuple[int, int]]:
    """The [start, end) offsets of the ';'-separated transforms of a stage, outside parentheses."""
    out, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif ch == ";" and depth == 0:
            out.append((start, i))
            start = i + 1
    out.append((start, len(text)))
    return [(a, b) for a, b in out if text[a:b].strip() and not text[a:b].strip().startswith("#")]


def _masked(text: str, a: int, b: int) -> str:
    """The text with everything outside [a, b) blanked (newlines kept): parsed alone, a piece's spans
    are the whole text's."""
    return "".join(ch if a <= i < b or ch == "\n" else " " for i, ch in enumerate(text))


MARKERS = {"stage": ("iterations", "start", "stop", "weight"), "repeat": ("stage",),
           "cycle": ("eps",)}  # a pipeline's layout, not transforms


def compile_stage(text: str | Source, dim: int) -> tuple[AppliedTransform, ...]:
    """One stage's transforms, checked for ``dim``. Raises DslError located in ``text``."""
    items = _compile_items(text, dim)
    for item in items:
        if not isinstance(item, AppliedTransform):
            raise DslError(f"{item[0]}(...) lays out a formula's stages: give the whole formula "
                           f"(compile_pipeline, a scene's fractal.formula)", item[3], item[2])
    return tuple(item for item in items if isinstance(item, AppliedTransform))


def compile_pipeline(text: str | Source, dim: int, final: str = "linear",
                     final_values: Mapping[str, float] | None = None) -> Formula:
    """A whole formula in one text (a scene's ``fractal.formula``): transforms separated by ';', with
    ``stage(iterations, start=, stop=)`` starting each stage after the first and ``repeat(k)`` naming the
    stage the walk returns to (default 1), e.g.
    ``boxfold(1); scale(2); addc(); stage(2); absfold; sortfold; scale(2); repeat(1)``."""
    items = _compile_items(text, dim)
    stages: list[tuple[list[AppliedTransform], dict, tuple | None]] = [([], {}, None)]
    repeat, repeat_at, cycle = 0, None, 0.0
    for item in items:
        if isinstance(item, AppliedTransform):
            stages[-1][0].append(item)
            continue
        name, opts, span, source = item
        if name == "stage":
            if stages[-1][0]:  # the stage so far has transforms: the next one starts here
                stages.append(([], opts, (source, span)))
            elif len(stages) == 1:  # a leading stage(...): the first stage's options
                stages[0] = ([], opts, (source, span))
            else:
                raise DslError("an empty stage: stage(...) must be followed by transforms", source, span)
        elif name == "cycle":
            cycle = float(opts.get("eps", 1e-5))
        else:
            repeat, repeat_at = int(opts.get("stage", 1)) - 1, (span, source)
    if not stages[-1][0]:
        raise DslError("an empty stage at the end of the formula: stage(...) must be followed by transforms",
                       items[-1][3] if not isinstance(items[-1], AppliedTransform) else None,
                       items[-1][2] if not isinstance(items[-1], AppliedTransform) else None)
    if repeat_at is not None and not 0 <= repeat < len(stages):
        raise DslError(f"repeat({repeat + 1}): the formula has {len(stages)} stage{'s' if len(stages) > 1 else ''}",
                       repeat_at[1], repeat_at[0])
    built = [_stage(i, tuple(transforms), opts, *(where or (None, None)))
             for i, (transforms, opts, where) in enumerate(stages)]
    return _finish(built, dim, final, final_values, repeat, cycle)


def _stage(i: int, transforms: tuple[AppliedTransform, ...], opts: Mapping, source: Source | None = None,
           span: Span | None = None) -> Stage:
    """Stage i (0-based) from its options (iterations, start, stop, weight), checked; errors located at
    the stage(...) that gave them, where one did."""
    it, start, stop = int(opts.get("iterations", 1)), int(opts.get("start", 0)), opts.get("stop")
    if it < 1:
        raise DslError(f"stage {i + 1}: iterations must be at least 1, got {it}", source, span)
    if start < 0 or (stop is not None and int(stop) <= start):
        raise DslError(f"stage {i + 1}: the iteration range [{start}, {stop}) is empty or out of order", source, span)
    return Stage(transforms, it, start, None if stop is None else int(stop), float(opts.get("weight", 1.0)))


def _compile_items(text: str | Source, dim: int) -> list:
    """The ';'-separated items of a formula's text: AppliedTransforms, and (name, options, span, source) for
    the stage markers."""
    source = text if isinstance(text, Source) else Source(text, "<formula>")
    pieces = _pieces(source.text)
    if not pieces:
        raise DslError("an empty formula: write transforms such as boxfold(1); scale(2); addc()", source,
                       Span(1, 1, 1, 1))
    out: list = []
    for a, b in pieces:
        lead = a + len(source.text[a:b]) - len(source.text[a:b].lstrip())
        if source.text[lead:lead + 4] in ("let ", "let\t", "let\n"):
            line = source.text.count("\n", 0, lead) + 1
            col = lead - (source.text.rfind("\n", 0, lead) + 1) + 1
            raise DslError("a formula's transforms take no let bindings", source, Span(line, col, line, col + 3))
        piece = Source(_masked(source.text, a, b), source.name, source.line_offset, source.col_offset,
                       source.file_text)
        try:
            prog = parse(piece)
            marker = _marker(prog, piece)
            if marker is not None:
                out.append((*marker, source))
                continue
            applied = _resolve(prog, piece, dim)
        except DslError as err:
            raise DslError(err.message, source, err.span) from None
        out.append(dataclasses.replace(applied, source=source))  # located in the whole text, not the piece
    return out


def _marker(prog: dsl_ast.Program, source: Source):
    """(name, options, span) of a stage(...) or repeat(...) item, or None for a transform."""
    node = prog.body
    if not isinstance(node, dsl_ast.Call) or node.name not in MARKERS or prog.lets:
        return None
    names = MARKERS[node.name]
    r = Resolver(source, 3)
    if len(node.args) > len(names):
        raise r.error(f"{node.name} takes at most {len(names)} value{'s' if len(names) > 1 else ''}: "
                      f"{node.name}({', '.join(names)})", node.span)
    opts: dict[str, float] = {}
    given = [(n, a, a.span) for n, a in zip(names, node.args)] + [(kw.name, kw.value, kw.span) for kw in node.kwargs]
    for name, arg, span in given:
        if name not in names:
            raise r.error(f"{node.name} has no keyword '{name}'{did_you_mean(name, names)}; it takes "
                          f"{', '.join(names)}", span)
        expr = r.scalar(arg, node.name)
        if name == "eps":
            if not isinstance(expr, ir.Const) or not 0 < expr.value < 1:
                raise r.error("cycle's eps must be a number in (0, 1), e.g. cycle(1e-5)", arg.span)
            opts[name] = expr.value
            continue
        if name == "weight":
            if not isinstance(expr, ir.Const) or not 0 < expr.value <= 1:
                raise r.error("stage's weight must be a number in (0, 1] (no $params: it is the formula's "
                              "structure)", arg.span)
            opts[name] = expr.value
            continue
        if not isinstance(expr, ir.Const) or expr.value != int(expr.value):
            raise r.error(f"{node.name}'s {name} must be a whole number (no $params: it is the formula's "
                          f"structure)", arg.span)
        opts[name] = int(expr.value)
    return node.name, opts, node.span


def _resolve(prog: dsl_ast.Program, source: Source, dim: int) -> AppliedTransform:
    r = Resolver(source, dim)
    if prog.lets:
        raise r.error("a formula's transforms take no let bindings", prog.lets[0].span)
    node = prog.body
    if isinstance(node, dsl_ast.Name):
        node = dsl_ast.Call(node.name, (), (), node.span, node.span)
    if not isinstance(node, dsl_ast.Call):
        raise r.error("a formula is a list of transforms such as boxfold(1); scale(2); addc()", node.span)
    t = TRANSFORMS.get(node.name)
    if t is None:
        raise r.error(f"unknown transform '{node.name}'{did_you_mean(node.name, TRANSFORMS)}", node.name_span)
    if dim not in t.dims:
        raise r.error(f"{t.name} is not a transform of {dim}D formulas", node.name_span)
    nshapes = len(t.shapes)
    positional = list(node.args)
    if len(positional) < nshapes:
        raise r.error(f"{t.name} takes {nshapes} shape{'s' if nshapes > 1 else ''} first ("
                      f"{', '.join(t.shapes)}), got {len(positional)}", node.span)
    shapes = []
    for arg in positional[:nshapes]:
        v = r.node(arg)
        if v.shape is None:
            raise r.error(f"{t.name} needs a shape here (e.g. cube(1)), but this is a number", v.span)
        shapes.append(CheckedShape(v.shape, source, dim))
    numbers = positional[nshapes:]
    if len(numbers) > len(t.params):
        raise r.error(f"{t.name} takes at most {len(t.params)} number{'s' if len(t.params) != 1 else ''} after its "
                      f"shapes: {t.signature(dim)}", numbers[len(t.params)].span)
    scalars: dict[str, ir.Scalar] = {}
    names: dict[str, str] = {}
    for p, arg in zip(t.params, numbers):
        scalars[p.name] = r.scalar(arg, t.name)
    allowed = t.keywords(dim)
    for kw in node.kwargs:
        if kw.name not in allowed:
            raise r.error(f"{t.name} has no keyword '{kw.name}'{did_you_mean(kw.name, allowed)}; it takes "
                          f"{', '.join(sorted(allowed)) or 'none'}", kw.span)
        if kw.name in scalars or kw.name in names:
            raise r.error(f"{t.name}: '{kw.name}' is given twice", kw.span)
        if kw.name in t.choices and isinstance(kw.value, dsl_ast.Name) and kw.value.name in t.choices[kw.name]:
            names[kw.name] = kw.value.name
            continue
        scalars[kw.name] = r.scalar(kw.value, t.name)
    for p in t.params:
        if p.default is None and p.name not in scalars and p.name not in names and p.name not in t.choices:
            raise r.error(f"{t.name} needs {p.name}: {t.signature(dim)}", node.span)
    for name in t.structural:
        if name in scalars and not isinstance(scalars[name], ir.Const):
            raise r.error(f"{t.name}'s {name} must be a number, not an expression of $params: it changes the "
                          f"kernel's code", node.span)
    for name, expr in scalars.items():  # literal values are checked now, $params when a frame binds them
        spec = next((p for p in t.params if p.name == name), None)
        if spec is not None and isinstance(expr, ir.Const):
            problem = spec.problem(expr.value)
            if problem:
                raise r.error(f"{t.name}: {problem}", node.span)
    problem = t.check(scalars, dim) if t.check is not None else None
    if problem:
        raise r.error(problem, node.span)
    return AppliedTransform(t, scalars, tuple(shapes), names, node.span, source)


def compile_formula(stages: Sequence[str | Source | tuple[str | Source, Mapping]], dim: int, final: str = "linear",
                    final_values: Mapping[str, float] | None = None, repeat_from: int = 0) -> Formula:
    """A formula of one or more stages (text, or (text, {"iterations": k, "start": i, "stop": j})), with
    its final DE rule by name (``FINALS``)."""
    if not stages:
        raise DslError("a formula needs at least one stage of transforms")
    built = []
    for i, item in enumerate(stages):
        text, opts = (item if isinstance(item, tuple) else (item, {}))
        built.append(_stage(i, compile_stage(text, dim), opts))
    return _finish(built, dim, final, final_values, repeat_from)


def _finish(built: list, dim: int, final: str, final_values, repeat_from: int, cycle: float = 0.0) -> Formula:
    if final not in FINALS:
        raise DslError(f"unknown final DE '{final}'{did_you_mean(final, FINALS)}; one of {', '.join(FINALS)}")
    if not 0 <= repeat_from < len(built):
        raise DslError(f"repeat_from must name a stage, 1 to {len(built)}")
    spec = FINALS[final]
    values = {p.name: float(p.default) for p in spec.params if p.default is not None}
    for k, v in (final_values or {}).items():
        if k not in values:
            raise DslError(f"the final DE {final} takes {', '.join(values) or 'no values'}, not {k!r}")
        values[k] = float(v)
    if not all(math.isfinite(v) for v in values.values()):
        raise DslError(f"the final DE {final}'s values must be finite numbers")
    problem = spec.problem({t.transform.name for st in built for t in st.transforms})
    if problem:
        raise FinalDeError(problem)
    return Formula(tuple(built), spec, values, repeat_from, dim, cycle)


class FinalDeError(DslError):
    """A final DE rule the formula's family cannot use (its scene check points at fractal.formula_de)."""


def parse_final(text: str | Source) -> tuple[str, dict[str, float]]:
    """A final DE rule as written in a scene, ``name`` or ``name(key=number, ...)`` (numbers only: the
    rule's values are the formula's structure), e.g. "mandelbox(S=1.9)". Raises DslError located in it."""
    source = text if isinstance(text, Source) else Source(text, "<final DE>")
    prog = parse(source)
    r = Resolver(source, 3)
    node = prog.body
    if isinstance(node, dsl_ast.Name):
        node = dsl_ast.Call(node.name, (), (), node.span, node.span)
    if prog.lets or not isinstance(node, dsl_ast.Call):
        raise r.error(f"a final DE is a name such as linear or mandelbox(S=2): one of {', '.join(FINALS)}",
                      node.span)
    spec = FINALS.get(node.name)
    if spec is None:
        raise r.error(f"unknown final DE '{node.name}'{did_you_mean(node.name, FINALS)}; one of {', '.join(FINALS)}",
                      node.name_span)
    names = [p.name for p in spec.params]
    if node.args:
        raise r.error(f"{spec.name}'s values are keywords: {', '.join(f'{n}=' for n in names) or 'none'}",
                      node.span)
    values: dict[str, float] = {}
    for kw in node.kwargs:
        if kw.name not in names:
            raise r.error(f"{spec.name} has no value '{kw.name}'{did_you_mean(kw.name, names)}; it takes "
                          f"{', '.join(names) or 'none'}", kw.span)
        expr = r.scalar(kw.value, spec.name)
        if not isinstance(expr, ir.Const):
            raise r.error(f"{spec.name}'s {kw.name} must be a number (no $params)", kw.span)
        values[kw.name] = expr.value
    return spec.name, values
