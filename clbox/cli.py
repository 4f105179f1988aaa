"""The `clbox` command: a thin click layer over the library. Library errors (ClboxError) become a
message on stderr and a non-zero exit in one place; anything else is a bug and keeps its traceback."""
from __future__ import annotations

import atexit
import os
import sys
from pathlib import Path

import click

from .errors import ClboxError
from .version import __version__


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ClboxError as err:
            click.echo(f"error: {err}", err=True)
            ctx.exit(err.exit_code)
        except KeyboardInterrupt:
            click.echo("interrupted; finished files are intact", err=True)
            ctx.exit(130)
        except MemoryError:  # past the preflight's estimate: say so, never a traceback
            click.echo("error: out of memory: this render needed more than the memory preflight estimated and "
                       "this process may use; nothing half-written was kept. Render a smaller size (or fewer "
                       "passes, or --stream-rows with fewer rows), or raise the memory limit", err=True)
            ctx.exit(1)


class _Path(click.Path):
    """click.Path that refuses a NUL character with a usage error (os.stat would raise ValueError)."""

    def convert(self, value, param, ctx):
        if isinstance(value, str) and "\x00" in value:
            self.fail(f"{value!r}: a file name cannot contain a NUL character", param, ctx)
        return super().convert(value, param, ctx)


_SETTINGS = {"help_option_names": ["-h", "--help"], "show_default": True}


@click.group(cls=_Group, context_settings=_SETTINGS, no_args_is_help=True)
@click.version_option(__version__, "--version", prog_name="clbox")
@click.option("--device", default=None, metavar="PLATFORM[:DEVICE]",
              help="OpenCL device by index or name piece (default: the PoCL CPU device). Env: CLBOX_DEVICE.")
@click.option("--kernel", type=click.Choice(["packet", "scalar"]), default=None,
              help="Render kernel: SIMD packets of pixels (the default on CPUs) or one pixel per work-item; "
                   "both give the same pixels. Env: CLBOX_KERNEL.")
@click.option("--lanes", type=click.Choice(["4", "8", "16", "32"]), default=None,
              help="Pixels per packet of the packet kernel (default: 32 with AVX-512, 16 with AVX2, else 8; "
                   "the same pixels at any width). Env: CLBOX_LANES.")
@click.pass_context
def cli(ctx, device, kernel, lanes):
    """Render and animate shape-inversion Mandelboxes with OpenCL on the CPU."""
    ctx.obj = {"flags": {"device": device, "kernel": kernel, "lanes": int(lanes) if lanes else None}}


def _settings(ctx):
    """The run's Settings: the flags over the CLBOX_* variables, built once when a command needs them
    (so a bad variable stops only the commands it concerns) and passed down, never put in os.environ."""
    obj = ctx.find_root().obj
    if "settings" not in obj:
        from .config import Settings

        obj["settings"] = Settings.from_env().with_(**obj["flags"])
    return obj["settings"]


# The finished command's exit status, for _end_process (None: it did not end by SystemExit with a number).
_STATUS: list[int | None] = [None]


def _end_process() -> None:
    """End the process with the command's status, skipping Python's own shutdown (tearing down every
    module's objects, then the OpenCL libraries' destructors): ~65 ms from the last hook to the exit
    of a 1280x720 still (strace), work that changes nothing outside this process. It runs last of the
    atexit hooks, after Python has joined the non-daemon threads and run every hook registered during
    the command (logging, weakref.finalize, multiprocessing's, Dask's)."""
    if _STATUS[0] is None:
        return  # a traceback to print, or a message: Python's own exit reports it
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:  # None: started without that file descriptor
                stream.flush()
    except (OSError, ValueError):  # a closed pipe or stream: Python's own exit reports it
        return
    os._exit(_STATUS[0])


def main() -> None:
    # Only where main() is the program (the console script, python -m clbox), and only with no atexit
    # hook registered yet (coverage, a wrapper's): hooks run last-in first-out, so _end_process, first
    # registered, runs after every other one and would skip none.
    if sys._getframe(1).f_globals.get("__name__") == "__main__" and atexit._ncallbacks() == 0:
        atexit.register(_end_process)
    try:
        cli(prog_name="clbox")
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            _STATUS[0] = exc.code or 0
        raise


# ------------------------------------------------------------------------------------------------
@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def devices(as_json):
    """List OpenCL platforms and devices."""
    from .runtime import list_devices
    from .runtime.device import NO_PLATFORM, choose_device

    rows = list_devices()
    if not rows:
        raise ClboxError(NO_PLATFORM)
    default = choose_device(_settings(click.get_current_context()).device)
    for r in rows:
        r["default"] = r["device"] == default.name and r["platform"] == default.platform.name
    if as_json:
        import json

        click.echo(json.dumps(rows, indent=2))
        return
    for r in rows:
        mark = "*" if r["default"] else " "
        click.echo(f"{mark} {r['id']}  {r['platform']} / {r['device']}  [{r['type']}, "
                   f"{r['compute_units']} compute units, {r['opencl']}, fp64={'yes' if r['fp64'] else 'no'}]")
    click.echo("(* = the default; choose another with --device or CLBOX_DEVICE)")


