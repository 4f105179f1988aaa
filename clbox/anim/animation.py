"""Animation files: a scene, a frame count and tracks that move any numeric scene key or $param.

Everything is validated before any frame renders, with messages naming the file, line and key;
``Animation.scene_at(frame)`` gives the fully resolved, validated scene of one frame.
"""
from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from ..errors import ClboxError, SceneError, SourceError, did_you_mean
from ..span import Source, Span
from .camera import CameraPath
from .interpolate import DEFAULT_SHAPE_INTERPOLATION, EXTEND_MODES, Track

TOP_KEYS = {"name", "fps", "frames", "duration", "scene", "set", "track", "camera_path", "output", "preview_every"}
TRACK_KEYS = {"key", "interpolation", "extend", "angle", "keys"}


@dataclass
class TrackSpec:
    key: str  # "$spin" (a $param) or a dotted scene key ("fractal.scale", "camera.eye")
    track: Track | _Rounded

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

    def values_at(self, frame: float) -> dict[str, Any]:
        """Every track's value at a frame: {"$spin": 12.0, "camera.eye": (..), ...}."""
        out: dict[str, Any] = {}
        for t in self.tracks:
            v = t.track.value(frame)
            out[t.key] = tuple(float(x) for x in v) if hasattr(v, "__len__") else float(v)
        if self.camera is not None:
            eye, target, up = self.camera.at(frame)
            out["camera.eye"], out["camera.target"], out["camera.up"] = (tuple(map(float, v))
                                                                        for v in (eye, target, up))
        return out

    def scene_at(self, frame: float, extra: dict[str, Any] | None = None):
        """The validated scene of one frame (track values applied, then `extra` overrides). Its errors
        name the animation file and the frame: the values came from its tracks, not from a scene file."""
        from ..scene.loader import scene_from_dict, scene_layout
        from ..scene.overrides import merge_overrides

        changes = {**self.values_at(frame), **(extra or {})}
        keyed: dict[str | tuple[str, ...], Any] = {(("params", k[1:]) if k.startswith("$") else k): v
                                                 for k, v in changes.items()}
        data = merge_overrides(self.base.to_dict(), keyed, scene_layout())
        try:
            return scene_from_dict(data)
        except ClboxError as err:
            why = err.message if isinstance(err, SourceError) else str(err)
            raise SceneError(f"frame {frame}: the animated values make an invalid scene: {why}",
                             Source("", str(self.path or self.name))) from None


