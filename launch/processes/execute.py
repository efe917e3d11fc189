"""``shoal run`` without ``--inproc``: one :class:`.launch.Launch` from start to outputs.

:func:`execute` prepares the run directory and credentials, runs the launch, and whatever
happened writes ``summary.json`` / ``trajectories.png`` (:func:`finish`) and returns the
run's exit code (``shoal.exitcodes``).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from shoal import exitcodes
from shoal import scenario as sc
from shoal.launch.inputs import scenarios
from shoal.launch.processes import credentials
from shoal.launch.processes.launch import Launch
from shoal.launch.processes.specs import camera_videos, free_port, plan, run_name
from shoal.launch.processes.supervisor import (
    SupervisorError,
    describe_exit,
)


def cpu_seconds() -> dict:
    """CPU seconds used by the launcher (recorder included) and by its waited-for children:
    with two cores, their sum over the wall time says how loaded the machine was."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return {"launcher": me.ru_utime + me.ru_stime, "children": kids.ru_utime + kids.ru_stime}


def _check_exits(records: list[dict]) -> list[str]:
    """Non-zero exits, except the deaths a fault caused on purpose (``expected``)."""
    return [f"{r['name']} (pid {r['pid']}): {describe_exit(r['exit_code'])}"
            for r in records if r["exit_code"] != 0 and not r.get("expected")]


def finish(launch: Launch, wall0: float, converged: bool) -> dict | None:
    """Write summary.json, trajectories.png (and replay.mp4); print the table."""
    from shoal.launch.analysis import report
    from shoal.launch.analysis import summary as sm

    world_json = launch.out / "world.json"
    world_report = None
    if world_json.exists():
        try:
            world_report = json.loads(world_json.read_text())
        except (OSError, json.JSONDecodeError) as e:
            launch.progress.message(f"warning: cannot read {world_json}: {e}")
    t0 = launch.t_started_wall or time.monotonic()
    run_wall = (launch.t_stopped_wall or time.monotonic()) - t0
    summary = sm.assemble(launch.s, launch.state, world_report=world_report,
                          processes=launch.sup.records(), wall_s=time.monotonic() - wall0,
                          run_wall_s=run_wall, converged=converged,
                          end_reason=launch.end_reason, run=launch.run,
                          failure=launch.failure, cpu_s=cpu_seconds(),
                          recorder={"messages": launch.recorder.count,
                                    "raw": launch.recorder.raw_count, "tail": launch.tail}
                          if launch.recorder else None)
    from shoal.launch.analysis import safety

    summary.update(safety.evaluate(launch.s, launch.out / "run.mcap", world_report,
                                   t_complete=launch.t_complete,
                                   budget_s=getattr(launch.args, "liveness_budget", None),
                                   t_heal=launch.injector.heal_time()))
    sm.write(launch.out / "summary.json", summary)
    report.render_trajectories(summary, launch.state, launch.out / "trajectories.png")
    if launch.args.video:
        from shoal.launch.analysis import video

        try:
            video.write(launch.out / "replay.mp4", summary, launch.state)
        except ValueError as e:
            launch.progress.message(f"warning: no video: {e}")
    print(report.table(summary))
    return summary


def execute(args, s: sc.Scenario, out: Path, hooks=(), holds=(), on_launch=None) -> int:
    """One multi-process run from start to outputs; the exit code (``shoal.exitcodes``).
    ``hooks`` / ``holds``: called on every supervise iteration / may hold the run's end (the
    fuzzer); ``on_launch(launch)`` before anything starts (the live view)."""
    wall0 = time.monotonic()
    port = args.port or free_port()
    run = run_name(s)
    _fresh_dir(out)
    scenarios.write_resolved(out, s)
    tls = bool(getattr(args, "tls", False))
    creds = None if args.no_acl else credentials.prepare(out, run, s.swarm.count, tls)
    auto_stop = not hooks and not holds
    specs = plan(s, out, port, run, creds, camera_videos(args), tls=tls, auto_stop=auto_stop)
    launch = Launch(args, s, out, port, run, creds)
    launch.hooks, launch.holds, launch.auto_stop = list(hooks), list(holds), auto_stop
    if on_launch is not None:
        on_launch(launch)
    with launch.interrupted:
        try:
            launch.start_processes(specs, creds)
            launch.progress.message(
                f"{s.name}: router, world and {s.swarm.count} vehicle processes up "
                f"({time.monotonic() - wall0:.1f} s); recording to {out / 'run.mcap'}")
            launch.supervise()
        except SupervisorError as e:
            launch.failure = str(e)
            launch.end_reason = "interrupted" if launch.interrupted() else "failure"
        except Exception as e:  # anything else: still shut everything down, then report
            launch.failure = f"{type(e).__name__}: {e}"
            launch.end_reason = "failure"
        finally:
            launch.progress.close()
            launch.stop_all()
            credentials.remove(out, getattr(args, "keep_auth", False))
    converged = launch.end_reason == "formation complete"  # decided while everyone was live
    summary = None
    try:
        summary = finish(launch, wall0, converged)
    except Exception as e:
        print(f"error: could not write the run's outputs: {type(e).__name__}: {e}",
              file=sys.stderr)
    code = _exit_code(launch, converged, wrote=summary is not None)
    if summary is not None and code != exitcodes.INTERRUPTED:
        print(f"outputs in {out}: summary.json, run.mcap, trajectories.png"
              + (", replay.mp4" if args.video else "")
              + "".join(f", camera-{v}.mp4" for v in camera_videos(args)))
    return code


def _fresh_dir(out: Path) -> None:
    """Create DIR; remove a previous run's outputs (a reused DIR must not mix two runs)."""
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("world.json", "summary.json", "pids.json", "replay.mp4"):
        (out / stale).unlink(missing_ok=True)
    for stale in out.glob("camera-*.mp4"):
        stale.unlink(missing_ok=True)


def _exit_code(launch: Launch, converged: bool, wrote: bool) -> int:
    """Say what went wrong (stderr); the run's exit code."""
    code = exitcodes.OK if wrote else exitcodes.FAIL
    bad = _check_exits(launch.sup.records())
    if launch.interrupted():
        print(f"interrupted ({launch.interrupted.signal}); every process stopped",
              file=sys.stderr)
        return exitcodes.INTERRUPTED
    if launch.failure:
        print(f"error: {launch.failure}", file=sys.stderr)
        code = exitcodes.FAIL
    if bad:
        print("error: processes that did not exit cleanly: " + "; ".join(bad), file=sys.stderr)
        code = exitcodes.FAIL
    if code == exitcodes.OK and not converged:
        print(f"formation not complete: {launch.end_reason}", file=sys.stderr)
        code = exitcodes.NOT_CONVERGED
    return code
