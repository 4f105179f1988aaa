"""Layering: the located raw values of each file, include and override, merged lowest first.

Lowest first: ``base`` (a raw nested dict from the caller), the files named by ``scene =
"other.toml"`` (recursively, each relative to the file that names it), the file itself, then the
overrides (``--set``, an animation's ``[set]``). A ``Layer`` maps each key path to its raw value and
``Loc``; a later layer's value replaces an earlier one's. ``name`` is never inherited from a
referenced file. Keys and sections the layout does not have are refused here, with a "did you mean".
"""
from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import SceneError
from ..span import Source
from .convert import describe
from .overrides import merge_overrides, read_override
from .positions import Loc, Locator, positions
from .schema import INHERIT_KEY, PARAM_NAME, PARAMS_TABLE, Layout, close
from .toml_syntax import parse_toml

Chain = tuple[tuple[Path, str], ...]  # the files being read, outermost first: (resolved path, display name)


@dataclass(frozen=True)
class Entry:
    """One raw value and where it came from."""

    value: Any
    loc: Loc


@dataclass
class Layer:
    """The flattened, located raw values of one file, dict or override (or of several, merged)."""

    entries: dict[tuple[str, ...], Entry] = dataclasses.field(default_factory=dict)
    sections: dict[str, Loc] = dataclasses.field(default_factory=dict)  # sections written, where

    def update(self, other: "Layer") -> None:
        self.entries.update(other.entries)
        for k, v in other.sections.items():
            self.sections[k] = v


def _unknown_key(lay: Layout, section: str | None, key: str, loc: Loc) -> SceneError:
    if section is None:
        dotted = key
        near = close(key, [*lay.top, INHERIT_KEY, *lay.sections, *lay.tables])
    else:
        dotted = f"{section}.{key}"
        near = close(key, lay.fields(section))
        near = f"{section}.{near}" if near else None
        if near is None:  # the right key in the wrong section?
            others = [s for s in lay.sections if s != section and key in lay.fields(s)]
            near = f"{others[0]}.{key}" if others else None
    hint = f" (did you mean {near}?)" if near else ""
    if loc.override is not None:
        return loc.error(f"unknown key{hint}")
    return loc.error(f"unknown key {dotted}{hint}")


def unknown_section(lay: Layout, name: str, loc: Loc) -> SceneError:
    near = close(name, [*lay.sections, *lay.tables])
    if loc.override is not None:
        return loc.error(f"unknown section {name}" + (f" (did you mean {near}?)" if near else ""))
    return loc.error(f"unknown section [{name}]" + (f" (did you mean [{near}]?)" if near else ""))


def flatten(lay: Layout, data: Mapping[str, Any], where: Locator, skip: Iterable[str] = ()) -> Layer:
    """A parsed file's (or dict's) values as one layer, each at its ``where`` position."""
    layer = Layer()
    for key, value in data.items():
        if key in skip:
            continue
        loc = where((key,))
        if key in lay.sections or key in lay.tables:
            if not isinstance(value, dict):
                raise loc.error(f"{key} must be a table: write [{key}] with its keys on the lines below")
            layer.sections[key] = loc
            fields = lay.fields(key) if key in lay.sections else None
            for sub, v in value.items():
                sloc = where((key, sub))
                if fields is not None and sub not in fields:
                    raise _unknown_key(lay, key, sub, sloc)
                if fields is None and not PARAM_NAME.match(sub):
                    raise sloc.error(f"{key}.{sub}: not a valid parameter name (letters, digits and _, "
                                     f"not starting with a digit), so it cannot be used as ${sub}")
                if isinstance(v, dict):
                    raise sloc.error(f"{key}.{sub} must be a value, not a table")
                layer.entries[(key, sub)] = Entry(v, sloc)
        elif key in lay.top:
            layer.entries[(key,)] = Entry(value, loc)
        elif isinstance(value, dict):
            raise unknown_section(lay, key, loc)
        else:
            raise _unknown_key(lay, None, key, loc)
    return layer


def _display_join(display: str, ref: str) -> str:
    base = os.path.dirname(display)
    return os.path.normpath(os.path.join(base, ref)) if base else os.path.normpath(ref)


