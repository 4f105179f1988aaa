"""The studio in a real browser: Debian's chromium driven by Playwright (never a downloaded browser).

Each test opens the page of a studio served on 127.0.0.1 (its own thread, the same process), acts as a
user would (drags, keys, typing, buttons) and checks what the page shows against the CLI's own output:
a settled picture is compared bit for bit with the frame `clbox render` / `clbox animate` writes at the
same size. A machine without /usr/bin/chromium (or Playwright) skips these tests, saying so.
"""
from __future__ import annotations

import base64
import json
import os
import shutil
import tempfile
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = os.environ.get("CLBOX_CHROMIUM", "/usr/bin/chromium")
# As root, in a closed network: no sandbox, no GPU, no background connections (studio-anchors.md, section 6)
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]
VIEW = os.environ.get("CLBOX_STUDIO_VIEW", "160x90")  # the page's view (960x540 for the docs' screenshots)
W, H = (int(v) for v in VIEW.split("x"))
VIEWPORT = {"width": 1280, "height": 800}
SHOTS = os.environ.get("CLBOX_STUDIO_SHOTS")  # a folder: the tests' screenshots go there (docs/images)

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _playwright():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Playwright for Python is not installed (pip install '.[test]')")
    if not Path(CHROMIUM).exists():
        pytest.skip(f"no Chromium at {CHROMIUM}: apt-get install chromium (as .ci/run does)")
    return sync_playwright


@pytest.fixture(scope="module")
def browser():
    sync_playwright = _playwright()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        print(f"browser: Chromium {b.version} via Playwright")
        yield b
        b.close()


def _copy_animations(folder: Path) -> Path:
    (folder / "paper").mkdir()
    for name in ("fig3d.toml", "fig5a.toml", "fig3a.toml"):
        shutil.copy(ROOT / "animations" / "paper" / name, folder / "paper" / name)
    shutil.copy(ROOT / "animations" / "cube_rotation.toml", folder / "cube_rotation.toml")
    return folder


@pytest.fixture
def workdir(tmp_path):
    return _copy_animations(tmp_path)


class Served:
    def __init__(self, path: Path):
        from clbox.studio.server import StudioServer
        from clbox.studio.studio import Studio

        self.studio = Studio(path)
        self.server = StudioServer(self.studio).start()

    def url(self, **query) -> str:
        extra = "".join(f"&{k}={v}" for k, v in {"view": VIEW, **query}.items())
        return self.server.url + extra

    def stop(self):
        self.server.stop()


@pytest.fixture
def serve():
    started: list[Served] = []

    def start(path: Path) -> Served:
        s = Served(path)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


def _open(browser, served: Served, context=None, **query):
    """A page of the studio: in a new browser context (its own cookies), or in ``context``."""
    page = context.new_page() if context is not None else browser.new_page(viewport=VIEWPORT)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(served.url(**query))
    page.errors = errors  # type: ignore[attr-defined]
    return page


SETTLED = ("() => { const s = window.clboxStudio; return s && s.state && s.header && s.header.stage === 'final'"
           " && s.header.version === s.state.version; }")


def _settled(page, timeout=90_000) -> dict:
    page.wait_for_function(SETTLED, timeout=timeout)
    return page.evaluate("() => clboxStudio.header")


def _picture(page) -> np.ndarray:
    """The page's last picture (the bytes it received: a settled picture's unencoded 8-bit RGBA on this
    local connection, else PNG or JPEG), as 8-bit RGB."""
    from clbox.output.images import read_display

    data = base64.b64decode(page.evaluate("() => clboxStudio.lastImageBase64()"))
    header = page.evaluate("() => clboxStudio.header")
    if header["format"] == "rgba8":
        return np.frombuffer(data, np.uint8).reshape(header["height"], header["width"], 4)[..., :3]
    with tempfile.NamedTemporaryFile(suffix=".png" if header["format"] == "png" else ".jpg") as f:
        f.write(data)
        f.flush()
        return read_display(f.name)


def _shot(page, name: str) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(SHOTS) / name))


def _enter(page, key: str, value: str) -> None:
    """Type a value into a control's number field and commit it (as Enter or leaving the field does)."""
    field = page.locator(f'input[name="{key}"]')
    field.fill(value)
    field.dispatch_event("change")


def _cli_png(args: list[str], out: Path) -> np.ndarray:
    from click.testing import CliRunner

    from clbox.cli import cli
    from clbox.output.images import read_display

    result = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return read_display(out)


