"""Zenoh session configuration shared by every process, as plain data (no zenoh import).

The arguments follow the zenoh-python examples (``--mode``, ``--connect``, ``--listen``,
``--config``) plus ``--user``/``--password-file`` for the router's access control and
``--tls-root-ca`` for ``tls/`` endpoints.  Adapters turn the dict into a session config with
``zenoh.Config.from_json5(json.dumps(d))``, after loading ``--config`` (a json5 file) as the
base if given.  Reading the password file and checking certificate files is IO: it lives
in :mod:`shoal.secret_io`, called from :func:`open_session` (the adapters' one entry).
"""

import argparse
from typing import Any

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def add_arguments(parser: argparse.ArgumentParser, mode: str = "client") -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument("--mode", "-m", choices=["peer", "client", "router"], default=mode,
                   help=f"zenoh session mode (default {mode})")
    g.add_argument("--connect", "-e", action="append", default=None, metavar="ENDPOINT",
                   help=f"endpoint to connect to (default {DEFAULT_ENDPOINT} for clients)")
    g.add_argument("--listen", "-l", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to listen on")
    g.add_argument("--config", "-c", default=None, metavar="FILE",
                   help="a zenoh json5 config file used as the base")
    g.add_argument("--user", default=None, help="access-control user name")
    pw = g.add_mutually_exclusive_group()
    pw.add_argument("--password-file", default=None, metavar="FILE",
                    help="read the access-control password from FILE (its first line; the "
                         "file must be readable by its owner only, mode 0600)")
    pw.add_argument("--password", default=None,
                    help="access-control password (for manual use only: every local user "
                         "sees a command line; prefer --password-file)")
    g.add_argument("--tls-root-ca", default=None, metavar="FILE",
                   help="the CA certificate the router's TLS certificate must be signed by "
                        "(required with, and only with, tls/ endpoints)")
    g.add_argument("--connect-timeout-ms", type=int, default=5000,
                   help="give up connecting to the router after this long (-1: wait forever)")


def config_dict(args: argparse.Namespace) -> dict[str, Any]:
    """The json5 insertions for a session: ``{dotted.path: value}``, applied in order."""
    out: dict[str, Any] = {"mode": args.mode}
    connect = args.connect or ([DEFAULT_ENDPOINT] if args.mode == "client" else [])
    if connect:
        out["connect/endpoints"] = list(connect)
        out["connect/timeout_ms"] = args.connect_timeout_ms
    if args.listen:
        out["listen/endpoints"] = list(args.listen)
    out["scouting/multicast/enabled"] = False
    out["scouting/gossip/enabled"] = False
    if args.user is not None or args.password is not None:
        out["transport/auth/usrpwd/user"] = args.user or ""
        out["transport/auth/usrpwd/password"] = args.password or ""
    if getattr(args, "tls_root_ca", None):
        out["transport/link/tls/root_ca_certificate"] = args.tls_root_ca
    return out


def build(config_cls: Any, args: argparse.Namespace) -> Any:
    """A session config built with the caller's ``zenoh.Config`` class (passed in, so this
    module stays free of zenoh): ``conf = zconf.build(zenoh.Config, args)``."""
    import json

    conf = config_cls.from_file(args.config) if args.config else config_cls()
    for path, value in config_dict(args).items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def open_session(zenoh: Any, args: argparse.Namespace, who: str) -> Any | None:
    """``zenoh.open`` with this config (the caller's ``zenoh`` module passed in); None after
    a clear one-line message on stderr naming ``who`` and the endpoint when the router cannot
    be reached (the caller exits 3).  A bad ``--password-file`` / ``--tls-root-ca``, or a
    router certificate that does not verify against ``--tls-root-ca``: the message, then
    ``SystemExit(2)``."""
    import sys

    from . import secret_io

    try:
        secret_io.resolve(args)
    except secret_io.SecretError as e:
        print(f"{who}: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    try:
        return zenoh.open(build(zenoh.Config, args))
    except zenoh.ZError as e:
        where = ", ".join(args.connect or [DEFAULT_ENDPOINT])
        print(f"{who}: cannot reach the router at {where}: {e}", file=sys.stderr)
    for ep in secret_io.tls_endpoints(args.connect):
        bad_cert, why = secret_io.diagnose_tls(ep, args.tls_root_ca)
        print(f"{who}: {why}", file=sys.stderr)
        if bad_cert:
            raise SystemExit(2)
    return None
