"""``shoal run SCENARIO``: launch a real swarm, record it, measure it, stop everything.

Sequence (docs/run.md): validate the scenario (exit 2 on a bad key or an Assumption-1
violation) -> write ``DIR/scenario.json`` and the router's credentials -> router (wait for
``router ready``) -> the launcher's own session (recorder + control, user ``launcher``) ->
world (wait for liveliness ``alive/world``) -> one process per vehicle, staggered (wait for
every ``alive/agent/<id>``, naming who did not come up) -> ``Ctl(start)`` -> record until
the formation is complete or ``run.max_sim_s`` -> ``Ctl(stop)``, SIGTERM agents, world,
router (SIGKILL stragglers) -> ``run.mcap``, ``summary.json``, ``trajectories.png`` and the
Table-1 table.

Exit codes (``shoal.exitcodes``): 0 formation complete and every process exited 0; 1 a
failure (startup timeout, a required process died, a process exited non-zero); 2 bad input;
3 the formation was not complete by ``run.max_sim_s``; 130 interrupted (Ctrl-C / SIGTERM).  No child outlives the
launcher: each leads its own process group and every exit path goes through the
supervisor's shutdown.

This module is the command: its flags, the checks of its input, and the choice between the
multi-process launcher (:mod:`shoal.launch.processes.execute`) and the in-process runner
(:mod:`shoal.launch.inproc.runner.command`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from shoal import exitcodes
from shoal import scenario as sc
from shoal.launch.inputs import faults, scenarios
from shoal.launch.processes.execute import execute
from shoal.launch.processes.specs import camera_videos, format_plan, free_port, plan, run_name


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO",
                   help="a scenario file (.toml / .json) or a shipped name, e.g. paper-blender-6")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="run directory (default runs/<name>-<seed>)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scenario key (repeatable), e.g. --set pattern.d_e=3.0")
    p.add_argument("--seed", type=int, default=None, help="override the scenario seed")
    p.add_argument("--rtf", type=rtf_arg, default=None, metavar="X|max",
                   help="cap on the real-time factor (run.rtf); 'max': as fast as the slowest "
                        "vehicle allows (docs/sync.md)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the launch plan (every process and its command line) and exit")
    p.add_argument("--video", action="store_true", help="also write replay.mp4")
    p.add_argument("--camera-video", type=int, action="append", default=[], metavar="ID",
                   help="also write vehicle ID's camera frames as DIR/camera-ID.mp4 (the world "
                        "renders them; repeatable; docs/camera.md)")
    p.add_argument("--port", type=int, default=None,
                   help="router TCP port on 127.0.0.1 (default: a free port)")
    p.add_argument("--no-acl", action="store_true",
                   help="run the router without authentication and access control")
    p.add_argument("--tls", action="store_true",
                   help="encrypted links: a per-run CA, the router on tls/, every client "
                        "checks its certificate (docs/multihost.md)")
    p.add_argument("--keep-auth", action="store_true",
                   help="keep DIR/auth (passwords, TLS key) after the run (default: removed)")
    p.add_argument("--ready-timeout", type=float, default=None, metavar="S",
                   help="seconds to wait for each stage to come up (default 20 + 0.5 s/vehicle)")
    p.add_argument("--stagger", type=float, default=0.05, metavar="S",
                   help="wall seconds between two vehicle process starts (default 0.05)")
    p.add_argument("--stall-timeout", type=float, default=30.0, metavar="S",
                   help="fail if the world clock does not advance for this long (default 30)")
    p.add_argument("--progress", choices=["auto", "always", "never"], default="auto",
                   help="redraw a progress line (default: only on a terminal)")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:ARGS@TIME",
                   help="inject a fault (repeatable), e.g. kill:3@60, pause:2:30@40, "
                        "partition:1,2|3,4:60@50, loss:0.6:30@40 (docs/reliability.md)")
    p.add_argument("--liveness-budget", type=float, default=None, metavar="S",
                   help="sim seconds the formation may take to complete after the last "
                        "fault healed (summary.json liveness; default docs/reliability.md)")
    p.add_argument("--inproc", action="store_true",
                   help="run world and vehicles in this one process with a virtual clock "
                        "(deterministic, no zenoh, as fast as it can; docs/scaling.md)")
    p.add_argument("--no-record", action="store_true",
                   help="with --inproc: do not write run.mcap (large swarms)")
    from shoal.launch.view import live

    live.add_arguments(p)


def rtf_arg(text: str) -> float | str:
    """``--rtf``: a positive finite number or "max" (argparse exits 2 naming the flag)."""
    if text.strip().lower() == "max":
        return "max"
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or 'max'") from None
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0 (or 'max')")
    return x


def main(args) -> int:
    from shoal.spawn import SpawnError

    try:
        s, _source = scenarios.load(args.scenario, args.set, args.seed, args.rtf)
        s = faults.with_cli_faults(s, getattr(args, "fault", None) or [])
        scenarios.check_spawn(s)
    except (sc.ScenarioError, SpawnError, faults.FaultSpecError) as e:
        print(f"error: {e}", file=sys.stderr)
        return exitcodes.INPUT
    bad_ids = [v for v in camera_videos(args) if not 1 <= v <= s.swarm.count]
    if bad_ids:
        print(f"error: --camera-video {bad_ids[0]}: no such vehicle (ids 1..{s.swarm.count})",
              file=sys.stderr)
        return exitcodes.INPUT
    if camera_videos(args) and args.inproc:
        print("error: --camera-video is written by the world process; the in-process runner "
              "(--inproc) does not support it yet", file=sys.stderr)
        return exitcodes.INPUT
    out = Path(args.out) if args.out else Path("runs") / run_name(s)
    if args.inproc:
        if args.dry_run:
            print(f"scenario {s.name} (seed {s.seed}, {s.swarm.count} vehicles, max_sim_s "
                  f"{s.run.max_sim_s:g}), run '{run_name(s)}', out {out}: in-process, world "
                  f"and {s.swarm.count} vehicles in this process, virtual clock, no zenoh")
            return exitcodes.OK
        from shoal.launch.inproc import command as inproc_cmd

        with _view(args, s) as view:
            return view.code if view.code is not None else inproc_cmd.execute(
                args, s, out, run_name(s), on_run=view.attach_inproc)
    tls = bool(getattr(args, "tls", False))
    if tls and args.no_acl:
        print("error: --tls needs access control (the router's key lives in DIR/auth): "
              "drop --no-acl", file=sys.stderr)
        return exitcodes.INPUT
    if args.dry_run:
        port = args.port or free_port()
        creds = None if args.no_acl else {}
        print(format_plan(s, plan(s, out, port, run_name(s), creds, camera_videos(args), tls=tls),
                          out, run_name(s), port,
                          acl=not args.no_acl, tls=tls))
        return exitcodes.OK
    with _view(args, s) as view:
        return view.code if view.code is not None else execute(
            args, s, out, on_launch=view.attach_launch)


def _view(args, s: sc.Scenario):
    """The live view ``--view`` asks for (launch/view/live.py); ``.code`` 2 on a bad flag."""
    from shoal.launch.view import live

    return live.Session(args, s, run_name(s))
