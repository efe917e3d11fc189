"""Credentials and the router's access-control configuration (docs/zenoh.md).

The router enforces docs/design.md "Processes and what each may know": vehicle i may publish
only ``agent/i/{cmd,tx,status}`` and receive only ``agent/i/{sense,rx}``; only the
``launcher`` user (recorder, control) may read ``world/truth``.  zenoh 1.x ACL has no
templating, so one rule set is generated per vehicle (docs/zenoh.md).

Flows are seen from the router: ``ingress`` = a message arriving from the client (its put,
its subscription), ``egress`` = a message the router sends to the client (a sample for its
subscriber, a remote subscriber's declaration that lets its publisher know someone listens).
Everything not allowed is denied (``default_permission: "deny"``), silently: denied puts and
subscriptions just never arrive.

No zenoh import: the config is plain data, turned into a ``zenoh.Config`` by the router.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path
from typing import Any

from shoal import keys
from shoal.ids import vehicle_ids

#: the dictionary file inside an auth dir (``user:password`` lines)
DICTIONARY = "users.txt"
#: each user's password alone, ``DIR/<user>.password`` (``--password-file``)
PASSWORD_SUFFIX = ".password"
#: with TLS: the run's CA certificate (for clients) and the router's certificate and key
CA_CERT, ROUTER_CERT, ROUTER_KEY = "ca.crt", "router.crt", "router.key"
WORLD, LAUNCHER = "world", "launcher"
#: every message kind of zenoh 1.x ACL
ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")


def vehicle_user(i: int) -> str:
    return f"vehicle{int(i)}"


def make_credentials(count: int) -> dict[str, str]:
    """Users ``world``, ``launcher``, ``vehicle1..count`` with random passwords (never
    starting with ``-``: ``--password X`` would read such an X as an option)."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    users = [WORLD, LAUNCHER] + [vehicle_user(i) for i in vehicle_ids(count)]
    return {u: "k" + secrets.token_urlsafe(18) for u in users}


def make_private_dir(directory: str | os.PathLike) -> Path:
    """``directory`` as a directory only its owner may enter (0700), created with that mode
    (its parents as usual); an existing one must be ours, and is closed to others before
    anything is written into it."""
    d = Path(directory)
    d.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.mkdir(d, 0o700)  # the umask can only take bits away: never wider than 0700
    except FileExistsError:
        if not d.is_dir() or d.is_symlink():
            raise NotADirectoryError(f"{d} exists and is not a directory") from None
        if d.stat().st_uid != os.geteuid():
            raise PermissionError(f"{d} belongs to another user") from None
    os.chmod(d, 0o700)
    return d


def write_secret(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write a file readable only by its owner (0600 from its creation: a new inode made
    with ``O_EXCL`` and that mode, never a wider one; a symlink is not followed)."""
    path = Path(path)
    path.unlink(missing_ok=True)  # an old file would keep its old mode through O_CREAT
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "wb") as f:
        os.fchmod(f.fileno(), 0o600)  # exactly 0600 whatever the umask took away
        f.write(data.encode() if isinstance(data, str) else data)
    return path


def password_file(directory: str | os.PathLike, user: str) -> Path:
    """Where :func:`write_auth_dir` puts ``user``'s password (one line, for
    ``--password-file``)."""
    return Path(directory) / f"{user}{PASSWORD_SUFFIX}"


def write_auth_dir(directory: str | os.PathLike, creds: dict[str, str]) -> Path:
    """Write the router's dictionary file and one password file per user into
    ``directory`` (0700; every file 0600, see :func:`write_secret`); return the
    dictionary's path."""
    for user, pw in creds.items():
        if not user or any(c in user + pw for c in ":\n\r") or "/" in user or not pw:
            raise ValueError(f"user {user!r}: names and passwords may not contain ':' or "
                             "newlines, names no '/'")
    d = make_private_dir(directory)
    for user, pw in creds.items():
        write_secret(password_file(d, user), pw + "\n")
    return write_secret(d / DICTIONARY, "".join(f"{u}:{p}\n" for u, p in creds.items()))


def read_auth_dir(directory: str | os.PathLike) -> dict[str, str]:
    """The credentials written by :func:`write_auth_dir` (for the launcher and tests)."""
    out = {}
    for line in (Path(directory) / DICTIONARY).read_text().splitlines():
        user, sep, pw = line.partition(":")
        if sep:
            out[user] = pw
    return out


def _rule(rid: str, messages, flows, key_exprs) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "messages": list(messages),
            "flows": list(flows), "key_exprs": list(key_exprs)}


def _vehicle_rules(run: str, i: int) -> list[dict[str, Any]]:
    out_keys = [keys.agent(run, i, k) for k in keys.AGENT_KINDS_OUT + keys.SYNC_KINDS_OUT]
    in_keys = [keys.agent(run, i, k) for k in keys.AGENT_KINDS_IN + (keys.SYNC_KIND_IN,)]
    # the subscriptions its publishers must be told about: exact (recorder) and the world's
    # wildcards; without them a declared publisher believes nobody listens and sends nothing
    listeners = out_keys + [keys.agent_wildcard(run, k)
                            for k in keys.AGENT_KINDS_OUT + keys.SYNC_KINDS_OUT]
    v = vehicle_user(i)
    return [
        # its own outputs: publish, and learn who listens (zenoh's write-side filtering)
        _rule(f"{v}-pub", ["put"], ["ingress"], out_keys),
        _rule(f"{v}-pub-match", ["declare_subscriber"], ["egress"], listeners),
        # its own inputs: subscribe and receive
        _rule(f"{v}-sub", ["declare_subscriber"], ["ingress"], in_keys),
        _rule(f"{v}-recv", ["put"], ["egress"], in_keys),
        _rule(f"{v}-alive", ["liveliness_token"], ["ingress"], [keys.alive(run, f"agent/{i}")]),
    ]


