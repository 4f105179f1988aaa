"""Scene -> kernel structure -> OpenCL source, build options and the real parameter buffer.

The structure (and so the source) depends only on the dimension, the two shape expressions' *structure*,
the fractal kind, whether min_scale is "ratio", the precision, and the kernel configuration (scalar or
packet execution, lanes, packet shape, normal stencil). Every number (fractal, camera, shading,
$params) is written into the parameter buffer P, whose engine part has the fixed layout
``engine_slots()`` (offsets reach the kernel as ``CLBOX_SL_<NAME>`` defines); shape slots follow it. A
scene field declares its own slot (clbox.scene.model, ``slot=``); slots computed from several values
are ``DERIVED_SLOTS``.

Packet execution: each work-item renders a packet of ``lanes`` neighbouring pixels (a ``pw`` x ``ph``
tile) in ``floatN`` lanes with masks; scalar execution (``lanes`` = 1) is the one-pixel-per-work-item
form of the same source. See kernels/clbox_common.h.
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import ir
from ..codegen import assemble, emit_shapes
from ..codegen.shapes import SlotLayout
from ..dsl import CheckedScalar, CheckedShape, NotAScalarError, compile_scalar, compile_shape
from ..errors import DslError, RenderError, SceneError
from ..ir.evaluate import evaluate
from ..scene.model import Scene, focus_depth, vector_for_dim
from ..span import Source
from .fudge import fudge_value, step_value, stretch_de

# The order of the engine's part of P as the first wave laid it out, kept so that the generated
# source (and the kernel hash every frame records) stays what it was; a slot declared later (a scene
# field with metadata ``slot=``, or an entry of DERIVED_SLOTS) follows these, in declaration order.
LAYOUT_ORDER: tuple[str, ...] = (
    # fractal
    "FOLD", "SCALE", "BAILOUT", "BAIL2", "MIN_SCALE", "MIN_FACTOR", "ABS_SM1", "DE_TAIL", "Z1", "Z2",
    "SHAPE_C", "MIN_C", "JULIA", "ITERS", "COLOR_ITERS", "ROTATE", "ROT", "SLICE",
    # 2D view and look
    "VIEW_C", "VIEW_W", "PRE_ITERS", "COLORING", "COLOR_FACTOR", "COLOR_C", "PHASE", "GRAYSCALE", "FADE",
    "FLATTEN", "ESCAPE_COLOR", "EXPOSURE2D", "GAMMA2D", "BRIGHTNESS2D", "CONTRAST2D", "SATURATION2D",
    # render
    "AA", "MAX_STEPS", "DETAIL", "FUDGE", "MAX_DIST",
    # camera
    "EYE", "DIR", "RIGHT", "UP", "FOV",
    # 3D look
    "BASE_COLOR", "ORBIT_STRENGTH", "TRAP_X", "TRAP_Y", "TRAP_Z", "TRAP_R", "CYCLE", "CYCLES", "AO",
    "AO_COLOR", "AO_DETAIL", "SPOT_LIGHT", "SPOT_L", "CAM_LIGHT", "CAM_LIGHT_MIN", "SPECULAR", "SPEC_EXP",
    "SPEC_MAX", "SHADOWS", "SHADOW_SOFT", "FOG", "BACKGROUND", "GRADIENT", "TONE", "EXPOSURE", "GAMMA",
    "BRIGHTNESS", "CONTRAST", "SATURATION",
)


TONES = {"linear": 0, "reinhard": 1, "filmic": 2, "exponential": 3}
PROJECTIONS = {"perspective": 0, "fisheye": 1, "equirect": 2}


@dataclass(frozen=True)
class DeclaredSlot:
    """A scene field the kernel reads as it is (clbox.scene.model, metadata ``slot=``)."""

    name: str
    section: str
    field: str
    count: int
    by_dim: bool  # a "dim"-length vector: padded or cut to the scene's dimension, 4 slots
    flag: bool  # a boolean, written as 0 or 1


@functools.lru_cache(maxsize=1)
def declared_slots() -> tuple[DeclaredSlot, ...]:
    """Every ``slot=`` declaration of the scene model, in declaration order."""
    import dataclasses as dc
    import typing

    from ..scene.model import SECTIONS

    out = []
    for section, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dc.fields(cls):
            name = f.metadata.get("slot")
            if name is None:
                continue
            length = f.metadata.get("len")
            count = 4 if length == "dim" else int(length) if length else 1
            out.append(DeclaredSlot(name, section, f.name, count, length == "dim", hints[f.name] is bool))
    return tuple(out)


def _camera(scene: Scene, k: int):
    return camera_frame(scene.camera)[k] if scene.fractal.dim >= 3 else None


def _rotate(scene: Scene) -> bool:
    f = scene.fractal
    return f.dim in (2, 3) and f.rotation_angle % 360.0 != 0.0


def _rotation(scene: Scene):
    f = scene.fractal
    if not _rotate(scene):
        return None
    return rotation_matrix2(f.rotation_angle) if f.dim == 2 else rotation_matrix3(f.rotation_axis, f.rotation_angle)


def _slice(scene: Scene):
    if scene.fractal.dim != 4:
        return None
    R = slice_matrix(scene.slice)  # P4 = x*R[:,0] + y*R[:,1] + z*R[:,2] + w*R[:,3]
    return np.concatenate([R[:, 0], R[:, 1], R[:, 2], scene.slice.w * R[:, 3]])


def _de_tail(scene: Scene) -> float:
    S = float(scene.fractal.scale)
    return abs(S) ** (1 - scene.fractal.iterations) if S != 0 else 0.0


#: Slots computed from several scene values (name -> (count, value; None leaves the slot 0)).
DERIVED_SLOTS: dict[str, tuple[int, Callable[[Scene], Any]]] = {
    "BAIL2": (1, lambda s: s.fractal.bailout * s.fractal.bailout),
    "FUDGE": (1, fudge_value),
    "STEP": (1, step_value),
    "MIN_SCALE": (1, lambda s: _ms if (_ms := min_scale_value(s)) is not None else 1.0),
    "ABS_SM1": (1, lambda s: abs(float(s.fractal.scale) - 1.0)),
    "DE_TAIL": (1, _de_tail),
    "Z1": (1, lambda s: math.copysign(s.fractal.z1 * s.fractal.z1, s.fractal.z1)),
    "Z2": (1, lambda s: math.copysign(s.fractal.z2 * s.fractal.z2, s.fractal.z2)),
    "ROTATE": (1, lambda s: 1.0 if _rotate(s) else 0.0),
    "ROT": (9, _rotation),
    "SLICE": (16, _slice),
    "EYE": (3, lambda s: eye_position(s) if s.fractal.dim >= 3 else None),
    "DIR": (3, lambda s: _camera(s, 1)),
    "RIGHT": (3, lambda s: _camera(s, 2)),
    "UP": (3, lambda s: _camera(s, 3)),
    "FOV": (1, lambda s: math.tan(math.radians(s.camera.fov) / 2) if s.fractal.dim >= 3 else None),
    "SPOT_L": (3, lambda s: spot_direction(s.shading.spot_dir)),
    "TONE": (1, lambda s: TONES[s.shading.tone]),
    "FOCUS": (1, lambda s: _focus(s)),
    "PROJECTION": (1, lambda s: PROJECTIONS[s.camera.projection]),
    "FISHEYE_HALF": (1, lambda s: math.radians(s.camera.fisheye_angle) / 2),
    "APERTURE_ROT": (1, lambda s: math.radians(s.camera.aperture_rotation)),
    # empty space first: the cube and ball outside which nothing can be hit (clbox.engine.bound; 0: none)
    "BOUND_X": (1, lambda s: _bound_slots(s)[0]),
    "BOUND_R": (1, lambda s: _bound_slots(s)[1]),
    # cone marching of 8x4 pixel tiles (kernels/clbox_cone.h): 1 on, 0 off
    "CONE": (1, lambda s: _cone_slot(s)),
    # stereo, one eye ("left"/"right"; a packed frame is rendered eye by eye): the perspective eye's
    # shifted sensor, and the omni-directional (fisheye, equirect) eye's signed offset (0: mono)
    "EYE_SHIFT": (1, lambda s: eye_shift(s)),
    "EYE_OFFSET": (1, lambda s: eye_offset(s)),
}

#: camera.stereo's single eyes: the side of the rig centre each is on, along the camera's right vector
EYE_SIGN = {"left": -1.0, "right": 1.0}


def _eye_sign(scene: Scene) -> float:
    return EYE_SIGN.get(scene.camera.stereo, 0.0) if scene.fractal.dim >= 3 else 0.0


def convergence_distance(scene: Scene) -> float | None:
    """The depth along the view axis of the plane where a perspective stereo pair's images coincide
    (zero parallax): camera.convergence, else (0) the focus distance as the thin lens resolves it
    (focus_point's depth, focus_distance, the target's distance)."""
    if scene.fractal.dim < 3:
        return None
    c = float(scene.camera.convergence)
    return c if c > 0 else _focus(scene)


def eye_position(scene: Scene) -> np.ndarray:
    """Where the eye's rays start (the lens centre): camera.eye; for a perspective stereo eye, moved by
    eye_separation / 2 along the camera's right vector (the left eye at minus). An omni-directional eye
    (fisheye, equirect) has no one position: each ray's origin is on a circle about camera.eye."""
    eye, fwd, right, up = camera_frame(scene.camera)
    sign = _eye_sign(scene)
    if sign and scene.camera.projection == "perspective":
        return eye + sign * (float(scene.camera.eye_separation) / 2) * right
    return eye


