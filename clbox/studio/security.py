"""What keeps a studio on this machine: the token, the Host and Origin checks, and the folder it may touch.

Jupyter's rules (shared/reference/studio-anchors.md, section 5): a random token of at least 128 bits is
needed for the page, every request and the WebSocket (after the page, as a cookie); a Host header that
is not the bound address, localhost or a loopback IP is refused (a DNS-rebinding page would send its own
name); a WebSocket whose Origin is not the page's own is refused (any site the user visits can open a
WebSocket to 127.0.0.1). aiohttp, like Starlette and websockets, enforces none of this by itself.
"""
from __future__ import annotations

import hmac
import ipaddress
import secrets
from pathlib import Path
from urllib.parse import urlsplit

from ..errors import ClboxError

TOKEN_BYTES = 24  # 192 bits, as Jupyter's default token
COOKIE = "clbox_studio_token"


def new_token() -> str:
    return secrets.token_hex(TOKEN_BYTES)


def token_matches(given: str | None, token: str) -> bool:
    """Constant-time comparison: a timing difference must not tell a guesser how much was right."""
    return bool(given) and hmac.compare_digest(str(given).encode(), token.encode())


def _host_name(host_header: str) -> str:
    """The name part of a Host header: 'localhost:8766' -> 'localhost', '[::1]:80' -> '::1'."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def _is_loopback(name: str) -> bool:
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def host_allowed(host_header: str | None, bound: str) -> bool:
    """Whether a request's Host names this server: the bound address, localhost, or a loopback IP. A
    server bound to every interface (0.0.0.0 / ::) also answers to the machine's own addresses, which the
    caller adds to ``bound`` as a comma-separated list."""
    if not host_header:
        return False
    name = _host_name(host_header)
    allowed = {b.strip().lower().strip("[]") for b in bound.split(",") if b.strip()}
    return name == "localhost" or _is_loopback(name) or name in allowed


def origin_allowed(origin: str | None, host_header: str | None) -> bool:
    """A WebSocket's Origin must be the page's own: http(s)://HOST with HOST equal to the request's Host
    (which host_allowed has checked). No Origin at all is refused too: browsers always send one."""
    if not origin or not host_header:
        return False
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc.lower() == host_header.strip().lower()


class PathRefused(ClboxError):
    exit_code = 2


def inside(folder: Path, name: str) -> Path:
    """``name`` (a file name from the page) as a path inside ``folder``: no absolute paths, no '..', no
    symlink that leads out, no NUL. The studio opens nothing else."""
    if not name or "\x00" in name or name.startswith(("/", "\\")) or Path(name).is_absolute():
        raise PathRefused(f"refused path {name!r}: give a file name inside {folder}")
    if any(part == ".." for part in Path(name).parts):
        raise PathRefused(f"refused path {name!r}: '..' leaves the scene's folder {folder}")
    root = folder.resolve()
    path = (root / name).resolve()
    if path != root and root not in path.parents:
        raise PathRefused(f"refused path {name!r}: it leads out of {folder} (a symlink?)")
    return path
