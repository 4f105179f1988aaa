"""The render camera as compositing tools see it: OpenEXR's worldToCamera and worldToNDC matrices, the
frame rate and timecode of a sequence frame, and screen-space motion vectors.

Conventions (OpenEXR StandardAttributes, RenderMan): camera space is x right, y up and +z along the view
(points in front have z > 0); NDC has (0, 0) at the image's top-left corner and (1, 1) at its bottom-right,
y down. clbox's perspective camera maps a camera-space point to the image point
``fx = 1/2 + x / (2 a F z)``, ``fy = 1/2 - y / (2 F z)`` (a = width / height, F = tan(fov / 2): fov is
vertical), which is what ``world_to_ndc`` encodes (its third output is 1/z). Imath multiplies row vectors
(p' = p M), so a column-vector NumPy matrix is written transposed (``exr_matrix``).
Matrices are for the 3D view space: for a 4D scene, the slice's 3D space.

Stereo (camera.stereo, docs/pipeline.md): a "left" or "right" perspective frame's camera is its eye's,
at the eye's own position with the rig's axes, and its worldToNDC is the eye's off-axis frustum (exact:
the shifted sensor adds shift / (2 a F) to fx). A packed frame (over-under, side-by-side) holds two
cameras: its header carries the rig centre's worldToCamera (whose z is the Z of either half: the eyes
move along x only) and no worldToNDC; its motion vectors are computed eye by eye, each half with its
own eye's projection. An omni-directional eye (fisheye, equirect) has no single position: its camera is
the rig centre's.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from ..scene.model import Scene
from ..scene.stereo import STEREO_PACKED, eye_scene, eye_size, stereo_eyes
from .program import camera_frame, convergence_distance, eye_position, eye_shift

# NTSC-family rates as broadcast writes them (24000/1001, not a float's nearest fraction)
_NTSC = {23.976: (24000, 1001), 29.97: (30000, 1001), 47.952: (48000, 1001), 59.94: (60000, 1001),
         119.88: (120000, 1001)}


def world_to_camera(scene: Scene) -> np.ndarray:
    """4x4 (column vectors) from world to camera space: rows right, up, forward, then the eye's translation
    (a perspective stereo eye's own position; a packed frame's or an omni-directional eye's: the rig's)."""
    _, fwd, right, up = camera_frame(scene.camera)
    eye = eye_position(scene)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = right, up, fwd
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def camera_to_ndc(scene: Scene) -> np.ndarray:
    """4x4 (column vectors) from camera space to NDC (homogeneous: divide by the fourth output, z); a
    stereo eye's image is its own (its size; a perspective eye's shifted sensor moves fx by shift / (2 a F))."""
    w, h = eye_size(scene)
    a = w / h
    f = math.tan(math.radians(scene.camera.fov) / 2)
    shift = eye_shift(scene) or 0.0
    return np.array([[1 / (2 * a * f), 0.0, 0.5 + shift / (2 * a * f), 0.0],
                     [0.0, -1 / (2 * f), 0.5, 0.0],
                     [0.0, 0.0, 0.0, 1.0],
                     [0.0, 0.0, 1.0, 0.0]])


def world_to_ndc(scene: Scene) -> np.ndarray:
    return camera_to_ndc(scene) @ world_to_camera(scene)


def exr_matrix(m: np.ndarray) -> tuple[float, ...]:
    """16 floats in Imath's order (row vectors: the translation in elements 12-14)."""
    return tuple(float(v) for v in np.asarray(m, dtype=np.float64).T.ravel())


