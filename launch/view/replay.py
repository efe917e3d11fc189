"""``shoal view DIR``: replay a recorded run in the live view's page.

Reads ``DIR/run.mcap`` (the bus channels; Sense and Cmd, which the page does not draw,
are skipped undecoded) and ``DIR/scenario.json``, pushes every message through the same
:class:`~shoal.launch.view.hub.Hub` as a live run (flushed every half sim second, nothing
thinned), and serves the page on 127.0.0.1 until Ctrl-C: play / pause, speed and a time
scrubber.  Exit 2 when DIR lacks run.mcap or scenario.json (naming the file), or when
``--port`` is taken.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import msgspec
from mcap.reader import make_reader

from shoal import exitcodes, wire
from shoal import scenario as sc
from shoal.launch.view.hub import Hub, init_message
from shoal.launch.view.server import PortInUse, ViewServer

FLUSH_S = 0.5
#: the bus message kinds the page draws (others are not even decoded)
DRAWN = (wire.Truth, wire.Status, wire.Tx, wire.Rx, wire.Event, wire.Clock)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", metavar="DIR", help="a run directory (with run.mcap, scenario.json)")
    p.add_argument("--port", type=int, default=None, metavar="P",
                   help="port on 127.0.0.1 (default: a free port)")
    p.add_argument("--for", dest="for_s", type=float, default=None, metavar="S",
                   help="stop serving after S wall seconds (default: until Ctrl-C)")


def load(directory: Path) -> tuple[sc.Scenario, Hub]:
    """The scenario and a hub holding the whole run (raises FileNotFoundError naming it)."""
    from shoal.launch.inputs.scenarios import read_resolved

    mcap_path, scen_path = directory / "run.mcap", directory / "scenario.json"
    for need in (mcap_path, scen_path):
        if not need.is_file():
            raise FileNotFoundError(f"{need}: no such file (shoal view needs a run directory "
                                    f"written by shoal run, with run.mcap and scenario.json)")
    s = read_resolved(scen_path)
    hub = Hub(s, "replay", live=False)
    feed(hub, mcap_path)
    return s, hub


def feed(hub: Hub, path: Path) -> int:
    """Every drawn bus message of ``path`` into ``hub``; returns how many."""
    decoders = {t.__name__: msgspec.json.Decoder(t) for t in DRAWN}
    n, next_flush = 0, FLUSH_S
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if schema is None or channel.message_encoding != "json":
                continue
            dec = decoders.get(schema.name)
            if dec is None:
                continue
            msg = dec.decode(message.data)
            hub.tap(channel.topic, msg)
            n += 1
            if message.log_time >= next_flush * 1e9:
                hub.flush()
                next_flush = message.log_time / 1e9 + FLUSH_S
    hub.flush()
    return n


def main(args) -> int:
    try:
        s, hub = load(Path(args.dir))
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return exitcodes.INPUT
    except (sc.ScenarioError, ValueError) as e:
        print(f"error: {Path(args.dir) / 'scenario.json'}: {e}", file=sys.stderr)
        return exitcodes.INPUT
    try:
        server = ViewServer(hub, init_message(s, "replay"), port=args.port, live=False)
    except PortInUse as e:
        print(f"error: --port {args.port}: {e}", file=sys.stderr)
        return exitcodes.INPUT
    with server:
        print(f"view: {server.url} (replay of {args.dir}, {hub.t:.1f} sim s; Ctrl-C to stop)",
              flush=True)
        try:
            time.sleep(args.for_s if args.for_s is not None else 1e9)
        except KeyboardInterrupt:
            pass
    return exitcodes.OK
