"""``shoal run SCENARIO --inproc``: the command around :class:`.runner.InprocRun`.

Runs until the formation is complete (or ``run.max_sim_s``, or a signal), then writes the
same outputs as a multi-process run (``summary.json``, ``run.mcap``, ``trajectories.png``)
and returns the run's exit code (``shoal.exitcodes``).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from shoal import exitcodes
from shoal import scenario as sc
from shoal.launch.inproc.runner import InprocRun
from shoal.proc.signals import Interrupt


def execute(args, s: sc.Scenario, out: Path, run: str, on_run=None) -> int:
    """``shoal run --inproc``: run, write the outputs, print the table; the exit code
    (``on_run(r)`` is called with the :class:`InprocRun` before it starts: the view)."""
    from shoal.launch.analysis.progress import Progress
    from shoal.launch.inputs import scenarios

    wall0 = time.monotonic()
    cpu0 = time.process_time()
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("world.json", "summary.json", "pids.json", "replay.mp4", "run.mcap"):
        (out / stale).unlink(missing_ok=True)
    scenarios.write_resolved(out, s)
    tty = {"auto": None, "always": True, "never": False}[getattr(args, "progress", "auto")]
    bar = Progress(sys.stdout, tty)
    r = InprocRun(s, run, out, record=not getattr(args, "no_record", False))
    if on_run is not None:
        on_run(r)
    converged = False
    with Interrupt() as sig:
        try:
            converged = r.run(_progress(bar, s) if bar.enabled else None, sig)
        except Exception as e:  # a bug must still leave a summary saying what happened
            r.failure = f"{type(e).__name__}: {e}"
            r.end_reason = "failure"
        finally:
            bar.close()
            r.close()
    try:
        write_outputs(args, s, out, run, r, converged, wall0, cpu0)
    except Exception as e:
        print(f"error: could not write the run's outputs: {type(e).__name__}: {e}",
              file=sys.stderr)
        return exitcodes.FAIL
    return _exit_code(r, converged, out)


def _progress(bar, s: sc.Scenario):
    """The progress callback: redraw the line when due (live errors, phases, rtf)."""
    from shoal.launch.analysis import summary as sm
    from shoal.launch.analysis.progress import format_line

    def progress(rr: InprocRun) -> None:
        wall = time.monotonic()
        if bar.due(wall):
            try:
                err = sm.live_errors(s, rr.state)
            except Exception:  # a half-formed plan mid-run must never stop the run
                err = None
            bar.draw(wall, format_line(rr.world.t, bar.rtf(wall, rr.world.t),
                                       dict(rr.state.phase_counts()), err, s.swarm.count))
    return progress


def write_outputs(args, s: sc.Scenario, out: Path, run: str, r: InprocRun, converged: bool,
                  wall0: float, cpu0: float) -> dict:
    """world.json, summary.json (with the same safety checks of the recording as a
    multi-process run), trajectories.png (and replay.mp4); prints the table."""
    from shoal.launch.analysis import report, safety
    from shoal.launch.analysis import summary as sm
    from shoal.launch.analysis.recorder import tail as record_tail
    from shoal.launch.inputs.faults import healed_at

    world_report = r.world_report()
    (out / "world.json").write_text(json.dumps(world_report, indent=1, default=sm._default)
                                    + "\n")
    summary = sm.assemble(
        s, r.state, world_report=world_report,
        processes=[{"name": "inproc", "pid": os.getpid(), "exit_code": 0}],
        wall_s=time.monotonic() - wall0, run_wall_s=r.wall_run, converged=converged,
        end_reason=r.end_reason, run=run, failure=r.failure,
        cpu_s={"launcher": time.process_time() - cpu0, "children": 0.0},
        recorder={"messages": r.recorder.count, "raw": r.recorder.raw_count,
                  "tail": record_tail(world_report, r.state.by_kind["Rx"])}
        if r.recorder else None,
        reaction_lag_ms=r.lag_stats(), mode="inproc")
    summary.update(safety.evaluate(s, out / "run.mcap", world_report,
                                   t_complete=r.world.t if converged else None,
                                   budget_s=getattr(args, "liveness_budget", None),
                                   t_heal=healed_at(s, r.state)))
    sm.write(out / "summary.json", summary)
    report.render_trajectories(summary, r.state, out / "trajectories.png")
    if getattr(args, "video", False):  # as a multi-process run does (processes.execute.finish)
        from shoal.launch.analysis import video  # cv2: only when asked

        try:
            video.write(out / "replay.mp4", summary, r.state)
        except ValueError as e:
            print(f"warning: no video: {e}", file=sys.stderr)
    print(report.table(summary))
    return summary


def _exit_code(r: InprocRun, converged: bool, out: Path) -> int:
    """Say how the run ended (stderr) and where its outputs are; the exit code."""
    if r.interrupted:
        print(f"interrupted ({r.interrupted})", file=sys.stderr)
        return exitcodes.INTERRUPTED
    code = exitcodes.OK
    if r.failure:
        print(f"error: {r.failure}", file=sys.stderr)
        code = exitcodes.FAIL
    elif not converged:
        print(f"formation not complete: {r.end_reason}", file=sys.stderr)
        code = exitcodes.NOT_CONVERGED
    print(f"outputs in {out}: summary.json, "
          + ("run.mcap, " if r.recorder else "") + "trajectories.png"
          + (", replay.mp4" if (out / "replay.mp4").exists() else "") + " (in-process run)")
    return code
