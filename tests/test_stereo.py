"""Stereo rendering (camera.stereo, eye_separation, convergence; docs/pipeline.md "Stereo").

What is held here, on tiny renders:

* the layouts: with eye_separation 0 each half of an over-under or side-by-side frame is the mono
  render at the eye's size, bit for bit (perspective, equirect, with a lens); "left" and "right"
  renders are the halves of the packed frame, bit for bit (lens, adaptive sampling, fisheye);
* perspective: off-axis parallel stereo, each eye's worldToNDC takes its P pass to its pixel centres
  (the kernel's rays are that shifted-sensor frustum), a point nearer than the convergence plane sits
  further right in the left eye than in the right, a point on it has no parallax, and a hit of the
  left eye is seen by the right eye where the matrices say;
* equirect (ODS): every ray keeps the mono direction, its origin is the eye moved sideways by
  eye_separation / 2 x cos(latitude) along the horizontal perpendicular of the direction;
* the same bits in the packet and scalar kernels, in render tiles, regions across the seam and
  stitched farm-style tiles; cones never straddle the two eyes (8x4 cone tiles are each eye's own);
* every bad key a located error, --set works, the EXR header says the view, camera export refuses
  packed stereo and exports an eye's camera, motion vectors are each eye's own.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from click.testing import CliRunner
from test_cone_march import _ConingScalar

from clbox.cli import cli
from clbox.engine import Renderer, bound
from clbox.engine.camera_space import exr_header, motion_vectors, project, world_to_camera, world_to_ndc
from clbox.engine.program import DERIVED_SLOTS, camera_frame, convergence_distance
from clbox.output import read_image
from clbox.scene.loader import load_scene
from clbox.scene.stereo import eye_scene, stereo_eyes

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "animations" / "paper"
FIG3D = PAPER / "fig3d.toml"


def _scene(name="fig3d", **changes):
    return load_scene(PAPER / f"{name}.toml").replace(**changes)


def _size(w, h):
    return {"render.width": w, "render.height": h}


def _same(a: dict, b: dict) -> bool:
    return set(a) == set(b) and all(np.array_equal(np.asarray(a[p]).view(np.uint32), np.asarray(b[p]).view(np.uint32))
                                    for p in a)


def _halves(passes: dict, layout: str) -> tuple[dict, dict]:
    h, w = next(iter(passes.values())).shape[:2]
    if layout == "over-under":
        return {p: v[:h // 2] for p, v in passes.items()}, {p: v[h // 2:] for p, v in passes.items()}
    return {p: v[:, :w // 2] for p, v in passes.items()}, {p: v[:, w // 2:] for p, v in passes.items()}


PACKED = {"over-under": (32, 36), "side-by-side": (64, 18)}
EQUIRECT = {"over-under": (32, 32), "side-by-side": (64, 16)}


# -- layouts -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("layout", list(PACKED))
@pytest.mark.parametrize("projection", ["perspective", "equirect"])
def test_zero_separation_halves_are_the_mono_render(renderer, layout, projection):
    w, h = (PACKED if projection == "perspective" else EQUIRECT)[layout]
    ew, eh = (w, h // 2) if layout == "over-under" else (w // 2, h)
    lens = {"camera.aperture": 0.02} if projection == "perspective" else {}
    mono = _scene(**_size(ew, eh), **lens, **{"render.aa": 2, "camera.projection": projection})
    packed = mono.replace(**_size(w, h), **{"camera.stereo": layout, "camera.eye_separation": 0.0})
    frame = renderer.render(packed)
    assert frame.passes["RGBA"].shape[:2] == (h, w)
    want = renderer.render(mono).passes
    left, right = _halves(frame.passes, layout)
    assert _same(left, want) and _same(right, want)


@pytest.mark.parametrize("layout", list(PACKED))
@pytest.mark.parametrize("case", ["lens", "adaptive", "fisheye", "equirect", "4d"])
def test_single_eyes_are_the_halves_of_the_packed_frame(renderer, layout, case):
    w, h = (EQUIRECT if case == "equirect" else PACKED)[layout]
    extra = {"lens": {"camera.aperture": 0.02, "render.aa": 2},
             "adaptive": {"render.noise": 0.05, "render.min_samples": 2, "render.max_samples": 6},
             "fisheye": {"camera.projection": "fisheye", "render.aa": 2},
             "equirect": {"camera.projection": "equirect", "render.aa": 2},
             "4d": {"render.aa": 2, "render.max_steps": 150}}[case]
    packed = _scene("fig5a" if case == "4d" else "fig3d", **_size(w, h), **extra,
                    **{"camera.stereo": layout, "camera.eye_separation": 0.05})
    frame = renderer.render(packed)
    top, bottom = _halves(frame.passes, layout)
    for eye, half in (("left", top), ("right", bottom)):
        single = eye_scene(packed, eye)
        assert single.camera.stereo == eye
        got = renderer.render(single).passes
        assert _same(got, half), (case, eye)
    assert not np.array_equal(top["RGBA"], bottom["RGBA"])  # the eyes do see differently


def test_stereo_eyes_and_eye_scenes():
    s = _scene(**_size(40, 30), **{"camera.stereo": "over-under", "camera.eye_separation": 0.1})
    assert stereo_eyes(s) == (("left", (0, 0, 40, 15)), ("right", (0, 15, 40, 15)))
    sbs = s.replace(**{"camera.stereo": "side-by-side"})
    assert stereo_eyes(sbs) == (("left", (0, 0, 20, 30)), ("right", (20, 0, 20, 30)))
    left = eye_scene(sbs, "left")
    assert (left.render.width, left.render.height, left.camera.stereo) == (20, 30, "left")
    assert stereo_eyes(left) == (("left", (0, 0, 20, 30)),)
    mono = s.replace(**{"camera.stereo": "off"})
    assert eye_scene(mono, "left") is mono and stereo_eyes(mono) == (("off", (0, 0, 40, 30)),)


# -- perspective: off-axis parallel stereo -----------------------------------------------------------

def _eye_ndc(passes, scene):
    """The eye's P pass projected by its worldToNDC, in pixels."""
    ndc = project(passes["P"], world_to_ndc(scene))
    return ndc[..., 0] * scene.render.width, ndc[..., 1] * scene.render.height


