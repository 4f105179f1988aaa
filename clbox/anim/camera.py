"""A keyframed camera: eye and target on smooth splines, up kept exactly perpendicular to the view.

The renderer builds its camera basis from (eye, target, up) and assumes ``up`` is a unit vector
orthogonal to the view direction; interpolating ``up`` on its own does not keep that, so every
frame re-orthogonalises it (Gram-Schmidt) and never lets a degenerate case turn into NaN.
"""
from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

from clbox.errors import ClboxError

from .interpolate import Track

__all__ = ["CameraPath"]

_AXES = (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
_PARALLEL = 1e-6  # an up whose part orthogonal to the view is below this (relative) is unusable


def _vec3(v, what: str, frame: float) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ClboxError(f"camera {what} at frame {frame:g} must be 3 numbers, got {v!r}") from None
    if a.shape != (3,):
        raise ClboxError(f"camera {what} at frame {frame:g} must be 3 numbers, got {v!r}")
    if not np.all(np.isfinite(a)):
        raise ClboxError(f"camera {what} at frame {frame:g} must be finite, got {v!r}")
    return a


def _orthonormal_up(candidate: np.ndarray, forward: np.ndarray) -> np.ndarray | None:
    """candidate made unit and orthogonal to unit ``forward``, or None if (nearly) parallel/zero."""
    n = float(np.linalg.norm(candidate))
    if not n > 0.0:
        return None
    u = candidate / n
    u = u - np.dot(u, forward) * forward
    norm = float(np.linalg.norm(u))
    if norm < _PARALLEL:
        return None
    u /= norm
    u = u - np.dot(u, forward) * forward  # second pass: orthogonal to rounding error
    return u / np.linalg.norm(u)


class CameraPath:
    """Camera keys ``(frame, eye, target, up)`` interpolated for any frame.

    eye and target follow non-uniform Catmull-Rom splines (``Track(..., "catmull-rom")``), so the
    camera passes through every key without the kinks of linear motion. The key ups are normalised
    and interpolated the same way, then each frame the result is made orthogonal to
    (target - eye) and unit length. If that is impossible (up parallel to the view, or zero) the up
    falls back to the surrounding keys' ups and finally to the world axis least aligned with the
    view, so it stays finite and deterministic. ``extend`` is as for Track.
    """

    def __init__(self, keys: Sequence[tuple], extend: str = "hold"):
        keys = list(keys)
        if not keys:
            raise ClboxError("a camera path needs at least one key")
        eyes, targets, ups, dirs = [], [], [], []
        for item in keys:
            try:
                frame, eye, target, up = item
            except (TypeError, ValueError):
                raise ClboxError(f"a camera key must be (frame, eye, target, up), got {item!r}") from None
            try:
                frame = float(frame)
            except (TypeError, ValueError):
                raise ClboxError(f"camera key frame must be a number, got {frame!r}") from None
            eye = _vec3(eye, "eye", frame)
            target = _vec3(target, "target", frame)
            up = _vec3(up, "up", frame)
            with np.errstate(over="ignore", invalid="ignore"):  # huge coordinates: said below, not warned
                view = target - eye
                vn, un = float(np.linalg.norm(view)), float(np.linalg.norm(up))
            if not vn > 0.0:
                raise ClboxError(f"camera key at frame {frame:g} has eye equal to target")
            if not (math.isfinite(vn) and math.isfinite(un)):
                raise ClboxError(f"camera key at frame {frame:g}: eye, target and up must be far smaller "
                                 f"(their distances overflow a float)")
            eyes.append((frame, eye))
            targets.append((frame, target))
            ups.append((frame, up / un if un > 0.0 else up))
            dirs.append((frame, view / vn))
        self.eye = Track(eyes, "catmull-rom", extend=extend)
        self.target = Track(targets, "catmull-rom", extend=extend)
        self.up = Track(ups, "catmull-rom", extend=extend)
        # Only used when the interpolated eye and target meet between keys.
        self._direction = Track(dirs, "catmull-rom", extend=extend)
        self._key_ups = [u for _, u in ups]
        self.frames = self.eye.frames
        self.extend = extend

    def _forward(self, frame: float, eye: np.ndarray, target: np.ndarray) -> np.ndarray:
        view = target - eye
        n = float(np.linalg.norm(view))
        if n > 1e-12 * max(1.0, float(np.linalg.norm(eye))):
            return view / n
        d = self._direction.value(frame)
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-12 else np.array([0.0, 0.0, -1.0])

    def at(self, frame: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eye, target, up) at ``frame``; up is unit length and orthogonal to target - eye."""
        eye = self.eye.value(frame)
        target = self.target.value(frame)
        forward = self._forward(frame, eye, target)
        up = _orthonormal_up(self.up.value(frame), forward)
        if up is None:
            up = self._fallback_up(frame, forward)
        return eye, target, up

    def _fallback_up(self, frame: float, forward: np.ndarray) -> np.ndarray:
        """A stable perpendicular when the interpolated up is unusable: nearest keys' ups, then an axis."""
        f = self.eye._local_frame(float(frame))
        i = bisect.bisect_right(self.frames, f) - 1
        i = min(max(i, 0), len(self.frames) - 1)
        for j in (i, i + 1, i - 1):
            if 0 <= j < len(self._key_ups):
                up = _orthonormal_up(self._key_ups[j], forward)
                if up is not None:
                    return up
        axis = min(_AXES, key=lambda a: abs(float(np.dot(a, forward))))  # |cos| <= 1/sqrt(3): always usable
        up = _orthonormal_up(axis, forward)
        assert up is not None
        return up

    def __repr__(self) -> str:
        return f"CameraPath({len(self.frames)} keys, extend={self.extend!r})"
