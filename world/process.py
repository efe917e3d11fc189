"""``shoal world``: the world's Zenoh adapter around the sans-IO ``World`` (docs/zenoh.md).

The adapter owns everything the pure world must not: the zenoh session, the wall clock
(pacing to ``run.rtf``) and signals.  Per step it drains the inbound FIFO channels
(``agent/*/cmd``, ``agent/*/tx``, ``ctl``, liveliness), hands the raw bytes to
``World.handle``, calls ``World.step()`` and publishes what it returns, then sleeps until
``wall >= t_sim / rtf`` (behind schedule it runs flat out and the Clock reports the achieved
real-time factor).  No callback does work: every subscriber is a ``FifoChannel`` drained with
``try_recv()`` in the loop (ZENOH-NOTES.md).

Lifecycle: connect (exit 3 if the router cannot be reached), declare, print ``world ready``
(flushed), wait for ``Ctl(cmd="start")`` (or ``--autostart``), run until ``Ctl stop``,
SIGTERM/SIGINT or ``run.max_sim_s``; write ``DIR/world.json`` when ``--out`` is given; exit 0.
Exit 2: bad arguments or scenario.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import msgspec
from shoal.launch.signals import StopFlag, stop_on_signals

from shoal import keys, wire, zconf
from shoal import scenario as sc
from shoal.scenario_io import load as load_scenario

EXIT_USAGE, EXIT_CONNECT = 2, 3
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


# ------------------------------------------------------------------ pacing
class Pacer:
    """Sleep until ``wall - wall0 >= t_sim / rtf``; report the achieved real-time factor."""

    def __init__(self, rtf: float, clock=time.monotonic, sleep=time.sleep):
        self.rtf, self.clock, self.sleep = rtf, clock, sleep
        self.wall0 = clock()

    def elapsed(self) -> float:
        return self.clock() - self.wall0

    def wait(self, t_sim: float) -> None:
        ahead = t_sim / self.rtf - self.elapsed()
        if ahead > 0:
            self.sleep(ahead)

    def achieved(self, t_sim: float) -> float:
        wall = self.elapsed()
        return t_sim / wall if wall > 0 else 0.0


# ------------------------------------------------------------------ the zenoh side
class Bus:
    """Subscribers, publishers and liveliness of the world's session."""

    def __init__(self, zenoh, session, run: str):
        self.zenoh, self.session, self.run = zenoh, session, run
        fifo = zenoh.handlers.FifoChannel
        self.subs = {kind: session.declare_subscriber(keys.agent_wildcard(run, kind),
                                                      fifo(FIFO_CAPACITY))
                     for kind in ("cmd", "tx")}
        self.ctl = session.declare_subscriber(keys.ctl(run), fifo(1000))
        self.token = session.liveliness().declare_token(keys.alive(run, "world"))
        self.alive = session.liveliness().declare_subscriber(
            keys.alive(run, "agent/*"), fifo(10_000), history=True)
        self.pubs: dict[str, Any] = {}
        self.published = 0

    def publish(self, key: str, msg) -> None:
        pub = self.pubs.get(key)
        if pub is None:
            kind = key.rsplit("/", 1)[-1]
            cc = (self.zenoh.CongestionControl.BLOCK if kind in BLOCKING_KINDS
                  else self.zenoh.CongestionControl.DROP)
            pub = self.pubs[key] = self.session.declare_publisher(key, congestion_control=cc)
        pub.put(wire.encode(msg))
        self.published += 1

    def inbound(self, limit: int = MAX_INBOUND_PER_STEP) -> list[tuple[str, str, bytes]]:
        """Up to ``limit`` waiting samples as (kind, key, payload), cmd before tx."""
        out = []
        for kind, sub in self.subs.items():
            while len(out) < limit and (s := sub.try_recv()) is not None:
                out.append((kind, str(s.key_expr), s.payload.to_bytes()))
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