def test_each_eye_is_its_off_axis_frustum_and_near_points_have_crossed_parallax(renderer):
    sep = 0.08
    rig = _scene(**_size(48, 27), **{"camera.eye_separation": sep})
    C = convergence_distance(rig)
    assert C == pytest.approx(float(np.linalg.norm(np.subtract(rig.camera.target, rig.camera.eye))))
    eye, fwd, right, up = camera_frame(rig.camera)
    eyes = {e: rig.replace(**{"camera.stereo": e}) for e in ("left", "right")}
    ys, xs = np.mgrid[0:27, 0:48]
    seen = {}
    for name, s in eyes.items():
        p = renderer.render(s).passes
        hit = np.isfinite(p["Z"])
        assert hit.mean() > 0.9
        px, py = _eye_ndc(p, s)  # the kernel's rays are the matrix's frustum: P lands at its pixel centre
        assert np.abs(px - (xs + 0.5))[hit].max() < 2e-3 and np.abs(py - (ys + 0.5))[hit].max() < 2e-3
        # worldToCamera is the eye's own: its z is the Z pass, the eye at its origin
        m = world_to_camera(s)
        sign = -1 if name == "left" else 1
        assert np.allclose(m @ np.append(eye + sign * sep / 2 * right, 1), [0, 0, 0, 1])
        assert np.allclose((p["P"] @ m[2, :3] + m[2, 3])[hit], p["Z"][hit], rtol=1e-5, atol=1e-6)
        seen[name] = p
    # world points at depths before, on and beyond the convergence plane, through both eyes
    for depth, sign in ((0.3 * C, 1), (C, 0), (3 * C, -1)):
        q = eye + depth * fwd + 0.05 * depth * right - 0.02 * depth * up
        xl = project(q, world_to_ndc(eyes["left"]))[0] * 48
        xr = project(q, world_to_ndc(eyes["right"]))[0] * 48
        assert np.sign(round(xl - xr, 9)) == sign, (depth, xl, xr)
        if sign == 0:
            assert abs(xl - xr) < 1e-6
    # the left eye's hits nearer than C are drawn further right than the right eye draws them
    p = seen["left"]
    hit = np.isfinite(p["Z"])
    xl, _ = _eye_ndc(p, eyes["left"])
    xr, yr = _eye_ndc(p, eyes["right"])
    near = hit & (p["Z"] < 0.8 * C)
    assert near.sum() > 20 and np.all(xl[near] > xr[near]) and np.allclose(yr[hit], (ys + 0.5)[hit], atol=2e-3)
    # ... and the right eye, at the pixel the matrix names, sees the same point: far closer to it than
    # what the right eye sees at the same pixel (the parallax ignored)
    qx, qy = np.floor(xr).astype(int), np.floor(yr).astype(int)
    ok = hit & (qx >= 0) & (qx < 48)
    ok[ok] &= np.isfinite(seen["right"]["Z"][qy[ok], qx[ok]])
    moved = np.linalg.norm(seen["right"]["P"][qy[ok], qx[ok]] - p["P"][ok], axis=-1)
    stayed = np.linalg.norm(seen["right"]["P"][ok] - p["P"][ok], axis=-1)
    assert ok.mean() > 0.5 and np.median(moved) < 0.25 * np.median(stayed)