def eye_shift(scene: Scene) -> float | None:
    """A perspective stereo eye's sensor shift in the screen's tan units (the kernel's cx): its rays
    are aimed at the points where the rig centre's rays meet the convergence plane, so they run
    f + (cx - shift) r + cy u from the eye, shift = sign x (eye_separation / 2) / convergence. None: mono."""
    sign = _eye_sign(scene)
    converge = convergence_distance(scene)
    if not sign or scene.camera.projection != "perspective" or converge is None:
        return None
    return sign * (float(scene.camera.eye_separation) / 2) / converge


def eye_offset(scene: Scene) -> float | None:
    """An omni-directional stereo eye's (fisheye, equirect) signed half separation: each ray with mono
    direction d = a r + b u + c f starts at camera.eye + offset (c r - a f), eye_separation / 2 x
    cos(elevation) along the horizontal perpendicular of d (the right/forward plane). None: mono."""
    sign = _eye_sign(scene)
    if not sign or scene.camera.projection == "perspective":
        return None
    return sign * float(scene.camera.eye_separation) / 2


def _cone_slot(scene: Scene):
    from .bound import cone_slot

    return cone_slot(scene)


def _bound_slots(scene: Scene):
    from .bound import bound_slots

    if scene.fractal.kind == "formula":  # no bound is proved for a formula: the march starts at the eye
        return None, None
    return bound_slots(scene_bound(scene))


