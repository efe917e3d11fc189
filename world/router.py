"""``shoal router``: the run's zenoh router, a small process of its own (docs/zenoh.md).

Router mode from Python (no zenohd binary), multicast and gossip scouting off,
``scouting/delay`` 0, optionally user/password authentication with the access control of
:mod:`shoal.world.acl`.  No logic runs in its session: a slow consumer inside the router's own
session would stall routing for every client (docs/zenoh.md).

Prints ``router ready <endpoint>`` (flushed) once listening; serves until SIGTERM/SIGINT,
then closes and exits 0.  Exit 2: bad arguments or endpoint; exit 4 (``exitcodes.NO_BUS``): cannot listen.
"""

from __future__ import annotations

import argparse
import json
import os
import selectors
import subprocess
import sys
import time

from shoal import exitcodes, zconf
from shoal.proc.signals import main_thread_only, stop_on_signals
from shoal.world import acl

TLS_ENDPOINT = "tls/127.0.0.1:7447"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", "-l", action="append", default=None, metavar="ENDPOINT",
                        help=f"endpoint to listen on (default {zconf.DEFAULT_ENDPOINT})")
    parser.add_argument("--run", default=None, help="run name (the ACL's key prefix)")
    parser.add_argument("--count", type=int, default=None, help="number of vehicles (ACL)")
    auth = parser.add_mutually_exclusive_group()
    auth.add_argument("--auth-dir", default=None, metavar="DIR",
                      help=f"directory holding {acl.DICTIONARY} (user:password lines): "
                           "enables authentication and per-vehicle access control")
    auth.add_argument("--no-auth", action="store_true",
                      help="an open router: no authentication, no access control")
    parser.add_argument("--tls", action="store_true",
                        help=f"encrypted links: listen on tls/ endpoints only, with "
                             f"{acl.ROUTER_CERT} and {acl.ROUTER_KEY} of --auth-dir (default "
                             f"--listen {TLS_ENDPOINT})")


def _check_endpoint(ep: str) -> str | None:
    proto, sep, addr = ep.partition("/")
    if not sep or proto not in ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws"):
        return f"endpoint {ep!r} is not <proto>/<address> (e.g. tcp/127.0.0.1:7447)"
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        host, colon, port = addr.partition("?")[0].rpartition(":")
        if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
            return f"endpoint {ep!r} needs host:port with a port in 1..65535"
    return None


def build_config(zenoh_config_cls, args: argparse.Namespace):
    """The router's ``zenoh.Config`` (class passed in) from parsed arguments."""
    settings = acl.router_config(args.run, args.count, args.listen, args.auth_dir,
                                 tls=getattr(args, "tls", False))
    conf = zenoh_config_cls()
    for path, value in settings.items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def _check_tls(args: argparse.Namespace) -> str | None:
    """With ``--tls`` every endpoint is ``tls/`` and there is an auth dir; without it none."""
    plain = [ep for ep in args.listen if not ep.startswith("tls/")]
    if args.tls and plain:
        return f"--tls: endpoint {plain[0]!r} is not tls/ (it would not be encrypted)"
    if args.tls and args.auth_dir is None:
        return "--tls needs --auth-dir DIR (its router.crt, router.key and users.txt)"
    if not args.tls and len(plain) < len(args.listen):
        return "a tls/ endpoint needs --tls (and the certificate in --auth-dir)"
    return None


def main(args: argparse.Namespace) -> int:
    args.tls = getattr(args, "tls", False)
    args.listen = args.listen or [TLS_ENDPOINT if args.tls else zconf.DEFAULT_ENDPOINT]
    for problem in [_check_endpoint(ep) for ep in args.listen] + [_check_tls(args)]:
        if problem:
            print(f"shoal router: {problem}", file=sys.stderr)
            return exitcodes.INPUT
    if args.auth_dir is not None and (not args.run or args.count is None or args.count < 1):
        print("shoal router: --auth-dir needs --run RUN and --count N (N >= 1)", file=sys.stderr)
        return exitcodes.INPUT
    if args.auth_dir is None:
        print("shoal router: no --auth-dir: running WITHOUT access control", file=sys.stderr)
    stop = stop_on_signals()
    import zenoh

    try:
        conf = build_config(zenoh.Config, args)
    except (ValueError, OSError, zenoh.ZError) as e:
        print(f"shoal router: bad configuration: {e}", file=sys.stderr)
        return exitcodes.INPUT
    try:
        with main_thread_only():  # zenoh's threads must not take our SIGTERM
            session = zenoh.open(conf)
    except zenoh.ZError as e:
        print(f"shoal router: cannot listen on {', '.join(args.listen)}: {e}", file=sys.stderr)
        return exitcodes.NO_BUS
    try:
        print(f"router ready {' '.join(args.listen)}", flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        session.close()
    return exitcodes.OK


def spawn(listen: str, *, run: str | None = None, count: int | None = None,
          auth_dir: str | os.PathLike | None = None, timeout: float = 10.0,
          python: str = sys.executable, tls: bool = False) -> subprocess.Popen:
    """Start ``shoal router`` as a child process and return it once it printed ``router
    ready``.  Raises RuntimeError (with its stderr) if it exits or is not ready in time; the
    child is then already terminated.  The caller terminates it (SIGTERM) when done."""
    cmd = [python, "-m", "shoal.launch.cli", "router", "--listen", listen]
    if auth_dir is not None:
        cmd += ["--run", str(run), "--count", str(count), "--auth-dir", str(auth_dir)]
    else:
        cmd += ["--no-auth"]
    if tls:
        cmd += ["--tls"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    try:
        while (left := deadline - time.monotonic()) > 0:
            if not sel.select(left):
                continue
            line = proc.stdout.readline()
            if line.startswith("router ready"):
                return proc
            if not line:  # EOF: it is exiting
                break
    finally:
        sel.close()
    proc.kill()
    _, err = proc.communicate(timeout=5)
    raise RuntimeError(f"router on {listen} not ready (exit {proc.returncode}): {err.strip()}")
