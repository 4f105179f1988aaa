"""Tests for clbox.anim.camera: keys are hit, up stays unit and orthogonal, degenerate ups are safe."""
from __future__ import annotations

import numpy as np
import pytest

from clbox.anim.camera import CameraPath
from clbox.anim.interpolate import Track
from clbox.errors import ClboxError

KEYS = [
    (0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    (30, (5.0, 1.0, 0.0), (0.5, 0.0, 0.0), (0.0, 1.0, 0.3)),
    (45, (0.0, 3.0, -4.0), (0.0, 0.5, 0.0), (1.0, 1.0, 0.0)),
    (100, (-2.0, -1.0, 3.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0)),
]


def check_basis(eye, target, up):
    for v in (eye, target, up):
        assert isinstance(v, np.ndarray) and v.dtype == np.float64 and v.shape == (3,)
        assert np.all(np.isfinite(v))
    view = target - eye
    assert abs(np.dot(up, view)) / np.linalg.norm(view) < 1e-12
    assert abs(np.linalg.norm(up) - 1.0) < 1e-12


def test_passes_through_keys():
    path = CameraPath(KEYS)
    for frame, eye, target, up in KEYS:
        e, t, u = path.at(frame)
        np.testing.assert_array_equal(e, eye)
        np.testing.assert_array_equal(t, target)
        view = np.subtract(target, eye)
        view /= np.linalg.norm(view)
        expect = np.asarray(up) - np.dot(up, view) * view
        np.testing.assert_allclose(u, expect / np.linalg.norm(expect), atol=1e-12)


def test_eye_and_target_follow_catmull_rom_tracks():
    path = CameraPath(KEYS)
    eye = Track([(k[0], k[1]) for k in KEYS], "catmull-rom")
    target = Track([(k[0], k[2]) for k in KEYS], "catmull-rom")
    for f in (7.5, 33.0, 80.0):
        e, t, _ = path.at(f)
        np.testing.assert_allclose(e, eye.value(f), atol=1e-12)
        np.testing.assert_allclose(t, target.value(f), atol=1e-12)
    # and it is really a spline, not linear: between keys 0 and 30 the eye is off the chord
    e, _, _ = path.at(15)
    assert np.linalg.norm(e - 0.5 * (np.array(KEYS[0][1]) + KEYS[1][1])) > 1e-3


def test_up_orthogonal_at_200_frames():
    path = CameraPath(KEYS)
    for f in np.linspace(-10, 110, 200):
        check_basis(*path.at(f))


def test_degenerate_up_parallel_to_view():
    # up along the view direction at a key, and at every frame of a straight dolly
    keys = [
        (0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
        (10, (0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    ]
    path = CameraPath(keys)
    for f in np.linspace(0, 10, 41):
        check_basis(*path.at(f))
    # one-key path looking straight down with up = down
    down = CameraPath([(0, (0.0, 10.0, 0.0), (0.0, 0.0, 0.0), (0.0, -1.0, 0.0))])
    check_basis(*down.at(3))


def test_degenerate_falls_back_to_neighbouring_key_up():
    keys = [
        (0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        (10, (0.0, 5.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),  # looking straight down, up = +y
    ]
    e, t, u = CameraPath(keys).at(10)
    check_basis(e, t, u)
    np.testing.assert_allclose(u, [0.0, 0.0, 1.0], atol=1e-12)  # key 0's up made orthogonal


def test_up_passing_through_zero_and_zero_key_up():
    keys = [
        (0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        (10, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, -1.0, 0.0)),  # interpolated up is 0 at frame 5
    ]
    path = CameraPath(keys)
    for f in np.linspace(0, 10, 21):
        check_basis(*path.at(f))
    zero = CameraPath([(0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))])
    check_basis(*zero.at(0))


def test_eye_meets_target_between_keys_gives_no_nan():
    keys = [
        (0, (0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        (10, (2.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ]
    path = CameraPath(keys)
    e, t, u = path.at(5)
    np.testing.assert_array_equal(e, t)  # they really do meet
    assert np.all(np.isfinite(u)) and abs(np.linalg.norm(u) - 1.0) < 1e-12


def test_loop_extend():
    keys = KEYS + [(130, *KEYS[0][1:])]
    path = CameraPath(keys, extend="loop")
    for f in (5.0, 40.0, 90.0):
        for a, b in zip(path.at(f), path.at(f + 130)):
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_bad_keys():
    with pytest.raises(ClboxError, match="eye equal to target"):
        CameraPath([(0, (1.0, 2.0, 3.0), (1.0, 2.0, 3.0), (0.0, 1.0, 0.0))])
    with pytest.raises(ClboxError, match=r"camera eye at frame 0 must be 3 numbers"):
        CameraPath([(0, (1.0, 2.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))])
    with pytest.raises(ClboxError, match="at least one key"):
        CameraPath([])
    with pytest.raises(ClboxError, match="strictly increasing"):
        CameraPath([KEYS[1], KEYS[0]])