def scene_bound(scene: Scene):
    """The scene's empty-space bound (a clbox.engine.bound.Bound: the cube and ball outside which no
    point can be a hit, proved for its values), from its checked shapes and min_scale value."""
    from .bound import scene_bound as prove

    shape, min_shape = compile_scene_shapes(scene)
    return prove(scene, (shape.shape, min_shape.shape), min_scale_value(scene))


def _focus(scene: Scene) -> float | None:
    """camera.focus_point's depth, else camera.focus_distance, else (0) the target's distance: the plane
    a thin lens keeps sharp."""
    if scene.fractal.dim < 3:
        return None
    cam = scene.camera
    if cam.focus_point:
        return focus_depth(scene)
    if cam.focus_distance > 0:
        return cam.focus_distance
    return float(np.linalg.norm(np.subtract(cam.target, cam.eye)))


@functools.lru_cache(maxsize=1)
def engine_slots() -> tuple[tuple[str, int], ...]:
    """(name, count) of the engine's part of P: LAYOUT_ORDER first, then later declarations."""
    counts = {d.name: d.count for d in declared_slots()}
    for name, (count, _) in DERIVED_SLOTS.items():
        if name in counts:
            raise AssertionError(f"slot {name} is declared by a scene field and derived")
        counts[name] = count
    order = [n for n in LAYOUT_ORDER if n in counts] + [n for n in counts if n not in LAYOUT_ORDER]
    return tuple((n, counts[n]) for n in order)


