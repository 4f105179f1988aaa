"""Tests for clbox.anim.frameranges (fileseq frame ranges, checked against the animation) and the
output patterns of clbox.anim.frames.frame_path."""
from __future__ import annotations

from pathlib import Path

import pytest
from fileseq import FrameSet
from hypothesis import given, settings
from hypothesis import strategies as st

from clbox.anim.frameranges import format_frame_ranges, parse_frame_ranges
from clbox.anim.frames import frame_path
from clbox.errors import ClboxError


def test_mixed_items():
    assert parse_frame_ranges("1-30,47,50-60x5", 0, 100) == list(range(1, 31)) + [47, 50, 55, 60]
    assert parse_frame_ranges("1-100x2,120,130-140", 0, 200) == list(range(1, 101, 2)) + [120, *range(130, 141)]


def test_single_and_range_inclusive():
    assert parse_frame_ranges("7", 0, 10) == [7]
    assert parse_frame_ranges("0-3", 0, 10) == [0, 1, 2, 3]
    assert parse_frame_ranges("10-10", 0, 10) == [10]


def test_step_x():
    assert parse_frame_ranges("1-30x7", 0, 100) == [1, 8, 15, 22, 29]
    assert parse_frame_ranges("0-9x3", 0, 9) == [0, 3, 6, 9]
    assert parse_frame_ranges("1-10x2", 0, 10) == [1, 3, 5, 7, 9]
    assert parse_frame_ranges("0-5x1", 0, 10) == [0, 1, 2, 3, 4, 5]


def test_fill_y():
    """y: the frames of the range that the same x step leaves out."""
    assert parse_frame_ranges("1-10y3", 0, 10) == [2, 3, 5, 6, 8, 9]
    assert parse_frame_ranges("1-10x3,1-10y3", 0, 10) == [1, 4, 7, 10, 2, 3, 5, 6, 8, 9]


def test_countdown():
    assert parse_frame_ranges("10-1", 0, 10) == list(range(10, 0, -1))
    assert parse_frame_ranges("30-1", 0, 100) == list(range(30, 0, -1))
    assert parse_frame_ranges("10-1x3", 0, 10) == [10, 7, 4, 1]
    assert parse_frame_ranges("5-1y2", 0, 10) == [4, 2]


def test_negative_frames_where_the_range_has_them():
    assert parse_frame_ranges("-5", -10, 10) == [-5]
    assert parse_frame_ranges("3--2", -10, 10) == [3, 2, 1, 0, -1, -2]
    assert parse_frame_ranges("-10--7,-2-1x2", -10, 10) == [-10, -9, -8, -7, -2, 0]
    assert parse_frame_ranges("-4--1", -10, -1) == [-4, -3, -2, -1]


def test_order_is_filesequences_and_duplicates_go():
    """Frames come in the order the text names them (fileseq's), each the first time it is named."""
    assert parse_frame_ranges(" 9, 3-5 ,4, 1 ", 0, 10) == [9, 3, 4, 5, 1]
    assert parse_frame_ranges("5-8,1-6", 0, 10) == [5, 6, 7, 8, 1, 2, 3, 4]
    assert parse_frame_ranges("1 - 5 x 2", 0, 10) == [1, 3, 5]
    assert parse_frame_ranges("4,4,4", 0, 10) == [4]


def test_bounds_are_inclusive():
    assert parse_frame_ranges("20-25", 20, 25) == [20, 21, 22, 23, 24, 25]


def test_the_stagger_is_written_as_its_x_chain():
    """fileseq's 1-10:3 is x3, then x2, then x1, each frame once: the x-chain reads the same."""
    staggered = [1, 4, 7, 10, 3, 5, 9, 2, 6, 8]
    assert [int(f) for f in FrameSet("1-10:3")] == staggered
    assert parse_frame_ranges("1-10x3,1-10x2,1-10", 0, 10) == staggered
    assert parse_frame_ranges("10-1x3,10-1x2,10-1", 0, 10) == [int(f) for f in FrameSet("10-1:3")]


def err(text, first=0, last=100) -> str:
    with pytest.raises(ClboxError) as info:
        parse_frame_ranges(text, first, last)
    return str(info.value)


