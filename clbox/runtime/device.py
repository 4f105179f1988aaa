"""Device selection and the per-process OpenCL context, queue and program memo.

A PoCL CPU device is chosen by default with no environment needed; a device spec (``--device``,
``CLBOX_DEVICE`` or pyopencl's own ``PYOPENCL_CTX``, read into clbox.config.Settings at the edge)
chooses another as ``platform[:device]`` by index or by a case-insensitive piece of the name.
Everything is created lazily so ``clbox --help`` stays fast and each farm worker builds its own context.
"""
from __future__ import annotations

import hashlib
import logging
import os
import re
import threading
import time
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import DeviceError, KernelBuildError

log = logging.getLogger(__name__)

NO_PLATFORM = ("No OpenCL platform was found. clbox renders on the CPU through PoCL: install it with "
               "`pip install 'pyopencl[pocl]'` (or `apt-get install pocl-opencl-icd`), then run `clbox devices`.")


def _cl():
    import pyopencl as cl  # deferred: importing pyopencl costs ~0.2 s

    return cl


@lru_cache(maxsize=1)
def kernels_dir() -> Path:
    """The hand-written OpenCL sources: inside the installed package, or kernels/ in a checkout."""
    packaged = Path(str(resources.files("clbox"))) / "kernels"
    if (packaged / "clbox_common.h").is_file():
        return packaged
    repo = Path(__file__).resolve().parents[2] / "kernels"
    if (repo / "clbox_common.h").is_file():
        return repo
    raise DeviceError("clbox's OpenCL kernels are missing from this installation (expected clbox/kernels)")


def _platforms():
    cl = _cl()
    try:
        return cl.get_platforms()
    except cl.Error:  # the ICD loader found no platform at all
        return []


def _device_type(bits: int) -> str:
    """CPU, GPU, ACCELERATOR... from the type bitfield (pyopencl's to_string also prints pseudo-flags
    such as ALL for a device that sets every bit, as Oclgrind does)."""
    t = _cl().device_type
    names = [n for n in ("CPU", "GPU", "ACCELERATOR", "CUSTOM") if bits & getattr(t, n, 0)]
    return " | ".join(names) or "DEFAULT"


def list_devices() -> list[dict]:
    """Every platform and device, for `clbox devices`."""
    rows = []
    for pi, p in enumerate(_platforms()):
        for di, d in enumerate(p.get_devices()):
            rows.append({
                "id": f"{pi}:{di}", "platform": p.name, "device": d.name,
                "type": _device_type(d.type), "compute_units": d.max_compute_units,
                "opencl": d.version, "fp64": "cl_khr_fp64" in d.extensions,
                "vector_width_float": d.preferred_vector_width_float,
            })
    return rows


def _match(items, spec: str, what: str):
    if spec.isdigit():
        i = int(spec)
        if i < len(items):
            return items[i]
        raise DeviceError(f"there is no OpenCL {what} {i} (found {len(items)}); run `clbox devices`")
    for item in items:
        if spec.lower() in item.name.lower():
            return item
    names = ", ".join(repr(i.name) for i in items) or "none"
    raise DeviceError(f"no OpenCL {what} matches {spec!r} (found {names}); run `clbox devices`")


