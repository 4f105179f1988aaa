"""The studio: one opened file, its live view and the page's requests, independent of the web server.

``Studio.handle(message)`` takes one JSON message from a page and returns the replies; the server
(``clbox.studio.server``) only moves them over the WebSocket. Everything a message changes goes through
the session (``--set`` strings checked by the scene loader, document edits through tomlkit); everything
that runs on the OpenCL device runs on the live view's thread.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..engine import program as prog_mod
from ..engine.render import Renderer
from ..errors import ClboxError, DslError, SceneError, SourceError
from ..scene.model import Scene
from ..scene.overrides import ONE_SAMPLE
from . import document
from . import navigate as nav
from .controls import controls, toml_value
from .live import TILE, Client, LiveView
from .security import inside
from .session import StudioSession, set_key

KEY_TURN_DEGREES = 15.0  # Mandelbulber2's rotation step
KEY_STEP_FRACTION = 0.5  # of the DE at the eye: Mandelbulber2's relative step
PATH_SAMPLES = 64  # camera-path points drawn over the view


def live_size(scene: Scene, width: int, height: int) -> tuple[int, int]:
    """The largest size inside the view's that the scene's shape rules allow: an equirect eye is 2:1 (a
    mono frame 2:1, over-under 1:1, side-by-side 4:1), packed stereo halves whole pixels. The page shows
    the picture letterboxed in its view."""
    cam = scene.camera
    if scene.fractal.dim == 2:
        return width, height
    packed = cam.stereo if cam.stereo in ("over-under", "side-by-side") else None
    if cam.projection == "equirect":
        aspect = {"over-under": 1, "side-by-side": 4}.get(packed or "", 2)
        height = max(2, min(height, width // aspect))
        if packed == "over-under":
            height -= height % 2
        width = aspect * height
    elif packed == "over-under":
        height = max(2, height - height % 2)
    elif packed == "side-by-side":
        width = max(2, width - width % 2)
    return width, height


def _error(err: Exception, key: str | None = None) -> dict[str, Any]:
    """A ClboxError as the page shows it: the CLI's message, and where (line, column) when it has one."""
    out: dict[str, Any] = {"type": "error", "message": str(err)}
    if key:
        out["key"] = key
    if isinstance(err, SourceError) and err.span is not None:
        out.update(line=err.span.line, col=err.span.col, end_col=err.span.end_col, reason=err.message)
    return out


