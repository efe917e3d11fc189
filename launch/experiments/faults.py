"""Fault runs in-process: one scenario with its faults, stepped by the in-process runner,
its summary with the safety / liveness / accounting checks (bench/faults.py, the tests of
the world's fault kinds)."""

from __future__ import annotations

import re

from shoal import scenario as sc


def run_inproc(s: sc.Scenario, out, run: str | None = None,
               budget_s: float | None = None) -> dict:
    """One fault run in-process (``shoal run --inproc``'s World and Vehicles, virtual
    clock): stepped until the formation is complete *after* every fault settled (or
    ``run.max_sim_s``); returns the summary dict with ``safety`` / ``liveness`` /
    ``accounting`` and ``crash`` (None, or the exception that escaped).  Deterministic:
    the benches' many seeds (bench/faults.py) and the tests of the world's fault kinds."""
    import json
    from pathlib import Path

    from shoal.launch.analysis import safety
    from shoal.launch.analysis import summary as sm
    from shoal.launch.inproc.runner import InprocRun

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = run or re.sub(r"[^A-Za-z0-9_.-]", "_", f"{s.name}-{s.seed}")
    r = InprocRun(s, run, out)  # records Rx to dead vehicles too, as the bus recorder
    t_complete, crash = None, None
    try:
        while r.world.t < s.run.max_sim_s - 1e-9:
            if r.iterate():  # complete after every fault settled (InprocRun.complete)
                t_complete = r.world.t
                break
    except Exception as e:  # noqa: BLE001 - a crash is the finding
        crash = f"{type(e).__name__}: {e}"
    finally:
        r.close()
    wr = r.world_report()
    summary = sm.assemble(s, r.state, world_report=wr, processes=[], wall_s=r.wall_run,
                          run_wall_s=r.wall_run, converged=t_complete is not None,
                          end_reason="formation complete" if t_complete is not None
                          else ("crash" if crash else "max_sim_s"),
                          run=run, failure=crash, cpu_s=None, recorder=None, mode="inproc")
    summary.update(safety.evaluate(s, out / "run.mcap", wr, t_complete=t_complete,
                                   budget_s=budget_s))
    summary["crash"] = crash
    summary["process_faults"] = r.process_faults
    (out / "world.json").write_text(json.dumps(wr, indent=1, default=sm._default) + "\n")
    sm.write(out / "summary.json", summary)
    return summary
