"""The scene model: frozen dataclasses mirroring docs/scenes.md key for key.

Field names are the TOML keys, defaults are the values shown in docs/scenes.md (the paper's
Figure 3c/3d preset). Per-field ``metadata`` tells the generic loader (clbox.scene.schema reflects it,
clbox.scene.convert checks values by it) how to check a value:

    "min" / "max"   inclusive numeric bounds        "choices"   the allowed values
    "len"           a vector's length: an int, or "dim" (the scene's fractal.dim)
    "optional"      a vector that may also be empty, [] (unset: camera.focus_point)
    "required"      the key must be present in a file (only fractal.dim)
    "number_ok"     a str field that also accepts a TOML number (min_scale)
    "words"         the strings a number field also accepts (render.fudge = "auto")
    "slot"          the kernel reads the value as it is from this slot of the parameter buffer
                    (``CLBOX_SL_<slot>`` in kernels/; vectors of "dim" length take 4 values, booleans
                    are 0/1). Slots derived from several values are packed in clbox.engine.program.

Adding a scene parameter is one declaration here (type, default, range, slot) plus its use in the
kernel; docs/scenes.md's table is checked against these defaults by tests/test_scene_params.py.

Vectors are tuples of floats. A "dim"-length default is written for 3D; the engine pads/truncates an
unspecified default to the scene's dimension (`vector_for_dim`).
"""

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .stereo import STEREO_EYES, STEREO_PACKED, stereo_error


def _f(default, **meta):
    if isinstance(default, dict):
        return field(default_factory=lambda: dict(default), metadata=meta)
    return field(default=default, metadata=meta)


def _sub(cls):
    return field(default_factory=cls)


_POS = 1e-12  # "strictly positive" lower bound
_RGB = {"len": 3, "min": 0.0}
_RGBW = {"len": 4}


@dataclass(frozen=True)
class Fractal:
    dim: int = _f(3, choices=(2, 3, 4), required=True)
    kind: str = _f("mandelbox", choices=("mandelbox", "juliabox", "formula"))
    julia: tuple[float, ...] = _f((0.0, 0.0, 0.0), len="dim", slot="JULIA")
    iterations: int = _f(17, min=1, max=100000, slot="ITERS")
    bailout: float = _f(31.6227766, min=_POS, slot="BAILOUT")
    fold: float = _f(1.0, min=0.0, slot="FOLD")
    scale: float = _f(1.913828, slot="SCALE")
    shape: str = _f("cube(2.528)")
    min_shape: str = _f("ball(1.502137)")
    min_scale: str | float = _f("ratio", number_ok=True)
    min_factor: float = _f(1.0, slot="MIN_FACTOR")
    shape_center: tuple[float, ...] = _f((0.0, 0.0, 0.0), len="dim", slot="SHAPE_C")
    min_center: tuple[float, ...] = _f((0.0, 0.0, 0.0), len="dim", slot="MIN_C")
    rotation_axis: tuple[float, ...] = _f((1.0, 1.0, 1.0), len=3)
    rotation_angle: float = _f(0.0)
    z1: float = _f(0.0)
    z2: float = _f(0.0)
    formula: str = _f("")  # kind = "formula": the iteration's transforms (docs/formulas.md)
    formula_de: str = _f("linear")  # kind = "formula": its final DE rule, e.g. "mandelbox(S=1.9)"


@dataclass(frozen=True)
class View:
    center: tuple[float, ...] = _f((0.0, 0.0), len=2, slot="VIEW_C")
    width: float = _f(4.0, min=_POS, slot="VIEW_W")