def test_errors():
    assert err("") == "empty frame range"
    assert err("   ") == "empty frame range"
    assert err("1-200") == "frame range item '1-200' is outside the valid frames 0-100"
    assert err("5", 10, 20) == "frame range item '5' is outside the valid frames 10-20"
    assert err("3,101") == "frame range item '101' is outside the valid frames 0-100"
    assert err("90-110x5") == "frame range item '90-110x5' is outside the valid frames 0-100"
    assert err("100-95", 0, 90) == "frame range item '100-95' is outside the valid frames 0-90"
    assert err("-5") == "negative frames are not allowed: '-5'"
    assert err("3--5") == "negative frames are not allowed: '3--5'"
    assert err("-12", -10, 10) == "frame range item '-12' is outside the valid frames -10-10"
    assert err("1-10x-2") == "frame range '1-10x-2' has step -2; the step must be at least 1"
    assert err("1-10x0") == "frame range '1-10x0' has step 0; the step must be at least 1"
    assert err("1-10y0") == "frame range '1-10y0' has step 0; the step must be at least 1"
    assert err("1-10:0") == "frame range '1-10:0' has step 0; the step must be at least 1"
    assert err("1-10:-2") == "frame range '1-10:-2' has step -2; the step must be at least 1"
    assert err("1-10y1") == "frame range item '1-10y1' names no frames"
    assert err("1,,2") == "empty item in frame range '1,,2'"
    assert err("1,2,") == "empty item in frame range '1,2,'"
    assert err("abc") == "cannot read frame range item 'abc' (expected N, A-B, A-BxStep or A-ByStep)"
    assert err("1.5") == "cannot read frame range item '1.5' (expected N, A-B, A-BxStep or A-ByStep)"
    assert err("1-3x0.5").startswith("cannot read frame range item '1-3x0.5'")  # no subframes
    assert err("5:2").startswith("cannot read frame range item '5:2'")
    assert err("1x2").startswith("cannot read frame range item '1x2'")
    assert err("1-5,+7").startswith("cannot read frame range item '+7'")
    with pytest.raises(ClboxError):
        parse_frame_ranges("1", 5, 2)


def test_the_old_colon_step_is_refused_with_both_readings():
    """':' was clbox's step and is fileseq's stagger: refused, never silently read either way."""
    assert err("50-60:2") == (
        "frame range item '50-60:2': ':' is refused, because it now means \"staggered\" (fileseq/Nuke) where "
        "clbox used to read it as a step; write 50-60x2 for every 2nd frame, or 50-60x2,50-60 for the "
        "staggered order")
    assert err("1-30,47,50-60:5").startswith("frame range item '50-60:5': ':' is refused")
    assert "write 1-10x3 for every 3rd frame, or 1-10x3,1-10x2,1-10 for the staggered order" in err("1-10:3")
    assert "write 1-100x10 for every 10th frame, or 1-100x10,1-100x9,...,1-100 for" in err("1-100:10")
    assert "write 1-10x11 for every 11th frame" in err("1-10:11")
    assert "write 1-10 (every frame, what ':1' means in both readings)" in err("1-10:1")
    assert "write 10-1x2 for every 2nd frame, or 10-1x2,10-1 for" in err("10-1:2")
    assert err(" 50 - 60 : 2 ").startswith("frame range item '50 - 60 : 2': ':' is refused")


@given(st.integers(0, 40), st.integers(0, 40), st.integers(2, 12), st.booleans())
@settings(max_examples=200, deadline=None)
def test_the_suggested_rewrites_mean_both_readings(a, length, step, down):
    """The colon error's two rewrites give the old step and fileseq's stagger exactly (when unelided)."""
    lo, hi = a, a + length
    a_, b_ = (hi, lo) if down else (lo, hi)
    message = err(f"{a_}-{b_}:{step}")
    step_text = message.split("write ", 1)[1].split(" ", 1)[0]
    assert parse_frame_ranges(step_text, 0, 100) == list(range(a_, b_ + (-1 if down else 1), -step if down else step))
    chain = message.split(", or ", 1)[1].split(" ", 1)[0]
    if "..." not in chain:
        assert parse_frame_ranges(chain, 0, 100) == [int(f) for f in FrameSet(f"{a_}-{b_}:{step}")]
    full = ",".join([f"{a_}-{b_}x{s}" for s in range(step, 1, -1)] + [f"{a_}-{b_}"])
    assert parse_frame_ranges(full, 0, 100) == [int(f) for f in FrameSet(f"{a_}-{b_}:{step}")]


def test_format():
    assert format_frame_ranges([0, 1, 2, 3, 7, 9, 10, 11]) == "0-3,7,9-11"
    assert format_frame_ranges([11, 9, 10, 3, 3]) == "3,9-11"
    assert format_frame_ranges([4, 5]) == "4-5"
    assert format_frame_ranges([1, 2, 3, 5, 7, 9]) == "1-3,5-9x2"
    assert format_frame_ranges(range(0, 100, 10)) == "0-90x10"
    assert format_frame_ranges([]) == ""
    with pytest.raises(ClboxError):
        format_frame_ranges([-1, 2])


@given(st.sets(st.integers(0, 300), min_size=1))
@settings(max_examples=200, deadline=None)
def test_format_parse_roundtrip(frames):
    text = format_frame_ranges(frames)
    assert parse_frame_ranges(text, 0, 300) == sorted(frames)
    runs = 1 + sum(1 for f in frames if f + 1 not in frames and f != max(frames))
    assert len(text.split(",")) <= runs  # never longer than collapsing runs; steps may make it shorter


@given(st.integers(0, 50), st.integers(0, 50), st.integers(1, 12))
@settings(max_examples=200, deadline=None)
def test_step_matches_python_range(a, length, step):
    b = a + length
    assert parse_frame_ranges(f"{a}-{b}x{step}", 0, 100) == list(range(a, b + 1, step))
    assert parse_frame_ranges(f"{b}-{a}x{step}", 0, 100) == list(range(b, a - 1, -step))


