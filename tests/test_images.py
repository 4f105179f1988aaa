"""Image output: EXR multi-pass layout, sRGB encoding of 8/16-bit files, metadata, atomic writes."""
from __future__ import annotations

import errno
import hashlib
import json
import os

import numpy as np
import OpenImageIO as oiio
import pytest

from clbox.errors import RenderError
from clbox.output import colour, images
from clbox.output.colour import srgb_decode, srgb_encode, to_display_uint8
from clbox.output.images import file_checksum, read_image, read_metadata, write_image

H, W = 6, 9
META = {"clbox_version": "0.3.0", "shape": "box", "scale": -1.5, "seed": 7, "nested": {"k": [1, 2.5, None]}}


def _rgba(seed=0):
    rng = np.random.default_rng(seed)
    rgba = rng.random((H, W, 4), dtype=np.float32)
    rgba[..., :3] *= 1.2  # some over-range values, clipped for display formats
    return rgba


def _passes():
    rng = np.random.default_rng(1)
    z = rng.random((H, W), dtype=np.float32) * 10
    z[0, 0] = np.inf
    z[2, 3] = np.inf
    return {
        "RGBA": _rgba(),
        "iterations": rng.integers(0, 200, (H, W)).astype(np.float32),
        "Z": z,
        "N": rng.standard_normal((H, W, 3)).astype(np.float32),
        "steps": rng.integers(0, 500, (H, W)).astype(np.float32),
        "trap": rng.random((H, W, 4), dtype=np.float32),
    }


