"""Emit a formula's iteration as OpenCL C (kernels/mandelbox.h's CLBOX_FORMULA fold loop): one function per
stage applying its transforms to the lane-wise iterate, the stage walk, and the final DE; every number in
the parameter buffer P (``FormulaSlots.fill`` per frame), so a value never rebuilds.

The emitted arithmetic follows each transform's float64 reference (clbox.formula.transforms); where the
host precomputes (a rotation's matrix, a plane's unit normal) the kernel applies the result.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..dsl import CheckedShape
from ..formula import AppliedTransform, Formula
from ..formula.transforms import AXES, State, unit_normal
from .shapes import SlotLayout, emit_shapes


def _vec(values, dim: int, fill: float, prefix: str = "") -> list[float]:
    """The per-axis keywords (x=, y=, ... or mx=, ...) as a vector, ``fill`` where not given."""
    return [float(values.get(f"{prefix}{a}", fill)) for a in AXES[:dim]]


def _matrix(t: AppliedTransform, values, dim: int) -> list[float]:
    """The transform's linear map as a row-major matrix, from its own reference applied to the basis."""
    basis = np.eye(dim)
    s = State(basis.copy(), np.ones(dim), np.zeros((dim, dim)))
    t.transform.apply(s, values, (), dim)
    return [float(x) for x in s.z.T.reshape(-1)]  # row i: the images' i-th coordinates


def pack(t: AppliedTransform, values, dim: int) -> list[float]:
    """The slot values of one transform for a frame."""
    name = t.transform.name
    if name == "boxfold":
        return _vec(values, dim, values["F"])
    if name in ("absfold", "sortfold"):
        return []
    if name == "planefold":
        return [*unit_normal(values, dim).tolist(), float(values["d"])]
    if name == "mirror":
        return unit_normal(values, dim).tolist()
    if name in ("rotate", "turn"):
        return _matrix(t, values, dim)
    if name == "translate":
        return _vec(values, dim, 0.0)
    if name == "scale":
        return [float(values["S"]), abs(float(values["S"])), *_vec(values, dim, 0.0)]
    if name == "addc":
        return [float(values["k"]), float(values["dr"])]  # swap is structure: in the emitted code
    if name == "spherefold":
        m2, f2 = float(values["min"]) ** 2, float(values["fixed"]) ** 2
        return [m2, f2, f2 / m2]
    if name == "shapefold":
        inner = values.get("inner")
        return [*_vec(values, dim, 0.0), *_vec(values, dim, 0.0, "m"), 0.0 if inner is None else float(inner),
                float(values["factor"])]
    if name == "shapeinvert":
        return [float(values["inside"])]
    if name == "wrap":
        return [float(values["period"])]
    if name == "tile":
        out = []
        for a in AXES[:dim]:
            period = float(values.get(a, 1.0))
            out += [period, float(values.get(f"o{a}", -0.5 * period))]
        return out
    if name == "kleinturn":
        return [float(values["a"]), float(values["b"]), float(values["s"]), math.copysign(math.pi, values["b"])]
    if name == "mandalayfold":
        return [float(values["fo"]), float(values["g"]), float(values["zT"])]
    raise ValueError(f"no packing for transform {name!r}")


@dataclass
class FormulaSlots:
    """Where each transform's values and the final DE's live in P."""

    formula: Formula
    offsets: list[int] = field(default_factory=list)
    sizes: list[int] = field(default_factory=list)
    final_offset: int = 0

    def fill(self, buffer: np.ndarray, params, iterations: int) -> None:
        dim = self.formula.dim
        k = 0
        for st in self.formula.stages:
            for t in st.transforms:
                v = pack(t, t.values(params), dim)
                assert len(v) == self.sizes[k], (t.transform.name, len(v), self.sizes[k])  # _size and pack agree
                buffer[self.offsets[k]:self.offsets[k] + len(v)] = v
                k += 1
        final = final_values(self.formula, iterations)
        buffer[self.final_offset:self.final_offset + len(final)] = final


