#!/usr/bin/env python3
"""Studio latency benchmark: what a user of `clbox studio` waits for, timed inside a real browser.

    python scripts/studio_latency.py                    # fig3d, 960x540 view, medians of 7 rounds
    python scripts/studio_latency.py --repeats 5 --scene animations/paper/fig5a.toml
    python scripts/studio_latency.py --quick --no-write # a smoke run (2 rounds, 2 s drags)

A studio is started in this process on --scene (served on 127.0.0.1 only, its own threads) and its page
opened in Debian's headless Chromium through Playwright (never a downloaded browser; the launch flags of
tests/test_studio_browser.py) with a --view WxH view. Every time below is measured inside the page with
performance.now(): an input's time is taken just before the page's own event handler runs, a picture's
time is the one studio.js stamps in ``clboxStudio.log`` once the picture is decoded and drawn onto the
canvas (a hook on that log also keeps each picture's header fields: compiled, render_ms, encode_ms).
Each measure has one untimed warm-up round (kept in the JSON) and then --repeats rounds; each round
starts from a settled view (the final picture of the latest state shown) and waits for it again.

1. slider: a new value in the ``fractal.scale`` field (its ``change`` event, as a slider release or an
   Enter sends) -> the first picture of the version that change produced (a coarse one, JPEG).
2. dragging: ``{type: 'nav', op: 'orbit', dx: +-4, dy: 0}`` sent at 60 Hz from the page (setInterval,
   as the page's mouse handler would) for --drag-seconds; pictures/s = pictures drawn between the first
   and the last message / that time. The direction alternates each round so the view stays near the file's.
3. settled: when the drag stops, t(final picture drawn) - t(last message sent). Its overhead is that
   minus live.SETTLE_SECONDS (the quiet time before refining, 0.12 s) minus the kernel times
   (header kernel_ms: launches with upload and read-back) of the full and final pictures of that version
   (no full one where the scene samples once: fig3d). What remains: the message's trip, the coarse render
   still running when input stopped, scene building, host-side render work, PNG encode, transfer, decode
   and drawing. The same after each slider change is reported as "3b".
4. shape error: ``rotate(cueb(2.5), y=N)`` (N new each round) put in the ``fractal.shape`` textarea (its
   ``input`` event) -> the located error text in ``#err-fractal.shape`` (a MutationObserver stamps it).
   This includes the page's 60 ms typing debounce.
5. new structure: a shape of a structure not built before in this process (a union of two primitives,
   a different pair each round; numbers alone do not change the structure) typed into the textarea ->
   the first picture of the version it produced (debounce, shape check, set, program build, render).
   The caches start empty: before clbox or pyopencl is imported, XDG_CACHE_HOME (clbox's program and DSL
   caches) and POCL_CACHE_DIR (PoCL's kernel cache) point at fresh temporary folders (--keep-caches
   uses the user's own). The first picture of a new structure is the studio's NumPy sketch (stage
   "sketch", clbox/studio/sketch.py) while a child process compiles; a structure that was not new shows a
   compiled picture first (no sketch), which the script warns about. The first picture from the compiled
   program (its header says compiled: true) is reported beside it.

The table gives medians with min and max beside the issue's targets; the JSON (--out, by default
docs/performance/studio-latency-YYYY-MM-DD.json, a letter added if taken) keeps the machine (CPU, cores,
load average before each measure), the OpenCL device, the Chromium version and every raw sample.
The script stops by itself: every wait in the page has a --timeout, every loop a fixed count.
"""
from __future__ import annotations

import argparse
import datetime
import itertools
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # clbox itself is imported only in main(), after the caches are chosen

SCENE = REPO / "animations" / "paper" / "fig3d.toml"
CHROMIUM = os.environ.get("CLBOX_CHROMIUM", "/usr/bin/chromium")
# As root, in a closed network: no sandbox, no GPU, no background connections (as tests/test_studio_browser.py)
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]
HOST = "127.0.0.1"
DRAG_HZ = 60
DRAG_DX = 4
# name -> (label, unit, direction, target): the targets
TARGETS: dict[str, tuple[str, str, str, float]] = {
    "slider_ms": ("1  slider -> first new picture", "ms", "<=", 150),
    "drag_pictures_per_s": ("2  pictures/s while dragging", "1/s", ">=", 15),
    "settled_overhead_ms": ("3  settled overhead after a drag", "ms", "<=", 100),
    "shape_error_ms": ("4  shape typed -> located error", "ms", "<=", 300),
    "new_structure_ms": ("5  new structure -> first picture", "ms", "<=", 1000),
}
# Star shapes of about the scene's own size (fig3d: cube(2.528), min sphere(1.502)): a round's structure
# is rotate(A, y=20) | B for a pair (A, B) not used before
PRIMITIVES = ("sphere(2.5)", "cube(2.4)", "octahedron(1.5)", "dodecahedron(2.3)", "icosahedron(2.3)",
              "tetrahedron(1.6)", "ellipsoid(2.3, 2.6, 2.4)", "box(2.3, 2.5, 2.7)", "cross(3.2)", "pnorm(2.5, 4)",
              "supershape3(2.5, 4, 5, 5, 5, 4, 5, 5, 5)")

