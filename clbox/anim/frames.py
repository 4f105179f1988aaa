"""What the frames of an animation are: their scenes, file names and the hash that identifies each.

plan() turns an animation into frame tasks (the scene at that frame, its output path, the sha256 of
everything that determines the frame's bytes). Pure: nothing here renders, writes or starts a thread;
the sequence job (clbox.jobs.sequence) renders the plan and keeps its manifest.
"""
from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ClboxError
from ..version import __version__

if TYPE_CHECKING:
    from ..scene.model import Scene
    from .animation import Animation

_PRINTF = re.compile(r"%0?(\d*)d")


def frame_path(pattern: str, index: int) -> Path:
    """frame.%04d.png / frame.####.png -> the file of one frame."""
    if _PRINTF.search(pattern):
        return Path(_PRINTF.sub(lambda m: f"{index:0{int(m.group(1) or 1)}d}", pattern, count=1))
    if "#" in pattern:
        run = max(re.findall(r"#+", pattern), key=len)
        return Path(pattern.replace(run, f"{index:0{len(run)}d}", 1))
    raise ClboxError(f"output pattern {pattern!r} needs a frame number: write %04d or #### (frame.%04d.png)")


def default_output(anim: Animation) -> str:
    return str(Path("renders") / anim.name / "frame.%04d.png")


@dataclass
class FrameTask:
    index: int
    scene: Scene
    path: Path
    hash: str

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


def frame_hash(scene, path: Path) -> str:
    """sha256 of everything that determines a frame's bytes: the resolved scene (values, size,
    precision), the clbox version, the kernel sources and the output format."""
    from ..runtime.device import kernel_digest

    ident = {"scene": scene.to_dict(), "clbox": __version__, "kernels": kernel_digest(),
             "format": path.suffix.lower()}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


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
    for i in indices:
        scene = anim.scene_at(i, extra)
        path = frame_path(pattern, i)
        tasks.append(FrameTask(i, scene, path, frame_hash(scene, path)))
    folder = frame_path(pattern, 0).parent
    return Job(anim, pattern, folder, tasks, dict(extra or {}))
