"""What one studio edits: the opened file's text, the unsaved changes, the current frame, undo and redo.

The changes are kept as the CLI's ``--set KEY=VALUE`` strings and every scene the studio shows comes
from the scene loader with them, so a change is exactly that ``--set``: the same checks, the same
located messages, the same values. Timeline edits change the document itself (``document``, tomlkit:
the user's comments and layout stay); saving writes the changes into it. Undo and redo are snapshots of
(text, changes, frame): small, and nothing can drift between an edit and its undo.
"""
from __future__ import annotations

import time
import tomllib
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ClboxError, SceneError
from ..scene.loader import dump_scene_toml, parse_override, scene_from_text
from ..scene.model import Scene
from . import document
from .controls import toml_value

# Edits of one kind closer together than this are one undo step (a drag, a held key, a slider's run).
COALESCE_SECONDS = 1.0
UNDO_LIMIT = 200
SCENE_CACHE = 8


def is_animation(text: str) -> bool:
    """An animation file has a frame count (frames or duration) at its top level; a scene has none."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return False
    return "frames" in data or "duration" in data


def set_key(key: str) -> str:
    """The key as ``--set`` and a track write it: "$spin" -> "spin" for --set, dotted keys unchanged."""
    return key[1:] if key.startswith("$") else key


def track_key(path: tuple[str, ...]) -> str:
    """A parsed override path as a track key: ("params", "spin") -> "$spin", ("fractal", "scale") -> "fractal.scale"."""
    return f"${path[1]}" if path[0] == "params" else ".".join(path)


@dataclass
class Snapshot:
    text: str
    sets: dict[str, str]
    frame: int
    kind: str
    path: Path


@dataclass
class StudioSession:
    """One opened scene or animation file. ``sets`` maps a --set key to its TOML value text."""

    path: Path
    text: str
    kind: str  # "scene" or "animation"
    sets: dict[str, str] = field(default_factory=dict)
    frame: int = 0
    saved_text: str = ""
    version: int = 0  # bumps whenever what the picture shows may change
    _undo: list[tuple[Snapshot, str, float]] = field(default_factory=list)
    _redo: list[Snapshot] = field(default_factory=list)
    _anim_cache: tuple[str, Any] | None = None
    # the last few scenes asked for: the live view asks for the same state at two or three sizes in turn
    _scene_cache: OrderedDict = field(default_factory=OrderedDict)

    @classmethod
    def open(cls, path: str | Path) -> "StudioSession":
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise SceneError(f"cannot read {p}: {getattr(err, 'strerror', None) or err}") from None
        s = cls(p.resolve(), text, "animation" if is_animation(text) else "scene", saved_text=text)
        s.scene()  # a bad file fails here, with the loader's located message
        return s

    # -- what it shows -----------------------------------------------------------------------------
    def animation(self):
        """The document as an animation (cached per text), checked as ``clbox animate`` checks it."""
        from ..anim.animation import animation_from_text

        if self._anim_cache is None or self._anim_cache[0] != self.text:
            self._anim_cache = (self.text, animation_from_text(self.text, self.path))
        return self._anim_cache[1]

    def set_strings(self, sets: Mapping[str, str] | None = None) -> list[str]:
        return [f"{k}={v}" for k, v in (self.sets if sets is None else sets).items()]

    def scene(self, sets: Mapping[str, str] | None = None, extra: Mapping[str, Any] | None = None) -> Scene:
        """The scene the studio shows (at the current frame of an animation), with the changes applied
        by the loader as --set strings; ``extra`` are values after them (the view's size)."""
        sets = dict(self.sets if sets is None else sets)
        key = (self.text, tuple(sets.items()), self.frame, tuple(sorted((extra or {}).items())))
        if key in self._scene_cache:
            self._scene_cache.move_to_end(key)
            return self._scene_cache[key]
        strings = self.set_strings(sets) + [f"{k}={toml_value(v)}" for k, v in (extra or {}).items()]
        if self.kind == "scene":
            scene = scene_from_text(self.text, str(self.path), strings)
        else:
            base = self.animation().scene_at(self.frame)
            # the frame's scene, then the changes: --set's checks and messages
            scene = scene_from_text(dump_scene_toml(base), str(self.path), strings) if strings else base
        self._scene_cache[key] = scene
        while len(self._scene_cache) > SCENE_CACHE:
            self._scene_cache.popitem(last=False)
        return scene

    def set_values(self) -> list[tuple[str, str, Any]]:
        """The unsaved changes as (--set key, track key, value): "spin" -> "$spin", vectors as tuples."""
        out = []
        for k, v in self.sets.items():
            path, value = parse_override(f"{k}={v}")
            out.append((k, track_key(path), tuple(value) if isinstance(value, list) else value))
        return out

    def frame_scenes(self, extra: Mapping[str, Any]) -> tuple[Scene, tuple[Scene, ...] | None]:
        """An animation frame as ``clbox animate`` renders it (``extra``: --size's overrides), with the
        scenes of its shutter's time strata; the unsaved changes on top, as values after the tracks."""
        from ..anim.frames import shutter_times

        anim = self.animation()
        values = {**extra, **{tkey: value for _, tkey, value in self.set_values()}}
        scene = anim.scene_at(self.frame, values)
        times = tuple(anim.scene_at(t, values) for t in shutter_times(scene, self.frame)) or None
        return scene, times

    # -- changes -----------------------------------------------------------------------------------
    def _snapshot(self) -> Snapshot:
        return Snapshot(self.text, dict(self.sets), self.frame, self.kind, self.path)

    def _restore(self, snap: Snapshot) -> None:
        self.text, self.sets, self.frame, self.kind, self.path = (snap.text, dict(snap.sets), snap.frame,
                                                                  snap.kind, snap.path)
        self.version += 1

    def _push_undo(self, group: str) -> None:
        now = time.monotonic()
        if group and self._undo and self._undo[-1][1] == group and now - self._undo[-1][2] < COALESCE_SECONDS:
            snap, _, _ = self._undo[-1]
            self._undo[-1] = (snap, group, now)  # one step for the whole gesture
        else:
            self._undo.append((self._snapshot(), group, now))
            del self._undo[:-UNDO_LIMIT]
        self._redo.clear()

    def apply_sets(self, changes: Mapping[str, str], group: str = "") -> Scene:
        """Apply --set changes (key -> TOML value text) if the loader accepts them all; otherwise raise its
        located error and change nothing."""
        trial = {**self.sets, **{set_key(k): v for k, v in changes.items()}}
        scene = self.scene(trial)  # raises the loader's error
        self._push_undo(group)
        self.sets = trial
        self.version += 1
        return scene

    def drop_set(self, key: str) -> None:
        if set_key(key) in self.sets:
            self._push_undo("")
            del self.sets[set_key(key)]
            self.version += 1

    def edit_document(self, new_text: str, group: str = "") -> None:
        """Replace the document (a timeline edit) if it still loads; else raise and change nothing."""
        old_text, old_anim = self.text, self._anim_cache
        self.text = new_text
        try:
            self.scene()
        except ClboxError:
            self.text, self._anim_cache = old_text, old_anim
            raise
        self.text = old_text
        self._push_undo(group)
        self.text = new_text
        self.version += 1

    def undo(self) -> bool:
        if not self._undo:
            return False
        snap, _, _ = self._undo.pop()
        self._redo.append(self._snapshot())
        self._restore(snap)
        return True

    def redo(self) -> bool:
        if not self._redo:
            return False
        snap = self._redo.pop()
        self._undo.append((self._snapshot(), "", 0.0))
        self._restore(snap)
        return True

    # -- the timeline ------------------------------------------------------------------------------
    def animated_keys(self) -> set[str]:
        """Keys whose value at a frame comes from the document's tracks (camera.* with a camera path)."""
        if self.kind != "animation":
            return set()
        anim = self.animation()
        keys = {t.key for t in anim.tracks}
        if anim.camera is not None:
            keys |= {"camera.eye", "camera.target", "camera.up"}
        return keys

    def goto(self, frame: int) -> None:
        """Scrub: the frame's tracked values replace unsaved changes of the same keys."""
        if self.kind != "animation":
            raise SceneError("the timeline is for animation files: make this scene an animation first")
        frames = self.animation().frames
        if not 0 <= frame < frames:
            raise SceneError(f"frame {frame} is outside the animation's frames 0-{frames - 1}")
        animated = {set_key(k) for k in self.animated_keys()}
        self.sets = {k: v for k, v in self.sets.items() if k not in animated}
        self.frame = int(frame)
        self.version += 1

    def make_animation(self, frames: int = 48, fps: float = 24) -> Path:
        """Turn the opened scene into an animation beside it (``NAME_anim.toml`` starting from the scene;
        written at the next save), keeping the unsaved changes."""
        if self.kind == "animation":
            raise SceneError(f"{self.path.name} is an animation already")
        self._push_undo("")
        target = self.path.with_name(f"{self.path.stem}_anim.toml")
        self.text = document.animation_for_scene(self.path.name, f"{self.path.stem}_anim", frames, fps)
        self.kind, self.path, self.frame, self.saved_text = "animation", target, 0, ""
        self.version += 1
        return target

    def add_key(self, camera: Mapping[str, tuple[float, ...]] | None) -> list[str]:
        """A key at the current frame from what is shown: the camera (3D/4D) and every changed number
        and vector. Changes that cannot be keyed (shapes, choices) stay changes. Returns the keys set."""
        if self.kind != "animation":
            raise SceneError("keys are for animation files: make this scene an animation first")
        text, keyed = self.text, []
        if camera is not None:
            text = document.upsert_camera_key(text, self.frame, camera["camera.eye"], camera["camera.target"],
                                              camera["camera.up"])
            keyed += ["camera.eye", "camera.target", "camera.up"]
        for _, tkey, value in self.set_values():
            if tkey in keyed:
                continue
            numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
            vector = isinstance(value, tuple) and value and all(isinstance(x, (int, float)) for x in value)
            if numeric or vector:
                text = document.upsert_track_key(text, tkey, self.frame, value)
                keyed.append(tkey)
        if not keyed:
            raise SceneError("nothing to key: move the camera or change a number first")
        old_sets = dict(self.sets)
        self.edit_document(text, "")
        self.sets = {k: v for k, v in old_sets.items() if k not in {set_key(t) for t in keyed}}
        return keyed

    # -- saving ------------------------------------------------------------------------------------
    def saved_document(self) -> tuple[str, list[str]]:
        """The text a save writes, and the changes it could not write (animated keys not keyed)."""
        text, left = self.text, []
        animated = {set_key(k) for k in self.animated_keys()}
        for k, tkey, value in self.set_values():
            if self.kind == "scene":
                text = document.set_scene_value(text, tkey, value)
            elif k in animated:
                left.append(k)
            else:
                text = document.set_animation_value(text, tkey, value)
        return text, left

    def save(self) -> tuple[Path, list[str]]:
        """Write the document with the changes into the opened file (atomically: a temporary file renamed
        over it), after checking that the text loads; returns the path and the changes left unsaved."""
        from ..fsutil import atomic_write_text

        text, left = self.saved_document()
        probe = StudioSession(self.path, text, self.kind, frame=self.frame)
        probe.scene()  # what is written loads (else the loader's error, and nothing is written)
        try:
            atomic_write_text(self.path, text)
        except OSError as err:
            raise SceneError(f"cannot save {self.path}: {err.strerror or err}") from None
        self.text, self.saved_text = text, text
        self.sets = {k: v for k, v in self.sets.items() if k in left}
        self._anim_cache = None
        self.version += 1
        return self.path, left

    @property
    def dirty(self) -> bool:
        return bool(self.sets) or self.text != self.saved_text