def final_values(formula: Formula, iterations: int) -> list[float]:
    v = formula.final_values
    name = formula.final.name
    if name == "linear":
        return [v["C"]]
    if name == "mandelbox":
        return [abs(v["S"] - 1), abs(v["S"]) ** (1 - iterations)]
    if name == "plane":
        return [v["offset"]]
    if name == "kleinian":
        return [v["a"], v["cap"]]
    return []


def _size(t: AppliedTransform, dim: int) -> int:
    sizes = {"boxfold": dim, "absfold": 0, "sortfold": 0, "planefold": dim + 1, "mirror": dim, "rotate": dim * dim,
             "turn": dim * dim, "translate": dim, "scale": 2 + dim, "addc": 2, "spherefold": 3,
             "shapefold": 2 * dim + 2, "shapeinvert": 1, "wrap": 1, "tile": 2 * dim, "kleinturn": 4, "mandalayfold": 3}
    return sizes[t.transform.name]


def _sort_network(dim: int) -> list[tuple[int, int]]:
    return {2: [(0, 1)], 3: [(0, 1), (1, 2), (0, 1)], 4: [(0, 1), (2, 3), (0, 2), (1, 3), (1, 2)]}[dim]


def _emit(t: AppliedTransform, j: int, off: int, dim: int, shapes: dict[str, str],
          grads: dict[str, str] | None = None) -> str:
    """One transform's C; ``grads`` (render.de = "stretch"): the shapes' derivative-rule functions, so a
    shape fold or inversion multiplies dr by its true stretch (docs/distance-estimate.md)."""
    c = AXES[:dim]
    p = lambda i: f"P[{off + i}]"  # noqa: E731
    name = t.transform.name
    if name == "boxfold":
        return "".join(f"z.{a} = L_FMIN(L_FMAX(z.{a}, L(-{p(i)})), L({p(i)})) * (real)2 - z.{a}; "
                       for i, a in enumerate(c))
    if name == "absfold":
        return "".join(f"z.{a} = L_ABS(z.{a}); " for a in c)
    if name == "sortfold":
        out = []
        for i, k in _sort_network(dim):
            a, b = c[i], c[k]
            out.append(f"{{ const lane_t hi = L_FMAX(z.{a}, z.{b}), lo = L_FMIN(z.{a}, z.{b}); "
                       f"z.{a} = hi; z.{b} = lo; }} ")
        return "".join(out)
    if name == "planefold":
        dot = " + ".join(f"z.{a} * {p(i)}" for i, a in enumerate(c))
        moved = "".join(f"z.{a} = L_SEL(m, z.{a} - (real)2 * t * {p(i)}, z.{a}); " for i, a in enumerate(c))
        return f"{{ const lane_t t = ({dot}) - {p(dim)}; const mask_t m = t < (real)0; {moved}}} "
    if name == "mirror":
        dot = " + ".join(f"z.{a} * {p(i)}" for i, a in enumerate(c))
        return (f"{{ const lane_t t = {dot}; "
                + "".join(f"z.{a} = z.{a} - (real)2 * t * {p(i)}; " for i, a in enumerate(c)) + "} ")
    if name in ("rotate", "turn"):
        rows = [" + ".join(f"{p(i * dim + k)} * z.{c[k]}" for k in range(dim)) for i in range(dim)]
        return f"z = v_make({', '.join(rows)}); "
    if name == "translate":
        return "".join(f"z.{a} = z.{a} + {p(i)}; " for i, a in enumerate(c))
    if name == "scale":
        return ("".join(f"z.{a} = {p(0)} * (z.{a} - {p(2 + i)}) + {p(2 + i)}; " for i, a in enumerate(c))
                + f"dr = dr * {p(1)}; ")
    if name == "addc":
        swap = "swap" in t.scalars and float(getattr(t.scalars["swap"], "value", 0.0)) > 0.5
        src = {"x": "y", "y": "x"} if swap else {}
        return "".join(f"z.{a} = z.{a} + {p(0)} * c.{src.get(a, a)}; " for a in c) + f"dr = dr + {p(1)}; "
    if name == "spherefold":
        return (f"{{ const lane_t r2 = v_dot(z, z); const lane_t k = L_SEL(r2 < {p(0)}, L({p(2)}), "
                f"L_SEL(r2 < {p(1)}, {p(1)} / L_FMAX(r2, L(REAL_TINY)), L(1))); z = v_muls(z, k); dr = dr * k; }} ")
    if grads and name in ("shapefold", "shapeinvert"):
        return _emit_stretched(t, j, p, dim, grads)
    if name == "shapefold":
        frame, inner = _shapefold_frame(t, p, dim)
        return (f"{{ {frame}"
                f"const lane_t I = {shapes[f'f{j}a']}(q, P), K = {shapes[f'f{j}b']}(qm, P); "
                f"const lane_t I2 = I * I, K2 = K * K; const mask_t in_min = m2 < K2; "
                f"const mask_t inv = !in_min & (r2 < I2); "
                f"const lane_t k = L_SEL(in_min, ({inner}) * {p(2 * dim + 1)}, "
                f"L_SEL(inv, I2 / L_FMAX(r2, L(REAL_TINY)), L(1))); "
                f"z = v_add(v_muls(q, k), C); dr = dr * k; }} ")
    if name == "shapeinvert":
        return (f"{{ const lane_t r2 = v_dot(z, z); const lane_t I = {shapes[f'f{j}a']}(z, P); "
                f"lane_t k = I * I / L_FMAX(r2, L(REAL_TINY)); "
                f"k = L_SEL({p(0)} > (real)0.5, L_FMAX(k, L(1)), k); z = v_muls(z, k); dr = dr * k; }} ")
    if name == "wrap":
        return "".join(f"z.{a} = z.{a} - {p(0)} * L_FLOOR(z.{a} / {p(0)} + (real)0.5); " for a in c)
    if name == "tile":  # the axes given a period (structure); the periods and starts in P
        return "".join(f"{{ const lane_t d = z.{a} - {p(2 * i + 1)}; "
                       f"z.{a} = {p(2 * i + 1)} + (d - {p(2 * i)} * L_FLOOR(d / {p(2 * i)})); }} "
                       for i, a in enumerate(c) if a in t.scalars)
    if name == "kleinturn":
        return (f"{{ const lane_t line = {p(0)} * ((real)0.5 + (real)0.2 * L_SIN({p(3)} * ((real)0.5 * {p(1)} + z.x) "
                f"/ {p(2)})); const mask_t m = z.y >= line; "
                f"const lane_t nx = -{p(1)} - z.x, ny = {p(0)} - z.y{', nz = -z.z' if dim == 3 else ''}; "
                f"z.x = L_SEL(m, nx, z.x); z.y = L_SEL(m, ny, z.y); "
                + ("z.z = L_SEL(m, nz, z.z); " if dim == 3 else "") + "} ")
    if name == "mandalayfold":
        fo, g, zt = p(0), p(1), p(2)
        return (f"{{ const lane_t fx = z.x - (real)2 * {fo}; "
                f"lane_t px = {fo} - L_ABS(z.x - {fo}), py = {fo} - L_ABS(z.y - {fo}); const lane_t pz = {zt} + z.z; "
                f"const mask_t corner = (fx > (real)0) & (fx > z.y); const mask_t top = corner & (fx > {g} + z.y); "
                f"const mask_t edge = corner & !top; "
                f"const lane_t ty = {fo} - L_ABS(z.y + {g} - {fo}), ey = {fo} - L_ABS(z.x - (real)3 * {fo}); "
                f"px = L_SEL(top, px + {g}, L_SEL(edge, -z.y, px)); py = L_SEL(top, ty, L_SEL(edge, ey, py)); "
                f"z = v_make(px, py, pz); }} ")
    raise ValueError(f"no emitter for transform {name!r}")