def test_a_point_on_the_convergence_plane_has_zero_parallax_in_the_images(renderer):
    """Converge on the depth the centre pixel's hit Q has: the centre pixel's ray of either eye runs
    through Q (whatever it hits first), and Q projects into the same pixel of both eyes."""
    from clbox.engine.program import eye_position

    mono = _scene(**_size(49, 27))
    z = renderer.render(mono, passes=("Z", "P")).passes
    depth, q = float(z["Z"][13, 24]), z["P"][13, 24].astype(np.float64)
    xs = {}
    for e in ("left", "right"):
        s = mono.replace(**{"camera.stereo": e, "camera.eye_separation": depth / 10, "camera.convergence": depth})
        p = renderer.render(s, passes=("Z", "P")).passes
        origin = eye_position(s)
        u = p["P"][13, 24] - origin
        u /= np.linalg.norm(u)
        off_ray = np.linalg.norm((q - origin) - np.dot(q - origin, u) * u)
        assert off_ray < 1e-4 * depth, (e, off_ray)
        xs[e] = project(q, world_to_ndc(s))[0] * 49
    assert abs(xs["left"] - xs["right"]) < 1e-3 and int(xs["left"]) == int(xs["right"]) == 24


def test_the_lens_is_centred_on_each_eye(renderer):
    """Depth of field in stereo: a sample's ray starts on the lens disc about the eye's own position (in
    its right/up plane) and passes through the eye's pinhole ray's point on the focus plane. Found from
    the passes: the origin is the point of the line from the hit P through that focus point at the
    ray's distance from P, on the lens plane."""
    from clbox.engine.program import eye_position, eye_shift

    sep, aperture, focus = 0.08, 0.01, 0.3
    W, H = 48, 27
    for e in ("left", "right"):
        s = _scene(**_size(W, H), **{"camera.stereo": e, "camera.eye_separation": sep,
                                     "camera.aperture": aperture, "camera.focus_distance": focus})
        p = renderer.render(s, passes=("P", "distance")).passes
        _, fwd, right, up = camera_frame(s.camera)
        origin = eye_position(s)
        ys, xs = np.mgrid[0:H, 0:W]
        F = math.tan(math.radians(s.camera.fov) / 2)
        cx, cy = (2 * (xs + 0.5) / W - 1) * (W / H) * F, (1 - 2 * (ys + 0.5) / H) * F
        d = fwd + (cx - eye_shift(s))[..., None] * right + cy[..., None] * up  # the eye's pinhole ray
        focal = origin + focus * d  # its point on the focus plane (d . f = 1)
        P = p["P"].astype(np.float64)
        to = (focal - P) / np.linalg.norm(focal - P, axis=-1, keepdims=True)
        ok = np.isfinite(p["distance"]) & (np.linalg.norm(focal - P, axis=-1) > 0.05)
        assert ok.mean() > 0.5
        dist = np.where(ok, p["distance"], 0.0)
        best = None
        for sign in (1, -1):  # the focus point lies between the lens and the hit, or beyond the hit
            o = P + sign * dist[..., None] * to
            off = np.abs((o - origin) @ fwd)
            best = (o, off) if best is None else (np.where((off < best[1])[..., None], o, best[0]),
                                                  np.minimum(off, best[1]))
        o, off = best
        assert off[ok].max() < 2e-4
        r = np.linalg.norm(o - origin, axis=-1)[ok]
        assert r.max() < aperture * 1.01 + 2e-4 and r.mean() > 0.3 * aperture
        centre = np.asarray(s.camera.eye)
        assert np.linalg.norm(o - centre, axis=-1)[ok].min() > sep / 2 - aperture * 1.01 - 2e-4


