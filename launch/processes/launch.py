"""One multi-process run: the processes, the launcher's zenoh session, the recorder, the state.

:class:`Launch` starts the router, the world and the vehicles (waiting for each stage's
liveliness), supervises them while recording every message of the run, and stops them all
(``Ctl(stop)``, then SIGTERM, SIGKILL for stragglers).  :mod:`.execute` drives it.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from shoal import keys, wire, zconf
from shoal import scenario as sc
from shoal.launch.analysis.progress import Progress, format_line
from shoal.launch.analysis.state import RunState
from shoal.launch.processes import credentials, injector
from shoal.launch.processes.bus import WORLD_MESSAGES, bus_keys, is_bus_key
from shoal.launch.processes.supervisor import (
    ProcSpec,
    Supervisor,
    SupervisorError,
    child_env,
    describe_exit,
)
from shoal.proc.signals import Interrupt


class Launch:
    """One run: processes, the launcher's zenoh session, the recorder, the state."""

    def __init__(self, args, s: sc.Scenario, out: Path, port: int, run: str,
                 creds: dict[str, str] | None):
        self.args, self.s, self.out, self.port, self.run = args, s, out, port, run
        self.acl = creds is not None
        self.tls = bool(getattr(args, "tls", False))
        self.endpoint = credentials.endpoint(port, self.tls)
        self.state = RunState(run, s.swarm.count)
        self.sup = Supervisor(out / "logs", env=child_env(),
                              secrets=tuple(creds.values()) if creds else ())
        n = s.swarm.count
        self.ready_timeout = args.ready_timeout or (20.0 + 0.5 * n)
        tty = {"auto": None, "always": True, "never": False}[args.progress]
        self.progress = Progress(sys.stdout, tty)
        self.interrupted = Interrupt()
        self.recorder = None
        self.session = None
        self.subs = []
        self.raw_drops = 0
        self.failure: str | None = None
        self.end_reason = ""
        self.t_started_wall: float | None = None
        self.t_stopped_wall: float | None = None
        self.injector = injector.Injector(self)
        #: called with the Launch on every supervise iteration (the fuzzer) ...
        self.hooks: list = []
        #: ... and the run may not end while one of these says True
        self.holds: list = []
        #: sim time the formation was first seen complete after the last fault healed
        self.t_complete: float | None = None
        #: the end-of-record barrier's outcome (:meth:`_drain_world_tail`)
        self.tail: dict | None = None
        #: messages the world published that are recorded, and the count last reported
        self.world_recorded, self._recorded_sent = 0, -1
        #: (wall time, payload) of the world's last ``Waiting`` (docs/sync.md "Hangs")
        self.world_waiting: tuple[float, tuple[int, ...]] = (0.0, ())
        #: the world ends the run itself when the formation is complete (docs/sync.md)
        self.auto_stop = True

    # ------------------------------------------------------------- zenoh plumbing
    def open_session(self, creds) -> None:
        import zenoh

        from shoal.launch.analysis.recorder import Recorder

        ns = SimpleNamespace(mode="client", connect=[self.endpoint], listen=None, config=None,
                             user="launcher" if creds else None,
                             password=creds["launcher"] if creds else None,
                             tls_root_ca=str(credentials.auth_dir(self.out) / "ca.crt")
                             if self.tls else None, connect_timeout_ms=5000)
        self.session = zenoh.open(zconf.build(zenoh.Config, ns))
        self.recorder = Recorder(self.out / "run.mcap", {
            "run": self.run, "scenario": self.s.name, "seed": self.s.seed})
        self.buses = [self.session.declare_subscriber(k, zenoh.handlers.FifoChannel(1 << 18))
                      for k in bus_keys(self.run, self.s.swarm.count)]
        self.catch_all = self.session.declare_subscriber(
            keys.everything(self.run), zenoh.handlers.FifoChannel(1 << 18))
        self.live = self.session.liveliness().declare_subscriber(
            keys.alive(self.run, "**"), zenoh.handlers.FifoChannel(4096), history=True)
        self.token = self.session.liveliness().declare_token(keys.alive(self.run, "recorder"))
        self._put_kind = zenoh.SampleKind.PUT
        # exact key: a ``**`` subscriber alone is hidden from the world's publisher by the
        # router's rules (see bus_keys); barrier traffic, a sign of life, not recorded
        self.waiting = self.session.declare_subscriber(
            keys.waiting(self.run), zenoh.handlers.FifoChannel(64))
        self._block = zenoh.CongestionControl.BLOCK

    def ctl(self, cmd: str) -> None:
        self.session.put(keys.ctl(self.run), wire.encode(wire.Ctl(cmd=cmd)),
                         congestion_control=self._block)

    def drain(self, limit: int = 5000) -> int:
        """Move pending samples into the recorder and the state; returns how many."""
        n = 0
        while n < limit:
            sample = self.live.try_recv()
            if sample is None:
                break
            self.state.liveliness(str(sample.key_expr), sample.kind == self._put_kind)
            n += 1
        sample = None
        while (got := self.waiting.try_recv()) is not None:
            sample = got
        if sample is not None:  # decoded once; a malformed one is no sign of life
            try:
                busy = wire.decode(sample.payload.to_bytes(), wire.Waiting).busy
                self.world_waiting = (time.monotonic(), busy)
            except wire.WireError:
                pass
        wall_ns = time.time_ns()
        for sub in self.buses:
            n += self._drain_one(sub, limit, wall_ns, skip_known=False)
        n += self._drain_one(self.catch_all, limit, wall_ns, skip_known=True)
        return n

    def _drain_one(self, sub, limit: int, wall_ns: int, skip_known: bool) -> int:
        n = 0
        while n < limit:
            sample = sub.try_recv()
            if sample is None:
                break
            n += 1
            key = str(sample.key_expr)
            if skip_known and (is_bus_key(self.run, self.s.swarm.count, key)
                               or keys.parse_sync(key) is not None
                               or key in (keys.recorded(self.run), keys.waiting(self.run))):
                continue  # already delivered by its specific subscriber, or barrier traffic
            msg = self.recorder.record_sample(key, sample.payload.to_bytes(), wall_ns)
            if msg is not None:
                self.state.feed(key, msg)
                if type(msg) in WORLD_MESSAGES:
                    self.world_recorded += 1
        return n

    def report_recorded(self) -> None:
        """Tell the world how far the record is (its flow control: docs/sync.md)."""
        if self.session is not None and self.world_recorded != self._recorded_sent:
            self._recorded_sent = self.world_recorded
            self.session.put(keys.recorded(self.run),
                             wire.encode(wire.Recorded(world_msgs=self.world_recorded)))

    # ------------------------------------------------------------- stages
    def wait_until(self, what: str, cond, timeout: float, watch: list) -> None:
        """Drain until ``cond()``; fail naming ``what`` on timeout or a watched death."""
        deadline = time.monotonic() + timeout
        while not cond():
            self.drain()
            for child in watch:
                if child.poll() is not None:
                    raise SupervisorError(f"{child.name} exited while waiting for {what} "
                                          f"({describe_exit(child.exit_code)})"
                                          + (f": {child.tail()}" if child.tail() else ""))
            if self.interrupted():
                raise SupervisorError("interrupted")
            if time.monotonic() > deadline:
                raise SupervisorError(f"timed out after {timeout:g} s waiting for {what}")
            time.sleep(0.01)

    def start_processes(self, specs: list[ProcSpec], creds) -> None:
        router = self.sup.start(specs[0])
        self.sup.wait_for_line(router, "router ready", self.ready_timeout, self.interrupted)
        self.open_session(creds)
        world = self.sup.start(specs[1])
        self.wait_until("the world's liveliness token (alive/world)",
                        lambda: "world" in self.state.alive, self.ready_timeout, [router, world])
        agents = []
        for spec in specs[2:]:
            agents.append(self.sup.start(spec))
            self.drain()
            if self.interrupted():
                raise SupervisorError("interrupted")
            time.sleep(self.args.stagger)
        self.sup.pids_file(self.out / "pids.json")
        want = {f"agent/{i}" for i in range(1, self.s.swarm.count + 1)}
        try:
            self.wait_until("the vehicles' liveliness tokens", lambda: want <= self.state.alive,
                            self.ready_timeout, [router, world, *agents])
        except SupervisorError as e:
            missing = sorted(int(w.split("/")[1]) for w in want - self.state.alive)
            if missing and "timed out" in str(e):
                raise SupervisorError(
                    f"vehicle process(es) {', '.join(map(str, missing))} did not come up "
                    f"within {self.ready_timeout:g} s "
                    + "; ".join(f"agent-{i}: {self.sup.get(f'agent-{i}').tail(2)}"
                                for i in missing[:3] if self.sup.get(f"agent-{i}").tail(2))
                ) from None
            raise

    def supervise(self) -> None:
        """The main loop: record, draw progress, check ends and deaths."""
        self.ctl("start")
        self.t_started_wall = last_progress_wall = time.monotonic()
        last_start_sent, last_t = self.t_started_wall, -1.0
        reported_dead: set[int] = set()
        while True:
            n = self.drain()
            now = time.monotonic()
            if self.state.t > last_t:
                last_t, last_progress_wall = self.state.t, now
            elif self.state.steps == 0 and now - last_start_sent > 1.0:
                self.ctl("start")  # the world may have missed it; start is idempotent
                last_start_sent = now
            self.injector.tick(self.state.t)
            for hook in self.hooks:
                hook(self)
            self.report_recorded()
            if self._run_over() or self._children_failed(reported_dead):
                return
            if self.world_waiting[0] > last_progress_wall:  # waits for busy vehicles
                last_progress_wall = self.world_waiting[0]
            if now - last_progress_wall > self.args.stall_timeout:
                self.failure = (f"the world clock did not advance for "
                                f"{self.args.stall_timeout:g} s (stuck at t={self.state.t:.1f})")
                self.end_reason = "failure"
                return
            if self.progress.due(now):
                self.progress.draw(now, self.progress_line(now))
            if n == 0:
                time.sleep(0.005)

    def _run_over(self) -> bool:
        """The run ends here: formation complete (launcher-decided), max_sim_s, a vehicle's
        plugin failure, a signal."""
        if not self.auto_stop and self.state.complete() \
                and self.injector.settled(self.state) \
                and not any(hold(self) for hold in self.holds):
            self.t_complete = self.state.t
            self.end_reason = "formation complete"
            return True
        if self.state.t >= self.s.run.max_sim_s:
            self.end_reason = f"max_sim_s ({self.s.run.max_sim_s:g} s) reached"
            return True
        failed = self.state.plugin_failure()  # a vehicle's plugin broke (shoal.plugins)
        if failed:
            self.failure, self.end_reason = failed, "failure"
            return True
        if self.interrupted():
            self.end_reason = f"interrupted ({self.interrupted.signal})"
            return True
        return False

    def _children_failed(self, reported_dead: set[int]) -> bool:
        """The router or world exited (the world's own clean stop ends the run too), or
        every vehicle process did; a vehicle's death is reported once as a warning."""
        for child in (self.sup.get("router"), self.sup.get("world")):
            if child.poll() is not None:
                self._core_exited(child)
                return True
        for child in self.sup.children:
            if child.name.startswith("agent-") and child.poll() is not None \
                    and child.pid not in reported_dead:
                reported_dead.add(child.pid)
                if not child.expected:
                    self.progress.message(f"warning: {child.name} exited "
                                          f"({describe_exit(child.exit_code)}) at "
                                          f"t={self.state.t:.1f} s")
        agents = [c for c in self.sup.current() if c.name.startswith("agent-")]
        if agents and all(c.poll() is not None for c in agents) \
                and not self.injector.restart_pending():
            self.failure = (f"every vehicle process exited (t={self.state.t:.1f} s): "
                            f"{agents[0].name}: {agents[0].tail(2)}")
            self.end_reason = "failure"
            return True
        return False

    def _core_exited(self, child) -> None:
        """The router or the world exited: the world's clean stop at max_sim_s or on a
        complete formation ends the run; anything else is its failure."""
        if child.name == "world" and child.exit_code == 0:
            why = self.world_stop_reason()
            if why == "max_sim_s":  # it stops itself there; the last Clock may be in flight
                self.end_reason = "world reached max_sim_s"
                return
            if why == "complete":  # it decided by the Statuses in effect
                self.t_complete = (self.world_report() or {}).get("sim_s")
                self.end_reason = "formation complete"
                return
        self.failure = (f"{child.name} died unexpectedly "
                        f"({describe_exit(child.exit_code)}) at t={self.state.t:.1f} s"
                        + (f": {child.tail()}" if child.tail() else ""))
        self.end_reason = "failure"

    def world_report(self) -> dict | None:
        """DIR/world.json as the world wrote it on exit (None while it has written none)."""
        try:
            rep = json.loads((self.out / "world.json").read_text())
        except (OSError, ValueError):
            return None
        return rep if isinstance(rep, dict) else None

    def world_stop_reason(self) -> str:
        """The world's own stop reason from DIR/world.json ("" if it wrote none)."""
        return str((self.world_report() or {}).get("stop_reason", ""))

    def progress_line(self, wall: float) -> str:
        from shoal.launch.analysis.summary import live_errors

        try:
            err = live_errors(self.s, self.state)
        except Exception:  # a half-formed plan mid-run must never stop the run
            err = None
        return format_line(self.state.t, self.progress.rtf(wall, self.state.t),
                           dict(self.state.phase_counts()), err, self.s.swarm.count,
                           limit=self._busy_limit(wall) or self.state.clock_limit)

    def _busy_limit(self, wall: float) -> str:
        """"busy: vehicle 3, 9" while the world's clock stands for busy vehicles."""
        at, busy = self.world_waiting
        if wall - at > 2.0 or not busy:
            return ""
        return "busy: vehicle " + ", ".join(map(str, busy[:6])) + (" ..." if len(busy) > 6 else "")

    def stop_all(self) -> None:
        """Ctl(stop), then SIGTERM agents, world, router; drain what they send on the way."""
        self.t_stopped_wall = time.monotonic()
        if self.session is not None:
            try:
                self.ctl("stop")
            except Exception as e:  # the router may be gone already
                self.progress.message(f"warning: could not send stop: {e}")
        self.injector.resume_all()
        agents = [c for c in self.sup.children if c.name.startswith("agent-")]
        self.sup.stop(agents, timeout=10.0)
        self._drain_for(0.3)
        self.sup.stop([c for c in self.sup.children if c.name == "world"], timeout=15.0)
        self._drain_for(0.3)
        self._drain_world_tail()
        self.close_session()
        self.sup.shutdown(timeout=5.0)

    def _drain_for(self, seconds: float, backlog_s: float = 20.0) -> None:
        """Drain for ``seconds``, and on while samples keep coming (at most ``backlog_s``):
        a launcher that fell behind a loaded machine must not lose the end of the record
        (seen: the world reached max_sim_s 70 sim s ahead of the recorder)."""
        if self.session is None:
            return
        now = time.monotonic()
        end, hard = now + seconds, now + max(seconds, backlog_s)
        while (now := time.monotonic()) < hard:
            if self.drain() == 0:
                if now >= end:
                    return
                time.sleep(0.01)
            else:
                end = max(end, now + 0.05)

    def _drain_world_tail(self, timeout: float = 10.0) -> None:
        """Drain until every Rx the world says it published is recorded (at most
        ``timeout`` s): the world's report (world.json, written as it exits) counts them
        (``packets_delivered + duplicates``), so the record's end does not depend on how
        fast a loaded router forwards the world's last samples.  Sets :attr:`tail`; a
        record that still misses some is the run's failure (exit 1)."""
        if self.session is None or self.recorder is None:
            return
        from shoal.launch.analysis.recorder import rx_published, tail

        report, t0 = self.world_report(), time.monotonic()
        want, kinds = rx_published(report), self.state.by_kind  # fed every recorded message
        while kinds["Rx"] < want and time.monotonic() - t0 < timeout:
            if self.drain() == 0:
                time.sleep(0.01)
        self.tail = tail(report, kinds["Rx"], time.monotonic() - t0)
        got = self.tail["rx_recorded"]
        if got < want:  # the world waits for the recorder (docs/sync.md): not in a healthy run
            self.failure = self.failure or (
                f"the record misses {want - got} of the {want} Rx the world published "
                f"(waited {timeout:g} s)")

    def close_session(self) -> None:
        if self.session is not None:
            closers = [self.token.undeclare, self.catch_all.undeclare, self.live.undeclare,
                       self.waiting.undeclare]
            closers += [b.undeclare for b in self.buses] + [self.session.close]
            for closer in closers:
                try:
                    closer()
                except Exception:
                    pass
            self.session = None
        if self.recorder is not None:
            self.recorder.close()
