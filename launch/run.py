"""``shoal run SCENARIO``: launch a real swarm, record it, measure it, stop everything.

Sequence (docs/run.md): validate the scenario (exit 2 on a bad key or an Assumption-1
violation) -> write ``DIR/scenario.json`` and the router's credentials -> router (wait for
``router ready``) -> the launcher's own session (recorder + control, user ``launcher``) ->
world (wait for liveliness ``alive/world``) -> one process per vehicle, staggered (wait for
every ``alive/agent/<id>``, naming who did not come up) -> ``Ctl(start)`` -> record until
the formation is complete or ``run.max_sim_s`` -> ``Ctl(stop)``, SIGTERM agents, world,
router (SIGKILL stragglers) -> ``run.mcap``, ``summary.json``, ``trajectories.png`` and the
Table-1 table.

Exit codes: 0 formation complete and every process exited 0; 1 a failure (startup timeout,
a required process died, a process exited non-zero); 2 bad input; 3 the formation was not
complete by ``run.max_sim_s``; 130 interrupted (Ctrl-C / SIGTERM).  No child outlives the
launcher: each leads its own process group and every exit path goes through the
supervisor's shutdown.
"""

from __future__ import annotations

import argparse
import json
import re
import socket
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from shoal import keys, wire, zconf
from shoal import scenario as sc

from . import credentials, faults, scenarios
from .progress import Progress, format_line
from .signals import Interrupt
from .state import RunState
from .supervisor import ProcSpec, Supervisor, SupervisorError, child_env, describe_exit

EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_NOT_CONVERGED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
SECRET = "<secret>"
#: message types only the world publishes (the recorder reports how many it has)
WORLD_MESSAGES = (wire.Sense, wire.Rx, wire.Clock, wire.Truth, wire.Event)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO",
                   help="a scenario file (.toml / .json) or a shipped name, e.g. paper-blender-6")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="run directory (default runs/<name>-<seed>)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scenario key (repeatable), e.g. --set pattern.d_e=3.0")
    p.add_argument("--seed", type=int, default=None, help="override the scenario seed")
    p.add_argument("--rtf", type=rtf_arg, default=None, metavar="X|max",
                   help="cap on the real-time factor (run.rtf); 'max': as fast as the slowest "
                        "vehicle allows (docs/sync.md)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the launch plan (every process and its command line) and exit")
    p.add_argument("--video", action="store_true", help="also write replay.mp4")
    p.add_argument("--camera-video", type=int, action="append", default=[], metavar="ID",
                   help="also write vehicle ID's camera frames as DIR/camera-ID.mp4 (the world "
                        "renders them; repeatable; docs/camera.md)")
    p.add_argument("--port", type=int, default=None,
                   help="router TCP port on 127.0.0.1 (default: a free port)")
    p.add_argument("--no-acl", action="store_true",
                   help="run the router without authentication and access control")
    p.add_argument("--tls", action="store_true",
                   help="encrypted links: a per-run CA, the router on tls/, every client "
                        "checks its certificate (docs/multihost.md)")
    p.add_argument("--keep-auth", action="store_true",
                   help="keep DIR/auth (passwords, TLS key) after the run (default: removed)")
    p.add_argument("--ready-timeout", type=float, default=None, metavar="S",
                   help="seconds to wait for each stage to come up (default 20 + 0.5 s/vehicle)")
    p.add_argument("--stagger", type=float, default=0.05, metavar="S",
                   help="wall seconds between two vehicle process starts (default 0.05)")
    p.add_argument("--stall-timeout", type=float, default=30.0, metavar="S",
                   help="fail if the world clock does not advance for this long (default 30)")
    p.add_argument("--progress", choices=["auto", "always", "never"], default="auto",
                   help="redraw a progress line (default: only on a terminal)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:ARGS@TIME",
                   help="inject a fault (repeatable), e.g. kill:3@60, pause:2:30@40, "
                        "partition:1,2|3,4:60@50, loss:0.6:30@40 (docs/reliability.md)")
    p.add_argument("--liveness-budget", type=float, default=None, metavar="S",
                   help="sim seconds the formation may take to complete after the last "
                        "fault healed (summary.json liveness; default docs/reliability.md)")
    p.add_argument("--inproc", action="store_true",
                   help="run world and vehicles in this one process with a virtual clock "
                        "(deterministic, no zenoh, as fast as it can; docs/scaling.md)")
    p.add_argument("--no-record", action="store_true",
                   help="with --inproc: do not write run.mcap (large swarms)")
    from .view import live

    live.add_arguments(p)


