"""The view's web server: the page, its script and one WebSocket, on 127.0.0.1 only.

aiohttp runs in its own thread with its own event loop, so the launcher's loop (and the
recorder in it) never waits for a browser.  Every ``tick_s`` (live runs) the server
flushes the :class:`~shoal.launch.view.hub.Hub` and sends the update to every page; a
page that connects gets the ``init`` message and everything so far first.  A page that
cannot keep up (more than ``MAX_BEHIND`` updates unsent) is disconnected; it can reload.

Messages (JSON text frames): ``{"type": "init", ...}`` (:func:`hub.init_message`), then
``{"type": "update", ...}`` (:meth:`Hub.flush`), and ``{"type": "end"}`` when the run is
over.  The page sends nothing.
"""

from __future__ import annotations

import asyncio
import errno
import socket
import threading
from importlib import resources

import msgspec

HOST = "127.0.0.1"
MAX_BEHIND = 100
_json = msgspec.json.Encoder()


class PortInUse(OSError):
    """The asked-for port is taken (the message names it)."""


def bind(port: int | None) -> socket.socket:
    """A listening socket on 127.0.0.1:``port`` (a free port when None or 0)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.bind((HOST, port or 0))
    except OSError as e:
        sock.close()
        if e.errno in (errno.EADDRINUSE, errno.EACCES):
            raise PortInUse(f"{HOST}:{port} is in use ({e.strerror})") from None
        raise
    sock.listen(64)
    return sock


def _static(name: str) -> bytes:
    return resources.files("shoal.launch.view").joinpath("static", name).read_bytes()


class ViewServer:
    """Serve ``hub`` (live: flushed every ``tick_s``) or a fixed ``history`` (replay)."""

    def __init__(self, hub, init: dict, port: int | None = None, tick_s: float = 0.1,
                 live: bool = True):
        self.hub, self.init, self.tick_s, self.live = hub, init, tick_s, live
        self.sock = bind(port)
        self.port = self.sock.getsockname()[1]
        self.url = f"http://{HOST}:{self.port}/"
        self.clients: dict = {}  # ws -> list of pending text frames
        self.sent = 0
        self.ended = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._page = _static("index.html")
        self._script = _static("view.js")

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> ViewServer:
        self._thread = threading.Thread(target=self._run, name="shoal-view", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        return self

    def end(self) -> None:
        """The run is over: a last update, then ``end`` to every page (they stay open)."""
        if self._loop is not None:
            asyncio.run_coroutine_threadsafe(self._end(), self._loop).result(10.0)

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        if self._thread is not None:
            self._thread.join(10.0)

    def __enter__(self) -> ViewServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ the loop
    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._serve())
        finally:
            self._loop.close()

    async def _serve(self) -> None:
        from aiohttp import web

        self._stop = asyncio.Event()
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/view.js", self._js)
        app.router.add_get("/ws", self._ws)
        runner = web.AppRunner(app, access_log=None, shutdown_timeout=1.0)
        await runner.setup()
        await web.SockSite(runner, self.sock).start()
        self._ready.set()
        ticker = asyncio.create_task(self._tick()) if self.live else None
        await self._stop.wait()
        if ticker is not None:
            ticker.cancel()
        for ws in list(self.clients):
            await ws.close()
        await runner.cleanup()

    async def _tick(self) -> None:
        while True:
            await asyncio.sleep(self.tick_s)
            self._broadcast({"type": "update", **self.hub.flush()})

    async def _end(self) -> None:
        if self.live and not self.ended:
            self._broadcast({"type": "update", **self.hub.flush()})
        self.ended = True
        self._broadcast({"type": "end"})

    def _broadcast(self, msg: dict) -> None:
        text = _json.encode(msg).decode()
        for ws, pending in list(self.clients.items()):
            pending.append(text)
            if len(pending) > MAX_BEHIND:
                self.clients.pop(ws, None)
                asyncio.ensure_future(ws.close())
            elif len(pending) == 1:
                asyncio.ensure_future(self._send(ws, pending))

    async def _send(self, ws, pending: list) -> None:
        while pending:
            try:
                await ws.send_str(pending[0])
            except Exception:  # the page went away
                self.clients.pop(ws, None)
                return
            pending.pop(0)
            self.sent += 1

    # ------------------------------------------------------------------ handlers
    async def _index(self, request):
        from aiohttp import web

        return web.Response(body=self._page, content_type="text/html")

    async def _js(self, request):
        from aiohttp import web

        return web.Response(body=self._script, content_type="application/javascript")

    async def _ws(self, request):
        from aiohttp import WSMsgType, web

        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=1 << 20)
        await ws.prepare(request)
        first = [_json.encode(self.init).decode(),
                 _json.encode({"type": "update", **self.hub.snapshot()}).decode()]
        if self.ended or not self.live:
            first.append(_json.encode({"type": "end"}).decode())
        self.clients[ws] = first
        await self._send(ws, first)
        async for msg in ws:  # the page sends nothing; this waits for it to close
            if msg.type == WSMsgType.ERROR:
                break
        self.clients.pop(ws, None)
        return ws
