"""The finishing steps of a still streamed in strips (a poster): unfinished rows in, finished rows out,
to the same bits as ``finish.finish_passes`` gives the whole frame.

Each step holds the rows its apron needs and no more. The denoiser denoises a block of rows from a
window that starts on OIDN's tile alignment and reaches its overlap past the block (``denoise.tiling``:
OIDN's own tiling is exact that way, at the fixed exposure). The bloom blurs each row as it comes and
the columns block by block on the grid ``bloom.column_blocks`` fixes for the whole frame too, each block
once the rows ``reach`` past it are in. The picture is per pixel. A packed stereo frame is finished eye by
eye, as the whole frame is.
"""
from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np

from ..scene.model import Scene
from ..scene.stereo import STEREO_PACKED, eye_scene, stereo_eyes
from . import bloom as bloomer
from . import denoise as denoiser
from .view import picture, scene_view

Chunk = dict[str, np.ndarray]
PICTURE_PIXELS = 1 << 20  # pixels the view (or the bloom's row pass) works on at a time
COLUMN_GROUP = 512  # columns of the bloom's column pass at a time: its transforms' memory stays small
DENOISE_MEMORY_MB = 512  # OIDN's scratch for a window (measured: no slower on a 4000x576 window than unlimited)
DENOISE_BLOCK_APRONS = 4  # a denoiser block's rows, in aprons (rounded to the alignment): 1.5x the work at most
DENOISED = ("beauty", "albedo", "N")  # what the denoiser's window reads


