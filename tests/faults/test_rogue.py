"""Access control during a real run: a rogue client holding vehicle 5's credentials (read
from DIR/auth) tries to command vehicle 3, to transmit as vehicle 3, to stop the world,
and to listen to world/truth and vehicle 3's rx.  Everything is denied by the router, the
swarm's result is unchanged (complete, all members, one epoch), and a control
subscription the rules allow (its own rx) does receive - so the probe itself works."""

import json
import signal
import subprocess
import time
from types import SimpleNamespace

import pytest

from shoal import keys, wire, zconf
from shoal.launch.analysis import recorder
from shoal.world import acl

from .conftest import SHOAL, N, assert_safe_and_accounted, write_small

pytestmark = pytest.mark.system
MARK = b"rogue!rogue!"
SEQ = 987_654_321


def _wait_for(path, what, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and what(path):
            return
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {path}")


def test_a_rogue_with_vehicle_5s_credentials_is_denied_everything(tmp_path):
    import zenoh

    out = tmp_path / "rogue"
    launcher = subprocess.Popen([*SHOAL, "run", str(write_small(tmp_path, 1)), "--out", str(out),
                                 "--rtf", "5", "--progress", "never"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    got: dict[str, int] = {}
    try:
        _wait_for(out / "logs" / f"agent-{N}.out", lambda p: "ready" in p.read_text(), launcher)
        pids = json.loads((out / "pids.json").read_text())
        router = next(p for p in pids if p["name"] == "router")["argv"]
        endpoint = router[router.index("--listen") + 1]
        run = router[router.index("--run") + 1]
        creds = acl.read_auth_dir(out / "auth")
        ns = SimpleNamespace(mode="client", connect=[endpoint], listen=None, config=None,
                             user="vehicle5", password=creds["vehicle5"], connect_timeout_ms=5000)
        with zenoh.open(zconf.build(zenoh.Config, ns)) as z:
            fifo = zenoh.handlers.FifoChannel
            subs = {name: z.declare_subscriber(key, fifo(100_000)) for name, key in (
                ("truth", keys.world(run, "truth")), ("rx3", keys.agent(run, 3, "rx")),
                ("world", f"{keys.prefix(run)}/world/**"), ("rx5", keys.agent(run, 5, "rx")))}
            block = zenoh.CongestionControl.BLOCK
            pubs = {k: z.declare_publisher(keys.agent(run, 3, k), congestion_control=block)
                    for k in ("cmd", "tx", "status")}
            ctl = z.declare_publisher(keys.ctl(run), congestion_control=block)
            t_end = time.monotonic() + 3.0
            while time.monotonic() < t_end:
                pubs["cmd"].put(wire.encode(wire.Cmd(src=3, seq=SEQ, t=0.0,
                                                     action=wire.Go(distance_m=50.0,
                                                                    heading_deg=0.0))))
                pubs["tx"].put(wire.encode(wire.Tx(src=3, dst=0, seq=SEQ, t=0.0, payload=MARK)))
                pubs["status"].put(wire.encode(wire.Status(src=3, t=0.0, phase="arrived",
                                                           note="rogue")))
                ctl.put(wire.encode(wire.Ctl(cmd="stop")))
                time.sleep(0.05)
            for name, sub in subs.items():
                n = 0
                while sub.try_recv() is not None:
                    n += 1
                got[name] = n
        _, stderr = launcher.communicate(timeout=150)
    finally:
        if launcher.poll() is None:
            launcher.send_signal(signal.SIGINT)
            launcher.communicate(timeout=60)
    assert got["truth"] == 0 and got["rx3"] == 0 and got["world"] == 0, got
    assert got["rx5"] > 0, got  # the probe works: what its rules allow does arrive
    assert launcher.returncode == 0, stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] and s["members"] == list(range(1, N + 1)) and s["epoch"] == 0
    assert s["world"]["stop_reason"] == "complete"  # by itself: the rogue's Ctl(stop) was denied
    assert_safe_and_accounted(s)
    stops, forged = 0, 0
    for _topic, m, _, _ in recorder.read(out / "run.mcap"):
        if isinstance(m, wire.Ctl) and m.cmd == "stop":
            stops += 1
        if (isinstance(m, wire.Cmd | wire.Tx) and m.seq == SEQ) or \
                (isinstance(m, wire.Tx | wire.Rx) and m.payload == MARK) or \
                (isinstance(m, wire.Status) and m.note == "rogue"):
            forged += 1
    assert forged == 0 and stops == 1  # only the launcher's own stop went through
    assert s["world"]["accepted"]["cmd"] > 0
