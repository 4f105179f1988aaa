"""The studio's camera navigation (clbox/studio/navigate.py): pure NumPy, checked against the engine's own
projection (camera_space.world_to_ndc), the 2D kernel's pixel mapping as written in kernels/render2d.cl,
and invariants of each move (distances, angles, exact undo, orthonormal up)."""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clbox.engine.camera_space import project, world_to_ndc
from clbox.engine.program import camera_frame, eye_position
from clbox.errors import RenderError
from clbox.scene.loader import load_scene
from clbox.studio import navigate as nav
from clbox.studio.navigate import Camera3

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scene():
    return load_scene(ROOT / "animations" / "paper" / "fig3d.toml", ["render.width=320", "render.height=180"])


@pytest.fixture(scope="module")
def cam(scene):
    return Camera3.from_scene(scene)


def _angle(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(max(-1.0, min(1.0, float(c)))))


def _fwd(c: Camera3) -> np.ndarray:
    d = np.subtract(c.target, c.eye)
    return d / np.linalg.norm(d)


def _close(a, b, tol=1e-9) -> bool:
    return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=tol))


# ---- Camera3 ---------------------------------------------------------------------------------------------

def test_camera3_reads_the_scene_and_writes_sets_of_python_floats(scene, cam):
    assert cam.eye == tuple(scene.camera.eye) and cam.target == tuple(scene.camera.target)
    sets = cam.as_sets()
    assert set(sets) == {"camera.eye", "camera.target", "camera.up"}
    for v in sets.values():
        assert len(v) == 3 and all(type(x) is float for x in v)
    c = Camera3(np.array([1, 2, 3]), (np.float32(0), 0, 0), [0, 1, 0])  # type: ignore[arg-type]
    assert all(type(x) is float for v in c.as_sets().values() for x in v)
    # the scene takes them back as --set values
    moved = scene.replace(**nav.turn(cam, 10, 0).as_sets())
    assert tuple(moved.camera.target) == nav.turn(cam, 10, 0).target


def test_the_basis_is_the_kernels(cam):
    eye, fwd, right, up = cam.basis()
    e2, f2, r2, u2 = camera_frame(cam)
    assert _close(eye, e2, 0) and _close(fwd, f2, 1e-15) and _close(right, r2, 1e-15) and _close(up, u2, 1e-15)


# ---- pixel_ray -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("fov, size", [(43.602819, (320, 180)), (20.0, (180, 320)), (90.0, (64, 64)),
                                       (150.0, (1000, 100)), (1.0, (33, 17))])
def test_pixel_ray_projects_back_to_its_pixel(scene, fov, size):
    s = scene.replace(**{"camera.fov": fov, "render.width": size[0], "render.height": size[1]})
    W, H = size
    m = world_to_ndc(s)
    eye = eye_position(s)
    for px, py in [(0.5, 0.5), (W / 2, H / 2), (W - 0.5, 0.5), (0.5, H - 0.5), (W * 0.3 + 0.5, H * 0.8 + 0.5),
                   (0.0, 0.0), (W, H)]:
        d = nav.pixel_ray(s, px, py)
        assert abs(np.linalg.norm(d) - 1) < 1e-12
        for t in (0.1, 3.0, 50.0):
            ndc = project(eye + t * d, m)
            assert ndc[2] > 0  # in front
            assert abs(ndc[0] * W - px) < 1e-9 * max(W, 1) and abs(ndc[1] * H - py) < 1e-9 * max(H, 1)


@pytest.mark.parametrize("fov, size", [(43.602819, (320, 180)), (70.0, (100, 300)), (120.0, (50, 50))])
def test_a_projected_point_rays_back_along_its_direction(scene, fov, size):
    s = scene.replace(**{"camera.fov": fov, "render.width": size[0], "render.height": size[1]})
    W, H = size
    m = world_to_ndc(s)
    eye, fwd, right, up = camera_frame(s.camera)
    rng = np.random.default_rng(7)
    for _ in range(20):
        p = eye + rng.uniform(0.5, 10) * fwd + rng.uniform(-1, 1) * right + rng.uniform(-1, 1) * up
        ndc = project(p, m)
        d = nav.pixel_ray(s, ndc[0] * W, ndc[1] * H)
        want = (p - eye) / np.linalg.norm(p - eye)
        assert _close(d, want, 1e-9)