@cli.command()
@click.option("--ocio", default=None, metavar="CONFIG", help="An OpenColorIO config file or built-in "
              "(default ocio://default).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def views(ocio, as_json):
    """List the views display outputs can use (--view, output.view): the reference look and every
    display/view of an OpenColorIO config."""
    from .output.view import DEFAULT_CONFIG, REFERENCE_VIEW, list_views

    path = ocio or DEFAULT_CONFIG
    table = list_views(path)
    if as_json:
        import json

        click.echo(json.dumps({"config": path, "reference": REFERENCE_VIEW, "displays": table}, indent=2))
        return
    click.echo(f"{REFERENCE_VIEW}  (the default: the reference look of [shading], applied by the kernels)")
    click.echo(f"OpenColorIO {path}:")
    for k, (display, names) in enumerate(table.items()):
        click.echo(f"  {display}{'  (default display)' if k == 0 else ''}")
        for j, name in enumerate(names):
            click.echo(f"    {name}{'  (default view)' if j == 0 else ''}")


# ------------------------------------------------------------------------------------------------
@cli.group(cls=_Group)
def shape():
    """Check, compile, sample and plot shape expressions."""


def _shape_arg(text: str, dim: int):
    """A shape from a .shape file path or an expression."""
    from .dsl import compile_shape, load_shape_file

    p = Path(text)
    if text.endswith(".shape") or (len(text) < 4096 and "(" not in text and p.is_file()):
        return load_shape_file(p, dim)
    return compile_shape(text, dim)


def _parse_sets(sets: tuple[str, ...]) -> dict[str, float]:
    out = {}
    for s in sets:
        name, eq, value = s.partition("=")
        name = name.strip().lstrip("$")
        if not eq or not name.isidentifier():
            raise ClboxError(f"--set {s!r}: expected name=value, e.g. --set spin=30")
        try:
            out[name] = float(value)
        except ValueError:
            raise ClboxError(f"--set {s!r}: {value!r} is not a number") from None
    return out


_DIM = click.option("--dim", type=click.IntRange(2, 4), default=3, help="Dimension of the scene (2, 3 or 4).")
_SET = click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="Value of a $parameter.")


@shape.command("check")
@click.argument("expr")
@_DIM
@_SET
def shape_check(expr, dim, sets):
    """Validate EXPR (an expression or a .shape file) and print its parsed form."""
    from .codegen import emit_shapes
    from .dsl import shape_to_text

    checked = _shape_arg(expr, dim)
    params = _parse_sets(sets)
    prog = emit_shapes({"main": checked}, dim)
    missing = sorted(checked.params - set(params))
    if not missing:
        prog.layout.values(params)  # checks every value against its range
    click.echo(shape_to_text(checked.shape, dim))
    if missing:
        click.echo(f"# parameters without a value: {', '.join('$' + m for m in missing)}", err=True)
        return
    from .shapes.stretch import largest_stretch

    most, where = largest_stretch(checked.shape, dim, params)
    if most < 1 + 1e-6:
        click.echo(f"# largest stretch of one inversion: {most:.3f}: a sphere's scalar rule is exact", err=True)
        return
    at = ", ".join(f"{x:.3f}" for x in where)
    click.echo(f"# largest stretch of one inversion: {most:.3f} (sec alpha + tan alpha, at direction ({at})): "
               f"the scalar dr rule under-counts one fold there by {most:.3f}x (1/{most:.3f} = {1 / most:.3f}; "
               f"docs/distance-estimate.md)", err=True)


@shape.command("compile")
@click.argument("expr")
@_DIM
@click.option("--double", is_flag=True, help="Emit for double precision (adds -DCLBOX_DOUBLE).")
def shape_compile(expr, dim, double):
    """Print the OpenCL C generated for EXPR (the sampler program)."""
    from .sampling import shape_source

    source, _ = shape_source(_shape_arg(expr, dim))
    if double:
        source = "#define CLBOX_DOUBLE 1\n" + source
    click.echo(source)


@shape.command("sample")
@click.argument("expr")
@_DIM
@click.option("--count", type=click.IntRange(1, 10_000_000), default=10)
@click.option("--seed", type=int, default=0)
@_SET
@click.option("--double", is_flag=True, help="Evaluate in double precision.")
@click.pass_context
def shape_sample(ctx, expr, dim, count, seed, sets, double):
    """Evaluate rho on the OpenCL device for COUNT random unit directions (JSON lines)."""
    import json

    from .sampling import device_rho, random_directions

    checked = _shape_arg(expr, dim)
    u = random_directions(count, dim, seed)
    rho = device_rho(checked, u, _parse_sets(sets), double=double, device=_settings(ctx).device)
    out = sys.stdout
    for d, r in zip(u, rho):
        out.write(json.dumps({"u": [round(float(x), 9) for x in d], "rho": float(r)}) + "\n")


@shape.command("plot")
@click.argument("expr")
@_DIM
@_SET
@click.option("-o", "--output", type=_Path(dir_okay=False, path_type=Path), default=Path("shape.png"))
@click.option("--size", type=click.IntRange(64, 8192), default=512)
@click.option("--w", "w", type=float, default=0.0, help="4D: the w component of the plotted directions.")
def shape_plot(expr, dim, sets, output, size, w):
    """Draw a shape: 2D, its boundary and the image of a grid under its inversion (the paper's
    Figure 2b/2c); 3D/4D, a map of rho over the sphere of directions."""
    import numpy as np

    from .output import srgb_decode, write_image
    from .plotting import inversion_diagram, radius_map

    checked = _shape_arg(expr, dim)
    params = _parse_sets(sets)
    rgb = inversion_diagram(checked, params, size) if dim == 2 else radius_map(checked, params, size, w)
    rgba = np.concatenate([srgb_decode(rgb.astype(np.float32)), np.ones(rgb.shape[:2] + (1,), np.float32)], -1)
    write_image(output, {"RGBA": np.ascontiguousarray(rgba, dtype=np.float32)},
                {"shape": expr, "dim": dim, "params": params, "clbox_version": __version__})
    click.echo(str(output))


