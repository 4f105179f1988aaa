"""Semantic checks of a resolved scene: what no single value's type and range can say.

Shape expressions compile for the scene's dimension (errors point into the file, inside the string),
every $param they use is bound, their $param-dependent arguments are valid with the scene's values,
``fractal.min_scale`` is "ratio", a positive number or a number expression, the camera can look
somewhere, the model's rules between values hold (``model.combination_error``), and a stereo camera
says how far apart its eyes are (``camera.eye_separation`` written in the file or a --set: a fractal
has no natural scale, so no separation is assumed).
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from ..errors import DslError, SceneError, SourceError
from ..span import Source
from .convert import is_number
from .layering import Layer
from .model import combination_error, focus_depth, show_value
from .positions import Loc
from .schema import PARAM_NAME, SCALAR_EXPR_KEYS, SHAPE_KEYS, close


def check_scene(scene, dim: int, layer: Layer, top_loc: Loc) -> None:
    """Every check, in this order (the first problem is the one reported)."""
    _check_expressions(scene, dim, layer)
    _check_camera(scene, dim, layer)
    _check_combinations(scene, layer, top_loc)
    _check_stereo(scene, dim, layer, top_loc)


def _get(scene, path: tuple[str, ...]):
    obj = scene
    for p in path:
        if not hasattr(obj, p):
            return None
        obj = getattr(obj, p)
    return obj


def _expr_source(path: tuple[str, ...], text: str, layer: Layer) -> Source:
    """The Source to compile a string value with, offset to where its characters are in the file."""
    e = layer.entries.get(path)
    key = ".".join(path)
    if e is None:
        return Source(text, f"<default {key}>")
    loc = e.loc
    if loc.override is not None and loc.source is None:
        return Source(text, f"--set {key}")
    if loc.source is None:
        return Source(text, f"<{key}>")
    if loc.content is not None:
        line, col = loc.content
        return Source(text, loc.source.name, line_offset=line - 1, col_offset=col - 1, file_text=loc.source.text)
    return Source(text, loc.source.name, line_offset=(loc.span.line - 1) if loc.span else 0,
                  file_text=loc.source.text)


def _walk_params(node, out: list) -> None:
    from .. import ir

    if isinstance(node, ir.Param):
        out.append(node)
        return
    if isinstance(node, ir.Shape):
        for a in node.args:
            _walk_params(a, out)
        for c in node.children:
            _walk_params(c, out)
    elif isinstance(node, ir.Unary):
        _walk_params(node.arg, out)
    elif isinstance(node, ir.Binary):
        _walk_params(node.left, out)
        _walk_params(node.right, out)
    elif isinstance(node, ir.Func):
        for a in node.args:
            _walk_params(a, out)


def _check_bound(node, source: Source, params: Mapping[str, float]) -> None:
    found: list = []
    _walk_params(node, found)
    found.sort(key=lambda p: (p.span.line, p.span.col) if p.span else (0, 0))
    for p in found:
        if p.name not in params:
            raise SceneError(f"unbound ${p.name}: add it under [params] or pass --set {p.name}=VALUE",
                             source, p.span)


def _as_scene_error(err: SourceError, key: str) -> SceneError:
    return SceneError(f"{key}: {err.message}", err.source, err.span)


def _check_formula(scene, dim: int, layer: Layer) -> None:
    """kind = "formula": the formula and its final DE compile (located errors in the file). A 2D formula is
    an escape-time picture (coloured as the 2D Mandelbox is, by shading2d): it has no final DE to name."""
    from ..formula import FinalDeError, compile_pipeline, parse_final

    f = scene.fractal
    e = layer.entries.get(("fractal", "kind"))
    loc = e.loc if e is not None else Loc()
    de_entry = layer.entries.get(("fractal", "formula_de"))
    if dim == 2 and f.formula_de.strip() != "linear":
        raise (de_entry.loc if de_entry is not None else loc).error(
            "fractal.formula_de: a 2D formula is an escape-time picture, coloured by [shading2d]: it has no "
            "distance estimate, so no final DE rule (remove fractal.formula_de)")
    if not f.formula.strip():
        raise loc.error('fractal.kind = "formula" needs fractal.formula, its transforms, e.g. formula = '
                        '"boxfold(1); shapefold(cube(2), sphere(0.5)); scale(2); addc()"')
    try:
        name, values = parse_final(_expr_source(("fractal", "formula_de"), f.formula_de, layer))
    except DslError as err:
        raise _as_scene_error(err, "fractal.formula_de") from None
    try:
        formula = compile_pipeline(_expr_source(("fractal", "formula"), f.formula, layer), dim, final=name,
                                   final_values=values)
    except FinalDeError as err:  # the final DE the family cannot use: said at the final DE
        raise (de_entry.loc if de_entry is not None else loc).error(f"fractal.formula_de: {err.message}") from None
    except DslError as err:
        raise _as_scene_error(err, "fractal.formula") from None
    params = getattr(scene, "params", {}) or {}
    for st in formula.stages:
        for t in st.transforms:
            for node in [s.shape for s in t.shapes] + list(t.scalars.values()):
                _check_bound(node, t.source, params)
            try:
                t.values(params)
            except DslError as err:
                raise _as_scene_error(err, "fractal.formula") from None


def _check_expressions(scene, dim: int, layer: Layer) -> None:
    from ..dsl import compile_shape

    if scene.fractal.kind == "formula":
        _check_formula(scene, dim, layer)
    params = getattr(scene, "params", {}) or {}
    checked = {}
    for path in SHAPE_KEYS:
        text = _get(scene, path)
        if not isinstance(text, str):
            continue
        key = ".".join(path)
        src = _expr_source(path, text, layer)
        try:
            c = compile_shape(src, dim)
        except DslError as err:
            if path not in layer.entries:  # the model's default does not fit this scene (e.g. 2D)
                where = layer.sections.get(path[0]) or Loc(Source("", "<scene>"))
                raise where.error(f"{key} is not set, and its default {json.dumps(text)} does not work here "
                                  f"({err.message}): set {path[-1]} under [{path[0]}]") from None
            raise _as_scene_error(err, key) from None
        _check_bound(c.shape, c.source, params)
        checked[key] = c
    for path in SCALAR_EXPR_KEYS:
        value = _get(scene, path)
        key = ".".join(path)
        e = layer.entries.get(path)
        loc = e.loc if e is not None else Loc()
        if is_number(value):
            if not (math.isfinite(value) and value > 0):
                raise loc.error(f"{key} must be a finite positive number, got {show_value(value)}")
            continue
        if not isinstance(value, str) or value == "ratio":
            continue
        _check_scalar_expr(value, key, dim, params, _expr_source(path, value, layer), loc)
    if checked:
        _check_values(checked, dim, params)


def _check_scalar_expr(text: str, key: str, dim: int, params, src: Source, loc: Loc) -> None:
    from ..dsl import NotAScalarError, compile_scalar
    from ..ir.evaluate import evaluate
    from ..ir.funcs import CONSTANTS

    word = text.strip()
    if PARAM_NAME.match(word) and word not in CONSTANTS:
        hint = ' (did you mean "ratio"?)' if close(word, ["ratio"]) else ""
        raise loc.error(f'{key} must be "ratio", a number or a number expression such as "2.528^2/1.502137^2", '
                        f"got {json.dumps(text)}{hint}")
    try:
        expr = compile_scalar(src, dim).expr
    except NotAScalarError as err:
        raise SceneError(f'{key} must be "ratio" or a number expression, but this is a shape', src,
                         err.span) from None
    except DslError as err:
        raise _as_scene_error(err, key) from None
    _check_bound(expr, src, params)
    with_params = {k: float(v) for k, v in params.items()}
    number = float(evaluate(expr, with_params))
    if not (math.isfinite(number) and number > 0):
        raise loc.error(f"{key} must be a finite positive number, but {json.dumps(text)} gives {show_value(number)}")


def _check_values(checked: Mapping[str, Any], dim: int, params) -> None:
    """Shape arguments that depend on $params: check them with the scene's [params] values."""
    try:
        from ..codegen import emit_shapes
    except ImportError:  # pragma: no cover - codegen is part of clbox
        return
    for key, c in checked.items():
        try:
            emit_shapes({key.replace(".", "_"): c}, dim).layout.values({k: float(v) for k, v in params.items()})
        except DslError as err:
            raise _as_scene_error(err, key) from None