def test_motion_blur_strata_are_each_eyes(renderer):
    """Motion blur: the time strata of a packed frame are given to each eye as that eye's scenes."""
    s = _scene(**_size(32, 36), **{"camera.stereo": "over-under", "camera.eye_separation": 0.05, "render.aa": 2})
    times = [s.replace(**{"camera.eye": tuple(np.add(s.camera.eye, (0.0, 0.01 * k, 0.0)))}) for k in range(4)]
    frame = renderer.render(s, times=times).passes
    top, bottom = _halves(frame, "over-under")
    for eye, half in (("left", top), ("right", bottom)):
        assert _same(renderer.render(eye_scene(s, eye), times=[eye_scene(t, eye) for t in times]).passes, half)
    assert not _same(frame, renderer.render(s).passes)


# -- ODS: equirect and fisheye -----------------------------------------------------------------------

@pytest.mark.parametrize("projection", ["equirect", "fisheye"])
def test_ods_rays_keep_the_mono_direction_and_move_the_origin_sideways(renderer, projection):
    sep = 0.1
    w, h = (48, 24) if projection == "equirect" else (33, 33)
    rig = _scene(**_size(w, h), **{"camera.projection": projection, "camera.eye_separation": sep})
    eye, fwd, right, up = camera_frame(rig.camera)
    ys, xs = np.mgrid[0:h, 0:w]
    fx, fy = (xs + 0.5) / w, (ys + 0.5) / h
    if projection == "equirect":
        lon, lat = (2 * fx - 1) * math.pi, (0.5 - fy) * math.pi
        a, b, c = np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)
    else:
        cx, cy = 2 * fx - 1, 1 - 2 * fy
        r = np.hypot(cx, cy)
        theta = r * math.radians(rig.camera.fisheye_angle) / 2
        rs = np.divide(np.sin(theta), r, out=np.zeros_like(r), where=r > 0)
        a, b, c = cx * rs, cy * rs, np.cos(theta)
    d = a[..., None] * right + b[..., None] * up + c[..., None] * fwd
    side = c[..., None] * right - a[..., None] * fwd  # |side| = cos(latitude), perpendicular to d
    origins = {}
    for e, sign in (("left", -1), ("right", 1)):
        p = renderer.render(rig.replace(**{"camera.stereo": e}), passes=("P", "distance", "Z")).passes
        hit = np.isfinite(p["distance"])
        assert hit.mean() > 0.4
        o = p["P"] - p["distance"][..., None] * d
        want = eye + sign * sep / 2 * side
        err = np.linalg.norm(o - want, axis=-1)[hit]
        assert err.max() < 2e-4 * (1 + p["distance"][hit].max()), (e, err.max())
        # Z is the distance from the rig's centre, not from the eye
        assert np.allclose(p["Z"][hit], np.linalg.norm(p["P"] - eye, axis=-1)[hit], rtol=1e-5, atol=1e-5)
        origins[e] = want
    gap = np.linalg.norm(origins["right"] - origins["left"], axis=-1)
    lat = np.arcsin(np.clip(b, -1, 1))
    assert np.allclose(gap, sep * np.cos(lat))
    assert np.allclose(np.einsum("...k,k->...", origins["right"] - origins["left"], up), 0.0)  # horizontal
    assert np.allclose(np.einsum("...k,...k->...", origins["right"] - origins["left"], d), 0.0, atol=1e-12)


def test_ods_looking_forward_is_the_left_eye_on_the_left():
    """The left eye's ODS offset for the view axis points along -right: the eyes are level and the left
    one is on the left; the slot carries -sep/2 for the left eye, +sep/2 for the right."""
    s = _scene(**_size(48, 24), **{"camera.projection": "equirect", "camera.eye_separation": 0.1})
    offset = DERIVED_SLOTS["EYE_OFFSET"][1]
    shift = DERIVED_SLOTS["EYE_SHIFT"][1]
    assert offset(s.replace(**{"camera.stereo": "left"})) == -0.05
    assert offset(s.replace(**{"camera.stereo": "right"})) == 0.05
    assert offset(s) is None and shift(s.replace(**{"camera.stereo": "left"})) is None
    p = s.replace(**{"camera.projection": "perspective", "camera.stereo": "left"})
    assert shift(p) == pytest.approx(-0.05 / convergence_distance(p)) and offset(p) is None


# -- kernels, tiles, regions, cones ------------------------------------------------------------------

