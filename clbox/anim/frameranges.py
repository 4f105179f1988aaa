"""Frame-range lists in the render-farm / oiiotool style: ``1-30,47,50-60:5``.

Used to pick which frames of an animation to (re-)render, so mistakes must be loud: a frame
outside the animation or a malformed item is an error naming the item, never silently dropped.
"""
from __future__ import annotations

import re
from collections.abc import Iterable

from clbox.errors import ClboxError

__all__ = ["parse_frame_ranges", "format_frame_ranges"]

_ITEM_RE = re.compile(r"^([0-9]+)(?:\s*-\s*([0-9]+)(?:\s*[:x]\s*([0-9]+))?)?$")


def parse_frame_ranges(text: str, first: int, last: int) -> list[int]:
    """The sorted, unique frames named by ``text``, each checked to lie in [first, last].

    Items are comma-separated: ``N``, ``A-B`` (inclusive), ``A-B:S`` or ``A-BxS`` (every S-th frame
    from A). Whitespace around items is ignored; negative frames, backwards ranges, zero steps and
    empty items are errors.
    """
    if first > last:
        raise ClboxError(f"no frames to choose from ({first}-{last} is empty)")
    if not isinstance(text, str) or not text.strip():
        raise ClboxError("empty frame range")
    frames: set[int] = set()
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            raise ClboxError(f"empty item in frame range '{text.strip()}'")
        m = _ITEM_RE.match(item)
        if not m:
            compact = item.replace(" ", "")
            if compact.startswith("-") or any(sep + "-" in compact for sep in ("-", ":", "x")):
                raise ClboxError(f"negative frames are not allowed: '{item}'")
            raise ClboxError(f"cannot read frame range item '{item}' (expected N, A-B, A-B:step or A-BxStep)")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        step = int(m.group(3)) if m.group(3) is not None else 1
        if b < a:
            raise ClboxError(f"frame range '{item}' runs backwards")
        if step < 1:
            raise ClboxError(f"frame range '{item}' has step {step}; the step must be at least 1")
        if a < first or b > last:
            raise ClboxError(f"frame range item '{item}' is outside the valid frames {first}-{last}")
        frames.update(range(a, b + 1, step))
    return sorted(frames)


def format_frame_ranges(frames: Iterable[int]) -> str:
    """The compact text for a set of frames, runs collapsed: [0,1,2,3,7,9,10,11] -> '0-3,7,9-11'.

    The inverse of parse_frame_ranges (order and duplicates are ignored); an empty set gives ''.
    """
    values = sorted(set(int(f) for f in frames))
    if values and values[0] < 0:
        raise ClboxError(f"negative frames are not allowed: {values[0]}")
    parts: list[str] = []
    i = 0
    while i < len(values):
        j = i
        while j + 1 < len(values) and values[j + 1] == values[j] + 1:
            j += 1
        parts.append(str(values[i]) if i == j else f"{values[i]}-{values[j]}")
        i = j + 1
    return ",".join(parts)