def choose_device(spec: str | None = None):
    """The device for spec, or else the first PoCL CPU device.

    Start-up cost, measured (2 cores, PoCL and Oclgrind registered): importing pyopencl ~40-100 ms,
    get_platforms ~15-25 ms (the ICD loader opens every vendor library; it holds the GIL, so it cannot
    overlap other start-up work), get_devices ~0.01-0.07 ms a platform, a context and queue 0.5 ms.
    So nothing is cached on disk (live platform handles are needed anyway) and only platforms that
    could still give the best device are asked for their devices."""
    cl = _cl()
    platforms = _platforms()
    if not platforms:
        raise DeviceError(NO_PLATFORM)
    if spec:
        pspec, _, dspec = spec.partition(":")
        platform = _match(platforms, pspec, "platform")
        devices = platform.get_devices()
        if not devices:
            raise DeviceError(f"OpenCL platform {platform.name!r} has no devices")
        return _match(devices, dspec, "device") if dspec else devices[0]
    # Prefer PoCL's CPU device, never a simulator such as Oclgrind that may be listed first: the
    # highest score wins, the first in platform and device order among equals.
    def platform_score(p) -> int:
        name = p.name.lower()
        return ("portable computing language" in name) * 2 - ("oclgrind" in name) * 4

    # Among equals, a PoCL built for a named CPU beats one that fell back to "generic" (pip's PoCL on a
    # processor its LLVM predates: slow at best, and on AMD Zen 5 it cannot compile at all).
    best = None  # (score, named CPU, -platform index, -device index, device)
    for pi, p in sorted(enumerate(platforms), key=lambda ip: -platform_score(ip[1])):
        base = platform_score(p)
        if best is not None and base + 1 < best[0]:
            break  # neither this platform's devices nor later ones can score higher or tie
        for di, d in enumerate(p.get_devices()):
            named = "-generic" not in str(getattr(d, "version", "")).lower()
            cand = (base + bool(d.type & cl.device_type.CPU), named, -pi, -di)
            if best is None or cand > best[:4]:
                best = (*cand, d)
    if best is None:
        raise DeviceError(NO_PLATFORM)
    return best[4]


@dataclass
class Runtime:
    """One context and in-order queue on one device, and every program built on it.

    Programs are memoised by sha256(source + options + device), kernels by (program, name), so a
    process builds each kernel structure once however many frames it renders (``builds`` counts)."""

    device: Any  # pyopencl objects (untyped)
    context: Any = None
    queue: Any = None
    builds: int = 0
    binary_hits: int = 0  # programs of this process made from the on-disk binary cache
    _programs: dict = field(default_factory=dict)
    _kernels: dict = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self):
        cl = _cl()
        self.context = cl.Context([self.device])
        self.queue = cl.CommandQueue(self.context)

    @property
    def has_fp64(self) -> bool:
        return "cl_khr_fp64" in self.device.extensions

    def describe(self) -> str:
        return f"{self.device.platform.name} / {self.device.name}"

    def program_key(self, source: str, options: tuple[str, ...]) -> str:
        d = self.device
        ident = "\0".join([source, " ".join(options), d.platform.name, d.platform.version, d.name, d.version,
                           d.driver_version, kernel_digest()])
        return hashlib.sha256(ident.encode()).hexdigest()

    def build(self, source: str, options: tuple[str, ...] = (), *, save_as: str = "kernel") -> object:
        """A built program for source, from memory if this process built it before."""
        cl = _cl()
        key = self.program_key(source, options)
        with self._lock:
            prg = self._programs.get(key)
            if prg is not None:
                return prg
            opts = [*options, "-I", str(kernels_dir())]
            t0 = time.perf_counter()
            prg = self._from_binary_cache(key, opts)
            if prg is None:
                try:
                    prg = cl.Program(self.context, source).build(options=opts)
                except cl.RuntimeError as err:
                    unknown_cpu = _unknown_cpu(str(err))
                    if unknown_cpu:
                        raise DeviceError(
                            f"{self.describe()} cannot compile for this processor: its LLVM does not know the CPU "
                            f"(the build says: unknown target CPU '{unknown_cpu}'). pip's PoCL (LLVM 14) predates "
                            f"this CPU; install your distribution's PoCL (Debian/Ubuntu: apt-get install "
                            f"pocl-opencl-icd), which clbox then picks, or choose another device with --device "
                            f"(clbox devices lists them)") from None
                    path = _save_failed_source(source, save_as, key)
                    raise KernelBuildError(
                        f"OpenCL could not build the generated kernel; this is a clbox bug if the scene was "
                        f"accepted. Source saved to {path}\n{_build_log_tail(str(err))}") from None
                self._to_binary_cache(key, prg)
            self.builds += 1
            log.debug("built %s in %.3f s (%s)", save_as, time.perf_counter() - t0, key[:12])
            self._programs[key] = prg
            return prg

    def ready(self, source: str, options: tuple[str, ...] = ()) -> bool:
        """Whether a build of this program is quick: built in this process, or its binary in the cache."""
        key = self.program_key(source, options)
        if key in self._programs:
            return True
        if not self.caches_binaries:
            return False
        from . import program_cache

        path = program_cache.cache_file(key)
        return path is not None and path.is_file()

    @property
    def caches_binaries(self) -> bool:
        """Whether built programs are kept as binaries (clbox.runtime.program_cache): on PoCL, whose
        own cache still preprocesses every source it is given."""
        return "portable computing language" in self.device.platform.name.lower()

    def _from_binary_cache(self, key: str, opts: list[str]):
        """The program built from its cached binary, or None (not cached, or the driver refused it)."""
        if not self.caches_binaries:
            return None
        from . import program_cache

        binary = program_cache.load(key)
        if binary is None:
            return None
        cl = _cl()
        try:
            prg = cl.Program(self.context, [self.device], [binary]).build(options=opts)
        except cl.Error as err:  # another driver build behind the same version strings, say
            log.debug("cached program %s refused by the driver: %s", key[:12], err)
            return None
        self.binary_hits += 1
        return prg

    def _to_binary_cache(self, key: str, prg) -> None:
        if not self.caches_binaries:
            return
        from . import program_cache

        try:
            binary = prg.get_info(_cl().program_info.BINARIES)[0]
        except Exception as err:  # pragma: no cover - a driver without binaries
            log.debug("no binary for program %s: %s", key[:12], err)
            return
        program_cache.save(key, bytes(binary))

    def kernel(self, program, name: str):
        """The one Kernel object per (program, name): pyopencl warns on repeated retrieval."""
        cl = _cl()
        k = (id(program), name)
        with self._lock:
            kern = self._kernels.get(k)
            if kern is None:
                kern = self._kernels[k] = cl.Kernel(program, name)
            return kern


