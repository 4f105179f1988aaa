"""Animation files: a scene, a frame count and tracks that move any numeric scene key or $param.

Everything is validated before any frame renders, with messages naming the file, line and key;
``Animation.scene_at(frame)`` gives the fully resolved, validated scene of one frame.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ClboxError, SceneError, did_you_mean
from ..span import Source, Span
from .camera import CameraPath
from .interpolate import DEFAULT_SHAPE_INTERPOLATION, EXTEND_MODES, Track

TOP_KEYS = {"name", "fps", "frames", "duration", "scene", "set", "track", "camera_path", "output", "preview_every"}
TRACK_KEYS = {"key", "interpolation", "extend", "angle", "keys"}


@dataclass
class TrackSpec:
    key: str  # "$spin" (a $param) or a dotted scene key ("fractal.scale", "camera.eye")
    track: Track

    @property
    def is_param(self) -> bool:
        return self.key.startswith("$")


@dataclass
class Animation:
    name: str
    path: Path | None
    base: Any  # clbox.scene.model.Scene: the scene before tracks
    fps: float
    frames: int
    tracks: list[TrackSpec] = field(default_factory=list)
    camera: CameraPath | None = None
    output: str | None = None
    preview_every: int = 8

    def values_at(self, frame: int) -> dict[str, Any]:
        """Every track's value at a frame: {"$spin": 12.0, "camera.eye": (..), ...}."""
        out: dict[str, Any] = {}
        for t in self.tracks:
            v = t.track.value(frame)
            out[t.key] = tuple(float(x) for x in v) if hasattr(v, "__len__") else float(v)
        if self.camera is not None:
            eye, target, up = self.camera.at(frame)
            out["camera.eye"], out["camera.target"], out["camera.up"] = (tuple(map(float, v)) for v in (eye, target, up))
        return out

    def scene_at(self, frame: int, extra: dict[str, Any] | None = None):
        """The validated scene of one frame (track values applied, then `extra` overrides)."""
        from ..scene.loader import scene_from_dict

        changes = {**self.values_at(frame), **(extra or {})}
        data = self.base.to_dict()
        for key, value in changes.items():
            if key.startswith("$"):
                data.setdefault("params", {})[key[1:]] = value
            else:
                section, _, name = key.partition(".")
                data[section][name] = list(value) if isinstance(value, tuple) else value
        try:
            return scene_from_dict(data, Source("", f"{self.name} frame {frame}"))
        except ClboxError as err:
            raise SceneError(f"frame {frame}: the animated values make an invalid scene: {err}") from None


def _key_span(text: str, key: str) -> Span:
    for i, line in enumerate(text.split("\n"), 1):
        stripped = line.lstrip()
        if stripped.startswith(key) and stripped[len(key):].lstrip().startswith("="):
            col = len(line) - len(stripped) + 1
            return Span(i, col, i, col + len(key))
    return Span(1, 1, 1, 2)


def _track_span(text: str, index: int) -> Span:
    count = -1
    for i, line in enumerate(text.split("\n"), 1):
        if line.strip().startswith("[[track]]"):
            count += 1
            if count == index:
                return Span(i, 1, i, len(line.rstrip()) + 1)
    return Span(1, 1, 1, 2)


