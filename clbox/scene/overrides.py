"""Overrides: ``KEY=VALUE`` changes to a scene, read and applied one way.

Three callers change a scene by key: ``--set`` strings and an animation's ``[set]`` table (the loader
makes each one the top layer, so it is validated and located like a file's value), an animation's
track values per frame (``Animation.scene_at``, whose ``$name`` keys are ("params", name) paths) and
``Scene.replace`` in Python. They read a key with ``override_path`` ("fractal.scale" -> ("fractal",
"scale"); a bare name that is no top-level key or section is a $param: "spin" -> ("params", "spin"))
and put the value in place with ``merge_overrides`` (a nested dict in ``Scene.to_dict()``'s layout).
``replace_scene`` is ``Scene.replace``'s work on the dataclasses themselves, through the same two.

Nothing here imports the model: the layout (``schema.Layout``) is the caller's, so the model can call
``replace_scene`` without an import circle.
"""
from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from typing import Any

from .positions import Loc
from .schema import PARAMS_TABLE, Layout

Path = tuple[str, ...]


# One plain sample a pixel, grid-sampled, no finishing: what a preview, a pick or a probe render changes of a
# scene (its own sampling is for the finished frame). A 3D/4D scene's keys.
ONE_SAMPLE: dict[str, Any] = {"render.aa": 1, "render.noise": 0.0, "render.time_samples": 0,
                              "render.denoise": False, "shading.bloom": 0.0}


def override_path(key: str, lay: Layout) -> Path:
    """'fractal.scale' -> ("fractal", "scale"); a bare name that is no top-level key is a [params] entry."""
    parts = tuple(p.strip() for p in key.split("."))
    if len(parts) == 1 and parts[0] not in lay.top and parts[0] not in lay.sections:
        parts = (PARAMS_TABLE, parts[0]) if PARAMS_TABLE in lay.tables else parts
    return parts


def read_override(text: str, lay: Layout) -> tuple[Path, Any]:
    """'fractal.scale=2.1' -> (("fractal", "scale"), 2.1); the value is read as a TOML value, else a
    bare string ('render.precision=double'). A bare name is a [params] entry ('spin=30')."""
    key, eq, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not eq or not key:
        raise Loc(override=f"--set {text}").error("expected KEY=VALUE, e.g. --set fractal.scale=2.1 or --set spin=30")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return override_path(key, lay), value


def merge_overrides(data: dict, changes: Mapping[str | Path, Any], lay: Layout) -> dict:
    """Put each change (a key as ``override_path`` reads it, or a path) into ``data``, a nested dict in
    ``Scene.to_dict()``'s layout, in order; returns ``data``. Values go in as given: checking them is
    the loader's (or, for ``Scene.replace``, the model's) job."""
    for key, value in changes.items():
        path = override_path(key, lay) if isinstance(key, str) else tuple(key)
        node = data
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = value
    return data


def replace_scene(scene, changes: Mapping[str, Any], lay: Layout | None = None):
    """``Scene.replace(**changes)``: whole fields by name (``fractal=Fractal(...)``, ``params={...}``),
    or keys as ``--set`` writes them ("fractal.scale", "camera.eye", "params.spin" or a bare "spin"),
    with vectors as tuples of floats and $params as floats. No checks beyond the keys (KeyError)."""
    lay = lay or Layout.of(type(scene))
    fields = {*lay.top, *lay.sections, *lay.tables}
    top: dict[str, Any] = {}
    nested: dict[str, Any] = {}
    params = dict(getattr(scene, PARAMS_TABLE, {}))
    params_changed = False
    for key, value in changes.items():
        if key in fields:
            top[key] = value
            continue
        path = override_path(key, lay)
        if len(path) == 2 and path[0] == PARAMS_TABLE and PARAMS_TABLE in lay.tables:
            params[path[1]] = float(value)
            params_changed = True
        elif len(path) == 2 and path[0] in lay.sections and path[1] in lay.fields(path[0]):
            merge_overrides(nested, {path: tuple(float(v) for v in value) if isinstance(value, (list, tuple))
                                     else value}, lay)
        elif path[0] not in lay.sections and path[0] != PARAMS_TABLE:
            raise KeyError(f"unknown scene section {path[0]!r}")
        else:
            raise KeyError(f"unknown key {key!r}")
    for section, values in nested.items():
        top[section] = dataclasses.replace(top.get(section, getattr(scene, section)), **values)
    if params_changed:
        top[PARAMS_TABLE] = {**top.get(PARAMS_TABLE, {}), **params} if PARAMS_TABLE in top else params
    return dataclasses.replace(scene, **top)
