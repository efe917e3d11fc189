"""``shoal run --foxglove [PORT]``: the run.mcap Foxglove topics, live, over the Foxglove
SDK's WebSocket server (127.0.0.1; Foxglove: Open connection > Foxglove WebSocket,
``ws://127.0.0.1:PORT``).

The same :class:`~shoal.launch.view.foxglove.Scene` that writes the topics into run.mcap
writes them here through :class:`SdkWriter`, an adapter with the three ``mcap`` Writer
methods the scene calls, onto ``foxglove.Channel`` s of a private SDK context.  It is fed
by a :attr:`RunState.observers` entry, like the browser view; the SDK queues each message
for its own server thread (``Channel.log`` does not wait for a client).
"""

from __future__ import annotations

import socket

from shoal import wire
from shoal.launch.view.foxglove import Scene
from shoal.launch.view.server import HOST, PortInUse

_SCENE_TYPES = (wire.Truth, wire.Status, wire.Event)


def _foxglove():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import foxglove
    return foxglove


class SdkWriter:
    """``register_schema`` / ``register_channel`` / ``add_message`` onto SDK channels."""

    def __init__(self, context):
        self.fg, self.context = _foxglove(), context
        self.schemas: dict[int, object] = {}
        self.channels: dict[int, object] = {}

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self.schemas) + 1
        self.schemas[sid] = self.fg.Schema(name=name, encoding=encoding, data=data)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        cid = len(self.channels) + 1
        self.channels[cid] = self.fg.Channel(topic, schema=self.schemas[schema_id],
                                             message_encoding=message_encoding,
                                             context=self.context)
        return cid

    def add_message(self, channel_id: int, log_time: int, publish_time: int, data: bytes,
                    sequence: int = 0) -> None:
        self.channels[channel_id].log(data, log_time=log_time)


class FoxgloveLive:
    """The SDK server and the scene fed from a run state (:meth:`attach`)."""

    def __init__(self, s, port: int):
        fg = _foxglove()
        _check_free(port)
        self.context = fg.Context()
        self.server = fg.start_server(name=f"shoal {s.name}", host=HOST, port=port,
                                      context=self.context)
        self.port = port
        self.url = f"ws://{HOST}:{port}"
        self.scene = Scene(SdkWriter(self.context), s)
        self.errors = 0

    def attach(self, state) -> None:
        state.observers.append(self.observe)

    def observe(self, key: str, msg) -> None:
        if type(msg) in _SCENE_TYPES:
            try:
                self.scene.write(msg, max(0, int(round(msg.t * 1e9))))
            except Exception:  # a picture: it never stops a run
                self.errors += 1

    def stop(self) -> None:
        self.server.stop()


def _check_free(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((HOST, port))
        except OSError as e:
            raise PortInUse(f"{HOST}:{port} is in use ({e.strerror})") from None
