"""Frame-range lists in the VFX (fileseq / Nuke) syntax: ``1-100x2,120,130-140``.

Used to pick which frames of an animation to (re-)render, so mistakes must be loud: a frame outside
the animation or a malformed item is an error naming the item, never silently dropped.

The ranges are read by `fileseq <https://github.com/justinfx/fileseq>`_ (``FrameSet``), the library
pipelines use for exactly this (its syntax is Nuke's and most studio tools'). It is well kept: MIT,
pure Python with no dependencies of its own (its ANTLR runtime is vendored), typed (``py.typed``),
at major version 3 with Go and C++ ports sharing one grammar. So clbox's ``--frames`` means what the
same text means everywhere else in a pipeline, not a dialect of our own. What clbox adds is the
checking: every item is read on its own, so an error names the item, and the frames must lie in the
animation.

The syntax (fileseq's): items joined by commas, each ``N``, ``A-B`` (inclusive; ``10-1`` counts
down), ``A-BxS`` (every S-th frame from A), ``A-ByS`` (fill: the frames of A-B that A-BxS skips).
Negative frames are read as fileseq reads them (``-5``, ``3--5``, ``-10--5``) and are accepted only
where the range allows them (``first < 0``); for an animation (frames 0..N-1) they are an error.
The result is in fileseq's order, each frame once (the first time it is named): ``9,3-5`` is
``[9, 3, 4, 5]`` and renders in that order.

``:`` is refused, in every item. In fileseq ``A-B:S`` means *staggered* (A-BxS, then A-Bx(S-1), ...
then A-B, each frame once), but clbox used to read ``50-60:2`` as "every 2nd frame". Both readings
are valid text, so accepting it would silently turn a scripted ``--frames 1-100:10`` (10 frames) into
all 100 frames in a different order. Refusing it costs nothing: the error says ``A-BxS`` for the step,
and the stagger is exactly the x-chain ``A-BxS,A-Bx(S-1),...,A-B`` (duplicates are dropped keeping
the first, as fileseq does), which this parser accepts and which means the same in both readings.
Subframes (``1-3x0.5``, fileseq's ``allow_subframes``) are not frames clbox renders and are refused.
"""
from __future__ import annotations

import re
from collections.abc import Iterable

from fileseq import FrameSet
from fileseq.exceptions import FileSeqException, MaxSizeException, ParseException

from clbox.errors import ClboxError

__all__ = ["FrameRangeError", "parse_frame_ranges", "format_frame_ranges"]


# Everything fileseq raises (MaxSizeException is a ValueError, not a FileSeqException)
_FILESEQ_ERRORS = (FileSeqException, MaxSizeException, ParseException)


class FrameRangeError(ClboxError):
    """A --frames text clbox cannot use: bad command-line input, exit status 2 (as click's usage errors)."""

    exit_code = 2


def _max_frames() -> int:
    """fileseq's limit on the frames one range may expand to (its MAX_FRAME_SIZE, 10 million in 3.x)."""
    from fileseq import constants

    return int(getattr(constants, "MAX_FRAME_SIZE", 10_000_000))

# One item, checked here so that errors name it; fileseq then expands it (and defines its meaning).
_ITEM_RE = re.compile(r"^(-?[0-9]+)(?:\s*-\s*(-?[0-9]+)(?:\s*([xy:])\s*(-?[0-9]+))?)?$")
_EXPECTED = "expected N, A-B, A-BxStep or A-ByStep"


def _stagger_chain(a: str, b: str, n: int) -> str:
    """The x-chain that spells fileseq's A-B:n stagger: 'A-Bxn,...,A-Bx2,A-B'."""
    steps = [f"{a}-{b}x{s}" for s in range(n, 1, -1)] + [f"{a}-{b}"]
    if len(steps) > 4:
        steps = steps[:2] + ["..."] + steps[-1:]
    return ",".join(steps)


