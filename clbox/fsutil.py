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
