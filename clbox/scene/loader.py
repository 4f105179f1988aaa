"""Scene files: TOML text -> a validated, fully resolved ``Scene``, with every error located.

    scene = load_scene("animations/paper/fig3d.toml", ["fractal.scale=2.1", "spin=30"])

This module is the entry: it takes the model's layout and composes the parts, each in its module:

    schema.py       what a scene file may contain, read from the model's dataclasses
    toml_syntax.py  TOML text -> dict, syntax errors at their line and column
    positions.py    where each key is in the text (the one position scanner), Loc/Locator
    layering.py     base, ``scene = "other.toml"`` includes, the file, overrides: merged layers
    overrides.py    ``KEY=VALUE`` read and applied one way (--set, [set], animation tracks, Scene.replace)
    convert.py      one raw value -> its field's value, or the message why not
    resolve.py      the merged layer -> the model's dataclasses
    checks.py       shapes, $params, min_scale, camera and the model's rules between values
    writer.py       a scene -> TOML (``dump_scene_toml``)

Every problem is a ``SceneError`` that names the file, the line and column of the offending key, and
the dotted key (``fractal.scale``); shape expressions are compiled with a ``Source`` offset to the
string's position inside the file, so DSL errors point into the scene file itself. Overrides
(``--set KEY=VALUE``) are validated the same way and reported as ``--set KEY=VALUE: message``; an
animation file's ``[set]`` entries as ``FILE:LINE:COL: [set] KEY: message`` (``scene_for_animation``).

Layering, lowest first: ``base`` (a raw nested dict from the caller), the files named by
``scene = "other.toml"`` (recursively, each relative to the file that names it), the file itself,
then the overrides. ``name`` is never inherited from a referenced file: a scene without its own
``name`` is named after its file (its stem).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..span import Source, Span
from . import model
from .checks import check_scene
from .layering import Layer, base_layer, override_layer, read_scene_file, ref_layer, set_layer, text_layer
from .overrides import override_path, read_override
from .positions import Loc, Locator, positions
from .resolve import resolve
from .schema import INHERIT_KEY, Layout
from .toml_syntax import parse_toml
from .writer import dump_scene_toml

__all__ = ["load_scene", "scene_from_text", "scene_from_dict", "scene_for_animation", "dump_scene_toml",
           "parse_override", "parse_toml", "scene_layout"]


def scene_layout() -> Layout:
    """The layout of ``model.Scene``: what every function here reads files against."""
    return Layout.of(model.Scene)


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """'fractal.scale=2.1' -> (("fractal", "scale"), 2.1); the value is read as a TOML value, else a
    bare string ('render.precision=double'). A bare name is a [params] entry ('spin=30')."""
    return read_override(text, scene_layout())


def _finish(lay: Layout, layer: Layer, top_loc: Loc, default_name: str | None):
    scene, dim, _ = resolve(lay, layer, top_loc, default_name)
    if dim is not None:
        check_scene(scene, dim, layer, top_loc)
    return scene


def _stem(name: str) -> str | None:
    if not name or name.startswith("<"):
        return None
    return Path(name).stem or None


def _with_overrides(lay: Layout, layer: Layer, overrides: Iterable[str]) -> Layer:
    """``--set`` strings on top of ``layer``, in order."""
    for o in overrides:
        layer.update(override_layer(lay, o))
    return layer


def load_scene(path, overrides: Iterable[str] = (), *, base: dict | None = None):
    """Read, validate and resolve a scene file. ``overrides`` are ``--set`` strings ("fractal.scale=2.1",
    "spin=30"); ``base`` is a raw nested dict of defaults below the file (and below its ``scene =``)."""
    lay = scene_layout()
    overrides = [overrides] if isinstance(overrides, str) else list(overrides)
    display = str(path)
    path = Path(path)
    text = read_scene_file(path, display)
    source = Source(text, display)
    data = parse_toml(text, source)
    layer = base_layer(lay, base)
    layer.update(text_layer(lay, data, source, positions(text), path, ((path.resolve(), display),)))
    return _finish(lay, _with_overrides(lay, layer, overrides), Loc(source, Span(1, 1, 1, 1)), path.stem)


def scene_from_text(text: str, name: str = "<scene>", overrides: Iterable[str] = ()):
    """A scene from TOML text; ``name`` is what errors call it (a path makes ``scene =`` relative to it)."""
    lay = scene_layout()
    overrides = [overrides] if isinstance(overrides, str) else list(overrides)
    source = Source(text, name)
    data = parse_toml(text, source)
    path = None if name.startswith("<") else Path(name)
    chain = ((path.resolve(), name),) if path is not None else ()
    layer = text_layer(lay, data, source, positions(text), path, chain)
    return _finish(lay, _with_overrides(lay, layer, overrides), Loc(source, Span(1, 1, 1, 1)), _stem(name))


def scene_for_animation(source: Source, spec: str | Mapping[str, Any], sets: Mapping[str, Any] | None = None,
                        overrides: Iterable[str] = ()):
    """The scene an animation file (``source``, named by its path) starts from: its ``scene`` (a file name
    relative to it, or an inline table), then its [set] table, then ``--set`` strings. Errors in the
    first two point into the animation file, like a scene file's own, so a bad animation names itself."""
    lay = scene_layout()
    path = Path(source.name)
    key_positions = positions(source.text)
    where = Locator(source, key_positions)
    top_loc = where((INHERIT_KEY,))
    chain = ((path.resolve(), source.name),)
    if isinstance(spec, str):
        layer = ref_layer(lay, spec, top_loc, path, source, chain)
        name = Path(spec).stem
    else:
        inner = {p[1:]: v for p, v in key_positions.items() if p[0] == INHERIT_KEY and len(p) > 1}
        layer = text_layer(lay, dict(spec), source, inner, path, chain)
        name = path.stem
    for key, value in (sets or {}).items():
        loc = dataclasses.replace(where(("set", key)), override=f"[set] {key}")
        layer.update(set_layer(lay, key, override_path(key, lay), value, loc))
    return _finish(lay, _with_overrides(lay, layer, overrides), top_loc, name)


def scene_from_dict(data: Mapping[str, Any], source: Source | None = None):
    """A scene from an already-parsed nested dict (e.g. a table inside an animation file). With the
    ``source`` the dict was parsed from, errors point into that text."""
    lay = scene_layout()
    key_positions = positions(source.text) if source is not None and source.text else {}
    path = None if source is None or source.name.startswith("<") else Path(source.name)
    chain = ((path.resolve(), source.name),) if source is not None and path is not None and path.exists() else ()
    layer = text_layer(lay, dict(data), source, key_positions, path, chain)
    top_loc = Loc(source, Span(1, 1, 1, 1)) if source is not None else Loc(Source("", "<scene>"))
    return _finish(lay, layer, top_loc, _stem(source.name) if source is not None else None)