def rtf_arg(text: str) -> float | str:
    """``--rtf``: a positive finite number or "max" (argparse exits 2 naming the flag)."""
    if text.strip().lower() == "max":
        return "max"
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or 'max'") from None
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0 (or 'max')")
    return x


# ------------------------------------------------------------------------ the plan
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_name(s: sc.Scenario) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", f"{s.name}-{s.seed}")


def _shoal(*argv: str) -> tuple[str, ...]:
    return (sys.executable, "-m", "shoal.launch.cli", *argv)


def plan(s: sc.Scenario, out: Path, port: int, run: str,
         creds: dict[str, str] | None, camera_video=(), tls: bool = False,
         auto_stop: bool = True) -> list[ProcSpec]:
    """Every process of the run with its command line (``creds`` None: no access control;
    ``camera_video``: vehicle ids whose camera video the world writes; ``auto_stop``
    False: the world does not end the run when the formation is complete).  Credentials
    go by file (:mod:`.credentials`): no command line holds a password."""
    endpoint = credentials.endpoint(port, tls)
    scen = str(out / "scenario.json")
    auth = credentials.router_args(out, creds is not None, tls)

    def _auth(user: str, creds) -> tuple[str, ...]:
        return credentials.client_args(out, user, creds is not None, tls)
    specs = [ProcSpec("router", _shoal("router", "--listen", endpoint, "--run", run,
                                       "--count", str(s.swarm.count), *auth)),
             ProcSpec("world", _shoal("world", "--scenario", scen, "--run", run,
                                      "--connect", endpoint, *_auth("world", creds),
                                      "--out", str(out),
                                      *(() if auto_stop else ("--no-auto-stop",)),
                                      *(a for v in camera_video
                                        for a in ("--camera-video", str(v)))))]
    for i in range(1, s.swarm.count + 1):
        specs.append(ProcSpec(f"agent-{i}", _shoal(
            "agent", "--id", str(i), "--scenario", scen, "--run", run, "--connect", endpoint,
            *_auth(f"vehicle{i}", creds)), required=False))
    return specs


def camera_videos(args) -> list[int]:
    """The distinct ``--camera-video`` ids (an args namespace without the option: none)."""
    return list(dict.fromkeys(getattr(args, "camera_video", None) or []))


def redact(argv) -> list[str]:
    out = list(argv)
    for i, a in enumerate(out):
        if a.startswith("--password="):
            out[i] = f"--password={SECRET}"
        elif a == "--password" and i + 1 < len(out):
            out[i + 1] = SECRET
    return out


def format_plan(s: sc.Scenario, specs: list[ProcSpec], out: Path, run: str, port: int,
                acl: bool, tls: bool = False) -> str:
    rtf = s.run.rtf if s.run.rtf == "max" else format(s.run.rtf, "g")
    lines = [f"scenario {s.name} (seed {s.seed}, {s.swarm.count} vehicles, rtf {rtf}, "
             f"max_sim_s {s.run.max_sim_s:g}), run '{run}', out {out}, "
             f"router {credentials.endpoint(port, tls)}, access control {'on' if acl else 'off'}"]
    for spec in specs:
        lines.append(f"{spec.name}: {' '.join(redact(spec.argv))}")
    lines.append(f"recorder (in the launcher, user launcher): subscribe {keys.everything(run)} "
                 f"-> {out / 'run.mcap'}")
    for f in sorted(s.faults, key=lambda f: f.at_s):
        who = "launcher" if f.kind in faults.PROCESS_KINDS else "world"
        lines.append(f"fault ({who}): {faults.describe(f)}")
    return "\n".join(lines)