def _shapefold_frame(t: AppliedTransform, p, dim: int) -> tuple[str, str]:
    """(the C that opens a shapefold: the centres, q and qm and their squared lengths; the inner factor's
    expression, the ratio I^2/K^2 where inner=ratio or is not given)."""
    centre = f"v_make({', '.join(p(i) for i in range(dim))})"
    mcentre = f"v_make({', '.join(p(dim + i) for i in range(dim))})"
    inner = "I2 / L_FMAX(K2, L(REAL_TINY))" if "inner" not in t.scalars else f"L({p(2 * dim)})"
    return (f"const vec_t C = {centre}; const vec_t q = v_sub(z, C); const vec_t qm = v_sub(z, {mcentre}); "
            f"const lane_t r2 = v_dot(q, q), m2 = v_dot(qm, qm); "), inner


def _emit_stretched(t: AppliedTransform, j: int, p, dim: int, grads: dict[str, str]) -> str:
    """shapefold / shapeinvert moving z as ``_emit`` does, dr by the Jacobian's norm (clbox_shapes.h's
    clbox_inversion_stretch inside the inversion, clbox_ratio_stretch in the ratio branch; a constant inner
    factor is conformal)."""
    if t.transform.name == "shapeinvert":
        return (f"{{ const lane_t r2 = v_dot(z, z); vec_t gi; const lane_t I = {grads[f'f{j}a']}(z, P, &gi); "
                f"lane_t k = I * I / L_FMAX(r2, L(REAL_TINY)); "
                # inside=1 keeps points outside the sphere: a scalar test chooses the mask (no 0/1 in a mask)
                f"const mask_t keep = {p(0)} > (real)0.5 ? (k < (real)1) : MASK_FALSE; "
                "const lane_t s = L_SEL(keep, L(1), k * clbox_inversion_stretch(gi, r2, I)); "
                "k = L_SEL(keep, L(1), k); z = v_muls(z, k); dr = dr * s; } ")
    frame, inner = _shapefold_frame(t, p, dim)
    smin = "kmin * clbox_ratio_stretch(gi, r2, I, gk, m2, K)" if "inner" not in t.scalars else "kmin"
    return (f"{{ {frame}vec_t gi, gk; "
            f"const lane_t I = {grads[f'f{j}a']}(q, P, &gi), K = {grads[f'f{j}b']}(qm, P, &gk); "
            f"const lane_t I2 = I * I, K2 = K * K; const mask_t in_min = m2 < K2; "
            f"const mask_t inv = !in_min & (r2 < I2); "
            f"const lane_t kmin = ({inner}) * {p(2 * dim + 1)}; const lane_t kinv = I2 / L_FMAX(r2, L(REAL_TINY)); "
            f"const lane_t k = L_SEL(in_min, kmin, L_SEL(inv, kinv, L(1))); "
            f"const lane_t s = L_SEL(in_min, {smin}, L_SEL(inv, kinv * clbox_inversion_stretch(gi, r2, I), L(1))); "
            f"z = v_add(v_muls(q, k), C); dr = dr * s; }} ")


