"""Scene and animation files' fuzzing kit: random documents, mutations of the shipped files, the oracle.

Shared by the pytest run (``tests/test_fuzz_files.py``, small budget), the long-budget targets
(``fuzz_files.py`` with Hypothesis, ``atheris_files.py`` with libFuzzer) and the replay of
``corpus_files/``. Generators are driven by a ``random.Random`` so Hypothesis, atheris and plain
seeds can all drive them (as in ``dslfuzz.py``).

An input is a ``Case``: the bytes of one scene or animation file. The oracle (``check``) writes it
into an empty work folder beside the fixtures an animation may name (``scene.toml``, a tiny 2D scene,
and a copy of ``animations/paper/``), and then, with that folder as the current directory:

* scenes: ``load_scene`` (and ``scene_from_text`` when the bytes are UTF-8);
* animations: ``load_animation``, ``scene_at`` on a few frames, ``plan(anim, output=...)``;

each either succeeds or raises a ``ClboxError`` whose first line names a file of the work folder
(the input, or a scene it references) at a line and column (the key's), or a frame; nothing else
(no TypeError, KeyError, RecursionError, OverflowError, ...), and no file is written. Animations
longer than MAX_FRAMES are skipped. ``check_cli`` does the same through ``clbox animate FILE
--dry-run --no-estimate`` / ``clbox render FILE`` (exit code, ``error:`` on stderr, no traceback).
"""
from __future__ import annotations

import datetime
import json
import math
import os
import random
import re
import shutil
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ANIMATIONS = ROOT / "animations"

# The tiny 2D scene animations in the corpus name (fast: no 3D defaults to check).
TINY_SCENE = ('[fractal]\ndim = 2\nshape = "circle($r)"\nmin_shape = "circle(0.5)"\n[params]\nr = 1.0\n'
              "[render]\nwidth = 8\nheight = 8\n")
MAX_FRAMES_CHECKED = 3  # scene_at on this many frames (load_animation already checks all of them)
# Longer animations are skipped: load_animation validates every frame's scene (about 2 ms each), so a
# valid frames = 999999 takes half an hour. Slow by design, not a crash (and a fuzzer finds it at once).
MAX_FRAMES = 1000


@dataclass
class Case:
    kind: str  # "scene" or "animation"
    data: bytes  # the file, exactly
    how: str = ""  # what made it (for reports)

    @property
    def name(self) -> str:
        return "s.toml" if self.kind == "scene" else "anim.toml"


# ---------------------------------------------------------------------------------------------
# seeds: the shipped files

@cache
def scene_seeds() -> dict[str, str]:
    return {p.name: p.read_text(encoding="utf-8") for p in sorted((ANIMATIONS / "paper").glob("*.toml"))}


@cache
def animation_seeds() -> dict[str, str]:
    return {p.name: p.read_text(encoding="utf-8") for p in sorted(ANIMATIONS.glob("*.toml"))}


@cache
def _template() -> dict:
    """Every scene section and key with a value of its type (fig3d's resolved scene)."""
    from clbox.scene.loader import load_scene

    return load_scene(ANIMATIONS / "paper" / "fig3d.toml").to_dict()


def _numeric_keys() -> list[str]:
    return [f"{s}.{k}" for s, t in _template().items() if isinstance(t, dict)
            for k, v in t.items() if not isinstance(v, (bool, str))]


# ---------------------------------------------------------------------------------------------
# values

BIG_ARRAY = 100_000  # elements of an "enormous array"

# Values a mutation may put anywhere: wrong types, extremes, unicode, empty containers.
WEIRD = [0, -1, 1, 2, 3, 4, 5, 0.5, -0.0, 5e-324, 1e-308, 1e308, -1e308, 2**63 - 1, 2**63, -(2**63) - 1, 2**64,
         10**400, math.inf, -math.inf, math.nan, "", "x", "ratio", "cube(1)", "circle($r)", "$r", "\u00e9",
         "\U0001F600", "\x00", "\u202e", "a" * 300, True, False, [], [1], [1, 2], [0, 0, 0], [1e308, -1e308, 1e308],
         [[1, 2]], ["x"], [True], {}, {"a": 1}, {"dim": 3}, datetime.date(1979, 5, 27),
         datetime.datetime(1979, 5, 27, 7, 32), datetime.time(7, 32)]
