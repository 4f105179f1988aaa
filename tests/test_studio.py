"""The studio without a browser: its security checks, the controls generated from the scene model, the
session's --set changes, undo/redo and saves, and the messages a page sends (``Studio.handle``)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from clbox.errors import ClboxError, SceneError
from clbox.studio import security
from clbox.studio.controls import controls, toml_value
from clbox.studio.session import StudioSession, is_animation

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def files(tmp_path):
    (tmp_path / "paper").mkdir()
    for name in ("fig3d.toml", "fig3a.toml", "fig5a.toml"):
        shutil.copy(ROOT / "animations" / "paper" / name, tmp_path / "paper" / name)
    shutil.copy(ROOT / "animations" / "cube_rotation.toml", tmp_path / "cube_rotation.toml")
    return tmp_path


# -- security ------------------------------------------------------------------------------------------

def test_token_is_192_bits_and_compared_whole():
    t = security.new_token()
    assert len(t) == 48 and int(t, 16) >= 0 and t != security.new_token()
    assert security.token_matches(t, t)
    assert not security.token_matches(t[:-1], t) and not security.token_matches("", t)
    assert not security.token_matches(None, t)


@pytest.mark.parametrize("host, ok", [("127.0.0.1:8766", True), ("localhost:8766", True), ("[::1]:8766", True),
                                      ("127.0.0.2", True), ("evil.example:8766", False), ("", False),
                                      ("192.168.1.5:8766", False), ("localhost.evil.example", False)])
def test_host_header_check(host, ok):
    assert security.host_allowed(host, "127.0.0.1") is ok


def test_host_check_of_a_server_on_every_interface_takes_its_own_names():
    assert security.host_allowed("myhost:8766", "0.0.0.0,myhost")
    assert not security.host_allowed("other:8766", "0.0.0.0,myhost")


@pytest.mark.parametrize("address, local", [("127.0.0.1", True), ("127.8.0.2", True), ("::1", True),
                                            ("::ffff:127.0.0.1", True), ("192.168.1.5", False), ("::ffff:10.0.0.1", False), (None, False),
                                            ("not an address", False)])
def test_a_settled_picture_goes_unencoded_only_to_this_machine(address, local):
    from clbox.studio.server import _loopback

    assert _loopback(address) is local


@pytest.mark.parametrize("origin, ok", [("http://127.0.0.1:8766", True), ("http://evil.example", False),
                                        ("http://127.0.0.1:9999", False), (None, False), ("null", False),
                                        ("file://127.0.0.1:8766", False)])
def test_websocket_origin_must_be_the_pages_own(origin, ok):
    assert security.origin_allowed(origin, "127.0.0.1:8766") is ok


def test_paths_from_a_page_stay_in_the_folder(tmp_path):
    (tmp_path / "a").mkdir()
    assert security.inside(tmp_path, "a/x.png") == (tmp_path / "a" / "x.png").resolve()
    outside = tmp_path.parent / "outside"
    outside.mkdir(exist_ok=True)
    os.symlink(outside, tmp_path / "link")
    for bad in ("../x.png", "/etc/passwd", "a/../../x.png", "link/x.png", "", "a\x00b"):
        with pytest.raises(security.PathRefused):
            security.inside(tmp_path, bad)


# -- controls -------------------------------------------------------------------------------------------

def test_every_declared_key_has_a_control_in_its_section(files):
    import dataclasses

    from clbox.scene import model
    from clbox.scene.loader import load_scene

    scene = load_scene(files / "paper" / "fig5a.toml")
    got = {c["key"]: c for c in controls(scene)}
    for section in ("fractal", "slice", "camera", "render", "shading", "output"):
        for f in dataclasses.fields(model.SECTIONS[section]):
            key = f"{section}.{f.name}"
            if key != "fractal.dim":
                assert key in got and got[key]["section"] == section, key
    assert got["fractal.shape"]["type"] == "shape"
    assert got["camera.projection"] == {**got["camera.projection"], "type": "choice",
                                        "choices": ["perspective", "fisheye", "equirect"]}
    assert got["render.detail"]["log"] is True  # strictly positive, spanning decades
    assert got["camera.focus_point"]["len"] == 3 and got["camera.focus_point"]["optional"]
    assert got["render.denoise"]["type"] == "bool"
    assert got["camera.fov"]["slider"] == [0.01, 179.0]
    assert "shading2d.gamma" not in got  # a 3D/4D scene shows its own sections


def test_a_2d_scene_shows_view_and_2d_shading_and_its_params(files):
    from clbox.scene.loader import load_scene

    scene = load_scene(files / "paper" / "fig3a.toml", ["spin=3"])
    keys = [c["key"] for c in controls(scene)]
    assert "view.width" in keys and "shading2d.coloring" in keys and "camera.eye" not in keys
    assert "render.fudge" not in keys and "render.step" not in keys and "$spin" in keys
    formula = load_scene(ROOT / "animations" / "formulas" / "kleinian_2d.toml")  # a 2D formula: no final DE
    keys = [c["key"] for c in controls(formula)]
    assert "fractal.formula" in keys and "fractal.formula_de" not in keys and "$a" in keys


def test_a_new_model_field_gets_a_control_with_no_studio_code():
    import dataclasses

    from clbox.studio.controls import field_control

    @dataclasses.dataclass(frozen=True)
    class Extra:
        strength: float = dataclasses.field(default=0.5, metadata={"min": 0.0, "max": 2.0})

    (f,) = dataclasses.fields(Extra)
    c = field_control("shading", f, 0.5, float)
    assert c["type"] == "float" and c["slider"] == [0.0, 2.0] and c["key"] == "shading.strength"


def test_toml_values_read_back_exactly():
    import tomllib

    for v in (0.1 + 0.2, 1e-7, -2.528, 3, True, "cube(2.5)", (1.0, 2.5, -3.25), float("inf")):
        assert tomllib.loads(f"x = {toml_value(v)}")["x"] == (list(v) if isinstance(v, tuple) else v)


# -- the session ------------------------------------------------------------------------------------------

def test_a_change_is_exactly_the_clis_set(files):
    from clbox.scene.loader import load_scene

    s = StudioSession.open(files / "paper" / "fig3d.toml")
    scene = s.apply_sets({"fractal.scale": "2.05", "$spin": "3"})
    assert scene == load_scene(files / "paper" / "fig3d.toml", ["fractal.scale=2.05", "spin=3"])
    assert s.set_strings() == ["fractal.scale=2.05", "spin=3"]


def test_a_refused_change_changes_nothing_and_says_what_the_cli_says(files):
    s = StudioSession.open(files / "paper" / "fig3d.toml")
    v = s.version
    with pytest.raises(SceneError) as err:
        s.apply_sets({"fractal.iterations": "0"})
    assert str(err.value) == "--set fractal.iterations=0: fractal.iterations must be >= 1, got 0"
    assert s.sets == {} and s.version == v and not s.dirty


def test_undo_and_redo_and_gestures_are_one_step(files):
    s = StudioSession.open(files / "paper" / "fig3d.toml")
    s.apply_sets({"fractal.scale": "2.0"})
    for x in (1.0, 1.1, 1.2):  # a drag: one step
        s.apply_sets({"camera.fov": str(40 + x)}, group="nav")
    assert s.undo() and "camera.fov" not in s.sets and s.sets == {"fractal.scale": "2.0"}
    assert s.undo() and s.sets == {}
    assert not s.undo()
    assert s.redo() and s.sets == {"fractal.scale": "2.0"}
    assert s.redo() and s.sets["camera.fov"] == "41.2"
    assert not s.redo()


def test_saving_a_scene_keeps_its_comments_and_loads(files):
    from clbox.scene.loader import load_scene

    path = files / "paper" / "fig3d.toml"
    before = path.read_text()
    s = StudioSession.open(path)
    s.apply_sets({"fractal.scale": "2.05", "camera.eye": "[2.8, 2.3, -3.0]", "$spin": "3.5"})
    saved, left = s.save()
    assert saved == path.resolve() and left == [] and not s.dirty
    after = path.read_text()
    for line in before.splitlines():
        if line.lstrip().startswith("#"):
            assert line in after
    assert "InvType 1: |I| = 2.528 |q| / max|q_i|" in after  # a trailing comment of an edited section
    scene = load_scene(path)
    assert scene.fractal.scale == 2.05 and scene.camera.eye == (2.8, 2.3, -3.0) and scene.params == {"spin": 3.5}


def test_a_save_that_would_not_load_writes_nothing(files, monkeypatch):
    path = files / "paper" / "fig3d.toml"
    before = path.read_text()
    s = StudioSession.open(path)
    s.apply_sets({"fractal.scale": "2.05"})
    from clbox.studio import document

    monkeypatch.setattr(document, "set_scene_value", lambda text, k, v: text + "\n[fractal]\nscale = 'x'\n")
    with pytest.raises(ClboxError):
        s.save()
    assert path.read_text() == before and s.dirty


def test_animation_keys_scrub_and_save(files):
    from clbox.anim.animation import load_animation

    path = files / "cube_rotation.toml"
    s = StudioSession.open(path)
    assert s.kind == "animation" and is_animation(path.read_text())
    s.apply_sets({"camera.eye": "[2.8, 2.3, -3.0]", "fractal.scale": "2.0"})
    cam = {"camera.eye": (2.8, 2.3, -3.0), "camera.target": (2.9, 7.2, 5.6), "camera.up": (0.0, -0.87, 0.49)}
    assert s.add_key(cam) == ["camera.eye", "camera.target", "camera.up", "fractal.scale"]
    assert s.sets == {}
    s.goto(20)
    s.apply_sets({"fractal.scale": "2.1"})
    s.add_key({**cam, "camera.eye": (2.9, 2.4, -2.9)})
    s.goto(10)
    anim_scene = s.scene()
    assert 2.0 < anim_scene.fractal.scale < 2.1  # interpolated between the keys
    s.apply_sets({"render.aa": "1"})  # not animated: saved into [set]
    s.save()
    anim = load_animation(path)
    assert anim.values_at(0)["camera.eye"] == (2.8, 2.3, -3.0)
    assert anim.values_at(20)["fractal.scale"] == 2.1
    assert anim.base.render.aa == 1
    assert "# 90 * 47/48: the loop closes on the frame after the last" in path.read_text()


def test_a_scene_becomes_an_animation_beside_it(files):
    s = StudioSession.open(files / "paper" / "fig3d.toml")
    target = s.make_animation(frames=12)
    assert target == (files / "paper" / "fig3d_anim.toml").resolve() and s.kind == "animation"
    s.add_key({"camera.eye": (2.8, 2.3, -3.0), "camera.target": (2.9, 7.2, 5.6), "camera.up": (0.0, -0.87, 0.49)})
    s.save()
    from clbox.anim.animation import load_animation

    assert load_animation(target).frames == 12


# -- messages ---------------------------------------------------------------------------------------------

@pytest.fixture
def studio(files):
    from clbox.studio.studio import Studio

    st = Studio(files / "paper" / "fig3d.toml")
    st.live.start()
    yield st
    st.live.stop()


def _client():
    from clbox.studio.live import Client

    return Client(send=lambda data: None, width=64, height=36)


def test_bad_messages_get_errors_not_exceptions(studio):
    c = _client()
    for msg in ({"type": "nope"}, {"type": "nav"}, {"type": "nav", "op": "spin"}, {"type": 3},
                {"type": "set", "key": "fractal.scael", "value": "2"}, {"type": "speed", "speed": "fast"},
                {"type": "frame", "frame": 3}, {"type": "render", "output": "../x.png"},
                {"type": "view", "width": 1, "height": 1}):
        replies = studio.handle(msg, c)
        assert replies and replies[0]["type"] == "error", msg
        assert "Traceback" not in replies[0]["message"]
    assert studio.handle({"type": "set", "key": "fractal.scael", "value": "2"}, c)[0]["message"] == \
        "--set fractal.scael=2: unknown key (did you mean fractal.scale?)"


def test_a_shape_check_locates_the_error_and_compiles_nothing(studio):
    c = _client()
    builds = studio.renderer.builds
    r = studio.handle({"type": "check_shape", "key": "fractal.shape", "text": "rotate(cueb(2.5), y=10)"}, c)[0]
    assert r["ok"] is False and (r["line"], r["col"]) == (1, 8)
    assert "unknown shape or function 'cueb' (did you mean cube?)" in r["message"]
    assert studio.handle({"type": "check_shape", "key": "fractal.shape", "text": "cube(2)"}, c)[0]["ok"]
    assert studio.renderer.builds == builds and studio.session.sets == {}


def test_a_shape_cannot_put_text_into_the_opencl_source(studio):
    """The compiler emits the kernel from the IR: text in a shape is either a DSL error or (a comment)
    dropped by the parser; what reaches the OpenCL source is numbers and the registry's own functions."""
    import json

    from clbox.engine import program as prog_mod

    c = _client()
    for evil, fragment in (("cube(2)/**/; } __kernel void x() {", "__kernel void x"),
                           ("cube(2) # } #define EVIL 1", "EVIL"), ('cube("a")', '"a"'), ("sys_exec(1)", "sys_exec"),
                           ("cube(2)\n#include <evil.h>", "evil.h"), ("cube(2) + EVIL_NAME", "EVIL_NAME")):
        r = studio.handle({"type": "check_shape", "key": "fractal.shape", "text": evil}, c)[0]
        if not r["ok"]:
            continue
        scene = studio.session.apply_sets({"fractal.shape": json.dumps(evil)})
        source = prog_mod.build_source(scene, config=studio.renderer.config("float", scene)).source
        assert fragment not in source, evil


