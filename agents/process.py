"""``shoal agent``: one vehicle process, a thin Zenoh adapter around :class:`shoal.vehicle.machine.Vehicle`.

    shoal agent --id 3 --scenario S --run RUN --connect tcp/127.0.0.1:7447 [--user --password]

* Publishes only on its own ``agent/<id>/{cmd,tx,status}`` keys, subscribes only to its own
  ``agent/<id>/{sense,rx}`` (FIFO channels drained by ``try_recv`` in the loop: no callback
  threads), declares the liveliness token ``alive/agent/<id>``.  Never reads world/truth.
* Every message is decoded strictly (:func:`shoal.wire.decode`); a bad one (or one
  addressed to another vehicle) is dropped and counted, never fatal.  The vehicle is
  driven one world step at a time by :class:`shoal.vehicle.host.Host`, the same host the
  in-process runner drives (the world's ``Step`` marks say when a step is complete; the
  ``Ack`` tells the world what this one caused: docs/sync.md).
* Reaction lag: wall milliseconds from a Step's arrival to its Ack; each Status carries
  the largest lag since the previous Status.
* SIGTERM / SIGINT: publish a last Status, close the session (bounded), exit 0.  The router cannot be
  reached: a clear message on stderr, exit 4 (``exitcodes.NO_BUS``).  Bad arguments or scenario: exit 2.
"""

from __future__ import annotations

import argparse
import faulthandler
import os
import queue
import sys
import threading
import time

import msgspec

from shoal import exitcodes, keys, wire, zconf
from shoal import scenario as sc
from shoal.proc.signals import StopFlag, main_thread_only, stop_on_signals
from shoal.rng import stream
from shoal.scenario_io import load as load_scenario
from shoal.vehicle.host import Host
from shoal.vehicle.machine import Vehicle

FIFO_CAPACITY = 10_000
IDLE_S = 0.002
CLOSE_TIMEOUT_S = 4.0
#: wall seconds between two ``Busy`` messages (at most a quarter of ``run.stall_grace_s``)
BUSY_EVERY_S = 1.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--id", type=int, required=True, help="vehicle id (1..swarm.count)")
    parser.add_argument("--scenario", required=True,
                        help="scenario TOML or JSON file (or a shipped scenario's name)")
    parser.add_argument("--run", required=True, help="run name (key prefix shoal/RUN/)")
    zconf.add_arguments(parser)


