"""Vehicles on other hosts: each agent in its own network namespace, over a real network.

Topology (exists only inside the test's own namespaces, never in the root namespace):

    netns W:  router (--listen tls/0.0.0.0:7447 --tls), world, monitor (launcher role)
    netns Vi: agent i, connected with --connect tls/10.213.i.1:7447
    veth pair per vehicle: W side 10.213.i.1/30, Vi side 10.213.i.2/30

Every link is TLS with the test's own CA (the router's certificate names 127.0.0.1 and each
10.213.i.1), user/password on top, passwords only in ``--password-file`` files.

A 6-vehicle run completes; then vehicle 6's link is cut (``ip link set ... down`` on the
world's side): its zenoh session is lost, its liveliness token vanishes at the router, its
acoustic heartbeats stop reaching the world, and the other five rebuild the formation
without it.  Skipped, with the reason, where namespaces cannot be made (not root, no
``ip``, no CAP_NET_ADMIN).  Every namespace, link and process is removed in ``finally``.
"""

import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from shoal import scenario as sc
from shoal.launch.inputs import scenarios
from shoal.launch.processes import tls
from shoal.world import acl

N = 6
CUT = 6
RUN = "netns-6"
SHOAL = (sys.executable, "-m", "shoal.launch.cli")
MONITOR = Path(__file__).with_name("netns_monitor.py")


def ip(*argv, check=True):
    return subprocess.run(["ip", *argv], capture_output=True, text=True, check=check)


