"""Process supervision for ``shoal run``: spawn, readiness, death detection, shutdown.

Every child is started with ``subprocess.Popen(start_new_session=True)``: it leads its own
process group (and session), so a terminal Ctrl-C reaches only the launcher, which then
shuts the children down in order, and signals go to the whole group (``os.killpg``), so a
child's own children cannot survive it.  Shutdown is SIGTERM, a bounded wait, then SIGKILL
for stragglers; every exit code is kept (a negative code is the signal that ended it).
stdout and stderr of each child go to ``DIR/logs/<name>.out`` / ``.err`` (files, not
pipes: a chatty child can never block on a full pipe).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

#: how long a stuck child gets to write its stacks before SIGKILL
STACK_DUMP_S = 0.5


class SupervisorError(RuntimeError):
    """Startup or readiness failed; the message says who and why."""


@dataclass(frozen=True)
class ProcSpec:
    """A process to start: ``name`` (router, world, agent-3), its full command line."""

    name: str
    argv: tuple[str, ...]
    required: bool = True


@dataclass
class Child:
    spec: ProcSpec
    popen: subprocess.Popen
    out_path: Path
    err_path: Path
    started_wall: float
    exit_code: int | None = None
    ended_wall: float | None = None
    signalled: list[str] = field(default_factory=list)
    secrets: tuple[str, ...] = ()
    #: 0 for the first process of this name, 1.. for restarts (fault injection)
    incarnation: int = 0
    #: why this child's death is expected (a fault killed it), None if it is not
    expected: str | None = None
    paused: bool = False

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        if self.exit_code is None:
            code = self.popen.poll()
            if code is not None:
                self.exit_code, self.ended_wall = code, time.monotonic()
        return self.exit_code

    def tail(self, n: int = 5) -> str:
        """The last ``n`` lines of the child's stderr (for error messages)."""
        try:
            lines = self.err_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        text = " | ".join(lines[-n:])
        for secret in self.secrets:  # a child may echo its command line (passwords)
            text = text.replace(secret, "<secret>")
        return text

    def record(self) -> dict:
        code = self.poll()
        out = {"name": self.name, "pid": self.pid, "exit_code": code,
               "signals_sent": list(self.signalled)}
        if code is not None and code < 0:
            out["killed_by"] = signal.Signals(-code).name
        if self.incarnation:
            out["incarnation"] = self.incarnation
        if self.expected:
            out["expected"] = self.expected
        return out


