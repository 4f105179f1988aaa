"""Encoding rendered frame sequences to video with the ffmpeg binary that imageio-ffmpeg ships.

Why frames are decoded here and piped to ffmpeg as raw RGB rather than handed over as files: every
frame then goes through the same colour path as PNGs and contact sheets (linear EXR -> sRGB, straight
alpha composited over black), gaps and arbitrary start numbers need no image2 tricks or temporary
copies, and mixed formats or bit depths are handled in one place. The video is written to a
temporary name beside the output, its frame count verified, and only then renamed into place.
"""
from __future__ import annotations

import os
import re
import subprocess
import tempfile
from collections import deque
from pathlib import Path

import numpy as np

from ..errors import RenderError
from ..fsutil import make_public
from .images import _check_folder, image_info, read_display

__all__ = ["CODECS", "FRAME_EXTENSIONS", "encode_video", "find_sequence", "ffmpeg_exe"]

FRAME_EXTENSIONS = ("png", "exr", "tif", "tiff", "jpg", "jpeg")
_FRAME_RE = re.compile(r"^(?P<stem>.+)\.(?P<number>\d+)\.(?P<ext>[A-Za-z]+)$")

# codec -> the containers it may go in
CODECS = {
    "h264": (".mp4", ".mov", ".mkv"),
    "prores": (".mov",),
    "ffv1": (".mkv",),
}
_STDERR_TAIL = 20


def ffmpeg_exe() -> str:
    """Path of the bundled ffmpeg binary (RenderError if imageio-ffmpeg cannot provide one)."""
    try:
        import imageio_ffmpeg
    except ImportError as exc:  # pragma: no cover
        raise RenderError("imageio-ffmpeg is not installed; cannot encode video (pip install imageio-ffmpeg)") from exc
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception as exc:  # pragma: no cover - depends on the install
        raise RenderError(f"no ffmpeg binary available: {exc}") from exc


