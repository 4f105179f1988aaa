"""Writing render passes to image files (and reading them back) through OpenImageIO.

Why this layer exists: OIIO is easy to misuse in ways that silently corrupt output (it writes float
data to PNG without a transfer function, premultiplies PNG alpha unless told otherwise, segfaults on
2-D arrays, and reports failures through boolean returns). Everything that touches image files goes
through here so those rules live in one place, every file carries the parameters that made it, and a
crash never leaves a half-written file under the final name.

Formats: ``.exr`` holds the beauty (half RGBA) plus every data pass as float channels; ``.png``,
``.tif``/``.tiff`` and ``.jpg``/``.jpeg`` hold the sRGB-encoded picture only.

Given a ``beauty`` pass (3D renders: scene-linear light, premultiplied, alpha = coverage), an EXR's
R, G, B, A are the beauty and the picture (``RGBA``, the view's display colour) goes to the layer
``display``; colour layers take R, G, B channel names (``display.R``, ``background.G``, ``albedo.B``),
vectors X, Y, Z (``N.X``, ``P.Z``), as Nuke and Blender read them.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import shutil
import tempfile
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RenderError
from ..fsutil import make_public
from .colour import THREAD_NAME as COLOUR_THREAD
from .colour import dequantise, quantise_rgba, srgb_decode, to_display
from .colour import pool as colour_pool

# The OpenImageIO module (untyped here, see pyproject.toml), imported on first use (_require_oiio): the
# commands that write no image (shape check, devices, estimate) do not load its libraries (~35 ms), and
# a missing OIIO is a RenderError the CLI reports, not an ImportError at start-up.
_OIIO: Any = None

__all__ = [
    "SUPPORTED_EXTENSIONS",
    "write_image",
    "read_image",
    "read_metadata",
    "file_checksum",
    "image_info",
    "read_display",
]

# extension -> format family
_FORMATS = {".exr": "exr", ".png": "png", ".tif": "tiff", ".tiff": "tiff", ".jpg": "jpeg", ".jpeg": "jpeg"}
SUPPORTED_EXTENSIONS = tuple(_FORMATS)

# allowed bit depths per family, default first
_BITS = {"exr": (16, 32), "png": (8, 16), "tiff": (16, 8), "jpeg": (8,)}

_COMPONENTS = ("X", "Y", "Z", "W")
_BEAUTY = ("R", "G", "B", "A")
# passes that hold colour: R, G, B channel names and half floats in EXR (like the beauty)
COLOUR_PASSES = ("display", "background", "albedo", "noisy")
DISPLAY_LAYER = "display"  # where an EXR with a scene-linear beauty keeps the picture
# CIE xy of the Rec.709 / sRGB primaries and D65 white: red, green, blue, white
_REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)
_LINEAR_CS = "lin_rec709_scene"
_SRGB_CS = "srgb_rec709_scene"
_PARAMS_ATTR = "clbox:params"


# --------------------------------------------------------------------------------------------- utils

def _require_oiio():
    global _OIIO
    if _OIIO is None:
        try:
            import OpenImageIO
        except ImportError:  # pragma: no cover - exercised only on broken installs
            raise RenderError("OpenImageIO is not installed; cannot read or write images "
                              "(pip install OpenImageIO)") from None
        _OIIO = OpenImageIO
    return _OIIO


def _format_of(path: Path) -> str:
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        shown = path.suffix or "(none)"
        raise RenderError(
            f"{path}: unsupported image extension {shown}; supported: {', '.join(SUPPORTED_EXTENSIONS)}"
        )
    return fmt


def check_output(path, bits: int | None = None) -> str:
    """The format of an output path, or the error its write would give (extension, bit depth), so a
    caller can refuse it before rendering or creating any folder."""
    path = Path(path)
    if "\x00" in str(path):
        raise RenderError(f"{str(path)!r}: a file name cannot contain a NUL character")
    fmt = _format_of(path)
    if bits is not None and bits not in _BITS[fmt]:
        raise RenderError(
            f"{path}: {fmt.upper()} supports {' or '.join(str(b) for b in sorted(_BITS[fmt]))}-bit output, not {bits}"
        )
    return fmt


def _oiio_error(obj=None) -> str:
    """The pending OIIO error text (object first, then global), or a placeholder."""
    text = ""
    if obj is not None:
        try:
            text = obj.geterror()
        except Exception:  # pragma: no cover
            text = ""
    if not text and _OIIO is not None:
        text = _OIIO.geterror()
    return text.strip() or "no error text from OpenImageIO"


def _fsync_file(path: Path) -> None:
    """Flush a closed file to disk so the rename below publishes complete bytes even after a crash."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    """Best-effort: persist the rename itself (not supported on every platform/filesystem)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _check_folder(path: Path) -> None:
    """Fail before creating anything when the destination folder cannot take the file."""
    folder = path.parent
    if not folder.exists():
        raise RenderError(f"{path}: folder {folder} does not exist")
    if not folder.is_dir():
        raise RenderError(f"{path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RenderError(f"{path}: folder {folder} is not writable")
    if path.is_dir():
        raise RenderError(f"{path}: is a folder, not an image file")


def _describe_oserror(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "disk full (no space left on device)"
    if exc.errno == errno.EDQUOT:
        return "disk quota exceeded"
    return exc.strerror or str(exc)


# ------------------------------------------------------------------------------------------ passes

def _as_beauty(passes: Mapping[str, np.ndarray], path: Path) -> np.ndarray:
    if "RGBA" not in passes:
        raise RenderError(f"{path}: passes must include 'RGBA' (got {', '.join(passes) or 'none'})")
    rgba = np.asarray(passes["RGBA"])
    if rgba.ndim != 3 or rgba.shape[2] != 4:
        raise RenderError(f"{path}: pass 'RGBA' must have shape (H, W, 4), got {rgba.shape}")
    if rgba.shape[0] == 0 or rgba.shape[1] == 0:
        raise RenderError(f"{path}: image is empty ({rgba.shape[1]}x{rgba.shape[0]})")
    return np.ascontiguousarray(rgba, dtype=np.float32)


def _data_passes(passes: Mapping[str, np.ndarray], height: int, width: int, path: Path):
    """[(name, channel names, (H, W, k) float32)] for every non-beauty pass, in caller order."""
    result = []
    linear = "beauty" in passes
    for name, value in passes.items():
        if name == "beauty" or (name == "RGBA" and not linear):
            continue
        if name == "RGBA":  # the picture beside a scene-linear beauty: the display layer, colour only
            value, name = np.asarray(value)[..., :3], DISPLAY_LAYER
        if not isinstance(name, str) or not name or "." in name or name in _BEAUTY:
            raise RenderError(
                f"{path}: invalid pass name {name!r} (non-empty, no '.', not one of R, G, B, A)"
            )
        arr = np.asarray(value)
        if arr.ndim == 2:
            arr = arr[:, :, None]
        if arr.ndim != 3 or arr.shape[:2] != (height, width) or not 1 <= arr.shape[2] <= len(_COMPONENTS):
            raise RenderError(
                f"{path}: pass {name!r} must have shape ({height}, {width}) or ({height}, {width}, 1..4), "
                f"got {np.shape(value)}"
            )
        k = arr.shape[2]
        parts = _BEAUTY if name in COLOUR_PASSES else _COMPONENTS
        names = (name,) if k == 1 else tuple(f"{name}.{c}" for c in parts[:k])
        result.append((name, names, arr.astype(np.float32, copy=False)))
    return result


def _metadata_json(metadata: Mapping | None, path: Path) -> tuple[str, str]:
    metadata = dict(metadata or {})
    try:
        text = json.dumps(metadata, ensure_ascii=False)
    except (TypeError, ValueError) as exc:
        raise RenderError(f"{path}: metadata is not JSON-serialisable: {exc}") from exc
    version = metadata.get("clbox_version", "unknown")
    return text, f"clbox {version}"


# How PNG files are compressed: zlib level 2 and, for each row, the better of two filters (none, up)
# instead of OIIO's (libpng's) level 6 trying all five filters on every row; the encoder is most of a
# still's write time. Measured on 1280x720 renders (OIIO 3.2.2, encoder CPU ms, median of 5), against
# the level 4 with every filter used before: Fig. 3c diffuse 102 -> 57 ms (+5.0% bytes), Fig. 3c full
# 87 -> 50 (+3.8%), Fig. 3d 70 -> 40 (+4.7%), Fig. 3b 2D 98 -> 54 (-5.0%), Fig. 5a 88 -> 54 (+9.0%);
# 11 images with the docs' strips and contact sheet: 804 -> 452 ms, +3.3% bytes in all (level 6 with
# every filter: 1412 ms, -1.5%). Up alone is faster again but costs +45% on a 2D strip; the pixels
# never change.
_PNG_LEVEL = 2
_PNG_FILTERS = 0x08 | 0x20  # libpng's PNG_FILTER_NONE | PNG_FILTER_UP

_STRIP_PIXELS = 1 << 20  # a bound on one conversion strip (jobs.preflight budgets memory for strips this large)
_PIPE_PIXELS = (1 << 16) // 3  # pixels per strip handed to the encoder: one colour block of RGB values


def _strips(height: int, width: int) -> list[tuple[int, int]]:
    rows = max(1, min(_STRIP_PIXELS, _PIPE_PIXELS) // max(width, 1))
    return [(y0, min(height, y0 + rows)) for y0 in range(0, height, rows)]


def _encode_integer(rgba: np.ndarray, dtype) -> np.ndarray:
    """Linear float RGBA -> sRGB-encoded integer RGBA (alpha is coverage, never gamma-encoded), in
    row strips shared by the colour threads, written straight into the integer image: a 7680x4320
    still needs the integer image and a few cache-sized temporaries, not float64 copies of the
    frame. Element-wise, so the result is the same as in one piece."""
    pixels = _IntegerPixels(rgba, dtype)
    for _ in pixels.strips():
        pass
    return pixels.out


class _IntegerPixels:
    """A PNG/TIFF image's integer pixels, converted strip by strip on the colour threads ahead of the
    encoder (which releases the GIL), so the conversion overlaps the compression of earlier strips."""

    def __init__(self, rgba: np.ndarray, dtype):
        self.rgba = rgba
        self.out = np.empty(rgba.shape[:2] + (4,), dtype=dtype)
        self.shape = self.out.shape
        self.dtype = self.out.dtype

    def strips(self):
        """(y0, y1, out[y0:y1]) in order, each once its conversion is done."""
        strips = _strips(*self.shape[:2])
        if threading.current_thread().name.startswith(COLOUR_THREAD):  # never wait on the pool from inside it
            for y0, y1 in strips:
                quantise_rgba(self.rgba, self.out, y0, y1)
                yield y0, y1, self.out[y0:y1]
            return
        pool = colour_pool()
        futures = [pool.submit(quantise_rgba, self.rgba, self.out, y0, y1) for y0, y1 in strips]
        try:
            for (y0, y1), fut in zip(strips, futures):
                fut.result()
                yield y0, y1, self.out[y0:y1]
        finally:  # an encoder that stopped early leaves no strip queued behind it
            for fut in futures:
                fut.cancel()


def _beauty_pass(passes: Mapping[str, np.ndarray], rgba: np.ndarray, path: Path) -> np.ndarray:
    """What an EXR's R, G, B, A hold: the scene-linear ``beauty`` if there is one, else the picture."""
    if "beauty" not in passes:
        return rgba
    beauty = np.asarray(passes["beauty"])
    if beauty.shape != rgba.shape:
        raise RenderError(f"{path}: pass 'beauty' must have the shape of 'RGBA' {rgba.shape}, got {beauty.shape}")
    return np.ascontiguousarray(beauty, dtype=np.float32)


def _header_attribute(spec, name: str, kind: str, value, path: Path) -> None:
    """One standard EXR header attribute (worldToCamera, framesPerSecond, ...) of a neutral kind:
    "matrix" (16 floats, Imath's row-vector order), "rational" (n, d), "timecode" (SMPTE BCD, user bits),
    "float", "string"."""
    io = _require_oiio()
    types = {"matrix": io.TypeMatrix, "rational": io.TypeRational, "timecode": io.TypeTimeCode,
             "float": io.TypeFloat, "string": io.TypeString}
    if kind not in types:
        raise RenderError(f"{path}: header attribute {name!r} has an unknown kind {kind!r}")
    if kind in ("matrix", "rational", "timecode"):
        value = tuple(float(v) for v in value) if kind == "matrix" else tuple(int(v) for v in value)
    spec.attribute(name, types[kind], value)


def _build(path: Path, fmt: str, passes, metadata, bits, compression, header=None):
    """(ImageSpec, pixels) for one file: a C-contiguous (H, W, C) array, or for PNG/TIFF the
    _IntegerPixels that _encode converts while it writes. All validation happens here."""
    io = _require_oiio()
    rgba = _as_beauty(passes, path)
    height, width = rgba.shape[:2]
    allowed = _BITS[fmt]
    if bits is None:
        bits = allowed[0]
    if bits not in allowed:
        raise RenderError(
            f"{path}: {fmt.upper()} supports {' or '.join(str(b) for b in sorted(allowed))}-bit output, not {bits}"
        )
    params, software = _metadata_json(metadata, path)

    names: Sequence[str]
    pixels: np.ndarray | _IntegerPixels
    if fmt == "exr":
        data = _data_passes(passes, height, width, path)
        names = list(_BEAUTY)
        beauty_type = "half" if bits == 16 else "float"
        formats = [beauty_type] * 4
        arrays = [_beauty_pass(passes, rgba, path)]
        for name, chans, arr in data:
            names.extend(chans)
            formats.extend([beauty_type if name in COLOUR_PASSES else "float"] * len(chans))
            arrays.append(arr)
        pixels = np.ascontiguousarray(np.concatenate(arrays, axis=2), dtype=np.float32)
        spec = io.ImageSpec(width, height, len(names), "float")
        spec.channelnames = tuple(names)
        spec.channelformats = tuple(io.TypeDesc(t) for t in formats)
        spec.alpha_channel = 3
        if "Z" in names:
            spec.z_channel = names.index("Z")
        spec.attribute("compression", compression or "zip")
        spec.attribute("oiio:ColorSpace", _LINEAR_CS)
        spec.attribute("chromaticities", io.TypeDesc("float[8]"), _REC709_CHROMATICITIES)
        for name, (kind, value) in (header or {}).items():
            _header_attribute(spec, name, kind, value, path)
    else:
        dtype = np.uint8 if bits == 8 else np.uint16
        if fmt == "jpeg":
            # No alpha in JPEG: composite over black like videos and sheets, so previews agree.
            pixels = np.ascontiguousarray(to_display(rgba, dtype=dtype))
            names = ("R", "G", "B")
        else:
            pixels = _IntegerPixels(rgba, dtype)  # converted while the file is encoded
            names = _BEAUTY
        spec = io.ImageSpec(width, height, len(names), "uint8" if bits == 8 else "uint16")
        spec.channelnames = tuple(names)
        if len(names) == 4:
            spec.alpha_channel = 3
            # Our alpha is straight; without this OIIO would un-premultiply PNG/TIFF colour.
            spec.attribute("oiio:UnassociatedAlpha", 1)
        if fmt != "png":
            # A PNG's colour space goes unnamed: OIIO's PNG writer takes that as sRGB and writes the same
            # sRGB/gAMA/cHRM chunks, the same bytes (a test holds it), while naming it makes OIIO load its
            # colour configuration first (~33 ms, most of a still's write after the encoder).
            spec.attribute("oiio:ColorSpace", _SRGB_CS)
        if compression:
            spec.attribute("compression", compression)
        if fmt == "png":
            spec.attribute("png:compressionLevel", _PNG_LEVEL)
            spec.attribute("png:filter", _PNG_FILTERS)
        if fmt in ("tiff", "jpeg"):
            spec.attribute("ImageDescription", params)  # TIFF drops custom attributes
    spec.attribute(_PARAMS_ATTR, params)
    spec.attribute("Software", software)
    # OIIO stamps EXR and TIFF headers with the time of writing unless DateTime is set; an empty value
    # leaves it out, so the same frame written twice has the same bytes (`clbox verify`, the manifest's
    # checksums). When a frame was rendered is in the manifest.
    spec.attribute("DateTime", "")
    return spec, pixels


def _encode(tmp: Path, target: str, spec, pixels) -> None:
    """Encode one complete file to ``target`` with OIIO (the plugin chosen by ``tmp``'s extension),
    checking every step (OIIO reports failure by return value). ``pixels``: a C-contiguous array, or
    _IntegerPixels, written in row strips as they are converted (the same bytes as one write).

    Messages name no path: the caller prefixes the final one, which is what the user asked for."""
    io = _require_oiio()
    out = io.ImageOutput.create(str(tmp))
    if out is None:
        raise RenderError(f"OpenImageIO has no writer for this file: {_oiio_error()}")
    if not out.open(target, spec):
        raise RenderError(f"could not open for writing: {_oiio_error(out)}")
    try:
        if isinstance(pixels, _IntegerPixels):
            for y0, y1, strip in pixels.strips():
                if not out.write_scanlines(y0, y1, 0, strip):
                    raise RenderError(f"could not write pixels: {_oiio_error(out)}")
        elif not out.write_image(pixels):
            raise RenderError(f"could not write pixels: {_oiio_error(out)}")
    finally:
        closed = out.close()
    if not closed:
        raise RenderError(f"could not finish writing: {_oiio_error(out)}")


@contextlib.contextmanager
def _memory_file():
    """The path of an anonymous in-memory file (a Linux memfd), or None where there is none."""
    try:
        fd = os.memfd_create("clbox-image")
    except (AttributeError, OSError):
        yield None
        return
    try:
        path = f"/proc/self/fd/{fd}"
        yield path if os.path.exists(path) else None
    finally:
        os.close(fd)


def _write_pixels(tmp: Path, spec, pixels) -> None:
    """Write one complete file to ``tmp``.

    OIIO's buffered writes ignore a full disk (write and close still succeed and leave a truncated
    file), so where possible it encodes in memory and Python, whose writes raise on ENOSPC, copies
    the bytes to ``tmp``. Without a memfd OIIO writes ``tmp`` directly."""
    with _memory_file() as memory:
        if memory is None:
            _encode(tmp, str(tmp), spec, pixels)
        else:
            _encode(tmp, memory, spec, pixels)
            shutil.copyfile(memory, tmp)


# ------------------------------------------------------------------------------------------- write

def _temp_beside(path: Path) -> Path:
    """An empty temporary file in ``path``'s folder, named after it: the file is written there and renamed
    over ``path`` once complete. The name keeps the real extension: OIIO chooses the plugin from it."""
    try:
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=path.suffix, dir=path.parent)
    except OSError as exc:
        raise RenderError(f"{path}: cannot create a file in {path.parent}: {_describe_oserror(exc)}") from exc
    os.close(fd)
    return Path(name)


def write_image(
    path,
    passes: Mapping[str, np.ndarray],
    metadata: Mapping | None = None,
    *,
    bits: int | None = None,
    compression: str | None = None,
    header: Mapping[str, tuple[str, Any]] | None = None,
) -> Path:
    """Write render passes to ``path`` atomically and return the final path.

    ``passes["RGBA"]`` is the picture: float (H, W, 4) linear colour with straight alpha. EXR stores it
    as half R,G,B,A (``bits=32`` for float) as-is, or, given ``passes["beauty"]`` (scene-linear,
    premultiplied), stores the beauty there and the picture as the ``display`` layer; every other pass
    as float channels ``name`` or ``name.X``..``name.W`` (colour passes half ``name.R``..``name.B``).
    ``header``: standard EXR attributes, ``{name: (kind, value)}`` (see ``_header_attribute``), e.g.
    ``worldToCamera``; EXR only. PNG (8/16-bit, default 8), TIFF (16/8, default 16)
    and JPEG (8, RGB composited over black) store only the sRGB-encoded picture. ``metadata`` is
    stored as JSON in ``clbox:params`` (and ``ImageDescription`` for TIFF/JPEG), with ``Software``
    set from ``metadata["clbox_version"]``. The file appears under its name only once complete.
    """
    path = Path(path)
    fmt = _format_of(path)
    spec, pixels = _build(path, fmt, passes, metadata, bits, compression, header)
    _check_folder(path)

    tmp = _temp_beside(path)
    try:
        _write_pixels(tmp, spec, pixels)
        _fsync_file(tmp)
        make_public(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        except OSError:  # pragma: no cover - nothing more we can do
            pass
        if isinstance(exc, RenderError):
            raise RenderError(f"{path}: {exc}") from exc
        if isinstance(exc, OSError):
            raise RenderError(f"{path}: could not write: {_describe_oserror(exc)}") from exc
        if isinstance(exc, Exception):
            raise RenderError(f"{path}: could not write: {exc}") from exc
        raise  # KeyboardInterrupt and friends keep their meaning, but leave no temp file
    _fsync_dir(path.parent)
    return path


# -------------------------------------------------------------------------------------------- read

def _open(path: Path):
    io = _require_oiio()
    if not path.exists():
        raise RenderError(f"{path}: no such file")
    if path.is_dir():
        raise RenderError(f"{path}: is a folder, not an image file")
    config = io.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # give back straight alpha, as written
    inp = io.ImageInput.open(str(path), config)
    if inp is None:
        raise RenderError(f"{path}: cannot read image: {_oiio_error()}")
    return inp


def _group_channels(names, pixels: np.ndarray) -> dict[str, np.ndarray]:
    """Reassemble ``name`` / ``name.X``.. channels into passes, in file order of first appearance."""
    groups: dict[str, list[tuple[str, int]]] = {}
    for index, name in enumerate(names):
        if name in _BEAUTY:
            continue
        prefix, dot, suffix = name.rpartition(".")
        if not dot:
            prefix, suffix = name, ""
        groups.setdefault(prefix, []).append((suffix, index))
    result = {}
    for prefix, members in groups.items():
        if len(members) == 1 and members[0][0] == "":
            result[prefix] = np.ascontiguousarray(pixels[:, :, members[0][1]])
            continue
        if all(s in _COMPONENTS for s, _ in members):
            members = sorted(members, key=lambda m: _COMPONENTS.index(m[0]))
        elif all(s in _BEAUTY for s, _ in members):
            members = sorted(members, key=lambda m: _BEAUTY.index(m[0]))
        if any(s == "" for s, _ in members):  # 'foo' and 'foo.X' both present: keep them apart
            for s, i in members:
                result[f"{prefix}.{s}" if s else prefix] = np.ascontiguousarray(pixels[:, :, i])
            continue
        result[prefix] = np.ascontiguousarray(pixels[:, :, [i for _, i in members]])
    return result


def _beauty_from(names, values: np.ndarray, encoded: bool) -> np.ndarray:
    """(H, W, 4) linear straight RGBA from whatever colour channels a file has."""
    h, w = values.shape[:2]
    index = {n: i for i, n in enumerate(names)}
    nch = len(names)
    if all(c in index for c in "RGB"):
        rgb = values[:, :, [index["R"], index["G"], index["B"]]]
    elif "Y" in index:
        rgb = np.repeat(values[:, :, index["Y"]][:, :, None], 3, axis=2)
    elif nch in (1, 2):  # grey / grey+alpha files
        rgb = np.repeat(values[:, :, :1], 3, axis=2)
    elif nch >= 3:
        rgb = values[:, :, :3]
    else:  # pragma: no cover
        rgb = np.zeros((h, w, 3), np.float32)
    if "A" in index:
        alpha = values[:, :, index["A"]]
    elif nch == 2:
        alpha = values[:, :, 1]
    else:
        alpha = np.ones((h, w), np.float32)
    if encoded:
        rgb = srgb_decode(rgb)
    out = np.empty((h, w, 4), np.float32)
    out[:, :, :3] = rgb
    out[:, :, 3] = alpha
    return out


def read_image(path) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_image` (or any RGB(A) image) back into passes.

    Returns ``"RGBA"``, the picture, as float32 (H, W, 4) linear with straight alpha (8/16-bit files are
    sRGB decoded; files without alpha get 1) and, for EXR, every data pass as float32 (H, W) or (H, W, k);
    an EXR with a ``display`` layer gives that as RGBA and its R, G, B, A as ``beauty``.
    """
    path = Path(path)
    inp = _open(path)
    try:
        spec = inp.spec()
        names = list(spec.channelnames)
        base = str(spec.format)
        integer = base in ("uint8", "uint16")
        pixels = inp.read_image(0, 0, 0, spec.nchannels, base if integer else "float")
        if pixels is None:
            raise RenderError(f"{path}: cannot read pixels: {_oiio_error(inp)}")
        colourspace = str(spec.getattribute("oiio:ColorSpace") or "")
    finally:
        inp.close()
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim == 4:  # volumes/deep: only the first slice is meaningful here
        pixels = pixels[0]
    values = dequantise(pixels)
    encoded = integer and not colourspace.lower().startswith("lin")
    result = {"RGBA": _beauty_from(names, values, encoded)}
    if not integer:
        result.update(_group_channels(names, values))
    display = result.pop(DISPLAY_LAYER, None)
    if display is not None and display.ndim == 3 and display.shape[2] == 3:
        # a scene-linear EXR: R, G, B, A are the beauty, the picture is the display layer
        result["beauty"] = result["RGBA"]
        picture = np.ones(display.shape[:2] + (4,), np.float32)
        picture[..., :3] = display
        result["RGBA"] = picture
    return result


def image_info(path) -> dict:
    """Size and storage of an image without reading pixels: lets callers plan (e.g. video bit depth)."""
    path = Path(path)
    inp = _open(path)
    try:
        spec = inp.spec()
        base = str(spec.format)
        info = {
            "width": spec.width,
            "height": spec.height,
            "channels": list(spec.channelnames),
            "format": base,
            "bits": {"uint8": 8, "uint16": 16, "half": 16, "float": 32}.get(base, 32),
            "integer": base in ("uint8", "uint16"),
        }
    finally:
        inp.close()
    return info


def read_display(path, *, dtype=np.uint8, background=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Display-referred sRGB RGB (H, W, 3) of any supported file, as videos and sheets show it.

    Opaque 8/16-bit files whose depth matches ``dtype`` are passed through untouched (no decode and
    re-encode round trip); everything else goes through :func:`read_image` and ``to_display``.
    """
    path = Path(path)
    dtype = np.dtype(dtype)
    inp = _open(path)
    try:
        spec = inp.spec()
        base = str(spec.format)
        names = list(spec.channelnames)
        colourspace = str(spec.getattribute("oiio:ColorSpace") or "").lower()
        direct = (
            base == dtype.name
            and not colourspace.startswith("lin")
            and all(c in names for c in "RGB")
        )
        pixels = None
        if direct:
            pixels = inp.read_image(0, 0, 0, spec.nchannels, base)
            if pixels is None:
                raise RenderError(f"{path}: cannot read pixels: {_oiio_error(inp)}")
    finally:
        inp.close()
    if pixels is not None:
        pixels = np.asarray(pixels)
        if pixels.ndim == 2:
            pixels = pixels[:, :, None]
        alpha_opaque = "A" not in names or bool(np.all(pixels[:, :, names.index("A")] == np.iinfo(dtype).max))
        if alpha_opaque:
            return np.ascontiguousarray(pixels[:, :, [names.index(c) for c in "RGB"]])
    return to_display(read_image(path)["RGBA"], dtype=dtype, background=background)


def read_metadata(path) -> dict:
    """The clbox parameters stored in an image (``clbox:params``, else ``ImageDescription``), or {}."""
    path = Path(path)
    inp = _open(path)
    try:
        spec = inp.spec()
        params = spec.getattribute(_PARAMS_ATTR)
        description = spec.getattribute("ImageDescription")
    finally:
        inp.close()
    if params:
        try:
            value = json.loads(params)
        except ValueError as exc:
            raise RenderError(f"{path}: {_PARAMS_ATTR} metadata is not valid JSON: {exc}") from exc
        if not isinstance(value, dict):
            raise RenderError(f"{path}: {_PARAMS_ATTR} metadata is not a JSON object")
        return value
    if description:
        try:  # another tool's free-text description is not an error, just not ours
            value = json.loads(description)
        except ValueError:
            return {}
        return value if isinstance(value, dict) else {}
    return {}


def file_checksum(path) -> str:
    """sha256 hex digest of the file bytes: lets the animation manifest detect changed frames."""
    path = Path(path)
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except FileNotFoundError as exc:
        raise RenderError(f"{path}: no such file") from exc
    except OSError as exc:
        raise RenderError(f"{path}: cannot read: {_describe_oserror(exc)}") from exc
    return digest.hexdigest()


# ------------------------------------------------------------------------------ pictures in memory

def picture_rgba8(rgba: np.ndarray) -> bytes:
    """Linear straight RGBA (H, W, 4) -> its picture's 8-bit RGBA, row after row, unencoded: the same
    values a written PNG holds (``quantise_rgba``). The studio's settled picture on a local connection,
    where 2 MB needs no encoder (a 960x540 PNG took 30-50 ms to encode, and the page's decode more)."""
    height, width = rgba.shape[:2]
    pixels = np.empty((height, width, 4), dtype=np.uint8)
    quantise_rgba(rgba, pixels)
    return pixels.tobytes()


def encode_picture(rgba: np.ndarray, fmt: str = "png", quality: int = 70) -> bytes:
    """Linear straight RGBA (H, W, 4) -> the bytes of a PNG or JPEG of its picture, as a display file of
    that format holds it: the same 8-bit values a written PNG has (``quantise_rgba``; alpha dropped for
    JPEG, composited over black as in written JPEGs). For the studio's live view, which sends pictures
    to a page rather than to files; encoded by OpenImageIO into an anonymous in-memory file."""
    if fmt not in ("png", "jpeg"):
        raise RenderError(f"encode_picture: format must be png or jpeg, got {fmt!r}")
    io = _require_oiio()
    height, width = rgba.shape[:2]
    if fmt == "jpeg":
        pixels = np.ascontiguousarray(to_display(rgba, dtype=np.uint8))
        spec = io.ImageSpec(width, height, 3, "uint8")
        spec.attribute("compression", f"jpeg:{int(min(max(quality, 1), 100))}")
    else:
        pixels = np.empty((height, width, 4), dtype=np.uint8)
        quantise_rgba(rgba, pixels)
        pixels = np.ascontiguousarray(pixels[..., :3])  # the picture is opaque: RGB is all a view shows
        spec = io.ImageSpec(width, height, 3, "uint8")
        spec.attribute("png:compressionLevel", 1)  # loopback is fast; the encoder's time is the cost
    with _memory_file() as memory:
        if memory is not None:
            _encode(Path(f"picture.{'jpg' if fmt == 'jpeg' else 'png'}"), memory, spec, pixels)
            with open(memory, "rb") as fh:
                return fh.read()
    with tempfile.TemporaryDirectory(prefix="clbox-picture-") as folder:  # no memfd on this system
        path = Path(folder) / f"picture.{'jpg' if fmt == 'jpeg' else 'png'}"
        _encode(path, str(path), spec, pixels)
        return path.read_bytes()


# ------------------------------------------------------------------------------- streamed writing

class StreamedImage:
    """One image file written strip by strip, top to bottom, as a poster's strips finish rendering:
    memory is a strip's pixels, not the frame's. The file is what ``write_image`` writes for the whole
    frame's passes (the same spec, metadata and scanlines; a test compares the bytes), under a temporary
    name until ``close`` renames it into place; ``abort`` (or an exception in a ``with``) leaves nothing.

        with StreamedImage(path, width, height, metadata, bits=8) as image:
            for y0 in range(0, height, rows):
                image.write(y0, passes_of_rows(y0, rows))      # {"RGBA": (rows, width, 4), ...}
    """

    def __init__(self, path, width: int, height: int, metadata: Mapping | None = None, *, bits: int | None = None,
                 compression: str | None = None, header: Mapping[str, tuple[str, Any]] | None = None):
        self.path = Path(path)
        self.fmt = _format_of(self.path)
        if self.fmt == "jpeg":  # libjpeg's whole-image writer: a JPEG is not written in strips here
            raise RenderError(f"{self.path}: a streamed still is written as EXR, PNG or TIFF, not JPEG")
        self.width, self.height = int(width), int(height)
        self.args = (metadata, bits, compression, header)
        self.next_row = 0
        self._out: Any = None
        self._tmp: Path | None = None

    def __enter__(self) -> "StreamedImage":
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()

    def _open(self, spec) -> None:
        io = _require_oiio()
        _check_folder(self.path)
        # Straight into the file (a poster's encoded bytes can be GiB: not kept in memory, as write_image
        # keeps a frame's); OIIO's buffered writes ignore a full disk, so close() reads the last row back.
        self._tmp = _temp_beside(self.path)
        out = io.ImageOutput.create(str(self._tmp))
        if out is None:
            raise RenderError(f"{self.path}: OpenImageIO has no writer for this file: {_oiio_error()}")
        spec.height = spec.full_height = self.height
        if not out.open(str(self._tmp), spec):
            raise RenderError(f"{self.path}: could not open for writing: {_oiio_error(out)}")
        self._out = out

    def write(self, y0: int, passes: Mapping[str, np.ndarray]) -> None:
        """The next rows (from ``y0``, which must follow the last strip): each pass (rows, width, ...)."""
        if y0 != self.next_row:
            raise RenderError(f"{self.path}: strips are written top to bottom: expected row {self.next_row}, "
                              f"got {y0}")
        rgba = passes.get("RGBA")
        if rgba is None or rgba.shape[1] != self.width or y0 + rgba.shape[0] > self.height:
            raise RenderError(f"{self.path}: a strip must be RGBA rows of width {self.width} within "
                              f"{self.height} rows")
        spec, pixels = _build(self.path, self.fmt, passes, *self.args)
        try:
            if self._out is None:
                self._open(spec)
            out = self._out
            if isinstance(pixels, _IntegerPixels):
                for a, b, strip in pixels.strips():
                    if not out.write_scanlines(y0 + a, y0 + b, 0, strip):
                        raise RenderError(f"could not write pixels: {_oiio_error(out)}")
            elif not out.write_scanlines(y0, y0 + rgba.shape[0], 0, pixels):
                raise RenderError(f"could not write pixels: {_oiio_error(out)}")
        except BaseException as exc:
            self.abort()
            if isinstance(exc, RenderError) and not str(exc).startswith(str(self.path)):
                raise RenderError(f"{self.path}: {exc}") from exc
            raise
        self.next_row = y0 + rgba.shape[0]

    def close(self) -> Path:
        """Finish the file and put it in place (all rows must have been written)."""
        if self.next_row != self.height or self._out is None or self._tmp is None:
            self.abort()
            raise RenderError(f"{self.path}: only {self.next_row} of {self.height} rows were written; nothing "
                              f"was kept")
        out, self._out = self._out, None
        try:
            if not out.close():
                raise RenderError(f"{self.path}: could not finish writing: {_oiio_error(out)}")
            _fsync_file(self._tmp)
            self._check_complete(self._tmp)
            make_public(self._tmp)
            os.replace(self._tmp, self.path)
        except BaseException as exc:
            self.abort()
            if isinstance(exc, OSError):
                raise RenderError(f"{self.path}: could not write: {_describe_oserror(exc)}") from exc
            raise
        self._tmp = None
        _fsync_dir(self.path.parent)
        return self.path

    def _check_complete(self, tmp: Path) -> None:
        """The written file reads back to its last row (a full disk leaves a truncated file that OIIO's
        writer reported as written)."""
        inp = _open(tmp)
        try:
            spec = inp.spec()
            last = inp.read_scanline(spec.height - 1, 0, "uint8") if spec.height == self.height else None
        finally:
            inp.close()
        if last is None:
            raise RenderError(f"{self.path}: the file written is incomplete (a full disk?): {_oiio_error(inp)}")

    def abort(self) -> None:
        """Drop the file being written: the final name is never touched."""
        if self._out is not None:
            out, self._out = self._out, None
            try:
                out.close()
            except Exception:  # pragma: no cover - the file is dropped anyway
                pass
        if self._tmp is not None:
            try:
                self._tmp.unlink()
            except OSError:
                pass
            self._tmp = None