class Agent:
    """The adapter: Zenoh in, :class:`Host` one world step at a time, Zenoh out.

    Senses, Rx and the world's ``Step`` marks arrive through callbacks that only append
    them to one queue (the loop blocks on it: no poll interval in the barrier's round
    trip).  A ``Step(j)`` is handled once as many Senses and Rx have arrived as it counts
    (they travel on other keys); the host's messages are published, then ``Ack(j)``.
    """

    def __init__(self, zenoh, session, run: str, vid: int, scenario: sc.Scenario,
                 clock=time.perf_counter):
        self.vid, self.run, self.clock = vid, run, clock
        self.host = Host(vid, scenario, stream(scenario.seed, "vehicle", vid))
        block = zenoh.CongestionControl.BLOCK
        self.pub = {k: session.declare_publisher(keys.agent(run, vid, k),
                                                 congestion_control=block)
                    for k in keys.AGENT_KINDS_OUT}
        self.ack_pub = session.declare_publisher(keys.sync(run, vid, keys.SYNC_KIND_OUT),
                                                 congestion_control=block)
        self.busy_pub = session.declare_publisher(keys.sync(run, vid, keys.SYNC_KIND_BUSY))
        self.working = 0  # the step being handled now (0: none); read by the busy thread
        self.busy_every_s = min(BUSY_EVERY_S, scenario.run.stall_grace_s / 4.0)
        self.queue: queue.SimpleQueue = queue.SimpleQueue()
        self.subs = [session.declare_subscriber(keys.agent(run, vid, k), self._pusher(k))
                     for k in keys.AGENT_KINDS_IN]
        self.subs.append(session.declare_subscriber(
            keys.sync(run, vid, keys.SYNC_KIND_IN), self._pusher(keys.SYNC_KIND_IN)))
        self.token = session.liveliness().declare_token(keys.alive(run, f"agent/{vid}"))
        self.senses: list = []
        self.rxs: list = []
        self.steps: list = []
        self.n_sense = self.n_rx = 0  # handed to the host so far
        self.lag_max_ms = 0.0  # since the last Status
        self.now = 0.0

    def _pusher(self, kind: str):
        put = self.queue.put

        def push(sample) -> None:  # zenoh's thread: no work here, only hand over
            put((kind, sample.payload.to_bytes(), self.clock()))
        return push

    @property
    def vehicle(self):
        return self.host.vehicle

    # ------------------------------------------------------------------ inbound
    def poll(self, timeout: float = 0.0) -> int:
        """Take what arrived (waiting up to ``timeout`` s for the first), handle every
        complete step; returns how many messages there were."""
        n = 0
        try:
            item = self.queue.get(timeout=timeout) if timeout > 0 else self.queue.get_nowait()
        except queue.Empty:
            return exitcodes.OK
        while item is not None:
            n += 1
            self.take(*item)
            try:
                item = self.queue.get_nowait() if n < FIFO_CAPACITY else None
            except queue.Empty:
                item = None
        self.handle_steps()
        return n

    def take(self, kind: str, data: bytes, t_recv: float) -> None:
        """Strictly decode one payload; a bad or misaddressed one is dropped and counted."""
        expect = {"sense": wire.Sense, "rx": wire.Rx, keys.SYNC_KIND_IN: wire.Step}[kind]
        try:
            msg = wire.decode(data, expect)
        except wire.WireError as e:
            self.host.drop(f"{kind}_{e.reason}")
            return
        if msg.dst != self.vid:
            self.host.drop(f"{kind}_misaddressed")
            return
        if kind == "sense":
            self.senses.append(msg)
        elif kind == "rx":
            self.rxs.append(msg)
        else:
            self.steps.append((msg, t_recv))

    def handle_steps(self) -> None:
        """Every Step whose Senses and Rx are all here, in order."""
        while self.steps:
            st, t_recv = self.steps[0]
            if st.step <= self.host_step:
                self.steps.pop(0)  # a late mark for a step already handled
                continue
            if len(self.senses) + self.n_sense < st.senses or len(self.rxs) + self.n_rx < st.rxs:
                return
            self.steps.pop(0)
            ns, nr = st.senses - self.n_sense, st.rxs - self.n_rx
            senses, self.senses = self.senses[:ns], self.senses[ns:]
            rxs, self.rxs = self.rxs[:nr], self.rxs[nr:]
            self.n_sense, self.n_rx = st.senses, st.rxs
            self.deliver(st, senses, rxs, t_recv)

    host_step = 0

    def deliver(self, st: wire.Step, senses: list, rxs: list, t_recv: float) -> None:
        self.now = st.t
        self.working = st.step
        status = None
        for m in self.host.deliver(st.step, st.t, senses, rxs):
            if type(m) is wire.Status:
                m = msgspec.structs.replace(m, lag_ms=min(self.lag_max_ms, 1e6))
                self.lag_max_ms = 0.0
                status = m
                self.pub["status"].put(wire.encode(m))
            else:
                self.pub["cmd" if type(m) is wire.Cmd else "tx"].put(wire.encode(m))
        self.ack_pub.put(wire.encode(wire.Ack(
            src=self.vid, step=st.step, cmds=self.host.cmds, txs=self.host.tx_seq,
            timer=self.host.next_timer(), status=status)))
        self.host_step, self.working = st.step, 0
        self.lag_max_ms = max(self.lag_max_ms, (self.clock() - t_recv) * 1000.0)

    def busy(self) -> None:
        """One ``Busy``: this process runs (the world tells a slow vehicle from a hung one
        by it, docs/sync.md "Hangs")."""
        self.busy_pub.put(wire.encode(wire.Busy(src=self.vid, handled=self.host_step,
                                                working=self.working)))

    def busy_thread(self, stop: StopFlag) -> threading.Thread:
        """A thread that sends :meth:`busy` every :data:`BUSY_EVERY_S` until ``stop``.  It
        needs the interpreter, so a process that is stopped (SIGSTOP) or hung in native
        code holding the GIL falls silent, and is stalled after ``run.stall_grace_s``."""
        def run() -> None:
            while not stop.wait(self.busy_every_s):
                try:
                    self.busy()
                except Exception:  # the session is closing: nothing left to tell
                    return
        t = threading.Thread(target=run, name="busy", daemon=True)
        t.start()
        return t

    # ------------------------------------------------------------------ outbound
    def last_status(self) -> None:
        st = self.host.status(self.host.vehicle.status(), note="agent stopping")
        st = msgspec.structs.replace(st, t=self.host.now)
        self.pub["status"].put(wire.encode(st))

    def loop(self, stop: StopFlag) -> None:
        """Poll without blocking and sleep ``IDLE_S`` between polls: a signal interrupts a
        sleep for certain, where an agent blocked in the queue's timed wait was seen to
        miss its SIGTERM (SIGKILLed at the end of a run, 3 times in ~10 full test runs)."""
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
        return exitcodes.INPUT
    stop = stop_on_signals()
    with main_thread_only():  # zenoh's threads must not take our SIGTERM
        import zenoh

        session = zconf.open_session(zenoh, args, f"shoal agent {args.id}")
    if session is None:
        return exitcodes.NO_BUS
    agent = None
    try:
        with main_thread_only():
            agent = Agent(zenoh, session, args.run, args.id, scenario)
            busy = agent.busy_thread(stop)  # blocks the signals too: they go to this thread
        print(f"agent {args.id} ready", flush=True)
        try:
            agent.loop(stop)
        finally:
            busy.join(2 * agent.busy_every_s)
            agent.last_status()
    finally:
        close_bounded(session, args.id)
    return exitcodes.OK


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