# Keys a mutation may add: unknown, unicode, empty, near-misses of real ones.
ODD_KEYS = ["", " ", "\u00e9", "\U0001F600", "sc\u00e4le", "fractal", "dim", "scene", "track", "x.y", "$r", "__class__",
            "to_dict", "keys", "key", "fsp", "frame", "a" * 200]
# Value texts a text mutation may write after "key = " (some are not TOML: a syntax error is fine).
WEIRD_TEXT = ["1e308", "-1e308", "1e999", "9223372036854775808", "-9223372036854775809", "1" + "0" * 400, "inf",
              "-inf", "nan", "+nan", "-0.0", "0x7fffffffffffffff", "true", '""', '"x"', '"\\u0000"', '"\U0001F600"',
              "[]", "{}", "[[]]", "[1, 2, 3]", '{ a = 1 }', "1979-05-27", "07:32:00", "= 1", "", "[", '"', "'''",
              "[" * 400 + "]" * 400, "{a=" * 300 + "1" + "}" * 300, "[" + ", ".join(["1.5"] * 2000) + "]"]


def deep(n: int, leaf=1):
    """n nested one-element arrays: RecursionError bait for the TOML parser and every walker."""
    v = leaf
    for _ in range(n):
        v = [v]
    return v


def weird_value(r: random.Random):
    k = r.random()
    if k < 0.03:
        return deep(r.choice([50, 200, 400, 1000]))
    if k < 0.05:
        return [r.choice([1.0, 1e308, 0])] * r.choice([4, 1000, BIG_ARRAY])
    if k < 0.07:
        return {r.choice(ODD_KEYS): weird_value(r)}
    return r.choice(WEIRD)


# ---------------------------------------------------------------------------------------------
# writing TOML (for documents built as dicts)

_BARE = re.compile(r"[A-Za-z0-9_-]+\Z")


def _key(k: str) -> str:
    return k if _BARE.match(k) else _string(k)