# ------------------------------------------------------------------------ the bus
def bus_keys(run: str, count: int) -> list[str]:
    """The recorder's subscriptions: the exact keys each publisher's ACL rules name.

    A publisher learns that someone listens only from subscriber declarations its ACL
    lets through; a router rule naming ``agent/i/status`` hides a ``shoal/RUN/**``
    subscriber from vehicle i, whose declared publisher then sends nothing after its
    first sample.  Subscribing to the exact keys (and the world's own wildcards) keeps
    the recorder visible to every publisher; a catch-all ``**`` subscriber records
    anything else (samples on these keys are skipped there, so none is recorded twice).
    """
    out = [f"{keys.prefix(run)}/world/**", keys.agent_wildcard(run, "sense"),
           keys.agent_wildcard(run, "rx"), keys.ctl(run)]
    for i in range(1, count + 1):
        out += [keys.agent(run, i, k) for k in keys.AGENT_KINDS_OUT]
    return out


def is_bus_key(run: str, count: int, key: str) -> bool:
    """True if ``key`` is delivered by one of :func:`bus_keys`' subscriptions."""
    p = keys.prefix(run)
    if key == keys.ctl(run) or key.startswith(f"{p}/world/"):
        return True
    parsed = keys.parse_agent(key)
    return parsed is not None and key.startswith(p + "/") and (
        parsed[1] in keys.AGENT_KINDS_IN or int(parsed[0]) <= count)


# ------------------------------------------------------------------------ the run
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
        self.injector = faults.Injector(self)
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
        #: the world ends the run itself when the formation is complete (docs/sync.md)
        self.auto_stop = True

    # ------------------------------------------------------------- zenoh plumbing
    def open_session(self, creds) -> None:
        import zenoh

        from .recorder import Recorder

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
                               or key == keys.recorded(self.run)):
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
        router, world = self.sup.get("router"), self.sup.get("world")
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
            if not self.auto_stop and self.state.complete() \
                    and self.injector.settled(self.state) \
                    and not any(hold(self) for hold in self.holds):
                self.t_complete = self.state.t
                self.end_reason = "formation complete"
                return
            if self.state.t >= self.s.run.max_sim_s:
                self.end_reason = f"max_sim_s ({self.s.run.max_sim_s:g} s) reached"
                return
            failed = self.state.plugin_failure()
            if failed:
                self.failure, self.end_reason = failed, "failure"
                return
            if self.interrupted():
                self.end_reason = f"interrupted ({self.interrupted.signal})"
                return
            for child in (router, world):
                if child.poll() is not None:
                    if child is world and child.exit_code == 0:
                        why = self.world_stop_reason()
                        if why == "max_sim_s":  # it stops itself there; the last Clock
                            self.end_reason = "world reached max_sim_s"  # may be in flight
                            return
                        if why == "complete":  # it decided by the Statuses in effect
                            self.t_complete = (self.world_report() or {}).get("sim_s")
                            self.end_reason = "formation complete"
                            return
                    self.failure = (f"{child.name} died unexpectedly "
                                    f"({describe_exit(child.exit_code)}) at t={self.state.t:.1f} s"
                                    + (f": {child.tail()}" if child.tail() else ""))
                    self.end_reason = "failure"
                    return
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
                return
            if now - last_progress_wall > self.args.stall_timeout:
                self.failure = (f"the world clock did not advance for "
                                f"{self.args.stall_timeout:g} s (stuck at t={self.state.t:.1f})")
                self.end_reason = "failure"
                return
            if self.progress.due(now):
                self.progress.draw(now, self.progress_line(now))
            if n == 0:
                time.sleep(0.005)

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
        from .summary import live_errors

        try:
            err = live_errors(self.s, self.state)
        except Exception:  # a half-formed plan mid-run must never stop the run
            err = None
        return format_line(self.state.t, self.progress.rtf(wall, self.state.t),
                           dict(self.state.phase_counts()), err, self.s.swarm.count,
                           limit=self.state.clock_limit)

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
        from .recorder import rx_published, tail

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
            closers = [self.token.undeclare, self.catch_all.undeclare, self.live.undeclare]
            closers += [b.undeclare for b in self.buses] + [self.session.close]
            for closer in closers:
                try:
                    closer()
                except Exception:
                    pass
            self.session = None
        if self.recorder is not None:
            self.recorder.close()