@pytest.mark.parametrize("projection", ["perspective", "equirect"])
def test_packet_scalar_tiles_and_regions_give_the_same_bits(projection):
    w, h = (32, 36) if projection == "perspective" else (32, 32)
    s = _scene(**_size(w, h), **{"camera.projection": projection, "camera.stereo": "over-under",
                                 "camera.eye_separation": 0.05, "render.aa": 2, "camera.aperture": 0.01})
    whole = Renderer(kernel="packet").render(s).passes
    assert _same(whole, Renderer(kernel="scalar").render(s).passes)
    assert _same(whole, Renderer(kernel="packet", lanes=8).render(s).passes)
    assert _same(whole, Renderer(kernel="packet", tile_size=(10, 7)).render(s).passes)
    across = (5, h // 2 - 5, 20, 9)  # a region across the seam between the eyes
    part = Renderer().render(s, region=across).passes
    x0, y0, rw, rh = across
    assert _same(part, {p: v[y0:y0 + rh, x0:x0 + rw] for p, v in whole.items()})
    from clbox.farm.tiles import stitch, tile_grid

    grid = tile_grid(w, h, 3, 5)
    r = Renderer()
    assert _same(stitch(w, h, [(t, r.render(s, region=t).passes) for t in grid]), whole)


def test_side_by_side_regions_across_the_seam():
    s = _scene(**_size(64, 18), **{"camera.stereo": "side-by-side", "camera.eye_separation": 0.05,
                                   "render.noise": 0.05, "render.min_samples": 2, "render.max_samples": 4})
    r = Renderer()
    whole = r.render(s).passes
    part = r.render(s, region=(27, 3, 11, 9)).passes
    assert _same(part, {p: v[3:12, 27:38] for p, v in whole.items()})


@pytest.mark.parametrize("layout, size", [("over-under", (24, 14)), ("side-by-side", (30, 8))])
def test_cone_tiles_are_each_eyes_own(packet, layout, size):
    """Each eye's 8x4 cone tiles start at its own corner (an eye of height 7 or width 15: the packed
    frame's tile grid would straddle the seam): the packed frame's halves are the single-eye renders
    bit for bit in the packet kernel, whose cones are marched (a narrow view: small pixels), and the
    coning scalar kernel agrees."""
    s = _scene("fig3c", **_size(*size), **{"camera.fov": 2.0, "camera.stereo": layout,
                                           "camera.eye_separation": 0.02})
    frame = packet.render(s)
    top, bottom = _halves(frame.passes, layout)
    assert _same(top, packet.render(eye_scene(s, "left")).passes)
    assert _same(bottom, packet.render(eye_scene(s, "right")).passes)
    assert _same(frame.passes, _ConingScalar(kernel="scalar").render(s).passes)
    counter = Renderer(kernel="packet", count=True)
    coned = counter.render(s).meta["counts"]["march_steps"]
    with bound.disabled(bound=False):
        plain = counter.render(s).meta["counts"]["march_steps"]
    assert coned < plain  # the cones were marched


def test_without_cones_packet_and_scalar_are_bit_identical(packet, scalar):
    s = _scene("fig3c", **_size(24, 14), **{"camera.fov": 4.0, "camera.stereo": "over-under",
                                            "camera.eye_separation": 0.02, "camera.aperture": 0.001,
                                            "render.aa": 2})
    with bound.disabled(bound=False):
        assert _same(packet.render(s).passes, scalar.render(s).passes)


def test_the_bound_reaches_the_eyes():
    """The empty-space bound's proof counts the eyes' distance from the rig centre (origins up to
    eye_separation / 2 from camera.eye)."""
    from clbox.engine.program import scene_bound

    s = _scene("fig3d", **_size(32, 18))
    wide = s.replace(**{"camera.stereo": "left", "camera.eye_separation": 10.0})
    assert scene_bound(wide).box > scene_bound(s).box  # rays from farther away: a larger bound
    assert scene_bound(wide) == scene_bound(s.replace(**{"camera.aperture": 5.0}))  # as a lens 5 wide
    assert scene_bound(s.replace(**{"camera.eye_separation": 10.0})) == scene_bound(s)  # stereo off: no eyes


# -- validation --------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, where, message", [
    ('[camera]\nstereo = "over-under"\neye_separation = -0.1\n', "4:1", "camera.eye_separation must be >= 0.0, got -0.1"),
    ('[camera]\nstereo = "over-under"\nconvergence = -2.0\neye_separation = 0.1\n', "4:1",
     "camera.convergence must be >= 0.0, got -2.0"),
    ('[camera]\nstereo = "top-bottom"\n', "3:1", 'camera.stereo must be one of "off", "over-under"'),
    ('[camera]\nstereo = "over-under"\n', "3:1", "needs camera.eye_separation"),
    ('[camera]\nstereo = "over-under"\neye_separation = 0.1\n[render]\nwidth = 32\nheight = 35\n', "3:1",
     "render.height must be even"),
    ('[camera]\nstereo = "side-by-side"\neye_separation = 0.1\n[render]\nwidth = 33\nheight = 18\n', "3:1",
     "render.width must be even"),
    ('[camera]\nprojection = "equirect"\nstereo = "over-under"\neye_separation = 0.1\n[render]\nwidth = 64\n'
     'height = 32\n', "3:1", "render.width must equal render.height, got 64x32 (e.g. 64x64)"),
    ('[camera]\nprojection = "equirect"\nstereo = "side-by-side"\neye_separation = 0.1\n[render]\nwidth = 64\n'
     'height = 32\n', "3:1", "render.width must be 4 x render.height, got 64x32 (e.g. 128x32)"),
    ('[camera]\nprojection = "equirect"\nstereo = "left"\neye_separation = 0.1\n[render]\nwidth = 64\n'
     'height = 64\n', "3:1", "render.width must be 2 x render.height, got 64x64"),
    ('[camera]\nprojection = "equirect"\nstereo = "left"\neye_separation = 0.1\nconvergence = 3.0\n'
     '[render]\nwidth = 64\nheight = 32\n', "6:1", "camera.convergence is for the perspective projection"),
])
def test_bad_stereo_keys_are_located(tmp_scene, text, where, message):
    path = tmp_scene(text)
    out = path.with_suffix(".png")
    r = CliRunner().invoke(cli, ["render", str(path), "-o", str(out), "-q"])
    assert r.exit_code == 1 and f"{path}:{where}" in r.output and message in r.output, r.output
    assert not out.exists()


