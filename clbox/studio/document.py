"""The studio's edits of scene and animation files: pure functions TEXT -> TEXT on tomlkit.

A user's file is theirs: its comments, key order, blank lines and alignment stay as written, and only
the edited values change. tomlkit keeps all of that; this module adds what tomlkit does not decide for
us: new keys go at the end of their table (after its last key, before any comment lines that head the
next table, where tomlkit would put them after), new tables at the end of the file, a removed table's
trailing comment lines stay in place (they usually describe what follows), and values are written so
that they read back exactly (floats as ``repr``, ints as ints).

Keys are read as ``--set`` reads them (``clbox.scene.overrides``): "fractal.scale" is a section key,
"$spin", "spin" and "params.spin" are the [params] entry spin. Tracks are named as animation files name
them: "$spin" or "fractal.scale". Frames that are whole numbers are written as ints.

Every result is checked by reading it back with tomllib before it is returned, and every bad request
(unknown track, frame not present, a frame that is no number, text that is not TOML) is a ``SceneError``
whose message names the key and the frame, never a tomlkit exception.
"""
from __future__ import annotations

import bisect
import math
import re
import tomllib
from collections.abc import Sequence
from typing import Any

import tomlkit
from tomlkit.container import Container, OutOfOrderTableProxy
from tomlkit.exceptions import TOMLKitError
from tomlkit.items import AoT, Array, Comment, InlineTable, Item, Null, Table, Whitespace
from tomlkit.toml_document import TOMLDocument

from ..errors import SceneError, did_you_mean

__all__ = [
    "set_scene_value",
    "set_animation_value",
    "remove_animation_value",
    "animation_for_scene",
    "upsert_track_key",
    "delete_track_key",
    "move_track_key",
    "set_track_interpolation",
    "upsert_camera_key",
    "delete_camera_key",
    "move_camera_key",
    "timeline",
]

PARAMS = "params"
SET = "set"
TRACK = "track"
CAMERA = "camera_path"
NEW_TRACK_INTERPOLATION = "linear"
# What the engine does with a camera path (clbox.anim.camera.CameraPath: Catmull-Rom, held at the ends);
# load_animation reads only camera_path.keys, so these are what a timeline shows whatever else is written.
CAMERA_INTERPOLATION = "catmull-rom"
CAMERA_EXTEND = "hold"
_PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_NAME = re.compile(r"[A-Za-z0-9_-]+\Z")


# --------------------------------------------------------------------------------------------------
# Reading and writing text


def _plain(text: str) -> dict[str, Any]:
    """The text as plain data (tomllib: the reader the loaders use), or a SceneError."""
    if not isinstance(text, str):
        raise SceneError(f"expected the file's text as a string, got {type(text).__name__}")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"not valid TOML: {err}") from None
    except (RecursionError, ValueError) as err:
        raise SceneError(f"not valid TOML: {err or type(err).__name__}") from None


def _parse(text: str) -> tuple[TOMLDocument, dict[str, Any]]:
    """The text as a tomlkit document (for editing) and as plain data (for reading)."""
    data = _plain(text)
    try:
        doc = tomlkit.parse(text)
    except (TOMLKitError, ValueError, RecursionError) as err:
        raise SceneError(f"cannot edit this file keeping its layout (tomlkit cannot read it: {err})") from None
    return doc, data


def _dump(doc: TOMLDocument, what: str, suffix: str = "") -> str:
    """The edited document's text, read back first: an edit never hands back a file that does not parse."""
    return _checked(doc.as_string() + suffix, what)


def _checked(out: str, what: str) -> str:
    try:
        tomllib.loads(out)
    except (tomllib.TOMLDecodeError, RecursionError, ValueError) as err:
        raise SceneError(f"{what}: the edit would make the file invalid TOML ({err}); the file is left "
                         f"as it is (please report this file's layout)") from None
    return out


# --------------------------------------------------------------------------------------------------
# Values


