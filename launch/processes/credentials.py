"""A run's credentials: ``DIR/auth`` made, handed to each child by file, removed at the end.

``DIR/auth`` (0700, every file 0600 from its creation, :func:`shoal.world.acl.write_secret`)
holds the router's dictionary ``users.txt``, one ``<user>.password`` file per process
(``--password-file``: no password on any command line or in any environment, where other
local users could read it), and with ``--tls`` the run's CA certificate ``ca.crt`` and the
router's ``router.crt`` / ``router.key`` (:mod:`shoal.launch.processes.tls`; the CA's key is never
written).  The launcher's own session gets its password from memory.  :func:`remove`
deletes the directory once every child has stopped (``--keep-auth`` keeps it); the run's
other files keep their usual modes.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from shoal.world import acl

AUTH = "auth"


def auth_dir(out: Path) -> Path:
    return Path(out) / AUTH


def endpoint(port: int, tls: bool) -> str:
    """The router's endpoint for a local run (the router certificate names 127.0.0.1)."""
    return f"{'tls' if tls else 'tcp'}/127.0.0.1:{port}"


def prepare(out: Path, run: str, count: int, tls: bool) -> dict[str, str]:
    """Fresh credentials for ``count`` vehicles written to ``DIR/auth`` (a stale one from an
    earlier ``--keep-auth`` run is replaced whole); returns them."""
    d = auth_dir(out)
    shutil.rmtree(d, ignore_errors=True)
    creds = acl.make_credentials(count)
    acl.write_auth_dir(d, creds)
    if tls:
        from shoal.launch.processes import tls as tls_files

        tls_files.write_tls(d, run)
    return creds


def router_args(out: Path, acl_on: bool, tls: bool) -> tuple[str, ...]:
    if not acl_on:
        return ("--no-auth",)
    return ("--auth-dir", str(auth_dir(out))) + (("--tls",) if tls else ())


def client_args(out: Path, user: str, acl_on: bool, tls: bool) -> tuple[str, ...]:
    """``--user U --password-file DIR/auth/U.password`` (and ``--tls-root-ca``): paths only,
    never a secret."""
    if not acl_on:
        return ()
    d = auth_dir(out)
    args = ("--user", user, "--password-file", str(acl.password_file(d, user)))
    return args + (("--tls-root-ca", str(d / acl.CA_CERT)) if tls else ())


def remove(out: Path, keep: bool) -> None:
    """Delete ``DIR/auth`` (the passwords, the router's key) unless ``keep``."""
    if not keep:
        shutil.rmtree(auth_dir(out), ignore_errors=True)
