"""A resolved scene -> TOML text (provenance, and the round trip that applies overrides to a scene
built in Python): loading the text gives back an equal Scene.

Every key is written, one ``key = value`` per line in the model's order, the top-level keys first and
then one ``[section]`` each (a section for other dimensions only, left at its defaults, is left out).
tomli-w spells each key and value (escapes, ``nan``/``inf``, floats that read back exactly); the
layout is ours because tomli-w puts each element of an array on a line of its own: vectors stay on
their key's line, so the text stays short to read and a message about a key of this text keeps the
line it always had.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import tomli_w

from .schema import DIM_KEY, DIM_ONLY_SECTIONS, Layout

HEADER = "# clbox scene, fully resolved (every key written out)"


def _scalar(v: Any) -> str:
    return tomli_w.dumps({"v": v})[len("v = "):-1]


def _line(key: str, value: Any) -> str:
    if isinstance(value, (list, tuple)):
        spelt_key = tomli_w.dumps({key: 0})[:-len(" = 0\n")]
        return f"{spelt_key} = [{', '.join(_scalar(x) for x in value)}]"
    return tomli_w.dumps({key: value})[:-1]


def dump_scene_toml(scene) -> str:
    """The fully resolved scene as TOML (for provenance): loading it gives back an equal Scene."""
    lay = Layout.of(type(scene))
    dim = scene
    for part in DIM_KEY:
        dim = getattr(dim, part, None)
    out = [HEADER, ""]
    for name in lay.top:
        out.append(_line(name, getattr(scene, name)))
    for f in dataclasses.fields(scene):
        value = getattr(scene, f.name)
        if f.name in lay.sections:
            dims = DIM_ONLY_SECTIONS.get(f.name)
            if dims is not None and dim not in dims and value == lay.sections[f.name]():
                continue
            out += ["", f"[{f.name}]"]
            for sf in dataclasses.fields(value):
                out.append(_line(sf.name, getattr(value, sf.name)))
        elif f.name in lay.tables:
            out += ["", f"[{f.name}]"]
            for k, v in value.items():
                out.append(_line(k, v))
    return "\n".join(out) + "\n"