def load_animation(path: str | Path, sets: list[str] | tuple[str, ...] = ()) -> Animation:
    """Read and validate an animation file; `sets` are --set overrides of the scene."""
    from ..scene.loader import load_scene, scene_from_dict

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise SceneError(f"cannot read animation file {path}: {err.strerror}") from None
    src = Source(text, str(path))

    def fail(message: str, span: Span | None = None):
        raise SceneError(message, src, span or Span(1, 1, 1, 2))

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{path}: not valid TOML: {err}") from None
    for k in data:
        if k not in TOP_KEYS:
            fail(f"unknown key '{k}'{did_you_mean(k, TOP_KEYS)}", _key_span(text, k))
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name.replace("-", "").replace("_", "").isalnum():
        fail("name must be a simple word (letters, digits, - and _): it names the output folder", _key_span(text, "name"))
    fps = data.get("fps", 24)
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (0 < fps <= 1000):
        fail(f"fps must be a number in (0, 1000], got {fps!r}", _key_span(text, "fps"))
    if "frames" in data and "duration" in data:
        fail("give frames or duration, not both", _key_span(text, "duration"))
    if "frames" in data:
        frames = data["frames"]
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= 1_000_000:
            fail(f"frames must be a whole number >= 1, got {frames!r}", _key_span(text, "frames"))
    elif "duration" in data:
        dur = data["duration"]
        if isinstance(dur, bool) or not isinstance(dur, (int, float)) or not (0 < dur < 1e6) or math.isnan(dur):
            fail(f"duration must be a positive number of seconds, got {dur!r}", _key_span(text, "duration"))
        frames = max(1, round(dur * fps))
    else:
        fail("an animation needs frames = N or duration = SECONDS")

    # the scene: a file (relative to this one) or an inline table, then [set], then --set
    scene_spec = data.get("scene")
    overrides = [f"{k}={_toml_value(v)}" for k, v in data.get("set", {}).items()] + list(sets)
    if isinstance(scene_spec, str):
        base = load_scene(path.parent / scene_spec, overrides)
    elif isinstance(scene_spec, dict):
        base = scene_from_dict(scene_spec, src)
        if overrides:
            from ..scene.loader import scene_from_text, dump_scene_toml

            base = scene_from_text(dump_scene_toml(base), f"{path} [scene]", overrides)
    else:
        fail("scene must be a file name (scene = \"paper/fig3d.toml\") or a [scene] table", _key_span(text, "scene"))

    anim = Animation(name=name, path=path, base=base, fps=float(fps), frames=int(frames),
                     output=data.get("output"), preview_every=int(data.get("preview_every", 8)))
    scalar_keys = _numeric_keys(base)
    for i, t in enumerate(data.get("track", [])):
        span = _track_span(text, i)
        anim.tracks.append(_track(t, i, span, fail, anim, scalar_keys))
    if "camera_path" in data:
        anim.camera = _camera(data["camera_path"], fail, anim, _key_span(text, "camera_path"))
    # evaluate the first and last frames now, so a track that breaks the scene fails before rendering
    for f in sorted({0, anim.frames - 1}):
        anim.scene_at(f)
    return anim


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return v
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _numeric_keys(scene) -> dict[str, int]:
    """Animatable scene keys -> number of components (0 for a scalar)."""
    out = {}
    for section in ("fractal", "view", "camera", "slice", "render", "shading", "shading2d"):
        obj = getattr(scene, section)
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, bool) or isinstance(v, str):
                continue
            if isinstance(v, (int, float)):
                out[f"{section}.{f.name}"] = 0
            elif isinstance(v, tuple):
                out[f"{section}.{f.name}"] = len(v)
    return out