@shape.command("list")
@click.option("--dim", type=click.IntRange(2, 4), default=None, help="Only the shapes of this dimension.")
def shape_list(dim):
    """Every shape, combinator and transform with its parameters (from the registry)."""
    from .shapes import registry

    for name in registry.all_names():
        prim, dims = registry.lookup(name)
        if dim is not None and dim not in dims:
            continue
        d = dim or min(dims)
        alias = f"  (= {prim.name})" if name != prim.name else ""
        sig = prim.signature(d).replace(prim.name + "(", name + "(", 1)
        click.echo(f"{sig}  [{'/'.join(f'{x}D' for x in sorted(dims))}]{alias}")
        click.echo(f"    {prim.doc}")


@cli.group(cls=_Group)
def formula():
    """Check formulas: the iteration as a pipeline of transforms (docs/formulas.md)."""


@formula.command("check")
@click.argument("stages", nargs=-1, required=True)
@_DIM
@click.option("--final", default="linear", show_default=True, help="The final DE rule (clbox formula list).")
@click.option("--iterations", "counts", metavar="K,K,...", default=None,
              help="Iterations each stage runs at a time (one number a stage; default 1 each).")
@click.option("--repeat-from", type=click.IntRange(1, None), default=1, show_default=True,
              help="The stage the walk returns to after the last.")
@click.option("--sequence", "show", type=click.IntRange(0, 10000), default=0,
              help="Also print the stage each of the first N iterations runs.")
def formula_check(stages, dim, final, counts, repeat_from, show):
    """Check STAGES (one text a stage, transforms separated by ';'; or one text whose stage(k) items start
    each stage after the first, as a scene's fractal.formula) and print each transform with its dr rule,
    the final DE, and what is not a bound."""
    from .formula import compile_formula, compile_pipeline

    ks = [1] * len(stages)
    if counts is not None:
        try:
            ks = [int(x) for x in counts.split(",")]
        except ValueError:
            raise click.BadParameter(f"{counts!r}: whole numbers separated by commas",
                                     param_hint="--iterations") from None
        if len(ks) != len(stages):
            raise click.BadParameter(f"{len(ks)} counts for {len(stages)} stages", param_hint="--iterations")
    if len(stages) == 1 and counts is None and repeat_from == 1:  # one text: stage(...) markers lay it out
        built = compile_pipeline(stages[0], dim, final=final)
    else:
        built = compile_formula([(text, {"iterations": k}) for text, k in zip(stages, ks)], dim, final=final,
                                repeat_from=repeat_from - 1)
    for line in built.describe():
        click.echo(line)
    if show:
        click.echo("sequence: " + " ".join(str(k + 1) for k in built.sequence(show)))


@formula.command("list")
@_DIM
def formula_list(dim):
    """Every transform with its parameters and dr rule, and the final DE rules."""
    from .formula import FINALS, TRANSFORMS

    for t in TRANSFORMS.values():
        if dim not in t.dims:
            continue
        click.echo(f"{t.signature(dim)}  [{'/'.join(f'{x}D' for x in sorted(t.dims))}]")
        click.echo(f"    {t.doc}")
        click.echo(f"    dr: {t.dr}")
    click.echo("final DE rules (--final):")
    for f in FINALS.values():
        args = ", ".join(p.describe() for p in f.params)
        click.echo(f"  {f.name}{f'({args})' if args else ''}: {f.doc}")
        for one_of, _why in f.needs:
            click.echo(f"    needs {' or '.join(sorted(one_of))}")


# ------------------------------------------------------------------------------------------------
def _size_overrides(size: str | None, aa: int | None, noise: float | None = None,
                    samples: int | None = None, view: tuple = (None, None, None), denoise: bool = False) -> dict:
    out: dict = {}
    if denoise:
        out["render.denoise"] = True
    for key, value in zip(("output.view", "output.display", "output.ocio"), view):
        if value is not None:
            out[key] = value
    if size:
        w, x, h = size.lower().partition("x")
        if not x or not w.strip().isdigit() or not h.strip().isdigit() or int(w) < 1 or int(h) < 1:
            raise click.BadParameter(f"{size!r}: write WIDTHxHEIGHT, e.g. 640x360", param_hint="--size")
        out["render.width"], out["render.height"] = int(w), int(h)
    if aa is not None:
        out["render.aa"] = aa
    if noise is not None:
        out["render.noise"] = noise
    if samples is not None:
        out["render.max_samples"] = samples
    return out


def _as_sets(overrides: dict) -> list[str]:
    import json

    return [f"{k}={json.dumps(v) if isinstance(v, (str, bool)) else v}" for k, v in overrides.items()]