def _colon_error(item: str, a: str, b: str, n: int) -> FrameRangeError:
    why = (f"frame range item '{item}': ':' is refused, because it now means \"staggered\" (fileseq/Nuke) "
           f"where clbox used to read it as a step; ")
    if n == 1:
        return FrameRangeError(why + f"write {a}-{b} (every frame, what ':1' means in both readings)")
    return FrameRangeError(why + f"write {a}-{b}x{n} for every {_nth(n)} frame, or {_stagger_chain(a, b, n)} "
                            f"for the staggered order")


def _nth(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def parse_frame_ranges(text: str, first: int, last: int) -> list[int]:
    """The frames named by ``text`` in fileseq's order, each once, each checked to lie in [first, last].

    Items are comma-separated: ``N``, ``A-B`` (inclusive, ``10-1`` counts down), ``A-BxS`` (every S-th
    frame from A) or ``A-ByS`` (the frames A-BxS leaves out). Whitespace around items and separators is
    ignored. Empty items, steps below 1, subframes, ``:`` (see the module docstring), items that name no
    frame and frames outside [first, last] are errors naming the item.
    """
    if first > last:
        raise FrameRangeError(f"no frames to choose from ({first}-{last} is empty)")
    if not isinstance(text, str) or not text.strip():
        raise FrameRangeError("empty frame range")
    out: list[int] = []
    seen: set[int] = set()
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            raise FrameRangeError(f"empty item in frame range '{text.strip()}'")
        for frame in _item_frames(item, first, last):
            if frame not in seen:
                seen.add(frame)
                out.append(frame)
    return out


def _item_frames(item: str, first: int, last: int) -> list[int]:
    m = _ITEM_RE.match(item)
    if not m:
        raise FrameRangeError(f"cannot read frame range item '{item}' ({_EXPECTED})")
    a, b, sep, step = m.groups()
    if step is not None:
        if int(step) < 1:
            raise FrameRangeError(f"frame range '{item}' has step {int(step)}; the step must be at least 1")
        if sep == ":":
            raise _colon_error(item, a, b, int(step))
    ends = [int(a)] + ([int(b)] if b is not None else [])
    if min(ends) < 0 <= first:
        raise FrameRangeError(f"negative frames are not allowed: '{item}'")
    if min(ends) < first or max(ends) > last:  # before fileseq expands it (0-99999999 is 10^8 frames)
        raise FrameRangeError(f"frame range item '{item}' is outside the valid frames {first}-{last}")
    compact = re.sub(r"\s+", "", item)
    try:
        frames = [int(f) for f in FrameSet(compact)]
    except MaxSizeException:
        raise FrameRangeError(f"frame range item '{item}' names more frames than a range may: at most "
                              f"{_max_frames()}") from None
    except _FILESEQ_ERRORS as exc:  # not expected after the checks above; keep fileseq's reason
        raise FrameRangeError(f"cannot read frame range item '{item}' ({_EXPECTED}): {exc}") from None
    if not frames:
        raise FrameRangeError(f"frame range item '{item}' names no frames")
    low, high = min(frames), max(frames)
    if low < 0 <= first:
        raise FrameRangeError(f"negative frames are not allowed: '{item}'")
    if low < first or high > last:
        raise FrameRangeError(f"frame range item '{item}' is outside the valid frames {first}-{last}")
    return frames


def format_frame_ranges(frames: Iterable[int]) -> str:
    """fileseq's compact text for a set of frames: [1, 2, 3, 5, 7, 9] -> '1-3,5-9x2'.

    The frames are sorted and each taken once (order and duplicates are ignored), so
    ``parse_frame_ranges(format_frame_ranges(fs), lo, hi) == sorted(set(fs))``; an empty set gives ''.
    Negative frames are refused: an animation's frames are numbered from 0.
    """
    values = sorted(set(int(f) for f in frames))
    if values and values[0] < 0:
        raise FrameRangeError(f"negative frames are not allowed: {values[0]}")
    try:
        return FrameSet.framesToFrameRange(values, sort=False)
    except _FILESEQ_ERRORS as exc:
        raise FrameRangeError(f"cannot write frames {values[0]}-{values[-1]} as a frame range: {exc}") from None
