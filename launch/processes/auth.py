"""``shoal auth DIR``: a run's credentials for processes started by hand (docs/multihost.md).

Writes what ``shoal run`` writes to ``RUNDIR/auth`` for itself: ``DIR`` (0700) with the
router's dictionary ``users.txt`` and one ``<user>.password`` file per user (each 0600:
``--password-file``), and with ``--tls`` the run's CA certificate ``ca.crt`` (give it to
every client host) and the router's ``router.crt`` / ``router.key``, whose certificate names
``localhost``, ``127.0.0.1`` and every ``--host`` (the names or addresses clients connect
to).  Prints the files, never a secret.  Exit 2: bad arguments or a directory it cannot use.
"""

from __future__ import annotations

import argparse
import sys

from shoal import exitcodes
from shoal.world import acl


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", metavar="DIR", help="the auth directory to write (made 0700)")
    p.add_argument("--count", type=int, required=True, help="number of vehicles")
    p.add_argument("--run", default="shoal", help="run name (in the CA's name only)")
    p.add_argument("--tls", action="store_true",
                   help="also a per-run CA and the router's certificate and key")
    p.add_argument("--host", action="append", default=[], metavar="NAME_OR_IP",
                   help="a host name or address clients reach the router at (repeatable; "
                        "localhost and 127.0.0.1 are always named)")
    p.add_argument("--days", type=float, default=30, help="certificate lifetime (default 30)")


def main(args: argparse.Namespace) -> int:
    if args.host and not args.tls:
        print("shoal auth: --host names the router in its TLS certificate: add --tls",
              file=sys.stderr)
        return exitcodes.INPUT
    try:
        creds = acl.make_credentials(args.count)
        acl.write_auth_dir(args.dir, creds)
        if args.tls:
            from shoal.launch.processes import tls

            tls.write_tls(args.dir, args.run, args.host, args.days)
    except (ValueError, OSError) as e:
        print(f"shoal auth: {args.dir}: {e}", file=sys.stderr)
        return exitcodes.INPUT
    print(f"{args.dir}: {acl.DICTIONARY} (the router's), "
          + ", ".join(acl.password_file("", u).name for u in creds)
          + (f", {acl.CA_CERT} (for every client), {acl.ROUTER_CERT}, {acl.ROUTER_KEY}"
             if args.tls else ""))
    return exitcodes.OK