PASSES_2D = ("RGBA", "iterations")
# the 3D kernels' pass buffers, in their argument order
PASSES_3D = ("RGBA", "Z", "N", "steps", "trap", "beauty", "background", "distance", "P", "albedo")


KERNELS = ("packet", "scalar")
NORMALS = ("central", "tetra")


@dataclass(frozen=True)
class KernelConfig:
    """How the render kernel executes: ``scalar`` (one pixel per work-item) or ``packet`` (``lanes``
    pixels per work-item, a ``pw`` x ``ph`` tile of neighbours, ``pw * ph == lanes``). ``normal``:
    6-tap central differences (the reference) or the 4-tap tetrahedral stencil. ``count`` builds count
    fold iterations, DE evaluations and march steps (the benchmark; slightly slower)."""

    mode: str = "scalar"
    lanes: int = 1
    pw: int = 1
    ph: int = 1
    normal: str = "central"
    count: bool = False

    def __post_init__(self):
        from ..errors import RenderError

        if self.mode not in KERNELS:
            raise RenderError(f"kernel must be one of {', '.join(KERNELS)}, got {self.mode!r}")
        if self.normal not in NORMALS:
            raise RenderError(f"normal must be one of {', '.join(NORMALS)}, got {self.normal!r}")
        if self.mode == "scalar" and (self.lanes, self.pw, self.ph) != (1, 1, 1):
            raise RenderError("the scalar kernel has one lane (1 x 1 packets)")
        if self.mode == "packet" and self.lanes not in (4, 8, 16, 32):
            raise RenderError(f"packet lanes must be 4, 8, 16 or 32, got {self.lanes}")
        if self.pw * self.ph != self.lanes or min(self.pw, self.ph) < 1:
            raise RenderError(f"a packet of {self.lanes} lanes cannot be {self.pw} x {self.ph} pixels")


#: The packet shape used for each lane count unless one is asked for (measured: docs/performance.md).
DEFAULT_PACKET = {4: (2, 2), 8: (4, 2), 16: (4, 4), 32: (8, 4)}


def packet_config(lanes: int, packet: tuple[int, int] | None = None, **kw) -> KernelConfig:
    pw, ph = packet or DEFAULT_PACKET.get(lanes, (lanes, 1))
    return KernelConfig("packet", lanes, pw, ph, **kw)


@dataclass(frozen=True)
class Structure:
    """Everything the program text depends on (the memo key of a built program)."""

    dim: int
    shape_sig: str
    min_shape_sig: str
    kind: str
    ratio: bool
    precision: str
    config: KernelConfig = KernelConfig()
    formula: str = ""  # kind = "formula": its structure (transforms, shapes, stages, final DE)
    stretch: bool = False  # render.de = "stretch": dr takes the shape folds' true stretch


@dataclass
class EngineProgram:
    structure: Structure
    source: str
    options: tuple[str, ...]
    layout: SlotLayout
    kernel_name: str
    kernel_hash: str
    formula: Any = None  # kind = "formula": its slots (clbox.codegen.formula.FormulaSlots)

    @property
    def passes(self) -> tuple[str, ...]:
        return PASSES_2D if self.structure.dim == 2 else PASSES_3D


def _engine_layout() -> SlotLayout:
    layout = SlotLayout()
    for name, count in engine_slots():
        layout.reserve(name, count)
    return layout


