"""Scene-linear EXR for compositing: beauty + coverage alpha + background, the view transforms
(the reference look and OpenColorIO), camera matrices, frame rate, timecode and motion vectors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from _support import camera_move
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine.camera_space import project, timecode, world_to_camera, world_to_ndc
from clbox.engine.program import camera_frame
from clbox.engine.view import scene_look
from clbox.errors import RenderError
from clbox.output import read_image, read_metadata, write_image
from clbox.output.colour import srgb_encode
from clbox.output.view import reference_look, resolve_view
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
FIG1A = ROOT / "animations" / "paper" / "fig1a.toml"  # an exterior view: the set against the background
FIG3D = ROOT / "animations" / "paper" / "fig3d.toml"
ACES = "ACES 2.0 - SDR 100 nits (Rec.709)"
SMALL = ["--size", "64x36", "-q"]


def _render(*args) -> None:
    r = CliRunner().invoke(cli, ["render", *args])
    assert r.exit_code == 0, r.output


def _png(path: Path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    try:
        return np.asarray(inp.read_image(0, 0, 0, 3, "uint8"))
    finally:
        inp.close()


def test_beauty_plus_background_through_the_look_is_the_png(tmp_path):
    """The EXR's scene-linear light, through a float64 copy of the reference look, gives the PNG of the
    same render within 1/255 (the kernels split every pixel's mean light into the two)."""
    exr, png = tmp_path / "f.exr", tmp_path / "f.png"
    for out in (exr, png):
        _render(str(FIG1A), "-o", str(out), "--aa", "2", *SMALL)
    p = read_image(exr)
    scene = load_scene(FIG1A)
    look = reference_look(p["beauty"][..., :3] + p["background"], scene_look(scene))
    want = _png(png).astype(np.float64)
    assert np.abs(np.round(look * 255) - want).max() <= 1
    # the display layer is that picture too
    assert np.abs(np.round(srgb_encode(p["RGBA"][..., :3]) * 255) - want).max() <= 1


def test_alpha_is_coverage_and_colour_premultiplied(tmp_path):
    """alpha = the share of a pixel's samples that hit: 0 on the background, fractional on the set's
    edges; colour is premultiplied (0 where alpha is 0, at most alpha where hit colours are at most 1)."""
    out = tmp_path / "f.exr"
    # lights that keep every hit colour <= 1: spot 0.77 diffuse + camera light 0.2, no specular
    _render(str(FIG1A), "-o", str(out), "--aa", "3", "--set", "shading.cam_light=[1,1,1,0.2]",
            "--set", "shading.specular=0", *SMALL)
    p = read_image(out)
    beauty, alpha = p["beauty"], p["beauty"][..., 3]
    assert (alpha == 0).mean() > 0.2 and (alpha == 1).mean() > 0.2
    assert ((alpha > 0) & (alpha < 1)).any()
    fractions = np.unique(np.round(alpha[(alpha > 0) & (alpha < 1)] * 9))
    assert set(fractions) <= set(range(1, 9))  # k of the 9 samples
    assert np.all(beauty[..., :3][alpha == 0] == 0)
    assert np.all(beauty[..., :3] <= alpha[..., None] + 2e-3)  # half precision
    # the background's share is what the other samples saw (black background, faint gradient)
    assert np.all(p["background"][alpha == 1] == 0)
    spec = oiio.ImageInput.open(str(out))
    try:
        s = spec.spec()
        names = list(s.channelnames)
        assert names[:4] == ["R", "G", "B", "A"] and s.alpha_channel == 3 and names[s.z_channel] == "Z"
        assert {"display.R", "background.G", "albedo.B", "P.X", "N.Z", "distance"} <= set(names)
        assert s.getattribute("oiio:ColorSpace") == "lin_rec709_scene"
        assert np.allclose(s.getattribute("chromaticities"), (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290))
    finally:
        spec.close()


def test_camera_matrices_put_a_world_point_where_the_renderer_drew_it(tmp_path):
    """worldToNDC from the file's header takes each pixel's world position (P) to that pixel's centre;
    worldToCamera takes it to camera space, whose z is the Z pass (depth along the view axis)."""
    out = tmp_path / "f.exr"
    _render(str(FIG3D), "-o", str(out), *SMALL)
    p = read_image(out)
    inp = oiio.ImageInput.open(str(out))
    try:
        s = inp.spec()
        # Imath order (row vectors): the column-vector matrix is the transpose
        ndc_m = np.array(s.getattribute("worldToNDC"), dtype=np.float64).reshape(4, 4).T
        cam_m = np.array(s.getattribute("worldToCamera"), dtype=np.float64).reshape(4, 4).T
    finally:
        inp.close()
    hit = np.isfinite(p["Z"])
    assert hit.mean() > 0.9
    ndc = project(p["P"], ndc_m)
    ys, xs = np.mgrid[0:36, 0:64]
    assert np.abs(ndc[..., 0] * 64 - (xs + 0.5))[hit].max() < 1e-3
    assert np.abs(ndc[..., 1] * 36 - (ys + 0.5))[hit].max() < 1e-3
    camz = p["P"] @ cam_m[2, :3] + cam_m[2, 3]
    assert np.allclose(camz[hit], p["Z"][hit], rtol=1e-5, atol=1e-6)
    assert np.all(p["Z"][hit] <= p["distance"][hit] * (1 + 1e-6))
    # camera space is left-handed as OpenEXR defines it: x right, y up, +z along the view
    scene = load_scene(FIG3D)
    eye, fwd, right, up = camera_frame(scene.camera)
    m = world_to_camera(scene)
    assert np.allclose(m[:3, :3] @ fwd, [0, 0, 1]) and np.allclose(m[:3, :3] @ right, [1, 0, 0])
    assert np.allclose(m @ np.append(eye, 1), [0, 0, 0, 1])
    assert np.allclose(ndc_m, world_to_ndc(scene.replace(**{"render.width": 64, "render.height": 36})))


def test_ocio_view_matches_ocios_own_processor(tmp_path):
    """--view renders the PNG as OCIO's processor maps the EXR's scene-linear light, and differs from
    the reference look."""
    import PyOpenColorIO as OCIO

    exr, aces, ref = tmp_path / "f.exr", tmp_path / "aces.png", tmp_path / "ref.png"
    _render(str(FIG1A), "-o", str(exr), *SMALL)
    _render(str(FIG1A), "-o", str(aces), "--view", ACES, *SMALL)
    _render(str(FIG1A), "-o", str(ref), *SMALL)
    p = read_image(exr)
    light = np.ascontiguousarray(p["beauty"][..., :3] + p["background"], dtype=np.float32)
    cfg = OCIO.Config.CreateFromFile("ocio://default")
    cpu = cfg.getProcessor("Linear Rec.709 (sRGB)", "sRGB - Display", ACES,
                           OCIO.TRANSFORM_DIR_FORWARD).getDefaultCPUProcessor()
    cpu.applyRGB(light.reshape(-1))
    want = np.round(np.clip(light, 0, 1) * 255)
    got = _png(aces).astype(np.float64)
    assert np.abs(got - want).max() <= 1  # the EXR's half floats against the render's floats
    assert np.abs(got - _png(ref).astype(np.float64)).mean() > 2  # another picture than the look
    # the scene records the view: --from renders the same picture again
    assert read_metadata(aces)["scene"]["output"]["view"] == ACES
    again = tmp_path / "again.png"
    r = CliRunner().invoke(cli, ["render", "--from", str(aces), "-o", str(again), "-q"])
    assert r.exit_code == 0, r.output
    assert np.array_equal(_png(again), got.astype(np.uint8))


def test_views_listing_and_bad_views():
    r = CliRunner().invoke(cli, ["views"])
    assert r.exit_code == 0 and ACES in r.output and "sRGB - Display" in r.output and "clbox" in r.output
    assert resolve_view("clbox") is None
    with pytest.raises(RenderError, match="no view 'Nope'.*ACES 2.0"):
        resolve_view("Nope")
    with pytest.raises(RenderError, match="no display 'Nowhere'"):
        resolve_view(ACES, "Nowhere")


def test_a_bad_view_in_a_scene_file_is_located(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[fractal]\ndim = 3\n\n[output]\nview = \"Nope\"\n")
    r = CliRunner().invoke(cli, ["render", str(path), "-o", str(tmp_path / "x.png"), "-q"])
    assert r.exit_code != 0 and f"{path}:5:1:" in r.output and "no view 'Nope'" in r.output
    flat = tmp_path / "flat.toml"
    flat.write_text("[fractal]\ndim = 2\n\n[output]\nview = \"Raw\"\n")
    r = CliRunner().invoke(cli, ["render", str(flat), "-o", str(tmp_path / "y.png"), "-q"])
    assert r.exit_code != 0 and f"{flat}:5:1:" in r.output and "3D and 4D" in r.output
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "y.png").exists()