# ------------------------------------------------------------------------------------------------ tests

def test_page_with_the_token_shows_a_fractal_and_without_it_is_refused(browser, serve, workdir):
    s = serve(workdir / "paper" / "fig3d.toml")
    context = browser.new_context(viewport=VIEWPORT)
    page = _open(browser, s, context)
    header = _settled(page)
    assert (header["width"], header["height"]) == (W, H)
    rgb = _picture(page)
    assert rgb.shape == (H, W, 3) and rgb.std() > 10, "the picture is not a blank canvas"
    # the canvas itself shows it (pixels drawn, not just bytes received)
    drawn = page.evaluate("() => { const c = document.getElementById('view').getContext('2d');"
                          f" const d = c.getImageData(0, 0, {W}, {H}).data; let n = 0;"
                          " for (let i = 0; i < d.length; i += 4) n += d[i] + d[i+1] + d[i+2] > 30; return n; }")
    assert drawn > W * H / 10
    assert not page.errors
    bare = s.server.url.split("?")[0]
    other = browser.new_page()
    response = other.goto(bare)
    assert response.status == 403 and "token" in other.content()
    response = other.goto(bare + "?token=" + "0" * 48)
    assert response.status == 403
    # two studios on one machine: each page keeps its own token (cookies are per host, not per port)
    s2 = serve(workdir / "paper" / "fig3a.toml")
    page2 = _open(browser, s2, context)  # the same browser profile: one cookie jar for 127.0.0.1
    _settled(page2)
    response = page.goto(bare)  # the first studio again, by its cookie alone
    assert response.status == 200
    context.close()


def test_wrong_host_and_cross_origin_websocket_are_refused(serve, workdir):
    import asyncio

    import aiohttp

    s = serve(workdir / "paper" / "fig3d.toml")
    url = s.server.url
    req = urllib.request.Request(url, headers={"Host": f"evil.example:{s.server.port}"})
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(req, timeout=10)
    assert err.value.code == 403
    with urllib.request.urlopen(url, timeout=10) as ok:  # the same request with its own Host is served
        assert ok.status == 200
    ws_url = f"ws://127.0.0.1:{s.server.port}/ws?token={s.server.token}"

    async def connect(origin: str) -> int:
        async with aiohttp.ClientSession() as session:
            try:
                async with session.ws_connect(ws_url, headers={"Origin": origin}) as ws:
                    await ws.close()
                    return 101
            except aiohttp.WSServerHandshakeError as e:
                return e.status

    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:  # Playwright's loop runs on this thread: the client on its own
        assert pool.submit(asyncio.run, connect("http://evil.example")).result() == 403
        assert pool.submit(asyncio.run, connect(f"http://127.0.0.1:{s.server.port}")).result() == 101


def test_a_drag_and_a_key_step_move_the_camera_and_a_new_picture_arrives(browser, serve, workdir):
    s = serve(workdir / "paper" / "fig3d.toml")
    page = _open(browser, s)
    _settled(page)
    eye0 = page.evaluate("() => clboxStudio.state.camera.eye")
    frames0 = page.evaluate("() => clboxStudio.frames")
    box = page.locator("#view").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(cx + 4 * k, cy + k)
    page.mouse.up()
    page.wait_for_function("() => clboxStudio.state.sets.some(x => x.startsWith('camera.eye='))")
    _settled(page)
    eye1 = page.evaluate("() => clboxStudio.state.camera.eye")
    assert eye1 != eye0
    assert page.evaluate("() => clboxStudio.frames") > frames0
    stages = page.evaluate("() => clboxStudio.log.map(e => e.stage)")
    assert "coarse" in stages  # pictures while dragging are the coarse ones
    # a key step: forward by half the DE at the eye
    version = page.evaluate("() => clboxStudio.state.version")
    page.locator("#view").focus()
    page.keyboard.press("w")
    page.wait_for_function(f"() => clboxStudio.state.version > {version}")
    _settled(page)
    eye2 = np.array(page.evaluate("() => clboxStudio.state.camera.eye"))
    step = float(np.linalg.norm(eye2 - np.array(eye1)))
    scene = s.studio.session.scene()
    de = float(s.studio.live.submit(lambda: s.studio.renderer.de_points(scene, np.array([eye1]))[0, 0]).result())
    assert step == pytest.approx(0.5 * de, rel=1e-6)
    _shot(page, "studio.png")


