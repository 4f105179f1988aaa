"""Camera navigation for the studio: mouse and key moves as pure NumPy math on plain values (no OpenCL,
no server), so the page's moves are the same numbers a render would use and can be tested alone.

3D: a ``Camera3`` (eye, target, up) as the kernel reads it (``clbox.engine.program.camera_frame``):
forward f = unit(target - eye), up u = unit(up - (up.f) f), right r = f x u; the image's right is +r,
its top +u. Every move returns a new Camera3 with up re-orthonormalised against the new view direction
(unit length) and the target at the same distance from the eye unless its docstring says otherwise.

Drags (``orbit``, ``look``) and key turns (``turn``) are one rotation each, about the axis
-yaw u + pitch r by the angle |(yaw, pitch)| (for a pure horizontal drag: a yaw about the camera's up,
for a pure vertical one: a pitch about its right); being one rotation about an axis that the rotation
keeps, the opposite drag from the new camera undoes it exactly. The angle rule is Mandelbulber2's: a drag
across the whole image width turns pi/2 (dx / width x pi/2; dy / width x pi/2 too, so both axes turn alike).
A drag right turns the view right (positive yaw), a drag down turns it down (negative pitch): about the
eye (``look``) that is a mouse-look; about a pivot in front of the eye (``orbit``) the camera swings the
other way round the pivot and the scene turns with the mouse.

2D: ``view.center`` and ``view.width`` as kernels/render2d.cl maps a pixel to the plane (``plane_point``).
Invalid input (non-finite numbers, a zero-length view direction, up parallel to it) raises RenderError.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..engine.program import eye_shift
from ..errors import RenderError
from ..scene.model import Scene
from ..scene.stereo import STEREO_PACKED

Vec3 = tuple[float, float, float]
Vec2 = tuple[float, float]

# up closer than this (relative) to the view direction has no usable perpendicular part
_PARALLEL = 1e-9
DEFAULT_STEP_FLOOR = 1e-6


def _finite(value: float, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise RenderError(f"{what} must be a number, got {value!r}") from e
    if not math.isfinite(v):
        raise RenderError(f"{what} must be finite, got {v}")
    return v


def _vec(value: Sequence[float] | np.ndarray, n: int, what: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RenderError(f"{what} must be {n} numbers, got {value!r}") from e
    if a.shape != (n,):
        raise RenderError(f"{what} must be {n} numbers, got {value!r}")
    if not np.isfinite(a).all():
        raise RenderError(f"{what} must be finite, got {tuple(float(x) for x in a)}")
    return a


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n == 0.0:
        raise RenderError(f"{what} must be a non-zero vector, got {tuple(float(x) for x in v)}")
    return v / n


def _tuple3(v: Sequence[float] | np.ndarray, what: str) -> Vec3:
    a = _vec(v, 3, what)  # a move that overflowed is refused, never handed on as inf/NaN
    return float(a[0]), float(a[1]), float(a[2])


@dataclass(frozen=True)
class Camera3:
    """A 3D camera as plain floats (eye, target, up), what the studio sends back as --set values."""

    eye: Vec3
    target: Vec3
    up: Vec3

    def __post_init__(self) -> None:
        for name in ("eye", "target", "up"):
            object.__setattr__(self, name, _tuple3(getattr(self, name), f"camera.{name}"))

    @classmethod
    def from_scene(cls, scene: Scene) -> Camera3:
        cam = scene.camera
        return cls(_tuple3(cam.eye, "camera.eye"), _tuple3(cam.target, "camera.target"), _tuple3(cam.up, "camera.up"))

    def as_sets(self) -> dict[str, Vec3]:
        return {"camera.eye": self.eye, "camera.target": self.target, "camera.up": self.up}

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """eye, forward, right, up (orthonormal), as the kernel builds them; RenderError if degenerate."""
        eye = np.asarray(self.eye, dtype=np.float64)
        fwd = _unit(np.asarray(self.target, dtype=np.float64) - eye, "camera.target - camera.eye")
        up0 = np.asarray(self.up, dtype=np.float64)
        n_up = float(np.linalg.norm(up0))
        if n_up == 0.0:
            raise RenderError("camera.up must be a non-zero vector, got (0, 0, 0)")
        up = up0 - float(np.dot(fwd, up0)) * fwd
        if float(np.linalg.norm(up)) <= _PARALLEL * n_up:
            raise RenderError(f"camera.up {self.up} is parallel to the view direction "
                              f"{tuple(float(x) for x in fwd)}: no image up to keep")
        up = _unit(up, "camera.up (orthogonalised against the view direction)")
        right = _unit(np.cross(fwd, up), "camera right vector")
        return eye, fwd, right, up

    @property
    def distance(self) -> float:
        """|target - eye|: what every rotation keeps."""
        return float(np.linalg.norm(np.subtract(self.target, self.eye)))


def _make(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> Camera3:
    """A Camera3 with up re-orthonormalised against target - eye (checked: never NaN)."""
    fwd = _unit(_vec(target, 3, "camera.target") - _vec(eye, 3, "camera.eye"), "camera.target - camera.eye")
    u0 = _vec(up, 3, "camera.up")
    u = u0 - float(np.dot(fwd, u0)) * fwd
    if float(np.linalg.norm(u)) <= _PARALLEL * float(np.linalg.norm(u0)):
        raise RenderError("the move left camera.up parallel to the view direction")
    u = _unit(u, "camera.up")
    return Camera3(_tuple3(eye, "camera.eye"), _tuple3(target, "camera.target"), _tuple3(u, "camera.up"))


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """3x3 right-handed rotation by ``angle`` radians about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _turn_matrix(right: np.ndarray, up: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """The one rotation for a yaw (radians, + turns the view right) and pitch (+ turns it up): about the
    axis -yaw u + pitch r by |(yaw, pitch)|, so that the opposite turn from the result undoes it exactly."""
    w = -yaw * up + pitch * right
    angle = float(np.linalg.norm(w))
    if angle == 0.0:
        return np.eye(3)
    return _rotation(w / angle, angle)


def _drag_angles(dx: float, dy: float, width: float) -> tuple[float, float]:
    """(yaw, pitch) in radians of a drag of (dx, dy) pixels (y down) over an image ``width`` pixels wide:
    Mandelbulber2's rule, a full-width drag is pi/2; drag right: yaw right, drag down: pitch down."""
    w = _finite(width, "image width")
    if w <= 0:
        raise RenderError(f"image width must be positive, got {w:g}")
    return _finite(dx, "dx") / w * (math.pi / 2), -_finite(dy, "dy") / w * (math.pi / 2)


def pixel_ray(scene: Scene, px: float, py: float) -> np.ndarray:
    """The unit world direction of the kernel's eye ray through image point (px, py) in pixels of the
    render.width x render.height image ((0, 0) its top-left corner, pixel i's centre at i + 0.5), as
    clbox_eye_ray (kernels/clbox_camera.h) builds it with fx = px / W, fy = py / H, a = W / H, F = tan(fov/2):
    perspective d = f + ((2 fx - 1) a F - shift) r + (1 - 2 fy) F u (shift: a single stereo eye's sensor
    shift; its origin is eye_position(scene)); fisheye and equirect the same maps as the kernel (a point
    outside the fisheye circle has no ray: RenderError). A packed stereo frame is taken as one mono image
    (the rig centre's camera), not eye by eye. The lens (aperture) is not sampled: the pinhole ray."""
    if scene.fractal.dim < 3:
        raise RenderError("pixel_ray needs a 3D or 4D scene (a 2D scene has no camera: use plane_point)")
    _, fwd, right, up = Camera3.from_scene(scene).basis()
    W, H = int(scene.render.width), int(scene.render.height)
    fx, fy = _finite(px, "px") / W, _finite(py, "py") / H
    aspect = W / H
    cam = scene.camera
    if cam.projection == "perspective":
        f = math.tan(math.radians(float(cam.fov)) / 2)
        shift = 0.0 if cam.stereo in STEREO_PACKED else (eye_shift(scene) or 0.0)
        d = fwd + (((2 * fx - 1) * aspect) * f - shift) * right + ((1 - 2 * fy) * f) * up
        return _unit(d, "the pixel's ray")
    if cam.projection == "fisheye":
        cx = (2 * fx - 1) * max(aspect, 1.0)
        cy = (1 - 2 * fy) * max(1 / aspect, 1.0)
        r = math.hypot(cx, cy)
        if r > 1.0:
            raise RenderError(f"image point ({px:g}, {py:g}) is outside the fisheye circle: the kernel traces "
                              f"no ray there")
        theta = r * math.radians(float(cam.fisheye_angle)) / 2
        rs = math.sin(theta) / r if r > 0 else 0.0
        a, b, c = cx * rs, cy * rs, math.cos(theta)
    elif cam.projection == "equirect":
        lon, lat = (2 * fx - 1) * math.pi, (0.5 - fy) * math.pi
        a, b, c = math.cos(lat) * math.sin(lon), math.sin(lat), math.cos(lat) * math.cos(lon)
    else:
        raise RenderError(f"pixel_ray: unknown camera.projection {cam.projection!r}")
    return _unit(c * fwd + a * right + b * up, "the pixel's ray")


def orbit(cam: Camera3, pivot: Sequence[float], dx: float, dy: float, width: float, height: float) -> Camera3:
    """A drag of (dx, dy) pixels turns eye and target rigidly about the world point ``pivot``: horizontal
    drags yaw about the camera's up, vertical ones pitch about its right, a full-width drag pi/2 (height
    is accepted for symmetry with look; the rule scales dy by the width too). The distances eye-pivot and
    eye-target are kept; a drag right swings the camera left round the pivot, so the scene follows the mouse."""
    p = _vec(pivot, 3, "pivot")
    _finite(height, "image height")
    eye, _, right, up = cam.basis()
    yaw, pitch = _drag_angles(dx, dy, width)
    m = _turn_matrix(right, up, yaw, pitch)
    target = np.asarray(cam.target, dtype=np.float64)
    return _make(p + m @ (eye - p), p + m @ (target - p), m @ up)


def look(cam: Camera3, dx: float, dy: float, width: float, height: float) -> Camera3:
    """Mouse look: a drag of (dx, dy) pixels turns the target about the eye (right: look right, down: look
    down), by the orbit's angle rule (a full-width drag turns pi/2)."""
    _finite(height, "image height")
    yaw, pitch = _drag_angles(dx, dy, width)
    return turn(cam, math.degrees(yaw), math.degrees(pitch))


def turn(cam: Camera3, yaw_deg: float, pitch_deg: float) -> Camera3:
    """A key turn about the eye: yaw (degrees, + to the right) about the camera's up and pitch (+ up)
    about its right, as one rotation (so the opposite key undoes it); the studio's key step is 15 degrees."""
    eye, fwd, right, up = cam.basis()
    m = _turn_matrix(right, up, math.radians(_finite(yaw_deg, "yaw")), math.radians(_finite(pitch_deg, "pitch")))
    return _make(eye, eye + cam.distance * (m @ fwd), m @ up)


def roll(cam: Camera3, degrees: float) -> Camera3:
    """Rotate up about the view direction by ``degrees`` (right-handed about forward: + tilts up towards
    the camera's right, so the picture turns counter-clockwise); eye and target stay."""
    eye, fwd, _, up = cam.basis()
    m = _rotation(fwd, math.radians(_finite(degrees, "roll")))
    return _make(eye, np.asarray(cam.target, dtype=np.float64), m @ up)


def fly(cam: Camera3, right: float, up: float, forward: float, step: float) -> Camera3:
    """Translate eye and target together by step x (right R + up U + forward F) of the camera's basis
    (right, up, forward: the key axes, usually -1, 0 or 1; not normalised), so the view is kept."""
    eye, f, r, u = cam.basis()
    k = _finite(step, "step")
    move = k * (_finite(right, "right") * r + _finite(up, "up") * u + _finite(forward, "forward") * f)
    return _make(eye + move, np.asarray(cam.target, dtype=np.float64) + move, u)


def dolly(cam: Camera3, direction: Sequence[float], distance: float) -> Camera3:
    """Move eye and target together by ``distance`` along the world ``direction`` (normalised here; the
    cursor's pixel_ray, say), so the camera flies toward what is under the cursor without turning."""
    eye, _, _, u = cam.basis()
    d = _unit(_vec(direction, 3, "direction"), "direction")
    move = _finite(distance, "distance") * d
    return _make(eye + move, np.asarray(cam.target, dtype=np.float64) + move, u)


def step_length(de: float, fraction: float = 0.5, speed: float = 1.0, *, default: float = 0.01,
                floor: float = DEFAULT_STEP_FLOOR) -> float:
    """A key step: fraction x |DE at the eye| x speed, so steps shrink as the surface nears and never
    cross it; at least ``floor`` (a step of 0 would stall). A NaN or infinite DE (the eye far outside,
    or a failed estimate) uses ``default`` in place of fraction x |DE|."""
    frac, spd = _finite(fraction, "fraction"), _finite(speed, "speed")
    dflt, flo = _finite(default, "default"), _finite(floor, "floor")
    if frac < 0 or spd < 0 or dflt <= 0 or flo <= 0:
        raise RenderError(f"step_length needs fraction >= 0, speed >= 0, default > 0 and floor > 0, got "
                          f"fraction={frac:g}, speed={spd:g}, default={dflt:g}, floor={flo:g}")
    try:
        d = float(de)
    except (TypeError, ValueError) as e:
        raise RenderError(f"DE must be a number, got {de!r}") from e
    base = frac * abs(d) if math.isfinite(d) else dflt
    step = base * spd
    return max(flo, step) if math.isfinite(step) else max(flo, dflt * spd)


# ---- 2D: view.center, view.width ---------------------------------------------------------------------

def _view(center: Sequence[float], width: float, image_w: float, image_h: float) -> tuple[np.ndarray, float, float,
                                                                                            float]:
    c = _vec(center, 2, "view.center")
    w = _finite(width, "view.width")
    if w <= 0:
        raise RenderError(f"view.width must be positive, got {w:g}")
    iw, ih = _finite(image_w, "image width"), _finite(image_h, "image height")
    if iw <= 0 or ih <= 0:
        raise RenderError(f"the image size must be positive, got {iw:g} x {ih:g}")
    return c, w, iw, ih


def _offset(width: float, px: float, py: float, image_w: float, image_h: float) -> np.ndarray:
    fx, fy = _finite(px, "px") / image_w, _finite(py, "py") / image_h
    return np.array([width * (fx - 0.5), width * ((0.5 - fy) * (image_h / image_w))])


def _tuple2(v: Sequence[float] | np.ndarray, what: str) -> Vec2:
    a = _vec(v, 2, what)
    return float(a[0]), float(a[1])


def plane_point(center: Sequence[float], width: float, px: float, py: float, image_w: float,
                image_h: float) -> Vec2:
    """The plane point of image point (px, py) (pixels, (0, 0) the top-left corner, pixel i's centre at
    i + 0.5), exactly as kernels/render2d.cl line 118 maps a sample:
    ``c0 = (cx + width (fx - 1/2), cy + width ((1/2 - fy) H / W))``, fx = px / W, fy = py / H: view.width is
    the horizontal extent, the plane's y grows up the image, pixels are square (width / W plane units)."""
    c, w, iw, ih = _view(center, width, image_w, image_h)
    return _tuple2(c + _offset(w, px, py, iw, ih), "plane point")


def pan_2d(center: Sequence[float], width: float, dx: float, dy: float, image_w: float, image_h: float) -> Vec2:
    """The new view.center after a drag of (dx, dy) pixels (y down) that the picture follows: the plane
    point under the mouse stays under it (center - (dx, -dy) width / W)."""
    c, w, iw, _ = _view(center, width, image_w, image_h)
    s = w / iw
    return _tuple2(c - np.array([_finite(dx, "dx") * s, -_finite(dy, "dy") * s]), "view.center")


def zoom_2d(center: Sequence[float], width: float, px: float, py: float, factor: float, image_w: float,
            image_h: float) -> tuple[Vec2, float]:
    """(view.center, view.width) after scaling the width by ``factor`` (< 1 zooms in) about image point
    (px, py): the plane point under the cursor stays under it."""
    c, w, iw, ih = _view(center, width, image_w, image_h)
    k = _finite(factor, "zoom factor")
    if k <= 0:
        raise RenderError(f"the zoom factor must be positive, got {k:g}")
    new_w = _finite(w * k, "view.width after the zoom")
    if new_w <= 0:
        raise RenderError(f"the zoom left view.width at {new_w:g}")
    off = _offset(w, px, py, iw, ih)
    return _tuple2(c + off - k * off, "view.center"), new_w
