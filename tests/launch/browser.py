"""A real headless Chromium driven over the DevTools protocol (aiohttp's WebSocket client).

``Browser.find()`` is None where no Chromium is installed (the tests then skip, saying so).
``with Browser(exe, tmp) as b: b.open(url); b.eval(js); png = b.screenshot()``.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import re
import shutil
import subprocess
import time

import aiohttp

NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")


class Browser:
    def __init__(self, exe: str, profile_dir, size=(1100, 760)):
        self.exe, self.profile, self.size = exe, str(profile_dir), size
        self.proc: subprocess.Popen | None = None
        self.loop = asyncio.new_event_loop()
        self._id = 0

    @staticmethod
    def find() -> str | None:
        return next((p for p in map(shutil.which, NAMES) if p), None)

    def __enter__(self) -> Browser:
        args = [self.exe, "--headless=new", "--no-sandbox", "--disable-gpu",
                "--disable-dev-shm-usage", "--no-first-run", "--hide-scrollbars",
                "--remote-debugging-port=0", f"--user-data-dir={self.profile}",
                f"--window-size={self.size[0]},{self.size[1]}", "about:blank"]
        self.proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, start_new_session=True)
        browser_ws = None
        deadline = time.monotonic() + 60
        lines = []
        while time.monotonic() < deadline:
            line = self.proc.stderr.readline()
            if not line:
                if self.proc.poll() is not None:
                    break
                continue
            lines.append(line)
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            if m:
                browser_ws = m.group(1)
                break
        if browser_ws is None:
            self.__exit__()
            raise RuntimeError("chromium did not start: " + "".join(lines[-5:]))
        port = int(re.search(r":(\d+)/", browser_ws).group(1))
        self.loop.run_until_complete(self._connect(port))
        return self

    async def _connect(self, port: int) -> None:
        self.http = aiohttp.ClientSession()
        async with self.http.get(f"http://127.0.0.1:{port}/json/list") as r:
            targets = await r.json(content_type=None)
        page = next(t for t in targets if t.get("type") == "page")
        self.ws = await self.http.ws_connect(page["webSocketDebuggerUrl"], max_msg_size=1 << 26)

    async def _call(self, method: str, **params):
        self._id += 1
        me = self._id
        await self.ws.send_str(json.dumps({"id": me, "method": method, "params": params}))
        while True:
            msg = json.loads((await self.ws.receive()).data)
            if msg.get("id") == me:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def call(self, method: str, **params):
        return self.loop.run_until_complete(asyncio.wait_for(self._call(method, **params), 60))

    def open(self, url: str) -> None:
        self.call("Emulation.setDeviceMetricsOverride", width=self.size[0],
                  height=self.size[1], deviceScaleFactor=1, mobile=False)
        self.call("Page.navigate", url=url)

    def eval(self, js: str):
        res = self.call("Runtime.evaluate", expression=js, returnByValue=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{js}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def wait_for(self, js: str, timeout: float = 60.0):
        """Evaluate ``js`` until it is truthy (returned), else fail after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                v = self.eval(js)
            except RuntimeError:
                v = None
            if v:
                return v
            time.sleep(0.2)
        raise AssertionError(f"the page never made {js!r} true")

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def __exit__(self, *exc) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self.loop.run_until_complete(self.ws.close())
            if getattr(self, "http", None) is not None:
                self.loop.run_until_complete(self.http.close())
        finally:
            if self.proc is not None and self.proc.poll() is None:
                os.killpg(self.proc.pid, 15)
                try:
                    self.proc.wait(10)
                except subprocess.TimeoutExpired:
                    os.killpg(self.proc.pid, 9)
                    self.proc.wait()
            self.loop.close()
