"""Built OpenCL programs kept on disk as the driver's binaries, so a new process skips the source build.

Why: PoCL caches its compiled kernels itself, but to find them it preprocesses the whole source with
clang on every build (~45-70 ms for a render program: ~92 KB with its headers and macros), and
pyopencl leaves its own binary cache out for drivers that cache sources (``has_src_build_cache``).
Creating the program from the binary PoCL gave for the same source takes ~10-17 ms. pyopencl's
cache functions are not used directly either: they guard the cache folder with one lock file that a
killed process leaves behind, and every later process then waits a minute for it.

Here nothing is locked: a file is written whole under a temporary name and renamed over its place
(two processes writing the same program write the same bytes), and read back only if it is a regular
file of this user that nobody else may write, its header names the program's key (the source, the
options, the device and driver, the hand-written headers: ``Runtime.program_key``) and its sha256
matches. Anything else (missing, foreign, stale, corrupt, unreadable) is a miss, and an unwritable
folder leaves the cache out silently: the cache only ever changes how fast a program is ready.
The folder is ``$XDG_CACHE_HOME/clbox/programs`` (else ``~/.cache/clbox/programs``), beside the DSL
parser's cache, at most 512 programs (the oldest go first); delete it at any time.
"""
from __future__ import annotations

import hashlib
import logging
from pathlib import Path

from ..fsutil import read_private_file, trim_oldest, user_cache_dir, write_private_file

log = logging.getLogger(__name__)

_FORMAT = b"clbox-program-binary 1"
_MAX_BYTES = 256 << 20  # a render program's binary is ~0.1-2 MB
_MAX_FILES = 512  # beyond this many programs, a save first removes the least recently written quarter


def cache_file(key: str) -> Path | None:
    """Where the program with this key is kept, or None without a usable home for the cache."""
    base = user_cache_dir()
    return None if base is None else base / "programs" / f"{key[:40]}.bin"


def load(key: str) -> bytes | None:
    """The cached binary of the program with this key, or None (the reason is logged at debug level)."""
    path = cache_file(key)
    if path is None:
        return None
    data, why = read_private_file(path, _MAX_BYTES + 4096)
    if data is None:
        log.debug("no cached program %s: %s", key[:12], why)
        return None
    header, _, body = data.partition(b"\n")
    parts = header.split(b" ")
    if len(parts) != 4 or b" ".join(parts[:2]) != _FORMAT or parts[2] != key.encode():
        log.debug("cached program %s: the file is for another program or format", key[:12])
        return None
    if hashlib.sha256(body).hexdigest().encode() != parts[3]:
        log.debug("cached program %s: its checksum does not match (a damaged file)", key[:12])
        return None
    return body


def save(key: str, binary: bytes) -> None:
    """Keep a program's binary under its key (atomically); any failure only leaves the cache out."""
    path = cache_file(key)
    if path is None or not binary or len(binary) > _MAX_BYTES:
        return
    header = b" ".join([_FORMAT, key.encode(), hashlib.sha256(binary).hexdigest().encode()]) + b"\n"
    trim_oldest(path.parent, ".bin", _MAX_FILES)
    failed = write_private_file(path, header + binary, ".program-")
    if failed:
        log.debug("program binary not cached at %s: %s", path, failed)