def test_a_slider_change_equals_set_and_the_picture_is_clbox_render(browser, serve, workdir, tmp_path):
    s = serve(workdir / "paper" / "fig3d.toml")
    page = _open(browser, s)
    _settled(page)
    _enter(page, "fractal.scale", "2.05")
    page.wait_for_function("() => clboxStudio.state.sets.includes('fractal.scale=2.05')")
    assert "--set 'fractal.scale=2.05'" in page.locator("#set-line").text_content()
    _settled(page)
    out = tmp_path / "cli.png"
    cli = _cli_png(["render", str(workdir / "paper" / "fig3d.toml"), "--set", "fractal.scale=2.05",
                    "--size", VIEW, "-o", str(out), "-q"], out)
    assert np.array_equal(_picture(page), cli)


def test_a_bad_value_and_a_bad_shape_show_their_located_messages(browser, serve, workdir):
    s = serve(workdir / "paper" / "fig3d.toml")
    page = _open(browser, s)
    _settled(page)
    _enter(page, "fractal.iterations", "0")
    err = page.locator('[id="err-fractal.iterations"]')
    err.wait_for()
    page.wait_for_function("() => document.getElementById('err-fractal.iterations').textContent.length > 0")
    assert err.text_content() == "--set fractal.iterations=0: fractal.iterations must be >= 1, got 0"
    shape = page.locator('textarea[name="fractal.shape"]')
    shape.fill("rotate(cueb(2.5), y=10)")
    page.wait_for_function("() => document.getElementById('err-fractal.shape').textContent.includes('cueb')")
    text = page.locator('[id="err-fractal.shape"]').text_content()
    assert text.startswith("fractal.shape:1:8: unknown shape or function 'cueb' (did you mean cube?)")
    assert "rotate(cueb(2.5), y=10)\n         ^~~~" in text  # the caret under the name
    assert "fractal.shape" not in s.studio.session.sets  # the bad shape was never applied
    assert "fractal.iterations" not in s.studio.session.sets
    _shot(page, "studio-errors.png")
    # a good shape is applied as typed
    shape.fill("rotate(cube(2.5), y=10)")
    page.wait_for_function("() => clboxStudio.state.sets.some(x => x.startsWith('fractal.shape='))")
    assert s.studio.session.scene().fractal.shape == "rotate(cube(2.5), y=10)"


def test_two_keys_added_saved_and_the_file_loads_with_its_comments(browser, serve, workdir):
    from clbox.anim.animation import load_animation

    path = workdir / "cube_rotation.toml"
    before = path.read_text()
    s = serve(path)
    page = _open(browser, s)
    _settled(page)
    page.locator("#view").focus()
    page.keyboard.press("ArrowLeft")
    page.wait_for_function("() => clboxStudio.state.sets.some(x => x.startsWith('camera.eye='))")
    page.locator("#add-key").click()
    page.wait_for_function("() => clboxStudio.state.timeline.camera && clboxStudio.state.timeline.camera.frames.length == 1")
    eye0 = page.evaluate("() => clboxStudio.state.camera.eye")
    page.evaluate("() => { const f = document.getElementById('frame'); f.value = 30;"
                  " f.dispatchEvent(new Event('change')); }")
    page.wait_for_function("() => clboxStudio.state.frame === 30")
    page.locator("#view").focus()
    page.keyboard.press("w")
    page.wait_for_function("() => clboxStudio.state.sets.some(x => x.startsWith('camera.eye='))")
    eye30 = page.evaluate("() => clboxStudio.state.camera.eye")
    page.keyboard.press("k")
    page.wait_for_function("() => clboxStudio.state.timeline.camera.frames.length == 2")
    page.locator("#save").click()
    page.wait_for_function("() => clboxStudio.messages.some(m => m.startsWith('saved'))")
    after = path.read_text()
    comments = [line.strip() for line in before.splitlines() if line.strip().startswith("#")]
    assert comments and all(c in after for c in comments)
    assert "# 2x2 samples, each at its own time in the shutter:" in after
    anim = load_animation(path)
    assert anim.values_at(0)["camera.eye"] == tuple(eye0)
    assert anim.values_at(30)["camera.eye"] == tuple(eye30)
    _settled(page)
    _shot(page, "studio-timeline.png")
    # clbox animate --dry-run lists the values the studio shows at a frame between the keys
    _scrub(page, 15)
    shown = page.evaluate("() => clboxStudio.state.camera")
    from click.testing import CliRunner

    from clbox.cli import cli

    res = CliRunner().invoke(cli, ["animate", str(path), "--dry-run", "--json", "--no-estimate", "--frames", "15"])
    assert res.exit_code == 0, res.output
    listed = json.loads([line for line in res.output.splitlines() if line.startswith("{")][0])
    for k in ("eye", "target", "up"):
        assert listed[f"camera.{k}"] == pytest.approx(shown[k], abs=1e-12)