def _unknown_cpu(log: str) -> str | None:
    """The CPU name of a driver's "unknown target CPU 'NAME'" build error: an LLVM older than the
    processor (pip's PoCL 3.0 on AMD Zen 5 falls back to 'generic', which its clang refuses)."""
    m = re.search(r"unknown target CPU '([^']*)'", log)
    return m.group(1) if m else None


def _build_log_tail(text: str, lines: int = 30) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


def _save_failed_source(source: str, name: str, key: str) -> Path:
    import tempfile

    folder = Path(tempfile.gettempdir()) / "clbox-failed-builds"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}-{key[:12]}.cl"
    path.write_text(source)
    return path


@lru_cache(maxsize=1)
def kernel_digest() -> str:
    """Hash of the hand-written headers, so an edited kernel file never reuses a stale program."""
    h = hashlib.sha256()
    for p in sorted(kernels_dir().glob("*")):
        if p.suffix in (".h", ".cl"):
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


_RUNTIMES: dict[str | None, Runtime] = {}
_RT_LOCK = threading.Lock()


def runtime_started() -> bool:
    """Whether this process has initialised OpenCL (after which PoCL's thread count is fixed)."""
    return bool(_RUNTIMES)


def limit_pocl_threads(threads: int) -> bool:
    """Give PoCL's CPU device this many threads and compute units in this process, unless OpenCL is
    already initialised or the process's environment already says. PoCL reads its configuration
    from the environment when its platform loads and has no other interface, so this is the one
    place clbox writes ``os.environ``: it configures PoCL, it carries no clbox setting. Returns
    whether the limit was set."""
    if runtime_started() or "POCL_MAX_PTHREAD_COUNT" in os.environ:
        return False
    for k, v in pocl_env(threads).items():
        os.environ.setdefault(k, v)
    return True


def pocl_env(threads: int) -> dict[str, str]:
    """The environment that gives PoCL's CPU device this many threads and compute units."""
    threads_text = str(max(1, int(threads)))
    return {"POCL_MAX_PTHREAD_COUNT": threads_text, "POCL_CPU_MAX_CU_COUNT": threads_text}


def get_runtime(spec: str | None = None) -> Runtime:
    """The process's runtime for a device spec (None: the default device), created on first use."""
    with _RT_LOCK:
        rt = _RUNTIMES.get(spec)
        if rt is None:
            rt = Runtime(choose_device(spec))
            log.info("OpenCL device: %s", rt.describe())
            _RUNTIMES[spec] = rt
        return rt
