"""Encrypted, authenticated links: ``shoal router --tls`` with a per-run CA, clients that check
the router's certificate, usrpwd on top (world/router.py, launch/processes/tls.py, src/shoal/zconf.py).

Real router processes on free loopback ports; the wire test reads loopback packets with an
AF_PACKET socket (root only, skipped otherwise)."""

import argparse
import os
import socket
import subprocess
import sys
import threading
import time

import pytest

from shoal import exitcodes, keys, zconf
from shoal.launch.processes import tls
from shoal.world import acl, router

RUN, COUNT = "tlstest", 2
SHOAL = (sys.executable, "-m", "shoal.launch.cli")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def client(zenoh, ep, user, password, ca=None, timeout_ms=2000):
    ns = argparse.Namespace(mode="client", connect=[ep], listen=None, config=None, user=user,
                            password=password, tls_root_ca=str(ca) if ca else None,
                            connect_timeout_ms=timeout_ms)
    return zenoh.open(zconf.build(zenoh.Config, ns))


@pytest.fixture(scope="module")
def tls_router(tmp_path_factory):
    base = tmp_path_factory.mktemp("tls")
    auth, other = base / "auth", base / "other"
    creds = acl.make_credentials(COUNT)
    acl.write_auth_dir(auth, creds)
    ca = tls.write_tls(auth, RUN)
    other_ca = tls.write_tls(other, "another-run")  # a valid CA, but not this run's
    port = free_port()
    proc = router.spawn(f"tls/127.0.0.1:{port}", run=RUN, count=COUNT, auth_dir=auth, tls=True)
    try:
        yield port, creds, auth, ca, other_ca
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0, proc.stderr.read()


def roundtrip(zenoh, ep, creds, ca, payload: bytes) -> list[bytes]:
    fifo = zenoh.handlers.FifoChannel
    with client(zenoh, ep, "launcher", creds["launcher"], ca) as launcher, \
            client(zenoh, ep, "vehicle1", creds["vehicle1"], ca) as v1:
        sub = launcher.declare_subscriber(keys.agent(RUN, 1, "status"), fifo(100))
        pub = v1.declare_publisher(keys.agent(RUN, 1, "status"))
        got: list[bytes] = []
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            pub.put(payload)
            time.sleep(0.1)
            while (s := sub.try_recv()) is not None:
                got.append(s.payload.to_bytes())
        return got


@pytest.mark.system
def test_clients_that_check_the_router_certificate_get_through(tls_router):
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    port, creds, _, ca, _ = tls_router
    for host in ("127.0.0.1", "localhost"):  # both named in the certificate
        assert b"over-tls" in roundtrip(zenoh, f"tls/{host}:{port}", creds, ca, b"over-tls")


@pytest.mark.system
def test_no_session_without_the_run_ca_or_the_password(tls_router):
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    port, creds, _, ca, other_ca = tls_router
    ep = f"tls/127.0.0.1:{port}"
    refused = [
        ("another CA", dict(ep=ep, password=creds["vehicle1"], ca=other_ca)),
        ("wrong password", dict(ep=ep, password="k-not-it", ca=ca)),
        ("another vehicle's password", dict(ep=ep, password=creds["vehicle2"], ca=ca)),
        ("plain tcp", dict(ep=f"tcp/127.0.0.1:{port}", password=creds["vehicle1"], ca=None)),
    ]
    for why, kw in refused:
        with pytest.raises(zenoh.ZError):
            client(zenoh, kw["ep"], "vehicle1", kw["password"], kw["ca"], timeout_ms=1000)
            pytest.fail(f"opened a session with {why}")
    with client(zenoh, ep, "vehicle1", creds["vehicle1"], ca):  # positive control
        pass


def agent(ep, auth, ca, timeout=60):
    return subprocess.run([*SHOAL, "agent", "--id", "1", "--scenario", "paper-blender-6",
                           "--run", RUN, "--connect", ep, "--connect-timeout-ms", "1000",
                           "--user", "vehicle1", "--password-file",
                           str(acl.password_file(auth, "vehicle1")), "--tls-root-ca", str(ca)],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.system
def test_agent_with_a_certificate_that_does_not_match_exits_2(tls_router):
    port, _, auth, _, other_ca = tls_router
    ep = f"tls/127.0.0.1:{port}"
    r = agent(ep, auth, other_ca)
    assert r.returncode == 2, r.stderr
    assert str(other_ca) in r.stderr and ep in r.stderr and "does not match" in r.stderr
    r = agent(f"tls/127.0.0.1:{free_port()}", auth, other_ca)  # nobody listens there
    assert r.returncode == exitcodes.NO_BUS and "cannot reach the router" in r.stderr, r.stderr


class Sniffer:
    """Every loopback packet to or from ``port`` while it runs (AF_PACKET, root)."""

    def __init__(self, port: int):
        self.port, self.data, self.stop = port, bytearray(), threading.Event()
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(3))
        self.sock.bind(("lo", 0))
        self.sock.settimeout(0.1)
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        mark = self.port.to_bytes(2, "big")
        while not self.stop.is_set():
            try:
                pkt = self.sock.recv(65535)
            except TimeoutError:
                continue
            if mark in pkt[34:38]:  # Ethernet 14 + IPv4 20: the TCP ports
                self.data += pkt

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(2)
        self.sock.close()


@pytest.mark.system
def test_traffic_and_credentials_are_not_readable_on_the_wire(tls_router, tmp_path):
    import zenoh  # a dependency (pyproject): a broken install must fail, not skip
    if os.geteuid() != 0:
        pytest.skip("reading loopback packets needs root")
    port, creds, _, ca, _ = tls_router
    marker = b"MARKER-" + os.urandom(8).hex().encode()
    with Sniffer(port) as tls_wire:
        assert marker in roundtrip(zenoh, f"tls/127.0.0.1:{port}", creds, ca, marker)
    # positive control: the same exchange through a plain tcp router shows the payload
    plain_auth = tmp_path / "auth"
    acl.write_auth_dir(plain_auth, creds)
    plain_port = free_port()
    proc = router.spawn(f"tcp/127.0.0.1:{plain_port}", run=RUN, count=COUNT,
                        auth_dir=plain_auth)
    try:
        with Sniffer(plain_port) as tcp_wire:
            assert marker in roundtrip(zenoh, f"tcp/127.0.0.1:{plain_port}", creds, None,
                                       marker)
    finally:
        proc.terminate()
        proc.wait(10)
    assert marker in tcp_wire.data and b"vehicle1" in tcp_wire.data
    assert len(tls_wire.data) > 1000
    assert marker not in tls_wire.data and b"vehicle1" not in tls_wire.data
    assert not any(pw.encode() in tls_wire.data for pw in creds.values())


@pytest.mark.system
def test_a_host_name_the_certificate_does_not_list_exits_2(tls_router):
    """The run CA signed it, but for other names: a client reaching the router by another
    address must not accept it (zenoh's name check, and our diagnosis says why)."""
    _, _, auth, ca, _ = tls_router
    port = free_port()
    ep = f"tls/127.0.0.2:{port}"  # the certificate names localhost and 127.0.0.1 only
    proc = router.spawn(ep, run=RUN, count=COUNT, auth_dir=auth, tls=True)
    try:
        r = agent(ep, auth, ca)
    finally:
        proc.terminate()
        proc.wait(10)
    assert r.returncode == 2, r.stderr
    assert ep in r.stderr and str(ca) in r.stderr and "does not match" in r.stderr