def cpu_seconds() -> dict:
    """CPU seconds used by the launcher (recorder included) and by its waited-for children:
    with two cores, their sum over the wall time says how loaded the machine was."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return {"launcher": me.ru_utime + me.ru_stime, "children": kids.ru_utime + kids.ru_stime}


def _check_exits(records: list[dict]) -> list[str]:
    """Non-zero exits, except the deaths a fault caused on purpose (``expected``)."""
    return [f"{r['name']} (pid {r['pid']}): {describe_exit(r['exit_code'])}"
            for r in records if r["exit_code"] != 0 and not r.get("expected")]


def finish(launch: Launch, wall0: float, converged: bool) -> dict | None:
    """Write summary.json, trajectories.png (and replay.mp4); print the table."""
    from . import report
    from . import summary as sm

    world_json = launch.out / "world.json"
    world_report = None
    if world_json.exists():
        try:
            world_report = json.loads(world_json.read_text())
        except (OSError, json.JSONDecodeError) as e:
            launch.progress.message(f"warning: cannot read {world_json}: {e}")
    t0 = launch.t_started_wall or time.monotonic()
    run_wall = (launch.t_stopped_wall or time.monotonic()) - t0
    summary = sm.assemble(launch.s, launch.state, world_report=world_report,
                          processes=launch.sup.records(), wall_s=time.monotonic() - wall0,
                          run_wall_s=run_wall, converged=converged,
                          end_reason=launch.end_reason, run=launch.run,
                          failure=launch.failure, cpu_s=cpu_seconds(),
                          recorder={"messages": launch.recorder.count,
                                    "raw": launch.recorder.raw_count, "tail": launch.tail}
                          if launch.recorder else None)
    from . import safety

    summary.update(safety.evaluate(launch.s, launch.out / "run.mcap", world_report,
                                   t_complete=launch.t_complete,
                                   budget_s=getattr(launch.args, "liveness_budget", None),
                                   t_heal=launch.injector.heal_time()))
    sm.write(launch.out / "summary.json", summary)
    report.render_trajectories(summary, launch.state, launch.out / "trajectories.png")
    if launch.args.video:
        from . import video

        try:
            video.write(launch.out / "replay.mp4", summary, launch.state)
        except ValueError as e:
            launch.progress.message(f"warning: no video: {e}")
    print(report.table(summary))
    return summary


def execute(args, s: sc.Scenario, out: Path, hooks=(), holds=(), on_launch=None) -> int:

    wall0 = time.monotonic()
    port = args.port or free_port()
    run = run_name(s)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("world.json", "summary.json", "pids.json", "replay.mp4"):
        (out / stale).unlink(missing_ok=True)  # a reused DIR must not mix two runs
    for stale in out.glob("camera-*.mp4"):
        stale.unlink(missing_ok=True)
    scenarios.write_resolved(out, s)
    tls = bool(getattr(args, "tls", False))
    creds = None if args.no_acl else credentials.prepare(out, run, s.swarm.count, tls)
    auto_stop = not hooks and not holds
    specs = plan(s, out, port, run, creds, camera_videos(args), tls=tls, auto_stop=auto_stop)
    launch = Launch(args, s, out, port, run, creds)
    launch.hooks, launch.holds, launch.auto_stop = list(hooks), list(holds), auto_stop
    if on_launch is not None:
        on_launch(launch)
    code = EXIT_OK
    with launch.interrupted:
        try:
            launch.start_processes(specs, creds)
            launch.progress.message(
                f"{s.name}: router, world and {s.swarm.count} vehicle processes up "
                f"({time.monotonic() - wall0:.1f} s); recording to {out / 'run.mcap'}")
            launch.supervise()
        except SupervisorError as e:
            launch.failure = str(e)
            launch.end_reason = "interrupted" if launch.interrupted() else "failure"
        except Exception as e:  # anything else: still shut everything down, then report
            launch.failure = f"{type(e).__name__}: {e}"
            launch.end_reason = "failure"
        finally:
            launch.progress.close()
            launch.stop_all()
            credentials.remove(out, getattr(args, "keep_auth", False))
    converged = launch.end_reason == "formation complete"  # decided while everyone was live
    summary = None
    try:
        summary = finish(launch, wall0, converged)
    except Exception as e:
        print(f"error: could not write the run's outputs: {type(e).__name__}: {e}",
              file=sys.stderr)
        code = EXIT_FAIL
    bad = _check_exits(launch.sup.records())
    if launch.interrupted():
        print(f"interrupted ({launch.interrupted.signal}); every process stopped",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    if launch.failure:
        print(f"error: {launch.failure}", file=sys.stderr)
        code = EXIT_FAIL
    if bad:
        print("error: processes that did not exit cleanly: " + "; ".join(bad), file=sys.stderr)
        code = EXIT_FAIL
    if code == EXIT_OK and not converged:
        print(f"formation not complete: {launch.end_reason}", file=sys.stderr)
        code = EXIT_NOT_CONVERGED
    if summary is not None:
        print(f"outputs in {out}: summary.json, run.mcap, trajectories.png"
              + (", replay.mp4" if args.video else "")
              + "".join(f", camera-{v}.mp4" for v in camera_videos(args)))
    return code


def main(args) -> int:
    from shoal.spawn import SpawnError

    try:
        s, _source = scenarios.load(args.scenario, args.set, args.seed, args.rtf)
        s = faults.with_cli_faults(s, getattr(args, "fault", None) or [])
        scenarios.check_spawn(s)
    except (sc.ScenarioError, SpawnError, faults.FaultSpecError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INPUT
    bad_ids = [v for v in camera_videos(args) if not 1 <= v <= s.swarm.count]
    if bad_ids:
        print(f"error: --camera-video {bad_ids[0]}: no such vehicle (ids 1..{s.swarm.count})",
              file=sys.stderr)
        return EXIT_INPUT
    if camera_videos(args) and args.inproc:
        print("error: --camera-video is written by the world process; the in-process runner "
              "(--inproc) does not support it yet", file=sys.stderr)
        return EXIT_INPUT
    out = Path(args.out) if args.out else Path("runs") / run_name(s)
    if args.inproc:
        if args.dry_run:
            print(f"scenario {s.name} (seed {s.seed}, {s.swarm.count} vehicles, max_sim_s "
                  f"{s.run.max_sim_s:g}), run '{run_name(s)}', out {out}: in-process, world "
                  f"and {s.swarm.count} vehicles in this process, virtual clock, no zenoh")
            return EXIT_OK
        from . import inproc

        with _view(args, s) as view:
            return view.code if view.code is not None else inproc.execute(
                args, s, out, run_name(s), on_run=view.attach_inproc)
    tls = bool(getattr(args, "tls", False))
    if tls and args.no_acl:
        print("error: --tls needs access control (the router's key lives in DIR/auth): "
              "drop --no-acl", file=sys.stderr)
        return EXIT_INPUT
    if args.dry_run:
        port = args.port or free_port()
        creds = None if args.no_acl else {}
        print(format_plan(s, plan(s, out, port, run_name(s), creds, camera_videos(args), tls=tls),
                          out, run_name(s), port,
                          acl=not args.no_acl, tls=tls))
        return EXIT_OK
    with _view(args, s) as view:
        return view.code if view.code is not None else execute(
            args, s, out, on_launch=view.attach_launch)


def _view(args, s: sc.Scenario):
    """The live view ``--view`` asks for (launch/view/live.py); ``.code`` 2 on a bad flag."""
    from .view import live

    return live.Session(args, s, run_name(s))