def test_pixel_ray_of_a_stereo_eye_uses_its_shifted_sensor(scene):
    s = scene.replace(**{"camera.stereo": "right", "camera.eye_separation": 0.2, "camera.convergence": 3.0})
    m, eye = world_to_ndc(s), eye_position(s)
    for px, py in [(10.5, 20.5), (160, 90), (300.5, 170.5)]:
        ndc = project(eye + 2.0 * nav.pixel_ray(s, px, py), m)
        assert abs(ndc[0] * 320 - px) < 1e-9 and abs(ndc[1] * 180 - py) < 1e-9


def test_fisheye_and_equirect_rays_follow_the_kernels_maps(scene):
    _, fwd, right, up = camera_frame(scene.camera)
    fish = scene.replace(**{"camera.projection": "fisheye", "render.width": 200, "render.height": 100,
                            "camera.fisheye_angle": 180.0})
    assert _close(nav.pixel_ray(fish, 100, 50), fwd, 1e-12)
    # the circle is inscribed in the height: its top rim (fy = 0) is 90 degrees up from the view axis
    assert _close(nav.pixel_ray(fish, 100, 0), up, 1e-12)
    assert _close(nav.pixel_ray(fish, 150, 50), right, 1e-12)  # cx = 2 fx - 1 times aspect 2: the rim
    with pytest.raises(RenderError, match="outside the fisheye circle"):
        nav.pixel_ray(fish, 2, 2)
    eq = scene.replace(**{"camera.projection": "equirect", "render.width": 64, "render.height": 32})
    assert _close(nav.pixel_ray(eq, 32, 16), fwd, 1e-12)
    assert _close(nav.pixel_ray(eq, 48, 16), right, 1e-12)  # longitude +90 degrees
    assert _close(nav.pixel_ray(eq, 0, 16), -fwd, 1e-12)  # longitude -180
    assert _close(nav.pixel_ray(eq, 20, 0), up, 1e-12)  # latitude +90


# ---- orbit / look / turn ---------------------------------------------------------------------------------

def test_orbit_keeps_the_distance_to_the_pivot(cam):
    pivot = np.add(cam.eye, 2.5 * _fwd(cam)) + np.array([0.3, -0.2, 0.1])
    for dx, dy in [(10, 0), (0, -37), (123, 45), (-320, 180), (1000, 0)]:
        c = nav.orbit(cam, pivot, dx, dy, 320, 180)
        assert abs(np.linalg.norm(np.subtract(c.eye, pivot)) - np.linalg.norm(np.subtract(cam.eye, pivot))) < 1e-12
        assert abs(np.linalg.norm(np.subtract(c.target, pivot))
                   - np.linalg.norm(np.subtract(cam.target, pivot))) < 1e-12
        assert abs(c.distance - cam.distance) < 1e-12


@pytest.mark.parametrize("width", [320, 1920])
def test_a_full_width_drag_turns_exactly_90_degrees(cam, width):
    pivot = cam.target
    _, fwd, right, up = cam.basis()
    c = nav.orbit(cam, pivot, width, 0, width, 100)
    assert abs(_angle(np.subtract(c.eye, pivot), np.subtract(cam.eye, pivot)) - 90) < 1e-9
    assert abs(_angle(_fwd(c), fwd) - 90) < 1e-9
    assert _close(c.up, up, 1e-12)  # a yaw about up keeps up
    v = nav.orbit(cam, pivot, 0, width, width, 100)  # the same scale vertically, by the width
    assert abs(_angle(_fwd(v), fwd) - 90) < 1e-9
    assert _close(np.cross(_fwd(v), v.up), right, 1e-12)  # a pitch about right keeps right
    half = nav.look(cam, width / 2, 0, width, 100)
    assert abs(_angle(_fwd(half), fwd) - 45) < 1e-9 and half.eye == cam.eye


def test_orbit_drag_right_makes_the_scene_follow_the_mouse(cam):
    """The pivot's near side (a point between eye and pivot) moves right on the image."""
    pivot = np.asarray(cam.target)
    near = pivot - 0.5 * (pivot - np.asarray(cam.eye))
    c = nav.orbit(cam, pivot, 40, 0, 320, 180)
    _, fwd, right, up = c.basis()
    assert np.dot(near - c.eye, right) > 0
    c = nav.orbit(cam, pivot, 0, 40, 320, 180)  # drag down: the near side moves down
    _, fwd, right, up = c.basis()
    assert np.dot(near - c.eye, up) < 0