@dataclass(frozen=True)
class Camera:
    eye: tuple[float, ...] = _f((2.828954, 2.325113, -3.060299), len=3)
    target: tuple[float, ...] = _f((2.902178, 7.246194, 5.644637), len=3)
    up: tuple[float, ...] = _f((0.0126848, -0.8704981, 0.4920039), len=3)
    fov: float = _f(43.6028, min=0.01, max=179.0)
    aperture: float = _f(0.0, min=0.0, slot="APERTURE")
    focus_distance: float = _f(0.0, min=0.0)
    focus_point: tuple[float, ...] = _f((), len=3, optional=True)
    aperture_blades: int = _f(0, min=0, max=64, slot="APERTURE_BLADES")
    aperture_rotation: float = _f(0.0)
    projection: str = _f("perspective", choices=("perspective", "fisheye", "equirect"))
    fisheye_angle: float = _f(180.0, min=1.0, max=360.0)
    # stereo (docs/pipeline.md, "Stereo"): the layout of the two eyes, or one eye at the full size
    stereo: str = _f("off", choices=("off", *STEREO_PACKED, *STEREO_EYES))
    eye_separation: float = _f(0.0, min=0.0)  # scene units; written out whenever stereo is on (scene.checks)
    convergence: float = _f(0.0, min=0.0)  # perspective: the zero-parallax plane's depth; 0 = the focus distance


@dataclass(frozen=True)
class Slice:
    w: float = _f(0.0)
    xw: float = _f(0.0)
    yw: float = _f(0.0)
    zw: float = _f(0.0)


@dataclass(frozen=True)
class RenderSettings:
    width: int = _f(320, min=1, max=65536)
    height: int = _f(180, min=1, max=65536)
    aa: int = _f(1, min=1, max=16, slot="AA")
    precision: str = _f("float", choices=("float", "double"))
    max_steps: int = _f(474, min=1, max=1000000, slot="MAX_STEPS")
    detail: float = _f(2.44e-4, min=_POS, slot="DETAIL")
    fudge: float | str = _f("auto", min=_POS, max=10.0, words=("auto",))  # the FUDGE slot: fudge_value
    step: float = _f(0.0, min=0.0, max=10.0)  # the STEP slot: the march's step factor, 0 = fudge
    de: str = _f("scalar", choices=("scalar", "stretch"))  # dr's rule in the shape fold (clbox.engine.fudge)
    max_distance: float = _f(100.0, min=_POS, slot="MAX_DIST")
    shutter: float = _f(0.0, min=0.0, max=1.0)
    shutter_offset: str = _f("centered", choices=("centered", "start", "end"))
    time_samples: int = _f(0, min=0, max=256)
    noise: float = _f(0.0, min=0.0)
    min_samples: int = _f(4, min=1, max=65536)
    max_samples: int = _f(64, min=1, max=65536)
    denoise: bool = _f(False)


@dataclass(frozen=True)
class Shading:
    color_iterations: int = _f(3, min=0, slot="COLOR_ITERS")
    orbit_strength: float = _f(1.0, min=0.0, max=1.0, slot="ORBIT_STRENGTH")
    base_color: tuple[float, ...] = _f((1.0, 1.0, 1.0), **_RGB, slot="BASE_COLOR")
    trap_x: tuple[float, ...] = _f((0.6667, 0.6667, 0.498, 1.0), **_RGBW, slot="TRAP_X")
    trap_y: tuple[float, ...] = _f((1.0, 0.6, 0.0, 0.4175153), **_RGBW, slot="TRAP_Y")
    trap_z: tuple[float, ...] = _f((0.8, 0.78, 1.0, 0.209776), **_RGBW, slot="TRAP_Z")
    trap_r: tuple[float, ...] = _f((0.4, 0.7, 1.0, 0.0509165), **_RGBW, slot="TRAP_R")
    cycle_colors: bool = _f(True, slot="CYCLE")
    cycles: float = _f(18.14254, slot="CYCLES")
    ao: float = _f(0.8482759, min=0.0, slot="AO")
    ao_color: tuple[float, ...] = _f((0.0, 0.0, 0.0), **_RGB, slot="AO_COLOR")
    ao_detail: float = _f(0.316228, min=0.0, slot="AO_DETAIL")
    spot_light: tuple[float, ...] = _f((1.0, 1.0, 1.0, 0.7714286), **_RGBW, slot="SPOT_LIGHT")
    spot_dir: tuple[float, ...] = _f((1.0, 0.6892779), len=2)
    cam_light: tuple[float, ...] = _f((1.0, 1.0, 1.0, 0.8952381), **_RGBW, slot="CAM_LIGHT")
    cam_light_min: float = _f(0.0, min=0.0, max=1.0, slot="CAM_LIGHT_MIN")
    specular: float = _f(0.4084507, min=0.0, slot="SPECULAR")
    specular_exp: float = _f(16.0, min=0.0, slot="SPEC_EXP")
    specular_max: float = _f(10.0, min=0.0, slot="SPEC_MAX")
    shadows: float = _f(0.0, min=0.0, slot="SHADOWS")
    shadow_soft: float = _f(16.0, min=0.0, slot="SHADOW_SOFT")
    fog: float = _f(3.116371, min=0.0, slot="FOG")
    background: tuple[float, ...] = _f((0.0, 0.0, 0.0), **_RGB, slot="BACKGROUND")
    gradient_background: float = _f(0.04, slot="GRADIENT")
    glow: tuple[float, ...] = _f((1.0, 1.0, 1.0, 0.0), len=4, slot="GLOW")
    glow_max: float = _f(20.0, min=_POS, slot="GLOW_MAX")
    bloom: float = _f(0.0, min=0.0)  # host-side, once a frame is whole (clbox/engine/bloom.py)
    bloom_radius: float = _f(0.02, min=_POS)
    bloom_threshold: float = _f(1.0, min=0.0)
    tone: str = _f("reinhard", choices=("linear", "reinhard", "filmic", "exponential"))
    exposure: float = _f(0.7625, min=0.0, slot="EXPOSURE")
    gamma: float = _f(1.659836, min=_POS, slot="GAMMA")
    brightness: float = _f(1.652542, min=0.0, slot="BRIGHTNESS")
    contrast: float = _f(1.136364, min=0.0, slot="CONTRAST")
    saturation: float = _f(1.0, min=0.0, slot="SATURATION")