def _shape_signature(shape) -> str:
    """The shape tree's structure as ``clbox.ir.structure`` defines it (kinds, tree shape, gauge formulas;
    every number and $param erased), written out readably: ``kind[args](children)``. Not part of the
    source (the kernel hash is the source's); render.py's pow-bound test reads the kinds in it."""
    def text(node) -> str:
        kind, args, children = node
        return f"{kind}[{json.dumps(args, separators=(',', ':'))}]({','.join(text(c) for c in children)})"

    return text(ir.structure(shape))


def compile_scene_shapes(scene: Scene) -> tuple[CheckedShape, CheckedShape]:
    dim = scene.fractal.dim
    return (_compiled(scene.fractal.shape, "fractal.shape", dim),
            _compiled(scene.fractal.min_shape, "fractal.min_shape", dim))


@functools.lru_cache(maxsize=256)
def _compiled(text: str, key: str, dim: int) -> CheckedShape:
    """Checked shapes are immutable and depend only on the text: an animation's frames, which change
    values, not expressions, parse each expression once (errors are not cached: they raise)."""
    return compile_shape(Source(text, key), dim)


@functools.lru_cache(maxsize=256)
def _min_scale_ir(text: str, dim: int) -> CheckedScalar:
    """The checked min_scale expression (compiled once per process, as shapes are)."""
    try:
        return compile_scalar(Source(text, "fractal.min_scale"), dim)
    except NotAScalarError as err:
        raise DslError("fractal.min_scale must be \"ratio\", a number or a scalar expression such as "
                       "\"2.528^2/1.502137^2\", not a shape", err.source, err.span) from None


def min_scale_value(scene: Scene) -> float | None:
    """None for "ratio", else the constant (a number, or a scalar DSL expression of $params)."""
    ms = scene.fractal.min_scale
    if isinstance(ms, bool):
        raise SceneError(f"fractal.min_scale must be \"ratio\" or a number, not {ms!r}")
    if isinstance(ms, (int, float)):
        return float(ms)
    text = str(ms).strip()
    if text == "ratio":
        return None
    c = _min_scale_ir(text, scene.fractal.dim)
    missing = sorted(c.params - set(scene.params))
    if missing:
        raise DslError(f"${missing[0]} has no value: set it in the scene's [params]", c.source, c.span)
    v = float(evaluate(c.expr, scene.params))
    if not math.isfinite(v):
        raise DslError(f"fractal.min_scale evaluates to {v}", c.source, c.span)
    return v


def structure_of(scene: Scene, shapes=None, config: KernelConfig | None = None) -> Structure:
    shape, min_shape = shapes or compile_scene_shapes(scene)
    formula = formula_signature(scene_formula_of(scene)) if scene.fractal.kind == "formula" else ""
    return Structure(scene.fractal.dim, _shape_signature(shape.shape), _shape_signature(min_shape.shape),
                     scene.fractal.kind, min_scale_value(scene) is None, scene.render.precision,
                     config or KernelConfig(), formula,
                     stretch_de(scene) and scene.fractal.dim >= 3)


def scene_formula_of(scene: Scene):
    """A ``kind = "formula"`` scene's checked formula (clbox.formula), compiled once per text."""
    return _formula(scene.fractal.formula, scene.fractal.formula_de, scene.fractal.dim)


@functools.lru_cache(maxsize=64)
def _formula(text: str, de: str, dim: int):
    from ..formula import compile_pipeline, parse_final

    name, values = parse_final(Source(de, "fractal.formula_de"))
    return compile_pipeline(Source(text, "fractal.formula"), dim, final=name, final_values=values)