@pytest.mark.parametrize("dx, dy", [(50, 0), (0, 33), (77, -41), (-300, 250), (640, 0)])
def test_orbit_then_the_opposite_drag_returns(cam, dx, dy):
    pivot = (1.0, 4.0, 2.0)
    back = nav.orbit(nav.orbit(cam, pivot, dx, dy, 320, 180), pivot, -dx, -dy, 320, 180)
    assert _close(back.eye, cam.eye) and _close(back.target, cam.target)
    assert _close(back.up, camera_frame(cam)[3])
    look_back = nav.look(nav.look(cam, dx, dy, 320, 180), -dx, -dy, 320, 180)
    assert _close(look_back.target, cam.target) and look_back.eye == cam.eye


def test_look_turns_the_target_about_the_eye(cam):
    _, fwd, right, up = cam.basis()
    c = nav.look(cam, 30, 0, 320, 180)
    assert c.eye == cam.eye and abs(c.distance - cam.distance) < 1e-12
    assert np.dot(_fwd(c), right) > 0  # drag right: look right
    assert abs(_angle(_fwd(c), fwd) - 30 / 320 * 90) < 1e-9
    d = nav.look(cam, 0, 30, 320, 180)
    assert np.dot(_fwd(d), up) < 0  # drag down: look down


def test_turn_is_a_key_rotation_about_the_eye(cam):
    _, fwd, right, up = cam.basis()
    c = nav.turn(cam, 15, 0)
    assert c.eye == cam.eye and abs(c.distance - cam.distance) < 1e-12
    assert abs(_angle(_fwd(c), fwd) - 15) < 1e-9 and np.dot(_fwd(c), right) > 0
    p = nav.turn(cam, 0, 15)
    assert abs(_angle(_fwd(p), fwd) - 15) < 1e-9 and np.dot(_fwd(p), up) > 0
    back = nav.turn(nav.turn(cam, 15, -15), -15, 15)
    assert _close(back.target, cam.target)
    assert _close(nav.look(cam, 32, -16, 320, 180).target, nav.turn(cam, 9, 4.5).target)


# ---- roll / fly / dolly ----------------------------------------------------------------------------------

@pytest.mark.parametrize("deg", [15.0, -40.0, 90.0, 180.0])
def test_roll_turns_up_about_the_view(cam, deg):
    _, fwd, right, up = cam.basis()
    c = nav.roll(cam, deg)
    assert c.eye == cam.eye and c.target == cam.target
    assert abs(_angle(c.up, up) - abs(deg)) < 1e-9
    assert abs(np.dot(c.up, fwd)) < 1e-12
    assert math.copysign(1, np.dot(c.up, right)) == math.copysign(1, deg) or abs(deg) == 180
    assert _close(nav.roll(c, -deg).up, up)


@pytest.mark.parametrize("axes, step", [((1, 0, 0), 0.3), ((0, 1, 0), -0.02), ((0, 0, 1), 1e-5), ((0, 0, -1), 2.0)])
def test_fly_moves_eye_and_target_by_one_vector(cam, axes, step):
    _, fwd, right, up = cam.basis()
    c = nav.fly(cam, *axes, step)
    move_eye, move_target = np.subtract(c.eye, cam.eye), np.subtract(c.target, cam.target)
    assert _close(move_eye, move_target, 1e-12)
    assert abs(np.linalg.norm(move_eye) - abs(step)) < 1e-12
    want = step * (axes[0] * right + axes[1] * up + axes[2] * fwd)
    assert _close(move_eye, want, 1e-12)
    assert _close(_fwd(c), fwd, 1e-12)


def test_dolly_moves_along_the_cursor_ray(scene, cam):
    d = nav.pixel_ray(scene, 40.5, 150.5)
    c = nav.dolly(cam, d, 0.7)
    assert _close(np.subtract(c.eye, cam.eye), 0.7 * d, 1e-12)
    assert _close(np.subtract(c.target, cam.target), 0.7 * d, 1e-12)
    assert _close(nav.dolly(cam, 5 * d, 0.7).eye, c.eye, 1e-12)  # the direction is normalised


