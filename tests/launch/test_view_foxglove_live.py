"""``shoal run --foxglove PORT``: the Foxglove topics live over the SDK's WebSocket server."""

import asyncio
import base64
import json
import socket
import struct
import subprocess
import sys
import time

import aiohttp

from shoal.launch import cli
from shoal.launch.view.foxglove import TOPICS

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def first_transforms(url: str, timeout: float = 120.0):
    """Connect as Foxglove does, subscribe to /foxglove/tf, return (advertised, a message)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    deadline = time.monotonic() + timeout
    async with aiohttp.ClientSession() as http:
        while True:  # the server comes up with the run
            try:
                ws = await http.ws_connect(url, protocols=["foxglove.sdk.v1",
                                                           "foxglove.websocket.v1"])
                break
            except aiohttp.ClientError:
                assert time.monotonic() < deadline, "no Foxglove server"
                await asyncio.sleep(0.2)
        async with ws:
            chans = {}
            async for m in ws:
                if m.type == aiohttp.WSMsgType.TEXT:
                    d = json.loads(m.data)
                    if d.get("op") == "advertise":
                        chans.update({c["id"]: c for c in d["channels"]})
                        tf = next(c for c in chans.values() if c["topic"] == TOPICS["tf"])
                        await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 7, "channelId": tf["id"]}]}))
                elif m.type == aiohttp.WSMsgType.BINARY and m.data[0] == 1:
                    sub, _ts = struct.unpack_from("<IQ", m.data, 1)
                    assert sub == 7
                    pool = descriptor_pool.DescriptorPool()
                    fds = descriptor_pb2.FileDescriptorSet.FromString(
                        base64.b64decode(tf["schema"]))
                    for fd in fds.file:
                        pool.Add(fd)
                    cls = message_factory.GetMessageClass(
                        pool.FindMessageTypeByName(tf["schemaName"]))
                    return chans, cls.FromString(m.data[13:])
    raise AssertionError("the server closed before sending a transform")


def test_live_foxglove_server_advertises_the_scene_and_streams_every_pose(tmp_path):
    port = free_port()
    p = subprocess.Popen([*SHOAL, "run", "paper-blender-6", "--inproc", "--foxglove",
                          str(port), "--rtf", "4", "--set", "run.max_sim_s=12",
                          "--progress", "never", "--out", str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        chans, tf = asyncio.run(first_transforms(f"ws://127.0.0.1:{port}"))
    finally:
        out, _ = p.communicate(timeout=120)
    assert f"foxglove: ws://127.0.0.1:{port}" in out
    assert {c["topic"]: c["schemaName"] for c in chans.values()} == {
        TOPICS["tf"]: "foxglove.FrameTransforms", TOPICS["hulls"]: "foxglove.SceneUpdate",
        TOPICS["rocks"]: "foxglove.SceneUpdate", TOPICS["plan"]: "foxglove.SceneUpdate",
        TOPICS["log"]: "foxglove.Log"}
    assert sorted(t.child_frame_id for t in tf.transforms) == [f"vehicle{i}" for i in range(1, 7)]


def test_foxglove_port_in_use_is_named(tmp_path, capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert cli.main(["run", "paper-blender-6", "--inproc", "--foxglove", str(port),
                         "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"--foxglove {port}" in err and "in use" in err