def load_animation(path: str | Path, sets: list[str] | tuple[str, ...] = ()) -> Animation:
    """Read and validate an animation file, every frame's scene included, so that a bad file fails
    here with its name, line and key, before anything renders; `sets` are --set overrides of the scene."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise SceneError(f"cannot read animation file {path}: not UTF-8 text ({err.reason})") from None
    except OSError as err:
        raise SceneError(f"cannot read animation file {path}: {err.strerror}") from None
    return animation_from_text(text, path, sets)


def animation_from_text(text: str, path: str | Path, sets: list[str] | tuple[str, ...] = ()) -> Animation:
    """An animation from its file's text, as ``load_animation`` reads it from ``path`` (which names it in
    errors and anchors a relative ``scene =``): the studio checks an edited animation before it is saved."""
    from ..scene.loader import parse_toml, scene_for_animation
    from ..scene.positions import Positions

    path = Path(path)
    src = Source(text, str(path))

    def fail(message: str, span: Span | None = None) -> NoReturn:
        raise SceneError(message, src, span or Span(1, 1, 1, 2))

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        if str(err).startswith(("Cannot overwrite", "Cannot declare")):
            parse_toml(text, src)  # the scene loader's "KEY is set twice (first on line N)"
        raise SceneError(f"{path}: not valid TOML: {err}") from None
    except (RecursionError, ValueError):  # tomllib's own limits: the scene loader locates them
        data = parse_toml(text, src)
    spans = Positions.of(text)  # where each key is, from the scene loader's scanner
    for k in data:
        if k not in TOP_KEYS:
            fail(f"unknown key '{k}'{did_you_mean(k, TOP_KEYS)}", spans.key_span(k))
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name.replace("-", "").replace("_", "").isalnum():
        fail("name must be a simple word (letters, digits, - and _): it names the output folder",
             spans.key_span("name"))
    fps = data.get("fps", 24)
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (0 < fps <= 1000):
        fail(f"fps must be a number in (0, 1000], got {fps!r}", spans.key_span("fps"))
    if "frames" in data and "duration" in data:
        fail("give frames or duration, not both", spans.key_span("duration"))
    if "frames" in data:
        frames = data["frames"]
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= 1_000_000:
            fail(f"frames must be a whole number >= 1, got {frames!r}", spans.key_span("frames"))
    elif "duration" in data:
        dur = data["duration"]
        if isinstance(dur, bool) or not isinstance(dur, (int, float)) or not (0 < dur < 1e6) or math.isnan(dur):
            fail(f"duration must be a positive number of seconds, got {dur!r}", spans.key_span("duration"))
        frames = max(1, round(dur * fps))
        if frames > 1_000_000:  # the limit of frames = N
            fail(f"duration must give at most 1000000 frames, got {dur!r} s at {fps!r} fps",
                 spans.key_span("duration"))
    else:
        fail("an animation needs frames = N or duration = SECONDS")

    output = data.get("output")
    if isinstance(output, str) and ("\x00" in output or _too_wide(output)):
        fail(f"output must be a usable file pattern (no NUL, a frame number at most 99 digits wide), got {output!r}",
             spans.key_span("output"))
    if output is not None and not (isinstance(output, str) and _numbered(output)):
        fail(f"output must be a file pattern with a frame number (%04d or ####), such as \"out/frame.%04d.png\", "
             f"got {output!r}", spans.key_span("output"))
    every = data.get("preview_every", 8)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        fail(f"preview_every must be a whole number >= 1, got {every!r}", spans.key_span("preview_every"))
    table = data.get("set", {})
    if not isinstance(table, dict):
        fail('set must be a table: [set] with "fractal.scale" = 2.1 (or "spin" = 30) on the lines below',
             spans.key_span("set"))
    tracks = data.get("track", [])
    if not isinstance(tracks, list) or not all(isinstance(t, dict) for t in tracks):
        fail("track must be [[track]] tables, each with key = \"..\" and keys = [..]", spans.key_span("track"))

    # the scene: a file (relative to this one) or an inline table, then [set], then --set
    scene_spec = data.get("scene")
    if not isinstance(scene_spec, (str, dict)):
        fail("scene must be a file name (scene = \"paper/fig3d.toml\") or a [scene] table", spans.key_span("scene"))
    base = scene_for_animation(src, scene_spec, table, sets)

    anim = Animation(name=name, path=path, base=base, fps=float(fps), frames=int(frames),
                     output=output, preview_every=every)
    scalar_keys = _numeric_keys(base)
    for i, t in enumerate(tracks):
        anim.tracks.append(_track(t, i, spans.header_span("track", i), fail, anim, scalar_keys))
    if "camera_path" in data:
        anim.camera = _camera(data["camera_path"], fail, anim, spans.key_span("camera_path"))
    for f in range(anim.frames):  # cheap (no kernels), and a track may break any frame
        anim.scene_at(f)
    return anim


def _too_wide(pattern: str) -> bool:
    """A %0Nd wider than 99 digits: frame_path would build an N-character number (%0999999999d: 1 GB)."""
    m = re.search(r"%0?(\d*)d", pattern)
    return m is not None and len(m.group(1)) > 2


def _numbered(pattern: str) -> bool:
    """Whether an output pattern has a frame number (the rule frame_path applies when planning)."""
    from .frames import frame_path

    try:
        frame_path(pattern, 0)
    except ClboxError:
        return False
    return True


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v) -> bool:
    """A finite number that fits a float (a TOML integer can be far larger: math.isfinite overflows)."""
    try:
        return _is_number(v) and math.isfinite(v)
    except OverflowError:
        return False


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


_Fail = Callable[..., NoReturn]  # raises the file's located SceneError


def _track(t: dict, i: int, span: Span, fail: _Fail, anim: Animation, numeric: dict[str, int]) -> TrackSpec:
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
        fail(f"{where} ({key}): keys must be a list of [frame, value] pairs or "
             f"{{frame|time = .., value = ..}} tables", span)
    pairs = []
    frame: Any
    value: Any
    for k in keys:
        if isinstance(k, list) and len(k) == 2:
            frame, value = k
        elif isinstance(k, dict) and "value" in k and (("frame" in k) ^ ("time" in k)):
            frame, value = k.get("frame", k.get("time")), k["value"]
            if "time" in k and _finite(frame):
                frame *= anim.fps
        else:
            fail(f"{where} ({key}): bad key {k!r}: write [frame, value] or {{ time = 1.5, value = 2 }}", span)
        if not _is_number(frame) or not (0 <= frame <= anim.frames - 1):
            fail(f"{where} ({key}): key frame {frame!r} is outside the animation's frames 0-{anim.frames - 1}", span)
        value = _check_value(value, width, f"{where} ({key})", fail, span)
        pairs.append((float(frame), value))
    interp = t.get("interpolation", DEFAULT_SHAPE_INTERPOLATION)
    extend = t.get("extend", "hold")
    if extend not in EXTEND_MODES:
        fail(f"{where} ({key}): extend must be one of {', '.join(EXTEND_MODES)}"
             f"{did_you_mean(str(extend), EXTEND_MODES)}", span)
    angle = t.get("angle", False)
    if not isinstance(angle, bool):
        fail(f"{where} ({key}): angle must be true or false, got {angle!r}", span)
    try:
        track: Track | _Rounded = Track(pairs, interp, angle=angle, extend=extend)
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


def _check_value(value, width: int, where: str, fail: _Fail, span):
    if width == 0:
        if not _finite(value):
            fail(f"{where}: values must be finite numbers, got {value!r}", span)
        return float(value)
    if not isinstance(value, list) or len(value) != width or not all(
            _finite(x) for x in value):
        fail(f"{where}: values must be lists of {width} finite numbers, got {value!r}", span)
    return tuple(float(x) for x in value)


def _camera(spec, fail: _Fail, anim: Animation, span: Span) -> CameraPath:
    keys = spec.get("keys") if isinstance(spec, dict) else None
    if not isinstance(keys, list) or not keys:
        fail("camera_path needs keys = [{ frame = 0, eye = [..], target = [..], up = [..] }, ...]", span)
    out = []
    for k in keys:
        if not isinstance(k, dict) or not {"eye", "target"} <= set(k) or not (("frame" in k) ^ ("time" in k)):
            fail(f"camera_path: bad key {k!r}: each needs frame (or time), eye and target (up optional)", span)
        frame: Any = k.get("frame", k.get("time"))
        if "time" in k and _finite(frame):
            frame *= anim.fps
        if not _is_number(frame) or not (0 <= frame <= anim.frames - 1):
            fail(f"camera_path: key frame {frame} is outside the animation's frames 0-{anim.frames - 1}", span)
        vecs = [_check_value(k.get(n, list(anim.base.camera.up)), 3, f"camera_path {n}", fail, span)
                for n in ("eye", "target", "up")]
        out.append((float(frame), *vecs))
    try:
        return CameraPath(out)
    except ClboxError as err:
        fail(f"camera_path: {err}", span)
