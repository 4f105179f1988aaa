"""The `clbox` command: a thin click layer over the library. Library errors (ClboxError) become a
message on stderr and a non-zero exit in one place; anything else is a bug and keeps its traceback."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from . import __version__
from .errors import ClboxError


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


_SETTINGS = {"help_option_names": ["-h", "--help"], "show_default": True}


@click.group(cls=_Group, context_settings=_SETTINGS, no_args_is_help=True)
@click.version_option(__version__, "--version", prog_name="clbox")
@click.option("--device", envvar="CLBOX_DEVICE", default=None, metavar="PLATFORM[:DEVICE]",
              help="OpenCL device by index or name piece (default: the PoCL CPU device). Env: CLBOX_DEVICE.")
@click.pass_context
def cli(ctx, device):
    """Render and animate shape-inversion Mandelboxes with OpenCL on the CPU."""
    ctx.obj = {"device": device}


def main() -> None:
    cli(prog_name="clbox")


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
    default = choose_device()
    for r in rows:
        r["default"] = r["device"] == default.name and r["platform"] == default.platform.name
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    for r in rows:
        mark = "*" if r["default"] else " "
        click.echo(f"{mark} {r['id']}  {r['platform']} / {r['device']}  [{r['type']}, "
                   f"{r['compute_units']} compute units, {r['opencl']}, fp64={'yes' if r['fp64'] else 'no'}]")
    click.echo("(* = the default; choose another with --device or CLBOX_DEVICE)")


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
    from .sampling import device_rho, random_directions

    checked = _shape_arg(expr, dim)
    u = random_directions(count, dim, seed)
    rho = device_rho(checked, u, _parse_sets(sets), double=double, device=ctx.obj["device"])
    out = sys.stdout
    for d, r in zip(u, rho):
        out.write(json.dumps({"u": [round(float(x), 9) for x in d], "rho": float(r)}) + "\n")


@shape.command("plot")
@click.argument("expr")
@_DIM
@_SET
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=Path("shape.png"))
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
