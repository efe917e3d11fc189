"""The launch plan of ``shoal run``: every process of a run with its command line.

The router, the world and one process per vehicle, each a ``python -m shoal.launch.cli``
subcommand; credentials go by file (:mod:`shoal.launch.processes.credentials`), so no
command line holds a password (``--dry-run`` prints this plan with secrets redacted).
"""

from __future__ import annotations

import re
import socket
import sys
from pathlib import Path

from shoal import keys
from shoal import scenario as sc
from shoal.launch.inputs import faults
from shoal.launch.processes import credentials
from shoal.launch.processes.supervisor import (
    ProcSpec,
)

SECRET = "<secret>"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_name(s: sc.Scenario) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", f"{s.name}-{s.seed}")


def _shoal(*argv: str) -> tuple[str, ...]:
    return (sys.executable, "-m", "shoal.launch.cli", *argv)


def plan(s: sc.Scenario, out: Path, port: int, run: str,
         creds: dict[str, str] | None, camera_video=(), tls: bool = False,
         auto_stop: bool = True) -> list[ProcSpec]:
    """Every process of the run with its command line (``creds`` None: no access control;
    ``camera_video``: vehicle ids whose camera video the world writes; ``auto_stop``
    False: the world does not end the run when the formation is complete).  Credentials
    go by file (:mod:`.credentials`): no command line holds a password."""
    endpoint = credentials.endpoint(port, tls)
    scen = str(out / "scenario.json")
    auth = credentials.router_args(out, creds is not None, tls)

    def _auth(user: str, creds) -> tuple[str, ...]:
        return credentials.client_args(out, user, creds is not None, tls)
    specs = [ProcSpec("router", _shoal("router", "--listen", endpoint, "--run", run,
                                       "--count", str(s.swarm.count), *auth)),
             ProcSpec("world", _shoal("world", "--scenario", scen, "--run", run,
                                      "--connect", endpoint, *_auth("world", creds),
                                      "--out", str(out),
                                      *(() if auto_stop else ("--no-auto-stop",)),
                                      *(a for v in camera_video
                                        for a in ("--camera-video", str(v)))))]
    for i in range(1, s.swarm.count + 1):
        specs.append(ProcSpec(f"agent-{i}", _shoal(
            "agent", "--id", str(i), "--scenario", scen, "--run", run, "--connect", endpoint,
            *_auth(f"vehicle{i}", creds)), required=False))
    return specs


def camera_videos(args) -> list[int]:
    """The distinct ``--camera-video`` ids (an args namespace without the option: none)."""
    return list(dict.fromkeys(getattr(args, "camera_video", None) or []))


def redact(argv) -> list[str]:
    out = list(argv)
    for i, a in enumerate(out):
        if a.startswith("--password="):
            out[i] = f"--password={SECRET}"
        elif a == "--password" and i + 1 < len(out):
            out[i + 1] = SECRET
    return out


def format_plan(s: sc.Scenario, specs: list[ProcSpec], out: Path, run: str, port: int,
                acl: bool, tls: bool = False) -> str:
    rtf = s.run.rtf if s.run.rtf == "max" else format(s.run.rtf, "g")
    lines = [f"scenario {s.name} (seed {s.seed}, {s.swarm.count} vehicles, rtf {rtf}, "
             f"max_sim_s {s.run.max_sim_s:g}), run '{run}', out {out}, "
             f"router {credentials.endpoint(port, tls)}, access control {'on' if acl else 'off'}"]
    for spec in specs:
        lines.append(f"{spec.name}: {' '.join(redact(spec.argv))}")
    lines.append(f"recorder (in the launcher, user launcher): subscribe {keys.everything(run)} "
                 f"-> {out / 'run.mcap'}")
    for f in sorted(s.faults, key=lambda f: f.at_s):
        who = "launcher" if f.kind in faults.PROCESS_KINDS else "world"
        lines.append(f"fault ({who}): {faults.describe(f)}")
    return "\n".join(lines)