def _pieces(rows: np.ndarray):
    """Slices of a few rows at a time, PICTURE_PIXELS a piece: per-row (or per-pixel) float64 work in
    pieces keeps its temporaries small."""
    step = max(1, PICTURE_PIXELS // max(1, rows.shape[1]))
    return (slice(a, a + step) for a in range(0, len(rows), step))


class _Rows:
    """Rows [start, end) of some passes, appended at the end and dropped from the start."""

    def __init__(self) -> None:
        self.start = self.end = 0
        self._parts: list[Chunk] = []

    def append(self, chunk: Mapping[str, np.ndarray]) -> None:
        n = len(next(iter(chunk.values())))
        self._parts.append(dict(chunk))
        self.end += n

    def take(self, lo: int, hi: int, names: tuple[str, ...] | None = None) -> Chunk:
        """Rows [lo, hi) of every pass (or of ``names``; held rows only)."""
        assert self.start <= lo <= hi <= self.end, (lo, hi, self.start, self.end)
        out: dict[str, list[np.ndarray]] = {}
        y = self.start
        for part in self._parts:
            n = len(next(iter(part.values())))
            a, b = max(lo, y), min(hi, y + n)
            if a < b:
                for name, v in part.items():
                    if names is None or name in names:
                        out.setdefault(name, []).append(v[a - y:b - y])
            y += n
        return {name: v[0] if len(v) == 1 else np.concatenate(v) for name, v in out.items()}

    def rows(self, name: str, index: np.ndarray, cols: slice) -> np.ndarray:
        """Pass ``name`` at the held rows ``index`` (absolute row numbers, in any order), columns ``cols``."""
        out = None
        y = self.start
        for part in self._parts:
            v = part[name]
            inside = (index >= y) & (index < y + len(v))
            if inside.any():
                if out is None:
                    out = np.empty((len(index),) + v[:, cols].shape[1:], v.dtype)
                out[inside] = v[index[inside] - y, cols]
            y += len(v)
        assert out is not None and index.min() >= self.start and index.max() < self.end
        return out

    def write(self, y: int, x0: int, rows: Mapping[str, np.ndarray]) -> None:
        """Rows from ``y`` into the held rows, from column ``x0``."""
        n = len(next(iter(rows.values())))
        yy = self.start
        for part in self._parts:
            m = len(next(iter(part.values())))
            a, b = max(y, yy), min(y + n, yy + m)
            if a < b:
                for p, v in rows.items():
                    part[p][a - yy:b - yy, x0:x0 + v.shape[1]] = v[a - y:b - y]
            yy += m

    def drop_before(self, y: int) -> None:
        while self._parts:
            n = len(next(iter(self._parts[0].values())))
            if self.start + n > y:
                break
            self._parts.pop(0)
            self.start += n
        if self._parts and y > self.start:  # keep a part's tail: a view would keep its whole base alive
            k = y - self.start
            self._parts[0] = {name: v[k:].copy() for name, v in self._parts[0].items()}
            self.start = y


class _EyeFinisher:
    """One image's (a frame's, or a packed stereo frame's eye's) finishing, rows in order."""

    def __init__(self, scene: Scene, width: int, height: int, keep: tuple[str, ...] | None):
        self.scene, self.h, self.keep = scene, height, keep
        self.denoise, self.bloom = denoiser.wanted(scene), bloomer.wanted(scene)
        self.view = scene_view(scene)
        self._raw, self._light, self._q = _Rows(), _Rows(), _Rows()
        if self.denoise:
            align, apron = denoiser.tiling()
            self._apron = apron
            size = max(align, -(-int(DENOISE_BLOCK_APRONS * apron) // align) * align)
            self._dblocks = [(b0, min(height, b0 + size)) for b0 in range(0, height, size)]
            if len(self._dblocks) > 1 and height <= size + apron:
                self._dblocks = [(0, height)]  # one call: the whole image's own
        if self.bloom:
            s = scene.shading
            self._sigma = float(s.bloom_radius) * height
            self._threshold, self._gain = float(s.bloom_threshold), float(s.bloom)
            self._reach = bloomer.kernel(self._sigma)[1]
            self._bblocks = bloomer.column_blocks(height, self._reach, width)
        self.done = 0  # rows finished

    def held_bytes(self, width: int, inputs: int, kept: int, strip: int) -> int:
        """The bytes this image's finishing holds at its peak, strips of ``strip`` rows coming in:
        ``inputs`` channels a row for the denoiser's window (held, copied, and OIDN's own), the bloom's
        float64 rows and the rows waiting for it (their light and ``kept`` channels), a block's work."""
        total = 0
        if self.denoise:
            window = min(self.h, max(b1 - b0 for b0, b1 in self._dblocks) + 2 * self._apron)
            total += min(self.h, window + strip) * width * 4 * inputs  # the rows held
            total += window * width * 4 * (10 + 16)  # the window's passes, OIDN's images and the result
            total += (DENOISE_MEMORY_MB + 64) * (1 << 20)  # OIDN's scratch limit and its weights
        if self.bloom:
            block = max(b1 - b0 for b0, b1 in self._bblocks)
            total += min(self.h, block + 2 * self._reach + strip) * width * 3 * 8  # the rows blurred along
            total += min(self.h, block + self._reach + strip) * width * 4 * (3 + kept)  # the rows waiting
            total += block * width * 4 * (2 * 3 + 4 + 2 * kept)  # a block's light (taken, lit), its picture
            total += (block + 4 * self._reach) * min(width, COLUMN_GROUP) * 3 * 8 * 4  # a column group's transforms
        if self.denoise or self.bloom:
            total += PICTURE_PIXELS * 3 * 8 * 6  # a piece of the view's (or the row pass's) float64 work
        return total

    def feed(self, chunk: Mapping[str, np.ndarray]) -> Iterator[tuple[int, Chunk]]:
        """The next rows in; the rows now finished out, (y0, passes)."""
        if not self.denoise:
            yield from self._lit(dict(chunk))
            return
        self._raw.append(chunk)
        while self._dblocks and self._raw.end >= min(self.h, self._dblocks[0][1] + self._apron):
            b0, b1 = self._dblocks.pop(0)
            lo, hi = max(0, b0 - self._apron), min(self.h, b1 + self._apron)
            window = self._raw.take(lo, hi, DENOISED)
            clean = denoiser.denoised_beauty(window, DENOISE_MEMORY_MB)[b0 - lo:b1 - lo]
            del window
            rows = self._raw.take(b0, b1)
            rows[denoiser.NOISY] = rows["beauty"]
            rows["beauty"] = clean
            nxt = self._dblocks[0][0] if self._dblocks else self.h
            self._raw.drop_before(max(0, nxt - self._apron))
            yield from self._lit(rows)

    def _lit(self, rows: Chunk) -> Iterator[tuple[int, Chunk]]:
        """Denoised rows (or raw, without the denoiser): their light, bloomed as blocks complete."""
        light = rows["beauty"][..., :3] + rows["background"]
        if self.keep is not None:  # what the file takes and no more waits for the bloom
            names = self.keep + ((denoiser.NOISY,) if "beauty" in self.keep else ())
            rows = {p: v for p, v in rows.items() if p in names and p != "RGBA"}
        if not self.bloom:
            yield self._finished(self.done, rows, light)
            return
        self._light.append({"light": light, **rows})
        q = np.empty(light.shape, np.float64)
        for piece in _pieces(light):  # a row's blur is its own
            q[piece] = bloomer.blur_rows(bloomer.bright_part(light[piece], self._threshold), self._sigma)
        self._q.append({"q": q})
        while self._bblocks and self._q.end >= min(self.h, self._bblocks[0][1] + self._reach):
            b0, b1 = self._bblocks.pop(0)
            index = bloomer.reflected_rows(b0 - self._reach, b1 + self._reach, self.h)
            held = self._light.take(b0, b1)
            lit = held.pop("light").copy()
            for c0 in range(0, lit.shape[1], COLUMN_GROUP):  # a column's blur is its own: a few at a time
                cols = slice(c0, c0 + COLUMN_GROUP)
                blurred = bloomer.blur_column_block(self._q.rows("q", index, cols), self._sigma)
                np.maximum(blurred, 0.0, out=blurred)
                lit[:, cols] += (self._gain * blurred).astype(np.float32)
            nxt = self._bblocks[0][0] if self._bblocks else self.h
            self._q.drop_before(max(0, nxt - self._reach))
            self._light.drop_before(b1)
            yield self._finished(b0, held, lit)

    def _finished(self, y0: int, rows: Chunk, light: np.ndarray) -> tuple[int, Chunk]:
        done = dict(rows)
        rgba = np.empty(light.shape[:2] + (4,), np.float32)
        for piece in _pieces(light):  # the view is per pixel
            rgba[piece] = picture(light[piece], self.scene, self.view)
        done["RGBA"] = rgba
        self.done = y0 + len(light)
        if self.keep is None:
            return y0, done
        names = self.keep + ((denoiser.NOISY,) if "beauty" in self.keep and denoiser.NOISY in done else ())
        return y0, {p: done[p] for p in names if p in done}


class StripFinisher:
    """A streamed frame's finishing: ``feed(y0, passes)`` the unfinished strips in order (the passes
    ``finish.with_inputs`` names), each call yielding the finished rows now ready, in order, as
    ``(y0, passes)`` with the passes ``keep`` names (None: all)."""

    def __init__(self, scene: Scene, keep: tuple[str, ...] | None):
        self.width, self.height = int(scene.render.width), int(scene.render.height)
        packed = scene.fractal.dim >= 3 and scene.camera.stereo in STEREO_PACKED
        self._eyes = [(rect, _EyeFinisher(eye_scene(scene, name) if packed else scene, rect[2], rect[3], keep))
                      for name, rect in stereo_eyes(scene)]
        self._fed = self._sent = 0
        self._out = _Rows()  # finished rows of a packed frame, waiting for the other eye

    def held_bytes(self, inputs: int, kept: int, strip: int) -> int:
        """The bytes the finishing holds at its peak (the memory preflight's term): ``inputs`` channels a
        row come in, in strips of ``strip`` rows; ``kept`` go to the file."""
        return sum(eye.held_bytes(rect[2], inputs, kept, strip) for rect, eye in self._eyes)

    def feed(self, y0: int, passes: Mapping[str, np.ndarray]) -> Iterator[tuple[int, Chunk]]:
        if y0 != self._fed:
            raise ValueError(f"strips must come in order: rows from {self._fed}, not {y0}")
        n = len(next(iter(passes.values())))
        self._fed += n
        if len(self._eyes) == 1:
            for y, rows in self._eyes[0][1].feed(passes):
                self._sent = y + len(next(iter(rows.values())))
                yield y, rows
            return
        for (x0, ey, w, h), eye in self._eyes:
            a, b = max(y0, ey), min(y0 + n, ey + h)
            if a < b:
                part = {p: v[a - y0:b - y0, x0:x0 + w] for p, v in passes.items()}
                for y, rows in eye.feed(part):
                    self._place(ey + y, x0, rows)
        yield from self._ready()

    def _place(self, y: int, x0: int, rows: Chunk) -> None:
        """An eye's finished rows into the frame's waiting rows (zeros where no eye is yet)."""
        n = len(next(iter(rows.values())))
        if self._out.end < y + n:
            grow = y + n - self._out.end
            self._out.append({p: np.zeros((grow, self.width) + v.shape[2:], v.dtype) for p, v in rows.items()})
        self._out.write(y, x0, rows)

    def _ready(self) -> Iterator[tuple[int, Chunk]]:
        if all(eye.done >= eye.h for _, eye in self._eyes) and self._out.end < self.height and self._out._parts:
            # rows no eye covers (an odd height or width halved): black, as in the whole frame
            like = self._out._parts[-1]
            self._out.append({p: np.zeros((self.height - self._out.end,) + v.shape[1:], v.dtype)
                              for p, v in like.items()})
        until = min(ey + eye.done if eye.done < h else self.height for (_, ey, _, h), eye in self._eyes)
        until = min(until, self._out.end)
        if until > self._sent:
            rows = self._out.take(self._sent, until)
            y, self._sent = self._sent, until
            self._out.drop_before(until)
            yield y, rows

    def close(self) -> None:
        """Every row fed and sent (a check: the caller's file is complete)."""
        if self._fed != self.height or self._sent != self.height:
            raise RuntimeError(f"a streamed frame's finishing ended at row {self._sent} of {self.height}")
