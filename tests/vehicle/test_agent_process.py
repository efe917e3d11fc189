"""``shoal agent`` as a real process against a router and a stub world (a test session)."""

import signal
import socket
import subprocess
import sys
import time

import pytest

from shoal import exitcodes, keys, wire
from shoal.world import router

RUN = "agtest"
VID = 3
SCENARIO = """
name = "agent-test"
seed = 4
[swarm]
count = 4
positions = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 3.0, 0.0], [3.0, 3.0, 0.0]]
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def agent_cmd(scenario, endpoint, *extra):
    return [sys.executable, "-m", "shoal.launch.cli", "agent", "--id", str(VID), "--scenario",
            str(scenario), "--run", RUN, "--connect", endpoint, *extra]


@pytest.fixture
def scenario_file(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SCENARIO)
    return p


class StubWorld:
    """Answers the agent's commands: turns finish at once, frames show one neighbour."""

    def __init__(self, session, zenoh):
        self.session = session
        fifo = zenoh.handlers.FifoChannel
        self.all = session.declare_subscriber(keys.everything(RUN), fifo(100_000))
        self.alive = session.liveliness().declare_subscriber(
            keys.alive(RUN, f"agent/{VID}"), fifo(100), history=True)
        self.sense = session.declare_publisher(keys.agent(RUN, VID, "sense"))
        self.step_pub = session.declare_publisher(keys.sync(RUN, VID, keys.SYNC_KIND_IN))
        self.t, self.ap = 0.0, wire.Autopilot(seq=0, state="idle")
        self.n_sense = self.step = 0  # the barrier's counts (docs/sync.md)
        self.seen: dict[str, list] = {}
        self.token_seen = False

    def put_sense(self, frame=None):
        """A Sense and the Step mark that hands it over (one world step each)."""
        self.sense.put(wire.encode(wire.Sense(dst=VID, t=self.t, compass_deg=0.0,
                                              autopilot=self.ap, frame=frame)))
        self.n_sense += 1
        self.step += 1
        self.step_pub.put(wire.encode(wire.Step(dst=VID, step=self.step, t=self.t,
                                                senses=self.n_sense, rxs=0)))

    def pump(self):
        while (s := self.alive.try_recv()) is not None:
            self.token_seen = True
        while (s := self.all.try_recv()) is not None:
            key = str(s.key_expr)
            self.seen.setdefault(key, []).append(s.payload.to_bytes())
            if key == keys.agent(RUN, VID, "cmd"):
                cmd = wire.decode(s.payload.to_bytes(), wire.Cmd)
                if isinstance(cmd.action, wire.Frame):
                    self.put_sense(wire.CameraFrame(
                        seq=cmd.seq, t_taken=self.t, heading_deg=0.0, ok=True,
                        neighbours=(wire.Detection(id=1, x=-3.0, y=-3.0),)))
                else:
                    self.ap = wire.Autopilot(seq=cmd.seq, state="done")
                    self.put_sense()

    def statuses(self):
        return [wire.decode(b, wire.Status) for b in self.seen.get(keys.agent(RUN, VID, "status"),
                                                                  [])]


@pytest.mark.system
def test_agent_publishes_only_its_own_keys_and_exits_0_on_sigterm(scenario_file):
    import zenoh

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    rt = router.spawn(ep)
    proc = None
    try:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", f'["{ep}"]')
        with zenoh.open(conf) as session:
            w = StubWorld(session, zenoh)
            proc = subprocess.Popen(agent_cmd(scenario_file, ep), stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            deadline = time.monotonic() + 20
            bad = session.declare_publisher(keys.agent(RUN, VID, "sense"))
            junk_sent = False
            while time.monotonic() < deadline:
                w.t += 0.2
                w.put_sense()
                if w.token_seen and not junk_sent:
                    bad.put(b"\xc1 not msgpack")
                    bad.put(wire.encode(wire.Sense(dst=VID + 1, t=w.t, compass_deg=0.0)))
                    junk_sent = True
                time.sleep(0.01)
                w.pump()
                if keys.agent(RUN, VID, "tx") in w.seen and any(
                        s.phase == "share" for s in w.statuses()):
                    break
            assert w.token_seen, "no liveliness token"
            txs = [wire.decode(b, wire.Tx) for b in w.seen.get(keys.agent(RUN, VID, "tx"), [])]
            assert txs and all(t.src == VID and len(t.payload) <= 64 for t in txs)
            cmds = [wire.decode(b, wire.Cmd) for b in w.seen[keys.agent(RUN, VID, "cmd")]]
            assert sum(isinstance(c.action, wire.Frame) for c in cmds) >= 24  # a full scan
            assert [c.seq for c in cmds] == sorted({c.seq for c in cmds})
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=15) == 0
            end = time.monotonic() + 3
            while time.monotonic() < end and not any(s.note == "agent stopping"
                                                     for s in w.statuses()):
                time.sleep(0.05)
                w.pump()
            last = [s for s in w.statuses() if s.note == "agent stopping"]
            assert last and last[-1].src == VID
            assert last[-1].counters.get("adapter_drop_sense_malformed", 0) >= 1
            assert last[-1].counters.get("adapter_drop_sense_misaddressed", 0) >= 1
            assert all(s.lag_ms >= 0 for s in w.statuses())
            mine = {keys.agent(RUN, VID, k) for k in keys.AGENT_KINDS_OUT}
            mine.update(keys.sync(RUN, VID, k) for k in keys.SYNC_KINDS_OUT)
            ours = {keys.agent(RUN, VID, "sense"), keys.sync(RUN, VID, keys.SYNC_KIND_IN)}
            assert set(w.seen) - ours <= mine
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        rt.terminate()
        rt.wait(timeout=10)


@pytest.mark.system
def test_agent_without_router_exits_no_bus_with_a_clear_message(scenario_file):
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = subprocess.run(agent_cmd(scenario_file, ep, "--connect-timeout-ms", "500"),
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == exitcodes.NO_BUS  # 4: not 3, which is shoal run's "not converged"
    assert "cannot reach the router" in r.stderr and ep in r.stderr


def test_agent_bad_id_or_scenario_exits_2(scenario_file, tmp_path):
    from shoal.launch import cli

    assert cli.main(["agent", "--id", "9", "--scenario", str(scenario_file), "--run", RUN]) == 2
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[swarm]\ncount = 0\n")
    assert cli.main(["agent", "--id", "1", "--scenario", str(bad), "--run", RUN]) == 2


@pytest.mark.system
def test_agent_sigtermed_while_starting_exits_0(tmp_path):
    """A restart overtaken by the run's end: SIGTERM before the agent is up is a clean exit.

    The scenario is a named pipe: the agent blocks reading it (after its imports, before
    its session), and our open for writing returns only once the agent has opened it - a
    deterministic point inside the start-up, no sleep."""
    import os

    ep = f"tcp/127.0.0.1:{free_port()}"  # no router: it would exit 3 if it got that far
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    p = subprocess.Popen(agent_cmd(fifo, ep, "--connect-timeout-ms", "500"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        w = os.open(fifo, os.O_WRONLY)  # returns when the agent opened the scenario
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=30) == 0, p.communicate()[1][-2000:]
        os.close(w)
    finally:
        if p.poll() is None:
            p.kill()
