"""``shoal world`` over a real router with access control (world/process.py, docs/zenoh.md).

The adapter is exercised with the real ``shoal.world.sim.World`` when it is importable and
with :class:`StandIn` (a minimal World on the real acoustic channel, fixed positions) always,
so the adapter's contract is tested independently of the physics.
"""

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import pytest

from shoal import exitcodes, keys, rng, wire, zconf
from shoal.ids import BROADCAST, VehicleId, vehicle_ids
from shoal.world import acl, router
from shoal.world.channel import AcousticChannel

HERE = Path(__file__).resolve().parent
RUN = "wproc"
STANDIN = "test_world_process:StandIn"
REAL = "shoal.world.sim:World"


class StandIn:
    """The World interface (world/sim.py) in miniature: static hulls, the real channel;
    a Sense answers every Cmd, a Clock every step."""

    def __init__(self, scenario, run):
        self.s, self.run, self.t, self.steps = scenario, run, 0.0, 0
        ids = self.ids = vehicle_ids(scenario.swarm.count)
        self.pos = {i: (p[0], p[1]) for i, p in zip(ids, scenario.swarm.positions, strict=True)}
        self.channel = AcousticChannel(scenario.channel, rng.stream(scenario.seed, "channel"), ids)
        self.drops = defaultdict(Counter)
        self.answer: list[int] = []
        self.faults: list[dict] = []
        self.lost: list[int] = []

    def handle(self, vid, kind, data):
        try:
            if kind == "cmd":
                wire.decode_from(data, wire.Cmd, vid)
                self.answer.append(vid)
            else:
                tx = wire.decode_from(data, wire.Tx, vid)
                self.channel.submit(self.t, vid, VehicleId(tx.dst), tx.payload, self.pos)
        except wire.WireError as e:
            self.drops[kind][e.reason] += 1
            if kind == "tx":
                self.channel.reject(self.t, vid, e.reason)

    def link_lost(self, vid):  # static hulls: nothing to hold
        self.lost.append(vid)

    def apply_fault(self, fault):
        if fault.get("kind") != "loss":
            raise ValueError(f"stand-in knows only loss faults, not {fault!r}")
        self.channel.set_burst("loss", float(fault["value"]), self.t + fault["duration_s"])
        self.faults.append(fault)

    def step(self):
        self.steps += 1
        self.t = self.steps * self.s.world.dt
        out = [(keys.world(self.run, "clock"), wire.Clock(t=self.t, step=self.steps, rtf=0.0))]
        for vid in self.answer:
            out.append((keys.agent(self.run, vid, "sense"),
                        wire.Sense(dst=vid, t=self.t, compass_deg=0.0)))
        self.answer.clear()
        for d in self.channel.poll(self.t, self.pos):
            out.append((keys.agent(self.run, d.dst, "rx"),
                        wire.Rx(dst=d.dst, src=d.src, pid=d.pid, t_sent=d.t_sent, t=d.t,
                                payload=d.payload)))
        return out

    def finish(self):
        self.channel.finish(self.t)

    def report(self):
        return {"traffic": self.channel.accounting(), "faults": self.faults,
                "drops": {k: dict(v) for k, v in self.drops.items()}}


SCENARIO = """
name = "world-process-test"
seed = 3
[swarm]
count = 3
positions = [[0.0, 0.0, 0.0], [3.0, 0.0, 90.0], [0.0, 3.0, 180.0]]
[run]
rtf = {rtf}
max_sim_s = {max_sim_s}
sync = "none"
[channel]
loss = 0.3
bitrate_bps = 4000.0
collisions = "none"  # hand-made vehicles send at once: the per-link channel's accounting
[camera]
range_m = 7.0
"""


# ---------------------------------------------------------------- helpers
def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def open_client(zenoh, ep, user, password):
    ns = argparse.Namespace(mode="client", connect=[ep], listen=None, config=None, user=user,
                            password=password, connect_timeout_ms=2000)
    return zenoh.open(zconf.build(zenoh.Config, ns))


