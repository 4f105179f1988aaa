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
parser's cache; delete it at any time.
"""
from __future__ import annotations

import hashlib
import logging
import os
import stat
import tempfile
from pathlib import Path

from ..fsutil import user_cache_dir

log = logging.getLogger(__name__)

_FORMAT = b"clbox-program-binary 1"
_MAX_BYTES = 256 << 20  # a render program's binary is ~1-2 MB


def cache_file(key: str) -> Path | None:
    """Where the program with this key is kept, or None without a usable home for the cache."""
    base = user_cache_dir()
    return None if base is None else base / "programs" / f"{key[:40]}.bin"


def load(key: str) -> bytes | None:
    """The cached binary of the program with this key, or None (the reason is logged at debug level)."""
    path = cache_file(key)
    if path is None:
        return None
    data, why = _read(path)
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
    tmp = None
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".program-", dir=path.parent)  # mode 0600
        with os.fdopen(fd, "wb") as f:
            f.write(b" ".join([_FORMAT, key.encode(), hashlib.sha256(binary).hexdigest().encode()]) + b"\n")
            f.write(binary)
        os.replace(tmp, path)
        tmp = None
    except Exception as err:  # read-only home, full disk, a file where the folder should be...
        log.debug("program binary not cached at %s: %s", path, err)
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def _read(path: Path) -> tuple[bytes | None, str]:
    """The file's bytes if it is a regular file of this user that nobody else may write, else why not."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        return None, "not cached yet"
    except OSError as err:
        return None, f"cannot open the cache file: {err.strerror}"
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            return None, "the cache path is not a file"
        if hasattr(os, "getuid"):  # POSIX: only a file of ours that nobody else may write
            if st.st_uid != os.getuid():
                return None, "the cache file belongs to another user"
            if st.st_mode & 0o022:
                return None, "the cache file is writable by others"
        if st.st_size > _MAX_BYTES + 4096:
            return None, "the cache file is too large"
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read(), ""
    except OSError as err:
        return None, f"cannot read the cache file: {err.strerror}"
    finally:
        os.close(fd)
