"""``shoal world``: the world's Zenoh adapter around the sans-IO ``World`` (docs/zenoh.md).

The adapter owns everything the pure world must not: the zenoh session, the wall clock
and signals.  The loop (``world/loop.py``) steps the world through the sim-time barrier
(docs/sync.md): it waits until every vehicle's outputs for the next step are in, applies
them, steps, publishes the step's messages and the vehicles' Step marks, and sleeps only to
keep under the ``run.rtf`` cap.  No callback does work: ``cmd``, ``tx`` and ``ack`` go from
zenoh's callbacks into one queue the loop blocks on; ``ctl`` and liveliness are
``FifoChannel`` s drained with ``try_recv()``.

Lifecycle: connect (exit 4, ``exitcodes.NO_BUS``, if the router cannot be reached), declare, print ``world ready``
(flushed), wait for ``Ctl(cmd="start")`` (or ``--autostart``), run until ``Ctl stop``,
SIGTERM/SIGINT, ``run.max_sim_s`` or the formation complete (unless ``--no-auto-stop``); write ``DIR/world.json`` when ``--out`` is given; exit 0.
Exit 2: bad arguments or scenario.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import queue
import sys
from pathlib import Path
from typing import Any

import msgspec

from shoal import exitcodes, keys, wire, zconf
from shoal import scenario as sc
from shoal.proc.signals import main_thread_only, stop_on_signals
from shoal.scenario_io import load as load_scenario
from shoal.world.loop import Loop
from shoal.world.pacing import Limits, Pacer  # noqa: F401 (re-exported for tests)

FIFO_CAPACITY = 10_000
#: most inbound samples handled per step, so a flood cannot stop the clock
MAX_INBOUND_PER_STEP = 20_000
#: keys whose samples must never be dropped by zenoh (the channel's loss is the only loss)
BLOCKING_KINDS = ("sense", "rx", "event")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True,
                        help="scenario TOML or JSON file (or a shipped scenario's name)")
    parser.add_argument("--run", required=True, help="run name (key prefix shoal/RUN/)")
    parser.add_argument("--out", default=None, metavar="DIR", help="write DIR/world.json")
    parser.add_argument("--autostart", action="store_true",
                        help="start the clock at once instead of waiting for Ctl start")
    parser.add_argument("--camera-video", type=int, action="append", default=[], metavar="ID",
                        help="write vehicle ID's camera frames to DIR/camera-ID.mp4 "
                             "(needs --out; repeatable)")
    parser.add_argument("--no-auto-stop", action="store_true",
                        help="do not stop when the formation is complete (the launcher stops "
                             "the world itself, e.g. while a fuzzer holds the run)")
    parser.add_argument("--world-class", default="shoal.world.sim:World",
                        help=argparse.SUPPRESS)  # tests: MODULE:NAME of a stand-in World
    zconf.add_arguments(parser)


# ------------------------------------------------------------------ scenario
def world_factory(spec: str):
    modname, _, name = spec.partition(":")
    cls = getattr(importlib.import_module(modname), name or "World", None)
    if cls is None:
        raise ImportError(f"{modname} has no {name or 'World'}")
    return cls


# ------------------------------------------------------------------ the zenoh side
class Bus:
    """Subscribers, publishers and liveliness of the world's session.

    The vehicles' ``cmd``, ``tx``, ``ack`` and ``busy`` and the recorder's progress arrive through
    callbacks that only append ``(kind, key, bytes)`` to one queue, so the loop can block
    on it while it waits for a vehicle (a polled FIFO would add its poll interval to every
    wait of the barrier); ``ctl`` and liveliness are FIFO channels drained in the loop."""

    def __init__(self, zenoh, session, run: str):
        self.zenoh, self.session, self.run = zenoh, session, run
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        fifo = zenoh.handlers.FifoChannel
        self.subs = [session.declare_subscriber(keys.agent_wildcard(run, kind),
                                                self._pusher(kind))
                     for kind in ("cmd", "tx") + keys.SYNC_KINDS_OUT]
        self.subs.append(session.declare_subscriber(keys.recorded(run), self._pusher("rec")))
        self.ctl = session.declare_subscriber(keys.ctl(run), fifo(1000))
        self.token = session.liveliness().declare_token(keys.alive(run, "world"))
        self.alive = session.liveliness().declare_subscriber(
            keys.alive(run, "agent/*"), fifo(10_000), history=True)
        self.pubs: dict[str, Any] = {}
        self.published = 0
        self.sync_published = 0

    def _pusher(self, kind: str):
        put = self.queue.put

        def push(sample) -> None:  # zenoh's thread: no work here, only hand over
            put((kind, str(sample.key_expr), sample.payload.to_bytes()))
        return push

    def publish(self, key: str, msg, sync: bool = False) -> None:
        pub = self.pubs.get(key)
        if pub is None:
            kind = key.rsplit("/", 1)[-1]
            cc = (self.zenoh.CongestionControl.BLOCK
                  if kind in BLOCKING_KINDS or kind == keys.SYNC_KIND_IN
                  else self.zenoh.CongestionControl.DROP)
            pub = self.pubs[key] = self.session.declare_publisher(key, congestion_control=cc)
        pub.put(wire.encode(msg))
        if sync:
            self.sync_published += 1
        else:
            self.published += 1

    def inbound(self, timeout: float = 0.0,
                limit: int = MAX_INBOUND_PER_STEP) -> list[tuple[str, str, bytes]]:
        """Up to ``limit`` waiting samples as (kind, key, payload), in arrival order;
        waits up to ``timeout`` s for the first one."""
        out = []
        try:
            out.append(self.queue.get(timeout=timeout) if timeout > 0
                       else self.queue.get_nowait())
        except queue.Empty:
            return out
        while len(out) < limit:
            try:
                out.append(self.queue.get_nowait())
            except queue.Empty:
                break
        return out

    def controls(self) -> list[bytes]:
        out = []
        while (s := self.ctl.try_recv()) is not None:
            out.append(s.payload.to_bytes())
        return out

    def liveliness(self) -> list[tuple[int, bool]]:
        """(vehicle id, alive?) changes of agent tokens since the last call."""
        out = []
        while (s := self.alive.try_recv()) is not None:
            vid = str(s.key_expr).rsplit("/", 1)[-1]
            if vid.isdigit():
                out.append((int(vid), s.kind == self.zenoh.SampleKind.PUT))
        return out


def write_report(out_dir: str | os.PathLike, report: dict) -> Path:
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    tmp, path = d / "world.json.tmp", d / "world.json"
    tmp.write_text(json.dumps(report, indent=1, default=_jsonable) + "\n")
    tmp.replace(path)
    return path


def _jsonable(o):
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, msgspec.Struct):
        return msgspec.to_builtins(o)
    if isinstance(o, set | frozenset | tuple):
        return list(o)
    raise TypeError(f"{type(o).__name__} is not JSON-able")


def camera_videos(world, args) -> list:
    """``--camera-video ID``: attach a video writer per id (world/camera_video.py); the
    world writes them because it renders.  ValueError for a bad id or a missing ``--out``."""
    ids = list(dict.fromkeys(getattr(args, "camera_video", None) or []))
    if not ids:
        return []
    if not args.out:
        raise ValueError("--camera-video needs --out DIR (the video is DIR/camera-ID.mp4)")
    from shoal.world import camera_video

    return [camera_video.CameraVideo(world, vid, camera_video.path_for(args.out, vid))
            for vid in ids]


def main(args: argparse.Namespace) -> int:
    try:
        keys.prefix(args.run)
        scenario = load_scenario(args.scenario)
        world = world_factory(args.world_class)(scenario, args.run)
        videos = camera_videos(world, args)
    except (sc.ScenarioError, ValueError, ImportError) as e:
        print(f"shoal world: {e}", file=sys.stderr)
        return exitcodes.INPUT
    stop = stop_on_signals()
    with main_thread_only():  # zenoh's threads must not take our SIGTERM
        import zenoh

        session = zconf.open_session(zenoh, args, "shoal world")
    if session is None:
        return exitcodes.NO_BUS
    with session:
        with main_thread_only():
            bus = Bus(zenoh, session, args.run)
        loop = Loop(world, bus, scenario, args.run, stop,
                    auto_stop=not getattr(args, "no_auto_stop", False))
        print("world ready", flush=True)
        loop.wait_for_start(args.autostart)
        loop.run_clock()
        report = loop.report()
    if videos:
        report["camera_video"] = [v.close() for v in videos]
    if args.out:
        write_report(args.out, report)
    return exitcodes.OK
