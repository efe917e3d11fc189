"""The run recorder: every bus message into ``DIR/run.mcap`` (MCAP, readable by Foxglove).

One MCAP channel per Zenoh key (topic = the key), ``message_encoding`` "json", with a
jsonschema per wire type from ``msgspec.json.schema`` (bytes fields base64-encoded, as
Foxglove expects).  A sample that does not decode as a wire message goes to the channel
``raw`` as ``{"key", "reason", "data" (base64)}``: nothing is lost, nothing is fatal.

Times: ``log_time`` is the message's sim time ``t`` in ns where it has one (otherwise the
latest sim time seen), ``publish_time`` the wall time (ns) the launcher received it.

The file also carries Foxglove's well-known schemas (``/foxglove/...`` topics, protobuf,
launch/view/foxglove.py), so Foxglove draws the swarm as a scene; :func:`read` and
:attr:`Recorder.count` leave them out (``Recorder.foxglove_count`` counts them).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Iterator
from pathlib import Path

import msgspec
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from shoal import wire

WIRE_TYPES = (wire.Cmd, wire.Sense, wire.Tx, wire.Rx, wire.Status, wire.Clock, wire.Truth,
              wire.Event, wire.Ctl)
RAW_TOPIC = "raw"
PROFILE = "shoal"
_json = msgspec.json.Encoder()
_SCENE_TYPES = (wire.Truth, wire.Status, wire.Event)  # the kinds the Foxglove scene uses


def json_schema(t: type) -> bytes:
    """A self-contained jsonschema for wire type ``t`` (root object, with its ``$defs``)."""
    full = msgspec.json.schema(t)
    defs = full.get("$defs", {})
    name = full["$ref"].rsplit("/", 1)[-1] if "$ref" in full else None
    root = dict(defs[name]) if name else dict(full)
    others = {k: v for k, v in defs.items() if k != name}
    if others:
        root["$defs"] = others
    text = json.dumps(root).replace(f'"#/$defs/{name}"', '"#"') if name else json.dumps(root)
    return text.encode()


def _sim_ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


class Recorder:
    """Write decoded bus samples to an MCAP file; :meth:`close` finishes it."""

    def __init__(self, path: Path, metadata: dict[str, str] | None = None, scenario=None):
        """``scenario``: for the Foxglove scene's rocks and hull size (default: the
        ``scenario.json`` beside ``path``, which the launchers write first)."""
        self.path = Path(path)
        self._file = open(self.path, "wb")
        self._w = Writer(self._file, compression=CompressionType.ZSTD)
        self._w.start(profile=PROFILE, library="shoal.launch.analysis.recorder")
        if metadata:
            self._w.add_metadata("run", {k: str(v) for k, v in metadata.items()})
        self._schemas = {t: self._w.register_schema(t.__name__, "jsonschema", json_schema(t))
                         for t in WIRE_TYPES}
        raw = {"type": "object", "properties": {
            "key": {"type": "string"}, "reason": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"}}}
        self._raw_schema = self._w.register_schema("Raw", "jsonschema", json.dumps(raw).encode())
        self._channels: dict[tuple[str, type | None], int] = {}
        self.sim_ns = 0
        self.count = 0
        self.raw_count = 0
        self.closed = False
        self._scene = self._foxglove(scenario)
        self.scene_errors: dict[str, int] = {}

    def _foxglove(self, scenario):
        from shoal.launch.view.foxglove import Scene

        if scenario is None and (self.path.parent / "scenario.json").exists():
            from shoal.launch.inputs.scenarios import read_resolved

            try:
                scenario = read_resolved(self.path.parent / "scenario.json")
            except (OSError, ValueError):
                scenario = None
        return Scene(self._w, scenario)

    @property
    def foxglove_count(self) -> int:
        return self._scene.count

    def _channel(self, topic: str, t: type | None) -> int:
        cid = self._channels.get((topic, t))
        if cid is None:
            schema = self._schemas[t] if t is not None else self._raw_schema
            cid = self._w.register_channel(topic, "json", schema)
            self._channels[(topic, t)] = cid
        return cid

    def write(self, key: str, msg, wall_ns: int) -> None:
        """Record one decoded wire message received on ``key``."""
        t = getattr(msg, "t", None)
        if t is not None:
            self.sim_ns = max(self.sim_ns, _sim_ns(t))
            log = _sim_ns(t)
        else:
            log = self.sim_ns
        self._w.add_message(self._channel(key, type(msg)), log_time=log,
                            data=_json.encode(msg), publish_time=wall_ns, sequence=self.count)
        self.count += 1
        if type(msg) in _SCENE_TYPES:
            try:
                self._scene.write(msg, log)
            except Exception as e:  # the scene is a picture: it must never stop a record
                self.scene_errors[type(e).__name__] = self.scene_errors.get(
                    type(e).__name__, 0) + 1

    def write_raw(self, key: str, data: bytes, reason: str, wall_ns: int) -> None:
        """Record a sample that did not decode (``reason`` from :class:`wire.WireError`)."""
        body = {"key": key, "reason": reason, "data": base64.b64encode(bytes(data)).decode()}
        self._w.add_message(self._channel(RAW_TOPIC, None), log_time=self.sim_ns,
                            data=json.dumps(body).encode(), publish_time=wall_ns,
                            sequence=self.count)
        self.count += 1
        self.raw_count += 1

    def record_sample(self, key: str, data: bytes, wall_ns: int):
        """Decode and record raw bytes from ``key``; returns the message or None if raw."""
        try:
            msg = wire.decode(data)
        except wire.WireError as e:
            self.write_raw(key, data, e.reason, wall_ns)
            return None
        self.write(key, msg, wall_ns)
        return msg

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._w.finish()
            self._file.close()


def rx_published(world_report: dict | None) -> int:
    """The Rx the world's report says it published: ``packets_delivered + duplicates``."""
    traffic = (world_report or {}).get("traffic") or {}
    return int(traffic.get("packets_delivered", 0)) + int(traffic.get("duplicates", 0))


def tail(world_report: dict | None, rx_recorded: int, waited_s: float = 0.0) -> dict:
    """The end-of-record check (``summary.json`` ``recorder.tail``): the Rx the world
    published against the Rx recorded (the run state counts them: ``by_kind["Rx"]``)."""
    return {"rx_published": rx_published(world_report), "rx_recorded": int(rx_recorded),
            "waited_s": round(float(waited_s), 3)}


# ------------------------------------------------------------------------ reading back
_TYPES = {t.__name__: t for t in WIRE_TYPES}


def read(path: Path) -> Iterator[tuple[str, object, int, int]]:
    """Yield ``(topic, message, log_time_ns, publish_time_ns)`` in file order.

    Wire messages come back as their msgspec structs; ``raw`` entries as dicts.
    """
    decoders = {name: msgspec.json.Decoder(t) for name, t in _TYPES.items()}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            name = schema.name if schema is not None else ""
            if channel.message_encoding != "json":
                continue  # the Foxglove scene (protobuf), not a bus message
            if name in decoders:
                msg = decoders[name].decode(message.data)
            else:
                msg = json.loads(message.data)
            yield channel.topic, msg, message.log_time, message.publish_time
