"""`clbox verify`: re-render a sample of a finished sequence's frames and compare them with the manifest.

A frame is reproduced when everything that determines it matches: the pixels of every pass, exactly
(NaN equal to NaN, inf to inf), and the provenance stored in the file. For each sampled frame this
checks, in order: the file is there; its checksum is the manifest's (nothing changed or damaged it
since); its frame hash is the manifest's; and a fresh render, written the same way, has the
manifest's checksum (the writer stamps no time into headers, so it normally has) or else the same
passes and provenance (a file from another kernel build, or one with an older clbox's timestamp).
A mismatch reports how far the pixels differ, so a real numerical difference (another device or
build) can be told from a changed file. Packet kernels of any width and shape give the same pixels;
the scalar kernel gives the same pixels as they do except where they march 8x4-pixel tiles as cones
(interior views of images with small enough pixels, docs/performance.md "Cone marching"): there a
frame re-rendered by the other kind of kernel differs within the march's tolerance, and is reported
as differing.
"""
from __future__ import annotations

import random
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Settings
from ..errors import ClboxError


@dataclass
class FrameCheck:
    index: int
    file: str
    ok: bool
    message: str = ""
    max_difference: float | None = None


@dataclass
class VerifyReport:
    folder: Path
    frames: int
    checks: list[FrameCheck] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def lines(self) -> list[str]:
        out = [f"frame {c.index:>5}  {c.file}: "
               + (("identical" + (f" ({c.message})" if c.message else "")) if c.ok else "DIFFERS: " + c.message)
               for c in self.checks]
        bad = sum(not c.ok for c in self.checks)
        out.append(f"{len(self.checks)} of {self.frames} frames re-rendered: "
                   + ("all reproduce the manifest" if not bad else f"{bad} differ"))
        return out


def sample_indices(indices: list[int], n: int | None, seed: int = 0) -> list[int]:
    """The first and last frames and a seeded random choice between them (all when n is None)."""
    indices = sorted(indices)
    if n is None or n >= len(indices):
        return indices
    if n <= 0:
        raise ClboxError(f"--sample must be at least 1, got {n}")
    ends = [indices[0], indices[-1]][:n]
    middle = indices[1:-1]
    rest = random.Random(seed).sample(middle, max(0, min(n - len(ends), len(middle))))
    return sorted(set(ends + rest))


def verify(folder: Path, sample: int | None = 3, *, seed: int = 0, settings: Settings | None = None,
           renderer=None, progress=None) -> VerifyReport:
    """Re-render ``sample`` frames of ``folder`` (None: every frame) and compare with its manifest."""
    from .manifest import NAME, Manifest

    folder = Path(folder)
    if not (folder / NAME).is_file():
        raise ClboxError(f"{folder} has no {NAME}: verify checks a sequence written by `clbox animate`")
    manifest = Manifest.load(folder)
    if not manifest.frames:
        raise ClboxError(f"{folder / NAME} lists no frames")
    report = VerifyReport(folder, len(manifest.frames))
    chosen = sample_indices(list(manifest.frames), sample, seed)
    for k, index in enumerate(chosen):
        entry = manifest.frames[index]
        report.checks.append(_check_frame(folder, index, entry, settings, renderer))
        if progress is not None:
            progress(k + 1, len(chosen))
    return report


def _check_frame(folder: Path, index: int, entry: dict, settings, renderer) -> FrameCheck:
    from ..farm.tasks import frame_file, renderer_for
    from ..output import file_checksum, read_image, read_metadata, write_image
    from .still import following_from_metadata, scene_from_image, times_from_metadata

    name = entry.get("file", "?")
    path = folder / name

    def fail(message, diff=None):
        return FrameCheck(index, name, False, message, diff)

    if not path.is_file():
        return fail("the file is missing")
    if file_checksum(path) != entry.get("sha256"):
        return fail("the file's checksum is not the manifest's (changed or damaged since it was written)")
    try:
        meta = read_metadata(path)
        scene = scene_from_image(path)
    except ClboxError as err:
        return fail(f"its metadata cannot be read: {err}")
    if meta.get("frame_hash") != entry.get("hash"):
        return fail("its frame hash is not the manifest's")
    r = renderer or renderer_for(settings)
    passes = None if path.suffix.lower() == ".exr" else ("RGBA",)
    times = times_from_metadata(meta, path)
    out = r.render(scene, passes=passes, times=times)
    frame = {"index": int(meta.get("frame", index)), "scene": scene, "hash": meta["frame_hash"], "times": times,
             "following": following_from_metadata(meta, scene, path)}
    fresh_passes, fresh_meta, header = frame_file(frame, out.passes, out.kernel_hash, meta.get("animation", ""),
                                                  meta.get("fps"))
    with tempfile.TemporaryDirectory(prefix="clbox-verify-") as tmp:
        again = Path(tmp) / path.name
        write_image(again, fresh_passes, fresh_meta, header=header)
        if file_checksum(again) == entry.get("sha256"):
            return FrameCheck(index, name, True)
        old, new = read_image(path), read_image(again)
    same, diff = compare_passes(old, new)
    stored = {k: v for k, v in meta.items() if k != "kernel_hash"}
    provenance = stored == {k: v for k, v in fresh_meta.items() if k != "kernel_hash"}
    other_kernel = out.kernel_hash != entry.get("kernel_hash")
    if same and provenance:
        # What determines the frame matches; only bytes that do not (the kernel build's hash in the
        # metadata, or a header timestamp of a file written before clbox left it out) differ.
        why = "same pixels from another kernel build" if other_kernel else \
            "same pixels and provenance; the file's bytes differ (a header time stamp or another compression " \
            "level: written by an older clbox?)"
        return FrameCheck(index, name, True, why, 0.0)
    if same:
        return fail("same pixels, but the provenance stored in the file is not what a fresh render records", 0.0)
    why = "a fresh render has other pixels"
    if other_kernel:
        why += (f" (kernel {out.kernel_hash[:12]} here, {str(entry.get('kernel_hash'))[:12]} in the manifest; "
                "packet and scalar kernels differ where the packet kernels march pixel tiles as cones)")
    if diff is not None:
        why += f"; largest pixel difference {diff:.3g}"
    return fail(why, diff)


def compare_passes(old: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> tuple[bool, float | None]:
    """(every pass identical, the largest difference): exact, NaN equal to NaN and +inf to +inf, so
    a depth pass of ray misses compares without warnings; a value against inf or NaN differs by inf."""
    if set(old) != set(new) or any(old[p].shape != new[p].shape for p in old):
        return False, None
    same, largest = True, 0.0
    for p in old:
        a, b = old[p].astype(np.float64), new[p].astype(np.float64)
        equal = (a == b) | (np.isnan(a) & np.isnan(b))
        if equal.all():
            continue
        same = False
        bad = ~equal
        finite = bad & np.isfinite(a) & np.isfinite(b)
        largest = max(largest, float(np.abs(a[finite] - b[finite]).max()) if finite.any() else 0.0)
        if (bad & ~finite).any():
            largest = float("inf")
    return same, largest