def test_a_pick_reads_the_surface_point_and_sets_the_target(studio):
    import numpy as np

    c = _client()
    r = studio.handle({"type": "pick", "x": 0.5, "y": 0.5, "action": "target"}, c)
    picked = r[0]
    assert picked["hit"] and len(picked["point"]) == 3 and picked["de"] < 1e-2
    scene = studio.session.scene()
    assert scene.camera.target == tuple(picked["point"])
    # the point is on a ray through the pixel (32, 18 of the 64x36 view: its one sample may sit anywhere in
    # it), at the Z pass's depth (camera-space z: along the view axis) from the eye
    from clbox.engine.program import camera_frame
    from clbox.studio.navigate import pixel_ray

    view = studio.session.scene(extra={"render.width": 64, "render.height": 36})
    eye, fwd, _, _ = camera_frame(view.camera)
    offset = np.array(picked["point"]) - eye
    assert float(offset @ fwd) == pytest.approx(picked["depth"], rel=1e-3)  # float32 passes
    ray = pixel_ray(view, 32.5, 18.5)
    pixel_angle = 2 * np.tan(np.radians(view.camera.fov) / 2) / 36
    assert np.linalg.norm(np.cross(offset / np.linalg.norm(offset), ray)) < pixel_angle


def test_navigation_steps_are_half_the_de_at_the_eye(studio):
    import numpy as np

    c = _client()
    scene = studio.session.scene()
    de = float(studio.live.submit(lambda: studio.renderer.de_points(scene, np.array([scene.camera.eye]))[0, 0]).result())
    studio.handle({"type": "nav", "op": "fly", "move": [0, 0, 1]}, c)
    moved = np.array(studio.session.scene().camera.eye) - np.array(scene.camera.eye)
    assert np.linalg.norm(moved) == pytest.approx(0.5 * de, rel=1e-9)
    studio.handle({"type": "speed", "speed": 2.0}, c)
    here = studio.session.scene()
    before = np.array(here.camera.eye)
    de2 = float(studio.live.submit(lambda: studio.renderer.de_points(here, before[None, :])[0, 0]).result())
    studio.handle({"type": "nav", "op": "fly", "move": [1, 0, 0]}, c)
    after = np.array(studio.session.scene().camera.eye)
    assert np.linalg.norm(after - before) == pytest.approx(2.0 * 0.5 * de2, rel=1e-9)  # the speed scales it
    # both steps are one gesture: one undo returns to the file's camera
    assert studio.handle({"type": "undo"}, c)[0]["sets"] == []


