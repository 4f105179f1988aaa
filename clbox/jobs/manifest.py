"""The manifest of a frame sequence: what determined each frame, its checksum and its render time.

It is what makes a sequence resumable: a frame is kept only if the manifest says it was rendered
from the same inputs and the file on disk still has the checksum recorded. Written atomically
(temporary file + rename) by one writer, so a kill at any moment leaves the old or the new manifest.
"""
from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import RenderError
from ..fsutil import make_public

NAME = "manifest.json"
VERSION = 1
TEMPORARY = (".manifest.", ".tmp")  # save()'s temporary names: prefix, suffix (a resume removes stale ones)


@dataclass
class Manifest:
    path: Path
    frames: dict[int, dict] = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @classmethod
    def load(cls, folder: Path) -> "Manifest":
        path = Path(folder) / NAME
        if not path.exists():
            return cls(path)
        try:
            data = json.loads(path.read_text())
            frames = {int(k): v for k, v in data.get("frames", {}).items()}
            return cls(path, frames, data.get("info", {}))
        except (OSError, ValueError, AttributeError):
            # A manifest we cannot read is treated as empty: every frame is re-checked and re-rendered
            # if needed, which is always safe; the unreadable one is kept aside for inspection.
            try:
                os.replace(path, path.with_suffix(".json.corrupt"))
            except OSError:
                pass
            return cls(path)

    def is_current(self, index: int, frame_hash: str, file: Path) -> bool:
        from ..output import file_checksum

        entry = self.frames.get(index)
        if not entry or entry.get("hash") != frame_hash or not file.is_file():
            return False
        try:
            return file_checksum(file) == entry.get("sha256")
        except Exception:
            return False

    def record(self, index: int, entry: dict) -> None:
        self.frames[index] = entry

    def save(self) -> None:
        data = {"version": VERSION, "info": self.info,
                "frames": {str(k): self.frames[k] for k in sorted(self.frames)}}
        text = json.dumps(data, indent=1, sort_keys=True)
        folder = self.path.parent
        try:
            fd, tmp = tempfile.mkstemp(prefix=TEMPORARY[0], suffix=TEMPORARY[1], dir=folder)
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            make_public(tmp)
            os.replace(tmp, self.path)
        except OSError as err:
            try:
                os.unlink(tmp)  # noqa: F821 - defined when mkstemp succeeded
            except (OSError, UnboundLocalError):
                pass
            raise RenderError(f"cannot write the manifest {self.path}: {err.strerror or err}") from None