def _string(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def lit(v, _depth: int = 0) -> str:
    """A TOML value. A run of one-element arrays (``deep(n)``) is written without recursion; other
    nesting past 100 levels is cut off (the writer's own limit, not the loader's)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (datetime.date, datetime.time)):
        return v.isoformat()
    if _depth > 100:
        return "1"
    if isinstance(v, (list, tuple)):
        run, inner = 0, v
        while isinstance(inner, list) and len(inner) == 1 and isinstance(inner[0], list):
            run, inner = run + 1, inner[0]
        if run > 20:
            return "[" * run + lit(inner, _depth + 1) + "]" * run
        return "[" + ", ".join(lit(x, _depth + 1) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {lit(x, _depth + 1)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dump(doc: dict) -> str:
    """A document as TOML: scalars first, then [tables] and [[arrays of tables]] (sub-tables inline)."""
    head, body = [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            body.append(f"\n[{_key(k)}]")
            body += [f"{_key(kk)} = {lit(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for t in v:
                body.append(f"\n[[{_key(k)}]]")
                body += [f"{_key(kk)} = {lit(vv)}" for kk, vv in t.items()]
        else:
            head.append(f"{_key(k)} = {lit(v)}")
    return "\n".join(head + body) + "\n"


# ---------------------------------------------------------------------------------------------
# random documents, from the schema

SHAPES = {2: ["circle($r)", "square(1)", "squircle(0.5, 0.7)", "circle(1) | square(0.8)"],
          3: ["cube(2.528)", "sphere(1.5)", "rotate(cube(2.5), y=$spin)", "octahedron(2)"],
          4: ["hypercube(2)", "hypersphere(1.2)", "hypersphere(2) & hypercube(2)"]}
MIN_SHAPES = {2: "circle(0.5)", 3: "ball(1.5)", 4: "hypersphere(1.1)"}


def _plausible(r: random.Random, default, dim: int):
    """A value near the key's default (its type, sometimes its dimension), else a weird one."""
    if r.random() < 0.2:
        return weird_value(r)
    if isinstance(default, bool):
        return r.random() < 0.5
    if isinstance(default, int):
        return r.choice([default, default + 1, max(1, default // 2), 0, 1])
    if isinstance(default, float):
        return r.choice([default, default * 1.5, -default, 0.0, 1.0])
    if isinstance(default, (list, tuple)):
        n = dim if r.random() < 0.5 and len(default) in (2, 3, 4) else len(default)
        return [round(r.uniform(-3, 3), 3) for _ in range(n)]
    return default


def random_scene(r: random.Random) -> dict:
    tpl = _template()
    dim = r.choice([2, 3, 4])
    doc: dict = {}
    if r.random() < 0.3:
        doc["name"] = r.choice(["s", "x-1", weird_value(r)])
    if r.random() < 0.1:
        doc["scene"] = r.choice(["paper/fig3d.toml", "s.toml", "nope.toml", "", "\x00", "a" * 5000, 3])
    fr = {"dim": dim if r.random() < 0.9 else weird_value(r)}
    if r.random() < 0.8:
        fr["shape"], fr["min_shape"] = r.choice(SHAPES[dim]), MIN_SHAPES[dim]
    for section in [s for s, t in tpl.items() if isinstance(t, dict)]:
        if r.random() < (0.9 if section == "fractal" else 0.35):
            table = fr if section == "fractal" else {}
            keys = list(tpl[section]) or ["r", "spin"]
            for k in r.sample(keys, r.randint(0, min(4, len(keys)))):
                table.setdefault(k, _plausible(r, tpl[section].get(k, 1.0), dim))
            if r.random() < 0.05:
                table[r.choice(ODD_KEYS)] = weird_value(r)
            doc[section] = table
    shape = fr.get("shape")
    if isinstance(shape, str) and ("$r" in shape or "$spin" in shape):
        doc.setdefault("params", {}).update({"r": 1.0, "spin": 0.0} if r.random() < 0.9 else {})
    if r.random() < 0.05:
        doc[r.choice(ODD_KEYS)] = weird_value(r)
    return doc


def _track_key(r: random.Random) -> str:
    return r.choice(["$r", "$spin", "$nope", "fractal.scale", "view.width", "view.center", "camera.eye",
                     "render.width", "slice.w", "fractal.shape", "render.precision", "fractal.nope", "nope",
                     "", "$", "fractal.dim", r.choice(_numeric_keys())])


def random_keys(r: random.Random, frames: int, width: int) -> list:
    """Key frames: usually in range and increasing; sometimes out of order, repeated, out of range."""
    n = r.choice([1, 2, 2, 3, 4])
    xs = sorted(r.sample(range(max(frames, n)), n))
    k = r.random()
    if k < 0.1:
        xs.reverse()
    elif k < 0.2:
        xs.append(xs[-1])
    elif k < 0.25:
        xs[-1] = r.choice([frames, -1, 1e308, 2**63, math.nan, 0.5])

    def value():
        if r.random() < 0.1:
            return weird_value(r)
        if width:
            return [round(r.uniform(-2, 2), 3) for _ in range(width)]
        return round(r.uniform(0.2, 3), 3)
    out = []
    for x in xs:
        if r.random() < 0.2:
            out.append({"time": x / 24 if isinstance(x, int) else x, "value": value()})
        elif r.random() < 0.05:
            out.append(weird_value(r))
        else:
            out.append([x, value()])
    return out


def random_animation(r: random.Random) -> dict:
    from clbox.anim.interpolate import EXTEND_MODES, INTERPOLATION_NAMES

    frames = r.choice([1, 2, 3, 5, 8])
    doc: dict = {"name": r.choice(["a", "anim", "x_1"]) if r.random() < 0.9 else weird_value(r)}
    k = r.random()
    if k < 0.5:
        doc["scene"] = "scene.toml"
    elif k < 0.8:
        doc["scene"] = "paper/" + r.choice(sorted(scene_seeds()))
    else:
        doc["scene"] = random_scene(r) if k < 0.95 else weird_value(r)
    doc["fps"] = r.choice([24, 30, 12.5]) if r.random() < 0.85 else weird_value(r)
    if r.random() < 0.85:
        doc["frames"] = frames
    else:
        doc["duration"] = r.choice([0.1, 0.25, frames / 24]) if r.random() < 0.5 else weird_value(r)
    if r.random() < 0.3:
        doc["set"] = {r.choice(["fractal.shape", "spin", "r", "view.width", "render.width", "fractal.scale",
                                r.choice(ODD_KEYS)]): r.choice(["rotate(cube(2.5), z=$spin)", 1.0, weird_value(r)])}
    if r.random() < 0.1:
        doc["output"] = r.choice(["out/f.%04d.png", "f.####.exr", "f.png", "%0999d.png", "\x00%04d.png", 3])
    if r.random() < 0.1:
        doc["preview_every"] = r.choice([1, 4, weird_value(r)])
    tracks = []
    for _ in range(r.choice([0, 1, 1, 2, 3])):
        key = _track_key(r)
        width = {"view.center": 2, "camera.eye": 3}.get(key, 0)
        t = {"key": key, "keys": random_keys(r, frames, width)}
        if r.random() < 0.6:
            t["interpolation"] = r.choice(list(INTERPOLATION_NAMES) + ["catmull-rom(0.5)", "cubic-bezier(0.2, 1e308, 1, 1)",
                                                                      "linaer", "catmull-rom(1e999)", weird_value(r)])
        if r.random() < 0.3:
            t["extend"] = r.choice(list(EXTEND_MODES) + [weird_value(r)])
        if r.random() < 0.2:
            t["angle"] = r.choice([True, False, weird_value(r)])
        if r.random() < 0.05:
            t[r.choice(ODD_KEYS)] = weird_value(r)
        tracks.append(t)
    if tracks:
        doc["track"] = tracks if r.random() < 0.95 else weird_value(r)
    if r.random() < 0.15:
        cam = []
        for x in random_keys(r, frames, 3):
            f = x[0] if isinstance(x, list) and x else 0
            key = {"frame": f, "eye": [r.uniform(-3, 3) for _ in range(3)], "target": [0.0, 0.0, 0.0]}
            if r.random() < 0.5:
                key["up"] = r.choice([[0, 1, 0], [0, 0, 0], [1, 0, 0], weird_value(r)])
            if r.random() < 0.1:
                key[r.choice(["eye", "target", "frame", "time"])] = weird_value(r)
            cam.append(key)
        doc["camera_path"] = {"keys": cam} if r.random() < 0.9 else weird_value(r)
    return doc


# ---------------------------------------------------------------------------------------------
# mutations

def _paths(node, prefix=()):
    """Every (path, value) inside a parsed document (not into huge arrays or deep nesting)."""
    yield prefix, node
    if len(prefix) > 8:
        return
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list) and len(node) <= 64:
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _set(doc, path, value):
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def nudge(node, path: tuple, r: random.Random):
    """A change a user might make on purpose, often still valid: a number scaled, a flag flipped,
    another interpolation or extend mode (so that a good share of mutants load and get planned)."""
    from clbox.anim.interpolate import EXTEND_MODES, INTERPOLATION_NAMES

    if isinstance(node, bool):
        return not node
    if isinstance(node, (int, float)) and abs(node) < 1e300:  # not inf, nan or 10**400
        v = node * r.choice([0.5, 0.9, 1.1, 2.0]) + r.choice([0, 1])
        return round(v) if isinstance(node, int) else v
    if path and path[-1] == "interpolation":
        return r.choice(INTERPOLATION_NAMES + ("catmull-rom(0.5)", "cubic-bezier(0.1, 0.7, 0.9, 0.2)"))
    if path and path[-1] == "extend":
        return r.choice(EXTEND_MODES)
    if isinstance(node, list) and node and all(isinstance(x, (int, float)) for x in node):
        return [nudge(x, (), r) for x in node]
    return node


def mutate_doc(doc: dict, r: random.Random) -> tuple[dict, str]:
    """One structural change at a random place: a wrong type, an extreme value, a deleted or unknown
    key, an empty table, a string for a table, deep nesting, keys reversed / repeated, a bogus track key."""
    paths = [p for p, _ in _paths(doc) if p]
    if not paths:
        doc[r.choice(ODD_KEYS)] = weird_value(r)
        return doc, "add to empty"
    path = r.choice(paths)
    node = doc
    for p in path:
        node = node[p]
    k = r.random()
    if k < 0.25:
        _set(doc, path, nudge(node, path, r))
        how = "nudge"
    elif k < 0.5:
        _set(doc, path, weird_value(r))
        how = "replace"
    elif k < 0.57:
        parent = doc
        for p in path[:-1]:
            parent = parent[p]
        del parent[path[-1]]
        how = "delete"
    elif k < 0.64 and isinstance(node, dict):
        node[r.choice(ODD_KEYS + list(node))] = weird_value(r)
        how = "add key"
    elif k < 0.72 and isinstance(node, list) and len(node) > 1:
        r.choice([node.reverse, lambda: node.append(node[0]), lambda: node.insert(0, node[-1]),
                  lambda: r.shuffle(node)])()
        how = "reorder"
    elif k < 0.8 and isinstance(node, (dict, list)):
        _set(doc, path, r.choice([{}, [], "x", 0, {"keys": []}]))
        how = "empty / string for a table"
    elif k < 0.85:
        _set(doc, path, deep(r.choice([30, 300, 1000]), node if not isinstance(node, (dict, list)) else 1))
        how = "deep"
    elif k < 0.9 and path[-1] == "key":
        _set(doc, path, _track_key(r))
        how = "track key"
    elif k < 0.95 and isinstance(node, (int, float)) and not isinstance(node, bool):
        _set(doc, path, r.choice([float(node) * 1e300 if abs(node) < 1e300 else -node, -node, 2**63, 2**63 - 1,
                                  -(2**63) - 1]))
        how = "scale number"
    else:
        number = isinstance(node, (int, float))  # a string 1000 times, a container only twice: no blow-up
        _set(doc, path, [node] * (r.choice([2, 1000, BIG_ARRAY] if number else [2, 1000]) if not
                                  isinstance(node, (list, dict)) else 2))
        how = "repeat"
    return doc, f"{how} at {'.'.join(map(str, path))}"


_KV = re.compile(r"^(\s*[^#=\[\s][^=]*?=\s*)(.*)$")


def mutate_text(text: str, r: random.Random) -> tuple[str, str]:
    """Line-level damage: a value replaced by weird text, lines deleted / repeated / swapped, odd keys
    or headers inserted, truncation, stray characters."""
    lines = text.split("\n")
    i = r.randrange(len(lines))
    k = r.random()
    if k < 0.45:
        kv = [j for j, ln in enumerate(lines) if _KV.match(ln)]
        if kv:
            i = r.choice(kv)
            m = _KV.match(lines[i])
            lines[i] = m.group(1) + r.choice(WEIRD_TEXT)
            return "\n".join(lines), f"value on line {i + 1}"
    if k < 0.55:
        del lines[i]
        return "\n".join(lines), f"delete line {i + 1}"
    if k < 0.65:
        lines.insert(i, lines[i])
        return "\n".join(lines), f"repeat line {i + 1}"
    if k < 0.72:
        j = r.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
        return "\n".join(lines), f"swap lines {i + 1} and {j + 1}"
    if k < 0.85:
        new = r.choice([f"{_key(r.choice(ODD_KEYS))} = {r.choice(WEIRD_TEXT)}", "[fractal]", "[[track]]", "[set]",
                        "[scene]", "[camera_path]", "[params]", "[[fractal]]", f"[{_key(r.choice(ODD_KEYS))}]",
                        'key = "$nope"', "keys = [[3, 1.0], [1, 2.0]]", "keys = [[0, 1.0], [0, 2.0]]"])
        lines.insert(i, new)
        return "\n".join(lines), f"insert {new[:40]!r} at line {i + 1}"
    if k < 0.92:
        cut = r.randrange(len(text) + 1)
        return text[:cut], f"truncate at {cut}"
    pos = r.randrange(len(text) + 1)
    c = r.choice(["\x00", "\r", "\ufeff", "\u2028", '"', "'", "[", "]", "=", "#", "\\", "\x7f", "\U0001F600"])
    return text[:pos] + c + text[pos:], f"insert {c!r} at {pos}"


def _shrink_frames(doc: dict) -> None:
    """Keep an animation short (load_animation validates every frame): keys scaled into 6 frames."""
    n = doc.get("frames")
    if isinstance(n, int) and not isinstance(n, bool) and n > 6:
        doc["frames"] = 6
        for t in doc.get("track", []) if isinstance(doc.get("track"), list) else []:
            for key in t.get("keys", []) if isinstance(t, dict) and isinstance(t.get("keys"), list) else []:
                if isinstance(key, list) and key and isinstance(key[0], (int, float)) and not isinstance(key[0], bool):
                    key[0] = round(key[0] * 5 / (n - 1))
        cam = doc.get("camera_path")
        for key in cam.get("keys", []) if isinstance(cam, dict) and isinstance(cam.get("keys"), list) else []:
            if isinstance(key, dict) and isinstance(key.get("frame"), int):
                key["frame"] = round(key["frame"] * 5 / (n - 1))


def mutant(r: random.Random, kind: str) -> Case:
    """A shipped file, damaged: structurally (parse, change, write back) or as text, 1-3 times."""
    seeds = scene_seeds() if kind == "scene" else animation_seeds()
    name = r.choice(sorted(seeds))
    text = seeds[name]
    hows = [name]
    if r.random() < 0.6:
        doc = tomllib.loads(text)
        if kind == "animation":
            _shrink_frames(doc)
        for _ in range(r.choice([1, 1, 2, 3])):
            doc, how = mutate_doc(doc, r)
            hows.append(how)
        text = dump(doc)
    else:
        if kind == "animation":
            doc = tomllib.loads(text)
            _shrink_frames(doc)
            text = dump(doc)
        for _ in range(r.choice([1, 1, 2])):
            text, how = mutate_text(text, r)
            hows.append(how)
    return Case(kind, text.encode("utf-8", "surrogatepass"), "; ".join(hows))


def random_case(r: random.Random, kind: str | None = None) -> Case:
    """One input: a mutant of a shipped file (half), else a random document: as built (25%), changed
    structurally (15%) or damaged as text (10%)."""
    kind = kind or r.choice(["scene", "animation"])
    k = r.random()
    if k < 0.5:
        return mutant(r, kind)
    doc = random_scene(r) if kind == "scene" else random_animation(r)
    how = "random"
    if k < 0.65:
        doc, how = mutate_doc(doc, r)
        how = f"random; {how}"
    text = dump(doc)
    if k > 0.9:
        text, h = mutate_text(text, r)
        how += f"; {h}"
    return Case(kind, text.encode("utf-8", "surrogatepass"), how)


# ---------------------------------------------------------------------------------------------
# the oracle

class OracleFailure(AssertionError):
    """The input broke the files' promise (see the module docstring)."""


def prepare(workdir: Path, case: Case) -> Path:
    """The work folder: the input and the files it may name. Returns the input's path."""
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "scene.toml").write_text(TINY_SCENE, encoding="utf-8")
    paper = workdir / "paper"
    if not paper.exists():  # the paper scenes where animations name them, and beside the input (as a
        shutil.copytree(ANIMATIONS / "paper", paper)  # scene mutant's scene = "fig5c.toml" names them)
        for p in paper.glob("*.toml"):
            shutil.copy(p, workdir / p.name)
    path = workdir / case.name
    path.write_bytes(case.data)
    return path


def snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in d.rglob("*") if p.is_file()}


def _plan():
    try:
        from clbox.anim.frames import plan
    except ImportError:  # before the jobs layer: plan lived in anim.sequence
        from clbox.anim.sequence import plan
    return plan


def _message_problem(err: BaseException, names: list[str]) -> str | None:
    """None if the first line is located: FILE:LINE:COL: (at the key), FILE: frame N: (a track made that
    frame invalid), FILE: not valid TOML: ... (at line N ...), or 'cannot read ... FILE: ...'."""
    first = str(err).split("\n")[0]
    for n in names:
        if first.startswith(n + ":"):
            rest = first[len(n) + 1:]
            if re.match(r"\d+:\d+: \S", rest) or re.match(r" (frame \d+|not valid TOML): ", rest):
                return None
            return f"the message names the file but no line, column or frame: {first[:300]!r}"
        if first.startswith("cannot read") and n in first:
            return None
    return f"the message does not name the file: {first[:300]!r}"


def too_long(case: Case) -> bool:
    """An animation of more than MAX_FRAMES frames (as far as a plain TOML read can tell)."""
    try:
        doc = tomllib.loads(case.data.decode("utf-8"))
        n, dur, fps = doc.get("frames"), doc.get("duration"), doc.get("fps", 24)
        if isinstance(n, int) and not isinstance(n, bool):
            return n > MAX_FRAMES
        return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (dur, fps)) and \
            dur * fps > MAX_FRAMES
    except Exception:  # noqa: BLE001 - not readable here: the loader will say why
        return False