# -- a new structure: the sketch and the build elsewhere ----------------------------------------------------

def test_the_sketch_rays_are_the_kernels_camera(files):
    import numpy as np

    from clbox.scene.loader import load_scene
    from clbox.studio import navigate
    from clbox.studio.sketch import rays

    scene = load_scene(files / "paper" / "fig3d.toml", ["render.width=40", "render.height=30"])
    eye, d = rays(scene, 40, 30)
    for px, py in ((0, 0), (39, 29), (17, 5)):
        assert np.allclose(d[py * 40 + px], navigate.pixel_ray(scene, px + 0.5, py + 0.5), atol=1e-12)
    assert np.array_equal(eye, np.array(scene.camera.eye))


def test_the_sketch_covers_what_the_kernel_covers(files, renderer):
    """Fig. 1a from outside: the NumPy sketch's hit pixels against the kernel's coverage (beauty alpha)."""
    import numpy as np

    from clbox.scene.loader import load_scene
    from clbox.studio.sketch import sketch

    shutil.copy(ROOT / "animations" / "paper" / "fig1a.toml", files / "paper" / "fig1a.toml")
    scene = load_scene(files / "paper" / "fig1a.toml", ["render.width=64", "render.height=36"])
    got = sketch(scene, 64, 36)
    assert got.shape == (36, 64, 4) and np.isfinite(got).all()
    hit = got[..., :3].max(axis=2) > 0
    covered = renderer.render(scene, passes=("beauty",)).passes["beauty"][..., 3] > 0.5
    assert 0.1 < covered.mean() < 0.9
    assert (hit == covered).mean() > 0.9


