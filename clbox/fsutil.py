"""Small file-system helpers shared by every atomic writer."""
from __future__ import annotations

import os


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()


def make_public(path) -> None:
    """Give a file created by mkstemp (mode 0600) the mode an ordinary open() would have given it,
    so frames written atomically are readable by the rest of a render farm."""
    os.chmod(path, _MODE)


def user_cache_dir():
    """clbox's folder in the user's cache ($XDG_CACHE_HOME/clbox, else ~/.cache/clbox), or None where
    there is no absolute home for it (the XDG rule: a relative XDG_CACHE_HOME is ignored)."""
    from pathlib import Path

    base = os.environ.get("XDG_CACHE_HOME") or ""
    if not os.path.isabs(base):
        home = os.path.expanduser("~")
        if not os.path.isabs(home):
            return None
        base = os.path.join(home, ".cache")
    return Path(base) / "clbox"