def test_timecode_layout():
    # OpenEXR's BCD layout: 01:00:00:05 is 0x01000005
    assert timecode(24 * 3600 + 5, 24) == (0x01000005, 0)
    assert timecode(24 * 61 + 13, 24) == (0x00010113, 0)
    assert timecode(30 * 59 + 29, 29.97) == (0x00005929, 0)


def _slide(tmp_path: Path, frames: int = 3) -> Path:
    """Fig. 3d's camera sliding along its right vector (0.02 scene units a frame) and turning a little."""
    s = load_scene(FIG3D)
    _, _, right, up = camera_frame(s.camera)
    eye0, tgt0 = np.array(s.camera.eye), np.array(s.camera.target)
    eye1, tgt1 = eye0 + 0.02 * (frames - 1) * right, tgt0 + 0.3 * (frames - 1) * up
    return camera_move(tmp_path / "slide.toml", FIG3D, (eye0, eye1), (tgt0, tgt1), frames,
                       {"render.width": 96, "render.height": 54})


def test_sequence_frames_carry_rate_timecode_and_motion_vectors(tmp_path):
    """A moving camera's EXR frames get motion.X/Y (pixels to the next frame, Y up): following a
    pixel's vector into the next frame finds the same world point there; framesPerSecond and timeCode
    are set; verify reproduces the frames, motion vectors included."""
    anim = _slide(tmp_path)
    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.####.exr"), "-q"])
    assert r.exit_code == 0, r.output
    f0, f1 = read_image(out / "f.0000.exr"), read_image(out / "f.0001.exr")
    mv = f0["motion"]
    assert mv.shape == (54, 96, 2) and np.abs(mv).max() > 0.5
    hit = np.isfinite(f0["Z"])
    ys, xs = np.mgrid[0:54, 0:96]
    qx = np.rint(xs + 0.5 + mv[..., 0] - 0.5).astype(int)
    qy = np.rint(ys + 0.5 - mv[..., 1] - 0.5).astype(int)  # motion.Y is up, rows go down
    inside = hit & (qx >= 0) & (qx < 96) & (qy >= 0) & (qy < 54)
    inside &= np.isfinite(f1["Z"][qy.clip(0, 53), qx.clip(0, 95)])
    assert inside.mean() > 0.5
    moved = np.linalg.norm(f1["P"][qy[inside], qx[inside]] - f0["P"][inside], axis=-1)
    stayed = np.linalg.norm(f1["P"][inside] - f0["P"][inside], axis=-1)  # ignoring the motion
    # within a pixel's reach of the same point: far closer than the same pixel of the next frame
    assert np.median(moved) < 0.25 * np.median(stayed)
    inp = oiio.ImageInput.open(str(out / "f.0001.exr"))
    try:
        s = inp.spec()
        assert tuple(s.getattribute("framesPerSecond")) == (24, 1)
        assert tuple(s.getattribute("smpte:TimeCode"))[0] == 0x00000001
    finally:
        inp.close()
    assert "following_camera" in read_metadata(out / "f.0000.exr")
    r = CliRunner().invoke(cli, ["verify", str(out), "--all"])
    assert r.exit_code == 0 and r.output.count(": identical") == 3, r.output