def test_stereo_on_a_2d_scene_is_located(tmp_path):
    scene = tmp_path / "flat.toml"
    scene.write_text(f'scene = "{(PAPER / "fig3a.toml").as_posix()}"\n[camera]\nstereo = "left"\neye_separation = 0.1\n')
    r = CliRunner().invoke(cli, ["render", str(scene), "-o", str(tmp_path / "x.png"), "-q"])
    assert r.exit_code == 1 and f"{scene}:3:1" in r.output, r.output
    assert "camera.stereo (stereo rendering) is for 3D and 4D scenes" in r.output


def test_python_built_scenes_get_the_stereo_rules(renderer):
    s = _scene(**_size(32, 35))
    with pytest.raises(Exception, match="render.height must be even"):
        renderer.render(s.replace(**{"camera.stereo": "over-under", "camera.eye_separation": 0.1}))
    with pytest.raises(Exception, match="camera.eye_separation must be >= 0.0"):
        renderer.render(s.replace(**{"camera.stereo": "left", "camera.eye_separation": -1.0}))


_HEADER_KEYS = ("clbox:stereo", "clbox:eyeSeparation", "clbox:convergence", "worldToNDC", "worldToCamera")


def _render_exr(out: Path, size: str, *sets: str):
    """`clbox render FIG3D --size SIZE --set ... -o OUT`: its passes and the stereo header attributes."""
    args = ["render", str(FIG3D), "--size", size, *[a for s in sets for a in ("--set", s)], "-o", str(out), "-q"]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    inp = oiio.ImageInput.open(str(out))
    try:
        header = {k: inp.spec().getattribute(k) for k in _HEADER_KEYS}
    finally:
        inp.close()
    return read_image(out), header


def test_set_makes_a_stereo_frame_and_the_header_says_which(tmp_path):
    out = tmp_path / "ou.exr"
    p, h = _render_exr(out, "32x36", "camera.stereo=over-under", "camera.eye_separation=0.05")
    assert p["beauty"].shape == (36, 32, 4)
    assert h["clbox:stereo"] == "over-under"
    assert h["clbox:eyeSeparation"] == pytest.approx(0.05)
    assert h["worldToNDC"] is None  # two cameras: no one projection
    cam_m = np.array(h["worldToCamera"], dtype=np.float64).reshape(4, 4).T
    assert np.allclose(cam_m, world_to_camera(load_scene(FIG3D)))  # the rig's centre camera
    # the file's provenance renders the same frame again
    again = tmp_path / "again.exr"
    r = CliRunner().invoke(cli, ["render", "--from", str(out), "-o", str(again), "-q"])
    assert r.exit_code == 0, r.output
    assert np.array_equal(read_image(again)["beauty"], p["beauty"])
    # without the separation, --set stereo alone is refused, naming the --set
    r = CliRunner().invoke(cli, ["render", str(FIG3D), "--set", "camera.stereo=over-under", "-o",
                                 str(tmp_path / "x.exr"), "-q"])
    assert r.exit_code == 1 and "--set camera.stereo=over-under" in r.output, r.output
    assert "needs camera.eye_separation" in r.output


