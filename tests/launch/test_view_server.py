"""The view's server: a page gets init and the past first, then every flush, then end."""

import asyncio
import json

import aiohttp

from shoal import wire
from shoal.launch.view import hub as vh
from shoal.launch.view.server import ViewServer

from .test_view_hub import scenario


def truth(t: float) -> wire.Truth:
    return wire.Truth(t=t, poses=(wire.Pose(id=1, x=t, y=0.0, heading_deg=0.0),
                                  wire.Pose(id=2, x=0.0, y=t, heading_deg=90.0)))


async def read_until_end(url: str, tap_after_init) -> list[dict]:
    got = []
    async with aiohttp.ClientSession() as http, http.ws_connect(url) as ws:
        async for m in ws:
            d = json.loads(m.data)
            got.append(d)
            if d["type"] == "init":
                tap_after_init()
            if d["type"] == "end":
                return got
    return got


def test_a_page_gets_init_every_frame_once_in_order_then_end():
    s = scenario(2)
    hub = vh.Hub(s, "r")
    hub.tap("k", truth(0.2))
    server = ViewServer(hub, vh.init_message(s, "live"), tick_s=0.05).start()
    sent = [0.2]

    def more():  # the recorder goes on while the page is connected
        for t in (0.4, 0.6, 0.8):
            hub.tap("k", truth(t))
            sent.append(t)
        server.end()

    async def main():
        loop = asyncio.get_running_loop()
        return await read_until_end(f"ws://127.0.0.1:{server.port}/ws",
                                    lambda: loop.run_in_executor(None, more))

    try:
        page = asyncio.run(main())
    finally:
        server.stop()
    kinds = [d["type"] for d in page]
    assert kinds[0] == "init" and kinds[-1] == "end" and set(kinds[1:-1]) == {"update"}
    assert page[0]["scenario"]["count"] == 2
    frames = [f for d in page if d["type"] == "update" for f in d["frames"]]
    assert [f[0] for f in frames] == sent  # every frame, once, in order
    assert frames[-1][1] == [1, 0.8, 0.0, 0.0, 2, 0.0, 0.8, 90.0]