def test_a_still_camera_gets_no_motion_pass_and_png_frames_none(tmp_path):
    from clbox.anim.animation import load_animation
    from clbox.anim.frames import plan

    anim = load_animation(_slide(tmp_path))
    assert all(t.following is None for t in plan(anim, str(tmp_path / "f.####.png")).tasks)
    assert all(t.following is not None for t in plan(anim, str(tmp_path / "f.####.exr")).tasks)
    still = tmp_path / "still.exr"
    _render(str(FIG3D), "-o", str(still), *SMALL)
    assert "motion" not in read_image(still)


def test_encode_applies_a_view_to_exr_frames(tmp_path):
    """encode shows an EXR sequence's display layer, or with --view another view of its light."""
    import imageio_ffmpeg

    anim = _slide(tmp_path, frames=2)
    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.####.exr"), "-q", "--no-video"])
    assert r.exit_code == 0, r.output
    videos = {}
    for name, extra in (("look", []), ("aces", ["--view", ACES])):
        video = tmp_path / f"{name}.mkv"
        r = CliRunner().invoke(cli, ["encode", str(out), "-o", str(video), "--codec", "ffv1", *extra])
        assert r.exit_code == 0, r.output
        reader = imageio_ffmpeg.read_frames(str(video), pix_fmt="rgb24")
        meta = next(reader)
        videos[name] = np.frombuffer(next(reader), np.uint8).reshape(meta["size"][1], meta["size"][0], 3)
    look = np.round(srgb_encode(read_image(out / "f.0000.exr")["RGBA"][..., :3]) * 255)
    assert np.abs(videos["look"].astype(np.float64) - look).max() <= 1
    assert np.abs(videos["aces"].astype(np.float64) - videos["look"]).mean() > 2


def test_write_image_refuses_a_beauty_of_another_shape(tmp_path):
    rgba = np.ones((4, 6, 4), np.float32)
    with pytest.raises(RenderError, match="'beauty'"):
        write_image(tmp_path / "a.exr", {"RGBA": rgba, "beauty": np.ones((4, 5, 4), np.float32)})
    with pytest.raises(RenderError, match="unknown kind"):
        write_image(tmp_path / "b.exr", {"RGBA": rgba}, header={"x": ("quaternion", (1, 2))})