def test_a_single_eye_frame_has_its_own_camera_in_the_header(tmp_path):
    p, h = _render_exr(tmp_path / "left.exr", "48x27", "camera.stereo=left", "camera.eye_separation=0.08")
    assert h["clbox:stereo"] == "left"
    ndc_m = np.array(h["worldToNDC"], dtype=np.float64).reshape(4, 4).T
    assert h["clbox:convergence"] == pytest.approx(convergence_distance(load_scene(FIG3D)), rel=1e-6)
    hit = np.isfinite(p["Z"])
    ndc = project(p["P"], ndc_m)
    ys, xs = np.mgrid[0:27, 0:48]
    assert np.abs(ndc[..., 0] * 48 - (xs + 0.5))[hit].max() < 2e-3
    assert np.abs(ndc[..., 1] * 27 - (ys + 0.5))[hit].max() < 2e-3
    mono = exr_header(load_scene(FIG3D))
    assert "clbox:stereo" not in mono and "worldToNDC" in mono


def test_motion_vectors_are_each_eyes_own():
    """A packed frame's motion pass: each half holds its own eye's screen motion (the single-eye
    frames' vectors), so a vector blur of either half follows its own camera."""
    s = _scene(**_size(40, 30), **{"camera.stereo": "over-under", "camera.eye_separation": 0.3})
    following = s.replace(**{"camera.eye": tuple(np.add(s.camera.eye, (0.05, -0.02, 0.03)))})
    rng = np.random.default_rng(1)
    eye, fwd, right, up = camera_frame(s.camera)
    P = (eye + 4 * fwd + rng.normal(scale=0.5, size=(30, 40, 3))).astype(np.float32)
    hit = rng.random((30, 40)) > 0.1
    mv = motion_vectors(s, following, P, hit)
    for name, (x0, y0, w, h) in stereo_eyes(s):
        want = motion_vectors(eye_scene(s, name), eye_scene(following, name), P[y0:y0 + h, x0:x0 + w],
                              hit[y0:y0 + h, x0:x0 + w])
        assert np.array_equal(mv[y0:y0 + h, x0:x0 + w], want)
    assert not np.array_equal(mv[:15], mv[15:])
    assert np.abs(mv).max() > 0.1


def test_a_stereo_sequence_carries_each_eyes_motion_and_verifies(tmp_path):
    """An over-under EXR sequence with a moving camera: frames with clbox:stereo, no worldToNDC, a motion
    pass whose halves are the eyes' own vectors, and clbox verify reproduces them."""
    from clbox.anim.animation import load_animation

    anim = _anim(tmp_path, {"camera.stereo": '"over-under"', "camera.eye_separation": 0.05})
    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.####.exr"), "-q"])
    assert r.exit_code == 0, r.output
    f0 = read_image(out / "f.0000.exr")
    a = load_animation(anim)
    s0, s1 = a.scene_at(0), a.scene_at(1)
    want = motion_vectors(s0, s1, f0["P"], np.isfinite(f0["Z"]))
    assert np.array_equal(f0["motion"], want) and np.abs(want).max() > 0.1
    spec = oiio.ImageInput.open(str(out / "f.0000.exr"))
    try:
        assert spec.spec().getattribute("clbox:stereo") == "over-under"
        assert spec.spec().getattribute("worldToNDC") is None
    finally:
        spec.close()
    r = CliRunner().invoke(cli, ["verify", str(out), "--all"])
    assert r.exit_code == 0 and r.output.count(": identical") == 3, r.output


# -- camera export, denoising, the shipped still -------------------------------------------------------

def _anim(tmp_path: Path, sets: dict) -> Path:
    from _support import camera_move

    eye = np.array([2.828954, 2.325113, -3.060299])
    target = np.array([2.902178, 7.246194, 5.644637])
    return camera_move(tmp_path / "move.toml", FIG3D, (eye, eye + 0.1), (target, target), 3,
                       {"render.width": 32, "render.height": 36, **sets})


