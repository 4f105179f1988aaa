"""The merged layer -> the model's dataclasses: what is in the file, checked field by field.

The dimension first (vector lengths depend on it), then required keys, then the sections that only
some dimensions have (a value other than the default is an error there; a default-valued section is
what ``Scene.to_dict()`` writes for every scene, so it is accepted), then every value in file order,
and last the dataclasses, with the model's defaults (resized to the dimension) for what is not set.
"""
from __future__ import annotations

from typing import Any

from .convert import convert, default_for_dim, equals_default
from .layering import Layer
from .positions import Loc
from .schema import DIM_KEY, DIM_ONLY_SECTIONS, Layout, schema


def resolve(lay: Layout, layer: Layer, top_loc: Loc, default_name: str | None):
    """(the scene, its dimension or None, every converted value by key path); errors at the values' Locs,
    a missing key at its section (else ``top_loc``)."""
    entries = layer.entries
    # 1. the dimension first: vector lengths depend on it
    dim = None
    if DIM_KEY[0] in lay.sections and DIM_KEY[1] in lay.fields(DIM_KEY[0]):
        f = lay.fields(DIM_KEY[0])[DIM_KEY[1]]
        e = entries.get(DIM_KEY)
        if e is None:
            if f.meta.get("required"):
                loc = layer.sections.get(DIM_KEY[0], top_loc)
                choices = f.meta.get("choices", (2, 3, 4))
                raise loc.error(f"{'.'.join(DIM_KEY)} is required: add dim = "
                                f"{', '.join(map(str, choices[:-1]))} or {choices[-1]} under [{DIM_KEY[0]}]")
            dim = f.default
        else:
            dim = convert(f.kind, e.value, ".".join(DIM_KEY), e.loc, f.meta, None)
    for section, cls in lay.sections.items():
        for fname, f in schema(cls).items():
            if f.meta.get("required") and (section, fname) not in entries and (section, fname) != DIM_KEY:
                raise layer.sections.get(section, top_loc).error(f"{section}.{fname} is required: add {fname} = "
                                                                  f"VALUE under [{section}]")
    # 2. dimension-only sections: any value other than the default is an error (a default-valued
    #    section is what Scene.to_dict() writes for every scene, so it is accepted)
    for section, dims in DIM_ONLY_SECTIONS.items():
        if dim is None or dim in dims or section not in lay.sections:
            continue
        fields = lay.fields(section)
        for path, e in entries.items():
            if path[0] == section and len(path) == 2 and not equals_default(e.value, fields[path[1]].default):
                where = " or ".join(f"{d}D" for d in dims)
                raise e.loc.error(f"[{section}] is only for {where} scenes (fractal.dim is {dim}): "
                                  f"remove {section}.{path[1]}")
    # 3. every value, in file order
    values: dict[tuple[str, ...], Any] = {}
    for path, e in entries.items():
        key = ".".join(path)
        if len(path) == 1:
            f = lay.top[path[0]]
            values[path] = convert(f.kind, e.value, key, e.loc, f.meta, dim, f.default)
        elif path[0] in lay.tables:
            values[path] = convert(lay.tables[path[0]], e.value, key, e.loc, {}, dim)
        else:
            f = lay.fields(path[0])[path[1]]
            values[path] = convert(f.kind, e.value, key, e.loc, f.meta, dim, f.default)
    # 4. assemble the dataclasses
    top: dict[str, Any] = {}
    for name, cls in lay.sections.items():
        kw = {}
        for fname, f in schema(cls).items():
            kw[fname] = values.get((name, fname), default_for_dim(f, dim) if dim is not None else f.default)
        top[name] = cls(**kw)
    for name in lay.tables:
        top[name] = {p[1]: v for p, v in values.items() if p[0] == name}
    for name in lay.top:
        if (name,) in values:
            top[name] = values[(name,)]
        elif name == "name" and default_name:
            top[name] = default_name
    return lay.cls(**top), dim, values