def project(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(..., 3) world points through a column-vector 4x4 projective matrix: (..., 3) after the divide."""
    p = np.asarray(points, dtype=np.float64)
    h = p @ m[:, :3].T + m[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return h[..., :3] / h[..., 3:4]


def frame_rate(fps: float) -> tuple[int, int]:
    """framesPerSecond as the rational n/d that editorial tools expect (23.976 -> 24000/1001)."""
    for rate, nd in _NTSC.items():
        if abs(fps - rate) < 5e-4:
            return nd
    f = Fraction(fps).limit_denominator(1001)
    return f.numerator, f.denominator


def timecode(frame: int, fps: float) -> tuple[int, int]:
    """SMPTE timecode of a frame number counted from 00:00:00:00 at the nominal (integer) rate, as
    OpenEXR stores it: (BCD time, user bits), frame units in bits 0-3, tens 4-5, seconds 8-14,
    minutes 16-22, hours 24-29 (non-drop-frame)."""
    rate = max(1, round(fps))
    f = max(0, int(frame))
    hours, rest = divmod(f, rate * 3600)
    minutes, rest = divmod(rest, rate * 60)
    seconds, frames = divmod(rest, rate)
    hours %= 24

    def bcd(v: int) -> int:
        return (v // 10) << 4 | v % 10

    return bcd(frames) | bcd(seconds) << 8 | bcd(minutes) << 16 | bcd(hours) << 24, 0


def exr_header(scene: Scene, *, fps: float | None = None, frame: int | None = None) -> dict[str, tuple[str, object]]:
    """The standard EXR attributes of a frame: worldToCamera (3D/4D), worldToNDC (perspective only: the
    fisheye and equirect maps are not projective; not for a packed stereo frame, which has two),
    framesPerSecond and timeCode (sequence frames); a stereo frame's clbox:stereo (the layout or the eye),
    clbox:eyeSeparation and (perspective) clbox:convergence."""
    header: dict[str, tuple[str, object]] = {}
    if scene.fractal.dim >= 3:
        cam = scene.camera
        header["worldToCamera"] = ("matrix", exr_matrix(world_to_camera(scene)))
        if cam.projection == "perspective" and cam.stereo not in STEREO_PACKED:
            header["worldToNDC"] = ("matrix", exr_matrix(world_to_ndc(scene)))
        if cam.stereo != "off":
            header["clbox:stereo"] = ("string", cam.stereo)
            header["clbox:eyeSeparation"] = ("float", float(cam.eye_separation))
            if cam.projection == "perspective":
                header["clbox:convergence"] = ("float", float(convergence_distance(scene) or 0.0))
    if fps:
        header["framesPerSecond"] = ("rational", frame_rate(fps))
        if frame is not None:
            header["smpte:TimeCode"] = ("timecode", timecode(frame, fps))
    return header


def motion_vectors(scene: Scene, following: Scene, position: np.ndarray, hit: np.ndarray) -> np.ndarray:
    """(H, W, 2) screen-space motion in pixels per frame, from this frame to ``following`` (the next
    frame's scene), of the world points ``position`` (the P pass) seen by a perspective camera:
    X to the right, Y up (Nuke's convention); 0 where ``hit`` is False. Only the camera's motion moves a
    point (the set itself has no trackable surface points). A packed stereo frame: each eye's half with
    that eye's camera, this frame's and the following's."""
    if scene.fractal.dim >= 3 and scene.camera.stereo in STEREO_PACKED:
        mv = np.zeros(position.shape[:2] + (2,), np.float32)
        for name, (x0, y0, ew, eh) in stereo_eyes(scene):
            part = (slice(y0, y0 + eh), slice(x0, x0 + ew))
            mv[part] = motion_vectors(eye_scene(scene, name), eye_scene(following, name), position[part], hit[part])
        return mv
    w, h = scene.render.width, scene.render.height
    now = project(position, world_to_ndc(scene))
    then = project(position, world_to_ndc(following))
    mv = np.zeros(position.shape[:2] + (2,), np.float32)
    d = then[..., :2] - now[..., :2]
    ok = hit & np.isfinite(d).all(axis=-1) & (then[..., 2] > 0)
    mv[..., 0] = np.where(ok, d[..., 0] * w, 0.0)
    mv[..., 1] = np.where(ok, -d[..., 1] * h, 0.0)
    return mv
