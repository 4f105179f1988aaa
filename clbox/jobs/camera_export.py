"""Camera export: an animation's camera, frame by frame, for Nuke, Blender and scripts.

``.chan`` is Nuke's plain-text camera format, which Blender's "Nuke Animation (.chan)" add-on imports
too: one line per frame of frame, translation x y z, rotation x y z (degrees) and the vertical field
of view (degrees), tab-separated, no header. The values are the camera's world transform
(camera-to-world) in the camera convention both programs use: x right, y up, looking down -z. The
rotation is Euler XYZ (X applied first, then Y, then Z: R = Rz . Ry . Rx), the order Blender's
importer assumes by default; pick XYZ in Nuke's camera (rot_order) when importing there. The scene's
own axes are the world's: no axis is swapped. ``.jsonl`` writes the same, plus eye, target, up and
the 4x4 camera-to-world matrix, one JSON object per frame, for scripts.

Stereo (camera.stereo): a packed frame (over-under, side-by-side) holds two cameras and is refused; export
each eye (``--set camera.stereo=left``, then ``=right``). A perspective eye's camera is at the eye's own
position with the rig's orientation and an off-axis frustum: ``.jsonl`` adds ``stereo``,
``eye_separation``, ``convergence`` and ``shift_x``, the frustum's horizontal shift in image widths
(positive: it looks to the right; Blender's camera shift_x for a landscape frame), which ``.chan`` cannot
hold, so a ``.chan`` of a perspective eye with a non-zero shift is refused. An omni-directional eye
(fisheye, equirect) starts each ray on a circle about the rig's centre: its export is the rig's camera,
``.jsonl`` saying ``stereo`` and ``eye_separation``.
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
    the camera (clbox.engine.program.camera_frame; a perspective stereo eye at its own position)."""
    from ..engine.program import camera_frame, eye_position

    _, fwd, right, up = camera_frame(scene.camera)
    eye = eye_position(scene)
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
    """One row per frame: frame, translate, rotate (Euler XYZ degrees), vfov, eye, target, up, matrix;
    a stereo eye's also stereo, eye_separation and (perspective) convergence and shift_x."""
    from ..engine.program import convergence_distance, eye_shift
    from ..scene.stereo import STEREO_PACKED, eye_size

    if anim.base.fractal.dim == 2:
        raise ClboxError(f"{anim.name} is a 2D animation: it has a view window, not a camera to export")
    rows = []
    for i in frames:
        scene = anim.scene_at(i, extra)
        cam = scene.camera
        if cam.stereo in STEREO_PACKED:
            raise ClboxError(f"{anim.name}: camera.stereo = \"{cam.stereo}\" packs two cameras in one frame; export "
                             f"each eye's camera: --set camera.stereo=left, then --set camera.stereo=right")
        m = camera_to_world(scene)
        row = {"frame": i, "translate": [float(v) for v in m[:3, 3]], "rotate": list(euler_xyz(m[:3, :3])),
               "vfov": float(cam.fov), "eye": list(cam.eye), "target": list(cam.target), "up": list(cam.up),
               "matrix": m.tolist()}
        if cam.stereo != "off":
            row.update(stereo=cam.stereo, eye_separation=float(cam.eye_separation))
            if cam.projection == "perspective":
                w, h = eye_size(scene)
                span = 2 * (w / h) * math.tan(math.radians(cam.fov) / 2)  # the image's width in tan units
                row.update(convergence=float(convergence_distance(scene) or 0.0),
                           shift_x=-float(eye_shift(scene) or 0.0) / span + 0.0)  # + 0.0: no -0.0
        rows.append(row)
    return rows


def export_camera(anim, path: Path, frames: list[int], extra: dict | None = None) -> Path:
    """Write the camera of ``frames`` to ``path`` (.chan or .jsonl, by its extension), atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ClboxError(f"--export-camera {path}: write a .chan (Nuke, Blender) or .jsonl file")
    rows = camera_rows(anim, frames, extra)
    if suffix == ".chan" and any(r.get("shift_x") for r in rows):
        eye = rows[0]["stereo"]
        raise ClboxError(f"--export-camera {path}: a .chan has no lens shift, and the {eye} eye's off-axis "
                         f"camera needs one (shift_x {rows[0]['shift_x']:.6g} image widths); write a .jsonl, "
                         f"which has it")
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