# ---- every 3D move: up unit and orthogonal, target distance kept -----------------------------------------

MOVES = {
    "orbit": lambda c: nav.orbit(c, (0.5, 3.0, 1.0), 71, -29, 320, 180),
    "look": lambda c: nav.look(c, -13, 101, 320, 180),
    "turn": lambda c: nav.turn(c, 15, 15),
    "roll": lambda c: nav.roll(c, 33),
    "fly": lambda c: nav.fly(c, 1, -1, 1, 0.05),
    "dolly": lambda c: nav.dolly(c, (1, 2, 3), 0.5),
}


@pytest.mark.parametrize("name", list(MOVES))
def test_every_move_leaves_an_orthonormal_camera(cam, name):
    c = cam
    for _ in range(50):  # repeated moves do not drift
        c = MOVES[name](c)
        assert abs(np.linalg.norm(c.up) - 1) < 1e-12
        assert abs(np.dot(c.up, _fwd(c))) < 1e-12
        assert abs(c.distance - cam.distance) < 1e-9
        assert all(type(x) is float for v in c.as_sets().values() for x in v)


# ---- step_length -----------------------------------------------------------------------------------------

def test_step_length():
    assert nav.step_length(0.2) == pytest.approx(0.1)
    assert nav.step_length(0.2, fraction=0.25, speed=4.0) == pytest.approx(0.2)
    assert nav.step_length(-0.2) == pytest.approx(0.1)  # inside: the distance is |DE|
    assert nav.step_length(0.0) == nav.DEFAULT_STEP_FLOOR
    assert nav.step_length(1e-12, floor=1e-4) == 1e-4
    assert nav.step_length(float("nan"), default=0.3) == 0.3
    assert nav.step_length(float("inf"), default=0.3, speed=2) == 0.6
    assert nav.step_length(1e308, speed=1e10, default=0.3) == pytest.approx(3e9)  # an overflow falls back too
    for bad in [dict(fraction=float("nan")), dict(speed=-1), dict(default=0), dict(floor=float("inf"))]:
        with pytest.raises(RenderError):
            nav.step_length(0.1, **bad)
    with pytest.raises(RenderError):
        nav.step_length("far")  # type: ignore[arg-type]


# ---- 2D --------------------------------------------------------------------------------------------------

def _kernel_plane_point(cx, cy, width, px, py, W, H):
    """kernels/render2d.cl's c0 for an image point, evaluated from the kernel's own source line."""
    src = (ROOT / "kernels" / "render2d.cl").read_text()
    m = re.search(r"vec_t c0 = v_make\((.*)\);", src)
    assert m, "render2d.cl no longer builds c0 with v_make: check plane_point against it"
    expr = m.group(1).replace("(real)", "")
    aspect_m = re.search(r"const real aspect = (.*);", src)
    assert aspect_m
    aspect = eval(aspect_m.group(1).replace("(real)", ""), {}, {"H": H, "W": W})
    return eval(f"({expr})", {"v_make": lambda a, b: (a, b)},
                {"cx0": cx, "cy0": cy, "width": width, "fx": px / W, "fy": py / H, "aspect": aspect})


@pytest.mark.parametrize("W, H", [(320, 180), (100, 300), (64, 64)])
def test_plane_point_is_the_2d_kernels_mapping(W, H):
    center, width = (-0.3, 0.7), 3.5
    for px, py in [(0.5, 0.5), (W / 2, H / 2), (W - 0.5, 7.5), (0, H), (13.25, 99.0)]:
        got = nav.plane_point(center, width, px, py, W, H)
        assert _close(got, _kernel_plane_point(*center, width, px, py, W, H), 1e-12)
    # width is the horizontal extent, y grows up the image, pixels are square
    left_top = nav.plane_point(center, width, 0, 0, W, H)
    right_bottom = nav.plane_point(center, width, W, H, W, H)
    assert _close(left_top, (center[0] - width / 2, center[1] + width / 2 * H / W), 1e-12)
    assert _close(right_bottom, (center[0] + width / 2, center[1] - width / 2 * H / W), 1e-12)
    assert _close(nav.plane_point(center, width, W / 2, H / 2, W, H), center, 1e-15)