@dataclass(frozen=True)
class Shading2D:
    coloring: int = _f(1, choices=(0, 1, 2), slot="COLORING")
    color_factor: float = _f(0.15, slot="COLOR_FACTOR")
    color_c: float = _f(0.1485714, slot="COLOR_C")
    pre_iterations: int = _f(1, min=0, slot="PRE_ITERS")
    phase: tuple[float, ...] = _f((0.13235, 0.55807, 1.0), len=3, slot="PHASE")
    grayscale: bool = _f(False, slot="GRAYSCALE")
    fade: float = _f(1.0, slot="FADE")
    flatten_escape: bool = _f(True, slot="FLATTEN")
    escape_color: tuple[float, ...] = _f((0.0, 0.0, 0.0), **_RGB, slot="ESCAPE_COLOR")
    exposure: float = _f(1.0, min=0.0, slot="EXPOSURE2D")
    gamma: float = _f(1.2, min=_POS, slot="GAMMA2D")
    brightness: float = _f(1.184669, min=0.0, slot="BRIGHTNESS2D")
    contrast: float = _f(0.9966777, min=0.0, slot="CONTRAST2D")
    saturation: float = _f(0.8333, min=0.0, slot="SATURATION2D")


@dataclass(frozen=True)
class Output:
    """How display outputs (PNG/TIFF/JPEG, video) show the scene-linear light an EXR holds."""

    view: str = _f("clbox")  # "clbox" (the reference look) or an OpenColorIO view name
    display: str = _f("")  # the OCIO display ("" = the config's default display)
    ocio: str = _f("")  # the OCIO config: a path or a built-in ("" = ocio://default)


SECTIONS = {"fractal": Fractal, "view": View, "camera": Camera, "slice": Slice, "render": RenderSettings,
            "shading": Shading, "shading2d": Shading2D, "output": Output}


