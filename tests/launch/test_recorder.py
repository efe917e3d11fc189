"""The MCAP recorder: every message back intact, one channel per key, schemas, times, raw."""

import base64
import json

import msgspec
from mcap.reader import make_reader

from shoal import keys, wire
from shoal.launch.analysis import recorder
from shoal.launch.view.foxglove import TOPICS

RUN = "rec-1"


def sample_messages():
    return [
        (keys.agent(RUN, 1, "cmd"), wire.Cmd(src=1, seq=1, t=0.5, action=wire.Go(distance_m=2.0, heading_deg=45.0))),
        (keys.agent(RUN, 1, "sense"), wire.Sense(dst=1, t=0.6, compass_deg=44.0, odom=(0.1, 0.0),
                                                 autopilot=wire.Autopilot(seq=1, state="running"),
                                                 frame=wire.CameraFrame(seq=2, t_taken=0.5, heading_deg=44.0, ok=True,
                                                                        neighbours=(wire.Detection(id=2, x=1.0, y=2.0),),
                                                                        obstacles=((0.5, 0.5),)))),
        (keys.agent(RUN, 2, "tx"), wire.Tx(src=2, dst=0, seq=7, t=1.0, payload=b"\x00\xffhello")),
        (keys.agent(RUN, 1, "rx"), wire.Rx(dst=1, src=2, pid=3, t_sent=1.0, t=1.3, payload=b"\x00\xffhello")),
        (keys.agent(RUN, 2, "status"), wire.Status(src=2, t=1.4, phase="share", counters={"tx": 3})),
        (keys.world(RUN, "clock"), wire.Clock(t=1.5, step=30, rtf=19.0)),
        (keys.world(RUN, "truth"), wire.Truth(t=1.5, poses=(wire.Pose(id=1, x=0.0, y=1.0, heading_deg=3.0),))),
        (keys.world(RUN, "event"), wire.Event(t=1.6, kind="vanished", detail={"vehicle": 2})),
        (keys.ctl(RUN), wire.Ctl(cmd="stop")),
    ]


def test_roundtrip_channels_schemas_and_times(tmp_path):
    path = tmp_path / "run.mcap"
    rec = recorder.Recorder(path, {"run": RUN})
    msgs = sample_messages()
    for i, (k, m) in enumerate(msgs):
        assert rec.record_sample(k, wire.encode(m), wall_ns=1000 + i) == m
    rec.record_sample(keys.agent(RUN, 3, "tx"), b"\xc1garbage", wall_ns=5000)
    rec.record_sample(keys.agent(RUN, 3, "tx"), b"\x00" * (wire.MAX_BUS_BYTES + 1), wall_ns=5001)
    rec.close()
    assert rec.count == len(msgs) + 2 and rec.raw_count == 2

    back = list(recorder.read(path))
    decoded = [(t, m) for t, m, _, _ in back if t != recorder.RAW_TOPIC]
    assert decoded == msgs  # every message back, equal, in order
    for (_, m, log, pub), i in zip(back, range(len(msgs)), strict=False):
        t = getattr(m, "t", None)
        # log time = sim time in ns where the message has one; Ctl inherits the latest
        assert log == (round(t * 1e9) if t is not None else round(1.6 * 1e9))
        assert pub == 1000 + i
    raws = [m for t, m, _, _ in back if t == recorder.RAW_TOPIC]
    assert [r["reason"] for r in raws] == ["malformed", "oversize"]
    assert base64.b64decode(raws[0]["data"]) == b"\xc1garbage"

    with open(path, "rb") as f:
        reader = make_reader(f)
        summ = reader.get_summary()
        # the bus channels are JSON; the Foxglove scene's (launch/view/foxglove.py) protobuf
        bus = [c for c in summ.channels.values() if not c.topic.startswith("/foxglove/")]
        assert {c.topic for c in summ.channels.values()} - {c.topic for c in bus} <= set(
            TOPICS.values())
        assert {c.topic for c in bus} == {k for k, _ in msgs} | {recorder.RAW_TOPIC}
        for ch in bus:
            assert ch.message_encoding == "json"
            schema = summ.schemas[ch.schema_id]
            assert schema.encoding == "jsonschema"
            doc = json.loads(schema.data)
            assert doc["type"] == "object"
        # each JSON message's fields are exactly the schema's properties (Foxglove-readable)
        for schema, _, msg in reader.iter_messages(topics=[c.topic for c in bus]):
            props = set(json.loads(schema.data)["properties"])
            assert set(json.loads(msg.data)) <= props
        md = list(reader.iter_metadata())
        assert md[0].metadata["run"] == RUN


def test_bytes_are_base64_in_json(tmp_path):
    path = tmp_path / "b.mcap"
    rec = recorder.Recorder(path)
    tx = wire.Tx(src=1, dst=0, seq=1, t=0.0, payload=bytes(range(256)))
    rec.write(keys.agent(RUN, 1, "tx"), tx, 0)
    rec.close()
    with open(path, "rb") as f:
        (_, _, msg), = make_reader(f).iter_messages()
    assert base64.b64decode(json.loads(msg.data)["payload"]) == bytes(range(256))


def test_schema_is_self_contained():
    for t in recorder.WIRE_TYPES:
        doc = json.loads(recorder.json_schema(t))
        text = json.dumps(doc)
        for ref in [r.split('"')[0] for r in text.split('"$ref": "')[1:]]:
            assert ref == "#" or ref.removeprefix("#/$defs/") in doc.get("$defs", {})
        assert doc["title"] == t.__name__
        assert msgspec.json.schema(t)  # msgspec agrees the type has a schema
