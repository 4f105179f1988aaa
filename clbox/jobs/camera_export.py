"""Camera export: an animation's camera, frame by frame, for Nuke, Blender and scripts.

``.chan`` is Nuke's plain-text camera format, which Blender's "Nuke Animation (.chan)" add-on imports
too: one line per frame of frame, translation x y z, rotation x y z (degrees) and the vertical field
of view (degrees), tab-separated, no header. The values are the camera's world transform
(camera-to-world) in the camera convention both programs use: x right, y up, looking down -z. The
rotation is Euler XYZ (X applied first, then Y, then Z: R = Rz . Ry . Rx), the order Blender's
importer assumes by default; pick XYZ in Nuke's camera (rot_order) when importing there. The scene's
own axes are the world's: no axis is swapped. ``.jsonl`` writes the same, plus eye, target, up and
the 4x4 camera-to-world matrix, one JSON object per frame, for scripts.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ClboxError
from ..fsutil import make_public

FORMATS = (".chan", ".jsonl")


def camera_to_world(scene) -> np.ndarray:
    """The camera's 4x4 camera-to-world matrix (columns: right, up, back, eye), as the renderer builds
    the camera (clbox.engine.program.camera_frame)."""
    from ..engine.program import camera_frame

    eye, fwd, right, up = camera_frame(scene.camera)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, -fwd, eye
    return m


def euler_xyz(r: np.ndarray) -> tuple[float, float, float]:
    """(rx, ry, rz) in degrees with r = Rz(rz) . Ry(ry) . Rx(rx)."""
    ry = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) < 1 - 1e-12:
        rx = math.atan2(r[2, 1], r[2, 2])
        rz = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: rx and rz turn about the same axis; put it all in rx
        rx = math.atan2(-r[1, 2], r[1, 1])
        rz = 0.0
    return math.degrees(rx), math.degrees(ry), math.degrees(rz)


def rotation_xyz(rx: float, ry: float, rz: float) -> np.ndarray:
    """The rotation matrix of Euler XYZ angles in degrees (the inverse of euler_xyz)."""
    x, y, z = (math.radians(a) for a in (rx, ry, rz))
    Rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    Ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    Rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def camera_rows(anim, frames: list[int], extra: dict | None = None) -> list[dict]:
    """One row per frame: frame, translate, rotate (Euler XYZ degrees), vfov, eye, target, up, matrix."""
    if anim.base.fractal.dim == 2:
        raise ClboxError(f"{anim.name} is a 2D animation: it has a view window, not a camera to export")
    rows = []
    for i in frames:
        scene = anim.scene_at(i, extra)
        m = camera_to_world(scene)
        cam = scene.camera
        rows.append({"frame": i, "translate": [float(v) for v in m[:3, 3]], "rotate": list(euler_xyz(m[:3, :3])),
                     "vfov": float(cam.fov), "eye": list(cam.eye), "target": list(cam.target), "up": list(cam.up),
                     "matrix": m.tolist()})
    return rows


def export_camera(anim, path: Path, frames: list[int], extra: dict | None = None) -> Path:
    """Write the camera of ``frames`` to ``path`` (.chan or .jsonl, by its extension), atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ClboxError(f"--export-camera {path}: write a .chan (Nuke, Blender) or .jsonl file")
    rows = camera_rows(anim, frames, extra)
    if suffix == ".chan":
        text = "".join("\t".join([str(r["frame"]), *(f"{v:.9f}" for v in (*r["translate"], *r["rotate"], r["vfov"]))])
                       + "\n" for r in rows)
    else:
        text = "".join(json.dumps(r) + "\n" for r in rows)
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        make_public(tmp)
        os.replace(tmp, path)
    except OSError as err:
        raise ClboxError(f"--export-camera {path}: cannot write it: {err.strerror or err}") from None
    return path


def read_chan(path: Path) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """(frame, translation, rotation matrix, vfov) per line of a .chan file (tests, round trips)."""
    out = []
    for line in Path(path).read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        f, tx, ty, tz, rx, ry, rz, fov = line.split()
        out.append((int(f), np.array([float(tx), float(ty), float(tz)]),
                    rotation_xyz(float(rx), float(ry), float(rz)), float(fov)))
    return out