def _view_options(f):
    """--view, --display, --ocio: the OpenColorIO view of display outputs ([output] in the scene)."""
    opts = [
        click.option("--view", default=None, metavar="NAME",
                     help="How PNG/TIFF/JPEG and video show the scene-linear light: 'clbox' (the reference look, "
                          "the default) or an OpenColorIO view, e.g. 'ACES 2.0 - SDR 100 nits (Rec.709)' "
                          "(clbox views lists them; output.view)."),
        click.option("--display", default=None, metavar="NAME",
                     help="The OpenColorIO display of --view (default: the config's first; output.display)."),
        click.option("--ocio", default=None, metavar="CONFIG",
                     help="An OpenColorIO config file or built-in (default ocio://default; output.ocio)."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


_SIZE = click.option("--size", metavar="WxH", default=None, help="Override the scene's render size.")
_WAIT = click.option("--wait", is_flag=True, help="If another job holds the output's lock, wait for it to finish "
                     "(then render only what is missing or stale) instead of exiting at once.")


class _Waiting:
    """on_wait for a lock: one line when the wait starts, then one every 30 s (stderr)."""

    def __init__(self):
        self.next = 0.0

    def __call__(self, holder: dict, waited: float) -> None:
        if waited >= self.next:
            from .jobs.lock import describe

            click.echo(f"waiting for the lock ({describe(holder)}): {waited:.0f} s", err=True)
            self.next = waited + 30.0


def _took_over(message: str | None) -> None:
    if message:
        click.echo(f"note: {message}", err=True)
_AA = click.option("--aa", type=click.IntRange(1, 16), default=None, help="Samples per pixel per axis (2 = 2x2).")
_NOISE = click.option("--noise", type=click.FloatRange(min=0), default=None, metavar="T",
                      help="Adaptive sampling (3D/4D): samples per pixel until the estimated standard error of "
                           "its display value is below T, e.g. 0.01 (render.noise).")
_SAMPLES = click.option("--samples", type=click.IntRange(1, 65536), default=None, metavar="MAX",
                        help="The most samples a pixel takes with --noise (render.max_samples).")
_DENOISE = click.option("--denoise", is_flag=True, help="3D/4D: denoise with Intel Open Image Denoise, guided by "
                        "the albedo and normal passes (render.denoise; pip install 'clbox[denoise]'). EXR keeps the "
                        "raw beauty as its noisy layer.")
_SCENE_SET = click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
                          help="Override any scene key (fractal.scale=2.1, camera.eye=[1,2,3]) or $param (spin=30).")


def _farm_options(f):
    """--executor, --workers, --scheduler, --chunk, --retries, --max-worker-failures (docs/farm.md)."""
    opts = [
        click.option("--executor", type=click.Choice(["serial", "local", "dask"]), default=None,
                     help="Where tasks run: this process (serial, the default), a Dask cluster on this machine "
                          "(local) or an existing Dask cluster (dask). [default: serial; local with --workers; "
                          "dask with --scheduler]", show_default=False),
        click.option("--workers", type=click.IntRange(1, 4096), default=None, metavar="N",
                     help="Worker processes of --executor local (default: one per core; each gets cores/N "
                          "PoCL threads)."),
        click.option("--scheduler", default=None, metavar="ADDR",
                     help="Dask scheduler of an existing cluster, tcp://HOST:8786 (implies --executor dask). "
                          "Env: CLBOX_SCHEDULER."),
        click.option("--chunk", type=click.IntRange(1, 100000), default=1, metavar="K",
                     help="Frames (or tiles) per task."),
        click.option("--retries", type=click.IntRange(0, 100), default=3, metavar="N",
                     help="Retries of a failed frame or tile (every failure's message is kept)."),
        click.option("--max-worker-failures", type=click.IntRange(1, 100000), default=3, metavar="K",
                     help="A worker that fails K tasks of a job gets no more of them."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def _plainly_serial(ctx, executor, workers, scheduler) -> bool:
    """Whether the options leave a still in this process with nothing to check (make_executor's
    rule): then the farm is not imported at all."""
    if executor not in (None, "serial") or workers or scheduler:
        return False
    return executor == "serial" or not _settings(ctx).scheduler


def _make_executor(ctx, executor, workers, scheduler):
    """The executor the options ask for (CLBOX_SCHEDULER, in the settings, is ignored when another
    executor is named)."""
    from .farm import make_executor

    return make_executor(executor, workers=workers, scheduler=scheduler, settings=_settings(ctx))


@cli.command()
@click.argument("scene", required=False, type=_Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=_Path(dir_okay=False, path_type=Path), default=None,
              help="Image file (.exr, .png, .tif, .jpg). Default: renders/<scene name>.png")
@_SIZE
@_AA
@_NOISE
@_SAMPLES
@_DENOISE
@_SCENE_SET
@_view_options
@click.option("--from", "from_file", type=_Path(exists=False, dir_okay=False, path_type=Path), default=None,
              help="Re-render from the provenance stored in a clbox image instead of a scene file.")
@click.option("--bits", type=click.Choice(["8", "16", "32"]), default=None,
              help="Bit depth (PNG/TIFF 8|16, EXR 16|32).")
@click.option("--tiles", default=None, metavar="WxH",
              help="Split the image into W columns x H rows of tiles rendered as tasks and stitched (seam-free).")
@click.option("--passes", "pass_names", default=None, metavar="LIST",
              help="An EXR's passes, comma-separated (RGBA,Z,N,...; default: every pass). RGBA is always written.")
@click.option("--stream-rows", type=click.IntRange(1, 65536), default=None, metavar="N",
              help="Render and write the still in strips of N rows (EXR, PNG, TIFF: the same file). A still too "
                   "large for memory streams by itself.")
@_farm_options
@_WAIT
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@click.pass_context
def render(ctx, scene, output, size, aa, noise, samples, denoise, sets, view, display, ocio, from_file, bits, tiles,
           pass_names, stream_rows, executor, workers, scheduler, chunk, retries, max_worker_failures, wait, quiet):
    """Render one frame of SCENE (a TOML scene file) to an image with its passes and provenance.

    With --tiles (and optionally a farm executor) the image is rendered as tile tasks and stitched."""
    from .farm.tiles import parse_tiles
    from .jobs.still import render_still

    if (scene is None) == (from_file is None):
        raise click.UsageError("give a SCENE file or --from IMAGE (one of them)")
    grid = parse_tiles(tiles)
    overrides = _as_sets(_size_overrides(size, aa, noise, samples, (view, display, ocio), denoise)) + list(sets)
    ex = None if _plainly_serial(ctx, executor, workers, scheduler) else _make_executor(ctx, executor, workers,
                                                                                        scheduler)
    farm = ex is not None and ex.name != "serial"
    try:
        result = render_still(scene, output, overrides=overrides, from_file=from_file, settings=_settings(ctx),
                              bits=int(bits) if bits else None, progress=not quiet, tiles=grid,
                              executor=ex if farm else None, chunk=chunk, retries=retries,
                              max_worker_failures=max_worker_failures, wait=wait, on_wait=_Waiting(),
                              stream_rows=stream_rows, passes=tuple(pass_names.split(",")) if pass_names else None)
    finally:
        if ex is not None:
            ex.close()
    _took_over(result.get("took_over"))
    for note in result.get("notes", ()):
        click.echo(f"note: {note}", err=True)
    click.echo(str(result["path"]))
    click.echo(f"{result['width']}x{result['height']} in {result['seconds']:.2f} s on {result['device']}", err=True)
    march = result.get("march") or {}
    if "step" in march and march["step"] < march["fudge"]:  # "auto" stepped more carefully than the presets
        click.echo(f"render.fudge = \"auto\": render.step {march['step']:.4g} (a small frame overstepped at "
                   f"{march['fudge']:g}; docs/distance-estimate.md)", err=True)
    if march.get("overstep_share"):
        click.echo(f"overstep: {100 * march['overstep_share']:.2f}% of hits went into the surface (the overstep "
                   f"pass; clbox check-de)", err=True)


@cli.command()
@click.argument("animation", type=_Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", default=None, metavar="PATTERN",
              help="Frame files, e.g. out/frame.%04d.exr. Default: renders/<name>/frame.%04d.png")
@click.option("--frames", "frame_ranges", default=None, metavar="RANGES",
              help="Frames to render, in fileseq/Nuke syntax and order: 1-30,47,50-60x2 (x: step, y: fill, "
                   "10-1 counts down). ':' (fileseq's stagger, once clbox's step) is refused.")
@_SIZE
@_AA
@_NOISE
@_SAMPLES
@_DENOISE
@_SCENE_SET
@_view_options
@click.option("--preview", is_flag=True, help="First render every Nth frame at quarter size into <out>/preview/.")
@click.option("--dry-run", is_flag=True, help="Print every track's value at every frame and an estimate of the "
              "job's render time (from a few small probe renders); write nothing.")
@click.option("--estimate/--no-estimate", default=True, help="With --dry-run: measure and print the time estimate.")
@click.option("--json", "as_json", is_flag=True, help="With --dry-run: JSON lines.")
@click.option("--video", type=_Path(dir_okay=False, path_type=Path), default=None,
              help="Also encode the sequence to this video file. Default with no -o and no --frames: "
                   "renders/<name>/<name>.mp4 beside the frames.")
@click.option("--no-video", is_flag=True, help="Do not encode the default video.")
@click.option("--export-camera", type=_Path(dir_okay=False, path_type=Path), default=None, metavar="FILE",
              help="Also write the camera of every frame to FILE: .chan (Nuke, Blender's importer; Euler XYZ) "
                   "or .jsonl (with the camera-to-world matrix). Works with --dry-run.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Video frame rate (default: the animation's fps).")
@click.option("--order", default="linear", help="Render order: linear, bisect or every:N (the whole motion first).")
@_farm_options
@_WAIT
@click.option("--force", is_flag=True, help="Start even when the frames and video will not fit in the output's "
              "free space (measured before rendering).")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@click.pass_context
def animate(ctx, animation, output, frame_ranges, size, aa, noise, samples, denoise, sets, view, display, ocio,
            preview, dry_run, estimate, as_json, video, no_video, export_camera, fps, order, executor, workers,
            scheduler, chunk, retries, max_worker_failures, wait, force, quiet):
    """Render ANIMATION (a TOML animation file) to a resumable frame sequence (and a video)."""
    from .anim.animation import load_animation
    from .anim.frameranges import parse_frame_ranges
    from .anim.frames import plan
    from .jobs.sequence import job_lock, order_tasks

    anim = load_animation(animation, sets)
    frames = parse_frame_ranges(frame_ranges, 0, anim.frames - 1) if frame_ranges else None
    extra = _size_overrides(size, aa, noise, samples, (view, display, ocio), denoise)
    if export_camera is not None:
        from .jobs.camera_export import export_camera as write_camera

        picked = frames if frames is not None else list(range(anim.frames))
        click.echo(f"camera: {write_camera(anim, export_camera, picked, extra)} ({len(picked)} frames)", err=True)
    if dry_run:
        _dry_run(anim, frames, extra, as_json)
        if estimate:
            from .jobs.estimate import estimate_job

            suffix = Path(output or anim.output or "x.png").suffix or ".png"
            indices = frames if frames is not None else list(range(anim.frames))
            est = estimate_job(anim, indices, extra, settings=_settings(ctx), suffix=suffix)
            click.echo(est.line(), err=True)
        return
    job = plan(anim, output, frames, extra)
    if video is None and not no_video and output is None and frames is None:
        video = job.folder / f"{job.folder.name}.mp4"  # the whole animation in its default folder
    order_tasks([], order)  # a bad --order fails before a cluster starts
    # one lock on the folder for the whole command: the preview inside it, the frames and the video
    lock = job_lock(job).acquire(wait=wait, on_wait=_Waiting())
    try:
        _took_over(lock.took_over)
        _animate(ctx, anim, job, extra, preview, video, fps, order, executor, workers, scheduler,
                 {"chunk": chunk, "retries": retries, "max_worker_failures": max_worker_failures, "lock": lock,
                  "force": force}, quiet)
    finally:
        lock.release()


def _animate(ctx, anim, job, extra, preview, video, fps, order, executor, workers, scheduler, policy, quiet):
    from .anim.frames import plan
    from .jobs.sequence import run

    with _make_executor(ctx, executor, workers, scheduler) as ex:  # started by the first run that needs it
        if preview:
            every = max(1, anim.preview_every)
            small = {"render.width": max(16, job.tasks[0].scene.render.width // 4),
                     "render.height": max(16, job.tasks[0].scene.render.height // 4),
                     **{k: v for k, v in extra.items() if k == "render.aa"}}
            pframes = [t.index for t in job.tasks][::every]
            pjob = plan(anim, str(job.folder / "preview" / Path(job.pattern).name), pframes, small)
            ps = run(pjob, progress=not quiet, executor=ex, **policy)
            click.echo(f"preview: {ps.line()} -> {pjob.folder}", err=True)
        summary = run(job, progress=not quiet, order=order, executor=ex, video=bool(video), **policy)
    where = f" on {summary.where}" if summary.where and summary.executor != "serial" else ""
    click.echo(f"{anim.name}: {summary.line()}{where}", err=True)
    for line in summary.details():
        click.echo(f"  {line}", err=True)
    click.echo(str(job.folder))
    if summary.failed:
        from .errors import FramesFailed

        raise FramesFailed(f"{len(summary.failed)} frame(s) failed; re-run the same command to retry them")
    if video:
        from .output import encode_video

        info = encode_video([t.path for t in sorted(job.tasks, key=lambda t: t.index)], video,
                            fps=fps or anim.fps)
        click.echo(f"video: {info['path']} ({info['frames']} frames at {info['fps']:g} fps)", err=True)


def _dry_run(anim, frames, extra, as_json):
    indices = frames if frames is not None else list(range(anim.frames))
    keys = [t.key for t in anim.tracks] + (["camera.eye", "camera.target", "camera.up"] if anim.camera else [])
    rows = []
    for i in indices:
        vals = anim.values_at(i)
        rows.append((i, vals))
    if as_json:
        import json

        for i, vals in rows:
            click.echo(json.dumps({"frame": i, "time": i / anim.fps, **vals}))
        return

    def fmt(v):
        if isinstance(v, tuple):
            return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
        return f"{v:.6g}"

    header = ["frame", "time"] + keys
    table = [[str(i), f"{i / anim.fps:.3f}"] + [fmt(vals[k]) for k in keys] for i, vals in rows]
    widths = [max(len(h), *(len(r[c]) for r in table)) for c, h in enumerate(header)]
    click.echo("  ".join(h.rjust(w) for h, w in zip(header, widths)))
    for r in table:
        click.echo("  ".join(x.rjust(w) for x, w in zip(r, widths)))
    scene = anim.scene_at(indices[0], extra)
    r = scene.render
    click.echo(f"# {len(indices)} frames of {r.width}x{r.height}, aa {r.aa}, {anim.fps:g} fps", err=True)


@cli.command()
@click.argument("frames", type=_Path(exists=True, path_type=Path))
@click.option("-o", "--output", type=_Path(dir_okay=False, path_type=Path), required=True)
@click.option("--fps", type=float, default=None, help="Frame rate (default: the manifest's, else 24).")
@click.option("--codec", type=click.Choice(["h264", "prores", "ffv1"]), default="h264")
@click.option("--crf", type=click.IntRange(0, 51), default=18, help="h264 quality (lower is better).")
@_view_options
def encode(frames, output, fps, codec, crf, view, display, ocio):
    """Encode a frame sequence (a folder) to video with the ffmpeg that imageio-ffmpeg ships.

    EXR frames show the picture they were rendered with; --view applies another view (OpenColorIO) to
    their scene-linear light."""
    from .output import encode_video
    from .output.view import resolve_view

    if fps is None:
        fps = _manifest_fps(frames) or 24.0
    chosen = resolve_view(view, display or "", ocio or "") if view is not None else None
    info = encode_video(frames, output, fps=fps, codec=codec, crf=crf, view=chosen)
    click.echo(f"{info['path']}: {info['frames']} frames, {info['width']}x{info['height']}, {info['fps']:g} fps, "
               f"{info['codec']}")


def _manifest_fps(folder: Path) -> float | None:
    import json

    try:
        return float(json.loads((folder / "manifest.json").read_text())["info"]["fps"])
    except Exception:
        return None


@cli.command()
@click.argument("frames", type=_Path(exists=True, file_okay=False, path_type=Path))
@click.option("-o", "--output", type=_Path(dir_okay=False, path_type=Path), required=True)
@click.option("--columns", type=click.IntRange(1, 100), default=None)
@click.option("--thumb-width", type=click.IntRange(8, 4096), default=160)
@click.option("--every", type=click.IntRange(1, 100000), default=1, help="Use every Nth frame.")
@click.option("--label", is_flag=True, help="Print frame numbers under the thumbnails.")
def sheet(frames, output, columns, thumb_width, every, label):
    """A contact sheet of a frame sequence (a folder) as one PNG."""
    from .output import contact_sheet, find_sequence

    seq = find_sequence(frames)[::every]
    contact_sheet(seq, output, columns=columns, thumb_width=thumb_width, label=label)
    click.echo(str(output))


# ------------------------------------------------------------------------------------------------
@cli.command()
@click.argument("scene", required=False, type=_Path(dir_okay=False, path_type=Path))
@click.option("--vary", "vary", multiple=True, required=True, metavar="KEY=START:STOP:COUNT[:log]|KEY=a,b,c",
              help="An axis: COUNT values from START to STOP (:log: evenly in log), or the listed values, of any "
                   "scene key or $param. The first --vary makes the columns, a second the rows.")
@click.option("-o", "--output", type=_Path(dir_okay=False, path_type=Path), default=None,
              help="The sheet (.png). Default: renders/<scene name>_explore.png")
@click.option("--cell", "--size", "cell", metavar="WxH", default=None,
              help="Size of each cell's frame. [default: 160 wide, the scene's aspect]")
@_AA
@_SCENE_SET
@click.option("--from", "from_file", type=_Path(dir_okay=False, path_type=Path), default=None,
              help="Vary the scene stored in a clbox image (a cell of an earlier sheet) instead of a scene file.")
@click.option("--cells", type=_Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Folder of the cells' frames. Default: <sheet>_cells/ beside the sheet.")
@click.option("--cell-format", type=click.Choice(["png", "exr", "tif", "jpg"]), default="png",
              help="Format of the cells' frames (the sheet is a PNG).")
@click.option("--max-cells", type=click.IntRange(1, 100000), default=400, help="Refuse a bigger grid.")
@click.option("--dry-run", is_flag=True, help="Print every cell's file and values; render nothing.")
@_farm_options
@_WAIT
@click.option("--force", is_flag=True, help="Start even when the cells will not fit in the free space.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@click.pass_context
def explore(ctx, scene, vary, output, cell, aa, sets, from_file, cells, cell_format, max_cells, dry_run, executor,
            workers, scheduler, chunk, retries, max_worker_failures, wait, force, quiet):
    """A contact sheet of variations of SCENE: one or two --vary axes, every cell labelled with its values
    and kept (with its scene as provenance) in a folder beside the sheet, for `clbox render --from CELL`."""
    from .jobs.explore import explore as run_explore
    from .jobs.explore import plan_explore

    if (scene is None) == (from_file is None):
        raise click.UsageError("give a SCENE file or --from IMAGE (one of them)")
    overrides = [*sets, *_as_sets(_size_overrides(None, aa))]
    plan = plan_explore(scene, vary, output, overrides=overrides, from_file=from_file, cell=cell, cells=cells,
                        cell_format=cell_format, max_cells=max_cells)
    if dry_run:
        for c in plan.cells:
            click.echo(f"{c.path}  {'  '.join(c.lines)}")
        click.echo(f"# {len(plan.cells)} cells ({plan.columns} x {plan.rows}) of {plan.cell_size[0]}x"
                   f"{plan.cell_size[1]} -> {plan.sheet}", err=True)
        return
    with _make_executor(ctx, executor, workers, scheduler) as ex:
        result = run_explore(None, vary, plan=plan, settings=_settings(ctx), executor=ex, progress=not quiet,
                             chunk=chunk, retries=retries, max_worker_failures=max_worker_failures, wait=wait,
                             on_wait=_Waiting(), force=force)
    summary = result.summary
    _took_over(summary.took_over)
    where = f" on {summary.where}" if summary.where and summary.executor != "serial" else ""
    click.echo(f"{plan.scene.name}: {len(plan.cells)} cells, {summary.line()}{where}", err=True)
    for line in summary.details():
        click.echo(f"  {line}", err=True)
    first = plan.cells[0].path
    click.echo(f"cells: {plan.folder}/ ({first.name}: column, row from 0); clbox render --from {first} "
               f"--size 1920x1080 renders one", err=True)
    if result.sheet is not None:
        click.echo(str(result.sheet))
    if result.failed:
        from .errors import FramesFailed

        raise FramesFailed(f"{len(result.failed)} cell(s) failed (marked on the sheet); re-run the same command "
                           f"to retry them")


@cli.command()
@click.argument("folder", type=_Path(exists=True, file_okay=False, path_type=Path))
@click.option("--sample", type=click.IntRange(1, None), default=3,
              help="How many frames to re-render: the first, the last and a seeded random choice.")
@click.option("--all", "every", is_flag=True, help="Re-render every frame of the manifest.")
@click.option("--seed", type=int, default=0, help="Seed of the random choice of frames.")
@click.pass_context
def verify(ctx, folder, sample, every, seed):
    """Re-render frames of FOLDER (a sequence written by `clbox animate`) and compare them, byte for
    byte, with its manifest. Exit 1 if any differs."""
    from .jobs.verify import verify as run_verify

    report = run_verify(folder, None if every else sample, seed=seed, settings=_settings(ctx))
    for line in report.lines():
        click.echo(line)
    if not report.ok:
        raise ClboxError(f"{sum(not c.ok for c in report.checks)} frame(s) of {folder} are not reproduced")


@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Print JSON (to compare across commits) instead of the table.")
@click.option("--quick", is_flag=True, help="A quarter of the pixels, 3 repeats, no 7680x4320 still.")
@click.option("--repeats", type=click.IntRange(1, 100), default=None, help="Repeats per measurement (median).")
@click.option("--rows", default=None, metavar="KEYS", help="Only these rows, comma-separated (3c,3d,5a,3b,...).")
@click.option("--no-checks", is_flag=True, help="Skip the subprocess checks (build times, CLI start, 8K memory).")
@click.pass_context
def bench(ctx, as_json, quick, repeats, rows, no_checks):
    """The benchmark: fixed scenes, packet and scalar kernels side by side (also scripts/bench.py)."""
    from .bench import run_bench

    run_bench(json=as_json, quick=quick, device=_settings(ctx).device, repeats=repeats,
              rows=tuple(rows.split(",")) if rows else None, checks=not no_checks)


@cli.command()
@click.argument("file", type=_Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--port", type=click.IntRange(1, 65535), default=None, metavar="N",
              help="Port to listen on (default: the first free one from 8766 up).")
@click.option("--host", default="127.0.0.1", show_default=True, metavar="ADDR",
              help="Address to listen on. Anything but loopback lets other machines reach the studio (with "
                   "its token).")
@click.option("--open", "open_browser", is_flag=True, help="Open the studio in the default browser.")
@click.option("--executor", type=click.Choice(["serial", "local", "dask"]), default=None,
              help="Where \"Render animation\" runs its frames (as clbox animate --executor).")
@click.option("--workers", type=click.IntRange(1, 4096), default=None, metavar="N",
              help="Worker processes for \"Render animation\" (a local Dask cluster).")
@click.option("--scheduler", default=None, metavar="ADDR", help="A Dask scheduler for \"Render animation\".")
@click.pass_context
def studio(ctx, file, port, host, open_browser, executor, workers, scheduler):
    """Compose FILE (a scene or an animation) by looking: a local web page on the same engine
    (docs/studio.md). Prints the page's address with its token; Ctrl-C stops it."""
    import threading

    from .studio.server import StudioServer
    from .studio.studio import Studio

    settings = _settings(ctx)
    farm = None
    if executor not in (None, "serial") or workers or scheduler:
        def farm():  # made once, when a render job first needs it
            if "executor" not in ctx.obj:
                ctx.obj["executor"] = _make_executor(ctx, executor, workers, scheduler).__enter__()
            return ctx.obj["executor"]
    st = Studio(file, settings=settings, job_executor=farm)
    if host not in ("127.0.0.1", "localhost", "::1"):
        click.echo(f"warning: --host {host}: the studio is reachable from other machines (anyone with the token "
                   f"can read and write {st.folder})", err=True)
    try:
        server = StudioServer(st, host=host, port=port).start()
    except OSError as err:
        raise ClboxError(f"cannot listen on {host}:{port or 'a port from 8766'}: {err.strerror or err}") from None
    click.echo(server.url)
    if open_browser:
        import webbrowser

        webbrowser.open(server.url)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        if "executor" in ctx.obj:  # the farm "Render animation" started
            ctx.obj["executor"].__exit__(None, None, None)


@cli.command("check-de")
@click.argument("scene", type=_Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--target", default="0.1%", show_default=True, metavar="SHARE",
              help="The share of pixels that may differ from the careful march (0.1% or 0.001).")
@click.option("--size", metavar="WxH", default="128x72", show_default=True, help="The small frame's size.")
@_SCENE_SET
@click.pass_context
def check_de_command(ctx, scene, target, size, sets):
    """Does SCENE's ray march step through its surface? Compares its small frame with a march to the same
    surface in 8x smaller steps (holes, spurious hits, wrong depths) and finds the largest render.step
    that meets --target. Exits 1 when the scene's own step does not. render.fudge = "auto": checks the
    step it measures."""
    from .engine import Renderer
    from .jobs.check_de import check_de
    from .scene.loader import load_scene

    text = target.strip()
    try:
        share = float(text[:-1]) / 100 if text.endswith("%") else float(text)
    except ValueError:
        raise click.BadParameter(f"{target!r}: a share such as 0.1% or 0.001", param_hint="--target") from None
    wh = _size_overrides(size, None)
    loaded = load_scene(scene, list(sets))
    result = check_de(loaded, Renderer(settings=_settings(ctx)), size=(wh["render.width"], wh["render.height"]),
                      target=share, name=str(scene))
    for line in result.lines():
        click.echo(line)
    if not result.ok:
        ctx.exit(1)
