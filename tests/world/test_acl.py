"""Access control of the router: credentials, generated rules, and a rogue client against a
real ``shoal router`` process (world/acl.py, world/router.py, docs/zenoh.md)."""

import argparse
import socket
import stat
import subprocess
import sys
import time

import pytest

from shoal import exitcodes, keys, zconf
from shoal.world import acl, router

RUN, COUNT = "acltest", 6


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def open_client(zenoh, ep, user, password, timeout_ms=2000):
    ns = argparse.Namespace(mode="client", connect=[ep], listen=None, config=None, user=user,
                            password=password, connect_timeout_ms=timeout_ms)
    return zenoh.open(zconf.build(zenoh.Config, ns))


def drain(sub) -> list[tuple[str, bytes]]:
    out = []
    while (s := sub.try_recv()) is not None:
        out.append((str(s.key_expr), s.payload.to_bytes()))
    return out


def wait_for(pred, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


# ---------------------------------------------------------------- pure: credentials, rules
def test_credentials_and_auth_dir(tmp_path):
    creds = acl.make_credentials(4)
    assert set(creds) == {"world", "launcher", "vehicle1", "vehicle2", "vehicle3", "vehicle4"}
    assert len(set(creds.values())) == len(creds) and all(len(p) >= 16 for p in creds.values())
    path = acl.write_auth_dir(tmp_path / "auth", creds)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert acl.read_auth_dir(tmp_path / "auth") == creds
    with pytest.raises(ValueError):
        acl.write_auth_dir(tmp_path / "bad", {"a:b": "x"})
    with pytest.raises(ValueError):
        acl.make_credentials(0)
    # a password is passed on command lines: one starting with "-" reads as an option
    # (a CI run's monitor died of it: about 1 in 64 token_urlsafe strings start with "-")
    many = [p for _ in range(200) for p in acl.make_credentials(8).values()]
    assert not any(p.startswith("-") for p in many)


def test_generated_rules_confine_each_vehicle_to_its_own_keys(tmp_path):
    ac = acl.access_control(RUN, 12)
    assert ac["enabled"] is True and ac["default_permission"] == "deny"
    rules = {r["id"]: r for r in ac["rules"]}
    assert all(r["permission"] == "allow" for r in rules.values())
    for pol in ac["policies"]:
        (subject,) = pol["subjects"]
        if not subject.startswith("vehicle"):
            continue
        i = int(subject.removeprefix("vehicle"))
        own = {keys.agent(RUN, i, k)
               for k in ("cmd", "tx", "status", "sense", "rx", "step", "ack", "busy")}
        own.add(keys.alive(RUN, f"agent/{i}"))
        for rid in pol["rules"]:
            r = rules[rid]
            if r["messages"] == ["declare_subscriber"] and r["flows"] == ["egress"]:
                # only a notice that someone listens to what it may publish, no data
                assert {k.rsplit("/", 1)[1] for k in r["key_exprs"]} <= {"cmd", "tx", "status", "ack", "busy"}
                continue
            assert set(r["key_exprs"]) <= own, (subject, r)
            assert not any("*" in k for k in r["key_exprs"])
            if "put" in r["messages"] and "ingress" in r["flows"]:  # what it may publish
                assert {k.rsplit("/", 1)[1] for k in r["key_exprs"]} <= {"cmd", "tx", "status", "ack", "busy"}
    truth_readers = {p["subjects"][0] for p in ac["policies"] for rid in p["rules"]
                     if "egress" in rules[rid]["flows"] and "put" in rules[rid]["messages"]
                     and any(k.endswith("/**") or k.endswith("/world/truth")
                             for k in rules[rid]["key_exprs"])}
    assert truth_readers == {"launcher"}
    with pytest.raises(FileNotFoundError):
        acl.router_config(RUN, 3, "tcp/127.0.0.1:7447", tmp_path / "nowhere")


# ---------------------------------------------------------------- system: a real router
@pytest.fixture(scope="module")
def secured_router(tmp_path_factory):
    auth = tmp_path_factory.mktemp("auth")
    creds = acl.make_credentials(COUNT)
    acl.write_auth_dir(auth, creds)
    ep = free_endpoint()
    proc = router.spawn(ep, run=RUN, count=COUNT, auth_dir=auth)
    try:
        yield ep, creds
    finally:
        proc.terminate()
        rc = proc.wait(timeout=10)
        assert rc == 0, proc.stderr.read()


@pytest.mark.system
def test_rogue_vehicle_cannot_spoof_or_eavesdrop(secured_router):
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    ep, creds = secured_router
    fifo = zenoh.handlers.FifoChannel
    with open_client(zenoh, ep, "launcher", creds["launcher"]) as launcher, \
            open_client(zenoh, ep, "vehicle5", creds["vehicle5"]) as rogue, \
            open_client(zenoh, ep, "world", creds["world"]) as world:
        watch = launcher.declare_subscriber(keys.everything(RUN), fifo(1000))
        world_tx = world.declare_subscriber(keys.agent_wildcard(RUN, "tx"), fifo(1000))
        world_cmd = world.declare_subscriber(keys.agent_wildcard(RUN, "cmd"), fifo(1000))
        peek = [rogue.declare_subscriber(k, fifo(1000)) for k in
                (keys.world(RUN, "truth"), keys.agent(RUN, 3, "rx"), keys.everything(RUN))]
        own_rx = rogue.declare_subscriber(keys.agent(RUN, 5, "rx"), fifo(1000))
        time.sleep(0.5)  # declarations reach the router
        # the rogue spoofs vehicle 3, then (positive control) publishes on its own keys
        rogue.put(keys.agent(RUN, 3, "cmd"), b"spoof-cmd")
        rogue.put(keys.agent(RUN, 3, "tx"), b"spoof-tx")
        rogue.put(keys.agent(RUN, 5, "cmd"), b"own-cmd")
        rogue.put(keys.agent(RUN, 5, "tx"), b"own-tx")
        # the launcher publishes truth and vehicle 3's rx, then vehicle 5's rx (control)
        launcher.put(keys.world(RUN, "truth"), b"truth")
        launcher.put(keys.agent(RUN, 3, "rx"), b"rx3")
        launcher.put(keys.agent(RUN, 5, "rx"), b"rx5")
        got_w: list = []
        got_l: list = []
        got_rx: list = []
        assert wait_for(lambda: (got_w.extend(drain(world_tx) + drain(world_cmd)),
                                 got_l.extend(drain(watch)), got_rx.extend(drain(own_rx)),
                                 len(got_w) >= 2 and len(got_rx) >= 1
                                 and (keys.agent(RUN, 5, "tx"), b"own-tx") in got_l)[-1])
        time.sleep(0.2)
        got_w += drain(world_tx) + drain(world_cmd)
        got_l += drain(watch)
        peeked = [m for sub in peek for m in drain(sub)]
        # positive control: its own keys work both ways
        assert sorted(got_w) == [(keys.agent(RUN, 5, "cmd"), b"own-cmd"),
                                 (keys.agent(RUN, 5, "tx"), b"own-tx")]
        assert got_rx == [(keys.agent(RUN, 5, "rx"), b"rx5")]
        # spoofs never left the rogue's session
        assert not [m for m in got_l if m[1].startswith(b"spoof")]
        # nothing of truth or vehicle 3's rx reached the rogue, even through "**"
        assert not [m for m in peeked if m[1] in (b"truth", b"rx3")]
        assert (keys.world(RUN, "truth"), b"truth") in got_l  # the launcher may read truth


@pytest.mark.system
def test_declared_publishers_reach_wildcard_subscribers(secured_router):
    """zenoh filters on the writer's side: a vehicle's declared publisher sends only if
    the ACL lets it learn of a matching subscriber.  The world subscribes with wildcards
    and no exact-key subscriber (recorder) is present here."""
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    ep, creds = secured_router
    fifo = zenoh.handlers.FifoChannel
    with open_client(zenoh, ep, "world", creds["world"]) as world, \
            open_client(zenoh, ep, "launcher", creds["launcher"]) as launcher, \
            open_client(zenoh, ep, "vehicle4", creds["vehicle4"]) as v4:
        w_subs = [world.declare_subscriber(keys.agent_wildcard(RUN, k), fifo(100))
                  for k in ("cmd", "tx")]
        status = launcher.declare_subscriber(keys.agent_wildcard(RUN, "status"), fifo(100))
        w_pubs = [world.declare_publisher(keys.agent(RUN, 4, k)) for k in ("sense", "rx")]
        time.sleep(0.3)
        v_pubs = [v4.declare_publisher(keys.agent(RUN, 4, k)) for k in ("cmd", "tx", "status")]
        v_subs = [v4.declare_subscriber(keys.agent(RUN, 4, k), fifo(100)) for k in ("sense", "rx")]
        time.sleep(0.5)  # the publishers have learnt who listens
        for n in range(5):
            for p in v_pubs + w_pubs:
                p.put(b"%d" % n)
        got = {"w": [], "l": [], "v": []}
        assert wait_for(lambda: (got["w"].extend(m for s in w_subs for m in drain(s)),
                                 got["l"].extend(drain(status)),
                                 got["v"].extend(m for s in v_subs for m in drain(s)),
                                 len(got["w"]) == 10 and len(got["l"]) == 5
                                 and len(got["v"]) == 10)[-1]), got


@pytest.mark.system
def test_wrong_password_and_unknown_user_are_refused(secured_router):
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    ep, creds = secured_router
    for user, pw in (("vehicle5", creds["vehicle5"] + "x"), ("mallory", "whatever"),
                     ("vehicle2", creds["vehicle5"])):
        with pytest.raises(zenoh.ZError):
            open_client(zenoh, ep, user, pw, timeout_ms=500).close()
    open_client(zenoh, ep, "vehicle2", creds["vehicle2"]).close()  # control: right password


def run_router(*argv, timeout=10):
    return subprocess.run([sys.executable, "-m", "shoal.launch.cli", "router", *argv],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.system
def test_bad_endpoint_and_busy_port_fail_clearly(tmp_path):
    r = run_router("--listen", "nonsense", "--no-auth")
    assert r.returncode == 2 and "endpoint" in r.stderr and "ready" not in r.stdout
    r = run_router("--listen", "tcp/127.0.0.1:99999", "--no-auth")
    assert r.returncode == 2 and "port" in r.stderr
    r = run_router("--listen", free_endpoint(), "--auth-dir", str(tmp_path))
    assert r.returncode == 2 and "--run" in r.stderr
    with socket.socket() as s:  # a port someone else listens on
        s.bind(("127.0.0.1", 0))
        s.listen()
        r = run_router("--listen", f"tcp/127.0.0.1:{s.getsockname()[1]}", "--no-auth")
    assert r.returncode == exitcodes.NO_BUS and "cannot listen" in r.stderr and "ready" not in r.stdout
