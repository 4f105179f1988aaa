"""What a scene file may contain, read from the model's dataclasses (``clbox.scene.model``).

A ``Scene`` field whose type is a dataclass is a ``[section]``, a ``dict[str, float]`` field is a
free-form table (``[params]``), anything else is a top-level key. Each field is checked from its type
hint (int, float, bool, str, ``tuple[float, ...]`` vectors, unions) and its metadata (``min``/``max``,
``choices``, ``len``: an int or ``"dim"``, ``required``, ``number_ok``); ``Layout.of(cls)`` works for
any dataclass of that form (tests use a tiny one), so nothing here imports the model itself.

Why plain dataclass reflection and not msgspec or pydantic: the model is frozen dataclasses whose
metadata (``len="dim"``, ``number_ok``, a vector default that depends on ``fractal.dim``) no schema
library expresses without custom hooks, and every message must keep its exact wording and its
line:column, which those libraries report as paths of their own. Converting through one would add a
dependency and an error-translation layer larger than the ~60 lines of reflection below.
"""
from __future__ import annotations

import dataclasses
import difflib
import re
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

# Keys whose string values are shape expressions / a scalar expression (compiled with the DSL).
SHAPE_KEYS = (("fractal", "shape"), ("fractal", "min_shape"))
SCALAR_EXPR_KEYS = (("fractal", "min_scale"),)
# Sections that exist only in some dimensions: using them elsewhere is an error.
DIM_ONLY_SECTIONS = {"slice": (4,)}
DIM_KEY = ("fractal", "dim")
# The top-level key naming the scene file a scene (or an animation) starts from.
INHERIT_KEY = "scene"
# The table whose entries are $params (a bare --set name is one of them).
PARAMS_TABLE = "params"

PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass(frozen=True)
class Field:
    name: str
    kind: tuple  # ("int",) ("float",) ("bool",) ("str",) ("vector", n|None) ("union", kinds...) ...
    meta: Mapping[str, Any]
    default: Any


def kind_of(hint) -> tuple:
    """A type hint as the loader's kind tuple."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return ("union", *(kind_of(a) for a in args if a is not type(None)))
    if hint is bool:
        return ("bool",)
    if hint is int:
        return ("int",)
    if hint is float:
        return ("float",)
    if hint is str:
        return ("str",)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return ("vector", None)
        return ("vector", len(args))
    if origin in (list, typing.Sequence) or hint in (list, tuple):
        return ("vector", None)
    if origin is dict or hint is dict:
        return ("table", kind_of(args[1]) if len(args) == 2 else ("float",))
    if dataclasses.is_dataclass(hint):
        return ("section", hint)
    return ("any",)


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


_SCHEMA_CACHE: dict[type, dict[str, Field]] = {}


def schema(cls) -> dict[str, Field]:
    """A dataclass's fields by name (read once per class)."""
    if cls not in _SCHEMA_CACHE:
        hints = typing.get_type_hints(cls)
        _SCHEMA_CACHE[cls] = {f.name: Field(f.name, kind_of(hints.get(f.name, Any)), f.metadata, _default(f))
                              for f in dataclasses.fields(cls)}
    return _SCHEMA_CACHE[cls]


@dataclass(frozen=True)
class Layout:
    """The scene's shape: sections (name -> dataclass), tables (name -> value kind), top-level keys."""

    cls: type
    sections: dict[str, type]
    tables: dict[str, tuple]
    top: dict[str, Field]

    @classmethod
    def of(cls, scene_cls) -> "Layout":
        sections, tables, top = {}, {}, {}
        for name, f in schema(scene_cls).items():
            if f.kind[0] == "section":
                sections[name] = f.kind[1]
            elif f.kind[0] == "table":
                tables[name] = f.kind[1]
            else:
                top[name] = f
        return cls(scene_cls, sections, tables, top)

    def fields(self, section: str) -> dict[str, Field]:
        return schema(self.sections[section])

    def field_at(self, parts: tuple[str, ...]) -> Field | None:
        """The field a key path names (a top-level key or a section's key), or None."""
        if len(parts) == 1:
            return self.top.get(parts[0])
        if len(parts) == 2 and parts[0] in self.sections:
            return self.fields(parts[0]).get(parts[1])
        return None


def close(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate a misspelt name most likely meant, or None (the "did you mean" of messages)."""
    found = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return found[0] if found else None