def _toml_string(s: str) -> str:
    """A TOML basic string: escapes what TOML requires (quote, backslash, control characters)."""
    out = []
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch in "\b\t\n\f\r":
            out.append({"\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _native(value: Any) -> Any:
    """numpy scalars and arrays as Python values (their repr is not TOML: np.float64(0.5))."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return value.tolist()
    return value


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number_text(v: int | float, what: str) -> str:
    if isinstance(v, int):
        return str(v)
    f = float(v)
    if not math.isfinite(f):
        raise SceneError(f"{what}: values must be finite numbers, got {f!r}")
    return repr(f)  # the shortest text that reads back as exactly this float


def _format(value: Any, what: str) -> str:
    """A value as TOML text that reads back to exactly the same value: bool, int, float (repr), str, or a
    list/tuple of numbers."""
    value = _native(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if _is_number(value):
        return _number_text(value, what)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        parts = [_native(x) for x in value]
        if not all(_is_number(x) for x in parts):
            raise SceneError(f"{what}: a list value must hold numbers only, got {list(value)!r}")
        return "[" + ", ".join(_number_text(x, what) for x in parts) + "]"
    raise SceneError(f"{what}: cannot write a {type(value).__name__} value ({value!r}): give a number, "
                     f"true/false, a string or a list of numbers")


def _item(toml_text: str) -> Item:
    return tomlkit.value(toml_text)


def _read_back(toml_text: str) -> Any:
    return tomllib.loads(f"v = {toml_text}")["v"]


def _numeric(value: Any, what: str) -> str:
    """A track's or camera's value: a finite number or a non-empty list of them, as TOML text."""
    value = _native(value)
    if isinstance(value, bool) or not (_is_number(value) or (isinstance(value, (list, tuple)) and value)):
        raise SceneError(f"{what}: a key's value must be a number or a list of numbers, got {value!r}")
    return _format(value, what)


def _frame(frame: Any, what: str, frames: int | None = None) -> int | float:
    """A key frame as given (a number >= 0, inside the animation when its length is known); whole numbers
    come back as ints, as the file writes them."""
    f = _native(frame)
    if isinstance(f, bool) or not _is_number(f):
        raise SceneError(f"{what}: frame must be a number, got {frame!r}")
    if not math.isfinite(f):
        raise SceneError(f"{what}: frame must be finite, got {frame!r}")
    if f < 0 or (frames is not None and f > frames - 1):
        span = f"the animation's frames 0-{frames - 1}" if frames is not None else "frames >= 0"
        raise SceneError(f"{what}: frame {_show(f)} is outside {span}")
    return int(f) if float(f).is_integer() else float(f)


def _show(frame: float) -> str:
    """A frame for a message: 12 rather than 12.0."""
    return str(int(frame)) if float(frame).is_integer() else repr(float(frame))


# --------------------------------------------------------------------------------------------------
# Keys


def _layout():
    from ..scene.loader import scene_layout

    return scene_layout()


def _param(name: str, key: str) -> tuple[str, ...]:
    if not _PARAM_NAME.match(name):
        raise SceneError(f"{key!r}: a $param name is a letter or _ and then letters, digits or _")
    return (PARAMS, name)


def _scene_path(key: Any) -> tuple[str, ...]:
    """A key as --set reads it: ("fractal", "scale"), ("params", "spin") or a top-level ("name",)."""
    if not isinstance(key, str) or not key.strip():
        raise SceneError(f"expected a key such as fractal.scale or $spin, got {key!r}")
    k = key.strip()
    if k.startswith("$"):
        return _param(k[1:], key)
    lay = _layout()
    parts = tuple(p.strip() for p in k.split("."))
    if len(parts) == 1:
        name = parts[0]
        if name in lay.top:
            return (name,)
        if name in lay.sections:
            raise SceneError(f"{key}: {name} is a section: give one of its keys, such as {name}.KEY")
        if name == "scene":
            raise SceneError("scene (the file a scene starts from) is no value to set here; write $scene or "
                             "params.scene for a parameter of that name")
        return _param(name, key)
    if len(parts) == 2:
        section, name = parts
        if section == PARAMS:
            return _param(name, key)
        if section in lay.sections:
            fields = lay.fields(section)
            if name not in fields:
                raise SceneError(f"unknown key '{k}'{did_you_mean(k, (f'{section}.{f}' for f in fields))}")
            return (section, name)
        if section in lay.top:
            raise SceneError(f"{key}: {section} is a top-level key, not a section")
        raise SceneError(f"unknown section '{section}' in {key!r}{did_you_mean(section, [*lay.sections, PARAMS])}")
    raise SceneError(f"unknown key {key!r}: write section.key (fractal.scale) or a $param ($spin)")


def _quiet_path(key: str) -> tuple[str, ...] | None:
    try:
        return _scene_path(key)
    except SceneError:
        return None


def _track_key(key: Any) -> str:
    """A track's key as animation files write it: "$spin" for a $param, "fractal.scale" for a scene key."""
    path = _scene_path(key)
    if path[0] == PARAMS:
        return f"${path[1]}"
    if len(path) == 1:
        raise SceneError(f"{key}: a top-level key cannot be animated")
    return ".".join(path)


def _quiet_track_key(key: Any) -> str | None:
    try:
        return _track_key(key)
    except SceneError:
        return None


# --------------------------------------------------------------------------------------------------
# Tables: finding, adding keys, removing


def _is_table_entry(k: Any, v: Any) -> bool:
    return isinstance(v, (Table, AoT)) and not (k is not None and k.is_dotted())


def _insert_key(container: Container, key: str, item: Item) -> None:
    """Add ``key`` after the container's last key (before comment lines that head what follows, and
    before any table), indented like its neighbour."""
    body = container.body
    last = max((i for i, (k, v) in enumerate(body) if k is not None and not _is_table_entry(k, v)), default=None)
    if last is not None:
        item.trivia.indent = body[last][1].trivia.indent
        idx = last + 1
    else:  # before the first table; in a table with comment lines only, before them
        first = next((i for i, (k, v) in enumerate(body) if _is_table_entry(k, v)), None)
        idx = first if first is not None else len(body) if isinstance(container, TOMLDocument) else 0
    if idx >= len(body):
        container.append(key, item)
    else:
        container._insert_at(idx, key, item)


def _set_key(table: Table | TOMLDocument, key: str, item: Item, what: str) -> None:
    """Replace ``key``'s value (its line keeps its comment and alignment) or add it at the end."""
    container = table.value if isinstance(table, Table) else table
    if key in container:
        old = container.item(key)
        if isinstance(old, (Table, AoT, InlineTable, OutOfOrderTableProxy)):
            raise SceneError(f"{what}: {key} is a table in this file, not a value")
        container[key] = item
    else:
        _insert_key(container, key, item)


class _Limited:
    """A table written inline (name = { .. }), as dotted keys (name.key = ..) or in parts: its existing
    keys can be replaced in place; a new key needs a [name] table."""

    def __init__(self, table: Any, name: str):
        self.table, self.name = table, name


def _section(doc: TOMLDocument, name: str, what: str) -> Table | _Limited:
    """The table [name], made at the end of the file if missing."""
    if name not in doc:
        doc.append(name, tomlkit.table())
    found = doc.item(name)
    if isinstance(found, Table) and not found.is_super_table():
        return found
    if isinstance(found, (InlineTable, Table, OutOfOrderTableProxy)):
        return _Limited(found, name)
    raise SceneError(f"{what}: {name} is a value in this file ({name} = {_text(found)}), not a [{name}] table")


def _set_in_section(doc: TOMLDocument, section: str, key: str, item: Item, what: str) -> None:
    table = _section(doc, section, what)
    if isinstance(table, Table):
        _set_key(table, key, item, what)
        return
    if key not in table.table:
        raise SceneError(f"{what}: [{section}] is written as an inline table or dotted keys in this file; "
                         f"the studio adds keys only to a [{section}] table: rewrite it as one, or add "
                         f"{key} by hand")
    if isinstance(table.table[key], (Table, InlineTable, AoT, OutOfOrderTableProxy)):
        raise SceneError(f"{what}: {section}.{key} is a table in this file, not a value")
    table.table[key] = item


def _trailing_comments(table: Table) -> str:
    """The comment lines after a table's last key (with the blank lines among them): they head what
    follows in the file more often than they end the table, so removing the table keeps them."""
    body = table.value.body
    tail: list[Item] = []
    for k, v in reversed(body):
        if k is not None or not isinstance(v, (Comment, Whitespace)):
            if k is None and isinstance(v, Null):
                continue
            break
        tail.append(v)
    tail.reverse()
    while tail and isinstance(tail[0], Whitespace):
        tail.pop(0)
    return "".join(v.as_string() for v in tail) if any(isinstance(v, Comment) for v in tail) else ""


def _first_header(item: Any) -> Table | None:
    """The table whose header line is the first that ``item`` renders."""
    if isinstance(item, AoT):
        return item[0] if len(item) else None
    if isinstance(item, Table):
        if not item.is_super_table():
            return item
        for k, v in item.value.body:
            if _is_table_entry(k, v):
                return _first_header(v)
    return None


def _next_header(doc: TOMLDocument, name: str) -> Table | None:
    seen = False
    for k, v in doc.body:
        if seen and _is_table_entry(k, v):
            return _first_header(v)
        if k is not None and k.key == name:
            seen = True
    return None


def _drop_table(doc: TOMLDocument, name: str, what: str, index: int | None = None) -> str:
    """Remove [name] (or the index-th [[name]]) keeping its trailing comment lines where they were (put
    before the next header, or left at the end of the file); the file's text after it."""
    entry = doc.item(name)
    if index is None:
        assert isinstance(entry, Table)
        table, nxt = entry, _next_header(doc, name)
    else:
        assert isinstance(entry, AoT)
        table = entry[index]
        nxt = entry[index + 1] if index + 1 < len(entry) else _next_header(doc, name)
    kept = _trailing_comments(table)
    if isinstance(entry, AoT) and index is not None and len(entry) > 1:
        del entry[index]
    else:
        doc.remove(name)
    if nxt is not None:
        nxt.trivia.indent = kept + nxt.trivia.indent
        return _dump(doc, what)
    if kept:
        return _dump(doc, what, kept)
    body = doc.as_string()  # the table was the file's end: so are the blank lines before it
    return _dump(doc, what, "") if not body.endswith("\n\n") else _checked(body.rstrip("\n") + "\n", what)


# --------------------------------------------------------------------------------------------------
# Scene files


def set_scene_value(text: str, key: str, value: Any) -> str:
    """Set one value of a scene file as ``--set KEY=VALUE`` would: "section.key" in [section], "$name" or a
    bare name in [params], "name" at the top; the line keeps its comment, a new key goes at the end of
    its table and a new table at the end of the file."""
    path = _scene_path(key)
    doc, _ = _parse(text)
    literal = _format(value, key)
    if len(path) == 1:
        _set_key(doc, path[0], _item(literal), key)
    else:
        _set_in_section(doc, path[0], path[1], _item(literal), key)
    out = _dump(doc, key)
    _check_written(out, path, literal, key)
    return out


def _check_written(out: str, path: Sequence[str], literal: str, what: str) -> None:
    """The written value reads back at its place (a guard on tomlkit's handling of unusual layouts)."""
    node: Any = tomllib.loads(out)
    for p in path:
        node = node.get(p) if isinstance(node, dict) else None
    if node != _read_back(literal):
        raise SceneError(f"{what}: cannot write this value keeping the file's layout (it would read back as "
                         f"{node!r}); the file is left as it is")


# --------------------------------------------------------------------------------------------------
# Animation files: [set]


def _set_name(path: tuple[str, ...]) -> str:
    """The [set] key of an override: "fractal.scale" (quoted in the file), a $param by its bare name."""
    return path[1] if path[0] == PARAMS else ".".join(path)


def set_animation_value(text: str, key: str, value: Any) -> str:
    """Write an override into an animation's [set] table (``"fractal.scale" = 2.1``, a $param as
    ``spin = 30``), replacing the value of the entry that already sets that key (quoted or bare, its
    comment kept), else adding it at the end of [set] (made at the end of the file if missing)."""
    path = _scene_path(key)
    doc, _ = _parse(text)
    literal = _format(value, key)
    table = _section(doc, SET, key)
    entries = table.keys() if isinstance(table, Table) else table.table.keys()
    matches = [k for k in entries if _quiet_path(k) == path]
    if not matches:
        matches = [_set_name(path)]
    for k in matches:
        _set_in_section(doc, SET, k, _item(literal), key)
    out = _dump(doc, key)
    for k in matches:
        _check_written(out, (SET, k), literal, key)
    return out


def remove_animation_value(text: str, key: str) -> str:
    """Drop the [set] entries that set ``key`` (however the key is written); the text is returned as it is
    when there is none."""
    doc, _ = _parse(text)
    path = _quiet_path(key)
    if SET not in doc:
        return text
    table = doc.item(SET)
    if not isinstance(table, (Table, InlineTable)):
        raise SceneError(f"[set] is written as dotted keys or in parts in this file: remove {key} by hand")
    wanted = key.strip() if isinstance(key, str) else key
    matches = [k for k in table.keys() if k == wanted or (path is not None and _quiet_path(k) == path)]
    if not matches:
        return text
    for k in matches:
        del table[k]
    return _dump(doc, str(key))


def animation_for_scene(scene_ref: str, name: str, frames: int = 48, fps: int | float = 24) -> str:
    """The text of a new animation file that starts from a scene file (``scene_ref``, relative to the
    animation), with a comment saying the studio made it, ready for [set], tracks and a camera path."""
    if hasattr(scene_ref, "__fspath__"):
        from pathlib import PurePath

        scene_ref = PurePath(scene_ref).as_posix()
    if not isinstance(scene_ref, str) or not scene_ref.strip():
        raise SceneError(f"the scene an animation starts from must be a file name, got {scene_ref!r}")
    if not isinstance(name, str) or not _NAME.match(name):
        raise SceneError(f"animation name must be a simple word (letters, digits, - and _), got {name!r}")
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= 1_000_000:
        raise SceneError(f"frames must be a whole number >= 1, got {frames!r}")
    if not _is_number(fps) or not 0 < fps <= 1000:
        raise SceneError(f"fps must be a number in (0, 1000], got {fps!r}")
    return (
        f"# {name}: made by the clbox studio from the scene below. Add overrides in [set], tracks as\n"
        f"# [[track]] tables and camera keys in [camera_path] (docs/animations.md).\n"
        f"name = {_toml_string(name)}\n"
        f"scene = {_toml_string(scene_ref)}\n"
        f"fps = {_number_text(fps, 'fps')}\n"
        f"frames = {frames}\n"
    )


# --------------------------------------------------------------------------------------------------
# Animation files: tracks and camera keys


def _length(data: dict[str, Any]) -> tuple[float, int | None]:
    """(fps, frame count or None) as load_animation reads them."""
    given, frames, dur = _positive(data.get("fps", 24)), data.get("frames"), _positive(data.get("duration"))
    fps = given if given is not None else 24.0
    if isinstance(frames, int) and not isinstance(frames, bool):
        return fps, frames
    if dur is not None:
        return fps, max(1, round(dur * fps))
    return fps, None


def _positive(v: Any) -> float | None:
    return float(v) if _is_number(v) and math.isfinite(v) and v > 0 else None


def _key_frame(entry: Any, fps: float) -> float | None:
    """A key's frame: [frame, value], { frame = .., .. } or { time = .., .. } (seconds, times fps)."""
    v = entry.unwrap() if hasattr(entry, "unwrap") else entry
    if isinstance(v, list) and len(v) == 2 and _is_number(v[0]):
        return float(v[0])
    if isinstance(v, dict) and ("frame" in v) != ("time" in v):
        f = v["frame"] if "frame" in v else v["time"]
        if _is_number(f):
            return float(f) * (fps if "time" in v else 1.0)
    return None


def _frames_of(keys: Array, fps: float, what: str) -> list[float]:
    out = []
    for i, entry in enumerate(keys):
        f = _key_frame(entry, fps)
        if f is None:
            raise SceneError(f"{what}: key {i + 1} ({entry.as_string().strip()}) has no frame: write "
                             f"[frame, value] or {{ frame = .., .. }}, then edit it here")
        out.append(f)
    return out


def _tracks(doc: TOMLDocument) -> AoT | None:
    if TRACK not in doc:
        return None
    found = doc.item(TRACK)
    if not isinstance(found, AoT):
        raise SceneError("track is not written as [[track]] tables in this file: the studio edits [[track]] tables")
    return found


def _find_track(doc: TOMLDocument, tkey: str, required: bool = True) -> tuple[int, Table] | None:
    """The [[track]] for a key (the last one, the one that wins, if the file has two)."""
    aot = _tracks(doc)
    tables = list(aot) if aot is not None else []
    hits = [i for i, t in enumerate(tables) if isinstance(t.get("key"), str)
            and (t.get("key") == tkey or _quiet_track_key(t.get("key")) == tkey)]
    if hits:
        return hits[-1], tables[hits[-1]]
    if not required:
        return None
    names = [str(t.get("key")) for t in tables]
    listed = f" (tracks: {', '.join(names)})" if names else " (the file has no tracks)"
    raise SceneError(f"no track for {tkey}{listed}{did_you_mean(tkey, names)}")


def _track_keys(table: Table, tkey: str) -> Array:
    keys = table.get("keys")
    if not isinstance(keys, Array):
        raise SceneError(f"track {tkey}: keys is not a list of [frame, value] pairs in this file")
    return keys


def _interpolation(spec: Any, what: str) -> str:
    from ..anim.interpolate import parse_interpolation
    from ..errors import ClboxError

    try:
        parse_interpolation(spec)
    except ClboxError as err:
        raise SceneError(f"{what}: {err}") from None
    return str(spec)


def _width(value: Any) -> int:
    value = value.unwrap() if hasattr(value, "unwrap") else value
    return len(value) if isinstance(value, (list, tuple)) else 0


def _shape(width: int) -> str:
    return "numbers" if width == 0 else f"lists of {width} numbers"


def _key_value(entry: Any) -> Any:
    v = entry.unwrap() if hasattr(entry, "unwrap") else entry
    return v[1] if isinstance(v, list) else v.get("value") if isinstance(v, dict) else None


def _move_index(frames, f, f2, what: str) -> int | None:
    """The index of the key a move takes from frame f to f2, or None when it stays where it is; a key
    already at f2 is an error."""
    i = _index(frames, f, what)
    if float(f2) == float(f):
        return None
    if float(f2) in frames:
        raise SceneError(f"{what}: cannot move the key at frame {_show(f)} to frame {_show(f2)}: "
                         f"there is a key at frame {_show(f2)} already")
    return i


def _index(frames: list[float], frame: float, what: str) -> int:
    if float(frame) not in frames:
        where = ", ".join(_show(f) for f in frames)
        raise SceneError(f"{what}: no key at frame {_show(frame)} (keys at {where})")
    return frames.index(float(frame))


def _element_comment(arr: Array, i: int) -> Any:
    """The comment on an array element's line (tomlkit keeps it with the element's group)."""
    try:
        return arr._value[arr._index_map[i]].comment
    except (AttributeError, KeyError, IndexError):
        return None


def _attach_comment(arr: Array, i: int, comment: Any) -> None:
    """Put a moved element's line comment back on it, where a line break follows it (else drop it)."""
    try:
        groups, gi = arr._value, arr._index_map[i]
    except (AttributeError, KeyError):
        return
    after = next((g for g in groups[gi + 1:] if g.indent is not None or g.value is not None), None)
    if groups[gi].comment is None and after is not None and after.indent is not None and "\n" in after.indent.s:
        if groups[gi].comma is None:
            groups[gi].comma = Whitespace(",")
        groups[gi].comment = comment


def _move_element(arr: Array, i: int, literal: str, frames: list[float], new_frame: float) -> None:
    """Replace element i by ``literal`` at the place ``new_frame`` sorts to, its line comment with it."""
    rest = frames[:i] + frames[i + 1:]
    j = bisect.bisect_left(rest, float(new_frame))
    if j == i:
        arr[i] = _item(literal)
        return
    comment = _element_comment(arr, i)
    del arr[i]
    arr.insert(j, _item(literal))
    if comment is not None:
        _attach_comment(arr, j, comment)


def _text(item: Any) -> str:
    return item.as_string().strip() if isinstance(item, Item) else _format(item, "value")


def _with_frame(entry: InlineTable, frame: int | float) -> str:
    """An inline-table key rewritten with ``frame = N`` first (a time = .. key becomes a frame key) and
    its other entries as written."""
    parts = [f"frame = {frame}"]
    parts += [f"{k.as_string().strip()} = {_text(v)}" for k, v in entry.value.body
              if k is not None and k.key not in ("frame", "time")]
    return "{ " + ", ".join(parts) + " }"


def upsert_track_key(text: str, key: str, frame: Any, value: Any, interpolation: str | None = None) -> str:
    """Key a value at a frame: the track's key at that frame gets the value, else [frame, value] goes in
    at its place in frame order; a missing track is made as a new [[track]] (interpolation "linear" unless
    given). ``interpolation`` given also sets an existing track's."""
    tkey = _track_key(key)
    doc, data = _parse(text)
    fps, length = _length(data)
    what = f"track {tkey}"
    f = _frame(frame, what, length)
    literal = _numeric(value, what)
    interp = _interpolation(interpolation, what) if interpolation is not None else None
    found = _find_track(doc, tkey, required=False)
    if found is None:
        table = tomlkit.table()
        table.append("key", _item(_toml_string(tkey)))
        table.append("interpolation", _item(_toml_string(interp or NEW_TRACK_INTERPOLATION)))
        table.append("keys", _item(f"[[{f}, {literal}]]"))
        if doc.body and not doc.as_string().endswith("\n\n"):
            table.trivia.indent = "\n"  # a blank line before the new [[track]], as before any other table
        aot = _tracks(doc)
        if aot is None:
            doc.append(TRACK, tomlkit.aot())
            aot = _tracks(doc)
            assert aot is not None
        aot.append(table)
        return _dump(doc, what)
    _, table = found
    keys = _track_keys(table, tkey)
    frames = _frames_of(keys, fps, what)
    width = _width(_read_back(literal))
    for other, entry in zip(frames, keys):
        have = _width(_key_value(entry))
        if other != float(f) and have != width:
            raise SceneError(f"{what}: frame {_show(f)}: the track's values are {_shape(have)}, got {literal}")
    if float(f) in frames:
        i = frames.index(float(f))
        entry = keys[i]
        if isinstance(entry, Array):
            entry[1] = _item(literal)
        elif isinstance(entry, InlineTable):
            entry["value"] = _item(literal)
    else:
        tables = bool(frames) and all(isinstance(e, InlineTable) for e in keys)
        new = f"{{ frame = {f}, value = {literal} }}" if tables else f"[{f}, {literal}]"
        keys.insert(bisect.bisect_left(frames, float(f)), _item(new))
    if interp is not None:
        _set_key(table, "interpolation", _item(_toml_string(interp)), what)
    return _dump(doc, what)


def delete_track_key(text: str, key: str, frame: Any) -> str:
    """Remove the track's key at a frame; the track's last key takes its [[track]] table with it."""
    tkey = _track_key(key)
    doc, data = _parse(text)
    fps, _ = _length(data)
    what = f"track {tkey}"
    f = _frame(frame, what)
    found = _find_track(doc, tkey)
    assert found is not None
    index, table = found
    keys = _track_keys(table, tkey)
    i = _index(_frames_of(keys, fps, what), f, what)
    if len(keys) == 1:
        return _drop_table(doc, TRACK, what, index)
    del keys[i]
    return _dump(doc, what)


def move_track_key(text: str, key: str, frame: Any, new_frame: Any) -> str:
    """Move the track's key at ``frame`` to ``new_frame`` (its value and line comment with it), keeping the
    keys in frame order; an error if ``new_frame`` has a key already."""
    tkey = _track_key(key)
    doc, data = _parse(text)
    fps, length = _length(data)
    what = f"track {tkey}"
    f = _frame(frame, what)
    f2 = _frame(new_frame, what, length)
    found = _find_track(doc, tkey)
    assert found is not None
    keys = _track_keys(found[1], tkey)
    frames = _frames_of(keys, fps, what)
    i = _move_index(frames, f, f2, what)
    if i is None:
        return text
    entry = keys[i]
    if isinstance(entry, InlineTable):
        literal = _with_frame(entry, f2)
    else:
        literal = f"[{f2}, {_text(entry[1])}]"
    _move_element(keys, i, literal, frames, f2)
    return _dump(doc, what)


def set_track_interpolation(text: str, key: str, interpolation: str) -> str:
    """Set a track's interpolation (a name parse_interpolation knows: "linear", "ease-in-out",
    "cubic-bezier(0.25, 0.1, 0.25, 1)" ...)."""
    tkey = _track_key(key)
    doc, _ = _parse(text)
    what = f"track {tkey}"
    interp = _interpolation(interpolation, what)
    found = _find_track(doc, tkey)
    assert found is not None
    _set_key(found[1], "interpolation", _item(_toml_string(interp)), what)
    return _dump(doc, what)


def _camera_keys(doc: TOMLDocument, required: bool = True) -> tuple[Table, Array] | None:
    if CAMERA not in doc:
        if required:
            raise SceneError("camera_path: the file has no camera path")
        return None
    table = doc.item(CAMERA)
    if not isinstance(table, Table) or table.is_super_table():
        raise SceneError("camera_path is not written as a [camera_path] table in this file: the studio edits "
                         "[camera_path] tables")
    keys = table.get("keys")
    if not isinstance(keys, Array):
        raise SceneError("camera_path: keys is not a list of { frame = .., eye = [..], .. } tables in this file")
    return table, keys


def _vec3(v: Any, name: str, what: str) -> str:
    v = _native(v)
    if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(_is_number(_native(x)) for x in v):
        raise SceneError(f"{what}: {name} must be 3 numbers, got {v!r}")
    return _format(v, f"{what} {name}")


def upsert_camera_key(text: str, frame: Any, eye: Any, target: Any, up: Any = None) -> str:
    """Key the camera at a frame: the key at that frame is rewritten, else a new
    ``{ frame = N, eye = [..], target = [..], up = [..] }`` goes in at its place in frame order (one a
    line in a new [camera_path], made at the end of the file if missing). ``up`` None leaves it out:
    the scene's camera.up."""
    doc, data = _parse(text)
    fps, length = _length(data)
    f = _frame(frame, "camera_path", length)
    what = f"camera_path frame {_show(f)}"
    vecs = {"eye": _vec3(eye, "eye", what), "target": _vec3(target, "target", what)}
    if up is not None:
        vecs["up"] = _vec3(up, "up", what)
    if _read_back(vecs["eye"]) == _read_back(vecs["target"]):
        raise SceneError(f"{what}: eye and target are the same point")
    found = _camera_keys(doc, required=False)
    new = "{ " + ", ".join([f"frame = {f}", *(f"{k} = {v}" for k, v in vecs.items())]) + " }"
    if found is None:
        table = tomlkit.table()
        table.append("keys", _item(f"[\n  {new},\n]"))
        doc.append(CAMERA, table)
        return _dump(doc, what)
    _, keys = found
    frames = _frames_of(keys, fps, "camera_path")
    if float(f) in frames:
        i = frames.index(float(f))
        entry = keys[i]
        if not isinstance(entry, InlineTable):
            raise SceneError(f"{what}: the key is not an inline table in this file")
        # rewritten in place (its line comment stays); a key written in seconds keeps its time = ..
        first = f"time = {_text(entry.item('time'))}" if "time" in entry else f"frame = {f}"
        parts = [first, *(f"{k} = {v}" for k, v in vecs.items())]
        parts += [f"{k.as_string().strip()} = {_text(v)}" for k, v in entry.value.body
                  if k is not None and k.key not in ("frame", "time", "eye", "target", "up")]
        keys[i] = _item("{ " + ", ".join(parts) + " }")
    else:
        keys.insert(bisect.bisect_left(frames, float(f)), _item(new))
    return _dump(doc, what)


def delete_camera_key(text: str, frame: Any) -> str:
    """Remove the camera key at a frame; the last key takes the [camera_path] table with it."""
    doc, data = _parse(text)
    fps, _ = _length(data)
    f = _frame(frame, "camera_path")
    found = _camera_keys(doc)
    assert found is not None
    _, keys = found
    i = _index(_frames_of(keys, fps, "camera_path"), f, "camera_path")
    if len(keys) == 1:
        return _drop_table(doc, CAMERA, "camera_path")
    del keys[i]
    return _dump(doc, "camera_path")


def move_camera_key(text: str, frame: Any, new_frame: Any) -> str:
    """Move the camera key at ``frame`` to ``new_frame`` (error if that frame has a key), in frame order."""
    doc, data = _parse(text)
    fps, length = _length(data)
    f = _frame(frame, "camera_path")
    f2 = _frame(new_frame, "camera_path", length)
    found = _camera_keys(doc)
    assert found is not None
    _, keys = found
    frames = _frames_of(keys, fps, "camera_path")
    i = _move_index(frames, f, f2, "camera_path")
    if i is None:
        return text
    entry = keys[i]
    if not isinstance(entry, InlineTable):
        raise SceneError(f"camera_path frame {_show(f)}: the key is not an inline table in this file")
    _move_element(keys, i, _with_frame(entry, f2), frames, f2)
    return _dump(doc, "camera_path")


# --------------------------------------------------------------------------------------------------
# The timeline a UI shows


def _list(v: Any) -> list[Any]:
    return v if isinstance(v, list) else []


def _json_frame(f: float) -> int | float:
    return int(f) if float(f).is_integer() else float(f)


def timeline(text: str) -> dict[str, Any]:
    """What an animation file keys, JSON-ready for a timeline: {"tracks": [{"key", "interpolation",
    "extend", "frames", "values"}], "camera": {"frames", "interpolation", "extend"} or None, "frames": N or
    None, "fps": ..}. Read as load_animation reads it (defaults: monotone, hold; time keys in frames);
    keys it cannot read are left out (the loader names them)."""
    from ..anim.interpolate import DEFAULT_SHAPE_INTERPOLATION

    data = _plain(text)
    fps, length = _length(data)
    tracks = []
    for t in _list(data.get(TRACK)):
        if not isinstance(t, dict):
            continue
        keys = _list(t.get("keys"))
        pairs = [(f, _key_value(k)) for k in keys if (f := _key_frame(k, fps)) is not None]
        tracks.append({
            "key": t.get("key"),
            "interpolation": t.get("interpolation", DEFAULT_SHAPE_INTERPOLATION),
            "extend": t.get("extend", "hold"),
            "frames": [_json_frame(f) for f, _ in pairs],
            "values": [v for _, v in pairs],
        })
    camera = None
    spec = data.get(CAMERA)
    if isinstance(spec, dict):
        frames = [f for k in _list(spec.get("keys")) if (f := _key_frame(k, fps)) is not None]
        camera = {"frames": [_json_frame(f) for f in frames], "interpolation": CAMERA_INTERPOLATION,
                  "extend": CAMERA_EXTEND}
    raw_fps = data.get("fps", 24)
    return {"tracks": tracks, "camera": camera, "frames": length,
            "fps": raw_fps if _is_number(raw_fps) else fps}