class Studio:
    def __init__(self, path: str | Path, *, settings=None, job_executor: Callable[[], Any] | None = None):
        self.session = StudioSession.open(path)
        self.folder = self.session.path.parent
        self.renderer = Renderer(settings=settings, tile_size=TILE)
        self.renderer.auto_camera = False  # "auto"'s step: measured once per fractal, not at every move
        self.settings = settings
        self.lock = threading.RLock()
        self.live = LiveView(self, self.renderer)
        self.speed = 1.0
        self.pivot: tuple[float, float, float] | None = None
        self.job_executor = job_executor
        self.job: dict[str, Any] = {}

    @property
    def version(self) -> int:
        return self.session.version

    # -- what the live view renders --------------------------------------------------------------------
    def scene_for(self, stage: str, width: int, height: int) -> tuple[Scene, tuple | None, bool]:
        """(scene, time strata, skip) of a live picture: ``final`` is the file's frame as the CLI renders
        it at the view's size; ``coarse``/``full`` one sample of the same values (skip: final is that)."""
        with self.lock:
            s = self.session
            width, height = live_size(s.scene(), int(width), int(height))
            size = {"render.width": width, "render.height": height}
            if stage == "final":
                if s.kind == "animation":
                    scene, times = s.frame_scenes(size)
                    return scene, times, False
                return s.scene(extra=size), None, False
            base = s.scene()
            r = base.render
            one = r.noise == 0 and r.aa == 1 and not r.denoise
            if stage == "full" and one and s.kind == "scene":
                return base, None, True  # final renders exactly this: skip to it
            preview = {**size, **ONE_SAMPLE, "shading.bloom": base.shading.bloom}  # bloom is part of the look: kept
            if base.fractal.dim == 2:
                preview = {**size, "render.aa": 1}
            return s.scene(extra=preview), None, False

    def structure_key(self, scene: Scene):
        return prog_mod.structure_of(scene, config=self.renderer.config(scene.render.precision, scene))

    def program_ready(self, scene: Scene) -> bool:
        """Whether the scene's program builds at once (in memory, or from the program cache)."""
        ep = prog_mod.build_source(scene, config=self.renderer.config(scene.render.precision, scene))
        return self.renderer.runtime.ready(ep.source, ep.options)

    @staticmethod
    def describe_structure(scene: Scene) -> str:
        return f"{scene.fractal.shape} / {scene.fractal.min_shape}"

    # -- the state the page shows ----------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        with self.lock:
            s = self.session
            scene = s.scene()
            out: dict[str, Any] = {
                "type": "state", "file": s.path.name, "kind": s.kind, "dim": scene.fractal.dim,
                "controls": controls(scene), "sets": s.set_strings(), "dirty": s.dirty, "frame": s.frame,
                "undo": bool(s._undo), "redo": bool(s._redo), "speed": self.speed, "version": s.version,
                "pivot": self.pivot, "render": {"width": scene.render.width, "height": scene.render.height}}
            if scene.fractal.dim >= 3:
                out["camera"] = {"eye": scene.camera.eye, "target": scene.camera.target, "up": scene.camera.up}
            if s.kind == "animation":
                anim = s.animation()
                from ..anim.interpolate import INTERPOLATION_NAMES

                out["timeline"] = {**document.timeline(s.text), "frames": anim.frames, "fps": anim.fps,
                                   "animated": sorted(s.animated_keys()),
                                   "interpolations": [n for n in INTERPOLATION_NAMES if n != "cubic-bezier"]}
                out["path"] = self._camera_path(scene)
            return out

    def _camera_path(self, scene: Scene) -> list[list[float]] | None:
        """The animation's eye positions, projected into the current view (NDC x, y; None behind the eye)."""
        anim = self.session.animation()
        if scene.fractal.dim < 3 or anim.camera is None and not any(t.key == "camera.eye" for t in anim.tracks):
            return None
        from ..engine.camera_space import world_to_ndc

        try:
            m = world_to_ndc(scene)
        except Exception:  # a projection without one matrix (fisheye, packed stereo): no overlay
            return None
        n = anim.frames
        frames = np.linspace(0, n - 1, min(n, PATH_SAMPLES))
        pts: list[Any] = []
        for f in frames:
            eye = np.asarray(anim.values_at(float(f)).get("camera.eye", scene.camera.eye), dtype=np.float64)
            p = m @ np.append(eye, 1.0)
            pts.append([float(p[0] / p[3]), float(p[1] / p[3])] if p[3] > 1e-9 else None)
        return pts

    # -- messages ------------------------------------------------------------------------------------------
    def handle(self, msg: dict[str, Any], client: Client) -> list[dict[str, Any]]:
        """The replies to one page message. Bad input is a located error reply, never an exception."""
        kind = msg.get("type")
        handler = getattr(self, f"_on_{kind}", None) if isinstance(kind, str) and kind.isidentifier() else None
        if handler is None:
            return [{"type": "error", "message": f"unknown message type {kind!r}"}]
        try:
            return handler(msg, client) or []
        except ClboxError as err:
            return [_error(err, msg.get("key") if isinstance(msg.get("key"), str) else None)]
        except (KeyError, TypeError, ValueError) as err:
            return [{"type": "error", "message": f"bad {kind} message: {err}"}]

    def _changed(self, client: Client, input_event: bool = True) -> list[dict[str, Any]]:
        self.live.poke(client, input_event=input_event)
        return [self.state()]

    def _moved(self, client: Client, keys: tuple[str, ...]) -> list[dict[str, Any]]:
        """After a navigation step: only what it changed (the page gets one at every mouse move; the
        whole state with every control is for changes that may add or remove controls)."""
        self.live.poke(client, input_event=True)
        with self.lock:
            s = self.session
            scene = s.scene()
            values = {}
            for key in keys:  # read off the scene: the whole control list is for the full state
                section, name = key.split(".")
                v = getattr(getattr(scene, section), name)
                values[key] = list(v) if isinstance(v, tuple) else v
            out: dict[str, Any] = {"type": "values", "values": values, "sets": s.set_strings(), "dirty": s.dirty,
                                   "undo": bool(s._undo), "redo": bool(s._redo), "version": s.version}
            if scene.fractal.dim >= 3:
                out["camera"] = {"eye": scene.camera.eye, "target": scene.camera.target, "up": scene.camera.up}
            if s.kind == "animation":
                out["path"] = self._camera_path(scene)
        return [out]

    def _on_hello(self, msg, client):
        self._on_view(msg, client)
        self.live.poke(client, input_event=True)  # the first picture is a coarse one, at once
        return [self.state()]

    def _on_view(self, msg, client):
        w, h = int(msg.get("width", client.width)), int(msg.get("height", client.height))
        if not (16 <= w <= 8192 and 16 <= h <= 8192):
            raise SceneError(f"view size must be 16-8192 pixels a side, got {w}x{h}")
        client.width, client.height = w, h
        client.shown = (-1, -1)
        client.paused = False
        self.live.poke(client, input_event=False)
        return []

    def _on_ack(self, msg, client):
        self.live.ack(client)
        return []

    def _on_set(self, msg, client):
        key, value = str(msg["key"]), msg["value"]
        text = value if isinstance(value, str) else toml_value(value)  # a string is the --set's TOML text
        with self.lock:
            self.session.apply_sets({key: text}, group=f"set:{key}")
        reply = self._changed(client)
        reply.insert(0, {"type": "applied", "key": key, "set": f"{set_key(key)}={text}"})
        return reply

    def _on_unset(self, msg, client):
        with self.lock:
            self.session.drop_set(str(msg["key"]))
        return self._changed(client)

    def _on_check_shape(self, msg, client):
        """A shape as it is typed: the DSL's located error at once, no compile, nothing applied."""
        from ..dsl import compile_shape
        from ..span import Source

        key, text = str(msg["key"]), str(msg["text"])
        with self.lock:
            dim = self.session.scene().fractal.dim
        try:
            compile_shape(Source(text, key), dim)  # named as the key, as --set names it
        except DslError as err:
            return [{**_error(err, key), "type": "shape_check", "ok": False}]
        return [{"type": "shape_check", "key": key, "ok": True}]

    # navigation -----------------------------------------------------------------------------------------
    def _view_scene(self, client: Client) -> Scene:
        return self.session.scene(extra={"render.width": client.width, "render.height": client.height})

    def _move(self, cam: nav.Camera3, client: Client):
        sets = cam.as_sets()
        with self.lock:
            self.session.apply_sets({k: toml_value(v) for k, v in sets.items()}, group="nav")
        return self._moved(client, tuple(sets))

    def _de_at(self, scene: Scene, point) -> float:
        de = self.live.submit(lambda: float(self.renderer.de_points(scene, np.asarray([point]))[0, 0])).result()
        return de

    def _on_nav(self, msg, client):
        op = msg["op"]
        with self.lock:
            scene = self._view_scene(client)
        if scene.fractal.dim == 2:
            return self._nav_2d(op, msg, scene, client)
        cam = nav.Camera3.from_scene(scene)
        w, h = client.width, client.height
        if op == "orbit":
            pivot = self.pivot or scene.camera.target
            cam = nav.orbit(cam, pivot, float(msg["dx"]), float(msg["dy"]), w, h)
        elif op == "look":
            cam = nav.look(cam, float(msg["dx"]), float(msg["dy"]), w, h)
        elif op == "turn":
            yaw, pitch = float(msg.get("yaw", 0)), float(msg.get("pitch", 0))
            cam = nav.turn(cam, yaw * KEY_TURN_DEGREES, pitch * KEY_TURN_DEGREES)
        elif op == "roll":
            cam = nav.roll(cam, float(msg["amount"]) * KEY_TURN_DEGREES)
        elif op in ("fly", "dolly"):
            step = nav.step_length(self._de_at(scene, cam.eye), KEY_STEP_FRACTION, self.speed)
            if op == "fly":
                r, u, f = (float(x) for x in msg["move"])
                cam = nav.fly(cam, r, u, f, step)
            else:
                ray = nav.pixel_ray(scene, float(msg["x"]) * w, float(msg["y"]) * h)
                cam = nav.dolly(cam, ray, step * float(msg["amount"]))
        else:
            raise SceneError(f"unknown navigation {op!r}")
        return self._move(cam, client)

    def _nav_2d(self, op, msg, scene: Scene, client: Client):
        v, w, h = scene.view, client.width, client.height
        if op in ("orbit", "pan"):
            center, width = nav.pan_2d(v.center, v.width, float(msg["dx"]), float(msg["dy"]), w, h), v.width
        elif op in ("dolly", "zoom"):
            factor = 0.85 ** float(msg["amount"])
            center, width = nav.zoom_2d(v.center, v.width, float(msg["x"]) * w, float(msg["y"]) * h, factor, w, h)
        else:
            return []  # keys that fly a 3D camera do nothing to a plane
        with self.lock:
            self.session.apply_sets({"view.center": toml_value(tuple(center)), "view.width": toml_value(width)},
                                    group="nav")
        return self._moved(client, ("view.center", "view.width"))

    def _on_speed(self, msg, client):
        speed = float(msg["speed"])
        if not (math.isfinite(speed) and 1e-4 <= speed <= 1e4):
            raise SceneError(f"speed must be between 0.0001 and 10000, got {msg['speed']!r}")
        self.speed = speed
        return [self.state()]

    def _on_pick(self, msg, client):
        """The surface point under the cursor from the P and Z passes (one pixel rendered at the view's
        size), with its DE; ``action``: orbit (the drag pivot), target, focus, or info."""
        with self.lock:
            scene = self._view_scene(client)
        if scene.fractal.dim == 2:
            p = nav.plane_point(scene.view.center, scene.view.width, float(msg["x"]) * client.width,
                                float(msg["y"]) * client.height, client.width, client.height)
            return [{"type": "picked", "point": list(p), "hit": True}]
        px = min(client.width - 1, max(0, int(float(msg["x"]) * client.width)))
        py = min(client.height - 1, max(0, int(float(msg["y"]) * client.height)))
        one = scene.replace(**ONE_SAMPLE)

        def pick():
            f = self.renderer.render(one, passes=("P", "Z"), region=(px, py, 1, 1))
            point = f.passes["P"][0, 0].astype(np.float64)
            z = float(f.passes["Z"][0, 0])
            hit = bool(np.isfinite(z) and z < one.render.max_distance and np.isfinite(point).all())
            de = float(self.renderer.de_points(one, point[None, :])[0, 0]) if hit else float("nan")
            return point, z, hit, de

        point, z, hit, de = self.live.submit(pick).result()
        reply: dict[str, Any] = {"type": "picked", "point": [float(x) for x in point] if hit else None,
                                 "depth": z if hit else None, "de": de if hit else None, "hit": hit,
                                 "action": msg.get("action", "info")}
        if not hit:
            return [reply]
        action = msg.get("action", "info")
        p = tuple(float(x) for x in point)
        if action == "orbit":
            self.pivot = p
        elif action == "target":
            self.pivot = p
            with self.lock:
                self.session.apply_sets({"camera.target": toml_value(p)}, group="")
            return [reply, *self._changed(client)]
        elif action == "focus":
            with self.lock:
                self.session.apply_sets({"camera.focus_point": toml_value(p), "camera.focus_distance": "0.0"},
                                        group="")
            return [reply, *self._changed(client)]
        return [reply]

    # undo, frames, keys, files ------------------------------------------------------------------------
    def _on_undo(self, msg, client):
        with self.lock:
            self.session.undo()
        return self._changed(client)

    def _on_redo(self, msg, client):
        with self.lock:
            self.session.redo()
        return self._changed(client)

    def _on_frame(self, msg, client):
        with self.lock:
            self.session.goto(int(msg["frame"]))
        client.paused = False
        return self._changed(client, input_event=bool(msg.get("preview")))

    def _camera_values(self) -> dict[str, tuple[float, ...]] | None:
        scene = self.session.scene()
        if scene.fractal.dim < 3:
            return None
        c = scene.camera
        return {"camera.eye": c.eye, "camera.target": c.target, "camera.up": c.up}

    def _on_add_key(self, msg, client):
        with self.lock:
            keyed = self.session.add_key(self._camera_values())
        return [{"type": "info", "message": f"keyed {', '.join(keyed)} at frame {self.session.frame}"},
                *self._changed(client, False)]

    def _on_key(self, msg, client):
        """Timeline edits of one key: delete, move, or a track's interpolation."""
        op, key = msg["op"], str(msg["key"])
        with self.lock:
            text = self.session.text
            frame = int(msg.get("frame", 0))
            if op == "delete":
                text = (document.delete_camera_key(text, frame) if key == "camera"
                        else document.delete_track_key(text, key, frame))
            elif op == "move":
                to = int(msg["to"])
                text = (document.move_camera_key(text, frame, to) if key == "camera"
                        else document.move_track_key(text, key, frame, to))
            elif op == "interpolation":
                text = document.set_track_interpolation(text, key, str(msg["interpolation"]))
            else:
                raise SceneError(f"unknown key edit {op!r}")
            self.session.edit_document(text)
        return self._changed(client, False)

    def _on_make_animation(self, msg, client):
        with self.lock:
            target = self.session.make_animation(int(msg.get("frames", 48)), float(msg.get("fps", 24)))
        return [{"type": "info", "message": f"this scene is now the animation {target.name} (saved with Save)"},
                *self._changed(client, False)]

    def _on_save(self, msg, client):
        with self.lock:
            path, left = self.session.save()
        note = f"saved {path.name}"
        if left:
            note += f"; not saved (animated keys: add a key to keep them): {', '.join(left)}"
        return [{"type": "saved", "file": path.name, "message": note}, self.state()]

    # jobs --------------------------------------------------------------------------------------------------
    def _on_render(self, msg, client):
        """Render the frame or the animation with the existing jobs (lock, manifest, resume), into
        ``renders/`` beside the opened file; on the farm when the studio was given one."""
        what = msg.get("what", "frame")
        with self.lock:
            if self.session.dirty:
                raise SceneError("save first: the jobs render the file as it is saved")
            s = self.session
            name = str(msg.get("output") or "")
            if s.kind == "scene":
                out = inside(self.folder, name or f"renders/{s.path.stem}.png")
                job = ("still", s.path, out, None)
            else:
                anim = s.animation()
                pattern = name or f"renders/{anim.name}/frame.%04d.png"
                from ..anim.frames import frame_path

                inside(self.folder, str(frame_path(pattern, 0)))  # the frames' folder, as the job names it
                frames = [s.frame] if what == "frame" else None
                job = ("animation", s.path, self.folder / pattern, frames)
        if self.job.get("running"):
            raise SceneError("a render job is running already")
        self.job = {"running": True, "what": job[0] if what != "frame" or job[0] == "still" else "frame", "done": 0,
                    "total": 0}
        threading.Thread(target=self._run_job, args=(job,), name="clbox-studio-job", daemon=True).start()
        return [{"type": "job", **self.job}]

    def _on_stop_render(self, msg, client):
        if not self.job.get("running"):
            return [{"type": "info", "message": "no render job is running"}]
        self.job["stop"] = True
        return [{"type": "info", "message": "stopping after the frame being rendered (run it again to resume)"}]

    def _job_status(self, **fields) -> None:
        self.job.update(fields)
        if self.live.status is not None:
            self.live.status({"type": "job", **{k: v for k, v in self.job.items() if k != "stop"}})

    def _run_job(self, job) -> None:
        """A still, or an animation frame by frame: each frame one resumable ``clbox animate`` run (the
        lock, the manifest) on the render thread, so the live view goes on between frames and the page
        sees each frame done; on the farm (``job_executor``), one run of them all. Then the video, as
        ``clbox animate`` encodes it for a whole animation."""
        from .. import api

        kind, path, out, frames = job
        t0 = time.perf_counter()
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            if kind == "still":  # the job `clbox render` runs: the output's lock, an atomic write
                from ..jobs.still import render_still

                executor = self.job_executor() if self.job_executor is not None else None
                still = partial(render_still, path, out, settings=self.settings, progress=False,
                                command="clbox studio", executor=executor,
                                renderer=None if executor is not None else self.renderer)
                if executor is not None:
                    still()
                else:
                    self.live.submit(still).result()
                self.job.update(running=False, done=1, total=1, output=str(out))
                return
            anim = api.load_animation(path)
            todo = frames if frames is not None else list(range(anim.frames))
            self._job_status(total=len(todo), output=str(out))
            executor = self.job_executor() if self.job_executor is not None else None
            if executor is not None:
                api.animate(anim, str(out), frames=todo, settings=self.settings, executor=executor)
                self._job_status(done=len(todo))
            else:
                for k, i in enumerate(todo):
                    if self.job.get("stop"):
                        self.job.update(running=False, stopped=True)
                        return
                    self.live.submit(partial(api.animate, anim, str(out), frames=[i], settings=self.settings)).result()
                    self._job_status(done=k + 1)
            if frames is None:  # the whole animation: its video beside the frames
                from ..anim.frames import frame_path
                from ..output import encode_video

                video = out.parent / f"{out.parent.name}.mp4"
                encode_video([frame_path(str(out), i) for i in todo], video, fps=anim.fps)
                self.job["video"] = str(video)
            self.job["running"] = False
        except ClboxError as err:
            self.job.update(running=False, error=str(err))
        finally:
            self.job["running"] = False
            self._job_status(seconds=round(time.perf_counter() - t0, 2))