def netns_unavailable() -> str | None:
    if shutil.which("ip") is None:
        return "no 'ip' command (iproute2)"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"shoalprobe{os.getpid()}"
    r = ip("netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"cannot create a network namespace: {r.stderr.strip()}"
    ip("netns", "del", probe, check=False)
    return None


class Net:
    """The namespaces and veth pairs of one test; :meth:`close` removes all of them."""

    def __init__(self, n: int):
        tag = str(os.getpid() % 100000)
        self.w = f"sgw{tag}"
        self.v = {i: f"sgv{tag}-{i}" for i in range(1, n + 1)}
        self.wside = {i: f"sg{tag}w{i}" for i in range(1, n + 1)}
        self.made: list[str] = []

    def up(self) -> None:
        ip("netns", "add", self.w)
        self.made.append(self.w)
        ip("-n", self.w, "link", "set", "lo", "up")
        for i, ns in self.v.items():
            ip("netns", "add", ns)
            self.made.append(ns)
            ip("-n", ns, "link", "set", "lo", "up")
            ip("-n", self.w, "link", "add", self.wside[i], "type", "veth", "peer", "name",
               "eth0", "netns", ns)
            ip("-n", self.w, "addr", "add", f"10.213.{i}.1/30", "dev", self.wside[i])
            ip("-n", ns, "addr", "add", f"10.213.{i}.2/30", "dev", "eth0")
            ip("-n", self.w, "link", "set", self.wside[i], "up")
            ip("-n", ns, "link", "set", "eth0", "up")

    def cut(self, i: int) -> None:
        ip("-n", self.w, "link", "set", self.wside[i], "down")

    def close(self) -> None:
        for ns in reversed(self.made):  # deleting a namespace deletes its veth ends
            ip("netns", "del", ns, check=False)
        self.made.clear()


class Procs:
    def __init__(self, logs: Path):
        self.logs, self.all = logs, []

    def start(self, name: str, ns: str, argv, stdout=None) -> subprocess.Popen:
        err = open(self.logs / f"{name}.err", "wb")
        out = stdout or open(self.logs / f"{name}.out", "wb")
        p = subprocess.Popen(["ip", "netns", "exec", ns, *argv], stdout=out, stderr=err,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        self.all.append((name, p))
        return p

    def stop(self, name: str, timeout=15.0) -> int | None:
        """SIGTERM (if still running) and the exit code; None if it would not exit."""
        for n, p in self.all:
            if n == name:
                if p.poll() is None:
                    os.killpg(p.pid, signal.SIGTERM)
                try:
                    return p.wait(timeout)
                except subprocess.TimeoutExpired:
                    return None
        return None

    def wait(self, name: str, timeout: float) -> int | None:
        """The exit code of a process expected to end by itself (None: it did not)."""
        for n, p in self.all:
            if n == name:
                try:
                    return p.wait(timeout)
                except subprocess.TimeoutExpired:
                    return None
        return None

    def close(self) -> None:
        for _, p in reversed(self.all):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                    p.wait(10)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    try:
                        os.killpg(p.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    p.wait(5)


def lines(pipe) -> queue.Queue:
    q: queue.Queue = queue.Queue()

    def pump():
        for line in pipe:
            q.put(line.decode(errors="replace").strip())

    threading.Thread(target=pump, daemon=True).start()
    return q


def wait_for(q: queue.Queue, pred, timeout: float, seen: list):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            line = q.get(timeout=max(0.05, end - time.monotonic()))
        except queue.Empty:
            break
        try:
            ev = json.loads(line)
        except ValueError:
            continue
        seen.append(ev)
        if pred(ev):
            return ev
    raise AssertionError(f"timed out after {timeout:g} s; monitor said {seen}")


@pytest.mark.system
def test_six_vehicles_over_veth_links_then_one_link_cut(tmp_path):
    why = netns_unavailable()
    if why:
        pytest.skip(why)
    s, _ = scenarios.load("paper-blender-6", ["strategy.heartbeat_s=5",
                                              "strategy.lost_after_s=20", "run.rtf=20"])
    scen = tmp_path / "scenario.json"
    scen.write_text(json.dumps(sc.to_dict(s)))
    creds = acl.make_credentials(N)
    auth = tmp_path / "auth"
    acl.write_auth_dir(auth, creds)
    ca = str(tls.write_tls(auth, RUN, hosts=[f"10.213.{i}.1" for i in range(1, N + 1)]))

    def login(user):
        return ["--user", user, "--password-file", str(acl.password_file(auth, user)),
                "--tls-root-ca", ca]

    net, procs = Net(N), Procs(tmp_path)
    try:
        net.up()
        router = procs.start("router", net.w, [*SHOAL, "router", "--listen", "tls/0.0.0.0:7447",
                                               "--tls", "--run", RUN, "--count", str(N),
                                               "--auth-dir", str(auth)], stdout=subprocess.PIPE)
        assert "router ready" in router.stdout.readline().decode()
        local = "tls/127.0.0.1:7447"
        procs.start("world", net.w, [*SHOAL, "world", "--scenario", str(scen), "--run", RUN,
                                     "--connect", local, *login("world"), "--out",
                                     str(tmp_path), "--no-auto-stop"])  # the monitor ends it
        mon = procs.start("monitor", net.w, [sys.executable, str(MONITOR), "--run", RUN,
                                             "--count", str(N), "--connect", local,
                                             "--password-file",
                                             str(acl.password_file(auth, "launcher")),
                                             "--tls-root-ca", ca], stdout=subprocess.PIPE)
        for i in range(1, N + 1):
            procs.start(f"agent-{i}", net.v[i], [
                *SHOAL, "agent", "--id", str(i), "--scenario", str(scen), "--run", RUN,
                "--connect", f"tls/10.213.{i}.1:7447", *login(f"vehicle{i}")])
        q, seen = lines(mon.stdout), []
        wait_for(q, lambda e: e["event"] == "ready", 60, seen)
        first = wait_for(q, lambda e: e["event"] == "complete", 120, seen)
        assert first["members"] == list(range(1, N + 1))
        net.cut(CUT)
        gone = wait_for(q, lambda e: e["event"] == "vanished", 60, seen)
        assert gone["id"] == CUT
        again = wait_for(q, lambda e: e["event"] == "complete" and CUT not in e["members"],
                         180, seen)
        assert again["members"] == [i for i in range(1, N + 1) if i != CUT]
        assert again["epoch"] > first["epoch"] and again["t"] > first["t"]
        assert procs.stop("monitor") == 0  # it sends Ctl(stop): the world ends, writes world.json
        assert procs.wait("world", 30) == 0  # it exits by itself after Ctl(stop)
        for i in range(1, N + 1):  # the cut one too: it keeps running, unreachable
            assert procs.stop(f"agent-{i}") == 0
        world = json.loads((tmp_path / "world.json").read_text())
        assert CUT in [v["vehicle"] for v in world["liveliness"]["vanished"]]
        tr = world["traffic"]
        assert tr["packets_sent"] == tr["packets_delivered"] + sum(tr["packets_dropped"].values())
    finally:
        procs.close()
        net.close()
    left = {line.split()[0] for line in ip("netns", "list").stdout.splitlines() if line.strip()}
    assert not left & {net.w, *net.v.values()}  # nothing of ours is left behind