def formula_signature(formula) -> str:
    """What a formula's program text depends on: its transforms (names, shapes' structure, which arguments
    are given: shapefold's inner given or not is ratio or a constant), stages and final DE, not numbers."""
    parts = []
    for st in formula.stages:
        ts = ",".join(f"{t.transform.name}[{';'.join(_shape_signature(x.shape) for x in t.shapes)}|"
                      f"{sorted(t.names.items())}|{sorted(t.scalars)}|"
                      f"{[t.scalars[k].value for k in t.transform.structural if k in t.scalars]}]"
                      for t in st.transforms)
        parts.append(f"({ts})x{st.iterations}@{st.start}:{st.stop}w{st.weight!r}")
    return f"{'/'.join(parts)}>{formula.repeat_from}:{formula.final.name}:{formula.cycle!r}"


def _lane_offsets(cfg: KernelConfig) -> str:
    """CLBOX_LANE_DX/DY: the pixel offset of each lane inside its packet (row-major pw x ph)."""
    if cfg.lanes == 1:
        return ""
    dx = ", ".join(f"(real){k % cfg.pw}" for k in range(cfg.lanes))
    dy = ", ".join(f"(real){k // cfg.pw}" for k in range(cfg.lanes))
    return f"#define CLBOX_LANE_DX ((lane_t)({dx}))\n#define CLBOX_LANE_DY ((lane_t)({dy}))\n"


def build_source(scene: Scene, shapes=None, config: KernelConfig | None = None) -> EngineProgram:
    """The program for a scene's structure (source, options, slot layout); values are not read here
    except to classify min_scale. ``config``: scalar (the default here) or packet execution."""
    shapes = shapes or compile_scene_shapes(scene)
    st = structure_of(scene, shapes, config)
    cfg = st.config
    layout = _engine_layout()
    formula_slots = None
    if st.kind == "formula":
        from ..codegen.formula import emit_formula

        fprog = emit_formula(scene_formula_of(scene), layout, stretch=st.stretch)
        generated, formula_slots = fprog.source, fprog.slots
        prog = None
    else:
        prog = emit_shapes({"max": shapes[0], "min": shapes[1]}, st.dim, layout, gradients=st.stretch)
        generated = prog.source
    defines = {f"CLBOX_SL_{name}": off for name, (off, _) in layout.reserved.items()
               if not name.startswith("FORMULA_")}  # a formula's slots are read by its generated code
    if st.kind == "juliabox":
        defines["CLBOX_JULIA"] = 1
    if st.kind == "formula":
        defines["CLBOX_FORMULA"] = 1
    elif prog is not None:
        if st.ratio:
            defines["CLBOX_MIN_RATIO"] = 1
        for name in prog.gauges:  # the shape fold takes these shapes in their squared-gauge form
            defines[f"CLBOX_GAUGE_{name.upper()}"] = 1
        for name in prog.constant:  # and these radii out of the loop (the same in every direction)
            defines[f"CLBOX_CONSTANT_{name.upper()}"] = 1
        if st.stretch:  # the fold's dr by the shapes' gradients (kernels/mandelbox.h)
            defines["CLBOX_DE_STRETCH"] = 1
    defines["CLBOX_W"] = cfg.lanes
    defines["CLBOX_PW"] = cfg.pw
    defines["CLBOX_PH"] = cfg.ph
    if cfg.normal == "tetra":
        defines["CLBOX_NORMAL4"] = 1
    if cfg.count:
        defines["CLBOX_COUNT"] = 1
    kernel_file = "render2d.cl" if st.dim == 2 else "render3d.cl"
    source = assemble(st.dim, generated, kernel_file, defines, extra=_lane_offsets(cfg))
    options = ("-DCLBOX_DOUBLE",) if st.precision == "double" else ()
    digest = hashlib.sha256((source + "\0" + " ".join(options)).encode()).hexdigest()
    name = "clbox_render2d" if st.dim == 2 else "clbox_render3d"
    return EngineProgram(st, source, options, layout, name, digest, formula_slots)


# -- values ------------------------------------------------------------------------------------------

