"""The studio's web server: aiohttp, one page and one WebSocket, secured as Jupyter secures its server.

Why aiohttp: one well-kept package that is both the HTTP server and the WebSocket server (no ASGI layer,
no second protocol package), with a message size limit and heartbeats built into its WebSocketResponse
and a test client of its own; Starlette needs uvicorn plus a WebSocket implementation for the same.

Requests: every one needs the Host check (``security.host_allowed``: DNS rebinding) and the token, as
``?token=``, an ``Authorization: token ...`` header or, once the page has been served, the cookie it set
(HttpOnly, SameSite=Strict). The WebSocket also needs an Origin equal to the page's own. Only the files
in ``static/`` are served; nothing a page sends names a file outside the opened file's folder.
"""
from __future__ import annotations

import asyncio
import json
import logging
import socket
import threading
from importlib import resources
from typing import Any

from aiohttp import WSCloseCode, WSMsgType, web

from .live import Client
from .security import COOKIE, host_allowed, new_token, origin_allowed, token_matches

log = logging.getLogger(__name__)

MAX_MESSAGE = 256 * 1024  # bytes a page message may have (a shape expression, a vector): far more than enough
STATIC_FILES = {"studio.js": "application/javascript", "studio.css": "text/css"}
FIRST_PORT = 8766
SOCKETS: web.AppKey[set] = web.AppKey("sockets", set)  # the open WebSockets, for status broadcasts


def static_text(name: str) -> str:
    return resources.files("clbox.studio").joinpath("static", name).read_text(encoding="utf-8")


def _token_of(request: web.Request, cookie: str) -> str | None:
    auth = request.headers.get("Authorization", "")
    if auth.lower().startswith("token "):
        return auth[6:].strip()
    return request.query.get("token") or request.cookies.get(cookie)


def make_app(studio, token: str, bound: str, port: int = 0) -> web.Application:
    """The aiohttp application of a studio: ``bound`` is the address the server listens on (and, for
    0.0.0.0, the machine's own names), which the Host check accepts beside localhost and loopback IPs.
    The cookie is named after the port: browsers keep one cookie jar per host, whatever the port, so
    two studios on one machine would otherwise overwrite each other's token."""
    cookie = f"{COOKIE}_{port}"

    @web.middleware
    async def guard(request: web.Request, handler):
        if not host_allowed(request.headers.get("Host"), bound):
            return web.Response(status=403, text="403: this server answers to localhost and its own address only")
        if not token_matches(_token_of(request, cookie), token):
            return web.Response(status=403, text="403: the studio needs its token: open the address clbox studio "
                                                 "printed (…/?token=…)")
        return await handler(request)

    async def page(request: web.Request) -> web.Response:
        html = static_text("index.html")
        resp = web.Response(text=html, content_type="text/html")
        resp.set_cookie(cookie, token, httponly=True, samesite="Strict", path="/")
        resp.headers["Content-Security-Policy"] = ("default-src 'self'; img-src 'self' blob: data:; "
                                                   "connect-src 'self' ws: wss:; style-src 'self'")
        resp.headers["Cache-Control"] = "no-store"
        return resp

    async def static(request: web.Request) -> web.Response:
        name = request.match_info["name"]
        if name not in STATIC_FILES:
            raise web.HTTPNotFound()
        return web.Response(text=static_text(name), content_type=STATIC_FILES[name])

    async def socket_handler(request: web.Request) -> web.StreamResponse:
        if not origin_allowed(request.headers.get("Origin"), request.headers.get("Host")):
            return web.Response(status=403, text="403: cross-origin WebSocket refused")
        ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE, heartbeat=20.0)
        await ws.prepare(request)
        loop = asyncio.get_running_loop()

        def send_bytes(data: bytes) -> None:  # from the render thread
            loop.call_soon_threadsafe(_schedule, ws, data, True)

        client = Client(send=send_bytes, paused=True)  # no picture before the page says its size (hello)
        if not _loopback(request.remote):
            client.lossless = "png"  # over a network a settled picture is worth encoding
        studio.live.add(client)
        request.app[SOCKETS].add(ws)
        try:
            async for m in ws:
                if m.type == WSMsgType.TEXT:
                    try:
                        msg = json.loads(m.data)
                        if not isinstance(msg, dict):
                            raise ValueError("a message is a JSON object")
                    except ValueError as err:
                        await ws.send_json({"type": "error", "message": f"not a message: {err}"})
                        continue
                    # handlers may wait on the render thread (DE, picks): off the event loop
                    replies = await loop.run_in_executor(None, studio.handle, msg, client)
                    for r in replies:
                        await ws.send_json(r)
                elif m.type == WSMsgType.ERROR:
                    break
        finally:
            studio.live.remove(client)
            request.app[SOCKETS].discard(ws)
        return ws

    app = web.Application(middlewares=[guard], client_max_size=MAX_MESSAGE)
    app.router.add_get("/", page)
    app.router.add_get("/static/{name}", static)
    app.router.add_get("/ws", socket_handler)
    app.router.add_get("/favicon.ico", _no_content)
    app[SOCKETS] = set()
    return app