# -- the page's side ---------------------------------------------------------------------------------------
HOOK = """() => {
  const S = window.clboxStudio;
  if (S.__latency) return;
  S.__latency = true;
  const push = Array.prototype.push;
  // studio.js sets S.header just before it logs a picture: keep the header's other fields in the entry
  S.log.push = function (...items) {
    const h = S.header || {};
    for (const e of items) { e.compiled = !!h.compiled; e.render_ms = h.render_ms; e.encode_ms = h.encode_ms;
                             e.samples = h.samples; }
    return push.apply(this, items);
  };
  window.__lat = {
    until(pred, ms) {  // resolves with pred()'s first truthy value, or null after ms
      return new Promise((resolve) => {
        const end = performance.now() + ms;
        const tick = () => {
          let v = null;
          try { v = pred(); } catch (e) { v = null; }
          if (v) resolve(v); else if (performance.now() > end) resolve(null); else setTimeout(tick, 4);
        };
        tick();
      });
    },
    // the final picture of the latest state, drawn at or after t
    settledAfter(t) {
      const S = window.clboxStudio;
      if (!(S.state && S.header && S.header.stage === 'final' && S.header.version === S.state.version)) return null;
      return S.log.find((e) => e.t >= t && e.stage === 'final' && e.version === S.state.version) || null;
    },
    since(t, v0) { return window.clboxStudio.log.filter((e) => e.t >= t && e.version > v0); },
  };
}"""

SETTLED = """async ({timeout}) => {
  const e = await window.__lat.until(() => window.__lat.settledAfter(0), timeout);
  return e ? {version: e.version, kernel_ms: e.kernel_ms, width: e.width, height: e.height} : null;
}"""

SLIDER = """async ({key, value, timeout}) => {
  const S = window.clboxStudio, L = window.__lat;
  const v0 = S.state.version;
  const el = document.querySelector(`input[name="${key}"]`);
  if (!el) return {error: `no input named ${key} in the page`};
  const t0 = performance.now();
  el.value = String(value);
  el.dispatchEvent(new Event('change'));
  const first = await L.until(() => S.log.find((e) => e.t >= t0 && e.version > v0), timeout);
  if (!first) return {error: `no picture of the changed ${key} within ${timeout} ms`, errors: S.errors.slice(-3)};
  const final = await L.until(() => S.state.version > v0 && L.settledAfter(t0), timeout);
  if (!final) return {error: `no settled picture after the ${key} change within ${timeout} ms`};
  return {t0, v0, first, final, pictures: L.since(t0, v0)};
}"""

DRAG = """async ({seconds, dx, hz, timeout}) => {
  const S = window.clboxStudio, L = window.__lat;
  const v0 = S.state.version, n0 = S.errors.length;
  let sent = 0, tLast = 0;
  const t0 = performance.now();
  await new Promise((resolve) => {
    const id = setInterval(() => {
      S.send({type: 'nav', op: 'orbit', dx, dy: 0}); sent++; tLast = performance.now();
      if (tLast - t0 >= seconds * 1000) { clearInterval(id); resolve(); }
    }, 1000 / hz);
  });
  const final = await L.until(() => S.state.version >= v0 + sent && L.settledAfter(tLast), timeout);
  if (!final) return {error: `no settled picture within ${timeout} ms after the drag (${sent} messages, version `
                             + `${S.state.version} of ${v0 + sent})`, errors: S.errors.slice(n0)};
  return {t0, tLast, v0, sent, final, pictures: S.log.filter((e) => e.t >= t0 && e.t <= final.t),
          errors: S.errors.slice(n0)};
}"""

