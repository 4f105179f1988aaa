"""Small file-system helpers shared by every atomic writer."""
from __future__ import annotations

import os
import stat
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()


def make_public(path) -> None:
    """Give a file created by mkstemp (mode 0600) the mode an ordinary open() would have given it,
    so frames written atomically are readable by the rest of a render farm."""
    os.chmod(path, _MODE)


def user_cache_dir() -> Path | None:
    """clbox's folder in the user's cache ($XDG_CACHE_HOME/clbox, else ~/.cache/clbox), or None where
    there is no absolute home for it (the XDG rule: a relative XDG_CACHE_HOME is ignored)."""
    base = os.environ.get("XDG_CACHE_HOME") or ""
    if not os.path.isabs(base):
        home = os.path.expanduser("~")
        if not os.path.isabs(home):
            return None
        base = os.path.join(home, ".cache")
    return Path(base) / "clbox"


def read_private_file(path, max_bytes: int) -> tuple[bytes | None, str]:
    """A cache file's bytes, only if it is a regular file (no symlink followed) of this user that nobody
    else may write and at most ``max_bytes`` long; else (None, why not). What the caches trust."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        return None, "no cache file yet"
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
        if st.st_size > max_bytes:
            return None, "the cache file is too large"
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read(max_bytes + 1), ""
    except OSError as err:
        return None, f"cannot read the cache file: {err.strerror}"
    finally:
        os.close(fd)


def write_private_file(path, data: bytes, prefix: str) -> str | None:
    """Write a cache file whole and private (mode 0600, its folder 0700): a temporary file in the same
    folder renamed over ``path``, so a reader sees the old file or the new one, never a part. Returns
    None, or what went wrong (read-only home, full disk, a file where the folder should be...): a cache
    that cannot be written is left out, never an error."""
    import tempfile  # ~5-25 ms with its imports: only when a cache is written

    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=prefix, dir=path.parent)  # mode 0600
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        tmp = None
        return None
    except Exception as err:
        return str(err)
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def trim_oldest(folder, suffix: str, max_files: int) -> None:
    """Keep a cache folder below ``max_files`` files ending in ``suffix``: at the limit, remove the least
    recently written quarter. Called before a cache writes (after the work it saves, so the listing costs
    nothing that matters); errors (another process trimming too) are ignored."""
    try:
        entries = [e for e in os.scandir(folder) if e.name.endswith(suffix)]
        if len(entries) < max_files:
            return
        entries.sort(key=lambda e: e.stat().st_mtime)
        for e in entries[: len(entries) - (3 * max_files) // 4]:
            os.unlink(e.path)
    except OSError:
        pass


def atomic_write_text(path, text: str) -> None:
    """Write a user's file whole: a temporary file beside it (with the old file's mode, or an ordinary
    new file's), flushed to disk and renamed over ``path``, so a crash leaves the old text or the new one,
    never half a file. Errors are OSError, for the caller to word."""
    import tempfile

    path = Path(path)
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        mode = _MODE
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp: str | None = name
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(name, mode)
        os.replace(name, path)
        tmp = None
    finally:
        if tmp is not None:
            os.unlink(tmp)