def find_sequence(folder, *, stem: str | None = None, ext: str | None = None) -> list[Path]:
    """The frame files ``<stem>.<digits>.<ext>`` in ``folder``, sorted by frame number.

    The folder must hold exactly one such sequence unless ``stem``/``ext`` pick one; hidden files
    (such as in-progress temporary writes) are ignored. Gaps in the numbering are allowed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RenderError(f"{folder}: no such folder")
    want_ext = ext.lower().lstrip(".") if ext else None
    groups: dict[tuple[str, str], list[tuple[int, Path]]] = {}
    for entry in folder.iterdir():
        if entry.name.startswith(".") or not entry.is_file():
            continue
        match = _FRAME_RE.match(entry.name)
        if not match:
            continue
        file_ext = match["ext"].lower()
        if file_ext not in FRAME_EXTENSIONS:
            continue
        if want_ext and file_ext != want_ext and {file_ext, want_ext} not in ({"tif", "tiff"}, {"jpg", "jpeg"}):
            continue
        if stem is not None and match["stem"] != stem:
            continue
        groups.setdefault((match["stem"], file_ext), []).append((int(match["number"]), entry))
    if not groups:
        what = f" named {stem}.<number>.<ext>" if stem else ""
        raise RenderError(
            f"{folder}: no frame files{what} (expected <stem>.<number>.<ext> with ext one of "
            f"{', '.join(FRAME_EXTENSIONS)})"
        )
    if len(groups) > 1:
        names = ", ".join(f"{s}.####.{e} ({len(v)} frames)" for (s, e), v in sorted(groups.items()))
        raise RenderError(f"{folder}: several frame sequences ({names}); choose one with stem=/ext= or pass a list")
    (found_stem, found_ext), frames = next(iter(groups.items()))
    frames.sort()
    for (a, pa), (b, pb) in zip(frames, frames[1:]):
        if a == b:
            raise RenderError(f"{folder}: frame {a} appears twice ({pa.name}, {pb.name})")
    return [p for _, p in frames]


def _frames_list(frames) -> list[Path]:
    if isinstance(frames, (str, os.PathLike)) and Path(frames).is_dir():
        return find_sequence(frames)
    if isinstance(frames, (str, os.PathLike)):
        what = "is a file; pass a folder or a list of frames" if Path(frames).exists() else "no such folder"
        raise RenderError(f"{frames}: {what}")
    paths = [Path(f) for f in frames]
    if not paths:
        raise RenderError("no frames to encode")
    for p in paths:
        if not p.is_file():
            raise RenderError(f"{p}: no such frame file")
    return paths


def _output_args(codec: str, ext: str, crf: int, deep: bool, width: int, height: int) -> list[str]:
    """ffmpeg arguments after the input for one codec; padding only where the pixel format needs it."""
    colour = ["-color_primaries", "bt709", "-color_trc", "iec61966-2-1", "-colorspace", "bt709"]
    if codec == "h264":
        pad_needed = width % 2 or height % 2
        vf = "scale=out_color_matrix=bt709:out_range=tv"
        if pad_needed:  # yuv420p subsamples both axes: libx264 refuses odd sizes
            vf = "pad=ceil(iw/2)*2:ceil(ih/2)*2," + vf
        args = ["-vf", vf, "-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", str(int(crf)), "-preset", "medium"]
        args += colour
        if ext in (".mp4", ".mov"):
            args += ["-movflags", "+faststart"]
        return args
    if codec == "prores":
        vf = "scale=out_color_matrix=bt709:out_range=tv"
        if width % 2:  # 4:2:2 subsamples horizontally
            vf = "pad=ceil(iw/2)*2:ih," + vf
        return ["-vf", vf, "-c:v", "prores_ks", "-profile:v", "3", "-vendor", "apl0",
                "-pix_fmt", "yuv422p10le"] + colour
    # ffv1: lossless RGB at the source depth, any size
    return ["-c:v", "ffv1", "-level", "3", "-g", "1", "-pix_fmt", "rgb48le" if deep else "bgr0",
            "-color_primaries", "bt709", "-color_trc", "iec61966-2-1", "-colorspace", "rgb"]


def _stderr_tail(path: Path) -> str:
    try:
        with open(path, errors="replace") as handle:
            lines = deque((line.rstrip() for line in handle), maxlen=_STDERR_TAIL)
    except OSError:
        return "(no ffmpeg output)"
    text = "\n".join(line for line in lines if line)
    return text or "(no ffmpeg output)"


def _count_frames(path: Path) -> int:
    import imageio_ffmpeg

    try:
        count, _secs = imageio_ffmpeg.count_frames_and_secs(str(path))
    except Exception as exc:
        raise RenderError(f"{path}: cannot verify the encoded video: {exc}") from exc
    return int(count)


def view_pixels(path: Path, view, dtype) -> np.ndarray:
    """(H, W, 3) integer display code values of an EXR frame's beauty + background through ``view``."""
    from .colour import quantise
    from .images import read_image

    passes = read_image(path)
    if "beauty" not in passes or "background" not in passes:
        raise RenderError(f"{path}: an OpenColorIO view needs a scene-linear EXR frame (with its beauty and "
                          f"background passes), as clbox renders 3D and 4D frames to EXR")
    light = passes["beauty"][..., :3] + passes["background"]
    return quantise(np.clip(view.apply(light), 0.0, 1.0), dtype)