SHAPE_ERROR = """async ({key, text, needle, timeout}) => {
  const S = window.clboxStudio, L = window.__lat;
  const err = document.getElementById('err-' + key), ta = document.querySelector(`textarea[name="${key}"]`);
  if (!err || !ta) return {error: `no shape field ${key} in the page`};
  let shown = null;
  const obs = new MutationObserver(() => {
    if (shown === null && err.textContent.includes(needle)) shown = performance.now();
  });
  obs.observe(err, {childList: true, characterData: true, subtree: true});
  const n0 = S.shapeChecks.length;
  ta.focus();
  const t0 = performance.now();
  ta.value = text;
  ta.dispatchEvent(new Event('input', {bubbles: true}));
  const got = await L.until(() => shown, timeout);
  obs.disconnect();
  if (!got) return {error: `no error containing ${needle} shown within ${timeout} ms`, text: err.textContent};
  const reply = S.shapeChecks.slice(n0).find((m) => !m.ok) || null;
  return {t0, shown, text: err.textContent, reply};
}"""

NEW_SHAPE = """async ({key, text, timeout}) => {
  const S = window.clboxStudio, L = window.__lat;
  const ta = document.querySelector(`textarea[name="${key}"]`);
  if (!ta) return {error: `no shape field ${key} in the page`};
  const v0 = S.state.version, n0 = S.shapeChecks.length, e0 = S.errors.length;
  ta.focus();
  const t0 = performance.now();
  ta.value = text;
  ta.dispatchEvent(new Event('input', {bubbles: true}));
  const first = await L.until(() => S.log.find((e) => e.t >= t0 && e.version > v0)
                                    || S.shapeChecks.slice(n0).find((m) => !m.ok), timeout);
  if (!first || first.type === 'shape_check') return {error: `no picture of the new shape within ${timeout} ms`,
                                                      check: first, errors: S.errors.slice(e0)};
  const final = await L.until(() => L.settledAfter(t0), timeout);
  if (!final) return {error: `no settled picture of the new shape within ${timeout} ms`};
  ta.blur();
  return {t0, v0, first, final, pictures: L.since(t0, v0), checks: S.shapeChecks.slice(n0)};
}"""


# -- helpers -----------------------------------------------------------------------------------------------
def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_busy_seconds() -> float | None:
    """CPU-seconds all cores have been busy since boot (/proc/stat: everything but idle and iowait)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return None
    ticks = [int(x) for x in fields[:8]]
    return (sum(ticks) - ticks[3] - ticks[4]) / os.sysconf("SC_CLK_TCK")


def tree_cpu_seconds(root: int) -> float | None:
    """CPU-seconds (user + system) of a process and of its live descendants (the browser's processes)."""
    procs: dict[int, tuple[int, float]] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            rest = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        procs[int(d.name)] = (int(rest[1]), (int(rest[11]) + int(rest[12])) / tick)
    if root not in procs:
        return None
    total, todo = 0.0, [root]
    while todo:
        pid = todo.pop()
        total += procs[pid][1]
        todo.extend(c for c, (ppid, _) in procs.items() if ppid == pid)
    return total


def stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "min": None, "max": None}
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def structures(count: int) -> list[str]:
    """``count`` shape expressions of pairwise different structures (then triples, if pairs run out)."""
    out: list[str] = []
    for k in (2, 3):
        for combo in itertools.combinations(PRIMITIVES, k):
            out.append(" | ".join([f"rotate({combo[0]}, y=20)", *combo[1:]]))
            if len(out) == count:
                return out
    raise SystemExit(f"studio_latency: at most {len(out)} new structures; use fewer --repeats")


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def relative(entries: list[dict], t0: float) -> list[dict]:
    """Log entries with their page time as ms after t0 (what the JSON keeps)."""
    return [{**{k: v for k, v in e.items() if k != "t"}, "ms": round(e["t"] - t0, 2)} for e in entries]