def _scrub(page, frame: int) -> None:
    page.evaluate(f"() => {{ const f = document.getElementById('frame'); f.value = {frame};"
                  " f.dispatchEvent(new Event('change')); }")
    page.wait_for_function(f"() => clboxStudio.state.frame === {frame}")


def _camera_frames(page) -> list[int]:
    return page.evaluate("() => clboxStudio.state.timeline.camera ? clboxStudio.state.timeline.camera.frames : []")


def test_keys_move_by_dragging_delete_and_undo(browser, serve, workdir):
    s = serve(workdir / "cube_rotation.toml")
    page = _open(browser, s)
    _settled(page)
    page.locator("#view").focus()
    page.keyboard.press("ArrowLeft")
    page.locator("#add-key").click()
    _scrub(page, 20)
    page.locator("#view").focus()
    page.keyboard.press("ArrowRight")
    page.keyboard.press("k")
    page.wait_for_function("() => clboxStudio.state.timeline.camera.frames.length == 2")
    lane = page.locator('.track[data-key="camera"] .lane').bounding_box()
    mark = page.locator('.track[data-key="camera"] .mark[data-frame="20"]').bounding_box()
    page.mouse.move(mark["x"] + mark["width"] / 2, mark["y"] + mark["height"] / 2)
    page.mouse.down()
    page.mouse.move(lane["x"] + lane["width"] * 40 / 47, mark["y"] + 2, steps=5)
    page.mouse.up()
    page.wait_for_function("() => clboxStudio.state.timeline.camera.frames.includes(40)")
    assert _camera_frames(page) == [0, 40]
    assert "frame = 40" in s.studio.session.text  # the document, as a save will write it
    page.locator("#delete-key").click()
    page.wait_for_function("() => clboxStudio.state.timeline.camera.frames.length == 1")
    assert _camera_frames(page) == [0]
    page.locator("#view").focus()
    page.keyboard.press("Control+z")
    page.wait_for_function("() => clboxStudio.state.timeline.camera.frames.length == 2")
    assert _camera_frames(page) == [0, 40]
    page.keyboard.press("Control+Shift+z")
    page.wait_for_function("() => clboxStudio.state.timeline.camera.frames.length == 1")


def test_a_scrubbed_frame_is_clbox_animates_frame_bit_for_bit(browser, serve, workdir, tmp_path):
    path = workdir / "cube_rotation.toml"  # 2x2 samples and a 180-degree shutter: motion blur at every frame
    s = serve(path)
    page = _open(browser, s)
    _settled(page)
    page.evaluate("() => { const f = document.getElementById('frame'); f.value = 7;"
                  " f.dispatchEvent(new Event('change')); }")
    page.wait_for_function("() => clboxStudio.state.frame === 7")
    header = _settled(page)
    assert header["frame"] == 7 and header["samples"] == "2x2"
    out = tmp_path / "anim" / "f.%04d.png"
    cli = _cli_png(["animate", str(path), "--frames", "7", "--size", VIEW, "-o", str(out), "--no-video", "-q"],
                   tmp_path / "anim" / "f.0007.png")
    assert np.array_equal(_picture(page), cli)


def test_a_flood_of_camera_updates_keeps_at_most_one_picture_in_flight(browser, serve, workdir):
    s = serve(workdir / "paper" / "fig3d.toml")
    page = _open(browser, s)
    _settled(page)
    page.evaluate("""() => { for (let i = 0; i < 300; i++)
        clboxStudio.send({type: 'nav', op: 'orbit', dx: 1, dy: 0}); }""")
    page.wait_for_function("() => clboxStudio.state.version >= 300", timeout=60_000)
    _settled(page)
    client = s.studio.live.clients[0]
    assert client.max_inflight == 1
    assert page.evaluate("() => clboxStudio.maxInflight") == 1
    assert page.evaluate("() => clboxStudio.frames") < 300  # stale states were never rendered one by one