@dataclass(frozen=True)
class Scene:
    name: str = _f("fig3d")
    fractal: Fractal = _sub(Fractal)
    params: dict[str, float] = _f({})
    view: View = _sub(View)
    camera: Camera = _sub(Camera)
    slice: Slice = _sub(Slice)
    render: RenderSettings = _sub(RenderSettings)
    shading: Shading = _sub(Shading)
    shading2d: Shading2D = _sub(Shading2D)
    output: Output = _sub(Output)

    # params is a dict; use scene_hash() for a stable identity. Setting __hash__ = None is how the data
    # model marks a class unhashable; typeshed types object.__hash__ as a method, so mypy rejects it.
    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict[str, Any]:
        """Every resolved value, JSON-ready (tuples become lists), in TOML layout."""
        return _jsonable(dataclasses.asdict(self))

    def replace(self, **changes) -> "Scene":
        """A copy with changes: top-level fields (``fractal=Fractal(...)``, ``params={...}``) or
        dotted keys as the CLI's --set writes them, passed as a mapping: ``scene.replace(**{"fractal.scale": 2.1,
        "camera.eye": (1, 2, 3), "spin": 30})`` (a bare name that is not a field is a $param)."""
        from .overrides import replace_scene

        return replace_scene(self, changes)


def show_value(v) -> str:
    """A value as messages print it: floats by repr (nan, inf, -inf spelt out), strings quoted as in
    TOML, others by str."""
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    return str(v)


def value_error(key: str, v, meta: Mapping[str, Any]) -> str | None:
    """What is wrong with a number or choice under a field's rules (``min``/``max``/``choices``), as
    the message says it, or None: the one wording of these rules (files, --set, Python-built scenes)."""
    words = meta.get("words")
    if words is not None and isinstance(v, str):
        if v in words:
            return None
        return f"{key} must be a number or {' or '.join(show_value(w) for w in words)}, got {show_value(v)}"
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and v < lo:
        if 0 < lo <= 1e-9:
            return f"{key} must be > 0, got {show_value(v)}"
        return f"{key} must be >= {show_value(lo)}, got {show_value(v)}"
    if hi is not None and v > hi:
        return f"{key} must be <= {show_value(hi)}, got {show_value(v)}"
    choices = meta.get("choices")
    if choices is not None and v not in choices:
        return f"{key} must be one of {', '.join(show_value(c) for c in choices)}, got {show_value(v)}"
    return None


def check_values(scene: "Scene") -> None:
    """Every field of a Scene (built in Python, or changed with replace()) against its declared rules;
    files are checked by the loader with the same rules and positions. Raises SceneError."""
    from ..errors import SceneError

    dim = scene.fractal.dim
    for section, cls in SECTIONS.items():
        obj = getattr(scene, section)
        for f in dataclasses.fields(cls):
            key, v, meta = f"{section}.{f.name}", getattr(obj, f.name), f.metadata
            length = meta.get("len")
            if isinstance(v, tuple):
                allowed: tuple[int, ...] | None = (dim, 3) if length == "dim" else (length,) if length else None
                if allowed and meta.get("optional"):
                    allowed = (*allowed, 0)
                if allowed and len(v) not in allowed:
                    raise SceneError(f"{key} needs {allowed[0]} components for a {dim}D scene, got {len(v)}")
                continue
            if isinstance(v, (int, float)) and not isinstance(v, bool) or "choices" in meta or "words" in meta:
                message = value_error(key, v, meta)
                if message:
                    raise SceneError(message)
    found = combination_error(scene)
    if found:
        raise SceneError(found[1])


