"""``shoal agent``: one vehicle process, a thin Zenoh adapter around :class:`shoal.vehicle.machine.Vehicle`.

    shoal agent --id 3 --scenario S --run RUN --connect tcp/127.0.0.1:7447 [--user --password]

* Publishes only on its own ``agent/<id>/{cmd,tx,status}`` keys, subscribes only to its own
  ``agent/<id>/{sense,rx}`` (FIFO channels drained by ``try_recv`` in the loop: no callback
  threads), declares the liveliness token ``alive/agent/<id>``.  Never reads world/truth.
* Every message is decoded strictly (:func:`shoal.wire.decode`); a bad one (or one
  addressed to another vehicle) is dropped and counted, never fatal.  ``now`` is the
  message's sim time; timers fire when the latest sim time passes their deadline.
* Reaction lag: wall milliseconds from taking a message off the queue to having put all
  the actions it caused; each Status carries the largest lag since the previous Status.
* SIGTERM / SIGINT: publish a last Status, close the session (bounded), exit 0.  The router cannot be
  reached: a clear message on stderr, exit 3.  Bad arguments or scenario: exit 2.
"""

from __future__ import annotations

import argparse
import faulthandler
import os
import sys
import threading
import time

import msgspec
from shoal.launch.signals import StopFlag, stop_on_signals

from shoal import keys, wire, zconf
from shoal import scenario as sc
from shoal.rng import stream
from shoal.scenario_io import load as load_scenario
from shoal.vehicle.events import (
    Publish,
    RxEvent,
    SendCmd,
    SenseEvent,
    SetTimer,
    Start,
    TimerEvent,
    Transmit,
)
from shoal.vehicle.machine import Vehicle

EXIT_USAGE, EXIT_CONNECT = 2, 3
FIFO_CAPACITY = 10_000
IDLE_S = 0.002
MAX_TIMER_ROUNDS = 100
CLOSE_TIMEOUT_S = 4.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--id", type=int, required=True, help="vehicle id (1..swarm.count)")
    parser.add_argument("--scenario", required=True,
                        help="scenario TOML or JSON file (or a shipped scenario's name)")
    parser.add_argument("--run", required=True, help="run name (key prefix shoal/RUN/)")
    zconf.add_arguments(parser)


class Agent:
    """The adapter: Zenoh in, ``Vehicle.handle``, Zenoh out."""

    def __init__(self, zenoh, session, run: str, vid: int, scenario: sc.Scenario,
                 clock=time.perf_counter):
        self.vid, self.run, self.clock = vid, run, clock
        self.vehicle = Vehicle(vid, scenario, stream(scenario.seed, "vehicle", vid))
        fifo = zenoh.handlers.FifoChannel
        block, drop = zenoh.CongestionControl.BLOCK, zenoh.CongestionControl.DROP
        self.pub = {k: session.declare_publisher(keys.agent(run, vid, k),
                                                 congestion_control=block if k != "status"
                                                 else drop)
                    for k in keys.AGENT_KINDS_OUT}
        self.subs = {k: session.declare_subscriber(keys.agent(run, vid, k), fifo(FIFO_CAPACITY))
                     for k in keys.AGENT_KINDS_IN}
        self.token = session.liveliness().declare_token(keys.alive(run, f"agent/{vid}"))
        self.timers: dict[str, float] = {}
        self.now = 0.0
        self.started = False
        self.tx_seq = 0
        self.drops: dict[str, int] = {}
        self.received = 0
        self.lag_max_ms = 0.0  # since the last Status
        self.lag_peak_ms = 0.0

    # ------------------------------------------------------------------ inbound
    def poll(self) -> int:
        """Handle every waiting message in sim-time order; returns how many there were.

        Both FIFOs are drained first and their messages merged by sim time (stable: equal
        times keep sense-before-rx arrival order).  Draining ``sense`` wholly before ``rx``
        let a stalled process (SIGSTOP, a starved core) run its clock through the queued
        Senses, fire its heartbeat timer and declare every peer lost while their packets
        were still queued behind (docs/reliability.md)."""
        batch: list[tuple[str, object, float]] = []
        n = 0
        for kind, sub in self.subs.items():
            for _ in range(FIFO_CAPACITY):  # bounded: a flood cannot starve the timers
                if (s := sub.try_recv()) is None:
                    break
                n += 1
                t_recv = self.clock()
                msg = self.decode(kind, s.payload.to_bytes())
                if msg is not None:
                    batch.append((kind, msg, t_recv))
        batch.sort(key=lambda b: float(b[1].t))  # list.sort is stable
        for kind, msg, t_recv in batch:
            self.on_decoded(kind, msg, t_recv)
        return n

    def _drop(self, reason: str) -> None:
        self.drops[reason] = self.drops.get(reason, 0) + 1

    def decode(self, kind: str, data: bytes):
        """Strictly decode one payload; a bad or misaddressed one is dropped and counted."""
        self.received += 1
        expect = wire.Sense if kind == "sense" else wire.Rx
        try:
            msg = wire.decode(data, expect)
        except wire.WireError as e:
            self._drop(f"{kind}_{e.reason}")
            return None
        if msg.dst != self.vid:
            self._drop(f"{kind}_misaddressed")
            return None
        return msg

    def on_decoded(self, kind: str, msg, t_recv: float) -> None:
        self.now = max(self.now, float(msg.t))
        event = SenseEvent(msg) if kind == "sense" else RxEvent(msg)
        if not self.started:
            self.started = True
            if kind == "sense":  # the compass first, then power on
                self.execute(self.vehicle.handle(event, self.now))
                event = None
            self.execute(self.vehicle.handle(Start(), self.now))
        if event is not None:
            self.execute(self.vehicle.handle(event, self.now))
        self.fire_timers()
        lag = (self.clock() - t_recv) * 1000.0
        self.lag_max_ms = max(self.lag_max_ms, lag)
        self.lag_peak_ms = max(self.lag_peak_ms, lag)

    def fire_timers(self) -> None:
        for _ in range(MAX_TIMER_ROUNDS):
            due = sorted((at, n) for n, at in self.timers.items() if at <= self.now)
            if not due:
                return
            for at, name in due:
                if self.timers.get(name) == at:
                    del self.timers[name]
                    self.execute(self.vehicle.handle(TimerEvent(name), self.now))

    # ------------------------------------------------------------------ outbound
    def execute(self, actions) -> None:
        for a in actions:
            if isinstance(a, SendCmd):
                self.pub["cmd"].put(wire.encode(a.cmd))
            elif isinstance(a, Transmit):
                self.tx_seq += 1
                tx = wire.Tx(src=self.vid, dst=a.dst, seq=self.tx_seq, t=self.now,
                             payload=a.payload)
                self.pub["tx"].put(wire.encode(tx))
            elif isinstance(a, Publish):
                self.publish_status(a.status)
            elif isinstance(a, SetTimer):
                self.timers[a.name] = a.at

    def publish_status(self, st: wire.Status, note: str | None = None) -> None:
        counters = dict(st.counters)
        counters.update({f"adapter_drop_{k}"[:64]: v for k, v in self.drops.items()})
        counters["adapter_received"] = self.received
        counters["adapter_lag_peak_us"] = int(self.lag_peak_ms * 1000)
        st = msgspec.structs.replace(st, lag_ms=min(self.lag_max_ms, 1e6), counters=counters,
                                     **({"note": note} if note is not None else {}))
        self.pub["status"].put(wire.encode(st))
        self.lag_max_ms = 0.0

    def last_status(self) -> None:
        st = self.vehicle.status()
        self.publish_status(msgspec.structs.replace(st, t=self.now), note="agent stopping")

    def loop(self, stop: StopFlag) -> None:
        while not stop.is_set():
            if not self.poll():
                stop.wait(IDLE_S)


