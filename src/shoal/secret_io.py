"""Reading a client's secrets from files, and telling why a TLS link failed (docs/zenoh.md).

The IO edge of :mod:`shoal.zconf`, shared by the world, the agents and the launcher (which
may not import each other), as :mod:`shoal.scenario_io` is for scenarios: the pure core
never calls it.  A password reaches a process as ``--password-file FILE`` (a file only
its owner may read), never on the command line, where every local user can read it
(``ps``, ``/proc/PID/cmdline``).  Every problem raises :class:`SecretError` naming the
file or the flag; the adapters exit 2 with its message.
"""

from __future__ import annotations

import os
import socket
import ssl
import stat
import sys
from pathlib import Path
from typing import Any

#: mode bits a secret file may not have (ssh's rule for private keys)
OTHERS = 0o077
PEM_CERT = b"-----BEGIN CERTIFICATE-----"


class SecretError(ValueError):
    """A password file or certificate that cannot be used (the message names it)."""


def read_password_file(path: str | os.PathLike) -> str:
    """The password in ``path``: its first line, without the line end.  The file must be a
    regular file that neither group nor others may read or write (mode 0600 or 0400)."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW)
    except OSError as e:
        raise SecretError(f"--password-file {p}: cannot read it ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SecretError(f"--password-file {p}: not a regular file")
        if st.st_mode & OTHERS:
            raise SecretError(f"--password-file {p}: group or others may access it (mode "
                              f"{stat.S_IMODE(st.st_mode):04o}); chmod 600 {p}")
        text = os.read(fd, 4096).decode(errors="replace")
    finally:
        os.close(fd)
    password = text.splitlines()[0] if text else ""
    if not password:
        raise SecretError(f"--password-file {p}: empty (the password is its first line)")
    return password


def check_certificate(path: str | os.PathLike, flag: str) -> str:
    """``path`` resolved, if it is a readable PEM certificate file (zenoh would only time
    out on a missing one)."""
    p = Path(path)
    try:
        head = p.read_bytes()[:1 << 16]
    except OSError as e:
        raise SecretError(f"{flag} {p}: cannot read it ({e.strerror})") from None
    if PEM_CERT not in head:
        raise SecretError(f"{flag} {p}: not a PEM certificate ({PEM_CERT.decode()} missing)")
    return str(p.resolve())


def tls_endpoints(endpoints) -> list[str]:
    return [ep for ep in endpoints or [] if ep.startswith("tls/")]


def resolve(args: Any) -> None:
    """Complete a client's parsed ``zconf`` arguments in place: ``--password-file`` ->
    ``args.password``; a ``tls/`` endpoint needs ``--tls-root-ca`` (a readable
    certificate), and ``--tls-root-ca`` needs every endpoint to be ``tls/`` (no plain link
    beside the encrypted one).  Raises :class:`SecretError`."""
    if getattr(args, "password_file", None):
        args.password = read_password_file(args.password_file)
    elif getattr(args, "password", None) is not None:
        print("warning: --password is visible to every local user (ps, /proc/PID/cmdline); "
              "use --password-file FILE", file=sys.stderr)
    ca = getattr(args, "tls_root_ca", None)
    connect = list(args.connect or [])
    secure = tls_endpoints(connect)
    if secure and not ca:
        raise SecretError(f"--connect {secure[0]} needs --tls-root-ca FILE (the run's ca.crt)")
    if ca:
        if not connect or len(secure) != len(connect):
            plain = next((ep for ep in connect if ep not in secure), "the default tcp/")
            raise SecretError(f"--tls-root-ca given but --connect {plain} is not tls/: "
                              "that link would not be encrypted")
        args.tls_root_ca = check_certificate(ca, "--tls-root-ca")


def _host_port(endpoint: str) -> tuple[str, int]:
    addr = endpoint.partition("/")[2].partition("?")[0].partition("#")[0]
    host, _, port = addr.rpartition(":")
    return host.strip("[]"), int(port)


def diagnose_tls(endpoint: str, ca_file: str, timeout: float = 3.0) -> tuple[bool, str]:
    """Why a TLS connection to ``endpoint`` failed, found with a handshake of our own:
    ``(True, why)`` if the router's certificate does not verify against ``ca_file`` (a
    usage error), ``(False, why)`` otherwise (not reachable, or it was not the TLS layer)."""
    try:
        host, port = _host_port(endpoint)
        ctx = ssl.create_default_context(cafile=ca_file)
        with socket.create_connection((host, port), timeout=timeout) as raw:
            with ctx.wrap_socket(raw, server_hostname=host):
                pass
    except ssl.SSLCertVerificationError as e:
        return True, (f"the router's certificate at {endpoint} does not match "
                      f"--tls-root-ca {ca_file}: {e.verify_message}")
    except (OSError, ValueError, ssl.SSLError) as e:
        return False, f"{endpoint}: {e}"
    return False, f"{endpoint}: TLS handshake fine (credentials refused?)"