def _schedule(ws: web.WebSocketResponse, message: Any, binary: bool = False) -> None:
    asyncio.ensure_future(_send(ws, message, binary))


async def _no_content(request: web.Request) -> web.Response:
    return web.Response(status=204)


async def _send(ws: web.WebSocketResponse, data: Any, binary: bool = False) -> None:
    if ws.closed:
        return
    try:
        if binary:
            await ws.send_bytes(data)
        else:
            await ws.send_json(data)
    except (ConnectionError, RuntimeError):  # the page went away while a picture was on its way
        pass


def free_port(host: str, first: int = FIRST_PORT, tries: int = 100) -> int:
    """The first port from ``first`` up that ``host`` can bind."""
    for port in range(first, first + tries):
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return port
    raise OSError(f"no free port in {first}-{first + tries - 1} on {host}")


class StudioServer:
    """A running studio: the server on its own thread and event loop (so tests and the CLI alike can
    start it, read its address, and stop it)."""

    def __init__(self, studio, host: str = "127.0.0.1", port: int | None = None, token: str | None = None):
        self.studio, self.host = studio, host
        self.port = port or free_port(host)
        self.token = token or new_token()
        bound = host
        if host in ("0.0.0.0", "::"):
            bound = ",".join({host, socket.gethostname(), socket.getfqdn()})
        self.app = make_app(studio, self.token, bound, self.port)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: web.AppRunner | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/?token={self.token}"

    def start(self) -> "StudioServer":
        self.studio.live.status = self._broadcast
        self.studio.live.start()
        self._thread = threading.Thread(target=self._serve, name="clbox-studio-server", daemon=True)
        self._thread.start()
        self._ready.wait(30)
        if self._error is not None:
            raise self._error
        return self

    def _serve(self) -> None:
        loop = self._loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._runner = web.AppRunner(self.app, access_log=None)
            loop.run_until_complete(self._runner.setup())
            site = web.TCPSite(self._runner, self.host, self.port)
            loop.run_until_complete(site.start())
        except BaseException as err:  # the port went, the address is not this machine's
            self._error = err
            self._ready.set()
            return
        self._ready.set()
        loop.run_forever()
        loop.close()

    async def _shutdown(self) -> None:
        """Close the pages' WebSockets (else the server's cleanup waits for them), then the server."""
        for ws in list(self.app[SOCKETS]):
            await ws.close(code=WSCloseCode.GOING_AWAY, message=b"clbox studio stopped")
        if self._runner is not None:
            await self._runner.cleanup()

    def _broadcast(self, message: dict) -> None:
        """A status or job message to every page (from any thread)."""
        loop = self._loop
        if loop is None:
            return
        for ws in list(self.app[SOCKETS]):
            loop.call_soon_threadsafe(_schedule, ws, message)

    def stop(self) -> None:
        self.studio.live.stop()
        loop = self._loop
        if loop is not None and loop.is_running():
            try:
                asyncio.run_coroutine_threadsafe(self._shutdown(), loop).result(timeout=15)
            except Exception as err:  # stopping anyway
                log.debug("studio shutdown: %s", err)
            loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=30)


def _loopback(address: str | None) -> bool:
    """Whether a peer's address is this machine's own (127.0.0.0/8, ::1)."""
    import ipaddress

    try:
        ip = ipaddress.ip_address(address) if address is not None else None
    except ValueError:
        return False
    mapped = getattr(ip, "ipv4_mapped", None)  # a dual-stack socket's view of 127.0.0.1
    return ip is not None and (ip.is_loopback or (mapped is not None and mapped.is_loopback))