def _track(t: dict, i: int, span: Span, fail, anim: Animation, numeric: dict[str, int]) -> TrackSpec:
    where = f"track {i + 1}"
    for k in t:
        if k not in TRACK_KEYS:
            fail(f"{where}: unknown key '{k}'{did_you_mean(k, TRACK_KEYS)}", span)
    key = t.get("key")
    if not isinstance(key, str):
        fail(f"{where}: needs key = \"$name\" or a scene key such as \"fractal.scale\"", span)
    if key.startswith("$"):
        if key[1:] not in anim.base.params and key[1:] not in _scene_param_names(anim.base):
            fail(f"{where}: ${key[1:]} is not used by the scene's shapes and has no [params] entry", span)
        width = 0
    elif key in numeric:
        width = numeric[key]
    else:
        section, _, name = key.partition(".")
        if hasattr(anim.base, section) and dataclasses.is_dataclass(getattr(anim.base, section)) and \
                name in {f.name for f in dataclasses.fields(getattr(anim.base, section))}:
            fail(f"{where}: {key} is not numeric, so it cannot be animated (animate a $param used inside it)", span)
        fail(f"{where}: unknown scene key '{key}'{did_you_mean(key, [*numeric, *('$' + p for p in anim.base.params)])}",
             span)
    keys = t.get("keys")
    if not isinstance(keys, list) or not keys:
        fail(f"{where} ({key}): keys must be a list of [frame, value] pairs or {{frame|time = .., value = ..}} tables", span)
    pairs = []
    for k in keys:
        if isinstance(k, list) and len(k) == 2:
            frame, value = k
        elif isinstance(k, dict) and "value" in k and (("frame" in k) ^ ("time" in k)):
            frame = k["frame"] if "frame" in k else k["time"] * anim.fps
            value = k["value"]
        else:
            fail(f"{where} ({key}): bad key {k!r}: write [frame, value] or {{ time = 1.5, value = 2 }}", span)
        if isinstance(frame, bool) or not isinstance(frame, (int, float)) or not (0 <= frame <= anim.frames - 1):
            fail(f"{where} ({key}): key frame {frame!r} is outside the animation's frames 0-{anim.frames - 1}", span)
        value = _check_value(value, width, f"{where} ({key})", fail, span)
        pairs.append((float(frame), value))
    interp = t.get("interpolation", DEFAULT_SHAPE_INTERPOLATION)
    extend = t.get("extend", "hold")
    if extend not in EXTEND_MODES:
        fail(f"{where} ({key}): extend must be one of {', '.join(EXTEND_MODES)}{did_you_mean(str(extend), EXTEND_MODES)}", span)
    try:
        track = Track(pairs, interp, angle=bool(t.get("angle", False)), extend=extend)
    except ClboxError as err:
        fail(f"{where} ({key}): {err}", span)
    if key in ("render.width", "render.height", "render.aa", "render.max_steps", "fractal.iterations",
               "fractal.dim", "shading.color_iterations", "shading2d.pre_iterations", "shading2d.coloring"):
        track = _Rounded(track)
    return TrackSpec(key, track)


class _Rounded:
    """Integer keys take the nearest whole value of their track."""

    def __init__(self, track):
        self.inner = track

    def value(self, frame):
        return int(round(self.inner.value(frame)))


def _scene_param_names(scene) -> set[str]:
    from ..dsl import compile_shape

    names = set()
    for text in (scene.fractal.shape, scene.fractal.min_shape):
        names |= compile_shape(text, scene.fractal.dim).params
    return names


def _check_value(value, width: int, where: str, fail, span):
    if width == 0:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            fail(f"{where}: values must be finite numbers, got {value!r}", span)
        return float(value)
    if not isinstance(value, list) or len(value) != width or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value):
        fail(f"{where}: values must be lists of {width} finite numbers, got {value!r}", span)
    return tuple(float(x) for x in value)


def _camera(spec, fail, anim: Animation, span: Span) -> CameraPath:
    keys = spec.get("keys") if isinstance(spec, dict) else None
    if not isinstance(keys, list) or not keys:
        fail("camera_path needs keys = [{ frame = 0, eye = [..], target = [..], up = [..] }, ...]", span)
    out = []
    for k in keys:
        if not isinstance(k, dict) or not {"eye", "target"} <= set(k) or not (("frame" in k) ^ ("time" in k)):
            fail(f"camera_path: bad key {k!r}: each needs frame (or time), eye and target (up optional)", span)
        frame = k["frame"] if "frame" in k else k["time"] * anim.fps
        if not (0 <= frame <= anim.frames - 1):
            fail(f"camera_path: key frame {frame} is outside the animation's frames 0-{anim.frames - 1}", span)
        vecs = [_check_value(k.get(n, list(anim.base.camera.up)), 3, f"camera_path {n}", fail, span)
                for n in ("eye", "target", "up")]
        out.append((float(frame), *vecs))
    try:
        return CameraPath(out)
    except ClboxError as err:
        fail(f"camera_path: {err}", span)