def _check_camera(scene, dim: int, layer: Layer) -> None:
    cam = getattr(scene, "camera", None)
    if dim not in (3, 4) or cam is None or not all(hasattr(cam, k) for k in ("eye", "target", "up")):
        return
    d = [t - e for t, e in zip(cam.target, cam.eye)]
    dl = math.sqrt(sum(x * x for x in d))

    def loc(k):
        e = layer.entries.get(("camera", k))
        return e.loc if e is not None else layer.sections.get("camera", Loc())
    if dl == 0:
        raise loc("target").error("camera.target must differ from camera.eye")
    up = cam.up
    ul = math.sqrt(sum(x * x for x in up))
    cross = (d[1] * up[2] - d[2] * up[1], d[2] * up[0] - d[0] * up[2], d[0] * up[1] - d[1] * up[0])
    if ul == 0 or math.sqrt(sum(x * x for x in cross)) <= 1e-9 * dl * ul:
        raise loc("up").error("camera.up must not be zero or parallel to the view direction (target - eye)")


def _check_combinations(scene, layer: Layer, top_loc: Loc) -> None:
    """The model's rules between values (clbox.scene.model.combination_error), at the key they name."""
    found = combination_error(scene)
    if found:
        section, _, key = found[0].partition(".")
        e = layer.entries.get((section, key))
        raise (e.loc if e is not None else layer.sections.get(section, top_loc)).error(found[1])


def _check_stereo(scene, dim: int, layer: Layer, top_loc: Loc) -> None:
    """camera.stereo on needs camera.eye_separation from the file (or an override, or a scene it
    includes), never the default: 0 is a legitimate value (both eyes at the centre, a flat pair) but
    not one to get by forgetting the key."""
    cam = getattr(scene, "camera", None)
    if dim not in (3, 4) or cam is None or getattr(cam, "stereo", "off") == "off":
        return
    if ("camera", "eye_separation") in layer.entries:
        return
    e = layer.entries.get(("camera", "stereo"))
    loc = e.loc if e is not None else layer.sections.get("camera", top_loc)
    # the focus plane as the thin lens finds it: focus_point's depth, focus_distance, the target's distance
    focus = (focus_depth(scene) if cam.focus_point else cam.focus_distance) or math.dist(cam.target, cam.eye)
    example = f"{focus / 30:.3g}"
    raise loc.error(f"camera.stereo = {show_value(cam.stereo)} needs camera.eye_separation, the distance between "
                    f"the eyes in scene units (none is assumed: a fractal has no natural scale), e.g. "
                    f"eye_separation = {example}, 1/30 of the {focus:.3g} to the focus plane; 0 puts both eyes "
                    f"at the centre (a flat pair)")