# ------------------------------------------------------------------ the loop
class Loop:
    """Drives one World over one Bus; keeps the adapter's own counters for world.json."""

    def __init__(self, world, bus: Bus, scenario: sc.Scenario, run: str,
                 stop: StopFlag, pacer_factory=Pacer):
        self.world, self.bus, self.scenario, self.run = world, bus, scenario, run
        self.stop, self.pacer_factory = stop, pacer_factory
        self.pacer: Pacer | None = None
        self.drops: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
        self.received: dict[str, int] = defaultdict(int)
        self.appeared: list[dict] = []
        self.vanished: list[dict] = []
        self.faults: list[dict] = []
        self.started = self.stopped = False
        self.stop_reason = ""

    # -- inbound
    def handle_controls(self) -> None:
        for data in self.bus.controls():
            self.received["ctl"] += 1
            try:
                ctl = wire.decode(data, wire.Ctl)
            except wire.WireError as e:
                self.drops["ctl"][e.reason] += 1
                continue
            if ctl.cmd == "start":
                self.started = True
            elif ctl.cmd == "stop":
                self.stopped, self.stop_reason = True, "ctl"
            else:
                self.apply_fault(ctl.fault)

    def apply_fault(self, fault) -> None:
        try:
            if not isinstance(fault, dict):
                raise ValueError("Ctl fault without a fault table")
            self.world.apply_fault(fault)
        except Exception as e:  # a bad fault from the bus must not kill the world
            self.drops["ctl"]["bad_fault"] += 1
            print(f"shoal world: fault {fault!r} refused: {e}", file=sys.stderr)
            return
        self.faults.append({"t": float(self.world.t), **fault})

    def handle_inbound(self) -> None:
        for kind, key, data in self.bus.inbound():
            self.received[kind] += 1
            parsed = keys.parse_agent(key)
            if parsed is None or parsed[1] != kind:
                self.drops[kind]["bad_key"] += 1
                continue
            try:
                self.world.handle(parsed[0], kind, data)
            except Exception as e:  # World.handle promises not to raise; never die of input
                self.drops[kind]["error"] += 1
                print(f"shoal world: {kind} from {key} raised {e!r}", file=sys.stderr)

    def handle_liveliness(self) -> None:
        for vid, alive in self.bus.liveliness():
            rec = {"vehicle": vid, "t": float(self.world.t)}
            if alive:
                self.appeared.append(rec)
            else:
                self.vanished.append(rec)
                self.event("vanished", {"vehicle": vid})
                self.world.link_lost(vid)

    def event(self, kind: str, detail: dict) -> None:
        self.bus.publish(keys.world(self.run, "event"),
                         wire.Event(t=float(self.world.t), kind=kind, detail=detail))

    # -- outbound
    def publish_step(self, outbound) -> None:
        rtf = self.pacer.achieved(self.world.t) if self.pacer else 0.0
        for key, msg in outbound:
            if isinstance(msg, wire.Clock):
                msg = msgspec.structs.replace(msg, rtf=min(rtf, 1e6))
            self.bus.publish(key, msg)

    # -- phases
    def wait_for_start(self, autostart: bool) -> None:
        self.started = autostart
        while not (self.started or self.stopped or self.stop.is_set()):
            self.handle_controls()
            self.handle_inbound()
            self.handle_liveliness()
            self.stop.wait(0.01)

    def run_clock(self) -> None:
        if self.stopped or self.stop.is_set():
            self.stop_reason = self.stop_reason or "signal"
            return
        self.pacer = self.pacer_factory(self.scenario.run.rtf)
        self.event("start", {})
        max_t = self.scenario.run.max_sim_s
        while True:
            self.handle_controls()
            if self.stopped:
                break
            if self.stop.is_set():
                self.stop_reason = "signal"
                break
            if self.world.t >= max_t:
                self.stop_reason = "max_sim_s"
                break
            self.handle_inbound()
            self.handle_liveliness()
            self.publish_step(self.world.step())
            self.pacer.wait(self.world.t)
        self.event("stop", {"reason": self.stop_reason})

    def report(self) -> dict:
        finish = getattr(self.world, "finish", None)
        if callable(finish):
            finish()
        rep = dict(self.world.report())
        drops = {k: dict(v) for k, v in (rep.get("drops") or {}).items()}
        for kind, reasons in self.drops.items():
            for reason, n in reasons.items():
                drops.setdefault(kind, {})
                drops[kind][reason] = drops[kind].get(reason, 0) + n
        rep["drops"] = drops
        wall = self.pacer.elapsed() if self.pacer else 0.0
        rep.update({
            "run": self.run, "sim_s": float(self.world.t), "steps": int(self.world.steps),
            "wall_s": wall, "rtf_target": self.scenario.run.rtf,
            "rtf_achieved": self.pacer.achieved(self.world.t) if self.pacer else 0.0,
            "stop_reason": self.stop_reason,
            "bus": {"received": dict(self.received), "published": self.bus.published},
            "liveliness": {"appeared": self.appeared, "vanished": self.vanished},
            "ctl_faults": self.faults,
        })
        return rep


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
        return EXIT_USAGE
    stop = stop_on_signals()
    import zenoh

    session = zconf.open_session(zenoh, args, "shoal world")
    if session is None:
        return EXIT_CONNECT
    with session:
        loop = Loop(world, Bus(zenoh, session, args.run), scenario, args.run, stop)
        print("world ready", flush=True)
        loop.wait_for_start(args.autostart)
        loop.run_clock()
        report = loop.report()
    if videos:
        report["camera_video"] = [v.close() for v in videos]
    if args.out:
        write_report(args.out, report)
    return 0
