"""Video encoding: odd sizes, start numbers, gaps, EXR sequences, codecs, and clean failures."""
from __future__ import annotations

import os

import imageio_ffmpeg
import numpy as np
import pytest

from clbox.errors import RenderError
from clbox.output import video
from clbox.output.colour import srgb_encode
from clbox.output.images import read_display, write_image
from clbox.output.video import encode_video, find_sequence

W, H = 33, 17  # odd on purpose: yuv420p needs padding


def _frame(level: float, alpha: float = 1.0) -> np.ndarray:
    rgba = np.empty((H, W, 4), np.float32)
    rgba[..., :3] = level
    rgba[..., 0] = np.linspace(0, 1, W, dtype=np.float32)[None, :]  # horizontal ramp in red
    rgba[..., 3] = alpha
    return rgba


def _sequence(folder, numbers, ext="png", stem="frame", **kw):
    folder.mkdir(exist_ok=True)
    paths = []
    for i, n in enumerate(numbers):
        paths.append(write_image(folder / f"{stem}.{n:04d}.{ext}", {"RGBA": _frame(0.1 + 0.15 * i)}, **kw))
    return paths


def _decode(path, deep=False):
    """All frames as uint8 (or uint16 if ``deep``) (n, h, w, 3) plus the stream's size."""
    if deep:
        gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb48le", bits_per_pixel=48)
    else:
        gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    meta = gen.__next__()
    w, h = meta["size"]
    frames = [np.frombuffer(b, "<u2" if deep else np.uint8).reshape(h, w, 3) for b in gen]
    return np.stack(frames), (w, h)


def _only(folder, *names):
    assert sorted(os.listdir(folder)) == sorted(names)


def test_h264_odd_size_from_1001(tmp_path):
    frames = _sequence(tmp_path / "f", range(1001, 1006))
    out = tmp_path / "out.mp4"
    info = encode_video(tmp_path / "f", out, fps=24)
    assert info == {"path": out, "frames": 5, "fps": 24.0, "codec": "h264", "width": W, "height": H}
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 5
    decoded, size = _decode(out)
    assert size == (W + 1, H + 1)  # padded to even
    assert decoded.shape[0] == 5
    # colour survives (lossy codec, so a tolerance): green channel carries the per-frame level
    for i, frame in enumerate(decoded):
        want = round(float(srgb_encode(0.1 + 0.15 * i)) * 255)
        assert abs(int(np.median(frame[:H, :W, 1])) - want) <= 6, i
    _only(tmp_path, "f", "out.mp4")
    _only(tmp_path / "f", *(p.name for p in frames))


def test_exr_sequence_encodes(tmp_path):
    _sequence(tmp_path / "f", range(1, 5), ext="exr")
    out = tmp_path / "out.mov"
    info = encode_video(sorted((tmp_path / "f").iterdir()), out, codec="h264")
    assert info["frames"] == 4 and out.exists()
    decoded, _ = _decode(out)
    # linear 0.1 -> sRGB 0.349 (89/255): proves EXR frames are display-encoded, not fed linear
    assert abs(int(np.median(decoded[0, :H, :W, 1])) - 89) <= 6
    _only(tmp_path, "f", "out.mov")


def test_ffv1_is_lossless_for_png_and_exr(tmp_path):
    pngs = _sequence(tmp_path / "p", [7, 8, 9])
    out = tmp_path / "p.mkv"
    assert encode_video(pngs, out, codec="ffv1")["frames"] == 3
    decoded, size = _decode(out)
    assert size == (W, H)  # no padding for a codec that does not need it
    for got, path in zip(decoded, pngs):
        np.testing.assert_array_equal(got, read_display(path))

    exrs = _sequence(tmp_path / "e", [1, 2], ext="exr")
    out = tmp_path / "e.mkv"
    assert encode_video(exrs, out, codec="ffv1")["frames"] == 2
    decoded, _ = _decode(out, deep=True)
    for got, path in zip(decoded, exrs):
        np.testing.assert_array_equal(got, read_display(path, dtype=np.uint16))  # float sources keep 16 bits


def test_prores(tmp_path):
    frames = _sequence(tmp_path / "f", [1, 2, 3], ext="tif")
    out = tmp_path / "out.mov"
    assert encode_video(frames, out, codec="prores", fps=25)["frames"] == 3
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 3