def encode_video(
    frames,
    output,
    *,
    fps: float = 30,
    codec: str = "h264",
    crf: int = 18,
    view=None,
) -> dict:
    """Encode ``frames`` (a list of image paths, or a folder holding one sequence) to ``output``.

    Codecs: ``h264`` (libx264, yuv420p, .mp4/.mov/.mkv), ``prores`` (ProRes 422 HQ, .mov) and
    ``ffv1`` (lossless, .mkv). Frames must all have one size; odd sizes are padded to even for the
    subsampled codecs. Returns ``{"path", "frames", "fps", "codec", "width", "height"}`` once ffmpeg
    succeeded and the video holds exactly one frame per input. ``view``: an OpenColorIO view
    (``output.view.resolve_view``) applied to EXR frames' scene-linear light instead of the picture
    they hold (their ``display`` layer: the view they were rendered with).
    """
    output = Path(output)
    paths = _frames_list(frames)
    if codec not in CODECS:
        raise RenderError(f"{output}: unknown codec {codec!r}; supported: {', '.join(CODECS)}")
    ext = output.suffix.lower()
    if ext not in CODECS[codec]:
        raise RenderError(
            f"{output}: codec {codec} needs a {' or '.join(CODECS[codec])} file, not {output.suffix or '(none)'}"
        )
    try:
        fps = float(fps)
    except (TypeError, ValueError) as exc:
        raise RenderError(f"{output}: fps must be a number, got {fps!r}") from exc
    if not fps > 0 or fps != fps or fps == float("inf"):
        raise RenderError(f"{output}: fps must be positive, got {fps}")
    if codec == "h264" and not 0 <= int(crf) <= 51:
        raise RenderError(f"{output}: crf must be within 0..51 for h264, got {crf}")
    _check_folder(output)

    first = image_info(paths[0])
    width, height = first["width"], first["height"]
    # h264 is 8-bit; prores/ffv1 keep 16 bits unless the sources are 8-bit anyway.
    deep = codec != "h264" and not (first["integer"] and first["bits"] == 8)
    dtype = np.dtype("<u2" if deep else "u1")  # rawvideo rgb48le is little-endian
    pix_fmt = "rgb48le" if deep else "rgb24"

    exe = ffmpeg_exe()
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{output.stem}.tmp-", suffix=output.suffix, dir=output.parent)
    except OSError as exc:
        raise RenderError(f"{output}: cannot create a file in {output.parent}: {exc.strerror or exc}") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    log_fd, log_name = tempfile.mkstemp(prefix="clbox-ffmpeg-", suffix=".log")
    log = Path(log_name)
    cmd = [
        exe, "-hide_banner", "-loglevel", "error", "-y",
        "-f", "rawvideo", "-pixel_format", pix_fmt, "-video_size", f"{width}x{height}",
        "-framerate", repr(fps), "-i", "pipe:0",
        *_output_args(codec, ext, crf, deep, width, height),
        "-r", repr(fps),
        str(tmp),
    ]
    proc = None
    try:
        with os.fdopen(log_fd, "wb") as log_handle:
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=log_handle)
            assert proc.stdin is not None  # stdin=PIPE
            broken = False
            try:
                for frame_path in paths:
                    pixels = read_display(frame_path, dtype=dtype) if view is None else \
                        view_pixels(frame_path, view, dtype)
                    if pixels.shape[:2] != (height, width):
                        raise RenderError(
                            f"{frame_path}: frame is {pixels.shape[1]}x{pixels.shape[0]} but the first frame "
                            f"{paths[0].name} is {width}x{height}; all frames of a video need one size"
                        )
                    try:
                        proc.stdin.write(np.ascontiguousarray(pixels, dtype=dtype).tobytes())
                    except (BrokenPipeError, OSError):
                        broken = True  # ffmpeg died; its stderr says why
                        break
            finally:
                try:
                    proc.stdin.close()
                except OSError:
                    broken = True
            rc = proc.wait()
        if rc != 0 or broken:
            raise RenderError(f"{output}: ffmpeg failed (exit status {rc}):\n{_stderr_tail(log)}")
        count = _count_frames(tmp)
        if count != len(paths):
            raise RenderError(f"{output}: encoded video has {count} frames, expected {len(paths)}")
        make_public(tmp)
        os.replace(tmp, output)
    except BaseException as exc:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(exc, RenderError) or not isinstance(exc, Exception):
            raise
        raise RenderError(f"{output}: could not encode video: {exc}") from exc
    finally:
        try:
            log.unlink()
        except OSError:
            pass
    return {"path": output, "frames": len(paths), "fps": fps, "codec": codec, "width": width, "height": height}