def describe_exit(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return f"exit code {code}"


#: numeric libraries' thread pools, one thread each in every child: a run is already one
#: process per vehicle, and N processes each spinning a multi-threaded OpenBLAS on a few
#: cores starve one another (a 55-vehicle run on 2 cores stalled in the frame's lstsq)
THREAD_POOLS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def child_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default ``os.environ``) with every :data:`THREAD_POOLS` variable the user
    did not set put to 1."""
    env = dict(os.environ if base is None else base)
    for k in THREAD_POOLS:
        env.setdefault(k, "1")
    return env


class Supervisor:
    """Owns every child process of a run; :meth:`shutdown` leaves none behind."""

    def __init__(self, log_dir: Path, env: dict[str, str] | None = None,
                 secrets: tuple[str, ...] = ()):
        self.log_dir = Path(log_dir)
        self.env = env
        self.secrets = tuple(x for x in secrets if x)
        self.children: list[Child] = []

    def start(self, spec: ProcSpec, incarnation: int = 0) -> Child:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        stem = spec.name if not incarnation else f"{spec.name}.{incarnation}"
        out_path = self.log_dir / f"{stem}.out"
        err_path = self.log_dir / f"{stem}.err"
        with open(out_path, "wb") as out, open(err_path, "wb") as err:
            popen = subprocess.Popen(
                list(spec.argv), stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                start_new_session=True, env=self.env, close_fds=True)
        child = Child(spec, popen, out_path, err_path, time.monotonic(), secrets=self.secrets,
                      incarnation=incarnation)
        self.children.append(child)
        return child

    def get(self, name: str) -> Child | None:
        """The latest process of that name (a restarted one replaces the dead one)."""
        return next((c for c in reversed(self.children) if c.name == name), None)

    def current(self) -> list[Child]:
        """The latest process of every name, in start order of the names."""
        latest = {c.name: c for c in self.children}
        return [c for c in self.children if latest[c.name] is c]

    # ------------------------------------------------------------------ fault injection
    def kill(self, child: Child, expected: str, wait: float = 0.0) -> None:
        """SIGKILL the child's process group now; its death is ``expected``.  Reaped by a
        later ``poll()`` unless ``wait`` > 0 (a process in uninterruptible sleep on a loaded
        machine can take seconds to die: the supervise loop must not block on it)."""
        child.expected = expected
        self._signal_group(child, signal.SIGKILL)
        if wait > 0:
            try:
                child.popen.wait(wait)
            except subprocess.TimeoutExpired:
                pass
        child.poll()
        child.paused = False

    def restart(self, name: str) -> Child:
        """Start the same command line again (same credentials) as a new incarnation (the
        old one should be dead or dying: the caller killed it)."""
        old = self.get(name)
        if old is None:
            raise SupervisorError(f"no process named {name} to restart")
        return self.start(old.spec, incarnation=old.incarnation + 1)

    def pause(self, child: Child) -> None:
        """SIGSTOP the child's group (a frozen process: its sockets stay open)."""
        self._signal_group(child, signal.SIGSTOP)
        child.paused = True

    def resume(self, child: Child) -> None:
        self._signal_group(child, signal.SIGCONT)
        child.paused = False

    def poll_exited(self) -> list[Child]:
        """Children that have exited (each reported once per call while exited)."""
        return [c for c in self.children if c.poll() is not None]

    def wait_for_line(self, child: Child, prefix: str, timeout: float,
                      interrupted: Callable[[], bool] = lambda: False) -> str:
        """Wait until ``child`` printed a stdout line starting with ``prefix``; return it."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                text = child.out_path.read_text(errors="replace")
            except OSError:
                text = ""
            for line in text.splitlines():
                if line.startswith(prefix):
                    return line
            if child.poll() is not None:
                raise SupervisorError(
                    f"{child.name} exited before it was ready ({describe_exit(child.exit_code)})"
                    + (f": {child.tail()}" if child.tail() else ""))
            if interrupted():
                raise SupervisorError("interrupted")
            if time.monotonic() > deadline:
                raise SupervisorError(f"{child.name} did not print '{prefix}' within {timeout:g} s")
            time.sleep(0.02)

    # ------------------------------------------------------------------ shutdown
    @staticmethod
    def _signal_group(child: Child, sig: signal.Signals) -> None:
        try:
            os.killpg(child.pid, sig)
            child.signalled.append(sig.name)
        except ProcessLookupError:
            pass
        except PermissionError:  # pid reused by someone else's process: not ours to touch
            pass

    def stop(self, children: Iterable[Child], timeout: float = 5.0) -> None:
        """SIGTERM each running child's group, wait up to ``timeout``, SIGKILL the rest."""
        group = [c for c in children]
        for c in group:
            if c.poll() is None:
                self._signal_group(c, signal.SIGTERM)
                if c.paused:  # a stopped process handles SIGTERM only once continued
                    self.resume(c)
        deadline = time.monotonic() + timeout
        for c in group:
            try:
                c.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
            c.poll()
        stuck = [c for c in group if c.poll() is None]
        for c in stuck:  # ask for every thread's stack first (cli.main registers SIGUSR1)
            self._dump_stacks(c)
        if stuck:
            time.sleep(STACK_DUMP_S)
        for c in group:
            if c.poll() is None:
                self._signal_group(c, signal.SIGKILL)
                c.popen.wait()
                c.poll()
            self._reap_group(c)

    def _dump_stacks(self, child: Child) -> None:
        """SIGUSR1 to the child itself (not its group): a ``shoal`` subcommand writes all its
        threads' Python stacks to its stderr log, so a hang at shutdown can be diagnosed."""
        if "shoal.launch.cli" not in child.spec.argv:
            return  # not a shoal subcommand: SIGUSR1 would terminate it
        try:
            os.kill(child.pid, signal.SIGUSR1)
            child.signalled.append("SIGUSR1")
        except (ProcessLookupError, PermissionError):
            pass

    def _reap_group(self, child: Child) -> None:
        """Kill anything left in the child's process group (its own children)."""
        try:
            os.killpg(child.pid, 0)
        except (ProcessLookupError, PermissionError):
            return
        self._signal_group(child, signal.SIGKILL)

    def shutdown(self, order: list[list[str]] | None = None, timeout: float = 5.0) -> None:
        """Stop everything: the named groups in ``order`` first (prefix match), then the rest."""
        done: set[int] = set()
        for names in order or []:
            batch = [c for c in self.children if c.pid not in done
                     and any(c.name == n or c.name.startswith(n + "-") for n in names)]
            self.stop(batch, timeout)
            done.update(c.pid for c in batch)
        self.stop([c for c in self.children if c.pid not in done], timeout)

    def redact(self, argv) -> list[str]:
        out = []
        for a in argv:
            for secret in self.secrets:
                a = a.replace(secret, "<secret>")
            out.append(a)
        return out

    def records(self) -> list[dict]:
        return [c.record() for c in self.children]

    def pids_file(self, path: Path) -> None:
        """Write the children's names and pids (lets a test check for orphans)."""
        import json

        path.write_text(json.dumps(
            [{"name": c.name, "pid": c.pid, "argv": self.redact(c.spec.argv)}
             for c in self.children],
            indent=1) + "\n")