def combination_error(scene: "Scene") -> tuple[str, str] | None:
    """A rule between values (each fine alone): (the key to point at, the message), or None. The
    loader points at the key in the file; check_values says it for a scene built in Python."""
    r = scene.render
    if r.noise > 0 and scene.fractal.dim == 2:
        return "render.noise", "render.noise (adaptive sampling) is for 3D and 4D scenes; a 2D frame uses render.aa"
    if r.noise > 0 and r.min_samples > r.max_samples:
        return "render.min_samples", (f"render.min_samples ({r.min_samples}) must not exceed render.max_samples "
                                      f"({r.max_samples})")
    if r.noise > 0 and r.shutter > 0 and scene.fractal.dim >= 3:
        # a pixel may stop after its first round: that round has to see the whole shutter
        if r.time_samples > r.min_samples:
            return "render.time_samples", (
                f"render.time_samples = {r.time_samples} with adaptive sampling: a pixel that stops after its first "
                f"round (render.min_samples = {r.min_samples}) would see only part of the shutter; use at most "
                f"{r.min_samples} time strata, or raise min_samples")
        if r.min_samples == 1:
            return "render.min_samples", (
                "render.min_samples = 1 with render.shutter > 0: a pixel that stops after one sample sees one "
                "time, so motion blur would be lost; use min_samples >= 2 (its time strata) or shutter = 0")
    if r.noise == 0 and r.time_samples > r.aa * r.aa:
        return "render.time_samples", (
            f"render.time_samples = {r.time_samples} needs as many samples per pixel: render.aa = {r.aa} "
            f"gives {r.aa * r.aa} (each sample sees one time; raise aa or lower time_samples)")
    if scene.fractal.dim == 2 and scene.output.view not in ("", "clbox"):
        return "output.view", ("output.view (an OpenColorIO view of scene-linear light) is for 3D and 4D scenes; "
                               "a 2D frame's colours are display colours already")
    if r.denoise and scene.fractal.dim == 2:
        return "render.denoise", "render.denoise (Open Image Denoise on scene-linear light) is for 3D and 4D scenes"
    if scene.shading.bloom > 0 and scene.fractal.dim == 2:
        return "shading.bloom", ("shading.bloom (a glow of scene-linear light beyond bloom_threshold) is for 3D "
                                 "and 4D scenes; a 2D frame's colours are display colours already")
    cam = scene.camera
    if cam.focus_point and scene.fractal.dim >= 3:
        if cam.focus_distance > 0:
            return "camera.focus_point", ("camera.focus_point and camera.focus_distance both say where the lens "
                                          "focuses: set one of them (focus_distance = 0 with a focus_point)")
        if focus_depth(scene) <= 0:
            return "camera.focus_point", (f"camera.focus_point {list(cam.focus_point)} is behind the camera "
                                          f"(seen from camera.eye looking at camera.target)")
    out = scene.output
    if out.view not in ("", "clbox") and scene.fractal.dim >= 3:  # the config, display and view exist
        from ..errors import RenderError
        from ..output.view import resolve_view

        try:
            resolve_view(out.view, out.display, out.ocio)
        except RenderError as err:
            return "output.view", str(err)
    found = stereo_error(scene)
    if found:
        return found
    if scene.fractal.dim >= 3 and scene.camera.projection == "equirect" and cam.stereo not in STEREO_PACKED \
            and r.width != 2 * r.height:
        return "camera.projection", (
            f"camera.projection = \"equirect\" covers 360 x 180 degrees: render.width must be 2 x "
            f"render.height, got {r.width}x{r.height} (e.g. {2 * r.height}x{r.height})")
    return None


def focus_depth(scene: "Scene") -> float:
    """How far camera.focus_point is: along the view axis (perspective: the plane the thin lens keeps
    sharp), from the eye for fisheye and equirect (their sharp sphere)."""
    cam = scene.camera
    eye = [float(v) for v in cam.eye]
    d = [float(p) - e for p, e in zip(cam.focus_point, eye)]
    if cam.projection != "perspective":
        return math.sqrt(sum(v * v for v in d))
    f = [float(t) - e for t, e in zip(cam.target, eye)]
    n = math.sqrt(sum(v * v for v in f)) or 1.0
    return sum(a * b for a, b in zip(d, f)) / n


def vector_for_dim(values, dim: int) -> tuple[float, ...]:
    """A "dim"-length vector for the scene's dimension: a 3-component default is padded with zeros
    (4D) or truncated (2D)."""
    v = tuple(float(x) for x in values)
    return (v + (0.0,) * dim)[:dim]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj


def scene_hash(scene: Scene) -> str:
    """sha256 of the scene's full resolved values (canonical JSON, sorted keys)."""
    text = json.dumps(scene.to_dict(), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def from_dict(data: Mapping[str, Any]) -> Scene:
    """A Scene from a nested mapping of already-validated values (no checks: use the loader for files)."""
    top: dict[str, Any] = {}
    for key, value in data.items():
        if key in SECTIONS:
            cls = SECTIONS[key]
            top[key] = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})
        elif key == "params":
            top[key] = {k: float(v) for k, v in value.items()}
        else:
            top[key] = value
    return Scene(**top)