def check(case: Case, workdir: Path) -> str:
    """Run the oracle on one input in workdir (created, reused between calls): 'accepted',
    'rejected', or 'skipped' (an animation longer than MAX_FRAMES). Raises OracleFailure."""
    from clbox.errors import ClboxError

    if case.kind == "animation" and too_long(case):
        return "skipped"
    path = prepare(workdir, case)
    before = snapshot(workdir)
    names = [str(p) for p in workdir.rglob("*.toml")]
    old = os.getcwd()
    os.chdir(workdir)
    try:
        if case.kind == "scene":
            from clbox.scene.loader import load_scene, scene_from_text

            load_scene(path)
            try:
                text = case.data.decode("utf-8")
            except UnicodeDecodeError:
                text = None
            if text is not None:
                scene_from_text(text, str(path))
        else:
            from clbox.anim.animation import load_animation

            anim = load_animation(path)
            for i in sorted({0, anim.frames // 2, anim.frames - 1})[:MAX_FRAMES_CHECKED]:
                anim.scene_at(i)
            _plan()(anim, output=str(workdir / "f.%04d.png"))
        outcome = "accepted"
    except ClboxError as err:
        problem = _message_problem(err, names)
        if problem:
            raise OracleFailure(f"{case.kind} ({case.how}): {problem}") from err
        outcome = "rejected"
    except (KeyboardInterrupt, OracleFailure):
        raise
    except BaseException as exc:  # noqa: BLE001 - anything but ClboxError is the bug
        raise OracleFailure(f"{case.kind} ({case.how}): {type(exc).__name__} instead of ClboxError: "
                            f"{str(exc)[:300]}") from exc
    finally:
        os.chdir(old)
    written = set(snapshot(workdir)) ^ set(before)
    if written:
        raise OracleFailure(f"{case.kind} ({case.how}): files written: {sorted(written)[:5]}")
    return outcome


def _library_accepts(case: Case, path: Path, overrides: list[str]) -> bool:
    from clbox.anim.animation import load_animation
    from clbox.errors import ClboxError
    from clbox.scene.loader import load_scene

    try:
        load_scene(path, overrides) if case.kind == "scene" else load_animation(path)
    except ClboxError:
        return False
    return True


def check_cli(case: Case, workdir: Path) -> int | None:
    """The same input through the CLI: animate FILE --dry-run --no-estimate, or render FILE -o out/x.png
    --size 8x8 for a scene the loader rejects even at that size (one it accepts would render: skipped,
    None). It exits 0 where the library accepts, else non-zero with 'error:' on stderr; never a
    traceback, never a file written. Returns the exit code."""
    from click.testing import CliRunner

    from clbox.cli import cli

    if case.kind == "animation" and too_long(case):
        return None
    path = prepare(workdir, case)
    before = snapshot(workdir)
    if case.kind == "scene":
        args = ["render", case.name, "-o", "out/x.png", "--size", "8x8", "-q"]
    else:
        args = ["animate", case.name, "--dry-run", "--no-estimate"]
    old = os.getcwd()
    os.chdir(workdir)
    try:
        expect_failure = not _library_accepts(case, path, ["render.width=8", "render.height=8"])
        if case.kind == "scene" and not expect_failure:
            return None
        result = CliRunner().invoke(cli, args, catch_exceptions=True)
    finally:
        os.chdir(old)
    where = f"clbox {' '.join(args)} ({case.how})"
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise OracleFailure(f"{where}: {type(result.exception).__name__}: {result.exception}")
    if "Traceback" in result.output:
        raise OracleFailure(f"{where}: a traceback:\n{result.output[-2000:]}")
    if (result.exit_code != 0) != expect_failure:
        raise OracleFailure(f"{where}: exit code {result.exit_code}, expected "
                            f"{'a failure' if expect_failure else 'success'}:\n{result.output[-2000:]}")
    if result.exit_code != 0 and "error:" not in result.stderr:
        raise OracleFailure(f"{where}: exit code {result.exit_code} without 'error:' on stderr:\n{result.output[-2000:]}")
    written = set(snapshot(workdir)) ^ set(before)
    if written:
        raise OracleFailure(f"{where}: files written: {sorted(written)[:5]}")
    return result.exit_code