def _raw(path, fmt=None):
    """Pixels and spec straight from OIIO, bypassing read_image."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(str(path), config)
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    px = inp.read_image(0, 0, 0, spec.nchannels, fmt or str(spec.format))
    inp.close()
    return np.asarray(px), spec


# ------------------------------------------------------------------------------------------ colour

def test_srgb_curve_known_values():
    x = np.array([0.0, 0.0031308, 0.18, 0.5, 1.0], np.float32)
    enc = srgb_encode(x)
    assert enc.dtype == np.float32
    np.testing.assert_allclose(enc, [0.0, 0.04045, 0.46135, 0.73536, 1.0], atol=2e-5)
    np.testing.assert_allclose(srgb_decode(enc), x, atol=1e-6)
    assert srgb_encode(np.float32(0.001)) == pytest.approx(0.001 * 12.92)  # linear toe
    np.testing.assert_array_equal(srgb_encode(np.array([-1.0, 3.0, np.nan])), [0.0, 1.0, 0.0])


def _float64_decode(x):  # the curve written out again, one whole-array float64 pass
    x = np.clip(np.nan_to_num(np.asarray(x, np.float64), nan=0.0), 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


@pytest.mark.parametrize("shape", [(1537, 1031, 3), (7, 3), (300_001,), (2, 70_000, 4)])
def test_blocked_threaded_curves_equal_one_whole_array_pass(shape):
    """The curves run in cache-sized blocks on a thread pool: the bits must not depend on it."""
    rng = np.random.default_rng(len(shape))
    x = rng.uniform(-0.2, 1.2, shape).astype(np.float32)
    x.flat[::997] = np.nan
    x.flat[5::1009] = np.inf
    np.testing.assert_array_equal(srgb_decode(x), _float64_decode(x))
    enc = srgb_encode(x)
    assert enc.dtype == np.float32 and enc.shape == x.shape
    whole = colour._encode_curve(x).astype(np.float32)
    np.testing.assert_array_equal(enc, whole)
    if len(shape) == 3:  # into a strided view of a larger image, as the renderer does
        dst = np.full(shape[:2] + (shape[2] + 1,), 7.0, np.float32)
        assert srgb_decode(x, out=dst[..., :-1]) is not None
        np.testing.assert_array_equal(dst[..., :-1], _float64_decode(x))
        assert (dst[..., -1] == 7.0).all()
    with pytest.raises(ValueError, match="shape"):
        srgb_decode(x, out=np.empty((3,), np.float32))


def test_colour_pool_works_in_a_forked_child():
    big = np.linspace(0, 1, 400_000, dtype=np.float32)
    want = srgb_decode(big)  # the parent's pool exists now
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child must not wait on the parent's (absent) pool threads
        ok = np.array_equal(srgb_decode(big), want)
        os.write(w, b"1" if ok else b"0")
        os._exit(0)
    os.close(w)
    got = os.read(r, 1)
    os.waitpid(pid, 0)
    assert got == b"1"


def test_srgb_uint8_codes_survive_decode_encode():
    codes = np.arange(256, dtype=np.uint8)
    back = colour.quantise(srgb_encode(srgb_decode(codes / 255.0)), np.uint8)
    np.testing.assert_array_equal(back, codes)


def test_to_display_uint8_composites_straight_alpha_over_black():
    rgba = np.array([[[0.18, 0.18, 0.18, 1.0], [1.0, 0.0, 0.0, 0.5], [0.7, 0.7, 0.7, 0.0]]], np.float32)
    out = to_display_uint8(rgba)
    assert out.shape == (1, 3, 3) and out.dtype == np.uint8
    assert list(out[0, 0]) == [118, 118, 118]
    assert out[0, 1, 0] == round(float(srgb_encode(0.5)) * 255)  # 0.5 coverage of red, linear light
    assert list(out[0, 2]) == [0, 0, 0]


# --------------------------------------------------------------------------------------------- EXR

def test_exr_round_trip_all_passes(tmp_path):
    passes = _passes()
    path = write_image(tmp_path / "frame.0001.exr", passes, META)
    assert path == tmp_path / "frame.0001.exr"
    assert sorted(os.listdir(tmp_path)) == ["frame.0001.exr"]

    _, spec = _raw(path, "float")
    names = list(spec.channelnames)
    assert names[:4] == ["R", "G", "B", "A"]
    expected = {"R", "G", "B", "A", "iterations", "Z", "N.X", "N.Y", "N.Z", "steps",
                "trap.X", "trap.Y", "trap.Z", "trap.W"}
    assert set(names) == expected and len(names) == len(expected)
    formats = dict(zip(names, (str(t) for t in spec.channelformats)))
    assert all(formats[c] == "half" for c in "RGBA")
    assert all(formats[c] == "float" for c in expected - set("RGBA"))
    assert spec.getattribute("oiio:ColorSpace") == "lin_rec709_scene"
    assert spec.getattribute("Software") == "clbox 0.3.0"
    assert spec.getattribute("compression") == "zip"

    back = read_image(path)
    assert set(back) == set(passes)
    assert back["RGBA"].dtype == np.float32 and back["RGBA"].shape == (H, W, 4)
    np.testing.assert_allclose(back["RGBA"], passes["RGBA"], atol=1e-3)
    for name in ("iterations", "Z", "N", "steps", "trap"):
        assert back[name].shape == passes[name].shape, name
        assert back[name].dtype == np.float32
        np.testing.assert_array_equal(back[name], passes[name])  # float channels are exact, inf included
    assert np.isinf(back["Z"][0, 0])
    assert read_metadata(path) == META


def test_exr_single_channel_3d_pass_and_float_beauty(tmp_path):
    rgba = _rgba()
    depth = np.arange(H * W, dtype=np.float32).reshape(H, W, 1) / 7
    path = write_image(tmp_path / "a.exr", {"RGBA": rgba, "depth": depth}, bits=32, compression="piz")
    _, spec = _raw(path)
    assert spec.getattribute("compression") == "piz"
    back = read_image(path)
    np.testing.assert_array_equal(back["RGBA"], rgba)  # float beauty: exact
    assert back["depth"].shape == (H, W)
    np.testing.assert_array_equal(back["depth"], depth[..., 0])
    assert read_metadata(path) == {}


# --------------------------------------------------------------------------------- display formats

def test_png8_is_srgb_encoded_with_straight_alpha(tmp_path):
    rgba = np.zeros((2, 3, 4), np.float32)
    rgba[0, 0] = [0.18, 0.18, 0.18, 1.0]
    rgba[0, 1] = [0.5, 0.0, 2.0, 0.5]  # straight alpha; blue over-range clamps
    rgba[0, 2] = [1.0, 1.0, 1.0, 0.0]
    path = write_image(tmp_path / "a.png", {"RGBA": rgba}, META)
    raw, spec = _raw(path)
    assert raw.dtype == np.uint8 and list(spec.channelnames) == ["R", "G", "B", "A"]
    assert list(raw[0, 0]) == [118, 118, 118, 255]
    assert list(raw[0, 1]) == [188, 0, 255, 128]  # colour not premultiplied by OIIO
    assert list(raw[0, 2]) == [255, 255, 255, 0]  # colour kept under zero alpha
    assert spec.getattribute("oiio:ColorSpace") == "srgb_rec709_scene"
    assert read_metadata(path) == META


@pytest.mark.parametrize(
    "name,bits,dtype",
    [("a.png", 8, np.uint8), ("a.png", 16, np.uint16), ("a.tif", None, np.uint16),
     ("a.tiff", 8, np.uint8)],
)
def test_display_format_round_trip_within_quantisation(tmp_path, name, bits, dtype):
    rgba = _rgba(3)
    path = write_image(tmp_path / name, {"RGBA": rgba, "Z": np.ones((H, W), np.float32)}, META, bits=bits)
    raw, _ = _raw(path)
    assert raw.dtype == dtype
    top = np.iinfo(dtype).max
    expected = np.rint(srgb_encode(np.clip(rgba[..., :3], 0, 1)).astype(np.float64) * top)
    np.testing.assert_array_equal(raw[..., :3], expected.astype(dtype))
    np.testing.assert_array_equal(raw[..., 3], np.rint(rgba[..., 3].astype(np.float64) * top).astype(dtype))

    back = read_image(path)
    assert set(back) == {"RGBA"}  # display formats carry the beauty only
    # one code step in the encoded domain; the sRGB slope is at most 12.92 near black
    step = 1.0 / top
    enc_back = srgb_encode(back["RGBA"][..., :3])
    np.testing.assert_allclose(enc_back, srgb_encode(rgba[..., :3]), atol=step * 0.5 + 1e-6)
    np.testing.assert_allclose(back["RGBA"][..., :3], np.clip(rgba[..., :3], 0, 1), atol=12.92 * step)
    np.testing.assert_allclose(back["RGBA"][..., 3], rgba[..., 3], atol=step * 0.5 + 1e-6)
    assert read_metadata(path) == META


def test_tiff_metadata_lives_in_image_description(tmp_path):
    path = write_image(tmp_path / "a.tif", {"RGBA": _rgba()}, META)
    _, spec = _raw(path)
    assert json.loads(spec.getattribute("ImageDescription")) == META
    assert spec.getattribute("Software") == "clbox 0.3.0"
    assert read_metadata(path) == META


def test_jpeg_rgb_only_alpha_one(tmp_path):
    rgba = np.zeros((8, 8, 4), np.float32)
    rgba[..., 0] = 0.18
    rgba[..., 3] = 1.0
    path = write_image(tmp_path / "a.jpg", {"RGBA": rgba}, META)
    raw, spec = _raw(path)
    assert spec.nchannels == 3
    assert abs(int(raw[4, 4, 0]) - 118) <= 2
    back = read_image(path)
    np.testing.assert_array_equal(back["RGBA"][..., 3], 1.0)
    assert abs(float(back["RGBA"][4, 4, 0]) - 0.18) < 0.01
    assert read_metadata(path) == META
    with pytest.raises(RenderError, match="8"):
        write_image(tmp_path / "b.jpg", {"RGBA": rgba}, bits=16)


# ------------------------------------------------------------------------------------------ errors

def test_unknown_extension_lists_supported(tmp_path):
    with pytest.raises(RenderError) as err:
        write_image(tmp_path / "a.bmp", {"RGBA": _rgba()})
    assert "a.bmp" in str(err.value) and ".exr" in str(err.value) and ".png" in str(err.value)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "passes,bits,match",
    [({"Z": np.zeros((H, W), np.float32)}, None, "RGBA"),
     ({"RGBA": np.zeros((H, W, 3), np.float32)}, None, r"\(H, W, 4\)"),
     ({"RGBA": np.zeros((H, W, 4), np.float32), "Z": np.zeros((H + 1, W), np.float32)}, None, "'Z'"),
     ({"RGBA": np.zeros((H, W, 4), np.float32), "N.X": np.zeros((H, W), np.float32)}, None, "name"),
     ({"RGBA": np.zeros((H, W, 4), np.float32)}, 12, "12")],
)
def test_invalid_passes_create_nothing(tmp_path, passes, bits, match):
    with pytest.raises(RenderError, match=match):
        write_image(tmp_path / "a.exr", passes, bits=bits)
    assert os.listdir(tmp_path) == []


def test_unserialisable_metadata(tmp_path):
    with pytest.raises(RenderError, match="JSON"):
        write_image(tmp_path / "a.png", {"RGBA": _rgba()}, {"bad": object()})
    assert os.listdir(tmp_path) == []


def test_missing_folder(tmp_path):
    target = tmp_path / "nope" / "a.png"
    with pytest.raises(RenderError) as err:
        write_image(target, {"RGBA": _rgba()})
    assert str(tmp_path / "nope") in str(err.value)
    assert not (tmp_path / "nope").exists()


def test_parent_is_a_file(tmp_path):
    (tmp_path / "plain").write_text("x")
    with pytest.raises(RenderError, match="plain"):
        write_image(tmp_path / "plain" / "a.png", {"RGBA": _rgba()})


def test_unwritable_folder_reported(tmp_path, monkeypatch):
    # root ignores permission bits, so simulate the check's answer; the chmod case follows.
    monkeypatch.setattr(images.os, "access", lambda *a, **k: False)
    with pytest.raises(RenderError, match="not writable"):
        write_image(tmp_path / "a.png", {"RGBA": _rgba()})
    assert os.listdir(tmp_path) == []


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_folder_chmod(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        with pytest.raises(RenderError, match="locked"):
            write_image(locked / "a.png", {"RGBA": _rgba()})
        assert os.listdir(locked) == []
    finally:
        locked.chmod(0o755)


def test_atomic_success_leaves_no_temp(tmp_path):
    for name in ("a.exr", "a.png", "a.tif", "a.jpg"):
        write_image(tmp_path / name, {"RGBA": _rgba()}, META)
    assert sorted(os.listdir(tmp_path)) == ["a.exr", "a.jpg", "a.png", "a.tif"]


def test_failure_after_pixels_written_keeps_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "frame.exr"
    write_image(target, {"RGBA": _rgba(0)}, {"version": "old"})
    old_bytes = target.read_bytes()
    seen = []

    def disk_full(path):
        seen.append((path, sorted(os.listdir(tmp_path)), path.stat().st_size))
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(images, "_fsync_file", disk_full)
    with pytest.raises(RenderError) as err:
        write_image(target, {"RGBA": _rgba(1)}, {"version": "new"})
    assert "disk full" in str(err.value) and str(target) in str(err.value)
    # the failure happened with a complete temp file beside the target, keeping the extension
    tmp, listing, size = seen[0]
    assert tmp.parent == tmp_path and tmp.suffix == ".exr" and tmp.name.startswith(".frame.tmp-")
    assert tmp.name in listing and size > 0
    assert sorted(os.listdir(tmp_path)) == ["frame.exr"]
    assert target.read_bytes() == old_bytes
    assert read_metadata(target) == {"version": "old"}


def test_failure_inside_writer_cleans_up(tmp_path, monkeypatch):
    real = images._write_pixels

    def crash(tmp, spec, pixels):
        real(tmp, spec, pixels)
        raise RuntimeError("simulated crash mid-write")

    monkeypatch.setattr(images, "_write_pixels", crash)
    with pytest.raises(RenderError, match="simulated crash"):
        write_image(tmp_path / "a.png", {"RGBA": _rgba()})
    assert os.listdir(tmp_path) == []


def test_interrupt_cleans_up_and_propagates(tmp_path, monkeypatch):
    def interrupt(path):
        raise KeyboardInterrupt

    monkeypatch.setattr(images, "_fsync_file", interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_image(tmp_path / "a.tif", {"RGBA": _rgba()})
    assert os.listdir(tmp_path) == []


def test_read_errors_name_the_path(tmp_path):
    missing = tmp_path / "gone.exr"
    for fn in (read_image, read_metadata, file_checksum):
        with pytest.raises(RenderError, match="gone.exr"):
            fn(missing)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png at all")
    with pytest.raises(RenderError, match="junk.png"):
        read_image(junk)


def test_metadata_absent_or_foreign(tmp_path):
    path = tmp_path / "plain.tif"
    spec = oiio.ImageSpec(2, 2, 3, "uint8")
    spec.attribute("ImageDescription", "scanned by somebody else")
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.zeros((2, 2, 3), np.uint8)) and out.close()
    assert read_metadata(path) == {}
    back = read_image(path)["RGBA"]
    assert back.shape == (2, 2, 4) and np.all(back[..., 3] == 1)


def test_file_checksum(tmp_path):
    path = write_image(tmp_path / "a.exr", {"RGBA": _rgba()}, META)
    assert file_checksum(path) == hashlib.sha256(path.read_bytes()).hexdigest()
    other = write_image(tmp_path / "b.exr", {"RGBA": _rgba(5)}, META)
    assert file_checksum(other) != file_checksum(path)


def test_written_files_get_ordinary_permissions(tmp_path):
    """mkstemp creates 0600 files; a finished frame must be readable like any other file."""
    import os
    import stat

    import numpy as np

    from clbox.output import write_image

    out = write_image(tmp_path / "f.png", {"RGBA": np.zeros((4, 4, 4), np.float32)})
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~mask


def test_integer_encoding_in_strips_is_the_one_piece_encoding(monkeypatch):
    """PNG/TIFF conversion runs in row strips (bounded memory for 8K stills): same values as the
    whole-frame formula, including strips that do not divide the height."""
    from clbox.output import images
    from clbox.output.colour import quantise, srgb_encode

    rng = np.random.default_rng(3)
    rgba = rng.uniform(-0.1, 1.2, size=(37, 11, 4)).astype(np.float32)
    monkeypatch.setattr(images, "_STRIP_PIXELS", 11 * 5)  # 5-row strips, the last one of 2 rows
    for dtype in (np.uint8, np.uint16):
        want = np.concatenate([quantise(srgb_encode(rgba[..., :3]), dtype), quantise(rgba[..., 3:4], dtype)], axis=2)
        got = images._encode_integer(rgba, dtype)
        assert got.dtype == dtype and np.array_equal(got, want)