def _world_rules(run: str) -> list[dict[str, Any]]:
    inbound = [keys.agent_wildcard(run, "cmd"), keys.agent_wildcard(run, "tx"), keys.ctl(run),
               *(keys.agent_wildcard(run, k) for k in keys.SYNC_KINDS_OUT), keys.recorded(run)]
    outbound = [keys.agent_wildcard(run, "sense"), keys.agent_wildcard(run, "rx"),
                keys.agent_wildcard(run, keys.SYNC_KIND_IN), f"{keys.prefix(run)}/world/**",
                keys.waiting(run)]
    alive = f"{keys.prefix(run)}/alive/**"
    return [
        _rule("world-sub", ["declare_subscriber"], ["ingress"], inbound),
        _rule("world-recv", ["put"], ["egress"], inbound),
        _rule("world-pub", ["put"], ["ingress"], outbound),
        _rule("world-pub-match", ["declare_subscriber"], ["egress"], outbound),
        _rule("world-alive", ["liveliness_token"], ["ingress"], [keys.alive(run, "world")]),
        _rule("world-watch", ["declare_liveliness_subscriber", "liveliness_query"],
              ["ingress"], [alive]),
        _rule("world-watch-recv", ["liveliness_token", "reply"], ["egress"], [alive]),
    ]


def access_control(run: str, count: int) -> dict[str, Any]:
    """The ``access_control`` section for run ``run`` with vehicles 1..count."""
    keys.prefix(run)  # validates the run name
    rules = _world_rules(run) + [
        _rule("launcher-all", ALL_MESSAGES, ["ingress", "egress"], [keys.everything(run)])]
    subjects = [{"id": WORLD, "usernames": [WORLD]}, {"id": LAUNCHER, "usernames": [LAUNCHER]}]
    policies = [
        {"id": "p-world", "subjects": [WORLD], "rules": [r["id"] for r in _world_rules(run)]},
        {"id": "p-launcher", "subjects": [LAUNCHER], "rules": ["launcher-all"]},
    ]
    for i in vehicle_ids(count):
        vr = _vehicle_rules(run, i)
        rules += vr
        subjects.append({"id": vehicle_user(i), "usernames": [vehicle_user(i)]})
        policies.append({"id": f"p-{vehicle_user(i)}", "subjects": [vehicle_user(i)],
                         "rules": [r["id"] for r in vr]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def router_config(run: str | None, count: int | None, listen: list[str] | str,
                  auth_dir: str | os.PathLike | None, tls: bool = False) -> dict[str, Any]:
    """The router's session settings as ``{json5 path: value}`` (as ``shoal.zconf``).

    With ``auth_dir``: user/password authentication against its dictionary file and the
    access control of :func:`access_control` (``run`` and ``count`` required).  Without:
    an open router (no authentication, everything allowed).  ``tls``: listen with the
    auth dir's :data:`ROUTER_CERT` and :data:`ROUTER_KEY` (``tls/`` endpoints only).
    """
    listen = [listen] if isinstance(listen, str) else list(listen)
    out: dict[str, Any] = {
        "mode": "router",
        "listen/endpoints": listen,
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": False,
        "scouting/delay": 0,
    }
    if auth_dir is not None:
        if run is None or count is None:
            raise ValueError("access control needs the run name and the vehicle count")
        private_dir(auth_dir)
        out["transport/auth/usrpwd/dictionary_file"] = str(_secret(auth_dir, DICTIONARY))
        out["access_control"] = access_control(run, count)
    if tls:
        if auth_dir is None:
            raise ValueError("TLS needs the auth dir (its router.crt and router.key)")
        out["transport/link/tls/listen_certificate"] = str(_secret(auth_dir, ROUTER_CERT))
        out["transport/link/tls/listen_private_key"] = str(_secret(auth_dir, ROUTER_KEY))
    return out


def private_dir(directory: str | os.PathLike) -> Path:
    """``directory`` if it is a directory nobody but its owner may enter; ValueError (or
    FileNotFoundError) naming it otherwise: the router refuses credentials others can
    read rather than use them."""
    d = Path(directory)
    if not d.is_dir():
        raise FileNotFoundError(f"no auth directory {d}")
    mode = stat.S_IMODE(d.stat().st_mode)
    if mode & 0o077:
        raise ValueError(f"auth directory {d}: group or others may access it (mode "
                         f"{mode:04o}); chmod 700 {d}")
    return d


def _secret(directory: str | os.PathLike, name: str) -> Path:
    path = Path(directory) / name
    if not path.is_file():
        raise FileNotFoundError(f"no {name} in the auth directory: {path}")
    return path.resolve()