@pytest.mark.slow
def test_a_child_process_builds_a_new_structure_for_the_studio(files, tmp_path, monkeypatch):
    """The build runs in another process (pyopencl holds the GIL while PoCL compiles) and leaves the
    program in the cache, from which the studio's own build is immediate."""
    import time

    from clbox.scene.loader import load_scene
    from clbox.studio import compiler
    from clbox.studio.studio import Studio

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # the child inherits it: a cold cache
    st = Studio(files / "paper" / "fig3d.toml")
    if not st.renderer.runtime.caches_binaries:
        pytest.skip("the device keeps no program binaries (not PoCL)")
    scene = load_scene(files / "paper" / "fig3d.toml", ["fractal.shape=cube(2.5) | octahedron(2.9) | sphere(1.1)"])
    assert not st.program_ready(scene)
    proc = compiler.start(scene, st.renderer.settings, (1024, 64))
    assert proc is not None and proc.wait(timeout=300) == 0
    assert st.program_ready(scene)
    t0 = time.perf_counter()
    st.renderer.program(scene)
    assert time.perf_counter() - t0 < 1.0 and st.renderer.builds >= 1


def test_an_animation_shows_its_camera_path_over_the_view(files):
    from clbox.studio.studio import Studio

    shutil.copy(ROOT / "animations" / "paper" / "fig3c.toml", files / "paper" / "fig3c.toml")
    shutil.copy(ROOT / "animations" / "flythrough_3d.toml", files / "flythrough_3d.toml")
    st = Studio(files / "flythrough_3d.toml")
    state = st.state()
    assert state["timeline"]["camera"]["frames"] == [0, 16, 32, 47]
    path = [p for p in state["path"] if p is not None]
    assert len(path) > 10  # the eye's path ahead of the frame-0 camera, projected into its view
    assert all(-1.0 < x < 2.0 and -1.0 < y < 2.0 for x, y in path)


