"""Reliability, numerics: no NaN or infinity anywhere it does not belong, and the same pixels for the
same job.

* Every shipped paper scene (animations/paper/*.toml) rendered at a 32x18 thumbnail with the
  library's Renderer (every other key, max_steps included, as shipped): no NaN in any pass; no
  infinity in any pass except Z, which is +inf exactly on ray misses (documented in render3d.cl:
  Z = +inf, N = 0, trap = 0 on a miss), and RGBA inside [0, 1].
* Every primitive (every name of clbox.shapes.all_names(), default parameters, every dimension it
  supports), in float and double, on the degenerate directions (axes of both signs, every
  {-1, 0, 1}^dim diagonal, the zero vector, negative zeros, denormal and huge components): finite
  radii > 0, both through the generated entry point and with its root guard (clbox_guard) removed,
  so a NaN produced by an emitter cannot hide behind the guard.
* Reproducibility: the same frame rendered twice (and with another tile size) is bit-identical in
  every pass; frame_hash separates builds that change numerics (float vs double, kernel sources,
  output format) so a resumed sequence never mixes frames of two builds.
* Values a float build cannot hold (beyond FLT_MAX, in the scene or in shape arguments) are
  rejected with a clbox error, never passed to the kernel as inf.
"""
from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest
from _support import default_expression

from clbox.dsl import compile_shape
from clbox.errors import ClboxError
from clbox.sampling import device_rho, shape_source
from clbox.shapes import all_names, lookup

ROOT = Path(__file__).resolve().parents[1]
PAPER = sorted((ROOT / "animations" / "paper").glob("*.toml"))
THUMB = ["render.width=32", "render.height=18"]


# ---------------------------------------------------------------------------------------------
# the shipped scenes


def check_passes(passes: dict, where: str) -> None:
    for name, v in passes.items():
        v = np.asarray(v)
        assert not np.isnan(v).any(), f"{where}: NaN in pass {name} at {np.argwhere(np.isnan(v))[:3].tolist()}"
        if name not in ("Z", "distance"):
            assert np.isfinite(v).all(), f"{where}: infinity in pass {name} at {np.argwhere(~np.isfinite(v))[:3].tolist()}"
    rgba = passes["RGBA"]
    assert rgba.min() >= 0.0 and rgba.max() <= 1.0, f"{where}: RGBA outside [0, 1]: {rgba.min()} .. {rgba.max()}"
    if "Z" in passes:
        z, n = passes["Z"], passes["N"]
        assert not np.isneginf(z).any(), f"{where}: Z = -inf"
        miss = np.isposinf(z)
        assert np.all(np.any(n != 0, axis=-1) == ~miss), f"{where}: Z = +inf where the ray hit (N != 0)"
        assert np.all(z[~miss] >= 0), f"{where}: negative ray distance"
        assert np.all(passes["trap"][miss] == 0)
    if "beauty" in passes:
        beauty = passes["beauty"]
        assert beauty.min() >= 0.0 and np.all(beauty[..., 3] <= 1.0), f"{where}: beauty outside its range"
        assert np.all(beauty[..., :3][beauty[..., 3] == 0] == 0), f"{where}: light where alpha is 0"


@pytest.mark.parametrize("path", PAPER, ids=[p.stem for p in PAPER])
def test_paper_scene_thumbnail_has_no_nan_or_inf(renderer, path):
    from clbox.scene.loader import load_scene

    scene = load_scene(path, THUMB)
    frame = renderer.render(scene)  # every pass
    assert frame.passes["RGBA"].shape == (18, 32, 4)
    check_passes(frame.passes, path.name)


# ---------------------------------------------------------------------------------------------
# every primitive on the degenerate directions

def degenerate_directions(dim: int) -> np.ndarray:
    grid = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=dim)))  # axes, diagonals, zero
    odd = [np.full(dim, -0.0), np.r_[-0.0, np.ones(dim - 1)], np.full(dim, 1e-38), np.full(dim, 1e-300),
           np.full(dim, 3e38), np.r_[1.0, np.full(dim - 1, 1e-30)], np.r_[np.full(dim - 1, -0.0), -1.0]]
    return np.concatenate([grid, -grid, np.array(odd)])


PRIMITIVE_CASES = [(n, d) for n in all_names() for d in sorted(lookup(n)[1])]


def raw_rho(checked, dirs: np.ndarray, double: bool) -> np.ndarray | None:
    """rho without the entry point's clbox_guard (None if the generated code no longer has one)."""
    import pyopencl as cl

    from clbox.runtime import get_runtime

    source, prog = shape_source(checked)
    if "return clbox_guard(" not in source:
        return None
    source = source.replace("return clbox_guard(", "return (")
    rt = get_runtime()
    dtype = np.float64 if double else np.float32
    kernel = rt.kernel(rt.build(source, ("-DCLBOX_DOUBLE",) if double else (), save_as="raw"), "clbox_sample_rho")
    d = np.ascontiguousarray(dirs, dtype=dtype)
    out = np.empty(len(d), dtype=dtype)
    mf = cl.mem_flags
    bufs = [cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=d),
            cl.Buffer(rt.context, mf.WRITE_ONLY, out.nbytes),
            cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=prog.layout.values({}, dtype))]
    kernel(rt.queue, (len(d),), None, *bufs, np.int32(len(d)))
    cl.enqueue_copy(rt.queue, out, bufs[1])
    return out