_ITEM = st.one_of(
    st.integers(-30, 30).map(str),
    st.tuples(st.integers(-30, 30), st.integers(-30, 30)).map(lambda t: f"{t[0]}-{t[1]}"),
    st.tuples(st.integers(-30, 30), st.integers(-30, 30), st.sampled_from("xy"), st.integers(1, 9))
    .map(lambda t: f"{t[0]}-{t[1]}{t[2]}{t[3]}"),
)


@given(st.lists(_ITEM, min_size=1, max_size=5))
@settings(max_examples=300, deadline=None)
def test_agrees_with_fileseq(items):
    """Whatever parses means exactly what fileseq's FrameSet says, in its order."""
    text = ",".join(items)
    try:
        got = parse_frame_ranges(text, -30, 30)
    except ClboxError as e:
        assert "names no frames" in str(e)  # a y fill that leaves nothing (1-10y1)
        assert any(not list(FrameSet(i)) for i in items)
        return
    assert got == [int(f) for f in FrameSet(text)]


# --- output patterns (frame_path) ---

@pytest.mark.parametrize(("pattern", "index", "expected"), [
    ("out/frame.%04d.png", 7, "out/frame.0007.png"),
    ("out/frame.%d.png", 7, "out/frame.7.png"),
    ("out/frame.%06d.exr", 123, "out/frame.000123.exr"),
    ("out/frame.####.png", 7, "out/frame.0007.png"),       # one digit per '#' (fileseq PAD_STYLE_HASH1)
    ("out/frame.#.png", 7, "out/frame.7.png"),
    ("out/frame.##.png", 12345, "out/frame.12345.png"),     # wider than the padding: written whole
    ("out/frame.@@@@.png", 7, "out/frame.0007.png"),
    ("out/frame.@.png", 42, "out/frame.42.png"),
    ("out/frame.$F4.png", 7, "out/frame.0007.png"),
    ("out/frame.$F.png", 7, "out/frame.7.png"),
    ("out/#1/f.###.png", 7, "out/#1/f.007.png"),           # the longest run of '#'
    ("out/shot#2/f.%04d.png", 7, "out/shot#2/f.0007.png"),  # printf first
    ("user@host/f.#.png", 7, "user@host/f.7.png"),          # '#' before '@'
    ("$FOO/f.@@@.png", 7, "$FOO/f.007.png"),               # $FOO is not $F
])
def test_frame_path_patterns(pattern, index, expected):
    assert frame_path(pattern, index) == Path(expected)


def test_frame_path_hash_keeps_its_meaning_with_fileseq():
    """'####' was 4 digits before fileseq (docs, sequence names): fileseq's default HASH4 would make it 16."""
    assert frame_path("f.####.exr", 3).name == "f.0003.exr"
    assert {frame_path(p, 12).name for p in ("f.%04d.exr", "f.####.exr", "f.@@@@.exr", "f.$F4.exr")} == {"f.0012.exr"}


def test_frame_path_needs_a_frame_number():
    # $F3_beauty is one (Houdini) variable name, not $F3 followed by text
    for pattern in ("out/frame.png", "$FOO/frame.png", "out/frame_$Fx.png", "out/f.$F3_beauty.exr", ""):
        with pytest.raises(ClboxError) as info:
            frame_path(pattern, 0)
        assert str(info.value) == (f"output pattern {pattern!r} needs a frame number: write %04d, ####, $F4 or "
                                   f"@@@@ (frame.%04d.png)")


def test_fileseqs_own_limits_are_a_clear_error_not_a_traceback():
    from click.testing import CliRunner

    from clbox.anim.frameranges import FrameRangeError
    from clbox.cli import cli

    with pytest.raises(FrameRangeError, match=r"'0-99999999' is outside the valid frames 0-47"):
        parse_frame_ranges("0-99999999", 0, 47)
    # a range inside a huge animation that is still more than fileseq expands
    with pytest.raises(FrameRangeError, match=r"'0-20000000' names more frames than a range may: at most 10000000"):
        parse_frame_ranges("0-20000000", 0, 10 ** 9)
    root = Path(__file__).resolve().parents[1]
    res = CliRunner().invoke(cli, ["animate", str(root / "animations" / "cube_rotation.toml"), "--dry-run",
                                   "--no-estimate", "--frames", "0-99999999"])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and "outside the valid frames 0-47" in res.output


@pytest.mark.parametrize("name", ["FileSeqException", "MaxSizeException", "ParseException"])
def test_every_fileseq_exception_is_kept_from_the_user(monkeypatch, name):
    import fileseq.exceptions

    from clbox.anim import frameranges

    exc = getattr(fileseq.exceptions, name)

    class Failing:
        def __init__(self, *a, **k):
            raise exc("boom")

        @staticmethod
        def framesToFrameRange(*a, **k):
            raise exc("boom")

    monkeypatch.setattr(frameranges, "FrameSet", Failing)
    with pytest.raises(frameranges.FrameRangeError) as err:
        parse_frame_ranges("3-5", 0, 47)
    assert "'3-5'" in str(err.value) and err.value.exit_code == 2
    with pytest.raises(frameranges.FrameRangeError):
        frameranges.format_frame_ranges([1, 2, 3])
