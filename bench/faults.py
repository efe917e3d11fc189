"""Fault bench: every fault kind x many seeds; does the swarm still build its pyramid,
safely, losing nothing?  (docs/reliability.md has the measured table.)

    /work/venv/bin/python bench/faults.py [--seeds 20] [--proc-seeds 20] [--fuzz 100000]
                                          [--kinds kill,loss,...] [--out DIR [--resume]]
                                          [--scenario NAME] [--no-hull-clearing]

Scenario: the tests' five-vehicle open-water swarm (tests/faults/conftest.py: heartbeat
3 s, lost after 12 s, tolc-uncross).  Each seed moves the fault: victim ``seed % 5 + 1``,
start time 12 + (7 seed mod 30) s (scan, share, transit or after arrival).

* in-process runs (``shoal.launch.experiments.faults.run_inproc``: the real World and Vehicles, virtual
  clock) for every kind, ``--seeds`` each;
* real multi-process runs (``shoal run --fault``) of the process kinds (kill, restart,
  pause), ``--proc-seeds`` each, one after the other (the machine has two cores);
* ``--fuzz N``: one ``shoal fuzz`` run with N payloads.
* ``--scenario NAME``: the in-process runs on a shipped scenario instead (victim
  ``seed % count + 1``, the same times); ``--no-hull-clearing``: an ablation, the planner
  without its move off the hulls that hold no slot (docs/vehicle.md), in-process only.

Columns: runs; complete (formation complete after the faults settled, within the liveness
budget); max recover (sim s from the last heal to complete); lost (accounting
discrepancies, must be 0); unexpected (Rx never sent, must be 0); crashes (an exception out
of the run in-process / a process that died unasked, must be 0); plan/slot (safety
violations, must be 0); hard contacts (runs with a hull-hull contact > 0.3 m/s).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from shoal import scenario as sc
from shoal.launch.experiments import faults as fault_runs
from shoal.launch.inputs import faults, scenarios

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "faults"))
from conftest import SMALL, N  # noqa: E402

SHOAL = (sys.executable, "-m", "shoal.launch.cli")


SCENARIO: list = [None]  # --scenario: a shipped scenario's name instead of SMALL


def spec(kind: str, seed: int) -> list[str]:
    n = N if SCENARIO[0] is None else scenarios.load(SCENARIO[0])[0].swarm.count
    return _spec(kind, seed, n)


def _spec(kind: str, seed: int, N: int) -> list[str]:  # noqa: N803
    v, at = seed % N + 1, 12 + (7 * seed) % 30
    other = v % N + 1
    return {
        "kill": [f"kill:{v}@{at}"],
        "restart": [f"kill:{v}@{at}", f"restart:{v}@{at + 30}"],
        "crash-restart": [f"restart:{v}@{at}"],
        "pause": [f"pause:{v}:{10 + 5 * (seed % 5)}@{at}"],
        "partition": [f"partition:{v},{other}|{','.join(str(x) for x in range(1, N + 1) if x not in (v, other))}:30@{at}"],  # noqa: E501
        "partition-oneway": [f"partition-oneway:{v}|{other}:30@{at}"],
        "loss": [f"loss:0.6:30@{at}"],
        "delay": [f"delay:2.0:30@{at}"],
        "duplicate": [f"duplicate:0.5:30@{at}"],
        "reorder": [f"reorder:0.5:30@{at}"],
        "swizzle": [f"swizzle:40@{at}"],
        "blackout": [f"blackout:{v}:20@{at}"],
        "misread": [f"misread:{v}:0.3:30@{at}"],
        "compass-bias": [f"compass-bias:{v}:15@{at}"],
    }[kind]


KINDS = ("kill", "restart", "crash-restart", "pause", "partition", "partition-oneway", "loss",
         "delay", "duplicate", "reorder", "swizzle", "blackout", "misread", "compass-bias")
PROC_KINDS = ("kill", "restart", "crash-restart", "pause")


def scenario(seed: int, specs: list[str]) -> sc.Scenario:
    base = sc.loads(SMALL.format(seed=seed)) if SCENARIO[0] is None \
        else scenarios.load(SCENARIO[0], seed=seed)[0]
    return faults.with_cli_faults(base, specs)


def row(summary: dict, crashed: bool) -> dict:
    saf, acc, liv = summary["safety"], summary["accounting"], summary["liveness"]
    return {"complete": bool(summary["converged"] and liv["ok"]),
            "recover": liv["recover_s"], "lost": acc.get("lost") or 0,
            "unexpected": acc.get("unexpected") or 0, "crash": crashed,
            "plan_slot": len(saf.get("plan_violations", [])) + len(saf.get("slot_violations", [])),
            "hard_contact": bool(saf.get("contact_violations"))}


def from_disk(kind: str, mode: str, seed: int, tmp: Path) -> dict | None:
    """The row of a run already in ``tmp`` (``--resume``: a bench cut short keeps its runs)."""
    path = tmp / (f"p-{kind}-{seed}" if mode == "processes" else f"{kind}-{seed}") / \
        "summary.json"
    if not path.exists():
        return None
    s = json.loads(path.read_text())
    if "safety" not in s:
        return None
    crashed = s.get("crash") is not None if mode == "inproc" else any(
        p["exit_code"] not in (0, None) and not p.get("expected") for p in s["processes"])
    return row(s, crashed)


def run_inproc(kind: str, seed: int, tmp: Path) -> dict:
    r = fault_runs.run_inproc(scenario(seed, spec(kind, seed)), tmp / f"{kind}-{seed}")
    return row(r, r["crash"] is not None)


PROC_RTF = [50.0]


def run_proc(kind: str, seed: int, tmp: Path) -> dict:
    path = tmp / f"s{seed}.toml"
    path.write_text(SMALL.format(seed=seed))
    out = tmp / f"p-{kind}-{seed}"
    argv = [*SHOAL, "run", str(path), "--out", str(out), "--progress", "never",
            "--rtf", str(PROC_RTF[0])]
    for x in spec(kind, seed):
        argv += ["--fault", x]
    subprocess.run(argv, capture_output=True, text=True, timeout=600)
    s = json.loads((out / "summary.json").read_text())
    crashed = any(p["exit_code"] not in (0, None) and not p.get("expected")
                  for p in s["processes"])
    return row(s, crashed)


def table(rows: dict[tuple[str, str], list[dict]]) -> str:
    head = ("| fault | mode | runs | complete | max recover s | lost | unexpected | crashes "
            "| plan/slot violations | runs with hard contact |")
    out = [head, "|" + "---|" * 10]
    for (kind, mode), rs in rows.items():
        rec = [r["recover"] for r in rs if r["recover"] is not None]
        cells = [kind, mode, len(rs), sum(r["complete"] for r in rs),
                 f"{max(rec):.0f}" if rec else "-", sum(r["lost"] for r in rs),
                 sum(r["unexpected"] for r in rs), sum(r["crash"] for r in rs),
                 sum(r["plan_slot"] for r in rs), sum(r["hard_contact"] for r in rs)]
        out.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(out)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=20, help="in-process seeds per kind")
    p.add_argument("--proc-seeds", type=int, default=20, help="multi-process seeds per kind")
    p.add_argument("--kinds", default=",".join(KINDS))
    p.add_argument("--fuzz", type=int, default=0, metavar="N", help="one shoal fuzz run")
    p.add_argument("--proc-rtf", type=float, default=50.0,
                   help="real-time factor of the multi-process runs (default 50; lower it "
                        "on a loaded machine: lost_after_s 12 is 0.24 s of wall time at 50)")
    p.add_argument("--out", default=None, help="keep the runs here (default: a temp dir)")
    p.add_argument("--resume", action="store_true",
                   help="reuse the runs already in --out (a bench cut short)")
    p.add_argument("--scenario", default=None, metavar="NAME",
                   help="in-process runs on this shipped scenario (default: the tests' swarm)")
    p.add_argument("--no-hull-clearing", action="store_true",
                   help="ablation: plan without moving the pattern off dead hulls")
    a = p.parse_args()
    kinds = [k for k in a.kinds.split(",") if k]
    SCENARIO[0] = a.scenario
    if a.scenario is not None and a.proc_seeds:
        p.error("--scenario is for the in-process runs: add --proc-seeds 0")
    if a.no_hull_clearing:
        if a.proc_seeds:
            p.error("--no-hull-clearing patches this process only: add --proc-seeds 0")
        from shoal.vehicle import planning
        planning._offset = lambda *args: None
    PROC_RTF[0] = a.proc_rtf
    tmp = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench-faults-"))
    tmp.mkdir(parents=True, exist_ok=True)
    rows: dict[tuple[str, str], list[dict]] = {}
    t0 = time.monotonic()
    def get(kind, mode, seed, fn):
        return (a.resume and from_disk(kind, mode, seed, tmp)) or fn(kind, seed, tmp)

    for kind in kinds:
        rows[(kind, "inproc")] = [get(kind, "inproc", seed, run_inproc)
                                  for seed in range(1, a.seeds + 1)]
        print(f"{kind} inproc done ({time.monotonic() - t0:.0f} s)", file=sys.stderr)
    for kind in (k for k in kinds if k in PROC_KINDS):
        rows[(kind, "processes")] = [get(kind, "processes", seed, run_proc)
                                     for seed in range(1, a.proc_seeds + 1)]
        print(f"{kind} processes done ({time.monotonic() - t0:.0f} s)", file=sys.stderr)
    print(table({k: v for k, v in rows.items() if v}))
    if a.fuzz:
        path = tmp / "fuzz.toml"
        path.write_text(SMALL.format(seed=2))
        out = tmp / "fuzz"
        r = subprocess.run([*SHOAL, "fuzz", str(path), "--out", str(out), "--messages",
                            str(a.fuzz), "--rtf", "10", "--progress", "never"],
                           capture_output=True, text=True, timeout=3600)
        f = json.loads((out / "fuzz.json").read_text())
        print(f"\nshoal fuzz --messages {a.fuzz}: exit {r.returncode}, sent {f['sent']} "
              f"({f['relayed_tx']} junk acoustic Tx relayed), checks "
              + ", ".join(f"{k} {'ok' if v else 'FAIL'}" for k, v in f["checks"].items()))
        print("expected drops " + json.dumps(f["expected"]))
    print(f"\n(wall {time.monotonic() - t0:.0f} s; runs kept in {tmp})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