def _unit(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n == 0.0:
        raise SceneError(f"{what} must be a non-zero vector, got {tuple(a)}")
    return a / n


def rotation_matrix3(axis, angle_deg: float) -> np.ndarray:
    """Rodrigues rotation of P by angle about the normalised axis (right-handed)."""
    k = _unit(axis, "fractal.rotation_axis")
    a = math.radians(angle_deg)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * (K @ K)


def rotation_matrix2(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def slice_matrix(sl) -> np.ndarray:
    """R such that P4 = R (x, y, z, w): rotations in the xw, then yw, then zw plane (degrees)."""
    R = np.eye(4)
    for axis, angle in ((0, sl.xw), (1, sl.yw), (2, sl.zw)):
        a = math.radians(angle)
        G = np.eye(4)
        G[axis, axis] = G[3, 3] = math.cos(a)
        G[axis, 3] = -math.sin(a)
        G[3, axis] = math.sin(a)
        R = G @ R
    return R


def camera_frame(cam) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """eye, forward, right, up (orthonormal) as the reference's 3D.frag builds them."""
    eye = np.asarray(cam.eye, dtype=np.float64)
    fwd = _unit(np.asarray(cam.target, dtype=np.float64) - eye, "camera.target - camera.eye")
    up = np.asarray(cam.up, dtype=np.float64)
    up = _unit(up - np.dot(fwd, up) * fwd, "camera.up (orthogonalised against the view direction)")
    right = _unit(np.cross(fwd, up), "camera right vector")
    return eye, fwd, right, up


def spot_direction(spot_dir) -> np.ndarray:
    """The reference's spherical SpotLightDir (x, y) -> unit vector (it uses 3.1415 for pi)."""
    x, y = float(spot_dir[0]), float(spot_dir[1])
    pi = 3.1415
    v = np.array([math.sin(x * pi) * math.cos(y * pi / 2), math.sin(y * pi / 2) * math.sin(x * pi),
                  math.cos(x * pi)])
    return v / np.linalg.norm(v)


def _check_range(scene: Scene, min_scale: float | None, limit: float) -> None:
    """Reject a scene value beyond the build's largest real (FLT_MAX in float): the cast would make
    it inf in the kernel. Names the key; $params are checked where shapes use them."""
    def walk(value, key: str) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                walk(v, f"{key}.{k}" if key else k)
        elif isinstance(value, (list, tuple)):
            for v in value:
                walk(v, key)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            if math.isfinite(value) and abs(value) > limit:  # inf and nan: fill_values' own check
                raise SceneError(f"{key} = {value:g} is too large for a {scene.render.precision} render "
                                 f"(at most {limit:g} in magnitude); set render.precision = \"double\" "
                                 f"or use a smaller value")

    data = scene.to_dict()
    del data["params"]
    data["fractal"]["min_scale"] = min_scale  # the value of its expression
    walk(data, "")


def fill_values(prog: EngineProgram, scene: Scene, dtype) -> np.ndarray:
    """The parameter buffer P for this scene's values (engine slots + shape slots)."""
    layout = prog.layout
    limit = float(np.finfo(dtype).max)
    buf = np.zeros(max(layout.size, 1), dtype=np.float64)

    def put(name: str, value) -> None:
        off, count = layout.reserved[name]
        v = np.ravel(np.asarray(value, dtype=np.float64))
        if len(v) > count:
            raise AssertionError(f"slot {name} holds {count} values, got {len(v)}")
        buf[off:off + len(v)] = v

    dim = scene.fractal.dim
    _check_range(scene, min_scale_value(scene), limit)
    for d in declared_slots():
        value = getattr(getattr(scene, d.section), d.field)
        put(d.name, vector_for_dim(value, dim) if d.by_dim else float(value) if d.flag else value)
    for name, (_, derive) in DERIVED_SLOTS.items():
        value = derive(scene)
        if value is not None:
            put(name, value)
    layout.fill(buf, scene.params, limit)
    if prog.formula is not None:
        prog.formula.fill(buf, scene.params, int(scene.fractal.iterations))
    if not np.all(np.isfinite(buf)):
        raise RenderError("a scene value is not finite (check the fractal, camera and shading numbers)")
    return buf.astype(dtype)