def test_camera_export_refuses_packed_stereo_and_exports_an_eye(tmp_path):
    anim = _anim(tmp_path, {"camera.stereo": '"over-under"', "camera.eye_separation": 0.2})
    r = CliRunner().invoke(cli, ["animate", str(anim), "--export-camera", str(tmp_path / "c.jsonl"), "--dry-run"])
    assert r.exit_code != 0 and "packs two cameras in one frame" in r.output, r.output
    from clbox.anim.animation import load_animation
    from clbox.errors import ClboxError
    from clbox.jobs.camera_export import export_camera

    a = load_animation(anim)
    with pytest.raises(ClboxError, match="packs two cameras"):
        export_camera(a, tmp_path / "c.jsonl", [0, 1, 2])
    out = export_camera(a, tmp_path / "left.jsonl", [0, 1, 2], {"camera.stereo": "left"})
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    s0 = a.scene_at(0, {"camera.stereo": "left"})
    eye, fwd, right, up = camera_frame(s0.camera)
    assert rows[0]["stereo"] == "left" and rows[0]["eye_separation"] == 0.2
    assert np.allclose(rows[0]["translate"], eye - 0.1 * right)
    assert rows[0]["eye"] == list(s0.camera.eye)  # the rig's eye, as the scene says it
    C = convergence_distance(s0)
    aF = 32 / 36 * math.tan(math.radians(s0.camera.fov) / 2)  # "left" is one eye at the frame's full size
    assert rows[0]["shift_x"] == pytest.approx(0.1 / C / (2 * aF))  # the left frustum moves right
    with pytest.raises(ClboxError, match="lens shift"):
        export_camera(a, tmp_path / "left.chan", [0, 1, 2], {"camera.stereo": "left"})


def test_packed_denoising_is_per_eye(renderer):
    pytest.importorskip("pyoidn")
    s = _scene(**_size(32, 36), **{"camera.stereo": "over-under", "camera.eye_separation": 0.05,
                                   "render.aa": 2, "render.denoise": True})
    frame = renderer.render(s).passes
    top, bottom = _halves(frame, "over-under")
    assert _same(top, renderer.render(eye_scene(s, "left")).passes)
    assert _same(bottom, renderer.render(eye_scene(s, "right")).passes)
    # a tiled render brings the denoiser's inputs and the job denoises the stitched frame: the same bits
    from clbox.engine.finish import finish_passes
    from clbox.farm.tiles import stitch, tile_grid

    grid = tile_grid(32, 36, 2, 2)
    image = stitch(32, 36, [(t, renderer.render(s, region=t).passes) for t in grid])
    assert _same(finish_passes(s, image, None), frame)


def test_the_shipped_stereo_still_renders(tmp_path):
    path = ROOT / "animations" / "stills" / "fig3d_equirect_stereo.toml"
    scene = load_scene(path)
    assert scene.camera.stereo == "over-under" and scene.camera.projection == "equirect"
    assert scene.render.width == scene.render.height and scene.camera.eye_separation > 0
    out = tmp_path / "x.exr"
    r = CliRunner().invoke(cli, ["render", str(path), "--size", "32x32", "--aa", "1", "-o", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert read_image(out)["beauty"].shape == (32, 32, 4)


@pytest.mark.slow
@pytest.mark.oclgrind
def test_stereo_kernels_under_oclgrind(tmp_path, oclgrind_device):
    """The eyes' rays (the shifted sensor, the ODS offset, with a lens) under Oclgrind's checkers, in the
    packet and scalar kernels (tests/test_oclgrind.py's harness)."""
    from test_oclgrind import TINY, assert_clean, run_under_oclgrind

    stereo = ["camera.eye_separation=0.05", "camera.aperture=0.01", "render.aa=2"]
    checks = [("perspective-over-under", "fig3d", ["camera.stereo=over-under"], None),
              ("equirect-side-by-side", "fig3d", ["camera.projection=equirect", "camera.stereo=side-by-side",
                                                   "render.width=8", "render.height=2"], None),
              ("fisheye-left-scalar", "fig5c", ["camera.projection=fisheye", "camera.stereo=left"], "scalar"),
              ("perspective-right-scalar", "fig3d", ["camera.stereo=right"], "scalar")]
    specs = [{"kind": "render", "id": f"stereo-{cid}", "scene": str(PAPER / f"{stem}.toml"),
              "sets": TINY + stereo + sets, "passes": None, "tile": None, "kernel": kernel}
             for cid, stem, sets, kernel in checks]
    results = run_under_oclgrind(tmp_path, specs)
    assert_clean(results)
    assert all(r["nan"] == 0 for _, r in results.values())
