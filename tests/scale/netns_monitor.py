"""A minimal launcher for hand-started processes (the netns test; docs/multihost.md).

    python netns_monitor.py --run RUN --count N --connect tls/127.0.0.1:7447 \
        --password-file AUTH/launcher.password --tls-root-ca AUTH/ca.crt

Connects as user ``launcher``, waits for the world's and every vehicle's liveliness token,
sends ``Ctl(start)`` (re-sent each second until the clock moves), feeds every bus message
into a :class:`shoal.launch.analysis.state.RunState` and prints one JSON line per event on stdout:
``ready``, ``started``, ``complete`` (members, t; each time the formation becomes complete),
``vanished`` / ``appeared`` (agent liveliness).  SIGTERM: ``Ctl(stop)``, exit 0.
"""

import argparse
import json
import signal
import sys
import time
from types import SimpleNamespace

from shoal import keys, wire, zconf
from shoal.launch.analysis.state import RunState
from shoal.launch.processes.bus import bus_keys


def say(**event) -> None:
    print(json.dumps(event), flush=True)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--run", required=True)
    p.add_argument("--count", type=int, required=True)
    p.add_argument("--connect", required=True)
    p.add_argument("--password-file", required=True, help="the launcher's password file")
    p.add_argument("--tls-root-ca", default=None, help="the run's CA (with tls/ endpoints)")
    a = p.parse_args()
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    import zenoh

    ns = SimpleNamespace(mode="client", connect=[a.connect], listen=None, config=None,
                         user="launcher", password_file=a.password_file,
                         tls_root_ca=a.tls_root_ca, connect_timeout_ms=10000)
    session = zconf.open_session(zenoh, ns, "netns_monitor")
    if session is None:
        return 3
    fifo = zenoh.handlers.FifoChannel
    subs = [session.declare_subscriber(k, fifo(1 << 16)) for k in bus_keys(a.run, a.count)]
    live = session.liveliness().declare_subscriber(keys.alive(a.run, "**"), fifo(4096),
                                                   history=True)
    token = session.liveliness().declare_token(keys.alive(a.run, "recorder"))
    state = RunState(a.run, a.count)
    want = {"world", *(f"agent/{i}" for i in range(1, a.count + 1))}
    started = complete = False
    last_start = 0.0
    while not stop:
        n = 0
        while (s := live.try_recv()) is not None:
            n += 1
            put = s.kind == zenoh.SampleKind.PUT
            before = set(state.alive)
            state.liveliness(str(s.key_expr), put)
            for who in set(state.alive) ^ before:
                if who.startswith("agent/") and started:
                    say(event="appeared" if put else "vanished", id=int(who.split("/")[1]),
                        t=state.t)
        for sub in subs:
            while (s := sub.try_recv()) is not None:
                n += 1
                try:
                    state.feed(str(s.key_expr), wire.decode(s.payload.to_bytes()))
                except wire.WireError:
                    pass
        now = time.monotonic()
        if not started and want <= state.alive and now - last_start > 1.0:
            if last_start == 0.0:
                say(event="ready")
            session.put(keys.ctl(a.run), wire.encode(wire.Ctl(cmd="start")))
            last_start = now
        if not started and state.steps > 0:
            started = True
            say(event="started", t=state.t)
        done = started and state.complete()
        if done and not complete:
            members = sorted(int(m) for m in state.vehicles[min(state.live_agents())]
                             .latest.members)
            say(event="complete", t=state.t, members=members, epoch=state.final_epoch())
        complete = done
        if n == 0:
            time.sleep(0.01)
    session.put(keys.ctl(a.run), wire.encode(wire.Ctl(cmd="stop")))
    time.sleep(0.2)
    token.undeclare()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
