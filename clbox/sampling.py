"""Evaluate a shape's radial function on the OpenCL device (``clbox shape sample`` and the tests)."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .codegen import assemble, emit_shapes
from .dsl import CheckedShape
from .runtime import get_runtime


def shape_source(checked: CheckedShape, gradients: bool = False):
    """The sampler program for one shape: its C source and slot layout (gradients: with the shape's
    derivative rules, ``clbox_sample_grad``)."""
    prog = emit_shapes({"main": checked}, checked.dim, gradients=gradients)
    defines = {"CLBOX_GAUGE_MAIN": 1} if "main" in prog.gauges else {}
    if gradients:
        defines["CLBOX_GRAD_MAIN"] = 1
    return assemble(checked.dim, prog.source, "sample_rho.cl", defines), prog


def has_gauge_form(checked: CheckedShape) -> bool:
    """Whether the fold takes this shape in its squared-gauge form (``Primitive.gauge2``)."""
    return "main" in emit_shapes({"main": checked}, checked.dim).gauges


def device_rho(checked: CheckedShape, directions: np.ndarray, params: Mapping[str, float] | None = None,
               *, double: bool = False, device: str | None = None) -> np.ndarray:
    """rho(u) for each row of directions (N, dim), computed by the generated OpenCL code."""
    return _sample(checked, shape_source(checked), directions, params, double, device, "clbox_sample_rho")


def device_gauge2(checked: CheckedShape, points: np.ndarray, params: Mapping[str, float] | None = None,
                  *, double: bool = False, device: str | None = None) -> np.ndarray:
    """The squared gauge |q|^2 / rho(q)^2 at each row of points (N, dim), by the generated code the
    fold uses for a shape in gauge form (``has_gauge_form``)."""
    built = shape_source(checked)
    if "main" not in built[1].gauges:
        raise ValueError(f"{checked.source.text!r} has no gauge form")
    return _sample(checked, built, points, params, double, device, "clbox_sample_gauge2")


def device_gradient(checked: CheckedShape, points: np.ndarray, params: Mapping[str, float] | None = None,
                    *, double: bool = False, device: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rho (N,), grad rho (N, dim)) at each row of points (N, dim), by the shape's compiled derivative
    rules (``Primitive.grad``): the gradient ``render.de = "stretch"`` folds dr by."""
    out = _sample(checked, shape_source(checked, gradients=True), points, params, double, device,
                  "clbox_sample_grad", width=checked.dim + 1)
    return out[:, 0], out[:, 1:]


def _sample(checked: CheckedShape, built, rows: np.ndarray, params, double: bool, device, name: str,
            width: int = 1) -> np.ndarray:
    """Run kernel ``name`` of the sampler program ``built`` (shape_source's) on the rows."""
    import pyopencl as cl

    rt = get_runtime(device)
    source, prog = built
    dtype = np.float64 if double else np.float32
    program = rt.build(source, ("-DCLBOX_DOUBLE",) if double else (), save_as="shape")
    kernel = rt.kernel(program, name)
    dirs = np.ascontiguousarray(rows, dtype=dtype).reshape(-1, checked.dim)
    n = len(dirs)
    slots = prog.layout.values(params or {}, dtype)
    mf = cl.mem_flags
    d_buf = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=dirs)
    p_buf = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=slots)
    out = np.empty(n * width, dtype=dtype)
    o_buf = cl.Buffer(rt.context, mf.WRITE_ONLY, out.nbytes)
    kernel(rt.queue, (max(n, 1),), None, d_buf, o_buf, p_buf, np.int32(n))
    cl.enqueue_copy(rt.queue, out, o_buf)
    return out if width == 1 else out.reshape(n, width)


def random_directions(count: int, dim: int, seed: int = 0) -> np.ndarray:
    """Uniform random unit vectors (float64), reproducible by seed."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(count, dim))
    return u / np.linalg.norm(u, axis=1, keepdims=True)