def out_path(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    base = REPO / "docs" / "performance" / f"studio-latency-{datetime.date.today().isoformat()}"
    for suffix in ["", *"bcdefghijklmnopqrstuvwxyz"]:
        p = base.with_name(base.name + suffix + ".json")
        if not p.exists():
            return p
    return base.with_name(base.name + f"-{int(time.time())}.json")


class Failed(Exception):
    pass


def run_js(page, script: str, **arg) -> dict:
    got = page.evaluate(script, arg)
    if got is None or "error" in got:
        raise Failed(json.dumps(got))
    return got


# -- the measures ------------------------------------------------------------------------------------------
def settled_overhead(t_input: float, pictures: list[dict], final: dict, settle_ms: float) -> dict:
    kernels = {e["stage"]: e["kernel_ms"] for e in pictures if e["version"] == final["version"]
               and e["stage"] in ("full", "final")}
    kernels["final"] = final["kernel_ms"]
    whole = final["t"] - t_input
    kernel = sum(kernels.values())
    return {"whole_ms": round(whole, 2), "kernel_ms": kernels, "overhead_ms": round(whole - settle_ms - kernel, 2),
            "final_render_ms": final.get("render_ms"), "final_encode_ms": final.get("encode_ms")}


def measure_slider(page, rounds: int, base: float, timeout_ms: int, settle_ms: float, key: str) -> list[dict]:
    out = []
    for r in range(rounds):
        value = round(base + 0.002 * (r + 1) * (-1) ** r, 6)  # a new value each round, near the file's
        got = run_js(page, SLIDER, key=key, value=value, timeout=timeout_ms)
        t0, first = got["t0"], got["first"]
        out.append({"value": value, "ms": round(first["t"] - t0, 2), "first": relative([first], t0)[0],
                    "settled": settled_overhead(t0, got["pictures"], got["final"], settle_ms),
                    "pictures": relative(got["pictures"], t0)})
        time.sleep(0.2)
    return out


def measure_drag(page, rounds: int, seconds: float, timeout_ms: int, settle_ms: float) -> list[dict]:
    out = []
    for r in range(rounds):
        dx = DRAG_DX if r % 2 == 0 else -DRAG_DX
        got = run_js(page, DRAG, seconds=seconds, dx=dx, hz=DRAG_HZ, timeout=timeout_ms)
        t0, t_last = got["t0"], got["tLast"]
        window = [e for e in got["pictures"] if e["t"] <= t_last]
        span = (t_last - t0) / 1000
        sizes = Counter(f"{e['width']}x{e['height']}" for e in window if e["stage"] == "coarse")
        out.append({"dx": dx, "messages": got["sent"], "seconds": round(span, 3),
                    "pictures": len(window), "pictures_per_s": round(len(window) / span, 2) if span > 0 else 0.0,
                    "stages": dict(Counter(e["stage"] for e in window)), "coarse_sizes": dict(sizes),
                    "settled": settled_overhead(t_last, got["pictures"], got["final"], settle_ms),
                    "log": relative(got["pictures"], t0), "errors": got["errors"]})
        time.sleep(0.2)
    return out


def measure_shape_error(page, rounds: int, timeout_ms: int, key: str, offset: int) -> list[dict]:
    out = []
    for r in range(rounds):
        n = offset + r
        text = f"rotate(cueb(2.5), y={n})"
        got = run_js(page, SHAPE_ERROR, key=key, text=text, needle=f"y={n})", timeout=timeout_ms)
        out.append({"text": text, "ms": round(got["shown"] - got["t0"], 2), "shown": got["text"]})
        time.sleep(0.2)
    return out


def measure_new_structure(page, shapes: list[str], timeout_ms: int, key: str) -> list[dict]:
    out = []
    for text in shapes:
        got = run_js(page, NEW_SHAPE, key=key, text=text, timeout=timeout_ms)
        t0, first = got["t0"], got["first"]
        built = next((p for p in got["pictures"] if p.get("compiled")), None)
        out.append({"text": text, "ms": round(first["t"] - t0, 2),
                    "new": first.get("stage") == "sketch" or bool(first["compiled"]),
                    "stage": first.get("stage"),
                    "compiled_ms": round(built["t"] - t0, 2) if built else None,
                    "first": relative([first], t0)[0], "final_ms": round(got["final"]["t"] - t0, 2),
                    "pictures": relative(got["pictures"], t0)})
        time.sleep(0.2)
    return out


# -- the run -----------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", type=Path, default=SCENE, help="the scene or animation the studio opens")
    ap.add_argument("--view", default="960x540", help="the page's view, WxH")
    ap.add_argument("--repeats", type=int, default=7, help="timed rounds of each measure (after one warm-up)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 2 rounds, 2 s drags")
    ap.add_argument("--drag-seconds", type=float, default=None, help="length of one drag (default 3, quick 2)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds any one wait in the page may take")
    ap.add_argument("--chromium", default=CHROMIUM, help="the Chromium binary (never a downloaded one)")
    ap.add_argument("--keep-caches", action="store_true",
                    help="use the user's program caches instead of fresh empty ones (measure 5 is then warm)")
    ap.add_argument("--out", default=None, help="the JSON file (default docs/performance/studio-latency-DATE.json)")
    ap.add_argument("--no-write", action="store_true", help="print the table only")
    ap.add_argument("--lossless", choices=("rgba8", "png"), default="rgba8",
                    help="the settled picture's format: as the studio sends it to this machine (unencoded "
                         "8-bit RGBA), or PNG as to another host (the A/B of that choice)")
    args = ap.parse_args(argv)
    repeats = 2 if args.quick and args.repeats == ap.get_default("repeats") else args.repeats
    if repeats < 1:
        ap.error("--repeats must be at least 1")
    drag_seconds = args.drag_seconds or (2.0 if args.quick else 3.0)
    try:
        vw, vh = (int(v) for v in args.view.lower().split("x"))
    except ValueError:
        ap.error(f"--view is WxH, got {args.view!r}")
    scene_path = args.scene.resolve()
    if not scene_path.is_file():
        raise SystemExit(f"studio_latency: no scene at {scene_path}")

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise SystemExit("studio_latency: Playwright for Python is not installed (pip install '.[test]')") from None
    if not Path(args.chromium).is_file():
        raise SystemExit(f"studio_latency: no Chromium at {args.chromium}: apt-get install chromium "
                         "(or point --chromium / CLBOX_CHROMIUM at one)")

    caches: list[str] = []
    if not args.keep_caches:  # before clbox or pyopencl is imported: they read these once
        if "pyopencl" in sys.modules or "clbox" in sys.modules:
            raise SystemExit("studio_latency: clbox was imported before the caches were chosen")
        for var in ("XDG_CACHE_HOME", "POCL_CACHE_DIR"):
            os.environ[var] = tempfile.mkdtemp(prefix=f"clbox-latency-{var.lower()}-")
            caches.append(os.environ[var])

    from importlib.metadata import version as pkg_version

    from clbox.studio import live
    from clbox.studio import server as studio_server
    from clbox.studio.server import StudioServer

    if args.lossless == "png":  # the page is treated as another host's: PNG finals
        studio_server._loopback = lambda address: False
    from clbox.studio.studio import Studio

    settle_ms = live.SETTLE_SECONDS * 1000
    timeout_ms = int(args.timeout * 1000)
    loads: dict[str, tuple[float, ...]] = {"start": os.getloadavg()}
    busy0, own0, wall0 = machine_busy_seconds(), tree_cpu_seconds(os.getpid()), time.monotonic()
    cpu: dict[str, float | None] = {}
    t_start = time.perf_counter()
    raw: dict[str, list[dict]] = {}
    warm: dict[str, list[dict]] = {}
    server = None
    try:
        studio = Studio(scene_path)
        scene = studio.session.scene()
        if scene.fractal.dim < 3:
            raise SystemExit("studio_latency: the drag measure orbits a 3D camera; pick a 3D scene")
        base_scale = float(scene.fractal.scale)
        server = StudioServer(studio, host=HOST).start()
        device = studio.renderer.describe()
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=args.chromium, args=ARGS)
            try:
                chromium = browser.version
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                errors: list[str] = []
                page.on("pageerror", lambda e: errors.append(str(e)))
                # nothing but the studio: every request elsewhere is refused
                page.route("**/*", lambda route: route.continue_() if route.request.url.startswith(
                    f"http://{HOST}:{server.port}/") else route.abort())
                page.set_default_timeout(timeout_ms)
                page.goto(server.url + f"&view={vw}x{vh}")
                page.wait_for_function("() => window.clboxStudio && window.clboxStudio.state")
                page.evaluate(HOOK)
                t0 = time.perf_counter()
                first = page.evaluate(SETTLED, {"timeout": max(timeout_ms, 300_000)})
                if first is None:
                    raise Failed("the page never showed a settled first picture")
                first_s = time.perf_counter() - t0
                print(f"studio on {scene_path.name}: first settled {first['width']}x{first['height']} picture "
                      f"after {first_s:.1f} s (kernel {first['kernel_ms']} ms); {repeats} rounds each ...",
                      file=sys.stderr)
                shape_key = "fractal.shape"
                phases = [
                    ("slider", lambda n: measure_slider(page, n, base_scale, timeout_ms, settle_ms,
                                                        "fractal.scale")),
                    ("drag", lambda n: measure_drag(page, n, drag_seconds, timeout_ms, settle_ms)),
                    ("shape_error", lambda n: measure_shape_error(page, n, timeout_ms, shape_key, 11)),
                ]
                for name, fn in phases:
                    loads[name] = os.getloadavg()
                    samples = fn(1 + repeats)
                    warm[name], raw[name] = samples[:1], samples[1:]
                    print(f"  {name}: done", file=sys.stderr)
                loads["new_structure"] = os.getloadavg()
                samples = measure_new_structure(page, structures(1 + repeats), timeout_ms, shape_key)
                warm["new_structure"], raw["new_structure"] = samples[:1], samples[1:]
                loads["end"] = os.getloadavg()
                busy1, own1 = machine_busy_seconds(), tree_cpu_seconds(os.getpid())  # the browser still runs
                if None not in (busy0, busy1, own0, own1):
                    wall = time.monotonic() - wall0
                    cpu = {"wall_s": round(wall, 1), "machine_busy_s": round(busy1 - busy0, 1),
                           "this_run_s": round(own1 - own0, 1),
                           "others_s": round(max(0.0, (busy1 - busy0) - (own1 - own0)), 1)}
                    cpu["others_cores"] = round(cpu["others_s"] / wall, 2) if wall > 0 else None
                if errors:
                    print(f"page errors: {errors}", file=sys.stderr)
            finally:
                browser.close()
    except Failed as err:
        raise SystemExit(f"studio_latency: a wait in the page failed: {err}") from None
    finally:
        if server is not None:
            server.stop()
        for c in caches:
            shutil.rmtree(c, ignore_errors=True)

    results = {
        "slider_ms": [s["ms"] for s in raw["slider"]],
        "drag_pictures_per_s": [s["pictures_per_s"] for s in raw["drag"]],
        "settled_overhead_ms": [s["settled"]["overhead_ms"] for s in raw["drag"]],
        "shape_error_ms": [s["ms"] for s in raw["shape_error"]],
        "new_structure_ms": [s["ms"] for s in raw["new_structure"]],
    }
    extra = {  # context rows, no targets
        "settled_whole_ms": [s["settled"]["whole_ms"] for s in raw["drag"]],
        "settled_final_kernel_ms": [s["settled"]["kernel_ms"]["final"] for s in raw["drag"]],
        "settled_final_render_ms": [s["settled"]["final_render_ms"] for s in raw["drag"]],
        "settled_final_encode_ms": [s["settled"]["final_encode_ms"] for s in raw["drag"]],
        "slider_settled_overhead_ms": [s["settled"]["overhead_ms"] for s in raw["slider"]],
        "slider_first_kernel_ms": [s["first"]["kernel_ms"] for s in raw["slider"]],
        "drag_coarse_kernel_ms": [e["kernel_ms"] for s in raw["drag"] for e in s["log"]
                                  if e["stage"] == "coarse" and e["ms"] <= s["seconds"] * 1000],
        "new_structure_render_ms": [s["first"]["render_ms"] for s in raw["new_structure"]],
        "new_structure_compiled_ms": [s["compiled_ms"] for s in raw["new_structure"]],
        "new_structure_final_ms": [s["final_ms"] for s in raw["new_structure"]],
    }
    sizes = Counter()
    for s in raw["drag"]:
        sizes.update(s["coarse_sizes"])
    not_compiled = [s["text"] for s in raw["new_structure"] + warm["new_structure"] if not s["new"]]
    rows = {}
    for name, values in results.items():
        label, unit, op, target = TARGETS[name]
        st = stats(values)
        med = st["median"]
        met = None if med is None else (med <= target if op == "<=" else med >= target)
        rows[name] = {"label": label, "unit": unit, "target": f"{op} {target:g}", "met": met, **st, "samples": values}

    load_peak = max(v[0] for v in loads.values())
    coarse = sorted(((int(k.split("x")[0]), int(k.split("x")[1])) for k, n in sizes.items() for _ in range(n)))
    info = {"date": datetime.date.today().isoformat(), "command": " ".join(["python", *sys.argv]),
            "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "platform": platform.platform(),
                        "python": sys.version.split()[0], "loadavg": {k: list(v) for k, v in loads.items()},
                        "cpu_seconds": cpu},
            "opencl": device, "chromium": chromium, "playwright": pkg_version("playwright"),
            "scene": str(scene_path.relative_to(REPO)) if scene_path.is_relative_to(REPO) else str(scene_path),
            "view": f"{vw}x{vh}", "repeats": repeats, "settle_ms": settle_ms,
            "drag": {"seconds": drag_seconds, "hz": DRAG_HZ, "dx": DRAG_DX},
            "caches": "user's" if args.keep_caches else "fresh (cold)", "lossless": args.lossless,
            "first_settled_s": round(first_s, 2),
            "wall_s": round(time.perf_counter() - t_start, 1)}

    print(f"clbox studio latency: {info['scene']}, view {info['view']}, medians of {repeats} rounds (min-max)")
    print(f"  {info['machine']['cpu']}, {info['machine']['cores']} cores, load average (1 min) "
          f"{loads['start'][0]:.2f} at start, {loads['end'][0]:.2f} at end, peak {load_peak:.2f}")
    print(f"  OpenCL: {device}; Chromium {chromium}; caches {info['caches']}")
    if cpu:
        print(f"  CPU time over the {cpu['wall_s']:.0f} s run: this run (studio + browser) {cpu['this_run_s']:.1f} s, "
              f"other processes {cpu['others_s']:.1f} s (= {cpu['others_cores']:.2f} cores on average)")
    print(f"{'measure':40} {'median':>8} {'min':>8} {'max':>8} {'unit':>5}  {'target':>8}  met   samples")
    for row in rows.values():
        met = {True: "yes", False: "NO", None: "-"}[row["met"]]
        print(f"{row['label']:40} {_fmt(row['median']):>8} {_fmt(row['min']):>8} {_fmt(row['max']):>8} "
              f"{row['unit']:>5}  {row['target']:>8}  {met:3}   {' '.join(f'{v:.1f}' for v in row['samples'])}")
    print("context:")
    for name, label in [("settled_whole_ms", "3  settled: last input -> final drawn"),
                        ("settled_final_kernel_ms", "3  final picture's kernel"),
                        ("settled_final_render_ms", "3  final picture's render (kernel + host)"),
                        ("settled_final_encode_ms", "3  final picture's PNG encode"),
                        ("slider_settled_overhead_ms", "3b settled overhead after a slider change"),
                        ("slider_first_kernel_ms", "1  first picture's kernel"),
                        ("drag_coarse_kernel_ms", "2  coarse pictures' kernel while dragging"),
                        ("new_structure_render_ms", "5  first picture's render (the sketch)"),
                        ("new_structure_compiled_ms", "5  new structure -> first compiled picture"),
                        ("new_structure_final_ms", "5  new structure -> final picture")]:
        st = stats([v for v in extra[name] if v is not None])
        print(f"{label:40} {_fmt(st['median']):>8} {_fmt(st['min']):>8} {_fmt(st['max']):>8} {'ms':>5}")
    if coarse:
        mid = coarse[len(coarse) // 2]
        print(f"  coarse pictures while dragging: {len(coarse)}, {coarse[0][0]}x{coarse[0][1]} to "
              f"{coarse[-1][0]}x{coarse[-1][1]}, median {mid[0]}x{mid[1]} (sizes follow the measured throughput)")
    print(f"  warm-up rounds (not counted): slider {warm['slider'][0]['ms']:.1f} ms, drag "
          f"{warm['drag'][0]['pictures_per_s']:.1f}/s, shape error {warm['shape_error'][0]['ms']:.1f} ms, "
          f"new structure {warm['new_structure'][0]['ms']:.1f} ms")
    if not_compiled:
        print(f"  WARNING: no program build for {not_compiled}: the structure was not new", file=sys.stderr)
    if cpu and cpu["others_cores"] is not None and cpu["others_cores"] > 0.25:
        print(f"  note: other processes kept {cpu['others_cores']:.2f} cores busy during the run: the numbers "
              "include that contention", file=sys.stderr)

    if not args.no_write:
        path = out_path(args.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        doc = {"info": info, "targets": {k: {"label": v[0], "unit": v[1], "target": f"{v[2]} {v[3]:g}"}
                                         for k, v in TARGETS.items()},
               "results": rows, "context": {k: {**stats([x for x in v if x is not None]), "samples": v}
                                            for k, v in extra.items()},
               "coarse_sizes": dict(sizes), "raw": raw, "warmup": warm}
        path.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {path.relative_to(REPO) if path.is_relative_to(REPO) else path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