def _final_c(formula: Formula, off: int) -> str:
    p = lambda i: f"P[{off + i}]"  # noqa: E731
    r = "L_SQRT(v_dot(z, z))"
    return {
        "linear": f"({r} - {p(0)}) / L_ABS(dr)",
        "mandelbox": f"({r} - {p(0)}) / L_ABS(dr) - {p(1)}",
        "log": f"L_SEL({r} > (real)1, (real)0.5 * {r} * L_LOG(L_FMAX({r}, L(1))), L(0)) / L_ABS(dr)",
        "apollonian": "(real)0.25 * L_ABS(z.y) / L_ABS(dr)",
        "plane": f"(real)0.5 * L_ABS(z.z - {p(0)}) / L_ABS(dr)",
        "kleinian": f"L_FMIN(L_FMIN(z.y, {p(0)} - z.y), L({p(1)})) / L_FMAX(L_ABS(dr), L(2))",
    }[formula.final.name]


@dataclass
class FormulaProgram:
    source: str
    slots: FormulaSlots


def emit_formula(formula: Formula, layout: SlotLayout, stretch: bool = False) -> FormulaProgram:
    """The C of a formula (before kernels/mandelbox.h, with CLBOX_FORMULA defined), its slots reserved in
    ``layout`` (the shapes' appended after them); stretch: shape folds and inversions take dr by their true
    stretch (render.de = "stretch")."""
    dim = formula.dim
    slots = FormulaSlots(formula)
    shapes: dict[str, CheckedShape] = {}
    k = 0
    for st in formula.stages:
        for t in st.transforms:
            slots.sizes.append(_size(t, dim))
            slots.offsets.append(layout.reserve(f"FORMULA_T{k}", max(1, slots.sizes[-1])))
            for letter, s in zip("ab", t.shapes):
                shapes[f"f{k}{letter}"] = s
            k += 1
    slots.final_offset = layout.reserve("FORMULA_FINAL", 2)
    shape_prog = emit_shapes(shapes, dim, layout, gradients=stretch) if shapes else None
    entries = shape_prog.entries if shape_prog else {}
    grads = shape_prog.grads if (shape_prog and stretch) else None
    out = [shape_prog.source if shape_prog else ""]
    k = 0
    for i, st in enumerate(formula.stages):
        body = []
        for m, t in enumerate(st.transforms):
            body.append(_emit(t, k, slots.offsets[k], dim, entries, grads))
            if m == 0:
                body.append("*tp = z; /* the orbit trap's point: after the first transform (a box fold's) */")
            k += 1
        if st.weight != 1:  # Mandelbulber2's blend with the stage's input (the weight is structure)
            w = repr(float(st.weight))
            body.append(f"z = v_add(*zp, v_muls(v_sub(z, *zp), L((real){w}))); "
                        f"dr = (real){w} * dr + (real){repr(1 - float(st.weight))} * *drp;")
        out.append(f"CLBOX_FN void clbox_formula_stage{i}(vec_t *zp, lane_t *drp, const vec_t c, "
                   f"__global const real *restrict P, vec_t *tp) {{\n"
                   f"    vec_t z = *zp; lane_t dr = *drp; (void)c;\n    "
                   + "\n    ".join(body) + "\n    *zp = z; *drp = dr;\n}\n")
    n = len(formula.stages)
    cases = " ".join(f"case {i}: clbox_formula_stage{i}(z, dr, c, P, tp); break;" for i in range(n))
    out.append(f"CLBOX_FN void clbox_formula_stage(int s, vec_t *z, lane_t *dr, const vec_t c, "
               f"__global const real *restrict P, vec_t *tp) {{ switch (s) {{ {cases} default: break; }} }}\n")
    iters = ", ".join(str(st.iterations) for st in formula.stages)
    starts = ", ".join(str(st.start) for st in formula.stages)
    stops = ", ".join(str(-1 if st.stop is None else st.stop) for st in formula.stages)
    out.append(f"""/* the stage of iteration i (Mandelbulber2's hybrid walk; -1: none is in range any more) */
CLBOX_FN int clbox_formula_next(int i, int *k, int *used) {{
    const int iters[{n}] = {{{iters}}}, start[{n}] = {{{starts}}}, stop[{n}] = {{{stops}}};
    for (int tries = 0; tries <= {n}; tries++) {{
        const int s = *k;
        if (start[s] <= i && (stop[s] < 0 || i < stop[s])) {{
            if (++*used >= iters[s]) {{ *k = s + 1 < {n} ? s + 1 : {formula.repeat_from}; *used = 0; }}
            return s;
        }}
        *k = s + 1 < {n} ? s + 1 : {formula.repeat_from};
        *used = 0;
    }}
    return -1;
}}
""")
    if dim >= 3:  # a 2D formula is an escape-time picture (kernels/render2d.cl): no distance estimate
        out.append(f"CLBOX_FN lane_t clbox_formula_final(vec_t z, lane_t dr, __global const real *restrict P) {{\n"
                   f"    return {_final_c(formula, slots.final_offset)};\n}}\n")
    if formula.cycle:
        out.insert(0, f"#define CLBOX_FORMULA_CYCLE {float(formula.cycle)!r}\n")
    return FormulaProgram("".join(out) + "#line 1 \"clbox-kernel\"\n", slots)