def test_gaps_keep_every_frame_in_numeric_order(tmp_path):
    numbers = [998, 1000, 1001, 1005, 1012]  # unpadded widths differ: numeric, not lexical, order
    folder = tmp_path / "f"
    folder.mkdir()
    levels = []
    for i, n in enumerate(numbers):
        level = 0.05 + 0.2 * i
        levels.append(level)
        write_image(folder / f"shot.{n}.png", {"RGBA": _frame(level)})
    out = tmp_path / "gaps.mkv"
    info = encode_video(folder, out, codec="ffv1")
    assert info["frames"] == len(numbers)
    decoded, _ = _decode(out)
    assert decoded.shape[0] == len(numbers)
    greens = [int(f[0, 0, 1]) for f in decoded]
    assert greens == [round(float(srgb_encode(v)) * 255) for v in levels]


def test_find_sequence_filters_and_sorts(tmp_path):
    _sequence(tmp_path, [3, 1, 20, 2])
    (tmp_path / ".frame.0005.tmp-abc.png").write_bytes(b"partial")
    (tmp_path / "notes.txt").write_text("x")
    (tmp_path / "frame.png").write_bytes(b"")
    found = find_sequence(tmp_path)
    assert [p.name for p in found] == ["frame.0001.png", "frame.0002.png", "frame.0003.png", "frame.0020.png"]

    _sequence(tmp_path, [1, 2], stem="other", ext="exr")
    with pytest.raises(RenderError, match="several"):
        find_sequence(tmp_path)
    assert len(find_sequence(tmp_path, stem="other")) == 2
    assert len(find_sequence(tmp_path, ext="png")) == 4


def test_find_sequence_errors(tmp_path):
    with pytest.raises(RenderError, match="no frame files"):
        find_sequence(tmp_path)
    with pytest.raises(RenderError, match="missing"):
        find_sequence(tmp_path / "missing")
    _sequence(tmp_path, [1])
    write_image(tmp_path / "frame.01.png", {"RGBA": _frame(0.5)})
    with pytest.raises(RenderError, match="twice"):
        find_sequence(tmp_path)


def test_bad_codec_and_container(tmp_path):
    frames = _sequence(tmp_path / "f", [1])
    with pytest.raises(RenderError, match="unknown codec"):
        encode_video(frames, tmp_path / "o.mp4", codec="vp9")
    with pytest.raises(RenderError, match=".mov"):
        encode_video(frames, tmp_path / "o.mp4", codec="prores")
    with pytest.raises(RenderError, match="nope"):
        encode_video(frames, tmp_path / "nope" / "o.mp4")
    with pytest.raises(RenderError, match="missing.png"):
        encode_video([tmp_path / "missing.png"], tmp_path / "o.mp4")
    _only(tmp_path, "f")


def test_ffmpeg_failure_reports_stderr_and_cleans_up(tmp_path, monkeypatch):
    frames = _sequence(tmp_path / "f", [1, 2])
    monkeypatch.setattr(video, "_output_args", lambda *a: ["-c:v", "no_such_encoder_xyz"])
    out = tmp_path / "o.mp4"
    with pytest.raises(RenderError) as err:
        encode_video(frames, out)
    text = str(err.value)
    assert "ffmpeg failed" in text and "o.mp4" in text and "no_such_encoder_xyz" in text
    _only(tmp_path, "f")


def test_frame_count_mismatch_is_an_error(tmp_path, monkeypatch):
    frames = _sequence(tmp_path / "f", [1, 2, 3])
    old = tmp_path / "o.mkv"
    old.write_bytes(b"previous video")
    monkeypatch.setattr(video, "_count_frames", lambda path: 2)
    with pytest.raises(RenderError, match="2 frames, expected 3"):
        encode_video(frames, old, codec="ffv1")
    assert old.read_bytes() == b"previous video"
    _only(tmp_path, "f", "o.mkv")


def test_mismatched_frame_sizes(tmp_path):
    frames = _sequence(tmp_path / "f", [1])
    big = write_image(tmp_path / "f" / "frame.0002.png", {"RGBA": np.ones((H + 2, W, 4), np.float32)})
    with pytest.raises(RenderError, match="one size"):
        encode_video(frames + [big], tmp_path / "o.mp4")
    _only(tmp_path, "f")