@pytest.mark.parametrize("name,dim", PRIMITIVE_CASES, ids=[f"{n}-{d}d" for n, d in PRIMITIVE_CASES])
def test_primitive_defaults_on_degenerate_directions(name, dim):
    text = default_expression(name, dim)
    c = compile_shape(text, dim)
    u = degenerate_directions(dim)
    for double in (False, True):
        prec = "double" if double else "float"
        for label, got in (("guarded", device_rho(c, u, double=double)), ("unguarded", raw_rho(c, u, double))):
            if got is None:
                continue
            bad = ~(np.isfinite(got) & (got > 0))
            assert not bad.any(), (f"{text} ({dim}D, {prec}, {label}): radius {got[bad][:4].tolist()} at "
                                   f"{u[bad][:4].tolist()}")


def test_every_name_is_covered():
    assert {n for n, _ in PRIMITIVE_CASES} == set(all_names())


# ---------------------------------------------------------------------------------------------
# values a float build cannot represent

def test_float_overflowing_scene_values_are_rejected_or_stay_finite(renderer):
    from clbox.scene.loader import load_scene

    for override in ("fractal.scale=1e39", "camera.eye=[1e39, 0, 0]", "fractal.fold=1e39"):
        scene = load_scene(ROOT / "animations" / "paper" / "fig3d.toml", [*THUMB, override])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # numpy's 'overflow encountered in cast'
                values = renderer.parameters(scene)
        except ClboxError:
            continue
        assert np.isfinite(values).all(), f"{override}: the float parameter buffer holds inf"


def test_float_overflowing_shape_values_are_rejected_or_exact():
    for text in ("ball(1e39)", "cube(1e39)", "scale(ball, 1e39)", "ball($r)"):
        try:
            c = compile_shape(text, 3)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # numpy's 'overflow encountered in cast'
                got = device_rho(c, np.eye(3), {"r": 1e39}, double=False)
        except ClboxError:
            continue
        np.testing.assert_allclose(got, 1e39, rtol=1e-6, err_msg=f"{text} in float")


# ---------------------------------------------------------------------------------------------
# reproducibility

REPRO_SCENES = ["fig2b", "fig3d", "fig5c"]


@pytest.mark.parametrize("stem", REPRO_SCENES)
def test_same_frame_twice_is_bit_identical(renderer, stem):
    from clbox.engine import Renderer
    from clbox.scene.loader import load_scene

    scene = load_scene(ROOT / "animations" / "paper" / f"{stem}.toml", ["render.width=40", "render.height=24"])
    a = renderer.render(scene).passes
    b = renderer.render(scene).passes
    c = Renderer(tile_size=(7, 5)).render(scene).passes  # another tiling: still per-pixel deterministic
    for name in a:
        for other, label in ((b, "second render"), (c, "7x5 tiles")):
            assert a[name].tobytes() == other[name].tobytes(), f"{stem}: pass {name} differs in the {label}"


def test_frame_hash_separates_builds_that_change_numerics(monkeypatch):
    from clbox.anim.frames import frame_hash
    from clbox.runtime import device
    from clbox.scene.loader import load_scene

    path = ROOT / "animations" / "paper" / "fig3d.toml"
    f = load_scene(path, THUMB)
    d = load_scene(path, [*THUMB, "render.precision=double"])
    png = Path("frame.0001.png")
    assert frame_hash(f, png) == frame_hash(load_scene(path, THUMB), png)  # stable
    hashes = {frame_hash(f, png), frame_hash(d, png), frame_hash(f, Path("frame.0001.exr")),
              frame_hash(load_scene(path, [*THUMB, "render.max_steps=473"]), png)}
    assert len(hashes) == 4
    # a kernel source edit (what kernels/*.h hash to) changes every frame's hash
    monkeypatch.setattr(device, "kernel_digest", lambda: "0" * 64)
    assert frame_hash(f, png) not in hashes


def test_a_resume_never_mixes_float_and_double_frames(tmp_path, renderer):
    """Frames rendered in float are stale for the same job in double precision (and back)."""
    from clbox.anim.animation import load_animation
    from clbox.anim.frames import plan
    from clbox.jobs.manifest import Manifest
    from clbox.jobs.sequence import pending, run

    if not renderer.runtime.has_fp64:
        pytest.skip("the OpenCL device has no fp64")
    anim = load_animation(ROOT / "animations" / "square_rotation_2d.toml")
    out = str(tmp_path / "seq" / "frame.%04d.png")
    size = {"render.width": 16, "render.height": 16}
    job = plan(anim, out, [0, 1], size)
    assert run(job, progress=False, renderer=renderer).rendered == 2
    job_d = plan(anim, out, [0, 1], {**size, "render.precision": "double"})
    todo, done = pending(job_d, Manifest.load(job_d.folder))
    assert [t.index for t in todo] == [0, 1] and not done
    s = run(job_d, progress=False, renderer=renderer)
    assert (s.rendered, s.skipped) == (2, 0)
    todo, done = pending(job, Manifest.load(job.folder))  # and the float job now sees double frames
    assert [t.index for t in todo] == [0, 1]
