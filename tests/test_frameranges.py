"""Tests for clbox.anim.frameranges: farm-style frame lists and their compact formatting."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clbox.anim.frameranges import format_frame_ranges, parse_frame_ranges
from clbox.errors import ClboxError


def test_mixed_items():
    assert parse_frame_ranges("1-30,47,50-60:5", 0, 100) == list(range(1, 31)) + [47, 50, 55, 60]


def test_single_and_range_inclusive():
    assert parse_frame_ranges("7", 0, 10) == [7]
    assert parse_frame_ranges("0-3", 0, 10) == [0, 1, 2, 3]
    assert parse_frame_ranges("10-10", 0, 10) == [10]


def test_steps_colon_and_x():
    assert parse_frame_ranges("1-30:7", 0, 100) == [1, 8, 15, 22, 29]
    assert parse_frame_ranges("1-30x7", 0, 100) == [1, 8, 15, 22, 29]
    assert parse_frame_ranges("0-9:3", 0, 9) == [0, 3, 6, 9]


def test_sorted_unique_and_whitespace():
    assert parse_frame_ranges(" 9, 3-5 ,4, 1 ", 0, 10) == [1, 3, 4, 5, 9]
    assert parse_frame_ranges("5-8,1-6", 0, 10) == [1, 2, 3, 4, 5, 6, 7, 8]


def test_bounds_are_inclusive():
    assert parse_frame_ranges("20-25", 20, 25) == [20, 21, 22, 23, 24, 25]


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
    assert err("-5") == "negative frames are not allowed: '-5'"
    assert err("3--5") == "negative frames are not allowed: '3--5'"
    assert err("1-10:-2") == "negative frames are not allowed: '1-10:-2'"
    assert err("30-1") == "frame range '30-1' runs backwards"
    assert err("1-10:0") == "frame range '1-10:0' has step 0; the step must be at least 1"
    assert err("1,,2") == "empty item in frame range '1,,2'"
    assert err("1,2,") == "empty item in frame range '1,2,'"
    assert err("abc") == "cannot read frame range item 'abc' (expected N, A-B, A-B:step or A-BxStep)"
    assert err("1.5") == "cannot read frame range item '1.5' (expected N, A-B, A-B:step or A-BxStep)"
    assert err("5:2").startswith("cannot read frame range item '5:2'")
    with pytest.raises(ClboxError):
        parse_frame_ranges("1", 5, 2)


def test_format():
    assert format_frame_ranges([0, 1, 2, 3, 7, 9, 10, 11]) == "0-3,7,9-11"
    assert format_frame_ranges([11, 9, 10, 3, 3]) == "3,9-11"
    assert format_frame_ranges([4, 5]) == "4-5"
    assert format_frame_ranges([]) == ""
    with pytest.raises(ClboxError):
        format_frame_ranges([-1, 2])


@given(st.sets(st.integers(0, 300), min_size=1))
@settings(max_examples=200, deadline=None)
def test_format_parse_roundtrip(frames):
    text = format_frame_ranges(frames)
    assert parse_frame_ranges(text, 0, 300) == sorted(frames)
    assert len(text.split(",")) == 1 + sum(1 for f in frames if f + 1 not in frames and f != max(frames))


@given(st.integers(0, 50), st.integers(0, 50), st.integers(1, 12))
@settings(max_examples=200, deadline=None)
def test_step_matches_python_range(a, length, step):
    b = a + length
    assert parse_frame_ranges(f"{a}-{b}:{step}", 0, 100) == list(range(a, b + 1, step))
