"""What the frames of an animation are: their scenes, file names and the hash that identifies each.

plan() turns an animation into frame tasks (the scene at that frame, its output path, the sha256 of
everything that determines the frame's bytes). Pure: nothing here renders, writes or starts a thread;
the sequence job (clbox.jobs.sequence) renders the plan and keeps its manifest.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from fileseq import PAD_STYLE_HASH1, getPaddingNum

from ..errors import ClboxError
from ..version import __version__

if TYPE_CHECKING:
    from ..scene.model import Scene
    from .animation import Animation

_PRINTF = re.compile(r"%0?(\d*)d")
_HOUDINI = re.compile(r"\$F(\d*)(?!\w)")  # $F4; not $FOO (an environment variable), as Houdini reads it


def _longest_run(char: str, pattern: str) -> re.Match[str] | None:
    runs = list(re.finditer(re.escape(char) + "+", pattern))
    return max(runs, key=lambda r: len(r.group())) if runs else None


def frame_path(pattern: str, index: int) -> Path:
    """frame.%04d.png / frame.####.png / frame.$F4.png / frame.@@@@.png -> the file of one frame.

    The frame number is the first of: the first printf ``%0Nd`` (``%d``: no padding); the longest run
    of ``#`` (the first such); the first Houdini ``$FN`` (``$F``: no padding); the longest run of ``@``.
    That order keeps every pattern that worked before ``$F``/``@`` were read meaning what it meant.
    The widths are fileseq's (``getPaddingNum``) with ``PAD_STYLE_HASH1``, one digit per ``#`` or
    ``@``: ``####`` is 4 digits, as clbox's docs and sequence names have always used it, not fileseq's
    default HASH4 (``#`` = 4 digits, ``####`` = 16), which would silently rename the frames of every
    ``####`` pattern. A number wider than its padding is written whole.
    """
    m = (_PRINTF.search(pattern) or _longest_run("#", pattern) or _HOUDINI.search(pattern)
         or _longest_run("@", pattern))
    if m is None:
        raise ClboxError(f"output pattern {pattern!r} needs a frame number: write %04d, ####, $F4 or @@@@ "
                         f"(frame.%04d.png)")
    width = max(1, getPaddingNum(m.group(), pad_style=PAD_STYLE_HASH1))
    if width > 99:  # %0999999999d would build a billion-digit name
        raise ClboxError(f"output pattern {pattern[:80]!r}: a frame number at most 99 digits wide, please")
    return Path(pattern[:m.start()] + f"{index:0{width}d}" + pattern[m.end():])


def default_output(anim: Animation) -> str:
    return str(Path("renders") / anim.name / "frame.%04d.png")


@dataclass
class FrameTask:
    index: int
    scene: Scene
    path: Path
    hash: str
    times: tuple[Scene, ...] | None = None  # the scene at each time stratum of an open shutter
    following: Scene | None = None  # the next frame's scene, for an EXR's motion vectors (a moving camera)

    @property
    def passes(self) -> tuple[str, ...] | None:
        return None if self.path.suffix.lower() == ".exr" else ("RGBA",)


@dataclass
class Job:
    animation: Animation
    pattern: str
    folder: Path
    tasks: list[FrameTask]
    overrides: dict = field(default_factory=dict)


def shutter_times(scene: Scene, frame: int) -> list[float]:
    """The frame times (fractional frames) at which the shutter samples frame ``frame``: the centres of
    its T strata ([] when the shutter is closed: no motion blur)."""
    r = scene.render
    s = float(r.shutter)
    if s <= 0:
        return []
    strata = int(r.time_samples) or (int(r.aa) ** 2 if r.noise == 0 else int(r.min_samples))
    start = {"centered": -s / 2, "start": 0.0, "end": -s}[r.shutter_offset]
    return [frame + start + s * (j + 0.5) / strata for j in range(strata)]


def frame_hash(scene, path: Path, times=None, following=None) -> str:
    """sha256 of everything that determines a frame's bytes: the resolved scene (values, size,
    precision), the clbox version, the kernel sources and the output format (and, for an EXR's motion
    vectors, the next frame's camera)."""
    from ..runtime.device import kernel_digest

    ident = {"scene": scene.to_dict(), "clbox": __version__, "kernels": kernel_digest(),
             "format": path.suffix.lower()}
    if times:  # motion blur: what the scene is at each time stratum determines the frame too
        ident["times"] = [t.to_dict() for t in times]
    if following is not None:
        ident["following"] = following.to_dict()["camera"]
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def _following(anim: Animation, scene_at, scene: Scene, path: Path, index: int) -> Scene | None:
    """The next frame's scene where an EXR frame gets motion vectors: a perspective 3D/4D camera that
    moves between this frame and the next. The last frame (whose tracks end there) goes on at the speed
    it came with: its camera extrapolated from the frame before."""
    if path.suffix.lower() != ".exr" or scene.fractal.dim < 3 or scene.camera.projection != "perspective":
        return None
    if index + 1 < anim.frames or index < 1:
        following = scene_at(index + 1)
    else:
        cam, before = scene.camera, scene_at(index - 1).camera

        def ahead(now, then):
            return tuple(2 * a - b for a, b in zip(now, then))

        following = scene.replace(camera=dataclasses.replace(
            cam, eye=ahead(cam.eye, before.eye), target=ahead(cam.target, before.target),
            up=ahead(cam.up, before.up), fov=min(179.0, max(0.01, 2 * cam.fov - before.fov))))
    return following if following.camera != scene.camera else None


def plan(anim: Animation, output: str | None = None, frames: list[int] | None = None,
         extra: dict | None = None) -> Job:
    """The frame tasks of a job; extra overrides (size, aa) apply to every frame."""
    pattern = output or anim.output or default_output(anim)
    if anim.path is not None and not Path(pattern).is_absolute() and output is None and anim.output:
        pattern = str(anim.path.parent / pattern)
    from ..output import check_output

    check_output(frame_path(pattern, 0))  # the pattern and its image format, before any folder exists
    indices = list(range(anim.frames)) if frames is None else frames
    tasks = []
    scenes: dict[float, Scene] = {}

    def scene_at(t: float) -> Scene:  # each frame's scene once: motion vectors ask for the neighbours too
        if t not in scenes:
            scenes[t] = anim.scene_at(t, extra)
        return scenes[t]

    for i in indices:
        scene = scene_at(i)
        path = frame_path(pattern, i)
        times = tuple(scene_at(t) for t in shutter_times(scene, i)) or None
        following = _following(anim, scene_at, scene, path, i)
        tasks.append(FrameTask(i, scene, path, frame_hash(scene, path, times, following), times, following))
    folder = frame_path(pattern, 0).parent
    return Job(anim, pattern, folder, tasks, dict(extra or {}))