def _run_to_the_end(st, client, what: str, seconds: float = 300) -> None:
    """Start a render job from the page's message and wait for it; it must end without an error."""
    import time

    assert st.handle({"type": "render", "what": what}, client)[0]["type"] == "job"
    deadline = time.monotonic() + seconds
    while st.job.get("running") and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not st.job.get("running") and not st.job.get("error"), st.job


@pytest.mark.slow
def test_render_frame_runs_the_animate_job_into_renders_beside_the_file(files):
    from clbox.studio.studio import Studio

    st = Studio(files / "cube_rotation.toml")
    st.live.start()
    try:
        c = _client()
        st.handle({"type": "set", "key": "render.width", "value": "48"}, c)
        st.handle({"type": "set", "key": "render.height", "value": "27"}, c)
        refused = st.handle({"type": "render", "what": "frame"}, c)[0]
        assert refused["type"] == "error" and refused["message"].startswith("save first")
        st.handle({"type": "save"}, c)
        st.handle({"type": "frame", "frame": 5}, c)
        _run_to_the_end(st, c, "frame")
        out = files / "renders" / "cube_rotation"
        assert (out / "frame.0005.png").is_file() and (out / "manifest.json").is_file()
        assert not (out / "frame.0004.png").exists()
    finally:
        st.live.stop()