def main(args: argparse.Namespace) -> int:
    try:
        keys.prefix(args.run)
        scenario = load_scenario(args.scenario)
        if not 1 <= args.id <= scenario.swarm.count:
            raise ValueError(f"--id {args.id} is not in 1..{scenario.swarm.count}")
        Vehicle(args.id, scenario, stream(scenario.seed, "vehicle", args.id))  # validates
    except (sc.ScenarioError, ValueError) as e:
        print(f"shoal agent: {e}", file=sys.stderr)
        return EXIT_USAGE
    stop = stop_on_signals()
    import zenoh

    session = zconf.open_session(zenoh, args, f"shoal agent {args.id}")
    if session is None:
        return EXIT_CONNECT
    agent = None
    try:
        agent = Agent(zenoh, session, args.run, args.id, scenario)
        print(f"agent {args.id} ready", flush=True)
        try:
            agent.loop(stop)
        finally:
            agent.last_status()
    finally:
        close_bounded(session, args.id, agent.subs.values() if agent else ())
    return 0


def _give_up(vid: int, timeout_s: float) -> None:
    print(f"shoal agent {vid}: session close did not return within {timeout_s:g} s; "
          "exiting without it", file=sys.stderr, flush=True)
    faulthandler.dump_traceback(all_threads=True)
    sys.stdout.flush()
    os._exit(0)


def close_bounded(session, vid: int, subs=(), timeout_s: float = CLOSE_TIMEOUT_S,
                  give_up=_give_up) -> None:
    """``session.close()`` that cannot hang the exit.  The close runs on a thread while this
    one keeps emptying ``subs``: a FIFO that is full when the session closes blocks zenoh's
    delivery and the close times out after 10 s (measured; the world keeps sending Senses
    to a stopping agent, and an agent that fell behind has a full queue).  If the close has
    still not returned after ``timeout_s``, write why and every thread's stack to stderr
    and end the process (exit 0: the vehicle's work and its last Status are done)."""
    t = threading.Thread(target=session.close, name="session-close", daemon=True)
    t.start()
    deadline = time.monotonic() + timeout_s
    live = list(subs)
    while t.is_alive() and time.monotonic() < deadline:
        for sub in list(live):
            try:
                while sub.try_recv() is not None:
                    pass
            except Exception:  # closed under us: nothing more will come
                live.remove(sub)
        t.join(IDLE_S)
    if t.is_alive():
        give_up(vid, timeout_s)