def drain(sub) -> list:
    out = []
    while (s := sub.try_recv()) is not None:
        out.append(wire.decode(s.payload.to_bytes()))
    return out


def wait_for(pred, timeout=10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return bool(pred())


def world_cmd(scn, ep, out, creds=None, world_class=STANDIN, extra=()):
    cmd = [sys.executable, "-m", "shoal.launch.cli", "world", "--scenario", str(scn),
           "--run", RUN, "--connect", ep, "--out", str(out), "--world-class", world_class,
           "--connect-timeout-ms", "1000", *extra]
    if creds:
        cmd += ["--user", "world", f"--password={creds['world']}"]
    return cmd


def start_world(cmd, timeout=20.0) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=f"{HERE}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    line = proc.stdout.readline()  # "world ready" (or EOF if it died)
    if not line.startswith("world ready"):
        proc.kill()
        raise AssertionError(f"world not ready: {line!r} {proc.communicate(timeout=5)[1]}")
    return proc


@pytest.fixture
def secured(tmp_path):
    creds = acl.make_credentials(3)
    acl.write_auth_dir(tmp_path / "auth", creds)
    ep = free_endpoint()
    proc = router.spawn(ep, run=RUN, count=3, auth_dir=tmp_path / "auth")
    try:
        yield ep, creds
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0


def write_scenario(tmp_path, rtf=50.0, max_sim_s=100000.0, json_too=False) -> Path:
    text = SCENARIO.format(rtf=rtf, max_sim_s=max_sim_s)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    if json_too:
        from shoal import scenario as sc

        jpath = tmp_path / "scenario.json"
        jpath.write_text(json.dumps(sc.to_dict(sc.loads(text))))
        return jpath
    return path


# ---------------------------------------------------------------- the system tests
@pytest.mark.system
@pytest.mark.parametrize("world_class", [STANDIN, REAL])
def test_vehicle_gets_its_own_sense_and_rx_only_and_accounting_is_exact(
        secured, tmp_path, world_class):
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    ep, creds = secured
    scn = write_scenario(tmp_path, json_too=True)
    world = start_world(world_cmd(scn, ep, tmp_path / "out", creds, world_class))
    fifo = zenoh.handlers.FifoChannel
    try:
        with open_client(zenoh, ep, "launcher", creds["launcher"]) as launcher, \
                open_client(zenoh, ep, "vehicle1", creds["vehicle1"]) as v1, \
                open_client(zenoh, ep, "vehicle2", creds["vehicle2"]) as v2:
            events = launcher.declare_subscriber(keys.world(RUN, "event"), fifo(1000))
            clock = launcher.declare_subscriber(keys.world(RUN, "clock"), fifo(100_000))
            every_rx = launcher.declare_subscriber(keys.agent_wildcard(RUN, "rx"), fifo(10_000))
            mine = {k: v1.declare_subscriber(keys.agent(RUN, 1, k), fifo(10_000))
                    for k in ("sense", "rx")}
            spy = {k: v2.declare_subscriber(keys.agent(RUN, 1, k), fifo(10_000))
                   for k in ("sense", "rx")}
            own2 = v2.declare_subscriber(keys.agent(RUN, 2, "rx"), fifo(10_000))
            token = v2.liveliness().declare_token(keys.alive(RUN, "agent/2"))
            # declared publishers, as the agents use (zenoh's write-side filtering must let
            # them see the world's wildcard subscriptions)
            pub1 = {k: v1.declare_publisher(keys.agent(RUN, 1, k)) for k in ("cmd", "tx")}
            pub2 = v2.declare_publisher(keys.agent(RUN, 2, "tx"))
            time.sleep(0.5)
            launcher.put(keys.ctl(RUN), wire.encode(wire.Ctl(cmd="start")))
            assert wait_for(lambda: any(e.kind == "start" for e in drain(events)))
            got = {"sense": [], "rx": [], "rx2": []}

            def collect():
                got["sense"] += drain(mine["sense"])
                got["rx"] += drain(mine["rx"])
                got["rx2"] += drain(own2)

            pub1["cmd"].put(wire.encode(
                wire.Cmd(src=1, seq=1, t=0.0, action=wire.Stop())))
            n_tx = 40
            for k in range(n_tx):  # broadcasts from 1, unicasts 2 -> 1
                pub1["tx"].put(wire.encode(
                    wire.Tx(src=1, dst=BROADCAST, seq=k, t=0.0, payload=bytes([k]) * 16)))
                pub2.put(wire.encode(
                    wire.Tx(src=2, dst=1, seq=k, t=0.0, payload=bytes([k]) * 16)))
            pub1["tx"].put(b"\xc1\xc1garbage")  # malformed
            pub1["tx"].put(wire.encode(  # names another sender
                wire.Tx(src=2, dst=BROADCAST, seq=99, t=0.0, payload=b"spoof")))
            assert wait_for(lambda: (collect(), got["sense"] and len(got["rx"]) > 15)[1])
            token.undeclare()
            assert wait_for(lambda: any(e.kind == "vanished" and e.detail == {"vehicle": 2}
                                        for e in drain(events)))
            time.sleep(1.0)  # let the channel drain what is in the water
            world.send_signal(signal.SIGTERM)
            assert world.wait(timeout=15) == 0, world.stderr.read()
            time.sleep(0.3)
            collect()
            clocks = drain(clock)
            all_rx = drain(every_rx)
            spied = drain(spy["sense"]) + drain(spy["rx"])
    finally:
        if world.poll() is None:
            world.kill()
            world.wait()
    rep = json.loads((tmp_path / "out" / "world.json").read_text())
    acc = rep["traffic"]
    assert acc["packets_sent"] == acc["packets_delivered"] + sum(acc["packets_dropped"].values())
    assert acc.get("in_flight", 0) == 0
    # 40 broadcasts to 2 receivers + 40 unicasts + 2 rejects
    assert acc["packets_sent"] == 40 * 2 + 40 + 2
    assert acc["packets_dropped"].get("malformed") == 1
    assert acc["packets_dropped"].get("spoofed") == 1
    # end to end: every delivery the channel made reached the vehicle, exactly once (BLOCK)
    rx1 = [m for m in got["rx"] if isinstance(m, wire.Rx)]
    rx2_from1 = [m for m in got["rx2"] if m.src == 1]
    assert all(m.dst == 1 for m in rx1) and all(m.dst == 2 for m in got["rx2"])
    assert len(all_rx) == acc["packets_delivered"] + acc["duplicates"]
    assert Counter(m.dst for m in all_rx)[1] == len(rx1)
    assert 0 < len(rx2_from1) < n_tx and 0 < len(rx1) < 2 * n_tx  # 30 % loss
    assert all(isinstance(m, wire.Sense) and m.dst == 1 for m in got["sense"])
    assert spied == []  # vehicle 2 read nothing of vehicle 1's keys
    assert rep["drops"]["tx"] == {"malformed": 1, "spoofed": 1}
    assert rep["stop_reason"] == "signal"
    assert rep["liveliness"]["vanished"] and rep["liveliness"]["vanished"][0]["vehicle"] == 2
    # pacing: never faster than the target; Clock reports the achieved factor
    assert 0 < rep["rtf_achieved"] <= 50.0 * 1.05
    assert rep["sim_s"] == pytest.approx(rep["steps"] * 0.05)
    assert clocks and all(0 <= c.rtf <= 50.0 * 1.1 for c in clocks[20:])


@pytest.mark.system
def test_ctl_stop_fault_and_max_sim_s(secured, tmp_path):
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    ep, creds = secured
    scn = write_scenario(tmp_path, rtf=1000.0, max_sim_s=3.0)
    # max_sim_s: with --autostart it stops by itself at t = 3 s (3 ms of wall at 1000x)
    world = start_world(world_cmd(scn, ep, tmp_path / "a", creds, extra=["--autostart"]))
    assert world.wait(timeout=15) == 0
    rep = json.loads((tmp_path / "a" / "world.json").read_text())
    assert rep["stop_reason"] == "max_sim_s" and rep["sim_s"] == pytest.approx(3.0)
    # Ctl: a bad fault is refused and counted, a good one applied, stop ends the run
    scn = write_scenario(tmp_path, rtf=20.0)
    world = start_world(world_cmd(scn, ep, tmp_path / "b", creds))
    try:
        with open_client(zenoh, ep, "launcher", creds["launcher"]) as launcher:
            ctl = keys.ctl(RUN)
            time.sleep(0.5)
            launcher.put(ctl, wire.encode(wire.Ctl(cmd="start")))
            launcher.put(ctl, wire.encode(wire.Ctl(cmd="fault", fault={"kind": "jam"})))
            launcher.put(ctl, wire.encode(wire.Ctl(cmd="fault", fault={
                "kind": "loss", "value": 1.0, "duration_s": 5.0})))
            launcher.put(ctl, b"\xc1 not a ctl")
            time.sleep(0.3)
            launcher.put(ctl, wire.encode(wire.Ctl(cmd="stop")))
            assert world.wait(timeout=15) == 0
    finally:
        if world.poll() is None:
            world.kill()
            world.wait()
    rep = json.loads((tmp_path / "b" / "world.json").read_text())
    assert rep["stop_reason"] == "ctl"
    assert rep["drops"]["ctl"] == {"bad_fault": 1, "malformed": 1}
    assert [f["kind"] for f in rep["ctl_faults"]] == ["loss"]


@pytest.mark.system
def test_unreachable_router_and_bad_scenario_exit_codes(tmp_path):
    scn = write_scenario(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(HERE))
    r = subprocess.run(world_cmd(scn, free_endpoint(), tmp_path / "o"), env=env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == exitcodes.NO_BUS and "cannot reach the router" in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[swarm]\ncount = 2\npositions = [[0.0, 0.0, 0.0]]\n')
    r = subprocess.run(world_cmd(bad, free_endpoint(), tmp_path / "o"), env=env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "swarm" in r.stderr
    assert not (tmp_path / "o" / "world.json").exists()


# ---------------------------------------------------------------- pure parts of the adapter
def test_load_scenario_toml_json_name_and_errors(tmp_path):
    from shoal import scenario as sc
    from shoal.world.process import load_scenario

    toml = write_scenario(tmp_path)
    js = write_scenario(tmp_path, json_too=True)
    assert load_scenario(str(toml)) == load_scenario(str(js))
    assert load_scenario("paper-blender-6").name == "paper-blender-6"
    for bad in ("no-such-scenario", str(tmp_path / "missing.toml")):
        with pytest.raises(sc.ScenarioError):
            load_scenario(bad)
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(sc.ScenarioError, match="JSON object"):
        load_scenario(str(tmp_path / "list.json"))


def test_pacer_holds_the_target_and_never_runs_ahead():
    from shoal.world.process import Pacer

    wall = [100.0]
    slept = []

    def sleep(dt):
        slept.append(dt)
        wall[0] += dt

    pacer = Pacer(20.0, clock=lambda: wall[0], sleep=sleep)
    for k in range(1, 2001):
        wall[0] += 0.5 if k % 500 == 100 else 0.001  # a step costs 1 ms, now and then 500 ms
        pacer.wait(k * 0.05)
        assert pacer.achieved(k * 0.05) <= 20.0 + 1e-9
    assert pacer.achieved(2000 * 0.05) == pytest.approx(20.0)  # caught up after the stalls
    assert all(dt > 0 for dt in slept) and len(slept) < 2000  # flat out while behind