def text_layer(lay: Layout, data: dict, source: Source | None, key_positions, path: Path | None,
               chain: Chain) -> Layer:
    """A file's (or text's) own layer, on top of the layers of the scene it references."""
    where = Locator(source, key_positions)
    out = Layer()
    ref = data.get(INHERIT_KEY)
    if ref is not None:
        out.update(ref_layer(lay, ref, where((INHERIT_KEY,)), path, source, chain))
        out.entries.pop(("name",), None)  # a name is never inherited
    out.update(flatten(lay, data, where, skip=(INHERIT_KEY,)))
    return out


def ref_layer(lay: Layout, ref: Any, loc: Loc, path: Path | None, source: Source | None, chain: Chain) -> Layer:
    """The layer of the file a ``scene = "other.toml"`` (at ``loc``) names, relative to the naming file
    ``path``; a missing file, a folder or a cycle is reported at ``loc``."""
    if not isinstance(ref, str):
        raise loc.error(f'{INHERIT_KEY} must be a file name in quotes (scene = "other.toml"), got {describe(ref)}')
    here_dir = path.parent if path is not None else Path.cwd()
    ref_display = _display_join(source.name if path is not None and source is not None else "", ref)
    ref_path = here_dir / ref
    try:
        resolved, is_file = ref_path.resolve(), ref_path.is_file()
    except (OSError, ValueError) as err:  # a NUL byte, a name too long for the file system
        raise loc.error(f"scene = {json.dumps(ref)}: not a usable file name "
                        f"({getattr(err, 'strerror', None) or err})") from None
    if resolved in [p for p, _ in chain]:
        cycle = " -> ".join([*(d for _, d in chain), ref_display])
        raise loc.error(f"circular scene reference: {cycle}")
    if not is_file:
        raise loc.error(f'scene = "{ref}": no such scene file {ref_display}')
    return file_layer(lay, ref_path, ref_display, chain)


def read_scene_file(path: Path, display: str, loc: Loc | None = None) -> str:
    """A scene file's text; a missing, unreadable or non-UTF-8 file is a SceneError naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        msg = f"scene file not found: {display}"
    except UnicodeDecodeError as err:
        msg = f"cannot read scene file {display}: not UTF-8 text ({err.reason})"
    except OSError as err:
        msg = f"cannot read scene file {display}: {err.strerror}"
    raise (loc.error(msg) if loc is not None else SceneError(msg)) from None


def file_layer(lay: Layout, path: Path, display: str, chain: Chain = ()) -> Layer:
    """A scene file read and parsed as a layer (with the layers of what it references below it)."""
    text = read_scene_file(path, display)
    source = Source(text, display)
    data = parse_toml(text, source)
    return text_layer(lay, data, source, positions(text), path, chain + ((path.resolve(), display),))


def override_layer(lay: Layout, text: str) -> Layer:
    """One --set string as a layer."""
    parts, value = read_override(text, lay)
    if not isinstance(value, str):  # a string key given a bare word that TOML reads otherwise: name=2021
        f = lay.field_at(parts)
        if f is not None and f.kind == ("str",):
            value = text.partition("=")[2].strip()
    return set_layer(lay, text.partition("=")[0], parts, value, Loc(override=f"--set {text}"))


def set_layer(lay: Layout, key: str, parts: tuple[str, ...], value: Any, loc: Loc) -> Layer:
    """One override (a --set, or an animation's [set] entry) as a layer; every error is reported at loc."""
    if parts == (PARAMS_TABLE, INHERIT_KEY) and "." not in key:
        raise loc.error(f"{INHERIT_KEY} (the file a scene inherits from) cannot be set with --set; "
                        f"use params.{INHERIT_KEY}=VALUE for a parameter of that name")
    if len(parts) > 2 or any(not p for p in parts):
        raise loc.error("unknown key")
    if len(parts) == 1 and parts[0] in lay.sections:
        raise loc.error(f"{parts[0]} is a section: write --set {parts[0]}.KEY=VALUE")
    data = merge_overrides({}, {parts: value}, lay)
    if len(parts) == 2 and parts[0] not in lay.sections and parts[0] not in lay.tables:
        if parts[0] in lay.top:
            raise loc.error(f"{parts[0]} is a top-level key: write --set {parts[0]}=VALUE")
        raise unknown_section(lay, parts[0], loc)
    return flatten(lay, data, Locator(None, fixed=loc))


def base_layer(lay: Layout, base: Mapping[str, Any] | None) -> Layer:
    """The caller's raw defaults below everything (load_scene's ``base``)."""
    if not base:
        return Layer()
    return flatten(lay, base, Locator(Source("", "<base>")), skip=(INHERIT_KEY,))