def test_a_2d_scene_pans_and_zooms_its_view(browser, serve, workdir):
    s = serve(workdir / "paper" / "fig3a.toml")
    page = _open(browser, s)
    _settled(page)
    width0 = s.studio.session.scene().view.width
    box = page.locator("#view").bounding_box()
    page.mouse.move(box["x"] + box["width"] / 4, box["y"] + box["height"] / 2)
    page.mouse.wheel(0, -100)
    page.wait_for_function("() => clboxStudio.state.sets.some(x => x.startsWith('view.width='))")
    assert s.studio.session.scene().view.width == pytest.approx(width0 * 0.85)
    _settled(page)
    _shot(page, "studio-2d.png")


def test_pages_json_messages_that_are_bad_get_errors_not_tracebacks(browser, serve, workdir):
    s = serve(workdir / "paper" / "fig3d.toml")
    page = _open(browser, s)
    _settled(page)
    for bad in ({"type": "nav", "op": "orbit"}, {"type": "frobnicate"}, {"type": "set", "key": "camera.eye",
                                                                             "value": "[1, 2]"},
                {"type": "render", "output": "../../etc/x.png"}, {"type": "view", "width": 10 ** 9, "height": 5}):
        page.evaluate(f"() => clboxStudio.send({json.dumps(bad)})")
    page.wait_for_function("() => clboxStudio.errors.length + document.querySelectorAll('.err:not(:empty)').length >= 4")
    errors = page.evaluate("() => clboxStudio.errors")
    text = "\n".join(errors)
    assert "Traceback" not in text
    assert "unknown message type 'frobnicate'" in text
    assert not (workdir.parent / "etc").exists()


def test_a_message_over_the_size_limit_closes_the_socket(serve, workdir):
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    import aiohttp

    from clbox.studio.server import MAX_MESSAGE

    s = serve(workdir / "paper" / "fig3d.toml")
    port = s.server.port

    async def send(size: int):
        async with aiohttp.ClientSession(cookies={f"clbox_studio_token_{port}": s.server.token}) as session:
            async with session.ws_connect(f"ws://127.0.0.1:{port}/ws", headers={"Origin": f"http://127.0.0.1:{port}"},
                                          max_msg_size=0) as ws:
                text = json.dumps({"type": "check_shape", "key": "fractal.shape", "text": "cube(2)" + " " * size})
                await ws.send_str(text)
                while True:
                    m = await ws.receive(timeout=30)
                    if m.type == aiohttp.WSMsgType.TEXT and json.loads(m.data).get("type") == "shape_check":
                        return "answered"
                    if m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.CLOSING):
                        return f"closed {ws.close_code}"

    with ThreadPoolExecutor(1) as pool:
        assert pool.submit(asyncio.run, send(1000)).result() == "answered"
        assert pool.submit(asyncio.run, send(MAX_MESSAGE + 10)).result() == "closed 1009"  # message too big


def test_play_previews_the_frames_at_the_coarse_size(browser, serve, workdir):
    s = serve(workdir / "cube_rotation.toml")
    page = _open(browser, s)
    _settled(page)
    page.locator("#play").click()
    page.wait_for_function("() => clboxStudio.state.frame >= 5", timeout=60_000)
    page.locator("#play").click()
    stages = page.evaluate("() => clboxStudio.log.slice(-5).map(e => e.stage)")
    assert "coarse" in stages
    frame = page.evaluate("() => clboxStudio.state.frame")
    _settled(page)  # stopped: the frame settles to its final picture
    assert page.evaluate("() => clboxStudio.header.frame") == page.evaluate("() => clboxStudio.state.frame") >= frame


def test_a_4d_slice_control_moves_the_slice_and_the_picture_is_clbox_render(browser, serve, workdir, tmp_path):
    s = serve(workdir / "paper" / "fig5a.toml")
    page = _open(browser, s)
    _settled(page)
    assert page.locator('input[name="slice.w"]').count() == 1  # 4D: the slice's controls are there
    _enter(page, "slice.w", "0.35")
    page.wait_for_function("() => clboxStudio.state.sets.includes('slice.w=0.35')")
    _settled(page)
    out = tmp_path / "cli.png"
    cli = _cli_png(["render", str(workdir / "paper" / "fig5a.toml"), "--set", "slice.w=0.35", "--size", VIEW, "-o",
                    str(out), "-q"], out)
    assert np.array_equal(_picture(page), cli)
