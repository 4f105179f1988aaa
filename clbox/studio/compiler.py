"""Building a new structure's program in another process, so that the studio's own stays responsive.

pyopencl holds Python's lock while PoCL compiles (seconds, cold), so a build on a thread of the studio
stops everything else the studio does, the sketch of the new shape included. Here a child process
renders the scene once at a tiny size: that builds the program (written to clbox's program cache,
``clbox.runtime.program_cache``) and launches its kernel (PoCL keeps the launch's compiled work-group
function in its own cache). The studio then builds the same program from the cache in milliseconds.
Where nothing is cached (no cache folder, not PoCL) the studio's own build simply takes the time.

    python -m clbox.studio.compiler < {"scene": TOML, "device": ..., "kernel": ..., "lanes": ...}
"""
from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

TINY = (8, 8)


def start(scene, settings, tile: tuple[int, int]) -> subprocess.Popen | None:
    """A child process building ``scene``'s program (None where one cannot be started)."""
    from ..scene.loader import dump_scene_toml

    job = {"scene": dump_scene_toml(scene), "device": getattr(settings, "device", None),
           "kernel": getattr(settings, "kernel", None), "lanes": getattr(settings, "lanes", None),
           "tile": list(tile)}
    try:
        proc = subprocess.Popen([sys.executable, "-m", "clbox.studio.compiler"], stdin=subprocess.PIPE,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None
    try:
        assert proc.stdin is not None
        proc.stdin.write(json.dumps(job).encode())
        proc.stdin.close()
    except OSError:  # it died at once: the studio builds in-process
        proc.kill()
        return None
    return proc


def _main() -> int:
    from ..config import Settings
    from ..engine.render import Renderer
    from ..errors import ClboxError
    from ..scene.loader import scene_from_text
    from ..scene.overrides import ONE_SAMPLE

    job: dict[str, Any] = json.loads(sys.stdin.read())
    try:
        settings = Settings(device=job["device"], kernel=job["kernel"], lanes=job["lanes"])
        scene = scene_from_text(job["scene"], "<studio build>")
        renderer = Renderer(settings=settings, tile_size=tuple(job["tile"]))
        w, h = scene.render.width, scene.render.height
        region = (w // 2, h // 2, min(TINY[0], w - w // 2), min(TINY[1], h - h // 2))
        renderer.render(scene.replace(**ONE_SAMPLE), passes=("RGBA",), region=region)
    except ClboxError as err:  # the studio's own build reports it, located
        print(err, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main())