@pytest.mark.parametrize("sets", [["render.aa=2"], ["render.aa=2", "shading.bloom=0.6", "render.denoise=true"],
                                  ["render.noise=0.05", "render.min_samples=2"]])
def test_a_final_rendered_in_strips_is_the_whole_renders_picture(studio, sets):
    """The refining final (rows shown as they finish) has the bits of clbox render's frame: strips are
    regions, and denoising and bloom run once on the stitched frame."""
    import numpy as np

    from clbox.studio.live import Client

    studio.session.apply_sets(dict(s.split("=") for s in sets))
    scene = studio.session.scene(extra={"render.width": 96, "render.height": 150})
    sent = []
    client = Client(send=sent.append, width=96, height=150)
    base = np.zeros((150, 96, 4), np.float32)
    got = studio.live.submit(lambda: studio.live._render_in_strips(client, scene, None, studio.version, base,
                                                                   lambda d, n: None)).result()
    whole = studio.live.submit(lambda: studio.renderer.render(scene, passes=("RGBA",))).result()
    assert np.array_equal(got.passes["RGBA"], whole.passes["RGBA"])


@pytest.mark.slow
def test_render_animation_goes_to_the_executor_the_studio_was_given(files):
    """clbox studio --executor/--workers/--scheduler: the frames go to that executor (here the serial one,
    through the same path a Dask cluster takes), and the whole animation gets its video."""
    from clbox.farm import make_executor
    from clbox.studio.studio import Studio

    made = []

    def executor():
        if not made:
            made.append(make_executor("serial"))
        return made[0]

    st = Studio(files / "cube_rotation.toml", job_executor=executor)
    st.live.start()
    try:
        c = _client()
        for k, v in (("render.width", "32"), ("render.height", "18"), ("render.aa", "1"), ("render.shutter", "0.0")):
            st.handle({"type": "set", "key": k, "value": v}, c)
        st.handle({"type": "save"}, c)
        _run_to_the_end(st, c, "animation")
        out = files / "renders" / "cube_rotation"
        assert made and len(list(out.glob("frame.*.png"))) == 48
        assert (out / "cube_rotation.mp4").is_file() and st.job["video"].endswith("cube_rotation.mp4")
    finally:
        st.live.stop()


@pytest.mark.parametrize("sets, size", [([], (960, 540)), (["camera.projection=equirect", "render.width=720",
                                                              "render.height=360"], (1080, 540)),
                                        (["camera.stereo=over-under", "camera.eye_separation=0.05"], (960, 540)),
                                        (["camera.stereo=over-under", "camera.eye_separation=0.05"], (960, 541))])
def test_the_live_view_fits_what_the_scene_allows_inside_the_view(files, sets, size):
    from clbox.studio.studio import Studio, live_size

    st = Studio(files / "paper" / "fig3d.toml")
    st.session.apply_sets(dict(s.split("=") for s in sets))
    for stage in ("coarse", "full", "final"):
        scene, _, skip = st.scene_for(stage, *size)  # accepted by the loader's rules
        if skip:  # fig3d samples once: the full picture is the final one
            continue
        w, h = scene.render.width, scene.render.height
        assert w <= size[0] and h <= size[1] and (w, h) == live_size(st.session.scene(), *size)


def test_live_sizes():
    from clbox.scene.loader import load_scene
    from clbox.studio.studio import live_size

    base = ROOT / "animations" / "paper" / "fig3d.toml"
    eq = load_scene(base, ["camera.projection=equirect", "render.width=720", "render.height=360"])
    assert live_size(eq, 960, 540) == (960, 480)
    ou = load_scene(base, ["camera.stereo=over-under", "camera.eye_separation=0.05"])
    assert live_size(ou, 960, 541) == (960, 540)
    sbs = load_scene(base, ["camera.stereo=side-by-side", "camera.eye_separation=0.05"])
    assert live_size(sbs, 961, 540) == (960, 540)
    ou_eq = load_scene(base, ["camera.stereo=over-under", "camera.eye_separation=0.05", "camera.projection=equirect",
                              "render.width=720", "render.height=720"])
    assert live_size(ou_eq, 960, 541) == (540, 540)