def test_pan_keeps_the_point_under_the_mouse_and_undoes():
    center, width, W, H = (0.1, -0.2), 2.0, 320, 180
    for dx, dy in [(10, 0), (0, -20), (33.5, 71.25)]:
        moved = nav.pan_2d(center, width, dx, dy, W, H)
        before = nav.plane_point(center, width, 100, 50, W, H)
        after = nav.plane_point(moved, width, 100 + dx, 50 + dy, W, H)
        assert _close(before, after, 1e-12)
        assert _close(nav.pan_2d(moved, width, -dx, -dy, W, H), center, 1e-12)
        assert all(type(v) is float for v in moved)


@pytest.mark.parametrize("factor", [0.5, 1.0, 1.25, 1e-3])
def test_zoom_keeps_the_cursors_plane_point(factor):
    center, width, W, H = (-0.75, 0.1), 3.0, 320, 180
    for px, py in [(0.5, 0.5), (160, 90), (300.25, 12.0)]:
        c2, w2 = nav.zoom_2d(center, width, px, py, factor, W, H)
        assert w2 == pytest.approx(width * factor, rel=1e-15)
        assert _close(nav.plane_point(c2, w2, px, py, W, H), nav.plane_point(center, width, px, py, W, H), 1e-12)
        c3, w3 = nav.zoom_2d(c2, w2, px, py, 1 / factor, W, H)
        assert _close(c3, center, 1e-12) and w3 == pytest.approx(width, rel=1e-12)


# ---- bad input -------------------------------------------------------------------------------------------

def test_bad_cameras_raise_render_error(cam):
    nan = float("nan")
    with pytest.raises(RenderError, match="finite"):
        Camera3((0.0, nan, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    with pytest.raises(RenderError, match="3 numbers"):
        Camera3((0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # type: ignore[arg-type]
    same = Camera3((1.0, 2.0, 3.0), (1.0, 2.0, 3.0), (0.0, 1.0, 0.0))
    parallel = Camera3((0.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, -5.0, 0.0))
    no_up = Camera3((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    for bad, message in [(same, "non-zero"), (parallel, "parallel"), (no_up, "non-zero")]:
        for name, move in MOVES.items():
            with pytest.raises(RenderError, match=message):
                move(bad)
    for call in [lambda: nav.orbit(cam, (0, nan, 0), 1, 1, 320, 180),
                 lambda: nav.orbit(cam, (0, 0, 0), float("inf"), 1, 320, 180),
                 lambda: nav.orbit(cam, (0, 0, 0), 1, 1, 0, 180),
                 lambda: nav.look(cam, 1, nan, 320, 180),
                 lambda: nav.turn(cam, nan, 0),
                 lambda: nav.roll(cam, float("inf")),
                 lambda: nav.fly(cam, 1, 0, 0, nan),
                 lambda: nav.fly(cam, 1, 0, 0, 1e308 * 10),
                 lambda: nav.fly(cam, 1, 0, 0, 1e308),  # overflows the eye
                 lambda: nav.dolly(cam, (0, 0, 0), 1.0),
                 lambda: nav.dolly(cam, (1, 0, 0), nan)]:
        with pytest.raises(RenderError):
            call()


def test_bad_2d_input_and_scenes_raise_render_error(scene):
    nan = float("nan")
    for call in [lambda: nav.plane_point((0, nan), 1, 0, 0, 10, 10),
                 lambda: nav.plane_point((0, 0), 0, 0, 0, 10, 10),
                 lambda: nav.plane_point((0, 0), 1, 0, 0, 0, 10),
                 lambda: nav.pan_2d((0, 0), 1, nan, 0, 10, 10),
                 lambda: nav.zoom_2d((0, 0), 1, 0, 0, 0, 10, 10),
                 lambda: nav.zoom_2d((0, 0), 1, 0, 0, float("inf"), 10, 10),
                 lambda: nav.zoom_2d((0, 0), 1e300, 0, 0, 1e10, 10, 10),
                 lambda: nav.pixel_ray(scene, nan, 3),
                 lambda: nav.pixel_ray(load_scene(ROOT / "animations" / "paper" / "fig3a.toml"), 1, 1)]:
        with pytest.raises(RenderError):
            call()


def test_importing_navigate_needs_no_opencl():
    code = "import sys, clbox.studio.navigate; sys.exit('pyopencl' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0
